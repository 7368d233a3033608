//! Tracking metrics accumulated sample by sample (no history kept): the author's distance error,
//! IAE, ISE, ITAE, ITSE, control energy, per-window mean and max, and parameter drift.

use serde::Serialize;
use shared_types::config::Window;

/// Mean and max distance error over one window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WindowStats {
    /// Start [s].
    pub from_s: f64,
    /// End [s].
    pub to_s: f64,
    /// Mean of ||h_d - h|| over the samples in [from_s, to_s] [m].
    pub mean_dist_error_m: f64,
    /// Max of ||h_d - h|| over the same samples [m].
    pub max_dist_error_m: f64,
}

#[derive(Debug, Clone, Copy)]
struct WindowAcc {
    window: Window,
    sum: f64,
    max: f64,
    n: u64,
}

/// Accumulates metrics over a run sampled every `dt`.
#[derive(Debug, Clone)]
pub struct Metrics {
    dt: f64,
    duration_s: f64,
    /// Integral of |e| dt [m s].
    pub iae: f64,
    /// Integral of e^2 dt [m^2 s].
    pub ise: f64,
    /// Integral of t |e| dt [m s^2].
    pub itae: f64,
    /// Integral of t e^2 dt [m^2 s^2].
    pub itse: f64,
    /// Integral of (u_ref^2 + w_ref^2) dt of the commands.
    pub energy: f64,
    sum: f64,
    n: u64,
    /// Max distance error [m].
    pub max: f64,
    windows: Vec<WindowAcc>,
    theta_half: Option<[f64; 6]>,
    drift: [f64; 6],
    saturated: u64,
    peak: [f64; 6],
}

impl Metrics {
    /// For a run of `duration_s` sampled every `dt`, with the windows to report.
    pub fn new(dt: f64, duration_s: f64, windows: &[Window]) -> Self {
        Self {
            dt,
            duration_s,
            iae: 0.0,
            ise: 0.0,
            itae: 0.0,
            itse: 0.0,
            energy: 0.0,
            sum: 0.0,
            n: 0,
            max: 0.0,
            windows: windows.iter().map(|&window| WindowAcc { window, sum: 0.0, max: 0.0, n: 0 }).collect(),
            theta_half: None,
            drift: [0.0; 6],
            saturated: 0,
            peak: [0.0; 6],
        }
    }

    /// Counts a period whose command the controller had to clamp to a limit.
    pub fn add_saturated(&mut self, saturated: bool) {
        self.saturated += saturated as u64;
    }

    /// The share of periods whose command was clamped, in [0, 1].
    pub fn saturation_fraction(&self) -> f64 {
        self.saturated as f64 / self.n.max(1) as f64
    }

    /// The largest |theta^_i| over the run.
    pub fn theta_hat_peak(&self) -> [f64; 6] {
        self.peak
    }

    /// Adds the sample at time `t`: distance error `e`, command `v_ref`, estimate `theta_hat`.
    pub fn add(&mut self, t: f64, e: f64, v_ref: [f64; 2], theta_hat: &[f64; 6]) {
        let dt = self.dt;
        self.iae += e * dt;
        self.ise += e * e * dt;
        self.itae += t * e * dt;
        self.itse += t * e * e * dt;
        self.energy += (v_ref[0] * v_ref[0] + v_ref[1] * v_ref[1]) * dt;
        self.sum += e;
        self.n += 1;
        self.max = self.max.max(e);
        for (p, th) in self.peak.iter_mut().zip(theta_hat) {
            *p = p.max(th.abs());
        }
        for w in &mut self.windows {
            if t >= w.window.from_s - 1e-9 && t <= w.window.to_s + 1e-9 {
                w.sum += e;
                w.max = w.max.max(e);
                w.n += 1;
            }
        }
        if t >= self.duration_s / 2.0 - 1e-9 {
            let half = *self.theta_half.get_or_insert(*theta_hat);
            for i in 0..6 {
                let rel = (theta_hat[i] - half[i]).abs() / half[i].abs().max(1e-12);
                self.drift[i] = self.drift[i].max(rel);
            }
        }
    }

    /// Mean distance error over the whole run [m].
    pub fn mean(&self) -> f64 {
        self.sum / self.n.max(1) as f64
    }

    /// The windows' statistics.
    pub fn windows(&self) -> Vec<WindowStats> {
        self.windows
            .iter()
            .map(|w| WindowStats {
                from_s: w.window.from_s,
                to_s: w.window.to_s,
                mean_dist_error_m: w.sum / w.n.max(1) as f64,
                max_dist_error_m: w.max,
            })
            .collect()
    }

    /// Per parameter, the largest relative change over the second half of the run.
    pub fn theta_hat_drift(&self) -> [f64; 6] {
        self.drift
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrals_of_a_constant_error() {
        let mut m = Metrics::new(0.5, 2.0, &[Window { from_s: 1.0, to_s: 2.0 }]);
        for k in 0..4 {
            let t = k as f64 * 0.5;
            m.add(t, if t >= 1.0 { 2.0 } else { 1.0 }, [1.0, 1.0], &[1.0; 6]);
        }
        assert_eq!(m.iae, 0.5 * (1.0 + 1.0 + 2.0 + 2.0));
        assert_eq!(m.ise, 0.5 * (1.0 + 1.0 + 4.0 + 4.0));
        assert_eq!(m.itae, 0.5 * (0.0 + 0.5 + 2.0 + 3.0));
        assert_eq!(m.energy, 0.5 * 2.0 * 4.0);
        assert_eq!(m.mean(), 1.5);
        assert_eq!(m.windows()[0].mean_dist_error_m, 2.0);
        assert_eq!(m.max, 2.0);
    }

    #[test]
    fn drift_measures_relative_change_over_the_second_half() {
        let mut m = Metrics::new(1.0, 10.0, &[]);
        for k in 0..=10 {
            let th = if k < 5 { [100.0; 6] } else { [1.0 + 0.01 * (k - 5) as f64; 6] };
            m.add(k as f64, 0.0, [0.0; 2], &th);
        }
        assert!((m.theta_hat_drift()[0] - 0.05).abs() < 1e-12);
    }
}
