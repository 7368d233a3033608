//! A waypoint path turned into a reference the robot can follow: h along the waypoints in
//! continuous motion where the path turns gently, corners turned in place where it turns
//! sharply.
//!
//! The path is first made geometric, then timed (in the manner of TOPP: a path first, then the
//! fastest timing within the velocity and acceleration bounds):
//! - The waypoints are thinned to half the path's tolerance (a planner's pose every grid cell,
//!   centimetre noise) and every corner is rounded by an arc within the other half
//!   (`geometry.rs`), so h passes every waypoint within `tolerance`.
//! - A corner (or the robot's heading against the first leg) that turns by more than
//!   `turn_in_place_above` is not rounded: the robot comes to rest there and turns in place
//!   about its axle (h on a circle of radius a around it), then goes on. Beyond 90 degrees
//!   following the turn at any speed would need the robot to back up; the default turns in place
//!   a little before that. So does a waypoint with a heading: the robot stops there and turns to
//!   it.
//! - Between stops, the speed along the pieces follows `profile.rs`: at most `v_max`, the
//!   lateral acceleration v^2 kappa within `lat_max`, the turn rate w = v sin(e) / a within
//!   `w_max` where e is the heading's lag behind h's direction (geometric: `geometry.rs`), and
//!   the acceleration along the path within `a_max`. Turns in place are rest-to-rest trapezoids
//!   within `w_max` and `dw_max`.
//!
//! Built once when a mission starts (it allocates then); sampled without allocation.

mod geometry;
mod profile;

use crate::mission::timing::Trapezoid;
use crate::{RefPoint, Vec2};
use geometry::Shape;
use profile::Ramp;

