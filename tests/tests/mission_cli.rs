//! Missions across processes, as a user gives them: `plant-sim run` and `controller run --idle`
//! (or with its default mission) on one robot id, and the `mission` CLI sending, pausing,
//! resuming, cancelling and following missions; a controller killed with -9 mid-mission and
//! restarted finishes the same mission from the record the plant kept.

use std::process::{Command, Output};
use std::time::{Duration, Instant};

use system_tests::{bin, robot_id, Csv, Proc, TempDir};

/// The plant, 5x faster than real time (a period of simulated time per 20 ms tick).
fn plant(dir: &TempDir, robot: &str) -> Proc {
    let log = dir.path().join("plant.csv");
    let args = ["run", "--robot", robot, "--time-scale", "5", "--log", log.to_str().unwrap()];
    let p = Proc::spawn("plant", &bin("plant-sim"), &args, dir.path());
    p.wait_for("plant-sim running", Duration::from_secs(30));
    p
}

fn controller(dir: &TempDir, robot: &str, idle: bool) -> Proc {
    let log = dir.path().join("controller.csv");
    let mut args = vec!["run", "--robot", robot, "--log", log.to_str().unwrap()];
    if idle {
        args.push("--idle");
    }
    let c = Proc::spawn("controller", &bin("controller"), &args, dir.path());
    c.wait_for("first state", Duration::from_secs(30));
    c
}

