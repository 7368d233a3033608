//! `bridge-serial run`: drives a Pioneer (or its emulator) from the controller. Subscribes to
//! `<robot>/cmd` and sends VEL + RVEL (or VEL2) over the ARIA link, clamped and rate-limited to
//! the robot's limits whatever it is sent; publishes a `RobotState` on `<robot>/state` for every
//! SIP (axle-centre pose in metres and radians, as plant-sim does) and `Diagnostics` on
//! `<robot>/diagnostics`. No fresh command within the timeout -> the robot is stopped.

mod bridge_loop;
mod report;
mod robot_link;
mod transport;

use std::process::ExitCode;

use aria_protocol::link::{LinkConfig, MotionLimits};
use clap::{ArgGroup, Parser, Subcommand};
use runtime::cli::{positive_ms, CommonArgs};

/// The Pioneer robot link: ARIA protocol over serial, TCP or a pseudo-terminal, on iceoryx2.
#[derive(Parser, Debug)]
#[command(name = "bridge-serial", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the bridge.
    Run(RunArgs),
}

/// Options of `bridge-serial run`.
#[derive(clap::Args, Debug, Clone)]
#[command(group(ArgGroup::new("link").required(true).args(["tcp", "serial", "pty"])))]
pub struct RunArgs {
    #[command(flatten)]
    common: CommonArgs,
    #[command(flatten)]
    rt: runtime::realtime::RtArgs,
    /// Robot (or simulator) over TCP, host:port (MobileSim/AMRISim: localhost:8101).
    #[arg(long)]
    tcp: Option<String>,
    /// Robot over RS-232: the serial device (8N1, no flow control).
    #[arg(long)]
    serial: Option<String>,
    /// Robot emulator over a pseudo-terminal path (opened like a serial port).
    #[arg(long)]
    pty: Option<String>,
    /// Baud rate of the serial link (the controller boots at 9600; a standard rate).
    #[arg(long, default_value = "9600", value_parser = transport::baud)]
    baud: u32,
    /// Never switch the serial rate, even when the robot offers AUTOBAUD (by default, below
    /// 38400 baud the bridge sends HOSTBAUD and switches, reverting after 900 ms of silence).
    #[arg(long)]
    no_hostbaud: bool,
    /// Send VEL2 (wheel speeds) instead of VEL + RVEL.
    #[arg(long)]
    vel2: bool,
    /// Stop the robot when the command in force is older than this [ms] (default: 2.5 SIP
    /// cycles of the scenario's period, 250 ms at 10 Hz; at least 2).
    #[arg(long, value_parser = positive_ms)]
    command_timeout_ms: Option<f64>,
    /// Declare the link lost after this long without any packet from the robot [ms].
    #[arg(long, value_parser = positive_ms, default_value = "1000")]
    link_lost_ms: f64,
    /// Give up when the robot has not answered within this long after the start [s] (exit 3).
    /// Default: keep trying (a supervisor's way); a bridge stopped without ever connecting
    /// exits 3 too.
    #[arg(long, value_parser = runtime::cli::positive_seconds)]
    connect_timeout_s: Option<f64>,
}

fn main() -> ExitCode {
    let Command::Run(args) = runtime::cli::parse::<Cli>("bridge-serial").command;
    runtime::logging::init(args.common.json);
    args.rt.apply("bridge-serial");
    match bridge_loop::run(args) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => {
            eprintln!("bridge-serial: error: the robot never answered on its link");
            ExitCode::from(runtime::cli::EXIT_UNREACHABLE)
        }
        Err(e) => runtime::cli::fail("bridge-serial", e),
    }
}

/// The link's settings from the flags: timing, VEL2, HOSTBAUD on a serial line, and the
/// scenario's limits for SETA/SETRA/SETV/SETRV (mm/s, deg/s).
fn link_config(args: &RunArgs, spec: &transport::Spec, lim: &shared_types::config::Limits) -> LinkConfig {
    LinkConfig {
        link_lost_ns: (args.link_lost_ms * 1e9) as u64,
        use_vel2: args.vel2,
        serial_baud: match spec {
            transport::Spec::Serial(_, baud) if !args.no_hostbaud => Some(*baud),
            _ => None,
        },
        limits: MotionLimits {
            trans_vel_max: (lim.u_max * 1000.0).round() as u16,
            trans_accel: (lim.du_max * 1000.0).round() as u16,
            trans_decel: (lim.du_max * 1000.0).round() as u16,
            rot_vel_max: lim.w_max.to_degrees().round() as u16,
            rot_accel: lim.dw_max.to_degrees().round() as u16,
            rot_decel: lim.dw_max.to_degrees().round() as u16,
        },
        ..LinkConfig::default()
    }
}
