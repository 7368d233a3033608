//! The other model a log may fit: a velocity servo. Robot firmware (the Pioneer's ARCOS, most
//! AGV drives) closes the wheel-velocity loop itself and brings each velocity to its command
//! along the acceleration limits, after a transport delay; eq. (1), a first-order response
//! with a model-based inertia, does not describe that. Each channel is fitted as
//!
//! ```text
//! v' = clamp((c(t - tau) - v) / T_s, -a_max, a_max)
//! ```
//!
//! with the delay tau on the grid of a tenth of the period, the time constant T_s on a grid
//! from 0.01 to 1 s, and a_max the robot's acceleration limit, by the same output error that
//! picks eq. (1)'s delay (the model driven by the logged commands alone against the measured
//! velocities). When the servo fits far better than eq. (1), identification says so instead of
//! writing an estimate that would mislead the adaptive law.

use shared_types::config::Limits;

use super::Signals;

/// Time constants tried [s].
const TIME_CONSTANTS: [f64; 13] = [0.01, 0.02, 0.05, 0.08, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.7, 1.0];
/// Integration substeps per period.
const SUB: usize = 10;

/// A servo fitted to a log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoFit {
    /// Command-to-motion delay beyond the zero-order hold [s].
    pub delay_s: f64,
    /// Time constant of the u loop [s].
    pub tau_u: f64,
    /// Time constant of the w loop [s].
    pub tau_w: f64,
    /// Normalised output error of each channel (squared error over squared signal).
    pub error_u: f64,
    /// Of the w channel.
    pub error_w: f64,
}

impl ServoFit {
    /// The two channels' output errors summed (as eq. (1)'s output error is).
    pub fn error(&self) -> f64 {
        self.error_u + self.error_w
    }
}

/// Output error of one channel: `v` measured, `c` commanded, delay (m + f) periods.
fn channel_error(v: &[f64], c: &[f64], m: usize, f: f64, tau: f64, a_max: f64, period: f64) -> f64 {
    let h = period / SUB as f64;
    let mut x = v[m + 1];
    let (mut e, mut n) = (0.0, 0.0);
    for i in m + 1..v.len() - 1 {
        for k in 0..SUB {
            let cmd = if (k as f64) < f * SUB as f64 { c[i - m - 1] } else { c[i - m] };
            x += ((cmd - x) / tau).clamp(-a_max, a_max) * h;
        }
        e += (x - v[i + 1]).powi(2);
        n += v[i + 1].powi(2);
    }
    e / n.max(1e-12)
}

/// The best servo for `s` with delays up to `max_delay_s`.
pub fn fit(s: &Signals, period: f64, limits: &Limits, max_delay_s: f64) -> Option<ServoFit> {
    let steps = (max_delay_s / period * 10.0).round() as usize;
    let mut best: Option<ServoFit> = None;
    for k in 0..=steps {
        let (m, f) = (k / 10, (k % 10) as f64 / 10.0);
        if m + 3 >= s.t.len() {
            break;
        }
        let best_of = |v: &[f64], c: &[f64], a: f64| {
            TIME_CONSTANTS
                .iter()
                .map(|&tau| (tau, channel_error(v, c, m, f, tau, a, period)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .expect("time constants")
        };
        let (tau_u, error_u) = best_of(&s.u, &s.u_ref, limits.du_max);
        let (tau_w, error_w) = best_of(&s.w, &s.w_ref, limits.dw_max);
        let fit = ServoFit { delay_s: (m as f64 + f) * period, tau_u, tau_w, error_u, error_w };
        if best.is_none_or(|b| fit.error() < b.error()) {
            best = Some(fit);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_servo_along_the_acceleration_limit_is_fitted_with_its_delay_and_time_constant() {
        let period = 0.1;
        let lim = Limits::default();
        // commands stepping every 2 s; the robot follows 0.3 s late, T_s = 0.1 s, at most 0.3 m/s^2
        let n = 400;
        let c: Vec<f64> = (0..n).map(|k| if (k / 20) % 2 == 0 { 0.4 } else { 0.1 }).collect();
        let cw: Vec<f64> = (0..n).map(|k| if (k / 15) % 2 == 0 { 0.5 } else { -0.5 }).collect();
        let (mut u, mut w) = (vec![0.1; n], vec![0.0; n]);
        let h = period / 100.0;
        for k in 1..n {
            let (mut x, mut y) = (u[k - 1], w[k - 1]);
            for _ in 0..100 {
                let j = (k - 1).saturating_sub(3);
                x += ((c[j] - x) / 0.1).clamp(-0.3, 0.3) * h;
                y += ((cw[j] - y) / 0.1).clamp(-1.745, 1.745) * h;
            }
            u[k] = x;
            w[k] = y;
        }
        let s = Signals { t: (0..n).map(|k| k as f64 * period).collect(), u, w, u_ref: c, w_ref: cw };
        let f = fit(&s, period, &lim, 1.0).unwrap();
        assert!((f.delay_s - 0.3).abs() < 0.011, "{f:?}");
        assert!((f.tau_u - 0.1).abs() < 1e-9 && (f.tau_w - 0.1).abs() < 1e-9, "{f:?}");
        assert!(f.error() < 1e-4, "{f:?}");
    }
}
