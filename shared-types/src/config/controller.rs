//! Configuration of the controller: gains of the kinematic law (eq. 4), the dynamic compensation
//! form, the initial parameter estimate and the update law (eqs. 13, 17).

use serde::{Deserialize, Serialize};

use super::check::{self, range};
use super::{Limits, MissionConfig, ParamSource};
use crate::ConfigError;

/// The whole cascaded controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// Distance a from the wheel axle to the point of interest h [m]; a > 0.
    pub a: f64,
    /// Kinematic law gains (eq. 4).
    pub kinematic: KinematicGains,
    /// Dynamic compensation (eqs. 7-9 or the later form).
    pub dynamic: DynamicConfig,
    /// How d/dt(v_c) is obtained.
    pub derivative: DerivativeConfig,
    /// Initial estimate theta^(0).
    pub initial_estimate: ParamSource,
    /// Parameter update law.
    pub adaptation: AdaptationConfig,
    /// The robot's velocity and acceleration limits as the controller knows them. Every command
    /// is clamped to the velocity limits (and counted when it had to be); the robust law does not
    /// adapt on such steps. Unset: the scenario's `plant.limits`.
    pub limits: Option<Limits>,
    /// What to do when the odometry epoch changes (the robot restarted or reconnected with its
    /// odometry reset to the origin).
    pub on_reset: OnReset,
    /// Missions at runtime.
    pub mission: MissionConfig,
    /// What the controller process does at start: follow the scenario's trajectory, or hold
    /// the robot still until it is given a mission.
    pub start: StartMode,
}

/// What the controller process does at start (`[controller] start`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StartMode {
    /// Follow the scenario's `[trajectory]` (the paper's experiments).
    #[default]
    Trajectory,
    /// Hold still until a mission is sent (the deploy profile).
    Idle,
}

/// The controller's answer to an odometry reset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OnReset {
    /// Send a zero command for that state and warn; from the next state, track again with the
    /// reference re-anchored to the new frame (the robot is assumed not to have moved across the
    /// reset).
    #[default]
    Stop,
    /// Keep tracking without the stop, carrying the frame over the same way.
    Continue,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            a: 0.2,
            kinematic: KinematicGains::default(),
            dynamic: DynamicConfig::default(),
            derivative: DerivativeConfig::default(),
            initial_estimate: ParamSource { divide_by: 1.5, ..ParamSource::preset("p3dx-laser") },
            adaptation: AdaptationConfig::default(),
            limits: None,
            on_reset: OnReset::Stop,
            mission: MissionConfig::default(),
            start: StartMode::Trajectory,
        }
    }
}

/// Eq. (4): k_x, k_y > 0 and the saturation constants l_x, l_y (the author's example values).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KinematicGains {
    /// k_x [1/s].
    pub kx: f64,
    /// k_y [1/s].
    pub ky: f64,
    /// l_x [m/s].
    pub lx: f64,
    /// l_y [m/s].
    pub ly: f64,
}

impl Default for KinematicGains {
    fn default() -> Self {
        Self { kx: 0.1, ky: 0.1, lx: 0.1, ly: 0.1 }
    }
}

/// Which dynamic compensation (controller-reference.md section 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CompensationForm {
    /// No dynamic compensation: v_ref = v_c (kinematic control alone).
    KinematicOnly,
    /// The 2008 paper's law, eqs. (7)-(9), regressor G.
    #[serde(rename = "paper-2008")]
    Paper2008,
    /// The later form with the skew-symmetric split (ICAR 2009 / JIRS 2017), regressor Y.
    Later,
}

/// Gains of the dynamic compensation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DynamicConfig {
    /// Which form.
    pub form: CompensationForm,
    /// k_u > 0 [1/s].
    pub ku: f64,
    /// k_w > 0 [1/s].
    pub kw: f64,
    /// l_u: saturation of the later form [m/s^2 per (1/s)], i.e. the tanh bound on k_u u~.
    pub lu: f64,
    /// l_w: saturation of the later form.
    pub lw: f64,
}

