//! Configuration of the simulated robot: which parameters, limits, and the realistic-robot
//! options (delay, noise, firmware ramp, dead zone, disturbances, load change). Every option is
//! off unless a scenario turns it on.

use serde::{Deserialize, Serialize};

use super::check::{self, range};
use super::ParamSource;
use crate::ConfigError;

/// The simulated robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantConfig {
    /// The true parameters theta of paper eq. (1).
    pub theta: ParamSource,
    /// Optional per-parameter factors applied to `theta` (model mismatch, e.g. worn wheels:
    /// `[1, 1, 1, 1.15, 1, 1.15]` is 15% more friction in theta_4 and theta_6).
    pub mismatch: Option<[f64; 6]>,
    /// RK4 substep [s]; the control period is divided into whole substeps.
    pub substep_s: f64,
    /// Initial point of interest h(0) = [x, y] [m] (the paper gives initial positions for h).
    pub initial_h: [f64; 2],
    /// Initial heading psi(0) [rad].
    pub initial_psi: f64,
    /// Velocity and acceleration limits enforced by the plant whatever it is sent.
    pub limits: Limits,
    /// How the wheels answer the command: eq. (1) (`paper`) or a firmware velocity servo
    /// (`servo`).
    pub model: PlantModel,
    /// The servo's first-order lag after its acceleration profile [s] (0: none); `servo` only.
    pub servo_lag_s: f64,
    /// Command delay in whole control periods (0: a command acts during the period after the
    /// state it answers).
    pub delay_periods: u32,
    /// Command-to-motion delay [s], added to `delay_periods`: a command reaches the wheels this
    /// long after it was received (serial link, firmware cycle). Resolved to the RK4 substep.
    pub command_delay_s: f64,
    /// Measurement delay [s]: the reported state is the one this long ago (odometry latency).
    /// Resolved to the RK4 substep.
    pub measurement_delay_s: f64,
    /// Quantisation of the reported state, as the robot's firmware or a simulator reports it.
    pub quantize: Quantization,
    /// Seeded measurement noise.
    pub noise: Option<NoiseConfig>,
    /// The firmware's acceleration ramp on the velocity setpoint.
    pub ramp: Option<RampConfig>,
    /// Motor dead zone on the velocity setpoint.
    pub dead_zone: Option<DeadZoneConfig>,
    /// Constant disturbances, the delta terms of eq. (1).
    pub disturbance: Option<DisturbanceConfig>,
    /// A payload put on the robot at a given time.
    pub load: Option<LoadConfig>,
}

impl Default for PlantConfig {
    fn default() -> Self {
        Self {
            theta: ParamSource::preset("p3dx-laser"),
            mismatch: None,
            substep_s: 0.01,
            initial_h: [0.2, 0.0],
            initial_psi: 0.0,
            limits: Limits::default(),
            model: PlantModel::Paper,
            servo_lag_s: 0.0,
            delay_periods: 0,
            command_delay_s: 0.0,
            measurement_delay_s: 0.0,
            quantize: Quantization::None,
            noise: None,
            ramp: None,
            dead_zone: None,
            disturbance: None,
            load: None,
        }
    }
}

/// How the wheels answer the velocity command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlantModel {
    /// Paper eq. (1): the identified dynamics, u' and w' driven by the commands through theta.
    /// A Pioneer whose wheel loops are soft enough for eq. (1) to describe them (the paper's
    /// identification experiments).
    #[default]
    Paper,
    /// A firmware velocity servo: the setpoint is reached along the acceleration limits (the
    /// trapezoidal profile ARCOS/AROS run with SETA/SETRA), then an optional first-order lag
    /// `servo_lag_s`. It is the kinematic robot MobileSim-like simulators present, and what a robot
    /// with stiff wheel loops does: theta plays no part.
    Servo,
}

