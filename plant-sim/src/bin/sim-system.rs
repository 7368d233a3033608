//! `sim-system`: the whole simulated system in one command. Starts `plant-sim run` and
//! `controller run` as two separate processes on the same robot id, lets their live summaries
//! through, and after `--duration-s` (or on Ctrl-C) stops them the way an operator would:
//! SIGINT to the controller (it sends a final zero command), then to the plant (it brings the
//! robot to rest). Both record their logs into `--out`, and a `recorder` (started first, stopped
//! last) records every message of the robot's services into `--out`/recording, unless
//! `--no-record`.
//!
//! The scenario and the robot id are checked before anything starts, and the children die with
//! the launcher, even on kill -9: each is started with PR_SET_PDEATHSIG = SIGINT, so it stops as
//! on Ctrl-C (the controller sends its final zero, the plant brakes to rest) and releases its
//! resources.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode};
use std::time::{Duration, Instant};

use clap::Parser;
use runtime::launch::{self, interrupt, reap};

/// Runs plant-sim and controller as separate processes over iceoryx2.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    /// Robot id (names the iceoryx2 services).
    #[arg(long, default_value = "pioneer")]
    robot: String,
    /// Scenario file (default: the built-in author-eight scenario).
    #[arg(long)]
    config: Option<PathBuf>,
    /// How long to run [s] (real time; finite and positive).
    #[arg(long, default_value_t = 60.0, value_parser = runtime::cli::positive_seconds, allow_negative_numbers = true)]
    duration_s: f64,
    /// Busy-poll instead of event wake-ups (needs two free cores).
    #[arg(long)]
    busy_poll: bool,
    /// Where the plant and controller logs go.
    #[arg(long, default_value = "out/system")]
    out: PathBuf,
    /// Do not record the services (by default a recorder writes `<out>/recording`).
    #[arg(long)]
    no_record: bool,
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(code) => code,
        Err(e) => runtime::cli::fail("sim-system", e),
    }
}

fn spawn(bin: &Path, args: &Args, log: &Path) -> Result<Child, String> {
    let mut cmd = Command::new(bin);
    cmd.args(["run", "--robot", &args.robot]).arg("--log").arg(log);
    if let Some(c) = &args.config {
        cmd.arg("--config").arg(c);
    }
    if args.busy_poll {
        cmd.arg("--busy-poll");
    }
    launch::spawn_bound(cmd)
}

fn run(args: Args) -> Result<ExitCode, String> {
    // everything that can be checked before a robot moves is checked first
    runtime::bus::ServiceNames::for_robot(&args.robot).map_err(|e| e.to_string())?;
    let common =
        runtime::cli::CommonArgs { robot: args.robot.clone(), config: args.config.clone(), run: None, json: false };
    common.load().map_err(|e| e.to_string())?;
    let bins = launch::sibling_binaries(&[
        ("controller", "controller"),
        ("plant-sim", "plant-sim"),
        ("recorder", "recorder"),
    ])?;
    let (ctl_bin, plant_bin, rec_bin) = (&bins[0], &bins[1], &bins[2]);
    std::fs::create_dir_all(&args.out).map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    let stop = runtime::shutdown::Stop::on_signals().map_err(|e| format!("cannot install signal handler: {e}"))?;
    let (plant_log, ctl_log) = (args.out.join("plant.csv"), args.out.join("controller.csv"));
    eprintln!(
        "sim-system: robot `{}`, {} s; logs in {} and {}",
        args.robot,
        args.duration_s,
        plant_log.display(),
        ctl_log.display()
    );
    let recording = args.out.join("recording");
    let mut rec = if args.no_record {
        None
    } else {
        let mut cmd = Command::new(rec_bin);
        cmd.args(["--robot", &args.robot]).arg("--out").arg(&recording);
        if let Some(c) = &args.config {
            cmd.arg("--config").arg(c);
        }
        let r = launch::spawn_bound(cmd)?;
        eprintln!("sim-system: recording into {}", recording.display());
        // it subscribes before the first state is published
        std::thread::sleep(Duration::from_millis(200));
        Some(r)
    };
    let mut plant = match spawn(plant_bin, &args, &plant_log) {
        Ok(p) => p,
        Err(e) => {
            if let Some(r) = &mut rec {
                interrupt(r);
                reap(r, Duration::from_secs(5));
            }
            return Err(e);
        }
    };
    std::thread::sleep(Duration::from_millis(300));
    let mut ctl = match spawn(ctl_bin, &args, &ctl_log) {
        Ok(c) => c,
        Err(e) => {
            interrupt(&plant);
            reap(&mut plant, Duration::from_secs(10));
            if let Some(r) = &mut rec {
                interrupt(r);
                reap(r, Duration::from_secs(5));
            }
            return Err(e);
        }
    };
    let started = Instant::now();
    let mut early = None;
    while !stop.requested() && started.elapsed().as_secs_f64() < args.duration_s {
        if let Ok(Some(st)) = ctl.try_wait() {
            early = Some(format!("controller exited early ({st})"));
            break;
        }
        if let Ok(Some(st)) = plant.try_wait() {
            early = Some(format!("plant-sim exited early ({st})"));
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    interrupt(&ctl);
    let ctl_code = reap(&mut ctl, Duration::from_secs(5));
    interrupt(&plant);
    let plant_code = reap(&mut plant, Duration::from_secs(10));
    // the recorder last: it drains what the others sent on their way out
    let rec_code = rec.as_mut().map(|r| {
        std::thread::sleep(Duration::from_millis(100));
        interrupt(r);
        reap(r, Duration::from_secs(5))
    });
    if let Some(code) = rec_code {
        eprintln!("sim-system: recorder exit {}; recording: {}", launch::describe(code), recording.display());
    }
    eprintln!(
        "sim-system: controller exit {}, plant-sim exit {}; logs: {}, {}",
        launch::describe(ctl_code),
        launch::describe(plant_code),
        plant_log.display(),
        ctl_log.display()
    );
    if let Some(e) = early {
        return Err(e);
    }
    Ok(if ctl_code == Some(0) && plant_code == Some(0) { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