/// The bounds a path is timed within, and its geometric tolerances.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PathLimits {
    /// Speed of h along the path [m/s].
    pub v_max: f64,
    /// Acceleration along the path [m/s^2].
    pub a_max: f64,
    /// Turn rate [rad/s].
    pub w_max: f64,
    /// Turn acceleration in place [rad/s^2].
    pub dw_max: f64,
    /// Lateral acceleration of h on a curve, v^2 kappa [m/s^2].
    pub lat_max: f64,
    /// Every waypoint is passed within this [m].
    pub tolerance: f64,
    /// Corners turning by more than this are turned in place [rad].
    pub turn_in_place_above: f64,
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
    /// The new path cannot take over from the motion without a stop.
    #[error("the new path cannot continue the motion: {0}")]
    CannotContinue(&'static str),
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
enum Motion {
    /// h along a piece of the path.
    Along(Shape),
    /// The robot turns in place about the axle `axle`, from heading `psi0` by `sign` * profile.
    Turn { axle: Vec2, psi0: f64, sign: f64 },
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
enum Timing {
    Ramp(Ramp),
    Rest(Trapezoid),
}

impl Timing {
    fn at(&self, t: f64) -> (f64, f64, f64) {
        match self {
            Timing::Ramp(r) => r.at(t),
            Timing::Rest(p) => p.at(t),
        }
    }

    fn duration(&self) -> f64 {
        match self {
            Timing::Ramp(r) => r.duration(),
            Timing::Rest(p) => p.duration(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
struct Segment {
    t0: f64,
    motion: Motion,
    timing: Timing,
}

/// Builds the segments one after another, keeping the pose of a robot that follows them
/// exactly.
struct Builder {
    segments: Vec<Segment>,
    t: f64,
    lim: PathLimits,
    a: f64,
    axle: Vec2,
    psi: f64,
    stops: u32,
    /// The speed the first run starts at (a path taking over from a motion; 0: from rest).
    v_start: f64,
}

impl Builder {
    fn h(&self) -> Vec2 {
        self.axle + dir(self.psi) * self.a
    }

    fn push(&mut self, motion: Motion, timing: Timing) {
        self.segments.push(Segment { t0: self.t, motion, timing });
        self.t += timing.duration();
    }

    /// Turns in place about the axle to the heading `to` (the shorter way).
    fn turn(&mut self, to: f64) {
        let d = wrap(to - self.psi);
        if d.abs() > 1e-9 {
            let profile = Trapezoid::new(d.abs(), self.lim.w_max, self.lim.dw_max);
            self.push(Motion::Turn { axle: self.axle, psi0: self.psi, sign: d.signum() }, Timing::Rest(profile));
            self.stops += 1;
        }
        self.psi += d;
    }

    /// The waypoints `pts` (original index, position) up to a stop, in as few runs as the
    /// corners allow: each run from rest to rest, a turn in place before a run where needed.
    fn leg(&mut self, mut pts: &[(usize, Vec2)]) -> Result<(), PathError> {
        while let Some(&(k, p)) = pts.first() {
            let h = self.h();
            if (p - h).norm() < 1e-6 {
                pts = &pts[1..];
                continue;
            }
            if wrap(heading(p - h) - self.psi).abs() > self.lim.turn_in_place_above {
                if self.v_start > 0.0 {
                    return Err(PathError::CannotContinue("it starts with a turn in place"));
                }
                let distance = (p - self.axle).norm();
                if distance < self.a - 1e-6 {
                    return Err(PathError::TooClose { segment: k + 1, distance, a: self.a });
                }
                self.turn(heading(p - self.axle));
                continue;
            }
            let mut poly = Vec::with_capacity(pts.len() + 1);
            poly.push(h);
            poly.extend(pts.iter().map(|q| q.1));
            let kept = geometry::simplify(&poly, 0.5 * self.lim.tolerance);
            let mut ends = kept.len() - 1;
            for j in 1..kept.len() - 1 {
                let (a, b, c) = (poly[kept[j - 1]], poly[kept[j]], poly[kept[j + 1]]);
                if geometry::turn((b - a).normalize(), (c - b).normalize()).abs() > self.lim.turn_in_place_above {
                    ends = j;
                    break;
                }
            }
            let run: Vec<Vec2> = kept[..=ends].iter().map(|&j| poly[j]).collect();
            self.run(&run)?;
            pts = &pts[kept[ends]..];
        }
        Ok(())
    }

    /// One run through `poly` (h first) from rest (or the first run from `v_start`) to rest,
    /// its corners rounded.
    fn run(&mut self, poly: &[Vec2]) -> Result<(), PathError> {
        let pieces = geometry::rounded(poly, 0.5 * self.lim.tolerance);
        let Some(first) = pieces.first() else { return Ok(()) };
        let lim = self.lim;
        let mut e = wrap(heading(first.shape.at(0.0).1) - self.psi);
        let mut caps = Vec::with_capacity(pieces.len());
        for p in &pieces {
            let (e_end, worst) = geometry::lag_over(p, e, self.a);
            let mut cap = lim.v_max;
            if let Shape::Arc { r, .. } = p.shape {
                cap = cap.min((lim.lat_max * r).sqrt());
            }
            if worst > 1e-9 {
                cap = cap.min(0.95 * self.a * lim.w_max / worst);
            }
            caps.push(cap.max(1e-3));
            e = e_end;
        }
        let lens: Vec<f64> = pieces.iter().map(|p| p.len).collect();
        let v_start = std::mem::take(&mut self.v_start);
        if v_start > caps[0] + 1e-9 {
            return Err(PathError::CannotContinue("its first piece is slower than the motion"));
        }
        let v = profile::boundary_speeds(&lens, &caps, lim.a_max, v_start);
        if v[0] < v_start - 1e-9 {
            return Err(PathError::CannotContinue("it is too short to come to rest from the motion"));
        }
        for (i, p) in pieces.iter().enumerate() {
            self.push(Motion::Along(p.shape), Timing::Ramp(Ramp::new(p.len, v[i], v[i + 1], caps[i], lim.a_max)));
        }
        let last = pieces.last().expect("not empty");
        let (end, tangent, _) = last.shape.at(last.len);
        self.psi = heading(tangent) - e;
        self.axle = end - dir(self.psi) * self.a;
        self.stops += 1;
        Ok(())
    }

    /// The waypoints in legs between the headings, each heading turned to in place; the path.
    fn finish(mut self, waypoints: &[(Vec2, Option<f64>)], skip: usize) -> Result<TimedPath, PathError> {
        let mut leg: Vec<(usize, Vec2)> = Vec::with_capacity(waypoints.len());
        for (k, &(p, head)) in waypoints.iter().enumerate() {
            if !(p.x.is_finite() && p.y.is_finite() && head.is_none_or(f64::is_finite)) {
                return Err(PathError::NonFinite((k + 1).saturating_sub(skip).max(1)));
            }
            leg.push((k.saturating_sub(skip), p));
            if let Some(h) = head {
                self.leg(&leg)?;
                leg.clear();
                self.turn(h);
            }
        }
        self.leg(&leg)?;
        let end_heading = waypoints.last().is_some_and(|w| w.1.is_some());
        Ok(TimedPath {
            end: self.h(),
            end_axle: self.axle,
            end_psi: self.psi,
            end_heading,
            duration: self.t,
            stops: self.stops.saturating_sub(1),
            segments: self.segments,
            a: self.a,
        })
    }
}

/// A timed path for h.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TimedPath {
    segments: Vec<Segment>,
    a: f64,
    end: Vec2,
    end_axle: Vec2,
    end_psi: f64,
    end_heading: bool,
    duration: f64,
    stops: u32,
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

fn dir(psi: f64) -> Vec2 {
    Vec2::new(psi.cos(), psi.sin())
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
        let b = Builder { segments: Vec::new(), t: 0.0, lim: *lim, a, axle, psi, stops: 0, v_start: 0.0 };
        b.finish(waypoints, 0)
    }

    /// The path through `waypoints` taking over from a motion without a stop: h starts at the
    /// reference point `at` (h_d, moving at `at.vel`) with the robot heading `psi`, goes on
    /// along the motion's direction for the distance it needs to brake to rest (at least the
    /// tolerance), so that the velocity is continuous, and then through the waypoints, its
    /// corners rounded as in [`TimedPath::plan`]. `Err(CannotContinue)` when that needs a stop
    /// (a turn in place at the start, a first piece slower than the motion, a path too short
    /// to come to rest on); then the path is planned from rest instead, after a stop.
    pub fn plan_continuing(
        at: &RefPoint,
        psi: f64,
        a: f64,
        waypoints: &[(Vec2, Option<f64>)],
        lim: &PathLimits,
    ) -> Result<TimedPath, PathError> {
        let v0 = at.vel.norm();
        if !(v0.is_finite() && v0 > 1e-3 && at.pos.x.is_finite() && at.pos.y.is_finite()) {
            return Err(PathError::CannotContinue("the reference is at rest"));
        }
        let d0 = at.vel / v0;
        let ahead = (v0 * v0 / (2.0 * lim.a_max)).max(lim.tolerance);
        let q = at.pos + d0 * ahead;
        // the first waypoint beyond the braking distance: turning onto it from the motion's
        // direction must not need a turn in place (a path behind the robot needs a stop)
        if let Some(&(w, _)) = waypoints.iter().find(|(w, _)| (w - q).norm() > 1e-6) {
            if geometry::turn(d0, (w - q).normalize()).abs() > lim.turn_in_place_above {
                return Err(PathError::CannotContinue("it turns the robot around"));
            }
        }
        let mut pts = Vec::with_capacity(waypoints.len() + 1);
        pts.push((q, None));
        pts.extend_from_slice(waypoints);
        let axle = at.pos - dir(psi) * a;
        let b = Builder { segments: Vec::new(), t: 0.0, lim: *lim, a, axle, psi, stops: 0, v_start: v0.min(lim.v_max) };
        b.finish(&pts, 1)
    }

    /// Moves the whole path by `d`.
    pub fn shift(&mut self, d: Vec2) {
        for seg in &mut self.segments {
            match &mut seg.motion {
                Motion::Along(Shape::Line { from, .. }) => *from += d,
                Motion::Along(Shape::Arc { center, .. }) => *center += d,
                Motion::Turn { axle, .. } => *axle += d,
            }
        }
        self.end += d;
        self.end_axle += d;
    }

    /// How long it takes [s].
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// Where h ends.
    pub fn end(&self) -> Vec2 {
        self.end
    }

    /// Where the axle ends and the heading there; the heading is part of the goal when the
    /// last waypoint has one.
    pub fn goal(&self) -> (Vec2, f64, bool) {
        (self.end_axle, self.end_psi, self.end_heading)
    }

    /// How often the robot comes to rest on the way (not counting the end).
    pub fn stops(&self) -> u32 {
        self.stops
    }

    /// h_d, h_d', h_d'' at time `t` into the path (at rest before and after it).
    pub fn sample(&self, t: f64) -> RefPoint {
        let rest = |p: Vec2| RefPoint { pos: p, vel: Vec2::zeros(), acc: Vec2::zeros() };
        let i = self.segments.partition_point(|s| s.t0 <= t);
        if i == 0 {
            return match self.segments.first() {
                Some(s) => rest(Self::at(s, self.a, 0.0).pos),
                None => rest(self.end),
            };
        }
        if t >= self.duration {
            return rest(self.end);
        }
        let seg = &self.segments[i - 1];
        Self::at(seg, self.a, t - seg.t0)
    }

    fn at(seg: &Segment, a: f64, t: f64) -> RefPoint {
        let (x, v, acc) = seg.timing.at(t);
        match seg.motion {
            Motion::Along(shape) => {
                let (pos, tangent, kappa) = shape.at(x);
                let normal = Vec2::new(-tangent.y, tangent.x);
                RefPoint { pos, vel: tangent * v, acc: tangent * acc + normal * (v * v * kappa) }
            }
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

    const LIM: PathLimits = PathLimits {
        v_max: 0.45,
        a_max: 0.15,
        w_max: 1.0,
        dw_max: 0.8,
        lat_max: 0.25,
        tolerance: 0.03,
        turn_in_place_above: 1.4,
    };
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
    fn collinear_waypoints_are_one_run_and_a_heading_is_turned_to() {
        let path = TimedPath::plan(
            Vec2::zeros(),
            0.0,
            A,
            &[(Vec2::new(1.0, 0.0), None), (Vec2::new(2.0, 0.0), Some(1.5))],
            &LIM,
        )
        .unwrap();
        // one run (no stop at the middle waypoint), then the turn to the heading
        assert_eq!(path.stops(), 1, "{:?}", path.segments);
        assert!(path.sample(path.duration() * 0.4).vel.norm() > 0.4);
        assert!((path.end() - Vec2::new(1.8 + A * 1.5f64.cos(), A * 1.5f64.sin())).norm() < 1e-9);
        let (axle, psi, with_heading) = path.goal();
        assert!((axle - Vec2::new(1.8, 0.0)).norm() < 1e-9 && (psi - 1.5).abs() < 1e-9 && with_heading);
    }

    /// A path that takes over from a motion (a replanned path): it starts where the reference
    /// is, with its velocity, turns onto the new waypoints without a stop, stays within the
    /// limits and ends at rest on the last one; one that turns the robot around needs a stop.
    #[test]
    fn a_new_path_continues_the_motion_without_a_jump_or_a_stop() {
        let old = TimedPath::plan(Vec2::new(-A, 0.0), 0.0, A, &wp(&[(3.0, 0.0)]), &LIM).unwrap();
        let t = old.duration() * 0.4;
        let at = old.sample(t);
        assert!(at.vel.norm() > 0.3, "moving: {at:?}");
        // a replanned path 10 cm to the left, to a goal up and ahead
        let new = wp(&[(at.pos.x + 0.8, 0.1), (at.pos.x + 1.6, 0.6), (at.pos.x + 1.6, 1.2)]);
        let p = TimedPath::plan_continuing(&at, 0.0, A, &new, &LIM).unwrap();
        let s0 = p.sample(0.0);
        assert!((s0.pos - at.pos).norm() < 1e-9 && (s0.vel - at.vel).norm() < 1e-9, "{s0:?} vs {at:?}");
        let n = 20_000;
        let dt = p.duration() / n as f64;
        let mut last = s0;
        let mut slowest = f64::INFINITY;
        for k in 1..=n {
            let r = p.sample(dt * k as f64);
            let speed = r.vel.norm();
            assert!(speed <= LIM.v_max + 1e-9, "{speed} at {}", dt * k as f64);
            // continuous velocity: what the acceleration bound lets change in one sample
            let dv = (r.vel - last.vel).norm();
            assert!(dv <= (LIM.a_max + LIM.lat_max + 1.0) * dt + 1e-6, "a jump of {dv} at {}", dt * k as f64);
            if k < n * 9 / 10 {
                slowest = slowest.min(speed);
            }
            last = r;
        }
        assert!(slowest > 0.02, "it came to rest on the way: {slowest}");
        assert!((p.end() - Vec2::new(at.pos.x + 1.6, 1.2)).norm() < 1e-6);
        // behind the robot: a turn in place first, so not without a stop
        let back = wp(&[(at.pos.x - 1.0, 0.0)]);
        assert!(matches!(TimedPath::plan_continuing(&at, 0.0, A, &back, &LIM), Err(PathError::CannotContinue(_))));
        // from rest there is nothing to continue
        let rest = RefPoint { pos: at.pos, vel: Vec2::zeros(), acc: Vec2::zeros() };
        assert!(TimedPath::plan_continuing(&rest, 0.0, A, &new, &LIM).is_err());
    }

    /// A quarter circle of 1 m radius as 16 waypoints: one run, at the top speed.
    #[test]
    fn a_curve_as_waypoints_is_followed_without_stopping() {
        let pts: Vec<(Vec2, Option<f64>)> = (0..16)
            .map(|k| {
                let ang = std::f64::consts::FRAC_PI_2 * (k + 1) as f64 / 16.0;
                (Vec2::new(ang.sin(), 1.0 - ang.cos()), None)
            })
            .collect();
        let path = TimedPath::plan(Vec2::new(-A, 0.0), 0.0, A, &pts, &LIM).unwrap();
        assert_eq!(path.stops(), 0);
        let n = 2000;
        let speeds: Vec<f64> = (1..n).map(|k| path.sample(path.duration() * k as f64 / n as f64).vel.norm()).collect();
        let (lo, hi) = (n / 20, 19 * n / 20);
        let min_mid = speeds[lo..hi].iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(min_mid > 0.03, "no stop on the way: {min_mid}");
        // as fast as a straight of the same length: no slowdown at the waypoints
        let straight = Trapezoid::new(std::f64::consts::FRAC_PI_2, LIM.v_max, LIM.a_max).duration();
        assert!(path.duration() < 1.02 * straight, "{} s against {straight} s", path.duration());
        // every waypoint within the tolerance
        for (p, _) in &pts {
            let d = (0..=4 * n)
                .map(|k| (path.sample(path.duration() * k as f64 / (4 * n) as f64).pos - p).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(d <= LIM.tolerance + 1e-3, "{p}: {d}");
        }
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
        /// waypoint within the tolerance.
        #[test]
        fn random_paths_stay_within_the_limits_and_pass_every_waypoint(
            pts in proptest::collection::vec((-5.0f64..5.0, -5.0f64..5.0), 1..8),
            psi0 in -3.0f64..3.0,
        ) {
            // waypoints closer than 2a to the previous one are left out (they may be refused)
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
            check_path(&kept, psi0)?;
        }

        /// Dense noisy paths as planners send them: a pose every 5 cm along a random curve,
        /// with up to 1 cm of noise.
        #[test]
        fn dense_noisy_paths_stay_within_the_limits_and_pass_every_waypoint(
            turns in proptest::collection::vec(-0.3f64..0.3, 20..120),
            noise in proptest::collection::vec((-0.01f64..0.01, -0.01f64..0.01), 120),
            psi0 in -0.5f64..0.5,
        ) {
            let mut p = Vec2::new(A, 0.0);
            let mut phi = 0.0;
            let mut kept = vec![];
            for (k, dphi) in turns.iter().enumerate() {
                phi += dphi;
                p += Vec2::new(phi.cos(), phi.sin()) * 0.05;
                let (nx, ny) = noise[k];
                kept.push((p + Vec2::new(nx, ny), None));
            }
            check_path(&kept, psi0)?;
        }
    }

    fn check_path(kept: &[(Vec2, Option<f64>)], psi0: f64) -> Result<(), TestCaseError> {
        let path = match TimedPath::plan(Vec2::zeros(), psi0, A, kept, &LIM) {
            Ok(p) => p,
            Err(PathError::TooClose { .. }) => return Ok(()),
            Err(e) => return Err(TestCaseError::fail(e.to_string())),
        };
        let n = 20_000;
        let mut psi = psi0;
        let mut nearest = vec![f64::INFINITY; kept.len()];
        let dt = path.duration() / n as f64;
        let acc_max = (LIM.a_max.hypot(LIM.lat_max)).max(A * LIM.dw_max + A * LIM.w_max * LIM.w_max);
        for k in 0..=n {
            let r = path.sample(k as f64 * dt);
            prop_assert!(r.vel.norm() <= LIM.v_max.max(A * LIM.w_max) + 1e-9, "speed {}", r.vel.norm());
            prop_assert!(r.acc.norm() <= acc_max * (1.0 + 1e-9), "acceleration {}", r.acc.norm());
            let (u, w) = unicycle(&r, psi);
            prop_assert!(u.abs() <= LIM.v_max + 1e-6, "u = {u}");
            prop_assert!(w.abs() <= LIM.w_max * (1.0 + 1e-2) + 1e-6, "w = {w} at {}", k as f64 * dt);
            // midpoint rule for the heading
            let (_, w_mid) = unicycle(&r, psi + 0.5 * w * dt);
            psi += w_mid * dt;
            for (i, (p, _)) in kept.iter().enumerate() {
                nearest[i] = nearest[i].min((r.pos - p).norm());
            }
        }
        // each waypoint is passed within the tolerance (and the sampling step's distance)
        for d in nearest {
            prop_assert!(d < LIM.tolerance + LIM.v_max * dt + 1e-6, "missed a waypoint by {d}");
        }
        Ok(())
    }
}

/// A replanned path, as the ROS 2 gateway sends one at each of Nav2's replans (the planner's
/// poses thinned 0.3 m apart from the axle, each moved a ahead, the goal with a heading), taken
/// over from a reference in motion under any limits: where it can continue the motion, every
/// sample of it is finite (a CI run once saw a mission's mean error NaN while replanning at
/// 1 Hz; the path is not where it came from).
#[cfg(test)]
mod replanned {
    use super::*;
    use proptest::prelude::*;

    const A: f64 = 0.2;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]
        #[test]
        fn a_continued_path_is_finite_everywhere(px in -1.0f64..1.0, py in -1.0f64..1.0, psi in -3.0f64..3.0, speed in 0.01f64..0.45,
                  vdir in -0.6f64..0.6, off in 0.0f64..0.4, ox in -0.2f64..0.2, oy in -0.2f64..0.2,
                  gdist in 0.05f64..8.5, gang in -1.2f64..1.2, vm in 0.2f64..1.0, am in 0.05f64..0.6,
                  lat in 0.1f64..0.6, wm in 0.5f64..3.0, tol in 0.005f64..0.06, ti in 0.8f64..2.5) {
            let lim = PathLimits { v_max: vm, a_max: am, w_max: wm, dw_max: am * 4.0, lat_max: lat, tolerance: tol, turn_in_place_above: ti };
            let speed = speed.min(vm);
            let d = Vec2::new(psi.cos(), psi.sin());
            let vd = Vec2::new((psi + vdir).cos(), (psi + vdir).sin());
            let at = RefPoint { pos: Vec2::new(px, py), vel: vd * speed, acc: Vec2::zeros() };
            // Nav2's path (the interop peer's): a Bezier from the axle (behind h, plus noise)
            // along the heading to a goal up to 8.5 m away, a pose every 5 cm
            let x = px - A * d.x + ox * off;
            let y = py - A * d.y + oy * off;
            let g = Vec2::new(x, y) + Vec2::new((psi + gang).cos(), (psi + gang).sin()) * gdist;
            let lead = (0.5 * (g - Vec2::new(x, y)).norm()).min(1.0);
            let c1 = Vec2::new(x, y) + d * lead;
            let n = ((g - Vec2::new(x, y)).norm() / 0.05).max(2.0) as usize;
            let poses: Vec<Vec2> = (0..=n).map(|i| {
                let s = i as f64 / n as f64;
                Vec2::new(x, y) * ((1.0 - s) * (1.0 - s)) + c1 * (2.0 * (1.0 - s) * s) + g * (s * s)
            }).collect();
            // the gateway's thinning: 0.3 m apart from the axle, the goal always, each moved a ahead
            let axle = Vec2::new(x, y);
            let mut kept: Vec<Vec2> = vec![];
            for q in &poses {
                if (q - kept.last().copied().unwrap_or(axle)).norm() >= 0.3 { kept.push(*q); }
            }
            if kept.last().is_some_and(|k| (g - k).norm() < 0.3) { kept.pop(); }
            if (g - axle).norm() < 0.3 && kept.is_empty() { return Ok(()); }
            kept.push(g);
            let mut from = axle;
            let m = kept.len();
            let pts: Vec<(Vec2, Option<f64>)> = kept.iter().enumerate().map(|(i, q)| {
                let dd = q - from;
                let u = if dd.norm() > 1e-9 { dd / dd.norm() } else { d };
                from = *q;
                (q + u * A, if i + 1 == m { Some(0.0) } else { None })
            }).collect();
            let res = TimedPath::plan_continuing(&at, psi, A, &pts, &lim);
            if let Ok(p) = res {
                prop_assert!(p.duration().is_finite(), "duration {}", p.duration());
                let m = 2000;
                for k in 0..=m {
                    let t = p.duration() * k as f64 / m as f64;
                    let r = p.sample(t);
                    prop_assert!(r.pos.iter().chain(r.vel.iter()).chain(r.acc.iter()).all(|v| v.is_finite()),
                        "non-finite at t = {} of {}: {:?}", t, p.duration(), r);
                }
            }
        }
    }
}
