//! A recording's channels as ROS 2 messages (`export --mcap FILE --ros2`): CDR with `ros2msg`
//! schemas under MCAP's `ros2` profile, so that `ros2 bag`, rosbags and Foxglove's ROS panels
//! read them. The topics are the ROS 2 gateway's, in the robot's namespace:
//!
//! | topic | type | from |
//! |---|---|---|
//! | `/<ns>/odom` | `nav_msgs/msg/Odometry` | each state |
//! | `/tf` | `tf2_msgs/msg/TFMessage` (`odom -> base_link`) | each state |
//! | `/<ns>/cmd_vel_out` | `geometry_msgs/msg/TwistStamped` | each command |
//! | `/<ns>/reference` | `geometry_msgs/msg/PoseStamped` (h_d in `odom`) | each controller step |
//! | `/<ns>/diagnostics` | `diagnostic_msgs/msg/DiagnosticArray` (the link, theta^) | each diagnostics record |
//! | `/<ns>/ranges` | `sensor_msgs/msg/PointCloud2` (the sonar's echoes in `base_link`) | each ranges record |
//! | `/tf_static` | `tf2_msgs/msg/TFMessage` (`base_link -> sonar_<i>`) | each disc, when first read |

use ros2_msgs::msgs::{
    level, DiagnosticArray, DiagnosticStatus, Header, KeyValue, Point, Pose, PoseStamped, Quaternion, TfMessage,
    Transform, TransformStamped, Vector3,
};
use ros2_msgs::odometry::{self, Frames, TimeMap, Uncertainty};
use shared_types::Telemetry;

use crate::record::Record;

/// The channels: topic, ROS 2 type.
pub fn channels(ns: &str) -> Vec<(String, &'static str)> {
    vec![
        (format!("/{ns}/odom"), "nav_msgs/msg/Odometry"),
        ("/tf".to_string(), "tf2_msgs/msg/TFMessage"),
        (format!("/{ns}/cmd_vel_out"), "geometry_msgs/msg/TwistStamped"),
        (format!("/{ns}/reference"), "geometry_msgs/msg/PoseStamped"),
        (format!("/{ns}/diagnostics"), "diagnostic_msgs/msg/DiagnosticArray"),
        (format!("/{ns}/ranges"), "sensor_msgs/msg/PointCloud2"),
        ("/tf_static".to_string(), "tf2_msgs/msg/TFMessage"),
    ]
}

/// Turns records into CDR samples of [`channels`] (by index), stamped on the Unix clock.
pub struct Ros2Converter {
    time: TimeMap,
    frames: Frames,
    unc: Uncertainty,
    robot: String,
    telemetry: Option<Telemetry>,
    /// Discs whose static transform is out (a bit each).
    discs_out: u32,
}

impl Ros2Converter {
    /// For `robot`, stamping with `time`.
    pub fn new(robot: &str, time: TimeMap) -> Self {
        Ros2Converter {
            time,
            frames: Frames::new(""),
            unc: Uncertainty::default(),
            robot: robot.into(),
            telemetry: None,
            discs_out: 0,
        }
    }

