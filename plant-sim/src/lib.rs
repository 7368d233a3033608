//! The simulated robot: the dynamic model of paper eq. (1) integrated by RK4, with the velocity
//! and acceleration limits of the Pioneer, and the options a realistic robot needs (command
//! delay, seeded measurement noise, firmware acceleration ramp, dead zone, disturbances, a load
//! put on at a given time, the firmware's velocity servo, quantisation). Every option is off
//! unless the scenario turns it on.
//!
//! It owns the robot models and nothing else: no protocol, no recording, no plots. The
//! simulator process (`src/bin/plant-sim`) wires a [`Plant`] to the robot's iceoryx2 services;
//! the lab (`lab`) runs it in process with the controller; the firmware emulator (`emulator`)
//! puts it behind the ARIA firmware side.

pub mod load;
pub mod model;
pub mod node;
pub mod noise;
pub mod plant;
pub mod quantize;
pub mod servo;
pub mod state_log;
pub mod world;

pub use model::{Model, ModelState};
pub use plant::Plant;
