//! `cargo bench -p controller`: one control step (`Controller::step`) of each law, on the
//! states of a closed loop with the simulated robot (`plant-sim`'s model of paper eq. 1), so
//! that each law sees what it sees in a run: the paper's eq. (17) on `author-eight`, the robust
//! law as `deploy` ships it (the delay estimated online), and variants. The closed loop is run
//! once before timing; the timed loop replays its states into the controller, starting a fresh
//! copy of it at each lap of the ring, so only `Controller::step` is timed.
//!
//! Beside them, in the same run, the floor: the transcendental functions the paper's step must
//! evaluate (sin psi and cos psi once, the eight's two sin/cos pairs, tanh of eq. 4's two
//! errors and of the later form's two v~), on the same states. A step's cost over that floor is
//! the bookkeeping around the arithmetic.

use std::hint::black_box;
use std::path::Path;

use controller::Controller;
use criterion::{criterion_group, criterion_main, Criterion};
use plant_sim::plant::Plant;
use shared_types::config::ControllerConfig;
use shared_types::config::{CompensationForm, Scenario, TrajectoryConfig, UpdateLaw};
use shared_types::RobotState;

/// 200 s of states at the scenarios' 0.1 s period: two laps of the eight.
const STEPS: u64 = 2000;

fn scenario(name: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(format!("{name}.toml"));
    Scenario::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The states of `STEPS` periods of `cfg` closing the loop with the scenario's robot.
fn closed_loop(s: &Scenario, cfg: &ControllerConfig, trajectory: &TrajectoryConfig) -> Vec<RobotState> {
    let run = &s.resolved_runs()[0];
    let mut ctl = Controller::new(cfg, trajectory, Path::new(".")).unwrap();
    let mut plant = Plant::new(&run.plant, cfg.a).unwrap();
    let period_ns = (s.control_period_s * 1e9).round() as u64;
    (0..STEPS)
        .map(|k| {
            let st = plant.measure(k * period_ns);
            let cmd = ctl.step(k * period_ns, &st);
            plant.step(s.control_period_s, &cmd);
            st
        })
        .collect()
}

fn bench_law(c: &mut Criterion, name: &str, s: &Scenario, cfg: &ControllerConfig) {
    let trajectory = &s.trajectory;
    let states = closed_loop(s, cfg, trajectory);
    let fresh = Controller::new(cfg, trajectory, Path::new(".")).unwrap();
    let mut ctl = fresh.clone();
    let mut k = 0usize;
    c.bench_function(name, |b| {
        b.iter(|| {
            if k == states.len() {
                (k, ctl) = (0, fresh.clone());
            }
            let st = &states[k];
            k += 1;
            black_box(ctl.step(st.timestamp_ns, black_box(st)))
        })
    });
}

/// The transcendental functions of one step of the paper's law, on the states of its run.
fn bench_floor(c: &mut Criterion, s: &Scenario, cfg: &ControllerConfig) {
    let states = closed_loop(s, cfg, &s.trajectory);
    let mut k = 0usize;
    c.bench_function("floor: 3 sin_cos + 4 tanh (the paper's step's transcendentals)", |b| {
        b.iter(|| {
            let st = &states[k % states.len()];
            k += 1;
            let t = st.timestamp_ns as f64 * 1e-9;
            let heading = black_box(st.psi).sin_cos();
            let eight = ((2.0 * 0.25 * t).sin_cos(), (0.25 * t).sin_cos());
            let tanh = [(st.x * 3.3).tanh(), (st.y * 3.3).tanh(), (4.0 * st.u).tanh(), (4.0 * st.w).tanh()];
            black_box((heading, eight, tanh))
        })
    });
}

fn laws(c: &mut Criterion) {
    let paper = scenario("author-eight");
    let mut cfg = paper.resolved_runs()[0].controller.clone();
    cfg.adaptation.start_s = 0.0;
    bench_floor(c, &paper, &cfg);
    bench_law(c, "step: paper law (eq. 17, later form; author-eight)", &paper, &cfg);
    let mut kinematic = cfg.clone();
    kinematic.dynamic.form = CompensationForm::KinematicOnly;
    kinematic.adaptation.enabled = false;
    bench_law(c, "step: kinematic law only (eq. 4)", &paper, &kinematic);

    // the robust law as the processes ship it (`deploy`), following its eight
    let deploy = scenario("deploy");
    let robust = deploy.resolved_runs()[0].controller.clone();
    assert_eq!(robust.adaptation.law, UpdateLaw::Robust);
    bench_law(c, "step: robust law (deploy's defaults, delay estimated)", &deploy, &robust);
    let mut fixed = robust.clone();
    fixed.adaptation.robust.estimate_delay = false;
    bench_law(c, "step: robust law, delay not estimated", &deploy, &fixed);
    let mut predicted = robust;
    predicted.adaptation.robust.delay_s = 0.2;
    bench_law(c, "step: robust law, 0.2 s delay with predictor", &deploy, &predicted);
}

criterion_group!(benches, laws);
criterion_main!(benches);
