//! Nav2's `follow_path` action (`nav2_msgs/action/FollowPath`), as Nav2's controller server
//! serves it, without the DDS: the goal, result and feedback types field for field, the goals'
//! lifecycle (`action_msgs/GoalStatus`), the result codes for a mission's end, and the distance
//! left along the path. The process (`bin/ros2-gateway/action.rs`) does the I/O.
//!
//! The types are Jazzy's (and Kilted's): the goal has `progress_checker_id`, the result
//! `error_msg`. Humble's goal and result lack those two fields: a Humble client's goal does not
//! decode here (counted as malformed) and it cannot read our result.
//!
//! The lifecycle follows Nav2's controller server (`nav2_util::SimpleActionServer`):
//! - every goal is accepted at once, and one that cannot be followed (an empty or bad path,
//!   a frame with no transform, a path the controller refuses) is aborted at once with its
//!   `error_code` and `error_msg` in the result: a rejected goal would have no result, and
//!   Nav2's BT reads the code from the result;
//! - a new goal preempts the one executing, which is aborted (with `NONE`, as Nav2 does) once
//!   the new one is taken;
//! - goals superseded within one poll (a flood) are rejected, counted, never sent to the robot;
//! - cancel answers at once (`CANCELING`), the goal is `CANCELED` when the robot has come to
//!   rest; a mission ended from elsewhere (the `mission` CLI) aborts the goal.

use std::collections::VecDeque;

use ros2_client::action::{GoalId, GoalInfo, GoalStatusEnum};
use ros2_client::action_msgs::{GoalStatus, GoalStatusArray};
use ros2_client::builtin_interfaces::Time as RosTime;
use ros2_client::Message;
use serde::{Deserialize, Serialize};
use shared_types::mission::{MissionState, MissionStatus};

use crate::msgs::Path;

/// `FollowPath_Result` error codes (Jazzy).
pub mod code {
    /// Success.
    pub const NONE: u16 = 0;
    /// Anything else.
    pub const UNKNOWN: u16 = 100;
    /// The goal names a controller this server does not have.
    pub const INVALID_CONTROLLER: u16 = 101;
    /// The path's frame has no transform to the odometry frame.
    pub const TF_ERROR: u16 = 102;
    /// The path cannot be followed.
    pub const INVALID_PATH: u16 = 103;
    /// The goal was not reached in time.
    pub const PATIENCE_EXCEEDED: u16 = 104;
    /// The robot did not move (blocked, stalled).
    pub const FAILED_TO_MAKE_PROGRESS: u16 = 105;
    /// No command could be computed or applied (the tracking diverged, the link was lost).
    pub const NO_VALID_CONTROL: u16 = 106;
    /// The controller took too long.
    pub const CONTROLLER_TIMED_OUT: u16 = 107;
}

/// `std_msgs/Empty` (rosidl gives it one byte).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Empty {
    /// rosidl's placeholder member.
    pub structure_needs_at_least_one_member: u8,
}

/// `FollowPath_Goal`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    /// The path to follow.
    pub path: Path,
    /// The controller plugin (empty or any name: this server has one).
    pub controller_id: String,
    /// The goal checker (the mission's goal tolerances are used).
    pub goal_checker_id: String,
    /// The progress checker (the mission's stall and blocked timeouts are used).
    pub progress_checker_id: String,
}
impl Message for Goal {}

/// `FollowPath_Result`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ActionResult {
    /// Empty.
    pub result: Empty,
    /// One of [`code`].
    pub error_code: u16,
    /// Why, for a failure.
    pub error_msg: String,
}
impl Message for ActionResult {}

/// `FollowPath_Feedback`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Feedback {
    /// Distance left along the path [m].
    pub distance_to_goal: f32,
    /// The robot's speed [m/s].
    pub speed: f32,
}
impl Message for Feedback {}

/// `action_msgs/CancelGoal_Request` with its field readable (ros2-client's keeps it private;
/// it is decoded through serde from that one, [`CancelRequest::from_ros`]).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CancelRequest {
    /// Which goals: a zero id means every goal, a non-zero stamp every goal accepted at or
    /// before it as well.
    pub goal_info: GoalInfo,
}

impl CancelRequest {
    /// The request's fields, read through its serde form.
    pub fn from_ros<T: Serialize>(r: &T) -> Option<CancelRequest> {
        serde_json::to_value(r).ok().and_then(|v| serde_json::from_value(v).ok())
    }
}

