//! Identification of eq. (1) from a log (`identify`): theta_1..theta_6 by least squares, and
//! the command-to-motion delay by a search over candidate delays.
//!
//! Eq. (1)'s velocity rows, integrated over a window [t_j, t_j + W] (the window integral is the
//! derivative filter: it turns u' into a difference, so no sample is differentiated):
//!
//! ```text
//! int u_ref(t - tau) dt = theta_1 (u(t_j+W) - u(t_j)) - theta_3 int w^2 dt + theta_4 int u dt
//! int w_ref(t - tau) dt = theta_2 (w(t_j+W) - w(t_j)) + theta_5 int u w dt + theta_6 int w dt
//! ```
//!
//! Commands are held over each period (zero-order hold) and delayed by tau, so their integral is
//! exact for any tau; the state integrals use the trapezoid rule. Windows do not overlap, so the
//! equations' errors are independent. The estimator is instrumental-variable least squares with
//! the regressor of an earlier window as the instrument: in closed loop the command answers the
//! measurement noise, which biases plain least squares (Ljung 1999, sec. 7.6 and 13.4); the
//! standard deviations are the IV estimator's. Windows whose residual exceeds 4 sigma (an acceleration or velocity limit was hit:
//! eq. (1) did not hold) are dropped and the fit repeated. The delay is the candidate on a grid
//! of a tenth of the period whose fit, simulated from the commands alone, stays closest to the
//! measured velocities (output error).

use nalgebra::{Matrix3, Vector3};

/// Why a log cannot be identified.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum IdentifyError {
    /// Too few rows.
    #[error("the log has {rows} rows; identification needs at least {needed} (at least {needed} control periods)")]
    TooShort {
        /// Rows found.
        rows: usize,
        /// Rows needed.
        needed: usize,
    },
    /// The sample times are not evenly spaced.
    #[error("row {row}: the time step is {dt} s where the log's period is {period} s (every period must be logged)")]
    Irregular {
        /// The 1-based data row.
        row: usize,
        /// Its step [s].
        dt: f64,
        /// The median step [s].
        period: f64,
    },
    /// A parameter's regressor never moves.
    #[error("{params}: too poorly excited ({why})")]
    NotExcited {
        /// The parameters, e.g. "theta_2, theta_5, theta_6".
        params: String,
        /// What the log lacks.
        why: String,
    },
}

/// The samples identification needs, one per control period.
#[derive(Debug, Clone, Default)]
pub struct Signals {
    /// Time [s].
    pub t: Vec<f64>,
    /// Measured u [m/s].
    pub u: Vec<f64>,
    /// Measured w [rad/s].
    pub w: Vec<f64>,
    /// Command u_ref held over the period that follows [m/s].
    pub u_ref: Vec<f64>,
    /// Command w_ref [rad/s].
    pub w_ref: Vec<f64>,
}

/// Settings of the fit.
#[derive(Debug, Clone, Copy)]
pub struct Options {
    /// Window length W [s].
    pub window_s: f64,
    /// Largest delay tried [s].
    pub max_delay_s: f64,
    /// A known delay [s]: no search.
    pub delay_s: Option<f64>,
}

impl Default for Options {
    fn default() -> Self {
        Self { window_s: 2.0, max_delay_s: 1.0, delay_s: None }
    }
}

/// One velocity row of eq. (1), fitted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RowFit {
    /// Estimates, in the row's parameter order.
    pub theta: [f64; 3],
    /// Their standard deviations.
    pub std: [f64; 3],
    /// RMS residual of the window equations [m/s s or rad/s s].
    pub rms: f64,
    /// RMS of the left-hand side, for scale.
    pub rms_lhs: f64,
    /// Windows used and windows dropped as outliers.
    pub used: usize,
    /// Windows dropped.
    pub dropped: usize,
}

/// The result of identification.
#[derive(Debug, Clone, PartialEq)]
pub struct Identified {
    /// theta_1..theta_6.
    pub theta: [f64; 6],
    /// Standard deviations of theta_1..theta_6.
    pub std: [f64; 6],
    /// Command-to-motion delay [s] beyond the zero-order hold.
    pub delay_s: f64,
    /// The log's period [s].
    pub period_s: f64,
    /// The u row (theta_1, theta_3, theta_4).
    pub u_row: RowFit,
    /// The w row (theta_2, theta_5, theta_6).
    pub w_row: RowFit,
    /// Parameters whose estimate the log does not pin down (relative standard deviation above
    /// 10%), with the reason.
    pub warnings: Vec<String>,
}

/// Integral over period i (from t_i to t_i+1) of a held command delayed by tau = (m + f) T.
fn held_integral(c: &[f64], i: usize, m: usize, f: f64, period: f64) -> Option<f64> {
    let now = i.checked_sub(m)?;
    let before = if f > 0.0 { c[now.checked_sub(1)?] } else { 0.0 };
    Some(period * (f * before + (1.0 - f) * c[now]))
}

