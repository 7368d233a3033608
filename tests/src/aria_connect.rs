//! How an ARIA program connects, step by step (`ArRobot::asyncConnectHandler`, as
//! `aria-protocol.md` section 1 describes it), over any byte stream (a pseudo-terminal opened as a
//! serial port, or TCP): flush what is pending, pause 75 ms, then one packet read per sync step
//! with a 1000 ms timeout. An echo of the step's sync advances; a "stopped" SIP (0x32) means a
//! session is still open: CLOSE, drain for two cycles, restart; any other packet restarts at
//! SYNC0 without a drain (so a client that read one packet late stays late); more than 5 silent
//! steps or 10 in all end the attempt ("Failed to connect"). After the SYNC2 identity it sleeps
//! a cycle and sends OPEN, then pulses every cycle and reads the SIPs.

use std::io::{Read, Write};
use std::os::fd::AsRawFd;
use std::time::{Duration, Instant};

use aria_protocol::command::{self, id};
use aria_protocol::packet::{Decoder, Packet};
use aria_protocol::sip::{Sip, SIP_MOVING, SIP_STOPPED};

/// A byte stream to the robot.
pub trait Port: Read + Write + AsRawFd {}
impl<T: Read + Write + AsRawFd> Port for T {}

/// What one connection attempt did.
#[derive(Debug, Clone, Default)]
pub struct Attempt {
    /// Packets sent in the sync steps (SYNC0/1/2).
    pub steps: u32,
    /// Steps answered by nothing within 1000 ms.
    pub silent: u32,
    /// "Stopped" SIPs met while syncing (each a CLOSE and a drain).
    pub closes: u32,
    /// Other packets met instead of the echo (each a restart without a drain).
    pub bad: u32,
    /// Connected: OPEN sent and a SIP came back.
    pub connected: bool,
    /// What each step read: the packet's id, or None for a silent step.
    pub read: Vec<Option<u8>>,
}

/// One SIP after OPEN: seconds since the attempt began, "moving", translational velocity [mm/s].
pub type Seen = (f64, bool, f64);

/// The client on `port`, one packet at a time.
pub struct AriaConnect<P: Port> {
    port: P,
    decoder: Decoder,
    pending: std::collections::VecDeque<Packet>,
    t0: Instant,
}

impl<P: Port> AriaConnect<P> {
    /// A client on `port` (non-blocking or not: it polls).
    pub fn new(port: P) -> Self {
        Self { port, decoder: Decoder::new(), pending: Default::default(), t0: Instant::now() }
    }

    fn send(&mut self, p: &Packet) {
        let _ = self.port.write_all(p.bytes());
    }

    /// The next packet within `d`, or None.
    fn receive(&mut self, d: Duration) -> Option<Packet> {
        let end = Instant::now() + d;
        let mut buf = [0u8; 512];
        while self.pending.is_empty() {
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return None;
            }
            let mut fds = libc::pollfd { fd: self.port.as_raw_fd(), events: libc::POLLIN, revents: 0 };
            // SAFETY: poll on one descriptor we own.
            unsafe { libc::poll(&mut fds, 1, left.as_millis().clamp(1, 50) as i32) };
            if fds.revents & libc::POLLIN == 0 {
                continue;
            }
            let Ok(n) = self.port.read(&mut buf) else { continue };
            if n == 0 {
                return None;
            }
            let now = self.t0.elapsed().as_nanos() as u64;
            let pending = &mut self.pending;
            self.decoder.feed_at(now, &buf[..n], |p| pending.push_back(*p));
        }
        self.pending.pop_front()
    }

    /// Discards what has arrived (`ArDeviceConnection`'s flush when the port opens).
    fn flush(&mut self) {
        let mut buf = [0u8; 512];
        while self.port.read(&mut buf).is_ok_and(|n| n > 0) {}
        self.pending.clear();
        self.decoder = Decoder::new();
    }

    /// Discards what arrives for `d`.
    fn drain(&mut self, d: Duration) {
        let end = Instant::now() + d;
        while Instant::now() < end {
            let _ = self.receive(end.saturating_duration_since(Instant::now()));
        }
        self.pending.clear();
    }

    /// One connection attempt, as `ArRobot::blockingConnect` makes it.
    pub fn attempt(&mut self) -> Attempt {
        let mut a = Attempt::default();
        // ARIA opens the port, flushes its input and pauses before the first SYNC0
        self.flush();
        std::thread::sleep(Duration::from_millis(75));
        let mut step = 0u8;
        self.send(&command::bare(0));
        loop {
            a.steps += 1;
            let p = self.receive(Duration::from_millis(1000));
            a.read.push(p.as_ref().map(|p| p.id()));
            let Some(p) = p else {
                a.silent += 1;
                if a.silent > 5 || a.steps > 10 {
                    return a;
                }
                if a.silent > 3 {
                    // "dislodge" a robot that may be in a session
                    self.send(&command::bare(id::OPEN));
                }
                step = 0;
                self.send(&command::bare(0));
                continue;
            };
            let echo = p.id() == step && p.payload().is_empty();
            if echo && step < 2 {
                step += 1;
                self.send(&command::bare(step));
            } else if step == 2 && p.id() == 2 {
                // the identity: a cycle's pause, then OPEN
                std::thread::sleep(Duration::from_millis(100));
                self.send(&command::bare(id::OPEN));
                a.connected = (0..20).any(|_| self.receive(Duration::from_millis(100)).is_some_and(|p| is_sip(&p)));
                return a;
            } else if p.id() == SIP_STOPPED {
                // "Trying to close an already open connection"
                a.closes += 1;
                self.send(&command::int(id::CLOSE, 1));
                self.drain(Duration::from_millis(200));
                step = 0;
                self.send(&command::bare(0));
            } else {
                a.bad += 1;
                step = 0;
                self.send(&command::bare(0));
            }
            if a.steps > 10 {
                return a;
            }
        }
    }

    /// After a connection, as a program that drives: ENABLE, then VEL `v` [mm/s] every 100 ms
    /// for `d`; returns the SIPs seen.
    pub fn drive(&mut self, v: i32, d: Duration) -> Vec<Seen> {
        self.send(&command::int(id::ENABLE, 1));
        let end = Instant::now() + d;
        let mut seen = vec![];
        while Instant::now() < end {
            self.send(&command::int(id::VEL, v));
            seen.extend(self.listen(Duration::from_millis(100)));
        }
        seen
    }

    /// Ends the session with CLOSE.
    pub fn close(mut self) {
        self.send(&command::bare(id::CLOSE));
    }

    /// After a connection: pulses every 100 ms for `d` and returns the SIPs seen.
    pub fn listen(&mut self, d: Duration) -> Vec<Seen> {
        let end = Instant::now() + d;
        let mut seen = vec![];
        let mut pulse = Instant::now();
        while Instant::now() < end {
            if pulse.elapsed() >= Duration::from_millis(100) {
                self.send(&command::bare(id::PULSE));
                pulse = Instant::now();
            }
            if let Some(p) = self.receive(Duration::from_millis(20)) {
                if let (true, Ok(s)) = (is_sip(&p), Sip::decode(&p)) {
                    let v = (s.l_vel as f64 + s.r_vel as f64) / 2.0;
                    seen.push((self.t0.elapsed().as_secs_f64(), s.moving, v));
                }
            }
        }
        seen
    }

    /// The port, to drop it without a word (a killed client) or to close it.
    pub fn into_port(self) -> P {
        self.port
    }
}

fn is_sip(p: &Packet) -> bool {
    p.id() == SIP_STOPPED || p.id() == SIP_MOVING
}
