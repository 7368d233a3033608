//! A counting global allocator shows that a control step (controller and plant) allocates
//! nothing, with every option on and a CSV trajectory; so do a runtime mission, a snapshot and
//! the live view's conversion of messages.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

use controller::Controller;
use plant_sim::Plant;
use shared_types::config::{
    DeadZoneConfig, DerivativeKind, LoadConfig, NoiseConfig, PlantModel, Predictor, Quantization, RampConfig, Scenario,
    TrajectoryConfig, UpdateLaw,
};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    /// Allocations made by this thread (the test harness's own threads allocate as they report).
    static MINE: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

fn count() {
    ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    let _ = MINE.try_with(|c| c.set(c.get() + 1));
}

/// This thread's allocations so far.
fn mine() -> u64 {
    MINE.with(|c| c.get())
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        System.realloc(ptr, layout, new_size)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// The tests take turns (each counts its own thread's allocations; this keeps them apart in time
/// too).
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn count_steps(scenario: &Scenario, derivative: DerivativeKind, steps: u64) -> u64 {
    let mut cfg = scenario.controller.clone();
    cfg.derivative.kind = derivative;
    cfg.adaptation.start_s = 0.0;
    let dir = std::env::temp_dir();
    let mut ctl = Controller::new(&cfg, &scenario.trajectory, &dir).unwrap();
    let mut plant = Plant::new(&scenario.plant, cfg.a).unwrap();
    let period_ns = 100_000_000u64;
    // warm up (first-step paths)
    for k in 0..3 {
        let s = plant.measure(k * period_ns);
        let c = ctl.step(k * period_ns, &s);
        plant.step(0.1, &c);
    }
    let before = mine();
    for k in 3..3 + steps {
        let s = plant.measure(k * period_ns);
        let c = ctl.step(k * period_ns, &s);
        plant.step(0.1, &c);
    }
    mine() - before
}

#[test]
fn a_control_step_allocates_nothing() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // the counter does count
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let v = std::hint::black_box(vec![1u8; 64]);
    assert!(ALLOCATIONS.load(Ordering::Relaxed) > before && mine() > 0);
    drop(v);

    let csv = std::env::temp_dir().join(format!("alloc-test-{}.csv", std::process::id()));
    let mut text = String::from("t,x,y\n");
    for k in 0..=300 {
        let t = k as f64;
        text += &format!("{t},{},{}\n", (0.05 * t).sin(), (0.05 * t).cos() - 1.0);
    }
    std::fs::write(&csv, text).unwrap();

    let mut s = Scenario::default();
    s.plant.noise = Some(NoiseConfig::default());
    s.plant.delay_periods = 2;
    s.plant.ramp = Some(RampConfig::default());
    s.plant.dead_zone = Some(DeadZoneConfig { u: 0.001, w: 0.001 });
    s.plant.load = Some(LoadConfig { at_s: 5.0, ..Default::default() });
    for traj in [TrajectoryConfig::default(), TrajectoryConfig::Csv { path: csv.clone() }] {
        s.trajectory = traj;
        for kind in [DerivativeKind::Backward, DerivativeKind::Filtered, DerivativeKind::Analytic] {
            let n = count_steps(&s, kind, 2000);
            assert_eq!(n, 0, "{kind:?} on {:?}: {n} allocations in 2000 steps", s.trajectory);
        }
    }
    // the robust law with its delay pairing and predictor, on the servo plant with both delays
    // and quantisation: the history is a fixed ring, the plant's queues are sized at setup
    s.trajectory = TrajectoryConfig::default();
    s.controller.adaptation.law = UpdateLaw::Robust;
    s.controller.adaptation.robust.delay_s = 0.2;
    s.controller.adaptation.robust.dead_zone = 0.001;
    s.controller.adaptation.robust.normalization = 0.5;
    s.plant.model = PlantModel::Servo;
    s.plant.command_delay_s = 0.15;
    s.plant.measurement_delay_s = 0.05;
    s.plant.quantize = Quantization::MmDeg;
    for predictor in [Predictor::Model, Predictor::Servo] {
        s.controller.adaptation.robust.predictor = predictor;
        let n = count_steps(&s, DerivativeKind::Backward, 2000);
        assert_eq!(n, 0, "robust law, {predictor:?} predictor: {n} allocations in 2000 steps");
    }
    // no delay configured: the delay is estimated online (and the predictor follows it)
    s.controller.adaptation.robust.delay_s = 0.0;
    s.controller.adaptation.robust.predictor = Predictor::Model;
    let n = count_steps(&s, DerivativeKind::Backward, 2000);
    assert_eq!(n, 0, "robust law, delay estimated online: {n} allocations in 2000 steps");
    let _ = std::fs::remove_file(csv);
}