/// What the action server counted (in the gateway's diagnostics).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ActionCounts {
    /// Goals that became missions.
    pub goals_taken: u64,
    /// Goals accepted and aborted at once (an invalid path, a frame without a transform, a
    /// refusal of the controller).
    pub goals_invalid: u64,
    /// Goals rejected because a newer one came in the same poll (a flood).
    pub goals_superseded: u64,
    /// Requests that did not decode (goal, cancel, result): dropped, unanswerable.
    pub malformed: u64,
    /// Cancel requests answered.
    pub cancels: u64,
    /// Responses that could not be sent.
    pub send_errors: u64,
    /// Goals in another frame re-anchored after that frame moved against `odom` (a
    /// localisation's correction), without a stop.
    pub reanchors: u64,
}

/// The result code and message for a mission that ended in `state` with `reason`, the goal not
/// having been cancelled by its client. The reasons are the mission executor's
/// (`controller::mission::executor`).
pub fn outcome(state: MissionState, reason: &str) -> (GoalStatusEnum, u16, String) {
    let r = reason.to_string();
    match state {
        MissionState::Succeeded => (GoalStatusEnum::Succeeded, code::NONE, String::new()),
        MissionState::Cancelled if reason.starts_with("preempted by mission") => {
            (GoalStatusEnum::Aborted, code::UNKNOWN, format!("replaced from the mission interface: {r}"))
        }
        MissionState::Cancelled => {
            (GoalStatusEnum::Aborted, code::UNKNOWN, format!("cancelled from the mission interface: {r}"))
        }
        _ => {
            let c = if reason.starts_with("blocked for") || reason.starts_with("the robot stalled") {
                code::FAILED_TO_MAKE_PROGRESS
            } else if reason.starts_with("ended ") {
                code::PATIENCE_EXCEEDED
            } else if reason.starts_with("cannot start from where the robot is") {
                code::INVALID_PATH
            } else if reason.starts_with("tracking error")
                || reason.starts_with("link lost")
                || reason.starts_with("the robot side restarted")
            {
                code::NO_VALID_CONTROL
            } else {
                code::UNKNOWN
            };
            (GoalStatusEnum::Aborted, c, r)
        }
    }
}

/// The distance left along a path from where the robot is: to the nearest pose at or after the
/// last one reached (so a path that comes back near itself is not cut short), then along the
/// poses to the end.
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    pts: Vec<[f64; 2]>,
    /// Length from pose i to the end.
    rest: Vec<f64>,
    at: usize,
}

/// How many poses ahead of the last one reached the nearest is looked for.
const LOOK_AHEAD: usize = 200;

impl Progress {
    /// For the path through `pts` (in the odometry frame).
    pub fn new(pts: Vec<[f64; 2]>) -> Progress {
        let mut rest = vec![0.0; pts.len()];
        for i in (0..pts.len().saturating_sub(1)).rev() {
            rest[i] = rest[i + 1] + (pts[i + 1][0] - pts[i][0]).hypot(pts[i + 1][1] - pts[i][1]);
        }
        Progress { pts, rest, at: 0 }
    }

    /// The index of the pose the robot was last nearest.
    pub fn reached(&self) -> usize {
        self.at
    }

    /// The distance left with the robot's axle at `p` [m].
    pub fn distance_to_goal(&mut self, p: [f64; 2]) -> f64 {
        if self.pts.is_empty() {
            return 0.0;
        }
        let d = |q: [f64; 2]| (q[0] - p[0]).hypot(q[1] - p[1]);
        let end = (self.at + LOOK_AHEAD).min(self.pts.len() - 1);
        let mut best = (d(self.pts[self.at]), self.at);
        for i in self.at + 1..=end {
            let di = d(self.pts[i]);
            if di < best.0 {
                best = (di, i);
            }
        }
        self.at = best.1;
        best.0 + self.rest[best.1]
    }
}

/// The goal being followed.
#[derive(Debug)]
pub struct Active {
    /// Its id and the time it was accepted.
    pub info: GoalInfo,
    /// The mission it became.
    pub mission_id: u64,
    /// `Executing`, or `Canceling` after a cancel.
    pub status: GoalStatusEnum,
    /// The distance left.
    pub progress: Progress,
    /// The mission has been seen in force (a newer one in the status then means ours ended).
    pub seen: bool,
}

