//! Reference trajectories h_d(t) with their first and second derivatives.
//!
//! Each kind is a closed form except the CSV path (`csv_path.rs`), which is loaded once at setup
//! and then sampled without allocation.

mod csv_path;

use std::path::Path;

use shared_types::config::TrajectoryConfig;

pub use csv_path::{CsvPath, TrajectoryError};

use crate::Vec2;

/// h_d, h_d', h_d'' at one instant.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RefPoint {
    /// Position [m].
    pub pos: Vec2,
    /// Velocity [m/s].
    pub vel: Vec2,
    /// Acceleration [m/s^2].
    pub acc: Vec2,
}

/// Anything that gives h_d(t) with its derivatives: a trajectory, or a mission's reference.
pub trait Reference {
    /// h_d(t), h_d'(t), h_d''(t) for trajectory time `t` [s].
    fn sample(&self, t: f64) -> RefPoint;
}

impl Reference for Trajectory {
    fn sample(&self, t: f64) -> RefPoint {
        Trajectory::sample(self, t)
    }
}

/// A reference trajectory.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub enum Trajectory {
    /// controller-reference.md section 4: x_d = R sin(2 wf t), y_d = R cos(wf t) - R.
    Eight {
        /// R [m].
        radius: f64,
        /// wf [rad/s].
        omega: f64,
        /// Offset of the whole figure [m].
        start: Vec2,
    },
    /// The paper's circle with its radius schedule (section 5).
    Circle {
        /// Centre [m].
        center: Vec2,
        /// Angular rate [rad/s].
        omega: f64,
        /// The two radii [m].
        radii: [f64; 2],
        /// First switch [s].
        first_switch_s: f64,
        /// Switch period [s].
        switch_every_s: f64,
    },
    /// Constant-velocity line.
    Line {
        /// h_d(0).
        start: Vec2,
        /// h_d'.
        velocity: Vec2,
    },
    /// A fixed point.
    Point(Vec2),
    /// Spline through timestamped waypoints.
    Csv(CsvPath),
}

impl Trajectory {
    /// Builds the configured trajectory; a CSV path is resolved against `base_dir`.
    pub fn from_config(cfg: &TrajectoryConfig, base_dir: &Path) -> Result<Self, TrajectoryError> {
        Ok(match cfg {
            TrajectoryConfig::Eight { radius, omega, start } => {
                Trajectory::Eight { radius: *radius, omega: *omega, start: Vec2::from(*start) }
            }
            TrajectoryConfig::Circle { center, omega, radii, first_switch_s, switch_every_s } => Trajectory::Circle {
                center: Vec2::from(*center),
                omega: *omega,
                radii: *radii,
                first_switch_s: *first_switch_s,
                switch_every_s: *switch_every_s,
            },
            TrajectoryConfig::Line { start, velocity } => {
                Trajectory::Line { start: Vec2::from(*start), velocity: Vec2::from(*velocity) }
            }
            TrajectoryConfig::Point { at } => Trajectory::Point(Vec2::from(*at)),
            TrajectoryConfig::Csv { path } => {
                let p = if path.is_absolute() { path.clone() } else { base_dir.join(path) };
                Trajectory::Csv(CsvPath::load(&p)?)
            }
        })
    }

    /// The circle's radius at time `t`: radii[0] before the first switch, then alternating.
    fn circle_radius(radii: &[f64; 2], first: f64, every: f64, t: f64) -> f64 {
        if t < first {
            radii[0]
        } else {
            let k = ((t - first) / every).floor() as u64;
            radii[if k.is_multiple_of(2) { 1 } else { 0 }]
        }
    }

    /// h_d(t), h_d'(t), h_d''(t) for trajectory time `t` [s].
    pub fn sample(&self, t: f64) -> RefPoint {
        match self {
            Trajectory::Eight { radius: r, omega: w, start } => {
                let (s2, c2) = (2.0 * w * t).sin_cos();
                let (s1, c1) = (w * t).sin_cos();
                RefPoint {
                    pos: start + Vec2::new(r * s2, r * c1 - r),
                    vel: Vec2::new(2.0 * w * r * c2, -w * r * s1),
                    acc: Vec2::new(-4.0 * w * w * r * s2, -w * w * r * c1),
                }
            }
            Trajectory::Circle { center, omega: w, radii, first_switch_s, switch_every_s } => {
                let r = Self::circle_radius(radii, *first_switch_s, *switch_every_s, t);
                let (s, c) = (w * t).sin_cos();
                RefPoint {
                    pos: center + Vec2::new(r * c, r * s),
                    vel: Vec2::new(-r * w * s, r * w * c),
                    acc: Vec2::new(-r * w * w * c, -r * w * w * s),
                }
            }
            Trajectory::Line { start, velocity } => {
                RefPoint { pos: start + velocity * t, vel: *velocity, acc: Vec2::zeros() }
            }
            Trajectory::Point(p) => RefPoint { pos: *p, vel: Vec2::zeros(), acc: Vec2::zeros() },
            Trajectory::Csv(path) => path.sample(t),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn numeric_check(tr: &Trajectory, ts: &[f64]) {
        let h = 1e-5;
        for &t in ts {
            let p = tr.sample(t);
            let d = (tr.sample(t + h).pos - tr.sample(t - h).pos) / (2.0 * h);
            let dd = (tr.sample(t + h).vel - tr.sample(t - h).vel) / (2.0 * h);
            assert!((d - p.vel).norm() < 1e-6, "vel at {t}: {d} vs {}", p.vel);
            assert!((dd - p.acc).norm() < 1e-6, "acc at {t}: {dd} vs {}", p.acc);
        }
    }

    #[test]
    fn eight_starts_at_its_start_and_has_consistent_derivatives() {
        let tr = Trajectory::Eight { radius: 1.0, omega: 0.25, start: Vec2::zeros() };
        assert!(tr.sample(0.0).pos.norm() < 1e-15);
        // peak speed ~0.5 m/s
        assert!((tr.sample(0.0).vel.norm() - 0.5).abs() < 1e-12);
        numeric_check(&tr, &[0.3, 7.0, 50.0, 123.4]);
    }

    #[test]
    fn circle_follows_the_paper_schedule() {
        let tr = Trajectory::Circle {
            center: Vec2::new(0.0, 0.8),
            omega: 0.3,
            radii: [0.8, 0.7],
            first_switch_s: 50.0,
            switch_every_s: 60.0,
        };
        assert!((tr.sample(0.0).pos - Vec2::new(0.8, 0.8)).norm() < 1e-15);
        let radius = |t: f64| (tr.sample(t).pos - Vec2::new(0.0, 0.8)).norm();
        assert!((radius(49.9) - 0.8).abs() < 1e-12);
        assert!((radius(50.1) - 0.7).abs() < 1e-12);
        assert!((radius(109.9) - 0.7).abs() < 1e-12);
        assert!((radius(110.1) - 0.8).abs() < 1e-12);
        assert!((radius(170.1) - 0.7).abs() < 1e-12);
        numeric_check(&tr, &[10.0, 75.0, 200.0]);
    }

    #[test]
    fn line_and_point() {
        let l = Trajectory::Line { start: Vec2::new(1.0, 2.0), velocity: Vec2::new(0.1, -0.2) };
        assert!((l.sample(10.0).pos - Vec2::new(2.0, 0.0)).norm() < 1e-12);
        let p = Trajectory::Point(Vec2::new(3.0, 4.0));
        assert_eq!(p.sample(99.0).vel, Vec2::zeros());
        assert_eq!(p.sample(99.0).pos, Vec2::new(3.0, 4.0));
    }
}
