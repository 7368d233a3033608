//! The missions of one controller: the one in force, the queue behind it, the requests that
//! change them, and the lifecycle (ROS 2 action words where they fit):
//!
//! ```text
//! queued --> active <--> paused          (pause: the time rate ramps to 0, the robot comes
//!              |            |             to rest along its limits; resume: it ramps back)
//!              +--> succeeded            (the reference ended and h is within the tolerance)
//!              +--> cancelled            (cancel or preemption: ramps to rest first)
//!              +--> failed               (error too large for too long, stalled, link lost,
//!              |                          the robot side restarted: the robot is stopped)
//!              +--> blocked --> active   (the collision guard limits or stops the robot: the
//!                      |                  time ramps to 0 as on pause; clear for
//!                      |                  `blocked_clear_s`: it ramps back)
//!                      +--> failed       (blocked for `blocked_fail_s`, with the reason)
//! ```
//!
//! The scenario's `[trajectory]` is the default mission at start: session-timed, in the
//! odometry frame, restarted with each new session of the robot side, and never failed,
//! exactly as the controller always followed it (it can be paused, cancelled, preempted). A runtime mission starts where the robot is when it becomes
//! active. With no mission the controller commands zero: the robot holds still.
//!
//! Sans-IO and bounded: requests arrive as values, the queue has a fixed capacity, a mission's
//! reference is built (and allocates) only when it is accepted or becomes active.

mod blocked;
mod record;
mod requests;

use blocked::Blocked;

use std::collections::VecDeque;

use shared_types::config::{Limits, MissionConfig, OnNewSession};
use shared_types::mission::{
    op, MissionKind, MissionRecord, MissionReply, MissionRequest, MissionSpec, MissionState, MissionStatus, Text,
    MISSION_BYTES,
};

use crate::mission::reference::{MissionReference, Start};
use crate::mission::timing::TimeMap;
use crate::{RefPoint, Reference, Trajectory, Vec2};

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// The scenario's mission's id.
pub const SCENARIO_ID: u64 = 1;

/// A mission accepted into the queue.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct Pending {
    id: u64,
    spec: MissionSpec,
    bytes: Vec<u8>,
}

/// The mission in force.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct Current {
    id: u64,
    spec: MissionSpec,
    bytes: Vec<u8>,
    kind: MissionKind,
    scenario: bool,
    reference: MissionReference,
    time: TimeMap,
    start: Start,
    state: MissionState,
    /// Coming to rest to end as this (cancelled, preempted), with the reason.
    stopping: Option<(MissionState, String)>,
    err_now: f64,
    err_sum: f64,
    err_n: u64,
    high_since: Option<f64>,
    stall_since: Option<f64>,
    end_since: Option<f64>,
    /// Distance and heading from the goal once the reference has ended (NaN before).
    goal: (f64, f64),
    /// Blocked by the collision guard: since when, the way clear since when, and why.
    #[serde(default)]
    blocked: Option<Blocked>,
    /// New paths taken without a stop.
    #[serde(default)]
    updates: u32,
}

impl Current {
    /// A mission coming into force in `state`, from `time` at `start`, its error counters at
    /// zero; `spec` a runtime mission's (its kind) or none for the scenario's.
    fn new(
        id: u64,
        spec: Option<(MissionSpec, Vec<u8>)>,
        reference: MissionReference,
        time: TimeMap,
        start: Start,
        state: MissionState,
    ) -> Current {
        let scenario = spec.is_none();
        let (spec, bytes) =
            spec.unwrap_or_else(|| (MissionSpec { name: "scenario".into(), ..Default::default() }, vec![]));
        let kind = if scenario { MissionKind::Trajectory } else { spec.kind() };
        Current {
            id,
            spec,
            bytes,
            kind,
            scenario,
            reference,
            time,
            start,
            state,
            stopping: None,
            err_now: 0.0,
            err_sum: 0.0,
            err_n: 0,
            high_since: None,
            stall_since: None,
            end_since: None,
            goal: (f64::NAN, f64::NAN),
            blocked: None,
            updates: 0,
        }
    }
}

/// How the last mission ended, for the status once none is in force.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct Ended {
    id: u64,
    state: u32,
    kind: u32,
    name: Text,
    reason: Text,
    mean: f64,
    /// The distance error at the end [m].
    last: f64,
    /// Distance and heading from the goal at the end.
    goal: (f64, f64),
}

