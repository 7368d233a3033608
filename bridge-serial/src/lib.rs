//! The Pioneer robot link: the ARIA client protocol spoken to the robot's microcontroller
//! (P2OS / AROS / ARCOS) over RS-232, or over TCP as the Pioneer simulators do.
//! `../shared/reference/aria-protocol.md` is the spec; section numbers below refer to it.
//!
//! The library does no I/O (sans-IO, in the style of quinn-proto): bytes and `now` go in,
//! packets, events and the next deadline come out.
//! - [`packet`]: framing, checksum, the streaming decoder that resynchronises on `FA FB`.
//! - [`command`]: the client command table, encodings, the server's lenient argument decoder.
//! - [`sip`]: server packets: standard SIP, SYNC2 identity, CONFIGpac, ENCODERpac, IOpac.
//! - [`units`]: conversion factors by subclass, the 15-bit odometry unwrap.
//! - [`link`]: the client link state machine (sync, open, keep-alive, loss, reconnect, close).
//! - [`motion`]: the firmware's motion control: velocity and position modes, the profile.
//! - [`server`]: the firmware side of the protocol, for the emulator around the plant model.
//! - [`watchdog`]: the bridge's command watchdog, stale-command filter and limits.

pub mod command;
pub mod link;
pub mod motion;
pub mod packet;
pub mod server;
pub mod sip;
pub mod units;
pub mod watchdog;

/// Pushes onto a queue preallocated at its working size, dropping the oldest entry when full,
/// so the state machines never allocate after setup.
pub(crate) fn push_bounded<T>(q: &mut std::collections::VecDeque<T>, v: T) {
    if q.len() == q.capacity() {
        q.pop_front();
    }
    q.push_back(v);
}
