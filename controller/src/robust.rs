//! The robust update law (`[controller.adaptation] law = "robust"`): eq. (17) with the measures
//! the adaptive-control literature offers against a robot that eq. (1) does not describe. Each
//! part is switchable in `RobustConfig`:
//!
//! ```text
//! pairing:        (R, v_c) of the step t - D that produced the motion measured now, D = delay_s;
//!                 v~ = v_c(t - D) - v(t)             (D = 0: the paper's own v~ and R)
//! anti-windup:    no update when that step's command was clamped, or when the wheels were
//!                 at an acceleration limit over the last period (measured) (Karason &
//!                 Annaswamy 1994, "Adaptive control in the presence of input constraints",
//!                 IEEE TAC 39(11))
//! dead zone:      no update while ||v~|| < d_0 (Peterson & Narendra 1982, IEEE TAC 27(6))
//! normalisation:  theta^' = gamma R^T v~ / (1 + mu ||R||^2) - sigma theta^
//!                 (Ioannou & Sun 1996, "Robust Adaptive Control", sec. 4.3)
//! projection:     theta^ kept in a box around theta^(0) (Ioannou & Sun 1996, sec. 8.5.1;
//!                 discrete clamp after each Euler step); theta^_1, theta^_2 stay > 0
//! ```
//!
//! The paper's law (`sigma`, `gradient`) stays in `adaptive.rs`, exactly as published.
//! Allocation-free: the history is a fixed ring allocated with the controller.

use shared_types::config::RobustConfig;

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
}

impl Default for StepRecord {
    fn default() -> Self {
        Self {
            t: f64::NEG_INFINITY,
            regressor: Regressor::zeros(),
            v_c: Vec2::zeros(),
            command: Vec2::zeros(),
            saturated: false,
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

    /// Steps taken in (from, to), oldest first, as (time, command). Walks only the steps newer
    /// than `from`.
    pub fn commands_between(&self, from: f64, to: f64) -> impl Iterator<Item = (f64, Vec2)> + '_ {
        let newer = (0..self.len).take_while(|&i| self.back(i).is_some_and(|r| r.t > from + 1e-9)).count();
        (0..newer).rev().filter_map(move |i| self.back(i)).filter(move |r| r.t < to - 1e-9).map(|r| (r.t, r.command))
    }
}

/// Box bounds on the estimates.
pub type Bounds = (Vec6, Vec6);

/// The default box around theta^(0): [theta^_i/f, f theta^_i] for the positive parameters
/// (1, 2, 4, 6), theta^_i +- offset for theta_3 and theta_5, which are near zero.
pub fn default_bounds(theta0: &Vec6, cfg: &RobustConfig) -> Bounds {
    let mut lo = Vec6::zeros();
    let mut hi = Vec6::zeros();
    for i in 0..6 {
        if i == 2 || i == 4 {
            lo[i] = theta0[i] - cfg.bound_offset;
            hi[i] = theta0[i] + cfg.bound_offset;
        } else {
            let a = theta0[i] / cfg.bound_factor;
            let b = theta0[i] * cfg.bound_factor;
            lo[i] = a.min(b);
            hi[i] = a.max(b);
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
    /// theta^' = gamma (this) - sigma theta^: the normalised R^T v~ of the paired step.
    Gradient(Vec6),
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

    /// The update for the motion `v` measured at time `t`, given the steps so far (the current
    /// step already pushed).
    pub fn update(&self, t: f64, v: Vec2, history: &History) -> Update {
        let Some(paired) = history.at(t - self.cfg.delay_s) else { return Update::Frozen };
        if self.cfg.anti_windup && paired.saturated {
            return Update::Frozen;
        }
        let v_tilde = paired.v_c - v;
        if v_tilde.norm() < self.cfg.dead_zone {
            return Update::Frozen;
        }
        let norm = 1.0 + self.cfg.normalization * paired.regressor.norm_squared();
        Update::Gradient(paired.regressor.transpose() * v_tilde / norm)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(t: f64, saturated: bool) -> StepRecord {
        StepRecord { t, regressor: Regressor::repeat(t), v_c: Vec2::new(t, 0.0), command: Vec2::new(t, t), saturated }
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
    fn a_saturated_paired_step_freezes_and_the_dead_zone_holds() {
        let law = RobustLaw::new(RobustConfig { delay_s: 0.2, dead_zone: 0.05, ..Default::default() });
        let mut h = History::default();
        h.push(record(1.0, true));
        h.push(record(1.1, false));
        h.push(record(1.2, false));
        assert_eq!(law.update(1.2, Vec2::zeros(), &h), Update::Frozen, "the step at 1.0 was saturated");
        h.push(record(1.3, false));
        // paired with 1.1: v_c = (1.1, 0); v = (1.08, 0) lies in the dead zone
        assert_eq!(law.update(1.3, Vec2::new(1.08, 0.0), &h), Update::Frozen);
        assert!(matches!(law.update(1.3, Vec2::new(1.0, 0.0), &h), Update::Gradient(_)));
    }

    #[test]
    fn normalisation_divides_by_one_plus_mu_r_squared() {
        let mut h = History::default();
        h.push(record(1.0, false));
        let plain = RobustLaw::new(RobustConfig::default()).update(1.0, Vec2::zeros(), &h);
        let norm =
            RobustLaw::new(RobustConfig { normalization: 2.0, ..Default::default() }).update(1.0, Vec2::zeros(), &h);
        let (Update::Gradient(a), Update::Gradient(b)) = (plain, norm) else { panic!("both update") };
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
}
