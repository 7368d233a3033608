//! The tracking law of paper Fig. 2, one sampled step: the kinematic law (eq. 4) turns the
//! error of the point of interest h into v_c; its derivative d/dt(v_c) comes from the
//! differentiator (or analytically); the dynamic compensation (eqs. 7-9, or the later form)
//! turns v_c into v_ref with the estimate theta^; the command is clamped to the robot's
//! limits; and the adaptation law (eq. 13 or 17, or the robust law) updates theta^ for the next
//! step.
//!
//! It takes a state already placed in the session (`session.rs`: trajectory time, frame) and a
//! [`Reference`]; it knows nothing of sessions, epochs or missions. No allocation, no I/O.

use shared_types::config::{ControllerConfig, DerivativeKind, KinematicGains, Limits, Predictor, UpdateLaw};
use shared_types::{RobotState, Theta};

use crate::adaptive::Adaptation;
use crate::delay::DelayEstimator;
use crate::derivative::Differentiator;
use crate::dynamic::DynamicCompensation;
use crate::kinematic::{Heading, KinematicLaw};
use crate::predictor::{predict, Pose};
use crate::robust::{bounds, History, RobustLaw, StepRecord, Update};
use crate::trajectory::Reference;
use crate::{Vec2, Vec6};

/// A measured acceleration at this fraction of a limit counts as the wheels at the limit.
const ACCEL_LIMIT_FRACTION: f64 = 0.95;

/// What one step of the law computed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tracked {
    /// The command (u_ref, w_ref), clamped to the limits; zero if the law's was not finite.
    pub command: Vec2,
    /// The law's command was beyond a limit (or not finite) and was clamped.
    pub clamped: bool,
    /// The law's command was not finite.
    pub non_finite: bool,
    /// The adaptation law ran this step.
    pub adapting: bool,
    /// The robust law's anti-windup held the update back this step.
    pub frozen: bool,
    /// The adaptation was held: the collision guard changed the command that acted.
    pub held: bool,
    /// The kinematic law's v_c (eq. 4).
    pub v_c: Vec2,
    /// v~ = v_c - v, with v as measured.
    pub v_tilde: Vec2,
    /// h of the measured pose.
    pub h: Vec2,
    /// h_d at the state's time (not the predictor's).
    pub h_d: Vec2,
}

/// The paper's cascade with the adaptation law, and the little history its parts need.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct TrackingLaw {
    kinematic: KinematicLaw,
    dynamic: DynamicCompensation,
    adaptation: Adaptation,
    /// The robust law's parts, when `law = "robust"`.
    robust: Option<RobustLaw>,
    /// The limits the command is clamped to.
    limits: Limits,
    /// The last steps (delay pairing, predictor).
    history: History,
    /// The online delay estimate (robust law, no delay configured).
    delay: DelayEstimator,
    saturated_steps: u64,
    /// The collision guard changed the command that acted over the last period: the
    /// adaptation is held this step.
    #[serde(default)]
    held: bool,
    /// The velocity measured at the previous step.
    prev_v: Option<Vec2>,
    derivative_kind: DerivativeKind,
    differentiator: Differentiator,
    theta_hat: Vec6,
}