#[test]
fn following_a_runtime_mission_allocates_nothing_per_step() {
    use shared_types::mission::{op, MissionRequest, MissionSpec, PathSpec};
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let s = Scenario::default();
    let mut ctl = Controller::new(&s.controller, &s.trajectory, std::path::Path::new(".")).unwrap().without_mission();
    let mut plant = Plant::new(&s.plant, s.controller.a).unwrap();
    let mut step = |ctl: &mut Controller, k: u64| {
        let st = plant.measure(k * 100_000_000);
        let c = ctl.step(k * 100_000_000, &st);
        std::hint::black_box(ctl.mission_status(k));
        plant.step(0.1, &c);
    };
    step(&mut ctl, 0);
    let square = MissionSpec {
        path: Some(PathSpec { waypoints: vec![vec![1.0, 0.0], vec![1.0, 1.0], vec![0.0, 1.0], vec![0.0, 0.0]] }),
        ..Default::default()
    };
    // accepting and starting a mission allocates (the reference is built then), once
    assert_eq!(ctl.handle_request(&MissionRequest::send(1, &square).unwrap()).accepted, 1);
    for k in 1..4 {
        step(&mut ctl, k);
    }
    let before = mine();
    for k in 4..200 {
        step(&mut ctl, k);
    }
    // a pause and a resume change the time map, nothing else
    assert_eq!(ctl.handle_request(&MissionRequest::simple(2, op::PAUSE)).accepted, 1);
    for k in 200..260 {
        step(&mut ctl, k);
    }
    assert_eq!(ctl.handle_request(&MissionRequest::simple(3, op::RESUME)).accepted, 1);
    for k in 260..320 {
        step(&mut ctl, k);
    }
    let n = mine() - before;
    assert_eq!(n, 0, "{n} allocations while following, pausing and resuming a path");
    // a snapshot of the controller with the mission in force goes into a buffer made before
    let mut buf = vec![0u8; shared_types::messages::SNAPSHOT_BYTES];
    let before = mine();
    let used = ctl.snapshot_into(&mut buf).expect("fits");
    let n = mine() - before;
    assert_eq!(n, 0, "{n} allocations writing a snapshot of {used} bytes");
    assert!(used > 100);
}

