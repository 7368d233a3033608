//! A `nav_msgs/Path` (as Nav2's planners emit it) turned into a waypoint mission for the mission
//! interface, or refused with the reason.
//!
//! A planner's path is dense (a pose every grid cell, ~5 cm) and starts where the robot is. The
//! mission interface turns corners in place and times every straight rest-to-rest
//! (`controller::mission::path`), so each pose kept is a stop: the path is first simplified
//! (Ramer-Douglas-Peucker within `tolerance_m`), then poses closer than `min_spacing_m` to the
//! one before are dropped, and so are leading poses within `min_spacing_m` of the robot's axle
//! (a planner's first pose is the robot itself: going back to it would turn the robot around).
//! The last pose is always kept, with its heading as the goal's heading.
//!
//! A planner plans for `base_link` (the axle centre); the mission steers the point of interest
//! h, a ahead of it. Each waypoint is therefore moved by a along the straight that arrives at
//! it: h reaches it as the axle reaches the planner's pose, the robot turns in place there
//! about its axle, and at the end the axle stands on the goal, turned to the goal's heading.
//!
//! A path that starts near the robot (a replanned one) is sent as an update of the mission in
//! force, which continues the motion along it without a stop ([`op_for`]).
//!
//! Refused: an empty path, more than [`MAX_POSES`] poses, a frame other than the odometry
//! frame (there is no map here: `map` would need a localisation this robot does not run), a
//! pose whose frame differs from the path's, any number that is not finite or beyond 10 km, an
//! orientation that is not a unit quaternion, and a path that simplifies to nothing (all of it
//! within `min_spacing_m` of the robot).

use shared_types::mission::{op, MissionFrame, MissionSpec, PathSpec};

use crate::msgs::Path;
use crate::odometry::Frames;

/// Poses a path may have (a planner's path over 100 m at 5 cm is 2000).
pub const MAX_POSES: usize = 20_000;

/// How a path is thinned into waypoints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thinning {
    /// Largest distance of a dropped pose from the simplified polyline [m].
    pub tolerance_m: f64,
    /// Smallest distance between kept waypoints [m].
    pub min_spacing_m: f64,
}

impl Default for Thinning {
    fn default() -> Self {
        Thinning { tolerance_m: 0.05, min_spacing_m: 0.3 }
    }
}

/// Why a path was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// No poses.
    #[error("the path has no poses")]
    Empty,
    /// Too many poses.
    #[error("the path has {0} poses; at most {MAX_POSES} are taken")]
    TooMany(usize),
    /// Not in the odometry frame.
    #[error("the path is in frame {got:?}; only {expected:?} (the odometry frame) is taken")]
    Frame {
        /// The frame it is in.
        got: String,
        /// The frame that is taken.
        expected: String,
    },
    /// A pose in another frame than the path.
    #[error("pose {index} is in frame {got:?}, the path in {path:?}")]
    PoseFrame {
        /// Which pose.
        index: usize,
        /// Its frame.
        got: String,
        /// The path's.
        path: String,
    },
    /// A value that is not finite or out of range.
    #[error("pose {index}: {what} is not a finite number within 10 km")]
    NotFinite {
        /// Which pose.
        index: usize,
        /// Which field.
        what: &'static str,
    },
    /// An orientation that is not a rotation.
    #[error("pose {0}: the orientation is not a unit quaternion")]
    Orientation(usize),
    /// Nothing left to drive to.
    #[error("every pose is within {0} m of the robot: nothing to drive to")]
    NothingToDo(f64),
}

