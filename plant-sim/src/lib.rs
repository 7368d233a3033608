//! The simulated robot: the dynamic model of paper eq. (1) integrated by RK4, with the velocity
//! and acceleration limits of the Pioneer, and the options a realistic robot needs (command
//! delay, seeded measurement noise, firmware acceleration ramp, dead zone, disturbances, a load
//! put on at a given time). Every option is off unless the scenario turns it on.
//!
//! For the firmware emulator: [`world`] (walls from an ARIA map) and [`sonar`] (the P3-DX ring
//! on them).
//!
//! `experiment` runs whole scenarios in process (plant + controller, lock-step, deterministic)
//! and writes the CSV logs, the summary and the plots.

pub mod experiment;
pub mod identify;
pub mod load;
pub mod model;
pub mod noise;
pub mod plant;
pub mod quantize;
pub mod servo;
pub mod sonar;
pub mod world;

pub use model::{Model, ModelState};
pub use plant::Plant;
