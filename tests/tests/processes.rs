//! The real processes together over iceoryx2: `plant-sim run` and `controller run`, spawned as
//! binaries. Robust on a loaded two-core machine: event mode only (never busy-poll), generous
//! timeouts, no tight timing assertions, one test at a time, every process reaped even when a
//! test fails (`Proc` kills and waits on drop).

use std::path::Path;
use std::time::Duration;

use lab::experiment::run_scenario;
use shared_types::config::Scenario;
use system_tests::{bin, robot_id, scenario_path, stop_times, workspace_root, Csv, Lanes, Proc, TempDir};

/// The tests share two cores: one at a time keeps the real-time one honest.
/// Each test has its own robot and directory, so they run beside each other; alone: the lock-step run (it spins both cores), the 1.2x tracking comparison, the stop time after a kill and the stalled plant.
static LANES: Lanes = Lanes::new();

fn path_str(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn plant(name: &str, robot: &str, dir: &Path, extra: &[&str]) -> Proc {
    let log = dir.join(format!("{name}.csv"));
    let mut args = vec!["run", "--robot", robot, "--log", path_str(&log)];
    args.extend_from_slice(extra);
    Proc::spawn(name, &bin("plant-sim"), &args, dir)
}

fn controller(name: &str, robot: &str, dir: &Path, extra: &[&str]) -> Proc {
    let log = dir.join(format!("{name}.csv"));
    let mut args = vec!["run", "--robot", robot, "--log", path_str(&log)];
    args.extend_from_slice(extra);
    Proc::spawn(name, &bin("controller"), &args, dir)
}

fn exit_code(p: &mut Proc, limit: Duration) -> i32 {
    let st = p
        .wait_exit(limit)
        .unwrap_or_else(|| panic!("{} did not exit within {limit:?}:\n{}\n{}", p.name, p.stderr(), p.backtrace()));
    st.code().unwrap_or_else(|| panic!("{} died from a signal: {st}\n{}", p.name, p.stderr()))
}

fn mean_where(t: &[f64], v: &[f64], from: f64, to: f64) -> f64 {
    let sel: Vec<f64> =
        t.iter().zip(v).filter(|(t, _)| **t >= from - 1e-9 && **t <= to + 1e-9).map(|(_, v)| *v).collect();
    assert!(!sel.is_empty(), "no samples in [{from}, {to}]");
    sel.iter().sum::<f64>() / sel.len() as f64
}

#[test]
fn lockstep_is_bit_identical_to_in_process_and_meets_the_author_eight_figures() {
    let _g = LANES.alone();
    let dir = TempDir::new("lockstep");
    let robot = robot_id("lockstep");
    let cfg = scenario_path("author-eight");
    let cfg = path_str(&cfg);
    let mut p = plant("plant", &robot, dir.path(), &["--config", cfg, "--lockstep"]);
    let mut c = controller("controller", &robot, dir.path(), &["--config", cfg]);
    assert_eq!(exit_code(&mut p, Duration::from_secs(120)), 0, "{}", p.stderr());
    c.interrupt();
    assert_eq!(exit_code(&mut c, Duration::from_secs(10)), 0, "{}", c.stderr());

    let scenario = Scenario::load(&scenario_path("author-eight")).unwrap();
    let inproc = run_scenario(&scenario, &workspace_root()).unwrap().remove(0);
    let log = Csv::read(&dir.path().join("plant.csv"));
    assert_eq!(log.rows.len(), inproc.samples.len(), "one row per period, both ends included");
    let cols = ["t", "x", "y", "psi", "u", "w", "u_ref", "w_ref"].map(|n| log.f64s(n));
    for (k, s) in inproc.samples.iter().enumerate() {
        let expect = [s.t, s.x, s.y, s.psi, s.u, s.w, s.u_ref, s.w_ref];
        for (j, e) in expect.iter().enumerate() {
            assert_eq!(cols[j][k].to_bits(), e.to_bits(), "row {k} column {j}: {} vs {e}", cols[j][k]);
        }
    }

    let tel = Csv::read(&dir.path().join("controller.csv"));
    let (t, e) = (tel.f64s("t"), tel.f64s("dist_error"));
    let before = mean_where(&t, &e, 60.0, 100.0);
    let after = mean_where(&t, &e, 170.0, 200.0);
    assert!((0.16..=0.23).contains(&before), "60-100 s: {before}");
    assert!(after < 0.045, "170-200 s: {after}");
}

#[test]
fn real_time_closed_loop_tracks_within_1_2x_of_the_in_process_run() {
    let _g = LANES.alone();
    let dir = TempDir::new("realtime");
    let robot = robot_id("realtime");
    let mut p = plant("plant", &robot, dir.path(), &[]);
    p.wait_for("running in real time", Duration::from_secs(20));
    let mut c = controller("controller", &robot, dir.path(), &[]);
    c.wait_for("tracking started", Duration::from_secs(20));
    std::thread::sleep(Duration::from_secs(33));
    c.interrupt();
    assert_eq!(exit_code(&mut c, Duration::from_secs(10)), 0, "{}", c.stderr());
    p.interrupt();
    assert_eq!(exit_code(&mut p, Duration::from_secs(15)), 0, "{}", p.stderr());

    let tel = Csv::read(&dir.path().join("controller.csv"));
    let (t, e) = (tel.f64s("t"), tel.f64s("dist_error"));
    assert!(t.iter().filter(|t| **t <= 30.0).count() >= 250, "too few steps in 30 s: {}", t.len());
    let ipc = mean_where(&t, &e, 0.0, 30.0);

    let s = Scenario { duration_s: 30.0, windows: vec![], ..Default::default() };
    let inproc = run_scenario(&s, &workspace_root()).unwrap().remove(0);
    let reference = inproc.samples.iter().map(|x| x.dist_error).sum::<f64>() / inproc.samples.len() as f64;
    let ratio = ipc / reference;
    eprintln!("real time over IPC: {ipc:.4} m, in process: {reference:.4} m, ratio {ratio:.3}");
    assert!(
        (1.0 / 1.2..=1.2).contains(&ratio),
        "over IPC {ipc:.4} m vs in process {reference:.4} m (ratio {ratio:.3})"
    );
}

#[test]
fn ctrl_c_stops_both_cleanly_and_releases_resources() {
    let _g = LANES.beside();
    let dir = TempDir::new("ctrlc");
    let robot = robot_id("ctrlc");
    let mut p = plant("plant", &robot, dir.path(), &[]);
    let mut c = controller("controller", &robot, dir.path(), &[]);
    c.wait_for("tracking started", Duration::from_secs(20));
    std::thread::sleep(Duration::from_secs(3));
    c.interrupt();
    assert_eq!(exit_code(&mut c, Duration::from_secs(10)), 0, "{}", c.stderr());
    assert!(c.stderr().contains("sent a final zero command"), "{}", c.stderr());
    // the plant applies the final zero at its next tick and keeps running
    std::thread::sleep(Duration::from_secs(1));
    assert!(p.alive(), "plant must survive the controller's exit");
    p.interrupt();
    assert_eq!(exit_code(&mut p, Duration::from_secs(15)), 0, "{}", p.stderr());
    assert!(p.stderr().contains("robot at rest"), "{}", p.stderr());

    let log = Csv::read(&dir.path().join("plant.csv"));
    let (u_ref, u) = (log.f64s("u_ref"), log.f64s("u"));
    let last_moving = u_ref.iter().rposition(|v| *v != 0.0).expect("the controller drove the robot");
    assert!(u_ref[last_moving + 1..].iter().all(|v| *v == 0.0));
    assert!(u.last().unwrap().abs() < 1e-3, "robot at rest at the end: u = {}", u.last().unwrap());

    let out = std::process::Command::new(bin("controller")).args(["nodes", "--robot", &robot]).output().unwrap();
    let listed = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && listed.trim().is_empty(), "nodes left behind:\n{listed}");
}

