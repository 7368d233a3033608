//! The sweep that chose the missions' kinematic gains (`[controller.mission] kinematic`) and
//! the deploy profile's estimate (issue 26). Not part of the suite (`#[ignore]`): run it with
//!
//! ```sh
//! cargo test --release -p system-tests --test mission_gains_sweep -- --ignored --nocapture
//! ```
//!
//! On every robot of the robustness benchmark (`scenarios/robustness.toml`, the robust law from
//! 0 s), three missions a robot team sends (the README's 1 m square, a dense S of 5 cm steps, a
//! quarter circle as 16 waypoints), in process and deterministic, for kx = ky in 0.5 .. 3
//! (lx = ly = 0.3) and from two estimates: the robot's preset and the paper's theta / 1.5. It
//! prints each mission's mean and max distance error (true h against h_d) and, per candidate,
//! the average and the worst of the missions' mean errors over the robots (left out:
//! noise-3x, three times the author's noise, whose error is the noise's, and preset and
//! estimate-3x, whose estimate is wrong on purpose; the table shows them). Kept: among the
//! candidates whose average is within 10% of the smallest, the one with the smallest worst
//! (robustness first, once accuracy is won), from the preset. Measured 2026-12-21 on this VM
//! (missions timed at `accel_fraction` 0.35):
//!
//! | kx = ky | from the preset: average / worst [m] | from theta / 1.5 |
//! |---|---|---|
//! | 0.5 | 0.0072 / 0.0205 (servo) | 0.0418 / 0.0689 |
//! | 1 (kept) | 0.0059 / 0.0182 (delay-2) | 0.0277 / 0.0454 |
//! | 1.5 | 0.0058 / 0.0234 (servo) | 0.0205 / 0.0347 |
//! | 2 | 0.0070 / 0.0451 (servo) | 0.0174 / 0.0424 |
//! | 3 | 0.0111 / 0.0749 (servo) | 0.0149 / 0.0508 |
//!
//! Faster gains shrink the error on eq. (1)'s robot and grow it behind the servo's 0.2 s delay;
//! the preset estimate quarters the average against theta / 1.5, which a 30 s mission is too
//! short to learn away: the deploy profile starts from the preset.

use std::path::Path;

use controller::Controller;
use plant_sim::Plant;
use shared_types::config::{ControllerConfig, KinematicGains, PlantConfig, Scenario, TrajectoryConfig};
use shared_types::mission::{MissionRequest, MissionSpec, MissionState, PathSpec};

/// (mean, max) distance error of the true h while `spec` is in force, sent at 2 s to an idle
/// controller.
fn mission(plant: &PlantConfig, ctl: &ControllerConfig, tr: &TrajectoryConfig, spec: &MissionSpec) -> (f64, f64) {
    let mut c = Controller::new(ctl, tr, Path::new(".")).unwrap().without_mission();
    let mut p = Plant::new(plant, ctl.a).unwrap();
    let (mut errs, mut id) = (vec![], None);
    for k in 0..6000u64 {
        let now = k * 100_000_000;
        if k == 20 {
            id = Some(c.handle_request(&MissionRequest::send(1, spec).unwrap()).mission_id);
        }
        let cmd = c.step(now, &p.measure(now));
        let (tel, st) = (*c.telemetry(), c.mission_status(now));
        if Some(st.mission_id) == id {
            if MissionState::from_code(st.state).is_terminal() {
                break;
            }
            let s = p.true_state();
            let h = [s[0] + ctl.a * s[2].cos(), s[1] + ctl.a * s[2].sin()];
            errs.push((h[0] - tel.h_d[0]).hypot(h[1] - tel.h_d[1]));
        }
        p.step(0.1, &cmd);
    }
    (errs.iter().sum::<f64>() / errs.len() as f64, errs.iter().cloned().fold(0.0, f64::max))
}

fn path(points: Vec<Vec<f64>>) -> MissionSpec {
    MissionSpec { path: Some(PathSpec { waypoints: points }), ..Default::default() }
}

#[test]
#[ignore = "a sweep, run by hand"]
fn mission_gains_sweep() {
    let sc = Scenario::load(&system_tests::scenario_path("robustness")).unwrap();
    let square = path(vec![vec![1.0, 0.0], vec![1.0, 1.0], vec![0.0, 1.0], vec![0.0, 0.0]]);
    let s = path(
        (1..=40).map(|k| 0.05 * k as f64).map(|x| vec![x, 0.25 * (1.0 - (std::f64::consts::PI * x).cos())]).collect(),
    );
    let quarter = path(
        (1..=16).map(|k| std::f64::consts::FRAC_PI_2 * k as f64 / 16.0).map(|a| vec![a.sin(), 1.0 - a.cos()]).collect(),
    );
    for preset in [true, false] {
        for kx in [0.5, 1.0, 1.5, 2.0, 3.0] {
            let mut worst = (0.0f64, String::new());
            let (mut sum, mut n) = (0.0, 0);
            let mut table = String::new();
            for run in sc.resolved_runs().into_iter().filter(|r| r.name.ends_with("/robust")) {
                let mut c = run.controller.clone();
                c.adaptation.start_s = 0.0;
                let robot = run.name.split('/').next().unwrap().to_string();
                if preset && !matches!(robot.as_str(), "preset" | "estimate-3x") {
                    c.initial_estimate.divide_by = 1.0;
                }
                c.mission.kinematic = KinematicGains { kx, ky: kx, lx: 0.3, ly: 0.3 };
                let mut cells = vec![];
                for spec in [&square, &s, &quarter] {
                    let (mean, max) = mission(&run.plant, &c, &run.trajectory, spec);
                    cells.push(format!("{mean:.4} / {max:.3}"));
                    if !matches!(robot.as_str(), "noise-3x" | "preset" | "estimate-3x") {
                        (sum, n) = (sum + mean, n + 1);
                        if mean > worst.0 {
                            worst = (mean, robot.clone());
                        }
                    }
                }
                table += &format!("  {robot:12} {}\n", cells.join("   "));
            }
            let from = if preset { "the preset" } else { "theta / 1.5" };
            eprintln!("kx = ky = {kx}, from {from}: worst mean {:.4} m ({}), average {:.4} m\n  robot        square (mean / max)  dense S  quarter circle\n{table}", worst.0, worst.1, sum / n as f64);
        }
    }
}
