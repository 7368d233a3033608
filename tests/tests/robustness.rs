//! The robustness benchmark (scenarios/robustness.toml, issue 7): the robust law holds on robots
//! that eq. (1) does not describe, and stays the paper's equal where it does.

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

#[test]
fn every_plant_is_run_under_every_law() {
    let rs = results();
    for plant in ["model", "delay-1", "delay-2", "servo", "load"] {
        for law in ["paper", "robust", "kinematic"] {
            by_name(&rs, &format!("{plant}/{law}"));
        }
    }
    assert_eq!(rs.len(), 15);
}

#[test]
fn robust_law_holds_under_delay_and_on_a_servo() {
    let rs = results();
    for plant in ["delay-2", "servo"] {
        let paper = last_window(by_name(&rs, &format!("{plant}/paper")));
        let robust = last_window(by_name(&rs, &format!("{plant}/robust")));
        println!("{plant}: paper {paper:.4} m, robust {robust:.4} m");
        assert!(robust <= paper, "{plant}: robust {robust} vs paper {paper}");
        assert!(robust <= 0.05, "{plant}: robust {robust} m after adaptation");
    }
}

#[test]
fn robust_law_matches_the_paper_where_eq_1_holds() {
    let rs = results();
    for plant in ["model", "load"] {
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
        assert!(sat < 0.05, "{}: saturated in {:.1}% of the periods", r.name, sat * 100.0);
        let theta0 = r.run.controller.initial_estimate.resolve("x").unwrap().0;
        let peak = r.metrics.theta_hat_peak();
        for i in 0..6 {
            let bound = 5.0 * r.theta_true_final[i].abs().max(theta0[i].abs()) + 0.1;
            assert!(peak[i] <= bound, "{}: theta^_{} peaked at {} (bound {bound})", r.name, i + 1, peak[i]);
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
