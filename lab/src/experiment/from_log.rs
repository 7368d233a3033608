//! A controller process's log (`controller run --log`) read back as a run result, with the same
//! metrics and plots as an in-process experiment: `sim-system` ends with them.

use std::path::Path;

use shared_types::config::{ResolvedRun, Scenario};

use super::{Metrics, RunResult, Sample};

/// Reads `path` (the controller's CSV) for `run` of `scenario`, up to `until_s` of trajectory
/// time (the steps after it answered a robot braking at the end of the run). Errors name the
/// file and line.
pub fn controller_log(path: &Path, scenario: &Scenario, run: &ResolvedRun, until_s: f64) -> Result<RunResult, String> {
    let mut r = csv::Reader::from_path(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let headers = r.headers().map_err(|e| format!("{}: {e}", path.display()))?.clone();
    let col = |name: &str| {
        headers.iter().position(|h| h == name).ok_or_else(|| format!("{}: no column `{name}`", path.display()))
    };
    let names = [
        "t",
        "x_d",
        "y_d",
        "x",
        "y",
        "dist_error",
        "u_ref",
        "w_ref",
        "u",
        "w",
        "theta_hat_1",
        "theta_hat_2",
        "theta_hat_3",
        "theta_hat_4",
        "theta_hat_5",
        "theta_hat_6",
    ];
    let idx: Vec<usize> = names.iter().map(|n| col(n)).collect::<Result<_, _>>()?;
    let mut metrics = Metrics::new(scenario.control_period_s, scenario.duration_s, &scenario.windows);
    let mut samples = vec![];
    for (line, rec) in r.records().enumerate() {
        let rec = rec.map_err(|e| format!("{}: {e}", path.display()))?;
        let mut v = [0.0; 16];
        for (k, &i) in idx.iter().enumerate() {
            let field = rec.get(i).unwrap_or("");
            v[k] = field.parse().map_err(|_| {
                format!("{}: line {}: `{}` = `{field}` is not a number", path.display(), line + 2, names[k])
            })?;
        }
        if v[0] > until_s + 0.5 * scenario.control_period_s {
            break;
        }
        let theta_hat = [v[10], v[11], v[12], v[13], v[14], v[15]];
        metrics.add(v[0], v[5], [v[6], v[7]], &theta_hat);
        samples.push(Sample {
            t: v[0],
            x_d: v[1],
            y_d: v[2],
            x: v[3],
            y: v[4],
            psi: f64::NAN,
            u: v[8],
            w: v[9],
            u_ref: v[6],
            w_ref: v[7],
            dist_error: v[5],
            theta_hat,
            u_meas: v[8],
            w_meas: v[9],
        });
    }
    if samples.is_empty() {
        return Err(format!("{}: no steps logged", path.display()));
    }
    let theta_true_final = run.plant.theta.resolve("plant.theta").map(|t| t.0).unwrap_or([f64::NAN; 6]);
    Ok(RunResult { name: run.name.clone(), run: run.clone(), samples, metrics, theta_true_final, wall_time_s: 0.0 })
}
