//! Each shipped scenario meets its acceptance figure (controller-reference.md, issue 2).

use lab::experiment::{run_scenario, RunResult};
use shared_types::config::Scenario;
use system_tests::{scenario_path, workspace_root};

fn run(name: &str) -> (Scenario, Vec<RunResult>) {
    let s = Scenario::load(&scenario_path(name)).expect("shipped scenario is valid");
    let r = run_scenario(&s, &workspace_root().join("scenarios")).expect("scenario runs");
    (s, r)
}

fn window_mean(r: &RunResult, from_s: f64) -> f64 {
    r.metrics.windows().iter().find(|w| w.from_s == from_s).expect("window exists").mean_dist_error_m
}

fn by_name<'a>(rs: &'a [RunResult], name: &str) -> &'a RunResult {
    rs.iter().find(|r| r.name == name).unwrap_or_else(|| panic!("run {name}"))
}

#[test]
fn author_eight_reproduces_the_independent_resimulation() {
    let (_, rs) = run("author-eight");
    let before = window_mean(&rs[0], 60.0);
    let after = window_mean(&rs[0], 170.0);
    assert!((0.16..=0.23).contains(&before), "60-100 s: {before} m (expected ~0.196)");
    assert!(after < 0.045, "170-200 s: {after} m (expected ~0.030)");
}

#[test]
fn author_eight_reference_variants_match_the_known_figures() {
    // controller-reference.md / DEVELOPERS.md: exact parameters and no adaptation ~0.010 m,
    // kinematic control alone ~0.11 m (170-200 s window).
    let mut s = Scenario::load(&scenario_path("author-eight")).unwrap();
    s.runs = toml_runs(
        r#"
        [[runs]]
        name = "exact"
        adaptation = false
        initial_estimate = { preset = "p3dx-laser" }
        [[runs]]
        name = "kinematic"
        adaptation = false
        compensation = "kinematic-only"
        "#,
    );
    s.validate().unwrap();
    let rs = run_scenario(&s, &workspace_root()).unwrap();
    let exact = window_mean(by_name(&rs, "exact"), 170.0);
    let kinematic = window_mean(by_name(&rs, "kinematic"), 170.0);
    assert!((0.005..0.015).contains(&exact), "exact parameters: {exact}");
    assert!((0.08..0.14).contains(&kinematic), "kinematic only: {kinematic}");
}

fn toml_runs(text: &str) -> Vec<shared_types::config::RunConfig> {
    #[derive(serde::Deserialize)]
    struct R {
        runs: Vec<shared_types::config::RunConfig>,
    }
    let r: R = toml::from_str(text).unwrap();
    r.runs
}

#[test]
fn paper_circle_adaptation_at_least_halves_the_steady_state_error() {
    let base = Scenario::load(&scenario_path("paper-circle")).unwrap();
    let last = base.windows.last().unwrap().from_s;
    // the shipped seed, and two more: the claim must not hang on one noise realisation
    for seed in [1, 2, 3] {
        let mut s = base.clone();
        s.plant.noise.as_mut().expect("paper-circle has noise").seed = seed;
        let rs = run_scenario(&s, &workspace_root()).unwrap();
        let without = window_mean(by_name(&rs, "without"), last);
        let with = window_mean(by_name(&rs, "with"), last);
        assert!(
            without > 0.04,
            "seed {seed}: the realistic robot should show cm-level error without adaptation: {without}"
        );
        assert!(with <= 0.5 * without, "seed {seed}: with {with} vs without {without}");
    }
}

