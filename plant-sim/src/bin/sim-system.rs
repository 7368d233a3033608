//! `sim-system`: the whole simulated system in one command. Starts `plant-sim run` and
//! `controller run` as two separate processes on the same robot id, lets their live summaries
//! through, and after `--duration-s` (or on Ctrl-C) stops them the way an operator would:
//! SIGINT to the controller (it sends a final zero command), then to the plant (it brings the
//! robot to rest). Both record their logs into `--out`.
//!
//! The scenario and the robot id are checked before anything starts, and the children die with
//! the launcher, even on kill -9: each is started with PR_SET_PDEATHSIG = SIGINT, so it stops as
//! on Ctrl-C (the controller sends its final zero, the plant brakes to rest) and releases its
//! resources.

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode};
use std::time::{Duration, Instant};

use clap::Parser;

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
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(code) => code,
        Err(e) => runtime::cli::fail("sim-system", e),
    }
}

/// The sibling binaries; under `cargo run` they are built first (cargo builds only the package
/// of the binary it runs).
fn binaries() -> Result<(PathBuf, PathBuf), String> {
    let exe = std::env::current_exe().map_err(|e| format!("cannot locate myself: {e}"))?;
    let dir = exe.parent().ok_or("executable has no folder")?.to_path_buf();
    if let Ok(cargo) = std::env::var("CARGO") {
        let mut cmd = Command::new(cargo);
        cmd.args([
            "build",
            "--quiet",
            "-p",
            "controller",
            "--bin",
            "controller",
            "-p",
            "plant-sim",
            "--bin",
            "plant-sim",
        ]);
        match dir.file_name().and_then(|n| n.to_str()) {
            Some("debug") | None => {}
            Some(profile) => {
                cmd.args(["--profile", profile]);
            }
        }
        let st = cmd.status().map_err(|e| format!("cannot run cargo build: {e}"))?;
        if !st.success() {
            return Err("cargo build of plant-sim and controller failed".into());
        }
    }
    let (plant, ctl) = (dir.join("plant-sim"), dir.join("controller"));
    for b in [&plant, &ctl] {
        if !b.exists() {
            return Err(format!("{} not found (build the workspace: cargo build --release)", b.display()));
        }
    }
    Ok((plant, ctl))
}

fn spawn(bin: &Path, args: &Args, log: &Path, extra: &[&str]) -> Result<Child, String> {
    let mut cmd = Command::new(bin);
    cmd.args(["run", "--robot", &args.robot]).arg("--log").arg(log).args(extra);
    // SAFETY: prctl and getppid are async-signal-safe; nothing else runs between fork and exec.
    let parent = std::process::id() as libc::pid_t;
    unsafe {
        cmd.pre_exec(move || {
            // the child gets SIGINT (a clean stop) when the launcher dies, however it dies
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGINT as libc::c_ulong, 0, 0, 0) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // the launcher may have died before prctl: then stop at once
            if libc::getppid() != parent {
                return Err(std::io::Error::other("the launcher exited before the child started"));
            }
            Ok(())
        });
    }
    if let Some(c) = &args.config {
        cmd.arg("--config").arg(c);
    }
    if args.busy_poll {
        cmd.arg("--busy-poll");
    }
    cmd.spawn().map_err(|e| format!("cannot start {}: {e}", bin.display()))
}

fn interrupt(child: &Child) {
    // SAFETY: sending a signal to our own child's pid.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
}

/// Waits up to `limit` for the child to exit; kills it after that. Returns its exit code.
fn reap(child: &mut Child, limit: Duration) -> Option<i32> {
    let t = Instant::now();
    while t.elapsed() < limit {
        if let Ok(Some(st)) = child.try_wait() {
            return st.code();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    child.wait().ok().and_then(|s| s.code())
}

fn run(args: Args) -> Result<ExitCode, String> {
    // everything that can be checked before a robot moves is checked first
    runtime::bus::ServiceNames::for_robot(&args.robot).map_err(|e| e.to_string())?;
    let common =
        runtime::cli::CommonArgs { robot: args.robot.clone(), config: args.config.clone(), run: None, json: false };
    common.load().map_err(|e| e.to_string())?;
    let (plant_bin, ctl_bin) = binaries()?;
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
    let mut plant = spawn(&plant_bin, &args, &plant_log, &[])?;
    std::thread::sleep(Duration::from_millis(300));
    let mut ctl = match spawn(&ctl_bin, &args, &ctl_log, &[]) {
        Ok(c) => c,
        Err(e) => {
            interrupt(&plant);
            reap(&mut plant, Duration::from_secs(10));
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
    eprintln!(
        "sim-system: controller exit {}, plant-sim exit {}; logs: {}, {}",
        ctl_code.map_or("killed".into(), |c| c.to_string()),
        plant_code.map_or("killed".into(), |c| c.to_string()),
        plant_log.display(),
        ctl_log.display()
    );
    if let Some(e) = early {
        return Err(e);
    }
    Ok(if ctl_code == Some(0) && plant_code == Some(0) { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
