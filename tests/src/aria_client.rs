//! An ARIA-protocol client for the tests: our protocol library's [`Link`] on a real
//! pseudo-terminal (opened raw, 8N1, as a serial port), driven in real time as a client program
//! drives a robot. It records every SIP with the odometry pose it gives, and the IOpacs.

use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::os::fd::AsRawFd;
use std::os::unix::fs::OpenOptionsExt;
use std::path::Path;
use std::time::{Duration, Instant};

use aria_protocol::command;
use aria_protocol::link::{Link, LinkConfig, LinkEvent};
use aria_protocol::sip::{ConfigPac, IoPac, Sip};
use aria_protocol::units::{Odometry, Units};

/// One SIP as the client saw it.
#[derive(Debug, Clone, Copy)]
pub struct Seen {
    /// Time since the client started [s].
    pub t: f64,
    /// The SIP.
    pub sip: Sip,
    /// The odometry pose (x [m], y [m], psi [rad], unwrapped) after it.
    pub pose: (f64, f64, f64),
}

/// The client.
pub struct AriaClient {
    port: File,
    link: Link,
    t0: Instant,
    odometry: Odometry,
    /// Every SIP received.
    pub sips: Vec<Seen>,
    /// Every IOpac received, with its time [s].
    pub ios: Vec<(f64, IoPac)>,
    /// CONFIG, when answered.
    pub config: Option<ConfigPac>,
    /// Connections made.
    pub connects: usize,
    /// Sync failures.
    pub sync_failures: usize,
}

