//! `mission`: give a running controller work, and follow it.
//!
//! ```text
//! mission send square.toml            # a mission file (TOML, or JSON by its .json name)
//! mission send --path "1,0 1,1 0,1 0,0"     # waypoints x,y[,heading], relative to the robot
//! mission send --goto 2,1,1.57 --absolute   # a pose in the odometry frame
//! mission send --csv path.csv         # a timed trajectory (t,x,y rows)
//! mission send --eight 1,0.25 --wait  # the author's eight here, and wait for the outcome
//! mission pause | resume | cancel [--all] | status [--watch [--until-done]] [--json]
//! ```
//!
//! `send --wait` follows the mission to its end: on a terminal as one progress bar, otherwise
//! one line per change of state. `status --watch` follows whatever is in force, mission after
//! mission, one line per change, until Ctrl-C; with `--until-done` until the mission in force
//! (on an idle robot: the next one) ends.
//!
//! Exit codes: 0 accepted (with `--wait`: succeeded), 2 bad input, 3 no controller answers for
//! the robot, 4 refused (the reason is printed), 5 the mission failed or was cancelled
//! (`--wait`, `status --watch`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::{Args, Parser, Subcommand};
use runtime::bus::{MissionClient, MissionStatusSubscriber};
use shared_types::config::TrajectoryConfig;
use shared_types::mission::{
    op, GotoSpec, HoldSpec, MissionFrame, MissionKind, MissionReply, MissionRequest, MissionSpec, MissionState,
    MissionStatus, PathSpec, TimedSpec,
};

/// Exit code: the mission was refused.
const EXIT_REFUSED: u8 = 4;
/// Exit code: no controller answers.
const EXIT_UNREACHABLE: u8 = 3;
/// Exit code: the mission failed or was cancelled.
const EXIT_NOT_DONE: u8 = 5;

/// Gives a running controller missions (paths, poses, trajectories) and follows their progress.
#[derive(Parser, Debug)]
#[command(name = "mission", version)]
struct Cli {
    /// Robot id.
    #[arg(long, default_value = "pioneer", global = true)]
    robot: String,
    /// One JSON object per line instead of text.
    #[arg(long, global = true)]
    json: bool,
    /// How long to wait for the controller's answer [s].
    #[arg(long, default_value_t = 3.0, global = true, value_parser = runtime::cli::positive_seconds)]
    timeout_s: f64,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Send a mission: from a file, or from the flags.
    Send(SendArgs),
    /// Pause the mission in force (it comes to rest along the limits, its time frozen).
    Pause,
    /// Resume it where it was.
    Resume,
    /// Cancel it (it comes to rest along the limits).
    Cancel {
        /// The queued missions too.
        #[arg(long)]
        all: bool,
    },
    /// The mission in force and its progress.
    Status {
        /// Follow the missions, one line per change of state, until Ctrl-C.
        #[arg(long)]
        watch: bool,
        /// With --watch: until the mission in force (on an idle robot, the next) ends.
        #[arg(long, requires = "watch")]
        until_done: bool,
    },
}

#[derive(Args, Debug)]
struct SendArgs {
    /// A mission file (TOML, or JSON when it ends in .json).
    file: Option<PathBuf>,
    /// Waypoints `x,y[,heading] x,y ...` [m, m, rad].
    #[arg(long, conflicts_with_all = ["file", "goto", "hold", "csv", "eight"])]
    path: Option<String>,
    /// A pose `x,y[,heading]` to go to.
    #[arg(long, conflicts_with_all = ["file", "hold", "csv", "eight"])]
    goto: Option<String>,
    /// Hold still here [for this many seconds; default: until cancelled].
    #[arg(long, num_args = 0..=1, default_missing_value = "0", conflicts_with_all = ["file", "csv", "eight"])]
    hold: Option<f64>,
    /// A timed trajectory from a CSV of `t,x,y` rows.
    #[arg(long, conflicts_with_all = ["file", "eight"])]
    csv: Option<PathBuf>,
    /// The author's eight `R,omega` [m, rad/s] (default 1,0.25).
    #[arg(long, num_args = 0..=1, default_missing_value = "1,0.25", conflicts_with = "file")]
    eight: Option<String>,
    /// Coordinates in the odometry frame (default: relative to the robot where it starts).
    #[arg(long)]
    absolute: bool,
    /// Queue behind the mission in force (default: preempt it).
    #[arg(long)]
    queue: bool,
    /// A name for the mission.
    #[arg(long)]
    name: Option<String>,
    /// Wait for the mission's outcome (exit 0 succeeded, 5 failed or cancelled).
    #[arg(long)]
    wait: bool,
}

