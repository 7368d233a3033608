//! The byte pipes the link runs over: TCP (simulators, port 8101), a serial port (the real
//! robot, 8N1 via `serialport`), or a pseudo-terminal path (tests; opened like a serial port).
//! The link state machine does not know which one it has.

use std::io::{self, Read, Write};
use std::net::TcpStream;
use std::os::unix::fs::OpenOptionsExt;
use std::time::Duration;

/// Where the robot is.
#[derive(Debug, Clone)]
pub enum Spec {
    /// host:port.
    Tcp(String),
    /// Device path and baud rate.
    Serial(String, u32),
}

impl std::fmt::Display for Spec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Spec::Tcp(a) => write!(f, "tcp://{a}"),
            Spec::Serial(p, b) => write!(f, "{p} at {b} baud"),
        }
    }
}

/// The baud rates a Pioneer's serial port and ARIA's HOSTBAUD know.
pub const STANDARD_BAUDS: [u32; 8] = [9600, 19200, 38400, 57600, 115200, 230400, 4800, 2400];

/// Parses a `--baud` value: one of [`STANDARD_BAUDS`].
pub fn baud(s: &str) -> Result<u32, String> {
    let b: u32 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if STANDARD_BAUDS.contains(&b) {
        Ok(b)
    } else {
        let mut known = STANDARD_BAUDS;
        known.sort();
        Err(format!("{b} is not a standard rate: use one of {known:?}"))
    }
}

impl Spec {
    /// The link the flags name; checked now unless it is a pty (whose path may appear later,
    /// the emulator starting).
    pub fn from_args(args: &crate::RunArgs) -> Result<Spec, String> {
        let spec = match (&args.tcp, &args.serial, &args.pty) {
            (Some(a), _, _) => Spec::Tcp(a.clone()),
            (_, Some(p), _) | (_, _, Some(p)) => Spec::Serial(p.clone(), args.baud),
            _ => unreachable!("clap requires one of --tcp, --serial, --pty"),
        };
        if args.pty.is_none() {
            spec.check()?;
        }
        Ok(spec)
    }

    /// Refuses a link that can never work, before anything starts: an address that does not
    /// parse or a host that does not resolve, a device path that does not exist or is not a
    /// terminal. A closed port or a silent robot is not refused: the link retries those.
    pub fn check(&self) -> Result<(), String> {
        match self {
            Spec::Tcp(addr) => {
                let (host, port) = addr
                    .rsplit_once(':')
                    .ok_or_else(|| format!("--tcp `{addr}`: expected host:port (e.g. localhost:8101)"))?;
                match port.parse::<u16>() {
                    Ok(p) if p > 0 => {}
                    _ => return Err(format!("--tcp `{addr}`: `{port}` is not a port number (1-65535)")),
                }
                if host.is_empty() {
                    return Err(format!("--tcp `{addr}`: the host is missing"));
                }
                use std::net::ToSocketAddrs;
                match addr.to_socket_addrs().map(|mut a| a.next()) {
                    Ok(Some(_)) => Ok(()),
                    Ok(None) => Err(format!("--tcp `{addr}`: host `{host}` has no address")),
                    Err(e) => Err(format!("--tcp `{addr}`: cannot resolve host `{host}`: {e}")),
                }
            }
            Spec::Serial(path, _) => {
                use std::os::unix::fs::FileTypeExt;
                let meta = std::fs::metadata(path).map_err(|e| format!("--serial `{path}`: {e}"))?;
                if !meta.file_type().is_char_device() {
                    return Err(format!("--serial `{path}`: not a serial device (not a character device)"));
                }
                // a character device that is not a terminal (/dev/null, /dev/zero) can never
                // carry the protocol
                let f = std::fs::OpenOptions::new()
                    .read(true)
                    .write(true)
                    .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
                    .open(path)
                    .map_err(|e| format!("--serial `{path}`: cannot open: {e}"))?;
                use std::os::fd::AsRawFd;
                // SAFETY: isatty on a file descriptor we own.
                if unsafe { libc::isatty(f.as_raw_fd()) } != 1 {
                    return Err(format!("--serial `{path}`: not a serial device (not a terminal)"));
                }
                Ok(())
            }
        }
    }
}

/// An open transport.
pub enum Transport {
    /// A TCP connection.
    Tcp(TcpStream),
    /// A serial port or pty.
    Serial(serialport::TTYPort),
}

impl Transport {
    /// Opens the transport.
    pub fn open(spec: &Spec) -> io::Result<Transport> {
        match spec {
            Spec::Tcp(addr) => {
                let s = TcpStream::connect(addr)?;
                s.set_nodelay(true)?;
                Ok(Transport::Tcp(s))
            }
            Spec::Serial(path, baud) => {
                let port = serialport::new(path, *baud)
                    .data_bits(serialport::DataBits::Eight)
                    .parity(serialport::Parity::None)
                    .stop_bits(serialport::StopBits::One)
                    .flow_control(serialport::FlowControl::None)
                    .timeout(Duration::from_millis(10))
                    .open_native()
                    .map_err(io::Error::other)?;
                Ok(Transport::Serial(port))
            }
        }
    }

    /// Reads what is available within `timeout`: `Ok(0)` when nothing came, an error of kind
    /// `UnexpectedEof` when the peer closed.
    pub fn read_timeout(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        let timeout = timeout.max(Duration::from_micros(100));
        let r = match self {
            Transport::Tcp(s) => {
                s.set_read_timeout(Some(timeout))?;
                s.read(buf)
            }
            Transport::Serial(p) => {
                serialport::SerialPort::set_timeout(p, timeout).map_err(io::Error::other)?;
                p.read(buf)
            }
        };
        match r {
            Ok(0) => Err(io::Error::new(io::ErrorKind::UnexpectedEof, "the robot closed the connection")),
            Ok(n) => Ok(n),
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted
                ) =>
            {
                Ok(0)
            }
            Err(e) => Err(e),
        }
    }

    /// Changes the local baud rate (after HOSTBAUD); a no-op on TCP.
    pub fn set_baud(&mut self, baud: u32) -> io::Result<()> {
        match self {
            Transport::Tcp(_) => Ok(()),
            Transport::Serial(p) => serialport::SerialPort::set_baud_rate(p, baud).map_err(io::Error::other),
        }
    }

    /// Writes a whole packet.
    pub fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        match self {
            Transport::Tcp(s) => s.write_all(bytes),
            Transport::Serial(p) => p.write_all(bytes),
        }
    }
}

/// Reads everything waiting in `t` without waiting (a stall of ours left it there), handing
/// each read to `feed`; the bytes read. A read error leaves the rest to the loop's own read.
pub fn drain(t: &mut Transport, buf: &mut [u8], mut feed: impl FnMut(&[u8])) -> usize {
    let mut total = 0;
    // bounded: a link that streams faster than we read cannot keep us here
    for _ in 0..1024 {
        match t.read_timeout(buf, Duration::from_micros(100)) {
            Ok(n) if n > 0 => {
                feed(&buf[..n]);
                total += n;
            }
            _ => break,
        }
    }
    total
}