/// The reference of the mission in force at the session time the tracking law asks for.
#[derive(Debug, Clone, Copy)]
pub struct MissionView<'a> {
    reference: &'a MissionReference,
    time: TimeMap,
}

impl Reference for MissionView<'_> {
    fn sample(&self, t: f64) -> RefPoint {
        let tau = self.time.at(t);
        let r = self.reference.sample(tau.tau);
        if tau.s == 1.0 && tau.s_dot == 0.0 {
            return r;
        }
        RefPoint { pos: r.pos, vel: r.vel * tau.s, acc: r.acc * (tau.s * tau.s) + r.vel * tau.s_dot }
    }
}

/// The missions of one controller.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Missions {
    cfg: MissionConfig,
    limits: Limits,
    a: f64,
    current: Option<Current>,
    queue: VecDeque<Pending>,
    next_id: u64,
    ended: Ended,
    last_t: f64,
    last_start: Option<Start>,
    restart: bool,
    record_due: bool,
    /// Consumed at the first state; a snapshot is taken after it.
    #[serde(skip)]
    restore: Option<Box<MissionRecord>>,
    scenario_trajectory: Option<Trajectory>,
    seen_state: bool,
    anchored: Option<f64>,
    /// Where the scenario starts the robot: h and psi.
    expected_start: Option<(Vec2, f64)>,
}

impl Default for Ended {
    fn default() -> Self {
        Ended {
            id: 0,
            state: 0,
            kind: 0,
            name: Text::default(),
            reason: Text::default(),
            mean: f64::NAN,
            last: f64::NAN,
            goal: (f64::NAN, f64::NAN),
        }
    }
}

fn reply(request_id: u64, mission_id: u64, accepted: bool, state: MissionState, reason: &str) -> MissionReply {
    MissionReply { request_id, mission_id, accepted: accepted as u32, state: state as u32, reason: Text::new(reason) }
}

impl Missions {
    /// With the scenario's trajectory as the default mission, or none (`--idle`).
    pub fn new(cfg: MissionConfig, limits: Limits, a: f64, scenario: Option<Trajectory>) -> Self {
        let scenario_trajectory = scenario.clone();
        let current = scenario.map(|tr| {
            let start = Start { axle: Vec2::zeros(), psi: 0.0, a, frame: crate::session::Frame::IDENTITY };
            let (reference, time) = (MissionReference::scenario(tr), TimeMap::running_from(0.0));
            Current::new(SCENARIO_ID, None, reference, time, start, MissionState::Active)
        });
        Self {
            cfg,
            limits,
            a,
            current,
            queue: VecDeque::with_capacity(cfg.queue_max as usize),
            next_id: SCENARIO_ID + 1,
            ended: Ended::default(),
            last_t: 0.0,
            last_start: None,
            restart: false,
            record_due: false,
            restore: None,
            scenario_trajectory,
            seen_state: false,
            anchored: None,
            expected_start: None,
        }
    }

    /// Where the scenario starts the robot (its h and heading): a robot found elsewhere at a
    /// session's first state gets the default mission anchored where it is.
    pub fn expect_start(&mut self, h: Vec2, psi: f64) {
        self.expected_start = Some((h, psi));
    }

    /// How far the robot was from the scenario's start when its trajectory was anchored where
    /// the robot is, at this session's first state (once).
    pub fn take_anchored(&mut self) -> Option<f64> {
        self.anchored.take()
    }

    /// Drops the default mission (before the first step): the controller starts idle.
    pub fn clear_default(&mut self) {
        if self.current.as_ref().is_some_and(|c| c.scenario) {
            self.current = None;
        }
    }

    /// Whether the tracking law must start over (a mission began after none was in force).
    pub fn take_restart(&mut self) -> bool {
        std::mem::take(&mut self.restart)
    }

