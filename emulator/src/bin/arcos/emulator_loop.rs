//! The emulator's loop, a shell around `emulator::firmware::Firmware`: every SIP cycle (absolute
//! deadlines) a SIP; in between, the client's bytes, the firmware's watchdog and servo cycles.

use std::time::Duration;

use aria_protocol::server::ServerEvent;
use emulator::firmware::Firmware;
use plant_sim::state_log::StateLog;
use runtime::clock::{monotonic_ns, Ticker};
use runtime::monitor::Every;
use tracing::{info, warn};

use crate::port::Port;

pub fn run(
    mut fw: Firmware,
    mut port: Port,
    mut log: Option<StateLog>,
    sip_cycle_ns: u64,
    watchdog_ms: u16,
    stop: &runtime::shutdown::Stop,
) -> Result<(), Box<dyn std::error::Error>> {
    let mut ticker = Ticker::new(monotonic_ns(), sip_cycle_ns);
    let mut flush = Every::new(monotonic_ns(), 1_000_000_000);
    let mut buf = [0u8; 512];
    let write_row = |log: &mut Option<StateLog>, r: plant_sim::node::LogRow| -> Result<(), String> {
        log.as_mut().map_or(Ok(()), |l| l.row(r.t, r.seq, &r.state, &r.command, r.mono_ns, r.latency_ns))
    };
    while !stop.requested() {
        ticker.wait();
        let row = fw.handle_sip_tick(monotonic_ns());
        while let Some(p) = fw.poll_transmit() {
            port.write(p.bytes());
        }
        write_row(&mut log, row)?;
        // take commands and run the servo until the next SIP is due
        loop {
            let (now, next_sip) = (monotonic_ns(), ticker.next_deadline_ns());
            if now >= next_sip || stop.requested() {
                break;
            }
            let mut gone = false;
            let wake = next_sip.min(fw.next_servo());
            let n = port.read(&mut buf, Duration::from_nanos(wake.saturating_sub(now)), &mut gone)?;
            if gone {
                fw.handle_client_gone();
            }
            if n > 0 {
                fw.handle_input(monotonic_ns(), &buf[..n]);
                while let Some(p) = fw.poll_transmit() {
                    port.write(p.bytes());
                }
            }
            if let Some(row) = fw.handle_timeout(monotonic_ns(), n > 0 || gone) {
                write_row(&mut log, row)?;
            }
            while let Some(e) = fw.poll_event() {
                match e {
                    ServerEvent::WatchdogHalt => {
                        warn!("firmware watchdog: no packet for {watchdog_ms} ms, robot halted")
                    }
                    ServerEvent::PulseOnlyHalt { after_ms } => warn!("pulse watchdog: no command but PULSE/SYNC0 while moving for {after_ms} ms (a dead client, its keep-alive, or a new client's sync): robot halted; the next SYNC0 starts a new session"),
                    ServerEvent::WatchdogResume => info!("firmware watchdog: commands are back, motion resumes"),
                    ServerEvent::Opened => info!("session open: streaming SIPs"),
                    ServerEvent::Closed => info!("session closed: back to wait mode, robot stopped"),
                    ServerEvent::IgnoredPreSyncClose => info!("ignored a CLOSE before sync"),
                    ServerEvent::EStop => warn!("E_STOP: robot stopping at the top deceleration"),
                    ServerEvent::HostBaud(b) => info!(baud = b, "HOSTBAUD: client switches to {b} baud"),
                }
            }
        }
        if flush.due(monotonic_ns()) {
            log.as_mut().map(|l| l.flush()).transpose()?;
        }
    }
    log.map(|l| l.close()).transpose()?;
    let (handled, ignored) = fw.server().command_counts();
    let d = fw.server().decode_stats();
    info!(handled, ignored, packets = d.packets, bad_checksum = d.bad_checksum, "firmware emulator stopped");
    Ok(())
}
