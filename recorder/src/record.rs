//! The records. The messages are the processes' own `#[repr(C)]` structs (shared-types), with
//! the monotonic time [ns] at which the recorder took them from the bus.

use serde::{Deserialize, Serialize};
use shared_types::{Diagnostics, RobotState, Telemetry, VelocityCommand};

/// The recording format's version: readers refuse a newer major version.
pub const FORMAT_VERSION: u32 = 1;

/// The first record of every file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// [`FORMAT_VERSION`] of the writer.
    pub format_version: u32,
    /// The robot id.
    pub robot: String,
    /// The scenario's name.
    pub scenario_name: String,
    /// The scenario file's text (TOML), empty for the built-in default.
    pub scenario_toml: String,
    /// The folder the scenario's relative paths resolve against (a CSV trajectory).
    pub scenario_dir: String,
    /// The run of the scenario.
    pub run: String,
    /// The software that wrote it: `recorder <version>`.
    pub software: String,
    /// Monotonic time [ns] at which the recording started.
    pub started_ns: u64,
    /// Index of this file in the recording (0, 1, ... as files rotate).
    pub file_index: u32,
}

/// One record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Record {
    /// A file's header.
    Header(Header),
    /// `<robot>/state`.
    State {
        /// Received [ns, monotonic].
        rx_ns: u64,
        /// The message.
        msg: RobotState,
    },
    /// `<robot>/cmd`.
    Command {
        /// Received [ns].
        rx_ns: u64,
        /// The message.
        msg: VelocityCommand,
    },
    /// `<robot>/telemetry`.
    Telemetry {
        /// Received [ns].
        rx_ns: u64,
        /// The message.
        msg: Telemetry,
    },
    /// `<robot>/diagnostics`.
    Diagnostics {
        /// Received [ns].
        rx_ns: u64,
        /// The message.
        msg: Diagnostics,
    },
}

impl Record {
    /// The stream's name (CSV file and MCAP topic).
    pub fn stream(&self) -> &'static str {
        match self {
            Record::Header(_) => "header",
            Record::State { .. } => "state",
            Record::Command { .. } => "cmd",
            Record::Telemetry { .. } => "telemetry",
            Record::Diagnostics { .. } => "diagnostics",
        }
    }
}
