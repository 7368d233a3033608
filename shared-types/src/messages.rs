//! Fixed-size, `#[repr(C)]`, `Copy` messages: the wire format between processes.
//!
//! Every message carries a monotonic timestamp and a sequence number; a command also carries the
//! sequence number of the state it answers. Latency monitoring, lock-step and stale-command
//! checks are built on that pair (see DESIGN.md).
//!
//! They are also serde types: the recorder keeps them as postcard records.
//!
//! With the `ipc` feature the messages are iceoryx2 payloads (`ZeroCopySend`, with stable type
//! names so that every process agrees on them).

#[cfg(feature = "ipc")]
use iceoryx2::prelude::ZeroCopySend;

/// The robot's measured state, as odometry reports it.
///
/// The pose is the wheel-axle centre (point B of the paper's Fig. 1), not the point of interest
/// h: the controller owns the distance `a` and computes h itself.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("pioneer::RobotState"))]
pub struct RobotState {
    /// Monotonic time of the measurement [ns].
    pub timestamp_ns: u64,
    /// Sequence number, incremented by one per published state.
    pub seq: u64,
    /// Axle-centre x [m].
    pub x: f64,
    /// Axle-centre y [m].
    pub y: f64,
    /// Heading psi [rad], unwrapped (not reduced to (-pi, pi]).
    pub psi: f64,
    /// Measured linear velocity u [m/s].
    pub u: f64,
    /// Measured angular velocity w (omega) [rad/s].
    pub w: f64,
    /// Odometry epoch: changes whenever the state source restarts or reconnects to a robot whose
    /// odometry was reset, so that the pose jumps to another frame.
    pub epoch: u32,
    /// The collision guard's verdict on the command that acted over the period this state
    /// ends (`GUARD_*` flags in bits 0-7, the clearance ahead in mm in bits 8-31; 0: no
    /// guard). Read it with [`RobotState::guard`].
    pub guard: u32,
    /// Monotonic time at which the robot side's session (the mission) began [ns]: the origin of
    /// trajectory time, so a restarted controller continues the reference where the mission is.
    pub session_start_ns: u64,
}

/// Guard flag: the collision guard is on for this robot.
pub const GUARD_ON: u32 = 1;
/// Guard flag: the command was slowed (the braking distance, the slow zone or an unknown sector).
pub const GUARD_LIMITING: u32 = 1 << 1;
/// Guard flag: the robot is held stopped: an obstacle within the standoff along its motion.
pub const GUARD_STOPPED: u32 = 1 << 2;
/// Guard flag: a bumper is pressed: only motion away from it is allowed.
pub const GUARD_BUMPER: u32 = 1 << 3;
/// Guard flag: a sector the robot moves into is unknown (stale, silent or switched-off sonar):
/// its speed is capped.
pub const GUARD_UNKNOWN: u32 = 1 << 4;

/// The guard's word of a [`RobotState`], decoded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuardStatus {
    /// `GUARD_*` flags.
    pub flags: u32,
    /// Free distance [m] along the motion the command asked for before the footprint comes
    /// within the standoff (capped at 16 km; the sonar's maximum when nothing is seen).
    pub clearance_m: f64,
}

impl GuardStatus {
    /// The word: flags in bits 0-7, the clearance in mm in bits 8-31.
    pub fn encode(&self) -> u32 {
        let mm = (self.clearance_m.max(0.0) * 1000.0).round().min(0xFF_FFFF as f64) as u32;
        (self.flags & 0xFF) | (mm << 8)
    }

    /// Whether the guard changed the command (so the wheels did not do what the controller
    /// asked): slowed, or stopped (by an obstacle or a pressed bumper). A bumper pressed while
    /// the robot turns in place or backs away changes nothing.
    pub fn intervened(&self) -> bool {
        self.flags & (GUARD_LIMITING | GUARD_STOPPED) != 0
    }
}

impl RobotState {
    /// The collision guard's verdict on the period this state ends.
    pub fn guard(&self) -> GuardStatus {
        GuardStatus { flags: self.guard & 0xFF, clearance_m: (self.guard >> 8) as f64 / 1000.0 }
    }
}

