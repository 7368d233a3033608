//! The Pioneer firmware emulator: a plant-sim robot model behind the ARIA firmware side, in a
//! world of walls it can sense and bump into.
//!
//! - [`world`]: walls from an ARIA map's LINES section.
//! - [`sonar`]: the P3-DX sonar ring on those walls, seeded noise.
//! - [`body`]: the robot model among the walls: stalls and bumpers.
//! - [`firmware`]: the core: the ARIA firmware side (`aria_protocol::server`) driving the body
//!   and the sonar on the firmware's servo and SIP cycles.
//!
//! The `arcos` process (`src/bin/arcos`) runs the core on a pseudo-terminal or a TCP port.

pub mod body;
pub mod firmware;
pub mod sonar;
pub mod world;
