//! `arcos`: the robot-firmware emulator. The server side of the ARIA protocol
//! (`aria_protocol::server`) around a robot model, on a pseudo-terminal or a TCP port, so that
//! tests and ARIA programs can swap the real robot for the simulator at the serial line.
//!
//! Every 5 ms (the firmware's servo cycle) the firmware's motion control
//! (`aria_protocol::motion`: velocity and position commands, the SETA/SETRA profile) turns the
//! commands into wheel velocities, and the robot model follows them:
//! - `--motion firmware` (default): the wheels reach the profiled velocity exactly (the
//!   scenario's plant as `model = "servo"`), as the ARCOS speed loops do; a client that sends
//!   VEL 300 gets 300 mm/s, a HEAD settles on its heading. This is what ARIA programs expect of
//!   the firmware, so it is the default.
//! - `--motion paper`: the profiled velocity drives the paper's eq. (1) (the scenario's theta):
//!   the Pioneer as the paper identified it, for the control stack's tests through the serial
//!   chain, which compare with the in-process simulation.
//!
//! With `--map`, the walls of an ARIA map give the sonar its echoes and stop the robot: a robot
//! that drives into a wall stalls (its pose stays, the stall bits are set) and its bumpers
//! report the contact. Every SIP cycle (100 ms, absolute deadlines) a SIP reports the true
//! axle-centre pose as wrapping odometry counters, with the sonar readings fired since the last.
//! The log has a row at every SIP and at every change of the firmware's commanded velocity
//! (`u_ref`, `w_ref`: what it aims for before the profile), stamped with its monotonic time.

mod emulator_loop;
mod port;
mod pty;

use std::net::TcpListener;
use std::path::PathBuf;
use std::process::ExitCode;

use aria_protocol::server::{Server, ServerConfig};
use clap::Parser;
use emulator::body::Body;
use emulator::firmware::Firmware;
use plant_sim::state_log::StateLog;
use plant_sim::world::World;
use plant_sim::Plant;
use port::Port;
use pty::Pty;
use runtime::clock::monotonic_ns;
use shared_types::config::PlantModel;
use tracing::info;

/// The Pioneer firmware emulator: the ARIA server side around the robot model, on a
/// pseudo-terminal (--pty PATH) or TCP (--tcp ADDR), for bridge-serial and other ARIA clients.
#[derive(Parser, Debug, Clone)]
#[command(name = "arcos", version)]
#[command(group(clap::ArgGroup::new("port").required(true).args(["pty", "tcp"])))]
pub struct ArcosArgs {
    /// Scenario (robot parameters, limits, initial pose); default: the built-in author-eight.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Which run of the scenario (default: the first).
    #[arg(long)]
    run: Option<String>,
    /// Create a pseudo-terminal and link its slave at this path.
    #[arg(long)]
    pty: Option<PathBuf>,
    /// Listen on this TCP address (MobileSim's is 127.0.0.1:8101).
    #[arg(long)]
    tcp: Option<String>,
    /// Robot subclass reported at SYNC2: p3dx-sh (1 mm odometry units) or p3dx (0.485 mm).
    #[arg(long, default_value = "p3dx-sh")]
    subclass: String,
    /// Robot name reported at SYNC2.
    #[arg(long, default_value = "emulated-p3dx")]
    name: String,
    /// Do not halt when the client goes silent (AMRISim's behaviour; the real firmware halts).
    #[arg(long)]
    no_watchdog: bool,
    /// Halt a moving robot whose client has sent only PULSE/SYNC0 for this long [ms] (0: off,
    /// as the real firmware; clients that send VEL once and then only pulse, as Soar does,
    /// need 0).
    #[arg(long, default_value_t = aria_protocol::server::PULSE_WATCHDOG_MS)]
    pulse_watchdog_ms: u16,
    /// Offer AUTOBAUD = 2 in CONFIG, so that clients switch the rate with HOSTBAUD (a pty
    /// ignores rates; the request is logged).
    #[arg(long)]
    autobaud: bool,
    /// How the wheels follow the firmware: `firmware` (its speed loops reach the profiled
    /// setpoint) or `paper` (eq. (1) with the scenario's theta behind the profile).
    #[arg(long, value_enum, default_value_t = Motion::Firmware)]
    motion: Motion,
    /// World for the sonar and the bumpers: an ARIA map's LINES section (x1 y1 x2 y2 in mm,
    /// the scenario's frame); default: the scenario's `[world] map`, else an empty world where
    /// every sonar reads its maximum. The scenario's `[world] appear` walls appear on time.
    #[arg(long)]
    map: Option<PathBuf>,
    /// Sonar range noise, standard deviation [mm] (default: `[world] sonar_noise_mm`, 10).
    #[arg(long, value_parser = non_negative)]
    sonar_noise_mm: Option<f64>,
    /// Sonar maximum range [mm]; no echo reads as this (default: `[sensors] max_range_m`).
    #[arg(long, value_parser = sonar_range)]
    sonar_max_mm: Option<f64>,
    /// Record the true state and the firmware's commanded velocity every SIP cycle and at
    /// every change into this CSV.
    #[arg(long)]
    log: Option<PathBuf>,
    /// Log JSON lines.
    #[arg(long)]
    pub json: bool,
    /// Set a scenario key, as the file would (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
}

