//! The log onto an even time grid. Identification integrates eq. (1) over whole periods, so it
//! needs one sample per period; a real-time log is not so kind: the controller's states arrive
//! with the scheduler's jitter (a few percent of the period on a quiet host, more on a busy one)
//! and a stalled VM drops a state now and then. A log whose steps are even to 1% is used as it
//! is; otherwise it is resampled onto the grid of its median period: the measured velocities
//! interpolated linearly between the samples around each grid time, the command taken as the
//! one in force there (a command is held from the state it answered until the next one: the
//! zero-order hold the robot applies). A gap of more than [`MAX_GAP_PERIODS`] periods is not
//! bridged: the error names its row.

use super::{IdentifyError, Signals};

/// The longest step that is interpolated over, in periods (a VM stall of 170 ms at 10 Hz is
/// 1.7).
pub const MAX_GAP_PERIODS: f64 = 5.0;

/// A log on an even grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Regular {
    /// The samples, one per period.
    pub signals: Signals,
    /// The period [s]: the median step of the log.
    pub period: f64,
    /// The log was resampled (its steps were not even to 1%).
    pub resampled: bool,
    /// The largest departure of a step from the period [s].
    pub max_jitter_s: f64,
}

/// The other reading of a resampled log: its samples as they are, one per period of the grid
/// (the jitter was the logger's clock, not the robot's). None if the log was not resampled or
/// a step is more than half a period off (a dropped state: the samples are not one per period).
pub fn as_logged(s: &Signals, r: &Regular) -> Option<Signals> {
    if !r.resampled || s.t.windows(2).any(|w| (w[1] - w[0] - r.period).abs() > 0.5 * r.period) {
        return None;
    }
    let t = (0..s.t.len()).map(|k| s.t[0] + k as f64 * r.period).collect();
    Some(Signals { t, ..s.clone() })
}

/// `s` on the grid of its median step.
pub fn regularise(s: &Signals) -> Result<Regular, IdentifyError> {
    let mut steps: Vec<f64> = s.t.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    let period = steps[steps.len() / 2];
    let mut max_jitter_s = 0.0f64;
    for (i, w) in s.t.windows(2).enumerate() {
        let dt = w[1] - w[0];
        if !(period > 0.0 && dt > 0.0 && dt <= MAX_GAP_PERIODS * period) {
            return Err(IdentifyError::Irregular { row: i + 2, dt, period });
        }
        max_jitter_s = max_jitter_s.max((dt - period).abs());
    }
    if max_jitter_s <= 0.01 * period {
        return Ok(Regular { signals: s.clone(), period, resampled: false, max_jitter_s });
    }
    let (t0, last) = (s.t[0], s.t[s.t.len() - 1]);
    let n = ((last - t0) / period + 1e-9).floor() as usize + 1;
    let mut out = Signals::default();
    let mut i = 0;
    // a grid time within rounding of a sample is that sample's
    let eps = 1e-9 * period;
    for k in 0..n {
        let t = t0 + k as f64 * period;
        while i + 1 < s.t.len() - 1 && s.t[i + 1] <= t + eps {
            i += 1;
        }
        let (a, b) = (s.t[i], s.t[i + 1]);
        let x = ((t - a) / (b - a)).clamp(0.0, 1.0);
        // the command in force at t: the one that answered the last state at or before it
        let held = if t + eps >= b { i + 1 } else { i };
        out.t.push(t);
        out.u.push(s.u[i] + x * (s.u[i + 1] - s.u[i]));
        out.w.push(s.w[i] + x * (s.w[i + 1] - s.w[i]));
        out.u_ref.push(s.u_ref[held]);
        out.w_ref.push(s.w_ref[held]);
    }
    Ok(Regular { signals: out, period, resampled: true, max_jitter_s })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signals(t: Vec<f64>) -> Signals {
        let u: Vec<f64> = t.iter().map(|t| 0.1 * t).collect();
        let w: Vec<f64> = t.iter().map(|t| -0.2 * t).collect();
        let u_ref: Vec<f64> = (0..t.len()).map(|k| k as f64).collect();
        Signals { w_ref: u_ref.iter().map(|c| -c).collect(), t, u, w, u_ref }
    }

    #[test]
    fn an_even_log_is_kept_and_a_jittered_one_resampled_onto_its_median_period() {
        let even = signals((0..50).map(|k| k as f64 * 0.1).collect());
        let r = regularise(&even).unwrap();
        assert!(!r.resampled && r.signals == even);
        // +-3% jitter and one step of 0.17 s (a VM stall)
        let mut t: Vec<f64> = (0..50).map(|k| k as f64 * 0.1 + if k % 2 == 1 { 0.003 } else { 0.0 }).collect();
        for x in t.iter_mut().skip(20) {
            *x += 0.07;
        }
        let r = regularise(&signals(t.clone())).unwrap();
        assert!(r.resampled && (r.period - 0.1).abs() < 0.004, "{}", r.period);
        assert!((r.max_jitter_s - 0.07).abs() < 0.01, "{}", r.max_jitter_s);
        let g = &r.signals;
        for k in 1..g.t.len() {
            assert!((g.t[k] - g.t[k - 1] - r.period).abs() < 1e-12, "even grid");
            // u = 0.1 t is linear: interpolation is exact
            assert!((g.u[k] - 0.1 * g.t[k]).abs() < 1e-12 && (g.w[k] + 0.2 * g.t[k]).abs() < 1e-12);
            // the command in force: that of the last original sample at or before the grid time
            let held = t.iter().rposition(|x| *x <= g.t[k] + 1e-12).unwrap();
            assert_eq!(g.u_ref[k], held as f64, "grid time {}", g.t[k]);
            assert_eq!(g.w_ref[k], -(held as f64));
        }
    }

    #[test]
    fn a_long_gap_and_time_going_back_are_refused_with_the_row_named() {
        let mut t: Vec<f64> = (0..50).map(|k| k as f64 * 0.1).collect();
        for x in t.iter_mut().skip(30) {
            *x += 1.0;
        }
        let e = regularise(&signals(t)).unwrap_err();
        assert!(matches!(e, IdentifyError::Irregular { row: 31, .. }), "{e:?}");
        let mut t: Vec<f64> = (0..50).map(|k| k as f64 * 0.1).collect();
        t[10] = t[9];
        assert!(matches!(regularise(&signals(t)).unwrap_err(), IdentifyError::Irregular { row: 11, .. }));
    }
}
