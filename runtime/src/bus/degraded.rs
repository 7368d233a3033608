//! Ports that cannot connect: counted, and named once, never dumped.
//!
//! iceoryx2 connects a port to a new peer when the service's list of peers changes (a publisher
//! when it sends or updates its connections, a subscriber when it receives). A peer whose
//! segments this process may not map (a tool run by another user, whose files are its own) looks
//! to iceoryx2 like one still setting up, and it waits for it up to the creation timeout: 1 s by
//! default, the 1-3 s stalls of a loop that a root `mission status` caused. Two things bound it:
//!
//! - the creation timeout is [`PORT_SETUP_TIMEOUT`] (`root.rs`), so a peer that cannot be
//!   mapped costs a loop at most that much, once per change of the peer list (iceoryx2 retries
//!   a failed connection only when the list changes again), well inside a period; the services
//!   themselves are opened with retries of their own (`Bus::pubsub_for`, 1 s);
//! - every port here has a degradation handler ([`handler`]): the failure is counted
//!   ([`failed_connections`]) and the first one with each peer port is named in one line with
//!   the users (and, where their details can be read, the pid and executable) of the other
//!   processes on the robot's bus; iceoryx2's own warning, a dump of its internal structures, is
//!   not printed.

use std::collections::HashSet;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Duration;

use iceoryx2::port::{DegradationAction, DegradationCause, DegradationInfo};
use tracing::warn;

/// How long iceoryx2 waits for a peer's segment to become usable (its creation timeout).
pub const PORT_SETUP_TIMEOUT: Duration = Duration::from_millis(10);

static FAILED: AtomicU64 = AtomicU64::new(0);
static NAMED: Mutex<Option<HashSet<u128>>> = Mutex::new(None);

/// Connections that could not be established since the process started.
pub fn failed_connections() -> u64 {
    FAILED.load(Ordering::Relaxed)
}

/// The degradation handler of a port of `service` on `robot`'s bus: counts the failure, names
/// the first one with each peer port, and carries on without that peer.
pub fn handler(
    robot: &str,
    service: &str,
) -> impl Fn(DegradationCause, &DegradationInfo) -> DegradationAction + Send + 'static {
    let (robot, service) = (robot.to_string(), service.to_string());
    move |cause, info| {
        let n = FAILED.fetch_add(1, Ordering::Relaxed) + 1;
        let peers = [info.sender_port_id, info.receiver_port_id];
        let first = NAMED.lock().is_ok_and(|mut named| {
            let named = named.get_or_insert_with(HashSet::new);
            peers.iter().any(|p| named.insert(*p)) && named.len() <= 1024
        });
        if first {
            let why = match cause {
                DegradationCause::FailedToEstablishConnection => "could not be connected",
                DegradationCause::ConnectionCorrupted => "has a corrupted connection",
            };
            warn!(
                service = service.as_str(),
                failed = n,
                "a port of {service} {why} to a peer (ports {} -> {}) within {} ms: the peer goes without it; \
                 processes of other users on this bus: {}. Run the tools as the robot's user or a member of its \
                 group, against the same PIONEER_IOX2_ROOT",
                info.sender_port_id,
                info.receiver_port_id,
                PORT_SETUP_TIMEOUT.as_millis(),
                strangers(&robot)
            );
        }
        DegradationAction::Ignore
    }
}

/// The other users' nodes in the robot's node directory: "uid 0 (root) pid 4242 `mission`", or
/// "none" (the peer was of this user, or has gone).
fn strangers(robot: &str) -> String {
    use std::os::unix::fs::MetadataExt;
    // SAFETY: geteuid has no preconditions.
    let me = unsafe { libc::geteuid() };
    let dir = super::root::root_dir().join("nodes").join(robot);
    let mut found = vec![];
    for entry in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
        let Ok(m) = entry.metadata() else { continue };
        if !m.is_dir() || m.uid() == me {
            continue;
        }
        let details = std::fs::read_to_string(entry.path().join("iox2_node.details")).unwrap_or_default();
        let field = |k: &str| {
            details
                .lines()
                .find_map(|l| l.strip_prefix(k)?.trim_start().strip_prefix('=').map(|v| v.trim().trim_matches('"')))
        };
        let mut who = format!("uid {} ({})", m.uid(), user_name(m.uid()));
        if let (Some(pid), Some(exe)) = (field("process"), field("executable")) {
            who += &format!(" pid {pid} `{exe}`");
        }
        found.push(who);
    }
    if found.is_empty() {
        "none".into()
    } else {
        found.join(", ")
    }
}

/// The login name of `uid`, or "?".
pub(super) fn user_name(uid: u32) -> String {
    let mut pwd: libc::passwd = unsafe { std::mem::zeroed() };
    let mut buf = [0 as libc::c_char; 1024];
    let mut out = std::ptr::null_mut();
    // SAFETY: getpwuid_r writes into our passwd and buffer, and sets `out` to &pwd on success.
    let r = unsafe { libc::getpwuid_r(uid, &mut pwd, buf.as_mut_ptr(), buf.len(), &mut out) };
    if r != 0 || out.is_null() {
        return "?".into();
    }
    // SAFETY: on success pw_name points at a NUL-terminated string in `buf`.
    unsafe { std::ffi::CStr::from_ptr(pwd.pw_name) }.to_string_lossy().into_owned()
}
