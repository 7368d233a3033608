//! `robot-system`: the real robot in one command, onboard. Starts `bridge-serial run` on the
//! robot's link (serial port, TCP simulator, or an emulator's pseudo-terminal) and then
//! `controller run` on the same robot id, lets their live summaries through, and stops them as
//! `sim-system` does: SIGINT to the controller (its final zero command), then to the bridge (it
//! stops the robot and closes the link). A `recorder`, started first and stopped last, records
//! every message into `--out`/recording unless `--no-record`.
//!
//! The scenario, the robot id and the link are checked before anything starts. The children die
//! with the launcher, even on kill -9 (PR_SET_PDEATHSIG = SIGINT); if either child exits, the
//! other is stopped and `robot-system` exits non-zero, so that a supervisor (systemd, see
//! `deploy/`) restarts the pair.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode};
use std::time::{Duration, Instant};

use clap::{ArgGroup, Parser};
use launchers::launch::{self, interrupt, reap};
use runtime::bus::Role;
use runtime::realtime::RtArgs;

/// Runs bridge-serial and controller for one robot over iceoryx2.
#[derive(Parser, Debug)]
#[command(name = "robot-system", version)]
#[command(group(ArgGroup::new("link").required(true).args(["tcp", "serial", "pty"])))]
struct Args {
    /// Robot id (names the iceoryx2 services).
    #[arg(long, default_value = "pioneer")]
    robot: String,
    /// Scenario file (default: the built-in deploy profile, scenarios/deploy.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Which run of the scenario (default: the first).
    #[arg(long)]
    run: Option<String>,
    /// The robot over RS-232: the serial device (e.g. /dev/ttyS0).
    #[arg(long)]
    serial: Option<String>,
    /// Baud rate of the serial link.
    #[arg(long, default_value = "9600")]
    baud: u32,
    /// A simulator over TCP, host:port (MobileSim/AMRISim: localhost:8101).
    #[arg(long)]
    tcp: Option<String>,
    /// The firmware emulator's pseudo-terminal (`arcos --pty PATH`).
    #[arg(long)]
    pty: Option<String>,
    /// Give up (exit 3) when the robot has not answered within this long [s] (default: keep
    /// trying).
    #[arg(long, value_parser = runtime::cli::positive_seconds)]
    connect_timeout_s: Option<f64>,
    /// Stop after this long [s] (default: run until Ctrl-C or SIGTERM).
    #[arg(long, value_parser = runtime::cli::positive_seconds, allow_negative_numbers = true)]
    duration_s: Option<f64>,
    /// Where the controller's log goes.
    #[arg(long, default_value = "out/robot")]
    out: PathBuf,
    /// Do not record the services (by default a recorder writes `<out>/recording`).
    #[arg(long)]
    no_record: bool,
    /// Start the controller with no mission: the robot holds still until one is sent (the
    /// default; kept for scripts that say so).
    #[arg(long, conflicts_with = "drive_trajectory")]
    idle: bool,
    /// Follow the scenario's trajectory from the start (the figure eight of the built-in
    /// scenarios) instead of holding still until a mission is sent.
    #[arg(long)]
    drive_trajectory: bool,
    /// Set a scenario key, as the file would (repeatable; passed to every process).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Log JSON lines (both processes).
    #[arg(long)]
    json: bool,
    /// SCHED_FIFO priority for both processes (1-99; needs CAP_SYS_NICE).
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=99))]
    rt_priority: Option<u8>,
    /// Pin the bridge to this CPU.
    #[arg(long)]
    bridge_cpu: Option<usize>,
    /// Pin the controller to this CPU.
    #[arg(long)]
    controller_cpu: Option<usize>,
    /// Lock both processes' memory (needs CAP_IPC_LOCK).
    #[arg(long)]
    mlock: bool,
}

fn main() -> ExitCode {
    match run(runtime::cli::parse::<Args>("robot-system")) {
        Ok(code) => code,
        Err(e) => runtime::cli::fail("robot-system", e),
    }
}

fn common(cmd: &mut Command, args: &Args, cpu: Option<usize>) {
    cmd.args(["run", "--robot", &args.robot]);
    match &args.config {
        Some(c) => cmd.arg("--config").arg(c),
        None => cmd.arg("--deploy"),
    };
    if let Some(r) = &args.run {
        cmd.args(["--run", r]);
    }
    if args.json {
        cmd.arg("--json");
    }
    for s in &args.set {
        cmd.args(["--set", s]);
    }
    cmd.args(RtArgs { rt_priority: args.rt_priority, cpu, mlock: args.mlock }.to_args());
}

fn bridge(bin: &Path, args: &Args) -> Result<Child, String> {
    let mut cmd = Command::new(bin);
    common(&mut cmd, args, args.bridge_cpu);
    match (&args.serial, &args.tcp, &args.pty) {
        (Some(dev), _, _) => cmd.args(["--serial", dev, "--baud", &args.baud.to_string()]),
        (_, Some(addr), _) => cmd.args(["--tcp", addr]),
        (_, _, Some(p)) => cmd.args(["--pty", p]),
        _ => unreachable!("clap requires a link"),
    };
    if let Some(t) = args.connect_timeout_s {
        cmd.args(["--connect-timeout-s", &t.to_string()]);
    }
    launch::spawn_bound(cmd)
}

