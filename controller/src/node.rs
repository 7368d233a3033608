//! The controller process's core: one state in, one command out, and the state timeout
//! (safety layer 1 of DESIGN.md), with the counts its live summary reports.
//!
//! Sans-IO in the shape of quinn-proto: [`ControlNode::handle_state`] takes a state as it
//! arrived (with the monotonic time it was taken), [`ControlNode::poll_timeout`] says when the
//! state timeout falls due and [`ControlNode::handle_timeout`] gives the zero command it calls
//! for. What is worth a log line comes back as [`Notes`]; the shell (`src/bin/controller`)
//! waits, publishes and logs. No allocation, no I/O.

use shared_types::messages::{TELEMETRY_FRAME_RESET, TELEMETRY_NONFINITE};
use shared_types::mission::{op, MissionRecord, MissionReply, MissionRequest, MissionStatus, Text};
use shared_types::{ControllerSnapshot, RobotState, Telemetry, TeleopCommand, VelocityCommand};

use crate::Controller;

/// What answering a state is worth saying.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Notes {
    /// The first state: tracking started.
    pub first: bool,
    /// The sequence restarted below this previous one (the robot process restarted).
    pub restarted_from: Option<u64>,
    /// States arrive again after an outage of this long [ns], with this many lost in it.
    pub resumed: Option<(u64, u64)>,
    /// The robot's odometry was reset (a new epoch); `true` if a stop was sent for it.
    pub frame_reset: Option<bool>,
    /// The law gave a non-finite command: a zero was sent instead.
    pub non_finite: bool,
    /// The robot was this far from where the scenario starts it [m]: the default mission was
    /// anchored where it is.
    pub anchored: Option<f64>,
    /// Teleoperation took over (`Some(true)`) or its stream stopped (`Some(false)`).
    pub teleop: Option<bool>,
}

/// The answer to one state.
#[derive(Debug, Clone, Copy)]
pub struct Answer {
    /// The command to publish (stamped with the state's time; the shell stamps it anew).
    pub command: VelocityCommand,
    /// The step's telemetry.
    pub telemetry: Telemetry,
    /// What to log.
    pub notes: Notes,
}

/// Counts of one summary interval.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Counts {
    /// States answered.
    pub handled: u64,
    /// States that never arrived (sequence gaps, outages).
    pub lost: u64,
    /// Sum of the distance errors of the answered states [m].
    pub dist_error_sum: f64,
}

impl Counts {
    /// The mean distance error over the interval [m].
    pub fn mean_dist_error(&self) -> f64 {
        self.dist_error_sum / self.handled.max(1) as f64
    }
}

/// The controller's core.
#[derive(Debug, Clone)]
pub struct ControlNode {
    ctl: Controller,
    state_timeout_ns: u64,
    period_ns: u64,
    last: Option<RobotState>,
    /// When the last new state was taken [ns].
    last_at: u64,
    timed_out: bool,
    /// The outage has lasted long enough to fail a runtime mission (once per outage).
    link_lost: bool,
    counts: Counts,
    total: Counts,
    /// The operator's newest velocities and when they were taken [ns].
    teleop: Option<(TeleopCommand, u64)>,
    teleop_timeout_ns: u64,
    teleop_active: bool,
    /// Operator commands refused (not finite).
    pub teleop_refused: u64,
    snapshot_requested: bool,
    /// The state time of the last snapshot [ns].
    last_snapshot_ns: Option<u64>,
    /// Snapshots that did not fit [`shared_types::messages::SNAPSHOT_BYTES`].
    pub snapshots_too_large: u64,
}

/// A snapshot of the controller goes out every this much of the states' time [ns] (simulated
/// time in a time-scaled or lock-step run), and when asked.
pub const SNAPSHOT_EVERY_NS: u64 = 5_000_000_000;

/// How long an operator's command stays in force without a newer one, by default [ns].
pub const TELEOP_TIMEOUT_NS: u64 = 500_000_000;

/// An outage this many state timeouts long (and at least 1 s) fails a runtime mission.
const LINK_LOST_TIMEOUTS: u64 = 4;

