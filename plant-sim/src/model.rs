//! The dynamic model of paper eq. (1) for the wheel-axle centre, and one RK4 step.
//!
//! ```text
//! x'   = u cos psi + delta_x          (eq. 1 with a = 0: odometry reports the axle centre;
//! y'   = u sin psi + delta_y           the point of interest h follows from a, see kinematic.rs)
//! psi' = w
//! u'   = (th3/th1) w^2 - (th4/th1) u + u_ref/th1 + delta_u
//! w'   = -(th5/th2) u w - (th6/th2) w + w_ref/th2 + delta_w
//! ```
//!
//! The acceleration limits clamp u', w' (the wheels cannot do more whatever they are asked);
//! the velocity limits clamp u, w after each step.

use nalgebra::SVector;
use shared_types::config::{DisturbanceConfig, Limits};
use shared_types::Theta;

/// [x, y, psi, u, w] of the axle centre.
pub type ModelState = SVector<f64, 5>;

/// Eq. (1) with fixed parameters, limits and disturbances.
#[derive(Debug, Clone, Copy)]
pub struct Model {
    /// The true parameters.
    pub theta: Theta,
    /// Velocity and acceleration limits.
    pub limits: Limits,
    /// The delta terms.
    pub disturbance: DisturbanceConfig,
}

impl Model {
    /// The unclamped accelerations [u', w'] of eq. (1) (no disturbance): used by tests of eq. (6).
    pub fn accelerations(theta: &Theta, u: f64, w: f64, u_ref: f64, w_ref: f64) -> (f64, f64) {
        let t = &theta.0;
        let du = t[2] / t[0] * w * w - t[3] / t[0] * u + u_ref / t[0];
        let dw = -t[4] / t[1] * u * w - t[5] / t[1] * w + w_ref / t[1];
        (du, dw)
    }

    /// The state derivative for input `v_ref` = [u_ref, w_ref].
    pub fn derivative(&self, s: &ModelState, v_ref: [f64; 2]) -> ModelState {
        let (psi, u, w) = (s[2], s[3], s[4]);
        let d = &self.disturbance;
        let (du, dw) = Self::accelerations(&self.theta, u, w, v_ref[0], v_ref[1]);
        let lim = &self.limits;
        ModelState::new(
            u * psi.cos() + d.delta_x,
            u * psi.sin() + d.delta_y,
            w,
            (du + d.delta_u).clamp(-lim.du_max, lim.du_max),
            (dw + d.delta_w).clamp(-lim.dw_max, lim.dw_max),
        )
    }

    /// One classical RK4 step of length `h` with `v_ref` held, then the velocity limits.
    pub fn rk4(&self, s: &ModelState, v_ref: [f64; 2], h: f64) -> ModelState {
        let k1 = self.derivative(s, v_ref);
        let k2 = self.derivative(&(s + k1 * (h / 2.0)), v_ref);
        let k3 = self.derivative(&(s + k2 * (h / 2.0)), v_ref);
        let k4 = self.derivative(&(s + k3 * h), v_ref);
        let mut next = s + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        next[3] = next[3].clamp(-self.limits.u_max, self.limits.u_max);
        next[4] = next[4].clamp(-self.limits.w_max, self.limits.w_max);
        next
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use controller::dynamic::model_regressor;
    use controller::{Vec2, Vec6};
    use proptest::prelude::*;
    use shared_types::params::preset;

    fn model() -> Model {
        Model {
            theta: preset("p3dx-laser").unwrap().theta,
            // limits far away: the tests below are about the smooth model
            limits: Limits { u_max: 1e9, w_max: 1e9, du_max: 1e9, dw_max: 1e9 },
            disturbance: DisturbanceConfig::default(),
        }
    }

    proptest! {
    // nothing a test run does writes into the repository (no regression files)
    #![proptest_config(ProptestConfig { failure_persistence: None, ..ProptestConfig::default() })]

        /// Eq. (6): v_ref = [u' 0 -w^2 u 0 0 ; 0 w' 0 0 u w w] theta, with u', w' from eq. (1).
        #[test]
        fn linear_parameterization_matches_eq_1(
            u in -1.0f64..1.0, w in -2.0f64..2.0, u_ref in -1.0f64..1.0, w_ref in -2.0f64..2.0,
            which in 0usize..8,
        ) {
            let theta = shared_types::params::PRESETS[which].theta;
            let (du, dw) = Model::accelerations(&theta, u, w, u_ref, w_ref);
            let v_ref = model_regressor(Vec2::new(du, dw), Vec2::new(u, w)) * Vec6::from(theta.0);
            prop_assert!((v_ref.x - u_ref).abs() < 1e-9 && (v_ref.y - w_ref).abs() < 1e-9);
        }
    }

    /// Integrates 2 s of a turning manoeuvre with step h.
    fn integrate(h: f64) -> ModelState {
        let m = model();
        let mut s = ModelState::new(0.0, 0.0, 0.3, 0.1, 0.0);
        let n = (2.0 / h).round() as usize;
        for _ in 0..n {
            s = m.rk4(&s, [0.5, 0.8], h);
        }
        s
    }

    #[test]
    fn rk4_error_shrinks_about_16x_when_the_step_halves() {
        let exact = integrate(1e-4);
        let e1 = (integrate(0.1) - exact).norm();
        let e2 = (integrate(0.05) - exact).norm();
        let ratio = e1 / e2;
        assert!((12.0..20.0).contains(&ratio), "error ratio {ratio} (e1 {e1:e}, e2 {e2:e})");
    }

    #[test]
    fn steady_state_speed_is_u_ref_over_theta_4() {
        let m = model();
        let mut s = ModelState::zeros();
        for _ in 0..2000 {
            s = m.rk4(&s, [0.3, 0.0], 0.01);
        }
        assert!((s[3] - 0.3 / m.theta.get(4)).abs() < 1e-9);
    }

    #[test]
    fn limits_hold_whatever_the_command() {
        let m = Model { limits: Limits::default(), ..model() };
        let mut s = ModelState::zeros();
        let mut prev = s;
        for _ in 0..1000 {
            s = m.rk4(&s, [100.0, -100.0], 0.01);
            assert!((s[3] - prev[3]).abs() <= 0.3 * 0.01 + 1e-12);
            assert!((s[4] - prev[4]).abs() <= 1.745 * 0.01 + 1e-12);
            prev = s;
        }
        assert!((s[3] - 0.75).abs() < 1e-12 && (s[4] + 1.745).abs() < 1e-12);
    }
}
