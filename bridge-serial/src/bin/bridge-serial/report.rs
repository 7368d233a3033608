//! What the bridge says about its link: one place for the log lines of the link's outputs.

use aria_protocol::link::LinkEvent;
use bridge_serial::node::Taken;
use bridge_serial::watchdog::Verdict;
use runtime::monitor::RateLimit;
use shared_types::Shown;
use tracing::{debug, info, warn};

/// The link went down (lost, or sync failed); repeated sync failures are rate-limited.
pub fn link_down(ev: &LinkEvent, open_warn: &mut RateLimit, now: u64) {
    match *ev {
        LinkEvent::Lost { silent_ns, closed } => {
            let ago_ms = silent_ns as f64 / 1e6;
            if closed {
                debug!(last_packet_ms_ago = ago_ms, "robot link closed (last packet {ago_ms:.0} ms ago)");
            } else {
                warn!(silent_ms = ago_ms, "robot link lost: no packet for {ago_ms:.0} ms; reconnecting");
            }
        }
        LinkEvent::SyncFailed { step } => {
            if let Some(held_back) = open_warn.allow(now) {
                warn!(step, held_back, "no answer to SYNC{step}; retrying with backoff");
            }
        }
        _ => {}
    }
}

/// The link came up, or the robot was found still open.
pub fn link_up(ev: &LinkEvent) {
    match ev {
        LinkEvent::Connected { identity, units, units_known, config } => {
            if !units_known {
                warn!(
                    subclass = identity.subclass.as_str(),
                    fallback = units.subclass,
                    "unknown robot subclass: using fallback units"
                );
            }
            info!(
                name = identity.name.as_str(),
                class = identity.class.as_str(),
                subclass = identity.subclass.as_str(),
                dist_conv = units.dist_conv,
                watchdog_ms = config.map(|c| c.watchdog_ms),
                sip_cycle_ms = config.map(|c| c.sip_cycle_ms),
                "robot connected"
            );
        }
        LinkEvent::WasOpen => info!("the robot was still open from an earlier session: closing and resyncing"),
        _ => {}
    }
}

/// The command stream went silent past its timeout: the robot is being stopped.
pub fn command_timeout(silent_ns: u64, timeout_ms: f64) {
    let silent_ms = silent_ns as f64 / 1e6;
    warn!(
        silent_ms,
        timeout_ms, "no fresh command for {silent_ms:.0} ms (timeout {timeout_ms} ms): stopping the robot"
    );
}

/// A command that was not simply taken (rate-limited).
pub fn command(taken: &Taken, warn_limit: &mut RateLimit, now: u64) {
    let Some(held_back) = (!matches!(taken, Taken::Guard(Verdict::Send(..)))).then(|| warn_limit.allow(now)).flatten()
    else {
        return;
    };
    match *taken {
        Taken::Guard(Verdict::Stale { answers, current }) => {
            warn!(
                answers,
                current, held_back, "dropped a command answering state {answers}: state {current} is current"
            )
        }
        Taken::Implausible { u, w } => {
            let (u, w) = (u.shown(), w.shown());
            warn!(u, w, held_back, "an implausible command (u = {u} m/s, w = {w} rad/s, beyond the plausibility bound): a fault, stopping the robot along its limits until a plausible one comes")
        }
        Taken::Misstamped { stamp_ns } => {
            warn!(stamp_ns, now, held_back, "dropped a command stamped {stamp_ns} ns: before the state it answers or ahead of this clock by more than a period")
        }
        Taken::Guard(Verdict::Send(..)) => {}
    }
}

/// The summary line of an interval: the link, the SIP-to-command latency, the decoder's and the
/// link's counters.
pub fn summary(
    line: &mut runtime::summary::Summary,
    link: &str,
    latency: &runtime::monitor::Latency,
    diag: &shared_types::Diagnostics,
    sips: u64,
) {
    line.text("link", "link", link).latency("SIP->command", "sip_to_command", latency);
    line.counts(&[("SIPs", sips)]);
    line.counts(&[
        ("packets", diag.packets),
        ("bad checksum", diag.bad_checksum),
        ("bad length", diag.bad_length),
        ("garbage", diag.garbage_bytes),
    ]);
    line.counts(&[("losses", diag.link_losses), ("stale commands", diag.stale_commands)]);
    line.counts(&[("implausible", diag.implausible_commands), ("misstamped", diag.misstamped_commands)]).emit();
}
