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
    #[command(flatten)]
    scenario: launch::ScenarioFlags,
}

fn main() -> ExitCode {
    match run(runtime::cli::parse::<Args>("sim-system")) {
        Ok(code) => code,
        Err(e) => runtime::cli::fail("sim-system", e),
    }
}

/// Starts `bin` (`controller` or `plant-sim`, which gets `duration_s` of simulated time).
fn spawn(bin: &Path, args: &Args, log: &Path, duration_s: Option<f64>) -> Result<Child, String> {
    let mut cmd = Command::new(bin);
    cmd.args(["run", "--robot", &args.robot]).arg("--log").arg(log);
    if let Some(c) = &args.config {
        cmd.arg("--config").arg(c);
    }
    args.scenario.pass(&mut cmd);
    if args.busy_poll {
        cmd.arg("--busy-poll");
    }
    if bin.file_name().is_some_and(|n| n == "plant-sim") {
        cmd.args(["--time-scale", &time_scale(args).to_string()]);
    } else if args.idle {
        cmd.arg("--idle");
    }
    if let Some(d) = duration_s {
        cmd.args(["--duration-s", &d.to_string()]);
    }
    launch::spawn_bound(cmd)
}

/// The run's headline from the controller's log, by the lab's `experiment --from-log`: the
/// mean distance error in the scenario's windows (before and after adaptation for the built-in
/// default), and the plots. It prints on our stdout.
/// Whether every period was answered in time (false: the headline says how many were not).
fn summarize(bin: &Path, args: &Args, ctl_log: &Path, plant_log: &Path, duration_s: f64) -> bool {
    let mut cmd = Command::new(bin);
    if let Some(c) = &args.config {
        cmd.arg(c);
    }
    if let Some(r) = &args.scenario.run {
        cmd.args(["--run", r]);
    }
    cmd.arg("--from-log").arg(ctl_log).arg("--plant-log").arg(plant_log);
    cmd.args(["--until-s", &duration_s.to_string()]).arg("--out").arg(&args.out);
    match cmd.status() {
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

fn run(args: Args) -> Result<ExitCode, String> {
    // everything that can be checked before a robot moves is checked first
    runtime::bus::ServiceNames::for_robot(&args.robot).map_err(|e| e.to_string())?;
    let common = runtime::cli::CommonArgs {
        robot: args.robot.clone(),
        config: args.config.clone(),
        run: args.scenario.run.clone(),
        json: args.scenario.json,
        set: args.scenario.set.clone(),
    };
    let loaded = common.load().map_err(|e| e.to_string())?;
    let scale = time_scale(&args);
    if !(scale.is_finite() && (1.0..=100.0).contains(&scale)) {
        return Err(format!("--time-scale {scale}: must be within [1, 100]"));
    }
    // idle: until Ctrl-C, unless a duration is given
    let duration_s = args.duration_s.or((!args.idle).then_some(loaded.scenario.duration_s));
    // one period more, so that the scenario's last window is reached
    let wall_s = duration_s.map_or(f64::INFINITY, |d| (d + loaded.scenario.process_period_s()) / scale);
    // one robot id, one system: nothing starts when a role is taken
    let mut roles = vec![Role::RobotSide, Role::Controller];
    if !args.no_record {
        roles.push(Role::Recorder);
    }
    launch::check_roles(&args.robot, "sim-system", &roles)?;
    let bins = launch::sibling_binaries(&[
        ("controller", "controller"),
        ("plant-sim", "plant-sim"),
        ("recorder", "recorder"),
        ("lab", "experiment"),
    ])?;
    let (ctl_bin, plant_bin, rec_bin, lab_bin) = (&bins[0], &bins[1], &bins[2], &bins[3]);
    std::fs::create_dir_all(&args.out).map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    let stop = runtime::shutdown::Stop::on_signals().map_err(|e| format!("cannot install signal handler: {e}"))?;
    let (plant_log, ctl_log) = (args.out.join("plant.csv"), args.out.join("controller.csv"));
    // a new run's logs replace the last run's (the controller appends across its own restarts)
    for f in [&plant_log, &ctl_log] {
        match std::fs::remove_file(f) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(format!("cannot replace {}: {e}", f.display()))
            }
            _ => {}
        }
    }
    let what = match duration_s {
        Some(d) => format!("{d} s of `{}` at {scale}x ({wall_s:.1} s)", loaded.scenario.name),
        None => format!(
            "`{}` idle at {scale}x until Ctrl-C: send it missions (`mission --robot {} send ...`)",
            loaded.scenario.name, args.robot
        ),
    };
    eprintln!("sim-system: robot `{}`, {what}; logs in {} and {}", args.robot, plant_log.display(), ctl_log.display());
    let rec = if args.no_record {
        None
    } else {
        let r = launch::Recorder::start(
            rec_bin,
            &args.robot,
            args.out.join("recording"),
            args.config.as_deref(),
            &args.scenario,
        )?;
        eprintln!("sim-system: recording into {}", r.out.display());
        Some(r)
    };
    // the controller first: it waits for the first state, so the plant's first state is
    // answered and the trajectory starts with the plant's session
    let mut ctl = match spawn(ctl_bin, &args, &ctl_log, None) {
        Ok(c) => c,
        Err(e) => {
            let _ = rec.map(launch::Recorder::stop);
            return Err(e);
        }
    };
    std::thread::sleep(Duration::from_millis(300));
    let mut plant =
        match spawn(plant_bin, &args, &plant_log, duration_s.map(|d| d + loaded.scenario.process_period_s())) {
            Ok(p) => p,
            Err(e) => {
                interrupt(&ctl);
                reap(&mut ctl, Duration::from_secs(5));
                let _ = rec.map(launch::Recorder::stop);
                return Err(e);
            }
        };
    // the plant ends the run on its simulated time (a stall of the machine pauses it, so the
    // wall time is at least `wall_s`); past twice that it is stopped
    let started = Instant::now();
    let mut early = None;
    let mut plant_done = None;
    while !stop.requested() {
        if let Ok(Some(st)) = ctl.try_wait() {
            early = Some(format!("controller exited early ({st})"));
            break;
        }
        if let Ok(Some(st)) = plant.try_wait() {
            if !(st.success() && started.elapsed().as_secs_f64() >= wall_s * 0.99) {
                early = Some(format!("plant-sim exited early ({st})"));
            }
            plant_done = Some(st.code());
            break;
        }
        if started.elapsed().as_secs_f64() > 2.0 * wall_s + 30.0 {
            early = Some(format!("plant-sim had not ended the run after {:.0} s", started.elapsed().as_secs_f64()));
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    interrupt(&ctl);
    let ctl_code = reap(&mut ctl, Duration::from_secs(5));
    let plant_code = plant_done.unwrap_or_else(|| {
        interrupt(&plant);
        reap(&mut plant, Duration::from_secs(10))
    });
    // the recorder last: it drains what the others sent on their way out
    if let Some(r) = rec {
        let out = r.out.clone();
        eprintln!("sim-system: recorder exit {}; recording: {}", launch::describe(r.stop()), out.display());
    }
    eprintln!(
        "sim-system: controller exit {}, plant-sim exit {}; logs: {}, {}",
        launch::describe(ctl_code),
        launch::describe(plant_code),
        plant_log.display(),
        ctl_log.display()
    );
    // the exit codes' table: 1 a child died, 5 the run was disturbed, 0 done
    if let Some(e) = early {
        eprintln!("sim-system: error: {e}");
        return Ok(ExitCode::from(runtime::cli::EXIT_PEER));
    }
    let clean = match duration_s {
        Some(d) if !args.idle => summarize(lab_bin, &args, &ctl_log, &plant_log, d),
        _ => true,
    };
    if !clean {
        return Ok(ExitCode::from(5));
    }
    Ok(if ctl_code == Some(0) && plant_code == Some(0) { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