#[test]
fn kill_9_of_the_controller_stops_the_robot_and_a_restart_reconnects() {
    let _g = LANES.alone();
    let dir = TempDir::new("kill-ctl");
    let robot = robot_id("killctl");
    let mut p = plant("plant", &robot, dir.path(), &[]);
    let mut c = controller("controller", &robot, dir.path(), &[]);
    c.wait_for("tracking started", Duration::from_secs(20));
    std::thread::sleep(Duration::from_secs(4));
    let killed_at = runtime::clock::monotonic_ns();
    c.kill9();
    p.wait_for("stopping the robot", Duration::from_secs(10));
    std::thread::sleep(Duration::from_secs(5));
    assert!(p.alive(), "plant must keep running");

    // the log so far: the zero reaches the wheels within 300 ms of the kill, measured from the
    // kill itself (the 250 ms timeout runs on the command's own age), then the robot decelerates
    let log = Csv::read(&dir.path().join("plant.csv"));
    let stop = stop_times(&log, killed_at).expect("a zero setpoint after the kill");
    eprintln!("kill -> zero at the wheels {:.1} ms, -> at rest {:?} ms", stop.to_zero_ms, stop.to_rest_ms);
    assert!(stop.to_zero_ms <= 300.0, "zero applied {:.1} ms after the kill", stop.to_zero_ms);
    assert!(stop.stays_zero, "the setpoint stays zero after the stop");
    assert!(stop.to_rest_ms.is_some_and(|r| r < 3000.0), "robot at rest within 3 s: {stop:?}");

    // restart: not refused (the dead publisher's slot is reclaimed), and drives again
    let rows_before = log.rows.len();
    let mut c2 = controller("controller2", &robot, dir.path(), &[]);
    c2.wait_for("tracking started", Duration::from_secs(20));
    std::thread::sleep(Duration::from_secs(2));
    assert!(c2.alive(), "{}", c2.stderr());
    c2.interrupt();
    assert_eq!(exit_code(&mut c2, Duration::from_secs(10)), 0, "{}", c2.stderr());
    p.interrupt();
    assert_eq!(exit_code(&mut p, Duration::from_secs(15)), 0, "{}", p.stderr());
    let log = Csv::read(&dir.path().join("plant.csv"));
    let u_ref = log.f64s("u_ref");
    assert!(u_ref[rows_before..].iter().any(|v| *v != 0.0), "the restarted controller drives the robot");
    assert_eq!(p.stderr().matches("command stream established").count(), 2, "{}", p.stderr());
    // the restarted controller continues the mission's reference (trajectory time from the
    // plant's session start), not from t = 0
    let t2 = Csv::read(&dir.path().join("controller2.csv")).f64s("t");
    let first = Csv::read(&dir.path().join("controller.csv")).f64s("t");
    assert!(
        t2[0] > first.last().unwrap() + 4.0,
        "restart at mission time {} (first run ended at {})",
        t2[0],
        first.last().unwrap()
    );
}

