//! Both names of the Foxglove WebSocket protocol on one port.
//!
//! The `foxglove` crate's server negotiates only `foxglove.sdk.v1` (and `v1.1`); Lichtblick,
//! older Foxglove clients and the ws-protocol libraries ask for `foxglove.websocket.v1`, the
//! same protocol under its former name (Foxglove's stance, quoted in Lichtblick PR #819:
//! "currently this subprotocol is identical to foxglove.websocket.v1"), and got HTTP 400.
//!
//! The relay owns the public port. For each connection it reads the HTTP upgrade request (at
//! most [`MAX_HEAD`] bytes within [`HEAD_TIMEOUT`], else the connection is dropped and counted),
//! and if the client offers only the former name it asks the internal server for
//! `foxglove.sdk.v1` and answers the client with the name it asked for. Then it copies bytes
//! both ways through fixed buffers (nothing is allocated per message). A client that stalls
//! stops only its own copy: the server's per-client queue drops what it cannot take.

use std::io::{self, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// The largest request head taken [bytes].
pub const MAX_HEAD: usize = 8192;
/// How long a client may take to send its request head.
pub const HEAD_TIMEOUT: Duration = Duration::from_secs(5);
/// Connections served at once; more are refused with 503.
pub const MAX_CLIENTS: usize = 16;

const OLD: &str = "foxglove.websocket.v1";
const NEW: &str = "foxglove.sdk.v1";

/// What the relay counted.
#[derive(Debug, Default)]
pub struct RelayCounts {
    /// Connections served under the current name.
    pub sdk: AtomicU64,
    /// Connections served under `foxglove.websocket.v1`.
    pub websocket_v1: AtomicU64,
    /// Connections the server refused (no WebSocket upgrade, no subprotocol it speaks): counted
    /// apart, not among the clients served.
    pub refused: AtomicU64,
    /// Connections dropped: no request head in time, too long, or refused (too many).
    pub dropped: AtomicU64,
    open: AtomicUsize,
}

/// Which subprotocol names a request head offers (`Sec-WebSocket-Protocol`, any case, any
/// number of headers, comma-separated).
pub fn offered(head: &str) -> Vec<&str> {
    head.split("\r\n")
        .filter_map(|l| l.split_once(':'))
        .filter(|(k, _)| k.trim().eq_ignore_ascii_case("sec-websocket-protocol"))
        .flat_map(|(_, v)| v.split(','))
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .collect()
}

/// The request head rewritten to ask for `foxglove.sdk.v1`, when the client offers only the
/// former name; `None` when it goes through unchanged.
pub fn rewrite_request(head: &str) -> Option<String> {
    let names = offered(head);
    if !names.contains(&OLD) || names.iter().any(|n| n.starts_with("foxglove.sdk.")) {
        return None;
    }
    let mut out = String::with_capacity(head.len());
    for line in head.split_inclusive("\r\n") {
        match line.split_once(':') {
            Some((k, _)) if k.trim().eq_ignore_ascii_case("sec-websocket-protocol") => {
                out.push_str(&format!("{}: {NEW}\r\n", k.trim()));
            }
            _ => out.push_str(line),
        }
    }
    Some(out)
}

/// The server's response head with the client's name for the protocol.
pub fn rewrite_response(head: &str) -> String {
    let mut out = String::with_capacity(head.len());
    for line in head.split_inclusive("\r\n") {
        match line.split_once(':') {
            Some((k, v)) if k.trim().eq_ignore_ascii_case("sec-websocket-protocol") && v.trim() == NEW => {
                out.push_str(&format!("{}: {OLD}\r\n", k.trim()));
            }
            _ => out.push_str(line),
        }
    }
    out
}

/// Reads up to the end of an HTTP head (`\r\n\r\n`); returns the head and any bytes after it.
fn read_head(s: &mut TcpStream) -> io::Result<(String, Vec<u8>)> {
    let mut buf = vec![0u8; MAX_HEAD];
    let mut n = 0;
    loop {
        if n == buf.len() {
            return Err(io::Error::new(io::ErrorKind::InvalidData, format!("request head over {MAX_HEAD} bytes")));
        }
        let k = s.read(&mut buf[n..])?;
        if k == 0 {
            return Err(io::Error::new(io::ErrorKind::UnexpectedEof, "closed before the end of its head"));
        }
        n += k;
        if let Some(end) = buf[..n].windows(4).position(|w| w == b"\r\n\r\n") {
            let head = String::from_utf8_lossy(&buf[..end + 4]).into_owned();
            return Ok((head, buf[end + 4..n].to_vec()));
        }
    }
}

fn pipe(mut from: TcpStream, mut to: TcpStream) {
    let mut buf = [0u8; 16 * 1024];
    loop {
        match from.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => {
                if to.write_all(&buf[..n]).is_err() {
                    break;
                }
            }
        }
    }
    let _ = to.shutdown(Shutdown::Write);
    let _ = from.shutdown(Shutdown::Read);
}