fn numbers(flag: &str, s: &str, n: std::ops::RangeInclusive<usize>) -> Result<Vec<f64>, String> {
    let v: Result<Vec<f64>, _> = s.split(',').map(|x| x.trim().parse::<f64>()).collect();
    match v {
        Ok(v) if n.contains(&v.len()) && v.iter().all(|x| x.is_finite()) => Ok(v),
        _ => Err(format!("{flag} `{s}`: expected {} to {} finite numbers separated by commas", n.start(), n.end())),
    }
}

fn spec(a: &SendArgs) -> Result<MissionSpec, String> {
    let mut spec = match &a.file {
        Some(f) => MissionSpec::from_file(f).map_err(|e| e.to_string())?,
        None => MissionSpec::default(),
    };
    if let Some(p) = &a.path {
        let waypoints = p.split_whitespace().map(|w| numbers("--path", w, 2..=3)).collect::<Result<_, _>>()?;
        spec.path = Some(PathSpec { waypoints });
    }
    if let Some(g) = &a.goto {
        let v = numbers("--goto", g, 2..=3)?;
        spec.goto = Some(GotoSpec { x: v[0], y: v[1], heading: v.get(2).copied() });
    }
    if let Some(h) = a.hold {
        spec.hold = Some(HoldSpec { duration_s: (h > 0.0).then_some(h) });
    }
    if let Some(c) = &a.csv {
        spec.timed = Some(TimedSpec { points: csv_rows(c)? });
    }
    if let Some(e) = &a.eight {
        let v = numbers("--eight", e, 2..=2)?;
        spec.trajectory = Some(TrajectoryConfig::Eight { radius: v[0], omega: v[1], start: [0.0, 0.0] });
    }
    if a.absolute {
        spec.frame = MissionFrame::Absolute;
    }
    spec.queue |= a.queue;
    if let Some(n) = &a.name {
        spec.name = n.clone();
    }
    if spec.name.is_empty() {
        spec.name = MissionKind::name(spec_kind(&spec)).into();
    }
    spec.validate().map_err(|e| e.to_string())?;
    Ok(spec)
}

fn spec_kind(s: &MissionSpec) -> u32 {
    if s.trajectory.is_some() || s.path.is_some() || s.timed.is_some() || s.goto.is_some() || s.hold.is_some() {
        s.kind() as u32
    } else {
        0
    }
}

/// The rows of a `t,x,y` CSV, checked as the scenario's CSV trajectories are (errors name the
/// file and line).
fn csv_rows(path: &Path) -> Result<Vec<[f64; 3]>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("--csv {}: {e}", path.display()))?;
    controller::trajectory::CsvPath::parse(&text, path).map_err(|e| e.to_string())?;
    let mut rows = vec![];
    for line in text.lines() {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') || l.starts_with('t') {
            continue;
        }
        let v: Vec<f64> = l.split(',').filter_map(|x| x.trim().parse().ok()).collect();
        if v.len() == 3 {
            rows.push([v[0], v[1], v[2]]);
        }
    }
    Ok(rows)
}

struct Session {
    client: MissionClient,
    status: MissionStatusSubscriber,
    timeout: Duration,
    json: bool,
}

impl Session {
    fn ask(&self, req: &MissionRequest) -> Result<MissionReply, (u8, String)> {
        if !self.client.served() {
            return Err((
                EXIT_UNREACHABLE,
                "no controller serves missions for this robot (is `controller run` running?)".into(),
            ));
        }
        match self.client.request(req, self.timeout) {
            Ok(Some(r)) => Ok(r),
            Ok(None) => Err((EXIT_UNREACHABLE, format!("the controller did not answer within {:?}", self.timeout))),
            Err(e) => Err((EXIT_UNREACHABLE, e.to_string())),
        }
    }