/// The live view's per-message path (`viewer`): each record converted to its channels' JSON in
/// one reused buffer, the latency pairing in its fixed ring, the reference path thinned in
/// place and served once a second. Once warm, hours of messages allocate nothing.
#[test]
fn the_live_views_messages_allocate_nothing_once_warm() {
    use recorder::channels::{reference_path, Converter, Messages, PathTrace};
    use recorder::record::Record;
    use shared_types::{Diagnostics, RobotState, Telemetry, VelocityCommand};
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut conv = Converter::new(0.15, ros2_msgs::odometry::TimeMap::new(0, 0));
    let mut msgs = Messages::with_capacity(64, 16 * 1024);
    let mut path = PathTrace::new(4096);
    let mut path_msg = Messages::with_capacity(1, 256 * 1024);
    let mut sent = 0usize;
    let mut cycle = |k: u64, conv: &mut Converter, msgs: &mut Messages, path: &mut PathTrace| {
        let t = k * 100_000_000;
        msgs.clear();
        let s = RobotState { seq: k, timestamp_ns: t, x: (k as f64 * 0.01).sin(), psi: 0.3, ..Default::default() };
        let c = VelocityCommand { seq: k, state_seq: k, timestamp_ns: t + 900, u_ref: 0.2, ..Default::default() };
        let tel = Telemetry {
            state_seq: k,
            timestamp_ns: t + 950,
            compute_ns: 800,
            h_d: [k as f64 * 1e-3, 1.0 / (k as f64 + 1.0)],
            theta_hat: [0.2, 0.2, -0.001, 1.0, 0.003, 1.1],
            ..Default::default()
        };
        let d = Diagnostics { timestamp_ns: t + 990, battery_v: 12.5, packets: k, ..Default::default() };
        for r in [
            Record::State { rx_ns: t + 10, msg: s },
            Record::Command { rx_ns: t + 1000, msg: c },
            Record::Telemetry { rx_ns: t + 1010, msg: tel },
            Record::Diagnostics { rx_ns: t + 1020, msg: d },
        ] {
            if let Record::Telemetry { msg, .. } = &r {
                path.push(msg.h_d);
            }
            conv.convert(&r, msgs);
        }
        for (_, _, _, bytes) in msgs.iter() {
            sent += std::hint::black_box(bytes).len();
        }
        if k.is_multiple_of(10) {
            path_msg.clear();
            reference_path(path.points(), t, &ros2_msgs::odometry::TimeMap::new(0, 0), &mut path_msg);
            std::hint::black_box(path_msg.iter().count());
        }
        msgs.len()
    };
    // warm: the buffers reach a cycle's size, the path trace its room (and halves once)
    for k in 0..5000 {
        cycle(k, &mut conv, &mut msgs, &mut path);
    }
    let before = mine();
    let mut n_msgs = 0;
    for k in 5000..20_000 {
        n_msgs += cycle(k, &mut conv, &mut msgs, &mut path);
    }
    let n = mine() - before;
    assert_eq!(n, 0, "{n} allocations for {n_msgs} messages");
    assert_eq!(n_msgs, 15_000 * 7, "pose, state, cmd, reference pose, telemetry, latency, diagnostics per cycle");
}

/// Issue 24: the robot side's period with a world and the collision guard (plant-sim's core:
/// the walls, the sonar firing, contact, the ranges, the guard on the command) allocates nothing.
#[test]
fn a_guarded_period_in_a_world_allocates_nothing() {
    use plant_sim::node::{RealTimePlant, Timing};
    use plant_sim::world::{Map, SonarConfig, SonarRing, World};
    use shared_types::collision_guard::{CollisionGuard, GuardRules};
    use shared_types::command_check::CommandRules;
    use shared_types::sonar::SonarLayout;
    use shared_types::VelocityCommand;
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let sc = Scenario::deploy();
    let map = Map::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../maps/room.map")).unwrap();
    let world = World::new(map, 0.25, SonarRing::new(SonarConfig::default()), vec![]);
    let guard = CollisionGuard::new(GuardRules::new(&sc.guard, SonarLayout::p3dx(), 0.1));
    let rules = CommandRules::new(&sc.plant.limits, 2.0, 100_000_000);
    let timing = Timing { period_s: 0.1, time_scale: 1.0, command_timeout_ns: 250_000_000, start_ns: 0, rules };
    let mut core = RealTimePlant::new(Plant::new(&sc.plant, 0.2).unwrap(), timing, world, guard);
    let period = |k: u64, core: &mut RealTimePlant| {
        let t = k * 100_000_000;
        core.handle_tick(t, 0);
        let s = core.publish(t);
        std::hint::black_box(core.ranges());
        let cmd = VelocityCommand { timestamp_ns: t + 1, seq: k, state_seq: s.seq, u_ref: 0.5, w_ref: 0.2 };
        core.handle_command(t + 1, cmd);
    };
    for k in 1..50 {
        period(k, &mut core);
    }
    let before = mine();
    for k in 50..1050 {
        period(k, &mut core);
    }
    let n = mine() - before;
    assert!(core.guard().counts().commands > 900, "the guard saw the commands");
    assert_eq!(n, 0, "{n} allocations in 1000 guarded periods");
}