/// How the wheels follow the firmware's profiled setpoint.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    /// The firmware's speed loops: the wheels reach the profiled setpoint.
    Firmware,
    /// Paper eq. (1) behind the profile.
    Paper,
}

fn non_negative(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && (0.0..=1e4).contains(&v) => Ok(v),
        _ => Err(format!("`{s}` is not a noise level in mm within [0, 10000]")),
    }
}

fn sonar_range(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && (100.0..=65000.0).contains(&v) => Ok(v),
        _ => Err(format!("`{s}` is not a range in mm within [100, 65000]")),
    }
}

fn main() -> ExitCode {
    let args = runtime::cli::parse::<ArcosArgs>("arcos");
    runtime::logging::init(args.json);
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => runtime::cli::fail("arcos", e),
    }
}

fn run(args: ArcosArgs) -> Result<(), Box<dyn std::error::Error>> {
    let common = runtime::cli::CommonArgs {
        robot: "pioneer".into(),
        config: args.config.clone(),
        run: args.run.clone(),
        json: args.json,
        set: args.set.clone(),
        deploy: false,
    };
    let loaded = common.load()?;
    let run = &loaded.run;
    let lim = run.plant.limits;
    let mut plant_cfg = run.plant.clone();
    plant_cfg.model = match args.motion {
        Motion::Firmware => PlantModel::Servo,
        Motion::Paper => PlantModel::Paper,
    };
    let subclass: &'static str = match args.subclass.as_str() {
        "p3dx-sh" => "p3dx-sh",
        "p3dx" => "p3dx",
        other => return Err(format!("--subclass `{other}` is not emulated: use p3dx-sh or p3dx").into()),
    };
    let mut cfg =
        ServerConfig::p3dx(&args.name, subclass).with_robot_limits(lim.u_max, lim.w_max, lim.du_max, lim.dw_max);
    cfg.watchdog = !args.no_watchdog;
    cfg.pulse_watchdog_ms = args.pulse_watchdog_ms;
    if args.autobaud {
        cfg.config.autobaud = 2;
    }
    let cycle_s = cfg.config.sip_cycle_ms as f64 / 1000.0;
    let scenario = &loaded.scenario;
    let mut world_cfg = scenario.world.clone();
    world_cfg.sonar_noise_mm = args.sonar_noise_mm.or(world_cfg.sonar_noise_mm);
    let mut sensors = scenario.sensors.clone();
    sensors.max_range_m = args.sonar_max_mm.map_or(sensors.max_range_m, |mm| mm / 1000.0);
    let start = monotonic_ns();
    let sonar_cycle = cfg.config.sonar_cycle as f64;
    let world =
        World::from_config(&world_cfg, &sensors, scenario.guard.radius_m, args.map.as_deref(), sonar_cycle, start)?;
    let walls = world.map().lines.len();
    let watchdog_ms = cfg.config.watchdog_ms;
    let server = Server::new(cfg);
    let stop = runtime::shutdown::Stop::on_signals()?;
    let port = match (&args.pty, &args.tcp) {
        (Some(path), _) => {
            let p = Pty::open(path)
                .map_err(|e| format!("--pty {}: cannot create the pseudo-terminal link: {e}", path.display()))?;
            info!(path = %path.display(), device = %p.slave_name, subclass, motion = ?args.motion, walls, "firmware emulator on a pseudo-terminal");
            Port::Pty(p)
        }
        (_, Some(addr)) => {
            let l = TcpListener::bind(addr).map_err(|e| format!("--tcp {addr}: cannot listen: {e}"))?;
            l.set_nonblocking(true)?;
            info!(%addr, subclass, motion = ?args.motion, walls, "firmware emulator listening on TCP");
            Port::Tcp { listener: l, client: None }
        }
        _ => unreachable!("clap requires --pty or --tcp"),
    };
    let log = args.log.as_deref().map(|p| StateLog::create(p, run.controller.a)).transpose()?;
    let body = Body::new(Plant::new(&plant_cfg, run.controller.a)?, world, start);
    let firmware = Firmware::new(server, body, start);
    emulator_loop::run(firmware, port, log, (cycle_s * 1e9) as u64, watchdog_ms, &stop)
}
