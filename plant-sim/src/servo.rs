//! The firmware velocity servo (`[plant] model = "servo"`): the robot that ARCOS/AROS present
//! when their wheel loops are stiff, and the kinematic robot of MobileSim-like simulators.
//!
//! The firmware profiles each new setpoint along the acceleration limits (SETA/SETRA; the
//! trapezoidal profile of the ARCOS manual), and the wheels follow the profiled setpoint, here
//! with an optional first-order lag tau (0: exactly). The pose follows the unicycle kinematics of
//! eq. (1) with a = 0. Eq. (1)'s dynamics and theta play no part: a load changes nothing, which
//! is what a servo that has the torque to spare does.

use shared_types::config::{DisturbanceConfig, Limits};

use crate::ModelState;

/// The servo: its limits, lag and disturbances.
#[derive(Debug, Clone, Copy)]
pub struct Servo {
    /// Velocity and acceleration limits of the profile.
    pub limits: Limits,
    /// First-order lag after the profile [s] (0: none).
    pub lag_s: f64,
    /// delta_x, delta_y act on the pose; a servo rejects delta_u, delta_w.
    pub disturbance: DisturbanceConfig,
}

impl Servo {
    /// Advances the profiled setpoint `profile` toward `target` and the state `s` by `h` seconds.
    pub fn step(&self, s: &ModelState, profile: &mut [f64; 2], target: [f64; 2], h: f64) -> ModelState {
        let lim = &self.limits;
        let toward = |p: f64, t: f64, rate: f64, max: f64| (p + (t - p).clamp(-rate * h, rate * h)).clamp(-max, max);
        profile[0] = toward(profile[0], target[0], lim.du_max, lim.u_max);
        profile[1] = toward(profile[1], target[1], lim.dw_max, lim.w_max);
        let follow = if self.lag_s > 0.0 { 1.0 - (-h / self.lag_s).exp() } else { 1.0 };
        let (u0, w0) = (s[3], s[4]);
        let u1 = u0 + (profile[0] - u0) * follow;
        let w1 = w0 + (profile[1] - w0) * follow;
        // velocities change linearly over the substep: the midpoint rule is exact for psi and
        // second order for x, y
        let (u_mid, w_mid) = ((u0 + u1) / 2.0, (w0 + w1) / 2.0);
        let psi_mid = s[2] + w_mid * h / 2.0;
        let d = &self.disturbance;
        ModelState::new(
            s[0] + (u_mid * psi_mid.cos() + d.delta_x) * h,
            s[1] + (u_mid * psi_mid.sin() + d.delta_y) * h,
            s[2] + w_mid * h,
            u1,
            w1,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn servo(lag_s: f64) -> Servo {
        Servo { limits: Limits::default(), lag_s, disturbance: DisturbanceConfig::default() }
    }

    #[test]
    fn reaches_the_setpoint_along_the_acceleration_limit() {
        let sv = servo(0.0);
        let (mut s, mut p) = (ModelState::zeros(), [0.0; 2]);
        let mut t = 0.0;
        while t < 1.0 - 1e-9 {
            s = sv.step(&s, &mut p, [0.5, 0.0], 0.01);
            t += 0.01;
        }
        // 0.3 m/s^2 for 1 s: 0.3 m/s, and 0.15 m travelled
        assert!((s[3] - 0.3).abs() < 1e-9 && (s[0] - 0.15).abs() < 1e-9, "{s:?}");
        for _ in 0..100 {
            s = sv.step(&s, &mut p, [0.5, 0.0], 0.01);
        }
        assert!((s[3] - 0.5).abs() < 1e-12, "the servo reaches its setpoint exactly: {}", s[3]);
    }

    #[test]
    fn a_lag_trails_the_profile_and_the_turn_follows_the_kinematics() {
        let sv = servo(0.2);
        let (mut s, mut p) = (ModelState::zeros(), [0.0; 2]);
        for _ in 0..300 {
            s = sv.step(&s, &mut p, [0.0, 1.0], 0.01);
        }
        assert!((s[4] - 1.0).abs() < 1e-3, "w {}", s[4]);
        assert!(s[4] < 1.0);
        assert_eq!((s[0], s[1]), (0.0, 0.0));
    }
}
