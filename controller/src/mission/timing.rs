//! Time for a mission: how mission time tau runs against the session's time t, and the
//! trapezoidal profiles that time a path's segments.
//!
//! A [`TimeMap`] runs tau at a rate s in [0, 1] that ramps linearly toward a target: s = 1
//! while a mission is followed, ramping to 0 brings the reference (and the robot behind it) to
//! rest along a deceleration and freezes tau there (pause, cancel, preemption); ramping back to
//! 1 resumes exactly where it stopped. The reference is then h_d(tau) with velocity h_d' s and
//! acceleration h_d'' s^2 + h_d' s' (the chain rule). While s = 1 and no ramp was ever made,
//! tau = t - t_0 exactly, so the scenario's trajectory is followed bit for bit as before.

/// A linear ramp of the time rate s toward a target, from (t0, tau0, s0).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TimeMap {
    /// Session time of the last change [s].
    pub t0: f64,
    /// Mission time then [s].
    pub tau0: f64,
    /// The rate then.
    pub s0: f64,
    /// The rate's slope toward the target [1/s] (>= 0).
    pub slope: f64,
    /// The target rate: 0 or 1.
    pub target: f64,
}

/// Mission time at an instant, with the rate and the rate's derivative.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tau {
    /// Mission time [s].
    pub tau: f64,
    /// d tau / dt.
    pub s: f64,
    /// d s / dt [1/s].
    pub s_dot: f64,
}

impl TimeMap {
    /// Mission time equal to session time minus `t0`, at rate 1.
    pub fn running_from(t0: f64) -> TimeMap {
        TimeMap { t0, tau0: 0.0, s0: 1.0, slope: 0.0, target: 1.0 }
    }

    /// Whether tau = t - t0 exactly (no ramp was ever made).
    fn plain(&self) -> bool {
        self.tau0 == 0.0 && self.s0 == 1.0 && self.target == 1.0
    }

    /// tau, s and s' at session time `t`.
    pub fn at(&self, t: f64) -> Tau {
        let dt = t - self.t0;
        if self.plain() {
            return Tau { tau: dt, s: 1.0, s_dot: 0.0 };
        }
        let dt = dt.max(0.0);
        let dir = if self.target > self.s0 { 1.0 } else { -1.0 };
        // time until the ramp reaches its target
        let t_ramp = if self.slope > 0.0 { (self.target - self.s0).abs() / self.slope } else { 0.0 };
        if dt < t_ramp {
            let s = self.s0 + dir * self.slope * dt;
            let tau = self.tau0 + self.s0 * dt + 0.5 * dir * self.slope * dt * dt;
            Tau { tau, s, s_dot: dir * self.slope }
        } else {
            let s = self.target;
            let ramp_tau = self.s0 * t_ramp + 0.5 * dir * self.slope * t_ramp * t_ramp;
            Tau { tau: self.tau0 + ramp_tau + s * (dt - t_ramp), s, s_dot: 0.0 }
        }
    }

    /// From session time `t` on, ramp the rate toward `target` (0 or 1) at `slope` [1/s].
    pub fn ramp_to(&mut self, t: f64, target: f64, slope: f64) {
        let now = self.at(t);
        *self = TimeMap { t0: t, tau0: now.tau, s0: now.s, slope, target };
    }

    /// Whether the rate has reached 0 (and stays there) at `t`.
    pub fn at_rest(&self, t: f64) -> bool {
        self.target == 0.0 && self.at(t).s == 0.0
    }

    /// As six numbers (for the mission record).
    pub fn to_array(&self, end: f64) -> [f64; 6] {
        [self.t0, self.tau0, self.s0, self.slope, self.target, end]
    }

    /// From the mission record's numbers; `None` if any is not finite or out of range.
    pub fn from_array(a: &[f64; 6]) -> Option<(TimeMap, f64)> {
        let ok = a.iter().take(5).all(|v| v.is_finite())
            && (0.0..=1.0).contains(&a[2])
            && (a[4] == 0.0 || a[4] == 1.0)
            && a[3] >= 0.0;
        ok.then_some((TimeMap { t0: a[0], tau0: a[1], s0: a[2], slope: a[3], target: a[4] }, a[5]))
    }
}

/// A rest-to-rest trapezoidal (or triangular) profile over a distance.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Trapezoid {
    distance: f64,
    accel: f64,
    peak: f64,
    t_acc: f64,
    t_cruise: f64,
}

