//! The emulator's port: a pseudo-terminal (a serial line for the client) or a TCP listener
//! with one client at a time.

use std::io::{self, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::time::Duration;

use tracing::info;

use crate::pty::Pty;

/// Where the client is.
pub enum Port {
    Pty(Pty),
    Tcp { listener: TcpListener, client: Option<TcpStream> },
}

impl Port {
    /// Bytes from the client within `timeout`; `Err` only for fatal errors. A TCP client that
    /// leaves is reported through `gone`.
    pub fn read(&mut self, buf: &mut [u8], timeout: Duration, gone: &mut bool) -> io::Result<usize> {
        match self {
            Port::Pty(p) => p.read_timeout(buf, timeout),
            Port::Tcp { listener, client } => {
                if client.is_none() {
                    match listener.accept() {
                        Ok((s, peer)) => {
                            s.set_nodelay(true)?;
                            info!(%peer, "client connected");
                            *client = Some(s);
                        }
                        Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                            std::thread::sleep(timeout.min(Duration::from_millis(10)));
                            return Ok(0);
                        }
                        Err(e) => return Err(e),
                    }
                }
                let s = client.as_mut().expect("just set");
                s.set_read_timeout(Some(timeout.max(Duration::from_micros(100))))?;
                match s.read(buf) {
                    Ok(0) => {
                        *client = None;
                        *gone = true;
                        Ok(0)
                    }
                    Ok(n) => Ok(n),
                    Err(e) if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut) => Ok(0),
                    Err(_) => {
                        *client = None;
                        *gone = true;
                        Ok(0)
                    }
                }
            }
        }
    }

    pub fn write(&mut self, bytes: &[u8]) {
        match self {
            Port::Pty(p) => {
                p.write(bytes);
            }
            Port::Tcp { client, .. } => {
                if let Some(s) = client {
                    if s.write_all(bytes).is_err() {
                        *client = None;
                    }
                }
            }
        }
    }
}