impl TrackingLaw {
    /// The law of `cfg` (assumed validated), starting from the estimate `theta0`.
    pub fn new(cfg: &ControllerConfig, theta0: Theta) -> Self {
        let mut adaptation = Adaptation::new(&cfg.adaptation);
        let robust = (cfg.adaptation.law == UpdateLaw::Robust).then(|| RobustLaw::new(cfg.adaptation.robust));
        if let Some(r) = &robust {
            if cfg.adaptation.projection.is_none() && r.config().projection {
                adaptation.set_bounds(Some(bounds(&Vec6::from(theta0.0), r.config())));
            }
        }
        Self {
            kinematic: KinematicLaw::new(cfg.kinematic, cfg.a),
            dynamic: DynamicCompensation::new(cfg.dynamic),
            adaptation,
            robust,
            limits: cfg.limits.unwrap_or_default(),
            history: History::default(),
            delay: DelayEstimator::default(),
            saturated_steps: 0,
            held: false,
            prev_v: None,
            derivative_kind: cfg.derivative.kind,
            differentiator: Differentiator::new(&cfg.derivative),
            theta_hat: Vec6::from(theta0.0),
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

    /// The limits commands are clamped to.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// The delays in force [s]: the command delay the reference is taken ahead by, and the
    /// command-to-measurement delay D the update pairs over and the predictor spans. Configured
    /// (`delay_s`, `measurement_delay_s`) or, with neither set and `estimate_delay` on, the
    /// online estimate (`delay.rs`) for both.
    pub fn delays(&self) -> (f64, f64) {
        match self.robust.as_ref() {
            Some(r) if r.total_delay_s() > 0.0 => (r.config().delay_s, r.total_delay_s()),
            Some(r) if r.config().estimate_delay => (self.delay.delay_s(), self.delay.delay_s()),
            _ => (0.0, 0.0),
        }
    }

    /// Whether the online delay estimate is in use (robust law, no delay configured).
    fn estimating_delay(&self) -> bool {
        self.robust.as_ref().is_some_and(|r| r.config().estimate_delay && r.total_delay_s() == 0.0)
    }

    /// Steps whose command was clamped, since the start.
    pub fn saturated_steps(&self) -> u64 {
        self.saturated_steps
    }

    /// The measured motion starts over (a new session or a new odometry frame): no
    /// acceleration is measured across it.
    pub fn restart_measurement(&mut self) {
        self.prev_v = None;
    }

    /// A new mission after none was in force: the derivative of v_c and the measured motion
    /// start over (the estimate theta^ and the step history are kept).
    /// Tracks with the kinematic gains `g` from the next step on (a runtime mission's, or the
    /// scenario's again).
    pub fn use_gains(&mut self, g: KinematicGains) {
        if self.kinematic.gains() != g {
            self.kinematic = KinematicLaw::new(g, self.kinematic.a());
        }
    }

    pub fn restart(&mut self) {
        self.prev_v = None;
        self.differentiator.reset();
    }

    /// One step at trajectory time `t`, `dt` after the previous one, for the measured `state`
    /// (in the controller's frame), following `reference`.
    pub fn step(&mut self, t: f64, dt: f64, state: &RobotState, reference: &impl Reference) -> Tracked {
        self.held = state.guard().intervened();
        let measured = Pose { x: state.x, y: state.y, psi: state.psi, v: Vec2::new(state.u, state.w) };
        let hd_measured = Heading::of(state.psi);
        let h_measured = self.kinematic.point_of_interest(state.x, state.y, hd_measured);
        // with a predictor the law acts at t + D, on the pose the robot will have when its
        // command arrives
        // (a measurement delay is carried over too, but the reference is taken only the command
        // delay ahead: the predicted pose is the robot's when its command acts)
        let (lead_delay, total_delay) = self.delays();
        let (lead, v, hd, h) = match self.robust.as_ref() {
            Some(r) if r.config().predictor != Predictor::None && total_delay > 0.0 => {
                let c = r.config();
                let p = predict(measured, t, total_delay, &self.history, c.predictor, &self.theta_hat, &self.limits);
                let hd = Heading::of(p.psi);
                (lead_delay, p.v, hd, self.kinematic.point_of_interest(p.x, p.y, hd))
            }
            _ => (0.0, measured.v, hd_measured, h_measured),
        };
        let r = reference.sample(t + lead);
        // eq. (4)
        let kin = self.kinematic.command(h, hd, &r);
        let v_c_dot = match self.derivative_kind {
            DerivativeKind::Analytic => self.kinematic.command_rate(&kin, hd, v, &r),
            _ => self.differentiator.update(t, kin.v_c),
        };
        let s_max = self
            .robust
            .filter(|r| r.config().clip_acceleration)
            .map(|_| Vec2::new(self.limits.du_max, self.limits.dw_max));
        // eqs. (7-9) or the later form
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
        let prev_v = self.prev_v.replace(measured.v);

        // eq. (13) or (17), or the robust law; held while the collision guard changed the
        // command (the wheels did not do what was asked: nothing to learn from)
        let adapting = self.adaptation.active(t) && dt > 0.0 && !self.held;
        let mut frozen = false;
        let estimating = self.estimating_delay();
        match &self.robust {
            Some(robust) => {
                self.history.push(StepRecord {
                    t,
                    regressor: comp.regressor,
                    v_c: kin.v_c,
                    command,
                    saturated: clamped,
                    excess: if non_finite { Vec2::zeros() } else { raw - command },
                });
                if let (Some(pv), true) = (prev_v, estimating) {
                    self.delay.update(measured.v, pv, dt, &self.history);
                }
                if adapting {
                    let (adaptation, theta_hat) = (&self.adaptation, &self.theta_hat);
                    let rate = |g: &Vec6| adaptation.rate_from(g, theta_hat);
                    let update = match robust.update(t, measured.v, &self.history, total_delay, rate) {
                        _ if accel_exceeded && robust.config().freeze_at_accel_limit => Update::Frozen,
                        u => u,
                    };
                    match update {
                        Update::Rate(rate) => self.adaptation.integrate(&mut self.theta_hat, &rate, dt),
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
        let h_d = if lead != 0.0 { reference.sample(t).pos } else { r.pos };
        Tracked {
            command,
            clamped,
            non_finite,
            adapting,
            frozen,
            held: self.held,
            v_c: kin.v_c,
            v_tilde: kin.v_c - measured.v,
            h: h_measured,
            h_d,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Trajectory;

    fn law(limits: Limits) -> TrackingLaw {
        let cfg = ControllerConfig { limits: Some(limits), ..Default::default() };
        TrackingLaw::new(&cfg, cfg.initial_estimate.resolve("t").unwrap())
    }

    #[test]
    fn the_command_is_clamped_to_the_limits_and_counted() {
        let mut l = law(Limits { u_max: 0.05, w_max: 0.02, ..Default::default() });
        let far = Trajectory::Point(Vec2::new(5.0, 5.0));
        let s = RobotState { x: 0.0, y: 0.0, psi: 0.0, ..Default::default() };
        let out = l.step(0.0, 0.0, &s, &far);
        assert!(out.clamped && out.command.x.abs() <= 0.05 && out.command.y.abs() <= 0.02);
        assert_eq!(l.saturated_steps(), 1);
    }

    #[test]
    fn on_the_reference_at_rest_the_command_is_zero() {
        let mut l = law(Limits::default());
        let a = l.kinematic().a();
        // h = (a, 0) for the robot at the origin heading along x
        let here = Trajectory::Point(Vec2::new(a, 0.0));
        let s = RobotState::default();
        let out = l.step(0.0, 0.0, &s, &here);
        assert!(out.command.norm() < 1e-12 && !out.clamped, "{out:?}");
        assert!((out.h_d - out.h).norm() < 1e-12);
    }

    #[test]
    fn adaptation_runs_only_from_its_start_and_with_time_passing() {
        let cfg = ControllerConfig { limits: Some(Limits::default()), ..Default::default() };
        let start = cfg.adaptation.start_s;
        let mut l = TrackingLaw::new(&cfg, cfg.initial_estimate.resolve("t").unwrap());
        let tr = Trajectory::Point(Vec2::new(1.0, 0.5));
        let s = RobotState::default();
        assert!(!l.step(start - 1.0, 0.1, &s, &tr).adapting);
        assert!(!l.step(start + 1.0, 0.0, &s, &tr).adapting, "no time passed");
        assert_eq!(l.step(start + 1.1, 0.1, &s, &tr).adapting, cfg.adaptation.enabled);
    }
}