impl Trapezoid {
    /// Covers `distance` (>= 0) from rest to rest with speed at most `v_max` and acceleration
    /// at most `a_max` (both > 0), as fast as they allow.
    pub fn new(distance: f64, v_max: f64, a_max: f64) -> Trapezoid {
        let d = distance.max(0.0);
        let (peak, t_acc, t_cruise) = if d >= v_max * v_max / a_max {
            (v_max, v_max / a_max, (d - v_max * v_max / a_max) / v_max)
        } else {
            let p = (d * a_max).sqrt();
            (p, p / a_max, 0.0)
        };
        Trapezoid { distance: d, accel: a_max, peak, t_acc, t_cruise }
    }

    /// The profile's duration [s].
    pub fn duration(&self) -> f64 {
        2.0 * self.t_acc + self.t_cruise
    }

    /// The highest speed reached.
    pub fn peak(&self) -> f64 {
        self.peak
    }

    /// Distance, speed and acceleration at time `t` into the profile (clamped to its span).
    pub fn at(&self, t: f64) -> (f64, f64, f64) {
        let (a, p, ta, tc) = (self.accel, self.peak, self.t_acc, self.t_cruise);
        if t <= 0.0 {
            (0.0, 0.0, 0.0)
        } else if t < ta {
            (0.5 * a * t * t, a * t, a)
        } else if t < ta + tc {
            (0.5 * a * ta * ta + p * (t - ta), p, 0.0)
        } else if t < 2.0 * ta + tc {
            let r = 2.0 * ta + tc - t;
            (self.distance - 0.5 * a * r * r, a * r, -a)
        } else {
            (self.distance, 0.0, 0.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plain_map_is_session_time_exactly() {
        let m = TimeMap::running_from(0.0);
        for t in [0.0, 0.1, 123.456789, 1e5 + 0.3] {
            assert_eq!(m.at(t), Tau { tau: t, s: 1.0, s_dot: 0.0 });
        }
    }

    #[test]
    fn a_pause_ramps_to_rest_freezes_and_a_resume_continues_from_there() {
        let mut m = TimeMap::running_from(10.0);
        m.ramp_to(20.0, 0.0, 0.5);
        let frozen = m.at(22.0);
        assert_eq!((frozen.s, frozen.s_dot), (0.0, 0.0));
        assert!((frozen.tau - 11.0).abs() < 1e-12, "10 s, then 2 s at half speed on average: {frozen:?}");
        assert_eq!(m.at(100.0).tau, frozen.tau, "frozen while paused");
        assert!(m.at_rest(22.0) && !m.at_rest(21.0));
        let mid = m.at(21.0);
        assert!((mid.s - 0.5).abs() < 1e-12 && mid.s_dot == -0.5);
        m.ramp_to(100.0, 1.0, 0.5);
        let back = m.at(110.0);
        assert!((back.tau - (11.0 + 1.0 + 8.0)).abs() < 1e-12, "{back:?}");
        assert_eq!(back.s, 1.0);
    }

    #[test]
    fn the_record_round_trips_and_refuses_garbage() {
        let m = TimeMap { t0: 3.0, tau0: 1.0, s0: 0.25, slope: 0.5, target: 0.0 };
        assert_eq!(TimeMap::from_array(&m.to_array(9.0)), Some((m, 9.0)));
        assert_eq!(TimeMap::from_array(&[f64::NAN, 0.0, 1.0, 0.0, 1.0, 0.0]), None);
        assert_eq!(TimeMap::from_array(&[0.0, 0.0, 2.0, 0.0, 1.0, 0.0]), None);
    }

    #[test]
    fn trapezoids_cover_their_distance_within_their_limits() {
        for (d, v, a) in [(2.0, 0.5, 0.25), (0.1, 0.5, 0.25), (0.0, 1.0, 1.0), (10.0, 0.3, 1.0)] {
            let p = Trapezoid::new(d, v, a);
            let (end, v_end, _) = p.at(p.duration());
            assert!((end - d).abs() < 1e-12 && v_end == 0.0);
            let n = 1000;
            let mut last = 0.0;
            for k in 0..=n {
                let (x, vel, acc) = p.at(p.duration() * k as f64 / n as f64);
                assert!(vel <= v + 1e-12 && acc.abs() <= a + 1e-12 && x >= last - 1e-12);
                last = x;
            }
        }
    }
}
