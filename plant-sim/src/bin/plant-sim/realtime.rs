//! The real-time loop, a shell around `plant_sim::node::RealTimePlant`: wait for the tick,
//! apply the period that ended, publish the state, wait for its answer until the next tick.
//!
//! The ticker's grid is absolute (missed ticks are counted); time-scaled, it is elastic: a stall
//! pauses simulated time instead of skipping periods, and the duration is simulated time.

use std::time::Duration;

use plant_sim::node::RealTimePlant;
use runtime::clock::{monotonic_ns, Ticker};
use runtime::guard_log::GuardLog;
use runtime::loop_watch::LoopWatch;
use runtime::monitor::Every;
use runtime::Bus;
use shared_types::config::WaitMode;
use tracing::info;

use crate::report::Report;
use crate::{Parts, Settings};

runtime::loop_stages! {
    WAIT_TICK = "wait for the tick",
    APPLY = "apply the period",
    PUBLISH = "publish the state and the ranges",
    NOTIFY = "notify the state",
    CONNECT = "update the ports' connections",
    WAIT_COMMAND = "wait for the command",
    RECEIVE = "receive the commands",
    NOTIFY_TOOLS = "notify the tools",
    REPORT = "flush the log and report",
    CLOSE = "close the log and the ports",
}

pub fn run(
    bus: &Bus,
    parts: Parts,
    s: &Settings,
    stop: &runtime::shutdown::Stop,
) -> Result<(), Box<dyn std::error::Error>> {
    let Parts { plant, state_pub, state_ready, records_ready, cmd_sub, cmd_ready, mut log } = parts;
    // dead peers' resources are removed in a thread of their own, never in this loop
    let janitor = runtime::bus::Janitor::start(bus.robot(), "plant-sim", Duration::from_secs(5))?;
    // the robot side keeps the controller's mission record for a restarted controller
    let keeper = bus.mission_keeper()?;
    // what the simulated robot reports as the real one's bridge does: the command faults
    let diag_pub = bus.diagnostics_publisher()?;
    let watch = LoopWatch::start("plant-sim", STAGES, crate::setup::watch_limits(s), stop.clone());
    let period_ns = (s.period_s / s.time_scale * 1e9).round() as u64;
    let start = crate::setup::first_tick(s, period_ns);
    // the tools that joined or left are connected (let go) before the tick, not in its send
    let ahead = runtime::bus::ConnectAhead::new(period_ns);
    let scaled = s.time_scale != 1.0;
    let timing = crate::setup::timing(s, start, period_ns);
    let (world, guard) = crate::setup::world_and_guard(s, start)?;
    let ranges_pub = bus.ranges_publisher()?;
    let mut core = RealTimePlant::new(plant, timing, world, guard);
    let mut guard_log = GuardLog::start(core.guard(), "plant-sim", s.summary_every_s, start);
    let end = s.duration_s.map(|d| start + (d * 1e9) as u64);
    let mut ticker = if scaled { Ticker::new(start, period_ns).elastic() } else { Ticker::new(start, period_ns) };
    let timeout_ms = runtime::cli::ms(s.command_timeout_s);
    // how long a time-scaled plant waits for an answer past the tick (wall time)
    let wait_budget_ns = (s.command_timeout_s * 1e9) as u64;
    let mut last_arrival: Option<u64> = None;
    let faster = if scaled { format!(", {}x faster", s.time_scale) } else { String::new() };
    info!(robot = bus.robot(), period_ms = runtime::cli::ms(s.period_s), command_timeout_ms = timeout_ms, mode = ?s.wait, time_scale = s.time_scale, "plant-sim running in real time{faster}");

    let mut report = Report::new(start, s.summary_every_s, timeout_ms, scaled);
    let mut flush = Every::new(start, 1_000_000_000);
    loop {
        if let Some(cause) = core.stop_when_due(monotonic_ns(), stop.requested(), end) {
            crate::report::stopping(cause);
        }
        watch.enter(WAIT_TICK);
        runtime::clock::sleep_until_ns(ahead.lead_before(ticker.next_deadline_ns()));
        watch.enter(CONNECT);
        runtime::bus::connect(&[&state_pub, &ranges_pub, &state_ready])?;
        watch.enter(WAIT_TICK);
        let tick = ticker.wait();
        watch.enter(APPLY);
        let now = monotonic_ns();
        report.stale(core.handle_timeout(now));
        report.tick(now, &tick, period_ns);
        for r in core.handle_tick(now, tick.missed).into_iter().flatten() {
            log.as_mut().map(|l| l.row(r.t, r.seq, &r.state, &r.command, r.mono_ns, r.latency_ns)).transpose()?;
        }
        if core.done(now) {
            break;
        }
        let state = core.publish(monotonic_ns());
        let waiting_since = monotonic_ns();
        // only a controller heard from lately is waited for: with none (or one that went away)
        // the run goes on at its pace
        let wait_past_tick = scaled && last_arrival.is_some_and(|a| waiting_since < a + 2 * wait_budget_ns);
        watch.enter(PUBLISH);
        state_pub.send(state)?;
        ranges_pub.send(*core.ranges())?;
        watch.enter(NOTIFY);
        state_ready.notify()?;

        // wait for the answer until the next deadline, or until the command goes stale
        // time-scaled, the answer is waited for past the tick (simulated time pauses, the elastic
        // grid moves), up to the command timeout in wall time: a busy host slows the run down
        // but does not change it; an answer later than that is a disturbed period (unanswered)
        loop {
            let (mut tick_at, now) = (ticker.next_deadline_ns(), monotonic_ns());
            report.stale(core.handle_timeout(now));
            if wait_past_tick && !core.answered() && !core.stopping() {
                tick_at = tick_at.max(waiting_since + wait_budget_ns);
            }
            if now >= tick_at {
                break;
            }
            // a controller that joins within the period gets the current state at once
            watch.enter(CONNECT);
            state_pub.update_connections()?;
            watch.enter(WAIT_COMMAND);
            match s.wait {
                WaitMode::Event => {
                    _ = cmd_ready.wait(Duration::from_nanos(core.deadline(tick_at).saturating_sub(now).max(1)))?
                }
                WaitMode::BusyPoll => std::hint::spin_loop(),
            }
            watch.enter(RECEIVE);
            while let Some(c) = cmd_sub.receive()? {
                let arrival = monotonic_ns();
                last_arrival = Some(arrival);
                report.received(arrival, &c, core.handle_command(arrival, c));
            }
            if core.answered() && s.wait == WaitMode::Event {
                break;
            }
        }

        // the live view, with the answer in (waking it must not delay the controller's)
        watch.enter(NOTIFY_TOOLS);
        records_ready.notify()?;
        watch.enter(REPORT);
        keeper.pump()?;
        guard_log.period(monotonic_ns(), core.guard_mut());
        if flush.due(monotonic_ns()) {
            log.as_mut().map(|l| l.flush()).transpose()?;
        }
        if report.summary(monotonic_ns(), || core.take_counts()) {
            diag_pub.send(core.diagnostics(monotonic_ns()))?;
            janitor.report();
        }
    }

    watch.enter(CLOSE);
    report.run_totals(core.totals());
    guard_log.totals(core.guard());
    log.map(|l| l.close()).transpose()?;
    // the ports and the janitor go while the watch still looks
    drop((state_pub, ranges_pub, state_ready, records_ready, cmd_sub, cmd_ready, keeper, diag_pub, janitor));
    drop(watch);
    crate::report::stopped(&core);
    Ok(())
}
