//! `plant-sim arcos`: the robot-firmware emulator. The server side of the ARIA protocol
//! (`bridge_serial::server`) around the plant model, on a pseudo-terminal or a TCP port, so
//! that tests can swap the real robot for the simulator at the serial line.
//!
//! The wheels follow the firmware's setpoint (zero unless open, motors enabled, no e-stop, no
//! watchdog halt) from the moment it changes, under the client's SETV/SETA/SETRV/SETRA limits
//! (never above the robot's own); every SIP cycle (100 ms by default, absolute deadlines) a SIP
//! reports the true axle-centre pose as wrapping odometry counters. The log has a row at every
//! SIP and at every setpoint change, stamped with its monotonic time.

use std::io::{self, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::PathBuf;
use std::time::Duration;

use bridge_serial::server::{Server, ServerConfig, ServerEvent};
use runtime::clock::{monotonic_ns, Ticker};
use runtime::monitor::Every;
use shared_types::config::Limits;
use shared_types::VelocityCommand;
use tracing::{info, warn};

use crate::pty::Pty;
use crate::state_log::StateLog;

/// Options of `plant-sim arcos`.
#[derive(clap::Args, Debug, Clone)]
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
    /// Record the true state and the wheel setpoint every SIP cycle into this CSV.
    #[arg(long)]
    log: Option<PathBuf>,
    /// Log JSON lines.
    #[arg(long)]
    pub json: bool,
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

pub fn run(args: ArcosArgs) -> Result<(), Box<dyn std::error::Error>> {
    let common = runtime::cli::CommonArgs {
        robot: "pioneer".into(),
        config: args.config.clone(),
        run: args.run.clone(),
        json: args.json,
    };
    let loaded = common.load()?;
    let run = &loaded.run;
    let robot_limits = run.plant.limits;
    let mut plant = plant_sim::Plant::new(&run.plant, run.controller.a)?;
    let subclass: &'static str = match args.subclass.as_str() {
        "p3dx-sh" => "p3dx-sh",
        "p3dx" => "p3dx",
        other => return Err(format!("--subclass `{other}` is not emulated: use p3dx-sh or p3dx").into()),
    };
    let mut cfg = ServerConfig::p3dx(&args.name, subclass);
    cfg.watchdog = !args.no_watchdog;
    if args.autobaud {
        cfg.config.autobaud = 2;
    }
    let cycle_s = cfg.config.sip_cycle_ms as f64 / 1000.0;
    let mut server = Server::new(cfg);
    let stop = runtime::shutdown::Stop::on_signals()?;
    let mut port = match (&args.pty, &args.tcp) {
        (Some(path), _) => {
            let p = Pty::open(path)
                .map_err(|e| format!("--pty {}: cannot create the pseudo-terminal link: {e}", path.display()))?;
            info!(path = %path.display(), device = %p.slave_name, subclass, "firmware emulator on a pseudo-terminal");
            Port::Pty(p)
        }
        (_, Some(addr)) => {
            let l = TcpListener::bind(addr).map_err(|e| format!("--tcp {addr}: cannot listen: {e}"))?;
            l.set_nonblocking(true)?;
            info!(%addr, subclass, "firmware emulator listening on TCP");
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

    // the wheels act on a new setpoint when it arrives, as the firmware does: the plant is
    // integrated up to that moment with the old one
    let mut acting = VelocityCommand::default();
    let mut integrated_to = start;
    let wheel_limits = |server: &Server| {
        let l = server.limits();
        Limits {
            u_max: l.u_max.min(robot_limits.u_max),
            w_max: l.w_max.min(robot_limits.w_max),
            du_max: l.du_max.min(robot_limits.du_max),
            dw_max: l.dw_max.min(robot_limits.dw_max),
        }
    };
    let advance = |plant: &mut plant_sim::Plant, to: u64, from: &mut u64, cmd: &VelocityCommand| {
        if to > *from {
            plant.step((to - *from) as f64 * 1e-9, cmd);
            *from = to;
        }
    };

    while !stop.requested() {
        ticker.wait();
        let tick_at = monotonic_ns();
        advance(&mut plant, tick_at, &mut integrated_to, &acting);
        let s = *plant.true_state();
        if server.is_open() {
            sip_seq += 1;
        }
        server.sip((s[0], s[1], s[2]), (s[3], s[4]));
        while let Some(p) = server.poll_transmit() {
            port.write(p.bytes());
        }
        if let Some(lg) = &mut log {
            lg.row(tick_at.saturating_sub(start) as f64 * 1e-9, sip_seq, plant.true_state(), &acting, tick_at)?;
        }
        // take commands until the next SIP is due
        loop {
            let now = monotonic_ns();
            let next = ticker.next_deadline_ns();
            if now >= next || stop.requested() {
                break;
            }
            let mut gone = false;
            let n = port.read(&mut buf, Duration::from_nanos(next - now), &mut gone)?;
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
                    ServerEvent::WatchdogHalt => warn!("firmware watchdog: no command for 2 s, robot halted"),
                    ServerEvent::WatchdogResume => info!("firmware watchdog: commands are back, motion resumes"),
                    ServerEvent::Opened => info!("session open: streaming SIPs"),
                    ServerEvent::Closed => info!("session closed: back to wait mode, robot stopped"),
                    ServerEvent::IgnoredPreSyncClose => info!("ignored a CLOSE before sync"),
                    ServerEvent::EStop => warn!("E_STOP: robot stopped"),
                    ServerEvent::HostBaud(b) => info!(baud = b, "HOSTBAUD: client switches to {b} baud"),
                }
            }
            let (u, w) = server.wheel_setpoint();
            let limits = wheel_limits(&server);
            if (u, w) != (acting.u_ref, acting.w_ref) || limits != plant.limits() {
                let at = monotonic_ns();
                advance(&mut plant, at, &mut integrated_to, &acting);
                plant.set_limits(limits);
                acting = VelocityCommand { u_ref: u, w_ref: w, ..Default::default() };
                if let Some(lg) = &mut log {
                    lg.row(at.saturating_sub(start) as f64 * 1e-9, sip_seq, plant.true_state(), &acting, at)?;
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
