//! The real-time loop: one state per tick of an absolute-deadline grid; the command that answered
//! the previous state is applied over the period that just ended.
//!
//! Safety layer 2 (DESIGN.md): the plant clamps every command to the robot's limits, and when no
//! fresh command came within the timeout it commands zero, so the robot decelerates at its
//! acceleration limit and stops. A peer that dies is reported when its resources are cleaned.

use std::time::Duration;

use runtime::clock::{monotonic_ns, Ticker};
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
    stale: u64,
    missed_ticks: u64,
}

pub fn run(
    bus: &Bus,
    parts: Parts,
    s: &Settings,
    stop: &runtime::shutdown::Stop,
) -> Result<(), Box<dyn std::error::Error>> {
    let Parts { mut plant, state_pub, state_ready, cmd_sub, cmd_ready, mut log } = parts;

    let period_ns = (s.period_s * 1e9).round() as u64;
    let timeout_ns = (s.command_timeout_s * 1e9).round() as u64;
    let start = monotonic_ns();
    let end = s.duration_s.map(|d| start + (d * 1e9) as u64);
    let mut ticker = Ticker::new(start, period_ns);
    info!(
        robot = bus.robot(),
        period_ms = s.period_s * 1e3,
        command_timeout_ms = s.command_timeout_s * 1e3,
        mode = ?s.wait,
        "plant-sim running in real time"
    );

    let mut latest: Option<(VelocityCommand, u64)> = None;
    let mut fresh = false;
    let mut answered = true;
    let mut prev: Option<(u64, plant_sim::ModelState, f64)> = None;
    let mut latency = Latency::new();
    let mut jitter = Latency::new();
    let mut counts = Counts::default();
    let mut summary = Every::new(start, (s.summary_every_s * 1e9) as u64);
    let mut miss_warn = RateLimit::new(1_000_000_000);
    let mut stale_warn = RateLimit::new(1_000_000_000);
    let mut stopping_since: Option<u64> = None;
    let mut flush = Every::new(start, 1_000_000_000);

    loop {
        if stop.requested() && stopping_since.is_none() {
            info!("stop requested: bringing the robot to rest");
            stopping_since = Some(monotonic_ns());
        }
        let tick = ticker.wait();
        let now = monotonic_ns();
        jitter.record_ns(tick.lateness_ns);
        if tick.missed > 0 {
            counts.missed_ticks += tick.missed;
            if let Some(held) = miss_warn.allow(now) {
                warn!(
                    missed = tick.missed,
                    late_ms = tick.lateness_ns as f64 / 1e6,
                    held_back = held,
                    "deadline miss: woke {:.1} ms late, {} tick(s) skipped",
                    (tick.lateness_ns + tick.missed * period_ns) as f64 / 1e6,
                    tick.missed
                );
            }
        }

        // Apply the command of the period that ended (zero when stale or stopping).
        if let Some((seq, true_state, t)) = prev {
            if !answered {
                counts.unanswered += 1;
            }
            let is_fresh = latest.is_some_and(|(_, at)| now.saturating_sub(at) <= timeout_ns);
            if fresh && !is_fresh {
                let age_ms = latest.map_or(f64::INFINITY, |(_, at)| now.saturating_sub(at) as f64 / 1e6);
                warn!(
                    last_command_age_ms = age_ms,
                    timeout_ms = s.command_timeout_s * 1e3,
                    "no fresh command for {age_ms:.0} ms (timeout {:.0} ms): stopping the robot",
                    s.command_timeout_s * 1e3
                );
            } else if !fresh && is_fresh {
                info!("command stream established");
            }
            fresh = is_fresh;
            let cmd = match latest {
                Some((c, _)) if fresh && stopping_since.is_none() => c,
                _ => VelocityCommand::zero(now, 0, 0),
            };
            if let Some(l) = &mut log {
                l.row(t, seq, &true_state, &cmd)?;
            }
            plant.step(s.period_s * (1 + tick.missed) as f64, &cmd);
        }

        // Done? (duration reached, or stopping and at rest, or braking took too long)
        let at_rest = plant.true_state()[3].abs() < 1e-4 && plant.true_state()[4].abs() < 1e-4;
        if let Some(since) = stopping_since {
            if at_rest || now > since + 5_000_000_000 {
                break;
            }
        }
        if end.is_some_and(|e| now >= e) {
            info!("duration reached");
            break;
        }

        let state = plant.measure(monotonic_ns());
        state_pub.send(state)?;
        state_ready.notify()?;
        counts.states += 1;
        answered = false;
        prev = Some((state.seq, *plant.true_state(), state.timestamp_ns.saturating_sub(start) as f64 * 1e-9));

        // Wait for the answer until the next deadline.
        loop {
            let deadline = ticker.next_deadline_ns();
            let now = monotonic_ns();
            if now >= deadline {
                break;
            }
            match s.wait {
                WaitMode::Event => {
                    cmd_ready.wait(Duration::from_nanos(deadline - now))?;
                }
                WaitMode::BusyPoll => std::hint::spin_loop(),
            }
            while let Some(c) = cmd_sub.receive()? {
                let arrival = monotonic_ns();
                if c.state_seq == state.seq {
                    let lat = arrival.saturating_sub(state.timestamp_ns);
                    latency.record_ns(lat);
                    answered = true;
                    counts.answered += 1;
                    debug!(seq = state.seq, latency_us = lat as f64 / 1e3, u_ref = c.u_ref, w_ref = c.w_ref, "command");
                } else if c.state_seq < state.seq && c.state_seq != 0 {
                    counts.stale += 1;
                    let is_stop = c.u_ref == 0.0 && c.w_ref == 0.0;
                    if let Some(held) = stale_warn.allow(arrival).filter(|_| !is_stop) {
                        warn!(
                            answers = c.state_seq,
                            current = state.seq,
                            held_back = held,
                            "command answers state {} but state {} is current ({} period(s) stale)",
                            c.state_seq,
                            state.seq,
                            state.seq - c.state_seq
                        );
                    }
                }
                latest = Some((c, arrival));
            }
            if answered && s.wait == WaitMode::Event {
                break;
            }
        }

        if flush.due(monotonic_ns()) {
            if let Some(l) = &mut log {
                l.flush()?;
            }
        }
        if summary.due(monotonic_ns()) {
            info!(
                "state->command latency {} | period jitter {} | states {} answered {} unanswered {} stale {} missed ticks {}",
                latency.summary_us(),
                jitter.summary_us(),
                counts.states,
                counts.answered,
                counts.unanswered,
                counts.stale,
                counts.missed_ticks
            );
            latency.reset();
            jitter.reset();
            counts = Counts::default();
            let dead = bus.cleanup_dead_nodes();
            if dead > 0 {
                warn!(dead, "a peer process died: removed its stale iceoryx2 resources");
            }
        }
    }

    if let Some(l) = log {
        l.close()?;
    }
    let st = plant.true_state();
    info!(u = st[3], w = st[4], "plant-sim stopped; robot at rest");
    Ok(())
}
