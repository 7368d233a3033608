//! The adaptive dynamic trajectory-tracking controller of Martins, Celeste, Carelli,
//! Sarcinelli-Filho and Bastos-Filho (2008) for unicycle-like robots.
//!
//! Two cascaded laws (paper Fig. 2): the kinematic law ([`kinematic`], eq. 4) turns the position
//! error of the point of interest h into desired velocities v_c; the dynamic compensation
//! ([`dynamic`], eqs. 7-9 or the later form) turns v_c into the velocity commands v_ref for the
//! robot's own loops, using an estimate theta^ that [`adaptive`] updates online (eqs. 13, 17).
//! [`Controller::step`] runs one sampled step: no allocation, no I/O, time as an argument.

pub mod adaptive;
pub mod controller;
pub mod delay;
pub mod derivative;
pub mod dynamic;
pub mod health;
pub mod kinematic;
pub mod mission;
pub mod node;
pub mod predictor;
pub mod robust;
pub mod session;
pub mod telemetry_log;
pub mod tracking;
pub mod trajectory;

pub use controller::{Controller, ControllerError, SNAPSHOT_FORMAT};
pub use trajectory::{RefPoint, Reference, Trajectory, TrajectoryError};

/// nalgebra shorthands used throughout.
pub type Vec2 = nalgebra::Vector2<f64>;
/// theta as a column vector.
pub type Vec6 = nalgebra::Vector6<f64>;
/// A 2x6 regressor (G of eq. 8, or Y of the later form).
pub type Regressor = nalgebra::SMatrix<f64, 2, 6>;
