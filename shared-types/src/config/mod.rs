//! Scenario configuration (TOML), validated on load.
//!
//! A scenario is one plant, one controller, one trajectory, the metric windows and a list of
//! runs; each run may override a few settings (adaptation on/off, compensation form, initial
//! estimate, plant parameters, load) so that "with" and "without" share everything else.
//! Unknown keys are rejected; every value is range-checked with the key named in the error.

mod check;
mod controller;
mod guard;
mod mission;
pub mod overrides;
mod plant;
mod runtime;
mod trajectory;

use std::path::Path;

use serde::{Deserialize, Serialize};

pub use controller::{
    AdaptationConfig, BoundsKind, CompensationForm, ControllerConfig, DerivativeConfig, DerivativeKind, DynamicConfig,
    KinematicGains, OnReset, Predictor, Projection, RobustConfig, StartMode, UpdateLaw,
};
pub use guard::{AppearingWall, GuardConfig, SensorsConfig, SonarKind, WorldConfig};
pub use mission::{MissionConfig, OnNewSession};
pub use plant::{
    DeadZoneConfig, DisturbanceConfig, Limits, LoadConfig, NoiseConfig, PlantConfig, PlantModel, Quantization,
    RampConfig,
};
pub use runtime::{RuntimeConfig, WaitMode};
pub use trajectory::TrajectoryConfig;

use crate::params::{preset, preset_names, Theta};
use crate::ConfigError;

/// A parameter vector given either by preset name or by value, optionally divided by a factor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamSource {
    /// A name from [`crate::params::PRESETS`].
    #[serde(default)]
    pub preset: Option<String>,
    /// Explicit values theta_1..theta_6.
    #[serde(default)]
    pub values: Option<[f64; 6]>,
    /// Every component is divided by this (the author's example: 1.5).
    #[serde(default = "one")]
    pub divide_by: f64,
}

fn one() -> f64 {
    1.0
}
fn one_u32() -> u32 {
    1
}
fn default_period() -> f64 {
    0.1
}

impl ParamSource {
    /// The named preset, undivided.
    pub fn preset(name: &str) -> Self {
        Self { preset: Some(name.to_string()), values: None, divide_by: 1.0 }
    }

    /// Resolves to a theta; `key` names this source in errors.
    pub fn resolve(&self, key: &str) -> Result<Theta, ConfigError> {
        let base = match (&self.preset, &self.values) {
            (Some(name), None) => match preset(name) {
                Some(p) => p.theta,
                None => {
                    return Err(ConfigError::UnknownPreset {
                        key: format!("{key}.preset"),
                        name: name.clone(),
                        known: preset_names(),
                    })
                }
            },
            (None, Some(v)) => {
                let t = Theta(*v);
                check::all_within(&format!("{key}.values"), v, -check::range::THETA, check::range::THETA)?;
                if let Some(i) = t.first_unphysical() {
                    return Err(ConfigError::invalid(
                        format!("{key}.values[{}]", i - 1),
                        t.get(i),
                        format!("theta_{i} must be > 0 (paper section 2: theta_1, theta_2, theta_4, theta_6 > 0)"),
                    ));
                }
                t
            }
            (Some(_), Some(_)) => {
                return Err(ConfigError::invalid(key, "both `preset` and `values`", "give exactly one of them"))
            }
            (None, None) => {
                return Err(ConfigError::invalid(key, "neither `preset` nor `values`", "give exactly one of them"))
            }
        };
        check::within(&format!("{key}.divide_by"), self.divide_by, 1e-3, 1e3)?;
        Ok(base.divided_by(self.divide_by))
    }
}

/// A time window over which metrics are reported.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Window {
    /// Start [s].
    pub from_s: f64,
    /// End [s].
    pub to_s: f64,
}

