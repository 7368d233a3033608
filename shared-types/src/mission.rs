//! Missions: the work a running controller is given, as a file (TOML or JSON), as the
//! controller's request on the bus, and as its status.
//!
//! A [`MissionSpec`] says what to follow and in which frame; exactly one of its kinds is set:
//! a built-in `trajectory` (eight, circle, line, point), a waypoint `path`, a `timed` trajectory
//! (`t, x, y` rows, as a CSV gives them), a `goto` pose, or a `hold`. On the bus it travels
//! postcard-encoded inside a fixed-size [`MissionRequest`], so that a client can never make the
//! controller read past what it sent; the controller validates every field again.
//!
//! ```toml
//! name = "square"
//! frame = "relative"          # relative to the robot's pose at the start (default) | absolute
//! queue = false               # false: preempt the mission in force (default); true: queue it
//! [path]
//! waypoints = [[1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0, 3.14159]]   # (x, y[, heading])
//! ```

#[cfg(feature = "ipc")]
use iceoryx2::prelude::ZeroCopySend;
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
    #[serde(default)]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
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

/// A mission's lifecycle (ROS 2 actions' and managed nodes' words where they fit).
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissionState {
    /// No mission: the robot holds still.
    Idle = 0,
    /// Accepted, waiting behind the mission in force.
    Queued = 1,
    /// Being followed.
    Active = 2,
    /// Coming to rest along the limits, then held with its time frozen.
    Paused = 3,
    /// Reached its end.
    Succeeded = 4,
    /// Cancelled (or preempted): brought to rest along the limits.
    Cancelled = 5,
    /// Could not be followed: the robot was stopped.
    Failed = 6,
}

impl MissionState {
    /// From the wire code.
    pub fn from_code(c: u32) -> MissionState {
        match c {
            1 => MissionState::Queued,
            2 => MissionState::Active,
            3 => MissionState::Paused,
            4 => MissionState::Succeeded,
            5 => MissionState::Cancelled,
            6 => MissionState::Failed,
            _ => MissionState::Idle,
        }
    }

    /// The state's name.
    pub fn name(self) -> &'static str {
        match self {
            MissionState::Idle => "idle",
            MissionState::Queued => "queued",
            MissionState::Active => "active",
            MissionState::Paused => "paused",
            MissionState::Succeeded => "succeeded",
            MissionState::Cancelled => "cancelled",
            MissionState::Failed => "failed",
        }
    }

    /// Whether the mission is over.
    pub fn is_terminal(self) -> bool {
        matches!(self, MissionState::Succeeded | MissionState::Cancelled | MissionState::Failed)
    }
}

/// Fixed-size UTF-8 text in a message (cut at a character boundary, NUL-padded).
#[repr(C)]
#[derive(Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend))]
pub struct Text {
    len: u32,
    bytes: [u8; TEXT_BYTES],
}

impl Default for Text {
    fn default() -> Self {
        Text { len: 0, bytes: [0; TEXT_BYTES] }
    }
}

impl Text {
    /// `s`, cut to fit.
    pub fn new(s: &str) -> Text {
        let mut n = s.len().min(TEXT_BYTES);
        while !s.is_char_boundary(n) {
            n -= 1;
        }
        let mut t = Text { len: n as u32, ..Text::default() };
        t.bytes[..n].copy_from_slice(&s.as_bytes()[..n]);
        t
    }

    /// The text (empty if the bytes are not UTF-8: it came from outside).
    pub fn as_str(&self) -> &str {
        std::str::from_utf8(&self.bytes[..(self.len as usize).min(TEXT_BYTES)]).unwrap_or("")
    }
}

