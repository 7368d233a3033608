//! The robustness benchmark (scenarios/robustness.toml, issues 7 and 17): the robust law holds on
//! robots that eq. (1) does not describe (within 0.03 m), never loses to the paper's law where
//! eq. (1) holds (at most 1.1x), and on the author's eight reaches millimetres with its
//! estimates off the edges of its box.

use lab::experiment::{run_scenario, RunResult};
use shared_types::config::Scenario;
use system_tests::{scenario_path, workspace_root};

fn last_window(r: &RunResult) -> f64 {
    r.metrics.windows().last().expect("robustness has windows").mean_dist_error_m
}

fn results() -> Vec<RunResult> {
    let s = Scenario::load(&scenario_path("robustness")).expect("shipped scenario is valid");
    run_scenario(&s, &workspace_root().join("scenarios")).expect("scenario runs")
}

fn by_name<'a>(rs: &'a [RunResult], name: &str) -> &'a RunResult {
    rs.iter().find(|r| r.name == name).unwrap_or_else(|| panic!("run {name}"))
}

/// The robots where eq. (1) holds (the robust law must be at most 1.1x the paper's there).
const EQ1: [&str; 6] = ["model", "load", "line", "circle", "preset", "estimate-3x"];
/// The robots eq. (1) does not describe (the robust law must stay bounded and within 0.03 m).
const NOT_EQ1: [&str; 5] = ["delay-1", "delay-2", "servo", "mdelay", "noise-3x"];

#[test]
fn every_plant_is_run_under_every_law() {
    let rs = results();
    for plant in ["model", "delay-1", "delay-2", "servo", "load"] {
        for law in ["paper", "robust", "kinematic"] {
            by_name(&rs, &format!("{plant}/{law}"));
        }
    }
    for plant in ["line", "circle", "preset", "estimate-3x", "mdelay", "noise-3x"] {
        for law in ["paper", "robust"] {
            by_name(&rs, &format!("{plant}/{law}"));
        }
    }
    assert_eq!(rs.len(), 27);
}

#[test]
fn robust_law_holds_where_eq_1_does_not() {
    let rs = results();
    for plant in NOT_EQ1 {
        let paper = last_window(by_name(&rs, &format!("{plant}/paper")));
        let robust = last_window(by_name(&rs, &format!("{plant}/robust")));
        println!("{plant}: paper {paper:.4} m, robust {robust:.4} m");
        assert!(robust <= paper, "{plant}: robust {robust} vs paper {paper}");
        assert!(robust <= 0.03, "{plant}: robust {robust} m after adaptation");
    }
}

#[test]
fn robust_law_never_loses_to_the_paper_where_eq_1_holds() {
    let rs = results();
    for plant in EQ1 {
        let paper = last_window(by_name(&rs, &format!("{plant}/paper")));
        let robust = last_window(by_name(&rs, &format!("{plant}/robust")));
        println!("{plant}: paper {paper:.4} m, robust {robust:.4} m ({:.3}x)", robust / paper);
        assert!(robust <= 1.1 * paper, "{plant}: robust {robust} vs paper {paper}");
    }
}

