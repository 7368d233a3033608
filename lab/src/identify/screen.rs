//! Periods where eq. (1) cannot hold because a limit of the robot binds: the velocity at its
//! limit, a command at it (the controller clamped it), or eq. (1), with an estimate and the
//! command on the wheels, asking for an acceleration beyond the robot's (the firmware or the
//! drive then delivers only the limit). Such periods are left out of their windows' equations
//! before the final fit, and counted; a log made mostly of them is refused. The predicted rather
//! than the measured acceleration is used: differencing noisy velocities would flag half of a
//! noisy log (the estimate's inertias are taken at the top of their confidence, `mod.rs`, so a
//! loosely pinned theta_2 does not turn noise into accelerations either).

use shared_types::config::Limits;

use super::window::theta_of;
use super::{RowFit, Signals};

/// A command or velocity within this fraction of a velocity limit is at it.
const AT_VELOCITY_LIMIT: f64 = 0.99;
/// A predicted acceleration above this fraction of a limit binds.
const AT_ACCELERATION_LIMIT: f64 = 0.9;

/// Screens, each with the fit of the one before: the first with the fit on every window.
pub const PASSES: usize = 2;

/// How many standard deviations above their fit a screen takes theta_1 and theta_2.
pub const INERTIA_SD: f64 = 2.0;

/// The estimate a screen judges the periods with: the fit, with theta_1 and theta_2 (the
/// inertias that divide eq. (1)'s accelerations) `sd` standard deviations larger, so that a
/// period counts as limit-bound only if it is for every inertia the log allows (a noisy log's
/// loosely pinned theta_2 would otherwise predict its measurement noise as accelerations beyond
/// the limit). None if the fit is not physical (theta_1 or theta_2 <= 0).
pub fn estimate(u: &RowFit, w: &RowFit, uncorrected: bool, period: f64, sd: f64) -> Option<[f64; 6]> {
    let mut theta = theta_of(u, w, uncorrected, period);
    if theta[0] <= 0.0 || theta[1] <= 0.0 {
        return None;
    }
    theta[0] += sd * u.std[0];
    theta[1] += sd * w.std[0];
    Some(theta)
}

/// Per period i (from sample i to i + 1): whether a limit bound in it, with the command on the
/// wheels the one sent `m` periods before (or `m + 1` for the first fraction `f`) and eq. (1)'s
/// acceleration from `theta`.
pub fn bound_periods(s: &Signals, limits: &Limits, theta: &[f64; 6], m: usize, f: f64) -> Vec<bool> {
    let len = s.t.len();
    let mut bound = vec![false; len];
    let at_v = |x: f64, max: f64| x.abs() >= AT_VELOCITY_LIMIT * max;
    for (i, b) in bound.iter_mut().enumerate() {
        if at_v(s.u[i], limits.u_max) || at_v(s.w[i], limits.w_max) {
            *b = true;
            continue;
        }
        for j in [i.checked_sub(m), if f > 0.0 { i.checked_sub(m + 1) } else { None }].into_iter().flatten() {
            let (u, w) = (s.u[i], s.w[i]);
            let du = (theta[2] * w * w - theta[3] * u + s.u_ref[j]) / theta[0];
            let dw = (-theta[4] * u * w - theta[5] * w + s.w_ref[j]) / theta[1];
            let over =
                du.abs() > AT_ACCELERATION_LIMIT * limits.du_max || dw.abs() > AT_ACCELERATION_LIMIT * limits.dw_max;
            if over
                || at_v(s.u_ref[j], limits.u_max)
                || at_v(s.w_ref[j], limits.w_max)
                || !(du.is_finite() && dw.is_finite())
            {
                *b = true;
            }
        }
    }
    bound
}

/// How many rows at the end of `s` to leave out as the stop after the run. A launcher that
/// stops the robot at the end of its duration brings it to rest while the controller, which
/// logs its own commands, may still answer a few states: a log that ends with the robot at rest
/// ([`AT_REST`]) under commands that would move it ([`MOVING`]) ends with a stop that eq. (1)
/// knows nothing of. The stop is the trailing stretch over which the robot slows down.
pub fn stop_tail(s: &Signals) -> usize {
    let len = s.t.len();
    if len < 3 {
        return 0;
    }
    let last = len - 1;
    let at_rest = s.u[last].abs() < AT_REST && s.w[last].abs() < AT_REST;
    let commanded = s.u_ref[last].abs() > MOVING || s.w_ref[last].abs() > MOVING;
    if !(at_rest && commanded) {
        return 0;
    }
    // back from the end while the speed falls (or stays at rest)
    let speed = |i: usize| s.u[i].abs() + s.w[i].abs();
    let mut k = last;
    while k > 0 && speed(k - 1) >= speed(k) - 1e-9 {
        k -= 1;
    }
    len - k
}

/// A velocity below this [m/s, rad/s] is at rest.
pub const AT_REST: f64 = 0.005;
/// A command above this [m/s, rad/s] would move the robot.
pub const MOVING: f64 = 0.05;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stop_after_the_run_is_found_and_a_plain_ending_is_kept() {
        let n = 20;
        let mut s = Signals {
            t: (0..n).map(|k| k as f64 * 0.1).collect(),
            u: (0..n).map(|k| 0.3 + 0.01 * k as f64).collect(),
            w: vec![0.2; n],
            u_ref: vec![0.3; n],
            w_ref: vec![0.2; n],
        };
        assert_eq!(stop_tail(&s), 0, "moving at the end");
        // from row 14 the robot slows to rest, the commands still asking
        for k in 14..n {
            s.u[k] = 0.5 * 0.3f64.powi((k - 13) as i32);
            s.w[k] = 0.2 * 0.3f64.powi((k - 13) as i32);
        }
        s.u[n - 1] = 0.001;
        s.w[n - 1] = 0.0;
        assert_eq!(stop_tail(&s), n - 13, "rows 13 (the fastest) to the end");
        // at rest under zero commands: a plain ending
        s.u_ref[n - 1] = 0.0;
        s.w_ref[n - 1] = 0.0;
        assert_eq!(stop_tail(&s), 0);
    }

    #[test]
    fn a_command_that_asks_beyond_the_acceleration_limit_binds_and_a_gentle_one_does_not() {
        // eq. (1) with theta = [0.25, 0.25, 0, 1, 0, 1]: u' = (u_ref - u) / 0.25
        let theta = [0.25, 0.25, 0.0, 1.0, 0.0, 1.0];
        let lim = Limits { u_max: 0.75, w_max: 1.745, du_max: 0.3, dw_max: 1.745 };
        let s = Signals {
            t: vec![0.0, 0.1, 0.2, 0.3, 0.4],
            u: vec![0.2, 0.2, 0.2, 0.2, 0.745],
            w: vec![0.0; 5],
            // 0.25: u' = 0.2 (fine); 0.5: u' = 1.2 (beyond 0.3); 0.75: at the velocity limit
            u_ref: vec![0.25, 0.5, 0.25, 0.75, 0.25],
            w_ref: vec![0.0; 5],
        };
        assert_eq!(bound_periods(&s, &lim, &theta, 0, 0.0), vec![false, true, false, true, true]);
        // one period of delay: period i sees the command of i - 1
        assert_eq!(bound_periods(&s, &lim, &theta, 1, 0.0), vec![false, false, true, false, true]);
    }
}
