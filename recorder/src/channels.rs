//! The channels of the MCAP export and the live view, as JSON: what each record becomes
//! (`Converter`), written straight into one reused buffer (`Messages`), with the latency pairing
//! in a fixed ring and the reference path so far in a fixed room (`PathTrace`). Once warm,
//! nothing here allocates per message (`tests/tests/alloc.rs`).
//!
//! Channels:
//! - `/robot/pose` (`foxglove.PoseInFrame`, frame `world`): the robot's point of interest h
//!   from each state, heading psi;
//! - `/reference/pose` (`foxglove.PoseInFrame`): the reference h_d of each step;
//! - `/reference/path` (`foxglove.PosesInFrame`): the whole reference path (the export: once,
//!   at the first step; the live view: the path so far, every second);
//! - `/state`, `/cmd`, `/telemetry`, `/diagnostics`: every field, plottable (`pioneer.*`
//!   schemas);
//! - `/latency`: per answered state, the state-to-command round trip [us] and the controller's
//!   compute time [us];
//! - `/ranges` (`pioneer.Ranges`): each period's sonar ranges by disc and the bumpers;
//!   `/ranges/echoes` (`foxglove.PosesInFrame`, frame `world`): where the echoes are, each on
//!   its disc's axis, placed with the robot's last pose (the 3D panel draws them about it).

pub use ros2_msgs::odometry::TimeMap;
use serde::Serialize;

use crate::fields;
use crate::record::Record;

#[derive(Debug, Clone, Copy, Serialize)]
struct Stamp {
    sec: u64,
    nsec: u64,
}

/// A Foxglove `time` from a monotonic time [ns] on the Unix clock through `clock` (Foxglove
/// shows a stamp as a date: a monotonic one would be in 1970).
fn stamp(clock: &TimeMap, mono_ns: u64) -> Stamp {
    let ns = clock.unix_ns_u64(mono_ns);
    Stamp { sec: ns / 1_000_000_000, nsec: ns % 1_000_000_000 }
}

#[derive(Debug, Clone, Copy, Serialize)]
struct Vec3 {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Debug, Clone, Copy, Serialize)]
struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

/// The pose of a planar robot as a Foxglove pose (z = 0, yaw about z).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Pose {
    position: Vec3,
    orientation: Quaternion,
}

/// The pose at (x, y) heading `yaw`.
pub fn pose(x: f64, y: f64, yaw: f64) -> Pose {
    let (s, c) = (yaw / 2.0).sin_cos();
    Pose { position: Vec3 { x, y, z: 0.0 }, orientation: Quaternion { x: 0.0, y: 0.0, z: s, w: c } }
}

/// foxglove.PoseInFrame.
#[derive(Debug, Clone, Copy, Serialize)]
struct PoseInFrame {
    timestamp: Stamp,
    frame_id: &'static str,
    pose: Pose,
}

/// foxglove.PosesInFrame over a path's points, at most 2000 of them (serialised as they are
/// taken, nothing collected).
struct PosesInFrame<'a> {
    timestamp: Stamp,
    h_d: &'a [[f64; 2]],
}

impl Serialize for PosesInFrame<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let stride = self.h_d.len().div_ceil(2000).max(1);
        let poses = Seq(self.h_d.iter().step_by(stride).map(|p| pose(p[0], p[1], 0.0)));
        let mut st = s.serialize_struct("PosesInFrame", 3)?;
        st.serialize_field("timestamp", &self.timestamp)?;
        st.serialize_field("frame_id", "world")?;
        st.serialize_field("poses", &poses)?;
        st.end()
    }
}

/// foxglove.PosesInFrame of a period's echoes in the world frame: each echo on its disc's
/// axis, from the robot's axle pose (x, y, psi); facing along the beam.
struct Echoes<'a> {
    timestamp: Stamp,
    robot: (f64, f64, f64),
    readings: &'a [shared_types::RangeReading],
}

