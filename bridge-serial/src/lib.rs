//! The hardware bridge between a Pioneer's ARIA link and the robot's iceoryx2 services.
//!
//! The protocol itself (packets, SIP, the client link state machine) is `aria_protocol`'s; this
//! crate owns what the bridge adds, without I/O:
//! - [`watchdog`]: the command guard: limits, the command watchdog, the stale-command filter.
//! - [`node`]: the bridge's core: the link, the odometry, the guard; states and diagnostics out.
//!
//! The process (`src/bin/bridge-serial`) holds the transports (serial, TCP, pty) and the loop.

pub mod node;
pub mod watchdog;
