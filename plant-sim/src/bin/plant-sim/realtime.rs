//! The real-time loop: one state per tick of an absolute-deadline grid; the command that answered
//! the previous state is applied over the period that just ended.
//!
//! Safety layer 2 (DESIGN.md): the plant clamps every command to the robot's limits, and when no
//! fresh command came within the timeout it commands zero, so the robot decelerates at its
//! acceleration limit and stops. A peer that dies is reported when its resources are cleaned.

use std::time::Duration;

use runtime::clock::{monotonic_ns, Ticker};
use runtime::loop_watch::{Limits, LoopWatch};
use runtime::monitor::{Every, Latency, RateLimit};
use runtime::Bus;
use shared_types::config::WaitMode;
use shared_types::VelocityCommand;
use tracing::{debug, info, warn};

use crate::{Parts, Settings};

/// Counters of one summary interval.
#[derive(Default)]
struct Counts {
    states: u64,
    answered: u64,
    unanswered: u64,
    late: u64,
    dropped: u64,
    missed_ticks: u64,
}

/// The command acting on the wheels, and where it came from.
#[derive(Clone, Copy)]
struct Acting {
    cmd: VelocityCommand,
    /// Monotonic arrival [ns].
    arrival_ns: u64,
}

runtime::loop_stages! {
    WAIT_TICK = "wait for the tick",
    APPLY = "apply the period",
    PUBLISH = "publish the state",
    NOTIFY = "notify the state",
    CONNECT = "update the state's connections",
    WAIT_COMMAND = "wait for the command",
    RECEIVE = "receive the commands",
    REPORT = "flush the log and report",
    CLOSE = "close the log and the ports",
}