type Row = ([f64; 3], f64);

/// The window equations of both rows for delay (m + f) periods. With a first estimate `theta`,
/// each period's trapezoid is corrected to third order by the endpoint-derivative term
/// (T^2/12)(g'(t_i+) - g'(t_i+1-)), the derivatives taken from eq. (1) with that estimate (the
/// command is held within the period, so both one-sided derivatives are known).
fn equations(s: &Signals, n: usize, m: usize, f: f64, period: f64, theta: Option<&[f64; 6]>) -> (Vec<Row>, Vec<Row>) {
    let (mut eu, mut ew) = (vec![], vec![]);
    let len = s.t.len();
    // eq. (1)'s u', w' at sample i under the command sent at j
    let rates = |th: &[f64; 6], i: usize, j: usize| {
        let (u, w) = (s.u[i], s.w[i]);
        ((th[2] * w * w - th[3] * u + s.u_ref[j]) / th[0], (-th[4] * u * w - th[5] * w + s.w_ref[j]) / th[1])
    };
    let mut j = m + 1;
    while j + n < len {
        let (mut iu, mut iw, mut iw2, mut iuw) = (0.0, 0.0, 0.0, 0.0);
        for i in j..j + n {
            iu += 0.5 * period * (s.u[i] + s.u[i + 1]);
            iw += 0.5 * period * (s.w[i] + s.w[i + 1]);
            iw2 += 0.5 * period * (s.w[i] * s.w[i] + s.w[i + 1] * s.w[i + 1]);
            iuw += 0.5 * period * (s.u[i] * s.w[i] + s.u[i + 1] * s.w[i + 1]);
            if let Some(th) = theta {
                let start = if f > 0.0 { i - m - 1 } else { i - m };
                let (du0, dw0) = rates(th, i, start);
                let (du1, dw1) = rates(th, i + 1, i - m);
                let c = period * period / 12.0;
                let (u0, w0, u1, w1) = (s.u[i], s.w[i], s.u[i + 1], s.w[i + 1]);
                iu += c * (du0 - du1);
                iw += c * (dw0 - dw1);
                iw2 += c * (2.0 * w0 * dw0 - 2.0 * w1 * dw1);
                iuw += c * ((du0 * w0 + u0 * dw0) - (du1 * w1 + u1 * dw1));
            }
        }
        let ur: Option<f64> = (j..j + n).map(|i| held_integral(&s.u_ref, i, m, f, period)).sum();
        let wr: Option<f64> = (j..j + n).map(|i| held_integral(&s.w_ref, i, m, f, period)).sum();
        if let (Some(ur), Some(wr)) = (ur, wr) {
            eu.push(([s.u[j + n] - s.u[j], -iw2, iu], ur));
            ew.push(([s.w[j + n] - s.w[j], iuw, iw], wr));
        }
        j += n;
    }
    (eu, ew)
}

/// Instrumental-variable least squares on `rows` (instrument: the regressor of the window two
/// before, which shares no sample with this one, so measurement noise fed back through the
/// closed loop does not bias the estimate), dropping 4-sigma outliers; None if singular.
fn fit(rows: &[Row]) -> Option<RowFit> {
    fit_lagged(rows, 2)
}

fn fit_lagged(rows: &[Row], lag: usize) -> Option<RowFit> {
    let solve = |keep: &dyn Fn(usize) -> bool| -> Option<(Vector3<f64>, Matrix3<f64>, f64, usize)> {
        let (mut zx, mut zz, mut zy, mut k) = (Matrix3::zeros(), Matrix3::zeros(), Vector3::zeros(), 0usize);
        for i in (lag..rows.len()).filter(|&i| keep(i)) {
            let (x, y) = rows[i];
            let (x, z) = (Vector3::from(x), Vector3::from(rows[i - lag].0));
            zx += z * x.transpose();
            zz += z * z.transpose();
            zy += z * y;
            k += 1;
        }
        let inv = zx.try_inverse()?;
        let theta = inv * zy;
        let rss: f64 = (lag..rows.len())
            .filter(|&i| keep(i))
            .map(|i| (rows[i].1 - Vector3::from(rows[i].0).dot(&theta)).powi(2))
            .sum();
        // Cov = sigma^2 (Z^T X)^-1 Z^T Z (X^T Z)^-1
        Some((theta, inv * zz * inv.transpose(), rss, k))
    };
    // reject 4-sigma windows, re-estimating sigma from the inliers, until the set settles: a
    // window where a limit was hit has a residual far above the others
    let mut inliers = vec![true; rows.len()];
    let mut current = solve(&|_| true)?;
    for _ in 0..10 {
        let (theta, _, rss, k) = current;
        let sigma = (rss / (k.saturating_sub(3).max(1)) as f64).sqrt();
        let next: Vec<bool> =
            rows.iter().map(|(x, y)| (y - Vector3::from(*x).dot(&theta)).abs() <= 4.0 * sigma).collect();
        if next == inliers {
            break;
        }
        inliers = next;
        current = solve(&|i| inliers[i] && i >= lag && inliers[i - lag])?;
    }
    let (theta, cov, rss, k) = current;
    let var = rss / k.saturating_sub(3).max(1) as f64;
    let rms_lhs = (rows.iter().map(|(_, y)| y * y).sum::<f64>() / rows.len().max(1) as f64).sqrt();
    Some(RowFit {
        theta: theta.into(),
        std: [(var * cov[(0, 0)]).sqrt(), (var * cov[(1, 1)]).sqrt(), (var * cov[(2, 2)]).sqrt()],
        rms: (rss / k.max(1) as f64).sqrt(),
        rms_lhs,
        used: k,
        dropped: rows.len() - lag - k,
    })
}