    fn print_reply(&self, what: &str, r: &MissionReply) {
        let state = MissionState::from_code(r.state).name();
        if self.json {
            let v = serde_json::json!({
                "request": what, "accepted": r.accepted == 1, "mission": r.mission_id, "state": state,
                "reason": r.reason.as_str(),
            });
            println!("{v}");
        } else if r.accepted == 1 {
            let note = if r.reason.as_str().is_empty() { String::new() } else { format!(" ({})", r.reason.as_str()) };
            println!("mission {}: {what} accepted, {state}{note}", r.mission_id);
        } else {
            println!("mission: {what} refused: {}", r.reason.as_str());
        }
    }

    fn newest(&self) -> Option<MissionStatus> {
        self.status.latest().ok().and_then(|(s, _)| s)
    }

    /// Follows the status: once, for ever, or until a mission ends (its id; 0: the one in
    /// force, or on an idle robot the next). One line per change of state; with a mission to
    /// wait for on a terminal, one progress bar instead.
    fn watch(&self, until: Until) -> u8 {
        let mut target = match until {
            Until::Ends(id) if id != 0 => Some(id),
            _ => None,
        };
        let bar =
            (matches!(until, Until::Ends(_)) && !self.json && std::io::IsTerminal::is_terminal(&std::io::stdout()))
                .then(|| {
                    let bar = indicatif::ProgressBar::new(100);
                    let style = indicatif::ProgressStyle::with_template("{bar:40} {pos:>3}% {msg}")
                        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar());
                    bar.set_style(style);
                    bar
                });
        let mut last: Option<(u64, u32)> = None;
        let mut seen = Instant::now();
        let started = Instant::now();
        loop {
            if let Some(st) = self.newest() {
                seen = Instant::now();
                let state = MissionState::from_code(st.state);
                if until == Until::Once {
                    println!("{}", status_line(&st, self.json));
                    return 0;
                }
                if target.is_none() && until == Until::Ends(0) && st.mission_id != 0 && !state.is_terminal() {
                    target = Some(st.mission_id);
                }
                let ours = target.is_none_or(|t| st.mission_id == t);
                if ours {
                    if let Some(b) = &bar {
                        if st.fraction.is_finite() {
                            b.set_position((st.fraction * 100.0).round() as u64);
                        }
                        b.set_message(progress_message(&st));
                    }
                    if last != Some((st.mission_id, st.state)) {
                        last = Some((st.mission_id, st.state));
                        match &bar {
                            Some(b) => b.println(status_line(&st, false)),
                            None => println!("{}", status_line(&st, self.json)),
                        }
                    }
                }
                if target == Some(st.mission_id) && state.is_terminal() {
                    if let Some(b) = &bar {
                        b.finish_and_clear();
                    }
                    return if state == MissionState::Succeeded { 0 } else { EXIT_NOT_DONE };
                }
            } else if until == Until::Once && started.elapsed() > self.timeout {
                eprintln!("mission: error: no mission status from the controller within {:?}", self.timeout);
                return EXIT_UNREACHABLE;
            }
            if seen.elapsed() > Duration::from_secs(5) && !self.client.served() {
                if let Some(b) = &bar {
                    b.abandon();
                }
                eprintln!("mission: error: the controller is gone");
                return EXIT_UNREACHABLE;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

/// How far `watch` follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Until {
    /// The status now, once.
    Once,
    /// Until Ctrl-C.
    Forever,
    /// Until this mission ends (0: the one in force, or the next).
    Ends(u64),
}

fn num(v: f64) -> serde_json::Value {
    if v.is_finite() {
        serde_json::json!(v)
    } else {
        serde_json::Value::Null
    }
}

/// The progress bar's message: the state, the error and the time left.
fn progress_message(st: &MissionStatus) -> String {
    let state = MissionState::from_code(st.state).name();
    let err = if st.dist_error_m.is_finite() { format!(" | error {:.3} m", st.dist_error_m) } else { String::new() };
    let left = if st.time_left_s.is_finite() { format!(" | {:.1} s left", st.time_left_s) } else { String::new() };
    format!("mission {} {state}{err}{left}", st.mission_id)
}

fn status_line(st: &MissionStatus, json: bool) -> String {
    let state = MissionState::from_code(st.state).name();
    let kind = MissionKind::name(st.kind);
    if json {
        let v = serde_json::json!({
            "mission": st.mission_id, "state": state, "kind": kind, "name": st.name.as_str(),
            "fraction": num(st.fraction), "dist_error_m": num(st.dist_error_m),
            "mean_dist_error_m": num(st.mean_dist_error_m), "time_left_s": num(st.time_left_s),
            "elapsed_s": num(st.elapsed_s), "queued": st.queued, "reason": st.reason.as_str(),
            "goal_dist_m": num(st.goal_dist_m), "goal_heading_rad": num(st.goal_heading_rad),
            "goal_tolerance_m": num(st.goal_tolerance_m), "heading_tolerance_rad": num(st.heading_tolerance_rad),
        });
        return v.to_string();
    }
    if st.mission_id == 0 {
        let queued = if st.queued > 0 { format!(", {} queued", st.queued) } else { String::new() };
        return format!("mission: none (idle){queued}");
    }
    let done = if st.fraction.is_finite() { format!(" {:.0}%", 100.0 * st.fraction) } else { String::new() };
    let left = if st.time_left_s.is_finite() { format!(" | {:.1} s left", st.time_left_s) } else { String::new() };
    let err = if st.dist_error_m.is_finite() { format!(" | error {:.3} m", st.dist_error_m) } else { String::new() };
    let mean =
        if st.mean_dist_error_m.is_finite() { format!(" (mean {:.3} m)", st.mean_dist_error_m) } else { String::new() };
    let goal = if st.goal_dist_m.is_finite() {
        format!(
            " | goal {:.3} m, {:.3} rad (tolerances {} m, {} rad)",
            st.goal_dist_m, st.goal_heading_rad, st.goal_tolerance_m, st.heading_tolerance_rad
        )
    } else {
        String::new()
    };
    let why = if st.reason.as_str().is_empty() { String::new() } else { format!(" | {}", st.reason.as_str()) };
    format!(
        "mission {} `{}` ({kind}) {state}{done}{err}{mean}{left}{goal} | {} queued{why}",
        st.mission_id,
        st.name.as_str(),
        st.queued
    )
}

fn run(cli: Cli) -> Result<u8, (u8, String)> {
    runtime::bus::ServiceNames::for_robot(&cli.robot).map_err(|e| (2, e.to_string()))?;
    let bus = runtime::Bus::open(&cli.robot, &format!("mission-{}", std::process::id()))
        .map_err(|e| (EXIT_UNREACHABLE, e.to_string()))?;
    let s = Session {
        client: bus.mission_client().map_err(|e| (EXIT_UNREACHABLE, e.to_string()))?,
        status: bus.mission_status_subscriber().map_err(|e| (EXIT_UNREACHABLE, e.to_string()))?,
        timeout: Duration::from_secs_f64(cli.timeout_s),
        json: cli.json,
    };
    let id = runtime::clock::monotonic_ns() ^ ((std::process::id() as u64) << 40);
    let (what, req, wait) = match &cli.command {
        Command::Send(a) => {
            let spec = spec(a).map_err(|e| (2, e))?;
            (spec.name.clone(), MissionRequest::send(id, &spec).map_err(|e| (2, e.to_string()))?, a.wait)
        }
        Command::Pause => ("pause".into(), MissionRequest::simple(id, op::PAUSE), false),
        Command::Resume => ("resume".into(), MissionRequest::simple(id, op::RESUME), false),
        Command::Cancel { all } => {
            let mut r = MissionRequest::simple(id, op::CANCEL);
            if *all {
                (r.len, r.bytes[0]) = (1, 1);
            }
            ("cancel".into(), r, false)
        }
        Command::Status { watch, until_done } => {
            // the status topic has history 1: the newest is there at once
            let until = match (watch, until_done) {
                (false, _) => Until::Once,
                (true, false) => Until::Forever,
                (true, true) => Until::Ends(0),
            };
            return Ok(s.watch(until));
        }
    };
    let reply = s.ask(&req)?;
    s.print_reply(&what, &reply);
    if reply.accepted != 1 {
        return Ok(EXIT_REFUSED);
    }
    Ok(if wait { s.watch(Until::Ends(reply.mission_id)) } else { 0 })
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => return runtime::cli::clap_error("mission", e),
    };
    match run(cli) {
        Ok(code) => ExitCode::from(code),
        Err((code, e)) => {
            eprintln!("mission: error: {e}");
            ExitCode::from(code)
        }
    }
}