impl Serialize for Echoes<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let (x, y, psi) = self.robot;
        let (sn, cs) = psi.sin_cos();
        let echo = |r: &&shared_types::RangeReading| r.status == shared_types::messages::RANGE_ECHO;
        let poses = Seq(self.readings.iter().filter(echo).map(move |r| {
            let (bx, by) = (r.x_m + r.range_m * r.th_rad.cos(), r.y_m + r.range_m * r.th_rad.sin());
            pose(x + cs * bx - sn * by, y + sn * bx + cs * by, psi + r.th_rad)
        }));
        let mut st = s.serialize_struct("PosesInFrame", 3)?;
        st.serialize_field("timestamp", &self.timestamp)?;
        st.serialize_field("frame_id", "world")?;
        st.serialize_field("poses", &poses)?;
        st.end()
    }
}

/// An iterator serialised as a sequence.
struct Seq<I>(I);

impl<I: Iterator<Item = Pose> + Clone> Serialize for Seq<I> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.0.clone())
    }
}

const TIME: &str =
    r#"{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0}}}"#;
const VEC3: &str =
    r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}}"#;
const QUAT: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}"#;

fn pose_schema() -> String {
    format!(r#"{{"type":"object","properties":{{"position":{VEC3},"orientation":{QUAT}}}}}"#)
}

/// foxglove.PoseInFrame as JSON Schema.
fn pose_in_frame_schema() -> String {
    format!(
        r#"{{"title":"foxglove.PoseInFrame","type":"object","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"pose":{}}}}}"#,
        pose_schema()
    )
}

/// foxglove.PosesInFrame as JSON Schema.
fn poses_in_frame_schema() -> String {
    format!(
        r#"{{"title":"foxglove.PosesInFrame","type":"object","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"poses":{{"type":"array","items":{}}}}}}}"#,
        pose_schema()
    )
}

/// The channels: topic, schema name, schema.
pub fn channels() -> Vec<(&'static str, &'static str, String)> {
    vec![
        ("/robot/pose", "foxglove.PoseInFrame", pose_in_frame_schema()),
        ("/reference/pose", "foxglove.PoseInFrame", pose_in_frame_schema()),
        ("/reference/path", "foxglove.PosesInFrame", poses_in_frame_schema()),
        ("/ranges/echoes", "foxglove.PosesInFrame", poses_in_frame_schema()),
        ("/state", "pioneer.RobotState", fields::schema("pioneer.RobotState", &fields::state(&Default::default()))),
        (
            "/cmd",
            "pioneer.VelocityCommand",
            fields::schema("pioneer.VelocityCommand", &fields::command(&Default::default())),
        ),
        (
            "/telemetry",
            "pioneer.Telemetry",
            fields::schema("pioneer.Telemetry", &fields::telemetry(&Default::default())),
        ),
        (
            "/diagnostics",
            "pioneer.Diagnostics",
            fields::schema("pioneer.Diagnostics", &fields::diagnostics(&Default::default())),
        ),
        (
            "/ranges",
            "pioneer.Ranges",
            fields::schema(
                "pioneer.Ranges",
                &fields::ranges(&Default::default(), &[0.0; shared_types::sonar::MAX_DISCS]),
            ),
        ),
        ("/latency", "pioneer.Latency", fields::schema("pioneer.Latency", &latency_fields(0, 0.0, 0.0))),
    ]
}

/// The fields of the latency message of state `state_seq`: its round trip and the controller's
/// compute time [us].
fn latency_fields(state_seq: u64, round_trip_us: f64, compute_us: f64) -> [fields::Field<'static>; 3] {
    use fields::Value::{F, U};
    [("state_seq", U(state_seq)), ("round_trip_us", F(round_trip_us)), ("compute_us", F(compute_us))]
}

/// Messages in one reused buffer: the converter appends each message's JSON, the caller reads
/// them and clears. Once the buffer has grown to a cycle's size nothing is allocated again (the
/// live view at 10 Hz and more: `tests/tests/alloc.rs`).
#[derive(Debug, Default)]
pub struct Messages {
    buf: Vec<u8>,
    /// Topic, log time [ns], publish time [ns], the message's bytes in `buf`.
    items: Vec<(&'static str, u64, u64, std::ops::Range<usize>)>,
}

impl Messages {
    /// Room for `messages` messages of `bytes` bytes in all.
    pub fn with_capacity(messages: usize, bytes: usize) -> Self {
        Messages { buf: Vec::with_capacity(bytes), items: Vec::with_capacity(messages) }
    }

    /// Forgets the messages, keeping the room.
    pub fn clear(&mut self) {
        self.buf.clear();
        self.items.clear();
    }

    /// How many messages there are.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Each message: topic, log time [ns], publish time [ns], JSON.
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, u64, u64, &[u8])> + '_ {
        self.items.iter().map(|(t, l, p, r)| (*t, *l, *p, &self.buf[r.clone()]))
    }

    /// Appends `value` as the JSON of one message.
    pub fn push(&mut self, topic: &'static str, log_time: u64, publish_time: u64, value: &impl Serialize) {
        let start = self.buf.len();
        // writing into a Vec fails only if a Serialize impl does; such a message is left out
        if serde_json::to_writer(&mut self.buf, value).is_ok() {
            self.items.push((topic, log_time, publish_time, start..self.buf.len()));
        } else {
            self.buf.truncate(start);
        }
    }
}