/// A range reading as the robot sensed it.
pub const RANGE_ECHO: u32 = 0;
/// No echo within the maximum range (the range reads as the maximum).
pub const RANGE_NO_ECHO: u32 = 1;
/// Not a reading: a range of 0, above the maximum, or a disc the ring does not have (counted;
/// the guard treats the disc's sector as unknown).
pub const RANGE_INVALID: u32 = 2;

/// One disc's reading, in `base_link`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("pioneer::RangeReading"))]
pub struct RangeReading {
    /// Monotonic time it was read [ns] (the robot side's clock, as the state's stamp).
    pub read_ns: u64,
    /// The disc's position [m] and facing [rad] in `base_link`.
    pub x_m: f64,
    /// Left [m].
    pub y_m: f64,
    /// Facing [rad].
    pub th_rad: f64,
    /// The range [m] from the disc along its facing.
    pub range_m: f64,
    /// The disc's index in the ring.
    pub disc: u32,
    /// `RANGE_*`.
    pub status: u32,
}

impl RangeReading {
    /// Disc `disc` of `layout` reading `range_mm` at `read_ns`, as the bus carries it: an echo,
    /// no echo (at or beyond the maximum, kept as the maximum), or invalid (a range of 0, not a
    /// number, a disc the ring does not have).
    pub fn of_disc(layout: &crate::sonar::SonarLayout, disc: u8, range_mm: f64, read_ns: u64) -> RangeReading {
        let d = layout.discs().get(disc as usize).copied().unwrap_or_default();
        let max_mm = layout.max_range_m * 1000.0;
        let known = (disc as usize) < layout.len();
        let status = if !known || !range_mm.is_finite() || range_mm <= 0.0 {
            RANGE_INVALID
        } else if range_mm >= max_mm {
            RANGE_NO_ECHO
        } else {
            RANGE_ECHO
        };
        RangeReading {
            read_ns,
            x_m: d.x_m,
            y_m: d.y_m,
            th_rad: d.th_rad,
            range_m: if range_mm.is_finite() { range_mm.clamp(0.0, max_mm) / 1000.0 } else { 0.0 },
            disc: disc as u32,
            status,
        }
    }
}

/// What the robot sensed over one period (`<robot>/ranges`): the sonar readings taken since the
/// last state, and the bumpers. Published with each state, by plant-sim (from its world) and
/// by the bridge (from the SIP).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("pioneer::Ranges"))]
pub struct Ranges {
    /// Monotonic time of the state they go with [ns].
    pub timestamp_ns: u64,
    /// That state's sequence number.
    pub state_seq: u64,
    /// The ring's maximum range [m] (a reading at it is no echo).
    pub max_range_m: f64,
    /// Readings used in `readings`.
    pub count: u32,
    /// The STALL AND BUMPERS bits (aria-protocol.md 2.6; bumpers in 1-7 rear and 9-15 front).
    pub stall_bumpers: u32,
    /// The readings, oldest first.
    pub readings: [RangeReading; crate::sonar::MAX_DISCS],
}

impl Default for Ranges {
    fn default() -> Self {
        Ranges {
            timestamp_ns: 0,
            state_seq: 0,
            max_range_m: 0.0,
            count: 0,
            stall_bumpers: 0,
            readings: [RangeReading::default(); crate::sonar::MAX_DISCS],
        }
    }
}

impl Ranges {
    /// The readings used.
    pub fn used(&self) -> &[RangeReading] {
        &self.readings[..(self.count as usize).min(crate::sonar::MAX_DISCS)]
    }

    /// Adds a reading; false (and nothing added) when full.
    pub fn push(&mut self, r: RangeReading) -> bool {
        let n = self.count as usize;
        if n >= crate::sonar::MAX_DISCS {
            return false;
        }
        self.readings[n] = r;
        self.count += 1;
        true
    }
}

/// A velocity command for the robot's own velocity loops: the paper's v_ref = [u_ref, w_ref].
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("pioneer::VelocityCommand"))]
pub struct VelocityCommand {
    /// Monotonic time at which the command was computed [ns].
    pub timestamp_ns: u64,
    /// Sequence number of this command.
    pub seq: u64,
    /// Sequence number of the [`RobotState`] this command answers.
    pub state_seq: u64,
    /// Commanded linear velocity u_ref [m/s].
    pub u_ref: f64,
    /// Commanded angular velocity w_ref [rad/s].
    pub w_ref: f64,
}