    /// Before the step at session time `t` with the robot at `start`: restores a kept mission,
    /// applies a new session's policy, starts the next mission when none is in force.
    pub fn begin(&mut self, t: f64, start: Start, session_start_ns: u64, new_session: bool) {
        self.last_t = t;
        self.last_start = Some(start);
        if let Some(rec) = self.restore.take() {
            if rec.session_start_ns == session_start_ns {
                self.take_record_up(&rec);
            }
        }
        let first_of_session = new_session || !self.seen_state;
        self.seen_state = true;
        if first_of_session {
            self.anchored = None;
            let away = self.expected_start.map(|(h, _)| (start.h() - h).norm());
            if let (Some(c), Some(away)) = (self.current.as_mut().filter(|c| c.scenario), away) {
                // a robot far from where the scenario starts it (left there by an earlier
                // session): the trajectory starts where the robot is, not metres away
                c.reference = MissionReference::scenario(self.scenario_trajectory.clone().expect("the scenario's"));
                if away > self.cfg.anchor_default_beyond_m {
                    c.reference.anchor_scenario(c.time.at(t).tau, start.h(), start.psi);
                    self.anchored = Some(away);
                }
            }
        }
        if new_session {
            let policy = self.cfg.on_new_session;
            match &mut self.current {
                // the scenario's mission is session-timed: it starts over, as it always did
                Some(c) if c.scenario => c.time = TimeMap::running_from(0.0),
                Some(c) if policy == OnNewSession::Reanchor => {
                    let here = c.reference.sample(c.time.at(t).tau).pos;
                    c.reference.shift(start.h() - here);
                    self.record_due = true;
                }
                Some(_) => self.end(MissionState::Failed, "the robot side restarted under the mission (a new session)"),
                None => {}
            }
        }
        if self.current.is_none() {
            self.activate(t, start);
        }
    }

    fn activate(&mut self, t: f64, start: Start) {
        let Some(p) = self.queue.pop_front() else { return };
        match MissionReference::build(&p.spec, &start, &self.limits, &self.cfg) {
            Ok(reference) => {
                let time = TimeMap::running_from(t);
                let spec = Some((p.spec, p.bytes));
                self.current = Some(Current::new(p.id, spec, reference, time, start, MissionState::Active));
                self.restart = true;
            }
            Err(why) => {
                let name = Text::new(&p.spec.name);
                let reason = Text::new(&format!("cannot start from where the robot is: {why}"));
                let (kind, state) = (p.spec.kind() as u32, MissionState::Failed as u32);
                self.ended = Ended { id: p.id, state, kind, name, reason, ..Ended::default() };
            }
        }
        self.record_due = true;
    }

