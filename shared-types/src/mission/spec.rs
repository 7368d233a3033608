//! The mission as a user writes it ([`MissionSpec`]), and its validation.

use serde::{Deserialize, Serialize};

use crate::config::TrajectoryConfig;
use crate::error::Shown;

/// Points a mission may carry (waypoints or timed rows).
pub const MAX_POINTS: usize = 2048;
/// Bytes of an encoded mission in a request.
pub const MISSION_BYTES: usize = 64 * 1024;
/// Bytes of a reason or a name in the fixed-size messages.
pub const TEXT_BYTES: usize = 192;

/// Where a mission's coordinates are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MissionFrame {
    /// Relative to the robot when the mission starts: the origin at its point of interest h,
    /// x along its heading (REP 103: x forward, y left).
    #[default]
    Relative,
    /// In the odometry frame of the robot's current epoch.
    Absolute,
}

/// A waypoint path: the point of interest passes through every waypoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathSpec {
    /// `[x, y]` or `[x, y, heading]` [m, m, rad]; a heading makes the robot turn to it there.
    pub waypoints: Vec<Vec<f64>>,
}

/// A timed trajectory: `[t, x, y]` rows [s, m, m], times strictly increasing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimedSpec {
    /// The rows.
    pub points: Vec<[f64; 3]>,
}

/// Go to a pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GotoSpec {
    /// x [m].
    pub x: f64,
    /// y [m].
    pub y: f64,
    /// The heading to turn to there [rad] (none: the heading of the approach).
    #[serde(default)]
    pub heading: Option<f64>,
}

/// Hold the point of interest where it is.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HoldSpec {
    /// For how long [s] (none: until cancelled or preempted).
    #[serde(default)]
    pub duration_s: Option<f64>,
}

/// A mission as a user writes it.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionSpec {
    /// A name for people (at most 31 bytes are kept in the status).
    #[serde(default)]
    pub name: String,
    /// Where the coordinates are.
    #[serde(default)]
    pub frame: MissionFrame,
    /// Queue behind the mission in force instead of preempting it.
    #[serde(default)]
    pub queue: bool,
    /// A built-in trajectory.
    #[serde(default, with = "trajectory_on_the_wire")]
    pub trajectory: Option<TrajectoryConfig>,
    /// A waypoint path.
    #[serde(default)]
    pub path: Option<PathSpec>,
    /// A timed trajectory.
    #[serde(default)]
    pub timed: Option<TimedSpec>,
    /// A pose to go to.
    #[serde(default)]
    pub goto: Option<GotoSpec>,
    /// Hold still.
    #[serde(default)]
    pub hold: Option<HoldSpec>,
    /// Set by the controller when a path took over from a motion ([`super::op::UPDATE`]): the
    /// reference h_d and its velocity then `[x, y, vx, vy]`, in the controller's frame, so
    /// that a restarted controller rebuilds the same reference from the kept record.
    #[serde(default)]
    pub continue_from: Option<[f64; 4]>,
}

/// Why a mission cannot be taken (before any geometry is looked at).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MissionError {
    /// Not exactly one kind.
    #[error("a mission has exactly one of trajectory, path, timed, goto, hold; this one has {0}")]
    Kinds(usize),
    /// Too many points.
    #[error("{what} has {n} points; at most {MAX_POINTS} are taken")]
    TooMany {
        /// Which list.
        what: &'static str,
        /// How many.
        n: usize,
    },
    /// A value that is not a finite number, or out of its range.
    #[error("{key} = {value} is invalid: {allowed}")]
    Invalid {
        /// Which field.
        key: String,
        /// The value.
        value: String,
        /// What would be taken.
        allowed: String,
    },
    /// The bytes on the bus do not decode.
    #[error("the mission's bytes do not decode: {0}")]
    Decode(String),
    /// The mission does not fit a request.
    #[error("the mission takes {0} bytes encoded; a request carries at most {MISSION_BYTES}")]
    TooLarge(usize),
    /// The file could not be read or parsed.
    #[error("{0}")]
    File(String),
}

fn invalid(key: impl Into<String>, value: impl Shown, allowed: &str) -> MissionError {
    MissionError::Invalid { key: key.into(), value: value.shown(), allowed: allowed.into() }
}

fn finite(key: impl Into<String>, v: f64, lim: f64) -> Result<(), MissionError> {
    if v.is_finite() && v.abs() <= lim {
        Ok(())
    } else {
        Err(invalid(key, v, &format!("must be a finite number within +-{lim}")))
    }
}

impl MissionSpec {
    /// Which kind it is (after [`MissionSpec::validate`]).
    pub fn kind(&self) -> MissionKind {
        match () {
            _ if self.trajectory.is_some() => MissionKind::Trajectory,
            _ if self.path.is_some() => MissionKind::Path,
            _ if self.timed.is_some() => MissionKind::Timed,
            _ if self.goto.is_some() => MissionKind::Goto,
            _ => MissionKind::Hold,
        }
    }

