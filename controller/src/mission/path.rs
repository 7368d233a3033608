//! A waypoint path turned into a reference the robot can follow: straight lines for the point
//! of interest h, corners turned in place.
//!
//! The path is first made geometric, then timed (in the manner of TOPP: a path first, then the
//! fastest timing within the velocity and acceleration bounds). At each corner the robot stops
//! and turns in place about its axle, so h moves on a circle of radius a around the axle; then
//! it drives straight, h on the line from the axle through the next waypoint. Every segment is
//! a rest-to-rest trapezoid: straights at most `v_max` and `a_max` along the line (u, with
//! w = 0), turns at most `w_max` and `dw_max` (w, with u = 0). So the controller is never asked
//! for a velocity or an acceleration beyond those, and no curve has a lateral acceleration.
//! h passes through every waypoint exactly; a waypoint's heading is turned to there.
//!
//! Built once when a mission starts (it allocates then); sampled without allocation.

use crate::mission::timing::Trapezoid;
use crate::{RefPoint, Vec2};

/// The bounds a path is timed within.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PathLimits {
    /// Speed of h along a straight [m/s].
    pub v_max: f64,
    /// Acceleration along a straight [m/s^2].
    pub a_max: f64,
    /// Turn rate in place [rad/s].
    pub w_max: f64,
    /// Turn acceleration [rad/s^2].
    pub dw_max: f64,
}

/// Why a path cannot be followed, naming the segment.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PathError {
    /// A waypoint is within a of the axle where the robot would turn toward it.
    #[error(
        "segment {segment}: waypoint {segment} is {distance:.3} m from the axle where the robot turns toward it, \
         within the point of interest's offset a = {a} m: h cannot reach it driving forward; \
         put it farther from the previous one"
    )]
    TooClose {
        /// The segment (and the waypoint it ends at), from 1.
        segment: usize,
        /// The distance [m].
        distance: f64,
        /// The offset a [m].
        a: f64,
    },
    /// A value that is not finite.
    #[error("segment {0}: a waypoint is not a finite number")]
    NonFinite(usize),
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
enum Motion {
    /// h from `from` along `dir` (unit).
    Straight { from: Vec2, dir: Vec2 },
    /// The robot turns in place about the axle `axle`, from heading `psi0` by `sign` * profile.
    Turn { axle: Vec2, psi0: f64, sign: f64 },
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
struct Segment {
    t0: f64,
    motion: Motion,
    profile: Trapezoid,
}

/// Builds the segments one after another.
struct Builder {
    segments: Vec<Segment>,
    t: f64,
    lim: PathLimits,
}

impl Builder {
    /// h along `dir` from `from` for `distance`; a straight in the same direction as the last
    /// one extends it (collinear waypoints: no stop between them).
    fn straight(&mut self, from: Vec2, dir: Vec2, distance: f64) {
        let (v, acc) = (self.lim.v_max, self.lim.a_max);
        if let Some(last) = self.segments.last_mut() {
            if let Motion::Straight { dir: d0, .. } = last.motion {
                if (dir - d0).norm() < 1e-9 {
                    last.profile = Trapezoid::new(last.profile.at(f64::INFINITY).0 + distance, v, acc);
                    self.t = last.t0 + last.profile.duration();
                    return;
                }
            }
        }
        let profile = Trapezoid::new(distance, v, acc);
        self.segments.push(Segment { t0: self.t, motion: Motion::Straight { from, dir }, profile });
        self.t += profile.duration();
    }

    /// Turns in place about `axle` from `psi` to the heading `to` (the shorter way).
    fn turn(&mut self, axle: Vec2, psi: &mut f64, to: f64) {
        let d = wrap(to - *psi);
        if d.abs() > 1e-9 {
            let profile = Trapezoid::new(d.abs(), self.lim.w_max, self.lim.dw_max);
            let motion = Motion::Turn { axle, psi0: *psi, sign: d.signum() };
            self.segments.push(Segment { t0: self.t, motion, profile });
            self.t += profile.duration();
        }
        *psi += d;
    }
}

/// A timed path for h.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TimedPath {
    segments: Vec<Segment>,
    a: f64,
    end: Vec2,
    duration: f64,
}

fn wrap(a: f64) -> f64 {
    let r = a.rem_euclid(std::f64::consts::TAU);
    if r > std::f64::consts::PI {
        r - std::f64::consts::TAU
    } else {
        r
    }
}

fn heading(v: Vec2) -> f64 {
    v.y.atan2(v.x)
}

