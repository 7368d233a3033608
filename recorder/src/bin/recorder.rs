//! `recorder`: records every message of a robot's services (state, commands, telemetry,
//! diagnostics) into a recording folder, as postcard records in COBS frames with a CRC.
//!
//! It is a subscriber only: the services overflow safely, so a slow disk or a stalled recorder
//! never blocks a publisher; what it could not take in time shows as gaps in the sequence
//! numbers, counted in its summary. It wakes on every new state (and at least every 1 ms).
//! kill -9 loses at most the frame being written.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use recorder::record::{Header, Record, FORMAT_VERSION};
use recorder::writer::{Rotation, Writer};
use runtime::clock::monotonic_ns;
use runtime::monitor::{Every, RateLimit};
use tracing::{info, warn};

/// The flight recorder of one robot.
#[derive(Parser, Debug)]
#[command(name = "recorder", version)]
struct Args {
    #[command(flatten)]
    common: runtime::cli::CommonArgs,
    /// The recording's folder (files rec-NNNNN.rec; an existing recording is continued).
    #[arg(long, default_value = "out/recording")]
    out: PathBuf,
    /// Start a new file past this size [MB].
    #[arg(long, default_value_t = 64.0, value_parser = positive)]
    max_file_mb: f64,
    /// Start a new file after this long [s].
    #[arg(long, default_value_t = 3600.0, value_parser = positive)]
    max_file_s: f64,
    /// Keep the recording under this size [MB]: the oldest files are deleted.
    #[arg(long, default_value_t = 1024.0, value_parser = positive)]
    max_total_mb: f64,
}

fn positive(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("`{s}` must be a finite, positive number")),
    }
}

fn main() -> ExitCode {
    let args = runtime::cli::parse::<Args>("recorder");
    runtime::logging::init(args.common.json);
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => runtime::cli::fail("recorder", e),
    }
}

/// Counts a stream's messages and the gaps in its sequence numbers.
#[derive(Default)]
struct Stream {
    n: u64,
    missed: u64,
    last_seq: Option<u64>,
}

impl Stream {
    fn seen(&mut self, seq: u64) {
        self.n += 1;
        if let Some(l) = self.last_seq {
            if seq > l {
                self.missed += seq - l - 1;
            }
        }
        self.last_seq = Some(seq);
    }
}

/// Writes records; a failed write (a full disk) is counted and warned about, and the
/// recorder carries on.
struct Sink {
    errors: u64,
    warn: RateLimit,
}

impl Sink {
    /// Writes the batch with one system call; a failure loses it (counted, warned).
    fn put(&mut self, w: &mut Writer, batch: &mut Vec<Record>) {
        if let Err(e) = w.write_batch(monotonic_ns(), batch) {
            self.errors += batch.len() as u64;
            if let Some(held) = self.warn.allow(monotonic_ns()) {
                warn!(
                    held_back = held,
                    lost = batch.len(),
                    "cannot write {}: {e}; {} records are lost",
                    w.path().display(),
                    batch.len()
                );
            }
        }
        batch.clear();
    }
}

/// The summary line: per stream, messages and sequence gaps.
fn report(streams: &[&Stream; 4], w: &Writer, write_errors: u64, what: &str) {
    let [st, cmd, tel, diag] = *streams;
    info!(
        states = st.n,
        states_missed = st.missed,
        commands = cmd.n,
        commands_missed = cmd.missed,
        telemetry = tel.n,
        diagnostics = diag.n,
        frames = w.frames,
        files = w.files_started,
        write_errors,
        "{what}: states {} (missed {}), commands {} (missed {}), telemetry {}, diagnostics {}; {} frames in {} files",
        st.n,
        st.missed,
        cmd.n,
        cmd.missed,
        tel.n,
        diag.n,
        w.frames,
        w.files_started
    );
}

fn run(args: Args) -> Result<(), Box<dyn std::error::Error>> {
    let loaded = args.common.load()?;
    // the scenario as the processes run it: with --set overrides, the resolved scenario
    let scenario_toml = match &args.common.config {
        _ if !args.common.set.is_empty() => {
            toml::to_string(&loaded.scenario).map_err(|e| format!("the scenario: {e}"))?
        }
        Some(p) => std::fs::read_to_string(p).map_err(|e| format!("--config {}: {e}", p.display()))?,
        None => String::new(),
    };
    let started = monotonic_ns();
    let header = Header {
        format_version: FORMAT_VERSION,
        robot: args.common.robot.clone(),
        scenario_name: loaded.scenario.name.clone(),
        scenario_toml,
        scenario_dir: loaded.base_dir.canonicalize().unwrap_or(loaded.base_dir.clone()).display().to_string(),
        run: loaded.run.name.clone(),
        software: concat!("recorder ", env!("CARGO_PKG_VERSION")).into(),
        started_ns: started,
        file_index: 0,
    };
    let mb = |v: f64| (v * 1024.0 * 1024.0) as u64;
    let rotation = Rotation {
        max_file_bytes: mb(args.max_file_mb),
        max_file_s: args.max_file_s,
        max_total_bytes: mb(args.max_total_mb),
    };
    let stop = runtime::shutdown::Stop::on_signals()?;
    let bus = runtime::Bus::open(&args.common.robot, "recorder")?;
    // one recorder per robot: refused, naming the one that runs, before anything starts
    bus.claim(runtime::bus::Role::Recorder)?;
    let tap = recorder::tap::Tap::open(&bus)?;
    let mut w = Writer::create(&args.out, header, rotation, started)?;
    info!(robot = bus.robot(), out = %args.out.display(), file = %w.path().display(), "recording");

    let (mut s_st, mut s_cmd, mut s_tel, mut s_diag) =
        (Stream::default(), Stream::default(), Stream::default(), Stream::default());
    let mut sink = Sink { errors: 0, warn: RateLimit::new(5_000_000_000) };
    let mut batch: Vec<Record> = Vec::with_capacity(4 * runtime::bus::TAP_BUFFER);
    let mut summary = Every::new(started, 5_000_000_000);
    loop {
        let stopping = stop.requested();
        if !stopping {
            tap.wait(Duration::from_millis(1))?;
        }
        // drain everything buffered, stopping or not: a clean stop loses nothing; the drain is
        // written as one batch (one system call), so a burst costs what it holds, not a call
        // per message
        tap.drain(monotonic_ns, |r| {
            match &r {
                Record::State { msg, .. } => s_st.seen(msg.seq),
                Record::Command { msg, .. } => s_cmd.seen(msg.seq),
                Record::Telemetry { .. } => s_tel.n += 1,
                Record::Diagnostics { .. } => s_diag.n += 1,
                Record::Header(_) => {}
            }
            batch.push(r);
        })?;
        sink.put(&mut w, &mut batch);
        if summary.due(monotonic_ns()) {
            report(&[&s_st, &s_cmd, &s_tel, &s_diag], &w, sink.errors, "recorded");
        }
        if stopping {
            break;
        }
    }
    report(&[&s_st, &s_cmd, &s_tel, &s_diag], &w, sink.errors, "recorder stopped");
    info!(files_deleted = w.files_deleted, out = %args.out.display(), "recording closed");
    w.finish()?;
    Ok(())
}
