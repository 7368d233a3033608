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

use std::io::{self, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::PathBuf;
use std::time::Duration;

use aria_protocol::motion::wrap;
use aria_protocol::server::{Sensors, Server, ServerConfig, ServerEvent};
use emulator::sonar::{SonarConfig, SonarRing};
use emulator::world::Map;
use plant_sim::{ModelState, Plant};
use runtime::clock::{monotonic_ns, Ticker};
use runtime::monitor::Every;
use shared_types::config::PlantModel;
use shared_types::VelocityCommand;
use tracing::{info, warn};

mod pty;

use clap::Parser;
use plant_sim::state_log::StateLog;
use pty::Pty;
use std::process::ExitCode;

/// The Pioneer firmware emulator: the ARIA server side around the robot model, on a
/// pseudo-terminal (--pty PATH) or TCP (--tcp ADDR), for bridge-serial and other ARIA clients.
#[derive(Parser, Debug, Clone)]
#[command(version)]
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
    /// Offer AUTOBAUD = 2 in CONFIG, so that clients switch the rate with HOSTBAUD (a pty
    /// ignores rates; the request is logged).
    #[arg(long)]
    autobaud: bool,
    /// How the wheels follow the firmware: `firmware` (its speed loops reach the profiled
    /// setpoint) or `paper` (eq. (1) with the scenario's theta behind the profile).
    #[arg(long, value_enum, default_value_t = Motion::Firmware)]
    motion: Motion,
    /// World for the sonar and the bumpers: an ARIA map's LINES section (x1 y1 x2 y2 in mm,
    /// the scenario's frame). Without it the world is empty: every sonar reads its maximum.
    #[arg(long)]
    map: Option<PathBuf>,
    /// Sonar range noise, standard deviation [mm].
    #[arg(long, default_value_t = 10.0, value_parser = non_negative)]
    sonar_noise_mm: f64,
    /// Sonar maximum range [mm]; no echo reads as this.
    #[arg(long, default_value_t = 5000.0, value_parser = sonar_range)]
    sonar_max_mm: f64,
    /// Record the true state and the firmware's commanded velocity every SIP cycle and at
    /// every change into this CSV.
    #[arg(long)]
    log: Option<PathBuf>,
    /// Log JSON lines.
    #[arg(long)]
    pub json: bool,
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

/// The firmware's servo cycle [ns].
const SERVO_NS: u64 = 5_000_000;
/// The P3-DX's radius [m] (ARIA `RobotRadius 250`), the body the walls stop.
const ROBOT_RADIUS: f64 = 0.25;
/// A wall this close to the body [m] presses a bumper.
const CONTACT: f64 = 0.005;

/// The robot under the firmware: the model, the wheel command in force, the world.
struct Robot {
    plant: Plant,
    /// The wheel velocities (u, w) the servo set, in force since `integrated_to` [ns].
    acting: VelocityCommand,
    integrated_to: u64,
    map: Map,
    sonar: SonarRing,
    /// Stall and bumper bits since the last SIP.
    stall_bumpers: u16,
}

impl Robot {
    /// Integrates the model up to `to` [ns] with the wheel command in force; a wall stops it.
    /// Returns whether the wheels stalled.
    fn advance(&mut self, to: u64) -> bool {
        if to <= self.integrated_to {
            return false;
        }
        let before: ModelState = *self.plant.true_state();
        self.plant.step((to - self.integrated_to) as f64 * 1e-9, &self.acting);
        self.integrated_to = to;
        let after = *self.plant.true_state();
        let clearance = |s: &ModelState| self.map.nearest((s[0], s[1])).map_or(f64::INFINITY, |(_, d)| d);
        let (d0, d1) = (clearance(&before), clearance(&after));
        let mut stalled = false;
        if d1 < ROBOT_RADIUS && d1 < d0 {
            // the body would go into the wall: it stays, the pushing wheels stall
            self.plant.stall(&before);
            self.stall_bumpers |= 0x0101;
            stalled = true;
        }
        let s = *self.plant.true_state();
        if let Some((q, d)) = self.map.nearest((s[0], s[1])) {
            if d <= ROBOT_RADIUS + CONTACT {
                self.stall_bumpers |= bumper_bit(wrap((q.1 - s[1]).atan2(q.0 - s[0]) - s[2]));
            }
        }
        stalled
    }
}

/// The bumper segment that a contact at `bearing` [rad, robot frame] presses: 5 front segments
/// (bits 9-13) across -90..90 deg and 5 rear ones (bits 1-5), each numbered from the robot's
/// right.
fn bumper_bit(bearing: f64) -> u16 {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (front, b) = if bearing.abs() <= FRAC_PI_2 { (true, bearing) } else { (false, wrap(bearing - PI)) };
    let seg = (((b + FRAC_PI_2) / (PI / 5.0)).floor() as i32).clamp(0, 4) as u16;
    if front {
        1 << (9 + seg)
    } else {
        // behind the robot, its right is on the left of the rear-facing bearing
        1 << (1 + (4 - seg))
    }
}

enum Port {
    Pty(Pty),
    Tcp { listener: TcpListener, client: Option<TcpStream> },
}

impl Port {
    /// Bytes from the client within `timeout`; `Err` only for fatal errors. A TCP client that
    /// leaves is reported through `gone`.
    fn read(&mut self, buf: &mut [u8], timeout: Duration, gone: &mut bool) -> io::Result<usize> {
        match self {
            Port::Pty(p) => p.read_timeout(buf, timeout),
            Port::Tcp { listener, client } => {
                if client.is_none() {
                    match listener.accept() {
                        Ok((s, peer)) => {
                            s.set_nodelay(true)?;
                            info!(%peer, "client connected");
                            *client = Some(s);
                        }
                        Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                            std::thread::sleep(timeout.min(Duration::from_millis(10)));
                            return Ok(0);
                        }
                        Err(e) => return Err(e),
                    }
                }
                let s = client.as_mut().expect("just set");
                s.set_read_timeout(Some(timeout.max(Duration::from_micros(100))))?;
                match s.read(buf) {
                    Ok(0) => {
                        *client = None;
                        *gone = true;
                        Ok(0)
                    }
                    Ok(n) => Ok(n),
                    Err(e) if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut) => Ok(0),
                    Err(_) => {
                        *client = None;
                        *gone = true;
                        Ok(0)
                    }
                }
            }
        }
    }

    fn write(&mut self, bytes: &[u8]) {
        match self {
            Port::Pty(p) => {
                p.write(bytes);
            }
            Port::Tcp { client, .. } => {
                if let Some(s) = client {
                    if s.write_all(bytes).is_err() {
                        *client = None;
                    }
                }
            }
        }
    }
}