impl std::fmt::Debug for Text {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

/// What a request asks.
pub mod op {
    /// A new mission (the bytes are its postcard-encoded [`super::MissionSpec`]).
    pub const SEND: u32 = 1;
    /// Pause the mission in force.
    pub const PAUSE: u32 = 2;
    /// Resume it.
    pub const RESUME: u32 = 3;
    /// Cancel it (and every queued one with `len = 1` and `bytes[0] = 1`).
    pub const CANCEL: u32 = 4;
    /// Just the status.
    pub const STATUS: u32 = 5;
}

/// A request to the controller's mission service (`<robot>/mission`).
#[repr(C)]
#[derive(Clone, Copy)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("pioneer::MissionRequest"))]
pub struct MissionRequest {
    /// Chosen by the client, echoed in the reply.
    pub request_id: u64,
    /// One of [`op`].
    pub op: u32,
    /// Bytes used in `bytes`.
    pub len: u32,
    /// The encoded mission for [`op::SEND`].
    pub bytes: [u8; MISSION_BYTES],
}

impl std::fmt::Debug for MissionRequest {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MissionRequest")
            .field("request_id", &self.request_id)
            .field("op", &self.op)
            .field("len", &self.len)
            .finish_non_exhaustive()
    }
}

impl MissionRequest {
    /// A request without a mission.
    pub fn simple(request_id: u64, op: u32) -> MissionRequest {
        MissionRequest { request_id, op, len: 0, bytes: [0; MISSION_BYTES] }
    }

    /// A request to follow `spec`.
    pub fn send(request_id: u64, spec: &MissionSpec) -> Result<MissionRequest, MissionError> {
        let mut r = MissionRequest::simple(request_id, op::SEND);
        r.len = spec.encode(&mut r.bytes)? as u32;
        Ok(r)
    }

    /// The mission's bytes (bounded by the buffer, whatever `len` claims).
    pub fn mission_bytes(&self) -> &[u8] {
        &self.bytes[..(self.len as usize).min(MISSION_BYTES)]
    }
}

/// The controller's answer to a request.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("pioneer::MissionReply"))]
pub struct MissionReply {
    /// The request's id.
    pub request_id: u64,
    /// The mission concerned (0: none).
    pub mission_id: u64,
    /// Accepted (1) or refused (0).
    pub accepted: u32,
    /// The mission's state after the request.
    pub state: u32,
    /// Why it was refused, or what was done.
    pub reason: Text,
}

/// The mission in force and its progress (`<robot>/mission/status`, history 1).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("pioneer::MissionStatus"))]
pub struct MissionStatus {
    /// Monotonic time [ns].
    pub timestamp_ns: u64,
    /// The mission's id (0: none).
    pub mission_id: u64,
    /// [`MissionState`] code.
    pub state: u32,
    /// [`MissionKind`] code (0: none).
    pub kind: u32,
    /// Missions waiting behind it.
    pub queued: u32,
    /// Explicit padding.
    pub _pad: u32,
    /// Share of the mission done, in [0, 1] (NaN for an endless trajectory).
    pub fraction: f64,
    /// Distance error now [m].
    pub dist_error_m: f64,
    /// Mean distance error over the mission [m].
    pub mean_dist_error_m: f64,
    /// Mission time left [s] (infinite for an endless trajectory).
    pub time_left_s: f64,
    /// Mission time elapsed [s] (frozen while paused).
    pub elapsed_s: f64,
    /// The mission's name.
    pub name: Text,
    /// Why it ended (failed, cancelled), or empty.
    pub reason: Text,
}

/// The mission in force, as the controller hands it to the robot side to keep
/// (`<robot>/mission/record`) and gets it back from after a restart (`<robot>/mission/kept`):
/// enough to continue it where the robot side's session is.
#[repr(C)]
#[derive(Clone, Copy)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("pioneer::MissionRecord"))]
pub struct MissionRecord {
    /// Monotonic time it was made [ns].
    pub timestamp_ns: u64,
    /// The robot side's session it belongs to.
    pub session_start_ns: u64,
    /// The mission's id.
    pub mission_id: u64,
    /// The next id the controller would give.
    pub next_id: u64,
    /// [`MissionState`] code.
    pub state: u32,
    /// Bytes used in `bytes`.
    pub len: u32,
    /// The frame the mission was anchored in: (x, y, psi) of its origin.
    pub anchor: [f64; 3],
    /// The time map: session time and mission time at its last change, the rate then, the
    /// rate's slope and target, and the mission's end time.
    pub timing: [f64; 6],
    /// The accepted mission, encoded.
    pub bytes: [u8; MISSION_BYTES],
}

