//! `recorder`: records every message of a robot's services (state, commands, telemetry,
//! diagnostics) into a recording folder, as postcard records in COBS frames with a CRC.
//!
//! It is a subscriber only: the services overflow safely, so a slow disk or a stalled recorder
//! never blocks a publisher; what it could not take in time shows as gaps in the sequence
//! numbers, counted in its summary. It sleeps in one iceoryx2 WaitSet over every robot's
//! state wake-up; 5 ms after a wake-up it drains the robots that woke it (a robot silent for
//! 1 s is drained then, for the streams that do not wake it), at nice 10 (`--nice`) so that
//! the loops on its core run first. kill -9 loses at most the frame being written.
//!
//! `--robots N` records the fleet `<robot>-0` .. `<robot>-<N-1>` (as `sim-system --robots N`
//! names it) in one process: each robot its own recording, `<out>/<id>`, with its own header,
//! replayable alone; each robot's drain follows its own states (the buffers hold 2048
//! messages of each stream).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use recorder::record::{Header, Record, FORMAT_VERSION};
use recorder::writer::{Rotation, Writer};
use runtime::clock::monotonic_ns;
use runtime::monitor::{Every, RateLimit};
use tracing::{info, warn};

/// The longest wait for a wake-up (the stop flag is looked at in between; a signal ends a
/// wait early).
const WAIT: Duration = Duration::from_millis(250);
/// How long after a wake-up the drain waits for the rest of that period's messages.
const SETTLE: Duration = Duration::from_millis(5);
/// A robot none of whose states woke the recorder for this long is drained anyway [ns].
const SWEEP_NS: u64 = 1_000_000_000;

/// The flight recorder of one robot, or of a fleet.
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
    /// Keep the recording under this size [MB]: the oldest files are deleted (per robot).
    #[arg(long, default_value_t = 1024.0, value_parser = positive)]
    max_total_mb: f64,
    /// Record the fleet `<robot>-0` .. `<robot>-<N-1>`, each robot into `<out>/<robot>-<i>`.
    #[arg(long, value_name = "N")]
    robots: Option<u32>,
    /// Run at this nice value (1-19; 0: unchanged), so that on a shared core the control
    /// loops run before the recorder's drains.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(i32).range(0..=19))]
    nice: i32,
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