#[test]
fn kill_9_of_the_plant_is_reported_and_a_restarted_plant_is_tracked() {
    let _g = LANES.beside();
    let dir = TempDir::new("kill-plant");
    let robot = robot_id("killplant");
    let mut p = plant("plant", &robot, dir.path(), &[]);
    let mut c = controller("controller", &robot, dir.path(), &[]);
    c.wait_for("tracking started", Duration::from_secs(20));
    std::thread::sleep(Duration::from_secs(2));
    p.kill9();
    c.wait_for("no state for", Duration::from_secs(10));
    assert!(c.alive(), "controller must keep running");
    let steps_before = Csv::read(&dir.path().join("controller.csv")).rows.len();

    let mut p2 = plant("plant2", &robot, dir.path(), &[]);
    c.wait_for("states are arriving again", Duration::from_secs(20));
    std::thread::sleep(Duration::from_secs(2));
    c.interrupt();
    assert_eq!(exit_code(&mut c, Duration::from_secs(10)), 0, "{}", c.stderr());
    p2.interrupt();
    assert_eq!(exit_code(&mut p2, Duration::from_secs(15)), 0, "{}", p2.stderr());
    let tel = Csv::read(&dir.path().join("controller.csv"));
    assert!(tel.rows.len() > steps_before + 10, "controller kept answering the new plant");
    let answered = Csv::read(&dir.path().join("plant2.csv")).f64s("cmd_state_seq");
    assert!(answered.iter().any(|s| *s > 0.0), "the new plant received commands");
}

#[test]
fn a_second_controller_for_the_same_robot_is_refused() {
    let _g = LANES.beside();
    let dir = TempDir::new("second");
    let robot = robot_id("second");
    let mut a = controller("first", &robot, dir.path(), &[]);
    a.wait_for("waiting for the first state", Duration::from_secs(20));
    let mut b = controller("second", &robot, dir.path(), &[]);
    assert_eq!(exit_code(&mut b, Duration::from_secs(20)), 2, "{}", b.stderr());
    assert!(b.stderr().contains("already has a controller"), "{}", b.stderr());
    assert!(a.alive(), "the first controller is untouched");
    a.interrupt();
    assert_eq!(exit_code(&mut a, Duration::from_secs(10)), 0, "{}", a.stderr());
}

