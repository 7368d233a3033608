//! The ROS 2 gateway against a peer this project did not write: Eclipse Cyclone DDS (PyPI
//! `cyclonedds`, the DDS under ROS 2's rmw_cyclonedds_cpp) with the ROS 2 types in IDL
//! (tests/interop/ros2_peer.py). The robot's real processes (`plant-sim run`, `controller run`)
//! and `ros2-gateway` run as binaries; the peer reads `rt/<robot>/odom`, `rt/tf`, ... and sends
//! a `nav_msgs/Path` on `rt/<robot>/plan`.
//!
//! Every test runs on its own DDS domain, so that the tests (and anything else on the host)
//! never see each other's topics.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use lab::experiment::run_scenario;
use serde_json::Value;
use shared_types::config::Scenario;
use system_tests::{bin, robot_id, scenario_path, test_python, workspace_root, Csv, Proc, TempDir};

static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// The Cyclone DDS peer, started (stdout piped), optionally inside network namespace `netns`.
fn peer(netns: Option<&str>, args: &[&str]) -> Child {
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
fn lines(child: Child) -> (Vec<Value>, bool, String) {
    let out = child.wait_with_output().expect("peer output");
    let v = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|j| j.get("ready").is_none())
        .collect();
    (v, out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn listen(netns: Option<&str>, domain: &str, topic: &str, ty: &str, count: usize, timeout_s: u32) -> Child {
    let (count, timeout) = (count.to_string(), timeout_s.to_string());
    peer(
        netns,
        &["listen", "--domain", domain, "--topic", topic, "--type", ty, "--count", &count, "--timeout", &timeout],
    )
}

fn gateway(name: &str, robot: &str, domain: &str, dir: &Path, extra: &[&str]) -> Proc {
    let mut args = vec!["--robot", robot, "--domain-id", domain];
    args.extend_from_slice(extra);
    let g = Proc::spawn(name, &bin("ros2-gateway"), &args, dir);
    g.wait_for("serving the robot on ROS 2", Duration::from_secs(20));
    g
}

fn plant(robot: &str, dir: &Path, extra: &[&str]) -> Proc {
    let log = dir.join("plant.csv");
    let mut args = vec!["run", "--robot", robot, "--log", s(&log)];
    args.extend_from_slice(extra);
    Proc::spawn("plant", &bin("plant-sim"), &args, dir)
}

fn controller(robot: &str, dir: &Path, extra: &[&str]) -> Proc {
    let log = dir.join("controller.csv");
    let mut args = vec!["run", "--robot", robot, "--log", s(&log)];
    args.extend_from_slice(extra);
    Proc::spawn("controller", &bin("controller"), &args, dir)
}

fn stop(p: &mut Proc) {
    p.interrupt();
    let st = p.wait_exit(Duration::from_secs(15)).unwrap_or_else(|| panic!("{} did not stop", p.name));
    assert!(st.success(), "{} exited {st}: {}", p.name, p.stderr());
}

fn unwrap_angle(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

fn f(v: &Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}"))
}

#[test]
fn odometry_tf_commands_and_diagnostics_reach_a_cyclone_dds_peer_as_the_plant_logged_them() {
    let _g = serial();
    let dir = TempDir::new("ros2-out");
    let robot = robot_id("ros2out");
    let domain = "41";
    let mut p = plant(&robot, dir.path(), &[]);
    p.wait_for("running in real time", Duration::from_secs(20));
    let mut c = controller(&robot, dir.path(), &[]);
    c.wait_for("tracking started", Duration::from_secs(20));
    let mut g = gateway("gateway", &robot, domain, dir.path(), &[]);
    let ns = robot.replace(|c: char| !c.is_ascii_alphanumeric() && c != '_', "_");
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

/// The default scenario's point-of-interest offset a [m].
fn offset_a() -> f64 {
    Scenario::default().run_named(None).unwrap().controller.a
}

/// A planner's path (a pose every 5 cm, from the robot's axle) along the heading for `l1`,
/// then to the left for `l2`; and its end.
fn planner_l(x0: f64, y0: f64, psi: f64, l1: f64, l2: f64) -> (String, [f64; 2]) {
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
    let ns = robot.replace(|c: char| !c.is_ascii_alphanumeric() && c != '_', "_");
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
    let mut p = spawn("plant", "plant-sim", &["run", "--robot", &robot, "--log", s(&plant_log), "--time-scale", "3"]);
    p.wait_for("plant-sim running", Duration::from_secs(30));
    let clog = dir.path().join("controller.csv");
    // gains that track a rest-to-rest path tightly (the author's, kx = lx = 0.1, lag it by
    // seconds): this test is about where the path goes, not about the law
    let tight = ["--set", "controller.kinematic.kx=1.0", "--set", "controller.kinematic.ky=1.0"];
    let tight2 = ["--set", "controller.kinematic.lx=0.3", "--set", "controller.kinematic.ly=0.3"];
    let mut cargs = vec!["run", "--robot", &robot, "--log", s(&clog), "--idle"];
    cargs.extend(tight.iter().chain(&tight2));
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
    g.wait_for("only \"odom\" (the odometry frame) is taken", Duration::from_secs(10));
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
    assert!(mean < 0.05, "mean distance error {mean} m over the path");
    std::thread::sleep(Duration::from_secs(1));
    stop(&mut g);
    stop(&mut c);
    stop(&mut p);

    // the plant's log has h; the planner planned for the axle (base_link), which ends on the
    // goal, turned to its heading
    let log = Csv::read(&plant_log);
    let (x, y, psi) = (log.f64s("x"), log.f64s("y"), log.f64s("psi"));
    let k = log.rows.len() - 1;
    let a = offset_a();
    let axle = [x[k] - a * psi[k].cos(), y[k] - a * psi[k].sin()];
    let miss = (axle[0] - end[0]).hypot(axle[1] - end[1]);
    let turn = unwrap_angle(psi[k] - goal_yaw);
    eprintln!("{label}: the axle ends {miss:.4} m from the goal, {turn:.4} rad off its heading");
    assert!(miss < 0.03, "the axle ends at {axle:?}, the goal is {end:?} ({miss:.3} m)");
    assert!(turn.abs() < 0.05, "heading {} vs the goal's {goal_yaw}", psi[k]);
}

#[test]
fn a_path_from_cyclone_dds_is_followed_and_bad_ones_are_refused_with_the_reason() {
    let _g = serial();
    follow_a_path_from_the_peer("ros2-path", "42", None, None);
}

/// Two network namespaces joined by a veth pair: the robot's processes and the gateway in one,
/// the Cyclone DDS peer in the other; odometry and a path cross the link (RTPS over UDP,
/// multicast discovery). Skipped, saying why, where namespaces cannot be made (not root).
#[test]
fn odometry_and_a_path_cross_a_veth_link_between_two_network_namespaces() {
    let _g = serial();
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

/// The gateway is a bystander: a lock-step run with the gateway serving it, killed (-9) in
/// the middle, gives the in-process experiment's trace bit for bit.
#[test]
fn killing_the_gateway_mid_run_leaves_the_lockstep_trace_bit_identical() {
    let _g = serial();
    let dir = TempDir::new("ros2-kill");
    let robot = robot_id("ros2kill");
    let domain = "44";
    let cfg = scenario_path("author-eight");
    // the author's eight run for 3000 s (a second or two in lock-step), so that the kill lands
    // well inside the run
    let long = ["--config", s(&cfg), "--set", "duration_s=3000"];
    let mut p = plant(&robot, dir.path(), &[&long[..], &["--lockstep"]].concat());
    let mut g = gateway("gateway", &robot, domain, dir.path(), &long);
    let ns = robot.replace(|c: char| !c.is_ascii_alphanumeric() && c != '_', "_");
    let odom = listen(None, domain, &format!("rt/{ns}/odom"), "Odometry", 20, 40);
    std::thread::sleep(Duration::from_millis(1500));
    let started = Instant::now();
    let mut c = controller(&robot, dir.path(), &long);
    let (got, ok, err) = lines(odom);
    assert!(ok, "the peer saw no odometry before the kill: {err}");
    assert_eq!(got.len(), 20);
    assert!(p.alive(), "the run ended before the kill");
    g.kill9();
    let killed = started.elapsed().as_secs_f64();
    let st = p.wait_exit(Duration::from_secs(300)).expect("the lock-step run ends");
    assert!(st.success(), "plant: {}", p.stderr());
    let total = started.elapsed().as_secs_f64();
    eprintln!("gateway killed {killed:.1} s into a lock-step run of {total:.1} s");
    assert!(killed < 0.8 * total, "the kill was not mid-run: {killed:.1} of {total:.1} s");
    stop(&mut c);

    let mut scenario = Scenario::load(&cfg).unwrap();
    scenario.duration_s = 3000.0;
    let inproc = run_scenario(&scenario, &workspace_root()).unwrap().remove(0);
    let log = Csv::read(&dir.path().join("plant.csv"));
    assert_eq!(log.rows.len(), inproc.samples.len());
    let cols = ["x", "y", "psi", "u_ref", "w_ref"].map(|n| log.f64s(n));
    for (k, smp) in inproc.samples.iter().enumerate() {
        for (j, e) in [smp.x, smp.y, smp.psi, smp.u_ref, smp.w_ref].iter().enumerate() {
            assert_eq!(cols[j][k].to_bits(), e.to_bits(), "row {k} column {j}");
        }
    }
}

/// `cmd_vel` from Cyclone DDS as teleoperation: refused without `--allow-teleop`; with it the
/// controller yields (the mission in force is cancelled, the operator's velocities reach the
/// wheels), and when the stream stops the gateway's timeout stops the robot.
#[test]
fn cmd_vel_teleoperates_only_when_allowed_and_silence_stops_the_robot() {
    let _g = serial();
    let dir = TempDir::new("ros2-teleop");
    let robot = robot_id("ros2teleop");
    let domain = "45";
    let ns = robot.replace(|c: char| !c.is_ascii_alphanumeric() && c != '_', "_");
    let topic = format!("rt/{ns}/cmd_vel");
    let mut p = plant(&robot, dir.path(), &[]);
    p.wait_for("running in real time", Duration::from_secs(20));
    let mut c = controller(&robot, dir.path(), &[]);
    c.wait_for("tracking started", Duration::from_secs(20));
    let twist = |seconds: &str| {
        let child = peer(
            None,
            &[
                "send-twist",
                "--domain",
                domain,
                "--topic",
                &topic,
                "--u",
                "0.25",
                "--w",
                "0.5",
                "--rate",
                "20",
                "--seconds",
                seconds,
                "--timeout",
                "10",
            ],
        );
        let (v, ok, err) = lines(child);
        (v.into_iter().next().unwrap_or_default(), ok, err)
    };
    {
        let mut g = gateway("gateway-closed", &robot, domain, dir.path(), &[]);
        let (v, ok, _) = twist("0.5");
        assert!(!ok && v["matched"] == false, "a cmd_vel reader without --allow-teleop: {v}");
        stop(&mut g);
    }
    let mut g = gateway("gateway", &robot, domain, dir.path(), &["--allow-teleop"]);
    let (v, ok, err) = twist("3");
    assert!(ok, "send-twist: {v} {err}");
    let (first, last) = (v["first_mono_ns"].as_f64().unwrap(), v["last_mono_ns"].as_f64().unwrap());
    c.wait_for("teleoperation took over", Duration::from_secs(5));
    g.wait_for("cmd_vel went silent: sent the robot a stop", Duration::from_secs(5));
    std::thread::sleep(Duration::from_secs(2));
    stop(&mut g);
    stop(&mut c);
    stop(&mut p);

    let log = Csv::read(&dir.path().join("plant.csv"));
    let (u_ref, w_ref, mono) = (log.f64s("u_ref"), log.f64s("w_ref"), log.f64s("mono_ns"));
    let driven: Vec<usize> = (0..log.rows.len()).filter(|&k| u_ref[k] == 0.25 && w_ref[k] == 0.5).collect();
    // 3 s of operator commands at 10 Hz states: about 30 periods driven by them
    assert!(driven.len() >= 20, "{} periods driven by cmd_vel", driven.len());
    assert!(driven.iter().all(|&k| mono[k] >= first && mono[k] <= last + 1e9), "operator commands outside the stream");
    // the gateway's timeout (300 ms) and a period after the last one, the robot is told to stop
    let after: Vec<usize> = (0..log.rows.len()).filter(|&k| mono[k] > last + 500e6).collect();
    assert!(after.len() >= 10, "the log goes on after the stream");
    assert!(after.iter().all(|&k| u_ref[k] == 0.0 && w_ref[k] == 0.0), "a command after the stream stopped");
    let (u, w) = (log.f64s("u"), log.f64s("w"));
    let k = *driven.last().unwrap();
    assert!(u[k] > 0.2 && w[k] > 0.4, "the robot moved as the operator said: u {} w {}", u[k], w[k]);
    assert!(c.stderr().contains("teleoperation stream stopped"), "{}", c.stderr());
}

/// The gateway is a bystander in real time too: the state-to-command latency the plant logs
/// (its own CLOCK_MONOTONIC stamps) over three interleaved phases of one run: without the
/// gateway, with it serving a Cyclone DDS subscriber, and after a kill -9 of it. Every period
/// is answered in all three, and the medians stay within the VM's noise of the bare one.
#[test]
fn the_loops_latency_is_the_same_without_the_gateway_with_it_and_after_its_kill() {
    let _g = serial();
    let dir = TempDir::new("ros2-latency");
    let robot = robot_id("ros2lat");
    let domain = "46";
    let ns = robot.replace(|c: char| !c.is_ascii_alphanumeric() && c != '_', "_");
    let mut p = plant(&robot, dir.path(), &[]);
    p.wait_for("running in real time", Duration::from_secs(20));
    let mut c = controller(&robot, dir.path(), &[]);
    c.wait_for("tracking started", Duration::from_secs(20));
    let phase = Duration::from_secs(6);
    let t0 = runtime::clock::monotonic_ns();
    std::thread::sleep(phase);
    let t1 = runtime::clock::monotonic_ns();
    let mut g = gateway("gateway", &robot, domain, dir.path(), &[]);
    let sub = listen(None, domain, &format!("rt/{ns}/odom"), "Odometry", 1000, 8);
    std::thread::sleep(phase);
    g.kill9();
    let t2 = runtime::clock::monotonic_ns();
    std::thread::sleep(phase);
    let t3 = runtime::clock::monotonic_ns();
    let (got, _, _) = lines(sub);
    stop(&mut c);
    stop(&mut p);
    assert!(got.len() >= 30, "the subscriber got {} odometry messages while the gateway ran", got.len());

    let log = Csv::read(&dir.path().join("plant.csv"));
    let (mono, lat) = (log.f64s("mono_ns"), log.present_f64s("latency_us"));
    let seq_ok = log.f64s("state_seq").iter().zip(log.f64s("cmd_state_seq")).filter(|(s, c)| *s == c).count();
    let col = log.col("latency_us");
    let median = |from: u64, to: u64| {
        let mut v: Vec<f64> = (0..log.rows.len())
            .filter(|&k| mono[k] >= from as f64 && mono[k] < to as f64 && !log.rows[k][col].is_empty())
            .map(|k| log.rows[k][col].parse::<f64>().unwrap())
            .collect();
        v.sort_by(f64::total_cmp);
        let answered = v.len();
        (v.get(v.len() / 2).copied().unwrap_or(f64::NAN), answered)
    };
    let (bare, n0) = median(t0, t1);
    let (with, n1) = median(t1 + 1_000_000_000, t2);
    let (after, n2) = median(t2, t3);
    eprintln!(
        "state-to-command latency p50 [us]: without the gateway {bare:.0} ({n0} periods), with it {with:.0} ({n1}), \
         after its kill -9 {after:.0} ({n2}); {} of {} rows answered their own state, {} latencies",
        seq_ok,
        log.rows.len(),
        lat.len()
    );
    for (name, n, want) in [("without", n0, 55), ("with", n1, 45), ("after", n2, 55)] {
        assert!(n >= want, "{name} the gateway: {n} answered periods");
    }
    for (name, m) in [("with the gateway", with), ("after its kill", after)] {
        assert!(m <= 2.0 * bare + 150.0, "latency p50 {name} {m:.0} us against {bare:.0} us without");
    }
}