impl ControlNode {
    /// Wraps `ctl`; states come every `period_ns`, and none for `state_timeout_ns` stops the
    /// robot.
    pub fn new(ctl: Controller, period_ns: u64, state_timeout_ns: u64) -> Self {
        Self {
            ctl,
            state_timeout_ns,
            period_ns,
            last: None,
            last_at: 0,
            timed_out: false,
            link_lost: false,
            counts: Counts::default(),
            total: Counts::default(),
            teleop: None,
            teleop_timeout_ns: TELEOP_TIMEOUT_NS,
            teleop_active: false,
            teleop_refused: 0,
            snapshot_requested: false,
            last_snapshot_ns: None,
            snapshots_too_large: 0,
        }
    }

    /// An operator's command stays in force this long without a newer one [ns].
    pub fn with_teleop_timeout(mut self, ns: u64) -> Self {
        self.teleop_timeout_ns = ns;
        self
    }

    /// An operator's velocities, taken from the bus at `now` [ns]: while they keep coming
    /// (each within the teleop timeout of the last), they answer the states instead of the law.
    /// A command that is not finite is refused and counted.
    pub fn handle_teleop(&mut self, now: u64, t: TeleopCommand) {
        if t.u.is_finite() && t.w.is_finite() {
            self.teleop = Some((t, now));
        } else {
            self.teleop_refused += 1;
        }
    }

    /// Whether teleoperation is in force.
    pub fn teleop_active(&self) -> bool {
        self.teleop_active
    }

    /// The controller, to be changed (a kept mission to take up).
    pub fn controller_mut(&mut self) -> &mut Controller {
        &mut self.ctl
    }

    /// Answers a mission request (and the snapshot request, op `SNAPSHOT`, itself).
    pub fn handle_request(&mut self, req: &MissionRequest) -> MissionReply {
        if req.op == op::SNAPSHOT {
            self.snapshot_requested = true;
            let status = self.ctl.mission_status(0);
            return MissionReply {
                request_id: req.request_id,
                mission_id: status.mission_id,
                accepted: 1,
                state: status.state,
                reason: Text::new("a snapshot follows the next step"),
            };
        }
        self.ctl.handle_request(req)
    }

    /// After answering a state: whether a snapshot is due (every [`SNAPSHOT_EVERY_NS`] of the
    /// states' time, the first at the first state, and whenever one was asked for); if so it is
    /// written into `out` (false if it did not fit: counted). No allocation.
    pub fn snapshot(&mut self, out: &mut ControllerSnapshot) -> bool {
        let Some(last) = self.last else { return false };
        let due = self.snapshot_requested
            || self.last_snapshot_ns.is_none_or(|t| last.timestamp_ns.saturating_sub(t) >= SNAPSHOT_EVERY_NS);
        if !due {
            return false;
        }
        self.snapshot_requested = false;
        self.last_snapshot_ns = Some(last.timestamp_ns);
        match self.ctl.snapshot_into(&mut out.bytes) {
            Some(n) => {
                out.len = n as u32;
                out.state_seq = last.seq;
                out.command_seq = self.ctl.command_seq();
                out.format = crate::SNAPSHOT_FORMAT;
                out.timestamp_ns = last.timestamp_ns;
                true
            }
            None => {
                self.snapshots_too_large += 1;
                false
            }
        }
    }

    /// The mission status at `now`.
    pub fn mission_status(&self, now: u64) -> MissionStatus {
        self.ctl.mission_status(now)
    }

    /// The mission record for the robot side to keep, when it changed.
    pub fn take_mission_record(&mut self, now: u64) -> Option<Box<MissionRecord>> {
        self.ctl.take_mission_record(now)
    }

    /// The controller.
    pub fn controller(&self) -> &Controller {
        &self.ctl
    }

