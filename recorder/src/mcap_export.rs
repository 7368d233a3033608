//! A recording as MCAP for Foxglove and the other MCAP tools: JSON messages with JSON Schemas
//! (or, with `--ros2`, ROS 2 messages in CDR: `mcap_ros2.rs`), zstd-compressed chunks, a
//! metadata record (`pioneer`: robot, scenario, run, versions, the parameters) and the summary
//! with the channel and chunk indexes. Times are Unix nanoseconds: the recorder's receive time as
//! `log_time`, the message's own stamp as `publish_time`, both mapped from CLOCK_MONOTONIC with
//! the recording's clock record (read once when it started). A recording from before format 3
//! has none: its times stay monotonic, and the metadata says so (`time_base`).
//!
//! Channels (the live view serves the same ones):
//! - `/robot/pose` (`foxglove.PoseInFrame`, frame `world`): the robot's point of interest h
//!   from each state, heading psi;
//! - `/reference/pose` (`foxglove.PoseInFrame`): the reference h_d of each step;
//! - `/reference/path` (`foxglove.PosesInFrame`): the whole reference path, once, at the first
//!   step;
//! - `/state`, `/cmd`, `/telemetry`, `/diagnostics`: every field, plottable (`pioneer.*`
//!   schemas);
//! - `/latency`: per answered state, the state-to-command round trip [us] and the controller's
//!   compute time [us].

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use serde_json::{json, Value};

use ros2_msgs::odometry::TimeMap;

use crate::fields;
use crate::record::Record;

