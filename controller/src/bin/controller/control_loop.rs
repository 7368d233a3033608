//! The controller's loop: one state in, one command out.
//!
//! Safety layer 1 (DESIGN.md): when no state arrived within the state timeout the controller
//! reports it and publishes a zero command; on Ctrl-C it publishes a final zero command before
//! leaving. The control law gets the state's own timestamp as its time argument, so lock-step
//! runs are deterministic; the command is stamped with the monotonic time it was sent.

use std::time::Duration;

use controller::Controller;
use runtime::clock::monotonic_ns;
use runtime::loop_watch::{Limits, LoopWatch};
use runtime::monitor::{Every, Latency, RateLimit};
use shared_types::config::WaitMode;
use shared_types::messages::{TELEMETRY_FRAME_RESET, TELEMETRY_NONFINITE};
use shared_types::RobotState;
use tracing::{debug, info, warn};

use crate::telemetry_log::TelemetryLog;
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
    let state_timeout_s = runtime::cli::safety_timeout(
        "--state-timeout-ms",
        args.state_timeout_ms,
        scenario.runtime.state_timeout_s,
        period_s,
    )?;
    let wait = if args.busy_poll { WaitMode::BusyPoll } else { scenario.runtime.wait };
    let mut ctl = Controller::new(&loaded.run.controller, &scenario.trajectory, &loaded.base_dir)?;

    let stop = runtime::shutdown::Stop::on_signals()?;
    let bus = runtime::Bus::open(&args.common.robot, "controller")?;
    let janitor = runtime::bus::Janitor::start(&args.common.robot, "controller", Duration::from_secs(5))?;
    // The command publisher first: a second controller for this robot stops here.
    let cmd_pub = bus.command_publisher()?;
    let cmd_ready = bus.command_ready_notifier()?;
    let tel_pub = bus.telemetry_publisher()?;
    let state_sub = bus.state_subscriber(1)?;
    let state_ready = bus.state_ready_listener()?;
    let mut log = args.log.as_deref().map(TelemetryLog::create).transpose()?;
    info!(
        robot = bus.robot(),
        scenario = %scenario.name,
        run = %loaded.run.name,
        mode = ?wait,
        state_timeout_ms = runtime::cli::ms(state_timeout_s),
        "controller ready; waiting for the first state"
    );

    let timeout_ns = (state_timeout_s * 1e9) as u64;
    let wait_slice = Duration::from_nanos(timeout_ns.min(100_000_000));
    let mut last: Option<RobotState> = None;
    let mut last_at = monotonic_ns();
    let mut timed_out = false;
    let mut compute = Latency::new();
    let mut age = Latency::new();
    let (mut handled, mut lost, mut err_sum, mut err_n) = (0u64, 0u64, 0.0f64, 0u64);
    let (mut total_err, mut total_n) = (0.0f64, 0u64);
    let mut summary = Every::new(monotonic_ns(), (scenario.runtime.summary_every_s * 1e9) as u64);
    let mut flush = Every::new(monotonic_ns(), 1_000_000_000);
    let mut clamped_at_summary = 0u64;
    let mut nonfinite_warn = RateLimit::new(1_000_000_000);

    // the loop's own watchdog: a stalled stage is named; stuck after a stop request, it exits
    let watch = LoopWatch::start(
        "controller",
        STAGES,
        Limits { warn_after: Duration::from_secs(1), exit_after: Duration::from_secs(3) },
        stop.clone(),
    );
    while !stop.requested() {
        watch.enter(WAIT);
        match wait {
            WaitMode::Event => {
                state_ready.wait(wait_slice)?;
            }
            WaitMode::BusyPoll => std::hint::spin_loop(),
        }
        watch.enter(RECEIVE);
        let (newest, _) = state_sub.latest()?;
        let now = monotonic_ns();
        if let Some(state) = newest.filter(|s| last.is_none_or(|l| s.seq != l.seq || s.timestamp_ns != l.timestamp_ns))
        {
            match last {
                None => info!(seq = state.seq, "first state: tracking started"),
                Some(l) if state.seq < l.seq => {
                    info!(seq = state.seq, previous = l.seq, "state sequence restarted (robot process restarted?)")
                }
                Some(l) => lost += state.seq.saturating_sub(l.seq + 1),
            }
            if timed_out {
                // the periods of the outage were lost states too
                let missing = ((now.saturating_sub(last_at)) as f64 / (period_s * 1e9)).round() as u64;
                lost += missing.saturating_sub(1);
                info!(
                    missing = missing.saturating_sub(1),
                    "states are arriving again after {:.1} s",
                    (now - last_at) as f64 / 1e9
                );
                timed_out = false;
            }
            watch.enter(STEP);
            let t0 = monotonic_ns();
            let mut cmd = ctl.step(state.timestamp_ns, &state);
            let t1 = monotonic_ns();
            cmd.timestamp_ns = t1;
            cmd_pub.send(cmd)?;
            cmd_ready.notify()?;
            let mut tel = *ctl.telemetry();
            tel.compute_ns = t1 - t0;
            if tel.flags & TELEMETRY_FRAME_RESET != 0 {
                warn!(
                    epoch = state.epoch,
                    seq = state.seq,
                    "the robot's odometry was reset (new epoch {}): frame carried over from the last pose{}",
                    state.epoch,
                    if cmd.u_ref == 0.0 && cmd.w_ref == 0.0 { "; sent a zero command (on_reset = stop)" } else { "" }
                );
            }
            if tel.flags & TELEMETRY_NONFINITE != 0 {
                if let Some(held) = nonfinite_warn.allow(t1) {
                    warn!(
                        seq = state.seq,
                        x = state.x,
                        y = state.y,
                        psi = state.psi,
                        u = state.u,
                        w = state.w,
                        held_back = held,
                        "the control law gave a non-finite command for state {}: sent a zero command instead",
                        state.seq
                    );
                }
            }
            watch.enter(TELEMETRY);
            tel_pub.send(tel)?;
            watch.enter(REPORT);
            compute.record_ns(t1 - t0);
            // meaningful in real time only (lock-step stamps states with simulated time)
            if state.timestamp_ns <= now && now - state.timestamp_ns < 10_000_000_000 {
                age.record_ns(now - state.timestamp_ns);
            }
            debug!(
                seq = state.seq,
                t = tel.t,
                dist_error = tel.dist_error,
                u_ref = cmd.u_ref,
                w_ref = cmd.w_ref,
                "step"
            );
            if let Some(l) = &mut log {
                l.row(&tel, &cmd)?;
            }
            handled += 1;
            err_sum += tel.dist_error;
            err_n += 1;
            last = Some(state);
            last_at = now;
        } else if ctl.started() && !timed_out && now.saturating_sub(last_at) > timeout_ns {
            warn!(
                silent_ms = (now - last_at) as f64 / 1e6,
                timeout_ms = runtime::cli::ms(state_timeout_s),
                "no state for {:.0} ms (timeout {:.0} ms): publishing a zero command",
                (now - last_at) as f64 / 1e6,
                state_timeout_s * 1e3
            );
            watch.enter(STEP);
            cmd_pub.send(ctl.stop_command(now))?;
            cmd_ready.notify()?;
            timed_out = true;
        }
        watch.enter(REPORT);
        if flush.due(now) {
            if let Some(l) = &mut log {
                l.flush()?;
            }
        }
        if summary.due(now) {
            if err_n > 0 || handled > 0 {
                let clamped_total = ctl.telemetry().saturated_steps;
                info!(
                    compute_p50_us = compute.q_us(0.5),
                    compute_p99_us = compute.q_us(0.99),
                    compute_max_us = compute.max_us(),
                    age_p50_us = age.q_us(0.5),
                    age_p99_us = age.q_us(0.99),
                    age_max_us = age.max_us(),
                    n = handled,
                    lost,
                    mean_dist_error_m = err_sum / err_n.max(1) as f64,
                    clamped = clamped_total - clamped_at_summary,
                    "compute {} | state age at wake {} | states {} lost {} clamped {} | mean distance error {:.4} m",
                    compute.summary_us(),
                    age.summary_us(),
                    handled,
                    lost,
                    clamped_total - clamped_at_summary,
                    err_sum / err_n.max(1) as f64
                );
                clamped_at_summary = clamped_total;
            }
            total_err += err_sum;
            total_n += err_n;
            compute.reset();
            age.reset();
            (handled, lost, err_sum, err_n) = (0, 0, 0.0, 0);
            let dead = janitor.take_dead();
            if dead > 0 {
                warn!(dead, "a process of this robot died: removed its stale iceoryx2 resources");
            }
        }
    }

    watch.enter(CLOSE);
    cmd_pub.send(ctl.stop_command(monotonic_ns()))?;
    cmd_ready.notify()?;
    if let Some(l) = log {
        l.close()?;
    }
    // the ports and the janitor go while the watch still looks
    drop((cmd_pub, cmd_ready, tel_pub, state_sub, state_ready, janitor));
    drop(watch);
    total_err += err_sum;
    total_n += err_n;
    info!(
        steps = total_n,
        clamped = ctl.telemetry().saturated_steps,
        mean_dist_error_m = total_err / total_n.max(1) as f64,
        "controller stopped: sent a final zero command"
    );
    Ok(())
}