#[derive(Debug)]
struct Done {
    info: GoalInfo,
    status: GoalStatusEnum,
    result: ActionResult,
}

/// Goals that ended and are kept for their result requests and the status array (rcl keeps
/// them 15 min; a client asks for the result right after the goal was accepted).
pub const KEPT: usize = 32;

/// The goals, the pending result requests (`R`: the request's id) and what changed.
#[derive(Debug)]
pub struct Goals<R> {
    /// The goal in force.
    pub active: Option<Active>,
    done: VecDeque<Done>,
    waiting: Vec<(R, GoalId)>,
    /// The status array changed since it was last taken.
    pub changed: bool,
}

impl<R> Default for Goals<R> {
    fn default() -> Self {
        Goals { active: None, done: VecDeque::new(), waiting: Vec::new(), changed: false }
    }
}

impl<R> Goals<R> {
    /// A goal taken: it becomes the active one (the one before is aborted, preempted).
    pub fn start(&mut self, info: GoalInfo, mission_id: u64, progress: Progress) {
        if let Some(a) = self.active.take() {
            let msg = format!("preempted by goal {:?}", info.goal_id);
            self.push_done(a.info, GoalStatusEnum::Aborted, code::NONE, msg);
        }
        self.active = Some(Active { info, mission_id, status: GoalStatusEnum::Executing, progress, seen: false });
        self.changed = true;
    }

    /// A goal accepted and ended at once (it could not be followed).
    pub fn abort_now(&mut self, info: GoalInfo, error_code: u16, msg: String) {
        self.push_done(info, GoalStatusEnum::Aborted, error_code, msg);
    }

    /// The mission status came: the active goal ends with its mission.
    pub fn on_mission(&mut self, m: &MissionStatus) {
        let Some(a) = &mut self.active else { return };
        let state = MissionState::from_code(m.state);
        if m.mission_id == a.mission_id {
            a.seen = true;
            if !state.is_terminal() {
                return;
            }
            let a = self.active.take().expect("active");
            let (status, c, msg) = if a.status == GoalStatusEnum::Canceling && state == MissionState::Cancelled {
                (GoalStatusEnum::Canceled, code::NONE, String::new())
            } else {
                outcome(state, m.reason.as_str())
            };
            self.push_done(a.info, status, c, msg);
        } else if m.mission_id > a.mission_id && (a.seen || state != MissionState::Idle) {
            // a newer mission is in force: ours ended (its own status was overwritten between
            // two polls), replaced from elsewhere
            let a = self.active.take().expect("active");
            let msg = format!("replaced from the mission interface by mission {}", m.mission_id);
            self.push_done(a.info, GoalStatusEnum::Aborted, code::UNKNOWN, msg);
        }
    }

    /// A cancel request: which goals begin canceling (the active one, when it matches); the
    /// return code as `action_msgs/CancelGoal` defines it (0 none, 2 unknown goal id, 3 goal
    /// terminated).
    pub fn cancel(&mut self, req: &GoalInfo) -> (i8, Vec<GoalInfo>) {
        let all = req.goal_id == GoalId::ZERO;
        let by_stamp = req.stamp.to_nanos() != 0;
        if let Some(a) = &mut self.active {
            let hit =
                all || a.info.goal_id == req.goal_id || (by_stamp && a.info.stamp.to_nanos() <= req.stamp.to_nanos());
            if hit {
                if a.status == GoalStatusEnum::Executing {
                    a.status = GoalStatusEnum::Canceling;
                    self.changed = true;
                }
                return (0, vec![a.info.clone()]);
            }
        }
        if all || by_stamp {
            // nothing to cancel is not an error for "all"; rcl answers ERROR_NONE with no goals
            return (0, vec![]);
        }
        if self.done.iter().any(|d| d.info.goal_id == req.goal_id) {
            (3, vec![])
        } else {
            (2, vec![])
        }
    }

    /// A result request: answered now (the goal ended, or is unknown: `STATUS_UNKNOWN`) or
    /// held until the goal ends.
    pub fn result_request(&mut self, req: R, id: GoalId) -> Option<(R, GoalStatusEnum, ActionResult)> {
        if self.active.as_ref().is_some_and(|a| a.info.goal_id == id) {
            self.waiting.push((req, id));
            return None;
        }
        match self.done.iter().find(|d| d.info.goal_id == id) {
            Some(d) => Some((req, d.status, d.result.clone())),
            None => Some((req, GoalStatusEnum::Unknown, ActionResult::default())),
        }
    }

