//! `[controller.mission]`: how the controller takes missions at runtime: the share of the
//! robot's limits a waypoint path is timed with, how far a mission may reach, and when a
//! mission counts as failed.

use serde::{Deserialize, Serialize};

use super::check;
use crate::ConfigError;

/// What a runtime mission does when the robot side restarts (a new session: new odometry).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OnNewSession {
    /// The mission fails: the robot was restarted under it (the safe default).
    #[default]
    Fail,
    /// The mission continues where it was, its frame moved so that its reference is where the
    /// robot's point of interest is now.
    Reanchor,
}

/// The mission settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MissionConfig {
    /// Waypoint paths and approaches are timed at this share of `u_max` and `w_max`, leaving
    /// the rest to the controller's corrections.
    pub speed_fraction: f64,
    /// ... and at this share of the acceleration limits.
    pub accel_fraction: f64,
    /// No point of a mission may be farther than this from where the robot is [m].
    pub max_radius_m: f64,
    /// A distance error above this ...
    pub fail_error_m: f64,
    /// ... for this long fails the mission [s].
    pub fail_after_s: f64,
    /// Commanded to move but not moving for this long: stalled, the mission fails [s].
    pub stall_after_s: f64,
    /// A finished mission succeeds once the distance error is below this [m] ...
    pub goal_tolerance_m: f64,
    /// ... within this long after its reference ended, else it fails [s].
    pub settle_s: f64,
    /// At a session's first state, a robot whose point of interest is farther than this from
    /// the scenario's trajectory start gets the scenario's default mission anchored where it
    /// is (as a relative mission), instead of a reference that starts metres away [m].
    pub anchor_default_beyond_m: f64,
    /// Missions that may wait in the queue.
    pub queue_max: u32,
    /// Mission requests taken per control step (the rest wait in the service's queue).
    pub requests_per_step: u32,
    /// What a runtime mission does when the robot side restarts.
    pub on_new_session: OnNewSession,
}

impl Default for MissionConfig {
    fn default() -> Self {
        Self {
            speed_fraction: 0.6,
            accel_fraction: 0.5,
            max_radius_m: 20.0,
            fail_error_m: 1.0,
            fail_after_s: 5.0,
            stall_after_s: 3.0,
            goal_tolerance_m: 0.05,
            settle_s: 30.0,
            anchor_default_beyond_m: 0.5,
            queue_max: 8,
            requests_per_step: 4,
            on_new_session: OnNewSession::Fail,
        }
    }
}

impl MissionConfig {
    pub(crate) fn validate(&self, key: &str) -> Result<(), ConfigError> {
        check::within(&format!("{key}.speed_fraction"), self.speed_fraction, 0.05, 1.0)?;
        check::within(&format!("{key}.accel_fraction"), self.accel_fraction, 0.05, 1.0)?;
        check::within(&format!("{key}.max_radius_m"), self.max_radius_m, 0.1, 1e4)?;
        check::within(&format!("{key}.fail_error_m"), self.fail_error_m, 0.01, 1e3)?;
        check::within(&format!("{key}.fail_after_s"), self.fail_after_s, 0.1, 3600.0)?;
        check::within(&format!("{key}.stall_after_s"), self.stall_after_s, 0.1, 3600.0)?;
        check::within(&format!("{key}.goal_tolerance_m"), self.goal_tolerance_m, 1e-3, 10.0)?;
        check::within(&format!("{key}.settle_s"), self.settle_s, 0.1, 3600.0)?;
        check::within(&format!("{key}.anchor_default_beyond_m"), self.anchor_default_beyond_m, 0.0, 1e4)?;
        if !(1..=64).contains(&self.queue_max) {
            return Err(ConfigError::invalid(format!("{key}.queue_max"), self.queue_max, "must be within [1, 64]"));
        }
        if !(1..=64).contains(&self.requests_per_step) {
            return Err(ConfigError::invalid(
                format!("{key}.requests_per_step"),
                self.requests_per_step,
                "must be within [1, 64]",
            ));
        }
        Ok(())
    }
}
