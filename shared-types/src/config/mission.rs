//! `[controller.mission]`: how the controller takes missions at runtime: the kinematic gains
//! it tracks them with, the share of the robot's limits a waypoint path is timed with and its
//! tolerances, how far a mission may reach, and when a mission counts as done or failed.
//!
//! This is the deploy profile: the scenario's `[controller]` (the paper's example gains
//! kx = ky = 0.1, a 10 s time constant) keeps tracking the scenario's own trajectory bit for
//! bit, while every mission given at runtime (the `mission` CLI, the ROS 2 gateway's paths) is
//! tracked with `kinematic` (kx = ky = 1 /s, lx = ly = 0.3 m/s: `tests/tests/mission_gains_sweep.rs`).

use serde::{Deserialize, Serialize};

use super::check;
use super::controller::KinematicGains;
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
    /// The kinematic gains of eq. (4) while a runtime mission is in force (the scenario's own
    /// trajectory keeps `[controller] kinematic`).
    pub kinematic: KinematicGains,
    /// Waypoint paths and approaches are timed at this share of `u_max` and `w_max`, leaving
    /// the rest to the controller's corrections.
    pub speed_fraction: f64,
    /// ... and at this share of the acceleration limits.
    pub accel_fraction: f64,
    /// A path's lateral acceleration on its curves, v^2 kappa, at most this [m/s^2].
    pub lateral_accel_mps2: f64,
    /// A path passes every waypoint within this: half for thinning dense paths, half for
    /// rounding corners [m].
    pub path_tolerance_m: f64,
    /// A path's corners that turn by more than this are not rounded: the robot stops there
    /// and turns in place [deg].
    pub turn_in_place_above_deg: f64,
    /// No point of a mission may be farther than this from where the robot is [m].
    pub max_radius_m: f64,
    /// A distance error above this ...
    pub fail_error_m: f64,
    /// ... for this long fails the mission [s].
    pub fail_after_s: f64,
    /// Commanded to move but not moving for this long: stalled, the mission fails [s].
    pub stall_after_s: f64,
    /// A finished path or goto succeeds once the axle is within this of the goal (other
    /// missions: the point of interest within this of the reference's end) [m] ...
    pub goal_tolerance_m: f64,
    /// ... and the heading within this of the goal's, when the goal has one [rad] ...
    pub heading_tolerance_rad: f64,
    /// ... within this long after its reference ended, else it fails with what is left [s].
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
    /// A mission the collision guard blocked resumes once the way has been clear this long [s] ...
    pub blocked_clear_s: f64,
    /// ... and fails, with the reason, when blocked this long [s].
    pub blocked_fail_s: f64,
}

impl Default for MissionConfig {
    fn default() -> Self {
        Self {
            kinematic: KinematicGains { kx: 1.0, ky: 1.0, lx: 0.3, ly: 0.3 },
            speed_fraction: 0.6,
            // behind a firmware's acceleration profile, decelerating at half of du_max left
            // the robot 3.5 cm behind at every stop (the README's square on the emulator)
            accel_fraction: 0.35,
            lateral_accel_mps2: 0.25,
            path_tolerance_m: 0.03,
            turn_in_place_above_deg: 80.0,
            max_radius_m: 20.0,
            fail_error_m: 1.0,
            fail_after_s: 5.0,
            stall_after_s: 3.0,
            goal_tolerance_m: 0.02,
            heading_tolerance_rad: 0.05,
            settle_s: 5.0,
            anchor_default_beyond_m: 0.5,
            queue_max: 8,
            requests_per_step: 4,
            on_new_session: OnNewSession::Fail,
            blocked_clear_s: 1.0,
            blocked_fail_s: 30.0,
        }
    }
}

impl MissionConfig {
    pub(crate) fn validate(&self, key: &str) -> Result<(), ConfigError> {
        check::within(&format!("{key}.speed_fraction"), self.speed_fraction, 0.05, 1.0)?;
        check::within(&format!("{key}.accel_fraction"), self.accel_fraction, 0.05, 1.0)?;
        let (lo, hi) = check::range::GAIN;
        let g = &self.kinematic;
        for (name, v) in [("kx", g.kx), ("ky", g.ky), ("lx", g.lx), ("ly", g.ly)] {
            check::within(&format!("{key}.kinematic.{name}"), v, lo, hi)?;
        }
        check::within(&format!("{key}.lateral_accel_mps2"), self.lateral_accel_mps2, 0.01, 10.0)?;
        check::within(&format!("{key}.path_tolerance_m"), self.path_tolerance_m, 1e-3, 1.0)?;
        check::within(&format!("{key}.turn_in_place_above_deg"), self.turn_in_place_above_deg, 1.0, 135.0)?;
        check::within(&format!("{key}.max_radius_m"), self.max_radius_m, 0.1, 1e4)?;
        check::within(&format!("{key}.fail_error_m"), self.fail_error_m, 0.01, 1e3)?;
        check::within(&format!("{key}.fail_after_s"), self.fail_after_s, 0.1, 3600.0)?;
        check::within(&format!("{key}.stall_after_s"), self.stall_after_s, 0.1, 3600.0)?;
        check::within(&format!("{key}.goal_tolerance_m"), self.goal_tolerance_m, 1e-3, 10.0)?;
        check::within(&format!("{key}.heading_tolerance_rad"), self.heading_tolerance_rad, 1e-3, 3.2)?;
        check::within(&format!("{key}.settle_s"), self.settle_s, 0.1, 3600.0)?;
        check::within(&format!("{key}.anchor_default_beyond_m"), self.anchor_default_beyond_m, 0.0, 1e4)?;
        check::within(&format!("{key}.blocked_clear_s"), self.blocked_clear_s, 0.0, 3600.0)?;
        check::within(&format!("{key}.blocked_fail_s"), self.blocked_fail_s, 0.1, 86400.0)?;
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