/// Undoes the trapezoid rule's bias on the inertia terms. Within a period the command is held,
/// so the error of the trapezoid integral of u telescopes over a window to
/// -(T^2/12) (u'(end) - u'(start)) = (T^2/12) (theta_4/theta_1) Delta u + ..., which adds
/// theta_4^2 T^2 / (12 theta_1) to the fitted coefficient of Delta u (likewise theta_6 and theta_2):
/// c = theta + k^2 T^2 / (12 theta), solved for theta.
fn unbias_inertia(c: f64, k: f64, period: f64) -> f64 {
    let d = c * c - k * k * period * period / 3.0;
    if c > 0.0 && d > 0.0 {
        (c + d.sqrt()) / 2.0
    } else {
        c
    }
}

/// How far eq. (1), fitted at delay (m + f) periods and driven by the logged commands alone,
/// strays from the measured velocities (normalised RMS of both rows). Unlike the equation
/// residual, this output error is not fooled by measurement noise fed back through the closed
/// loop, so it is what tells the delays apart.
fn output_error(s: &Signals, fu: &RowFit, fw: &RowFit, m: usize, f: f64, period: f64) -> f64 {
    let [t1, t3, t4] = fu.theta;
    let [t2, t5, t6] = fw.theta;
    if t1 <= 0.0 || t2 <= 0.0 {
        return f64::INFINITY;
    }
    const SUB: usize = 10;
    let h = period / SUB as f64;
    let (mut u, mut w) = (s.u[m + 1], s.w[m + 1]);
    let (mut eu, mut ew, mut nu, mut nw) = (0.0, 0.0, 0.0, 0.0);
    for i in m + 1..s.t.len() - 1 {
        for k in 0..SUB {
            // the command on the wheels: the one sent m periods back, or m + 1 in the first f
            let j = if (k as f64) < f * SUB as f64 { i - m - 1 } else { i - m };
            let du = (t3 * w * w - t4 * u + s.u_ref[j]) / t1;
            let dw = (-t5 * u * w - t6 * w + s.w_ref[j]) / t2;
            u += du * h;
            w += dw * h;
        }
        if !(u.is_finite() && w.is_finite()) {
            return f64::INFINITY;
        }
        eu += (u - s.u[i + 1]).powi(2);
        ew += (w - s.w[i + 1]).powi(2);
        nu += s.u[i + 1].powi(2);
        nw += s.w[i + 1].powi(2);
    }
    eu / nu.max(1e-12) + ew / nw.max(1e-12)
}

/// The median time step, after checking the steps are even.
fn period(t: &[f64]) -> Result<f64, IdentifyError> {
    let mut steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    let period = steps[steps.len() / 2];
    for (i, w) in t.windows(2).enumerate() {
        let dt = w[1] - w[0];
        if !(dt - period).abs().le(&(0.01 * period)) || period <= 0.0 {
            return Err(IdentifyError::Irregular { row: i + 2, dt, period });
        }
    }
    Ok(period)
}

