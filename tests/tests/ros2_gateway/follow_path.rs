//! Nav2's `follow_path` action, with the Cyclone DDS peer as Nav2's BT navigator
//! (rmw_cyclonedds's request/reply mapping): a goal followed to success with feedback at the
//! promised rate, bad goals aborted with Nav2's codes, a cancel that brings the robot to rest,
//! unknown and malformed requests, no server without `--accept-paths`, and a gateway killed
//! mid-goal that leaves the mission to end on its own.

use std::time::Duration;

use serde_json::Value;
use system_tests::{bin, robot_id, Csv, Proc, TempDir};

use crate::paths::planner_l;
use crate::peer::*;

/// GoalStatus codes (action_msgs/msg/GoalStatus).
const SUCCEEDED: i64 = 4;
const CANCELED: i64 = 5;
const ABORTED: i64 = 6;

/// The peer's `follow-path` run: its JSON lines.
fn goal(domain: &str, ns: &str, frame: &str, points: &str, yaw: f64, extra: &[&str]) -> Vec<Value> {
    let yaw = yaw.to_string();
    let mut args =
        vec!["follow-path", "--domain", domain, "--ns", ns, "--frame", frame, "--points", points, "--yaw", &yaw];
    args.extend_from_slice(extra);
    let (v, _, err) = lines(peer(None, &args));
    assert!(v.iter().any(|j| j.get("goal_response").is_some_and(|r| !r.is_null())), "no goal response: {v:?}\n{err}");
    v
}

fn result_of(v: &[Value]) -> &Value {
    v.iter().find_map(|j| j.get("result").filter(|r| !r.is_null())).unwrap_or_else(|| panic!("no result: {v:?}"))
}

fn feedback(v: &[Value]) -> Vec<&Value> {
    v.iter().filter_map(|j| j.get("feedback")).collect()
}