/// One run of a scenario: a name and the settings it changes.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Name, used for the CSV file and in the summary; unique within the scenario.
    pub name: String,
    /// Overrides `controller.adaptation.enabled`.
    #[serde(default)]
    pub adaptation: Option<bool>,
    /// Overrides `controller.dynamic.form`.
    #[serde(default)]
    pub compensation: Option<CompensationForm>,
    /// Overrides `controller.initial_estimate`.
    #[serde(default)]
    pub initial_estimate: Option<ParamSource>,
    /// Overrides `plant.theta`.
    #[serde(default)]
    pub plant_theta: Option<ParamSource>,
    /// Overrides `plant.load`.
    #[serde(default)]
    pub load: Option<LoadConfig>,
    /// Any `[plant]` keys, merged over the scenario's (applied after the overrides above), e.g.
    /// `plant = { model = "servo", command_delay_s = 0.2 }`.
    #[serde(default)]
    pub plant: Option<toml::Table>,
    /// Any `[controller]` keys, merged over the scenario's, table by table, e.g.
    /// `controller = { adaptation = { law = "robust" } }`.
    #[serde(default)]
    pub controller: Option<toml::Table>,
    /// Replaces the scenario's `[trajectory]` for this run, e.g.
    /// `trajectory = { kind = "line", velocity = [0.69, 0.0] }`.
    #[serde(default)]
    pub trajectory: Option<TrajectoryConfig>,
}

/// `base` with the keys of `over` merged in, sub-tables merged recursively.
fn merged<T: Serialize + serde::de::DeserializeOwned>(
    base: &T,
    over: &toml::Table,
    key: &str,
) -> Result<T, ConfigError> {
    fn merge(into: &mut toml::Table, over: &toml::Table) {
        for (k, v) in over {
            match (into.get_mut(k), v) {
                (Some(toml::Value::Table(a)), toml::Value::Table(b)) => merge(a, b),
                _ => {
                    into.insert(k.clone(), v.clone());
                }
            }
        }
    }
    let mut table = toml::Table::try_from(base)
        .map_err(|e| ConfigError::Parse { origin: key.to_string(), message: e.to_string() })?;
    merge(&mut table, over);
    T::deserialize(table).map_err(|e| ConfigError::Parse { origin: key.to_string(), message: e.to_string() })
}

/// A whole scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name, copied into the summary.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Simulated duration of each run [s].
    pub duration_s: f64,
    /// Control period: the state/command cycle [s] (0.1 s: the Pioneer's SIP cycle).
    #[serde(default = "default_period")]
    pub control_period_s: f64,
    /// Record every n-th control period in the CSV and plots (metrics always use every period).
    #[serde(default = "one_u32")]
    pub log_every: u32,
    /// The simulated robot.
    #[serde(default)]
    pub plant: PlantConfig,
    /// The controller.
    #[serde(default)]
    pub controller: ControllerConfig,
    /// The reference.
    #[serde(default)]
    pub trajectory: TrajectoryConfig,
    /// Metric windows.
    #[serde(default)]
    pub windows: Vec<Window>,
    /// Runs; none means one run named `default` with the settings as written.
    #[serde(default)]
    pub runs: Vec<RunConfig>,
    /// Settings of the processes (ignored by the in-process runner).
    #[serde(default)]
    pub runtime: RuntimeConfig,
    /// The collision guard at the wheels (plant-sim, the bridge).
    #[serde(default)]
    pub guard: GuardConfig,
    /// The robot's range sensors (the sonar ring).
    #[serde(default)]
    pub sensors: SensorsConfig,
    /// The simulated robot's world (plant-sim, the emulator): walls, obstacles that appear.
    #[serde(default)]
    pub world: WorldConfig,
}

