//! A Smith predictor for the command-to-measurement delay D (`robust.predictor`): the state
//! measured at t reflects the commands sent up to t - D, and a command sent now acts from t + D.
//! The predictor propagates the measured state over [t, t + D] with the commands in flight, so
//! that the control law acts on where the robot will be when its command arrives (Smith 1959;
//! for mobile robots e.g. Velasco-Villa et al. 2007).
//!
//! Two models of how the wheels answer: a velocity servo along the acceleration limits (the
//! firmware's profile: what MobileSim-like robots and stiff wheel loops do), or eq. (1) with the
//! current estimate theta^. Allocation-free: it reads the controller's fixed history.

use shared_types::config::{Limits, Predictor};

use crate::robust::History;
use crate::{Vec2, Vec6};

/// Longest integration substep of the prediction [s].
const SUBSTEP_S: f64 = 0.02;

/// Pose and velocities of the axle centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// x [m].
    pub x: f64,
    /// y [m].
    pub y: f64,
    /// psi [rad].
    pub psi: f64,
    /// [u, w] [m/s, rad/s].
    pub v: Vec2,
}

/// Velocity rate of change under `cmd` for the chosen model.
fn accel(model: Predictor, v: Vec2, cmd: Vec2, theta: &Vec6, lim: &Limits, h: f64) -> Vec2 {
    let a = match model {
        // the servo profile: toward the command at the acceleration limits, reaching it exactly
        Predictor::Servo | Predictor::None => {
            let d = cmd - v;
            Vec2::new(d.x.clamp(-lim.du_max * h, lim.du_max * h) / h, d.y.clamp(-lim.dw_max * h, lim.dw_max * h) / h)
        }
        // eq. (1) with theta^
        Predictor::Model => {
            let (u, w) = (v.x, v.y);
            let t = theta;
            Vec2::new((t[2] * w * w - t[3] * u + cmd.x) / t[0], (-t[4] * u * w - t[5] * w + cmd.y) / t[1])
        }
    };
    Vec2::new(a.x.clamp(-lim.du_max, lim.du_max), a.y.clamp(-lim.dw_max, lim.dw_max))
}

/// Advances `p` by `dt` with `cmd` on the wheels.
fn advance(p: &mut Pose, dt: f64, cmd: Vec2, model: Predictor, theta: &Vec6, lim: &Limits) {
    if dt <= 0.0 {
        return;
    }
    let n = (dt / SUBSTEP_S - 1e-9).ceil().max(1.0);
    let h = dt / n;
    for _ in 0..n as u32 {
        let v0 = p.v;
        let mut v1 = v0 + accel(model, v0, cmd, theta, lim, h) * h;
        v1.x = v1.x.clamp(-lim.u_max, lim.u_max);
        v1.y = v1.y.clamp(-lim.w_max, lim.w_max);
        let mid = (v0 + v1) / 2.0;
        let psi_mid = p.psi + mid.y * h / 2.0;
        p.x += mid.x * psi_mid.cos() * h;
        p.y += mid.x * psi_mid.sin() * h;
        p.psi += mid.y * h;
        p.v = v1;
    }
}

/// The pose at `t + delay` from the pose measured at `t`, with the commands in `history` (sent
/// before `t`): the one sent at or before `t - delay` acts first, each later one from its own
/// time plus `delay`.
pub fn predict(
    measured: Pose,
    t: f64,
    delay: f64,
    history: &History,
    model: Predictor,
    theta: &Vec6,
    lim: &Limits,
) -> Pose {
    let mut p = measured;
    if delay <= 0.0 || model == Predictor::None {
        return p;
    }
    let mut cmd = history.at(t - delay).filter(|r| r.t <= t - delay + 1e-9).map_or(Vec2::zeros(), |r| r.command);
    let mut at = t;
    for (sent, next) in history.commands_between(t - delay, t) {
        let from = sent + delay;
        advance(&mut p, from - at, cmd, model, theta, lim);
        at = from;
        cmd = next;
    }
    advance(&mut p, t + delay - at, cmd, model, theta, lim);
    p
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robust::StepRecord;

    fn history(commands: &[(f64, f64)]) -> History {
        let mut h = History::default();
        for &(t, u) in commands {
            h.push(StepRecord { t, command: Vec2::new(u, 0.0), ..Default::default() });
        }
        h
    }

    #[test]
    fn without_delay_the_measurement_is_the_prediction() {
        let p = Pose { x: 1.0, y: 2.0, psi: 0.3, v: Vec2::new(0.1, 0.2) };
        let h = history(&[(0.0, 0.5)]);
        assert_eq!(predict(p, 0.1, 0.0, &h, Predictor::Servo, &Vec6::repeat(1.0), &Limits::default()), p);
    }

    #[test]
    fn servo_prediction_integrates_the_commands_in_flight() {
        // at rest; 0.3 m/s sent at 0.8 and 0.9; with a 0.2 s delay they act from 1.0 and 1.1
        let lim = Limits { du_max: 100.0, ..Default::default() };
        let h = history(&[(0.7, 0.0), (0.8, 0.3), (0.9, 0.3)]);
        let p0 = Pose { x: 0.0, y: 0.0, psi: 0.0, v: Vec2::zeros() };
        let p = predict(p0, 1.0, 0.2, &h, Predictor::Servo, &Vec6::repeat(1.0), &lim);
        assert!((p.v.x - 0.3).abs() < 1e-12);
        // reaches 0.3 m/s within the first 20 ms substep, then 0.18 s at 0.3 m/s
        assert!((p.x - (0.003 + 0.3 * 0.18)).abs() < 1e-9, "x {}", p.x);
    }
}
