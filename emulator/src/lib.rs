//! The Pioneer firmware emulator: a plant-sim robot model behind the ARIA firmware side, in a
//! world of walls it can sense and bump into.
//!
//! - `plant_sim::world`: walls from an ARIA map's LINES section, the sonar ring on them, the
//!   contact rule (stalls and bumpers): one world model, shared with plant-sim.
//! - [`body`]: the robot model in that world, driven by the firmware's wheel velocities.
//! - [`firmware`]: the core: the ARIA firmware side (`aria_protocol::server`) driving the body
//!   and the sonar on the firmware's servo and SIP cycles.
//!
//! The `arcos` process (`src/bin/arcos`) runs the core on a pseudo-terminal or a TCP port.

pub mod body;
pub mod firmware;
