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
//!
//! Before the fit (each in its own file):
//! - `grid.rs`: a real-time log's jittered steps are resampled onto the grid of its median
//!   period;
//! - `screen.rs`: periods where a limit of the robot binds (eq. (1) cannot hold there) are
//!   left out of their windows' equations and counted; a log made mostly of them is refused.
//!   They are judged from eq. (1)'s predicted acceleration, with the inertias theta_1, theta_2
//!   two standard deviations above a first fit (measurement noise is not a limit), and judged
//!   again with the screened fit; how far the fit moves when the periods are judged with no
//!   margin is added to the standard deviations;
//! - `window.rs` holds the window equations, their IV fit, the delay search and the output
//!   error;
//! - `servo.rs`: a velocity-servo model is fitted too, and a log it describes far better than
//!   eq. (1) is refused with the servo's delay and time constants.
//!
//! The standard deviations are the larger of the IV estimator's and a jackknife's over ten
//! blocks of windows: the analytic ones assume independent window errors, which closed-loop
//! noise and the model's own error break (they were 5-12 times too small on noisy logs).

pub mod grid;
pub mod screen;
pub mod servo;
pub mod window;

use shared_types::config::Limits;

use window::{fit_all, output_error, theta_of};

pub use servo::ServoFit;

/// A log whose periods are more than this fraction limit-bound is refused.
pub const MAX_BOUND_FRACTION: f64 = 0.5;
/// A servo whose output error is below this fraction of eq. (1)'s (with eq. (1)'s above
/// [`SERVO_MIN_ERROR`]) describes the robot: eq. (1) does not. So does a servo that merely fits
/// better on a log that eq. (1) finds mostly limit-bound (with noise both errors share a floor).
pub const SERVO_RATIO: f64 = 0.25;
/// Eq. (1)'s output error below which it is taken to describe the robot whatever the servo does.
pub const SERVO_MIN_ERROR: f64 = 5e-4;
/// Only a servo faster than this fraction of the period counts: a slower first-order servo is
/// eq. (1) itself (theta_3 = theta_5 = 0, theta_4 = theta_6 = 1, theta_1 = theta_2 = T_s), and a
/// saturated eq. (1) robot looks like one.
pub const SERVO_MAX_TAU_PERIODS: f64 = 0.5;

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
    /// A step the grid cannot bridge.
    #[error(
        "row {row}: the time step is {dt} s where the log's period is {period} s (steps of up to 5 periods are \
         resampled; time going back or a longer gap is not: identify the stretch before or after it)"
    )]
    Irregular {
        /// The 1-based data row.
        row: usize,
        /// Its step [s].
        dt: f64,
        /// The median step [s].
        period: f64,
    },
    /// Most periods had a limit binding.
    #[error(
        "{dropped} of {periods} periods ({percent:.0}%) have a velocity or acceleration limit binding, where eq. (1) \
         does not hold: too few are left to identify it (drive the robot well inside its limits: a slower \
         trajectory, the adaptation off, lower gains)"
    )]
    Saturated {
        /// Periods left out.
        dropped: usize,
        /// Periods in all.
        periods: usize,
        /// dropped / periods in percent.
        percent: f64,
    },
    /// The log is a velocity servo's, not eq. (1)'s.
    #[error(
        "the robot is a velocity servo: eq. (1) does not describe it ({eq1}; a servo with time constants {tau_u:.2} \
         s (u) and {tau_w:.2} s (w) along the acceleration limits, after a delay of {delay_s:.2} s, has an output \
         error of {servo:.2}%). No initial_estimate is written: {remedy}"
    )]
    Servo {
        /// The servo's delay [s].
        delay_s: f64,
        /// Its time constants [s].
        tau_u: f64,
        /// Of w.
        tau_w: f64,
        /// How eq. (1) fared.
        eq1: String,
        /// The servo's output error [%].
        servo: f64,
        /// What to use instead.
        remedy: String,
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
#[derive(Debug, Clone, Default, PartialEq)]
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

impl Signals {
    /// Keeps the first `rows` rows.
    pub fn truncate(&mut self, rows: usize) {
        for v in [&mut self.t, &mut self.u, &mut self.w, &mut self.u_ref, &mut self.w_ref] {
            v.truncate(rows);
        }
    }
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
    /// The robot's limits (the scenario's, or the Pioneer's defaults): windows where one binds
    /// are dropped.
    pub limits: Limits,
}

impl Default for Options {
    fn default() -> Self {
        Self { window_s: 2.0, max_delay_s: 1.0, delay_s: None, limits: Limits::default() }
    }
}

/// One velocity row of eq. (1), fitted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RowFit {
    /// Estimates, in the row's parameter order.
    pub theta: [f64; 3],
    /// Their standard deviations: the larger of the IV estimator's and the jackknife's.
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
    /// Indices (0-based) of those parameters.
    pub not_pinned: Vec<usize>,
    /// The log was resampled onto an even grid, and its largest step jitter [s].
    pub resampled: Option<f64>,
    /// Periods left out because a limit bound in them, of the periods in all.
    pub bound_periods: (usize, usize),
    /// Eq. (1)'s output error at the result (normalised, both rows).
    pub output_error: f64,
    /// The best velocity servo for the log, for comparison.
    pub servo: Option<ServoFit>,
    /// Rows left out at the end as the stop after the run (`screen::stop_tail`).
    pub stop_rows: usize,
}

