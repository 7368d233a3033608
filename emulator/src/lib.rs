//! The Pioneer firmware emulator's world: what the robot meets and senses beyond its own
//! motion.
//!
//! - [`world`]: walls from an ARIA map's LINES section.
//! - [`sonar`]: the P3-DX sonar ring on those walls, seeded noise.
//!
//! The `arcos` process (`src/bin/arcos`) puts a plant-sim robot model behind the ARIA firmware
//! side (`aria_protocol::server`) on a pseudo-terminal or a TCP port.

pub mod sonar;
pub mod world;
