//! The cascaded controller of paper Fig. 2: one sampled step per robot state.
//!
//! `step` places the state in the robot side's session (`session.rs`: trajectory time, the
//! odometry frame), samples the reference, and runs the tracking law (`tracking.rs`: eq. (4) ->
//! eqs. (7-9) -> eq. (13)/(17)), then assembles the command and the telemetry. No allocation, no
//! I/O: time is an argument, so the in-process runner, the lock-step processes and replays give
//! identical numbers.

use std::path::Path;

use shared_types::config::{ControllerConfig, TrajectoryConfig};
use shared_types::messages::{
    TELEMETRY_ADAPTING, TELEMETRY_FRAME_RESET, TELEMETRY_FROZEN, TELEMETRY_NONFINITE, TELEMETRY_SATURATED,
};
use shared_types::{ConfigError, RobotState, Telemetry, Theta, VelocityCommand};

use crate::kinematic::KinematicLaw;
use crate::session::Session;
use crate::tracking::TrackingLaw;
use crate::{Trajectory, TrajectoryError};

/// Why a controller could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ControllerError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The trajectory could not be loaded.
    #[error(transparent)]
    Trajectory(#[from] TrajectoryError),
}

/// The whole controller: the session, the reference, the tracking law.
#[derive(Debug, Clone)]
pub struct Controller {
    session: Session,
    tracking: TrackingLaw,
    trajectory: Trajectory,
    seq: u64,
    telemetry: Telemetry,
}

impl Controller {
    /// Builds a controller for `trajectory`; a CSV path is resolved against `base_dir`.
    pub fn new(
        cfg: &ControllerConfig,
        trajectory: &TrajectoryConfig,
        base_dir: &Path,
    ) -> Result<Self, ControllerError> {
        let theta0 = cfg.initial_estimate.resolve("controller.initial_estimate")?;
        Ok(Self::with_trajectory(cfg, Trajectory::from_config(trajectory, base_dir)?, theta0))
    }

    /// Builds a controller from parts (the configuration is assumed validated).
    pub fn with_trajectory(cfg: &ControllerConfig, trajectory: Trajectory, theta0: Theta) -> Self {
        Self {
            session: Session::new(cfg.on_reset),
            tracking: TrackingLaw::new(cfg, theta0),
            trajectory,
            seq: 0,
            telemetry: Telemetry::default(),
        }
    }

    /// The current estimate theta^.
    pub fn theta_hat(&self) -> Theta {
        self.tracking.theta_hat()
    }

    /// The kinematic law (for h and a).
    pub fn kinematic(&self) -> &KinematicLaw {
        self.tracking.kinematic()
    }

    /// The reference being followed.
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// What the last step computed.
    pub fn telemetry(&self) -> &Telemetry {
        &self.telemetry
    }

    /// Whether tracking has started (a first state was seen).
    pub fn started(&self) -> bool {
        self.session.started()
    }

    /// A zero command (stop) with the next sequence number, answering the last state seen.
    pub fn stop_command(&mut self, now_ns: u64) -> VelocityCommand {
        self.seq += 1;
        VelocityCommand::zero(now_ns, self.seq, self.telemetry.state_seq)
    }

