//! The reference a mission gives the tracking law: h_d(tau) with its derivatives, in the
//! controller's frame, built once when the mission starts from where the robot is then.
//!
//! ```text
//! tau --[approach]--> (a timed path from h to where the main part starts, if elsewhere)
//!     --[soft start]--> (the main part's time eased in from rest: s = sigma / T over T)
//!     --[main]--> trajectory | waypoint path | timed rows | hold, through the mission's frame
//! ```
//!
//! The frame: relative (the default) puts the mission's origin at h with x along the robot's
//! heading; absolute takes its coordinates in the odometry frame of the robot's current epoch
//! (mapped into the controller's frame, which a carried-over odometry reset may have moved).
//! Checks made here refuse what the robot cannot follow, naming where: a trajectory or timed
//! rows faster than `u_max`, a point beyond `max_radius_m`, a waypoint within a of the axle.

use shared_types::config::{Limits, MissionConfig};
use shared_types::mission::{MissionFrame, MissionSpec};

use crate::mission::path::{PathLimits, TimedPath};
use crate::session::Frame;
use crate::trajectory::CsvPath;
use crate::{RefPoint, Reference, Trajectory, Vec2};

/// Where the robot is when the mission starts (in the controller's frame).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Start {
    /// The axle centre [m].
    pub axle: Vec2,
    /// The heading [rad].
    pub psi: f64,
    /// The point of interest's offset a [m].
    pub a: f64,
    /// The odometry frame into the controller's.
    pub frame: Frame,
}

impl Start {
    /// h, a ahead of the axle.
    pub fn h(&self) -> Vec2 {
        self.axle + Vec2::new(self.psi.cos(), self.psi.sin()) * self.a
    }
}

/// world = R p + t, or nothing.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
struct Transform {
    cos: f64,
    sin: f64,
    t: Vec2,
    identity: bool,
}

impl Transform {
    const IDENTITY: Transform = Transform { cos: 1.0, sin: 0.0, t: Vec2::new(0.0, 0.0), identity: true };

    fn new(rot: f64, t: Vec2) -> Transform {
        let (sin, cos) = rot.sin_cos();
        Transform { cos, sin, t, identity: false }
    }

    fn rotate(&self, v: Vec2) -> Vec2 {
        Vec2::new(self.cos * v.x - self.sin * v.y, self.sin * v.x + self.cos * v.y)
    }

    fn point(&self, p: Vec2) -> Vec2 {
        if self.identity {
            p
        } else {
            self.rotate(p) + self.t
        }
    }

    fn apply(&self, r: RefPoint) -> RefPoint {
        if self.identity {
            return r;
        }
        RefPoint { pos: self.point(r.pos), vel: self.rotate(r.vel), acc: self.rotate(r.acc) }
    }
}

/// What the main part follows.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
enum Main {
    /// A built-in trajectory (or a held point), through the transform.
    Trajectory(Trajectory),
    /// A timed path, already in the controller's frame.
    Path(TimedPath),
    /// Timed rows, through the transform, from their first time.
    Timed(CsvPath, f64),
}

/// A mission's reference.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct MissionReference {
    approach: Option<TimedPath>,
    approach_s: f64,
    main: Main,
    transform: Transform,
    /// The soft start's duration T [s] (0: none).
    soft_s: f64,
    /// The main part's own duration [s] (None: endless).
    main_s: Option<f64>,
    /// The highest speed of h along the reference [m/s].
    peak_speed: f64,
}

/// The bounds a mission's paths are timed within: the robot's limits scaled by the mission's
/// fractions.
fn path_limits(limits: &Limits, cfg: &MissionConfig) -> PathLimits {
    let (f, af) = (cfg.speed_fraction, cfg.accel_fraction);
    PathLimits {
        v_max: f * limits.u_max,
        a_max: af * limits.du_max,
        w_max: f * limits.w_max,
        dw_max: af * limits.dw_max,
        lat_max: cfg.lateral_accel_mps2,
        tolerance: cfg.path_tolerance_m,
        turn_in_place_above: cfg.turn_in_place_above_deg.to_radians(),
    }
}

