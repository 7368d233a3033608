//! The Pioneer robot-firmware protocol (ARIA client protocol) spoken to the robot's
//! microcontroller (P2OS / AROS / ARCOS) over RS-232, or over TCP as the Pioneer simulators do.
//! `../shared/reference/aria-protocol.md` is the spec; section numbers below refer to it.
//!
//! The library does no I/O (sans-IO, in the style of quinn-proto): bytes and `now` go in,
//! packets, events and the next deadline come out. It owns the protocol and nothing else: no
//! middleware, no command line, no clock.
//! - [`packet`]: framing, checksum, the streaming decoder that resynchronises on `FA FB`.
//! - [`command`]: the client command table, encodings, the server's lenient argument decoder.
//! - [`sip`]: server packets: standard SIP, SYNC2 identity, CONFIGpac, ENCODERpac, IOpac.
//! - [`units`]: conversion factors by subclass, the 15-bit odometry unwrap.
//! - [`link`]: the client side: the link state machine (sync, open, keep-alive, loss,
//!   reconnect, close) that the bridge drives.
//! - [`server`]: the firmware side (ARCOS-like), for the emulator around a robot model.
//! - [`motion`]: the firmware's motion control (velocity and position modes, the profile),
//!   which the firmware side runs: the spec defines what VEL, HEAD, SETA... do to the wheels.

pub mod command;
pub mod link;
pub mod motion;
pub mod packet;
pub mod server;
pub mod sip;
pub mod units;

/// Pushes onto a queue preallocated at its working size, dropping the oldest entry when full,
/// so the state machines never allocate after setup.
pub(crate) fn push_bounded<T>(q: &mut std::collections::VecDeque<T>, v: T) {
    if q.len() == q.capacity() {
        q.pop_front();
    }
    q.push_back(v);
}
