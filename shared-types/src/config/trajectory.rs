//! Which reference trajectory h_d(t) the controller follows.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::check;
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
    pub(crate) fn validate(&self, key: &str) -> Result<(), ConfigError> {
        match self {
            TrajectoryConfig::Eight { radius, omega, start } => {
                check::positive(&format!("{key}.radius"), *radius)?;
                check::positive(&format!("{key}.omega"), *omega)?;
                check::all_finite(&format!("{key}.start"), start)?;
            }
            TrajectoryConfig::Circle { center, omega, radii, first_switch_s, switch_every_s } => {
                check::all_finite(&format!("{key}.center"), center)?;
                check::finite(&format!("{key}.omega"), *omega)?;
                check::positive(&format!("{key}.radii[0]"), radii[0])?;
                check::positive(&format!("{key}.radii[1]"), radii[1])?;
                check::positive(&format!("{key}.first_switch_s"), *first_switch_s)?;
                check::positive(&format!("{key}.switch_every_s"), *switch_every_s)?;
            }
            TrajectoryConfig::Line { start, velocity } => {
                check::all_finite(&format!("{key}.start"), start)?;
                check::all_finite(&format!("{key}.velocity"), velocity)?;
            }
            TrajectoryConfig::Point { at } => check::all_finite(&format!("{key}.at"), at)?,
            TrajectoryConfig::Csv { .. } => {}
        }
        Ok(())
    }
}
