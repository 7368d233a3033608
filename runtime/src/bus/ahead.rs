//! Connections brought up to date ahead of the period, so that a tool joining or leaving the
//! robot's bus costs the loop nothing on its critical path (issue 28).
//!
//! iceoryx2 connects a publisher to the subscribers that joined, and lets go of those that
//! left, inside the next `send` (a notifier inside the next `notify`): shared-memory segments
//! opened, mapped, unlinked and unmapped (with `--mlock`, a new mapping is faulted in whole).
//! In the state's send that work lands between the state and its answer: a recorder and a
//! viewer started and stopped every second doubled the loop's p99 (`chaos-bench --bystanders
//! recorder-viewer`). Here the loops do it a little before the period instead
//! ([`ConnectAhead::LEAD_NS`] before the plant's tick, before the controller's next state is
//! due, while the bridge waits for the robot's bytes); a tool that joins in that last stretch
//! is still connected in the send, as before.

use std::time::Duration;

use super::BusError;

/// A port whose connections can be brought up to date (every publisher and notifier).
pub trait Connect {
    /// Connects the peers that joined since the last call, lets go of those that left.
    fn update_connections(&self) -> Result<(), BusError>;
}

/// When a loop brings its ports' connections up to date: a lead before the period's deadline.
#[derive(Debug, Clone)]
pub struct ConnectAhead {
    period_ns: u64,
    /// The last [`Self::arrived`].
    last: Option<u64>,
    /// When [`Self::poll`] connects next.
    at: Option<u64>,
}

impl ConnectAhead {
    /// The longest lead: long enough for a tool's dozen segments (a few hundred microseconds
    /// on this VM), short enough that few joins fall after it.
    pub const LEAD_NS: u64 = 1_000_000;

    /// For a loop of period `period_ns` (at most; a peer may be faster).
    pub fn new(period_ns: u64) -> ConnectAhead {
        ConnectAhead { period_ns, last: None, at: None }
    }

    /// The lead before a period of `period_ns` [ns]: [`Self::LEAD_NS`], at most a quarter of it.
    pub fn lead_ns(period_ns: u64) -> u64 {
        Self::LEAD_NS.min(period_ns / 4)
    }

    /// When a loop on a ticker connects before its tick at `deadline_ns` (the plant: it sleeps
    /// until then, connects, then waits for the tick).
    pub fn lead_before(&self, deadline_ns: u64) -> u64 {
        deadline_ns.saturating_sub(Self::lead_ns(self.period_ns))
    }

    /// A period began at `now_ns` (a loop woken by its peer: the controller, on a state). The
    /// next is due one interval later: the one since the last, if shorter than the period (a
    /// plant run faster than the scenario); [`Self::poll`] connects once, the lead before it.
    pub fn arrived(&mut self, now_ns: u64) {
        let interval = self.last.map_or(self.period_ns, |l| now_ns.saturating_sub(l).min(self.period_ns));
        self.last = Some(now_ns);
        self.at = Some((now_ns + interval).saturating_sub(Self::lead_ns(interval)));
    }

    /// `wait`, cut short to end when the connections are due (a wait from `now_ns`).
    pub fn bound(&self, now_ns: u64, wait: Duration) -> Duration {
        match self.at {
            Some(at) if at > now_ns => wait.min(Duration::from_nanos(at - now_ns)),
            _ => wait,
        }
    }

    /// Connects `ports` if they are due at `now_ns` (once per [`Self::arrived`]); whether it did.
    pub fn poll(&mut self, now_ns: u64, ports: &[&dyn Connect]) -> Result<bool, BusError> {
        match self.at {
            Some(at) if now_ns >= at => {
                self.at = None;
                connect(ports)?;
                Ok(true)
            }
            _ => Ok(false),
        }
    }
}

/// Connects `ports` now.
pub fn connect(ports: &[&dyn Connect]) -> Result<(), BusError> {
    ports.iter().try_for_each(|p| p.update_connections())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;

    struct Counted(Cell<u32>);

    impl Connect for Counted {
        fn update_connections(&self) -> Result<(), BusError> {
            self.0.set(self.0.get() + 1);
            Ok(())
        }
    }

    #[test]
    fn the_lead_is_a_millisecond_or_a_quarter_period() {
        assert_eq!(ConnectAhead::lead_ns(10_000_000), 1_000_000);
        assert_eq!(ConnectAhead::lead_ns(100_000_000), 1_000_000);
        assert_eq!(ConnectAhead::lead_ns(2_000_000), 500_000);
    }

    #[test]
    fn a_period_connects_once_at_the_lead_before_the_next_and_bounds_the_wait_until_then() {
        let p = Counted(Cell::new(0));
        let mut a = ConnectAhead::new(10_000_000);
        let long = Duration::from_millis(100);
        assert_eq!(a.bound(0, long), long, "nothing expected: the wait is the caller's");
        assert!(!a.poll(50, &[&p]).unwrap());
        a.arrived(10_000_000);
        assert_eq!(a.bound(12_000_000, long), Duration::from_millis(7));
        assert!(!a.poll(18_999_999, &[&p]).unwrap());
        assert_eq!(p.0.get(), 0);
        assert!(a.poll(19_000_000, &[&p, &p]).unwrap());
        assert_eq!(p.0.get(), 2, "each port once");
        assert!(!a.poll(19_500_000, &[&p]).unwrap(), "once per period");
        assert_eq!(a.bound(19_500_000, long), long, "done: the wait is the caller's again");
    }

    #[test]
    fn a_peer_faster_than_the_period_is_expected_at_its_own_interval() {
        let p = Counted(Cell::new(0));
        let mut a = ConnectAhead::new(100_000_000);
        a.arrived(0);
        a.arrived(10_000_000);
        // the next at 20 ms (not 110 ms), 1 ms ahead
        assert!(!a.poll(18_999_999, &[&p]).unwrap());
        assert!(a.poll(19_000_000, &[&p]).unwrap());
        // a stall does not stretch the expectation past the period
        a.arrived(500_000_000);
        assert_eq!(a.bound(500_000_000, Duration::from_secs(1)), Duration::from_millis(99));
    }

    #[test]
    fn a_ticker_connects_the_lead_before_its_tick_and_at_once_when_it_passed() {
        let a = ConnectAhead::new(10_000_000);
        assert_eq!(a.lead_before(50_000_000), 49_000_000);
        assert_eq!(a.lead_before(500_000), 0);
    }
}
