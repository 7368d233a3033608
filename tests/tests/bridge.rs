//! The robot link as real processes: controller -> bridge-serial -> firmware emulator
//! (`arcos`) over a pseudo-terminal and over TCP. Same rules as processes.rs: event
//! mode, generous timeouts, one test at a time, every process reaped.

use std::path::Path;
use std::time::Duration;

use lab::experiment::run_scenario;
use shared_types::config::Scenario;
use system_tests::{bin, robot_id, stop_times, workspace_root, Csv, Lanes, Proc, TempDir};

/// Each test has its own robot and directory, so they run beside each other; alone: the stop-time and the stall tests (times measured against the watchdog's).
static LANES: Lanes = Lanes::new();

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// A free TCP port on loopback.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn emulator(name: &str, dir: &Path, port: &[&str], extra: &[&str]) -> Proc {
    let log = dir.join(format!("{name}.csv"));
    // the paper's robot behind the firmware, as the in-process simulation they are compared with
    let mut args = vec!["--motion", "paper", "--log", s(&log)];
    args.extend_from_slice(port);
    args.extend_from_slice(extra);
    Proc::spawn(name, &bin("arcos"), &args, dir)
}

fn bridge(name: &str, robot: &str, dir: &Path, port: &[&str], extra: &[&str]) -> Proc {
    let mut args = vec!["run", "--robot", robot];
    args.extend_from_slice(port);
    args.extend_from_slice(extra);
    Proc::spawn(name, &bin("bridge-serial"), &args, dir)
}

fn controller(name: &str, robot: &str, dir: &Path, extra: &[&str]) -> Proc {
    let log = dir.join(format!("{name}.csv"));
    let mut args = vec!["run", "--robot", robot, "--log", s(&log)];
    args.extend_from_slice(extra);
    Proc::spawn(name, &bin("controller"), &args, dir)
}

fn stop(p: &mut Proc) {
    p.interrupt();
    let st = p.wait_exit(Duration::from_secs(15)).unwrap_or_else(|| panic!("{} did not stop:\n{}", p.name, p.stderr()));
    assert_eq!(st.code(), Some(0), "{} exit {st}:\n{}", p.name, p.stderr());
}

fn mean_until(t: &[f64], v: &[f64], to: f64) -> f64 {
    let sel: Vec<f64> = t.iter().zip(v).filter(|(t, _)| **t <= to).map(|(_, v)| *v).collect();
    assert!(sel.len() > 10, "too few samples up to {to} s");
    sel.iter().sum::<f64>() / sel.len() as f64
}

fn in_process_mean(to: f64) -> f64 {
    let sc = Scenario { duration_s: to, windows: vec![], ..Default::default() };
    let r = run_scenario(&sc, &workspace_root()).unwrap().remove(0);
    r.samples.iter().map(|x| x.dist_error).sum::<f64>() / r.samples.len() as f64
}

/// Emulator on a pty in `dir`, bridge and controller for `robot`, tracking.
fn start_chain(dir: &TempDir, robot: &str) -> (Proc, Proc, Proc) {
    let tty = dir.path().join("robot-tty");
    let e = emulator("emulator", dir.path(), &["--pty", s(&tty)], &[]);
    e.wait_for("firmware emulator", Duration::from_secs(20));
    let b = bridge("bridge", robot, dir.path(), &["--pty", s(&tty)], &[]);
    let c = controller("controller", robot, dir.path(), &[]);
    c.wait_for("tracking started", Duration::from_secs(20));
    (e, b, c)
}

/// Runs controller -> bridge -> emulator for `secs` and checks tracking within 1.5x.
fn closed_loop(port_emu: &[&str], port_bridge: &[&str], dir: &TempDir, robot: &str, secs: u64) {
    let mut e = emulator("emulator", dir.path(), port_emu, &[]);
    e.wait_for("firmware emulator", Duration::from_secs(20));
    let mut b = bridge("bridge", robot, dir.path(), port_bridge, &[]);
    b.wait_for("robot connected", Duration::from_secs(20));
    let mut c = controller("controller", robot, dir.path(), &[]);
    c.wait_for("tracking started", Duration::from_secs(20));
    std::thread::sleep(Duration::from_secs(secs + 3));
    stop(&mut c);
    stop(&mut b);
    stop(&mut e);
    let tel = Csv::read(&dir.path().join("controller.csv"));
    let ours = mean_until(&tel.f64s("t"), &tel.f64s("dist_error"), secs as f64);
    let pure = in_process_mean(secs as f64);
    eprintln!("through the link: {ours:.4} m, pure simulation: {pure:.4} m, ratio {:.3}", ours / pure);
    assert!(ours <= 1.5 * pure, "through the link {ours:.4} m vs pure simulation {pure:.4} m");
    assert!(ours >= pure / 1.5, "suspiciously better than the simulation: {ours:.4} vs {pure:.4}");
    assert!(b.stderr().contains("bad checksum 0"), "{}", b.stderr());
    assert!(e.stderr().contains("session closed"), "the bridge closed cleanly:\n{}", e.stderr());
}

