//! `sim-system`: the whole simulated system in one command. Starts `controller run` and
//! `plant-sim run` as two separate processes on the same robot id, lets their live summaries
//! through, and after `--duration-s` (or on Ctrl-C) stops them the way an operator would:
//! SIGINT to the controller (it sends a final zero command), then to the plant (it brings the
//! robot to rest). Both record their logs into `--out`, and a `recorder` (started first, stopped
//! last) records every message of the robot's services into `--out`/recording, unless
//! `--no-record`.
//!
//! By default the plant runs 10 times faster than real time (`--time-scale`) for the scenario's
//! duration: the built-in author-eight's 200 s take 20 s, long enough to see adaptation (from
//! 100 s) bring the error down. It ends with the mean distance error in the scenario's windows
//! and the plots, from the controller's log.
//!
//! The scenario and the robot id are checked before anything starts, and the children die with
//! the launcher, even on kill -9: each is started with PR_SET_PDEATHSIG = SIGINT, so it stops as
//! on Ctrl-C (the controller sends its final zero, the plant brakes to rest) and releases its
//! resources.
//!
//! `--robots N` runs a fleet on this host: robots `<robot>-0` .. `<robot>-<N-1>`, each its own
//! plant and controller processes, logs in `<out>/<robot>-<i>`, and one recorder for all
//! (`<out>/recording/<robot>-<i>`). The headline is then one line per robot.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode};
use std::time::{Duration, Instant};

use clap::Parser;
use launchers::launch::{self, interrupt, reap};
use runtime::bus::Role;

/// Runs plant-sim and controller as separate processes over iceoryx2.
#[derive(Parser, Debug)]
#[command(name = "sim-system", version)]
struct Args {
    /// Robot id (names the iceoryx2 services).
    #[arg(long, default_value = "pioneer")]
    robot: String,
    /// Scenario file (default: the built-in author-eight scenario).
    #[arg(long)]
    config: Option<PathBuf>,
    /// How long to run [s of simulated time] (default: the scenario's duration, 200 s for the
    /// built-in author-eight).
    #[arg(long, value_parser = runtime::cli::positive_seconds, allow_negative_numbers = true)]
    duration_s: Option<f64>,
    /// Run the plant's fixed rate this many times faster than real time (1-100; 1 = real
    /// time). The processes and their deadlines are the same, on a faster grid. Default 10; 1
    /// with --idle.
    #[arg(long)]
    time_scale: Option<f64>,
    /// Start with no mission: the robot holds still until one is sent (`mission send ...`),
    /// in real time and until Ctrl-C unless --time-scale or --duration-s say otherwise.
    #[arg(long)]
    idle: bool,
    /// Busy-poll instead of event wake-ups (needs two free cores).
    #[arg(long)]
    busy_poll: bool,
    /// Where the plant and controller logs go.
    #[arg(long, default_value = "out/system")]
    out: PathBuf,
    /// Do not record the services (by default a recorder writes `<out>/recording`).
    #[arg(long)]
    no_record: bool,
    /// Run a fleet of N robots, `<robot>-0` .. `<robot>-<N-1>`, each its own plant and
    /// controller, logs in `<out>/<robot>-<i>`, one recorder for all.
    #[arg(long, value_name = "N")]
    robots: Option<u32>,
    /// The simulated robot's world: an ARIA map (walls for its sonar and bumpers; the
    /// collision guard stops it short of them), as `plant-sim run --map`.
    #[arg(long)]
    map: Option<PathBuf>,
    #[command(flatten)]
    scenario: launch::ScenarioFlags,
}

fn main() -> ExitCode {
    match run(runtime::cli::parse::<Args>("sim-system")) {
        Ok(code) => code,
        Err(e) => runtime::cli::fail("sim-system", e),
    }
}

