//! The ROS 2 gateway: one robot's iceoryx2 streams as ROS 2 topics over DDS (RTPS), so that a
//! stock ROS 2 system on the LAN sees the robot, and paths and teleoperation from ROS 2 where a
//! flag allows them. The process is `ros2-gateway` (src/bin); this library is its sans-IO part:
//!
//! - the ROS 2 message types and the odometry conversions: the `ros2-msgs` crate (shared with
//!   the MCAP export);
//! - [`health`]: `diagnostic_msgs/DiagnosticArray` and the mission status;
//! - [`plan`]: a `nav_msgs/Path` as a waypoint mission;
//! - [`follow_path`]: Nav2's `follow_path` action: its types, the goals' lifecycle, the result
//!   codes for a mission's end, the distance left along the path;
//! - [`teleop`]: `cmd_vel` as teleoperation, with the gateway's own timeout;
//! - [`tf`]: a short planar tf buffer, to take a path planned in `map` into `odom`;
//!
//! The gateway is a bystander: it only subscribes to the robot's streams (their publishers
//! discard what a slow subscriber does not take), so the control loop's timing and commands are
//! the same with it, without it, and when it is killed.

pub mod follow_path;
pub mod health;
pub mod plan;
pub mod qos;
pub mod teleop;
pub mod tf;

pub use ros2_msgs::{msgs, odometry};
