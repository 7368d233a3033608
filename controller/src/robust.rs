//! The robust update law (`[controller.adaptation] law = "robust"`): eq. (17) with the measures
//! the adaptive-control literature offers against a robot that eq. (1) does not describe. Each
//! part is switchable in `RobustConfig`:
//!
//! ```text
//! pairing:        (R, v_c) of the step t - D that produced the motion measured now,
//!                 D = delay_s + measurement_delay_s;
//!                 v~ = v_c(t - D) - v(t)             (D = 0: the paper's own v~ and R)
//! anti-windup:    when that step's command was clamped, no update that would drive the
//!                 clamped channel of v_ref = R theta^ further beyond its limit (an update that
//!                 brings it back is let through: a wrong estimate that itself saturates the
//!                 command is still corrected); optionally none while the wheels were at an
//!                 acceleration limit over the last period (Karason & Annaswamy 1994,
//!                 "Adaptive control in the presence of input constraints", IEEE TAC 39(11))
//! decorrelation:  the regressor of the step before the paired one (`decorrelate`), so that
//!                 the measurement noise in R (through s) and in v~ are independent and
//!                 E[R^T v~] carries no noise bias (the errors-in-variables bias of a gradient
//!                 law, Ioannou & Sun 1996, sec. 4.11; the same idea as an instrumental variable,
//!                 Ljung 1999, sec. 7.6)
//! dead zone:      no update while ||v~|| < d_0 (Peterson & Narendra 1982, IEEE TAC 27(6))
//! normalisation:  theta^' = gamma R^T v~ / (1 + mu ||R||^2) - sigma theta^
//!                 (Ioannou & Sun 1996, "Robust Adaptive Control", sec. 4.3)
//! projection:     theta^ kept in a box that holds every robot of the kind ([`bounds`]; or
//!                 around theta^(0) alone) (Ioannou & Sun 1996, sec. 8.5.1; discrete clamp
//!                 after each Euler step); theta^_1, theta^_2 stay > 0
//! ```
//!
//! The paper's law (`sigma`, `gradient`) stays in `adaptive.rs`, exactly as published.
//! Allocation-free: the history is a fixed ring allocated with the controller.

use shared_types::config::{BoundsKind, RobustConfig};

use crate::{Regressor, Vec2, Vec6};

/// Steps remembered for the delay pairing and the predictor (enough for 12.8 s at 10 Hz).
pub const HISTORY: usize = 128;

/// What one control step produced, remembered for the delay pairing and the predictor.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepRecord {
    /// Trajectory time of the step [s].
    pub t: f64,
    /// The regressor the command was built from.
    pub regressor: Regressor,
    /// The kinematic law's v_c of that step.
    pub v_c: Vec2,
    /// The command sent (after the clamp).
    pub command: Vec2,
    /// The command was clamped to a velocity limit.
    pub saturated: bool,
    /// How far the law's command was beyond the limits: v_ref - command (zero unclamped).
    pub excess: Vec2,
}

impl Default for StepRecord {
    fn default() -> Self {
        Self {
            t: f64::NEG_INFINITY,
            regressor: Regressor::zeros(),
            v_c: Vec2::zeros(),
            command: Vec2::zeros(),
            saturated: false,
            excess: Vec2::zeros(),
        }
    }
}

/// A fixed ring of the last [`HISTORY`] steps.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct History {
    #[serde(with = "ring")]
    records: Box<[StepRecord; HISTORY]>,
    next: usize,
    len: usize,
}

/// The ring as a sequence of its records (serde takes arrays of up to 32).
mod ring {
    use super::{StepRecord, HISTORY};
    use serde::de::Error;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(r: &[StepRecord; HISTORY], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(r.iter())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Box<[StepRecord; HISTORY]>, D::Error> {
        let v = Vec::<StepRecord>::deserialize(d)?;
        let n = v.len();
        v.into_boxed_slice().try_into().map_err(|_| D::Error::invalid_length(n, &"the history's 128 records"))
    }
}

impl Default for History {
    fn default() -> Self {
        Self { records: Box::new([StepRecord::default(); HISTORY]), next: 0, len: 0 }
    }
}

impl History {
    /// Remembers `r` as the newest step.
    pub fn push(&mut self, r: StepRecord) {
        self.records[self.next] = r;
        self.next = (self.next + 1) % HISTORY;
        self.len = (self.len + 1).min(HISTORY);
    }

    /// The i-th newest step (0: the newest).
    pub fn back(&self, i: usize) -> Option<&StepRecord> {
        (i < self.len).then(|| &self.records[(self.next + HISTORY - 1 - i) % HISTORY])
    }

