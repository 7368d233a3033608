//! The cascaded controller of paper Fig. 2: one sampled step per robot state.
//!
//! `step` evaluates the reference at the current time, runs the kinematic law (eq. 4), obtains
//! d/dt(v_c), runs the dynamic compensation with the current estimate theta^, then updates theta^
//! by the adaptation law (eq. 13 or 17) for the next step. No allocation, no I/O: time is an
//! argument, so the in-process runner, the lock-step processes and replays give identical numbers.

use std::path::Path;

use shared_types::config::{ControllerConfig, DerivativeKind, Limits, OnReset, Predictor, TrajectoryConfig, UpdateLaw};
use shared_types::messages::{
    TELEMETRY_ADAPTING, TELEMETRY_FRAME_RESET, TELEMETRY_FROZEN, TELEMETRY_NONFINITE, TELEMETRY_SATURATED,
};
use shared_types::{ConfigError, RobotState, Telemetry, Theta, VelocityCommand};

use crate::adaptive::Adaptation;
use crate::derivative::Differentiator;
use crate::dynamic::DynamicCompensation;
use crate::kinematic::KinematicLaw;
use crate::predictor::{predict, Pose};
use crate::robust::{default_bounds, History, RobustLaw, StepRecord, Update};
use crate::{Trajectory, TrajectoryError, Vec2, Vec6};

/// A rigid transform of the plane: the robot's odometry frame into the controller's.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Frame {
    cos: f64,
    sin: f64,
    tx: f64,
    ty: f64,
    dpsi: f64,
}

impl Frame {
    const IDENTITY: Frame = Frame { cos: 1.0, sin: 0.0, tx: 0.0, ty: 0.0, dpsi: 0.0 };

    /// The transform taking `new` (a pose in the new odometry frame) onto `old` (the same
    /// physical pose in the controller's frame).
    fn carrying(new: (f64, f64, f64), old: (f64, f64, f64)) -> Frame {
        let dpsi = old.2 - new.2;
        let (sin, cos) = dpsi.sin_cos();
        let tx = old.0 - (cos * new.0 - sin * new.1);
        let ty = old.1 - (sin * new.0 + cos * new.1);
        Frame { cos, sin, tx, ty, dpsi }
    }

    fn apply(&self, s: &RobotState) -> RobotState {
        if *self == Frame::IDENTITY {
            return *s;
        }
        RobotState {
            x: self.cos * s.x - self.sin * s.y + self.tx,
            y: self.sin * s.x + self.cos * s.y + self.ty,
            psi: s.psi + self.dpsi,
            ..*s
        }
    }
}

/// A measured acceleration at this fraction of a limit counts as the wheels at the limit.
const ACCEL_LIMIT_FRACTION: f64 = 0.95;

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