/// Entries kept for pairing (older ones never pair: stop commands, lost states).
const PAIRING: usize = 4096;

/// A map from state seq to a time [ns] over the latest [`PAIRING`] seqs: a fixed ring, the slot
/// of seq `k` is `k % PAIRING` and holds `k` (a newer seq overwrites an older one).
#[derive(Debug)]
struct Pairing(Box<[Option<(u64, u64)>]>);

impl Pairing {
    fn new() -> Self {
        Pairing(vec![None; PAIRING].into_boxed_slice())
    }
    fn slot(&mut self, k: u64) -> &mut Option<(u64, u64)> {
        &mut self.0[(k % PAIRING as u64) as usize]
    }
    fn get(&mut self, k: u64) -> Option<u64> {
        self.slot(k).filter(|(s, _)| *s == k).map(|(_, v)| v)
    }
    fn insert(&mut self, k: u64, v: u64) {
        *self.slot(k) = Some((k, v));
    }
    fn remove(&mut self, k: u64) {
        if self.get(k).is_some() {
            *self.slot(k) = None;
        }
    }
}

/// Turns records into messages one by one, as they come (the live view) or from a file.
#[derive(Debug)]
pub struct Converter {
    a: f64,
    /// Recorded states' stamps by seq.
    state_at: Pairing,
    /// Per state: the answering command's stamp and the step's compute time, whichever came
    /// first; the latency message goes out when both are known.
    cmd_at: Pairing,
    compute: Pairing,
    /// The last state's axle pose (x, y, psi): where the echoes are drawn from.
    robot: Option<(f64, f64, f64)>,
    /// The messages' stamps on the Unix clock.
    clock: TimeMap,
}

impl Converter {
    /// `a` places the point of interest ahead of the axle (the pose channel shows h, as the
    /// reference does).
    /// The messages' `timestamp`s are the records' monotonic times mapped through `clock` onto
    /// the Unix clock (the recording's clock record, or the live view's clocks at start).
    pub fn new(a: f64, clock: TimeMap) -> Self {
        Self { a, state_at: Pairing::new(), cmd_at: Pairing::new(), compute: Pairing::new(), robot: None, clock }
    }

    fn latency(&mut self, seq: u64, log_time: u64, out: &mut Messages) {
        let (Some(ts), Some(cmd), Some(c)) = (self.state_at.get(seq), self.cmd_at.get(seq), self.compute.get(seq))
        else {
            return;
        };
        self.cmd_at.remove(seq);
        self.compute.remove(seq);
        // lock-step and time-scaled runs stamp states with simulated time: no round trip
        if cmd >= ts && cmd - ts < 10_000_000_000 {
            let f = latency_fields(seq, (cmd - ts) as f64 / 1e3, c as f64 / 1e3);
            out.push("/latency", log_time, cmd, &fields::Json(&f));
        }
    }

