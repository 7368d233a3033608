//! The records. The messages are the processes' own `#[repr(C)]` structs (shared-types), with
//! the monotonic time [ns] at which the recorder took them from the bus.

use serde::{Deserialize, Serialize};
use shared_types::{Diagnostics, Ranges, RobotState, Telemetry, VelocityCommand};

/// The recording format's version: readers refuse a newer major version. 2: `Diagnostics` has
/// the command fault counters (format 1 files read as before, the counters zero). 3: a
/// [`Record::Clock`] after each file's header (format 2 files read as before, without one).
/// 4: [`Record::Ranges`] (what the robot sensed), `Diagnostics` with the collision guard's
/// counters (format 2 and 3 files read as before, the counters zero), `RobotState::guard`
/// (format 3's padding, zero: no guard).
pub const FORMAT_VERSION: u32 = 4;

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
// Records are handed on by reference (the live view converts them where they are); boxing the
// large `Ranges` would allocate once per period.
#[allow(clippy::large_enum_variant)]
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
    /// The monotonic clock mapped onto the Unix clock, read once when the recording started
    /// and kept (after every file's header): exports stamp in Unix time with it.
    Clock {
        /// CLOCK_MONOTONIC [ns].
        mono_ns: u64,
        /// The Unix time at that moment [ns].
        unix_ns: u64,
    },
    /// `<robot>/snapshot`: the controller's whole state after answering state `state_seq`
    /// (replay starts from one).
    Snapshot {
        /// Received [ns].
        rx_ns: u64,
        /// The state it answered last.
        state_seq: u64,
        /// Its last command's sequence number.
        command_seq: u64,
        /// `controller::SNAPSHOT_FORMAT` of the bytes.
        format: u32,
        /// The postcard bytes of the controller.
        bytes: Vec<u8>,
    },
    /// `<robot>/ranges`: the sonar readings and bumpers of a period.
    Ranges {
        /// Received [ns].
        rx_ns: u64,
        /// The message.
        msg: Ranges,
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
            Record::Clock { .. } => "clock",
            Record::Snapshot { .. } => "snapshot",
            Record::Ranges { .. } => "ranges",
        }
    }
}

/// Format 1's records, as files written before format 2 hold them.
pub(crate) mod v1 {
    use serde::Deserialize;
    use shared_types::{Diagnostics, RobotState, Telemetry, VelocityCommand};

    use super::{Header, Record};

    /// Format 1's diagnostics: without the command fault counters.
    #[derive(Deserialize)]
    pub struct DiagnosticsV1 {
        timestamp_ns: u64,
        battery_v: f64,
        stall_bumpers: u32,
        flags: u32,
        link_state: u32,
        _pad: u32,
        packets: u64,
        bad_checksum: u64,
        bad_length: u64,
        garbage_bytes: u64,
        link_losses: u64,
        stale_commands: u64,
    }

    /// Format 1's record (the variants in the same order).
    #[derive(Deserialize)]
    pub enum RecordV1 {
        Header(Header),
        State { rx_ns: u64, msg: RobotState },
        Command { rx_ns: u64, msg: VelocityCommand },
        Telemetry { rx_ns: u64, msg: Telemetry },
        Diagnostics { rx_ns: u64, msg: DiagnosticsV1 },
    }

    impl From<RecordV1> for Record {
        fn from(r: RecordV1) -> Record {
            match r {
                RecordV1::Header(h) => Record::Header(h),
                RecordV1::State { rx_ns, msg } => Record::State { rx_ns, msg },
                RecordV1::Command { rx_ns, msg } => Record::Command { rx_ns, msg },
                RecordV1::Telemetry { rx_ns, msg } => Record::Telemetry { rx_ns, msg },
                RecordV1::Diagnostics { rx_ns, msg: d } => Record::Diagnostics {
                    rx_ns,
                    msg: Diagnostics {
                        timestamp_ns: d.timestamp_ns,
                        battery_v: d.battery_v,
                        stall_bumpers: d.stall_bumpers,
                        flags: d.flags,
                        link_state: d.link_state,
                        _pad: d._pad,
                        packets: d.packets,
                        bad_checksum: d.bad_checksum,
                        bad_length: d.bad_length,
                        garbage_bytes: d.garbage_bytes,
                        link_losses: d.link_losses,
                        stale_commands: d.stale_commands,
                        ..Diagnostics::default()
                    },
                },
            }
        }
    }
}

/// Formats 2 and 3's records, as files written before format 4 hold them (diagnostics without
/// the guard's counters).
pub(crate) mod v3 {
    use serde::Deserialize;
    use shared_types::{Diagnostics, RobotState, Telemetry, VelocityCommand};

    use super::{Header, Record};

    /// Formats 2 and 3's diagnostics.
    #[derive(Deserialize)]
    pub struct DiagnosticsV3 {
        timestamp_ns: u64,
        battery_v: f64,
        stall_bumpers: u32,
        flags: u32,
        link_state: u32,
        _pad: u32,
        packets: u64,
        bad_checksum: u64,
        bad_length: u64,
        garbage_bytes: u64,
        link_losses: u64,
        stale_commands: u64,
        implausible_commands: u64,
        misstamped_commands: u64,
    }

    /// Format 3's record (the variants in the same order).
    #[derive(Deserialize)]
    pub enum RecordV3 {
        Header(Header),
        State { rx_ns: u64, msg: RobotState },
        Command { rx_ns: u64, msg: VelocityCommand },
        Telemetry { rx_ns: u64, msg: Telemetry },
        Diagnostics { rx_ns: u64, msg: DiagnosticsV3 },
    }

    impl From<RecordV3> for Record {
        fn from(r: RecordV3) -> Record {
            match r {
                RecordV3::Header(h) => Record::Header(h),
                RecordV3::State { rx_ns, msg } => Record::State { rx_ns, msg },
                RecordV3::Command { rx_ns, msg } => Record::Command { rx_ns, msg },
                RecordV3::Telemetry { rx_ns, msg } => Record::Telemetry { rx_ns, msg },
                RecordV3::Diagnostics { rx_ns, msg: d } => Record::Diagnostics {
                    rx_ns,
                    msg: Diagnostics {
                        timestamp_ns: d.timestamp_ns,
                        battery_v: d.battery_v,
                        stall_bumpers: d.stall_bumpers,
                        flags: d.flags,
                        link_state: d.link_state,
                        _pad: d._pad,
                        packets: d.packets,
                        bad_checksum: d.bad_checksum,
                        bad_length: d.bad_length,
                        garbage_bytes: d.garbage_bytes,
                        link_losses: d.link_losses,
                        stale_commands: d.stale_commands,
                        implausible_commands: d.implausible_commands,
                        misstamped_commands: d.misstamped_commands,
                        ..Diagnostics::default()
                    },
                },
            }
        }
    }
}
