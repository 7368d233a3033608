//! The processes under test and the Cyclone DDS peer.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use serde_json::Value;
use shared_types::config::Scenario;
use system_tests::{bin, test_python, workspace_root, Lanes, Proc};

/// Each test has its own robot and DDS domain, so they run beside each other; the latency test
/// and the lock-step run (it spins both cores) run alone.
pub static LANES: Lanes = Lanes::new();

pub fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// The Cyclone DDS peer, started (stdout piped), optionally inside network namespace `netns`.
pub fn peer(netns: Option<&str>, args: &[&str]) -> Child {
    let script = workspace_root().join("tests/interop/ros2_peer.py");
    let python = test_python();
    let mut cmd = match netns {
        Some(ns) => {
            let mut c = Command::new("ip");
            c.args(["netns", "exec", ns]).arg(&python);
            c
        }
        None => Command::new(&python),
    };
    cmd.arg(script).args(args).stdout(Stdio::piped()).stderr(Stdio::piped());
    cmd.spawn().expect("start the Cyclone DDS peer")
}

/// The peer's JSON lines (after it exited) and whether it succeeded.
pub fn lines(child: Child) -> (Vec<Value>, bool, String) {
    let out = child.wait_with_output().expect("peer output");
    let v = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|j| j.get("ready").is_none())
        .collect();
    (v, out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
}

pub fn listen(netns: Option<&str>, domain: &str, topic: &str, ty: &str, count: usize, timeout_s: u32) -> Child {
    let (count, timeout) = (count.to_string(), timeout_s.to_string());
    peer(
        netns,
        &["listen", "--domain", domain, "--topic", topic, "--type", ty, "--count", &count, "--timeout", &timeout],
    )
}

pub fn gateway(name: &str, robot: &str, domain: &str, dir: &Path, extra: &[&str]) -> Proc {
    let mut args = vec!["--robot", robot, "--domain-id", domain];
    args.extend_from_slice(extra);
    let g = Proc::spawn(name, &bin("ros2-gateway"), &args, dir);
    g.wait_for("serving the robot on ROS 2", Duration::from_secs(20));
    g
}

pub fn plant(robot: &str, dir: &Path, extra: &[&str]) -> Proc {
    let log = dir.join("plant.csv");
    let mut args = vec!["run", "--robot", robot, "--log", s(&log)];
    args.extend_from_slice(extra);
    Proc::spawn("plant", &bin("plant-sim"), &args, dir)
}

pub fn controller(robot: &str, dir: &Path, extra: &[&str]) -> Proc {
    let log = dir.join("controller.csv");
    let mut args = vec!["run", "--robot", robot, "--log", s(&log)];
    args.extend_from_slice(extra);
    Proc::spawn("controller", &bin("controller"), &args, dir)
}

pub fn stop(p: &mut Proc) {
    p.interrupt();
    let st = p.wait_exit(Duration::from_secs(15)).unwrap_or_else(|| panic!("{} did not stop", p.name));
    assert!(st.success(), "{} exited {st}: {}", p.name, p.stderr());
}

pub fn unwrap_angle(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

pub fn f(v: &Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}"))
}

/// The default scenario's point-of-interest offset a [m].
pub fn offset_a() -> f64 {
    Scenario::default().run_named(None).unwrap().controller.a
}

/// The robot's ROS 2 namespace (as the gateway makes it).
pub fn ns_of(robot: &str) -> String {
    robot.replace(|c: char| !c.is_ascii_alphanumeric() && c != '_', "_")
}
