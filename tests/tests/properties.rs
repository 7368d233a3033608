//! Closed-loop properties from the paper, on the real controller and plant.

use controller::Controller;
use plant_sim::Plant;
use shared_types::config::{CompensationForm, Scenario};

/// Section 4.2, eq. (10) with theta~ = 0: v~' = -K v~, so with exact parameters and no
/// adaptation the velocity error decays (here sampled at 10 Hz, so approximately).
#[test]
fn with_exact_parameters_and_no_adaptation_the_velocity_error_decays() {
    for form in [CompensationForm::Paper2008, CompensationForm::Later] {
        let mut s = Scenario::default();
        s.controller.dynamic.form = form;
        s.controller.adaptation.enabled = false;
        s.controller.initial_estimate = shared_types::config::ParamSource::preset("p3dx-laser");
        // a straight line: once h~ has converged v_c is constant, so v~ must go to zero
        s.trajectory = shared_types::config::TrajectoryConfig::Line { start: [0.0, 0.1], velocity: [0.3, 0.0] };
        let mut ctl = Controller::new(&s.controller, &s.trajectory, std::path::Path::new(".")).unwrap();
        let mut plant = Plant::new(&s.plant, s.controller.a).unwrap();
        let mut v_err = vec![];
        for k in 0..400u64 {
            let now = k * 100_000_000;
            let st = plant.measure(now);
            let c = ctl.step(now, &st);
            let vt = ctl.telemetry().v_tilde;
            v_err.push((vt[0] * vt[0] + vt[1] * vt[1]).sqrt());
            plant.step(0.1, &c);
        }
        // at rest, while the line starts at 0.3 m/s: a large initial error
        assert!(v_err[0] > 0.25, "{form:?}: initial |v~| = {}", v_err[0]);
        let late = v_err[300..].iter().cloned().fold(0.0, f64::max);
        assert!(late < 0.01 * v_err[0], "{form:?}: |v~| after 30 s up to {late}, initially {}", v_err[0]);
        // decays: the mean over each successive 2 s is no larger than the previous one's
        // (up to the trajectory's own small excitation)
        let means: Vec<f64> = v_err[..60].chunks(20).map(|c| c.iter().sum::<f64>() / 20.0).collect();
        assert!(means[1] < means[0] && means[2] < means[1], "{form:?}: {means:?}");
    }
}