fn mission(robot: &str, args: &[&str]) -> Output {
    Command::new(bin("mission")).arg("--robot").arg(robot).args(args).output().expect("mission CLI")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn status_json(robot: &str) -> serde_json::Value {
    let o = mission(robot, &["status", "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(&o)))
}

fn wait_state(robot: &str, state: &str, limit: Duration) -> serde_json::Value {
    let t = Instant::now();
    loop {
        let s = status_json(robot);
        if s["state"] == state || t.elapsed() > limit {
            return s;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn a_square_sent_to_an_idle_robot_is_followed_to_its_end() {
    let dir = TempDir::new("mission-square");
    let robot = robot_id("msq");
    let _p = plant(&dir, &robot);
    let mut c = controller(&dir, &robot, true);
    let s = status_json(&robot);
    assert_eq!(s["state"], "idle", "{s}");
    let o = mission(&robot, &["send", "--path", "1,0 1,1 0,1 0,0", "--name", "square", "--wait"]);
    let out = text(&o);
    assert_eq!(o.status.code(), Some(0), "the mission succeeded:\n{out}");
    assert!(out.contains("square") && out.contains("succeeded"), "{out}");
    let s = status_json(&robot);
    assert_eq!((s["state"].as_str(), s["name"].as_str()), (Some("succeeded"), Some("square")), "{s}");
    let mean = s["mean_dist_error_m"].as_f64().unwrap();
    eprintln!("square through the processes: mean distance error {mean:.4} m");
    assert!(mean < 0.2, "{s}");
    c.interrupt();
    c.wait_exit(Duration::from_secs(10)).expect("controller stops");
    // the robot drove the square and stopped: the plant's log stays within the limits
    let log = Csv::read(&dir.path().join("plant.csv"));
    let (u, w) = (log.f64s("u"), log.f64s("w"));
    assert!(u.iter().any(|v| *v > 0.2), "it drove");
    assert!(u.iter().all(|v| v.abs() <= 0.75 + 1e-9) && w.iter().all(|v| v.abs() <= 1.745 + 1e-9));
}

#[test]
fn pause_resume_and_cancel_from_the_command_line() {
    let dir = TempDir::new("mission-pause");
    let robot = robot_id("mpause");
    let _p = plant(&dir, &robot);
    let _c = controller(&dir, &robot, true);
    // long enough to outlast the pauses at 5x (the mission gains track it closely: it ends
    // with its reference)
    let o = mission(&robot, &["send", "--path", "8,0"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    wait_state(&robot, "active", Duration::from_secs(10));
    std::thread::sleep(Duration::from_millis(1500));
    let o = mission(&robot, &["pause"]);
    assert!(o.status.success() && text(&o).contains("paused"), "{}", text(&o));
    // comes to rest, and stays: the elapsed mission time is frozen
    std::thread::sleep(Duration::from_millis(1500));
    let a = status_json(&robot);
    std::thread::sleep(Duration::from_millis(1000));
    let b = status_json(&robot);
    assert_eq!(a["state"], "paused");
    assert_eq!(a["elapsed_s"], b["elapsed_s"], "frozen while paused: {a} {b}");
    // pause again is refused with the reason; resume goes on
    let o = mission(&robot, &["pause"]);
    assert_eq!(o.status.code(), Some(4), "{}", text(&o));
    assert!(text(&o).contains("not active"), "{}", text(&o));
    assert!(mission(&robot, &["resume"]).status.success());
    std::thread::sleep(Duration::from_millis(1000));
    let c = status_json(&robot);
    assert!(c["state"] == "active" && c["elapsed_s"].as_f64() > b["elapsed_s"].as_f64(), "{c}");
    assert!(mission(&robot, &["cancel"]).status.success());
    let d = wait_state(&robot, "cancelled", Duration::from_secs(15));
    assert_eq!(d["state"], "cancelled", "{d}");
}

#[test]
fn an_infeasible_mission_is_refused_and_the_eight_goes_on() {
    let dir = TempDir::new("mission-refused");
    let robot = robot_id("mref");
    let _p = plant(&dir, &robot);
    let _c = controller(&dir, &robot, false);
    std::thread::sleep(Duration::from_millis(500));
    let csv = dir.path().join("fast.csv");
    std::fs::write(&csv, "t,x,y\n0,0,0\n1,3,0\n2,6,0\n").unwrap();
    let o = mission(&robot, &["send", "--csv", csv.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(4), "{}", text(&o));
    assert!(text(&o).contains("3.00 m/s") && text(&o).contains("u_max"), "{}", text(&o));
    let o = mission(&robot, &["send", "--path", "1,nan"]);
    assert_eq!(o.status.code(), Some(2), "bad input: {}", text(&o));
    let s = status_json(&robot);
    assert_eq!((s["mission"].as_u64(), s["state"].as_str()), (Some(1), Some("active")), "the eight goes on: {s}");
    // no controller: unreachable
    let o = mission(&robot_id("nobody"), &["send", "--path", "1,0", "--timeout-s", "1"]);
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
}

#[test]
fn a_controller_killed_mid_mission_and_restarted_finishes_the_same_mission() {
    let dir = TempDir::new("mission-restart");
    let robot = robot_id("mrestart");
    let _p = plant(&dir, &robot);
    let mut c = controller(&dir, &robot, true);
    let o = mission(&robot, &["send", "--path", "1.5,0 1.5,1.5 0,1.5 0,0", "--name", "kept"]);
    assert!(o.status.success(), "{}", text(&o));
    wait_state(&robot, "active", Duration::from_secs(10));
    std::thread::sleep(Duration::from_secs(3));
    let before = status_json(&robot);
    let id = before["mission"].as_u64().unwrap();
    c.kill9();
    std::thread::sleep(Duration::from_millis(300));
    let c2 = controller(&dir, &robot, true);
    c2.wait_for("kept a mission", Duration::from_secs(10));
    let o = Command::new(bin("mission"))
        .args(["--robot", &robot, "status", "--watch", "--until-done", "--json"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "the same mission succeeded:\n{}", text(&o));
    let last: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&o.stdout).lines().last().unwrap()).unwrap();
    assert_eq!((last["mission"].as_u64(), last["state"].as_str()), (Some(id), Some("succeeded")), "{last}");
    assert_eq!(last["name"], "kept");
}

/// The README's worked example with the deploy profile (issue 26): `plant-sim run --deploy`,
/// `controller run --deploy` (idle by the profile), the square sent with `--wait` and a goto;
/// centimetre tracking, one line per change of state off a terminal.
#[test]
fn the_readme_example_with_the_deploy_profile_tracks_to_the_centimetre() {
    let dir = TempDir::new("mission-deploy");
    let robot = robot_id("mdeploy");
    let log = dir.path().join("plant.csv");
    let args = ["run", "--robot", &robot, "--deploy", "--time-scale", "5", "--log", log.to_str().unwrap()];
    let p = Proc::spawn("plant", &bin("plant-sim"), &args, dir.path());
    p.wait_for("plant-sim running", Duration::from_secs(30));
    let clog = dir.path().join("controller.csv");
    let args = ["run", "--robot", &robot, "--deploy", "--log", clog.to_str().unwrap()];
    let mut c = Proc::spawn("controller", &bin("controller"), &args, dir.path());
    c.wait_for("first state", Duration::from_secs(30));
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(status_json(&robot)["state"], "idle", "the deploy profile starts still");
    let o = mission(&robot, &["send", "--path", "1,0 1,1 0,1 0,0", "--name", "square", "--wait"]);
    let out = text(&o);
    assert_eq!(o.status.code(), Some(0), "the mission succeeded:\n{out}");
    // one line for the reply, one per change of state (queued, active, succeeded): not per percent
    let lines = String::from_utf8_lossy(&o.stdout).lines().count();
    assert!(lines <= 5, "{lines} lines:\n{out}");
    let s = status_json(&robot);
    let id = s["mission"].as_u64().unwrap();
    let (mean, goal) = (s["mean_dist_error_m"].as_f64().unwrap(), s["goal_dist_m"].as_f64().unwrap());
    // the largest error while it was in force, from the controller's log (h measured, no noise)
    let log = Csv::read(&clog);
    let (err, u) = (log.f64s("dist_error"), log.f64s("u_ref"));
    let first = u.iter().position(|v| *v != 0.0).unwrap();
    // half a second at 5x before the square was sent: 25 periods of zeros (the eight would
    // have moved at once)
    assert!(first >= 20, "zeros only until given work: the first command at row {first}");
    let max = err[first..].iter().cloned().fold(0.0, f64::max);
    eprintln!("the square through the processes, deploy profile: mean {mean:.4} m, max {max:.4} m, goal {goal:.4} m");
    assert!(mean <= 0.010 && max <= 0.030, "{s}, max {max}");
    let o = mission(&robot, &["send", "--goto", "1,0.5,1.57", "--wait", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let s = status_json(&robot);
    assert_eq!(s["mission"].as_u64(), Some(id + 1));
    let (d, h) = (s["goal_dist_m"].as_f64().unwrap(), s["goal_heading_rad"].as_f64().unwrap());
    eprintln!("goto through the processes: {d:.4} m, {h:.4} rad from the goal");
    assert!(d <= 0.02 && h <= 0.05, "{s}");
    assert!(s["dist_error_m"].is_f64(), "no NaN after success: {s}");
    c.interrupt();
    c.wait_exit(Duration::from_secs(10)).expect("controller stops");
}

/// `status --watch` on an idle robot waits for the next mission; `--until-done` returns when it
/// ends.
#[test]
fn status_watch_on_an_idle_robot_waits_for_the_next_mission() {
    let dir = TempDir::new("mission-watch");
    let robot = robot_id("mwatch");
    let _p = plant(&dir, &robot);
    let _c = controller(&dir, &robot, true);
    let mut watch = Command::new(bin("mission"))
        .args(["--robot", &robot, "status", "--watch", "--until-done", "--json"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(2));
    assert!(watch.try_wait().unwrap().is_none(), "still waiting on an idle robot");
    let o = mission(&robot, &["send", "--path", "0.6,0", "--name", "short"]);
    assert!(o.status.success(), "{}", text(&o));
    let t = Instant::now();
    let code = loop {
        if let Some(c) = watch.try_wait().unwrap() {
            break c;
        }
        assert!(t.elapsed() < Duration::from_secs(60), "--until-done ends with the mission");
        std::thread::sleep(Duration::from_millis(100));
    };
    assert_eq!(code.code(), Some(0));
    let mut out = String::new();
    std::io::Read::read_to_string(&mut watch.stdout.take().unwrap(), &mut out).unwrap();
    let last: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    assert_eq!((last["name"].as_str(), last["state"].as_str()), (Some("short"), Some("succeeded")), "{out}");
    assert!(out.lines().count() <= 4, "one line per change:\n{out}");
}
