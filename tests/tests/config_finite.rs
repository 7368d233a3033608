//! Every accepted scenario gives a finite closed loop: each float of the configuration has a
//! physical range, so extreme values are refused at load time instead of producing NaN
//! commands a few steps later (issue 8).

use controller::Controller;
use plant_sim::Plant;
use proptest::prelude::*;
use shared_types::config::Scenario;

/// (TOML table, key) pairs that take one float.
const KEYS: &[(&str, &str)] = &[
    ("plant", "substep_s"),
    ("plant", "initial_psi"),
    ("plant", "servo_lag_s"),
    ("plant", "command_delay_s"),
    ("plant", "measurement_delay_s"),
    ("plant.limits", "u_max"),
    ("plant.limits", "w_max"),
    ("plant.limits", "du_max"),
    ("plant.limits", "dw_max"),
    ("plant.noise", "pos_std_m"),
    ("plant.noise", "u_std"),
    ("plant.disturbance", "delta_u"),
    ("plant.disturbance", "delta_w"),
    ("plant.load", "mass_kg"),
    ("plant.load", "offset_m"),
    ("controller", "a"),
    ("controller.kinematic", "kx"),
    ("controller.kinematic", "ly"),
    ("controller.dynamic", "ku"),
    ("controller.dynamic", "lw"),
    ("controller.derivative", "tau_s"),
    ("controller.adaptation", "start_s"),
    ("controller.adaptation.robust", "bound_factor"),
    ("controller.adaptation.robust", "dead_zone"),
    ("controller.adaptation.robust", "normalization"),
    ("controller.adaptation.robust", "delay_s"),
    ("controller.adaptation.robust", "measurement_delay_s"),
    ("controller.adaptation.robust", "gamma_scale"),
    ("controller.adaptation.robust", "sigma_scale"),
    ("controller.initial_estimate", "divide_by"),
    ("trajectory", "radius"),
    ("trajectory", "omega"),
];

/// (key, array of 6) pairs.
const ARRAYS: &[(&str, &str)] =
    &[("plant", "mismatch"), ("controller.adaptation", "gamma"), ("controller.adaptation", "sigma")];

const EXTREMES: &[f64] =
    &[0.0, -0.0, 1e308, -1e308, 5e-324, -5e-324, 1e-300, 1e300, -1.0, 1e20, f64::MAX, 0.5, 1.0, 2.0, 1e3, 1e-3];

fn value() -> impl Strategy<Value = f64> {
    prop_oneof![2 => prop::sample::select(EXTREMES), 1 => -1e4f64..1e4, 5 => 0.01f64..2.0]
}

fn scenario_text(picks: &[(usize, f64)], arrays: &[(usize, usize, f64)], law: &str) -> String {
    let mut tables: std::collections::BTreeMap<String, Vec<String>> = Default::default();
    for &(k, v) in picks {
        let (t, key) = KEYS[k % KEYS.len()];
        tables.entry(t.to_string()).or_default().push(format!("{key} = {v:e}"));
    }
    for &(k, i, v) in arrays {
        let (t, key) = ARRAYS[k % ARRAYS.len()];
        let mut a = [1.0f64; 6];
        if key != "mismatch" {
            a = [0.5; 6];
        }
        a[i % 6] = v;
        let list: Vec<String> = a.iter().map(|x| format!("{x:e}")).collect();
        tables.entry(t.to_string()).or_default().push(format!("{key} = [{}]", list.join(", ")));
    }
    tables.entry("controller.adaptation".into()).or_default().push(format!("law = \"{law}\""));
    // tables that need a table header even when empty keep their defaults elsewhere
    let mut text = String::from("name = \"fuzz\"\nduration_s = 10.0\n");
    for (t, lines) in &tables {
        // a key set twice is a TOML error: keep the first
        let mut seen = std::collections::BTreeSet::new();
        text.push_str(&format!("[{t}]\n"));
        if t == "controller.initial_estimate" {
            text.push_str("preset = \"p3dx-laser\"\n");
        }
        if t == "trajectory" {
            text.push_str("kind = \"eight\"\n");
        }
        for l in lines {
            let key = l.split(" = ").next().unwrap().to_string();
            if seen.insert(key) {
                text.push_str(l);
                text.push('\n');
            }
        }
    }
    text
}

/// Runs the first 100 steps of every run of an accepted scenario; Err names the bad step.
fn closed_loop_is_finite(s: &Scenario, text: &str) -> Result<(), String> {
    for run in s.resolved_runs() {
        let mut ctl = Controller::new(&run.controller, &run.trajectory, std::path::Path::new(".")).unwrap();
        let mut plant = Plant::new(&run.plant, run.controller.a).unwrap();
        for k in 0..100u64 {
            let now = k * (s.control_period_s * 1e9) as u64;
            let st = plant.measure(now);
            let c = ctl.step(now, &st);
            let ok = [st.x, st.y, st.psi, st.u, st.w, c.u_ref, c.w_ref].iter().all(|v| v.is_finite())
                && ctl.theta_hat().0.iter().all(|v| v.is_finite());
            if !ok {
                return Err(format!("step {k}: state {st:?} command {c:?}\n{text}"));
            }
            plant.step(s.control_period_s, &c);
        }
    }
    Ok(())
}

#[test]
fn any_accepted_config_keeps_the_first_100_steps_finite() {
    use proptest::test_runner::{Config, TestRunner};
    let accepted = std::cell::Cell::new(0u32);
    let strategy = (
        prop::collection::vec((0usize..KEYS.len(), value()), 1..4),
        prop::collection::vec((0usize..ARRAYS.len(), 0usize..6, value()), 0..2),
        any::<bool>(),
    );
    let mut runner = TestRunner::new(Config { cases: 1024, failure_persistence: None, ..Config::default() });
    runner
        .run(&strategy, |(picks, arrays, robust)| {
            let text = scenario_text(&picks, &arrays, if robust { "robust" } else { "sigma" });
            let Ok(s) = Scenario::from_toml_str(&text, "fuzz.toml") else { return Ok(()) };
            accepted.set(accepted.get() + 1);
            closed_loop_is_finite(&s, &text).map_err(proptest::test_runner::TestCaseError::fail)
        })
        .unwrap();
    // the check means something only if many generated configs were accepted
    println!("{} of 1024 generated configs accepted", accepted.get());
    assert!(accepted.get() > 250, "only {} configs accepted", accepted.get());
}

#[test]
fn the_configs_that_gave_nan_are_refused_by_name() {
    for (table, line, key) in [
        ("plant", "mismatch = [1, 1, 1, 1e308, 1, 1]", "plant.mismatch[3]"),
        ("trajectory", "kind = \"eight\"\nomega = 1e308", "trajectory.omega"),
        ("controller.kinematic", "ly = 5e-324", "controller.kinematic.ly"),
        ("controller.adaptation", "sigma = [1e308, 0, 0, 0, 0, 0]", "controller.adaptation.sigma[0]"),
        ("trajectory", "kind = \"circle\"\nradii = [1e308, 0.7]", "trajectory.radii[0]"),
    ] {
        let text = format!("name = \"x\"\nduration_s = 10.0\n[{table}]\n{line}\n");
        let e = Scenario::from_toml_str(&text, "x.toml").expect_err(line).to_string();
        assert!(e.contains(key), "{line}: {e}");
    }
}