/// Resolution of the reported state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Quantization {
    /// Full floating-point precision.
    #[default]
    None,
    /// Position in whole mm, u in whole mm/s, heading and turn rate in whole degrees (deg/s):
    /// what MobileSim-like simulators report through ARIA.
    MmDeg,
    /// The firmware's SIP units (aria-protocol.md 2.6, p3dx-sh): position in mm, heading in
    /// 2 pi/4096 angle units, u in mm/s, turn rate in 0.1 deg/s (ROTVEL).
    Firmware,
}

/// Velocity and acceleration limits (the author's plant limits by default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Limits {
    /// |u| limit [m/s].
    pub u_max: f64,
    /// |w| limit [rad/s].
    pub w_max: f64,
    /// |u'| limit [m/s^2].
    pub du_max: f64,
    /// |w'| limit [rad/s^2].
    pub dw_max: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self { u_max: 0.75, w_max: 1.745, du_max: 0.3, dw_max: 1.745 }
    }
}

/// Gaussian measurement noise (controller-reference.md section 3 values by default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseConfig {
    /// Seed of the generator: the same seed gives the same noise.
    pub seed: u64,
    /// Standard deviation on x and y [m].
    pub pos_std_m: f64,
    /// Standard deviation on psi [rad].
    pub psi_std_rad: f64,
    /// Standard deviation on u [m/s].
    pub u_std: f64,
    /// Standard deviation on w [rad/s].
    pub w_std: f64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        Self { seed: 1, pos_std_m: 0.01, psi_std_rad: 0.0, u_std: 0.014, w_std: 0.014 }
    }
}

/// Firmware acceleration ramp: the setpoint the wheels' loops see moves toward the command at
/// most this fast (ARIA's P3-DX defaults: 300 mm/s^2, 100 deg/s^2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RampConfig {
    /// Linear setpoint rate [m/s^2].
    pub du_max: f64,
    /// Angular setpoint rate [rad/s^2].
    pub dw_max: f64,
}

impl Default for RampConfig {
    fn default() -> Self {
        Self { du_max: 0.3, dw_max: 100f64.to_radians() }
    }
}

/// Setpoints smaller than these in magnitude do not move the wheels (stiction).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DeadZoneConfig {
    /// Linear dead band [m/s].
    pub u: f64,
    /// Angular dead band [rad/s].
    pub w: f64,
}

/// Constant disturbance terms delta of eq. (1).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DisturbanceConfig {
    /// delta_x [m/s].
    pub delta_x: f64,
    /// delta_y [m/s].
    pub delta_y: f64,
    /// delta_u [m/s^2].
    pub delta_u: f64,
    /// delta_w [rad/s^2].
    pub delta_w: f64,
}

/// A payload, and the robot body it is added to (see `plant_sim::load` for the model).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoadConfig {
    /// Payload mass [kg] (the P3-DX takes up to 23 kg).
    pub mass_kg: f64,
    /// Time the load is put on [s] (0: loaded from the start).
    pub at_s: f64,
    /// Payload centre ahead of the wheel axle [m].
    pub offset_m: f64,
    /// Payload footprint length along the robot [m].
    pub length_m: f64,
    /// Payload footprint width [m].
    pub width_m: f64,
    /// Mass of the robot the preset was identified on [kg] (P3-DX ~10 kg + laser ~6 kg).
    pub robot_mass_kg: f64,
    /// Robot body length [m].
    pub robot_length_m: f64,
    /// Robot body width [m].
    pub robot_width_m: f64,
}

impl Default for LoadConfig {
    fn default() -> Self {
        Self {
            mass_kg: 23.0,
            at_s: 0.0,
            offset_m: 0.0,
            length_m: 0.40,
            width_m: 0.35,
            robot_mass_kg: 16.0,
            robot_length_m: 0.511,
            robot_width_m: 0.425,
        }
    }
}

