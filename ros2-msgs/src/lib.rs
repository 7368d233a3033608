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
pub mod schemas;