    /// The held result requests whose goal has ended, with their answers.
    pub fn ready_results(&mut self) -> Vec<(R, GoalStatusEnum, ActionResult)> {
        let mut out = Vec::new();
        let mut i = 0;
        while i < self.waiting.len() {
            let id = self.waiting[i].1;
            if self.active.as_ref().is_some_and(|a| a.info.goal_id == id) {
                i += 1;
                continue;
            }
            let (req, _) = self.waiting.swap_remove(i);
            match self.done.iter().find(|d| d.info.goal_id == id) {
                Some(d) => out.push((req, d.status, d.result.clone())),
                None => out.push((req, GoalStatusEnum::Unknown, ActionResult::default())),
            }
        }
        out
    }

    /// Result requests held (a client that asks for many goals' results is bounded by
    /// [`KEPT`] goals: a request for a goal no longer kept is answered at once).
    pub fn waiting(&self) -> usize {
        self.waiting.len()
    }

    /// The status array: the active goal and the ended ones kept.
    pub fn status_array(&self) -> GoalStatusArray {
        let mut status_list: Vec<GoalStatus> =
            self.done.iter().map(|d| GoalStatus { goal_info: d.info.clone(), status: d.status }).collect();
        if let Some(a) = &self.active {
            status_list.push(GoalStatus { goal_info: a.info.clone(), status: a.status });
        }
        GoalStatusArray { status_list }
    }

    /// How the goal `id` ended, if it did and is kept.
    pub fn ended(&self, id: &GoalId) -> Option<(GoalStatusEnum, &ActionResult)> {
        self.done.iter().find(|d| d.info.goal_id == *id).map(|d| (d.status, &d.result))
    }

    fn push_done(&mut self, info: GoalInfo, status: GoalStatusEnum, error_code: u16, error_msg: String) {
        if self.done.len() >= KEPT {
            self.done.pop_front();
        }
        self.done.push_back(Done {
            info,
            status,
            result: ActionResult { result: Empty::default(), error_code, error_msg },
        });
        self.changed = true;
    }
}