/// The mission's frame into the controller's, and its rotation (for headings).
fn frame_of(spec: &MissionSpec, start: &Start) -> (Transform, f64) {
    match spec.frame {
        MissionFrame::Relative => (Transform::new(start.psi, start.h()), start.psi),
        MissionFrame::Absolute if start.frame == Frame::IDENTITY => (Transform::IDENTITY, start.frame.rotation()),
        MissionFrame::Absolute => {
            let (x, y) = start.frame.point(0.0, 0.0);
            (Transform::new(start.frame.rotation(), Vec2::new(x, y)), start.frame.rotation())
        }
    }
}

/// Over how long an endless trajectory is checked [s].
const HORIZON_S: f64 = 600.0;
/// Its check's step [s].
const CHECK_STEP_S: f64 = 0.05;

impl MissionReference {
    /// The scenario's trajectory as it always was: session time, the odometry frame, no
    /// approach and no soft start.
    pub fn scenario(trajectory: Trajectory) -> MissionReference {
        let n = (HORIZON_S / CHECK_STEP_S) as usize;
        let peak = (0..=n).map(|k| trajectory.sample(k as f64 * CHECK_STEP_S).vel.norm()).fold(1e-3, f64::max);
        MissionReference {
            approach: None,
            approach_s: 0.0,
            main: Main::Trajectory(trajectory),
            transform: Transform::IDENTITY,
            soft_s: 0.0,
            main_s: None,
            peak_speed: if peak.is_finite() { peak } else { 1.0 },
        }
    }

    /// The reference of `spec` for a robot at `start`, timed within `limits` and `cfg`; `Err`
    /// says why the robot cannot follow it.
    pub fn build(
        spec: &MissionSpec,
        start: &Start,
        limits: &Limits,
        cfg: &MissionConfig,
    ) -> Result<MissionReference, String> {
        let h0 = start.h();
        let lim = path_limits(limits, cfg);
        let (transform, rot) = frame_of(spec, start);
        let within = |what: &str, p: Vec2| -> Result<(), String> {
            let d = (p - h0).norm();
            if d > cfg.max_radius_m {
                return Err(format!("{what} is {d:.2} m from the robot, beyond max_radius_m = {} m", cfg.max_radius_m));
            }
            Ok(())
        };
        let path_of = |points: Vec<(Vec2, Option<f64>)>| -> Result<TimedPath, String> {
            for (i, (p, _)) in points.iter().enumerate() {
                within(&format!("waypoint {}", i + 1), *p)?;
            }
            TimedPath::plan(start.axle, start.psi, start.a, &points, &lim).map_err(|e| e.to_string())
        };
        // paths and holds are built in the controller's frame; trajectories and timed rows go
        // through the transform
        let (main, main_s) = if let Some(p) = &spec.path {
            let points = p
                .waypoints
                .iter()
                .map(|w| (transform.point(Vec2::new(w[0], w[1])), w.get(2).map(|h| h + rot)))
                .collect();
            let path = path_of(points)?;
            let d = path.duration();
            (Main::Path(path), Some(d))
        } else if let Some(g) = &spec.goto {
            let path = path_of(vec![(transform.point(Vec2::new(g.x, g.y)), g.heading.map(|h| h + rot))])?;
            let d = path.duration();
            (Main::Path(path), Some(d))
        } else if let Some(hold) = &spec.hold {
            (Main::Trajectory(Trajectory::Point(h0)), hold.duration_s)
        } else if let Some(t) = &spec.timed {
            let path = CsvPath::from_rows(&t.points).map_err(|e| format!("timed: {e}"))?;
            let (t0, t1) = path.span();
            (Main::Timed(path, t0), Some(t1 - t0))
        } else if let Some(cfg) = &spec.trajectory {
            let tr = Trajectory::from_config(cfg, std::path::Path::new(".")).map_err(|e| e.to_string())?;
            (Main::Trajectory(tr), None)
        } else {
            return Err("the mission has no kind".into());
        };
        let transform =
            if matches!(main, Main::Path(_)) || spec.hold.is_some() { Transform::IDENTITY } else { transform };
        let mut r = MissionReference {
            approach: None,
            approach_s: 0.0,
            main,
            transform,
            soft_s: 0.0,
            main_s,
            peak_speed: lim.v_max.max(start.a * lim.w_max),
        };
        if matches!(r.main, Main::Trajectory(_) | Main::Timed(..)) && spec.hold.is_none() {
            r.check_speed(limits, &within)?;
            let first = r.main_at(0.0);
            // a main part that starts elsewhere gets an approach; one that starts moving, a
            // soft start
            if (first.pos - h0).norm() > 1e-3 {
                let approach = path_of(vec![(first.pos, None)])?;
                r.approach_s = approach.duration();
                r.approach = Some(approach);
            }
            let v0 = first.vel.norm();
            if v0 > 1e-9 {
                r.soft_s = v0 / lim.a_max;
            }
        }
        Ok(r)
    }