    /// The newest step taken at or before time `t` (the oldest one remembered if none is).
    pub fn at(&self, t: f64) -> Option<&StepRecord> {
        let mut found = None;
        for i in 0..self.len {
            let r = self.back(i)?;
            found = Some(r);
            if r.t <= t + 1e-9 {
                break;
            }
        }
        found
    }

    /// The step before the newest one taken at or before `t` (see [`History::at`]).
    pub fn before(&self, t: f64) -> Option<&StepRecord> {
        let mut i = 0;
        while i < self.len {
            if self.back(i)?.t <= t + 1e-9 {
                break;
            }
            i += 1;
        }
        self.back(i + 1)
    }

    /// Steps taken in (from, to), oldest first, as (time, command). Walks only the steps newer
    /// than `from`.
    pub fn commands_between(&self, from: f64, to: f64) -> impl Iterator<Item = (f64, Vec2)> + '_ {
        let newer = (0..self.len).take_while(|&i| self.back(i).is_some_and(|r| r.t > from + 1e-9)).count();
        (0..newer).rev().filter_map(move |i| self.back(i)).filter(move |r| r.t < to - 1e-9).map(|r| (r.t, r.command))
    }
}

/// Box bounds on the estimates.
pub type Bounds = (Vec6, Vec6);

/// The box `[p_i / f, f p_i]` for the positive parameters (1, 2, 4, 6), `p_i +- offset` for
/// theta_3 and theta_5, which are near zero.
fn box_around(p: &Vec6, cfg: &RobustConfig) -> Bounds {
    let mut lo = Vec6::zeros();
    let mut hi = Vec6::zeros();
    for i in 0..6 {
        if i == 2 || i == 4 {
            lo[i] = p[i] - cfg.bound_offset;
            hi[i] = p[i] + cfg.bound_offset;
        } else {
            let a = p[i] / cfg.bound_factor;
            let b = p[i] * cfg.bound_factor;
            lo[i] = a.min(b);
            hi[i] = a.max(b);
        }
    }
    (lo, hi)
}

/// The projection box of `cfg.bounds`. `physical` (the default) is the hull of the boxes
/// around every preset (controller-reference.md section 2: a Khepera III, the P2 and P3-DX
/// robots, two wheelchairs) and around theta^(0). With f = 3 it spans theta_1 in
/// [0.0076, 1.60] s, theta_2 in [0.0063, 0.83] s, theta_4 in [0.32, 3.01], theta_6 in
/// [0.33, 3.23]: a P3-DX with 23 kg aboard (theta_1 0.63, theta_2 0.48) is inside, and so
/// is the truth when theta^(0) is another robot's preset or 3x off, the two cases a box around
/// theta^(0) alone gets wrong (the robustness benchmark's `preset` and `estimate-3x` rows).
pub fn bounds(theta0: &Vec6, cfg: &RobustConfig) -> Bounds {
    let (mut lo, mut hi) = box_around(theta0, cfg);
    if cfg.bounds == BoundsKind::Physical {
        for p in shared_types::params::PRESETS {
            let (l, h) = box_around(&Vec6::from(p.theta.0), cfg);
            lo = lo.inf(&l);
            hi = hi.sup(&h);
        }
    }
    (lo, hi)
}

/// The robust law's per-step decision and gradient.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct RobustLaw {
    cfg: RobustConfig,
}

/// What the robust law decided for one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Update {
    /// theta^' = this: `rate` of the normalised R^T v~ of the paired step.
    Rate(Vec6),
    /// No update this step (anti-windup or dead zone).
    Frozen,
}

impl RobustLaw {
    /// From the configuration.
    pub fn new(cfg: RobustConfig) -> Self {
        Self { cfg }
    }

    /// The configuration.
    pub fn config(&self) -> &RobustConfig {
        &self.cfg
    }

    /// From a command sent to the motion it shows in a measurement: D = command delay +
    /// measurement delay [s].
    pub fn total_delay_s(&self) -> f64 {
        self.cfg.delay_s + self.cfg.measurement_delay_s
    }