impl Default for DynamicConfig {
    fn default() -> Self {
        Self { form: CompensationForm::Later, ku: 4.0, kw: 4.0, lu: 1.0, lw: 1.0 }
    }
}

/// Where d/dt(u_c), d/dt(w_c) come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DerivativeKind {
    /// (v_c(k) - v_c(k-1)) / dt: the author's choice; noisy at 10 Hz.
    Backward,
    /// Backward difference through a first-order low-pass filter with time constant `tau_s`.
    Filtered,
    /// Analytic: differentiates eq. (4) using the reference's second derivative and the
    /// measured velocities (no differencing noise).
    Analytic,
}

/// Derivative options.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DerivativeConfig {
    /// Which method.
    pub kind: DerivativeKind,
    /// Filter time constant for `filtered` [s].
    pub tau_s: f64,
}

impl Default for DerivativeConfig {
    fn default() -> Self {
        Self { kind: DerivativeKind::Backward, tau_s: 0.2 }
    }
}

/// Which update law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum UpdateLaw {
    /// Eq. (13): pure gradient, theta^' = gamma R^T v~.
    Gradient,
    /// Eq. (17): with sigma-modification, theta^' = gamma R^T v~ - sigma theta^.
    Sigma,
    /// Eq. (17) made robust to a robot that is not eq. (1): projection, anti-windup, dead zone,
    /// normalisation and delay pairing, each switchable in `robust` (see `controller::robust`).
    Robust,
}

/// Parameter adaptation. `gamma` is the paper's gamma^-1 and `sigma` its gamma^-1 Gamma, already
/// combined (controller-reference.md section 3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptationConfig {
    /// Whether estimates are updated at all.
    pub enabled: bool,
    /// Which law.
    pub law: UpdateLaw,
    /// Time from which the rate is non-zero [s]; before it the whole rate, leakage included, is 0.
    pub start_s: f64,
    /// Per-parameter adaptation gains (gamma^-1 of eq. 17).
    pub gamma: [f64; 6],
    /// Per-parameter leakage (gamma^-1 Gamma of eq. 17); ignored by the gradient law.
    pub sigma: [f64; 6],
    /// Optional bounds on each estimate (our extension, off by default; see `controller::adaptive`).
    /// The robust law projects into bounds around theta^(0) unless these are given.
    pub projection: Option<Projection>,
    /// The robust law's parts (used when `law = "robust"`).
    pub robust: RobustConfig,
}