    /// Appends the messages of one record to `out`.
    pub fn convert(&mut self, r: &Record, out: &mut Messages) {
        match r {
            Record::State { rx_ns, msg: m } => {
                self.state_at.insert(m.seq, m.timestamp_ns);
                self.robot = Some((m.x, m.y, m.psi));
                let (hx, hy) = (m.x + self.a * m.psi.cos(), m.y + self.a * m.psi.sin());
                let p = PoseInFrame {
                    timestamp: stamp(&self.clock, m.timestamp_ns),
                    frame_id: "world",
                    pose: pose(hx, hy, m.psi),
                };
                out.push("/robot/pose", *rx_ns, m.timestamp_ns, &p);
                out.push("/state", *rx_ns, m.timestamp_ns, &fields::Json(&fields::state(m)));
            }
            Record::Command { rx_ns, msg: m } => {
                out.push("/cmd", *rx_ns, m.timestamp_ns, &fields::Json(&fields::command(m)));
                if self.state_at.get(m.state_seq).is_some() && self.cmd_at.get(m.state_seq).is_none() {
                    self.cmd_at.insert(m.state_seq, m.timestamp_ns);
                    self.latency(m.state_seq, *rx_ns, out);
                }
            }
            Record::Telemetry { rx_ns, msg: m } => {
                let p = PoseInFrame {
                    timestamp: stamp(&self.clock, m.timestamp_ns),
                    frame_id: "world",
                    pose: pose(m.h_d[0], m.h_d[1], 0.0),
                };
                out.push("/reference/pose", *rx_ns, m.timestamp_ns, &p);
                out.push("/telemetry", *rx_ns, m.timestamp_ns, &fields::Json(&fields::telemetry(m)));
                self.compute.insert(m.state_seq, m.compute_ns);
                self.latency(m.state_seq, *rx_ns, out);
            }
            Record::Diagnostics { rx_ns, msg: m } => {
                out.push("/diagnostics", *rx_ns, m.timestamp_ns, &fields::Json(&fields::diagnostics(m)))
            }
            Record::Ranges { rx_ns, msg: m } => {
                let mut by_disc = [0.0; shared_types::sonar::MAX_DISCS];
                fields::ranges_by_disc(m, &mut by_disc);
                out.push("/ranges", *rx_ns, m.timestamp_ns, &fields::Json(&fields::ranges(m, &by_disc)));
                if let Some(robot) = self.robot {
                    let e = Echoes { timestamp: stamp(&self.clock, m.timestamp_ns), robot, readings: m.used() };
                    out.push("/ranges/echoes", *rx_ns, m.timestamp_ns, &e);
                }
            }
            Record::Header(_) | Record::Clock { .. } | Record::Snapshot { .. } => {}
        }
    }
}

/// Appends the reference path as one `foxglove.PosesInFrame` from the steps' h_d (at most 2000
/// poses), logged at the monotonic time `at` [ns], stamped with it on the Unix clock.
pub fn reference_path(h_d: &[[f64; 2]], at: u64, clock: &TimeMap, out: &mut Messages) {
    out.push("/reference/path", at, at, &PosesInFrame { timestamp: stamp(clock, at), h_d });
}

/// The reference path so far in a fixed room: when it fills, every other point is dropped and
/// the steps are taken half as often from then on (the live view's `/reference/path`).
#[derive(Debug)]
pub struct PathTrace {
    points: Vec<[f64; 2]>,
    /// One point per `stride` steps.
    stride: u64,
    seen: u64,
}

impl PathTrace {
    /// Room for `room` points (at least 2).
    pub fn new(room: usize) -> Self {
        PathTrace { points: Vec::with_capacity(room.max(2)), stride: 1, seen: 0 }
    }

    /// Takes one step's h_d.
    pub fn push(&mut self, h_d: [f64; 2]) {
        self.seen += 1;
        if !(self.seen - 1).is_multiple_of(self.stride) {
            return;
        }
        if self.points.len() == self.points.capacity() {
            let kept = self.points.len().div_ceil(2);
            for i in 0..kept {
                self.points[i] = self.points[2 * i];
            }
            self.points.truncate(kept);
            self.stride *= 2;
            if !(self.seen - 1).is_multiple_of(self.stride) {
                return;
            }
        }
        self.points.push(h_d);
    }