impl VelocityCommand {
    /// A command that stops the robot.
    pub const fn zero(timestamp_ns: u64, seq: u64, state_seq: u64) -> Self {
        Self { timestamp_ns, seq, state_seq, u_ref: 0.0, w_ref: 0.0 }
    }
}

/// Telemetry flag: the parameter update law is running (t >= adaptation start).
pub const TELEMETRY_ADAPTING: u32 = 1;
/// Telemetry flag: the command was clamped to the controller's velocity limits (or was
/// non-finite and became a stop).
pub const TELEMETRY_SATURATED: u32 = 1 << 1;
/// Telemetry flag: the robust law skipped the update this step (anti-windup or dead zone).
pub const TELEMETRY_FROZEN: u32 = 1 << 2;
/// Telemetry flag: the odometry epoch changed (the robot's frame was reset); see `on_reset`.
pub const TELEMETRY_FRAME_RESET: u32 = 1 << 4;
/// Telemetry flag: the law produced a non-finite command (a non-finite state, or an estimate
/// gone bad); a zero command was sent instead.
pub const TELEMETRY_NONFINITE: u32 = 1 << 3;
/// No mission in force: the command is zero and the robot holds still.
pub const TELEMETRY_IDLE: u32 = 1 << 5;
/// Teleoperation: the command is the operator's (clamped to the limits), no law ran.
pub const TELEMETRY_TELEOP: u32 = 1 << 6;
/// The collision guard changed the command that acted over the last period (slowed, stopped,
/// a bumper): the adaptation was held, the mission in force is blocked.
pub const TELEMETRY_GUARDED: u32 = 1 << 7;

/// An operator's velocities for the controller to pass on (`<robot>/teleop`): from the ROS 2
/// gateway's `cmd_vel` when it runs with `--allow-teleop`. While they keep coming the controller
/// yields to them; the robot side's limits and timeouts still apply.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("pioneer::TeleopCommand"))]
pub struct TeleopCommand {
    /// Monotonic time at which the gateway took it [ns].
    pub timestamp_ns: u64,
    /// Sequence number.
    pub seq: u64,
    /// Linear velocity u [m/s].
    pub u: f64,
    /// Angular velocity w [rad/s].
    pub w: f64,
}

/// What the controller computed for one state: for recording, plotting and monitoring.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("pioneer::Telemetry"))]
pub struct Telemetry {
    /// Monotonic time of the step [ns] (same as the command's).
    pub timestamp_ns: u64,
    /// Sequence number of the state this step answered.
    pub state_seq: u64,
    /// Controller compute time for the step [ns] (0 where not measured, e.g. in-process runs).
    pub compute_ns: u64,
    /// Trajectory time t since tracking started [s].
    pub t: f64,
    /// Desired point h_d = [x_d, y_d] [m].
    pub h_d: [f64; 2],
    /// Point of interest h = [x, y] at distance a ahead of the axle [m].
    pub h: [f64; 2],
    /// Kinematic controller output v_c = [u_c, w_c] (eq. 4) [m/s, rad/s].
    pub v_c: [f64; 2],
    /// Velocity error v~ = v_c - v [m/s, rad/s].
    pub v_tilde: [f64; 2],
    /// Parameter estimate theta^ (theta^_1 .. theta^_6), units as in [`crate::Theta`].
    pub theta_hat: [f64; 6],
    /// Distance error ||h_d - h|| [m].
    pub dist_error: f64,
    /// Bit set of `TELEMETRY_*` flags.
    pub flags: u32,
    /// Explicit padding so the layout has no implicit holes.
    pub _pad: u32,
    /// Steps so far whose command was clamped to a limit (`TELEMETRY_SATURATED`).
    pub saturated_steps: u64,
}

/// Diagnostics flag: motors enabled (SIP FLAGS bit 0).
pub const DIAG_MOTORS_ENABLED: u32 = 1;
/// Diagnostics flag: e-stop pressed.
pub const DIAG_ESTOP: u32 = 1 << 1;
/// Diagnostics flag: a wheel is stalled.
pub const DIAG_STALLED: u32 = 1 << 2;
/// Diagnostics flag: a bumper is pressed.
pub const DIAG_BUMPED: u32 = 1 << 3;
/// Diagnostics flag: the bridge's command watchdog has stopped the robot.
pub const DIAG_WATCHDOG_STOP: u32 = 1 << 4;
/// Diagnostics flag: the last command was implausible: the robot is held stopped until a
/// plausible one comes.
pub const DIAG_COMMAND_FAULT: u32 = 1 << 5;