/// The pose of a planar robot as a Foxglove pose (z = 0, yaw about z).
pub fn pose(x: f64, y: f64, yaw: f64) -> Value {
    let (s, c) = (yaw / 2.0).sin_cos();
    json!({"position": {"x": x, "y": y, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": s, "w": c}})
}

fn stamp(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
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
        ("/latency", "pioneer.Latency", fields::schema("pioneer.Latency", &latency_fields(0, 0.0, 0.0))),
    ]
}

/// The fields of the latency message of state `state_seq`: its round trip and the controller's
/// compute time [us].
fn latency_fields(state_seq: u64, round_trip_us: f64, compute_us: f64) -> [fields::Field<'static>; 3] {
    use fields::Value::{F, U};
    [("state_seq", U(state_seq)), ("round_trip_us", F(round_trip_us)), ("compute_us", F(compute_us))]
}

/// One message: topic, log time [ns], publish time [ns], JSON.
pub type Message = (&'static str, u64, u64, Value);

/// Turns records into messages one by one, as they come (the live view) or from a file.
#[derive(Debug, Default)]
pub struct Converter {
    a: f64,
    /// Recorded states' stamps by seq.
    state_at: BTreeMap<u64, u64>,
    /// Per state: the answering command's stamp, or the step's compute time, whichever came
    /// first; the latency message goes out when both are known.
    cmd_at: BTreeMap<u64, u64>,
    compute: BTreeMap<u64, u64>,
}

/// Entries kept for pairing, per map (older ones never pair: stop commands, lost states).
const PAIRING: usize = 4096;

fn bounded(m: &mut BTreeMap<u64, u64>, k: u64, v: u64) {
    m.insert(k, v);
    while m.len() > PAIRING {
        m.pop_first();
    }
}

impl Converter {
    /// `a` places the point of interest ahead of the axle (the pose channel shows h, as the
    /// reference does).
    pub fn new(a: f64) -> Self {
        Self { a, ..Default::default() }
    }

    fn latency(&mut self, seq: u64, log_time: u64, out: &mut Vec<Message>) {
        let (Some(&ts), Some(&cmd), Some(&c)) =
            (self.state_at.get(&seq), self.cmd_at.get(&seq), self.compute.get(&seq))
        else {
            return;
        };
        self.cmd_at.remove(&seq);
        self.compute.remove(&seq);
        // lock-step and time-scaled runs stamp states with simulated time: no round trip
        if cmd >= ts && cmd - ts < 10_000_000_000 {
            out.push((
                "/latency",
                log_time,
                cmd,
                fields::json(&latency_fields(seq, (cmd - ts) as f64 / 1e3, c as f64 / 1e3)),
            ));
        }
    }

    /// The messages of one record.
    pub fn convert(&mut self, r: &Record, out: &mut Vec<Message>) {
        match r {
            Record::State { rx_ns, msg: m } => {
                bounded(&mut self.state_at, m.seq, m.timestamp_ns);
                let (hx, hy) = (m.x + self.a * m.psi.cos(), m.y + self.a * m.psi.sin());
                out.push((
                    "/robot/pose",
                    *rx_ns,
                    m.timestamp_ns,
                    json!({"timestamp": stamp(m.timestamp_ns), "frame_id": "world", "pose": pose(hx, hy, m.psi)}),
                ));
                out.push(("/state", *rx_ns, m.timestamp_ns, fields::json(&fields::state(m))));
            }
            Record::Command { rx_ns, msg: m } => {
                out.push(("/cmd", *rx_ns, m.timestamp_ns, fields::json(&fields::command(m))));
                if self.state_at.contains_key(&m.state_seq) && !self.cmd_at.contains_key(&m.state_seq) {
                    bounded(&mut self.cmd_at, m.state_seq, m.timestamp_ns);
                    self.latency(m.state_seq, *rx_ns, out);
                }
            }
            Record::Telemetry { rx_ns, msg: m } => {
                out.push((
                    "/reference/pose",
                    *rx_ns,
                    m.timestamp_ns,
                    json!({"timestamp": stamp(m.timestamp_ns), "frame_id": "world", "pose": pose(m.h_d[0], m.h_d[1], 0.0)}),
                ));
                out.push(("/telemetry", *rx_ns, m.timestamp_ns, fields::json(&fields::telemetry(m))));
                bounded(&mut self.compute, m.state_seq, m.compute_ns);
                self.latency(m.state_seq, *rx_ns, out);
            }
            Record::Diagnostics { rx_ns, msg: m } => {
                out.push(("/diagnostics", *rx_ns, m.timestamp_ns, fields::json(&fields::diagnostics(m))))
            }
            Record::Header(_) | Record::Clock { .. } | Record::Snapshot { .. } => {}
        }
    }
}

/// The reference path as one `foxglove.PosesInFrame` from the steps' h_d (at most 2000 poses),
/// stamped `at` [ns].
pub fn reference_path(h_d: &[[f64; 2]], at: u64) -> Value {
    let stride = h_d.len().div_ceil(2000).max(1);
    let poses: Vec<Value> = h_d.iter().step_by(stride).map(|p| pose(p[0], p[1], 0.0)).collect();
    json!({"timestamp": stamp(at), "frame_id": "world", "poses": poses})
}

/// The messages of a whole recording, in order: the reference path first, then each record's.
pub fn messages(records: &[Record], a: f64) -> Vec<Message> {
    let mut out = vec![];
    let h_d: Vec<[f64; 2]> = records
        .iter()
        .filter_map(|r| if let Record::Telemetry { msg, .. } = r { Some(msg.h_d) } else { None })
        .collect();
    let first = records.iter().find_map(|r| if let Record::Telemetry { rx_ns, .. } = r { Some(*rx_ns) } else { None });
    if let Some(first) = first {
        out.push(("/reference/path", first, first, reference_path(&h_d, first)));
    }
    let mut c = Converter::new(a);
    for r in records {
        c.convert(r, &mut out);
    }
    out
}

/// What goes into an MCAP export besides the records.
#[derive(Debug, Clone, Default)]
pub struct ExportInfo {
    /// The point of interest's offset a [m] (the pose channel shows h).
    pub a: f64,
    /// ROS 2 messages (CDR, `ros2msg` schemas, profile `ros2`) instead of JSON.
    pub ros2: bool,
    /// The robot id (its ROS 2 namespace: `ros2_msgs::ros_name`).
    pub robot: String,
    /// The metadata record's entries (robot, scenario, versions, parameters).
    pub metadata: BTreeMap<String, String>,
}

/// The recording's clock mapping (mono, unix) [ns], if it has one.
pub fn clock(records: &[Record]) -> Option<(u64, u64)> {
    records
        .iter()
        .find_map(|r| if let Record::Clock { mono_ns, unix_ns } = r { Some((*mono_ns, *unix_ns)) } else { None })
}

/// Writes `records` as MCAP into `w`; returns the message count per topic.
pub fn write<W: Write + Seek>(w: W, records: &[Record], info: &ExportInfo) -> Result<BTreeMap<String, u64>, String> {
    let err = |e: mcap::McapError| e.to_string();
    let clock = clock(records);
    // without a clock record the mapping is the identity: the times stay monotonic
    let time = clock.map_or(TimeMap::new(0, 0), |(m, u)| TimeMap::new(u as i128, m));
    let to_unix = |ns: u64| time.unix_ns_u64(ns);
    let robot = info.robot.clone();
    let mut out = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile(if info.ros2 { "ros2" } else { "" })
        .library(concat!("pioneer recorder ", env!("CARGO_PKG_VERSION")))
        .create(w)
        .map_err(err)?;
    let mut meta = info.metadata.clone();
    meta.insert(
        "time_base".into(),
        if clock.is_some() { "unix" } else { "monotonic (the recording has no clock record)" }.into(),
    );
    if let Some((m, u)) = clock {
        meta.insert("clock_mono_ns".into(), m.to_string());
        meta.insert("clock_unix_ns".into(), u.to_string());
    }
    out.write_metadata(&mcap::records::Metadata { name: "pioneer".into(), metadata: meta }).map_err(err)?;
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    if info.ros2 {
        let ns = ros2_msgs::ros_name(&robot);
        let mut ids = vec![];
        for (topic, ty) in crate::mcap_ros2::channels(&ns) {
            let schema = ros2_msgs::schemas::schema(ty).ok_or_else(|| format!("no schema for {ty}"))?;
            let sid = out.add_schema(ty, "ros2msg", schema.as_bytes()).map_err(err)?;
            ids.push((topic.clone(), out.add_channel(sid, &topic, "cdr", &BTreeMap::new()).map_err(err)?));
        }
        let mut conv = crate::mcap_ros2::Ros2Converter::new(&robot, time);
        let mut samples = vec![];
        for r in records {
            let rx = match r {
                Record::State { rx_ns, .. }
                | Record::Command { rx_ns, .. }
                | Record::Telemetry { rx_ns, .. }
                | Record::Diagnostics { rx_ns, .. } => *rx_ns,
                _ => continue,
            };
            samples.clear();
            conv.convert(r, &mut samples)?;
            for (ch, publish_time, data) in &samples {
                let (topic, id) = &ids[*ch];
                let n = counts.entry(topic.clone()).or_default();
                let header = mcap::records::MessageHeader {
                    channel_id: *id,
                    sequence: *n as u32,
                    log_time: to_unix(rx),
                    publish_time: *publish_time,
                };
                out.write_to_known_channel(&header, data).map_err(err)?;
                *n += 1;
            }
        }
        out.finish().map_err(err)?;
        return Ok(counts);
    }
    let mut ids = BTreeMap::new();
    for (topic, name, schema) in channels() {
        let sid = out.add_schema(name, "jsonschema", schema.as_bytes()).map_err(err)?;
        let cid = out.add_channel(sid, topic, "json", &BTreeMap::new()).map_err(err)?;
        ids.insert(topic, cid);
    }
    for (topic, log_time, publish_time, v) in messages(records, info.a) {
        let n = counts.entry(topic.to_string()).or_default();
        let header = mcap::records::MessageHeader {
            channel_id: ids[topic],
            sequence: *n as u32,
            log_time: to_unix(log_time),
            publish_time: to_unix(publish_time),
        };
        let data = serde_json::to_vec(&v).map_err(|e| e.to_string())?;
        out.write_to_known_channel(&header, &data).map_err(err)?;
        *n += 1;
    }
    out.finish().map_err(err)?;
    Ok(counts)
}