/// Identifies eq. (1) and the delay from `s`.
pub fn identify(s: &Signals, opt: &Options) -> Result<Identified, IdentifyError> {
    const MIN_ROWS: usize = 100;
    if s.t.len() < MIN_ROWS {
        return Err(IdentifyError::TooShort { rows: s.t.len(), needed: MIN_ROWS });
    }
    let period = period(&s.t)?;
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    if rms(&s.w) < 1e-3 || rms(&s.w_ref) < 1e-3 {
        return Err(IdentifyError::NotExcited {
            params: "theta_2, theta_5, theta_6".into(),
            why: "the robot never turns: |w| stays below 1e-3 rad/s".into(),
        });
    }
    if rms(&s.u) < 1e-3 || rms(&s.u_ref) < 1e-3 {
        return Err(IdentifyError::NotExcited {
            params: "theta_1, theta_3, theta_4, theta_5".into(),
            why: "the robot never drives: |u| stays below 1 mm/s".into(),
        });
    }
    let n = ((opt.window_s / period).round() as usize).max(1);
    let steps = (opt.max_delay_s / period * 10.0).round() as usize;
    let candidates = match opt.delay_s {
        Some(d) => {
            let k = (d / period * 10.0).round() as usize;
            k..=k
        }
        None => 0..=steps,
    };
    let mut best: Option<(f64, usize, f64)> = None;
    for k in candidates {
        let (m, f) = (k / 10, (k % 10) as f64 / 10.0);
        let (eu, ew) = equations(s, n, m, f, period, None);
        if eu.len() < 10 {
            break;
        }
        let (Some(fu), Some(fw)) = (fit(&eu), fit(&ew)) else { continue };
        let cost = output_error(s, &fu, &fw, m, f, period);
        if best.as_ref().is_none_or(|b| cost < b.0) {
            best = Some((cost, m, f));
        }
    }
    // at the chosen delay: a first fit, then the fit on the corrected integrals
    let fits = best.and_then(|(_, m, f)| {
        let (eu, ew) = equations(s, n, m, f, period, None);
        let (fu, fw) = (fit(&eu)?, fit(&ew)?);
        let first = [
            unbias_inertia(fu.theta[0], fu.theta[2], period),
            unbias_inertia(fw.theta[0], fw.theta[2], period),
            fu.theta[1],
            fu.theta[2],
            fw.theta[1],
            fw.theta[2],
        ];
        if first[0] <= 0.0 || first[1] <= 0.0 {
            return Some(((m as f64 + f) * period, fu, fw, true));
        }
        let (eu, ew) = equations(s, n, m, f, period, Some(&first));
        Some(((m as f64 + f) * period, fit(&eu)?, fit(&ew)?, false))
    });
    let Some((delay_s, u_row, w_row, uncorrected)) = fits else {
        return Err(IdentifyError::NotExcited {
            params: "theta_1..theta_6".into(),
            why: format!("no window of {} s gives a solvable system: the log is too short or constant", opt.window_s),
        });
    };
    let (theta1, theta2) = if uncorrected {
        (unbias_inertia(u_row.theta[0], u_row.theta[2], period), unbias_inertia(w_row.theta[0], w_row.theta[2], period))
    } else {
        (u_row.theta[0], w_row.theta[0])
    };
    let theta = [theta1, theta2, u_row.theta[1], u_row.theta[2], w_row.theta[1], w_row.theta[2]];
    let std = [u_row.std[0], w_row.std[0], u_row.std[1], u_row.std[2], w_row.std[1], w_row.std[2]];
    let mut warnings = vec![];
    for i in 0..6 {
        if std[i] > 0.1 * theta[i].abs() {
            let why = if std[i] * 3.0 > theta[i].abs() { "not distinguishable from zero" } else { "uncertain" };
            warnings.push(format!(
                "theta_{} is poorly excited by this log: {:.4} +- {:.4} ({why}; a longer or livelier run pins it down)",
                i + 1,
                theta[i],
                std[i]
            ));
        }
    }
    for (p, i) in [(1, 0), (2, 1)] {
        if theta[i] <= 0.0 {
            warnings
                .push(format!("theta_{p} = {:.4} is not physical (must be > 0): do not use this estimate", theta[i]));
        }
    }
    Ok(Identified { theta, std, delay_s, period_s: period, u_row, w_row, warnings })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn held_integral_splits_a_period_between_two_commands() {
        let c = [1.0, 2.0, 3.0];
        assert_eq!(held_integral(&c, 2, 0, 0.0, 0.1), Some(0.1 * 3.0));
        assert!((held_integral(&c, 2, 1, 0.5, 0.1).unwrap() - 0.1 * (0.5 * 1.0 + 0.5 * 2.0)).abs() < 1e-15);
        assert_eq!(held_integral(&c, 0, 1, 0.0, 0.1), None);
    }

    #[test]
    fn short_and_still_logs_are_refused_with_the_parameters_named() {
        let s = Signals { t: (0..50).map(|k| k as f64 * 0.1).collect(), ..Default::default() };
        assert!(matches!(identify(&s, &Options::default()), Err(IdentifyError::TooShort { rows: 50, .. })));
        let n = 500;
        let s = Signals {
            t: (0..n).map(|k| k as f64 * 0.1).collect(),
            u: vec![0.3; n],
            w: vec![0.0; n],
            u_ref: vec![0.3; n],
            w_ref: vec![0.0; n],
        };
        let e = identify(&s, &Options::default()).unwrap_err().to_string();
        assert!(e.contains("theta_2, theta_5, theta_6") && e.contains("never turns"), "{e}");
    }
}