pub fn run(
    bus: &Bus,
    parts: Parts,
    s: &Settings,
    stop: &runtime::shutdown::Stop,
) -> Result<(), Box<dyn std::error::Error>> {
    let Parts { mut plant, state_pub, state_ready, cmd_sub, cmd_ready, mut log } = parts;
    // dead peers' resources are removed in a thread of their own, never in this loop
    let janitor = runtime::bus::Janitor::start(bus.robot(), "plant-sim", Duration::from_secs(5))?;
    // the loop's own watchdog: a stalled stage is named; stuck after a stop request, it exits
    let period_wall = Duration::from_secs_f64(s.period_s / s.time_scale);
    let watch = LoopWatch::start(
        "plant-sim",
        STAGES,
        Limits {
            warn_after: (10 * period_wall).max(Duration::from_secs(1)),
            exit_after: (20 * period_wall).max(Duration::from_secs(3)),
        },
        stop.clone(),
    );

    // the wall-clock grid: a period of simulated time per tick, `time_scale` times faster
    let period_ns = (s.period_s / s.time_scale * 1e9).round() as u64;
    let timeout_ns = (s.command_timeout_s * 1e9).round() as u64;
    let start = monotonic_ns();
    // time-scaled, states carry the plant's simulated time (a period per tick, exactly): the
    // controller's clock, since time is its argument. A stall then pauses simulated time (the
    // ticker's grid moves back) instead of skipping periods, and the duration is simulated time.
    let scaled = s.time_scale != 1.0;
    let end = s.duration_s.map(|d| start + (d * 1e9) as u64);
    let mut ticker = if scaled { Ticker::new(start, period_ns).elastic() } else { Ticker::new(start, period_ns) };
    // a restarted plant is a new odometry frame (and a new session)
    let epoch = (start / 1_000_000) as u32 | 1;
    info!(
        robot = bus.robot(),
        period_ms = runtime::cli::ms(s.period_s),
        command_timeout_ms = runtime::cli::ms(s.command_timeout_s),
        mode = ?s.wait,
        time_scale = s.time_scale,
        "plant-sim running in real time{}",
        if s.time_scale != 1.0 { format!(", {}x faster", s.time_scale) } else { String::new() }
    );

    // the newest accepted command; it acts while fresh (younger than the timeout)
    let mut latest: Option<Acting> = None;
    let mut fresh = false;
    // when, within the period being waited out, the command went stale (the zero acts from then)
    let mut stale_at: Option<u64> = None;
    let mut last_applied_seq = 0u64;
    let mut answered = true;
    // (state seq, true state, trajectory time, monotonic start of the period)
    let mut prev: Option<(u64, plant_sim::ModelState, f64, u64)> = None;
    let mut latency = Latency::new();
    let mut jitter = Latency::new();
    let mut counts = Counts::default();
    let mut summary = Every::new(start, (s.summary_every_s * 1e9) as u64);
    let mut miss_warn = RateLimit::new(1_000_000_000);
    let mut drop_warn = RateLimit::new(1_000_000_000);
    let mut stopping_since: Option<u64> = None;
    let mut flush = Every::new(start, 1_000_000_000);

    // marks the command stale at `now` if its age passed the timeout (checked against the
    // command's own age, not the tick grid)
    let expire = |now: u64, latest: &Option<Acting>, fresh: &mut bool, stale_at: &mut Option<u64>, stopping: bool| {
        let Some(a) = latest else { return };
        if *fresh && now >= a.arrival_ns + timeout_ns {
            *fresh = false;
            *stale_at = Some(now);
            let age_ms = now.saturating_sub(a.arrival_ns) as f64 / 1e6;
            let was_stop = a.cmd.u_ref == 0.0 && a.cmd.w_ref == 0.0;
            if stopping || was_stop {
                info!(last_command_age_ms = age_ms, "command stream ended after a stop command");
            } else {
                warn!(
                    last_command_age_ms = age_ms,
                    timeout_ms = runtime::cli::ms(s.command_timeout_s),
                    "no fresh command for {age_ms:.0} ms (timeout {:.0} ms): stopping the robot",
                    s.command_timeout_s * 1e3
                );
            }
        }
    };

    loop {
        if stopping_since.is_none() {
            if stop.requested() {
                info!("stop requested: bringing the robot to rest along its limits");
                stopping_since = Some(monotonic_ns());
            } else if end.is_some_and(|e| {
                let now = if scaled { start + (plant.time() * 1e9) as u64 } else { monotonic_ns() };
                now >= e
            }) {
                info!("duration reached: bringing the robot to rest along its limits");
                stopping_since = Some(monotonic_ns());
            }
        }
        watch.enter(WAIT_TICK);
        let tick = ticker.wait();
        watch.enter(APPLY);
        let now = monotonic_ns();
        expire(now, &latest, &mut fresh, &mut stale_at, stopping_since.is_some());
        jitter.record_ns(tick.lateness_ns);
        if tick.missed > 0 {
            counts.missed_ticks += tick.missed;
            if let Some(held) = miss_warn.allow(now) {
                warn!(
                    missed = tick.missed,
                    late_ms = tick.lateness_ns as f64 / 1e6,
                    held_back = held,
                    "deadline miss: woke {:.1} ms late, {} tick(s) {}",
                    (tick.lateness_ns + tick.missed * period_ns) as f64 / 1e6,
                    tick.missed,
                    if scaled { "late (simulated time paused, no period skipped)" } else { "skipped" }
                );
            }
        }

        // Apply the period that ended: the command while it was fresh, zero from when it went
        // stale (or while stopping).
        if let Some((seq, true_state, t, from_ns)) = prev {
            if !answered {
                counts.unanswered += 1;
            }
            // a skipped tick's period is integrated with the one that follows (an elastic
            // ticker skips none)
            let skipped = if scaled { 0 } else { tick.missed };
            let total = s.period_s * (1 + skipped) as f64;
            let zero = VelocityCommand::zero(now, 0, 0);
            let acting = match latest {
                Some(a) if stopping_since.is_none() && (fresh || stale_at.is_some()) => a.cmd,
                _ => zero,
            };
            match stale_at.take() {
                Some(at) if acting != zero => {
                    let head = (at.saturating_sub(from_ns) as f64 * 1e-9 * s.time_scale).clamp(0.0, total);
                    if let Some(l) = &mut log {
                        l.row(t, seq, &true_state, &acting, from_ns)?;
                    }
                    plant.step(head, &acting);
                    if let Some(l) = &mut log {
                        l.row(t + head, seq, plant.true_state(), &zero, at)?;
                    }
                    if total > head {
                        plant.step(total - head, &zero);
                    }
                }
                _ => {
                    if let Some(l) = &mut log {
                        l.row(t, seq, &true_state, &acting, from_ns)?;
                    }
                    plant.step(total, &acting);
                }
            }
        }

        // Done? (stopping and at rest, or braking took too long)
        let at_rest = plant.true_state()[3].abs() < 1e-4 && plant.true_state()[4].abs() < 1e-4;
        if let Some(since) = stopping_since {
            if at_rest || now > since + 5_000_000_000 {
                break;
            }
        }

        let published_at = monotonic_ns();
        let stamp = if scaled { start + (plant.time() * 1e9).round() as u64 } else { published_at };
        let mut state = plant.measure(stamp);
        state.session_start_ns = start;
        state.epoch = epoch;
        watch.enter(PUBLISH);
        state_pub.send(state)?;
        watch.enter(NOTIFY);
        state_ready.notify()?;
        counts.states += 1;
        answered = false;
        prev = Some((
            state.seq,
            *plant.true_state(),
            state.timestamp_ns.saturating_sub(start) as f64 * 1e-9,
            published_at,
        ));

        // Wait for the answer until the next deadline, or until the command goes stale.
        loop {
            let tick_at = ticker.next_deadline_ns();
            let now = monotonic_ns();
            expire(now, &latest, &mut fresh, &mut stale_at, stopping_since.is_some());
            if now >= tick_at {
                break;
            }
            let deadline = match latest {
                Some(a) if fresh => tick_at.min(a.arrival_ns + timeout_ns),
                _ => tick_at,
            };
            // a controller that joins within the period gets the current state at once
            watch.enter(CONNECT);
            state_pub.update_connections()?;
            watch.enter(WAIT_COMMAND);
            match s.wait {
                WaitMode::Event => {
                    cmd_ready.wait(Duration::from_nanos(deadline.saturating_sub(now).max(1)))?;
                }
                WaitMode::BusyPoll => std::hint::spin_loop(),
            }
            watch.enter(RECEIVE);
            while let Some(c) = cmd_sub.receive()? {
                let arrival = monotonic_ns();
                // a stop is always obeyed; any other command must answer the current state,
                // or the one before it, and never an older one than already applied
                let is_stop = c.u_ref == 0.0 && c.w_ref == 0.0;
                let unknown = c.state_seq == 0 || c.state_seq > state.seq;
                let old = c.state_seq < last_applied_seq || c.state_seq.saturating_add(1) < state.seq;
                if !is_stop && (unknown || old) {
                    counts.dropped += 1;
                    if let Some(held) = drop_warn.allow(arrival) {
                        warn!(
                            answers = c.state_seq,
                            current = state.seq,
                            held_back = held,
                            "dropped a command answering state {}: state {} is current{}",
                            c.state_seq,
                            state.seq,
                            if unknown { " and that state was never published" } else { "" }
                        );
                    }
                    continue;
                }
                if c.state_seq == state.seq {
                    let lat = arrival.saturating_sub(published_at);
                    latency.record_ns(lat);
                    answered = true;
                    counts.answered += 1;
                    debug!(seq = state.seq, latency_us = lat as f64 / 1e3, u_ref = c.u_ref, w_ref = c.w_ref, "command");
                } else if !is_stop {
                    counts.late += 1;
                }
                if !fresh {
                    info!("command stream established");
                }
                last_applied_seq = last_applied_seq.max(c.state_seq);
                latest = Some(Acting { cmd: c, arrival_ns: arrival });
                fresh = true;
                stale_at = None;
            }
            if answered && s.wait == WaitMode::Event {
                break;
            }
        }

        watch.enter(REPORT);
        if flush.due(monotonic_ns()) {
            if let Some(l) = &mut log {
                l.flush()?;
            }
        }
        if summary.due(monotonic_ns()) {
            info!(
                latency_p50_us = latency.q_us(0.5),
                latency_p99_us = latency.q_us(0.99),
                latency_max_us = latency.max_us(),
                jitter_p50_us = jitter.q_us(0.5),
                jitter_p99_us = jitter.q_us(0.99),
                jitter_max_us = jitter.max_us(),
                n = latency.count(),
                states = counts.states,
                unanswered = counts.unanswered,
                late = counts.late,
                dropped = counts.dropped,
                missed = counts.missed_ticks,
                "state->command latency {} | period jitter {} | states {} answered {} unanswered {} late {} dropped {} missed ticks {}",
                latency.summary_us(),
                jitter.summary_us(),
                counts.states,
                counts.answered,
                counts.unanswered,
                counts.late,
                counts.dropped,
                counts.missed_ticks
            );
            latency.reset();
            jitter.reset();
            counts = Counts::default();
            let dead = janitor.take_dead();
            if dead > 0 {
                warn!(dead, "a process of this robot died: removed its stale iceoryx2 resources");
            }
        }
    }

    watch.enter(CLOSE);
    if let Some(l) = log {
        l.close()?;
    }
    // the ports and the janitor go while the watch still looks
    drop((state_pub, state_ready, cmd_sub, cmd_ready, janitor));
    drop(watch);
    let st = plant.true_state();
    if st[3].abs() < 1e-4 && st[4].abs() < 1e-4 {
        info!(u = st[3], w = st[4], "plant-sim stopped; robot at rest");
    } else {
        warn!(u = st[3], w = st[4], "plant-sim stopped after 5 s of braking; the robot is still moving");
    }
    Ok(())
}
