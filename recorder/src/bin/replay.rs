//! `replay <recording>`: runs the controller again on the recorded states.
//!
//! The control law takes time as an argument and allocates nothing, so given the same states
//! in the same order it gives the same commands. Replay feeds a fresh controller, built from
//! the scenario in the recording's header, exactly the states the recorded controller
//! answered (each command names its state), and the stop commands where it sent them, then
//! compares every command bit for bit. A complete recording of a deterministic run (lock-step,
//! or real time with nothing lost) replays bit-identically, and replay says so.
//!
//! It checks the recording's continuity first: a gap in the states' or the commands' sequence
//! numbers (a recorder that could not keep up, or was paused) is named. After a gap the
//! controller's state is unknown, so the replay pauses there and takes up again at the next
//! controller snapshot in the recording (`Record::Snapshot`: the controller publishes its whole
//! state every 5 s of the states' time and when a recorder asks), or stops if none follows.
//! Exit codes: 0 complete and bit-identical; 1 a command differs where nothing is missing; 5
//! gaps: bit-identical where replayed, the stretches without a snapshot not; 2 bad input.
//!
//! A recording that starts after the controller did (its first command is not the
//! controller's first), or a controller restarted within it (its commands' sequence starts
//! over, and the restarted process took up the robot side's kept mission record), is replayed
//! from the first snapshot of that controller: bit-identical from there, exit 0; the commands
//! before it are counted, not compared. Without a snapshot (a recording made before they
//! existed) a fresh controller is compared anyway, and a difference there is an incomplete
//! recording (exit 5), not a controller that changed.
//!
//! With `--config` (and `--run`) it is a what-if: the same states through another scenario or
//! other gains. It prints both runs' metrics side by side. With `--out DIR` it writes the CSV
//! of both, row by row. The what-if is open loop: the states are the recorded robot's, not the
//! robot's answer to the new commands.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use controller::Controller;
use recorder::continuity::{self, Continuity};
use recorder::record::Record;
use shared_types::config::Scenario;
use shared_types::{RobotState, VelocityCommand};

/// Runs the controller again on a recording's states.
#[derive(Parser, Debug)]
#[command(name = "replay", version)]
struct Args {
    /// The recording: a folder of rec-NNNNN.rec files, or one file.
    recording: PathBuf,
    /// What-if: this scenario instead of the recorded one.
    #[arg(long)]
    config: Option<PathBuf>,
    /// What-if: this run of the scenario.
    #[arg(long)]
    run: Option<String>,
    /// Write replay.csv (recorded and replayed command and error per step) into this folder.
    #[arg(long)]
    out: Option<PathBuf>,
}

fn main() -> ExitCode {
    match run(runtime::cli::parse::<Args>("replay")) {
        Ok(code) => code,
        Err(e) => runtime::cli::fail("replay", e),
    }
}

/// One replayed step.
struct Step {
    state: RobotState,
    recorded: VelocityCommand,
    recorded_error: Option<f64>,
    replayed: VelocityCommand,
    replayed_error: f64,
    t: f64,
}

fn same(a: &VelocityCommand, b: &VelocityCommand) -> bool {
    a.seq == b.seq
        && a.state_seq == b.state_seq
        && a.u_ref.to_bits() == b.u_ref.to_bits()
        && a.w_ref.to_bits() == b.w_ref.to_bits()
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0u64), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

/// How far ahead of a command its state may stand in the file [records]: the recorder drains
/// its streams in turn, up to `TAP_BUFFER` of each at a time.
const LOOK_AHEAD: usize = 4 * 2048;

/// Exit code: gaps in the recording; replayed (bit-identical) up to the first.
const EXIT_GAPS: u8 = 5;

