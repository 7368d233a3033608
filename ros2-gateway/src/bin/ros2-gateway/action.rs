//! The `follow_path` action server on DDS (`<ns>/follow_path`, `nav2_msgs/action/FollowPath`):
//! the goal, cancel and result services and the feedback and status topics as rclcpp's action
//! server names and types them (`rq/<ns>/follow_path/_action/send_goalRequest`, ...), with
//! rcl's default QoS for each. A goal becomes a mission through the mission interface; the
//! lifecycle is `ros2_gateway::follow_path`'s.

use std::time::Duration;

use ros2_client::action::{
    ActionServerQosPolicies, GetResultResponse, GoalId, GoalInfo, GoalStatusEnum, SendGoalResponse,
};
use ros2_client::action_msgs::{CancelGoalResponse, CancelGoalResponseEnum};
use ros2_client::{ActionServer, ActionTypeName, Name, Node, ReadError, RmwRequestId, ServiceMapping};
use ros2_gateway::follow_path::{
    code, ros_time, ActionCounts, ActionResult, CancelRequest, Feedback, Goal, Goals, Progress,
};
use ros2_gateway::msgs::Path;
use ros2_gateway::odometry::{Frames, TimeMap};
use ros2_gateway::tf::{self, path_into, Tf2, TfBuffer};
use ros2_gateway::{plan, qos};
use runtime::bus::MissionClient;
use runtime::monitor::Every;
use shared_types::mission::{op, MissionRequest, MissionStatus};
use tracing::{info, warn};

/// Feedback is published at this period while a goal runs [ns] (10 Hz).
pub const FEEDBACK_PERIOD_NS: u64 = 100_000_000;

/// A goal that cannot be followed: its `FollowPath_Result` error code and message.
type Failure = (u16, String);

/// A goal taken: its mission, the path's points in `odom`, and for a path in another frame
/// that frame and the transform it was taken through.
type Taken = (u64, Vec<[f64; 2]>, Option<(String, Tf2)>);

/// The server and the goals.
pub struct FollowPath {
    server: ActionServer<Goal, ActionResult, Feedback>,
    goals: Goals<RmwRequestId>,
    feedback: Every,
    /// The counts.
    pub counts: ActionCounts,
    /// The last goal that could not be followed, and why.
    pub last_refusal: String,
    anchor: Option<Anchor>,
}

/// What a poll needs from the gateway's loop.
pub struct Robot<'a> {
    pub name: &'a str,
    pub frames: &'a Frames,
    pub time: &'a TimeMap,
    pub client: &'a MissionClient,
    /// The axle (x, y, psi) and speed |u| of the newest state.
    pub axle: Option<[f64; 3]>,
    pub speed: f64,
    pub a: f64,
    pub thin: &'a plan::Thinning,
    pub now_ns: u64,
    /// A path whose first pose is within this of the axle takes over from the motion [m].
    pub replan_max_offset_m: f64,
    /// The transforms of `/tf` and `/tf_static`, and how much older than a path's stamp the
    /// newest may be [ns].
    pub tf: &'a TfBuffer,
    pub tf_max_age_ns: i128,
}

/// A goal planned in another frame than `odom` (map): its path there and the transform it was
/// taken through; when that frame moves against `odom` (a localisation's correction), the rest
/// of the path is sent again through the new one, as an update that continues the motion.
struct Anchor {
    goal: GoalId,
    frame: String,
    path: Path,
    used: Tf2,
    checked_ns: u64,
}

/// How often the frame of a goal in another frame is looked at [ns].
const REANCHOR_CHECK_NS: u64 = 200_000_000;
/// A move of the frame below this is not sent (a localisation's jitter) [m], [rad].
const REANCHOR_MIN: (f64, f64) = (0.01, 0.005);

