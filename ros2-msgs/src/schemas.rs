//! The `ros2msg` schemas of the messages in [`crate::msgs`]: each type's `.msg` text (as in
//! its ROS 2 package, Jazzy), followed by every type it uses, each after a line of 80 `=` and a
//! `MSG: <pkg>/<Type>` line, as rosbag2's MCAP writer lays them out.

/// The `.msg` text of one type (`pkg/msg/Type` or `pkg/Type`), its fields' types fully named.
pub fn definition(name: &str) -> Option<&'static str> {
    Some(match short(name).as_str() {
        "builtin_interfaces/Time" => "int32 sec\nuint32 nanosec\n",
        "std_msgs/Header" => "builtin_interfaces/Time stamp\nstring frame_id\n",
        "geometry_msgs/Point" | "geometry_msgs/Vector3" => "float64 x\nfloat64 y\nfloat64 z\n",
        "geometry_msgs/Quaternion" => "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
        "geometry_msgs/Pose" => "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
        "geometry_msgs/PoseWithCovariance" => "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
        "geometry_msgs/Twist" => "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
        "geometry_msgs/TwistWithCovariance" => "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
        "geometry_msgs/TwistStamped" => "std_msgs/Header header\ngeometry_msgs/Twist twist\n",
        "geometry_msgs/Transform" => "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
        "geometry_msgs/TransformStamped" => {
            "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n"
        }
        "geometry_msgs/PoseStamped" => "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
        "nav_msgs/Odometry" => {
            "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n\
             geometry_msgs/TwistWithCovariance twist\n"
        }
        "nav_msgs/Path" => "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
        "tf2_msgs/TFMessage" => "geometry_msgs/TransformStamped[] transforms\n",
        "diagnostic_msgs/KeyValue" => "string key\nstring value\n",
        "diagnostic_msgs/DiagnosticStatus" => {
            "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\nbyte level\nstring name\nstring message\n\
             string hardware_id\ndiagnostic_msgs/KeyValue[] values\n"
        }
        "diagnostic_msgs/DiagnosticArray" => "std_msgs/Header header\ndiagnostic_msgs/DiagnosticStatus[] status\n",
        "sensor_msgs/PointField" => {
            "uint8 INT8=1\nuint8 UINT8=2\nuint8 INT16=3\nuint8 UINT16=4\nuint8 INT32=5\nuint8 UINT32=6\n\
             uint8 FLOAT32=7\nuint8 FLOAT64=8\nstring name\nuint32 offset\nuint8 datatype\nuint32 count\n"
        }
        "sensor_msgs/PointCloud2" => {
            "std_msgs/Header header\nuint32 height\nuint32 width\nsensor_msgs/PointField[] fields\n\
             bool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n"
        }
        _ => return None,
    })
}

/// `pkg/msg/Type` as `pkg/Type`.
fn short(name: &str) -> String {
    let parts: Vec<&str> = name.split('/').collect();
    match parts.as_slice() {
        [pkg, "msg", ty] => format!("{pkg}/{ty}"),
        _ => name.to_string(),
    }
}

/// The types a definition's fields use (fully named, arrays stripped), in order.
fn uses(def: &str) -> Vec<String> {
    def.lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(|t| t.split('[').next().unwrap_or(t).to_string())
        .filter(|t| t.contains('/'))
        .collect()
}

/// The full `ros2msg` schema of `name` (`pkg/msg/Type`): its definition, then each type it
/// uses, transitively, once each; `None` for a type not in [`crate::msgs`].
pub fn schema(name: &str) -> Option<String> {
    let mut text = definition(name)?.to_string();
    let mut seen = vec![short(name)];
    let mut todo = uses(definition(name)?);
    while let Some(t) = (!todo.is_empty()).then(|| todo.remove(0)) {
        if seen.contains(&t) {
            continue;
        }
        let def = definition(&t)?;
        text.push_str(&"=".repeat(80));
        text.push_str(&format!("\nMSG: {t}\n{def}"));
        todo.extend(uses(def));
        seen.push(t);
    }
    Some(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_odometry_schema_carries_every_type_it_uses_once() {
        let s = schema("nav_msgs/msg/Odometry").unwrap();
        for t in [
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/PoseWithCovariance",
            "geometry_msgs/Quaternion",
        ] {
            assert_eq!(s.matches(&format!("MSG: {t}\n")).count(), 1, "{t} in\n{s}");
        }
        assert!(s.starts_with("std_msgs/Header header\n"));
        assert!(schema("nav_msgs/msg/Nothing").is_none());
    }
}
