//! The cascaded controller of paper Fig. 2: one sampled step per robot state.
//!
//! `step` places the state in the robot side's session (`session.rs`: trajectory time, the
//! odometry frame), samples the reference, and runs the tracking law (`tracking.rs`: eq. (4) ->
//! eqs. (7-9) -> eq. (13)/(17)), then assembles the command and the telemetry. No allocation, no
//! I/O: time is an argument, so the in-process runner, the lock-step processes and replays give
//! identical numbers.

use std::path::Path;

use shared_types::config::{ControllerConfig, KinematicGains, TrajectoryConfig};
use shared_types::messages::{
    TELEMETRY_ADAPTING, TELEMETRY_FRAME_RESET, TELEMETRY_FROZEN, TELEMETRY_GUARDED, TELEMETRY_IDLE,
    TELEMETRY_NONFINITE, TELEMETRY_SATURATED, TELEMETRY_TELEOP,
};
use shared_types::{ConfigError, RobotState, Telemetry, Theta, VelocityCommand};

use shared_types::mission::{MissionRecord, MissionReply, MissionRequest, MissionStatus};

use crate::kinematic::{Heading, KinematicLaw};
use crate::mission::executor::Missions;
use crate::mission::reference::Start;
use crate::session::Session;
use crate::tracking::TrackingLaw;
use crate::{Trajectory, TrajectoryError, Vec2};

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

/// The layout of [`Controller::snapshot_into`]'s bytes: changed whenever a field of the
/// controller's state changes, so that a snapshot is never read into another layout.
pub const SNAPSHOT_FORMAT: u32 = 4;

/// The whole controller: the session, the missions, the tracking law.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Controller {
    session: Session,
    tracking: TrackingLaw,
    missions: Missions,
    a: f64,
    /// Eq. (4)'s gains for the scenario's trajectory (`[controller] kinematic`) ...
    scenario_gains: KinematicGains,
    /// ... and for runtime missions (`[controller.mission] kinematic`).
    mission_gains: KinematicGains,
    seq: u64,
    telemetry: Telemetry,
    session_start_ns: u64,
}

impl Controller {
    /// Builds a controller for `trajectory`; a CSV path is resolved against `base_dir`.
    pub fn new(
        cfg: &ControllerConfig,
        trajectory: &TrajectoryConfig,
        base_dir: &Path,
    ) -> Result<Self, ControllerError> {
        let theta0 = cfg.initial_estimate.resolve("controller.initial_estimate")?;
        Ok(Self::with_trajectory(cfg, Some(Trajectory::from_config(trajectory, base_dir)?), theta0))
    }

    /// Builds a controller from parts (the configuration is assumed validated): the
    /// trajectory is its default mission; `None` starts it idle (holding still until it is
    /// given a mission).
    pub fn with_trajectory(cfg: &ControllerConfig, trajectory: Option<Trajectory>, theta0: Theta) -> Self {
        let limits = cfg.limits.unwrap_or_default();
        Self {
            session: Session::new(cfg.on_reset),
            tracking: TrackingLaw::new(cfg, theta0),
            missions: Missions::new(cfg.mission, limits, cfg.a, trajectory),
            a: cfg.a,
            scenario_gains: cfg.kinematic,
            mission_gains: cfg.mission.kinematic,
            seq: 0,
            telemetry: Telemetry::default(),
            session_start_ns: 0,
        }
    }

    /// The same controller without its default mission: it holds the robot still until it is
    /// given one (`controller run --idle`). Before the first step only.
    pub fn without_mission(mut self) -> Self {
        self.missions.clear_default();
        self
    }

    /// Where the scenario starts the robot (its plant's `initial_h`, `initial_psi`): a robot
    /// found more than `[controller.mission] anchor_default_beyond_m` from there at a session's
    /// first state gets the scenario's trajectory anchored where it is (the process sets this;
    /// the in-process runner, whose robot starts there, need not).
    pub fn expect_start(mut self, h: [f64; 2], psi: f64) -> Self {
        self.missions.expect_start(Vec2::from(h), psi);
        self
    }

    /// Whether (and how far from the scenario's start) the default mission was anchored where
    /// the robot is at this session's first state; once.
    pub fn take_anchored(&mut self) -> Option<f64> {
        self.missions.take_anchored()
    }

    /// Handles a mission request; the reply says whether it was taken and why not.
    pub fn handle_request(&mut self, req: &MissionRequest) -> MissionReply {
        self.missions.request(req)
    }

