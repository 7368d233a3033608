//! The robot's streams as ROS 2 messages (REP 103 units, REP 105 frames): a [`RobotState`] as
//! `nav_msgs/Odometry` of `base_link` in `odom` and the `odom -> base_link` transform, a
//! [`VelocityCommand`] as the `geometry_msgs/TwistStamped` the controller sent. Stamps are the
//! monotonic measurement times mapped once, at start, onto the Unix clock ([`TimeMap`]).

use shared_types::{RobotState, VelocityCommand};

use crate::msgs::{
    Covariance, Header, Odometry, Point, Pose, PoseWithCovariance, Quaternion, Time, Transform, TransformStamped,
    Twist, TwistStamped, TwistWithCovariance, Vector3,
};

/// The frame ids: REP 105's `odom` and `base_link`, with a prefix (`<prefix>/odom`) when
/// several robots share one tf tree.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frames {
    /// The odometry frame.
    pub odom: String,
    /// The robot's body frame (origin at the wheel-axle centre, point B of the paper's Fig. 1).
    pub base_link: String,
}

impl Frames {
    /// `odom` / `base_link`, or `<prefix>/odom` / `<prefix>/base_link`.
    pub fn new(prefix: &str) -> Frames {
        let p = prefix.trim_matches('/');
        if p.is_empty() {
            Frames { odom: "odom".into(), base_link: "base_link".into() }
        } else {
            Frames { odom: format!("{p}/odom"), base_link: format!("{p}/base_link") }
        }
    }
}

/// The monotonic clock mapped onto the Unix clock, once (so that stamps never jump when the
/// wall clock is stepped: the mapping is kept for the gateway's life).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeMap {
    offset_ns: i128,
}

impl TimeMap {
    /// The mapping that takes `mono_now_ns` to `unix_now_ns`.
    pub fn new(unix_now_ns: i128, mono_now_ns: u64) -> TimeMap {
        TimeMap { offset_ns: unix_now_ns - mono_now_ns as i128 }
    }

    /// The mapping read off the clocks now, `mono_now_ns` being CLOCK_MONOTONIC's reading.
    pub fn now(mono_now_ns: u64) -> TimeMap {
        let unix = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as i128)
            .unwrap_or(0);
        TimeMap::new(unix, mono_now_ns)
    }

    /// A monotonic time [ns] on the Unix clock [ns].
    pub fn unix_ns(&self, mono_ns: u64) -> i128 {
        mono_ns as i128 + self.offset_ns
    }

    /// [`TimeMap::unix_ns`] as a `u64` (clamped at the epoch), as MCAP's times are.
    pub fn unix_ns_u64(&self, mono_ns: u64) -> u64 {
        self.unix_ns(mono_ns).clamp(0, u64::MAX as i128) as u64
    }

    /// A monotonic time [ns] as a ROS stamp.
    pub fn stamp(&self, mono_ns: u64) -> Time {
        Time::from_unix_ns(self.unix_ns(mono_ns))
    }
}

/// What is known about the odometry, as the covariances' diagonals (x, y, z, roll, pitch, yaw).
/// The robot moves in the plane and cannot slide sideways: z, roll, pitch and the lateral
/// velocity are known to be zero (a tiny variance), the rest as configured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Uncertainty {
    /// Variance of x and y [m^2].
    pub position_var: f64,
    /// Variance of the heading [rad^2].
    pub heading_var: f64,
    /// Variance of the forward velocity u [(m/s)^2].
    pub speed_var: f64,
    /// Variance of the turn rate w [(rad/s)^2].
    pub turn_rate_var: f64,
}

/// The variance of what the planar, non-holonomic motion pins down.
pub const KNOWN_VAR: f64 = 1e-9;

impl Default for Uncertainty {
    /// Dead reckoning over a few metres (1 cm, 0.03 rad) and wheel-encoder velocities
    /// (1 cm/s, 0.02 rad/s).
    fn default() -> Self {
        Uncertainty { position_var: 1e-4, heading_var: 9e-4, speed_var: 1e-4, turn_rate_var: 4e-4 }
    }
}

