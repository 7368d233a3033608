//! `plant-sim run`: the simulated robot as a process. It publishes the robot state on
//! `<robot>/state` at a fixed rate (absolute deadlines, missed ticks counted) and applies the
//! latest command from `<robot>/cmd`, enforcing the robot's velocity and acceleration limits and
//! stopping the robot when commands stop. `--lockstep` instead advances one period per answered
//! state, as fast as the processes go, giving the in-process runner's results bit for bit.

mod lockstep;
mod realtime;
mod report;
mod setup;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use runtime::cli::{positive_ms, CommonArgs};
use shared_types::config::WaitMode;

/// The simulated Pioneer: the paper's dynamic model as a process on iceoryx2.
#[derive(Parser, Debug)]
#[command(name = "plant-sim", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the simulated robot (real time by default).
    Run(RunArgs),
}

/// Options of `plant-sim run`.
#[derive(clap::Args, Debug, Clone)]
pub struct RunArgs {
    #[command(flatten)]
    common: CommonArgs,
    #[command(flatten)]
    rt: runtime::realtime::RtArgs,
    /// State period [ms] (default: runtime.period_s, else the scenario's control period;
    /// 1 ms = 1 kHz at most).
    #[arg(long, value_parser = positive_ms)]
    period_ms: Option<f64>,
    /// Stop the robot when the command in force is older than this [ms] (default: 2.5 periods;
    /// at least 2; time-scaled: in simulated time).
    #[arg(long, value_parser = positive_ms)]
    command_timeout_ms: Option<f64>,
    /// Spin on the command subscriber instead of sleeping on the command event.
    #[arg(long)]
    busy_poll: bool,
    /// Lock-step: publish state k only after the command answering state k-1 arrived, as fast
    /// as possible, for the scenario's duration; then exit.
    #[arg(long)]
    lockstep: bool,
    /// Stop after this much time [s] (simulated in lock-step; default there: the scenario's
    /// duration; default in real time: run until Ctrl-C). Finite and positive; when it runs
    /// out the robot is brought to rest along its limits.
    #[arg(long, value_parser = runtime::cli::positive_seconds, allow_negative_numbers = true)]
    duration_s: Option<f64>,
    /// Record every period (true state and the command applied) into this CSV file.
    #[arg(long)]
    log: Option<PathBuf>,
    /// Run the fixed rate this many times faster than real time (1-100): each tick still
    /// advances one period of simulated time, states are stamped with simulated time, and the
    /// deadlines stay absolute and monitored on the faster grid. `--duration-s` counts simulated
    /// seconds.
    #[arg(long, default_value_t = 1.0, value_parser = time_scale)]
    time_scale: f64,
    /// Put the ticks this far into the (wall) period of CLOCK_MONOTONIC [ms]: a fleet's
    /// launcher spreads its robots' ticks over the period, so that their controllers do not
    /// all wake at once. Default: wherever the start falls.
    #[arg(long, value_parser = non_negative_ms)]
    phase_ms: Option<f64>,
    /// The robot's world: an ARIA map (its LINES section, x1 y1 x2 y2 in mm, the scenario's
    /// frame) whose walls the sonar sees and the body stops at, bumpers pressed; overrides
    /// `[world] map`. Default: open space (every sonar reads its maximum).
    #[arg(long)]
    map: Option<PathBuf>,
}

fn non_negative_ms(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v / 1e3),
        _ => Err(format!("`{s}` must be a finite number of milliseconds, 0 or more")),
    }
}

fn time_scale(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && (1.0..=100.0).contains(&v) => Ok(v),
        _ => Err(format!("`{s}` is not a time scale within [1, 100]")),
    }
}

/// Settings resolved from the scenario and the flags.
pub struct Settings {
    pub loaded: runtime::cli::Loaded,
    pub period_s: f64,
    pub command_timeout_s: f64,
    pub wait: WaitMode,
    pub duration_s: Option<f64>,
    pub log: Option<PathBuf>,
    pub summary_every_s: f64,
    /// Simulated seconds per wall second.
    pub time_scale: f64,
    /// Where in the wall period the ticks fall [s] (None: at the start).
    pub phase_s: Option<f64>,
    /// `--map`.
    pub map: Option<PathBuf>,
}