/// A stamp on the Unix clock (`builtin_interfaces/Time`).
pub fn ros_time(unix_ns: i128) -> RosTime {
    let t = crate::msgs::Time::from_unix_ns(unix_ns);
    RosTime::new(t.sec, t.nanosec)
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::mission::Text;

    fn info(k: u8, stamp_s: i32) -> GoalInfo {
        let mut b = [0u8; 16];
        b[15] = k;
        GoalInfo { goal_id: GoalId { uuid: uuid_from(b) }, stamp: RosTime::new(stamp_s, 0) }
    }

    fn uuid_from(b: [u8; 16]) -> uuid::Uuid {
        uuid::Uuid::from_bytes(b)
    }

    fn status(mission_id: u64, state: MissionState, reason: &str) -> MissionStatus {
        MissionStatus { mission_id, state: state as u32, reason: Text::new(reason), ..MissionStatus::default() }
    }

    #[test]
    fn the_distance_left_follows_the_robot_along_the_path() {
        let pts: Vec<[f64; 2]> = (0..=20).map(|i| [i as f64 * 0.1, 0.0]).collect();
        let mut p = Progress::new(pts);
        assert!((p.distance_to_goal([0.0, 0.0]) - 2.0).abs() < 1e-12);
        assert!((p.distance_to_goal([0.5, 0.1]) - (1.5 + 0.1)).abs() < 1e-9);
        // it does not go back to the start when the robot comes near it again
        assert!(p.distance_to_goal([0.0, 0.0]) > 1.5);
        assert!(p.distance_to_goal([2.0, 0.0]) < 1e-12);
    }

    #[test]
    fn a_goal_ends_with_its_mission_and_its_held_result_request_is_answered() {
        let mut g: Goals<u32> = Goals::default();
        g.start(info(1, 10), 7, Progress::new(vec![[0.0, 0.0], [1.0, 0.0]]));
        assert!(g.result_request(100, info(1, 10).goal_id).is_none(), "held while it runs");
        g.on_mission(&status(7, MissionState::Active, ""));
        assert!(g.ready_results().is_empty());
        g.on_mission(&status(7, MissionState::Succeeded, ""));
        let r = g.ready_results();
        assert_eq!(r.len(), 1);
        assert_eq!((r[0].0, r[0].1, r[0].2.error_code), (100, GoalStatusEnum::Succeeded, code::NONE));
        // asked again later: answered at once from the kept goals
        let again = g.result_request(101, info(1, 10).goal_id).unwrap();
        assert_eq!(again.1, GoalStatusEnum::Succeeded);
        // an unknown goal: STATUS_UNKNOWN
        assert_eq!(g.result_request(102, info(9, 0).goal_id).unwrap().1, GoalStatusEnum::Unknown);
    }

    #[test]
    fn a_new_goal_preempts_and_a_cancel_is_canceled_when_the_mission_is() {
        let mut g: Goals<u32> = Goals::default();
        g.start(info(1, 10), 7, Progress::new(vec![]));
        g.start(info(2, 11), 8, Progress::new(vec![]));
        assert_eq!(g.ended(&info(1, 10).goal_id).unwrap().0, GoalStatusEnum::Aborted);
        // cancel: an unknown id, a terminated one, then ours
        assert_eq!(g.cancel(&info(5, 0)).0, 2);
        assert_eq!(g.cancel(&info(1, 0)).0, 3);
        let (rc, goals) = g.cancel(&info(2, 0));
        assert_eq!((rc, goals.len()), (0, 1));
        assert_eq!(g.active.as_ref().unwrap().status, GoalStatusEnum::Canceling);
        g.on_mission(&status(8, MissionState::Cancelled, "cancelled"));
        let (st, r) = g.ended(&info(2, 11).goal_id).unwrap();
        assert_eq!((st, r.error_code), (GoalStatusEnum::Canceled, code::NONE));
    }

    #[test]
    fn a_mission_ended_elsewhere_aborts_the_goal_with_the_code_for_its_reason() {
        let mut g: Goals<u32> = Goals::default();
        g.start(info(1, 10), 7, Progress::new(vec![]));
        g.on_mission(&status(7, MissionState::Cancelled, "cancelled by the operator"));
        let (st, r) = g.ended(&info(1, 10).goal_id).unwrap();
        assert_eq!((st, r.error_code), (GoalStatusEnum::Aborted, code::UNKNOWN));
        assert!(r.error_msg.contains("mission interface"), "{}", r.error_msg);
        // a newer mission in force after ours was seen: ours was replaced
        g.start(info(2, 11), 8, Progress::new(vec![]));
        g.on_mission(&status(8, MissionState::Active, ""));
        g.on_mission(&status(9, MissionState::Active, ""));
        assert_eq!(g.ended(&info(2, 11).goal_id).unwrap().0, GoalStatusEnum::Aborted);
        for (reason, c) in [
            ("blocked for 10.0 s by the collision guard: wall", code::FAILED_TO_MAKE_PROGRESS),
            ("the robot stalled: commanded 0.30 m/s, not moving for 2.0 s", code::FAILED_TO_MAKE_PROGRESS),
            (
                "ended 0.100 m and 0.000 rad from the goal after 5.0 s (tolerances 0.02 m, 0.05 rad)",
                code::PATIENCE_EXCEEDED,
            ),
            ("tracking error 0.80 m above 0.5 m for 2.0 s", code::NO_VALID_CONTROL),
            ("link lost: no state from the robot for 1.0 s", code::NO_VALID_CONTROL),
            ("cannot start from where the robot is: too far", code::INVALID_PATH),
        ] {
            assert_eq!(outcome(MissionState::Failed, reason).1, c, "{reason}");
        }
    }

    #[test]
    fn a_cancel_request_is_read_through_serde() {
        let req = CancelRequest { goal_info: info(3, 4) };
        let back = CancelRequest::from_ros(&req).unwrap();
        assert_eq!(back.goal_info.goal_id, req.goal_info.goal_id);
        assert_eq!(back.goal_info.stamp.to_nanos(), 4_000_000_000);
    }

    #[test]
    fn at_most_kept_goals_are_kept() {
        let mut g: Goals<u32> = Goals::default();
        for k in 0..(KEPT as u8 + 5) {
            g.abort_now(info(k, 1), code::INVALID_PATH, "empty".into());
        }
        assert_eq!(g.status_array().status_list.len(), KEPT);
        assert!(g.ended(&info(0, 1).goal_id).is_none());
    }
}
