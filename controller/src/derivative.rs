//! Numerical derivatives of the kinematic output v_c, needed by s = v_c' + ... of the dynamic
//! compensation.
//!
//! The author differences v_c backwards at the 10 Hz sample rate; this is the default. The
//! filtered variant is the classic "dirty derivative" s / (tau s + 1), discretised by backward
//! Euler, which trades a little lag for much less noise. The analytic alternative lives in
//! `KinematicLaw::command_rate`. All take the sample time as an argument.

use shared_types::config::{DerivativeConfig, DerivativeKind};

use crate::Vec2;

/// State of a sampled differentiator for a 2-vector.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct Differentiator {
    kind: DerivativeKind,
    tau_s: f64,
    prev_t: Option<f64>,
    /// Backward: the previous input; filtered: the filter state (low-passed input).
    prev: Vec2,
}

impl Differentiator {
    /// A differentiator of the configured kind (for `Analytic` it is not used).
    pub fn new(cfg: &DerivativeConfig) -> Self {
        Self { kind: cfg.kind, tau_s: cfg.tau_s, prev_t: None, prev: Vec2::zeros() }
    }

    /// Forgets the history: the next sample returns zero.
    pub fn reset(&mut self) {
        self.prev_t = None;
    }

    /// The derivative estimate at time `t` [s] for input `x`. The first sample (and a sample
    /// with no time advance) gives zero.
    pub fn update(&mut self, t: f64, x: Vec2) -> Vec2 {
        let Some(t0) = self.prev_t else {
            self.prev_t = Some(t);
            self.prev = x;
            return Vec2::zeros();
        };
        let dt = t - t0;
        if dt <= 0.0 {
            return Vec2::zeros();
        }
        self.prev_t = Some(t);
        match self.kind {
            DerivativeKind::Filtered => {
                let d = (x - self.prev) / (self.tau_s + dt);
                self.prev += d * dt;
                d
            }
            DerivativeKind::Backward | DerivativeKind::Analytic => {
                let d = (x - self.prev) / dt;
                self.prev = x;
                d
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn diff(kind: DerivativeKind) -> Differentiator {
        Differentiator::new(&DerivativeConfig { kind, tau_s: 0.2 })
    }

    #[test]
    fn backward_difference_of_a_ramp_is_its_slope() {
        let mut d = diff(DerivativeKind::Backward);
        assert_eq!(d.update(0.0, Vec2::new(0.0, 1.0)), Vec2::zeros());
        let r = d.update(0.1, Vec2::new(0.05, 0.9));
        assert!((r - Vec2::new(0.5, -1.0)).norm() < 1e-12);
    }

    #[test]
    fn filtered_derivative_converges_to_the_slope_of_a_ramp() {
        let mut d = diff(DerivativeKind::Filtered);
        let mut last = Vec2::zeros();
        for k in 0..200 {
            let t = k as f64 * 0.1;
            last = d.update(t, Vec2::new(0.3 * t, -2.0 * t));
        }
        assert!((last - Vec2::new(0.3, -2.0)).norm() < 1e-9, "{last}");
    }

    #[test]
    fn filtered_derivative_attenuates_alternating_noise() {
        let mut b = diff(DerivativeKind::Backward);
        let mut f = diff(DerivativeKind::Filtered);
        let (mut eb, mut ef) = (0.0f64, 0.0f64);
        for k in 0..100 {
            let t = k as f64 * 0.1;
            let x = Vec2::new(if k % 2 == 0 { 0.01 } else { -0.01 }, 0.0);
            eb = eb.max(b.update(t, x).x.abs());
            ef = ef.max(f.update(t, x).x.abs());
        }
        assert!(ef < eb / 2.0, "filtered {ef} vs backward {eb}");
    }
}