/// Starts `bin` (`controller` or `plant-sim`, which gets `duration_s` of simulated time and
/// its ticks' `phase_ms` into the period) for robot `robot`.
fn spawn(
    bin: &Path,
    args: &Args,
    robot: &str,
    log: &Path,
    duration_s: Option<f64>,
    phase_ms: Option<f64>,
    progress: &launch::Progress,
) -> Result<Child, String> {
    let mut cmd = Command::new(bin);
    cmd.args(["run", "--robot", robot]).arg("--log").arg(log);
    if let Some(c) = &args.config {
        cmd.arg("--config").arg(c);
    }
    args.scenario.pass(&mut cmd);
    if args.busy_poll {
        cmd.arg("--busy-poll");
    }
    if bin.file_name().is_some_and(|n| n == "plant-sim") {
        cmd.args(["--time-scale", &time_scale(args).to_string()]);
        if let Some(m) = &args.map {
            cmd.arg("--map").arg(m);
        }
    } else if args.idle {
        cmd.arg("--idle");
    }
    if let Some(d) = duration_s {
        cmd.args(["--duration-s", &d.to_string()]);
    }
    if let Some(p) = phase_ms {
        cmd.args(["--phase-ms", &p.to_string()]);
    }
    progress.prepare(&mut cmd);
    let mut child = launch::spawn_bound(cmd)?;
    progress.attach(&mut child);
    Ok(child)
}

/// The run's headline from the controller's log, by the lab's `experiment --from-log`: the
/// mean distance error in the scenario's windows (before and after adaptation for the built-in
/// default), and the plots. It prints on our stdout.
/// Whether every period was answered in time (false: the headline says how many were not).
/// In a fleet each line is prefixed with the robot id (and no plots are drawn).
fn summarize(bin: &Path, args: &Args, m: &Member, duration_s: f64) -> bool {
    let (ctl_log, plant_log) = (&m.ctl_log, &m.plant_log);
    let mut cmd = Command::new(bin);
    if let Some(c) = &args.config {
        cmd.arg(c);
    }
    if let Some(r) = &args.scenario.run {
        cmd.args(["--run", r]);
    }
    cmd.arg("--from-log").arg(ctl_log).arg("--plant-log").arg(plant_log);
    cmd.args(["--until-s", &duration_s.to_string()]).arg("--out").arg(&m.out);
    let status = if args.robots.is_some() {
        cmd.arg("--no-plots");
        cmd.output().map(|o| {
            for line in String::from_utf8_lossy(&o.stdout).lines().filter(|l| !l.trim().is_empty()) {
                println!("{}: {line}", m.robot);
            }
            o.status
        })
    } else {
        cmd.status()
    };
    match status {
        Ok(st) if st.success() => true,
        Ok(st) if st.code() == Some(5) => false,
        Ok(st) => {
            eprintln!("sim-system: no summary: experiment --from-log exited {st}");
            true
        }
        Err(e) => {
            eprintln!("sim-system: no summary: cannot run {}: {e}", bin.display());
            true
        }
    }
}

/// The time scale: as given, else 10 (1 with --idle).
fn time_scale(args: &Args) -> f64 {
    args.time_scale.unwrap_or(if args.idle { 1.0 } else { 10.0 })
}

/// One robot of the run: its processes and logs.
struct Member {
    robot: String,
    out: PathBuf,
    plant_log: PathBuf,
    ctl_log: PathBuf,
    ctl: Option<Child>,
    plant: Option<Child>,
    /// The plant's exit code once it ended the run.
    plant_done: Option<Option<i32>>,
    ctl_code: Option<i32>,
}

