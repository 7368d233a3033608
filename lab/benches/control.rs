//! `cargo bench -p plant-sim`: one controller step, one plant period, one full control period,
//! and the 20-hour scenario's wall time and real-time factor.

use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

use controller::Controller;
use criterion::{criterion_group, criterion_main, Criterion};
use lab::experiment::run_scenario;
use plant_sim::Plant;
use shared_types::config::Scenario;
use shared_types::VelocityCommand;

fn setup() -> (Controller, Plant) {
    let s = Scenario::default();
    let mut cfg = s.controller.clone();
    cfg.adaptation.start_s = 0.0;
    (Controller::new(&cfg, &s.trajectory, Path::new(".")).unwrap(), Plant::new(&s.plant, cfg.a).unwrap())
}

fn steps(c: &mut Criterion) {
    let (mut ctl, mut plant) = setup();
    let mut k = 0u64;
    c.bench_function("controller step (later form, adapting)", |b| {
        b.iter(|| {
            k += 1;
            let s = plant.measure(k * 100_000_000);
            black_box(ctl.step(k * 100_000_000, black_box(&s)))
        })
    });
    let (_, mut plant) = setup();
    let cmd = VelocityCommand { u_ref: 0.3, w_ref: 0.2, ..Default::default() };
    c.bench_function("plant period (0.1 s, 10 RK4 substeps)", |b| b.iter(|| plant.step(0.1, black_box(&cmd))));
    let (mut ctl, mut plant) = setup();
    let mut k = 0u64;
    c.bench_function("full control period (measure + step + plant)", |b| {
        b.iter(|| {
            k += 1;
            let s = plant.measure(k * 100_000_000);
            let c = ctl.step(k * 100_000_000, &s);
            plant.step(0.1, &c);
        })
    });
}

fn longterm(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/paper-longterm.toml");
    let s = Scenario::load(&path).unwrap();
    let mut g = c.benchmark_group("paper-longterm");
    g.sample_size(10);
    g.bench_function("20 h simulated", |b| b.iter(|| black_box(run_scenario(&s, Path::new(".")).unwrap())));
    g.finish();
    let t = Instant::now();
    run_scenario(&s, Path::new(".")).unwrap();
    let wall = t.elapsed().as_secs_f64();
    println!(
        "paper-longterm: {:.0} s simulated in {wall:.3} s wall: real-time factor {:.0}x",
        s.duration_s,
        s.duration_s / wall
    );
}

criterion_group!(benches, steps, longterm);
criterion_main!(benches);
