//! What the gateway publishes, against the plant's log.

use std::time::Duration;

use system_tests::{robot_id, Csv, TempDir};

use crate::peer::*;

#[test]
fn odometry_tf_commands_and_diagnostics_reach_a_cyclone_dds_peer_as_the_plant_logged_them() {
    let _g = LANES.beside();
    let dir = TempDir::new("ros2-out");
    let robot = robot_id("ros2out");
    let domain = "41";
    let mut p = plant(&robot, dir.path(), &[]);
    p.wait_for("running in real time", Duration::from_secs(20));
    let mut c = controller(&robot, dir.path(), &[]);
    c.wait_for("tracking started", Duration::from_secs(20));
    let mut g = gateway("gateway", &robot, domain, dir.path(), &[]);
    let ns = ns_of(&robot);
    let odom = listen(None, domain, &format!("rt/{ns}/odom"), "Odometry", 30, 30);
    let tf = listen(None, domain, "rt/tf", "TFMessage", 5, 30);
    let cmd = listen(None, domain, &format!("rt/{ns}/cmd_vel_out"), "TwistStamped", 10, 30);
    let diag = listen(None, domain, &format!("rt/{ns}/diagnostics"), "DiagnosticArray", 2, 30);
    let mission = listen(None, domain, &format!("rt/{ns}/mission_status"), "DiagnosticStatus", 1, 30);
    let (odom, ok, err) = lines(odom);
    assert!(ok, "odometry: {err}");
    let (tf, ok, err) = lines(tf);
    assert!(ok, "tf: {err}");
    let (cmd, ok, err) = lines(cmd);
    assert!(ok, "cmd_vel_out: {err}");
    let (diag, ok, err) = lines(diag);
    assert!(ok, "diagnostics: {err}");
    let (mission, ok, err) = lines(mission);
    assert!(ok, "mission_status: {err}");
    let unix_now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_secs_f64();
    stop(&mut g);
    stop(&mut c);
    stop(&mut p);

    // every odometry message is a state of the plant's log, value for value (the log has the
    // point of interest h = axle + a (cos psi, sin psi) and t, the state's stamp from the start)
    let log = Csv::read(&dir.path().join("plant.csv"));
    let cols = ["x", "y", "psi", "u", "w", "t", "u_ref", "w_ref"].map(|n| log.f64s(n));
    let a = offset_a();
    let on_log = |x: f64, y: f64, k: usize| {
        (x + a * cols[2][k].cos() - cols[0][k]).abs() < 1e-12 && (y + a * cols[2][k].sin() - cols[1][k]).abs() < 1e-12
    };
    let mut rows = vec![];
    for o in &odom {
        assert_eq!((o["frame_id"].as_str(), o["child_frame_id"].as_str()), (Some("odom"), Some("base_link")));
        let k = (0..log.rows.len())
            .find(|&k| cols[3][k] == f(o, "u") && cols[4][k] == f(o, "w") && on_log(f(o, "x"), f(o, "y"), k))
            .unwrap_or_else(|| {
                let near: Vec<&Vec<String>> = (0..log.rows.len())
                    .filter(|&k| (cols[3][k] - f(o, "u")).abs() < 1e-6)
                    .map(|k| &log.rows[k])
                    .collect();
                panic!("odometry {o} is no state of the plant's log; rows with its u: {near:?}")
            });
        assert!(unwrap_angle(f(o, "yaw") - cols[2][k]).abs() < 1e-9, "yaw {} vs psi {}", f(o, "yaw"), cols[2][k]);
        assert_eq!((f(o, "z"), f(o, "v")), (0.0, 0.0));
        // what is known (planar, no sideways slip) and what is not
        let pc: Vec<f64> = o["pose_cov_diag"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let tc: Vec<f64> = o["twist_cov_diag"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert!(pc[0] > 0.0 && pc[5] > 0.0 && pc[2] < pc[0] * 1e-3, "pose covariance {pc:?}");
        assert!(tc[0] > 0.0 && tc[1] < tc[0] * 1e-3, "twist covariance {tc:?}");
        rows.push(k);
    }
    assert!(rows.windows(2).all(|w| w[1] > w[0]), "in order, no duplicates: {rows:?}");
    // stamps: Unix time (not the monotonic clock), spaced as the measurements were
    let first = f(&odom[0], "stamp");
    assert!((first - unix_now).abs() < 60.0, "stamp {first} vs now {unix_now}");
    for (o, &k) in odom.iter().zip(&rows) {
        let d_stamp = f(o, "stamp") - first;
        let d_t = cols[5][k] - cols[5][rows[0]];
        assert!((d_stamp - d_t).abs() < 1e-5, "stamp spacing {d_stamp} vs measured {d_t}");
    }
    // tf: odom -> base_link at a logged pose
    for t in &tf {
        let t = &t["transforms"][0];
        assert_eq!((t["parent"].as_str(), t["child"].as_str()), (Some("odom"), Some("base_link")));
        assert!((0..log.rows.len()).any(|k| on_log(f(t, "x"), f(t, "y"), k)), "tf {t}");
    }
    // commands: each one the plant applied
    for m in &cmd {
        assert_eq!(m["frame_id"].as_str(), Some("base_link"));
        assert!((0..log.rows.len()).any(|k| cols[6][k] == f(m, "u") && cols[7][k] == f(m, "w")), "command {m}");
    }
    // diagnostics: the link, the loop (latency, theta^), the gateway, the mission
    let last = diag.last().unwrap();
    let names: Vec<&str> = last["status"].as_array().unwrap().iter().map(|s| s["name"].as_str().unwrap()).collect();
    for want in ["robot link", "control loop", "ros2 gateway", "mission"] {
        assert!(names.iter().any(|n| n.ends_with(want)), "{want} in {names:?}");
    }
    let lp = last["status"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"].as_str().unwrap().ends_with("control loop"))
        .unwrap();
    let v = &lp["values"];
    let num = |k: &str| v[k].as_str().and_then(|x| x.parse::<f64>().ok()).unwrap_or_else(|| panic!("{k} in {v}"));
    assert!(num("states") > 5.0 && num("latency_p50_us") > 0.0 && num("theta_hat_1") > 0.0, "{v}");
    assert_eq!(mission[0]["values"]["state"].as_str(), Some("active"), "{:?}", mission);
}

/// Issue 24: what the sonar sees reaches ROS 2: the ranges as a `sensor_msgs/PointCloud2` in
/// `base_link` each period, and the ring's discs as static transforms on `/tf_static` (latched,
/// so RViz shows the ring about the robot even when it joins late). plant-sim runs in the
/// room of `maps/room.map`, the robot at rest at its origin: the front wall 4.5 m ahead, the
/// back wall 1.5 m behind.
#[test]
fn the_sonar_ring_and_its_echoes_reach_a_cyclone_dds_peer() {
    let _g = LANES.beside();
    let dir = TempDir::new("ros2-ranges");
    let robot = robot_id("ros2ranges");
    let domain = "43";
    let room = system_tests::workspace_root().join("maps/room.map");
    let mut p = plant(&robot, dir.path(), &["--map", room.to_str().unwrap()]);
    p.wait_for("running in real time", Duration::from_secs(20));
    let mut g = gateway("gateway", &robot, domain, dir.path(), &[]);
    let ns = ns_of(&robot);
    std::thread::sleep(Duration::from_secs(1));
    let cloud = listen(None, domain, &format!("rt/{ns}/ranges"), "PointCloud2", 20, 30);
    let statics = listen(None, domain, "rt/tf_static", "TFMessage", 1, 30);
    let (cloud, ok, err) = lines(cloud);
    assert!(ok, "ranges: {err}");
    let (statics, ok, err) = lines(statics);
    assert!(ok, "tf_static (a late joiner): {err}");
    stop(&mut g);
    stop(&mut p);
    let tf = statics[0]["transforms"].as_array().unwrap();
    assert_eq!(tf.len(), 16, "{tf:?}");
    for (i, t) in tf.iter().enumerate() {
        assert_eq!(t["parent"].as_str(), Some("base_link"));
        assert_eq!(t["child"].as_str(), Some(format!("sonar_{i}").as_str()));
    }
    assert!((f(&tf[3], "x") - 0.166).abs() < 1e-9 && (f(&tf[3], "yaw") - 10f64.to_radians()).abs() < 1e-9, "{}", tf[3]);
    let points: Vec<(f64, f64)> = cloud
        .iter()
        .flat_map(|c| {
            assert_eq!(c["frame_id"].as_str(), Some("base_link"));
            assert_eq!(c["fields"].as_array().unwrap().len(), 4);
            c["points"]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
                .collect::<Vec<_>>()
        })
        .collect();
    assert!(
        points.iter().any(|p| (p.0 - 4.43).abs() < 0.1 && p.1.abs() < 1.0),
        "the front wall (disc 3, 10 deg left): {points:?}"
    );
    assert!(
        points.iter().any(|p| (p.0 - 2.0).abs() < 0.15 && (p.1 + 0.37).abs() < 0.1),
        "the box ahead on the right (disc 4): {points:?}"
    );
    assert!(points.iter().any(|p| (p.0 + 1.4).abs() < 0.2 && p.1.abs() < 0.5), "the back wall: {points:?}");
}