/// Waits (30 s at most) until `want` processes listen for each member's states; an error names
/// the robot whose controller exited or never listened.
fn wait_listening(members: &mut [Member], want: usize) -> Result<(), String> {
    let until = Instant::now() + Duration::from_secs(30);
    for m in members {
        let bus = runtime::Bus::open(&m.robot, "sim-system-start").map_err(|e| e.to_string())?;
        while bus.state_listener_count().map_err(|e| e.to_string())? < want {
            if let Some(Ok(Some(st))) = m.ctl.as_mut().map(|c| c.try_wait()) {
                return Err(format!("the controller of `{}` exited before it listened for states ({st})", m.robot));
            }
            if Instant::now() > until {
                return Err(format!("the controller of `{}` did not listen for states within 30 s", m.robot));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    Ok(())
}

/// Stops every member, then the recorder.
/// The operator's stop, all robots at once: the controllers first (each sends its final
/// zero), then the plants that have not ended their run (each brings its robot to rest).
fn stop_all(members: &mut [Member], rec: Option<launch::Recorder>) {
    for c in members.iter().filter_map(|m| m.ctl.as_ref()) {
        interrupt(c);
    }
    for m in members.iter_mut() {
        if let Some(mut c) = m.ctl.take() {
            m.ctl_code = reap(&mut c, Duration::from_secs(5));
        }
    }
    for m in members.iter().filter(|m| m.plant_done.is_none()) {
        if let Some(p) = &m.plant {
            interrupt(p);
        }
    }
    for m in members.iter_mut() {
        if let Some(mut p) = m.plant.take() {
            let code = reap(&mut p, Duration::from_secs(10));
            m.plant_done.get_or_insert(code);
        }
    }
    // the recorder last: it drains what the others sent on their way out
    if let Some(r) = rec {
        let out = r.out.clone();
        eprintln!("sim-system: recorder exit {}; recording: {}", launch::describe(r.stop()), out.display());
    }
}

fn run(mut args: Args) -> Result<ExitCode, String> {
    // everything that can be checked before a robot moves is checked first
    let ids = runtime::cli::fleet_ids(&args.robot, args.robots)?;
    let common = runtime::cli::CommonArgs {
        robot: args.robot.clone(),
        config: args.config.clone(),
        run: args.scenario.run.clone(),
        json: args.scenario.json,
        set: args.scenario.set.clone(),
        deploy: args.scenario.deploy,
    };
    if args.scenario.deploy && args.config.is_some() {
        return Err("--deploy is the built-in deploy profile: give it or --config, not both".into());
    }
    let loaded = common.load().map_err(|e| e.to_string())?;
    // a scenario that starts idle (the deploy profile) runs as --idle does
    args.idle |= loaded.run.controller.start == shared_types::config::StartMode::Idle;
    let scale = time_scale(&args);
    if !(scale.is_finite() && (1.0..=100.0).contains(&scale)) {
        return Err(format!("--time-scale {scale}: must be within [1, 100]"));
    }
    // idle: until Ctrl-C, unless a duration is given
    let duration_s = args.duration_s.or((!args.idle).then_some(loaded.scenario.duration_s));
    // one period more, so that the scenario's last window is reached
    let wall_s = duration_s.map_or(f64::INFINITY, |d| (d + loaded.scenario.process_period_s()) / scale);
    // one robot id, one system: nothing starts when a role of any robot is taken
    let mut roles = vec![Role::RobotSide, Role::Controller];
    if !args.no_record {
        roles.push(Role::Recorder);
    }
    for id in &ids {
        launch::check_roles(id, "sim-system", &roles)?;
    }
    let bins = launch::sibling_binaries(&[
        ("controller", "controller"),
        ("plant-sim", "plant-sim"),
        ("recorder", "recorder"),
        ("lab", "experiment"),
    ])?;
    let (ctl_bin, plant_bin, rec_bin, lab_bin) = (&bins[0], &bins[1], &bins[2], &bins[3]);
    let mut members = Vec::with_capacity(ids.len());
    for id in &ids {
        let out = if args.robots.is_some() { args.out.join(id) } else { args.out.clone() };
        std::fs::create_dir_all(&out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
        let (plant_log, ctl_log) = (out.join("plant.csv"), out.join("controller.csv"));
        // a new run's logs replace the last run's (the controller appends across its own restarts)
        for f in [&plant_log, &ctl_log] {
            match std::fs::remove_file(f) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(format!("cannot replace {}: {e}", f.display()))
                }
                _ => {}
            }
        }
        members.push(Member {
            robot: id.clone(),
            out,
            plant_log,
            ctl_log,
            ctl: None,
            plant: None,
            plant_done: None,
            ctl_code: None,
        });
    }
    let stop = runtime::shutdown::Stop::on_signals().map_err(|e| format!("cannot install signal handler: {e}"))?;
    let what = match duration_s {
        Some(d) => format!("{d} s of `{}` at {scale}x ({wall_s:.1} s)", loaded.scenario.name),
        None => format!(
            "`{}` idle at {scale}x until Ctrl-C: send it missions (`mission --robot {} send ...`)",
            loaded.scenario.name, ids[0]
        ),
    };
    if let [m] = &members[..] {
        let (p, c) = (m.plant_log.display(), m.ctl_log.display());
        eprintln!("sim-system: robot `{}`, {what}; logs in {p} and {c}", m.robot);
    } else {
        let (first, last) = (&ids[0], &ids[ids.len() - 1]);
        eprintln!(
            "sim-system: {} robots `{first}` .. `{last}`, {what}; logs in {}/<robot>",
            ids.len(),
            args.out.display()
        );
    }
    // a progress bar on a terminal, for a run of a known length (the children's logs above it)
    let progress = launch::Progress::new(duration_s.filter(|_| !args.idle), scale);
    let rec = if args.no_record {
        None
    } else {
        let r = launch::Recorder::start(
            rec_bin,
            &args.robot,
            args.robots,
            args.out.join("recording"),
            args.config.as_deref(),
            &args.scenario,
            Some(&progress),
        )?;
        eprintln!("sim-system: recording into {}", r.out.display());
        Some(r)
    };
    // the controllers first: each waits for the first state, so its plant's first state is
    // answered and the trajectory starts with the plant's session
    let plant_s = duration_s.map(|d| d + loaded.scenario.process_period_s());
    let mut failed = None;
    for m in members.iter_mut() {
        match spawn(ctl_bin, &args, &m.robot, &m.ctl_log, None, None, &progress) {
            Ok(c) => m.ctl = Some(c),
            Err(e) => {
                failed = Some(e);
                break;
            }
        }
    }
    // a fleet's ticks are spread evenly over the period: the controllers wake one after the
    // other, not all at once
    let wall_period_ms = loaded.scenario.process_period_s() / scale * 1e3;
    let n = members.len();
    let phase = |i: usize| (n > 1).then(|| (wall_period_ms * i as f64 / n as f64 * 1e3).round() / 1e3);
    // each plant starts once its controller listens for states (the recorder too), so that
    // the first state is answered however long a fleet's controllers take to start
    if failed.is_none() {
        let want = 1 + usize::from(!args.no_record);
        if let Err(e) = wait_listening(&mut members, want) {
            failed = Some(e);
        }
    }
    if failed.is_none() {
        for (i, m) in members.iter_mut().enumerate() {
            match spawn(plant_bin, &args, &m.robot, &m.plant_log, plant_s, phase(i), &progress) {
                Ok(p) => m.plant = Some(p),
                Err(e) => {
                    failed = Some(e);
                    break;
                }
            }
        }
    }
    if let Some(e) = failed {
        stop_all(&mut members, rec);
        progress.finish();
        return Err(e);
    }
    // each plant ends its run on its simulated time (a stall of the machine pauses it, so the
    // wall time is at least `wall_s`); past twice that it is stopped
    let started = Instant::now();
    let mut early = None;
    'run: while !stop.requested() {
        for m in members.iter_mut() {
            if let Some(Ok(Some(st))) = m.ctl.as_mut().map(|c| c.try_wait()) {
                early = Some(format!("controller of `{}` exited early ({st})", m.robot));
                break 'run;
            }
            if m.plant_done.is_none() {
                if let Some(Ok(Some(st))) = m.plant.as_mut().map(|p| p.try_wait()) {
                    if !(st.success() && started.elapsed().as_secs_f64() >= wall_s * 0.99) {
                        early = Some(format!("plant-sim of `{}` exited early ({st})", m.robot));
                        m.plant_done = Some(st.code());
                        break 'run;
                    }
                    m.plant_done = Some(st.code());
                }
            }
        }
        if members.iter().all(|m| m.plant_done.is_some()) {
            break;
        }
        if started.elapsed().as_secs_f64() > 2.0 * wall_s + 30.0 {
            early = Some(format!("plant-sim had not ended the run after {:.0} s", started.elapsed().as_secs_f64()));
            break;
        }
        progress.at(started.elapsed().as_secs_f64());
        std::thread::sleep(Duration::from_millis(50));
    }
    stop_all(&mut members, rec);
    progress.finish();
    for m in &members {
        let (ctl, plant) = (launch::describe(m.ctl_code), launch::describe(m.plant_done.flatten()));
        let (p, c) = (m.plant_log.display(), m.ctl_log.display());
        eprintln!("sim-system: `{}`: controller exit {ctl}, plant-sim exit {plant}; logs: {p}, {c}", m.robot);
    }
    // the exit codes' table: 1 a child died, 5 the run was disturbed, 0 done
    if let Some(e) = early {
        eprintln!("sim-system: error: {e}");
        return Ok(ExitCode::from(runtime::cli::EXIT_PEER));
    }
    let mut clean = true;
    if let (Some(d), false) = (duration_s, args.idle) {
        for m in &members {
            clean &= summarize(lab_bin, &args, m, d);
        }
    }
    if !clean {
        return Ok(ExitCode::from(5));
    }
    let ok = members.iter().all(|m| m.ctl_code == Some(0) && m.plant_done == Some(Some(0)));
    Ok(if ok { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
