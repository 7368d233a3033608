//! ROS 2 messages without a ROS installation, for the ROS 2 gateway and the MCAP export:
//!
//! - [`msgs`]: `builtin_interfaces`, `std_msgs/Header`, `geometry_msgs`, `nav_msgs`, `tf2_msgs`,
//!   `diagnostic_msgs` as serde types, field for field;
//! - [`odometry`]: a robot's states and commands as `nav_msgs/Odometry`, `tf` and
//!   `geometry_msgs/TwistStamped` (REP 103 units, REP 105 frames), stamped on the Unix clock;
//! - [`cdr`]: their CDR encoding as rmw writes it (the 4-byte encapsulation header, little
//!   endian), for MCAP's `cdr` message encoding;
//! - [`schemas`]: their `ros2msg` schemas (the `.msg` text with its dependencies), for MCAP's
//!   `ros2msg` schema encoding.

pub mod cdr;
pub mod msgs;
pub mod odometry;
pub mod ranges;
pub mod schemas;

/// A ROS name for a robot id (its namespace): ROS 2 allows letters, digits and `_`, not a
/// leading digit; anything else becomes `_` (`pioneer-0` -> `pioneer_0`).
pub fn ros_name(robot: &str) -> String {
    let mut s: String = robot.chars().map(|c| if c.is_ascii_alphanumeric() || c == '_' { c } else { '_' }).collect();
    if s.is_empty() || s.starts_with(|c: char| c.is_ascii_digit()) {
        s.insert(0, '_');
    }
    s
}

#[cfg(test)]
mod tests {
    #[test]
    fn robot_ids_become_ros_names() {
        assert_eq!(super::ros_name("pioneer-0"), "pioneer_0");
        assert_eq!(super::ros_name("7up"), "_7up");
    }
}