    /// Answers `state`, taken from the bus at `now` [ns], unless it is the one already
    /// answered. The law's time is the state's own stamp (so lock-step runs are
    /// deterministic).
    pub fn handle_state(&mut self, now: u64, state: RobotState) -> Option<Answer> {
        if self.last.is_some_and(|l| state.seq == l.seq && state.timestamp_ns == l.timestamp_ns) {
            return None;
        }
        let mut notes = Notes::default();
        let mut gap = 0;
        match self.last {
            None => notes.first = true,
            Some(l) if state.seq < l.seq => notes.restarted_from = Some(l.seq),
            Some(l) => gap = state.seq.saturating_sub(l.seq + 1),
        }
        if self.timed_out {
            // the periods of the outage were lost states, whether the robot side published
            // them (a gap in the sequence) or not (it was silent): counted once
            let silent = now.saturating_sub(self.last_at);
            let missing = ((silent as f64 / self.period_ns as f64).round() as u64).saturating_sub(1);
            gap = gap.max(missing);
            notes.resumed = Some((silent, missing));
            self.timed_out = false;
            self.link_lost = false;
        }
        self.counts.lost += gap;
        let fresh = self.teleop.filter(|(_, at)| now.saturating_sub(*at) <= self.teleop_timeout_ns);
        let command = match fresh {
            Some((t, _)) => {
                if !self.teleop_active {
                    self.teleop_active = true;
                    notes.teleop = Some(true);
                }
                self.ctl.teleop(state.timestamp_ns, &state, t.u, t.w)
            }
            None => {
                if self.teleop_active {
                    // the stream stopped: this state gets a stop, the law (idle) the next
                    self.teleop_active = false;
                    self.teleop = None;
                    notes.teleop = Some(false);
                    self.ctl.teleop(state.timestamp_ns, &state, 0.0, 0.0)
                } else {
                    self.ctl.step(state.timestamp_ns, &state)
                }
            }
        };
        let telemetry = *self.ctl.telemetry();
        if telemetry.flags & TELEMETRY_FRAME_RESET != 0 {
            notes.frame_reset = Some(command.u_ref == 0.0 && command.w_ref == 0.0);
        }
        notes.non_finite = telemetry.flags & TELEMETRY_NONFINITE != 0;
        notes.anchored = self.ctl.take_anchored();
        self.counts.handled += 1;
        self.counts.dist_error_sum += telemetry.dist_error;
        self.last = Some(state);
        self.last_at = now;
        Some(Answer { command, telemetry, notes })
    }

    /// When the state timeout falls due [ns], if it is armed (tracking started, no timeout yet).
    pub fn poll_timeout(&self) -> Option<u64> {
        (self.ctl.started() && !self.timed_out).then(|| self.last_at + self.state_timeout_ns)
    }

    /// At `now`: if the state timeout has passed, the zero command to publish and how long the
    /// states have been silent [ns]. Fires once per outage.
    pub fn handle_timeout(&mut self, now: u64) -> Option<(VelocityCommand, u64)> {
        let lost_after = (LINK_LOST_TIMEOUTS * self.state_timeout_ns).max(1_000_000_000);
        if self.timed_out && !self.link_lost && now.saturating_sub(self.last_at) > lost_after {
            self.link_lost = true;
            self.ctl.link_lost(now.saturating_sub(self.last_at) as f64 * 1e-9);
        }
        let due = self.poll_timeout()?;
        // strictly after: a state exactly on the timeout is still on time
        if now <= due {
            return None;
        }
        self.timed_out = true;
        Some((self.ctl.stop_command(now), now - self.last_at))
    }

    /// The final zero command, on the way out.
    pub fn stop_command(&mut self, now: u64) -> VelocityCommand {
        self.ctl.stop_command(now)
    }

    /// The counts since the last call, which starts the next interval.
    pub fn take_counts(&mut self) -> Counts {
        let c = std::mem::take(&mut self.counts);
        self.total.handled += c.handled;
        self.total.lost += c.lost;
        self.total.dist_error_sum += c.dist_error_sum;
        c
    }

