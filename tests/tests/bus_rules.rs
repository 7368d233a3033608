//! The bus rules the safety layers rest on, checked with a harness that plays one side over the
//! real iceoryx2 services and the real other process:
//! - the controller publishes a zero command when states stop (safety layer 1);
//! - a late controller gets the current state at once (state history 1);
//! - a restarted plant never acts on an old command (command history 0);
//! - a wait for an event returns within its timeout, however short;
//! - a wait over many robots' wake-ups names the ones that woke it;
//! - a tool joining mid-period is connected before the plant's next tick, not in its send.

use std::sync::Mutex;
use std::time::{Duration, Instant};

use runtime::clock::monotonic_ns;
use runtime::Bus;
use shared_types::{RobotState, VelocityCommand};
use system_tests::{bin, robot_id, Csv, Proc, TempDir};

static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn state(seq: u64) -> RobotState {
    RobotState { timestamp_ns: monotonic_ns(), seq, ..Default::default() }
}

/// Waits up to `limit` for a command answering `seq` (or any, with None).
fn command_for(sub: &runtime::bus::CommandSubscriber, seq: Option<u64>, limit: Duration) -> Option<VelocityCommand> {
    let t = Instant::now();
    while t.elapsed() < limit {
        while let Some(c) = sub.receive().unwrap() {
            if seq.is_none_or(|s| c.state_seq == s) {
                return Some(c);
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    None
}

#[test]
fn the_controller_publishes_a_zero_command_when_states_stop() {
    let _g = serial();
    let dir = TempDir::new("bus-state-timeout");
    let robot = robot_id("statetimeout");
    let bus = Bus::open(&robot, "harness").unwrap();
    let (state_pub, ready) = (bus.state_publisher().unwrap(), bus.state_ready_notifier().unwrap());
    let cmd_sub = bus.command_subscriber(8).unwrap();
    let c = Proc::spawn("controller", &bin("controller"), &["run", "--robot", &robot], dir.path());
    // play the robot at 10 Hz until the controller answers, then go silent
    let mut seq = 0;
    let mut answered = false;
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(30) && !answered {
        seq += 1;
        state_pub.send(state(seq)).unwrap();
        ready.notify().unwrap();
        answered = command_for(&cmd_sub, Some(seq), Duration::from_millis(100)).is_some_and(|c| c.u_ref != 0.0);
    }
    assert!(answered, "the controller drives: {}", c.stderr());
    for _ in 0..5 {
        seq += 1;
        state_pub.send(state(seq)).unwrap();
        ready.notify().unwrap();
        command_for(&cmd_sub, Some(seq), Duration::from_millis(100)).expect("answers while states come");
    }
    let silent_from = monotonic_ns();
    let zero = command_for(&cmd_sub, None, Duration::from_secs(2)).expect("a command after the silence");
    let after_ms = (monotonic_ns() - silent_from) as f64 / 1e6;
    assert_eq!((zero.u_ref, zero.w_ref), (0.0, 0.0), "{zero:?}");
    // default state timeout: 2.5 periods of 100 ms
    assert!((200.0..=400.0).contains(&after_ms), "zero command {after_ms:.0} ms after the last state");
    c.wait_for("publishing a zero command", Duration::from_secs(2));
}

#[test]
fn a_late_controller_gets_the_current_state_at_once() {
    let _g = serial();
    let dir = TempDir::new("bus-late-controller");
    let robot = robot_id("latectl");
    let bus = Bus::open(&robot, "harness").unwrap();
    let (state_pub, ready) = (bus.state_publisher().unwrap(), bus.state_ready_notifier().unwrap());
    let cmd_sub = bus.command_subscriber(8).unwrap();
    // one state, published before any controller exists, and never again
    state_pub.send(state(7)).unwrap();
    ready.notify().unwrap();
    let c = Proc::spawn("controller", &bin("controller"), &["run", "--robot", &robot], dir.path());
    // wait like a plant in lock-step waiting for its answer: connect newcomers, send nothing
    let t = Instant::now();
    let mut answer = None;
    while answer.is_none() && t.elapsed() < Duration::from_secs(30) {
        state_pub.update_connections().unwrap();
        answer = command_for(&cmd_sub, Some(7), Duration::from_millis(10));
    }
    assert!(answer.is_some(), "the late controller answered the state published before it: {}", c.stderr());
}

#[test]
fn a_restarted_plant_never_acts_on_an_old_command() {
    let _g = serial();
    let dir = TempDir::new("bus-old-command");
    let robot = robot_id("oldcmd");
    let bus = Bus::open(&robot, "harness").unwrap();
    let cmd_pub = bus.command_publisher().unwrap();
    let cmd_ready = bus.command_ready_notifier().unwrap();
    // a driving command answering the first state a plant will publish, sent before the plant
    // exists: with command history 0 it must never reach the plant
    let old = VelocityCommand { timestamp_ns: monotonic_ns(), seq: 1, state_seq: 1, u_ref: 0.5, w_ref: 0.3 };
    cmd_pub.send(old).unwrap();
    cmd_ready.notify().unwrap();
    let log = dir.path().join("plant.csv");
    let mut p = Proc::spawn(
        "plant",
        &bin("plant-sim"),
        &["run", "--robot", &robot, "--log", log.to_str().unwrap()],
        dir.path(),
    );
    p.wait_for("plant-sim running", Duration::from_secs(30));
    std::thread::sleep(Duration::from_secs(2));
    p.interrupt();
    p.wait_exit(Duration::from_secs(15)).expect("plant stops");
    let rows = Csv::read(&log);
    assert!(rows.rows.len() >= 10, "the plant ran: {} rows", rows.rows.len());
    assert!(rows.f64s("u_ref").iter().all(|v| *v == 0.0), "the old command was applied:\n{}", p.stderr());
    assert!(!p.stderr().contains("command stream established"), "{}", p.stderr());
}

#[test]
fn the_janitor_removes_a_killed_peers_resources_outside_the_loop() {
    let _g = serial();
    let dir = TempDir::new("janitor");
    let robot = robot_id("janitor");
    let janitor = runtime::bus::Janitor::start(&robot, "test", Duration::from_millis(200)).unwrap();
    let mut c = Proc::spawn("controller", &bin("controller"), &["run", "--robot", &robot], dir.path());
    c.wait_for("waiting for the first state", Duration::from_secs(20));
    assert_eq!(janitor.take_dead(), 0, "nobody died yet");
    c.kill9();
    let t = Instant::now();
    let mut dead = 0;
    while dead == 0 && t.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(50));
        dead += janitor.take_dead();
    }
    assert_eq!(dead, 1, "the killed controller's node was found dead and removed");
    // its publisher slot is free again: a new controller starts
    let c2 = Proc::spawn("controller2", &bin("controller"), &["run", "--robot", &robot], dir.path());
    c2.wait_for("waiting for the first state", Duration::from_secs(20));
}

#[test]
fn a_wait_of_under_a_microsecond_returns_when_no_peer_is_left() {
    // iceoryx2 0.10 truncates a listener's timeout to whole microseconds and a zero socket
    // timeout blocks until the next notification: a plant whose controller had stopped once
    // waited there for good. Every wait returns within its timeout (rounded up to 1 us).
    let robot = robot_id("subus");
    let (done_tx, done) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let bus = Bus::open(&robot, "waiter").unwrap();
        let listener = bus.command_ready_listener().unwrap();
        for ns in [0, 1, 500, 999, 1_000, 1_500] {
            let t = Instant::now();
            let woke = listener.wait(Duration::from_nanos(ns)).unwrap();
            let _ = done_tx.send((ns, woke, t.elapsed()));
        }
    });
    for ns in [0, 1, 500, 999, 1_000, 1_500] {
        let (n, woke, took) = done
            .recv_timeout(Duration::from_secs(5))
            .unwrap_or_else(|_| panic!("a wait of {ns} ns with no notifier did not return within 5 s"));
        assert_eq!(n, ns);
        assert!(!woke, "nobody notified");
        assert!(took < Duration::from_secs(1), "a wait of {ns} ns took {took:?}");
    }
}