impl Default for Scenario {
    /// The built-in default: the author's adaptive example on the eight (author-eight.toml).
    fn default() -> Self {
        Scenario {
            name: "author-eight".into(),
            description: "built-in default: the author's adaptive example on the eight".into(),
            duration_s: 200.0,
            control_period_s: 0.1,
            log_every: 1,
            plant: PlantConfig::default(),
            controller: ControllerConfig::default(),
            trajectory: TrajectoryConfig::default(),
            windows: vec![Window { from_s: 60.0, to_s: 100.0 }, Window { from_s: 170.0, to_s: 200.0 }],
            runs: vec![RunConfig { name: "adaptive".into(), ..Default::default() }],
            runtime: RuntimeConfig::default(),
            guard: GuardConfig::default(),
            sensors: SensorsConfig::default(),
            world: WorldConfig::default(),
        }
    }
}

/// A run with its overrides applied.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedRun {
    /// Run name.
    pub name: String,
    /// Plant settings of this run.
    pub plant: PlantConfig,
    /// Controller settings of this run.
    pub controller: ControllerConfig,
    /// The reference trajectory of this run.
    pub trajectory: TrajectoryConfig,
}

/// The deploy profile's text (`scenarios/deploy.toml`, compiled in).
pub const DEPLOY_TOML: &str = include_str!("../../../scenarios/deploy.toml");

impl Scenario {
    /// The deploy profile (`scenarios/deploy.toml`): idle at start, the P3-DX preset as the
    /// estimate, the robust law from 0 s, missions tracked with the mission gains.
    pub fn deploy() -> Self {
        Self::from_toml_str(DEPLOY_TOML, "the built-in deploy profile (scenarios/deploy.toml)")
            .expect("the shipped deploy profile is valid (tested)")
    }

