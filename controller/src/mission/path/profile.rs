//! The speed along a run of pieces that the robot follows without stopping: each piece has a
//! speed cap (from its curvature and the heading's lag, `geometry.rs`), and the run is timed as
//! fast as the caps and the acceleration along the path allow, from rest to rest (the forward
//! and backward passes of time-optimal path timing, Bobrow, Dubowsky & Gibson 1985, for
//! piecewise-constant caps).

/// One piece's profile: from speed `v0` to `v1` over `len`, at most `peak`, at +-`acc`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Ramp {
    len: f64,
    v0: f64,
    v1: f64,
    peak: f64,
    acc: f64,
    /// End of the acceleration [s].
    t1: f64,
    /// End of the cruise [s].
    t2: f64,
    dur: f64,
}

impl Ramp {
    /// From `v0` to `v1` (both within `cap` and reachable over `len` at `acc`, as
    /// [`boundary_speeds`] makes them) as fast as `cap` and `acc` allow.
    pub fn new(len: f64, v0: f64, v1: f64, cap: f64, acc: f64) -> Ramp {
        let peak = ((2.0 * acc * len + v0 * v0 + v1 * v1) / 2.0).sqrt().min(cap).max(v0.max(v1));
        let d1 = (peak * peak - v0 * v0) / (2.0 * acc);
        let d3 = (peak * peak - v1 * v1) / (2.0 * acc);
        let cruise = (len - d1 - d3).max(0.0);
        let t1 = (peak - v0) / acc;
        let t2 = t1 + if peak > 0.0 { cruise / peak } else { 0.0 };
        Ramp { len, v0, v1, peak, acc, t1, t2, dur: t2 + (peak - v1) / acc }
    }

    /// How long it takes [s].
    pub fn duration(&self) -> f64 {
        self.dur
    }

    /// Distance, speed and acceleration at `t` into the piece (clamped to its span).
    pub fn at(&self, t: f64) -> (f64, f64, f64) {
        let (a, p) = (self.acc, self.peak);
        if t <= 0.0 {
            (0.0, self.v0, 0.0)
        } else if t < self.t1 {
            (self.v0 * t + 0.5 * a * t * t, self.v0 + a * t, a)
        } else if t < self.t2 {
            let x1 = (p * p - self.v0 * self.v0) / (2.0 * a);
            (x1 + p * (t - self.t1), p, 0.0)
        } else if t < self.dur {
            let r = self.dur - t;
            ((self.len - (self.v1 * r + 0.5 * a * r * r)).max(0.0), self.v1 + a * r, -a)
        } else {
            (self.len, self.v1, 0.0)
        }
    }
}

/// The speeds at the boundaries of pieces of `len[i]` with caps `cap[i]`: `v_start` at the
/// start (0: at rest; the backward pass may lower it, which the caller checks), at rest at the
/// end, at each boundary within both neighbours' caps, and reachable from each side at `acc`.
pub fn boundary_speeds(len: &[f64], cap: &[f64], acc: f64, v_start: f64) -> Vec<f64> {
    let n = len.len();
    let mut v = vec![0.0; n + 1];
    v[0] = v_start;
    for i in 1..n {
        v[i] = cap[i - 1].min(cap[i]);
    }
    for i in 1..=n {
        v[i] = v[i].min((v[i - 1] * v[i - 1] + 2.0 * acc * len[i - 1]).sqrt());
    }
    for i in (0..n).rev() {
        v[i] = v[i].min((v[i + 1] * v[i + 1] + 2.0 * acc * len[i]).sqrt());
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramps_cover_their_length_between_their_speeds_within_cap_and_acceleration() {
        for (len, v0, v1, cap, acc) in [
            (1.0, 0.0, 0.0, 0.5, 0.2),
            (0.1, 0.2, 0.1, 0.5, 0.2),
            (2.0, 0.3, 0.3, 0.3, 0.1),
            (0.05, 0.0, 0.1, 1.0, 0.2),
        ] {
            let r = Ramp::new(len, v0, v1, cap, acc);
            let (x_end, v_end, _) = r.at(r.duration());
            assert!((x_end - len).abs() < 1e-9 && (v_end - v1).abs() < 1e-12, "{r:?}");
            let n = 2000;
            let mut last = (0.0, v0);
            for k in 1..=n {
                let t = r.duration() * k as f64 / n as f64;
                let (x, v, a) = r.at(t);
                assert!(v <= cap + 1e-12 && a.abs() <= acc + 1e-12 && x >= last.0 - 1e-12, "{r:?} at {t}");
                // continuous speed
                assert!((v - last.1).abs() <= acc * r.duration() / n as f64 + 1e-9, "{r:?} at {t}");
                last = (x, v);
            }
        }
    }

    #[test]
    fn boundary_speeds_rest_at_the_ends_and_respect_caps_and_reach() {
        let v = boundary_speeds(&[1.0, 0.1, 1.0], &[0.5, 0.1, 0.5], 0.2, 0.0);
        assert_eq!((v[0], v[3]), (0.0, 0.0));
        assert!(v[1] <= 0.1 && v[2] <= 0.1);
        for i in 0..3 {
            let reach = [1.0, 0.1, 1.0][i] * 2.0 * 0.2;
            assert!((v[i + 1] * v[i + 1] - v[i] * v[i]).abs() <= reach + 1e-12);
        }
    }
}
