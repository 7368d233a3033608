//! The controller's loop, a shell around `controller::node::ControlNode`: wait for a state,
//! take it, step the core, publish the command and the telemetry, log what the core noted.
//!
//! The command is stamped with the monotonic time it was sent; the core's time is the state's.
//! On Ctrl-C a final zero command goes out before the ports close.

use std::time::Duration;

use controller::node::ControlNode;
use controller::telemetry_log::TelemetryLog;
use controller::Controller;
use runtime::clock::monotonic_ns;
use runtime::loop_watch::{Limits, LoopWatch};
use runtime::monitor::Every;
use shared_types::config::{StartMode, WaitMode};
use tracing::info;

use crate::missions::MissionPorts;
use crate::report::Report;
use crate::RunArgs;

runtime::loop_stages! {
    WAIT = "wait for the state",
    RECEIVE = "receive the state",
    STEP = "step the law and publish the command",
    TELEMETRY = "publish the telemetry (and a snapshot when due)",
    MISSIONS = "answer mission requests and publish the mission status",
    CONNECT = "update the ports' connections",
    REPORT = "log and report",
    CLOSE = "send the final zero and close the ports",
}

pub fn run(args: RunArgs) -> Result<(), Box<dyn std::error::Error>> {
    let loaded = args.common.load()?;
    let scenario = &loaded.scenario;
    let period_s = scenario.process_period_s();
    let timeout_s = runtime::cli::safety_timeout(
        "--state-timeout-ms",
        args.state_timeout_ms,
        scenario.runtime.state_timeout_s,
        period_s,
    )?;
    let wait = if args.busy_poll { WaitMode::BusyPoll } else { scenario.runtime.wait };
    let ctl = Controller::new(&loaded.run.controller, &loaded.run.trajectory, &loaded.base_dir)?;
    let plant = &loaded.run.plant;
    let ctl = ctl.expect_start(plant.initial_h, plant.initial_psi);
    let idle = args.idle || (loaded.run.controller.start == StartMode::Idle && !args.drive_trajectory);
    let ctl = if idle { ctl.without_mission() } else { ctl };
    let mut node = ControlNode::new(ctl, (period_s * 1e9) as u64, (timeout_s * 1e9) as u64)
        .with_teleop_timeout((args.teleop_timeout_ms * 1e6) as u64);

    let stop = runtime::shutdown::Stop::on_signals()?;
    let bus = runtime::Bus::open(&args.common.robot, "controller")?;
    // one controller per robot: refused, naming the one that runs, before anything starts
    bus.claim(runtime::bus::Role::Controller)?;
    let janitor = runtime::bus::Janitor::start(&args.common.robot, "controller", Duration::from_secs(5))?;
    // the command publisher first: a second controller for this robot stops here
    let (cmd_pub, cmd_ready) = (bus.command_publisher()?, bus.command_ready_notifier()?);
    let tel_pub = bus.telemetry_publisher()?;
    // the controller's state every few seconds and on request, into one buffer made here
    let snap_pub = bus.snapshot_publisher()?;
    let mut snap = Box::<shared_types::ControllerSnapshot>::default();
    let (state_sub, state_ready) = (bus.state_subscriber(1)?, bus.state_ready_listener()?);
    let teleop_sub = bus.teleop_subscriber()?;
    let per_step = loaded.run.controller.mission.requests_per_step as usize;
    let mut missions = MissionPorts::open(&bus, &mut node, per_step)?;
    let mut log = args.log.as_deref().map(TelemetryLog::create).transpose()?;
    let timeout_ms = runtime::cli::ms(timeout_s);
    info!(robot = bus.robot(), scenario = %scenario.name, run = %loaded.run.name, mode = ?wait, state_timeout_ms = timeout_ms, "controller ready; waiting for the first state");

    let wait_slice = Duration::from_secs_f64(timeout_s.min(0.1));
    let theta0 =
        controller::Vec6::from(loaded.run.controller.initial_estimate.resolve("controller.initial_estimate")?.0);
    let health = controller::health::Health::new(&loaded.run.controller, &theta0);
    let mut report = Report::new(monotonic_ns(), scenario.runtime.summary_every_s, timeout_ms, health);
    let mut flush = Every::new(monotonic_ns(), 1_000_000_000);
    let mut mission_tick = Every::new(monotonic_ns(), 50_000_000);
    let limits = Limits { warn_after: Duration::from_secs(1), exit_after: Duration::from_secs(3) };
    let watch = LoopWatch::start("controller", STAGES, limits, stop.clone());
    let mut first_at: Option<u64> = None;
    let until = args.duration_s.map(|d| (d * 1e9) as u64);
    // the tools that joined or left are connected (let go) before the next state is due, not
    // in the command's send, which is on the way from the state to its answer
    let mut ahead = runtime::bus::ConnectAhead::new((period_s * 1e9) as u64);
    while !stop.requested() && first_at.zip(until).is_none_or(|(f, d)| monotonic_ns() <= f + d) {
        watch.enter(WAIT);
        match wait {
            // until the next state, or the state timeout's deadline (it fires on time, not at the
            // next 100 ms slice)
            WaitMode::Event => {
                let now = monotonic_ns();
                let until = node.poll_timeout().map_or(wait_slice, |d| Duration::from_nanos(d.saturating_sub(now) + 1));
                _ = state_ready.wait(ahead.bound(now, until.min(wait_slice)))?
            }
            WaitMode::BusyPoll => std::hint::spin_loop(),
        }
        watch.enter(RECEIVE);
        let (newest, _) = state_sub.latest()?;
        let now = monotonic_ns();
        if let (Some(t), _) = teleop_sub.latest()? {
            node.handle_teleop(now, t);
        }
        let answer = newest.and_then(|s| node.handle_state(now, s));
        let stepped = answer.is_some();
        if stepped {
            first_at.get_or_insert(now);
            ahead.arrived(now);
        } else {
            watch.enter(CONNECT);
            ahead.poll(now, &[&cmd_pub, &cmd_ready, &tel_pub, &snap_pub])?;
        }
        if let Some(mut a) = answer {
            let sent = monotonic_ns();
            watch.enter(STEP);
            a.command.timestamp_ns = sent;
            cmd_pub.send(a.command)?;
            cmd_ready.notify()?;
            a.telemetry.compute_ns = sent - now;
            watch.enter(TELEMETRY);
            tel_pub.send(a.telemetry)?;
            if node.snapshot(&mut snap) {
                snap_pub.send(*snap)?;
            }
            watch.enter(REPORT);
            report.answered(newest.map_or(now, |s| s.timestamp_ns), now, sent, &a);
            log.as_mut().map(|l| l.row(&a.telemetry, &a.command)).transpose()?;
        } else if let Some((zero, silent_ns)) = node.handle_timeout(now) {
            watch.enter(STEP);
            cmd_pub.send(zero)?;
            cmd_ready.notify()?;
            report.timed_out(silent_ns);
        }
        // after each step, and every 50 ms while no state comes (busy-polling: not every spin)
        if stepped || mission_tick.due(now) {
            watch.enter(MISSIONS);
            missions.serve(&mut node, monotonic_ns())?;
        }
        watch.enter(REPORT);
        if flush.due(now) {
            log.as_mut().map(TelemetryLog::flush).transpose()?;
        }
        if report.summary(now, &mut node) {
            janitor.report();
        }
    }

    watch.enter(CLOSE);
    cmd_pub.send(node.stop_command(monotonic_ns()))?;
    cmd_ready.notify()?;
    log.map(TelemetryLog::close).transpose()?;
    // the ports and the janitor go while the watch still looks
    drop((cmd_pub, cmd_ready, tel_pub, snap_pub, state_sub, state_ready, teleop_sub, missions, janitor));
    drop(watch);
    Report::stopped(&node);
    Ok(())
}
