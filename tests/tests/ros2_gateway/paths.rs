//! Paths from the peer: refused with the reason, or followed; across two network namespaces.

use std::process::Command;
use std::time::Duration;

use serde_json::Value;
use system_tests::{bin, robot_id, Proc, TempDir};

use crate::peer::*;

/// A planner's path (a pose every 5 cm, from the robot's axle) along the heading for `l1`,
/// then to the left for `l2`; and its end.
pub(crate) fn planner_l(x0: f64, y0: f64, psi: f64, l1: f64, l2: f64) -> (String, [f64; 2]) {
    let (c, sn) = (psi.cos(), psi.sin());
    let mut pts = vec![];
    let n1 = (l1 / 0.05).round() as usize;
    for i in 0..=n1 {
        let d = i as f64 * 0.05;
        pts.push([x0 + d * c, y0 + d * sn]);
    }
    let corner = *pts.last().unwrap();
    for i in 1..=(l2 / 0.05).round() as usize {
        let d = i as f64 * 0.05;
        pts.push([corner[0] - d * sn, corner[1] + d * c]);
    }
    let end = *pts.last().unwrap();
    (pts.iter().map(|p| format!("{},{}", p[0], p[1])).collect::<Vec<_>>().join(";"), end)
}

fn send_path(
    netns: Option<&str>,
    domain: &str,
    topic: &str,
    frame: &str,
    points: &str,
    yaw: f64,
) -> (Vec<Value>, bool) {
    let yaw = yaw.to_string();
    let child = peer(
        netns,
        &[
            "send-path",
            "--domain",
            domain,
            "--topic",
            topic,
            "--frame",
            frame,
            "--points",
            points,
            "--yaw",
            &yaw,
            "--timeout",
            "20",
        ],
    );
    let (v, ok, _) = lines(child);
    (v, ok)
}

