//! The adaptation's health, watched at run time: an estimate theta^ outside the physical range
//! (the box over every known robot, `robust::bounds` with the default factor), or more than
//! [`MAX_SATURATED`] of the recent commands clamped to a limit. Either means the law is not
//! tracking the robot it was built for, and the paper's law winds up that way on a delayed or
//! servo robot (theta^_2 to 23.5 and rising, 44% of commands clamped, through the bridge against
//! a Pioneer simulator, with nothing said). Each finding is reported once when it starts, with
//! its likely cause and remedy, and stays in the summaries while it lasts. No allocation per
//! step: the window of recent steps is a fixed ring.

use shared_types::config::{ControllerConfig, RobustConfig, UpdateLaw};
use shared_types::messages::{TELEMETRY_IDLE, TELEMETRY_SATURATED, TELEMETRY_TELEOP};
use shared_types::Telemetry;

use crate::robust::{bounds, Bounds};
use crate::Vec6;

/// The recent steps the saturation share is taken over (30 s at 10 Hz).
pub const WINDOW: usize = 300;
/// A share of clamped commands above this is a finding.
pub const MAX_SATURATED: f64 = 0.2;
/// Steps before the saturation share counts.
const MIN_STEPS: usize = 50;

/// What is wrong.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Finding {
    /// theta^_(index + 1) left the physical range.
    OutOfRange {
        /// 0-based parameter index.
        index: usize,
        /// Its value.
        value: f64,
        /// The range.
        lo: f64,
        /// The range's top.
        hi: f64,
    },
    /// This share of the recent commands was clamped.
    Saturating(f64),
}

impl Finding {
    /// The finding, its likely cause and the remedy, for the law in force.
    pub fn explain(&self, law: UpdateLaw) -> String {
        let cause = match law {
            UpdateLaw::Robust => {
                "the robot is likely not what eq. (1) and the configured delay describe: check delay_s (identify a log), \
                 or use predictor = \"servo\" for a velocity servo"
            }
            _ => {
                "the paper's law is likely winding up on a robot that eq. (1) does not describe (a command delay, a \
                 velocity servo): use law = \"robust\" with delay_s from `identify`"
            }
        };
        match *self {
            Finding::OutOfRange { index, value, lo, hi } => {
                format!("theta^_{} = {value:.4} left the physical range [{lo:.4}, {hi:.4}]: {cause}", index + 1)
            }
            Finding::Saturating(share) => format!(
                "{:.0}% of the last commands were clamped to the velocity limits: the reference may ask more than \
                 the robot can (slow it down), or {cause}",
                100.0 * share
            ),
        }
    }
}

/// The watch.
#[derive(Debug, Clone)]
pub struct Health {
    range: Bounds,
    law: UpdateLaw,
    recent: Box<[bool; WINDOW]>,
    next: usize,
    len: usize,
    clamped: usize,
    out_of_range: Option<Finding>,
    saturating: Option<Finding>,
}

impl Health {
    /// For a controller of `cfg` starting from `theta0`.
    pub fn new(cfg: &ControllerConfig, theta0: &Vec6) -> Self {
        Health {
            range: bounds(theta0, &RobustConfig::default()),
            law: cfg.adaptation.law,
            recent: Box::new([false; WINDOW]),
            next: 0,
            len: 0,
            clamped: 0,
            out_of_range: None,
            saturating: None,
        }
    }

    /// Takes one step's telemetry; returns the findings that start with it.
    pub fn observe(&mut self, t: &Telemetry) -> [Option<Finding>; 2] {
        if t.flags & (TELEMETRY_IDLE | TELEMETRY_TELEOP) != 0 {
            return [None, None];
        }
        let sat = t.flags & TELEMETRY_SATURATED != 0;
        if self.len == WINDOW {
            self.clamped -= self.recent[self.next] as usize;
        }
        self.recent[self.next] = sat;
        self.clamped += sat as usize;
        self.next = (self.next + 1) % WINDOW;
        self.len = (self.len + 1).min(WINDOW);
        let share = self.clamped as f64 / self.len as f64;
        // with hysteresis: a finding in force ends below three quarters of the threshold
        let threshold = if self.saturating.is_some() { 0.75 * MAX_SATURATED } else { MAX_SATURATED };
        let saturating = (self.len >= MIN_STEPS && share > threshold).then_some(Finding::Saturating(share));
        let (lo, hi) = &self.range;
        let out = (0..6)
            .find(|&i| !(t.theta_hat[i] >= lo[i] && t.theta_hat[i] <= hi[i]))
            .map(|i| Finding::OutOfRange { index: i, value: t.theta_hat[i], lo: lo[i], hi: hi[i] });
        let starts = [out.filter(|_| self.out_of_range.is_none()), saturating.filter(|_| self.saturating.is_none())];
        self.out_of_range = out;
        self.saturating = saturating;
        starts
    }

    /// The findings in force, explained (for the summaries); None when all is well.
    pub fn verdict(&self) -> Option<String> {
        let parts: Vec<String> =
            [self.out_of_range, self.saturating].iter().flatten().map(|f| f.explain(self.law)).collect();
        (!parts.is_empty()).then(|| parts.join("; "))
    }

    /// The law the findings are explained for.
    pub fn law(&self) -> UpdateLaw {
        self.law
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tel(theta2: f64, saturated: bool) -> Telemetry {
        Telemetry {
            theta_hat: [0.26, theta2, 0.0, 1.0, 0.0, 1.07],
            flags: if saturated { TELEMETRY_SATURATED } else { 0 },
            ..Default::default()
        }
    }

    #[test]
    fn a_winding_up_estimate_and_a_saturating_law_are_reported_once_and_then_in_the_verdict() {
        let cfg = ControllerConfig::default();
        let theta0 = Vec6::from(cfg.initial_estimate.resolve("x").unwrap().0);
        let mut h = Health::new(&cfg, &theta0);
        for _ in 0..100 {
            assert_eq!(h.observe(&tel(0.3, false)), [None, None]);
        }
        assert!(h.verdict().is_none());
        // theta^_2 winds up past 0.83 (the range's top for theta_2)
        let [out, _] = h.observe(&tel(5.0, false));
        assert!(matches!(out, Some(Finding::OutOfRange { index: 1, .. })), "{out:?}");
        assert_eq!(h.observe(&tel(6.0, false))[0], None, "once");
        let v = h.verdict().unwrap();
        assert!(v.contains("theta^_2 = 6.0000") && v.contains("law = \"robust\""), "{v}");
        // a quarter of the steps clamped: the share passes 20% within the window
        let mut started = 0;
        for k in 0..WINDOW {
            started += h.observe(&tel(6.0, k % 3 == 0))[1].is_some() as usize;
        }
        assert_eq!(started, 1, "the saturation finding starts once");
        assert!(h.verdict().unwrap().contains("clamped to the velocity limits"));
        // back to health: the findings end
        for _ in 0..WINDOW {
            h.observe(&tel(0.3, false));
        }
        assert!(h.verdict().is_none());
    }

    #[test]
    fn idle_and_teleoperated_steps_are_not_judged() {
        let cfg = ControllerConfig::default();
        let mut h = Health::new(&cfg, &Vec6::from(cfg.initial_estimate.resolve("x").unwrap().0));
        for _ in 0..100 {
            let t = Telemetry { flags: TELEMETRY_IDLE | TELEMETRY_SATURATED, ..tel(9.0, true) };
            assert_eq!(h.observe(&t), [None, None]);
        }
        assert!(h.verdict().is_none());
    }
}
