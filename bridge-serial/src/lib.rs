//! The hardware bridge: speaks the Pioneer ARIA client protocol to the robot's microcontroller
//! (P2OS / AROS / ARCOS) over RS-232 or TCP, and exchanges `RobotState` / `VelocityCommand`
//! with the controller.
//!
//! Not implemented yet (issue 4). The planned layout: `packet.rs` (framing and checksum),
//! `sip.rs` (server information packets), `units.rs`, `link.rs` (the sans-IO link state machine),
//! `watchdog.rs`, and thin transports for serial, TCP and pseudo-terminals.
