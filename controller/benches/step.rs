//! `cargo bench -p controller`: one control step of each law (the paper's eq. 17, the robust law
//! without and with the delay predictor, kinematic control alone). The states are a recorded
//! closed loop replayed in a ring, so only `Controller::step` is timed.

use std::hint::black_box;
use std::path::Path;

use controller::Controller;
use criterion::{criterion_group, criterion_main, Criterion};
use shared_types::config::{CompensationForm, ControllerConfig, Scenario, UpdateLaw};
use shared_types::RobotState;

const PERIOD_NS: u64 = 100_000_000;

/// States along the eight (a rough closed loop: the reference itself, axle a behind h).
fn states() -> Vec<RobotState> {
    (0..2000)
        .map(|k| {
            let t = k as f64 * 0.1;
            let (x, y) = ((0.5 * t).sin(), (0.25 * t).cos() - 1.0);
            let (dx, dy) = (0.5 * (0.5 * t).cos(), -0.25 * (0.25 * t).sin());
            let psi = dy.atan2(dx);
            RobotState {
                timestamp_ns: k * PERIOD_NS,
                seq: k + 1,
                x,
                y,
                psi,
                u: dx.hypot(dy),
                w: 0.1 * (0.3 * t).sin(),
                ..Default::default()
            }
        })
        .collect()
}

fn bench_law(c: &mut Criterion, name: &str, cfg: ControllerConfig) {
    let s = Scenario::default();
    let mut ctl = Controller::new(&cfg, &s.trajectory, Path::new(".")).unwrap();
    let states = states();
    let mut k = 0usize;
    c.bench_function(name, |b| {
        b.iter(|| {
            let st = &states[k % states.len()];
            let now = (k as u64 + 1) * PERIOD_NS;
            k += 1;
            black_box(ctl.step(now, black_box(st)))
        })
    });
}

fn laws(c: &mut Criterion) {
    let base = ControllerConfig {
        limits: Some(Default::default()),
        adaptation: shared_types::config::AdaptationConfig { start_s: 0.0, ..Default::default() },
        ..Default::default()
    };
    bench_law(c, "step: paper law (eq. 17, later form)", base.clone());
    let mut robust = base.clone();
    robust.adaptation.law = UpdateLaw::Robust;
    bench_law(c, "step: robust law", robust.clone());
    // the same without the online delay estimate (on these open-loop states it may pick a lag
    // and turn the predictor on)
    let mut fixed = robust.clone();
    fixed.adaptation.robust.estimate_delay = false;
    bench_law(c, "step: robust law, delay not estimated", fixed);
    // the robust law as it was before issue 17 (same-step regressor, box around theta^(0),
    // s clipped), for the table
    let mut before = robust.clone();
    let r = &mut before.adaptation.robust;
    (r.decorrelate, r.bounds, r.clip_acceleration) = (false, shared_types::config::BoundsKind::Estimate, true);
    r.estimate_delay = false;
    bench_law(c, "step: robust law, issue 7's defaults", before);
    robust.adaptation.robust.delay_s = 0.2;
    bench_law(c, "step: robust law, 0.2 s delay with predictor", robust);
    let mut kinematic = base;
    kinematic.dynamic.form = CompensationForm::KinematicOnly;
    kinematic.adaptation.enabled = false;
    bench_law(c, "step: kinematic only", kinematic);
}

criterion_group!(benches, laws);
criterion_main!(benches);
