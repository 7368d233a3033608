//! The mission's messages on the bus: request, reply, status and the record the robot side
//! keeps, all fixed-size; and the lifecycle they report.

#[cfg(feature = "ipc")]
use iceoryx2::prelude::ZeroCopySend;

use super::*;

/// A mission's lifecycle (ROS 2 actions' and managed nodes' words where they fit).
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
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
    /// The collision guard limits or stops the robot: the mission's time is frozen (as on
    /// pause) until the way has been clear for `blocked_clear_s`; it fails after
    /// `blocked_fail_s`.
    Blocked = 7,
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
            7 => MissionState::Blocked,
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
            MissionState::Blocked => "blocked",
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

impl serde::Serialize for Text {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

impl<'de> serde::Deserialize<'de> for Text {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Text, D::Error> {
        let s = <std::borrow::Cow<'de, str>>::deserialize(d)?;
        Ok(Text::new(&s))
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
    /// Publish a controller snapshot after the next step (`<robot>/snapshot`: a recorder that
    /// just started asks for one).
    pub const SNAPSHOT: u32 = 6;
    /// A new path for the mission in force (a replanned path): it continues the motion without
    /// a stop where it can, the mission keeping its id; where it cannot (nothing moving, a turn
    /// in place at its start) it preempts as [`SEND`] does.
    pub const UPDATE: u32 = 7;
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
    /// New paths the mission took without a stop ([`op::UPDATE`]).
    pub updates: u32,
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
    /// How far the axle is from the goal of a path or goto [m] (other missions: the point of
    /// interest from the reference's end; NaN before the reference ends) ...
    pub goal_dist_m: f64,
    /// ... and the heading from the goal's, when the goal has one [rad] (else 0).
    pub goal_heading_rad: f64,
    /// The goal's position tolerance [m] ...
    pub goal_tolerance_m: f64,
    /// ... and its heading tolerance [rad] (`[controller.mission]`).
    pub heading_tolerance_rad: f64,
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
