//! What the robot sensed, as ROS 2 sees a sonar ring: one `sensor_msgs/PointCloud2` per period
//! in `base_link` (each echo on its disc's axis: x, y, z and its range, float32), and the discs'
//! static transforms (`base_link` -> `sonar_<i>`, on `/tf_static`), so that RViz shows the ring
//! about the robot.

use shared_types::messages::RANGE_ECHO;
use shared_types::sonar::SonarLayout;
use shared_types::Ranges;

use crate::msgs::{point_field, Header, PointCloud2, PointField, Quaternion, Transform, TransformStamped, Vector3};
use crate::odometry::{Frames, TimeMap};

/// Bytes per point: x, y, z, range as float32.
pub const POINT_STEP: u32 = 16;

/// The period's echoes as a point cloud in `base_link`.
pub fn cloud(r: &Ranges, time: &TimeMap, frames: &Frames) -> PointCloud2 {
    let field =
        |name: &str, offset: u32| PointField { name: name.into(), offset, datatype: point_field::FLOAT32, count: 1 };
    let mut data = Vec::with_capacity(r.used().len() * POINT_STEP as usize);
    let mut n = 0u32;
    for e in r.used().iter().filter(|e| e.status == RANGE_ECHO) {
        let (x, y) = (e.x_m + e.range_m * e.th_rad.cos(), e.y_m + e.range_m * e.th_rad.sin());
        for v in [x as f32, y as f32, 0.0f32, e.range_m as f32] {
            data.extend_from_slice(&v.to_le_bytes());
        }
        n += 1;
    }
    PointCloud2 {
        header: Header { stamp: time.stamp(r.timestamp_ns), frame_id: frames.base_link.clone() },
        height: 1,
        width: n,
        fields: vec![field("x", 0), field("y", 4), field("z", 8), field("range", 12)],
        is_bigendian: false,
        point_step: POINT_STEP,
        row_step: POINT_STEP * n,
        data,
        is_dense: true,
    }
}

/// The name of disc `i`'s frame.
pub fn disc_frame(frames: &Frames, i: usize) -> String {
    let prefix = frames.base_link.strip_suffix("base_link").unwrap_or("");
    format!("{prefix}sonar_{i}")
}

/// Each disc's pose in `base_link` as a static transform (x forward along its beam).
pub fn disc_transforms(layout: &SonarLayout, time: &TimeMap, frames: &Frames, mono_ns: u64) -> Vec<TransformStamped> {
    layout
        .discs()
        .iter()
        .enumerate()
        .map(|(i, d)| TransformStamped {
            header: Header { stamp: time.stamp(mono_ns), frame_id: frames.base_link.clone() },
            child_frame_id: disc_frame(frames, i),
            transform: Transform {
                translation: Vector3 { x: d.x_m, y: d.y_m, z: 0.0 },
                rotation: Quaternion::from_yaw(d.th_rad),
            },
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::messages::RANGE_NO_ECHO;
    use shared_types::RangeReading;

    #[test]
    fn echoes_become_points_in_base_link_and_discs_their_frames() {
        let layout = SonarLayout::p3dx();
        let mut r = Ranges { timestamp_ns: 5, ..Default::default() };
        r.push(RangeReading::of_disc(&layout, 3, 1000.0, 5));
        r.push(RangeReading::of_disc(&layout, 11, 5000.0, 5));
        assert_eq!(r.used()[1].status, RANGE_NO_ECHO);
        let frames = Frames::new("");
        let time = TimeMap::new(1_000_000_000_000_000_000, 0);
        let c = cloud(&r, &time, &frames);
        assert_eq!((c.width, c.data.len(), c.header.frame_id.as_str()), (1, 16, "base_link"), "only the echo");
        let x = f32::from_le_bytes(c.data[0..4].try_into().unwrap());
        assert!((x as f64 - (0.166 + 10f64.to_radians().cos())).abs() < 1e-6);
        let bytes = crate::cdr::encode(&c).unwrap();
        assert!(bytes.len() > 16 + 4 * 4);
        let tf = disc_transforms(&layout, &time, &frames, 0);
        assert_eq!(tf.len(), 16);
        assert_eq!(tf[3].child_frame_id, "sonar_3");
        assert!((tf[3].transform.rotation.yaw().unwrap() - 10f64.to_radians()).abs() < 1e-12);
        assert!(crate::schemas::schema("sensor_msgs/msg/PointCloud2").unwrap().contains("MSG: sensor_msgs/PointField"));
        let fr = Frames::new("r1/");
        assert_eq!(disc_frame(&fr, 0), "r1/sonar_0");
    }
}
