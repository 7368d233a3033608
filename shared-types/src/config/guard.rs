//! `[guard]`, `[sensors]` and `[world]`: the collision guard at the wheels, the robot's sonar
//! ring, and the simulated robot's world.

use serde::{Deserialize, Serialize};

use super::check;
use crate::sonar::{Disc, SonarLayout, MAX_DISCS};
use crate::ConfigError;

/// The collision guard (`shared_types::collision_guard`), applied by plant-sim and the bridge
/// to every command before it reaches the wheels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GuardConfig {
    /// On or off. Unset: on wherever the robot has a sonar ring; `false` switches it off (the
    /// process says so with a warning at start).
    pub enabled: Option<bool>,
    /// The footprint: a circle about the axle centre [m] (the P3-DX's 0.25 m).
    pub radius_m: f64,
    /// The robot comes to rest at least this far from what the ranges show [m] (stop zone).
    pub standoff_m: f64,
    /// Within this of the footprint along its motion [m] the speed is capped at
    /// `slow_speed_mps` (slow zone, as Nav2's collision monitor's slowdown polygon); > standoff.
    pub slow_zone_m: f64,
    /// The speed cap in the slow zone [m/s].
    pub slow_speed_mps: f64,
    /// The deceleration the guard counts on to stop [m/s^2] (at most the plant's
    /// `limits.du_max`: the wheels' ramp must be able to deliver it).
    pub decel_mps2: f64,
    /// The link's latency [s], counted with one period before the braking starts.
    pub latency_s: f64,
    /// The robot's velocity response time [s]: the lag of its speed loop behind the command
    /// (theta_1 / theta_4 = 0.26 s for the identified P3-DX of paper eq. (1)), counted too.
    pub response_s: f64,
    /// A reading older than this no longer counts: its sector is unknown [s].
    pub max_age_s: f64,
    /// The speed cap towards an unknown sector [m/s].
    pub unknown_speed_mps: f64,
    /// A disc counts for the direction of travel when it faces within this of it [deg].
    pub sector_deg: f64,
}

impl Default for GuardConfig {
    fn default() -> Self {
        Self {
            enabled: None,
            radius_m: crate::sonar::P3DX_RADIUS_M,
            standoff_m: 0.10,
            slow_zone_m: 0.40,
            slow_speed_mps: 0.20,
            decel_mps2: 0.25,
            latency_s: 0.05,
            response_s: 0.35,
            max_age_s: 1.0,
            unknown_speed_mps: 0.15,
            sector_deg: 55.0,
        }
    }
}

impl GuardConfig {
    /// Whether the guard runs for a robot with `layout`.
    pub fn on(&self, layout: &SonarLayout) -> bool {
        self.enabled.unwrap_or(!layout.is_empty())
    }

    pub(crate) fn validate(&self, key: &str, du_max: f64) -> Result<(), ConfigError> {
        let k = |f: &str| format!("{key}.{f}");
        check::positive_at_most(&k("radius_m"), self.radius_m, 10.0)?;
        if !(self.standoff_m.is_finite() && self.standoff_m >= 0.0) {
            return Err(ConfigError::invalid(
                k("standoff_m"),
                self.standoff_m,
                "must be >= 0 (a negative standoff lets the body touch)",
            ));
        }
        check::within(&k("standoff_m"), self.standoff_m, 0.0, 5.0)?;
        check::within(&k("slow_zone_m"), self.slow_zone_m, 0.0, 10.0)?;
        if self.slow_zone_m <= self.standoff_m {
            return Err(ConfigError::invalid(
                k("slow_zone_m"),
                self.slow_zone_m,
                format!("must be > standoff_m = {} (a slow zone inside the stop zone never slows)", self.standoff_m),
            ));
        }
        check::within(&k("slow_speed_mps"), self.slow_speed_mps, 0.0, check::range::VEL)?;
        check::positive_at_most(&k("decel_mps2"), self.decel_mps2, check::range::ACC)?;
        if self.decel_mps2 > du_max + 1e-12 {
            return Err(ConfigError::invalid(
                k("decel_mps2"),
                self.decel_mps2,
                format!("must be <= plant.limits.du_max = {du_max} (the wheels' ramp cannot brake harder)"),
            ));
        }
        check::within(&k("latency_s"), self.latency_s, 0.0, 5.0)?;
        check::within(&k("response_s"), self.response_s, 0.0, 5.0)?;
        check::within(&k("max_age_s"), self.max_age_s, 0.01, 60.0)?;
        check::within(&k("unknown_speed_mps"), self.unknown_speed_mps, 0.0, check::range::VEL)?;
        check::within(&k("sector_deg"), self.sector_deg, 0.0, 180.0)?;
        Ok(())
    }
}

