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
//! Allocation-free: fixed arrays, one per sum with a lane per regression, so that the twelve
//! regressions are updated and scored together in vector registers, bit for bit as one at a
//! time (callgrind, `Controller::step` of the robust law as `deploy` ships it: 2919 -> 2660
//! instructions a step, the estimator's update 736 -> 525).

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

/// Regressions: one lane per lag k and channel ch (u: 0, w: 1), lane 2k + ch.
const LANES: usize = 2 * LAGS;

/// The weighted sums of every regression, one array per sum (c c, c v, v v, a c, a v, a a) and
/// a lane per regression, so that a period's update and the residuals run lane by lane in
/// vector registers (the same IEEE operations in the same order as one lane at a time: the
/// estimate is bit for bit what a scalar loop gives). Serialized as the 6 x 2 regressions of
/// six sums each, as snapshots of format 4 hold them.
#[derive(Debug, Clone, Default)]
struct Sums {
    cc: [f64; LANES],
    cv: [f64; LANES],
    vv: [f64; LANES],
    ac: [f64; LANES],
    av: [f64; LANES],
    aa: [f64; LANES],
}

/// One regression's six sums, in the serialized order.
type Regression = [f64; 6];

impl Sums {
    fn regressions(&self) -> [[Regression; 2]; LAGS] {
        std::array::from_fn(|k| {
            std::array::from_fn(|ch| {
                let j = 2 * k + ch;
                [self.cc[j], self.cv[j], self.vv[j], self.ac[j], self.av[j], self.aa[j]]
            })
        })
    }

    fn from_regressions(r: &[[Regression; 2]; LAGS]) -> Sums {
        let lane = |e: usize| -> [f64; LANES] { std::array::from_fn(|j| r[j / 2][j % 2][e]) };
        Sums { cc: lane(0), cv: lane(1), vv: lane(2), ac: lane(3), av: lane(4), aa: lane(5) }
    }

    /// One period on the first `lanes` lanes: each sum forgotten by [`FORGETTING`], then the
    /// period's products added (`c`, `x`, `a`: the command, the velocity at the period's start
    /// and its change, per lane).
    fn take(&mut self, lanes: usize, c: &[f64; LANES], x: &[f64; LANES], a: &[f64; LANES]) {
        let f = FORGETTING;
        for j in 0..lanes.min(LANES) {
            let (c, x, a) = (c[j], x[j], a[j]);
            self.cc[j] = self.cc[j] * f + c * c;
            self.cv[j] = self.cv[j] * f + c * x;
            self.vv[j] = self.vv[j] * f + x * x;
            self.ac[j] = self.ac[j] * f + a * c;
            self.av[j] = self.av[j] * f + a * x;
            self.aa[j] = self.aa[j] * f + a * a;
        }
    }

    /// The normalised residual of a ~ alpha c - beta v in each lane (1 when nothing is known):
    /// a^T X (X^T X)^-1 X^T a with X = [c, -v] (the sign of beta does not change the fit).
    /// Branch-free, so that the lanes go together: a lane's degenerate case is selected after
    /// the arithmetic, whose result it then ignores.
    fn residuals(&self) -> [f64; LANES] {
        let mut r = [0.0; LANES];
        for (j, r) in r.iter_mut().enumerate() {
            let (cc, cv, vv, ac, av, aa) = (self.cc[j], self.cv[j], self.vv[j], self.ac[j], self.av[j], self.aa[j]);
            let det = cc * vv - cv * cv;
            let explained = (ac * (vv * ac - cv * av) + av * (cc * av - cv * ac)) / det;
            let fit = ((aa - explained) / aa).clamp(0.0, 1.0);
            let unknown = (det <= 1e-12 * (cc * vv).max(1e-300)) | (aa <= 0.0);
            *r = if unknown { 1.0 } else { fit };
        }
        r
    }
}

impl serde::Serialize for Sums {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.regressions().serialize(s)
    }
}

impl<'de> serde::Deserialize<'de> for Sums {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Sums, D::Error> {
        <[[Regression; 2]; LAGS]>::deserialize(d).map(|r| Sums::from_regressions(&r))
    }
}