fn serve(mut client: TcpStream, upstream: SocketAddr, counts: &RelayCounts) -> io::Result<()> {
    client.set_read_timeout(Some(HEAD_TIMEOUT))?;
    let (head, rest) = read_head(&mut client)?;
    client.set_read_timeout(None)?;
    let rewritten = rewrite_request(&head);
    let old = rewritten.is_some();
    let mut server = TcpStream::connect(upstream)?;
    server.set_nodelay(true)?;
    client.set_nodelay(true)?;
    server.write_all(rewritten.as_deref().unwrap_or(&head).as_bytes())?;
    server.write_all(&rest)?;
    // the server's answer says whether the client is served (101 Switching Protocols); one
    // that closes without a whole answer refused it too
    let Ok((resp, rest)) = read_head(&mut server) else {
        counts.refused.fetch_add(1, Ordering::Relaxed);
        return Ok(());
    };
    let served = resp.split(' ').nth(1) == Some("101");
    let counter = match (served, old) {
        (false, _) => &counts.refused,
        (true, true) => &counts.websocket_v1,
        (true, false) => &counts.sdk,
    };
    counter.fetch_add(1, Ordering::Relaxed);
    client.write_all(if old { rewrite_response(&resp) } else { resp }.as_bytes())?;
    client.write_all(&rest)?;
    let (c2, s2) = (client.try_clone()?, server.try_clone()?);
    let up = std::thread::Builder::new().name("relay-up".into()).spawn(move || pipe(c2, s2))?;
    pipe(server, client);
    let _ = up.join();
    Ok(())
}

/// Accepts on `listener` and relays every connection to `upstream` (the internal server),
/// until the process ends.
pub fn start(listener: TcpListener, upstream: SocketAddr) -> io::Result<Arc<RelayCounts>> {
    let counts = Arc::new(RelayCounts::default());
    let c = counts.clone();
    std::thread::Builder::new().name("relay".into()).spawn(move || {
        for conn in listener.incoming() {
            let Ok(mut client) = conn else { continue };
            if c.open.load(Ordering::Relaxed) >= MAX_CLIENTS {
                c.dropped.fetch_add(1, Ordering::Relaxed);
                let _ = client.write_all(b"HTTP/1.1 503 Service Unavailable\r\nContent-Length: 0\r\n\r\n");
                continue;
            }
            c.open.fetch_add(1, Ordering::Relaxed);
            let c2 = c.clone();
            let spawned = std::thread::Builder::new().name("relay-conn".into()).spawn(move || {
                if let Err(e) = serve(client, upstream, &c2) {
                    c2.dropped.fetch_add(1, Ordering::Relaxed);
                    tracing::debug!(error = %e, "a viewer connection ended early");
                }
                c2.open.fetch_sub(1, Ordering::Relaxed);
            });
            if spawned.is_err() {
                c.open.fetch_sub(1, Ordering::Relaxed);
                c.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    })?;
    Ok(counts)
}

#[cfg(test)]
mod tests {
    use super::*;

    const REQ: &str =
        "GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nsec-websocket-protocol: foxglove.websocket.v1\r\n\r\n";

    #[test]
    fn the_former_name_is_asked_for_as_the_current_one_and_answered_with_its_own() {
        let r = rewrite_request(REQ).unwrap();
        assert!(r.contains("sec-websocket-protocol: foxglove.sdk.v1\r\n") && r.ends_with("\r\n\r\n"), "{r}");
        assert_eq!(offered(&r), vec![NEW]);
        let resp = "HTTP/1.1 101 Switching Protocols\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n";
        assert!(rewrite_response(resp).contains("Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n"));
    }

    #[test]
    fn a_client_that_offers_the_current_name_goes_through_unchanged() {
        let both = REQ.replace("foxglove.websocket.v1", "foxglove.websocket.v1, foxglove.sdk.v1");
        assert_eq!(rewrite_request(&both), None);
        assert_eq!(rewrite_request("GET / HTTP/1.1\r\n\r\n"), None);
        assert_eq!(offered(&both), vec![OLD, NEW]);
    }
}
