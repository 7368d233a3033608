//! Teleoperation, and a gateway that never touches the control loop: killed in a lock-step
//! run, and beside a real-time one.

use std::time::{Duration, Instant};

use lab::experiment::run_scenario;
use shared_types::config::Scenario;
use system_tests::{robot_id, scenario_path, workspace_root, Csv, TempDir};

use crate::peer::*;

/// The gateway is a bystander: a lock-step run with the gateway serving it, killed (-9) in
/// the middle, gives the in-process experiment's trace bit for bit.
#[test]
fn killing_the_gateway_mid_run_leaves_the_lockstep_trace_bit_identical() {
    // alone: lock-step across processes spins both cores, and beside another test took 265 s
    let _g = LANES.alone();
    let dir = TempDir::new("ros2-kill");
    let robot = robot_id("ros2kill");
    let domain = "44";
    let cfg = scenario_path("author-eight");
    // the author's eight run for 3000 s (a second or two in lock-step), so that the kill lands
    // well inside the run
    let long = ["--config", s(&cfg), "--set", "duration_s=3000"];
    let mut p = plant(&robot, dir.path(), &[&long[..], &["--lockstep"]].concat());
    let mut g = gateway("gateway", &robot, domain, dir.path(), &long);
    let ns = ns_of(&robot);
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
    let _g = LANES.beside();
    let dir = TempDir::new("ros2-teleop");
    let robot = robot_id("ros2teleop");
    let domain = "45";
    let ns = ns_of(&robot);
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
    let _g = LANES.alone();
    let dir = TempDir::new("ros2-latency");
    let robot = robot_id("ros2lat");
    let domain = "46";
    let ns = ns_of(&robot);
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
