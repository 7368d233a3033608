//! The parameter update law, integrated once per control period (forward Euler):
//!
//! ```text
//! eq. (13), gradient:          theta^' = gamma R^T v~
//! eq. (17), sigma-modification: theta^' = gamma R^T v~ - sigma theta^     (component-wise)
//! ```
//!
//! `gamma` is the paper's gamma^-1 and `sigma` its gamma^-1 Gamma, already combined. Before
//! `start_s` the whole rate, leakage included, is zero.
//!
//! Departure from the paper (off by default): an optional projection clamps each estimate into
//! configured bounds after every update, so that theta^_1, theta^_2 cannot cross zero under noise
//! or large transients. The paper's proofs assume no projection.

use shared_types::config::{AdaptationConfig, UpdateLaw};

use crate::{Regressor, Vec2, Vec6};

/// The configured update law.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct Adaptation {
    enabled: bool,
    law: UpdateLaw,
    start_s: f64,
    gamma: Vec6,
    sigma: Vec6,
    bounds: Option<(Vec6, Vec6)>,
}

impl Adaptation {
    /// From the configuration.
    pub fn new(cfg: &AdaptationConfig) -> Self {
        Self {
            enabled: cfg.enabled,
            law: cfg.law,
            start_s: cfg.start_s,
            gamma: Vec6::from(cfg.gamma) * if cfg.law == UpdateLaw::Robust { cfg.robust.gamma_scale } else { 1.0 },
            sigma: Vec6::from(cfg.sigma) * if cfg.law == UpdateLaw::Robust { cfg.robust.sigma_scale } else { 1.0 },
            bounds: cfg.projection.map(|p| (Vec6::from(p.min), Vec6::from(p.max))),
        }
    }

    /// Whether the estimates move at trajectory time `t`.
    pub fn active(&self, t: f64) -> bool {
        self.enabled && t >= self.start_s
    }

    /// theta^' at time `t` for regressor `r`, velocity error `v_tilde` and estimate `theta_hat`.
    pub fn rate(&self, t: f64, r: &Regressor, v_tilde: Vec2, theta_hat: &Vec6) -> Vec6 {
        if !self.active(t) {
            return Vec6::zeros();
        }
        let gradient = self.gamma.component_mul(&(r.transpose() * v_tilde));
        match self.law {
            UpdateLaw::Gradient => gradient,
            UpdateLaw::Sigma | UpdateLaw::Robust => gradient - self.sigma.component_mul(theta_hat),
        }
    }

    /// Eq. (17)'s rate for an already formed (robust) gradient R^T v~: gamma g - sigma theta^.
    pub fn rate_from(&self, gradient: &Vec6, theta_hat: &Vec6) -> Vec6 {
        self.gamma.component_mul(gradient) - self.sigma.component_mul(theta_hat)
    }

    /// Replaces the projection bounds.
    pub fn set_bounds(&mut self, bounds: Option<(Vec6, Vec6)>) {
        self.bounds = bounds;
    }

    /// The update law.
    pub fn law(&self) -> UpdateLaw {
        self.law
    }

    /// theta^ <- theta^ + dt theta^', then the projection if configured.
    pub fn integrate(&self, theta_hat: &mut Vec6, rate: &Vec6, dt: f64) {
        *theta_hat += rate * dt;
        if let Some((lo, hi)) = &self.bounds {
            for i in 0..6 {
                theta_hat[i] = theta_hat[i].clamp(lo[i], hi[i]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::config::Projection;

    fn regressor() -> Regressor {
        crate::dynamic::regressor_2008(Vec2::new(0.5, -0.2), Vec2::new(0.3, 0.4))
    }

    #[test]
    fn rate_is_zero_before_start_leakage_included() {
        let a = Adaptation::new(&AdaptationConfig { start_s: 10.0, ..Default::default() });
        let th = Vec6::repeat(1.0);
        assert_eq!(a.rate(9.99, &regressor(), Vec2::new(0.1, 0.1), &th), Vec6::zeros());
        assert_ne!(a.rate(10.0, &regressor(), Vec2::new(0.1, 0.1), &th), Vec6::zeros());
    }

    #[test]
    fn sigma_modification_is_pure_leakage_at_zero_error() {
        let cfg = AdaptationConfig { start_s: 0.0, ..Default::default() };
        let a = Adaptation::new(&cfg);
        let th = Vec6::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0);
        let rate = a.rate(1.0, &regressor(), Vec2::zeros(), &th);
        for i in 0..6 {
            assert!((rate[i] + cfg.sigma[i] * th[i]).abs() < 1e-15);
        }
        let g = Adaptation::new(&AdaptationConfig { law: UpdateLaw::Gradient, ..cfg });
        assert_eq!(g.rate(1.0, &regressor(), Vec2::zeros(), &th), Vec6::zeros());
    }

    #[test]
    fn gradient_rate_is_gamma_times_r_transpose_v_tilde() {
        let cfg = AdaptationConfig { start_s: 0.0, law: UpdateLaw::Gradient, ..Default::default() };
        let a = Adaptation::new(&cfg);
        let r = regressor();
        let vt = Vec2::new(0.2, -0.1);
        let rate = a.rate(0.0, &r, vt, &Vec6::zeros());
        for i in 0..6 {
            let expected = cfg.gamma[i] * (r[(0, i)] * vt.x + r[(1, i)] * vt.y);
            assert!((rate[i] - expected).abs() < 1e-15);
        }
    }

    #[test]
    fn projection_keeps_estimates_in_bounds() {
        let cfg = AdaptationConfig {
            start_s: 0.0,
            projection: Some(Projection { min: [0.05; 6], max: [1.0; 6] }),
            ..Default::default()
        };
        let a = Adaptation::new(&cfg);
        let mut th = Vec6::repeat(0.1);
        a.integrate(&mut th, &Vec6::repeat(-100.0), 0.1);
        assert_eq!(th, Vec6::repeat(0.05));
        a.integrate(&mut th, &Vec6::repeat(100.0), 0.1);
        assert_eq!(th, Vec6::repeat(1.0));
    }

    #[test]
    fn disabled_adaptation_never_moves() {
        let a = Adaptation::new(&AdaptationConfig { enabled: false, start_s: 0.0, ..Default::default() });
        assert!(!a.active(1e6));
    }
}