/// Puts the pty at `port` in raw mode, 8N1, as a serial port is opened.
pub fn raw(port: &File) -> std::io::Result<()> {
    // SAFETY: termios calls on a descriptor we own, with a zeroed struct they fill in.
    unsafe {
        let fd = port.as_raw_fd();
        let mut t: libc::termios = std::mem::zeroed();
        if libc::tcgetattr(fd, &mut t) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        libc::cfmakeraw(&mut t);
        t.c_cflag |= libc::CLOCAL | libc::CREAD;
        libc::cfsetspeed(&mut t, libc::B9600);
        if libc::tcsetattr(fd, libc::TCSANOW, &t) != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

impl AriaClient {
    /// Opens the pty at `path` and starts syncing with `cfg`.
    pub fn open(path: &Path, cfg: LinkConfig) -> Result<AriaClient, String> {
        let port = OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
            .open(path)
            .map_err(|e| format!("open {}: {e}", path.display()))?;
        raw(&port).map_err(|e| format!("termios on {}: {e}", path.display()))?;
        let mut c = AriaClient {
            port,
            link: Link::new(cfg),
            t0: Instant::now(),
            odometry: Odometry::new(Units::for_subclass("p3dx-sh").expect("known")),
            sips: vec![],
            ios: vec![],
            config: None,
            connects: 0,
            sync_failures: 0,
        };
        let now = c.now();
        c.link.start(now);
        Ok(c)
    }

    /// Opens and syncs; fails after `timeout`.
    pub fn connect(path: &Path, cfg: LinkConfig, timeout: Duration) -> Result<AriaClient, String> {
        let mut c = AriaClient::open(path, cfg)?;
        if c.run_until(timeout, |c| c.connects > 0 && !c.sips.is_empty()) {
            Ok(c)
        } else {
            Err(format!("no connection within {timeout:?} ({} sync failures)", c.sync_failures))
        }
    }

    fn now(&self) -> u64 {
        self.t0.elapsed().as_nanos() as u64
    }

    /// Seconds since the client started.
    pub fn t(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }

    /// The link (state, stats, setpoint).
    pub fn link(&mut self) -> &mut Link {
        &mut self.link
    }

    fn flush(&mut self) {
        while let Some(p) = self.link.poll_transmit() {
            // a pty takes a packet whole; a full buffer would mean the emulator is gone
            let _ = self.port.write_all(p.bytes());
        }
    }

    fn pump_once(&mut self, max_wait: Duration) {
        let now = self.now();
        if self.link.poll_timeout().is_some_and(|t| now >= t) {
            self.link.handle_timeout(now);
        }
        while let Some(e) = self.link.poll_event() {
            match e {
                LinkEvent::Connected { units, config, .. } => {
                    self.connects += 1;
                    self.config = config;
                    self.odometry = Odometry::new(units);
                }
                LinkEvent::Sip(sip) => {
                    let pose = self.odometry.update(sip.x, sip.y, sip.th);
                    let t = self.t();
                    self.sips.push(Seen { t, sip, pose });
                }
                LinkEvent::Io(io) => {
                    let t = self.t();
                    self.ios.push((t, io));
                }
                LinkEvent::SyncFailed { .. } => self.sync_failures += 1,
                _ => {}
            }
        }
        self.flush();
        let wait = self
            .link
            .poll_timeout()
            .map_or(max_wait, |t| Duration::from_nanos(t.saturating_sub(self.now())).min(max_wait));
        let mut fds = libc::pollfd { fd: self.port.as_raw_fd(), events: libc::POLLIN, revents: 0 };
        // SAFETY: poll on one descriptor we own.
        let ready = unsafe { libc::poll(&mut fds, 1, wait.as_millis().max(1) as i32) };
        if ready > 0 {
            let mut buf = [0u8; 1024];
            if let Ok(n) = self.port.read(&mut buf) {
                if n > 0 {
                    let now = self.now();
                    self.link.handle_input(now, &buf[..n]);
                }
            }
        }
    }

    /// Runs the client for `d`.
    pub fn run_for(&mut self, d: Duration) {
        let end = Instant::now() + d;
        while Instant::now() < end {
            self.pump_once(end.saturating_duration_since(Instant::now()).min(Duration::from_millis(20)));
        }
    }

    /// Runs until `done` or `timeout`; whether `done` came true.
    pub fn run_until(&mut self, timeout: Duration, mut done: impl FnMut(&AriaClient) -> bool) -> bool {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if done(self) {
                return true;
            }
            self.pump_once(Duration::from_millis(20));
        }
        done(self)
    }

    /// Sends an int command now (HEAD, MOVE, SETA, ...).
    pub fn command(&mut self, id: u8, arg: i32) {
        let now = self.now();
        assert!(self.link.command(now, command::int(id, arg)), "not connected");
        self.flush();
    }

    /// Sends a command without an argument.
    pub fn bare(&mut self, id: u8) {
        let now = self.now();
        assert!(self.link.command(now, command::bare(id)), "not connected");
        self.flush();
    }

    /// The velocity setpoint (VEL mm/s, RVEL deg/s).
    pub fn velocity(&mut self, v: i32, w: i32) {
        let now = self.now();
        self.link.set_velocity(now, v, w);
        self.flush();
    }

    /// The last SIP.
    pub fn last(&self) -> Seen {
        *self.sips.last().expect("a SIP")
    }

    /// Closes the session cleanly.
    pub fn close(mut self) {
        let now = self.now();
        self.link.close(now);
        self.flush();
    }

    /// Drops the port without a word, as a killed client does.
    pub fn die(self) {
        drop(self.port);
    }
}

/// How an ARIA program syncs (issue 18's finding): SYNC0 every 100 ms, up to 51 tries, never a
/// CLOSE (ARIA closes a stale session only on a "stopped" SIP), then SYNC1, SYNC2 and a bare
/// OPEN. Returns the SYNC0 tries it took and the time of the first SIP after OPEN [s since the
/// start], or why it gave up ("Could not connect").
pub fn aria_style_connect(path: &Path) -> Result<(u32, Instant, File), String> {
    use aria_protocol::packet::Decoder;
    let port = OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
        .open(path)
        .map_err(|e| format!("open {}: {e}", path.display()))?;
    raw(&port).map_err(|e| format!("termios: {e}"))?;
    let mut port = port;
    let mut decoder = Decoder::new();
    let t0 = Instant::now();
    // waits up to `d` for a packet with `id` (and an empty payload for the sync echoes)
    let mut wait_for = |port: &mut File, id: &[u8], d: Duration| -> bool {
        let end = Instant::now() + d;
        let mut buf = [0u8; 512];
        while Instant::now() < end {
            let mut fds = libc::pollfd { fd: port.as_raw_fd(), events: libc::POLLIN, revents: 0 };
            // SAFETY: poll on one descriptor we own.
            unsafe { libc::poll(&mut fds, 1, 10) };
            let Ok(n) = port.read(&mut buf) else { continue };
            let mut found = false;
            let now = t0.elapsed().as_nanos() as u64;
            decoder
                .feed_at(now, &buf[..n], |p| found |= id.contains(&p.id()) && (p.id() > 1 || p.payload().is_empty()));
            if found {
                return true;
            }
        }
        false
    };
    for tries in 1..=51u32 {
        let _ = port.write_all(command::bare(0).bytes());
        if !wait_for(&mut port, &[0], Duration::from_millis(100)) {
            continue;
        }
        let _ = port.write_all(command::bare(1).bytes());
        if !wait_for(&mut port, &[1], Duration::from_millis(500)) {
            continue;
        }
        let _ = port.write_all(command::bare(2).bytes());
        if !wait_for(&mut port, &[2], Duration::from_millis(500)) {
            continue;
        }
        let _ = port.write_all(command::bare(1).bytes()); // bare OPEN
        if !wait_for(&mut port, &[0x32, 0x33], Duration::from_millis(1500)) {
            return Err("no SIP after OPEN".into());
        }
        return Ok((tries, Instant::now(), port));
    }
    Err("Could not connect: no SYNC0 echo in 51 tries".into())
}
