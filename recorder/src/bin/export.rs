//! `export <recording> --mcap FILE`: the recording as MCAP (Foxglove's PoseInFrame and
//! PosesInFrame for the pose and the reference, JSON messages with JSON Schemas for the rest;
//! see `recorder::mcap_export`).
//!
//! `export <recording> --csv DIR`: one CSV per stream (state.csv, cmd.csv, telemetry.csv,
//! diagnostics.csv), every field of every message plus the time the recorder received it. It
//! also prints the run's latency histograms, rebuilt from the recording: state to command
//! (the command's stamp minus the state's, both CLOCK_MONOTONIC) and the controller's compute
//! time.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Parser;
use recorder::record::Record;
use runtime::monitor::Latency;

/// Exports a recording.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    /// The recording: a folder of rec-NNNNN.rec files, or one file.
    recording: PathBuf,
    /// Write one CSV per stream into this folder.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Write an MCAP file (open it in Foxglove).
    #[arg(long)]
    mcap: Option<PathBuf>,
}

fn main() -> ExitCode {
    match run(Args::parse()) {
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

fn f(v: f64) -> String {
    format!("{v:?}")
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
        let a = scenario_a(rec.header_of(&args.recording)?);
        let f = std::fs::File::create(path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
        let counts = recorder::mcap_export::write(std::io::BufWriter::new(f), &rec.records, a)
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        let total: u64 = counts.values().sum();
        println!("  wrote {} ({total} messages)", path.display());
        for (topic, n) in &counts {
            println!("    {topic:<18} {n}");
        }
    }
    let Some(dir) = &args.csv else { return Ok(()) };
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let mut state = Out::create(
        dir,
        "state",
        &["rx_ns", "timestamp_ns", "seq", "x", "y", "psi", "u", "w", "epoch", "session_start_ns"],
    )?;
    let mut cmd = Out::create(dir, "cmd", &["rx_ns", "timestamp_ns", "seq", "state_seq", "u_ref", "w_ref"])?;
    let mut tel = Out::create(
        dir,
        "telemetry",
        &[
            "rx_ns",
            "timestamp_ns",
            "state_seq",
            "compute_ns",
            "t",
            "h_d_x",
            "h_d_y",
            "h_x",
            "h_y",
            "v_c_u",
            "v_c_w",
            "v_tilde_u",
            "v_tilde_w",
            "theta_1",
            "theta_2",
            "theta_3",
            "theta_4",
            "theta_5",
            "theta_6",
            "dist_error",
            "flags",
            "saturated_steps",
        ],
    )?;
    let mut diag = Out::create(
        dir,
        "diagnostics",
        &[
            "rx_ns",
            "timestamp_ns",
            "battery_v",
            "stall_bumpers",
            "flags",
            "link_state",
            "packets",
            "bad_checksum",
            "bad_length",
            "garbage_bytes",
            "link_losses",
            "stale_commands",
        ],
    )?;
    for r in &rec.records {
        match r {
            Record::State { rx_ns, msg: m } => state.row(&[
                rx_ns.to_string(),
                m.timestamp_ns.to_string(),
                m.seq.to_string(),
                f(m.x),
                f(m.y),
                f(m.psi),
                f(m.u),
                f(m.w),
                m.epoch.to_string(),
                m.session_start_ns.to_string(),
            ])?,
            Record::Command { rx_ns, msg: m } => cmd.row(&[
                rx_ns.to_string(),
                m.timestamp_ns.to_string(),
                m.seq.to_string(),
                m.state_seq.to_string(),
                f(m.u_ref),
                f(m.w_ref),
            ])?,
            Record::Telemetry { rx_ns, msg: m } => {
                let mut v = vec![
                    rx_ns.to_string(),
                    m.timestamp_ns.to_string(),
                    m.state_seq.to_string(),
                    m.compute_ns.to_string(),
                    f(m.t),
                ];
                v.extend([m.h_d, m.h, m.v_c, m.v_tilde].iter().flat_map(|p| p.iter().map(|x| f(*x))));
                v.extend(m.theta_hat.iter().map(|x| f(*x)));
                v.extend([f(m.dist_error), m.flags.to_string(), m.saturated_steps.to_string()]);
                tel.row(&v)?
            }
            Record::Diagnostics { rx_ns, msg: m } => diag.row(&[
                rx_ns.to_string(),
                m.timestamp_ns.to_string(),
                f(m.battery_v),
                m.stall_bumpers.to_string(),
                m.flags.to_string(),
                m.link_state.to_string(),
                m.packets.to_string(),
                m.bad_checksum.to_string(),
                m.bad_length.to_string(),
                m.garbage_bytes.to_string(),
                m.link_losses.to_string(),
                m.stale_commands.to_string(),
            ])?,
            Record::Header(_) => {}
        }
    }
    for o in [state, cmd, tel, diag] {
        let (p, n) = o.close()?;
        println!("  wrote {} ({n} rows)", p.display());
    }
    Ok(())
}
