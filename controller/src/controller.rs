//! The cascaded controller of paper Fig. 2: one sampled step per robot state.
//!
//! `step` evaluates the reference at the current time, runs the kinematic law (eq. 4), obtains
//! d/dt(v_c), runs the dynamic compensation with the current estimate theta^, then updates theta^
//! by the adaptation law (eq. 13 or 17) for the next step. No allocation, no I/O: time is an
//! argument, so the in-process runner, the lock-step processes and replays give identical numbers.

use std::path::Path;

use shared_types::config::{ControllerConfig, DerivativeKind, TrajectoryConfig};
use shared_types::messages::TELEMETRY_ADAPTING;
use shared_types::{ConfigError, RobotState, Telemetry, Theta, VelocityCommand};

use crate::adaptive::Adaptation;
use crate::derivative::Differentiator;
use crate::dynamic::DynamicCompensation;
use crate::kinematic::KinematicLaw;
use crate::{Trajectory, TrajectoryError, Vec2, Vec6};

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
        Self {
            kinematic: KinematicLaw::new(cfg.kinematic, cfg.a),
            dynamic: DynamicCompensation::new(cfg.dynamic),
            adaptation: Adaptation::new(&cfg.adaptation),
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
        let start = *self.start_ns.get_or_insert(now_ns);
        let t = now_ns.saturating_sub(start) as f64 * 1e-9;
        let dt = self.prev_t.map_or(0.0, |p| t - p);
        self.prev_t = Some(t);

        let psi = state.psi;
        let v = Vec2::new(state.u, state.w);
        let h = self.kinematic.point_of_interest(state.x, state.y, psi);
        let reference = self.trajectory.sample(t);
        let kin = self.kinematic.command(h, psi, &reference);

        let v_c_dot = match self.derivative_kind {
            DerivativeKind::Analytic => self.kinematic.command_rate(h, psi, v, &reference),
            _ => self.differentiator.update(t, kin.v_c),
        };
        let comp = self.dynamic.compensate(kin.v_c, v_c_dot, v, &self.theta_hat);

        let adapting = self.adaptation.active(t) && dt > 0.0;
        if adapting {
            let rate = self.adaptation.rate(t, &comp.regressor, comp.v_tilde, &self.theta_hat);
            self.adaptation.integrate(&mut self.theta_hat, &rate, dt);
        }

        self.seq += 1;
        self.telemetry = Telemetry {
            timestamp_ns: now_ns,
            state_seq: state.seq,
            compute_ns: 0,
            t,
            h_d: reference.pos.into(),
            h: h.into(),
            v_c: kin.v_c.into(),
            v_tilde: comp.v_tilde.into(),
            theta_hat: self.theta_hat.into(),
            dist_error: kin.h_tilde.norm(),
            flags: if adapting { TELEMETRY_ADAPTING } else { 0 },
            _pad: 0,
        };
        VelocityCommand {
            timestamp_ns: now_ns,
            seq: self.seq,
            state_seq: state.seq,
            u_ref: comp.v_ref.x,
            w_ref: comp.v_ref.y,
        }
    }
}