#[test]
fn closed_loop_over_a_pty_tracks_within_1_5x_of_the_simulation() {
    let _g = LANES.beside();
    let dir = TempDir::new("bridge-pty");
    let tty = dir.path().join("robot-tty");
    closed_loop(&["--pty", s(&tty)], &["--pty", s(&tty)], &dir, &robot_id("bridge-pty"), 30);
}

#[test]
fn closed_loop_over_tcp_tracks_within_1_5x_of_the_simulation() {
    let _g = LANES.beside();
    let dir = TempDir::new("bridge-tcp");
    let addr = format!("127.0.0.1:{}", free_port());
    closed_loop(&["--tcp", &addr], &["--tcp", &addr], &dir, &robot_id("bridge-tcp"), 15);
}

#[test]
fn odometry_survives_the_counter_wrap() {
    let _g = LANES.beside();
    let dir = TempDir::new("bridge-wrap");
    // p3dx units (0.485 mm): the 16-bit counters wrap at 15.89 m. Put the eight across it.
    let cfg = dir.path().join("wrap.toml");
    std::fs::write(
        &cfg,
        "name = \"wrap\"\nduration_s = 60.0\n[plant]\ninitial_h = [15.9, 0.0]\n[controller]\ninitial_estimate = { preset = \"p3dx-laser\" }\n[controller.adaptation]\nenabled = false\n[trajectory]\nkind = \"eight\"\nstart = [15.9, 0.0]\n",
    )
    .unwrap();
    let robot = robot_id("wrap");
    let tty = dir.path().join("robot-tty");
    let mut e = emulator("emulator", dir.path(), &["--pty", s(&tty)], &["--subclass", "p3dx", "--config", s(&cfg)]);
    e.wait_for("firmware emulator", Duration::from_secs(20));
    // the controller waits for the first state before the bridge connects: trajectory time
    // counts from the robot side's session start, so a controller that came up late (a busy
    // host) would start behind its reference and not compare with the pure simulation
    let mut c = controller("controller", &robot, dir.path(), &["--config", s(&cfg)]);
    c.wait_for("waiting for the first state", Duration::from_secs(20));
    let mut b = bridge("bridge", &robot, dir.path(), &["--pty", s(&tty)], &[]);
    b.wait_for("robot connected", Duration::from_secs(20));
    assert!(b.stderr().contains("dist_conv=0.485"), "{}", b.stderr());
    c.wait_for("tracking started", Duration::from_secs(20));
    std::thread::sleep(Duration::from_secs(14));
    stop(&mut c);
    stop(&mut b);
    stop(&mut e);
    let tel = Csv::read(&dir.path().join("controller.csv"));
    let (x, y, err) = (tel.f64s("x"), tel.f64s("y"), tel.f64s("dist_error"));
    let wrap_m = 32768.0 * 0.485 / 1000.0;
    assert!(
        x.iter().any(|v| *v > wrap_m + 0.05) && x.iter().any(|v| *v < wrap_m - 0.05),
        "the robot crossed {wrap_m} m"
    );
    for i in 1..x.len() {
        let step = ((x[i] - x[i - 1]).powi(2) + (y[i] - y[i - 1]).powi(2)).sqrt();
        assert!(step < 0.2, "pose jumped {step} m between samples {} and {i}", i - 1);
    }
    // tracking across the wrap is as good as the pure simulation of the same scenario
    let t = tel.f64s("t");
    let ours = mean_until(&t, &err, 12.0);
    let mut sc = Scenario::load(&cfg).unwrap();
    sc.duration_s = 12.0;
    let r = run_scenario(&sc, dir.path()).unwrap().remove(0);
    let pure = r.samples.iter().map(|x| x.dist_error).sum::<f64>() / r.samples.len() as f64;
    eprintln!("across the wrap: {ours:.4} m, pure simulation: {pure:.4} m, ratio {:.3}", ours / pure);
    assert!(ours <= 1.5 * pure && ours >= pure / 1.5, "across the wrap {ours:.4} m vs pure simulation {pure:.4} m");
}