fn main() -> ExitCode {
    let args = ArcosArgs::parse();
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
    };
    let loaded = common.load()?;
    let run = &loaded.run;
    let lim = run.plant.limits;
    let mut plant_cfg = run.plant.clone();
    plant_cfg.model = match args.motion {
        Motion::Firmware => PlantModel::Servo,
        Motion::Paper => PlantModel::Paper,
    };
    let map = match &args.map {
        Some(p) => Map::load(p)?,
        None => Map::default(),
    };
    let subclass: &'static str = match args.subclass.as_str() {
        "p3dx-sh" => "p3dx-sh",
        "p3dx" => "p3dx",
        other => return Err(format!("--subclass `{other}` is not emulated: use p3dx-sh or p3dx").into()),
    };
    let mut cfg =
        ServerConfig::p3dx(&args.name, subclass).with_robot_limits(lim.u_max, lim.w_max, lim.du_max, lim.dw_max);
    cfg.watchdog = !args.no_watchdog;
    if args.autobaud {
        cfg.config.autobaud = 2;
    }
    let cycle_s = cfg.config.sip_cycle_ms as f64 / 1000.0;
    let sonar = SonarRing::new(SonarConfig {
        cycle_ms: cfg.config.sonar_cycle as f64,
        max_range_mm: args.sonar_max_mm,
        noise_mm: args.sonar_noise_mm,
        ..Default::default()
    });
    let watchdog_ms = cfg.config.watchdog_ms;
    let mut server = Server::new(cfg);
    let stop = runtime::shutdown::Stop::on_signals()?;
    let mut port = match (&args.pty, &args.tcp) {
        (Some(path), _) => {
            let p = Pty::open(path)
                .map_err(|e| format!("--pty {}: cannot create the pseudo-terminal link: {e}", path.display()))?;
            info!(path = %path.display(), device = %p.slave_name, subclass, motion = ?args.motion, walls = map.lines.len(), "firmware emulator on a pseudo-terminal");
            Port::Pty(p)
        }
        (_, Some(addr)) => {
            let l = TcpListener::bind(addr).map_err(|e| format!("--tcp {addr}: cannot listen: {e}"))?;
            l.set_nonblocking(true)?;
            info!(%addr, subclass, motion = ?args.motion, walls = map.lines.len(), "firmware emulator listening on TCP");
            Port::Tcp { listener: l, client: None }
        }
        _ => unreachable!("clap requires --pty or --tcp"),
    };
    let mut log = args.log.as_deref().map(|p| StateLog::create(p, run.controller.a)).transpose()?;
    let mut flush = Every::new(monotonic_ns(), 1_000_000_000);
    let start = monotonic_ns();
    let mut ticker = Ticker::new(start, (cycle_s * 1e9) as u64);
    let mut buf = [0u8; 512];
    let mut sip_seq = 0u64;
    let mut robot = Robot {
        plant: Plant::new(&plant_cfg, run.controller.a)?,
        acting: VelocityCommand::default(),
        integrated_to: start,
        map,
        sonar,
        stall_bumpers: 0,
    };
    let mut next_servo = start;
    let mut logged = (f64::NAN, f64::NAN);

    // the firmware's servo cycle at `at`: the model up to now, then the new wheel command
    let servo = |robot: &mut Robot, server: &mut Server, at: u64| {
        if robot.advance(at) {
            server.wheels_stalled();
        }
        let s = *robot.plant.true_state();
        let pose = (s[0], s[1], s[2]);
        let (u, w) = server.servo(at, pose, (s[3], s[4]));
        robot.acting = VelocityCommand { u_ref: u, w_ref: w, ..Default::default() };
        let srv: &Server = server;
        robot.sonar.fire_due(at, &robot.map, pose, |d| srv.sonar_enabled(d));
    };

    while !stop.requested() {
        ticker.wait();
        let tick_at = monotonic_ns();
        servo(&mut robot, &mut server, tick_at);
        let s = *robot.plant.true_state();
        if server.is_open() {
            sip_seq += 1;
        }
        let (readings, n) = robot.sonar.take();
        let sensors = Sensors { sonars: &readings[..n], stall_bumpers: robot.stall_bumpers };
        server.sip_with((s[0], s[1], s[2]), (s[3], s[4]), &sensors);
        robot.stall_bumpers = 0;
        while let Some(p) = server.poll_transmit() {
            port.write(p.bytes());
        }
        if let Some(lg) = &mut log {
            let (u, w) = server.commanded();
            let cmd = VelocityCommand { u_ref: u, w_ref: w, ..Default::default() };
            lg.row(tick_at.saturating_sub(start) as f64 * 1e-9, sip_seq, robot.plant.true_state(), &cmd, tick_at)?;
        }
        // take commands and run the servo until the next SIP is due
        loop {
            let now = monotonic_ns();
            let next_sip = ticker.next_deadline_ns();
            if now >= next_sip || stop.requested() {
                break;
            }
            let mut gone = false;
            let wake = next_sip.min(next_servo);
            let n = port.read(&mut buf, Duration::from_nanos(wake.saturating_sub(now)), &mut gone)?;
            if gone {
                server.handle_client_gone();
            }
            if n > 0 {
                server.handle_input(monotonic_ns(), &buf[..n]);
                while let Some(p) = server.poll_transmit() {
                    port.write(p.bytes());
                }
            }
            server.handle_timeout(monotonic_ns());
            while let Some(e) = server.poll_event() {
                match e {
                    ServerEvent::WatchdogHalt => {
                        warn!("firmware watchdog: no command for {watchdog_ms} ms, robot halted")
                    }
                    ServerEvent::WatchdogResume => info!("firmware watchdog: commands are back, motion resumes"),
                    ServerEvent::Opened => info!("session open: streaming SIPs"),
                    ServerEvent::Closed => info!("session closed: back to wait mode, robot stopped"),
                    ServerEvent::IgnoredPreSyncClose => info!("ignored a CLOSE before sync"),
                    ServerEvent::EStop => warn!("E_STOP: robot stopping at the top deceleration"),
                    ServerEvent::HostBaud(b) => info!(baud = b, "HOSTBAUD: client switches to {b} baud"),
                }
            }
            let at = monotonic_ns();
            if n > 0 || gone || at >= next_servo {
                // a command acts the moment it arrives, as the firmware's does
                servo(&mut robot, &mut server, at);
                if at >= next_servo {
                    next_servo = if at - next_servo > SERVO_NS { at + SERVO_NS } else { next_servo + SERVO_NS };
                }
            }
            let commanded = server.commanded();
            if commanded != logged {
                logged = commanded;
                if let Some(lg) = &mut log {
                    let cmd = VelocityCommand { u_ref: commanded.0, w_ref: commanded.1, ..Default::default() };
                    lg.row(at.saturating_sub(start) as f64 * 1e-9, sip_seq, robot.plant.true_state(), &cmd, at)?;
                }
            }
        }
        if flush.due(monotonic_ns()) {
            if let Some(lg) = &mut log {
                lg.flush()?;
            }
        }
    }
    if let Some(lg) = log {
        lg.close()?;
    }
    let (handled, ignored) = server.command_counts();
    let d = server.decode_stats();
    info!(handled, ignored, packets = d.packets, bad_checksum = d.bad_checksum, "firmware emulator stopped");
    Ok(())
}
