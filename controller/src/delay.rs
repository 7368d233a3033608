//! The command-to-motion delay, estimated online (`robust.estimate_delay`, used when neither
//! `delay_s` nor `measurement_delay_s` is set), so that nobody has to hand-tune it.
//!
//! Over each control period the measured change of velocity a = v_n - v_(n-1) is regressed, per
//! channel and for each candidate lag k of whole periods, on the command sent k periods before
//! the one that would act at once and on the velocity at the period's start:
//!
//! ```text
//! a ~ alpha c_(n-1-k) - beta v_(n-1)        (eq. (1)'s velocity rows with theta_3 = theta_5 = 0,
//!                                            discretised; a first-order servo has the same form)
//! ```
//!
//! by exponentially weighted least squares (forgetting factor [`FORGETTING`], about 20 s at
//! 10 Hz). The lag whose normalised residual, summed over u and w, is smallest is the delay, in
//! a recursive form of the output-error search `identify` makes offline (Ljung 1999, sec. 11.2,
//! recursive least squares with forgetting). A new lag is taken only when its residual is below
//! [`SWITCH`] of the current one's, after [`WARMUP`] periods. A command delay and a measurement
//! delay look the same from here: the estimate is their sum, and it is used as a command delay.
//!
//! On the robustness benchmark's logs it finds 0 periods on `model`, `load`, `circle` and
//! `noise-3x`, 1 on `delay-1`, 2 on `delay-2`, `servo` (0.2 s, mm/deg) and `mdelay`.
//! Allocation-free: fixed arrays.

use crate::robust::History;
use crate::Vec2;

/// Lags tried: 0 to `LAGS - 1` whole periods.
pub const LAGS: usize = 6;
/// Exponential forgetting of the sums per period.
pub const FORGETTING: f64 = 0.995;
/// A new lag is taken when its residual is below this fraction of the current lag's.
pub const SWITCH: f64 = 0.8;
/// Periods before the estimate is used.
pub const WARMUP: u64 = 100;

/// Weighted sums of one regression: c c, c v, v v, a c, a v, a a.
type Sums = [f64; 6];

/// The estimator.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct DelayEstimator {
    /// Per lag, per channel (u, w).
    sums: [[Sums; 2]; LAGS],
    /// The lag in force [periods].
    lag: usize,
    /// Periods taken.
    seen: u64,
    /// Mean control period [s] (exponentially weighted).
    period: f64,
}

/// The normalised residual of a ~ alpha c - beta v from its sums (1 when nothing is known).
fn residual(s: &Sums) -> f64 {
    let [cc, cv, vv, ac, av, aa] = *s;
    let det = cc * vv - cv * cv;
    if det <= 1e-12 * (cc * vv).max(1e-300) || aa <= 0.0 {
        return 1.0;
    }
    // a^T X (X^T X)^-1 X^T a, X = [c, -v] (the sign of beta does not change the fit)
    let explained = (ac * (vv * ac - cv * av) + av * (cc * av - cv * ac)) / det;
    ((aa - explained) / aa).clamp(0.0, 1.0)
}

impl DelayEstimator {
    /// Takes one period: the velocity `v` measured now, `prev` measured one step before, `dt`
    /// between them, and the steps so far (the current step already pushed: `back(1)` is the
    /// command that acted over the period if there is no delay).
    pub fn update(&mut self, v: Vec2, prev: Vec2, dt: f64, history: &History) {
        if !(dt > 0.0 && dt.is_finite()) {
            return;
        }
        self.period = if self.seen == 0 { dt } else { 0.98 * self.period + 0.02 * dt };
        let a = v - prev;
        for k in 0..LAGS {
            let Some(step) = history.back(1 + k) else { break };
            for ch in 0..2 {
                let (c, x, a) = (step.command[ch], prev[ch], a[ch]);
                let s = &mut self.sums[k][ch];
                for e in s.iter_mut() {
                    *e *= FORGETTING;
                }
                let add = [c * c, c * x, x * x, a * c, a * x, a * a];
                for (e, d) in s.iter_mut().zip(add) {
                    *e += d;
                }
            }
        }
        self.seen += 1;
        if self.seen < WARMUP {
            return;
        }
        let mut score = [0.0; LAGS];
        for (k, sc) in score.iter_mut().enumerate() {
            *sc = residual(&self.sums[k][0]) + residual(&self.sums[k][1]);
        }
        let best = (0..LAGS).fold(0, |b, k| if score[k] < score[b] { k } else { b });
        if best != self.lag && score[best] < SWITCH * score[self.lag] {
            self.lag = best;
        }
    }

    /// The delay in force [s]: 0 until [`WARMUP`] periods were taken.
    pub fn delay_s(&self) -> f64 {
        if self.seen < WARMUP {
            0.0
        } else {
            self.lag as f64 * self.period
        }
    }

    /// The lag in force [periods].
    pub fn lag(&self) -> usize {
        self.lag
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robust::StepRecord;

    /// A first-order servo (time constant 0.26 s) behind `delay` periods, driven by slowly
    /// varying commands; the estimator's lag after 400 periods.
    fn lag_found(delay: usize) -> usize {
        let (dt, tau) = (0.1, 0.26);
        let mut h = History::default();
        let mut e = DelayEstimator::default();
        let mut v = Vec2::zeros();
        let mut sent: Vec<Vec2> = vec![];
        for n in 0..400 {
            let t = n as f64 * dt;
            let c = Vec2::new(0.3 + 0.2 * (0.3 * t).sin() + 0.05 * (1.7 * t).sin(), 0.5 * (0.25 * t).cos());
            // the velocity now, after the command of `delay` periods ago acted over the period
            let acting = if sent.len() > delay { sent[sent.len() - 1 - delay] } else { Vec2::zeros() };
            let prev = v;
            v += (acting - v) * (1.0 - (-dt / tau).exp());
            sent.push(c);
            h.push(StepRecord { t, command: c, ..Default::default() });
            if n > 0 {
                e.update(v, prev, dt, &h);
            }
        }
        e.lag()
    }

    #[test]
    fn the_lag_of_a_delayed_servo_is_found() {
        for delay in 0..4 {
            assert_eq!(lag_found(delay), delay, "a servo behind {delay} periods");
        }
    }

    #[test]
    fn before_warmup_the_delay_is_zero() {
        let e = DelayEstimator::default();
        assert_eq!(e.delay_s(), 0.0);
    }
}