/// A log shorter than this is refused.
const MIN_ROWS: usize = 100;

/// Identifies eq. (1) and the delay from `s`.
pub fn identify(s: &Signals, opt: &Options) -> Result<Identified, IdentifyError> {
    if s.t.len() < MIN_ROWS {
        return Err(IdentifyError::TooShort { rows: s.t.len(), needed: MIN_ROWS });
    }
    let regular = grid::regularise(s)?;
    let mut found = on_grid(&regular.signals, regular.period, opt)?;
    found.resampled = regular.resampled.then_some(regular.max_jitter_s);
    // a resampled log's times jitter: whether that is the robot's (resampled) or the logger's
    // clock (the samples as they are, one per period) is not known, so how far the second
    // reading moves the fit is added to the standard deviations
    if let Some(alt) = grid::as_logged(s, &regular).and_then(|a| on_grid(&a, regular.period, opt).ok()) {
        for i in 0..6 {
            found.std[i] = found.std[i].hypot(found.theta[i] - alt.theta[i]);
        }
        (found.warnings, found.not_pinned) = not_pinned(&found.theta, &found.std);
    }
    Ok(found)
}

/// Identifies eq. (1) and the delay from `s`, one sample per `period`.
fn on_grid(s: &Signals, period: f64, opt: &Options) -> Result<Identified, IdentifyError> {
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
    let not_solvable = || IdentifyError::NotExcited {
        params: "theta_1..theta_6".into(),
        why: format!("no window of {} s gives a solvable system: the log is too short or constant", opt.window_s),
    };
    // the stop after the run, if the log ends with one, goes before anything is fitted
    let stop_rows = screen::stop_tail(s).min(s.t.len().saturating_sub(MIN_ROWS));
    let trimmed;
    let s = if stop_rows > 0 {
        let mut t = s.clone();
        t.truncate(s.t.len() - stop_rows);
        trimmed = t;
        &trimmed
    } else {
        s
    };
    // a first fit on every window, then again without the periods where a limit bound, judged
    // with that fit; then once more, judged with the screened fit
    let ((m, f), u0, w0, unc0, _) = fit_all(s, n, period, opt, None).ok_or_else(not_solvable)?;
    let periods = s.t.len().saturating_sub(m + 1);
    let mut fitted = ((m, f), u0, w0, unc0, 0);
    for _ in 0..screen::PASSES {
        let ((m, f), u, w, unc, _) = &fitted;
        let Some(bound) = screen::estimate(u, w, *unc, period, screen::INERTIA_SD)
            .map(|theta| screen::bound_periods(s, &opt.limits, &theta, *m, *f))
        else {
            break;
        };
        match fit_all(s, n, period, opt, Some(&bound)) {
            Some(r) => fitted = r,
            // no solvable system is left without the bound periods: all of them count
            None => {
                fitted.4 = bound.iter().skip(m + 1).filter(|x| **x).count();
                break;
            }
        }
    }
    // the screen's own uncertainty: the fit again with the periods the plain estimate (no margin)
    // finds bound; how far it moves is added to the standard deviations (with noise, clamps too
    // small to tell from it stay in or go out with the margin, and bias theta_1 and theta_2)
    let ((m, f), u, w, unc, _) = &fitted;
    let screen_shift = screen::estimate(u, w, *unc, period, 0.0)
        .map(|theta| screen::bound_periods(s, &opt.limits, &theta, *m, *f))
        .and_then(|bound| fit_all(s, n, period, opt, Some(&bound)))
        .map(|(_, ua, wa, unca, _)| {
            let (a, b) = (theta_of(u, w, *unc, period), theta_of(&ua, &wa, unca, period));
            std::array::from_fn::<f64, 6, _>(|i| (a[i] - b[i]).abs())
        });
    let ((m, f), u_row, w_row, uncorrected, skipped) = fitted;
    let servo = servo::fit(s, period, &opt.limits, opt.max_delay_s);
    let output_error = output_error(s, &u_row, &w_row, m, f, period, &opt.limits);
    let mostly_bound = periods > 0 && skipped as f64 > MAX_BOUND_FRACTION * periods as f64;
    if let Some(sv) = servo {
        let better = sv.error() < SERVO_RATIO * output_error || (mostly_bound && sv.error() < output_error);
        let fast = sv.tau_u.max(sv.tau_w) <= SERVO_MAX_TAU_PERIODS * period;
        if output_error > SERVO_MIN_ERROR && better && fast {
            let eq1 = if output_error.is_finite() {
                format!("eq. (1)'s output error is {:.2}%", 100.0 * output_error)
            } else {
                "eq. (1) fitted to it diverges".to_string()
            };
            let d = sv.delay_s;
            let remedy = if d >= 0.5 * period {
                format!(
                    "use the robust law with delay_s = {d:.2} and predictor = \"servo\", or the kinematic law \
                     (compensation = \"kinematic-only\"); to simulate it, [plant] model = \"servo\", \
                     command_delay_s = {d:.2}"
                )
            } else {
                "use the robust law (no delay to compensate), or the kinematic law (compensation = \
                 \"kinematic-only\"); to simulate it, [plant] model = \"servo\""
                    .to_string()
            };
            return Err(IdentifyError::Servo {
                delay_s: d,
                tau_u: sv.tau_u,
                tau_w: sv.tau_w,
                eq1,
                servo: 100.0 * sv.error(),
                remedy,
            });
        }
    }
    if mostly_bound {
        return Err(IdentifyError::Saturated {
            dropped: skipped,
            periods,
            percent: 100.0 * skipped as f64 / periods as f64,
        });
    }
    let delay_s = (m as f64 + f) * period;
    let theta = theta_of(&u_row, &w_row, uncorrected, period);
    let mut std = [u_row.std[0], w_row.std[0], u_row.std[1], u_row.std[2], w_row.std[1], w_row.std[2]];
    if let Some(shift) = screen_shift {
        for (sd, d) in std.iter_mut().zip(shift) {
            *sd = sd.hypot(d);
        }
    }
    let (warnings, not_pinned) = not_pinned(&theta, &std);
    for (p, i) in [(1, 0), (2, 1)] {
        if theta[i] <= 0.0 {
            return Err(IdentifyError::NotExcited {
                params: format!("theta_{p}"),
                why: format!(
                    "it comes out {:.4} +- {:.4}, and no robot has theta_{p} <= 0: the log does not pin it down \
                     (too noisy, or too little of the motion it multiplies); no estimate is written",
                    theta[i], std[i]
                ),
            });
        }
    }
    Ok(Identified {
        theta,
        std,
        delay_s,
        period_s: period,
        u_row,
        w_row,
        warnings,
        not_pinned,
        resampled: None,
        bound_periods: (skipped, periods),
        output_error,
        servo,
        stop_rows,
    })
}

/// The warnings for the parameters `std` does not pin down (relative standard deviation above
/// 10%), and their indices.
fn not_pinned(theta: &[f64; 6], std: &[f64; 6]) -> (Vec<String>, Vec<usize>) {
    let mut warnings = vec![];
    let mut not_pinned = vec![];
    for i in 0..6 {
        if std[i] > 0.1 * theta[i].abs() {
            let why = if std[i] * 3.0 > theta[i].abs() { "not distinguishable from zero" } else { "uncertain" };
            let motion = match i {
                0 => "changes of speed (u')",
                1 => "changes of turn rate (w')",
                2 => "turns at speed (w^2)",
                3 => "steady driving (u)",
                4 => "turns at speed (u w)",
                _ => "steady turning (w)",
            };
            warnings.push(format!(
                "theta_{} is not pinned down by this log: {:.4} +- {:.4} ({why}; more of the motion it multiplies, \
                 {motion}, pins it down)",
                i + 1,
                theta[i],
                std[i]
            ));
            not_pinned.push(i);
        }
    }
    (warnings, not_pinned)
}

#[cfg(test)]
mod tests {
    use super::*;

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