    /// The points kept.
    pub fn points(&self) -> &[[f64; 2]] {
        &self.points
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::{RobotState, Telemetry, VelocityCommand};

    fn records(n: u64) -> Vec<Record> {
        let mut v = vec![];
        for k in 0..n {
            let t = 1_000_000 + k * 100_000_000;
            let state = RobotState { seq: k, timestamp_ns: t, x: k as f64, psi: 0.5, ..Default::default() };
            v.push(Record::State { rx_ns: t + 10, msg: state });
            let cmd = VelocityCommand { seq: k, state_seq: k, timestamp_ns: t + 2_000, ..Default::default() };
            v.push(Record::Command { rx_ns: t + 2_010, msg: cmd });
            let tel = Telemetry { state_seq: k, compute_ns: 700, h_d: [k as f64, 1.0], ..Default::default() };
            v.push(Record::Telemetry { rx_ns: t + 2_020, msg: tel });
        }
        v
    }

    #[test]
    fn every_message_is_json_of_its_channel_and_latency_pairs_state_command_and_step() {
        let mut c = Converter::new(0.15, TimeMap::new(0, 0));
        let mut m = Messages::default();
        for r in records(5) {
            c.convert(&r, &mut m);
        }
        let by = |t: &str| m.iter().filter(|x| x.0 == t).count();
        assert_eq!((by("/robot/pose"), by("/state"), by("/cmd"), by("/telemetry"), by("/latency")), (5, 5, 5, 5, 5));
        let lat: Vec<serde_json::Value> =
            m.iter().filter(|x| x.0 == "/latency").map(|x| serde_json::from_slice(x.3).unwrap()).collect();
        assert_eq!(lat[3]["state_seq"], 3);
        assert_eq!(lat[3]["round_trip_us"], 2.0);
        assert_eq!(lat[3]["compute_us"], 0.7);
        let pose: serde_json::Value = serde_json::from_slice(m.iter().next().unwrap().3).unwrap();
        assert_eq!(pose["frame_id"], "world");
        assert!(
            (pose["pose"]["position"]["x"].as_f64().unwrap() - 0.15 * 0.5f64.cos()).abs() < 1e-12,
            "h, not the axle"
        );
        assert!((pose["pose"]["orientation"]["z"].as_f64().unwrap() - 0.25f64.sin()).abs() < 1e-12);
        m.clear();
        assert!(m.is_empty());
    }

    #[test]
    fn a_command_for_a_state_older_than_the_pairing_window_gives_no_latency() {
        let mut c = Converter::new(0.0, TimeMap::new(0, 0));
        let mut m = Messages::default();
        let rs = records(PAIRING as u64 + 10);
        // every state first, then the first state's command and step: its slot holds a newer seq
        for r in rs.iter().filter(|r| matches!(r, Record::State { .. })) {
            c.convert(r, &mut m);
        }
        for r in rs.iter().filter(|r| !matches!(r, Record::State { .. })).take(2) {
            c.convert(r, &mut m);
        }
        assert_eq!(m.iter().filter(|x| x.0 == "/latency").count(), 0);
        // the newest state's do pair
        for r in rs.iter().rev().take(2) {
            c.convert(r, &mut m);
        }
        assert_eq!(m.iter().filter(|x| x.0 == "/latency").count(), 1);
    }

    #[test]
    fn the_path_trace_keeps_a_fixed_room_and_an_even_spacing() {
        let mut p = PathTrace::new(8);
        for k in 0..100 {
            p.push([k as f64, 0.0]);
            assert!(p.points().len() <= 8);
        }
        let xs: Vec<f64> = p.points().iter().map(|q| q[0]).collect();
        let d: Vec<f64> = xs.windows(2).map(|w| w[1] - w[0]).collect();
        assert_eq!(xs[0], 0.0, "the start is kept");
        assert!(d.iter().all(|s| *s == d[0]), "even spacing: {xs:?}");
        assert!(*xs.last().unwrap() > 80.0, "recent points are taken: {xs:?}");
        let mut m = Messages::default();
        reference_path(p.points(), 5, &TimeMap::new(0, 0), &mut m);
        let v: serde_json::Value = serde_json::from_slice(m.iter().next().unwrap().3).unwrap();
        assert_eq!(v["poses"].as_array().unwrap().len(), p.points().len());
        assert_eq!(v["timestamp"]["nsec"], 5);
    }
}