/// The estimator.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct DelayEstimator {
    /// Per lag, per channel (u, w).
    sums: Sums,
    /// The lag in force [periods].
    lag: usize,
    /// Periods taken.
    seen: u64,
    /// Mean control period [s] (exponentially weighted).
    period: f64,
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
        // lag k pairs the change with the command of step back(1 + k), when there is one
        let (mut c, mut x, mut da) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
        let mut lanes = 0;
        for k in 0..LAGS {
            let Some(step) = history.back(1 + k) else { break };
            for ch in 0..2 {
                (c[lanes], x[lanes], da[lanes]) = (step.command[ch], prev[ch], a[ch]);
                lanes += 1;
            }
        }
        self.sums.take(lanes, &c, &x, &da);
        self.seen += 1;
        if self.seen < WARMUP {
            return;
        }
        let r = self.sums.residuals();
        let score: [f64; LAGS] = std::array::from_fn(|k| r[2 * k] + r[2 * k + 1]);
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

    /// The estimator as it was written one regression at a time (before the lanes): the
    /// reference the lanes must match bit for bit.
    #[derive(Default)]
    struct Scalar {
        sums: [[Regression; 2]; LAGS],
        lag: usize,
        seen: u64,
        period: f64,
    }

    fn residual(s: &Regression) -> f64 {
        let [cc, cv, vv, ac, av, aa] = *s;
        let det = cc * vv - cv * cv;
        if det <= 1e-12 * (cc * vv).max(1e-300) || aa <= 0.0 {
            return 1.0;
        }
        let explained = (ac * (vv * ac - cv * av) + av * (cc * av - cv * ac)) / det;
        ((aa - explained) / aa).clamp(0.0, 1.0)
    }

    impl Scalar {
        fn update(&mut self, v: Vec2, prev: Vec2, dt: f64, history: &History) {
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
    }

    fn bits(r: &[[Regression; 2]; LAGS]) -> Vec<u64> {
        r.iter().flatten().flatten().map(|v| v.to_bits()).collect()
    }

    proptest::proptest! {
        /// Any run of commands and velocities (zeros, constants that leave a regression
        /// degenerate, a velocity held, jumps, a period that is not finite): the lanes keep the
        /// same sums and residuals, bit for bit, and choose the same lag at every period as
        /// one regression at a time.
        #[test]
        fn the_lanes_are_the_scalar_estimator_bit_for_bit(
            periods in proptest::collection::vec(
                (proptest::prop_oneof![-1.5..1.5, proptest::strategy::Just(0.0), proptest::strategy::Just(0.3)],
                 proptest::prop_oneof![-2.0..2.0, proptest::strategy::Just(0.0)],
                 -1.5f64..1.5, -2.0f64..2.0,
                 proptest::prop_oneof![9 => proptest::strategy::Just(0.1), 1 => proptest::strategy::Just(f64::NAN), 1 => 0.0..0.3]),
                1..400),
            // the robot's velocity held (the same every period: no change to fit)
            still in proptest::prop_oneof![proptest::strategy::Just(false), proptest::strategy::Just(true)],
        ) {
            let (mut lanes, mut scalar, mut h) = (DelayEstimator::default(), Scalar::default(), History::default());
            let held = Vec2::new(0.2, -0.1);
            let mut prev = if still { held } else { Vec2::zeros() };
            for (n, &(cu, cw, vu, vw, dt)) in periods.iter().enumerate() {
                h.push(StepRecord { t: n as f64 * 0.1, command: Vec2::new(cu, cw), ..Default::default() });
                let v = if still { held } else { Vec2::new(vu, vw) };
                lanes.update(v, prev, dt, &h);
                scalar.update(v, prev, dt, &h);
                proptest::prop_assert_eq!(bits(&lanes.sums.regressions()), bits(&scalar.sums), "sums at period {}", n);
                let r = lanes.sums.residuals();
                let want: Vec<u64> = scalar.sums.iter().flatten().map(|s| residual(s).to_bits()).collect();
                proptest::prop_assert_eq!(r.map(f64::to_bits).to_vec(), want, "residuals at period {}", n);
                proptest::prop_assert_eq!(lanes.lag, scalar.lag, "lag at period {}", n);
                proptest::prop_assert_eq!(lanes.period.to_bits(), scalar.period.to_bits());
                prev = v;
            }
        }
    }

    /// Snapshots (format 4) hold the sums as the 6 x 2 regressions of six sums each: the lanes
    /// serialize to those bytes and read them back.
    #[test]
    fn the_sums_serialize_as_the_regressions_they_hold() {
        let mut e = DelayEstimator::default();
        let mut h = History::default();
        for n in 0..150 {
            let t = n as f64 * 0.1;
            h.push(StepRecord { t, command: Vec2::new(0.3 * t.sin(), 0.5 * t.cos()), ..Default::default() });
            e.update(Vec2::new(0.2 * t.sin(), 0.1), Vec2::new(0.2 * (t - 0.1).sin(), 0.1), 0.1, &h);
        }
        let regressions = e.sums.regressions();
        let bytes = postcard::to_allocvec(&e.sums).unwrap();
        assert_eq!(bytes, postcard::to_allocvec(&regressions).unwrap());
        assert_eq!(regressions[2][1][3], e.sums.ac[5], "lag 2, channel w, sum a c");
        let back: Sums = postcard::from_bytes(&bytes).unwrap();
        assert_eq!(bits(&back.regressions()), bits(&regressions));
    }

    #[test]
    fn before_warmup_the_delay_is_zero() {
        let e = DelayEstimator::default();
        assert_eq!(e.delay_s(), 0.0);
    }
}