impl TimedPath {
    /// The path through `waypoints` (h positions, each with an optional heading) for a robot
    /// whose axle is at `axle` with heading `psi`, its point of interest `a` ahead.
    pub fn plan(
        axle: Vec2,
        psi: f64,
        a: f64,
        waypoints: &[(Vec2, Option<f64>)],
        lim: &PathLimits,
    ) -> Result<TimedPath, PathError> {
        let mut b = Builder { segments: Vec::with_capacity(2 * waypoints.len() + 1), t: 0.0, lim: *lim };
        let (mut axle, mut psi) = (axle, psi);
        for (k, &(p, head)) in waypoints.iter().enumerate() {
            if !(p.x.is_finite() && p.y.is_finite() && head.is_none_or(f64::is_finite)) {
                return Err(PathError::NonFinite(k + 1));
            }
            let to_p = p - axle;
            let distance = to_p.norm();
            // within a of the axle: unreachable forward (on the circle itself: a turn reaches it)
            if distance < a - 1e-6 {
                return Err(PathError::TooClose { segment: k + 1, distance, a });
            }
            if distance > 1e-9 {
                b.turn(axle, &mut psi, heading(to_p));
            }
            let reach = distance - a;
            if reach > 1e-9 {
                let dir = Vec2::new(psi.cos(), psi.sin());
                b.straight(axle + dir * a, dir, reach);
                axle += dir * reach;
            }
            if let Some(h) = head {
                b.turn(axle, &mut psi, h);
            }
        }
        let end = axle + Vec2::new(psi.cos(), psi.sin()) * a;
        Ok(TimedPath { segments: b.segments, a, end, duration: b.t })
    }

    /// Moves the whole path by `d`.
    pub fn shift(&mut self, d: Vec2) {
        for seg in &mut self.segments {
            match &mut seg.motion {
                Motion::Straight { from, .. } => *from += d,
                Motion::Turn { axle, .. } => *axle += d,
            }
        }
        self.end += d;
    }

    /// How long it takes [s].
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// Where h ends.
    pub fn end(&self) -> Vec2 {
        self.end
    }

    /// h_d, h_d', h_d'' at time `t` into the path (at rest before and after it).
    pub fn sample(&self, t: f64) -> RefPoint {
        let rest = |p: Vec2| RefPoint { pos: p, vel: Vec2::zeros(), acc: Vec2::zeros() };
        // the last segment that started at or before t (a short list: a linear scan from the end)
        let Some(seg) = self.segments.iter().rev().find(|s| s.t0 <= t) else {
            return match self.segments.first() {
                Some(s) => rest(Self::at(s, self.a, 0.0).pos),
                None => rest(self.end),
            };
        };
        if t >= self.duration {
            return rest(self.end);
        }
        Self::at(seg, self.a, t - seg.t0)
    }