    /// The update for the motion `v` measured at time `t`, given the steps so far (the current
    /// step already pushed); `rate` turns the normalised gradient R^T v~ into theta^' (eq. 17:
    /// gamma g - sigma theta^).
    /// `delay` is the pairing's D [s] (the configured [`RobustLaw::total_delay_s`], or the online
    /// estimate).
    pub fn update(&self, t: f64, v: Vec2, history: &History, delay: f64, rate: impl Fn(&Vec6) -> Vec6) -> Update {
        let Some(paired) = history.at(t - delay) else { return Update::Frozen };
        let v_tilde = paired.v_c - v;
        if v_tilde.norm() < self.cfg.dead_zone {
            return Update::Frozen;
        }
        // decorrelated: the regressor of the step before, whose measurement noise is independent
        // of this v~'s (the same step's s holds tanh(k v~) and so the same noise: R^T v~ then
        // has a bias of about k var(v) that grows theta^_1 and theta^_2 without bound)
        let regressor = match self.cfg.decorrelate {
            true => match history.before(t - delay) {
                Some(b) => &b.regressor,
                None => return Update::Frozen,
            },
            false => &paired.regressor,
        };
        let norm = 1.0 + self.cfg.normalization * regressor.norm_squared();
        let r = rate(&(regressor.transpose() * v_tilde / norm));
        if self.cfg.anti_windup && paired.saturated {
            // d/dt v_ref of the paired step under this update, against its excess
            let drift = paired.regressor * r;
            let deeper = |j: usize| paired.excess[j] != 0.0 && drift[j] * paired.excess[j] > 0.0;
            if !paired.excess.iter().all(|e| e.is_finite()) || deeper(0) || deeper(1) {
                return Update::Frozen;
            }
        }
        Update::Rate(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inside(theta: &Vec6, b: &Bounds) -> bool {
        (0..6).all(|i| theta[i] >= b.0[i] && theta[i] <= b.1[i])
    }

    /// The box around theta^(0) alone (`bounds = "estimate"`).
    fn default_bounds(theta0: &Vec6, cfg: &RobustConfig) -> Bounds {
        bounds(theta0, &RobustConfig { bounds: BoundsKind::Estimate, ..*cfg })
    }

    fn record(t: f64, saturated: bool) -> StepRecord {
        let excess = if saturated { Vec2::new(1.0, 0.0) } else { Vec2::zeros() };
        StepRecord {
            t,
            regressor: Regressor::repeat(t),
            v_c: Vec2::new(t, 0.0),
            command: Vec2::new(t, t),
            saturated,
            excess,
        }
    }

    fn plain(g: &Vec6) -> Vec6 {
        *g
    }

    #[test]
    fn history_finds_the_step_that_produced_the_motion() {
        let mut h = History::default();
        for k in 0..200 {
            h.push(record(k as f64 * 0.1, false));
        }
        assert_eq!(h.at(19.9).unwrap().t, 19.900000000000002);
        assert!((h.at(19.7).unwrap().t - 19.7).abs() < 1e-9);
        assert!((h.at(19.75).unwrap().t - 19.7).abs() < 1e-9);
        // older than remembered: the oldest kept
        assert!((h.at(0.0).unwrap().t - 7.2).abs() < 1e-9);
        let c: Vec<f64> = h.commands_between(19.6, 19.9).map(|(t, _)| t).collect();
        assert_eq!(c.len(), 2);
        assert!((c[0] - 19.7).abs() < 1e-9 && (c[1] - 19.8).abs() < 1e-9);
    }

    #[test]
    fn a_saturated_paired_step_freezes_only_updates_that_deepen_it_and_the_dead_zone_holds() {
        let law =
            RobustLaw::new(RobustConfig { delay_s: 0.2, dead_zone: 0.05, decorrelate: false, ..Default::default() });
        let mut h = History::default();
        h.push(record(1.0, true));
        h.push(record(1.1, false));
        h.push(record(1.2, false));
        // v~ = (1.0, 0) - 0 > 0: the update raises u_ref, already beyond its limit
        assert_eq!(law.update(1.2, Vec2::zeros(), &h, 0.2, plain), Update::Frozen, "deeper into saturation");
        // v measured faster than v_c: the update lowers u_ref, back toward the limit
        assert!(matches!(law.update(1.2, Vec2::new(2.0, 0.0), &h, 0.2, plain), Update::Rate(_)), "back out of it");
        h.push(record(1.3, false));
        // paired with 1.1: v_c = (1.1, 0); v = (1.08, 0) lies in the dead zone
        assert_eq!(law.update(1.3, Vec2::new(1.08, 0.0), &h, 0.2, plain), Update::Frozen);
        assert!(matches!(law.update(1.3, Vec2::new(1.0, 0.0), &h, 0.2, plain), Update::Rate(_)));
    }

    #[test]
    fn decorrelation_pairs_v_tilde_with_the_regressor_of_the_step_before() {
        let law = RobustLaw::new(RobustConfig::default());
        assert!(law.config().decorrelate, "on by default");
        let mut h = History::default();
        h.push(record(1.0, false));
        assert_eq!(law.update(1.0, Vec2::zeros(), &h, 0.0, plain), Update::Frozen, "no step before the first");
        h.push(record(1.1, false));
        // v~ from the step at 1.1 (v_c = (1.1, 0)), the regressor of 1.0 (all ones)
        let Update::Rate(g) = law.update(1.1, Vec2::zeros(), &h, 0.0, plain) else { panic!("updates") };
        assert!((g - Regressor::repeat(1.0).transpose() * Vec2::new(1.1, 0.0)).norm() < 1e-12, "{g}");
        assert_eq!(h.before(1.1).unwrap().t, 1.0);
        assert!(h.before(1.0).is_none());
    }

    /// The bias decorrelation removes: with white noise n on the measured u, the same step's
    /// s_u = lu tanh(ku/lu v~_u) holds -n too, so E[s_u v~_u] >= ku var(n) even on the
    /// reference; the previous step's s_u is independent of this step's n.
    #[test]
    fn with_noise_the_same_steps_regressor_is_biased_and_the_previous_ones_is_not() {
        // uniform white noise of standard deviation sd (xorshift64)
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        let mut uniform = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        let (ku, lu, sd) = (4.0f64, 1.0f64, 0.014f64);
        let n: Vec<f64> = (0..200_000).map(|_| sd * (uniform() * 2.0 - 1.0) * 3f64.sqrt()).collect();
        let v_tilde: Vec<f64> = n.iter().map(|x| -x).collect();
        let s: Vec<f64> = v_tilde.iter().map(|v| lu * (ku / lu * v).tanh()).collect();
        let same = (0..n.len()).map(|k| s[k] * v_tilde[k]).sum::<f64>() / n.len() as f64;
        let before = (1..n.len()).map(|k| s[k - 1] * v_tilde[k]).sum::<f64>() / (n.len() - 1) as f64;
        assert!(same > 0.9 * ku * sd * sd, "same step: {same}");
        assert!(before.abs() < 0.05 * ku * sd * sd, "step before: {before}");
    }

    #[test]
    fn normalisation_divides_by_one_plus_mu_r_squared() {
        let mut h = History::default();
        h.push(record(1.0, false));
        let cfg = RobustConfig { decorrelate: false, ..Default::default() };
        let unnormalised = RobustLaw::new(cfg).update(1.0, Vec2::zeros(), &h, 0.0, plain);
        let norm =
            RobustLaw::new(RobustConfig { normalization: 2.0, ..cfg }).update(1.0, Vec2::zeros(), &h, 0.0, plain);
        let (Update::Rate(a), Update::Rate(b)) = (unnormalised, norm) else { panic!("both update") };
        let factor = 1.0 + 2.0 * 12.0;
        assert!((a / factor - b).norm() < 1e-12);
    }

    #[test]
    fn default_bounds_keep_theta_1_and_2_positive() {
        let th0 = Vec6::new(0.17, 0.17, -0.0003, 0.66, 0.0018, 0.72);
        let (lo, hi) = default_bounds(&th0, &RobustConfig::default());
        assert!(lo[0] > 0.0 && lo[1] > 0.0 && (hi[0] - 0.51).abs() < 1e-12);
        assert!((lo[2] + 0.1003).abs() < 1e-12 && (hi[4] - 0.1018).abs() < 1e-12);
    }

    #[test]
    fn the_physical_box_holds_every_preset_from_any_other_presets_start() {
        let cfg = RobustConfig::default();
        for start in shared_types::params::PRESETS {
            let b = bounds(&Vec6::from(start.theta.0), &cfg);
            assert!(b.0[0] > 0.0 && b.0[1] > 0.0 && b.0[3] > 0.0 && b.0[5] > 0.0, "theta_1,2,4,6 stay positive");
            for truth in shared_types::params::PRESETS {
                assert!(inside(&Vec6::from(truth.theta.0), &b), "{} from {}", truth.name, start.name);
            }
        }
        // 3x the truth, and a P3-DX with 23 kg aboard (the `load` row's theta)
        let p3 = Vec6::from(shared_types::params::preset("p3dx-laser").unwrap().theta.0);
        let b = bounds(&(p3 * 3.0), &cfg);
        assert!(inside(&p3, &b) && inside(&Vec6::new(0.63, 0.48, 0.0, 1.0, 0.0, 1.08), &b));
        // the estimate's own box shuts the truth out of it from a wheelchair's start
        let w = Vec6::from(shared_types::params::preset("wheelchair-55").unwrap().theta.0);
        assert!(!inside(&p3, &default_bounds(&w, &cfg)) && inside(&p3, &bounds(&w, &cfg)));
    }
}
