//! `export <recording> --mcap FILE`: the recording as MCAP (Foxglove's PoseInFrame and
//! PosesInFrame for the pose and the reference, JSON messages with JSON Schemas for the rest;
//! see `recorder::mcap_export`); with `--ros2`, as ROS 2 messages in CDR (`nav_msgs/Odometry`,
//! `tf2_msgs/TFMessage`, ...; `recorder::mcap_ros2`) that ros2 bag and rosbags read.
//!
//! `export <recording> --csv DIR`: one CSV per stream (state.csv, cmd.csv, telemetry.csv,
//! diagnostics.csv, ranges.csv: each disc's range by period), every field of every message plus the time the recorder received it. It
//! also prints the run's latency histograms, rebuilt from the recording: state to command
//! (the command's stamp minus the state's, both CLOCK_MONOTONIC) and the controller's compute
//! time.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Parser;
use recorder::fields::{self, Field};
use recorder::record::Record;
use runtime::monitor::Latency;

/// Exports a recording.
#[derive(Parser, Debug)]
#[command(name = "export", version)]
struct Args {
    /// The recording: a folder of rec-NNNNN.rec files, or one file.
    recording: PathBuf,
    /// Write one CSV per stream into this folder.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Write an MCAP file (open it in Foxglove).
    #[arg(long)]
    mcap: Option<PathBuf>,
    /// The MCAP's channels as ROS 2 messages (CDR, ros2msg schemas, profile ros2) instead of
    /// JSON.
    #[arg(long, requires = "mcap")]
    ros2: bool,
}

fn main() -> ExitCode {
    match run(runtime::cli::parse::<Args>("export")) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => runtime::cli::fail("export", e),
    }
}

struct Out {
    w: csv::Writer<std::fs::File>,
    path: PathBuf,
    n: u64,
}

