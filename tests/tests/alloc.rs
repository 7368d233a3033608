//! A counting global allocator shows that a control step (controller and plant) allocates
//! nothing, with every option on and a CSV trajectory.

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

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        System.realloc(ptr, layout, new_size)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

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
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for k in 3..3 + steps {
        let s = plant.measure(k * period_ns);
        let c = ctl.step(k * period_ns, &s);
        plant.step(0.1, &c);
    }
    ALLOCATIONS.load(Ordering::Relaxed) - before
}

#[test]
fn a_control_step_allocates_nothing() {
    // the counter does count
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let v = std::hint::black_box(vec![1u8; 64]);
    assert!(ALLOCATIONS.load(Ordering::Relaxed) > before);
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
    let _ = std::fs::remove_file(csv);
}