/// The newest gateway status of a diagnostics array.
fn gateway_status(domain: &str, ns: &str, netns: Option<&str>) -> Value {
    let (d, ok, err) = lines(listen(netns, domain, &format!("rt/{ns}/diagnostics"), "DiagnosticArray", 2, 20));
    assert!(ok, "diagnostics: {err}");
    let last = d.last().unwrap();
    last["status"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"].as_str().unwrap().ends_with("ros2 gateway"))
        .unwrap()
        .clone()
}

/// Follows a path sent by the Cyclone DDS peer (in namespace `peer_ns`, if any, with the
/// robot's processes in `robot_ns`): the gateway refuses bad ones with the reason, takes a
/// planner's dense L as a mission, and the robot's point of interest ends on the goal.
fn follow_a_path_from_the_peer(label: &str, domain: &str, robot_ns: Option<&str>, peer_ns: Option<&str>) {
    let dir = TempDir::new(label);
    let robot = robot_id(label);
    let ns = ns_of(&robot);
    let wrap = |bin_name: &str| -> (std::path::PathBuf, Vec<String>) {
        match robot_ns {
            Some(n) => ("ip".into(), vec!["netns".into(), "exec".into(), n.into(), s(&bin(bin_name)).into()]),
            None => (bin(bin_name), vec![]),
        }
    };
    let spawn = |name: &str, bin_name: &str, args: &[&str]| {
        let (prog, mut pre) = wrap(bin_name);
        pre.extend(args.iter().map(|a| a.to_string()));
        let refs: Vec<&str> = pre.iter().map(|x| x.as_str()).collect();
        Proc::spawn(name, &prog, &refs, dir.path())
    };
    let plant_log = dir.path().join("plant.csv");
    let pargs = ["run", "--robot", &robot, "--deploy", "--log", s(&plant_log), "--time-scale", "3"];
    let mut p = spawn("plant", "plant-sim", &pargs);
    p.wait_for("plant-sim running", Duration::from_secs(30));
    let clog = dir.path().join("controller.csv");
    // the shipped defaults a robot team runs: the deploy profile (idle at start, missions
    // tracked with the mission gains)
    let cargs = ["run", "--robot", &robot, "--log", s(&clog), "--deploy"];
    let mut c = spawn("controller", "controller", &cargs);
    c.wait_for("first state", Duration::from_secs(30));

    if robot_ns.is_none() {
        // without --accept-paths nothing listens on plan: nothing from the network moves the robot
        let mut g = gateway("gateway-closed", &robot, domain, dir.path(), &[]);
        let (v, ok) = send_path(peer_ns, domain, &format!("rt/{ns}/plan"), "odom", "1,0;2,0", 0.0);
        assert!(!ok && v.first().is_some_and(|j| j["matched"] == false), "a plan reader without --accept-paths: {v:?}");
        stop(&mut g);
    }
    let mut g = spawn("gateway", "ros2-gateway", &["--robot", &robot, "--domain-id", domain, "--accept-paths"]);
    g.wait_for("serving the robot on ROS 2", Duration::from_secs(20));

    let (o, ok, err) = lines(listen(peer_ns, domain, &format!("rt/{ns}/odom"), "Odometry", 1, 30));
    assert!(ok, "odometry across: {err}\n{}", g.stderr());
    let (x0, y0, psi0) = (f(&o[0], "x"), f(&o[0], "y"), f(&o[0], "yaw"));
    let topic = format!("rt/{ns}/plan");

    // refused, with the reason named: another frame, no poses
    let (v, ok) = send_path(peer_ns, domain, &topic, "map", &format!("{},{}", x0 + 1.0, y0), 0.0);
    assert!(ok, "send: {v:?}");
    g.wait_for("no transform from \"map\" to \"odom\"", Duration::from_secs(10));
    let (v, ok) = send_path(peer_ns, domain, &topic, "odom", "", 0.0);
    assert!(ok, "send: {v:?}");
    g.wait_for("the path has no poses", Duration::from_secs(10));
    let st = gateway_status(domain, &ns, peer_ns);
    assert_eq!(st["values"]["paths_refused"].as_str(), Some("2"), "{st}");
    assert!(st["message"].as_str().unwrap().contains("no poses"), "{st}");

    // a planner's dense L: taken, followed, succeeded
    let (points, end) = planner_l(x0, y0, psi0, 1.2, 0.8);
    let goal_yaw = psi0 + std::f64::consts::FRAC_PI_2;
    let done = peer(
        peer_ns,
        &[
            "listen",
            "--domain",
            domain,
            "--topic",
            &format!("rt/{ns}/mission_status"),
            "--type",
            "DiagnosticStatus",
            "--until",
            "state=succeeded",
            "--timeout",
            "90",
        ],
    );
    let (v, ok) = send_path(peer_ns, domain, &topic, "odom", &points, goal_yaw);
    assert!(ok, "send: {v:?}");
    g.wait_for("path taken as a mission", Duration::from_secs(10));
    let (statuses, ok, err) = lines(done);
    assert!(ok, "the mission did not succeed: {err}\n{statuses:?}\n{}", c.stderr());
    let last = statuses.last().unwrap();
    assert_eq!(last["values"]["kind"].as_str(), Some("path"), "{last}");
    eprintln!("{label}: succeeded: {last}");
    let mean: f64 = last["values"]["mean_dist_error_m"].as_str().unwrap().parse().unwrap();
    // the last distance error is kept after success, not NaN (issue 28)
    let now: f64 = last["values"]["dist_error_m"].as_str().unwrap().parse().unwrap();
    assert!(now.is_finite(), "{last}");
    assert!(mean < 0.05, "mean distance error {mean} m over the path");
    // the planner planned for the axle (base_link), which ends on the goal, turned to its
    // heading: the odometry the peer reads now (the robot at rest on the goal)
    let (o, ok, err) = lines(listen(peer_ns, domain, &format!("rt/{ns}/odom"), "Odometry", 1, 30));
    assert!(ok, "odometry: {err}");
    let (x1, y1, psi1) = (f(&o[0], "x"), f(&o[0], "y"), f(&o[0], "yaw"));
    let miss = (x1 - end[0]).hypot(y1 - end[1]);
    let turn = unwrap_angle(psi1 - goal_yaw);
    eprintln!("{label}: the axle ends {miss:.4} m from the goal, {turn:.4} rad off its heading");
    // succeeded is reported only within the goal's tolerances (0.02 m, 0.05 rad)
    assert!(miss <= 0.02, "the axle ends at ({x1}, {y1}), the goal is {end:?} ({miss:.3} m)");
    assert!(turn.abs() < 0.05, "heading {psi1} vs the goal's {goal_yaw}");
    // Nav2's follow_path action across the same link: a goal 1 m on from where the L ended
    let (points, _) = planner_l(x1, y1, psi1, 1.0, 0.0);
    let goal = peer(
        peer_ns,
        &["follow-path", "--domain", domain, "--ns", &ns, "--frame", "odom", "--points", &points, "--timeout", "60"],
    );
    let (v, _, err) = lines(goal);
    let r = v.iter().find_map(|j| j.get("result").filter(|r| !r.is_null())).unwrap_or_else(|| panic!("{v:?} {err}"));
    assert_eq!((r["status"].as_i64(), r["error_code"].as_i64()), (Some(4), Some(0)), "follow_path: {r}");
    eprintln!("{label}: follow_path goal succeeded: {r}");
    std::thread::sleep(Duration::from_secs(1));
    stop(&mut g);
    stop(&mut c);
    stop(&mut p);
}

#[test]
fn a_path_from_cyclone_dds_is_followed_and_bad_ones_are_refused_with_the_reason() {
    let _g = LANES.beside();
    follow_a_path_from_the_peer("ros2-path", "42", None, None);
}

/// Two network namespaces joined by a veth pair: the robot's processes and the gateway in one,
/// the Cyclone DDS peer in the other; odometry and a path cross the link (RTPS over UDP,
/// multicast discovery). Skipped, saying why, where namespaces cannot be made (not root).
#[test]
fn odometry_and_a_path_cross_a_veth_link_between_two_network_namespaces() {
    let _g = LANES.beside();
    let tag = std::process::id() % 10_000;
    let (robot_ns, peer_ns) = (format!("pgw-r{tag}"), format!("pgw-p{tag}"));
    let (va, vb) = (format!("vgr{tag}"), format!("vgp{tag}"));
    let ip = |args: &[&str]| Command::new("ip").args(args).status().is_ok_and(|s| s.success());
    if !ip(&["netns", "add", &robot_ns]) {
        eprintln!("SKIPPED: cannot make a network namespace here (`ip netns add` needs root and iproute2)");
        return;
    }
    struct Cleanup(Vec<String>);
    impl Drop for Cleanup {
        fn drop(&mut self) {
            for ns in &self.0 {
                let _ = Command::new("ip").args(["netns", "del", ns]).status();
            }
        }
    }
    let _cleanup = Cleanup(vec![robot_ns.clone(), peer_ns.clone()]);
    let ok = ip(&["netns", "add", &peer_ns])
        && ip(&["link", "add", &va, "type", "veth", "peer", "name", &vb])
        && ip(&["link", "set", &va, "netns", &robot_ns])
        && ip(&["link", "set", &vb, "netns", &peer_ns])
        && ip(&["-n", &robot_ns, "addr", "add", "10.77.0.1/24", "dev", &va])
        && ip(&["-n", &peer_ns, "addr", "add", "10.77.0.2/24", "dev", &vb])
        && ip(&["-n", &robot_ns, "link", "set", &va, "up", "multicast", "on"])
        && ip(&["-n", &peer_ns, "link", "set", &vb, "up", "multicast", "on"])
        && ip(&["-n", &robot_ns, "link", "set", "lo", "up"])
        && ip(&["-n", &peer_ns, "link", "set", "lo", "up"])
        && ip(&["-n", &robot_ns, "route", "add", "224.0.0.0/4", "dev", &va])
        && ip(&["-n", &peer_ns, "route", "add", "224.0.0.0/4", "dev", &vb]);
    assert!(ok, "setting up the veth pair failed");
    follow_a_path_from_the_peer("ros2-veth", "43", Some(&robot_ns), Some(&peer_ns));
}
