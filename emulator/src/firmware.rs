//! The emulator's core: the firmware side of the ARIA protocol (`aria_protocol::server`)
//! driving a robot body (`body.rs`) and its sonar ring, on the firmware's clocks.
//!
//! Every 5 ms (the firmware's servo cycle) and the moment a command arrives, the firmware's
//! motion control turns the commands into wheel velocities, and the body follows them; every
//! SIP cycle a SIP reports the true axle-centre pose with the sonar readings fired since the
//! last. Sans-IO: the shell (`src/bin/arcos`) owns the port and the clock and passes `now` in;
//! the log rows come back as values: one at every SIP and one at every change of the
//! firmware's commanded velocity (what it aims for before the profile).

use aria_protocol::packet::Packet;
use aria_protocol::server::{Sensors, Server, ServerEvent};
use plant_sim::node::LogRow;
use shared_types::VelocityCommand;

use crate::body::Body;

/// The firmware's servo cycle [ns].
pub const SERVO_NS: u64 = 5_000_000;

/// The firmware around the body.
pub struct Firmware {
    server: Server,
    body: Body,
    start_ns: u64,
    next_servo: u64,
    sip_seq: u64,
    /// The commanded velocity last logged.
    logged: (f64, f64),
}

impl Firmware {
    /// `server` driving `body` (its world's sonar), from `start_ns`.
    pub fn new(server: Server, body: Body, start_ns: u64) -> Self {
        Self { server, body, start_ns, next_servo: start_ns, sip_seq: 0, logged: (f64::NAN, f64::NAN) }
    }

    /// The firmware side.
    pub fn server(&self) -> &Server {
        &self.server
    }

    /// The body.
    pub fn body(&self) -> &Body {
        &self.body
    }

    /// When the next servo cycle is due [ns].
    pub fn next_servo(&self) -> u64 {
        self.next_servo
    }

    fn row(&self, at: u64, commanded: (f64, f64)) -> LogRow {
        LogRow {
            t: at.saturating_sub(self.start_ns) as f64 * 1e-9,
            seq: self.sip_seq,
            state: *self.body.state(),
            command: VelocityCommand { u_ref: commanded.0, w_ref: commanded.1, ..Default::default() },
            mono_ns: at,
            // the firmware answers no states: the bridge measures its latency
            latency_ns: None,
        }
    }

    /// The servo cycle at `at`: the body up to now, then the new wheel command and the sonar.
    fn servo(&mut self, at: u64) {
        if self.body.advance(at) {
            self.server.wheels_stalled();
        }
        let s = *self.body.state();
        let pose = (s[0], s[1], s[2]);
        let (u, w) = self.server.servo(at, pose, (s[3], s[4]));
        self.body.drive(u, w);
        let server = &self.server;
        self.body.world_mut().fire_due(at, pose, |d| server.sonar_enabled(d));
    }

    /// The SIP cycle at `at`: the servo, then the SIP (while open) with the sensors. The row
    /// for the log.
    pub fn handle_sip_tick(&mut self, at: u64) -> LogRow {
        self.servo(at);
        let s = *self.body.state();
        if self.server.is_open() {
            self.sip_seq += 1;
        }
        let (fired, n) = self.body.world_mut().take_readings();
        let mut readings = [(0u8, 0u16); shared_types::sonar::MAX_DISCS];
        for (r, f) in readings.iter_mut().zip(&fired[..n]) {
            *r = (f.0, f.1);
        }
        let sensors = Sensors { sonars: &readings[..n], stall_bumpers: self.body.world_mut().take_stall_bumpers() };
        self.server.sip_with((s[0], s[1], s[2]), (s[3], s[4]), &sensors);
        self.row(at, self.server.commanded())
    }

    /// Bytes from the client at `now`.
    pub fn handle_input(&mut self, now: u64, bytes: &[u8]) {
        self.server.handle_input(now, bytes);
    }

    /// The client went away (TCP closed).
    pub fn handle_client_gone(&mut self) {
        self.server.handle_client_gone();
    }

    /// At `at`, after any input (`input`: some arrived or the client left): the firmware
    /// watchdog, and the servo when due or when a command arrived (a command acts the moment
    /// it arrives, as the firmware's does). A row for the log when the commanded velocity
    /// changed.
    pub fn handle_timeout(&mut self, at: u64, input: bool) -> Option<LogRow> {
        self.server.handle_timeout(at);
        if input || at >= self.next_servo {
            self.servo(at);
            if at >= self.next_servo {
                self.next_servo =
                    if at - self.next_servo > SERVO_NS { at + SERVO_NS } else { self.next_servo + SERVO_NS };
            }
        }
        let commanded = self.server.commanded();
        (commanded != self.logged).then(|| {
            self.logged = commanded;
            self.row(at, commanded)
        })
    }

    /// The next packet for the client.
    pub fn poll_transmit(&mut self) -> Option<Packet> {
        self.server.poll_transmit()
    }

    /// The next event for the log.
    pub fn poll_event(&mut self) -> Option<ServerEvent> {
        self.server.poll_event()
    }
}