    /// The counts over the whole run (those taken, and the interval in progress).
    pub fn total(&self) -> Counts {
        Counts {
            handled: self.total.handled + self.counts.handled,
            lost: self.total.lost + self.counts.lost,
            dist_error_sum: self.total.dist_error_sum + self.counts.dist_error_sum,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::config::{ControllerConfig, Limits, TrajectoryConfig};

    const MS: u64 = 1_000_000;

    fn node() -> ControlNode {
        let cfg = ControllerConfig { limits: Some(Limits::default()), ..Default::default() };
        let ctl = Controller::new(&cfg, &TrajectoryConfig::default(), std::path::Path::new(".")).unwrap();
        ControlNode::new(ctl, 100 * MS, 250 * MS)
    }

    fn state(seq: u64, at: u64) -> RobotState {
        RobotState { seq, timestamp_ns: at, ..Default::default() }
    }

    #[test]
    fn each_state_is_answered_once_and_gaps_count_as_lost() {
        let mut n = node();
        let a = n.handle_state(0, state(1, 0)).unwrap();
        assert!(a.notes.first && a.command.state_seq == 1);
        assert!(n.handle_state(MS, state(1, 0)).is_none(), "the same state is not answered twice");
        n.handle_state(300 * MS, state(4, 300 * MS)).unwrap();
        let c = n.take_counts();
        assert_eq!((c.handled, c.lost), (2, 2));
        assert_eq!(n.take_counts().handled, 0, "taking the counts starts a new interval");
        assert_eq!(n.total().handled, 2);
    }

    #[test]
    fn the_state_timeout_fires_once_after_the_last_state_and_the_outage_counts_as_lost() {
        let mut n = node();
        assert_eq!(n.poll_timeout(), None, "not armed before the first state");
        n.handle_state(1000 * MS, state(1, 1000 * MS));
        assert_eq!(n.poll_timeout(), Some(1250 * MS));
        assert!(n.handle_timeout(1250 * MS).is_none());
        let (zero, silent) = n.handle_timeout(1251 * MS).expect("fires");
        assert_eq!((zero.u_ref, zero.w_ref, zero.state_seq), (0.0, 0.0, 1));
        assert_eq!(silent, 251 * MS);
        assert!(n.handle_timeout(2000 * MS).is_none(), "once per outage");
        let a = n.handle_state(2000 * MS, state(11, 2000 * MS)).unwrap();
        assert_eq!(a.notes.resumed, Some((1000 * MS, 9)));
        assert_eq!(n.take_counts().lost, 9, "the outage's states are counted once");
    }

    #[test]
    fn teleop_takes_over_while_it_keeps_coming_and_ends_in_a_stop() {
        let mut n = node();
        let ms = 1_000_000;
        n.handle_state(0, state(1, 0));
        let t = |u: f64| TeleopCommand { timestamp_ns: 0, seq: 1, u, w: 0.1 };
        n.handle_teleop(50 * ms, t(0.2));
        let a = n.handle_state(100 * ms, state(2, 100 * ms)).unwrap();
        assert_eq!((a.command.u_ref, a.command.w_ref, a.notes.teleop), (0.2, 0.1, Some(true)));
        assert_eq!(a.telemetry.flags, shared_types::messages::TELEMETRY_TELEOP);
        let st = n.mission_status(100 * ms);
        assert_eq!(st.state, shared_types::mission::MissionState::Cancelled as u32);
        assert!(st.reason.as_str().contains("teleoperation"), "{:?}", st.reason);
        // clamped to the limits the controller knows; a NaN is refused, the last one stays
        n.handle_teleop(150 * ms, t(99.0));
        n.handle_teleop(160 * ms, t(f64::NAN));
        let a = n.handle_state(200 * ms, state(3, 200 * ms)).unwrap();
        assert_eq!(a.command.u_ref, Limits::default().u_max);
        assert!(a.notes.teleop.is_none(), "still in force");
        assert_eq!(n.teleop_refused, 1);
        // the stream stops: past the timeout a stop, then the law (idle: the mission was cancelled)
        let a = n.handle_state(800 * ms, state(4, 800 * ms)).unwrap();
        assert_eq!((a.command.u_ref, a.command.w_ref, a.notes.teleop), (0.0, 0.0, Some(false)));
        let a = n.handle_state(900 * ms, state(5, 900 * ms)).unwrap();
        assert_eq!(a.telemetry.flags & shared_types::messages::TELEMETRY_IDLE, shared_types::messages::TELEMETRY_IDLE);
        assert_eq!((a.command.u_ref, a.command.w_ref), (0.0, 0.0));
    }

    #[test]
    fn a_restarted_robot_side_is_noted() {
        let mut n = node();
        n.handle_state(0, state(50, 0));
        let a = n.handle_state(MS, state(1, MS)).unwrap();
        assert_eq!(a.notes.restarted_from, Some(50));
    }
}