impl Uncertainty {
    fn pose(&self) -> Covariance {
        let (p, k) = (self.position_var, KNOWN_VAR);
        Covariance::diagonal([p, p, k, k, k, self.heading_var])
    }

    fn twist(&self) -> Covariance {
        let k = KNOWN_VAR;
        Covariance::diagonal([self.speed_var, k, k, k, k, self.turn_rate_var])
    }
}

/// The state as `nav_msgs/Odometry`: the pose of `base_link` in `odom`, the twist in
/// `base_link` (u along x, w about z).
pub fn odometry(s: &RobotState, time: &TimeMap, frames: &Frames, unc: &Uncertainty) -> Odometry {
    Odometry {
        header: Header { stamp: time.stamp(s.timestamp_ns), frame_id: frames.odom.clone() },
        child_frame_id: frames.base_link.clone(),
        pose: PoseWithCovariance {
            pose: Pose { position: Point { x: s.x, y: s.y, z: 0.0 }, orientation: Quaternion::from_yaw(s.psi) },
            covariance: unc.pose(),
        },
        twist: TwistWithCovariance { twist: twist(s.u, s.w), covariance: unc.twist() },
    }
}

/// The state as the `odom -> base_link` transform.
pub fn transform(s: &RobotState, time: &TimeMap, frames: &Frames) -> TransformStamped {
    TransformStamped {
        header: Header { stamp: time.stamp(s.timestamp_ns), frame_id: frames.odom.clone() },
        child_frame_id: frames.base_link.clone(),
        transform: Transform { translation: Vector3 { x: s.x, y: s.y, z: 0.0 }, rotation: Quaternion::from_yaw(s.psi) },
    }
}

/// The command as `geometry_msgs/TwistStamped` in `base_link`, stamped when it was computed.
pub fn command(c: &VelocityCommand, time: &TimeMap, frames: &Frames) -> TwistStamped {
    TwistStamped {
        header: Header { stamp: time.stamp(c.timestamp_ns), frame_id: frames.base_link.clone() },
        twist: twist(c.u_ref, c.w_ref),
    }
}

fn twist(u: f64, w: f64) -> Twist {
    Twist { linear: Vector3 { x: u, y: 0.0, z: 0.0 }, angular: Vector3 { x: 0.0, y: 0.0, z: w } }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_take_a_prefix() {
        assert_eq!(Frames::new("").odom, "odom");
        assert_eq!(Frames::new("r2/").base_link, "r2/base_link");
    }

    #[test]
    fn odometry_is_rep_103() {
        let s = RobotState {
            timestamp_ns: 2_000_000_000,
            x: 1.0,
            y: -2.0,
            psi: 1.0,
            u: 0.3,
            w: -0.2,
            ..Default::default()
        };
        let time = TimeMap::new(1_700_000_000_000_000_000, 1_000_000_000);
        let o = odometry(&s, &time, &Frames::new(""), &Uncertainty::default());
        assert_eq!(o.header.stamp, Time { sec: 1_700_000_001, nanosec: 0 });
        assert_eq!((o.header.frame_id.as_str(), o.child_frame_id.as_str()), ("odom", "base_link"));
        assert_eq!(o.pose.pose.position, Point { x: 1.0, y: -2.0, z: 0.0 });
        assert!((o.pose.pose.orientation.yaw().unwrap() - 1.0).abs() < 1e-12);
        assert_eq!((o.twist.twist.linear.x, o.twist.twist.angular.z), (0.3, -0.2));
        // lateral velocity is known (non-holonomic), heading is not exactly
        assert_eq!(o.twist.covariance.0[7], KNOWN_VAR);
        assert_eq!(o.pose.covariance.0[35], Uncertainty::default().heading_var);
    }
}
