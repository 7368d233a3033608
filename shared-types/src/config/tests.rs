//! Bad configurations give errors that name the key, the value and the allowed range.

use super::*;

fn err(text: &str) -> String {
    Scenario::from_toml_str(text, "test.toml").expect_err("config should be rejected").to_string()
}

const MINIMAL: &str = "name = \"t\"\nduration_s = 10.0\n";

#[test]
fn minimal_scenario_takes_the_author_defaults() {
    let s = Scenario::from_toml_str(MINIMAL, "t").unwrap();
    assert_eq!(s.controller, ControllerConfig::default());
    assert_eq!(s.plant, PlantConfig::default());
    assert_eq!(s.periods(), 100);
    let runs = s.resolved_runs();
    assert_eq!(runs.len(), 1);
    assert_eq!(runs[0].name, "default");
}

#[test]
fn built_in_default_is_valid_and_matches_the_shipped_author_eight() {
    let d = Scenario::default();
    d.validate().unwrap();
    let shipped =
        Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/author-eight.toml")).unwrap();
    assert_eq!(d.resolved_runs(), shipped.resolved_runs());
    assert_eq!(
        (d.duration_s, d.control_period_s, &d.trajectory, &d.windows),
        (shipped.duration_s, shipped.control_period_s, &shipped.trajectory, &shipped.windows)
    );
}

#[test]
fn non_positive_theta_1_is_rejected_with_its_key() {
    let e = err(&format!("{MINIMAL}[plant.theta]\nvalues = [0.0, 0.25, 0.0, 1.0, 0.0, 1.0]\n"));
    assert!(e.contains("plant.theta.values[0]"), "{e}");
    assert!(e.contains("theta_1 must be > 0"), "{e}");
}

#[test]
fn non_positive_a_is_rejected() {
    let e = err(&format!("{MINIMAL}[controller]\na = -0.2\n"));
    assert!(e.contains("`controller.a` = -0.2"), "{e}");
    assert!(e.contains("within [0.001, 2]"), "{e}");
}

#[test]
fn non_finite_numbers_are_rejected() {
    let e = err(&format!("{MINIMAL}[controller.kinematic]\nkx = nan\n"));
    assert!(e.contains("controller.kinematic.kx") && e.contains("finite"), "{e}");
    let e = err(&format!("{MINIMAL}[controller.adaptation]\ngamma = [1.0, 1.0, inf, 1.0, 1.0, 1.0]\n"));
    assert!(e.contains("controller.adaptation.gamma[2]"), "{e}");
}

#[test]
fn unknown_keys_are_rejected_with_their_name_and_line() {
    let e = err(&format!("{MINIMAL}[controller]\nkp = 1.0\n"));
    assert!(e.contains("kp") && e.contains("line 4"), "{e}");
    let e = err(&format!("{MINIMAL}durration = 3\n"));
    assert!(e.contains("durration"), "{e}");
}

#[test]
fn unknown_preset_lists_the_known_ones() {
    let e = err(&format!("{MINIMAL}[controller.initial_estimate]\npreset = \"p4dx\"\n"));
    assert!(e.contains("controller.initial_estimate.preset") && e.contains("p4dx"), "{e}");
    assert!(e.contains("p3dx-laser") && e.contains("khepera3"), "{e}");
}

#[test]
fn preset_and_values_together_are_rejected() {
    let e = err(&format!("{MINIMAL}[plant.theta]\npreset = \"p2\"\nvalues = [1.0, 1.0, 0.0, 1.0, 0.0, 1.0]\n"));
    assert!(e.contains("plant.theta") && e.contains("exactly one"), "{e}");
}

#[test]
fn unknown_trajectory_kind_is_rejected() {
    let e = err(&format!("{MINIMAL}[trajectory]\nkind = \"spiral\"\n"));
    assert!(e.contains("spiral"), "{e}");
}

#[test]
fn windows_must_lie_inside_the_run() {
    let e = err(&format!("{MINIMAL}[[windows]]\nfrom_s = 5.0\nto_s = 20.0\n"));
    assert!(e.contains("windows[0].to_s") && e.contains("duration_s = 10"), "{e}");
}

#[test]
fn run_overrides_apply_and_errors_name_the_run() {
    let s = Scenario::from_toml_str(
        &format!("{MINIMAL}[[runs]]\nname = \"with\"\n[[runs]]\nname = \"without\"\nadaptation = false\n"),
        "t",
    )
    .unwrap();
    let runs = s.resolved_runs();
    assert!(runs[0].controller.adaptation.enabled);
    assert!(!runs[1].controller.adaptation.enabled);

    let e = err(&format!("{MINIMAL}[[runs]]\nname = \"x\"\n[runs.load]\nmass_kg = -3.0\n"));
    assert!(e.contains("runs[0] (x): plant.load.mass_kg"), "{e}");
    let e = err(&format!("{MINIMAL}[[runs]]\nname = \"x\"\n[[runs]]\nname = \"x\"\n"));
    assert!(e.contains("runs[1].name") && e.contains("unique"), "{e}");
}

#[test]
fn projection_must_contain_the_initial_estimate() {
    let e = err(&format!(
        "{MINIMAL}[controller.adaptation.projection]\nmin = [0.5, 0.0, -1.0, 0.0, -1.0, 0.0]\nmax = [1.0, 1.0, 1.0, 2.0, 1.0, 2.0]\n"
    ));
    assert!(e.contains("controller.initial_estimate[0]") && e.contains("projection"), "{e}");
}

#[test]
fn substep_longer_than_the_period_is_rejected() {
    let e = err(&format!("{MINIMAL}[plant]\nsubstep_s = 0.5\n"));
    assert!(e.contains("plant.substep_s") && e.contains("control_period_s"), "{e}");
}

#[test]
fn missing_file_names_the_path() {
    let e = Scenario::load(Path::new("/nonexistent/scenario.toml")).unwrap_err().to_string();
    assert!(e.contains("/nonexistent/scenario.toml"), "{e}");
}

#[test]
fn the_mission_tolerances_and_gains_are_checked_with_their_key() {
    for (key, value) in [
        ("goal_tolerance_m", "nan"),
        ("heading_tolerance_rad", "inf"),
        ("path_tolerance_m", "-0.01"),
        ("turn_in_place_above_deg", "170.0"),
        ("lateral_accel_mps2", "0.0"),
    ] {
        let e = err(&format!("{MINIMAL}[controller.mission]\n{key} = {value}\n"));
        assert!(e.contains(&format!("controller.mission.{key}")), "{key}: {e}");
    }
    let e = err(&format!("{MINIMAL}[controller.mission]\nkinematic = {{ kx = 0.0 }}\n"));
    assert!(e.contains("controller.mission.kinematic.kx"), "{e}");
}

#[test]
fn the_shipped_deploy_profile_is_valid_and_starts_idle() {
    let d = Scenario::deploy();
    assert_eq!(d.controller.start, crate::config::StartMode::Idle);
    assert_eq!(d.controller.adaptation.law, crate::config::UpdateLaw::Robust);
    assert_eq!(d.controller.mission.kinematic, crate::config::MissionConfig::default().kinematic);
}
