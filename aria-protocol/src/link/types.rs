//! The link's settings, states, events and counters.

use crate::sip::{ConfigPac, Identity, IoPac, Sip};
use crate::units::Units;

const MS: u64 = 1_000_000;

/// Motion limits sent to the firmware at connect.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MotionLimits {
    /// SETV [mm/s].
    pub trans_vel_max: u16,
    /// SETA + [mm/s^2].
    pub trans_accel: u16,
    /// SETA - [mm/s^2].
    pub trans_decel: u16,
    /// SETRV [deg/s].
    pub rot_vel_max: u16,
    /// SETRA + [deg/s^2].
    pub rot_accel: u16,
    /// SETRA - [deg/s^2].
    pub rot_decel: u16,
}

/// Link settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkConfig {
    /// Wait per sync step [ns] (ARIA: 1000 ms).
    pub step_timeout_ns: u64,
    /// Tries per sync step before backing off.
    pub sync_tries: u32,
    /// Wait for the CONFIG reply after OPEN [ns]; it is optional.
    pub config_wait_ns: u64,
    /// PULSE when nothing was sent for this long [ns] (ARIA: 500 ms).
    pub keepalive_ns: u64,
    /// Re-send the motion setpoint at least this often [ns] (ARIA: 500 ms).
    pub setpoint_refresh_ns: u64,
    /// Declare the link lost after this long without any packet [ns].
    pub link_lost_ns: u64,
    /// First reconnection delay [ns]; doubles up to `backoff_max_ns`.
    pub backoff_initial_ns: u64,
    /// Longest reconnection delay [ns].
    pub backoff_max_ns: u64,
    /// Limits sent at connect.
    pub limits: MotionLimits,
    /// Send VEL2 (wheel speeds) instead of VEL + RVEL.
    pub use_vel2: bool,
    /// Units when the subclass is unknown.
    pub fallback_units: Units,
    /// The serial line's current baud rate (None for TCP): with CONFIG.AUTOBAUD = 2 and a rate
    /// below `switch_to_baud`, the link asks the robot to switch (HOSTBAUD) as ARIA does.
    pub serial_baud: Option<u32>,
    /// The rate to switch to (38400 in every P3 .p file).
    pub switch_to_baud: u32,
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            step_timeout_ns: 1000 * MS,
            sync_tries: 3,
            config_wait_ns: 1000 * MS,
            keepalive_ns: 500 * MS,
            setpoint_refresh_ns: 500 * MS,
            link_lost_ns: 1000 * MS,
            backoff_initial_ns: 250 * MS,
            backoff_max_ns: 4000 * MS,
            limits: MotionLimits {
                trans_vel_max: 750,
                trans_accel: 300,
                trans_decel: 300,
                rot_vel_max: 100,
                rot_accel: 100,
                rot_decel: 100,
            },
            use_vel2: false,
            fallback_units: Units::for_subclass("p3dx-sh").expect("known model"),
            serial_baud: None,
            switch_to_baud: 38400,
        }
    }
}

/// Where the link is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkState {
    /// Not started, or closed.
    Idle,
    /// Waiting for the answer to sync step `step` (0, 1, 2).
    Syncing {
        /// The step.
        step: u8,
        /// Tries of this step so far.
        tries: u32,
        /// When the current try times out.
        deadline: u64,
    },
    /// A SIP arrived during sync: CLOSE was sent; ignoring input until `until`.
    Draining {
        /// End of the drain.
        until: u64,
    },
    /// OPEN and CONFIG sent; waiting for CONFIGpac until `deadline`.
    AwaitConfig {
        /// When to carry on without it.
        deadline: u64,
    },
    /// HOSTBAUD sent: waiting up to 900 ms for any packet at the new rate, else reverting.
    SwitchingBaud {
        /// The rate we came from.
        from: u32,
        /// When to give up and revert.
        deadline: u64,
    },
    /// SIPs are streaming.
    Connected,
    /// Waiting to reconnect.
    Backoff {
        /// When to try again.
        until: u64,
    },
}

impl LinkState {
    /// A short name for logs and diagnostics.
    pub fn name(&self) -> &'static str {
        match self {
            LinkState::Idle => "idle",
            LinkState::Syncing { .. } => "syncing",
            LinkState::Draining { .. } => "draining",
            LinkState::AwaitConfig { .. } => "opening",
            LinkState::SwitchingBaud { .. } => "switching baud",
            LinkState::Connected => "connected",
            LinkState::Backoff { .. } => "backoff",
        }
    }
}

/// What happened on the link.
// Events live in a preallocated queue; boxing the large variant would allocate per connect.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LinkEvent {
    /// The driver must (re)open the transport now; sync starts right after.
    Reopen,
    /// Connected: the robot's identity, the units chosen from its subclass (and whether the
    /// subclass was known), and its CONFIG if it answered in time.
    Connected {
        /// SYNC2 reply.
        identity: Identity,
        /// Conversion factors.
        units: Units,
        /// False: the subclass is unknown and the fallback units are used.
        units_known: bool,
        /// CONFIGpac, if received.
        config: Option<ConfigPac>,
    },
    /// A standard SIP.
    Sip(Sip),
    /// An IOpac (the answer to IOREQUEST).
    Io(IoPac),
    /// No packet for `silent_ns`: link lost; reconnecting after the backoff.
    Lost {
        /// Time since the last packet [ns].
        silent_ns: u64,
        /// The transport closed (EOF or an error), rather than the robot falling silent.
        closed: bool,
    },
    /// Sync failed after all tries; reconnecting after the backoff.
    SyncFailed {
        /// The step that got no answer.
        step: u8,
    },
    /// The robot was still open from an earlier session: CLOSE sent, resyncing.
    WasOpen,
    /// The driver must set the serial line to this baud rate now (after HOSTBAUD went out at
    /// the old rate, or to revert when the robot stayed silent at the new one).
    SetBaud {
        /// The rate.
        baud: u32,
    },
}

/// HOSTBAUD's code for a rate (0=9600 ... 4=115200).
pub fn hostbaud_code(baud: u32) -> Option<i32> {
    [9600, 19200, 38400, 57600, 115200].iter().position(|&b| b == baud).map(|c| c as i32)
}

/// Counters beyond the decoder's.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Connections made.
    pub connects: u64,
    /// Links lost.
    pub losses: u64,
    /// Sync attempts that failed.
    pub sync_failures: u64,
    /// SIPs that did not decode (truncated).
    pub bad_sips: u64,
    /// Packets sent.
    pub sent: u64,
}