    /// The reference to track now, or none (command zero).
    pub fn view(&self) -> Option<MissionView<'_>> {
        self.current.as_ref().map(|c| MissionView { reference: &c.reference, time: c.time })
    }

    /// Whether a runtime mission is in force (not the scenario's trajectory).
    pub fn runtime(&self) -> bool {
        self.current.as_ref().is_some_and(|c| !c.scenario)
    }

    /// Whether the command must be zero whatever the law says (no mission, or it failed).
    pub fn idle(&self) -> bool {
        self.current.is_none()
    }

    /// After the step at `t`: the distance error, the command sent, the velocities measured
    /// and the robot's pose (`axle`, `psi`, in the controller's frame) decide success, failure
    /// and the end of a stop.
    ///
    /// The goal is checked as Nav2's goal checkers do, once the reference has ended: a path's
    /// or goto's axle (base_link) within `goal_tolerance_m` of where the reference leaves it, and
    /// the heading within `heading_tolerance_rad` when the last waypoint has one; another
    /// mission's point of interest within `goal_tolerance_m` of the reference's end. Not reached
    /// within `settle_s`: failed, with what is left.
    pub fn observe(&mut self, t: f64, dist_error: f64, command: Vec2, measured: Vec2, axle: Vec2, psi: f64) {
        let cfg = &self.cfg;
        let Some(c) = &mut self.current else { return };
        c.err_now = dist_error;
        // a period whose reference or pose was not finite (its command was a stop, and the
        // controller warned of it) stays out of the mission's mean: it would make it NaN for good
        if dist_error.is_finite() {
            c.err_sum += dist_error;
            c.err_n += 1;
        }
        if let Some((state, reason)) = &c.stopping {
            if c.time.at_rest(t) {
                let (state, reason) = (*state, reason.clone());
                self.end(state, &reason);
            }
            return;
        }
        // the scenario's mission is followed as it always was: it does not fail
        if c.state != MissionState::Active || c.scenario {
            return;
        }
        let since = |s: &mut Option<f64>, on: bool| -> f64 {
            if on {
                t - *s.get_or_insert(t)
            } else {
                *s = None;
                0.0
            }
        };
        let high = since(&mut c.high_since, dist_error > cfg.fail_error_m);
        let stalled = command.x.abs() > 0.05 && measured.x.abs() < 5e-3 && measured.y.abs() < 0.02;
        let stall = since(&mut c.stall_since, stalled);
        let tau = c.time.at(t).tau;
        let over = c.reference.duration().is_some_and(|d| tau >= d);
        let settling = since(&mut c.end_since, over);
        if over {
            c.goal = match c.reference.goal() {
                Some((goal_axle, goal_psi, with_heading)) => {
                    let dpsi = if with_heading { wrap(psi - goal_psi).abs() } else { 0.0 };
                    ((axle - goal_axle).norm(), dpsi)
                }
                None => (dist_error, 0.0),
            };
        }
        let reached = c.goal.0 <= cfg.goal_tolerance_m && c.goal.1 <= cfg.heading_tolerance_rad;
        if high >= cfg.fail_after_s {
            let why = format!("tracking error {dist_error:.2} m above {} m for {high:.1} s", cfg.fail_error_m);
            self.end(MissionState::Failed, &why);
        } else if stall >= cfg.stall_after_s {
            let why = format!("the robot stalled: commanded {:.2} m/s, not moving for {stall:.1} s", command.x);
            self.end(MissionState::Failed, &why);
        } else if over && reached {
            self.end(MissionState::Succeeded, "");
        } else if over && settling >= cfg.settle_s {
            let why = format!(
                "ended {:.3} m and {:.3} rad from the goal after {settling:.1} s (tolerances {} m, {} rad)",
                c.goal.0, c.goal.1, cfg.goal_tolerance_m, cfg.heading_tolerance_rad
            );
            self.end(MissionState::Failed, &why);
        }
    }

    /// No state from the robot for `silent_s`: a runtime mission fails (link lost); the
    /// scenario's mission waits for the robot, as it always did.
    pub fn link_lost(&mut self, silent_s: f64) {
        if self.current.as_ref().is_some_and(|c| !c.scenario) {
            self.end(MissionState::Failed, &format!("link lost: no state from the robot for {silent_s:.1} s"));
        }
    }

    /// Teleoperation takes over: the mission in force ends at once, cancelled for `reason`,
    /// and the queue is dropped (the operator drives; a new mission is sent afterwards).
    pub fn preempt(&mut self, reason: &str) {
        self.queue.clear();
        if self.current.is_some() {
            self.end(MissionState::Cancelled, reason);
        }
    }

    fn end(&mut self, state: MissionState, reason: &str) {
        if let Some(c) = self.current.take() {
            let mean = c.err_sum / c.err_n.max(1) as f64;
            let (kind, name) = (c.kind as u32, Text::new(&c.spec.name));
            let reason = Text::new(reason);
            self.ended =
                Ended { id: c.id, state: state as u32, kind, name, reason, mean, last: c.err_now, goal: c.goal };
        }
        self.record_due = true;
    }

    /// The rate ramps' slope: the reference decelerates within the share of du_max.
    fn slope(&self, c: &Current) -> f64 {
        (self.cfg.accel_fraction * self.limits.du_max / c.reference.peak_speed()).clamp(0.05, 10.0)
    }

    /// The id, state and kind of the mission in force (or the last one).
    pub fn current(&self) -> (u64, MissionState) {
        self.current.as_ref().map_or((self.ended.id, MissionState::from_code(self.ended.state)), |c| (c.id, c.state))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::Frame;

    /// One non-finite distance error (a period whose reference or pose was not finite) leaves
    /// the mission's mean error over the finite ones, not NaN for the rest of the mission.
    #[test]
    fn a_non_finite_error_stays_out_of_the_missions_mean() {
        let eight = Trajectory::Eight { radius: 1.0, omega: 0.25, start: Vec2::zeros() };
        let mut m = Missions::new(MissionConfig::default(), Limits::default(), 0.2, Some(eight));
        let start = Start { axle: Vec2::new(-0.2, 0.0), psi: 0.0, a: 0.2, frame: Frame::IDENTITY };
        m.begin(0.0, start, 1, true);
        let (z, h) = (Vec2::zeros(), Vec2::new(-0.2, 0.0));
        for (k, e) in [0.01, 0.03, f64::NAN, 0.02].into_iter().enumerate() {
            m.observe(0.1 * k as f64, e, z, z, h, 0.0);
        }
        let mean = m.status(0).mean_dist_error_m;
        assert!((mean - 0.02).abs() < 1e-12, "mean {mean}");
    }
}
