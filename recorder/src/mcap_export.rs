//! A recording as MCAP for Foxglove and the other MCAP tools: JSON messages with JSON Schemas
//! (or, with `--ros2`, ROS 2 messages in CDR: `mcap_ros2.rs`), zstd-compressed chunks, a
//! metadata record (`pioneer`: robot, scenario, run, versions, the parameters) and the summary
//! with the channel and chunk indexes. Times are Unix nanoseconds: the recorder's receive time as
//! `log_time`, the message's own stamp as `publish_time`, both mapped from CLOCK_MONOTONIC with
//! the recording's clock record (read once when it started). A recording from before format 3
//! has none: its times stay monotonic, and the metadata says so (`time_base`).
//!
//! The JSON channels are those of `channels.rs` (the live view serves the same ones).

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use ros2_msgs::odometry::TimeMap;

use crate::channels::{channels, reference_path, Converter, Messages};
use crate::record::Record;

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
                | Record::Diagnostics { rx_ns, .. }
                | Record::Ranges { rx_ns, .. } => *rx_ns,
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
    let mut put = |msgs: &Messages, out: &mut mcap::Writer<W>| -> Result<(), String> {
        for (topic, log_time, publish_time, data) in msgs.iter() {
            let n = counts.entry(topic.to_string()).or_default();
            let header = mcap::records::MessageHeader {
                channel_id: ids[topic],
                sequence: *n as u32,
                log_time: to_unix(log_time),
                publish_time: to_unix(publish_time),
            };
            out.write_to_known_channel(&header, data).map_err(err)?;
            *n += 1;
        }
        Ok(())
    };
    let mut msgs = Messages::default();
    // the reference path first, stamped at the first step
    let h_d: Vec<[f64; 2]> = records
        .iter()
        .filter_map(|r| if let Record::Telemetry { msg, .. } = r { Some(msg.h_d) } else { None })
        .collect();
    let first = records.iter().find_map(|r| if let Record::Telemetry { rx_ns, .. } = r { Some(*rx_ns) } else { None });
    if let Some(first) = first {
        reference_path(&h_d, first, &time, &mut msgs);
        put(&msgs, &mut out)?;
    }
    let mut conv = Converter::new(info.a, time);
    for r in records {
        msgs.clear();
        conv.convert(r, &mut msgs);
        put(&msgs, &mut out)?;
    }
    out.finish().map_err(err)?;
    Ok(counts)
}
