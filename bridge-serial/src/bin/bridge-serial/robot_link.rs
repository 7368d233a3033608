//! The bridge's side of the robot link, for its loop: the transport (opened when the link asks,
//! dropped when it is lost), the bytes read into the core and its packets written out.

use std::time::Duration;

use aria_protocol::link::LinkEvent;
use bridge_serial::node::BridgeNode;
use runtime::clock::monotonic_ns;
use runtime::monitor::{Latency, RateLimit};
use tracing::{info, warn};

use crate::transport::{Spec, Transport};

/// The transport and what the loop keeps about it.
pub struct RobotLink {
    spec: Spec,
    transport: Option<Transport>,
    buf: [u8; 512],
    open_warn: RateLimit,
    last_turn: u64,
    /// The robot connected at least once.
    pub connected: bool,
}

impl RobotLink {
    /// No transport yet: the link's first `Reopen` opens it.
    pub fn new(spec: Spec) -> Self {
        Self {
            spec,
            transport: None,
            buf: [0; 512],
            open_warn: RateLimit::new(5_000_000_000),
            last_turn: monotonic_ns(),
            connected: false,
        }
    }

    /// The link's spec.
    pub fn spec(&self) -> &Spec {
        &self.spec
    }

    /// At the top of a turn: back from a stall of our own (SIGSTOP, a VM pause), what waits in
    /// the transport came while we were away; read it before the link judges itself by its
    /// silence.
    pub fn catch_up(&mut self, node: &mut BridgeNode) {
        let now = monotonic_ns();
        if now.saturating_sub(self.last_turn) > 50_000_000 {
            if let Some(t) = self.transport.as_mut() {
                let drained =
                    crate::transport::drain(t, &mut self.buf, |bytes| node.handle_input(monotonic_ns(), bytes));
                if drained > 0 {
                    info!(
                        stall_ms = (now - self.last_turn) as f64 / 1e6,
                        drained, "back from a stall of this process: read the {drained} bytes waiting first"
                    );
                }
            }
        }
        self.last_turn = monotonic_ns();
    }

    /// One of the link's events: open or drop the transport, change its rate, say so.
    pub fn on_event(&mut self, node: &mut BridgeNode, ev: LinkEvent, now: u64) {
        match ev {
            LinkEvent::Reopen => {
                let (spec, open_warn) = (&self.spec, &mut self.open_warn);
                self.transport = Transport::open(spec)
                    .inspect(|_| info!(link = %spec, "transport open; syncing"))
                    .inspect_err(|e| {
                        if let Some(held_back) = open_warn.allow(now) {
                            warn!(link = %spec, held_back, "cannot open the robot link: {e}; retrying");
                        }
                    })
                    .ok();
                if self.transport.is_none() {
                    node.handle_transport_lost(now);
                }
            }
            LinkEvent::Lost { .. } | LinkEvent::SyncFailed { .. } => {
                crate::report::link_down(&ev, &mut self.open_warn, now);
                self.transport = None;
            }
            LinkEvent::SetBaud { baud } => {
                info!(baud, "switching the serial line to {baud} baud (HOSTBAUD)");
                if let Some(Err(e)) = self.transport.as_mut().map(|t| t.set_baud(baud)) {
                    warn!(baud, "cannot change the baud rate: {e}");
                }
            }
            ev => {
                self.connected |= matches!(ev, LinkEvent::Connected { .. });
                crate::report::link_up(&ev)
            }
        }
    }

    /// Writes the core's packets (dropped without a transport); the command's latency to the
    /// wire into `latency`.
    pub fn write(&mut self, node: &mut BridgeNode, latency: &mut Latency) {
        let Some(t) = self.transport.as_mut() else {
            while node.poll_transmit().is_some() {}
            return;
        };
        while let Some(p) = node.poll_transmit() {
            if let Err(e) = t.write_all(p.bytes()) {
                warn!("write to the robot failed: {e}");
                node.handle_transport_lost(monotonic_ns());
                self.transport = None;
                break;
            }
        }
        if let Some(l) = node.written(monotonic_ns()) {
            latency.record_ns(l);
        }
    }

    /// Reads what the robot sends within `until` [ns] into the core (sleeps without a transport).
    pub fn read(&mut self, node: &mut BridgeNode, until: u64) {
        let Some(t) = self.transport.as_mut() else {
            std::thread::sleep(Duration::from_nanos(until.clamp(100_000, 10_000_000)));
            return;
        };
        match t.read_timeout(&mut self.buf, Duration::from_nanos(until.clamp(100_000, 5_000_000))) {
            Ok(n) if n > 0 => node.handle_input(monotonic_ns(), &self.buf[..n]),
            Ok(_) => {}
            Err(e) => {
                warn!("robot link closed: {e}; reconnecting");
                node.handle_transport_lost(monotonic_ns());
                self.transport = None;
            }
        }
    }

    /// The clean close: the core's last packets (zero velocity, motors off, CLOSE) written, and
    /// a cycle for the robot to take them.
    pub fn close(&mut self, node: &mut BridgeNode) {
        node.close(monotonic_ns());
        if let Some(t) = self.transport.as_mut() {
            while let Some(p) = node.poll_transmit() {
                let _ = t.write_all(p.bytes());
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}