    /// One control step at monotonic time `now_ns` for the measured `state`.
    ///
    /// Trajectory time counts from the robot side's session start. Returns the command
    /// answering `state`.
    pub fn step(&mut self, now_ns: u64, state: &RobotState) -> VelocityCommand {
        let placed = self.session.place(now_ns, state);
        if placed.new_session || placed.reset {
            self.tracking.restart_measurement();
        }
        let state = &placed.state;
        self.seq += 1;
        if placed.stop {
            self.telemetry.flags = TELEMETRY_FRAME_RESET;
            self.telemetry.state_seq = state.seq;
            self.telemetry.timestamp_ns = now_ns;
            return VelocityCommand::zero(now_ns, self.seq, state.seq);
        }
        let out = self.tracking.step(placed.t, placed.dt, state, &self.trajectory);
        let flag = |on: bool, f: u32| if on { f } else { 0 };
        self.telemetry = Telemetry {
            timestamp_ns: now_ns,
            state_seq: state.seq,
            compute_ns: 0,
            t: placed.t,
            h_d: out.h_d.into(),
            h: out.h.into(),
            v_c: out.v_c.into(),
            v_tilde: out.v_tilde.into(),
            theta_hat: self.tracking.theta_hat().0,
            dist_error: (out.h_d - out.h).norm(),
            flags: flag(out.adapting, TELEMETRY_ADAPTING)
                | flag(out.clamped, TELEMETRY_SATURATED)
                | flag(out.frozen, TELEMETRY_FROZEN)
                | flag(out.non_finite, TELEMETRY_NONFINITE)
                | flag(placed.reset, TELEMETRY_FRAME_RESET),
            _pad: 0,
            saturated_steps: self.tracking.saturated_steps(),
        };
        VelocityCommand {
            timestamp_ns: now_ns,
            seq: self.seq,
            state_seq: state.seq,
            u_ref: out.command.x,
            w_ref: out.command.y,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::config::{Limits, OnReset};

    fn controller(limits: Limits) -> Controller {
        let cfg = ControllerConfig { limits: Some(limits), ..Default::default() };
        Controller::new(&cfg, &TrajectoryConfig::default(), Path::new(".")).unwrap()
    }

    #[test]
    fn commands_are_clamped_to_the_known_limits_and_counted() {
        let mut c = controller(Limits { u_max: 0.05, w_max: 0.02, ..Default::default() });
        let mut clamped = 0;
        for k in 0..50u64 {
            let s = RobotState { seq: k + 1, x: -0.5, y: 0.3, psi: 1.0, ..Default::default() };
            let cmd = c.step(k * 100_000_000, &s);
            assert!(cmd.u_ref.abs() <= 0.05 && cmd.w_ref.abs() <= 0.02, "{cmd:?}");
            clamped += (c.telemetry().flags & TELEMETRY_SATURATED != 0) as u64;
        }
        assert!(clamped > 0);
        assert_eq!(c.telemetry().saturated_steps, clamped);
    }

    #[test]
    fn an_odometry_reset_stops_once_and_tracking_continues_in_the_carried_frame() {
        for on_reset in [OnReset::Stop, OnReset::Continue] {
            let cfg = ControllerConfig { on_reset, limits: Some(Limits::default()), ..Default::default() };
            let point = TrajectoryConfig::Point { at: [1.0, 1.0] };
            let mut c = Controller::new(&cfg, &point, Path::new(".")).unwrap();
            let mut errors = vec![];
            let mut stops = 0;
            for k in 0..40u64 {
                // the robot sits at (0.5, -0.3), heading 1 rad; at k = 20 its odometry resets to
                // the origin with a new epoch
                let (epoch, x, y, psi) = if k < 20 { (1, 0.5, -0.3, 1.0) } else { (2, 0.0, 0.0, 0.0) };
                let s = RobotState { seq: k + 1, x, y, psi, epoch, ..Default::default() };
                let cmd = c.step(k * 100_000_000, &s);
                if c.telemetry().flags & TELEMETRY_FRAME_RESET != 0 {
                    assert_eq!(k, 20);
                    stops += (cmd.u_ref == 0.0 && cmd.w_ref == 0.0) as u32;
                }
                errors.push(c.telemetry().dist_error);
            }
            assert_eq!(stops, if on_reset == OnReset::Stop { 1 } else { 0 });
            // the distance error does not jump across the reset: the pose was carried over
            assert!((errors[21] - errors[19]).abs() < 1e-9, "{on_reset:?}: {} -> {}", errors[19], errors[21]);
        }
    }

    #[test]
    fn trajectory_time_counts_from_the_session_start() {
        let mut c = controller(Limits::default());
        let s = RobotState { seq: 1, session_start_ns: 1_000_000_000, ..Default::default() };
        c.step(31_000_000_000, &s);
        assert!((c.telemetry().t - 30.0).abs() < 1e-9, "a controller started late continues the mission");
    }

    #[test]
    fn a_non_finite_command_becomes_a_stop() {
        let mut c = controller(Limits::default());
        let s = RobotState { seq: 1, x: f64::NAN, ..Default::default() };
        let cmd = c.step(0, &s);
        assert_eq!((cmd.u_ref, cmd.w_ref), (0.0, 0.0));
        assert_ne!(c.telemetry().flags & TELEMETRY_SATURATED, 0);
        assert_ne!(c.telemetry().flags & TELEMETRY_NONFINITE, 0);
    }
}
