//! The ROS 2 gateway against a peer this project did not write: Eclipse Cyclone DDS (PyPI
//! `cyclonedds`, the DDS under ROS 2's rmw_cyclonedds_cpp) with the ROS 2 types in IDL
//! (tests/interop/ros2_peer.py). The robot's real processes (`plant-sim run`, `controller run`)
//! and `ros2-gateway` run as binaries; the peer reads `rt/<robot>/odom`, `rt/tf`, ... and sends
//! a `nav_msgs/Path` on `rt/<robot>/plan` and a `geometry_msgs/Twist` on `rt/<robot>/cmd_vel`.
//!
//! Every test runs on its own DDS domain, so that the tests (and anything else on the host)
//! never see each other's topics. The modules: `peer` (the processes and the Cyclone DDS peer),
//! `topics` (what the gateway publishes), `paths` (paths in, across a veth pair too),
//! `bystander` (teleoperation, and the control loop untouched by the gateway or its death),
//! `follow_path` (Nav2's controller action, the peer playing the BT navigator).

mod bystander;
mod follow_path;
mod paths;
mod peer;
mod topics;