/// The robot side's health, published by the bridge (and the simulator) every summary interval.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("pioneer::Diagnostics"))]
pub struct Diagnostics {
    /// Monotonic time [ns].
    pub timestamp_ns: u64,
    /// Battery voltage [V].
    pub battery_v: f64,
    /// Raw STALL AND BUMPERS bits of the last SIP.
    pub stall_bumpers: u32,
    /// `DIAG_*` flags.
    pub flags: u32,
    /// Link state: 0 idle, 1 syncing, 2 draining, 3 opening, 4 connected, 5 backoff.
    pub link_state: u32,
    /// Explicit padding.
    pub _pad: u32,
    /// Good packets received.
    pub packets: u64,
    /// Packets dropped for a bad checksum.
    pub bad_checksum: u64,
    /// Headers with an impossible length.
    pub bad_length: u64,
    /// Bytes skipped while resynchronising.
    pub garbage_bytes: u64,
    /// Times the link was lost.
    pub link_losses: u64,
    /// Commands dropped because they answered a stale state.
    pub stale_commands: u64,
    /// Commands beyond the plausibility bound: faults, the robot was stopped.
    pub implausible_commands: u64,
    /// Commands dropped for a timestamp before their state or ahead of the clock.
    pub misstamped_commands: u64,
    /// Commands the collision guard slowed (braking distance, slow zone, unknown sector).
    pub guard_limited: u64,
    /// Commands it stopped (an obstacle within the standoff).
    pub guard_stopped: u64,
    /// Commands a pressed bumper refused.
    pub guard_bumper: u64,
    /// Commands capped towards an unknown sector (stale, silent, invalid or switched-off sonar).
    pub guard_unknown: u64,
    /// Range readings that were not readings (a range of 0, a disc the ring does not have).
    pub invalid_ranges: u64,
}

impl Diagnostics {
    /// With the collision guard's counts.
    pub fn with_guard(self, c: &crate::collision_guard::GuardCounts) -> Self {
        Diagnostics {
            guard_limited: c.limited,
            guard_stopped: c.stopped,
            guard_bumper: c.bumper,
            guard_unknown: c.unknown,
            invalid_ranges: c.invalid_readings,
            ..self
        }
    }
}

/// Bytes a controller snapshot may take.
pub const SNAPSHOT_BYTES: usize = 256 * 1024;

/// The controller's whole state after answering state `state_seq` (`<robot>/snapshot`): its
/// estimates theta^, filters and histories, session and frame, missions, as postcard bytes of
/// `controller::Controller`. Published every few seconds and on request (mission op
/// `SNAPSHOT`); the recorder keeps them, and replay starts from one bit for bit.
#[repr(C)]
#[derive(Clone, Copy)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("pioneer::ControllerSnapshot"))]
pub struct ControllerSnapshot {
    /// Monotonic time it was taken [ns].
    pub timestamp_ns: u64,
    /// The state the controller answered last.
    pub state_seq: u64,
    /// The sequence number of its last command.
    pub command_seq: u64,
    /// Bytes used in `bytes`.
    pub len: u32,
    /// The layout of the bytes (`controller::SNAPSHOT_FORMAT`): a reader of another refuses it.
    pub format: u32,
    /// The postcard bytes.
    pub bytes: [u8; SNAPSHOT_BYTES],
}

impl Default for ControllerSnapshot {
    fn default() -> Self {
        ControllerSnapshot {
            timestamp_ns: 0,
            state_seq: 0,
            command_seq: 0,
            len: 0,
            format: 0,
            bytes: [0; SNAPSHOT_BYTES],
        }
    }
}

impl std::fmt::Debug for ControllerSnapshot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ControllerSnapshot")
            .field("state_seq", &self.state_seq)
            .field("command_seq", &self.command_seq)
            .field("len", &self.len)
            .finish_non_exhaustive()
    }
}

impl ControllerSnapshot {
    /// The used bytes (bounded by the buffer, whatever `len` claims).
    pub fn used(&self) -> &[u8] {
        &self.bytes[..(self.len as usize).min(SNAPSHOT_BYTES)]
    }
}