/// The parts of the robust law, each switchable (controller-reference and `controller::robust`
/// give the references).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobustConfig {
    /// Projection into a box (Ioannou & Sun 1996, sec. 8.5.1), the box of `bounds`. An
    /// explicit `adaptation.projection` replaces it.
    pub projection: bool,
    /// Which box: around every known robot (default) or around theta^(0) alone.
    pub bounds: BoundsKind,
    /// Width of the bounds of the positive parameters (> 1): [p_i / f, f p_i].
    pub bound_factor: f64,
    /// Half-width of the bounds of theta^_3 and theta^_5 (near zero, poorly excited).
    pub bound_offset: f64,
    /// Anti-windup of the adaptation (Karason & Annaswamy 1994): no update paired with a step whose
    /// command was clamped to a velocity limit: the actuators could not do what the regressor
    /// assumes.
    pub anti_windup: bool,
    /// Also no update while the measured acceleration is at a limit (off by default: on a
    /// servo it selects the samples it learns from and biases theta^_4, theta^_6).
    pub freeze_at_accel_limit: bool,
    /// Clip the commanded acceleration s of the compensation to the acceleration limits, so that
    /// the command never asks for what the wheels cannot do and the regressor holds the
    /// acceleration actually asked for. Off by default: where the robot is not saturated it
    /// costs accuracy (a line at 0.69 m/s: 1.54 m against 0.018 m without it; the robustness
    /// benchmark's `line` rows), and without it no row is worse.
    pub clip_acceleration: bool,
    /// Pair v~ with the regressor of the step before (`controller::robust`): measurement noise
    /// then adds no bias to the update.
    pub decorrelate: bool,
    /// Dead zone (Peterson & Narendra 1982): no update while ||v~|| is below this [m/s, rad/s
    /// mixed norm]; 0 turns it off.
    pub dead_zone: f64,
    /// Normalisation (Ioannou & Sun 1996, sec. 4.3): the gradient is divided by
    /// 1 + mu ||R||^2; 0 turns it off.
    pub normalization: f64,
    /// Command-to-measurement delay the controller assumes [s] (from `identify`, or known). The
    /// update pairs the regressor of the step that produced the measured motion with it.
    pub delay_s: f64,
    /// Estimate the command-to-motion delay online (`controller::delay`) and use it as
    /// `delay_s` while neither `delay_s` nor `measurement_delay_s` is set.
    pub estimate_delay: bool,
    /// Measurement delay the controller assumes [s]: a state arrives this long after the robot
    /// was where it says (odometry over a slow link, a filter's lag). The update pairs over
    /// `delay_s + measurement_delay_s`, and the predictor carries the state over both, while
    /// the reference is taken `delay_s` ahead only: the robot is brought to where the reference
    /// is when the command acts, not the measurement delay ahead of it.
    pub measurement_delay_s: f64,
    /// Predict the state `delay_s` (+ `measurement_delay_s`) ahead from the commands in flight
    /// (a Smith predictor) and run the control law on the prediction (only when a delay is
    /// set).
    pub predictor: Predictor,
    /// The robust law's adaptation gains are `adaptation.gamma` times this (3: chosen by the
    /// sweep `lab/sweeps/robust_gains.py` over the robustness benchmark).
    pub gamma_scale: f64,
    /// The robust law's leakage is `adaptation.sigma` times this.
    pub sigma_scale: f64,
}

impl Default for RobustConfig {
    fn default() -> Self {
        Self {
            projection: true,
            bounds: BoundsKind::Physical,
            bound_factor: 3.0,
            bound_offset: 0.1,
            anti_windup: true,
            freeze_at_accel_limit: false,
            clip_acceleration: false,
            decorrelate: true,
            dead_zone: 0.0,
            normalization: 0.0,
            delay_s: 0.0,
            measurement_delay_s: 0.0,
            estimate_delay: true,
            predictor: Predictor::Model,
            gamma_scale: 3.0,
            sigma_scale: 1.0,
        }
    }
}

/// The projection box of the robust law (`controller::robust::bounds`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BoundsKind {
    /// The hull of [p_i / f, f p_i] (theta_1,2,4,6) and p_i +- offset (theta_3,5) over every
    /// preset of `shared_types::params::PRESETS` (a 0.7 kg Khepera III to a 125 kg
    /// wheelchair) and theta^(0): a box that contains any robot of the kind, so that a wrong
    /// initial estimate cannot shut the truth out.
    #[default]
    Physical,
    /// The same box around theta^(0) alone (tight: right only when theta^(0) is within a
    /// factor f of the truth).
    Estimate,
}

/// The model the predictor propagates the state with over the delay.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Predictor {
    /// No prediction: the law acts on the measured state.
    #[default]
    None,
    /// The robot's velocities follow the commands in flight (a velocity servo along the
    /// acceleration limits): the model that fits firmware-servoed robots.
    Servo,
    /// Eq. (1) with the current estimate theta^.
    Model,
}

impl Default for AdaptationConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            law: UpdateLaw::Sigma,
            start_s: 100.0,
            gamma: [1.7, 1.1, 0.5, 0.3, 0.01, 0.5],
            sigma: [0.0005, 0.001, 0.001, 0.00006, 0.001, 0.001],
            projection: None,
            robust: RobustConfig::default(),
        }
    }
}