#[test]
fn a_killed_emulator_is_reported_and_the_bridge_reconnects_when_it_returns() {
    let _g = LANES.beside();
    let dir = TempDir::new("bridge-kill-emu");
    let robot = robot_id("killemu");
    let tty = dir.path().join("robot-tty");
    let (mut e, mut b, mut c) = start_chain(&dir, &robot);
    std::thread::sleep(Duration::from_secs(2));
    e.kill9();
    // "robot link lost" or "robot link closed"
    b.wait_for("robot link", Duration::from_secs(10));
    // no SIP, no state: the controller sees the silence instead of stale states
    c.wait_for("no state for", Duration::from_secs(10));
    let states_before = Csv::read(&dir.path().join("controller.csv")).rows.len();
    std::thread::sleep(Duration::from_secs(2));
    assert!(b.alive() && c.alive());
    let e2 = emulator("emulator2", dir.path(), &["--pty", s(&tty)], &[]);
    e2.wait_for("firmware emulator", Duration::from_secs(20));
    c.wait_for("states are arriving again", Duration::from_secs(30));
    std::thread::sleep(Duration::from_secs(2));
    assert_eq!(b.stderr().matches("robot connected").count(), 2, "{}", b.stderr());
    stop(&mut c);
    stop(&mut b);
    let log = Csv::read(&dir.path().join("controller.csv"));
    let rows = log.rows.len();
    assert!(rows > states_before + 10, "tracking resumed: {states_before} -> {rows}");
    // the new emulator's odometry starts at the origin: flagged, and the frame is carried over,
    // so the robot's point h does not jump to the origin (the reference, on the mission's clock,
    // moved on during the outage: that error is real and is tracked out)
    assert!(c.stderr().contains("odometry was reset"), "{}", c.stderr());
    let (x, y) = (log.f64s("x"), log.f64s("y"));
    let jump = (x[states_before] - x[states_before - 1]).hypot(y[states_before] - y[states_before - 1]);
    assert!(jump < 0.1, "h moved {jump:.3} m across the reconnect (frame not carried over)");
    assert!(c.stderr().contains("states are arriving again"), "{}", c.stderr());
    drop(e2);
}

#[test]
fn a_killed_controller_stops_the_robot_within_the_watchdog_time() {
    let _g = LANES.alone();
    let dir = TempDir::new("bridge-kill-ctl");
    let robot = robot_id("killctlb");
    let (mut e, mut b, mut c) = start_chain(&dir, &robot);
    std::thread::sleep(Duration::from_secs(4));
    let killed_at = runtime::clock::monotonic_ns();
    c.kill9();
    b.wait_for("no fresh command", Duration::from_secs(5));
    std::thread::sleep(Duration::from_secs(4));
    assert!(b.alive() && e.alive());
    // the firmware's wheel setpoint is zero within 300 ms of the kill: the bridge's 250 ms
    // watchdog on the command's age, then one write over the serial line
    let log = Csv::read(&dir.path().join("emulator.csv"));
    let st = stop_times(&log, killed_at).expect("a zero setpoint after the kill");
    eprintln!("kill -> zero at the wheels {:.1} ms, -> at rest {:?} ms", st.to_zero_ms, st.to_rest_ms);
    assert!(st.to_zero_ms <= 300.0, "zero setpoint {:.1} ms after the kill", st.to_zero_ms);
    assert!(st.stays_zero, "setpoint stays zero after the kill");
    assert!(st.to_rest_ms.is_some_and(|r| r < 3000.0), "robot at rest within 3 s: {st:?}");
    stop(&mut b);
    stop(&mut e);
}

/// Issue 18: a bridge stopped for 6 s (SIGSTOP) on a TCP link, then continued, read the SIPs
/// waiting in its socket only after it had declared the link lost, and reconnected. It reads
/// them first now: no loss, no reconnection.
#[test]
fn a_bridge_back_from_a_stall_reads_what_waits_before_judging_the_link() {
    let _g = LANES.alone();
    let dir = TempDir::new("bridge-stall");
    let robot = robot_id("bridge-stall");
    let addr = format!("127.0.0.1:{}", free_port());
    let mut e = emulator("emulator", dir.path(), &["--tcp", &addr], &[]);
    e.wait_for("firmware emulator", Duration::from_secs(20));
    let mut b = bridge("bridge", &robot, dir.path(), &["--tcp", &addr], &[]);
    b.wait_for("robot connected", Duration::from_secs(20));
    std::thread::sleep(Duration::from_secs(1));
    b.signal(libc::SIGSTOP);
    std::thread::sleep(Duration::from_secs(6));
    b.signal(libc::SIGCONT);
    std::thread::sleep(Duration::from_secs(2));
    stop(&mut b);
    stop(&mut e);
    let err = b.stderr();
    assert!(!err.contains("link lost") && !err.contains("reconnecting"), "the link was judged by its silence:\n{err}");
    assert!(err.contains("back from a stall"), "{err}");
    assert_eq!(err.matches("robot connected").count(), 1, "no reconnection:\n{err}");
}
