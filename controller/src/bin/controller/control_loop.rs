//! The controller's loop, a shell around `controller::node::ControlNode`: wait for a state,
//! take it, step the core, publish the command and the telemetry, log what the core noted.
//!
//! The command is stamped with the monotonic time it was sent; the core's time is the state's.
//! On Ctrl-C a final zero command goes out before the ports close.

use std::time::Duration;

use controller::node::{Answer, ControlNode};
use controller::telemetry_log::TelemetryLog;
use controller::Controller;
use runtime::clock::monotonic_ns;
use runtime::loop_watch::{Limits, LoopWatch};
use runtime::monitor::{Every, Latency, RateLimit};
use runtime::summary::Summary;
use shared_types::config::WaitMode;
use tracing::{debug, info, warn};

use crate::RunArgs;

runtime::loop_stages! {
    WAIT = "wait for the state",
    RECEIVE = "receive the state",
    STEP = "step the law and publish the command",
    TELEMETRY = "publish the telemetry",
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
    let ctl = Controller::new(&loaded.run.controller, &scenario.trajectory, &loaded.base_dir)?;
    let mut node = ControlNode::new(ctl, (period_s * 1e9) as u64, (timeout_s * 1e9) as u64);

    let stop = runtime::shutdown::Stop::on_signals()?;
    let bus = runtime::Bus::open(&args.common.robot, "controller")?;
    let janitor = runtime::bus::Janitor::start(&args.common.robot, "controller", Duration::from_secs(5))?;
    // the command publisher first: a second controller for this robot stops here
    let (cmd_pub, cmd_ready) = (bus.command_publisher()?, bus.command_ready_notifier()?);
    let tel_pub = bus.telemetry_publisher()?;
    let (state_sub, state_ready) = (bus.state_subscriber(1)?, bus.state_ready_listener()?);
    let mut log = args.log.as_deref().map(TelemetryLog::create).transpose()?;
    let timeout_ms = runtime::cli::ms(timeout_s);
    info!(robot = bus.robot(), scenario = %scenario.name, run = %loaded.run.name, mode = ?wait, state_timeout_ms = timeout_ms, "controller ready; waiting for the first state");

    let wait_slice = Duration::from_secs_f64(timeout_s.min(0.1));
    let (mut compute, mut age) = (Latency::new(), Latency::new());
    let mut summary = Every::new(monotonic_ns(), (scenario.runtime.summary_every_s * 1e9) as u64);
    let mut flush = Every::new(monotonic_ns(), 1_000_000_000);
    let (mut line, mut clamped_before, mut nonfinite_warn) = (Summary::new(), 0, RateLimit::new(1_000_000_000));
    let limits = Limits { warn_after: Duration::from_secs(1), exit_after: Duration::from_secs(3) };
    let watch = LoopWatch::start("controller", STAGES, limits, stop.clone());
    while !stop.requested() {
        watch.enter(WAIT);
        match wait {
            WaitMode::Event => _ = state_ready.wait(wait_slice)?,
            WaitMode::BusyPoll => std::hint::spin_loop(),
        }
        watch.enter(RECEIVE);
        let (newest, _) = state_sub.latest()?;
        let now = monotonic_ns();
        if let Some(Answer { mut command, mut telemetry, notes }) = newest.and_then(|s| node.handle_state(now, s)) {
            let t1 = monotonic_ns();
            watch.enter(STEP);
            command.timestamp_ns = t1;
            cmd_pub.send(command)?;
            cmd_ready.notify()?;
            telemetry.compute_ns = t1 - now;
            watch.enter(TELEMETRY);
            tel_pub.send(telemetry)?;
            watch.enter(REPORT);
            let seq = telemetry.state_seq;
            if notes.first {
                info!(seq, "first state: tracking started");
            }
            if let Some(previous) = notes.restarted_from {
                info!(seq, previous, "state sequence restarted (robot process restarted?)");
            }
            if let Some((silent, missing)) = notes.resumed {
                info!(missing, "states are arriving again after {:.1} s", silent as f64 / 1e9);
            }
            if let Some(stopped) = notes.frame_reset {
                let stop_note = if stopped { "; sent a zero command (on_reset = stop)" } else { "" };
                warn!(
                    seq,
                    "the robot's odometry was reset (a new epoch): frame carried over from the last pose{stop_note}"
                );
            }
            if let Some(held_back) = notes.non_finite.then(|| nonfinite_warn.allow(t1)).flatten() {
                warn!(
                    seq,
                    held_back, "the control law gave a non-finite command for state {seq}: sent a zero command instead"
                );
            }
            compute.record_ns(t1 - now);
            // the age of a state at wake-up, in real time only (lock-step stamps simulated time)
            let stamp = newest.map_or(now, |s| s.timestamp_ns);
            if stamp <= now && now - stamp < 10_000_000_000 {
                age.record_ns(now - stamp);
            }
            debug!(
                seq,
                t = telemetry.t,
                dist_error = telemetry.dist_error,
                u_ref = command.u_ref,
                w_ref = command.w_ref,
                "step"
            );
            if let Some(l) = &mut log {
                l.row(&telemetry, &command)?;
            }
        } else if let Some((zero, silent_ns)) = node.handle_timeout(now) {
            let silent_ms = silent_ns as f64 / 1e6;
            warn!(
                silent_ms,
                timeout_ms, "no state for {silent_ms:.0} ms (timeout {timeout_ms} ms): publishing a zero command"
            );
            watch.enter(STEP);
            cmd_pub.send(zero)?;
            cmd_ready.notify()?;
        }
        watch.enter(REPORT);
        if flush.due(now) {
            log.as_mut().map(TelemetryLog::flush).transpose()?;
        }
        if summary.due(now) {
            let c = node.take_counts();
            let clamped = node.controller().telemetry().saturated_steps;
            if c.handled > 0 {
                line.latency("compute", "compute", &compute).latency("state age at wake", "age", &age);
                line.counts(&[("states", c.handled), ("lost", c.lost), ("clamped", clamped - clamped_before)]);
                line.metres("mean distance error", "mean_dist_error_m", c.mean_dist_error()).emit();
            }
            clamped_before = clamped;
            compute.reset();
            age.reset();
            janitor.report();
        }
    }

    watch.enter(CLOSE);
    cmd_pub.send(node.stop_command(monotonic_ns()))?;
    cmd_ready.notify()?;
    log.map(TelemetryLog::close).transpose()?;
    // the ports and the janitor go while the watch still looks
    drop((cmd_pub, cmd_ready, tel_pub, state_sub, state_ready, janitor));
    drop(watch);
    let total = node.total();
    let clamped = node.controller().telemetry().saturated_steps;
    info!(
        steps = total.handled,
        clamped,
        mean_dist_error_m = total.mean_dist_error(),
        "controller stopped: sent a final zero command"
    );
    Ok(())
}