    /// A path mission taking over from the motion of the reference in force, at `at` (h_d and
    /// its velocity now), without a stop (`TimedPath::plan_continuing`); `Err` says why it
    /// cannot (then it starts from rest, after a stop).
    pub fn continuing(
        spec: &MissionSpec,
        at: &RefPoint,
        start: &Start,
        limits: &Limits,
        cfg: &MissionConfig,
    ) -> Result<MissionReference, String> {
        let Some(p) = &spec.path else { return Err("only a path continues the motion".into()) };
        let lim = path_limits(limits, cfg);
        let (transform, rot) = frame_of(spec, start);
        let h0 = start.h();
        let mut points = Vec::with_capacity(p.waypoints.len());
        for (i, w) in p.waypoints.iter().enumerate() {
            let q = transform.point(Vec2::new(w[0], w[1]));
            let d = (q - h0).norm();
            if d > cfg.max_radius_m {
                return Err(format!(
                    "waypoint {} is {d:.2} m from the robot, beyond max_radius_m = {} m",
                    i + 1,
                    cfg.max_radius_m
                ));
            }
            points.push((q, w.get(2).map(|h| h + rot)));
        }
        let path = TimedPath::plan_continuing(at, start.psi, start.a, &points, &lim).map_err(|e| e.to_string())?;
        let d = path.duration();
        Ok(MissionReference {
            approach: None,
            approach_s: 0.0,
            main: Main::Path(path),
            transform: Transform::IDENTITY,
            soft_s: 0.0,
            main_s: Some(d),
            peak_speed: lim.v_max.max(start.a * lim.w_max),
        })
    }

    /// The main part at its own time `sigma` (through the transform).
    fn main_at(&self, sigma: f64) -> RefPoint {
        let r = match &self.main {
            Main::Trajectory(t) => t.sample(sigma),
            Main::Path(p) => p.sample(sigma),
            Main::Timed(p, t0) => p.sample(t0 + sigma),
        };
        self.transform.apply(r)
    }

    /// Refuses a trajectory or timed rows faster than the robot, or reaching beyond the radius,
    /// naming the time.
    fn check_speed(
        &mut self,
        limits: &Limits,
        within: &dyn Fn(&str, Vec2) -> Result<(), String>,
    ) -> Result<(), String> {
        let horizon = self.main_s.unwrap_or(HORIZON_S);
        let n = ((horizon / CHECK_STEP_S).ceil() as usize).clamp(1, 1_000_000);
        let mut peak: f64 = 0.0;
        let times: Vec<f64> = match &self.main {
            // the rows themselves and between them
            Main::Timed(p, t0) => {
                p.times().iter().map(|t| t - t0).chain((0..=n).map(|k| horizon * k as f64 / n as f64)).collect()
            }
            _ => (0..=n).map(|k| horizon * k as f64 / n as f64).collect(),
        };
        for sigma in times {
            let r = self.main_at(sigma);
            let v = r.vel.norm();
            peak = peak.max(v);
            if v > limits.u_max * (1.0 + 1e-9) {
                return Err(format!(
                    "it demands {v:.2} m/s at t = {sigma:.2} s{}, beyond the robot's u_max = {} m/s",
                    self.row_note(sigma),
                    limits.u_max
                ));
            }
            within(&format!("its point at t = {sigma:.2} s"), r.pos)?;
        }
        self.peak_speed = peak.max(1e-3);
        Ok(())
    }