    /// Parses and validates TOML text; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let s: Scenario = toml::from_str(text)
            .map_err(|e| ConfigError::Parse { origin: origin.to_string(), message: e.to_string() })?;
        s.validate()?;
        Ok(s)
    }

    /// Reads, parses and validates a scenario file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text =
            std::fs::read_to_string(path).map_err(|source| ConfigError::Io { path: path.to_path_buf(), source })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Checks every value; the error names the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.name.trim().is_empty() {
            return Err(ConfigError::invalid("name", "\"\"", "must not be empty"));
        }
        check::within("duration_s", self.duration_s, 1e-3, 1e7)?;
        check::within("control_period_s", self.control_period_s, 1e-3, 1.0)?;
        if self.log_every == 0 {
            return Err(ConfigError::invalid("log_every", 0, "must be >= 1"));
        }
        if self.plant.substep_s > self.control_period_s {
            return Err(ConfigError::invalid(
                "plant.substep_s",
                self.plant.substep_s,
                format!("must be <= control_period_s = {}", self.control_period_s),
            ));
        }
        self.trajectory.validate("trajectory")?;
        self.runtime.validate("runtime")?;
        self.guard.validate("guard", self.plant.limits.du_max)?;
        self.sensors.validate("sensors")?;
        self.world.validate("world")?;
        for (i, w) in self.windows.iter().enumerate() {
            check::within(&format!("windows[{i}].from_s"), w.from_s, 0.0, check::range::TIME_S)?;
            check::within(&format!("windows[{i}].to_s"), w.to_s, 0.0, check::range::TIME_S)?;
            if w.to_s <= w.from_s || w.to_s > self.duration_s + 1e-9 {
                return Err(ConfigError::invalid(
                    format!("windows[{i}].to_s"),
                    w.to_s,
                    format!("must be > from_s = {} and <= duration_s = {}", w.from_s, self.duration_s),
                ));
            }
        }
        for (i, r) in self.runs.iter().enumerate() {
            let segment_ok =
                |seg: &str| !seg.is_empty() && seg.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
            if !r.name.split('/').all(segment_ok) {
                return Err(ConfigError::invalid(
                    format!("runs[{i}].name"),
                    format!("\"{}\"", r.name),
                    "must be non-empty and use only letters, digits, '-', '_' and '/' between them (it names a file)",
                ));
            }
            if self.runs[..i].iter().any(|o| o.name == r.name) {
                return Err(ConfigError::invalid(
                    format!("runs[{i}].name"),
                    format!("\"{}\"", r.name),
                    "must be unique",
                ));
            }
        }
        for (i, run) in self.try_resolved_runs()?.iter().enumerate() {
            let prefix = if self.runs.is_empty() { String::new() } else { format!("runs[{i}] ({}): ", run.name) };
            let checked = run.plant.validate("plant").and_then(|_| run.controller.validate("controller"));
            checked.and_then(|_| run.trajectory.validate("trajectory")).map_err(|e| match e {
                ConfigError::Invalid { key, value, allowed } if !prefix.is_empty() => {
                    ConfigError::Invalid { key: format!("{prefix}{key}"), value, allowed }
                }
                other => other,
            })?;
        }
        Ok(())
    }

    /// The runs with their overrides applied (one run `default` when none is listed); the
    /// scenario must have been validated.
    pub fn resolved_runs(&self) -> Vec<ResolvedRun> {
        self.try_resolved_runs().expect("a validated scenario resolves")
    }

    /// The runs with their overrides applied; an override table that does not fit is an error.
    pub fn try_resolved_runs(&self) -> Result<Vec<ResolvedRun>, ConfigError> {
        let with_limits = |plant: PlantConfig, mut controller: ControllerConfig| {
            controller.limits.get_or_insert(plant.limits);
            (plant, controller)
        };
        if self.runs.is_empty() {
            let (plant, controller) = with_limits(self.plant.clone(), self.controller.clone());
            return Ok(vec![ResolvedRun {
                name: "default".into(),
                plant,
                controller,
                trajectory: self.trajectory.clone(),
            }]);
        }
        self.runs
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let mut plant = self.plant.clone();
                let mut controller = self.controller.clone();
                if let Some(a) = r.adaptation {
                    controller.adaptation.enabled = a;
                }
                if let Some(f) = r.compensation {
                    controller.dynamic.form = f;
                }
                if let Some(p) = &r.initial_estimate {
                    controller.initial_estimate = p.clone();
                }
                if let Some(p) = &r.plant_theta {
                    plant.theta = p.clone();
                }
                if let Some(l) = r.load {
                    plant.load = Some(l);
                }
                if let Some(t) = &r.plant {
                    plant = merged(&plant, t, &format!("runs[{i}] ({}).plant", r.name))?;
                }
                if let Some(t) = &r.controller {
                    controller = merged(&controller, t, &format!("runs[{i}] ({}).controller", r.name))?;
                }
                let (plant, controller) = with_limits(plant, controller);
                let trajectory = r.trajectory.clone().unwrap_or_else(|| self.trajectory.clone());
                Ok(ResolvedRun { name: r.name.clone(), plant, controller, trajectory })
            })
            .collect()
    }

    /// The run named `name`, or the first run when `name` is None.
    pub fn run_named(&self, name: Option<&str>) -> Result<ResolvedRun, ConfigError> {
        let runs = self.try_resolved_runs()?;
        match name {
            None => Ok(runs.into_iter().next().expect("at least one run")),
            Some(n) => {
                let known = runs.iter().map(|r| r.name.clone()).collect::<Vec<_>>().join(", ");
                runs.into_iter().find(|r| r.name == n).ok_or_else(|| {
                    ConfigError::invalid(
                        "--run",
                        format!("\"{n}\""),
                        format!("must name a run of the scenario: {known}"),
                    )
                })
            }
        }
    }

    /// The process period [s]: `runtime.period_s`, else `control_period_s`.
    pub fn process_period_s(&self) -> f64 {
        self.runtime.period_s.unwrap_or(self.control_period_s)
    }

    /// Number of control periods in a run.
    pub fn periods(&self) -> u64 {
        (self.duration_s / self.control_period_s).round() as u64
    }
}

#[cfg(test)]
mod tests;