    /// The mission in force and its progress, at monotonic time `now_ns`.
    pub fn mission_status(&self, now_ns: u64) -> MissionStatus {
        self.missions.status(now_ns)
    }

    /// The mission record for the robot side to keep, when it changed.
    pub fn take_mission_record(&mut self, now_ns: u64) -> Option<Box<MissionRecord>> {
        self.missions.take_record(now_ns, self.session_start_ns)
    }

    /// A kept record from before a restart, taken up at the first state of its session.
    pub fn restore_mission(&mut self, record: Box<MissionRecord>) {
        self.missions.restore_from(record);
    }

    /// No state from the robot for `silent_s`: a runtime mission fails.
    pub fn link_lost(&mut self, silent_s: f64) {
        self.missions.link_lost(silent_s);
    }

    /// The current estimate theta^.
    pub fn theta_hat(&self) -> Theta {
        self.tracking.theta_hat()
    }

    /// The kinematic law (for h and a).
    pub fn kinematic(&self) -> &KinematicLaw {
        self.tracking.kinematic()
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
        self.session_start_ns = state.session_start_ns;
        let start = Start { axle: Vec2::new(state.x, state.y), psi: state.psi, a: self.a, frame: self.session.frame() };
        let finite = state.x.is_finite() && state.y.is_finite() && state.psi.is_finite();
        if finite {
            self.missions.begin(placed.t, start, state.session_start_ns, placed.new_session);
        }
        if self.missions.take_restart() {
            self.tracking.restart();
        }
        // runtime missions are tracked with the deploy gains, the scenario's trajectory with its own
        self.tracking.use_gains(if self.missions.runtime() { self.mission_gains } else { self.scenario_gains });
        self.seq += 1;
        if placed.stop {
            self.telemetry.flags = TELEMETRY_FRAME_RESET;
            self.telemetry.state_seq = state.seq;
            self.telemetry.timestamp_ns = now_ns;
            return VelocityCommand::zero(now_ns, self.seq, state.seq);
        }
        let Some(view) = self.missions.view() else {
            return self.hold(now_ns, placed.t, state);
        };
        let out = self.tracking.step(placed.t, placed.dt, state, &view);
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
                | flag(placed.reset, TELEMETRY_FRAME_RESET)
                | flag(out.held, TELEMETRY_GUARDED),
            _pad: 0,
            saturated_steps: self.tracking.saturated_steps(),
        };
        let axle = Vec2::new(state.x, state.y);
        self.missions.observe(
            placed.t,
            self.telemetry.dist_error,
            out.command,
            Vec2::new(state.u, state.w),
            axle,
            state.psi,
        );
        self.missions.guarded(placed.t, state.guard());
        VelocityCommand {
            timestamp_ns: now_ns,
            seq: self.seq,
            state_seq: state.seq,
            u_ref: out.command.x,
            w_ref: out.command.y,
        }
    }

    /// The whole controller as postcard bytes into `buf`, allocating nothing: a snapshot from
    /// which [`Controller::from_snapshot`] continues bit for bit. The bytes used, or `None` when
    /// `buf` is too small.
    pub fn snapshot_into(&self, buf: &mut [u8]) -> Option<usize> {
        postcard::to_slice(self, buf).ok().map(|b| b.len())
    }

    /// The controller a snapshot holds (made by the same [`SNAPSHOT_FORMAT`]).
    pub fn from_snapshot(bytes: &[u8]) -> Result<Controller, String> {
        postcard::from_bytes(bytes).map_err(|e| format!("the snapshot does not decode: {e}"))
    }

    /// The sequence number of the last command.
    pub fn command_seq(&self) -> u64 {
        self.seq
    }

    /// Teleoperation (ros2-gateway `--allow-teleop`): the operator's velocities `u`, `w`
    /// answer `state`, clamped to the limits the controller knows. The mission in force is
    /// cancelled ("teleoperation took over") and no law runs, so nothing adapts to motion the
    /// law did not command; the session and its frame follow the states as in [`Self::step`].
    pub fn teleop(&mut self, now_ns: u64, state: &RobotState, u: f64, w: f64) -> VelocityCommand {
        let placed = self.session.place(now_ns, state);
        let state = &placed.state;
        self.session_start_ns = state.session_start_ns;
        self.missions.preempt("teleoperation took over");
        self.seq += 1;
        let lim = *self.tracking.limits();
        let (u, w) = if u.is_finite() && w.is_finite() && !placed.stop {
            (u.clamp(-lim.u_max, lim.u_max), w.clamp(-lim.w_max, lim.w_max))
        } else {
            (0.0, 0.0)
        };
        self.untracked_telemetry(now_ns, placed.t, state, TELEMETRY_TELEOP);
        VelocityCommand { timestamp_ns: now_ns, seq: self.seq, state_seq: state.seq, u_ref: u, w_ref: w }
    }

    /// No mission in force: a zero command, and the telemetry of a robot holding still.
    fn hold(&mut self, now_ns: u64, t: f64, state: &RobotState) -> VelocityCommand {
        self.untracked_telemetry(now_ns, t, state, TELEMETRY_IDLE);
        VelocityCommand::zero(now_ns, self.seq, state.seq)
    }

    /// The telemetry of a step no law ran in (idle, teleoperation): h as the reference too.
    fn untracked_telemetry(&mut self, now_ns: u64, t: f64, state: &RobotState, flags: u32) {
        let h = self.tracking.kinematic().point_of_interest(state.x, state.y, Heading::of(state.psi));
        self.telemetry = Telemetry {
            timestamp_ns: now_ns,
            state_seq: state.seq,
            t,
            h_d: h.into(),
            h: h.into(),
            theta_hat: self.tracking.theta_hat().0,
            flags,
            saturated_steps: self.tracking.saturated_steps(),
            ..Telemetry::default()
        };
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

    /// A unicycle that does what it is told (enough to give the controller states).
    fn drive(s: &RobotState, c: &VelocityCommand, dt: f64) -> RobotState {
        RobotState {
            seq: s.seq + 1,
            timestamp_ns: s.timestamp_ns + (dt * 1e9) as u64,
            x: s.x + c.u_ref * s.psi.cos() * dt,
            y: s.y + c.u_ref * s.psi.sin() * dt,
            psi: s.psi + c.w_ref * dt,
            u: c.u_ref,
            w: c.w_ref,
            ..*s
        }
    }

    #[test]
    fn a_snapshot_continues_bit_for_bit_with_adaptation_and_a_mission_in_force() {
        use shared_types::config::AdaptationConfig;
        use shared_types::mission::{MissionRequest, MissionSpec, PathSpec};
        let cfg = ControllerConfig {
            limits: Some(Limits::default()),
            adaptation: AdaptationConfig { enabled: true, start_s: 1.0, ..Default::default() },
            ..Default::default()
        };
        let mut a = Controller::new(&cfg, &TrajectoryConfig::default(), Path::new(".")).unwrap();
        let mut s =
            RobotState { seq: 1, timestamp_ns: 1_000_000_000, session_start_ns: 1_000_000_000, ..Default::default() };
        let mut buf = vec![0u8; shared_types::messages::SNAPSHOT_BYTES];
        for k in 0..300 {
            if k == 100 {
                let spec = MissionSpec {
                    path: Some(PathSpec { waypoints: vec![vec![1.0, 0.0], vec![1.0, 1.0], vec![0.0, 1.0, 3.0]] }),
                    ..Default::default()
                };
                assert!(a.handle_request(&MissionRequest::send(1, &spec).unwrap()).accepted != 0);
            }
            let c = a.step(s.timestamp_ns, &s);
            s = drive(&s, &c, 0.1);
        }
        let n = a.snapshot_into(&mut buf).expect("fits");
        let mut b = Controller::from_snapshot(&buf[..n]).unwrap();
        assert!(a.snapshot_into(&mut [0u8; 16]).is_none(), "too small a buffer is refused, not overrun");
        for _ in 0..300 {
            let (ca, cb) = (a.step(s.timestamp_ns, &s), b.step(s.timestamp_ns, &s));
            assert_eq!(
                (ca.seq, ca.u_ref.to_bits(), ca.w_ref.to_bits()),
                (cb.seq, cb.u_ref.to_bits(), cb.w_ref.to_bits())
            );
            assert_eq!(a.telemetry(), b.telemetry());
            s = drive(&s, &ca, 0.1);
        }
        assert_eq!(a.mission_status(0).mission_id, b.mission_status(0).mission_id);
        assert_ne!(
            a.theta_hat().0,
            Controller::new(&cfg, &TrajectoryConfig::default(), Path::new(".")).unwrap().theta_hat().0
        );
        eprintln!("snapshot of a controller with a path mission in force: {n} bytes");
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