#[test]
fn two_robots_run_side_by_side_without_crosstalk() {
    let _g = LANES.beside();
    let dir = TempDir::new("two");
    let point = dir.path().join("point.toml");
    std::fs::write(
        &point,
        "name = \"point\"\nduration_s = 60.0\n[controller.kinematic]\nkx = 1.0\nky = 1.0\nlx = 0.3\nly = 0.3\n[trajectory]\nkind = \"point\"\nat = [0.2, 1.0]\n",
    )
    .unwrap();
    let (ra, rb) = (robot_id("robot-a"), robot_id("robot-b"));
    let mut pa = plant("plant-a", &ra, dir.path(), &[]);
    let mut pb = plant("plant-b", &rb, dir.path(), &["--config", path_str(&point)]);
    let mut ca = controller("ctl-a", &ra, dir.path(), &[]);
    let mut cb = controller("ctl-b", &rb, dir.path(), &["--config", path_str(&point)]);
    ca.wait_for("tracking started", Duration::from_secs(20));
    cb.wait_for("tracking started", Duration::from_secs(20));
    std::thread::sleep(Duration::from_secs(8));
    for c in [&mut ca, &mut cb] {
        c.interrupt();
        assert_eq!(exit_code(c, Duration::from_secs(10)), 0, "{}", c.stderr());
    }
    for p in [&mut pa, &mut pb] {
        p.interrupt();
        assert_eq!(exit_code(p, Duration::from_secs(15)), 0, "{}", p.stderr());
    }
    // every command a plant applied is one its own controller computed for that state
    for (plant_log, ctl_log) in [("plant-a", "ctl-a"), ("plant-b", "ctl-b")] {
        let pl = Csv::read(&dir.path().join(format!("{plant_log}.csv")));
        let cl = Csv::read(&dir.path().join(format!("{ctl_log}.csv")));
        let sent: std::collections::HashMap<u64, (f64, f64)> = cl
            .f64s("state_seq")
            .iter()
            .zip(cl.f64s("u_ref").iter().zip(cl.f64s("w_ref")))
            .map(|(s, (u, w))| (*s as u64, (*u, w)))
            .collect();
        let (seqs, us, ws) = (pl.f64s("cmd_state_seq"), pl.f64s("u_ref"), pl.f64s("w_ref"));
        let mut matched = 0;
        for i in 0..seqs.len() {
            if us[i] == 0.0 && ws[i] == 0.0 {
                continue; // a stop (timeout or final zero)
            }
            let sent = sent.get(&(seqs[i] as u64)).unwrap_or_else(|| {
                panic!("{plant_log} applied a command for state {} that {ctl_log} never sent", seqs[i])
            });
            assert_eq!(*sent, (us[i], ws[i]), "{plant_log} row {i}");
            matched += 1;
        }
        assert!(matched > 50, "{plant_log}: only {matched} commands");
    }
    // and robot b went to its point while robot a follows the eight
    let b = Csv::read(&dir.path().join("plant-b.csv"));
    let (x, y) = (b.f64s("x"), b.f64s("y"));
    let (xe, ye) = (*x.last().unwrap(), *y.last().unwrap());
    assert!(((xe - 0.2).powi(2) + (ye - 1.0).powi(2)).sqrt() < 0.15, "robot b ended at ({xe}, {ye})");
}

#[test]
fn a_stalled_time_scaled_plant_pauses_simulated_time_and_skips_no_period() {
    let _g = LANES.alone();
    let dir = TempDir::new("scaled-stall");
    let robot = robot_id("scaledstall");
    // 10 s of simulated time at 10x: 1 s of wall time, plus the stall
    let mut p = plant("plant", &robot, dir.path(), &["--time-scale", "10", "--duration-s", "10"]);
    p.wait_for("running in real time", Duration::from_secs(20));
    std::thread::sleep(Duration::from_millis(300));
    // the machine stalls for 0.5 s: 50 periods of simulated time
    p.signal(libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(500));
    p.signal(libc::SIGCONT);
    assert_eq!(exit_code(&mut p, Duration::from_secs(20)), 0, "{}", p.stderr());
    let err = p.stderr();
    assert!(err.contains("simulated time paused"), "{err}");
    assert!(err.contains("duration reached"), "{err}");
    let log = Csv::read(&dir.path().join("plant.csv"));
    let t = log.f64s("t");
    let gaps: Vec<(f64, f64)> =
        t.windows(2).filter(|w| (w[1] - w[0] - 0.1).abs() > 1e-6).map(|w| (w[0], w[1])).collect();
    assert!(gaps.is_empty(), "every row one period after the last: {gaps:?}");
    assert!(*t.last().unwrap() >= 10.0, "the run ended on simulated time: last row at {} s", t.last().unwrap());
}
