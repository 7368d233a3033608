//! What the core tells its shell about the run: whether it is time to bring the robot to rest,
//! and the diagnostics the simulated robot reports as the real one's bridge does.

use shared_types::messages::{DIAG_COMMAND_FAULT, DIAG_MOTORS_ENABLED};
use shared_types::Diagnostics;

use super::RealTimePlant;

/// Why the robot is being brought to rest.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopCause {
    /// The shell was asked to stop (a signal).
    Requested,
    /// The run's duration was reached (simulated time when time-scaled).
    Duration,
}

impl RealTimePlant {
    /// Starts bringing the robot to rest, once, when the shell was `asked` to stop or the run
    /// reached `end` [ns]: in simulated time when time-scaled, else on the monotonic clock at
    /// `now`. Returns why, the first time.
    pub fn stop_when_due(&mut self, now: u64, asked: bool, end: Option<u64>) -> Option<StopCause> {
        if self.stopping() {
            return None;
        }
        let clock = if self.scaled() { self.simulated_ns() } else { now };
        let cause = if asked {
            StopCause::Requested
        } else if end.is_some_and(|e| clock >= e) {
            StopCause::Duration
        } else {
            return None;
        };
        self.request_stop(now);
        Some(cause)
    }

    /// The diagnostics at `now`: the command faults and the collision guard's counts.
    pub fn diagnostics(&self, now: u64) -> Diagnostics {
        let t = self.totals();
        let fault = if self.fault() { DIAG_COMMAND_FAULT } else { 0 };
        Diagnostics {
            timestamp_ns: now,
            flags: DIAG_MOTORS_ENABLED | fault,
            link_state: 4,
            stale_commands: t.dropped,
            implausible_commands: t.implausible,
            misstamped_commands: t.misstamped,
            ..Diagnostics::default()
        }
        .with_guard(&self.guard().counts())
    }
}