/// Issue 18: a stray publisher's absurd commands (1e308, -f64::MAX), answering the current
/// state, drove the robot at full speed (clamped to the limits). Now they are a fault: the
/// plant brings the robot to rest along its limits, counts them in its diagnostics, and only
/// a plausible command moves it again; commands stamped from another clock are dropped.
#[test]
fn absurd_or_misstamped_commands_from_a_stray_publisher_stop_the_robot() {
    let _g = serial();
    let dir = TempDir::new("bus-absurd");
    let robot = robot_id("absurd");
    let log = dir.path().join("plant.csv");
    let mut p = Proc::spawn(
        "plant",
        &bin("plant-sim"),
        &["run", "--robot", &robot, "--log", log.to_str().unwrap()],
        dir.path(),
    );
    p.wait_for("plant-sim running", Duration::from_secs(30));
    let bus = Bus::open(&robot, "stray").unwrap();
    let (cmd_pub, cmd_ready) = (bus.command_publisher().unwrap(), bus.command_ready_notifier().unwrap());
    let states = bus.state_subscriber(1).unwrap();
    let diag = bus.diagnostics_subscriber(64).unwrap();
    // answer every state with (u, w) stamped by `stamp` for `secs`
    let drive = |u: f64, stamp: &dyn Fn() -> u64, secs: f64| {
        let t = std::time::Instant::now();
        let mut last = 0;
        while t.elapsed().as_secs_f64() < secs {
            if let (Some(s), _) = states.latest().unwrap() {
                if s.seq != last {
                    last = s.seq;
                    let c =
                        VelocityCommand { timestamp_ns: stamp(), seq: s.seq, state_seq: s.seq, u_ref: u, w_ref: 0.0 };
                    cmd_pub.send(c).unwrap();
                    cmd_ready.notify().unwrap();
                }
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    };
    drive(0.5, &monotonic_ns, 3.0);
    let mark = monotonic_ns();
    drive(1e308, &monotonic_ns, 1.5);
    drive(-f64::MAX, &monotonic_ns, 1.5);
    let resumed = monotonic_ns();
    drive(0.3, &monotonic_ns, 2.0);
    let stamped = monotonic_ns();
    drive(0.6, &|| u64::MAX, 1.0);
    drive(0.6, &|| 0, 1.0);
    std::thread::sleep(Duration::from_secs(5));
    let (d, _) = diag.latest().unwrap();
    p.interrupt();
    p.wait_exit(Duration::from_secs(15)).expect("plant stops");
    let rows = Csv::read(&log);
    let (mono, u, u_ref) = (rows.f64s("mono_ns"), rows.f64s("u"), rows.f64s("u_ref"));
    let mono = &mono;
    let during = |from: u64, to: u64| (0..mono.len()).filter(move |&i| mono[i] >= from as f64 && mono[i] < to as f64);
    let peak_before = during(0, mark).map(|i| u[i]).fold(0.0, f64::max);
    assert!(peak_before > 0.45, "driven at 0.5 m/s first: {peak_before}");
    // the absurd commands (from the first state they answer on): zero at the wheels,
    // decelerating, never faster
    let first = mark + 150_000_000;
    assert!(during(first, resumed).all(|i| u_ref[i] == 0.0 && u[i] <= peak_before + 1e-9), "{}", p.stderr());
    let rest = during(mark, resumed).find(|&i| u[i].abs() < 1e-3).expect("brought to rest");
    // 0.3 m/s^2 down to eq. (1)'s own decay (tau = theta_1 / theta_4, about 0.26 s), then that decay
    let at = (mono[rest] - mark as f64) / 1e9;
    assert!(at < 3.0, "at rest along the deceleration: {at:.2} s");
    assert!(during(resumed, stamped).any(|i| u_ref[i] == 0.3), "a plausible command moves it again");
    // the misstamped ones never acted
    assert!(during(stamped + 200_000_000, u64::MAX).all(|i| u_ref[i] != 0.6), "a misstamped command acted");
    let d = d.expect("the plant publishes its diagnostics");
    assert!(d.implausible_commands >= 20 && d.misstamped_commands >= 15, "{d:?}");
    assert!(p.stderr().contains("implausible command"), "{}", p.stderr());
}

/// The recorder's wait over many robots (`runtime::bus::WakeSet`): it says which robot woke
/// it, drains that wake-up (the next wait blocks again), and times out when none came.
#[test]
fn a_wake_set_names_the_robots_whose_states_woke_it() {
    let _g = serial();
    let robots: Vec<String> = (0..3).map(|i| robot_id(&format!("wakeset{i}"))).collect();
    let buses: Vec<Bus> = robots.iter().map(|r| Bus::open(r, "harness").unwrap()).collect();
    let notifiers: Vec<_> = buses.iter().map(|b| b.records_ready_notifier().unwrap()).collect();
    let listeners: Vec<_> = buses.iter().map(|b| b.records_ready_listener().unwrap()).collect();
    let set = runtime::bus::WakeSet::new().unwrap();
    let attached = set.attach(&listeners).unwrap();
    assert_eq!(attached.len(), 3);
    let woke = |timeout_ms: u64| {
        let mut v = vec![];
        let t = Instant::now();
        let n = attached.wait(Duration::from_millis(timeout_ms), |i| v.push(i)).unwrap();
        assert_eq!(n, v.len());
        v.sort();
        (v, t.elapsed())
    };
    // nothing notified: the wait ends at its timeout, naming no one
    let (v, took) = woke(50);
    assert!(v.is_empty() && took >= Duration::from_millis(45), "{v:?} after {took:?}");
    // robot 1 notified (three times): robot 1, once; its notifications drained
    for _ in 0..3 {
        notifiers[1].notify().unwrap();
    }
    let (v, took) = woke(1000);
    assert_eq!(v, vec![1], "robot 1 woke it");
    assert!(took < Duration::from_millis(500), "at once, not at the timeout: {took:?}");
    let (v, _) = woke(50);
    assert!(v.is_empty(), "drained: the next wait blocks ({v:?})");
    // robots 0 and 2: both named (in one wait or two)
    notifiers[0].notify().unwrap();
    notifiers[2].notify().unwrap();
    let (mut v, _) = woke(1000);
    if v.len() < 2 {
        v.extend(woke(1000).0);
        v.sort();
    }
    assert_eq!(v, vec![0, 2]);
}

/// Issue 28: a tool that joins mid-period is connected by the plant before its next tick
/// (`runtime::bus::ConnectAhead`, 1 ms ahead), not inside the next state's send, whose time
/// counts in the state-to-command latency. A state subscriber made 3 ms after a state gets the
/// history sample before the next state is stamped; connected in the send (as before), it
/// got it after.
#[test]
fn a_tool_joining_mid_period_is_connected_before_the_plants_next_tick() {
    let _g = serial();
    let dir = TempDir::new("bus-connect-ahead");
    let robot = robot_id("connectahead");
    let mut c = Proc::spawn("controller", &bin("controller"), &["run", "--robot", &robot, "--idle"], dir.path());
    c.wait_for("waiting for the first state", Duration::from_secs(30));
    // 50 ms periods (the lead is still 1 ms): a port creation that takes several ms (19 of 20
    // took over 5.5 ms in a CI run at 10 ms periods) still ends well before the lead
    let plant_args = ["run", "--robot", &robot, "--time-scale", "1", "--period-ms", "50", "--duration-s", "60"];
    let mut p = Proc::spawn("plant-sim", &bin("plant-sim"), &plant_args, dir.path());
    p.wait_for("plant-sim running", Duration::from_secs(30));
    let bus = Bus::open(&robot, "harness").unwrap();
    let grid = bus.state_subscriber(64).unwrap();
    // the first state the grid sees stamped after `after`
    let next_state = |after: u64| -> RobotState {
        let t = Instant::now();
        loop {
            while let Some(s) = grid.receive().unwrap() {
                if s.timestamp_ns > after {
                    return s;
                }
            }
            assert!(t.elapsed() < Duration::from_secs(10), "the plant publishes: {}", p.stderr());
            std::thread::sleep(Duration::from_micros(100));
        }
    };
    let (mut counted, mut in_the_lead, mut in_the_send) = (0, 0, vec![]);
    for round in 0..20 {
        let s0 = next_state(monotonic_ns());
        runtime::clock::sleep_until_ns(s0.timestamp_ns + 3_000_000);
        let tool = bus.state_subscriber(1).unwrap();
        let made = monotonic_ns();
        let t = Instant::now();
        let got_at = loop {
            if tool.receive().unwrap().is_some() {
                break monotonic_ns();
            }
            assert!(t.elapsed() < Duration::from_secs(10), "the new subscriber gets a state");
            std::thread::sleep(Duration::from_micros(50));
        };
        let s1 = next_state(s0.timestamp_ns);
        // made within the lead (a slow port creation): connected in the send, as it may be
        if made + 1_500_000 > s1.timestamp_ns {
            in_the_lead += 1;
            continue;
        }
        counted += 1;
        if got_at >= s1.timestamp_ns {
            in_the_send.push(format!(
                "join {round}: made {:.2} ms after a state, connected {:.2} ms after it, the next state stamped at {:.2} ms",
                (made - s0.timestamp_ns) as f64 / 1e6,
                (got_at - s0.timestamp_ns) as f64 / 1e6,
                (s1.timestamp_ns - s0.timestamp_ns) as f64 / 1e6
            ));
        }
    }
    eprintln!(
        "{} of {counted} joins connected before the next tick; {in_the_lead} made within the lead; in the send:\n{}",
        counted - in_the_send.len(),
        in_the_send.join("\n")
    );
    assert!(counted >= 10, "only {counted} of 20 joins were made before the lead");
    // every join used to be connected in the send; now one in twenty was, once, in a CI run
    // (join 4 of 20: made 8.45 ms after a state, connected 50.02 ms after it, the next state
    // at 50.00 ms; cause not found, see issue 28's note): at most a quarter may be
    assert!(
        4 * in_the_send.len() <= counted,
        "{} of {counted} joins were connected in the next state's send:\n{}",
        in_the_send.len(),
        in_the_send.join("\n")
    );
    p.interrupt();
    c.interrupt();
    p.wait_exit(Duration::from_secs(10));
    c.wait_exit(Duration::from_secs(10));
}
