//! The byte pipes the link runs over: TCP (simulators, port 8101), a serial port (the real
//! robot, 8N1 via `serialport`), or a pseudo-terminal path (tests; opened like a serial port).
//! The link state machine does not know which one it has.

use std::io::{self, Read, Write};
use std::net::TcpStream;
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