impl Out {
    fn create(dir: &Path, name: &str, header: &[&str]) -> Result<Out, String> {
        let path = dir.join(format!("{name}.csv"));
        let mut w = csv::Writer::from_path(&path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
        w.write_record(header).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        Ok(Out { w, path, n: 0 })
    }
    fn row(&mut self, fields: &[String]) -> Result<(), String> {
        self.n += 1;
        self.w.write_record(fields).map_err(|e| format!("cannot write {}: {e}", self.path.display()))
    }
    fn close(mut self) -> Result<(PathBuf, u64), String> {
        self.w.flush().map_err(|e| format!("cannot write {}: {e}", self.path.display()))?;
        Ok((self.path, self.n))
    }
}

/// The controller's `a` in the recorded scenario (the built-in default's when it has none).
fn scenario_a(h: &recorder::record::Header) -> f64 {
    let sc = if h.scenario_toml.is_empty() {
        Some(shared_types::config::Scenario::default())
    } else {
        shared_types::config::Scenario::from_toml_str(&h.scenario_toml, "the recording's scenario").ok()
    };
    sc.and_then(|s| s.run_named(Some(&h.run)).ok()).map_or(0.0, |r| r.controller.a)
}

fn run(args: Args) -> Result<(), String> {
    let rec = recorder::reader::read(&args.recording)?;
    rec.header_of(&args.recording)?;
    println!("{}", rec.describe(&args.recording));
    let (mut round_trip, mut compute) = (Latency::new(), Latency::new());
    let mut state_at: std::collections::HashMap<u64, u64> = Default::default();
    let mut commands = 0u64;
    for r in &rec.records {
        match r {
            Record::State { msg, .. } => {
                state_at.insert(msg.seq, msg.timestamp_ns);
            }
            Record::Command { msg, .. } => {
                commands += 1;
                if let Some(&ts) = state_at.get(&msg.state_seq) {
                    // lock-step and time-scaled runs stamp states with simulated time: only
                    // real-time pairs count
                    if msg.timestamp_ns >= ts && msg.timestamp_ns - ts < 10_000_000_000 {
                        round_trip.record_ns(msg.timestamp_ns - ts);
                    }
                }
            }
            Record::Telemetry { msg, .. } => compute.record_ns(msg.compute_ns),
            _ => {}
        }
    }
    println!("latency [us]                    p50 / p90 / p99 / p99.9 / max");
    for (name, h) in [("state -> command", &round_trip), ("controller compute", &compute)] {
        println!("  {name:<28}  {} ({} samples)", h.summary_us(), h.count());
    }
    if round_trip.count() == 0 && commands > 0 {
        println!("  (no state -> command pairs: the states carry simulated time, a lock-step or time-scaled run)");
    }
    if let Some(path) = &args.mcap {
        // the point of interest's offset a, from the recorded scenario
        let h = rec.header_of(&args.recording)?;
        let a = scenario_a(h);
        let mut metadata = std::collections::BTreeMap::new();
        for (k, v) in [
            ("robot", h.robot.clone()),
            ("scenario", h.scenario_name.clone()),
            ("run", h.run.clone()),
            ("recorded_by", h.software.clone()),
            ("format_version", h.format_version.to_string()),
            ("exported_by", concat!("export ", env!("CARGO_PKG_VERSION")).to_string()),
            ("a_m", a.to_string()),
            (
                "scenario_toml",
                if h.scenario_toml.is_empty() { "(the built-in default)".into() } else { h.scenario_toml.clone() },
            ),
        ] {
            metadata.insert(k.to_string(), v);
        }
        if recorder::mcap_export::clock(&rec.records).is_none() {
            println!("  (the recording has no clock record, format < 3: the MCAP's times stay monotonic)");
        }
        let info = recorder::mcap_export::ExportInfo { a, ros2: args.ros2, robot: h.robot.clone(), metadata };
        // written to a temporary name and renamed when complete: never a half-written file
        let tmp = path.with_extension("mcap.part");
        let f = std::fs::File::create(&tmp).map_err(|e| format!("cannot create {}: {e}", tmp.display()))?;
        let counts = recorder::mcap_export::write(std::io::BufWriter::new(f), &rec.records, &info)
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        std::fs::rename(&tmp, path).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        let total: u64 = counts.values().sum();
        println!("  wrote {} ({total} messages)", path.display());
        for (topic, n) in &counts {
            println!("    {topic:<18} {n}");
        }
    }
    let Some(dir) = &args.csv else { return Ok(()) };
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    // the columns: the receive time, then the message's fields (recorder::fields)
    let create = |name: &str, fields: &[Field<'_>]| {
        let mut header = vec!["rx_ns"];
        header.extend(fields::columns(fields));
        Out::create(dir, name, &header)
    };
    let mut state = create("state", &fields::state(&Default::default()))?;
    let mut cmd = create("cmd", &fields::command(&Default::default()))?;
    let mut tel = create("telemetry", &fields::telemetry(&Default::default()))?;
    let mut diag = create("diagnostics", &fields::diagnostics(&Default::default()))?;
    let no_ranges = [0.0; shared_types::sonar::MAX_DISCS];
    let mut ranges = create("ranges", &fields::ranges(&Default::default(), &no_ranges))?;
    let mut by_disc = [0.0; shared_types::sonar::MAX_DISCS];
    let mut cells = vec![];
    let mut row = |out: &mut Out, rx_ns: u64, f: &[Field<'_>]| {
        cells.clear();
        cells.push(rx_ns.to_string());
        fields::cells(f, &mut cells);
        out.row(&cells)
    };
    for r in &rec.records {
        match r {
            Record::State { rx_ns, msg } => row(&mut state, *rx_ns, &fields::state(msg))?,
            Record::Command { rx_ns, msg } => row(&mut cmd, *rx_ns, &fields::command(msg))?,
            Record::Telemetry { rx_ns, msg } => row(&mut tel, *rx_ns, &fields::telemetry(msg))?,
            Record::Diagnostics { rx_ns, msg } => row(&mut diag, *rx_ns, &fields::diagnostics(msg))?,
            Record::Ranges { rx_ns, msg } => {
                fields::ranges_by_disc(msg, &mut by_disc);
                row(&mut ranges, *rx_ns, &fields::ranges(msg, &by_disc))?
            }
            Record::Header(_) | Record::Clock { .. } | Record::Snapshot { .. } => {}
        }
    }
    for o in [state, cmd, tel, diag, ranges] {
        let (p, n) = o.close()?;
        println!("  wrote {} ({n} rows)", p.display());
    }
    Ok(())
}
