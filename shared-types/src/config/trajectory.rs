//! Which reference trajectory h_d(t) the controller follows.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::check::{self, range};
use crate::ConfigError;

/// A reference trajectory, selected by `kind`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum TrajectoryConfig {
    /// The author's eight through `start`: x_d = R sin(2 wf t), y_d = R cos(wf t) - R.
    Eight {
        /// R [m].
        #[serde(default = "one")]
        radius: f64,
        /// wf [rad/s].
        #[serde(default = "quarter")]
        omega: f64,
        /// Where the eight starts (and crosses itself) [m].
        #[serde(default)]
        start: [f64; 2],
    },
    /// The paper's circle experiment (section 5): a circle around `center` starting at angle 0,
    /// radius `radii[0]` until `first_switch_s`, then alternating radii[1], radii[0], ... every
    /// `switch_every_s` (the reference jumps radially at each switch, as in the paper).
    Circle {
        /// Centre [m].
        #[serde(default = "circle_center")]
        center: [f64; 2],
        /// Angular rate of the reference around the centre [rad/s] (not given in the paper).
        #[serde(default = "circle_omega")]
        omega: f64,
        /// The two radii [m].
        #[serde(default = "circle_radii")]
        radii: [f64; 2],
        /// First switch [s].
        #[serde(default = "fifty")]
        first_switch_s: f64,
        /// Switch period after the first [s].
        #[serde(default = "sixty")]
        switch_every_s: f64,
    },
    /// A straight line at constant velocity.
    Line {
        /// h_d(0) [m].
        #[serde(default)]
        start: [f64; 2],
        /// h_d' [m/s].
        velocity: [f64; 2],
    },
    /// A fixed point (positioning; paper Note 1).
    Point {
        /// h_d [m].
        at: [f64; 2],
    },
    /// Timestamped waypoints `t,x,y` from a CSV file, interpolated by a natural cubic spline
    /// (continuous first and second derivatives). A relative path is taken from the scenario
    /// file's folder.
    Csv {
        /// The file.
        path: PathBuf,
    },
}

fn one() -> f64 {
    1.0
}
fn quarter() -> f64 {
    0.25
}
fn circle_center() -> [f64; 2] {
    [0.0, 0.8]
}
fn circle_omega() -> f64 {
    0.3
}
fn circle_radii() -> [f64; 2] {
    [0.8, 0.7]
}
fn fifty() -> f64 {
    50.0
}
fn sixty() -> f64 {
    60.0
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        TrajectoryConfig::Eight { radius: 1.0, omega: 0.25, start: [0.0, 0.0] }
    }
}

impl TrajectoryConfig {
    /// Checks every parameter's range, naming the key under `key`.
    pub fn validate(&self, key: &str) -> Result<(), ConfigError> {
        match self {
            TrajectoryConfig::Eight { radius, omega, start } => {
                check::within(&format!("{key}.radius"), *radius, 1e-3, 1e4)?;
                check::within(&format!("{key}.omega"), *omega, 1e-4, 10.0)?;
                check::all_within(&format!("{key}.start"), start, -range::POS_M, range::POS_M)?;
            }
            TrajectoryConfig::Circle { center, omega, radii, first_switch_s, switch_every_s } => {
                check::all_within(&format!("{key}.center"), center, -range::POS_M, range::POS_M)?;
                check::within(&format!("{key}.omega"), *omega, -10.0, 10.0)?;
                check::all_within(&format!("{key}.radii"), radii, 1e-3, 1e4)?;
                check::within(&format!("{key}.first_switch_s"), *first_switch_s, 1e-3, range::TIME_S)?;
                check::within(&format!("{key}.switch_every_s"), *switch_every_s, 1e-3, range::TIME_S)?;
            }
            TrajectoryConfig::Line { start, velocity } => {
                check::all_within(&format!("{key}.start"), start, -range::POS_M, range::POS_M)?;
                check::all_within(&format!("{key}.velocity"), velocity, -range::VEL, range::VEL)?;
            }
            TrajectoryConfig::Point { at } => check::all_within(&format!("{key}.at"), at, -range::POS_M, range::POS_M)?,
            TrajectoryConfig::Csv { .. } => {}
        }
        Ok(())
    }
}
