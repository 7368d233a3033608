//! The in-process experiment runner: plant and controller in lock-step, as fast as the CPU goes.
//!
//! Each control period k at t_k = k T: the plant is measured, the controller answers that state,
//! and the plant advances T with the command held. Results are deterministic (noise is seeded);
//! the multi-process lock-step mode drives the same `step` functions and must match bit for bit.

pub mod from_log;
pub mod headline;
pub mod metrics;
pub mod output;
pub mod plot;

use std::path::Path;
use std::time::Instant;

use controller::Controller;
use serde::Serialize;
use shared_types::config::{ResolvedRun, Scenario};
use shared_types::messages::TELEMETRY_SATURATED;

pub use metrics::{Metrics, WindowStats};
use plant_sim::Plant;

/// One logged sample (the CSV columns).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sample {
    /// Trajectory time [s].
    pub t: f64,
    /// Desired point of interest x_d [m].
    pub x_d: f64,
    /// Desired y_d [m].
    pub y_d: f64,
    /// True point of interest x [m] (a ahead of the axle).
    pub x: f64,
    /// True point of interest y [m].
    pub y: f64,
    /// True heading psi [rad].
    pub psi: f64,
    /// True linear velocity u [m/s].
    pub u: f64,
    /// True angular velocity w [rad/s].
    pub w: f64,
    /// Commanded u_ref [m/s].
    pub u_ref: f64,
    /// Commanded w_ref [rad/s].
    pub w_ref: f64,
    /// ||h_d - h|| of the true robot [m].
    pub dist_error: f64,
    /// theta^_1 .. theta^_6 after the step.
    pub theta_hat: [f64; 6],
    /// u as the controller measured it (noise, delay, quantisation) [m/s].
    pub u_meas: f64,
    /// w as the controller measured it [rad/s].
    pub w_meas: f64,
}

/// Everything a run produced.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Run name.
    pub name: String,
    /// The resolved settings.
    pub run: ResolvedRun,
    /// Logged samples (every `log_every`-th period).
    pub samples: Vec<Sample>,
    /// Metrics over every period.
    pub metrics: Metrics,
    /// The plant's parameters at the end (the true theta, loaded if a load was put on).
    pub theta_true_final: [f64; 6],
    /// Wall-clock time of the run [s].
    pub wall_time_s: f64,
}

/// Why a run could not be started.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// Controller setup (config, trajectory file).
    #[error(transparent)]
    Controller(#[from] controller::ControllerError),
    /// Plant setup.
    #[error(transparent)]
    Config(#[from] shared_types::ConfigError),
}

/// Runs one resolved run of `scenario`; CSV trajectories are resolved against `base_dir`.
pub fn run_one(scenario: &Scenario, run: &ResolvedRun, base_dir: &Path) -> Result<RunResult, ExperimentError> {
    let started = Instant::now();
    let mut ctl = Controller::new(&run.controller, &run.trajectory, base_dir)?;
    let mut plant = Plant::new(&run.plant, run.controller.a)?;
    let period = scenario.control_period_s;
    let period_ns = (period * 1e9).round() as u64;
    let n = scenario.periods();
    let mut metrics = Metrics::new(period, scenario.duration_s, &scenario.windows);
    let log_every = scenario.log_every as u64;
    let mut samples = Vec::with_capacity((n / log_every + 2) as usize);
    let a = run.controller.a;
    for k in 0..=n {
        let now_ns = k * period_ns;
        let state = plant.measure(now_ns);
        let cmd = ctl.step(now_ns, &state);
        let tel = ctl.telemetry();
        let s = plant.true_state();
        let h = [s[0] + a * s[2].cos(), s[1] + a * s[2].sin()];
        let e = ((tel.h_d[0] - h[0]).powi(2) + (tel.h_d[1] - h[1]).powi(2)).sqrt();
        let v_ref = plant.clamp_command(&cmd);
        metrics.add(tel.t, e, v_ref, &tel.theta_hat);
        metrics.add_saturated(tel.flags & TELEMETRY_SATURATED != 0);
        if k % log_every == 0 || k == n {
            samples.push(Sample {
                t: tel.t,
                x_d: tel.h_d[0],
                y_d: tel.h_d[1],
                x: h[0],
                y: h[1],
                psi: s[2],
                u: s[3],
                w: s[4],
                u_ref: cmd.u_ref,
                w_ref: cmd.w_ref,
                dist_error: e,
                theta_hat: tel.theta_hat,
                u_meas: state.u,
                w_meas: state.w,
            });
        }
        if k < n {
            plant.step(period, &cmd);
        }
    }
    Ok(RunResult {
        name: run.name.clone(),
        run: run.clone(),
        samples,
        metrics,
        theta_true_final: plant.theta().0,
        wall_time_s: started.elapsed().as_secs_f64(),
    })
}

/// Runs every run of the scenario, in order.
pub fn run_scenario(scenario: &Scenario, base_dir: &Path) -> Result<Vec<RunResult>, ExperimentError> {
    scenario.resolved_runs().iter().map(|r| run_one(scenario, r, base_dir)).collect()
}