/// The robot's range sensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorsConfig {
    /// `"p3dx"` (the default: ARIA's p3dx-sh ring), `"none"`, or `"custom"` with `discs`.
    pub sonar: SonarKind,
    /// For `"custom"`: one `[x_mm, y_mm, th_deg]` per disc in `base_link`, as ARIA's
    /// `SonarUnit` lines (at most 32).
    pub discs: Vec<[f64; 3]>,
    /// No echo within this reads as this [m].
    pub max_range_m: f64,
    /// The full beam width [deg].
    pub beam_deg: f64,
}

/// Which ring.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SonarKind {
    /// The P3-DX's 16 discs.
    #[default]
    P3dx,
    /// No sonar (the guard is off unless `[guard] enabled = true`, then every sector is unknown).
    None,
    /// `[sensors] discs`.
    Custom,
}

impl Default for SensorsConfig {
    fn default() -> Self {
        Self { sonar: SonarKind::P3dx, discs: vec![], max_range_m: 5.0, beam_deg: 30.0 }
    }
}

impl SensorsConfig {
    /// The ring.
    pub fn layout(&self) -> SonarLayout {
        let (max, beam) = (self.max_range_m, self.beam_deg.to_radians());
        match self.sonar {
            SonarKind::P3dx => SonarLayout::from_discs(&crate::sonar::P3DX, max, beam),
            SonarKind::None => SonarLayout::none(),
            SonarKind::Custom => {
                let mut d = [Disc::default(); MAX_DISCS];
                let n = self.discs.len().min(MAX_DISCS);
                for (o, i) in d.iter_mut().zip(&self.discs) {
                    *o = Disc { x_m: i[0] / 1000.0, y_m: i[1] / 1000.0, th_rad: i[2].to_radians() };
                }
                SonarLayout::from_discs(&d[..n], max, beam)
            }
        }
    }

    pub(crate) fn validate(&self, key: &str) -> Result<(), ConfigError> {
        check::within(&format!("{key}.max_range_m"), self.max_range_m, 0.05, 100.0)?;
        check::within(&format!("{key}.beam_deg"), self.beam_deg, 0.1, 180.0)?;
        match self.sonar {
            SonarKind::Custom if self.discs.is_empty() || self.discs.len() > MAX_DISCS => Err(ConfigError::invalid(
                format!("{key}.discs"),
                format!("{} discs", self.discs.len()),
                format!("sonar = \"custom\" needs 1 to {MAX_DISCS} discs [x_mm, y_mm, th_deg]"),
            )),
            SonarKind::Custom => {
                for (i, d) in self.discs.iter().enumerate() {
                    check::within(&format!("{key}.discs[{i}][0]"), d[0], -10_000.0, 10_000.0)?;
                    check::within(&format!("{key}.discs[{i}][1]"), d[1], -10_000.0, 10_000.0)?;
                    check::within(&format!("{key}.discs[{i}][2]"), d[2], -360.0, 360.0)?;
                }
                Ok(())
            }
            _ if !self.discs.is_empty() => Err(ConfigError::invalid(
                format!("{key}.discs"),
                format!("{} discs", self.discs.len()),
                "only with sonar = \"custom\"",
            )),
            _ => Ok(()),
        }
    }
}

/// The simulated robot's world (plant-sim and the emulator).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldConfig {
    /// An ARIA map file (its LINES section): walls for the sonar and the bumpers. Relative
    /// paths are taken from the working directory. `--map` overrides it.
    pub map: Option<String>,
    /// Walls that appear at a time (an obstacle that steps into the path).
    pub appear: Vec<AppearingWall>,
    /// The sonar's range noise [mm] (standard deviation).
    pub sonar_noise_mm: Option<f64>,
    /// The sonar noise seed.
    pub sonar_seed: Option<u64>,
}

/// A wall segment that appears `at_s` seconds into the run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AppearingWall {
    /// When [s since the start].
    pub at_s: f64,
    /// `[x1, y1, x2, y2]` in mm, in the world frame (the map's).
    pub wall_mm: [f64; 4],
}

impl WorldConfig {
    pub(crate) fn validate(&self, key: &str) -> Result<(), ConfigError> {
        for (i, a) in self.appear.iter().enumerate() {
            check::within(&format!("{key}.appear[{i}].at_s"), a.at_s, 0.0, check::range::TIME_S)?;
            check::all_within(&format!("{key}.appear[{i}].wall_mm"), &a.wall_mm, -1e8, 1e8)?;
        }
        if let Some(n) = self.sonar_noise_mm {
            check::within(&format!("{key}.sonar_noise_mm"), n, 0.0, 1000.0)?;
        }
        Ok(())
    }
}