/// Box bounds for the estimates: min[i] <= theta^_i+1 <= max[i].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Projection {
    /// Lower bounds.
    pub min: [f64; 6],
    /// Upper bounds.
    pub max: [f64; 6],
}

impl ControllerConfig {
    pub(crate) fn validate(&self, key: &str) -> Result<(), ConfigError> {
        check::within(&format!("{key}.a"), self.a, 1e-3, 2.0)?;
        let k = format!("{key}.kinematic");
        let (lo, hi) = range::GAIN;
        let g = &self.kinematic;
        for (name, v) in [("kx", g.kx), ("ky", g.ky), ("lx", g.lx), ("ly", g.ly)] {
            check::within(&format!("{k}.{name}"), v, lo, hi)?;
        }
        let k = format!("{key}.dynamic");
        let d = &self.dynamic;
        for (name, v) in [("ku", d.ku), ("kw", d.kw), ("lu", d.lu), ("lw", d.lw)] {
            check::within(&format!("{k}.{name}"), v, lo, hi)?;
        }
        check::within(&format!("{key}.derivative.tau_s"), self.derivative.tau_s, 1e-4, 10.0)?;
        let theta = self.initial_estimate.resolve(&format!("{key}.initial_estimate"))?;
        if theta.get(1) <= 0.0 || theta.get(2) <= 0.0 {
            let i = if theta.get(1) <= 0.0 { 1 } else { 2 };
            return Err(ConfigError::invalid(
                format!("{key}.initial_estimate"),
                theta.get(i),
                format!("theta_{i} estimate must be > 0 (it scales the commanded acceleration)"),
            ));
        }
        let k = format!("{key}.adaptation");
        check::within(&format!("{k}.start_s"), self.adaptation.start_s, 0.0, range::TIME_S)?;
        check::all_within(&format!("{k}.gamma"), &self.adaptation.gamma, 0.0, 1e3)?;
        check::all_within(&format!("{k}.sigma"), &self.adaptation.sigma, 0.0, 10.0)?;
        let r = &self.adaptation.robust;
        check::within(&format!("{k}.robust.bound_factor"), r.bound_factor, 1.0, 1e3)?;
        check::within(&format!("{k}.robust.bound_offset"), r.bound_offset, 0.0, 1e3)?;
        check::within(&format!("{k}.robust.dead_zone"), r.dead_zone, 0.0, 10.0)?;
        check::within(&format!("{k}.robust.normalization"), r.normalization, 0.0, 1e6)?;
        check::within(&format!("{k}.robust.delay_s"), r.delay_s, 0.0, 5.0)?;
        check::within(&format!("{k}.robust.measurement_delay_s"), r.measurement_delay_s, 0.0, 5.0)?;
        check::within(&format!("{k}.robust.gamma_scale"), r.gamma_scale, 0.0, 1e3)?;
        check::within(&format!("{k}.robust.sigma_scale"), r.sigma_scale, 0.0, 1e3)?;
        if let Some(l) = &self.limits {
            l.validate(&format!("{key}.limits"))?;
        }
        self.mission.validate(&format!("{key}.mission"))?;
        if let Some(p) = &self.adaptation.projection {
            check::all_within(&format!("{k}.projection.min"), &p.min, -range::THETA, range::THETA)?;
            check::all_within(&format!("{k}.projection.max"), &p.max, -range::THETA, range::THETA)?;
            for i in 0..6 {
                if p.min[i] > p.max[i] {
                    return Err(ConfigError::invalid(
                        format!("{k}.projection.min[{i}]"),
                        p.min[i],
                        format!("must be <= projection.max[{i}] = {}", p.max[i]),
                    ));
                }
                if !(p.min[i]..=p.max[i]).contains(&theta.0[i]) {
                    return Err(ConfigError::invalid(
                        format!("{key}.initial_estimate[{i}]"),
                        theta.0[i],
                        format!("must lie within the projection bounds [{}, {}]", p.min[i], p.max[i]),
                    ));
                }
            }
        }
        Ok(())
    }
}