impl PlantConfig {
    pub(crate) fn validate(&self, key: &str) -> Result<(), ConfigError> {
        let theta = self.theta.resolve(&format!("{key}.theta"))?;
        if let Some(m) = self.mismatch {
            check::all_within(&format!("{key}.mismatch"), &m, 0.01, 100.0)?;
            if let Some(i) = theta.scaled(m).first_unphysical() {
                return Err(ConfigError::invalid(
                    format!("{key}.mismatch[{}]", i - 1),
                    m[i - 1],
                    format!("makes theta_{i} unphysical (theta_1, theta_2, theta_4, theta_6 must stay > 0)"),
                ));
            }
        }
        check::within(&format!("{key}.substep_s"), self.substep_s, 1e-5, 1.0)?;
        check::all_within(&format!("{key}.initial_h"), &self.initial_h, -range::POS_M, range::POS_M)?;
        check::within(&format!("{key}.initial_psi"), self.initial_psi, -1e3, 1e3)?;
        self.limits.validate(&format!("{key}.limits"))?;
        if self.delay_periods > 100 {
            return Err(ConfigError::invalid(format!("{key}.delay_periods"), self.delay_periods, "must be <= 100"));
        }
        check::within(&format!("{key}.servo_lag_s"), self.servo_lag_s, 0.0, 10.0)?;
        check::within(&format!("{key}.command_delay_s"), self.command_delay_s, 0.0, 5.0)?;
        check::within(&format!("{key}.measurement_delay_s"), self.measurement_delay_s, 0.0, 5.0)?;
        if let Some(n) = &self.noise {
            let k = format!("{key}.noise");
            check::within(&format!("{k}.pos_std_m"), n.pos_std_m, 0.0, 10.0)?;
            check::within(&format!("{k}.psi_std_rad"), n.psi_std_rad, 0.0, 10.0)?;
            check::within(&format!("{k}.u_std"), n.u_std, 0.0, 10.0)?;
            check::within(&format!("{k}.w_std"), n.w_std, 0.0, 10.0)?;
        }
        if let Some(r) = &self.ramp {
            check::positive_at_most(&format!("{key}.ramp.du_max"), r.du_max, range::ACC)?;
            check::positive_at_most(&format!("{key}.ramp.dw_max"), r.dw_max, range::ACC)?;
        }
        if let Some(d) = &self.dead_zone {
            check::within(&format!("{key}.dead_zone.u"), d.u, 0.0, range::VEL)?;
            check::within(&format!("{key}.dead_zone.w"), d.w, 0.0, range::VEL)?;
        }
        if let Some(d) = &self.disturbance {
            let k = format!("{key}.disturbance");
            check::all_within(&k, &[d.delta_x, d.delta_y, d.delta_u, d.delta_w], -range::VEL, range::VEL)?;
        }
        if let Some(l) = &self.load {
            l.validate(&format!("{key}.load"))?;
        }
        Ok(())
    }
}

impl Limits {
    pub(crate) fn validate(&self, key: &str) -> Result<(), ConfigError> {
        check::positive_at_most(&format!("{key}.u_max"), self.u_max, range::VEL)?;
        check::positive_at_most(&format!("{key}.w_max"), self.w_max, range::VEL)?;
        check::positive_at_most(&format!("{key}.du_max"), self.du_max, range::ACC)?;
        check::positive_at_most(&format!("{key}.dw_max"), self.dw_max, range::ACC)?;
        Ok(())
    }
}

impl LoadConfig {
    pub(crate) fn validate(&self, key: &str) -> Result<(), ConfigError> {
        check::within(&format!("{key}.mass_kg"), self.mass_kg, 0.0, 1000.0)?;
        check::within(&format!("{key}.at_s"), self.at_s, 0.0, range::TIME_S)?;
        check::within(&format!("{key}.offset_m"), self.offset_m, -2.0, 2.0)?;
        check::within(&format!("{key}.length_m"), self.length_m, 0.0, 10.0)?;
        check::within(&format!("{key}.width_m"), self.width_m, 0.0, 10.0)?;
        check::within(&format!("{key}.robot_mass_kg"), self.robot_mass_kg, 0.1, 1000.0)?;
        check::within(&format!("{key}.robot_length_m"), self.robot_length_m, 0.01, 10.0)?;
        check::within(&format!("{key}.robot_width_m"), self.robot_width_m, 0.01, 10.0)?;
        Ok(())
    }
}