/// The whole controller: laws, estimate and the little history the derivatives need.
#[derive(Debug, Clone)]
pub struct Controller {
    kinematic: KinematicLaw,
    dynamic: DynamicCompensation,
    adaptation: Adaptation,
    /// The robust law's parts, when `law = "robust"`.
    robust: Option<RobustLaw>,
    /// The limits the command is clamped to.
    limits: Limits,
    /// The last steps (delay pairing, predictor).
    history: History,
    saturated_steps: u64,
    /// The velocity measured at the previous step.
    prev_v: Option<Vec2>,
    on_reset: OnReset,
    /// The odometry epoch of the last state.
    epoch: Option<u32>,
    /// The last pose, in the controller's frame.
    last_pose: Option<(f64, f64, f64)>,
    /// Transform from the robot's current odometry frame into the controller's: rotation and
    /// translation (c, s, tx, ty, dpsi).
    frame: Frame,
    derivative_kind: DerivativeKind,
    differentiator: Differentiator,
    trajectory: Trajectory,
    theta_hat: Vec6,
    /// Time of the first state, origin of trajectory time [ns].
    start_ns: Option<u64>,
    /// Trajectory time of the previous step [s].
    prev_t: Option<f64>,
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
        let mut adaptation = Adaptation::new(&cfg.adaptation);
        let robust = (cfg.adaptation.law == UpdateLaw::Robust).then(|| RobustLaw::new(cfg.adaptation.robust));
        if let Some(r) = &robust {
            if cfg.adaptation.projection.is_none() && r.config().projection {
                adaptation.set_bounds(Some(default_bounds(&Vec6::from(theta0.0), r.config())));
            }
        }
        Self {
            kinematic: KinematicLaw::new(cfg.kinematic, cfg.a),
            dynamic: DynamicCompensation::new(cfg.dynamic),
            adaptation,
            robust,
            limits: cfg.limits.unwrap_or_default(),
            history: History::default(),
            saturated_steps: 0,
            prev_v: None,
            on_reset: cfg.on_reset,
            epoch: None,
            last_pose: None,
            frame: Frame::IDENTITY,
            derivative_kind: cfg.derivative.kind,
            differentiator: Differentiator::new(&cfg.derivative),
            trajectory,
            theta_hat: Vec6::from(theta0.0),
            start_ns: None,
            prev_t: None,
            seq: 0,
            telemetry: Telemetry::default(),
        }
    }

    /// The current estimate theta^.
    pub fn theta_hat(&self) -> Theta {
        Theta(self.theta_hat.into())
    }

    /// The kinematic law (for h and a).
    pub fn kinematic(&self) -> &KinematicLaw {
        &self.kinematic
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
        self.start_ns.is_some()
    }

    /// A zero command (stop) with the next sequence number, answering the last state seen.
    pub fn stop_command(&mut self, now_ns: u64) -> VelocityCommand {
        self.seq += 1;
        VelocityCommand::zero(now_ns, self.seq, self.telemetry.state_seq)
    }

    /// One control step at monotonic time `now_ns` for the measured `state`.
    ///
    /// Trajectory time t counts from the first call. Returns the command answering `state`.
    pub fn step(&mut self, now_ns: u64, state: &RobotState) -> VelocityCommand {
        // trajectory time counts from the robot side's session start, so that a restarted
        // controller continues the mission; a new session (the robot side restarted) starts it over
        let start = state.session_start_ns;
        let new_session = self.start_ns.is_some_and(|s| s != start);
        if new_session {
            self.prev_t = None;
            self.prev_v = None;
            self.frame = Frame::IDENTITY;
            self.last_pose = None;
        }
        self.start_ns = Some(start);
        let t = now_ns.saturating_sub(start) as f64 * 1e-9;
        let dt = self.prev_t.map_or(0.0, |p| (t - p).max(0.0));
        self.prev_t = Some(t);

        // an odometry reset: carry the frame over from the last pose (the robot has not moved)
        let reset = !new_session && self.epoch.is_some_and(|e| e != state.epoch);
        self.epoch = Some(state.epoch);
        if reset {
            if let Some(old) = self.last_pose {
                self.frame = Frame::carrying((state.x, state.y, state.psi), old);
            }
            self.prev_v = None;
        }
        let framed = self.frame.apply(state);
        let state = &framed;
        if state.x.is_finite() && state.y.is_finite() && state.psi.is_finite() {
            self.last_pose = Some((state.x, state.y, state.psi));
        }
        if reset && self.on_reset == OnReset::Stop {
            self.seq += 1;
            self.telemetry.flags = TELEMETRY_FRAME_RESET;
            self.telemetry.state_seq = state.seq;
            self.telemetry.timestamp_ns = now_ns;
            return VelocityCommand::zero(now_ns, self.seq, state.seq);
        }

        let measured = Pose { x: state.x, y: state.y, psi: state.psi, v: Vec2::new(state.u, state.w) };
        let h_measured = self.kinematic.point_of_interest(state.x, state.y, state.psi);
        // with a predictor the law acts at t + D, on the pose the robot will have when its
        // command arrives
        let (lead, p) = match self.robust.as_ref().map(|r| *r.config()) {
            Some(c) if c.predictor != Predictor::None && c.delay_s > 0.0 => {
                (c.delay_s, predict(measured, t, c.delay_s, &self.history, c.predictor, &self.theta_hat, &self.limits))
            }
            _ => (0.0, measured),
        };
        let (psi, v) = (p.psi, p.v);
        let h = self.kinematic.point_of_interest(p.x, p.y, psi);
        let reference = self.trajectory.sample(t + lead);
        let kin = self.kinematic.command(h, psi, &reference);

        let v_c_dot = match self.derivative_kind {
            DerivativeKind::Analytic => self.kinematic.command_rate(h, psi, v, &reference),
            _ => self.differentiator.update(t, kin.v_c),
        };
        let s_max = self
            .robust
            .filter(|r| r.config().clip_acceleration)
            .map(|_| Vec2::new(self.limits.du_max, self.limits.dw_max));
        let comp = self.dynamic.compensate_clipped(kin.v_c, v_c_dot, v, &self.theta_hat, s_max);

        // the robot's own limits, known to the controller: a non-finite command is a stop
        let lim = &self.limits;
        let raw = comp.v_ref;
        let non_finite = !(raw.x.is_finite() && raw.y.is_finite());
        let command = if !non_finite {
            Vec2::new(raw.x.clamp(-lim.u_max, lim.u_max), raw.y.clamp(-lim.w_max, lim.w_max))
        } else {
            Vec2::zeros()
        };
        let clamped = command != raw;
        self.saturated_steps += clamped as u64;
        // the wheels were at an acceleration limit over the last period: the motion measured now
        // is not what the regressor assumes
        let accel_exceeded = self.prev_v.is_some_and(|pv| {
            let a = (measured.v - pv) / dt.max(1e-9);
            a.x.abs() >= ACCEL_LIMIT_FRACTION * lim.du_max || a.y.abs() >= ACCEL_LIMIT_FRACTION * lim.dw_max
        });
        self.prev_v = Some(measured.v);

        let adapting = self.adaptation.active(t) && dt > 0.0;
        let mut frozen = false;
        match &self.robust {
            Some(robust) => {
                self.history.push(StepRecord {
                    t,
                    regressor: comp.regressor,
                    v_c: kin.v_c,
                    command,
                    saturated: clamped,
                });
                if adapting {
                    let update = match robust.update(t, measured.v, &self.history) {
                        _ if accel_exceeded && robust.config().freeze_at_accel_limit => Update::Frozen,
                        u => u,
                    };
                    match update {
                        Update::Gradient(g) => {
                            let rate = self.adaptation.rate_from(&g, &self.theta_hat);
                            self.adaptation.integrate(&mut self.theta_hat, &rate, dt);
                        }
                        Update::Frozen => frozen = true,
                    }
                }
            }
            None if adapting => {
                let rate = self.adaptation.rate(t, &comp.regressor, comp.v_tilde, &self.theta_hat);
                self.adaptation.integrate(&mut self.theta_hat, &rate, dt);
            }
            None => {}
        }
        let reference_now = if lead > 0.0 { self.trajectory.sample(t) } else { reference };
        let dist_error = (reference_now.pos - h_measured).norm();

        self.seq += 1;
        self.telemetry = Telemetry {
            timestamp_ns: now_ns,
            state_seq: state.seq,
            compute_ns: 0,
            t,
            h_d: reference_now.pos.into(),
            h: h_measured.into(),
            v_c: kin.v_c.into(),
            v_tilde: (kin.v_c - measured.v).into(),
            theta_hat: self.theta_hat.into(),
            dist_error,
            flags: if adapting { TELEMETRY_ADAPTING } else { 0 }
                | if clamped { TELEMETRY_SATURATED } else { 0 }
                | if frozen { TELEMETRY_FROZEN } else { 0 }
                | if non_finite { TELEMETRY_NONFINITE } else { 0 }
                | if reset { TELEMETRY_FRAME_RESET } else { 0 },
            _pad: 0,
            saturated_steps: self.saturated_steps,
        };
        VelocityCommand {
            timestamp_ns: now_ns,
            seq: self.seq,
            state_seq: state.seq,
            u_ref: command.x,
            w_ref: command.y,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