    fn row_note(&self, sigma: f64) -> String {
        match &self.main {
            Main::Timed(p, t0) => {
                let t = t0 + sigma;
                let i = p.times().partition_point(|&k| k <= t).clamp(1, p.times().len() - 1);
                format!(" (between rows {} and {})", i, i + 1)
            }
            _ => String::new(),
        }
    }

    /// Anchors the scenario's trajectory at the robot: its point at `tau` moved onto `h`, turned
    /// so that it heads the way the robot does (`psi`).
    pub fn anchor_scenario(&mut self, tau: f64, h: Vec2, psi: f64) {
        let Main::Trajectory(t) = &self.main else { return };
        let p = t.sample(tau);
        let rot = if p.vel.norm() > 1e-9 { psi - p.vel.y.atan2(p.vel.x) } else { psi };
        let r = Transform::new(rot, Vec2::zeros());
        self.transform = Transform::new(rot, h - r.rotate(p.pos));
    }

    /// The whole mission's duration in mission time [s] (None: endless).
    pub fn duration(&self) -> Option<f64> {
        self.main_s.map(|m| self.approach_s + m + self.soft_s / 2.0)
    }

    /// The highest speed along it [m/s]: pauses ramp the time rate down within the
    /// deceleration from this speed.
    pub fn peak_speed(&self) -> f64 {
        self.peak_speed
    }

    /// A path's or goto's goal: where the axle ends and the heading there, and whether the
    /// heading is part of it (in the controller's frame). None for other missions.
    pub fn goal(&self) -> Option<(Vec2, f64, bool)> {
        match &self.main {
            Main::Path(p) => Some(p.goal()),
            _ => None,
        }
    }

    /// Where the reference ends (or holds), in the controller's frame.
    pub fn end(&self) -> Option<Vec2> {
        self.duration().map(|d| self.sample(d).pos)
    }

    /// Moves the whole reference by `d` (a re-anchoring).
    pub fn shift(&mut self, d: Vec2) {
        let t = self.transform;
        self.transform =
            if t.identity { Transform { t: d, identity: false, ..t } } else { Transform { t: t.t + d, ..t } };
        if let Some(a) = &mut self.approach {
            a.shift(d);
        }
        if let Main::Path(p) = &mut self.main {
            p.shift(d);
            self.transform = Transform::IDENTITY;
        }
    }
}

