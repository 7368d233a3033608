//! A controller process's log (`controller run --log`) read back as a run result, with the same
//! metrics and plots as an in-process experiment: `sim-system` ends with them.

use std::path::Path;

use shared_types::config::{ResolvedRun, Scenario};

use super::{Metrics, RunResult, Sample};

/// Reads `path` (the controller's CSV) for `run` of `scenario`, up to `until_s` of trajectory
/// time (the steps after it answered a robot braking at the end of the run). Errors name the
/// file and line.
pub fn controller_log(path: &Path, scenario: &Scenario, run: &ResolvedRun, until_s: f64) -> Result<RunResult, String> {
    let mut metrics = Metrics::new(scenario.control_period_s, scenario.duration_s, &scenario.windows);
    let mut samples = vec![];
    for row in controller::telemetry_log::read(path)? {
        if row.t > until_s + 0.5 * scenario.control_period_s {
            break;
        }
        metrics.add(row.t, row.dist_error, row.v_ref, &row.theta_hat);
        samples.push(Sample {
            t: row.t,
            x_d: row.h_d[0],
            y_d: row.h_d[1],
            x: row.h[0],
            y: row.h[1],
            psi: f64::NAN,
            u: row.v[0],
            w: row.v[1],
            u_ref: row.v_ref[0],
            w_ref: row.v_ref[1],
            dist_error: row.dist_error,
            theta_hat: row.theta_hat,
            u_meas: row.v[0],
            w_meas: row.v[1],
        });
    }
    if samples.is_empty() {
        return Err(format!("{}: no steps logged", path.display()));
    }
    let theta_true_final = run.plant.theta.resolve("plant.theta").map(|t| t.0).unwrap_or([f64::NAN; 6]);
    Ok(RunResult { name: run.name.clone(), run: run.clone(), samples, metrics, theta_true_final, wall_time_s: 0.0 })
}

/// The periods of a plant's log (`plant-sim run --log`) up to `until_s` whose command did not
/// answer their own state (a late answer, or the zero of a stale command): (disturbed, all).
/// Where none is disturbed, the processes ran the same closed loop as the in-process runner.
pub fn disturbed_periods(path: &Path, until_s: f64) -> Result<(u64, u64), String> {
    let mut r = csv::Reader::from_path(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let headers = r.headers().map_err(|e| format!("{}: {e}", path.display()))?.clone();
    let col = |name: &str| {
        headers.iter().position(|h| h == name).ok_or_else(|| format!("{}: no column `{name}`", path.display()))
    };
    let (t, seq, answers) = (col("t")?, col("state_seq")?, col("cmd_state_seq")?);
    let (mut all, mut bad) = (std::collections::BTreeSet::new(), std::collections::BTreeSet::new());
    for (i, rec) in r.records().enumerate() {
        let rec = rec.map_err(|e| format!("{}: line {}: {e}", path.display(), i + 2))?;
        let num = |k: usize| -> Result<f64, String> {
            rec.get(k).unwrap_or("").parse().map_err(|_| format!("{}: line {}: not a number", path.display(), i + 2))
        };
        if num(t)? > until_s + 1e-6 {
            break;
        }
        let (s, a) = (num(seq)? as u64, num(answers)? as u64);
        all.insert(s);
        if a != s {
            bad.insert(s);
        }
    }
    Ok((bad.len() as u64, all.len() as u64))
}