    /// The samples of one record: (channel index, publish time [Unix ns], CDR bytes).
    pub fn convert(&mut self, r: &Record, out: &mut Vec<(usize, u64, Vec<u8>)>) -> Result<(), String> {
        let unix = |t: &TimeMap, ns: u64| t.unix_ns_u64(ns);
        match r {
            Record::State { msg, .. } => {
                let t = unix(&self.time, msg.timestamp_ns);
                out.push((
                    0,
                    t,
                    ros2_msgs::cdr::encode(&odometry::odometry(msg, &self.time, &self.frames, &self.unc))?,
                ));
                let tf = TfMessage { transforms: vec![odometry::transform(msg, &self.time, &self.frames)] };
                out.push((1, t, ros2_msgs::cdr::encode(&tf)?));
            }
            Record::Command { msg, .. } => {
                let t = unix(&self.time, msg.timestamp_ns);
                out.push((2, t, ros2_msgs::cdr::encode(&odometry::command(msg, &self.time, &self.frames))?));
            }
            Record::Telemetry { msg, .. } => {
                let p = PoseStamped {
                    header: Header { stamp: self.time.stamp(msg.timestamp_ns), frame_id: self.frames.odom.clone() },
                    pose: Pose {
                        position: Point { x: msg.h_d[0], y: msg.h_d[1], z: 0.0 },
                        orientation: Quaternion::default(),
                    },
                };
                out.push((3, unix(&self.time, msg.timestamp_ns), ros2_msgs::cdr::encode(&p)?));
                self.telemetry = Some(*msg);
            }
            Record::Diagnostics { msg: d, .. } => {
                let kv = |k: &str, v: String| KeyValue { key: k.into(), value: v };
                let mut status = vec![DiagnosticStatus {
                    level: if d.link_state == 4 || d.packets == 0 { level::OK } else { level::WARN },
                    name: format!("{}: robot link", self.robot),
                    message: String::new(),
                    hardware_id: self.robot.clone(),
                    values: vec![
                        kv("link_state", d.link_state.to_string()),
                        kv("battery_v", format!("{:.2}", d.battery_v)),
                        kv("packets", d.packets.to_string()),
                        kv("link_losses", d.link_losses.to_string()),
                        kv("stale_commands", d.stale_commands.to_string()),
                        kv("stall_bumpers", format!("{:#06x}", d.stall_bumpers)),
                        kv("guard_limited", d.guard_limited.to_string()),
                        kv("guard_stopped", d.guard_stopped.to_string()),
                        kv("guard_bumper", d.guard_bumper.to_string()),
                        kv("guard_unknown", d.guard_unknown.to_string()),
                    ],
                }];
                if let Some(t) = &self.telemetry {
                    let mut values: Vec<KeyValue> = (0..6)
                        .map(|i| kv(&format!("theta_hat_{}", i + 1), format!("{:.6e}", t.theta_hat[i])))
                        .collect();
                    values.push(kv("saturated_steps", t.saturated_steps.to_string()));
                    values.push(kv("dist_error_m", format!("{:.4}", t.dist_error)));
                    status.push(DiagnosticStatus {
                        level: level::OK,
                        name: format!("{}: control loop", self.robot),
                        message: String::new(),
                        hardware_id: self.robot.clone(),
                        values,
                    });
                }
                let a = DiagnosticArray {
                    header: Header { stamp: self.time.stamp(d.timestamp_ns), frame_id: String::new() },
                    status,
                };
                out.push((4, unix(&self.time, d.timestamp_ns), ros2_msgs::cdr::encode(&a)?));
            }
            Record::Ranges { msg: r, .. } => {
                let t = unix(&self.time, r.timestamp_ns);
                out.push((5, t, ros2_msgs::cdr::encode(&ros2_msgs::ranges::cloud(r, &self.time, &self.frames))?));
                let out_before = self.discs_out;
                let fresh: Vec<_> =
                    r.used().iter().filter(|e| e.disc < 32 && out_before & (1 << e.disc) == 0).collect();
                for e in &fresh {
                    self.discs_out |= 1 << e.disc;
                }
                let new: Vec<TransformStamped> = fresh
                    .iter()
                    .map(|e| TransformStamped {
                        header: Header {
                            stamp: self.time.stamp(r.timestamp_ns),
                            frame_id: self.frames.base_link.clone(),
                        },
                        child_frame_id: ros2_msgs::ranges::disc_frame(&self.frames, e.disc as usize),
                        transform: Transform {
                            translation: Vector3 { x: e.x_m, y: e.y_m, z: 0.0 },
                            rotation: Quaternion::from_yaw(e.th_rad),
                        },
                    })
                    .collect();
                if !new.is_empty() {
                    out.push((6, t, ros2_msgs::cdr::encode(&TfMessage { transforms: new })?));
                }
            }
            Record::Header(_) | Record::Clock { .. } | Record::Snapshot { .. } => {}
        }
        Ok(())
    }
}