impl Reference for MissionReference {
    /// h_d at mission time `tau`.
    fn sample(&self, tau: f64) -> RefPoint {
        if let Some(a) = &self.approach {
            if tau < self.approach_s {
                return a.sample(tau);
            }
        }
        let sigma = tau - self.approach_s;
        let t_soft = self.soft_s;
        if t_soft <= 0.0 || sigma >= t_soft {
            let r = self.main_at(if t_soft > 0.0 { sigma - t_soft / 2.0 } else { sigma });
            return r;
        }
        // eased in: w = sigma^2 / (2T), w' = sigma / T, w'' = 1 / T
        let sigma = sigma.max(0.0);
        let (w, w1, w2) = (sigma * sigma / (2.0 * t_soft), sigma / t_soft, 1.0 / t_soft);
        let r = self.main_at(w);
        RefPoint { pos: r.pos, vel: r.vel * w1, acc: r.acc * (w1 * w1) + r.vel * w2 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::config::TrajectoryConfig;
    use shared_types::mission::{GotoSpec, PathSpec, TimedSpec};

    fn start(x: f64, y: f64, psi: f64) -> Start {
        Start { axle: Vec2::new(x, y), psi, a: 0.2, frame: Frame::IDENTITY }
    }

    fn build(spec: &MissionSpec, s: &Start) -> Result<MissionReference, String> {
        MissionReference::build(spec, s, &Limits::default(), &MissionConfig::default())
    }

    #[test]
    fn a_relative_mission_starts_where_h_is_without_a_jump() {
        let s = start(2.0, -1.0, 1.0);
        for spec in [
            MissionSpec {
                path: Some(PathSpec { waypoints: vec![vec![1.0, 0.0], vec![1.0, 1.0]] }),
                ..Default::default()
            },
            MissionSpec { trajectory: Some(TrajectoryConfig::default()), ..Default::default() },
            MissionSpec { goto: Some(GotoSpec { x: 0.0, y: 2.0, heading: None }), ..Default::default() },
        ] {
            let r = build(&spec, &s).unwrap();
            let p = r.sample(0.0);
            assert!((p.pos - s.h()).norm() < 1e-9 && p.vel.norm() < 1e-9, "{spec:?}: {p:?}");
        }
        // the path's first waypoint is 1 m ahead of h, along the heading
        let spec = MissionSpec { path: Some(PathSpec { waypoints: vec![vec![1.0, 0.0]] }), ..Default::default() };
        let r = build(&spec, &s).unwrap();
        let end = r.end().unwrap();
        assert!((end - (s.h() + Vec2::new(1f64.cos(), 1f64.sin()))).norm() < 1e-9, "{end}");
    }

    #[test]
    fn an_absolute_trajectory_elsewhere_gets_an_approach_then_eases_in() {
        let s = start(0.0, 0.0, 0.0);
        let eight = TrajectoryConfig::Eight { radius: 1.0, omega: 0.25, start: [3.0, 1.0] };
        let spec = MissionSpec { frame: MissionFrame::Absolute, trajectory: Some(eight), ..Default::default() };
        let r = build(&spec, &s).unwrap();
        assert!(r.approach_s > 0.0 && r.soft_s > 0.0);
        assert!((r.sample(0.0).pos - s.h()).norm() < 1e-9);
        let joined = r.sample(r.approach_s);
        assert!((joined.pos - Vec2::new(3.0, 1.0)).norm() < 1e-9 && joined.vel.norm() < 1e-9);
        // after the soft start it is the eight at full speed, shifted by T/2 in time
        let late = r.sample(r.approach_s + r.soft_s + 10.0);
        let eight = Trajectory::Eight { radius: 1.0, omega: 0.25, start: Vec2::new(3.0, 1.0) };
        let want = eight.sample(r.soft_s / 2.0 + 10.0);
        assert!((late.pos - want.pos).norm() < 1e-9 && (late.vel - want.vel).norm() < 1e-9);
    }

    #[test]
    fn what_the_robot_cannot_follow_is_refused_with_the_reason() {
        let s = start(0.0, 0.0, 0.0);
        let fast = MissionSpec {
            timed: Some(TimedSpec { points: vec![[0.0, 0.0, 0.0], [1.0, 3.0, 0.0]] }),
            ..Default::default()
        };
        let e = build(&fast, &s).unwrap_err();
        assert!(e.contains("3.00 m/s") && e.contains("rows 1 and 2"), "{e}");
        let far = MissionSpec {
            path: Some(PathSpec { waypoints: vec![vec![1.0, 0.0], vec![100.0, 0.0]] }),
            ..Default::default()
        };
        let e = build(&far, &s).unwrap_err();
        assert!(e.contains("waypoint 2") && e.contains("max_radius_m"), "{e}");
        let line = TrajectoryConfig::Line { start: [0.0, 0.0], velocity: [2.0, 0.0] };
        let e = build(&MissionSpec { trajectory: Some(line), ..Default::default() }, &s).unwrap_err();
        assert!(e.contains("u_max"), "{e}");
    }

    #[test]
    fn the_scenario_reference_is_the_trajectory_bit_for_bit() {
        let tr = Trajectory::Eight { radius: 1.0, omega: 0.25, start: Vec2::zeros() };
        let r = MissionReference::scenario(tr.clone());
        for t in [0.0, 0.1, 17.3, 199.9] {
            assert_eq!(r.sample(t), tr.sample(t));
        }
        assert_eq!(r.duration(), None);
    }
}