/// The mission for `path`, the robot's axle being at `axle` = (x, y, psi) in the odometry frame
/// and its point of interest `a` ahead, named `name` (the controller still validates it
/// against its limits and radius).
pub fn mission(
    path: &Path,
    frames: &Frames,
    axle: [f64; 3],
    a: f64,
    thin: &Thinning,
    name: &str,
) -> Result<MissionSpec, PlanError> {
    let h = [axle[0], axle[1]];
    if path.poses.is_empty() {
        return Err(PlanError::Empty);
    }
    if path.poses.len() > MAX_POSES {
        return Err(PlanError::TooMany(path.poses.len()));
    }
    // an empty frame id means "the path's frame", as tf does; an empty path frame is not one
    let frame = path.header.frame_id.trim_start_matches('/');
    if frame != frames.odom {
        return Err(PlanError::Frame { got: path.header.frame_id.clone(), expected: frames.odom.clone() });
    }
    let mut pts = Vec::with_capacity(path.poses.len());
    for (i, p) in path.poses.iter().enumerate() {
        let f = p.header.frame_id.trim_start_matches('/');
        if !f.is_empty() && f != frame {
            return Err(PlanError::PoseFrame { index: i, got: p.header.frame_id.clone(), path: frame.into() });
        }
        let ok = |v: f64| v.is_finite() && v.abs() <= 1e4;
        if !ok(p.pose.position.x) {
            return Err(PlanError::NotFinite { index: i, what: "position.x" });
        }
        if !ok(p.pose.position.y) {
            return Err(PlanError::NotFinite { index: i, what: "position.y" });
        }
        let yaw = p.pose.orientation.yaw().ok_or(PlanError::Orientation(i))?;
        pts.push([p.pose.position.x, p.pose.position.y, yaw]);
    }
    let goal = *pts.last().expect("not empty");
    let simplified = simplify(&pts, thin.tolerance_m);
    let d = |a: [f64; 3], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
    let mut kept: Vec<[f64; 3]> = Vec::new();
    for p in simplified {
        let last = kept.last().map_or(h, |k| [k[0], k[1]]);
        if d(p, last) >= thin.min_spacing_m {
            kept.push(p);
        }
    }
    // the goal always (it replaces a kept pose too close to it)
    if kept.last().is_some_and(|k| d(goal, [k[0], k[1]]) < thin.min_spacing_m) {
        kept.pop();
    }
    if d(goal, h) < thin.min_spacing_m && kept.is_empty() {
        return Err(PlanError::NothingToDo(thin.min_spacing_m));
    }
    kept.push(goal);
    let n = kept.len();
    let mut from = h;
    let mut waypoints = Vec::with_capacity(n);
    for (i, p) in kept.into_iter().enumerate() {
        // h is a ahead of the axle along the straight that arrives here
        let (dx, dy) = (p[0] - from[0], p[1] - from[1]);
        let len = dx.hypot(dy);
        let (ux, uy) = if len > 1e-9 { (dx / len, dy / len) } else { (axle[2].cos(), axle[2].sin()) };
        let (x, y) = (p[0] + a * ux, p[1] + a * uy);
        waypoints.push(if i + 1 == n { vec![x, y, p[2]] } else { vec![x, y] });
        from = [p[0], p[1]];
    }
    Ok(MissionSpec {
        name: name.chars().take(31).collect(),
        frame: MissionFrame::Absolute,
        path: Some(PathSpec { waypoints }),
        ..MissionSpec::default()
    })
}

/// How a path is sent: as an update of the mission in force ([`op::UPDATE`]: the controller
/// continues the motion along it where it can, and sends it as a new mission where not) when
/// its first pose is within `max_offset_m` of the axle (a planner's replanned path starts at
/// the robot), else as a new mission ([`op::SEND`]: the robot comes to rest first).
pub fn op_for(path: &Path, axle: [f64; 3], max_offset_m: f64) -> u32 {
    match path.poses.first() {
        Some(p) if (p.pose.position.x - axle[0]).hypot(p.pose.position.y - axle[1]) <= max_offset_m => op::UPDATE,
        _ => op::SEND,
    }
}