#[test]
fn paper_eight_load_adaptation_recovers_the_unloaded_performance() {
    let (s, rs) = run("paper-eight-load");
    let (first, last) = (s.windows[0].from_s, s.windows.last().unwrap().from_s);
    assert!(first < 50.0 && s.windows[0].to_s <= 50.0, "first window is before adaptation");
    let (u, l) = (by_name(&rs, "unloaded"), by_name(&rs, "loaded"));
    let (u0, l0) = (window_mean(u, first), window_mean(l, first));
    let (u1, l1) = (window_mean(u, last), window_mean(l, last));
    assert!(l0 > u0, "before adaptation: loaded {l0} should exceed unloaded {u0}");
    assert!(l1 <= 1.5 * u1, "after adaptation: loaded {l1} vs unloaded {u1}");
}

#[test]
fn paper_longterm_estimates_settle_without_drift() {
    let (s, rs) = run("paper-longterm");
    let r = &rs[0];
    let drift = r.metrics.theta_hat_drift();
    for i in [0, 1, 3, 5] {
        assert!(drift[i] < 0.05, "theta_{} drifted {:.2}% over the last 10 h", i + 1, drift[i] * 100.0);
    }
    assert!(r.samples.iter().all(|x| x.theta_hat[0] > 0.0 && x.theta_hat[1] > 0.0), "theta^_1, theta^_2 stay positive");
    let second_half = r.metrics.windows().into_iter().find(|w| w.from_s == s.duration_s / 2.0).unwrap();
    // the reference itself jumps 0.1 m at every radius switch; beyond that the error stays small
    assert!(second_half.max_dist_error_m < 0.15, "error bounded: {second_half:?}");
    let last_hour =
        r.metrics.windows().into_iter().find(|w| w.to_s == s.duration_s && w.from_s > s.duration_s / 2.0).unwrap();
    assert!(last_hour.mean_dist_error_m <= 1.1 * second_half.mean_dist_error_m, "error does not grow: {last_hour:?}");
    assert!(r.samples.len() as u64 >= s.periods() / s.log_every as u64);
}

#[test]
fn runs_are_deterministic_bit_for_bit() {
    let s = Scenario::load(&scenario_path("paper-circle")).unwrap();
    let a = run_scenario(&s, &workspace_root()).unwrap();
    let b = run_scenario(&s, &workspace_root()).unwrap();
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.samples, y.samples);
    }
}

#[test]
fn the_2008_form_and_the_other_derivatives_meet_the_independent_figures() {
    // independent re-simulation (issue 8): the 2008 compensation on the author's eight gives
    // 0.3146 m before and 0.0412 m after adaptation; the derivative of v_c (backward, filtered,
    // analytic) must not change the author's ~0.196 / ~0.030 m.
    let mut s = Scenario::load(&scenario_path("author-eight")).unwrap();
    s.runs = toml_runs(
        r#"
        [[runs]]
        name = "paper-2008"
        compensation = "paper-2008"
        controller = { derivative = { kind = "analytic" } }
        [[runs]]
        name = "paper-2008-backward"
        compensation = "paper-2008"
        [[runs]]
        name = "filtered"
        controller = { derivative = { kind = "filtered" } }
        [[runs]]
        name = "analytic"
        controller = { derivative = { kind = "analytic" } }
        "#,
    );
    s.validate().unwrap();
    let rs = run_scenario(&s, &workspace_root()).unwrap();
    let near = |got: f64, want: f64, tol: f64| (got - want).abs() <= tol * want;
    for name in ["paper-2008", "paper-2008-backward"] {
        let (before, after) = (window_mean(by_name(&rs, name), 60.0), window_mean(by_name(&rs, name), 170.0));
        println!("{name}: {before:.4} / {after:.4} m");
        assert!(near(before, 0.3146, 0.03) && near(after, 0.0412, 0.05), "{name}: {before} / {after}");
    }
    for name in ["filtered", "analytic"] {
        let (before, after) = (window_mean(by_name(&rs, name), 60.0), window_mean(by_name(&rs, name), 170.0));
        println!("{name}: {before:.4} / {after:.4} m");
        assert!(near(before, 0.196, 0.03) && near(after, 0.030, 0.10), "{name}: {before} / {after}");
    }
}
