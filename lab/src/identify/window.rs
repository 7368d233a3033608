//! The window equations of eq. (1) and their fit (see the module above for the method): the
//! held command's integral, the equations of both rows for a delay, the instrumental-variable
//! fit with outlier rejection and the jackknife, the trapezoid's inertia bias undone, the
//! output error, and the delay search that ties them together.

use nalgebra::{Matrix3, Vector3};
use shared_types::config::Limits;

use super::{Options, RowFit, Signals};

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
/// A period of `bound` is left out of its window's equations (its increment of u and w on the
/// left and its integrals on the right: eq. (1) holds period by period, so the sum over the
/// others still holds), and a window more than half bound is dropped. The last value counts
/// the periods of `bound` (left out).
fn equations(
    s: &Signals,
    n: usize,
    m: usize,
    f: f64,
    period: f64,
    theta: Option<&[f64; 6]>,
    bound: Option<&[bool]>,
) -> (Vec<Row>, Vec<Row>, usize) {
    let skipped = bound.map_or(0, |b| b.iter().skip(m + 1).filter(|x| **x).count());
    let (mut eu, mut ew) = (vec![], vec![]);
    let len = s.t.len();
    // eq. (1)'s u', w' at sample i under the command sent at j
    let rates = |th: &[f64; 6], i: usize, j: usize| {
        let (u, w) = (s.u[i], s.w[i]);
        ((th[2] * w * w - th[3] * u + s.u_ref[j]) / th[0], (-th[4] * u * w - th[5] * w + s.w_ref[j]) / th[1])
    };
    let mut j = m + 1;
    while j + n < len {
        let is_bound = |i: usize| bound.is_some_and(|b| b[i]);
        if 2 * (j..j + n).filter(|&i| is_bound(i)).count() > n {
            j += n;
            continue;
        }
        let (mut du, mut dw) = (0.0, 0.0);
        let (mut iu, mut iw, mut iw2, mut iuw) = (0.0, 0.0, 0.0, 0.0);
        for i in (j..j + n).filter(|&i| !is_bound(i)) {
            du += s.u[i + 1] - s.u[i];
            dw += s.w[i + 1] - s.w[i];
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
        let free = || (j..j + n).filter(|&i| !is_bound(i));
        let ur: Option<f64> = free().map(|i| held_integral(&s.u_ref, i, m, f, period)).sum();
        let wr: Option<f64> = free().map(|i| held_integral(&s.w_ref, i, m, f, period)).sum();
        if let (Some(ur), Some(wr)) = (ur, wr) {
            eu.push(([du, -iw2, iu], ur));
            ew.push(([dw, iuw, iw], wr));
        }
        j += n;
    }
    (eu, ew, skipped)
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
    let analytic = [(var * cov[(0, 0)]).sqrt(), (var * cov[(1, 1)]).sqrt(), (var * cov[(2, 2)]).sqrt()];
    // delete-a-block jackknife over contiguous blocks of windows: variability the analytic
    // formula misses (closed-loop noise correlated across windows, the model's own error)
    const BLOCKS: usize = 10;
    let size = rows.len().div_ceil(BLOCKS).max(1);
    let leave_out: Vec<Vector3<f64>> = (0..BLOCKS)
        .filter_map(|b| solve(&|i| inliers[i] && i >= lag && inliers[i - lag] && i / size != b).map(|r| r.0))
        .collect();
    let mut std = analytic;
    if leave_out.len() >= 3 {
        let g = leave_out.len() as f64;
        let mean = leave_out.iter().sum::<Vector3<f64>>() / g;
        for (p, sd) in std.iter_mut().enumerate() {
            let jack = ((g - 1.0) / g * leave_out.iter().map(|t| (t[p] - mean[p]).powi(2)).sum::<f64>()).sqrt();
            *sd = sd.max(jack);
        }
    }
    Some(RowFit {
        theta: theta.into(),
        std,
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
/// The simulation holds accelerations and velocities within `limits`, as the robot does.
pub(super) fn output_error(
    s: &Signals,
    fu: &RowFit,
    fw: &RowFit,
    m: usize,
    f: f64,
    period: f64,
    limits: &Limits,
) -> f64 {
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
            let du = ((t3 * w * w - t4 * u + s.u_ref[j]) / t1).clamp(-limits.du_max, limits.du_max);
            let dw = ((-t5 * u * w - t6 * w + s.w_ref[j]) / t2).clamp(-limits.dw_max, limits.dw_max);
            u = (u + du * h).clamp(-limits.u_max, limits.u_max);
            w = (w + dw * h).clamp(-limits.w_max, limits.w_max);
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

/// The delay search and fit on `s`, windows holding a period of `bound` left out: the delay (m,
/// f), the rows' fits, whether the trapezoid correction was skipped (a first estimate was not
/// physical), the bound periods left out.
#[allow(clippy::type_complexity)]
pub(super) fn fit_all(
    s: &Signals,
    n: usize,
    period: f64,
    opt: &Options,
    bound: Option<&[bool]>,
) -> Option<((usize, f64), RowFit, RowFit, bool, usize)> {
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
        let (eu, ew, _) = equations(s, n, m, f, period, None, bound);
        if eu.len() < 10 {
            break;
        }
        let (Some(fu), Some(fw)) = (fit(&eu), fit(&ew)) else { continue };
        let cost = output_error(s, &fu, &fw, m, f, period, &opt.limits);
        if best.as_ref().is_none_or(|b| cost < b.0) {
            best = Some((cost, m, f));
        }
    }
    // at the chosen delay: a first fit, then the fit on the corrected integrals
    let (_, m, f) = best?;
    let (eu, ew, skipped) = equations(s, n, m, f, period, None, bound);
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
        return Some(((m, f), fu, fw, true, skipped));
    }
    let (eu, ew, skipped) = equations(s, n, m, f, period, Some(&first), bound);
    Some(((m, f), fit(&eu)?, fit(&ew)?, false, skipped))
}

/// theta_1..6 of the rows' fits.
pub(super) fn theta_of(u_row: &RowFit, w_row: &RowFit, uncorrected: bool, period: f64) -> [f64; 6] {
    let (theta1, theta2) = if uncorrected {
        (unbias_inertia(u_row.theta[0], u_row.theta[2], period), unbias_inertia(w_row.theta[0], w_row.theta[2], period))
    } else {
        (u_row.theta[0], w_row.theta[0])
    };
    [theta1, theta2, u_row.theta[1], u_row.theta[2], w_row.theta[1], w_row.theta[2]]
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
}