fn run(args: Args) -> Result<ExitCode, String> {
    let rec = recorder::reader::read(&args.recording)?;
    // continuity first: after each gap the replay waits for the next snapshot
    let cont = Continuity::of(&rec.records);
    let (state_gaps, cmd_gaps) = (&cont.state_gaps, &cont.cmd_gaps);
    let snapshot_within =
        |from: usize| rec.records[from..].iter().take(LOOK_AHEAD).any(|r| matches!(r, Record::Snapshot { .. }));
    let header = rec.header_of(&args.recording)?.clone();
    let what_if = args.config.is_some() || args.run.is_some();
    let (scenario, base_dir) = match &args.config {
        Some(p) => {
            (Scenario::load(p).map_err(|e| e.to_string())?, p.parent().unwrap_or(std::path::Path::new(".")).into())
        }
        None if header.scenario_toml.is_empty() => (Scenario::default(), PathBuf::from(&header.scenario_dir)),
        None => (
            Scenario::from_toml_str(&header.scenario_toml, "the recording's scenario").map_err(|e| e.to_string())?,
            PathBuf::from(&header.scenario_dir),
        ),
    };
    let run_name = args.run.clone().or_else(|| (!what_if).then(|| header.run.clone()));
    let run = scenario.run_named(run_name.as_deref()).map_err(|e| e.to_string())?;
    // a controller that started idle (the scenario says so, or `--idle`: its first telemetry is
    // an idle step) is replayed idle
    let first_idle = rec.records.iter().find_map(|r| match r {
        Record::Telemetry { msg, .. } => Some(msg.flags & shared_types::messages::TELEMETRY_IDLE != 0),
        _ => None,
    });
    let idle = run.controller.start == shared_types::config::StartMode::Idle || first_idle == Some(true);
    let fresh = || {
        Controller::new(&run.controller, &run.trajectory, &base_dir)
            .map(|c| if idle { c.without_mission() } else { c })
            .map_err(|e| e.to_string())
    };
    let mut ctl = fresh()?;
    // the controller's sessions (a restart starts its commands' sequence over), and whether
    // the recording began after the first of them
    let (mut sessions, mut last_cmd_seq, mut late_from) = (0usize, None::<u64>, None::<u64>);
    // per session: commands compared, commands that differ
    let mut per_session: Vec<(u64, u64)> = vec![];

    // pair every recorded command with the state it answers, in recording order
    let mut states: std::collections::BTreeMap<u64, RobotState> = Default::default();
    let mut tel_error: std::collections::HashMap<u64, f64> = Default::default();
    for r in &rec.records {
        if let Record::Telemetry { msg, .. } = r {
            tel_error.insert(msg.state_seq, msg.dist_error);
        }
    }
    let mut answered: Option<u64> = None;
    let (mut steps, mut stops, mut missing, mut differ) = (vec![], 0u64, 0u64, 0u64);
    let mut first_diff: Option<String> = None;
    // whether the replayed controller is the recorded one's twin; not after a gap, nor before
    // the first snapshot of a controller whose start the recording lacks
    let mut synced = true;
    // commands skipped while not synced, and the snapshots replay took up (state seq)
    let (mut unreplayed, mut resumed_at) = (0u64, Vec::<u64>::new());
    let mut prev_cmd_state: Option<u64> = None;
    let mut next_cut = cont.cuts.iter().peekable();
    for (i, r) in rec.records.iter().enumerate() {
        if next_cut.peek().is_some_and(|&&c| c == i) {
            next_cut.next();
            synced = false;
        }
        match r {
            Record::State { msg, .. } => {
                // a sequence that starts over is a new session of the robot side: its states
                // are not the old ones
                if states.keys().next_back().is_some_and(|&last| msg.seq + 1 < last) {
                    states.clear();
                }
                states.insert(msg.seq, *msg);
            }
            Record::Command { msg, .. } => {
                match last_cmd_seq {
                    None => {
                        sessions = 1;
                        per_session.push((0, 0));
                        late_from = (msg.seq > 1).then_some(msg.seq);
                        // a late start with a snapshot to come: wait for it
                        if late_from.is_some() && !what_if && snapshot_within(i) {
                            synced = false;
                        }
                    }
                    Some(l) if msg.seq < l => {
                        // a restarted controller: a new process, so a fresh controller, or its
                        // first snapshot when the recording has one
                        ctl = fresh()?;
                        answered = None;
                        sessions += 1;
                        per_session.push((0, 0));
                        if !what_if && snapshot_within(i) {
                            synced = false;
                        }
                    }
                    _ => {}
                }
                last_cmd_seq = Some(msg.seq);
                // the state the command before this one answered (in any session)
                let prev_state = prev_cmd_state.replace(msg.state_seq);
                if !synced {
                    // the snapshot the controller took right after the command before this one
                    // (near it in the file, before or after: the recorder drains the snapshots
                    // after the commands, in whichever drain they fell)
                    let near = &rec.records[i.saturating_sub(LOOK_AHEAD)..(i + LOOK_AHEAD).min(rec.records.len())];
                    let snap = near.iter().find_map(|r| match r {
                        Record::Snapshot { state_seq, command_seq, format, bytes, .. }
                            if *command_seq + 1 == msg.seq && Some(*state_seq) == prev_state =>
                        {
                            Some((*state_seq, *format, bytes))
                        }
                        _ => None,
                    });
                    let Some((state_seq, format, bytes)) = snap else {
                        unreplayed += 1;
                        continue;
                    };
                    if format != controller::SNAPSHOT_FORMAT {
                        return Err(format!(
                            "{}: a snapshot in layout {format}; this replay reads layout {} (another version of the \
                             controller made it)",
                            args.recording.display(),
                            controller::SNAPSHOT_FORMAT
                        ));
                    }
                    ctl = Controller::from_snapshot(bytes)?;
                    answered = Some(state_seq);
                    synced = true;
                    resumed_at.push(state_seq);
                }
                let new_state = answered != Some(msg.state_seq);
                let replayed = if new_state {
                    // the recorder drains each stream in turn, so a command can come before its
                    // state in the file (the state taken in the next drain): look a little ahead
                    let ahead = || {
                        rec.records[i..].iter().take(LOOK_AHEAD).find_map(|r| match r {
                            Record::State { msg: s, .. } if s.seq == msg.state_seq => Some(*s),
                            _ => None,
                        })
                    };
                    let Some(state) = states.get(&msg.state_seq).copied().or_else(ahead) else {
                        missing += 1;
                        answered = Some(msg.state_seq);
                        continue;
                    };
                    answered = Some(msg.state_seq);
                    let c = ctl.step(state.timestamp_ns, &state);
                    steps.push(Step {
                        state,
                        recorded: *msg,
                        recorded_error: tel_error.get(&msg.state_seq).copied(),
                        replayed: c,
                        replayed_error: ctl.telemetry().dist_error,
                        t: ctl.telemetry().t,
                    });
                    c
                } else {
                    // a stop the controller sent without a new state (timeout, final zero)
                    stops += 1;
                    ctl.stop_command(msg.timestamp_ns)
                };
                if let Some(p) = per_session.last_mut() {
                    p.0 += 1;
                    p.1 += u64::from(!same(&replayed, msg));
                }
                if !same(&replayed, msg) {
                    differ += 1;
                    if first_diff.is_none() {
                        first_diff = Some(format!(
                            "command {} (state {}): recorded ({:?}, {:?}), replayed ({:?}, {:?}) seq {}",
                            msg.seq, msg.state_seq, msg.u_ref, msg.w_ref, replayed.u_ref, replayed.w_ref, replayed.seq
                        ));
                    }
                }
            }
            _ => {}
        }
    }
    let n = steps.len() as u64 + stops;
    if n == 0 {
        return Err(format!("{}: no command answers a recorded state: nothing to replay", args.recording.display()));
    }
    println!("replay: {}", rec.describe(&args.recording));
    let gapped = cont.gapped();
    if gapped {
        let mut what = vec![];
        if !state_gaps.is_empty() {
            what.push(continuity::describe("states", state_gaps));
        }
        if !cmd_gaps.is_empty() {
            what.push(continuity::describe("commands", cmd_gaps));
        }
        println!(
            "  the recording has gaps: {}; after each, replay takes up again at the next snapshot",
            what.join("; ")
        );
    }
    if !resumed_at.is_empty() {
        let at = resumed_at.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", ");
        println!("  replayed from the controller's snapshots after states {at}");
    }
    if unreplayed > 0 {
        println!(
            "  {unreplayed} commands not replayed: after a gap or before the first snapshot of a controller whose \
             start the recording lacks, with no snapshot yet to take up"
        );
    }
    if missing > 0 {
        println!("  {missing} commands answer states the recording lacks: those steps cannot be replayed");
    }
    if sessions > 1 {
        println!(
            "  {sessions} controller sessions (it was restarted): each replayed by a fresh controller; a restarted \
             one took up the robot side's kept mission record, which the recording does not hold"
        );
        for (k, (n, d)) in per_session.iter().enumerate() {
            println!("  session {}: {d} of {n} commands differ", k + 1);
        }
    }
    let late_unsynced = late_from.is_some() && resumed_at.is_empty();
    if let (Some(k), false) = (late_from, late_unsynced) {
        println!(
            "  the recording starts mid-run (its first command is the controller's {k}th): replayed from the snapshot"
        );
    }
    if let (Some(k), true) = (late_from, late_unsynced) {
        println!(
            "  the recording starts mid-run: its first command is the controller's {k}th (the recorder attached \
             after the controller started), and the controller's state then (theta^, filters, frame, mission) \
             is not in it: its commands cannot be reproduced bit for bit"
        );
    }
    let rec_err = mean(steps.iter().filter_map(|s| s.recorded_error));
    let rep_err = mean(steps.iter().map(|s| s.replayed_error));
    if what_if {
        println!(
            "  what-if: `{}` run `{}` on the recorded states ({} steps, open loop)",
            scenario.name,
            run.name,
            steps.len()
        );
        println!("  {:<28} {:>12} {:>12}", "", "recorded", "what-if");
        println!("  {:<28} {:>12.4} {:>12.4}", "mean distance error [m]", rec_err, rep_err);
        let last = |f: &dyn Fn(&Step) -> f64| steps.last().map_or(f64::NAN, f);
        println!(
            "  {:<28} {:>12.4} {:>12.4}",
            "final distance error [m]",
            last(&|s| s.recorded_error.unwrap_or(f64::NAN)),
            last(&|s| s.replayed_error)
        );
        println!(
            "  {:<28} {:>12.4} {:>12.4}",
            "mean |u_ref| [m/s]",
            mean(steps.iter().map(|s| s.recorded.u_ref.abs())),
            mean(steps.iter().map(|s| s.replayed.u_ref.abs()))
        );
        println!("  commands that differ: {differ} of {n}");
    } else if differ == 0 && missing == 0 && gapped {
        println!(
            "  {n} commands ({} steps, {stops} stops) replayed around the gaps: all bit-identical to the recording",
            steps.len()
        );
    } else if differ == 0 && missing == 0 {
        println!("  {n} commands ({} steps, {stops} stops): all bit-identical to the recording", steps.len());
    } else {
        println!("  {differ} of {n} commands differ from the recording; first: {}", first_diff.unwrap_or_default());
    }
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        let path = dir.join("replay.csv");
        let mut w = csv::Writer::from_path(&path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
        let io = |e: csv::Error| format!("cannot write {}: {e}", path.display());
        w.write_record([
            "t",
            "state_seq",
            "x",
            "y",
            "u_ref_recorded",
            "w_ref_recorded",
            "u_ref_replayed",
            "w_ref_replayed",
            "dist_error_recorded",
            "dist_error_replayed",
        ])
        .map_err(io)?;
        for s in &steps {
            let f = |v: f64| format!("{v:?}");
            w.write_record([
                f(s.t),
                s.state.seq.to_string(),
                f(s.state.x),
                f(s.state.y),
                f(s.recorded.u_ref),
                f(s.recorded.w_ref),
                f(s.replayed.u_ref),
                f(s.replayed.w_ref),
                s.recorded_error.map_or(String::new(), f),
                f(s.replayed_error),
            ])
            .map_err(io)?;
        }
        w.flush().map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        println!("  wrote {}", path.display());
    }
    Ok(match () {
        _ if what_if => ExitCode::SUCCESS,
        _ if differ == 0 && missing == 0 && gapped => ExitCode::from(EXIT_GAPS),
        _ if differ == 0 && missing == 0 => ExitCode::SUCCESS,
        // a recording that starts mid-run without a snapshot, or differs only after a restart,
        // is incomplete, not a controller that changed
        _ if late_unsynced || per_session.first().is_some_and(|p| p.1 == 0) && sessions > 1 => {
            ExitCode::from(EXIT_GAPS)
        }
        _ => ExitCode::FAILURE,
    })
}
