//! What the controller process says: the notes of each answer, the state timeout, and the live
//! summary every few seconds (compute time, the state's age at wake-up, states, losses, clamped
//! commands, the mean distance error, and the adaptation's health while it is not well).

use controller::health::Health;
use controller::node::{Answer, ControlNode};
use runtime::monitor::{Every, Latency, RateLimit};
use runtime::summary::Summary;
use shared_types::mission::MissionState;
use tracing::{debug, info, warn};

/// The controller's reporting.
pub struct Report {
    compute: Latency,
    age: Latency,
    line: Summary,
    every: Every,
    clamped_before: u64,
    nonfinite_warn: RateLimit,
    timeout_ms: f64,
    /// The adaptation's health (`controller::health`).
    health: Health,
}

impl Report {
    /// A summary every `every_s` from `now`; the state timeout is `timeout_ms`; `health` watches
    /// the adaptation.
    pub fn new(now: u64, every_s: f64, timeout_ms: f64, health: Health) -> Self {
        Self {
            compute: Latency::new(),
            age: Latency::new(),
            line: Summary::new(),
            every: Every::new(now, (every_s * 1e9) as u64),
            clamped_before: 0,
            nonfinite_warn: RateLimit::new(1_000_000_000),
            timeout_ms,
            health,
        }
    }

    /// A state stamped `stamp`, taken at `now`, was answered at `sent` with `a`.
    pub fn answered(&mut self, stamp: u64, now: u64, sent: u64, a: &Answer) {
        let (seq, notes) = (a.telemetry.state_seq, a.notes);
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
            let stop = if stopped { "; sent a zero command (on_reset = stop)" } else { "" };
            warn!(seq, "the robot's odometry was reset (a new epoch): frame carried over from the last pose{stop}");
        }
        match notes.teleop {
            Some(true) => info!(
                state_seq = seq,
                "teleoperation took over: the operator's commands drive, the mission was cancelled"
            ),
            Some(false) => {
                info!(state_seq = seq, "teleoperation stream stopped: the robot stops; send a mission to go on")
            }
            None => {}
        }
        if let Some(away) = notes.anchored {
            warn!(away_m = away, "the robot is {away:.2} m from where the scenario starts it: the scenario's trajectory starts where the robot is");
        }
        if let Some(held_back) = notes.non_finite.then(|| self.nonfinite_warn.allow(sent)).flatten() {
            warn!(seq, held_back, "the control law gave a non-finite command for state {seq}: sent a zero instead");
        }
        for f in self.health.observe(&a.telemetry).into_iter().flatten() {
            warn!(seq, "adaptation: {}", f.explain(self.health.law()));
        }
        self.compute.record_ns(sent - now);
        // the age of a state at wake-up, in real time only (lock-step stamps simulated time)
        if stamp <= now && now - stamp < 10_000_000_000 {
            self.age.record_ns(now - stamp);
        }
        let (t, e, c) = (a.telemetry.t, a.telemetry.dist_error, a.command);
        debug!(seq, t, dist_error = e, u_ref = c.u_ref, w_ref = c.w_ref, "step");
    }

    /// No state for `silent_ns`: a zero command went out.
    pub fn timed_out(&self, silent_ns: u64) {
        let (silent_ms, timeout_ms) = (silent_ns as f64 / 1e6, self.timeout_ms);
        warn!(
            silent_ms,
            timeout_ms, "no state for {silent_ms:.0} ms (timeout {timeout_ms} ms): publishing a zero command"
        );
    }

    /// Logs the summary if it is due at `now`; true if it was.
    pub fn summary(&mut self, now: u64, node: &mut ControlNode) -> bool {
        if !self.every.due(now) {
            return false;
        }
        let c = node.take_counts();
        let clamped = node.controller().telemetry().saturated_steps;
        if c.handled > 0 {
            let l = &mut self.line;
            l.latency("compute", "compute", &self.compute).latency("state age at wake", "age", &self.age);
            l.counts(&[("states", c.handled), ("lost", c.lost), ("clamped", clamped - self.clamped_before)]);
            l.metres("mean distance error", "mean_dist_error_m", c.mean_dist_error());
            let st = node.mission_status(now);
            let state = MissionState::from_code(st.state).name();
            let done = if st.fraction.is_finite() { format!(" {:.0}%", 100.0 * st.fraction) } else { String::new() };
            let mission =
                if st.mission_id == 0 { "none".to_string() } else { format!("{} {state}{done}", st.mission_id) };
            l.text("mission", "mission", &mission);
            if let Some(v) = self.health.verdict() {
                l.text("warning", "warning", &v);
            }
            l.emit();
        }
        self.clamped_before = clamped;
        self.compute.reset();
        self.age.reset();
        true
    }

    /// The last word, on the way out.
    pub fn stopped(node: &ControlNode) {
        let (total, clamped) = (node.total(), node.controller().telemetry().saturated_steps);
        let mean = total.mean_dist_error();
        info!(
            steps = total.handled,
            clamped,
            mean_dist_error_m = mean,
            "controller stopped: sent a final zero command"
        );
    }
}