    /// Checks what can be checked without the robot: one kind, the sizes, every number finite
    /// and within its range, a timed trajectory's times increasing. Errors name the field.
    pub fn validate(&self) -> Result<(), MissionError> {
        let kinds = [
            self.trajectory.is_some(),
            self.path.is_some(),
            self.timed.is_some(),
            self.goto.is_some(),
            self.hold.is_some(),
        ];
        let n = kinds.iter().filter(|k| **k).count();
        if n != 1 {
            return Err(MissionError::Kinds(n));
        }
        const POS: f64 = 1e4;
        if let Some(c) = &self.continue_from {
            if self.path.is_none() || !c.iter().all(|v| v.is_finite() && v.abs() <= POS) {
                return Err(invalid("continue_from", format!("{c:?}"), "finite numbers, with a path"));
            }
        }
        if let Some(t) = &self.trajectory {
            if matches!(t, TrajectoryConfig::Csv { .. }) {
                return Err(invalid(
                    "trajectory.kind",
                    "csv",
                    "send a CSV as a `timed` mission (the client reads the file)",
                ));
            }
            t.validate("trajectory").map_err(|e| MissionError::File(e.to_string()))?;
        }
        if let Some(p) = &self.path {
            if p.waypoints.is_empty() {
                return Err(invalid("path.waypoints", "[]", "needs at least one waypoint"));
            }
            if p.waypoints.len() > MAX_POINTS {
                return Err(MissionError::TooMany { what: "path.waypoints", n: p.waypoints.len() });
            }
            for (i, w) in p.waypoints.iter().enumerate() {
                if !(2..=3).contains(&w.len()) {
                    return Err(invalid(
                        format!("path.waypoints[{i}]"),
                        format!("{w:?}"),
                        "must be [x, y] or [x, y, heading]",
                    ));
                }
                for (j, v) in w.iter().enumerate() {
                    let lim = if j == 2 { 1e3 } else { POS };
                    finite(format!("path.waypoints[{i}][{j}]"), *v, lim)?;
                }
            }
        }
        if let Some(t) = &self.timed {
            if t.points.len() < 2 {
                return Err(invalid("timed.points", t.points.len(), "needs at least 2 rows"));
            }
            if t.points.len() > MAX_POINTS {
                return Err(MissionError::TooMany { what: "timed.points", n: t.points.len() });
            }
            for (i, p) in t.points.iter().enumerate() {
                finite(format!("timed.points[{i}].t"), p[0], 1e6)?;
                finite(format!("timed.points[{i}].x"), p[1], POS)?;
                finite(format!("timed.points[{i}].y"), p[2], POS)?;
                if i > 0 && p[0] <= t.points[i - 1][0] {
                    return Err(invalid(format!("timed.points[{i}].t"), p[0], "times must increase strictly"));
                }
            }
        }
        if let Some(g) = &self.goto {
            finite("goto.x", g.x, POS)?;
            finite("goto.y", g.y, POS)?;
            if let Some(h) = g.heading {
                finite("goto.heading", h, 1e3)?;
            }
        }
        if let Some(HoldSpec { duration_s: Some(d) }) = &self.hold {
            if !(d.is_finite() && *d > 0.0 && *d <= 1e6) {
                return Err(invalid("hold.duration_s", d, "must be within (0, 1e6] s"));
            }
        }
        Ok(())
    }

    /// Reads a mission file: TOML, or JSON when it ends in `.json`. Errors name the file.
    pub fn from_file(path: &std::path::Path) -> Result<MissionSpec, MissionError> {
        let text = std::fs::read_to_string(path).map_err(|e| MissionError::File(format!("{}: {e}", path.display())))?;
        let spec: MissionSpec = if path.extension().is_some_and(|e| e == "json") {
            serde_json::from_str(&text).map_err(|e| MissionError::File(format!("{}: {e}", path.display())))?
        } else {
            toml::from_str(&text).map_err(|e| MissionError::File(format!("{}: {e}", path.display())))?
        };
        spec.validate().map_err(|e| MissionError::File(format!("{}: {e}", path.display())))?;
        Ok(spec)
    }

    /// The mission as the bytes of a request.
    pub fn encode(&self, out: &mut [u8; MISSION_BYTES]) -> Result<usize, MissionError> {
        match postcard::to_slice(self, &mut out[..]) {
            Ok(used) => Ok(used.len()),
            Err(_) => Err(MissionError::TooLarge(postcard::to_allocvec(self).map_or(usize::MAX, |v| v.len()))),
        }
    }

    /// A mission from a request's bytes, validated.
    pub fn decode(bytes: &[u8]) -> Result<MissionSpec, MissionError> {
        let spec: MissionSpec = postcard::from_bytes(bytes).map_err(|e| MissionError::Decode(e.to_string()))?;
        spec.validate()?;
        Ok(spec)
    }
}

/// The kind of a mission, as the status reports it.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum MissionKind {
    /// A built-in trajectory (the scenario's default mission is one).
    Trajectory = 1,
    /// A waypoint path.
    Path = 2,
    /// A timed trajectory.
    Timed = 3,
    /// Go to a pose.
    Goto = 4,
    /// Hold.
    Hold = 5,
}

impl MissionKind {
    /// The kind's name.
    pub fn name(code: u32) -> &'static str {
        match code {
            1 => "trajectory",
            2 => "path",
            3 => "timed",
            4 => "goto",
            5 => "hold",
            _ => "none",
        }
    }
}

/// `[trajectory]` is an internally tagged enum (`kind = "eight"`), which a file reads but
/// postcard (not self-describing) cannot: on the wire it travels as its JSON text.
mod trajectory_on_the_wire {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use crate::config::TrajectoryConfig;

    pub fn serialize<S: Serializer>(t: &Option<TrajectoryConfig>, s: S) -> Result<S::Ok, S::Error> {
        if s.is_human_readable() {
            return t.serialize(s);
        }
        let text = t.as_ref().map(serde_json::to_string).transpose().map_err(serde::ser::Error::custom)?;
        text.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<TrajectoryConfig>, D::Error> {
        if d.is_human_readable() {
            return Option::<TrajectoryConfig>::deserialize(d);
        }
        let text = Option::<String>::deserialize(d)?;
        text.map(|t| serde_json::from_str(&t).map_err(serde::de::Error::custom)).transpose()
    }
}