fn controller(bin: &Path, args: &Args, log: &Path) -> Result<Child, String> {
    let mut cmd = Command::new(bin);
    common(&mut cmd, args, args.controller_cpu);
    cmd.arg("--log").arg(log);
    // a robot holds still until it is given work, whatever the scenario says, unless asked
    cmd.arg(if args.drive_trajectory { "--drive-trajectory" } else { "--idle" });
    launch::spawn_bound(cmd)
}

fn run(args: Args) -> Result<ExitCode, String> {
    // everything that can be checked before a robot moves is checked first
    runtime::bus::ServiceNames::for_robot(&args.robot).map_err(|e| e.to_string())?;
    let common = runtime::cli::CommonArgs {
        robot: args.robot.clone(),
        config: args.config.clone(),
        run: args.run.clone(),
        json: false,
        set: args.set.clone(),
        deploy: args.config.is_none(),
    };
    common.load().map_err(|e| e.to_string())?;
    if let Some(dev) = &args.serial {
        if !Path::new(dev).exists() {
            return Err(format!("--serial `{dev}`: no such device"));
        }
    }
    // one robot id, one system: nothing starts when a role is taken
    let mut roles = vec![Role::RobotSide, Role::Controller];
    if !args.no_record {
        roles.push(Role::Recorder);
    }
    launch::check_roles(&args.robot, "robot-system", &roles)?;
    let bins = launch::sibling_binaries(&[
        ("bridge-serial", "bridge-serial"),
        ("controller", "controller"),
        ("recorder", "recorder"),
    ])?;
    std::fs::create_dir_all(&args.out).map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    let stop = runtime::shutdown::Stop::on_signals().map_err(|e| format!("cannot install signal handler: {e}"))?;
    let ctl_log = args.out.join("controller.csv");
    eprintln!("robot-system: robot `{}`; controller log in {}", args.robot, ctl_log.display());
    let rec = if args.no_record {
        None
    } else {
        let r = launch::Recorder::start(
            &bins[2],
            &args.robot,
            None,
            args.out.join("recording"),
            args.config.as_deref(),
            &launch::ScenarioFlags {
                run: args.run.clone(),
                set: args.set.clone(),
                json: args.json,
                deploy: args.config.is_none(),
            },
            None,
        )?;
        eprintln!("robot-system: recording into {}", r.out.display());
        Some(r)
    };
    // the bridge first: it owns the wheels, and the controller waits for its states
    let mut b = match bridge(&bins[0], &args) {
        Ok(b) => b,
        Err(e) => {
            let _ = rec.map(launch::Recorder::stop);
            return Err(e);
        }
    };
    std::thread::sleep(Duration::from_millis(300));
    if let Ok(Some(st)) = b.try_wait() {
        let _ = rec.map(launch::Recorder::stop);
        eprintln!("robot-system: error: bridge-serial exited at start ({st})");
        return Ok(ExitCode::from(if st.code() == Some(2) {
            runtime::cli::EXIT_ERROR
        } else {
            runtime::cli::EXIT_PEER
        }));
    }
    let mut c = match controller(&bins[1], &args, &ctl_log) {
        Ok(c) => c,
        Err(e) => {
            interrupt(&b);
            reap(&mut b, Duration::from_secs(10));
            let _ = rec.map(launch::Recorder::stop);
            return Err(e);
        }
    };
    let started = Instant::now();
    let mut early = None;
    while !stop.requested() && args.duration_s.is_none_or(|d| started.elapsed().as_secs_f64() < d) {
        if let Ok(Some(st)) = c.try_wait() {
            early = Some(format!("controller exited ({st}); bridge stopped"));
            break;
        }
        if let Ok(Some(st)) = b.try_wait() {
            early = Some(format!("bridge-serial exited ({st}); controller stopped"));
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    interrupt(&c);
    let c_code = reap(&mut c, Duration::from_secs(5));
    interrupt(&b);
    let b_code = reap(&mut b, Duration::from_secs(10));
    if let Some(r) = rec {
        let out = r.out.clone();
        eprintln!("robot-system: recorder exit {}; recording: {}", launch::describe(r.stop()), out.display());
    }
    eprintln!(
        "robot-system: controller exit {}, bridge-serial exit {}; log: {}",
        launch::describe(c_code),
        launch::describe(b_code),
        ctl_log.display()
    );
    // the exit codes' table: 3 the robot never answered, 1 a child died, 0 done
    if b_code == Some(runtime::cli::EXIT_UNREACHABLE as i32) {
        eprintln!("robot-system: error: the robot never answered on its link");
        return Ok(ExitCode::from(runtime::cli::EXIT_UNREACHABLE));
    }
    if let Some(e) = early {
        eprintln!("robot-system: error: {e}");
        return Ok(ExitCode::from(runtime::cli::EXIT_PEER));
    }
    Ok(if c_code == Some(0) && b_code == Some(0) { ExitCode::SUCCESS } else { ExitCode::from(runtime::cli::EXIT_PEER) })
}