fn snapshot_request() -> shared_types::mission::MissionRequest {
    shared_types::mission::MissionRequest::simple(0, shared_types::mission::op::SNAPSHOT)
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
fn report(robot: &str, streams: &[&Stream; 4], w: &Writer, write_errors: u64, what: &str) {
    let [st, cmd, tel, diag] = *streams;
    info!(
        robot,
        states = st.n,
        states_missed = st.missed,
        commands = cmd.n,
        commands_missed = cmd.missed,
        telemetry = tel.n,
        diagnostics = diag.n,
        frames = w.frames,
        files = w.files_started,
        write_errors,
        "{what} `{robot}`: states {} (missed {}), commands {} (missed {}), telemetry {}, diagnostics {}; {} frames in {} files",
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

/// One robot's recording: its tap, its writer, its streams' counts.
struct Robot {
    /// The node the tap and the role claim live on.
    bus: runtime::Bus,
    tap: recorder::tap::Tap,
    w: Writer,
    streams: [Stream; 4],
    /// Asks the controller for a snapshot when the recording starts and after a gap, so that
    /// replay can take up again from there.
    client: Option<runtime::bus::MissionClient>,
    /// States and commands missed at the last snapshot request.
    missed_at_ask: u64,
    ask_limit: RateLimit,
}

impl Robot {
    /// Opens the recording of `bus`'s robot (its role claimed) in `out`.
    fn open(
        bus: runtime::Bus,
        out: &std::path::Path,
        header: Header,
        rotation: Rotation,
        started: u64,
    ) -> Result<Robot, Box<dyn std::error::Error>> {
        let tap = recorder::tap::Tap::open_with_snapshots(&bus)?;
        let mut w = Writer::create(out, header, rotation, started)?;
        // the monotonic clock on the Unix clock, read once and kept: exports stamp in Unix time
        let unix =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
        w.set_clock(monotonic_ns(), unix)?;
        // a controller already running is asked for a snapshot, so that a recording that
        // starts mid-run replays from its start (one that starts later sends its first anyway)
        let client = bus.mission_client().ok();
        if let Some(c) = client.as_ref().filter(|c| c.served()) {
            if c.ask(&snapshot_request()).is_ok() {
                info!(robot = bus.robot(), "asked the running controller for a snapshot");
            }
        }
        info!(robot = bus.robot(), out = %out.display(), file = %w.path().display(), "recording");
        let ask_limit = RateLimit::new(500_000_000);
        Ok(Robot { bus, tap, w, streams: Default::default(), client, missed_at_ask: 0, ask_limit })
    }

    /// Drains the tap into one batch and writes it.
    fn drain(&mut self, sink: &mut Sink, batch: &mut Vec<Record>) -> Result<(), runtime::BusError> {
        let [s_st, s_cmd, s_tel, s_diag] = &mut self.streams;
        self.tap.drain(monotonic_ns, |r| {
            match &r {
                Record::State { msg, .. } => s_st.seen(msg.seq),
                Record::Command { msg, .. } => s_cmd.seen(msg.seq),
                Record::Telemetry { .. } => s_tel.n += 1,
                Record::Diagnostics { .. } => s_diag.n += 1,
                Record::Header(_) | Record::Clock { .. } | Record::Snapshot { .. } | Record::Ranges { .. } => {}
            }
            batch.push(r);
        })?;
        sink.put(&mut self.w, batch);
        // a gap: ask for a snapshot at once, so that replay takes up again right after it
        let missed = s_st.missed + s_cmd.missed;
        if missed > self.missed_at_ask {
            if let Some(c) = self.client.as_ref().filter(|c| c.served()) {
                if self.ask_limit.allow(monotonic_ns()).is_some() && c.ask(&snapshot_request()).is_ok() {
                    self.missed_at_ask = missed;
                    info!(robot = self.bus.robot(), missed, "missed messages: asked the controller for a snapshot");
                }
            }
        }
        Ok(())
    }

    fn report(&self, errors: u64, what: &str) {
        let [a, b, c, d] = &self.streams;
        report(self.bus.robot(), &[a, b, c, d], &self.w, errors, what);
    }
}

fn run(args: Args) -> Result<(), Box<dyn std::error::Error>> {
    // before any thread starts (the signal handler's, iceoryx2's): they inherit it
    if let Err(w) = runtime::realtime::yield_to_loops(args.nice) {
        warn!("{w}");
    }
    let loaded = args.common.load()?;
    // the scenario as the processes run it: with --set overrides, the resolved scenario
    let scenario_toml = match &args.common.config {
        _ if !args.common.set.is_empty() => {
            toml::to_string(&loaded.scenario).map_err(|e| format!("the scenario: {e}"))?
        }
        Some(p) => std::fs::read_to_string(p).map_err(|e| format!("--config {}: {e}", p.display()))?,
        None if args.common.deploy => shared_types::config::DEPLOY_TOML.to_string(),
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
    let ids = runtime::cli::fleet_ids(&args.common.robot, args.robots)?;
    // one recorder per robot: every robot's role is claimed (refused, naming the recorder that
    // runs) before any recording is made
    let mut buses = Vec::with_capacity(ids.len());
    for id in &ids {
        let bus = runtime::Bus::open(id, "recorder")?;
        bus.claim(runtime::bus::Role::Recorder)?;
        buses.push(bus);
    }
    let mut robots = Vec::with_capacity(ids.len());
    for (bus, id) in buses.into_iter().zip(&ids) {
        let out = if args.robots.is_some() { args.out.join(id) } else { args.out.clone() };
        let header = Header { robot: id.clone(), ..header.clone() };
        robots.push(Robot::open(bus, &out, header, rotation, started)?);
    }
    // every robot's state wake-up in one WaitSet: the recorder sleeps until one of them has a
    // new state and drains that one; a robot that woke nothing for SWEEP_NS (its states
    // stopped, its diagnostics go on) is drained then
    let wakes: Vec<runtime::bus::WakeupListener> = robots.iter_mut().filter_map(|r| r.tap.take_wake()).collect();
    let set = runtime::bus::WakeSet::new()?;
    let attached = set.attach(&wakes)?;
    let mut last_drain = vec![started; robots.len()];
    let mut ready = vec![false; robots.len()];

    let mut sink = Sink { errors: 0, warn: RateLimit::new(5_000_000_000) };
    let mut batch: Vec<Record> = Vec::with_capacity(4 * runtime::bus::TAP_BUFFER);
    let mut summary = Every::new(started, 5_000_000_000);
    loop {
        let stopping = stop.requested();
        // a wake-up is followed by SETTLE: that robot's command and telemetry come in the same
        // drain, and the robots whose states came meanwhile are drained with it (at 100 robots
        // at 10 Hz, a wake per 5 ms rather than per state)
        if !stopping && attached.wait(WAIT, |i| ready[i] = true)? > 0 {
            std::thread::sleep(SETTLE);
            attached.wait(Duration::from_micros(1), |i| ready[i] = true)?;
        }
        // drain what woke (everything when stopping: a clean stop loses nothing); a drain is
        // written as one batch (one system call), so a burst costs what it holds, not a call
        // per message
        let now = monotonic_ns();
        for (i, r) in robots.iter_mut().enumerate() {
            if stopping || ready[i] || now.saturating_sub(last_drain[i]) >= SWEEP_NS {
                r.drain(&mut sink, &mut batch)?;
                (ready[i], last_drain[i]) = (false, now);
            }
        }
        if summary.due(monotonic_ns()) {
            if robots.len() == 1 {
                robots[0].report(sink.errors, "recorded");
            } else {
                fleet_report(&robots, sink.errors);
            }
        }
        if stopping {
            break;
        }
    }
    for r in &robots {
        r.report(sink.errors, "recorder stopped");
    }
    for r in robots {
        info!(robot = r.bus.robot(), files_deleted = r.w.files_deleted, out = %r.w.path().display(), "recording closed");
        r.w.finish()?;
    }
    Ok(())
}

/// A fleet's summary line: the totals, and how many robots lost messages.
fn fleet_report(robots: &[Robot], write_errors: u64) {
    let sum = |i: usize| robots.iter().map(|r| r.streams[i].n).sum::<u64>();
    let missed = |i: usize| robots.iter().map(|r| r.streams[i].missed).sum::<u64>();
    let losing = robots.iter().filter(|r| r.streams[0].missed + r.streams[1].missed > 0).count();
    let (n, states, commands) = (robots.len(), sum(0), sum(1));
    info!(
        robots = n,
        states,
        states_missed = missed(0),
        commands,
        commands_missed = missed(1),
        write_errors,
        "recorded {n} robots: states {states} (missed {}), commands {commands} (missed {}); {losing} robots lost messages",
        missed(0),
        missed(1)
    );
}