#[test]
fn nav2s_follow_path_action_is_served_as_the_controller_server_serves_it() {
    let _g = LANES.beside();
    let dir = TempDir::new("ros2-follow");
    let robot = robot_id("ros2follow");
    let ns = ns_of(&robot);
    let domain = "45";
    let mut p = plant(&robot, dir.path(), &["--deploy", "--time-scale", "3"]);
    p.wait_for("plant-sim running", Duration::from_secs(30));
    let mut c = controller(&robot, dir.path(), &["--deploy"]);
    c.wait_for("first state", Duration::from_secs(30));

    // without --accept-paths no follow_path server is discoverable
    let mut g = gateway("gateway-closed", &robot, domain, dir.path(), &[]);
    let (v, _, err) = lines(peer(None, &["probe-action", "--domain", domain, "--ns", &ns, "--timeout", "4"]));
    assert_eq!(v.first().map(|j| j["matched"].clone()), Some(Value::Bool(false)), "{v:?} {err}");
    stop(&mut g);

    let mut g = gateway("gateway", &robot, domain, dir.path(), &["--accept-paths"]);
    let (o, ok, err) = lines(listen(None, domain, &format!("rt/{ns}/odom"), "Odometry", 1, 30));
    assert!(ok, "odometry: {err}");
    let (x0, y0, psi0) = (f(&o[0], "x"), f(&o[0], "y"), f(&o[0], "yaw"));

    // goals that cannot be followed: accepted and aborted at once with Nav2's codes
    let v = goal(domain, &ns, "odom", "", 0.0, &[]);
    let r = result_of(&v);
    assert_eq!((r["status"].as_i64(), r["error_code"].as_i64()), (Some(ABORTED), Some(103)), "INVALID_PATH: {r}");
    assert!(r["error_msg"].as_str().unwrap().contains("no poses"), "{r}");
    let v = goal(domain, &ns, "map", &format!("{},{}", x0 + 1.0, y0), 0.0, &[]);
    let r = result_of(&v);
    assert_eq!((r["status"].as_i64(), r["error_code"].as_i64()), (Some(ABORTED), Some(102)), "TF_ERROR: {r}");
    let v = goal(domain, &ns, "odom", &format!("{},{};{},nan", x0 + 0.5, y0, x0 + 1.0), 0.0, &[]);
    assert_eq!(result_of(&v)["error_code"].as_i64(), Some(103), "a NaN pose: {v:?}");

    // a planner's dense L: followed to success, with feedback at 10 Hz
    let (points, end) = planner_l(x0, y0, psi0, 1.2, 0.8);
    let goal_yaw = psi0 + std::f64::consts::FRAC_PI_2;
    let v = goal(domain, &ns, "odom", &points, goal_yaw, &["--timeout", "90"]);
    let r = result_of(&v);
    assert_eq!((r["status"].as_i64(), r["error_code"].as_i64()), (Some(SUCCEEDED), Some(0)), "{r}\n{}", c.stderr());
    let fb = feedback(&v);
    assert!(fb.len() >= 20, "feedback: {}", fb.len());
    let (t0, t1) = (f(fb[0], "t"), f(fb[fb.len() - 1], "t"));
    let rate = (fb.len() - 1) as f64 / (t1 - t0);
    let (d0, d1) = (f(fb[0], "distance_to_goal"), f(fb[fb.len() - 1], "distance_to_goal"));
    let vmax = fb.iter().map(|j| f(j, "speed")).fold(0.0, f64::max);
    eprintln!("feedback: {} at {rate:.2} Hz, distance {d0:.3} -> {d1:.3} m, speed up to {vmax:.3} m/s", fb.len());
    assert!((8.0..=12.0).contains(&rate), "feedback at {rate:.2} Hz, promised 10 Hz");
    assert!(d0 > 1.8 && d1 < 0.1, "distance to goal along the path: {d0} -> {d1}");
    assert!(vmax > 0.1, "the speed in the feedback: {vmax}");
    let statuses: Vec<i64> = v.iter().filter_map(|j| j.get("status").and_then(Value::as_i64)).collect();
    assert_eq!(statuses.last(), Some(&SUCCEEDED), "the status array: {statuses:?}");
    // where the axle (base_link) is now: the odometry the peer reads (the plant's log is still
    // being written)
    let (o, _, _) = lines(listen(None, domain, &format!("rt/{ns}/odom"), "Odometry", 1, 30));
    let miss = (f(&o[0], "x") - end[0]).hypot(f(&o[0], "y") - end[1]);
    eprintln!("the axle ends {miss:.4} m from the goal");
    assert!(miss <= 0.02, "{miss} m from the goal");

    // a cancel mid-path: answered at once, CANCELED when the robot has come to rest
    let (o, _, _) = lines(listen(None, domain, &format!("rt/{ns}/odom"), "Odometry", 1, 30));
    let (points, _) = planner_l(f(&o[0], "x"), f(&o[0], "y"), f(&o[0], "yaw"), 3.0, 0.0);
    let v = goal(domain, &ns, "odom", &points, 0.0, &["--cancel-after", "2.5", "--timeout", "60"]);
    let cr = v.iter().find_map(|j| j.get("cancel_response")).expect("a cancel response");
    assert_eq!(cr["return_code"].as_i64(), Some(0), "{cr}");
    assert_eq!(cr["goals"].as_array().map(|g| g.len()), Some(1), "{cr}");
    let r = result_of(&v);
    assert_eq!(r["status"].as_i64(), Some(CANCELED), "{r}");
    let fb = feedback(&v);
    let moving = fb.iter().map(|j| f(j, "speed")).fold(0.0, f64::max);
    assert!(moving > 0.1, "the robot was moving when cancelled: {moving}");
    let (o, _, _) = lines(listen(None, domain, &format!("rt/{ns}/odom"), "Odometry", 3, 30));
    let u = o.iter().map(|j| f(j, "u").abs()).fold(0.0, f64::max);
    assert!(u < 0.01, "the robot is at rest after CANCELED: u = {u}");

    // a cancel for a goal no one sent: ERROR_UNKNOWN_GOAL_ID; a request that does not decode
    // is counted, the gateway goes on
    let (v, ok, err) = lines(peer(None, &["cancel-unknown", "--domain", domain, "--ns", &ns]));
    assert!(ok, "{err}");
    assert_eq!(v[0]["cancel_response"]["return_code"].as_i64(), Some(2), "{v:?}");
    let (v, ok, err) = lines(peer(None, &["send-garbage", "--domain", domain, "--ns", &ns, "--repeat", "3"]));
    assert!(ok, "{v:?} {err}");
    g.wait_for("a follow_path send_goal request did not decode", Duration::from_secs(10));
    let (d, ok, err) = lines(listen(None, domain, &format!("rt/{ns}/diagnostics"), "DiagnosticArray", 2, 20));
    assert!(ok, "{err}");
    let st = d.last().unwrap()["status"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"].as_str().unwrap().ends_with("ros2 gateway"))
        .unwrap()
        .clone();
    assert_eq!(st["values"]["action_malformed"].as_str(), Some("3"), "{st}");
    assert_eq!(st["values"]["goals_invalid"].as_str(), Some("3"), "{st}");
    assert_eq!(st["values"]["goals_taken"].as_str(), Some("2"), "{st}");

    // a flood: 100 goals at 100 Hz; each is answered (accepted, or rejected behind a newer one
    // within a poll), the robot follows the last, which succeeds
    let (v, ok, err) = lines(peer(
        None,
        &[
            "flood",
            "--domain",
            domain,
            "--ns",
            &ns,
            "--goals",
            "100",
            "--rate",
            "100",
            "--dx",
            "0.8",
            "--timeout",
            "60",
        ],
    ));
    assert!(ok, "{v:?} {err}");
    assert_eq!((v[0]["sent"].as_i64(), v[0]["answered"].as_i64()), (Some(100), Some(100)), "{v:?}");
    let r = result_of(&v);
    assert_eq!((r["status"].as_i64(), r["error_code"].as_i64()), (Some(SUCCEEDED), Some(0)), "the last goal: {r}");
    let (d, ok, err) = lines(listen(None, domain, &format!("rt/{ns}/diagnostics"), "DiagnosticArray", 2, 20));
    assert!(ok, "{err}");
    let st = d.last().unwrap()["status"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"].as_str().unwrap().ends_with("ros2 gateway"))
        .unwrap()
        .clone();
    let n = |k: &str| st["values"][k].as_str().unwrap().parse::<i64>().unwrap();
    eprintln!(
        "flood: {} accepted; taken {}, superseded {}",
        v[0]["accepted"],
        n("goals_taken") - 2,
        n("goals_superseded")
    );
    assert_eq!(n("goals_taken") - 2 + n("goals_superseded"), 100, "{st}");
    assert_eq!(n("goals_taken") - 2, v[0]["accepted"].as_i64().unwrap(), "{st}");
    assert!(g.alive(), "the gateway went on");

    // the gateway killed -9 mid-goal: the mission is the controller's and ends on its own
    let (o, _, _) = lines(listen(None, domain, &format!("rt/{ns}/odom"), "Odometry", 1, 30));
    let (points, _) = planner_l(f(&o[0], "x"), f(&o[0], "y"), f(&o[0], "yaw"), 1.0, 0.0);
    let _ = goal(domain, &ns, "odom", &points, 0.0, &["--timeout", "1.5"]);
    assert!(g.alive(), "the gateway went on");
    g.kill9();
    let log = g.stderr();
    let taken = log.lines().rfind(|l| l.contains("follow_path goal taken as a mission")).expect("the goal taken");
    let id = taken.split("mission=").nth(1).and_then(|t| t.split_whitespace().next()).expect("its mission id");
    c.wait_for(&format!("mission {id} succeeded"), Duration::from_secs(60));
    stop(&mut c);
    stop(&mut p);
}

/// Nav2 replanning at 1 Hz: 15 goals, each a dense path from the robot's axle to the same
/// goal, preempting the one before; each continues the motion (one mission, 14 updates), the
/// robot never comes to rest before the goal, and the last goal succeeds there.
#[test]
fn replanned_goals_at_1_hz_continue_the_motion_to_the_goal() {
    let _g = LANES.beside();
    let dir = TempDir::new("ros2-replan");
    let robot = robot_id("ros2replan");
    let ns = ns_of(&robot);
    let domain = "46";
    let plant_log = dir.path().join("plant.csv");
    let mut p = plant(&robot, dir.path(), &["--deploy"]);
    p.wait_for("plant-sim running", Duration::from_secs(30));
    let mut c = controller(&robot, dir.path(), &["--deploy"]);
    c.wait_for("first state", Duration::from_secs(30));
    let mut g = gateway("gateway", &robot, domain, dir.path(), &["--accept-paths"]);
    let t0 = std::time::Instant::now();
    let args = ["replan", "--domain", domain, "--ns", &ns, "--goals", "15", "--rate", "1", "--dx", "8", "--dy", "2"];
    let (v, _, err) = lines(peer(None, &[&args[..], &["--timeout", "60"]].concat()));
    eprintln!("the peer's run took {:.1} s", t0.elapsed().as_secs_f64());
    let goal = v.iter().find_map(|j| j.get("goal")).unwrap_or_else(|| panic!("{v:?} {err}")).clone();
    let responses: Vec<&Value> = v.iter().filter_map(|j| j.get("goal_response")).collect();
    assert_eq!(responses.len(), 15, "{responses:?} {err}");
    assert!(responses.iter().all(|r| r["accepted"] == true), "{responses:?}");
    let last_sent = v.iter().find_map(|j| j.get("last_goal_sent")).and_then(Value::as_f64).expect("the last goal");
    let first_fb = v.iter().find_map(|j| j.get("feedback")).map(|f| f["t"].as_f64().unwrap()).expect("feedback");
    // from the first goal's motion (after its start) to the last goal sent
    let speeds: Vec<f64> = v
        .iter()
        .filter_map(|j| j.get("feedback"))
        .filter(|f| f["t"].as_f64().unwrap() > first_fb + 2.0 && f["t"].as_f64().unwrap() <= last_sent)
        .map(|f| f["speed"].as_f64().unwrap())
        .collect();
    let slowest = speeds.iter().cloned().fold(f64::INFINITY, f64::min);
    let r = result_of(&v);
    assert_eq!((r["status"].as_i64(), r["error_code"].as_i64()), (Some(SUCCEEDED), Some(0)), "{r}\n{}", c.stderr());
    let log = g.stderr();
    let updates = log.matches("the motion goes on along the new path").count();
    let stops = log.matches("a stop first").count();
    let (st, ok, err) = lines(listen(None, domain, &format!("rt/{ns}/mission_status"), "DiagnosticStatus", 1, 20));
    assert!(ok, "{err}");
    let mean: f64 = st[0]["values"]["mean_dist_error_m"].as_str().unwrap().parse().unwrap();
    eprintln!(
        "15 goals at 1 Hz: {updates} continued the motion, {stops} stopped first; slowest {slowest:.3} m/s over {} \
         feedbacks between the first and the last goal; mean distance error over the run {mean:.4} m",
        speeds.len()
    );
    assert_eq!(updates, 14, "{log}");
    assert!(speeds.len() > 100, "{}", speeds.len());
    assert!(slowest > 0.1, "the robot slowed to {slowest} m/s between the goals");
    assert!(mean < 0.05, "mean distance error {mean}");
    stop(&mut g);
    stop(&mut c);
    stop(&mut p);
    // the plant's log, complete once it stopped
    let plog = Csv::read(&plant_log);
    let (x, y, psi) = (plog.f64s("x"), plog.f64s("y"), plog.f64s("psi"));
    let k = plog.rows.len() - 1;
    let a = offset_a();
    let (gx, gy) = (goal[0].as_f64().unwrap(), goal[1].as_f64().unwrap());
    let miss = (x[k] - a * psi[k].cos() - gx).hypot(y[k] - a * psi[k].sin() - gy);
    assert!(miss <= 0.02, "the axle ends {miss} m from the goal");
}

/// A path planned in `map`, with the peer as the localisation publishing `map -> odom` on
/// `/tf` and correcting it by 0.2 m and 5 degrees mid-path (on its first straight, 3 s after
/// the goal was taken): the robot ends on the goal in the
/// map (through the corrected transform) within 0.03 m, the reference never jumps (the rest of
/// the path re-anchored as an update), and the goal succeeds.
#[test]
fn a_path_in_map_is_followed_through_tf_and_a_localisation_correction_mid_path() {
    let _g = LANES.beside();
    let dir = TempDir::new("ros2-map");
    let robot = robot_id("ros2map");
    let ns = ns_of(&robot);
    let domain = "47";
    let plant_log = dir.path().join("plant.csv");
    let mut p = plant(&robot, dir.path(), &["--deploy"]);
    p.wait_for("plant-sim running", Duration::from_secs(30));
    let clog = dir.path().join("controller.csv");
    let mut c = Proc::spawn(
        "controller",
        &bin("controller"),
        &["run", "--robot", &robot, "--deploy", "--log", s(&clog)],
        dir.path(),
    );
    c.wait_for("first state", Duration::from_secs(30));
    let mut g = gateway("gateway", &robot, domain, dir.path(), &["--accept-paths"]);
    let (o, ok, err) = lines(listen(None, domain, &format!("rt/{ns}/odom"), "Odometry", 1, 30));
    assert!(ok, "odometry: {err}");
    let (x0, y0, psi0) = (f(&o[0], "x"), f(&o[0], "y"), f(&o[0], "yaw"));
    // the localisation: odom sits at (1.0, -0.5), turned 10 degrees, in the map
    let (mx, my, myaw) = (1.0, -0.5, 10f64.to_radians());
    let to_map =
        |x: f64, y: f64, t: (f64, f64, f64)| (t.0 + t.2.cos() * x - t.2.sin() * y, t.1 + t.2.sin() * x + t.2.cos() * y);
    // a path without a transform: TF_ERROR
    let v = goal(domain, &ns, "map", &format!("{},{}", x0 + 1.0, y0), 0.0, &[]);
    assert_eq!(result_of(&v)["error_code"].as_i64(), Some(102), "{v:?}");
    let (dx, dy, dyaw) = (0.2, 0.0, 5f64.to_radians());
    // the correction comes 3 s into the goal (on its first straight), whenever the goal starts
    let correct = dir.path().join("correct-now");
    let tf_args = [
        "send-tf",
        "--domain",
        domain,
        "--parent",
        "map",
        "--child",
        "odom",
        "--x",
        "1.0",
        "--y",
        "-0.5",
        "--yaw",
        &myaw.to_string(),
        "--rate",
        "20",
        "--seconds",
        "70",
        "--change-when",
        s(&correct),
        "--dx",
        &dx.to_string(),
        "--dy",
        &dy.to_string(),
        "--dyaw",
        &dyaw.to_string(),
    ];
    let tf = peer(None, &tf_args);
    std::thread::sleep(Duration::from_secs(3));
    // 3 m ahead of the robot, then 1 m to the left, planned in map
    let (points_odom, end_odom) = planner_l(x0, y0, psi0, 3.0, 1.0);
    let points: Vec<String> = points_odom
        .split(';')
        .map(|q| {
            let v: Vec<f64> = q.split(',').map(|x| x.parse().unwrap()).collect();
            let (a, b) = to_map(v[0], v[1], (mx, my, myaw));
            format!("{a},{b}")
        })
        .collect();
    let goal_map = to_map(end_odom[0], end_odom[1], (mx, my, myaw));
    let (d, n, pts, yaw) =
        (domain.to_string(), ns.clone(), points.join(";"), psi0 + myaw + std::f64::consts::FRAC_PI_2);
    let goal_peer = std::thread::spawn(move || goal(&d, &n, "map", &pts, yaw, &["--timeout", "90"]));
    g.wait_for("follow_path goal taken as a mission", Duration::from_secs(60));
    std::thread::sleep(Duration::from_secs(3));
    std::fs::write(&correct, b"").unwrap();
    let v = goal_peer.join().expect("the goal's peer");
    let r = result_of(&v);
    assert_eq!((r["status"].as_i64(), r["error_code"].as_i64()), (Some(SUCCEEDED), Some(0)), "{r}\n{}", g.stderr());
    let glog = g.stderr();
    for l in glog.lines().filter(|l| l.contains("follow_path") || l.contains("anchor") || l.contains("mission=")) {
        eprintln!("gateway: {l}");
    }
    assert!(glog.contains("the rest of its path re-anchored"), "{glog}");
    // on the path's first straight the update continues the motion (no stop)
    assert!(!glog.contains("a stop first"), "{glog}");
    stop(&mut g);
    stop(&mut c);
    stop(&mut p);
    let _ = tf.wait_with_output();
    // where the robot ends, in the map through the corrected transform
    let log = Csv::read(&plant_log);
    let (x, y, psi) = (log.f64s("x"), log.f64s("y"), log.f64s("psi"));
    let k = log.rows.len() - 1;
    let a = offset_a();
    let axle = (x[k] - a * psi[k].cos(), y[k] - a * psi[k].sin());
    let fin = to_map(axle.0, axle.1, (mx + dx, my + dy, myaw + dyaw));
    let miss = (fin.0 - goal_map.0).hypot(fin.1 - goal_map.1);
    // the reference (h_d) never jumps: at most what u_max moves it in a period
    let ctl = Csv::read(&clog);
    let (xd, yd) = (ctl.f64s("x_d"), ctl.f64s("y_d"));
    let steps: Vec<f64> = xd.windows(2).zip(yd.windows(2)).map(|(a, b)| (a[1] - a[0]).hypot(b[1] - b[0])).collect();
    // from the mission's first motion on (before it the robot was idle)
    let moving = steps.iter().position(|d| *d > 1e-6).expect("the reference moved");
    let step = steps[moving + 1..].iter().cloned().filter(|d| d.is_finite()).fold(0.0, f64::max);
    let u_max = shared_types::config::Scenario::deploy().plant.limits.u_max;
    eprintln!("map goal: the axle ends {miss:.4} m from it in the corrected map; the largest h_d step {step:.4} m");
    assert!(miss <= 0.03, "{miss} m from the goal in the map");
    assert!(step <= 1.05 * u_max * 0.1, "the reference jumped {step} m in a period");
}
