//! The process runtime shared by `plant-sim run`, `controller run` and the bridge.
//!
//! - [`bus`]: the iceoryx2 services of one robot, named from its id, with their options chosen
//!   in one place, and concrete (non-generic) ports so that iceoryx2's generic code is
//!   instantiated once, here, not in every binary.
//! - [`clock`]: the monotonic clock shared by all processes, and an absolute-deadline ticker that
//!   does not drift and counts missed ticks.
//! - [`monitor`]: latency histograms (p50/p90/p99/p99.9/max) and rate-limited warnings.
//! - [`logging`]: `tracing-subscriber` setup (RUST_LOG filtering; human or JSON lines).
//! - [`loop_watch`]: the watchdog of a process's own loop: a stalled stage is named, and a
//!   loop stuck after a stop request ends the process.
//! - [`shutdown`]: the Ctrl-C / SIGTERM stop flag.
//! - [`summary`]: the live summary line every process logs, in one format.
//! - [`realtime`]: `--rt-priority`, `--cpu`, `--mlock` for each process.
//!
//! Nothing here knows about control laws or models.

pub mod bus;
pub mod cli;
pub mod clock;
pub mod guard_log;
pub mod logging;
pub mod loop_watch;
pub mod monitor;
pub mod realtime;
pub mod shutdown;
pub mod summary;

pub use bus::{Bus, BusError};

/// The tests' view of this process's threads.
#[cfg(test)]
pub(crate) mod test_threads {
    /// How many times the thread named `name` (its `comm`, at most 15 bytes) has slept and been
    /// woken (`voluntary_ctxt_switches`, /proc/self/task/*/status).
    pub fn wakeups(name: &str) -> Option<u64> {
        for t in std::fs::read_dir("/proc/self/task").ok()?.flatten() {
            let comm = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
            if comm.trim_end() == &name[..name.len().min(15)] {
                let status = std::fs::read_to_string(t.path().join("status")).ok()?;
                let line = status.lines().find(|l| l.starts_with("voluntary_ctxt_switches:"))?;
                return line.split_whitespace().nth(1)?.parse().ok();
            }
        }
        None
    }
}