/// What both loops start from: the plant, its ports on the bus, and the optional log.
pub struct Parts {
    pub plant: plant_sim::Plant,
    pub state_pub: runtime::bus::StatePublisher,
    pub state_ready: runtime::bus::Wakeup,
    /// The tools' wake-up, notified once the period's answer is in (`runtime::bus` `records_ready`).
    pub records_ready: runtime::bus::Wakeup,
    pub cmd_sub: runtime::bus::CommandSubscriber,
    pub cmd_ready: runtime::bus::WakeupListener,
    pub log: Option<plant_sim::state_log::StateLog>,
}

impl Parts {
    fn new(bus: &runtime::Bus, s: &Settings) -> Result<Self, Box<dyn std::error::Error>> {
        let run = &s.loaded.run;
        Ok(Self {
            plant: plant_sim::Plant::new(&run.plant, run.controller.a)?,
            state_pub: bus.state_publisher()?,
            state_ready: bus.state_ready_notifier()?,
            records_ready: bus.records_ready_notifier()?,
            cmd_sub: bus.command_subscriber(8)?,
            cmd_ready: bus.command_ready_listener()?,
            log: s.log.as_deref().map(|p| plant_sim::state_log::StateLog::create(p, run.controller.a)).transpose()?,
        })
    }
}

fn main() -> ExitCode {
    let result = match runtime::cli::parse::<Cli>("plant-sim").command {
        Command::Run(args) => {
            runtime::logging::init(args.common.json);
            args.rt.apply("plant-sim");
            run(args)
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => runtime::cli::fail("plant-sim", e),
    }
}

fn run(args: RunArgs) -> Result<(), Box<dyn std::error::Error>> {
    let loaded = args.common.load()?;
    let rt = loaded.scenario.runtime;
    let period_s = args.period_ms.unwrap_or(loaded.scenario.process_period_s());
    if !(0.001 - 1e-12..=1.0).contains(&period_s) {
        return Err(format!("--period-ms = {} is invalid: must be within [1, 1000] ms", period_s * 1e3).into());
    }
    let wall_period_s = period_s / args.time_scale;
    if wall_period_s < 0.001 - 1e-12 {
        return Err(format!(
            "--time-scale {} with a {} ms period ticks every {:.3} ms: the fastest tick is 1 ms",
            args.time_scale,
            period_s * 1e3,
            wall_period_s * 1e3
        )
        .into());
    }
    if let Some(p) = args.phase_ms.filter(|&p| p >= wall_period_s) {
        return Err(format!("--phase-ms {}: must be under the period ({} ms)", p * 1e3, wall_period_s * 1e3).into());
    }
    if args.lockstep && (args.map.is_some() || loaded.scenario.world.map.is_some()) {
        return Err("--map / [world] map is for real time: lock-step reproduces the in-process runner, in open space and without the collision guard".into());
    }
    if args.lockstep && args.time_scale != 1.0 {
        return Err("--time-scale is for real time; --lockstep already runs as fast as it can".into());
    }
    let settings = Settings {
        // time-scaled: in simulated time, as a period is (the plant counts it so)
        command_timeout_s: runtime::cli::safety_timeout(
            "--command-timeout-ms",
            args.command_timeout_ms,
            rt.command_timeout_s,
            if args.time_scale != 1.0 { period_s } else { wall_period_s },
        )?,
        wait: if args.busy_poll { WaitMode::BusyPoll } else { rt.wait },
        duration_s: args.duration_s,
        log: args.log.clone(),
        summary_every_s: rt.summary_every_s,
        time_scale: args.time_scale,
        phase_s: args.phase_ms,
        map: args.map.clone(),
        period_s,
        loaded,
    };
    let stop = runtime::shutdown::Stop::on_signals()?;
    let bus = runtime::Bus::open(&args.common.robot, "plant-sim")?;
    // one plant-sim per robot: refused, naming the one that runs, before anything starts
    bus.claim(runtime::bus::Role::RobotSide)?;
    let parts = Parts::new(&bus, &settings)?;
    if args.lockstep {
        lockstep::run(&bus, parts, &settings, &stop)
    } else {
        realtime::run(&bus, parts, &settings, &stop)
    }
}