    fn at(seg: &Segment, a: f64, t: f64) -> RefPoint {
        let (x, v, acc) = seg.profile.at(t);
        match seg.motion {
            Motion::Straight { from, dir } => RefPoint { pos: from + dir * x, vel: dir * v, acc: dir * acc },
            Motion::Turn { axle, psi0, sign } => {
                let psi = psi0 + sign * x;
                let (w, dw) = (sign * v, sign * acc);
                let (s, c) = psi.sin_cos();
                RefPoint {
                    pos: axle + Vec2::new(c, s) * a,
                    vel: Vec2::new(-s, c) * (a * w),
                    acc: Vec2::new(-s, c) * (a * dw) - Vec2::new(c, s) * (a * w * w),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const LIM: PathLimits = PathLimits { v_max: 0.45, a_max: 0.15, w_max: 1.0, dw_max: 0.8 };
    const A: f64 = 0.2;

    fn wp(v: &[(f64, f64)]) -> Vec<(Vec2, Option<f64>)> {
        v.iter().map(|&(x, y)| (Vec2::new(x, y), None)).collect()
    }

    /// (u, w) of the unicycle whose h follows `r`, with heading `psi`: h' = A(psi) (u, w).
    fn unicycle(r: &RefPoint, psi: f64) -> (f64, f64) {
        let (s, c) = psi.sin_cos();
        (c * r.vel.x + s * r.vel.y, (-s * r.vel.x + c * r.vel.y) / A)
    }

    #[test]
    fn a_square_passes_every_corner_and_ends_at_rest() {
        let path =
            TimedPath::plan(Vec2::new(-A, 0.0), 0.0, A, &wp(&[(1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0)]), &LIM)
                .unwrap();
        let corners = [Vec2::new(1.0, 0.0), Vec2::new(1.0, 1.0), Vec2::new(0.0, 1.0), Vec2::new(0.0, 0.0)];
        let n = 20_000;
        let mut nearest = [f64::INFINITY; 4];
        for k in 0..=n {
            let r = path.sample(path.duration() * k as f64 / n as f64);
            for (i, c) in corners.iter().enumerate() {
                nearest[i] = nearest[i].min((r.pos - c).norm());
            }
        }
        assert!(nearest.iter().all(|d| *d < 1e-3), "{nearest:?}");
        let end = path.sample(path.duration() + 1.0);
        assert!((end.pos - corners[3]).norm() < 1e-9 && end.vel.norm() == 0.0);
        // three corners turned in place (90 degrees each): straights 1.0, 1.0-a.. and turns
        assert!(path.duration() > 4.0 * 1.0 / LIM.v_max, "{}", path.duration());
    }

    #[test]
    fn collinear_waypoints_are_one_straight_and_a_heading_is_turned_to() {
        let path = TimedPath::plan(
            Vec2::zeros(),
            0.0,
            A,
            &[(Vec2::new(1.0, 0.0), None), (Vec2::new(2.0, 0.0), Some(1.5))],
            &LIM,
        )
        .unwrap();
        assert_eq!(path.segments.len(), 2, "{:?}", path.segments);
        assert!((path.end() - Vec2::new(1.8 + A * 1.5f64.cos(), A * 1.5f64.sin())).norm() < 1e-9);
    }

    #[test]
    fn a_waypoint_within_a_of_the_axle_is_refused_naming_its_segment() {
        let e = TimedPath::plan(Vec2::zeros(), 0.0, A, &wp(&[(1.0, 0.0), (0.9, 0.1)]), &LIM).unwrap_err();
        assert!(matches!(e, PathError::TooClose { segment: 2, .. }), "{e}");
        assert!(e.to_string().starts_with("segment 2:"), "{e}");
        let e = TimedPath::plan(Vec2::zeros(), 0.0, A, &[(Vec2::new(f64::NAN, 0.0), None)], &LIM).unwrap_err();
        assert_eq!(e, PathError::NonFinite(1));
    }

    proptest! {
        #![proptest_config(ProptestConfig { failure_persistence: None, cases: 200, ..ProptestConfig::default() })]

        /// For random waypoint sets the reference's velocities and accelerations, and the
        /// unicycle's (u, w) that follow it, stay within the limits, and h passes every
        /// waypoint.
        #[test]
        fn random_paths_stay_within_the_limits_and_pass_every_waypoint(
            pts in proptest::collection::vec((-5.0f64..5.0, -5.0f64..5.0), 1..8),
            psi0 in -3.0f64..3.0,
        ) {
            // waypoints closer than 2a to the previous one are left out (they are refused)
            let mut kept: Vec<(Vec2, Option<f64>)> = vec![];
            let mut last = Vec2::new(A * psi0.cos(), A * psi0.sin());
            for (x, y) in pts {
                let p = Vec2::new(x, y);
                if (p - last).norm() > 2.0 * A + 0.01 {
                    kept.push((p, None));
                    last = p;
                }
            }
            prop_assume!(!kept.is_empty());
            let path = match TimedPath::plan(Vec2::zeros(), psi0, A, &kept, &LIM) {
                Ok(p) => p,
                Err(PathError::TooClose { .. }) => return Ok(()),
                Err(e) => return Err(TestCaseError::fail(e.to_string())),
            };
            let n = 4000;
            let mut psi = psi0;
            let mut nearest = vec![f64::INFINITY; kept.len()];
            let dt = path.duration() / n as f64;
            for k in 0..=n {
                let r = path.sample(k as f64 * dt);
                prop_assert!(r.vel.norm() <= LIM.v_max.max(A * LIM.w_max) + 1e-9, "speed {}", r.vel.norm());
                prop_assert!(r.acc.norm() <= (LIM.a_max.max(A * LIM.dw_max) + A * LIM.w_max * LIM.w_max) * (1.0 + 1e-9));
                let (u, w) = unicycle(&r, psi);
                prop_assert!(u.abs() <= LIM.v_max + 1e-6, "u = {u}");
                prop_assert!(w.abs() <= LIM.w_max * (1.0 + 1e-3) + 1e-6, "w = {w}");
                psi += w * dt;
                for (i, (p, _)) in kept.iter().enumerate() {
                    nearest[i] = nearest[i].min((r.pos - p).norm());
                }
            }
            // each waypoint is passed (to the sampling step's distance)
            for d in nearest {
                prop_assert!(d < LIM.v_max * dt + 1e-6, "missed a waypoint by {d}");
            }
        }
    }
}
