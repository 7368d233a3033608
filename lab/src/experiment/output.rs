//! Writing a scenario's results: one CSV per run and `summary.json`.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::Serialize;
use shared_types::config::{CompensationForm, Scenario, UpdateLaw};

use super::{RunResult, WindowStats};

/// The CSV header, in column order.
pub const CSV_HEADER: [&str; 19] = [
    "t",
    "x_d",
    "y_d",
    "x",
    "y",
    "psi",
    "u",
    "w",
    "u_ref",
    "w_ref",
    "dist_error",
    "theta_hat_1",
    "theta_hat_2",
    "theta_hat_3",
    "theta_hat_4",
    "theta_hat_5",
    "theta_hat_6",
    "u_meas",
    "w_meas",
];

/// Why results could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// File system error, with the path.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// CSV encoding error.
    #[error("cannot write {path}: {source}")]
    Csv {
        /// The file.
        path: PathBuf,
        /// The error.
        #[source]
        source: csv::Error,
    },
    /// Plotting error.
    #[error("cannot draw {path}: {message}")]
    Plot {
        /// The file.
        path: PathBuf,
        /// The error.
        message: String,
    },
}

/// One run in `summary.json`.
#[derive(Debug, Serialize)]
pub struct RunSummary {
    /// Run name.
    pub name: String,
    /// Compensation form (`kinematic-only`, `paper-2008`, `later`).
    pub controller: CompensationForm,
    /// Update law if adaptation is on, else null.
    pub adaptation: Option<UpdateLaw>,
    /// Simulated duration [s].
    pub duration_s: f64,
    /// Integral of |e| dt.
    pub iae: f64,
    /// Integral of e^2 dt.
    pub ise: f64,
    /// Integral of t |e| dt.
    pub itae: f64,
    /// Integral of t e^2 dt.
    pub itse: f64,
    /// Integral of (u_ref^2 + w_ref^2) dt of the commands that reached the robot.
    pub energy: f64,
    /// Mean distance error [m].
    pub mean_dist_error_m: f64,
    /// Max distance error [m].
    pub max_dist_error_m: f64,
    /// The scenario's windows.
    pub windows: Vec<WindowStats>,
    /// theta^ at the end.
    pub theta_hat_final: [f64; 6],
    /// The plant's true theta at the end (for reference).
    pub theta_true_final: [f64; 6],
    /// Per parameter, the largest relative change of theta^ over the second half of the run.
    pub theta_hat_drift: [f64; 6],
    /// The share of control periods whose command the controller clamped to a limit, in [0, 1].
    pub saturation_fraction: f64,
    /// The largest |theta^_i| over the run.
    pub theta_hat_peak: [f64; 6],
    /// Wall-clock time of the run [s].
    pub wall_time_s: f64,
}

/// The whole `summary.json`.
#[derive(Debug, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// The runs.
    pub runs: Vec<RunSummary>,
}

impl Summary {
    /// Builds the summary of `results`.
    pub fn new(scenario: &Scenario, results: &[RunResult]) -> Self {
        let runs = results
            .iter()
            .map(|r| RunSummary {
                name: r.name.clone(),
                controller: r.run.controller.dynamic.form,
                adaptation: r.run.controller.adaptation.enabled.then_some(r.run.controller.adaptation.law),
                duration_s: scenario.duration_s,
                iae: r.metrics.iae,
                ise: r.metrics.ise,
                itae: r.metrics.itae,
                itse: r.metrics.itse,
                energy: r.metrics.energy,
                mean_dist_error_m: r.metrics.mean(),
                max_dist_error_m: r.metrics.max,
                windows: r.metrics.windows(),
                theta_hat_final: r.samples.last().map(|s| s.theta_hat).unwrap_or([f64::NAN; 6]),
                theta_true_final: r.theta_true_final,
                theta_hat_drift: r.metrics.theta_hat_drift(),
                saturation_fraction: r.metrics.saturation_fraction(),
                theta_hat_peak: r.metrics.theta_hat_peak(),
                wall_time_s: r.wall_time_s,
            })
            .collect();
        Summary { scenario: scenario.name.clone(), runs }
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |source| OutputError::Io { path: path.to_path_buf(), source }
}

/// Writes `<dir>/<run>.csv` with [`CSV_HEADER`].
pub fn write_csv(dir: &Path, r: &RunResult) -> Result<PathBuf, OutputError> {
    let path = dir.join(format!("{}.csv", r.name));
    let csv_err = |source| OutputError::Csv { path: path.clone(), source };
    create_parent(&path)?;
    let file = File::create(&path).map_err(io_err(&path))?;
    let mut w = csv::Writer::from_writer(BufWriter::new(file));
    w.write_record(CSV_HEADER).map_err(csv_err)?;
    for s in &r.samples {
        let row = [s.t, s.x_d, s.y_d, s.x, s.y, s.psi, s.u, s.w, s.u_ref, s.w_ref, s.dist_error];
        let measured = [s.u_meas, s.w_meas];
        let fields = row.iter().chain(s.theta_hat.iter()).chain(measured.iter()).map(|v| v.to_string());
        w.write_record(fields).map_err(csv_err)?;
    }
    w.flush().map_err(io_err(&path))?;
    Ok(path)
}

/// Creates the folder of `path` (a run named `a/b` writes into `a/`).
pub fn create_parent(path: &Path) -> Result<(), OutputError> {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => std::fs::create_dir_all(p).map_err(io_err(p)),
        _ => Ok(()),
    }
}

/// Writes `<dir>/summary.json`.
pub fn write_summary(dir: &Path, summary: &Summary) -> Result<PathBuf, OutputError> {
    let path = dir.join("summary.json");
    let text = serde_json::to_string_pretty(summary).expect("summary is plain data");
    let mut f = File::create(&path).map_err(io_err(&path))?;
    f.write_all(text.as_bytes()).and_then(|_| f.write_all(b"\n")).map_err(io_err(&path))?;
    Ok(path)
}