/// Ramer-Douglas-Peucker: the poses that keep the polyline within `tol` of every pose (first
/// and last always), iteratively (no recursion depth to fear on a 20,000-pose path).
fn simplify(pts: &[[f64; 3]], tol: f64) -> Vec<[f64; 3]> {
    let n = pts.len();
    if n <= 2 {
        return pts.to_vec();
    }
    let mut keep = vec![false; n];
    keep[0] = true;
    keep[n - 1] = true;
    let mut stack = vec![(0usize, n - 1)];
    while let Some((a, b)) = stack.pop() {
        let (pa, pb) = (pts[a], pts[b]);
        let (dx, dy) = (pb[0] - pa[0], pb[1] - pa[1]);
        let len = dx.hypot(dy);
        let mut worst = (0.0, a);
        for (i, p) in pts.iter().enumerate().take(b).skip(a + 1) {
            let dist = if len > 0.0 {
                ((p[0] - pa[0]) * dy - (p[1] - pa[1]) * dx).abs() / len
            } else {
                (p[0] - pa[0]).hypot(p[1] - pa[1])
            };
            if dist > worst.0 {
                worst = (dist, i);
            }
        }
        if worst.0 > tol {
            keep[worst.1] = true;
            stack.push((a, worst.1));
            stack.push((worst.1, b));
        }
    }
    pts.iter().zip(keep).filter(|(_, k)| *k).map(|(p, _)| *p).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::{Header, Point, Pose, PoseStamped, Quaternion};

    fn path(frame: &str, pts: &[(f64, f64)]) -> Path {
        Path {
            header: Header { frame_id: frame.into(), ..Default::default() },
            poses: pts
                .iter()
                .map(|&(x, y)| PoseStamped {
                    header: Header { frame_id: frame.into(), ..Default::default() },
                    pose: Pose { position: Point { x, y, z: 0.0 }, orientation: Quaternion::from_yaw(0.5) },
                })
                .collect(),
        }
    }

    /// A planner's L: 5 cm steps along x to (2, 0), then along y to (2, 1.5).
    fn planner_l() -> Vec<(f64, f64)> {
        let mut v: Vec<(f64, f64)> = (0..=40).map(|i| (i as f64 * 0.05, 0.0)).collect();
        v.extend((1..=30).map(|i| (2.0, i as f64 * 0.05)));
        v
    }

    #[test]
    fn a_dense_l_becomes_its_corner_and_its_goal() {
        let a = 0.2;
        let m =
            mission(&path("odom", &planner_l()), &Frames::new(""), [0.0, 0.0, 0.0], a, &Thinning::default(), "nav2")
                .unwrap();
        assert_eq!(m.frame, MissionFrame::Absolute);
        let w = m.path.unwrap().waypoints;
        assert_eq!(w.len(), 2, "{w:?}");
        // h a ahead of each of the planner's poses, along the straight that arrives there
        assert_eq!(w[0], vec![2.0 + a, 0.0]);
        assert_eq!(&w[1][..2], &[2.0, 1.5 + a]);
        assert!((w[1][2] - 0.5).abs() < 1e-12, "the goal's heading");
    }

    #[test]
    fn what_is_refused_is_named() {
        let f = Frames::new("");
        let t = Thinning::default();
        let h = [0.0, 0.0, 0.0];
        assert_eq!(mission(&path("odom", &[]), &f, h, 0.2, &t, ""), Err(PlanError::Empty));
        assert!(matches!(mission(&path("map", &[(1.0, 0.0)]), &f, h, 0.2, &t, ""), Err(PlanError::Frame { .. })));
        let mut p = path("odom", &[(1.0, 0.0), (2.0, 0.0)]);
        p.poses[1].pose.position.y = f64::NAN;
        assert_eq!(mission(&p, &f, h, 0.2, &t, ""), Err(PlanError::NotFinite { index: 1, what: "position.y" }));
        let mut p = path("odom", &[(1.0, 0.0), (2.0, 0.0)]);
        p.poses[0].pose.orientation.w = 7.0;
        assert_eq!(mission(&p, &f, h, 0.2, &t, ""), Err(PlanError::Orientation(0)));
        let mut p = path("odom", &[(1.0, 0.0), (2.0, 0.0)]);
        p.poses[1].header.frame_id = "base_link".into();
        assert!(matches!(mission(&p, &f, h, 0.2, &t, ""), Err(PlanError::PoseFrame { index: 1, .. })));
        assert_eq!(mission(&path("odom", &[(0.1, 0.0)]), &f, h, 0.2, &t, ""), Err(PlanError::NothingToDo(0.3)));
        let big = path("odom", &vec![(1.0, 1.0); MAX_POSES + 1]);
        assert_eq!(mission(&big, &f, h, 0.2, &t, ""), Err(PlanError::TooMany(MAX_POSES + 1)));
        // a prefixed robot takes its own odom frame only
        assert!(mission(&path("r1/odom", &[(1.0, 0.0)]), &Frames::new("r1"), h, 0.2, &t, "").is_ok());
        assert!(mission(&path("odom", &[(1.0, 0.0)]), &Frames::new("r1"), h, 0.2, &t, "").is_err());
    }

    #[test]
    fn every_kept_mission_validates() {
        let m = mission(&path("odom", &planner_l()), &Frames::new(""), [0.0, 0.0, 0.0], 0.2, &Thinning::default(), "x")
            .unwrap();
        m.validate().unwrap();
    }
}
