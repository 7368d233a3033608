//! What the processes of the tracking stack share: the messages that cross process boundaries,
//! the identified parameter sets of the robots, and the configuration with its validation.
//!
//! This crate owns no behaviour: no control law, no model, no I/O beyond reading a config file.
//! Units are SI throughout (m, rad, s, m/s, rad/s); timestamps are monotonic nanoseconds.

pub mod collision_guard;
pub mod command_check;
pub mod config;
pub mod error;
pub mod messages;
pub mod mission;
pub mod params;
pub mod sonar;

pub use error::{ConfigError, Shown};
pub use messages::{
    ControllerSnapshot, Diagnostics, GuardStatus, RangeReading, Ranges, RobotState, Telemetry, TeleopCommand,
    VelocityCommand,
};
pub use params::{Preset, Theta};