impl FollowPath {
    /// Serves `<ns_abs>/follow_path` with the request/reply `mapping`.
    pub fn new(node: &mut Node, ns_abs: &str, mapping: ServiceMapping, now_ns: u64) -> Result<FollowPath, String> {
        let name = Name::new(ns_abs, "follow_path").map_err(|e| format!("action {ns_abs}/follow_path: {e:?}"))?;
        let q = ActionServerQosPolicies {
            goal_service: qos::services(),
            result_service: qos::services(),
            cancel_service: qos::services(),
            feedback_publisher: qos::default(),
            status_publisher: qos::latched(),
        };
        let server = node
            .create_action_server(mapping, &name, &ActionTypeName::new("nav2_msgs", "FollowPath"), q)
            .map_err(|e| format!("serve the follow_path action: {e:?}"))?;
        Ok(FollowPath {
            server,
            goals: Goals::default(),
            feedback: Every::new(now_ns, FEEDBACK_PERIOD_NS),
            counts: ActionCounts::default(),
            last_refusal: String::new(),
            anchor: None,
        })
    }

    /// The mission status changed.
    pub fn on_mission(&mut self, m: &MissionStatus) {
        self.goals.on_mission(m);
    }

    /// Goals, cancels and result requests answered; feedback and the status array published.
    pub fn poll(&mut self, r: &Robot, request_id: &mut u64) {
        self.take_goals(r, request_id);
        self.take_cancels(r, request_id);
        loop {
            match self.server.receive_result_request() {
                Ok(Some((rid, req))) => {
                    if let Some(ans) = self.goals.result_request(rid, req.goal_id) {
                        self.send_result(ans);
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    self.malformed(r.name, "get_result", &e);
                    break;
                }
            }
        }
        for ans in self.goals.ready_results() {
            self.send_result(ans);
        }
        self.reanchor(r, request_id);
        if self.feedback.due(r.now_ns) {
            if let (Some(a), Some(axle)) = (&mut self.goals.active, r.axle) {
                let fb = Feedback {
                    distance_to_goal: a.progress.distance_to_goal([axle[0], axle[1]]) as f32,
                    speed: r.speed as f32,
                };
                if self.server.send_feedback(a.info.goal_id, fb).is_err() {
                    self.counts.send_errors += 1;
                }
            }
        }
        if self.goals.changed {
            self.goals.changed = false;
            if self.server.send_goal_statuses(self.goals.status_array()).is_err() {
                self.counts.send_errors += 1;
            }
        }
    }

    fn take_goals(&mut self, r: &Robot, request_id: &mut u64) {
        // the newest goal only: older ones waiting behind it are rejected (a flood never reaches
        // the robot)
        let mut newest: Option<(RmwRequestId, GoalId, Goal)> = None;
        loop {
            match self.server.receive_goal() {
                Ok(Some((rid, req))) => {
                    if let Some((old, _, _)) = newest.replace((rid, req.goal_id, req.goal)) {
                        self.counts.goals_superseded += 1;
                        let resp = SendGoalResponse { accepted: false, stamp: ros_time(r.time.unix_ns(r.now_ns)) };
                        if self.server.send_goal_response(old, resp).is_err() {
                            self.counts.send_errors += 1;
                        }
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    self.malformed(r.name, "send_goal", &e);
                    break;
                }
            }
        }
        let Some((rid, goal_id, goal)) = newest else { return };
        let info = GoalInfo { goal_id, stamp: ros_time(r.time.unix_ns(r.now_ns)) };
        match self.mission_for(&goal, r, request_id) {
            Ok((mission_id, pts, anchor)) => {
                self.anchor = anchor.map(|(frame, used)| Anchor {
                    goal: goal_id,
                    frame,
                    path: goal.path.clone(),
                    used,
                    checked_ns: r.now_ns,
                });
                info!(
                    robot = r.name, goal = ?goal_id, mission = mission_id, poses = goal.path.poses.len(),
                    controller_id = %goal.controller_id, "follow_path goal taken as a mission"
                );
                self.counts.goals_taken += 1;
                self.last_refusal.clear();
                self.goals.start(info.clone(), mission_id, Progress::new(pts));
            }
            Err((c, msg)) => {
                warn!(robot = r.name, goal = ?goal_id, error_code = c, reason = %msg, "follow_path goal aborted");
                self.counts.goals_invalid += 1;
                self.last_refusal = msg.clone();
                self.goals.abort_now(info.clone(), c, msg);
            }
        }
        let resp = SendGoalResponse { accepted: true, stamp: info.stamp };
        if self.server.send_goal_response(rid, resp).is_err() {
            self.counts.send_errors += 1;
        }
    }

    /// The goal's path as a mission sent to the controller: its id and the path's points, or
    /// the result code and why.
    fn mission_for(&self, goal: &Goal, r: &Robot, request_id: &mut u64) -> Result<Taken, Failure> {
        let frame = goal.path.header.frame_id.trim_start_matches('/');
        if frame.is_empty() || frame == r.frames.odom {
            let (id, pts) = self.send_path(&goal.path, r, request_id, None)?;
            return Ok((id, pts, None));
        }
        // planned in another frame (map): into odom through the transform at the path's stamp
        let (path, used) = path_into(&goal.path, &r.frames.odom, r.tf, r.tf_max_age_ns)
            .map_err(|e| (code::TF_ERROR, e.to_string()))?;
        let (id, pts) = self.send_path(&path, r, request_id, None)?;
        Ok((id, pts, Some((frame.to_string(), used))))
    }

    /// `path` (in `odom`) as a mission: a new one or an update (`op`: by where it starts, or
    /// forced); its id and the path's points.
    fn send_path(
        &self,
        path: &Path,
        r: &Robot,
        request_id: &mut u64,
        op: Option<u32>,
    ) -> Result<(u64, Vec<[f64; 2]>), Failure> {
        let axle = r.axle.ok_or((
            code::NO_VALID_CONTROL,
            "no state from the robot yet: a path is anchored where the robot is".into(),
        ))?;
        let spec = plan::mission(path, r.frames, axle, r.a, r.thin, "nav2 follow_path").map_err(|e| match e {
            plan::PlanError::Frame { got, expected } => (
                code::TF_ERROR,
                format!("no transform from {got:?} to {expected:?}: paths are taken in the odometry frame"),
            ),
            e => (code::INVALID_PATH, e.to_string()),
        })?;
        spec.validate().map_err(|e| (code::INVALID_PATH, e.to_string()))?;
        *request_id += 1;
        let mut req = MissionRequest::send(*request_id, &spec).map_err(|e| (code::INVALID_PATH, e.to_string()))?;
        req.op = op.unwrap_or_else(|| plan::op_for(path, axle, r.replan_max_offset_m));
        match r.client.request(&req, Duration::from_millis(500)) {
            Ok(Some(reply)) if reply.accepted != 0 => {
                info!(robot = r.name, mission = reply.mission_id, "{}", reply.reason.as_str());
                let pts = path.poses.iter().map(|p| [p.pose.position.x, p.pose.position.y]).collect();
                Ok((reply.mission_id, pts))
            }
            Ok(Some(reply)) => {
                Err((code::INVALID_PATH, format!("the controller refused it: {}", reply.reason.as_str())))
            }
            Ok(None) => Err((code::NO_VALID_CONTROL, "the controller did not answer within 500 ms".into())),
            Err(e) => Err((code::NO_VALID_CONTROL, format!("the mission service: {e}"))),
        }
    }

    /// The goal's frame moved against `odom` (a localisation corrected the odometry's drift):
    /// the rest of its path, from the pose the robot last passed, goes again through the new
    /// transform as an update, so the robot follows the path where it is in the map and the
    /// correction is absorbed along a path timed within the limits, without a jump or a stop.
    fn reanchor(&mut self, r: &Robot, request_id: &mut u64) {
        let Some(an) = &mut self.anchor else { return };
        let active =
            self.goals.active.as_ref().filter(|a| a.info.goal_id == an.goal && a.status == GoalStatusEnum::Executing);
        let Some(active) = active else {
            self.anchor = None;
            return;
        };
        if r.now_ns.saturating_sub(an.checked_ns) < REANCHOR_CHECK_NS {
            return;
        }
        an.checked_ns = r.now_ns;
        let Ok(now) = r.tf.lookup(&r.frames.odom, &an.frame, None, 0) else { return };
        let (d, yaw) = now.distance(&an.used);
        if d < REANCHOR_MIN.0 && yaw < REANCHOR_MIN.1 {
            return;
        }
        let from = active.progress.reached().min(an.path.poses.len().saturating_sub(1));
        let mut rest = an.path.clone();
        rest.poses.drain(..from);
        let moved = tf::moved(&rest, &r.frames.odom, &now);
        an.used = now;
        let (frame, goal) = (an.frame.clone(), an.goal);
        match self.send_path(&moved, r, request_id, Some(op::UPDATE)) {
            Ok((mission_id, pts)) => {
                info!(robot = r.name, goal = ?goal, frame = %frame, moved_m = d, turned_rad = yaw, "the goal's frame moved: the rest of its path re-anchored");
                self.counts.reanchors += 1;
                if let Some(a) = &mut self.goals.active {
                    if a.mission_id != mission_id {
                        (a.mission_id, a.seen) = (mission_id, false);
                    }
                    a.progress = Progress::new(pts);
                }
            }
            Err((c, why)) => {
                warn!(robot = r.name, error_code = c, reason = %why, "the goal's frame moved: could not re-anchor its path")
            }
        }
    }

    fn take_cancels(&mut self, r: &Robot, request_id: &mut u64) {
        loop {
            let (rid, req) = match self.server.receive_cancel_request() {
                Ok(Some(x)) => x,
                Ok(None) => break,
                Err(e) => {
                    self.malformed(r.name, "cancel_goal", &e);
                    break;
                }
            };
            let Some(req) = CancelRequest::from_ros(&req) else {
                self.counts.malformed += 1;
                continue;
            };
            let was_executing = self.goals.active.as_ref().map(|a| a.status);
            let (rc, goals_canceling) = self.goals.cancel(&req.goal_info);
            let now_canceling = self.goals.active.as_ref().map(|a| a.status);
            if was_executing != now_canceling {
                // the robot is brought to rest along the limits; the goal is CANCELED when it is
                *request_id += 1;
                match r.client.request(&MissionRequest::simple(*request_id, op::CANCEL), Duration::from_millis(500)) {
                    Ok(Some(_)) => info!(robot = r.name, "follow_path goal canceled: bringing the robot to rest"),
                    Ok(None) => {
                        warn!(robot = r.name, "follow_path cancel: the controller did not answer within 500 ms")
                    }
                    Err(e) => warn!(robot = r.name, error = %e, "follow_path cancel: the mission service"),
                }
            }
            self.counts.cancels += 1;
            let return_code = match rc {
                0 => CancelGoalResponseEnum::None,
                2 => CancelGoalResponseEnum::UnknownGoal,
                3 => CancelGoalResponseEnum::GoalTerminated,
                _ => CancelGoalResponseEnum::Rejected,
            };
            if self.server.send_cancel_response(rid, CancelGoalResponse { return_code, goals_canceling }).is_err() {
                self.counts.send_errors += 1;
            }
        }
    }

    fn send_result(&mut self, (rid, status, result): (RmwRequestId, GoalStatusEnum, ActionResult)) {
        let resp = GetResultResponse { status, result };
        if self.server.send_result(rid, resp).is_err() {
            self.counts.send_errors += 1;
        }
    }

    fn malformed(&mut self, robot: &str, what: &str, e: &ReadError) {
        self.counts.malformed += 1;
        if self.counts.malformed.is_power_of_two() {
            let e: String = format!("{e:?}").chars().take(200).collect();
            warn!(robot, count = self.counts.malformed, "a follow_path {what} request did not decode: {e}");
        }
    }
}