#[test]
fn robust_runs_neither_saturate_nor_wind_up() {
    let rs = results();
    for r in rs.iter().filter(|r| r.name.ends_with("/robust")) {
        let sat = r.metrics.saturation_fraction();
        // a reference near u_max and an estimate 3x too large saturate by design: there the
        // robust law must saturate less than the paper's
        if r.name.starts_with("line/") || r.name.starts_with("estimate-3x/") {
            let paper = by_name(&rs, &r.name.replace("/robust", "/paper")).metrics.saturation_fraction();
            assert!(
                sat <= paper,
                "{}: saturated in {:.1}% of the periods, the paper's law in {:.1}%",
                r.name,
                sat * 100.0,
                paper * 100.0
            );
        } else {
            assert!(sat < 0.05, "{}: saturated in {:.1}% of the periods", r.name, sat * 100.0);
        }
        let theta0 = r.run.controller.initial_estimate.resolve("x").unwrap().0;
        let peak = r.metrics.theta_hat_peak();
        let rc = &r.run.controller.adaptation.robust;
        for i in 0..6 {
            // theta_1,2,4,6: no wind-up (at most 5x the truth or the start); theta_3 and theta_5,
            // near zero and poorly excited (they drift under the paper's law too: 0.12 on the
            // circle), within the box's offset of the largest preset's
            let bound = if i == 2 || i == 4 {
                let largest = shared_types::params::PRESETS.iter().map(|p| p.theta.0[i].abs()).fold(0.0, f64::max);
                largest.max(theta0[i].abs()) + rc.bound_offset
            } else {
                5.0 * r.theta_true_final[i].abs().max(theta0[i].abs())
            };
            assert!(peak[i] <= bound + 1e-12, "{}: theta^_{} peaked at {} (bound {bound})", r.name, i + 1, peak[i]);
        }
    }
    // the wind-up the robust law is there to stop: the paper's law under two periods of delay
    let paper = by_name(&rs, "delay-2/paper");
    assert!(
        paper.metrics.theta_hat_peak()[1] > 10.0,
        "theta^_2 of the paper's law: {:?}",
        paper.metrics.theta_hat_peak()
    );
    assert!(paper.metrics.saturation_fraction() > 0.3);
}

/// The author's eight under the robust law with its defaults: <= 5 mm over 170-200 s clean,
/// <= 10 mm with the author's noise (three seeds), and over 1000 s every estimate stays bounded
/// and off the edges of the projection box (the truth is inside it).
#[test]
fn robust_law_tracks_the_authors_eight_to_millimetres_and_stays_inside_its_box() {
    use shared_types::config::{NoiseConfig, UpdateLaw};
    let mut s = Scenario::load(&scenario_path("author-eight")).expect("shipped scenario is valid");
    s.runs.clear();
    s.controller.adaptation.law = UpdateLaw::Robust;
    let base = workspace_root().join("scenarios");
    let run = |s: &Scenario| run_scenario(s, &base).expect("runs").remove(0);
    let window = |r: &RunResult, from: f64| {
        r.metrics.windows().iter().find(|w| w.from_s == from).expect("window").mean_dist_error_m
    };
    let clean = run(&s);
    println!("clean: {:.4} m over 170-200 s", window(&clean, 170.0));
    assert!(window(&clean, 170.0) <= 0.005, "clean: {}", window(&clean, 170.0));
    for seed in 1..=3 {
        let mut n = s.clone();
        n.plant.noise = Some(NoiseConfig { seed, ..Default::default() });
        let r = run(&n);
        println!("noise seed {seed}: {:.4} m over 170-200 s", window(&r, 170.0));
        assert!(window(&r, 170.0) <= 0.010, "noise seed {seed}: {}", window(&r, 170.0));
    }
    let mut long = s.clone();
    long.duration_s = 1000.0;
    long.windows.push(shared_types::config::Window { from_s: 900.0, to_s: 1000.0 });
    let r = run(&long);
    let theta0 = controller::Vec6::from(long.controller.initial_estimate.resolve("x").unwrap().0);
    let (lo, hi) = controller::robust::bounds(&theta0, &long.controller.adaptation.robust);
    for i in 0..6 {
        let (min, max) = r
            .samples
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x.theta_hat[i]), b.max(x.theta_hat[i])));
        let margin = 0.05 * (hi[i] - lo[i]);
        println!("theta^_{}: [{min:.4}, {max:.4}] in the box [{:.4}, {:.4}]", i + 1, lo[i], hi[i]);
        assert!(min > lo[i] + margin && max < hi[i] - margin, "theta^_{} reached the box's edge", i + 1);
    }
    assert!(last_window(&r) <= 0.005, "the last window of 1000 s: {}", last_window(&r));
}
