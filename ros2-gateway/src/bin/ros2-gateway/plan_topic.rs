//! The `plan` topic: a `nav_msgs/Path` from ROS 2 as a mission (`ros2_gateway::plan`), sent
//! as a new mission or, for a path that starts at the robot, an update of the one in force.

use std::time::Duration;

use ros2_gateway::health::Health;
use ros2_gateway::msgs::Path;
use ros2_gateway::odometry::Frames;
use ros2_gateway::plan;
use runtime::bus::MissionClient;
use shared_types::mission::MissionRequest;
use tracing::{info, warn};

/// How paths become missions.
pub struct PathCtx<'a> {
    pub frames: &'a Frames,
    pub a: f64,
    pub thin: &'a plan::Thinning,
    pub replan_max_offset_m: f64,
    pub tf: &'a ros2_gateway::tf::TfBuffer,
    pub tf_max_age_ns: i128,
}

/// A path from ROS 2 as a mission: refused here (with the reason) or sent to the controller,
/// whose answer is logged and counted.
pub fn take_path(
    p: &Path,
    ctx: &PathCtx,
    axle: Option<[f64; 3]>,
    client: &MissionClient,
    request_id: u64,
    health: &mut Health,
    robot: &str,
) {
    let mut refuse = |why: String| {
        warn!(robot, reason = %why, "path refused");
        health.counts.paths_refused += 1;
        health.last_refusal = why;
    };
    let Some(axle) = axle else {
        return refuse("no state from the robot yet: a path is anchored where the robot is".into());
    };
    // a path in another frame (map): into odom through the transform at its stamp
    let in_odom;
    let p = if p.header.frame_id.trim_start_matches('/') == ctx.frames.odom || p.header.frame_id.is_empty() {
        p
    } else {
        match ros2_gateway::tf::path_into(p, &ctx.frames.odom, ctx.tf, ctx.tf_max_age_ns) {
            Ok((q, _)) => {
                in_odom = q;
                &in_odom
            }
            Err(e) => return refuse(e.to_string()),
        }
    };
    let spec = match plan::mission(p, ctx.frames, axle, ctx.a, ctx.thin, "ros2 plan") {
        Ok(s) => s,
        Err(e) => return refuse(e.to_string()),
    };
    if let Err(e) = spec.validate() {
        return refuse(e.to_string());
    }
    let req = match MissionRequest::send(request_id, &spec) {
        Ok(mut r) => {
            r.op = plan::op_for(p, axle, ctx.replan_max_offset_m);
            r
        }
        Err(e) => return refuse(e.to_string()),
    };
    match client.request(&req, Duration::from_millis(500)) {
        Ok(Some(reply)) if reply.accepted != 0 => {
            let n = spec.path.as_ref().map_or(0, |w| w.waypoints.len());
            info!(
                robot,
                mission = reply.mission_id,
                poses = p.poses.len(),
                waypoints = n,
                reply = reply.reason.as_str(),
                "path taken as a mission"
            );
            health.counts.paths_accepted += 1;
            health.last_refusal.clear();
        }
        Ok(Some(reply)) => refuse(format!("the controller refused it: {}", reply.reason.as_str())),
        Ok(None) => refuse("the controller did not answer within 500 ms".into()),
        Err(e) => refuse(format!("the mission service: {e}")),
    }
}