impl std::fmt::Debug for MissionRecord {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MissionRecord")
            .field("session_start_ns", &self.session_start_ns)
            .field("mission_id", &self.mission_id)
            .field("state", &self.state)
            .field("len", &self.len)
            .finish_non_exhaustive()
    }
}

impl Default for MissionRecord {
    fn default() -> Self {
        MissionRecord {
            timestamp_ns: 0,
            session_start_ns: 0,
            mission_id: 0,
            next_id: 0,
            state: 0,
            len: 0,
            anchor: [0.0; 3],
            timing: [0.0; 6],
            bytes: [0; MISSION_BYTES],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> MissionSpec {
        MissionSpec {
            name: "square".into(),
            path: Some(PathSpec { waypoints: vec![vec![1.0, 0.0], vec![1.0, 1.0], vec![0.0, 1.0, 3.0]] }),
            ..Default::default()
        }
    }

    #[test]
    fn a_mission_round_trips_through_a_request() {
        let r = MissionRequest::send(7, &square()).unwrap();
        assert_eq!(MissionSpec::decode(r.mission_bytes()).unwrap(), square());
    }

    #[test]
    fn bad_missions_are_refused_naming_the_field() {
        let mut m = square();
        m.path.as_mut().unwrap().waypoints[1][0] = f64::NAN;
        assert!(m.validate().unwrap_err().to_string().contains("path.waypoints[1][0]"));
        let mut m = square();
        m.hold = Some(HoldSpec::default());
        assert_eq!(m.validate().unwrap_err(), MissionError::Kinds(2));
        let m = MissionSpec {
            timed: Some(TimedSpec { points: vec![[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]] }),
            ..Default::default()
        };
        assert!(m.validate().unwrap_err().to_string().contains("timed.points[1].t"));
        let m = MissionSpec {
            path: Some(PathSpec { waypoints: vec![vec![0.0, 0.0]; MAX_POINTS + 1] }),
            ..Default::default()
        };
        assert!(matches!(m.validate(), Err(MissionError::TooMany { .. })));
    }

    #[test]
    fn garbage_bytes_are_refused_not_panicked_on() {
        for bytes in [&[][..], &[1, 2, 3][..], &[0xff; 64][..]] {
            assert!(MissionSpec::decode(bytes).is_err());
        }
        let mut r = MissionRequest::simple(1, op::SEND);
        r.len = u32::MAX;
        assert_eq!(r.mission_bytes().len(), MISSION_BYTES, "len is bounded by the buffer");
    }

    #[test]
    fn a_mission_file_in_toml_and_json() {
        let dir = std::env::temp_dir();
        let t = dir.join(format!("m-{}.toml", std::process::id()));
        std::fs::write(&t, "name = \"sq\"\n[path]\nwaypoints = [[1.0, 0.0], [1.0, 1.0]]\n").unwrap();
        assert_eq!(MissionSpec::from_file(&t).unwrap().kind(), MissionKind::Path);
        let j = dir.join(format!("m-{}.json", std::process::id()));
        std::fs::write(&j, r#"{"goto": {"x": 1.0, "y": 2.0}}"#).unwrap();
        assert_eq!(MissionSpec::from_file(&j).unwrap().kind(), MissionKind::Goto);
        std::fs::write(&j, r#"{"goto": {"x": 1.0}}"#).unwrap();
        assert!(MissionSpec::from_file(&j).unwrap_err().to_string().contains(".json"));
        let _ = (std::fs::remove_file(t), std::fs::remove_file(j));
    }

    #[test]
    fn text_is_cut_at_a_character_boundary() {
        let long = "é".repeat(200);
        let t = Text::new(&long);
        assert!(t.as_str().len() <= TEXT_BYTES && t.as_str().chars().all(|c| c == 'é'));
    }
}
