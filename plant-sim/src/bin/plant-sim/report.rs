//! What the simulator process says: deadline misses, a command stream gone stale, dropped and
//! answered commands, and the live summary every few seconds (state-to-command latency, period
//! jitter, states and what became of their answers, missed ticks).

use plant_sim::node::{Counts, RealTimePlant, Received, Stale, StopCause};
use runtime::clock::Tick;
use runtime::monitor::{Every, Latency, RateLimit};
use runtime::summary::Summary;
use shared_types::{Shown, VelocityCommand};
use tracing::{debug, info, warn};

/// The plant's reporting.
pub struct Report {
    latency: Latency,
    jitter: Latency,
    /// The whole run's, for its totals line.
    run_latency: Latency,
    run_jitter: Latency,
    line: Summary,
    every: Every,
    miss_warn: RateLimit,
    drop_warn: RateLimit,
    fault_warn: RateLimit,
    timeout_ms: f64,
    scaled: bool,
}

impl Report {
    /// A summary every `every_s` from `now`; commands time out after `timeout_ms`.
    pub fn new(now: u64, every_s: f64, timeout_ms: f64, scaled: bool) -> Self {
        Self {
            latency: Latency::new(),
            jitter: Latency::new(),
            run_latency: Latency::new(),
            run_jitter: Latency::new(),
            line: Summary::new(),
            every: Every::new(now, (every_s * 1e9) as u64),
            miss_warn: RateLimit::new(1_000_000_000),
            drop_warn: RateLimit::new(1_000_000_000),
            fault_warn: RateLimit::new(1_000_000_000),
            timeout_ms,
            scaled,
        }
    }

    /// A tick woke at `now` on a grid of `period_ns`.
    pub fn tick(&mut self, now: u64, tick: &Tick, period_ns: u64) {
        self.jitter.record_ns(tick.lateness_ns);
        if let Some(held_back) = (tick.missed > 0).then(|| self.miss_warn.allow(now)).flatten() {
            let late_ms = tick.lateness_ns as f64 / 1e6;
            let what = if self.scaled { "late (simulated time paused, no period skipped)" } else { "skipped" };
            let woke_ms = (tick.lateness_ns + tick.missed * period_ns) as f64 / 1e6;
            warn!(
                missed = tick.missed,
                late_ms, held_back, "deadline miss: woke {woke_ms:.1} ms late, {} tick(s) {what}", tick.missed
            );
        }
    }

    /// The command stream went stale.
    pub fn stale(&self, st: Option<Stale>) {
        let Some(st) = st else { return };
        let (age_ms, timeout_ms) = (st.age_ns as f64 / 1e6, self.timeout_ms);
        if st.expected {
            info!(last_command_age_ms = age_ms, "command stream ended after a stop command");
        } else {
            warn!(
                last_command_age_ms = age_ms,
                timeout_ms, "no fresh command for {age_ms:.0} ms (timeout {timeout_ms} ms): stopping the robot"
            );
        }
    }

    /// A command arrived at `arrival`: what became of it.
    pub fn received(&mut self, arrival: u64, c: &VelocityCommand, (received, established): (Received, bool)) {
        match received {
            Received::Dropped { answers, current, unknown } => {
                if let Some(held_back) = self.drop_warn.allow(arrival) {
                    let why = if unknown { " and that state was never published" } else { "" };
                    warn!(
                        answers,
                        current,
                        held_back,
                        "dropped a command answering state {answers}: state {current} is current{why}"
                    );
                }
            }
            Received::Answered { latency_ns } => {
                self.latency.record_ns(latency_ns);
                debug!(
                    seq = c.state_seq,
                    latency_us = latency_ns as f64 / 1e3,
                    u_ref = c.u_ref,
                    w_ref = c.w_ref,
                    "command"
                );
            }
            Received::Late => {}
            Received::Implausible { u, w } => {
                if let Some(held_back) = self.fault_warn.allow(arrival) {
                    let (u, w) = (u.shown(), w.shown());
                    warn!(u, w, held_back, "an implausible command (u = {u} m/s, w = {w} rad/s, beyond the plausibility bound): a fault, stopping the robot along its limits until a plausible one comes");
                }
            }
            Received::Misstamped { stamp_ns, now_ns } => {
                if let Some(held_back) = self.drop_warn.allow(arrival) {
                    warn!(stamp_ns, now_ns, held_back, "dropped a command stamped {stamp_ns} ns: before the state it answers or ahead of this clock ({now_ns} ns) by more than a period");
                }
            }
        }
        if established {
            info!("command stream established");
        }
    }

    /// Logs the summary with `counts` if it is due at `now`; true if it was.
    pub fn summary(&mut self, now: u64, counts: impl FnOnce() -> Counts) -> bool {
        if !self.every.due(now) {
            return false;
        }
        let c = counts();
        let l = &mut self.line;
        l.latency("state->command latency", "latency", &self.latency).latency("period jitter", "jitter", &self.jitter);
        let (states, answered, unanswered, late) = (c.states, c.answered, c.unanswered, c.late);
        let n = [("states", states), ("answered", answered), ("unanswered", unanswered), ("late", late)];
        l.counts(&[n[0], n[1], n[2], n[3], ("dropped", c.dropped), ("missed ticks", c.missed_ticks)]);
        l.counts(&[("implausible", c.implausible), ("misstamped", c.misstamped)]).emit();
        self.run_latency.merge(&self.latency);
        self.run_jitter.merge(&self.jitter);
        self.latency.reset();
        self.jitter.reset();
        true
    }

    /// The whole run's line, at the end: latency and jitter over every period, and `totals`
    /// (what the fleet benchmark reads; `scope` is "run" in its stats).
    pub fn run_totals(&mut self, c: Counts) {
        self.run_latency.merge(&self.latency);
        self.run_jitter.merge(&self.jitter);
        let l = &mut self.line;
        l.text("run", "scope", "run");
        l.latency("state->command latency", "latency", &self.run_latency);
        l.latency("period jitter", "jitter", &self.run_jitter);
        let (states, answered, unanswered, late) = (c.states, c.answered, c.unanswered, c.late);
        let n = [("states", states), ("answered", answered), ("unanswered", unanswered), ("late", late)];
        l.counts(&[n[0], n[1], n[2], n[3], ("dropped", c.dropped), ("missed ticks", c.missed_ticks)]);
        l.counts(&[("implausible", c.implausible), ("misstamped", c.misstamped)]).emit();
    }
}

/// The robot is being brought to rest, and why.
pub fn stopping(cause: StopCause) {
    match cause {
        StopCause::Requested => info!("stop requested: bringing the robot to rest along its limits"),
        StopCause::Duration => info!("duration reached: bringing the robot to rest along its limits"),
    }
}

/// The run is over: where the robot was left.
pub fn stopped(core: &RealTimePlant) {
    let st = core.plant().true_state();
    if core.at_rest() {
        info!(u = st[3], w = st[4], "plant-sim stopped; robot at rest");
    } else {
        warn!(u = st[3], w = st[4], "plant-sim stopped after 5 s of braking; the robot is still moving");
    }
}
