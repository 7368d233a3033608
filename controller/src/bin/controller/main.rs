//! `controller run`: the adaptive controller as a process. It wakes on each new robot state
//! (`<robot>/state`, through the `<robot>/state/ready` event, or by busy-polling), computes one
//! step, and publishes the command answering that state on `<robot>/cmd` and a telemetry sample
//! on `<robot>/telemetry`. If states stop, it says so and publishes a zero command.
//! `controller nodes` lists the processes connected to a robot.

mod control_loop;
mod missions;
mod report;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use runtime::cli::{positive_ms, CommonArgs};

/// The adaptive dynamic trajectory-tracking controller (Martins et al. 2008) on iceoryx2.
#[derive(Parser, Debug)]
#[command(name = "controller", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the controller.
    Run(RunArgs),
    /// List the processes (iceoryx2 nodes) connected to a robot, alive or dead.
    Nodes {
        /// Robot id.
        #[arg(long, default_value = "pioneer")]
        robot: String,
    },
}

/// Options of `controller run`.
#[derive(clap::Args, Debug, Clone)]
pub struct RunArgs {
    #[command(flatten)]
    common: CommonArgs,
    #[command(flatten)]
    rt: runtime::realtime::RtArgs,
    /// Report loss and publish a zero command when no state came within this time [ms]
    /// (default: runtime.state_timeout_s, else 2.5 state periods; at least 2).
    #[arg(long, value_parser = positive_ms)]
    state_timeout_ms: Option<f64>,
    /// Spin on the state subscriber (lowest latency; takes a whole core).
    #[arg(long)]
    busy_poll: bool,
    /// Start with no mission: the robot holds still until a mission is sent (`mission send`).
    /// The scenario's `[controller] start = "idle"` (the deploy profile) does the same.
    #[arg(long)]
    idle: bool,
    /// Follow the scenario's trajectory at start even where the scenario says
    /// `start = "idle"`.
    #[arg(long, conflicts_with = "idle")]
    drive_trajectory: bool,
    /// Stop after this long from the first state [s] (a final zero command, exit 0).
    #[arg(long, value_parser = runtime::cli::positive_seconds)]
    duration_s: Option<f64>,
    /// Record every step's telemetry into this CSV file.
    #[arg(long)]
    log: Option<PathBuf>,
    /// An operator's command (`<robot>/teleop`, from `ros2-gateway --allow-teleop`) stays in
    /// force this long without a newer one; then the robot stops [ms].
    #[arg(long, value_parser = positive_ms, default_value_t = controller::node::TELEOP_TIMEOUT_NS as f64 / 1e6)]
    teleop_timeout_ms: f64,
}

fn main() -> ExitCode {
    match runtime::cli::parse::<Cli>("controller").command {
        Command::Run(args) => {
            runtime::logging::init(args.common.json);
            args.rt.apply("controller");
            match control_loop::run(args) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => runtime::cli::fail("controller", e),
            }
        }
        Command::Nodes { robot } => match runtime::Bus::open(&robot, "nodes-query").and_then(|b| b.peers()) {
            Ok(peers) => {
                let peers: Vec<_> = peers.iter().filter(|p| !p.name.ends_with("/nodes-query")).collect();
                if peers.is_empty() {
                    eprintln!("controller nodes: robot `{robot}` has no processes connected");
                }
                for p in peers {
                    println!("{}\t{}", p.name, if p.alive { "alive" } else { "dead" });
                }
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("controller nodes: error: {e}");
                ExitCode::from(2)
            }
        },
    }
}
