//! Time for the processes: CLOCK_MONOTONIC in nanoseconds (the same clock in every process, so
//! a state's timestamp can be compared with the time a command arrives elsewhere), and a ticker
//! on absolute deadlines.
//!
//! iceoryx2-notes.md: relative sleeps and epoll-based intervals lose ticks at 1 kHz; an absolute
//! `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)` holds the rate and lets us count misses.

/// Now on CLOCK_MONOTONIC [ns].
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes into the timespec we own; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` (returns at once if it has passed).
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: plain syscall with a valid timespec and a null remainder (absolute mode).
        let r = unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
        if r != libc::EINTR {
            return;
        }
    }
}

/// One tick of a [`Ticker`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Index of this tick on the deadline grid (0 at start; skips over missed ones).
    pub index: u64,
    /// The deadline of this tick [ns].
    pub deadline_ns: u64,
    /// How late the wake-up was against the deadline [ns].
    pub lateness_ns: u64,
    /// Deadlines that passed entirely while we were late (0 normally). A [`Ticker::elastic`]
    /// ticker counts them too, but does not skip them: its grid moved back instead.
    pub missed: u64,
}

/// Absolute deadlines `start + k period`: no drift, whatever each cycle costs.
#[derive(Debug, Clone)]
pub struct Ticker {
    start_ns: u64,
    period_ns: u64,
    next: u64,
    elastic: bool,
}

impl Ticker {
    /// A ticker whose tick 0 is `start_ns`.
    pub fn new(start_ns: u64, period_ns: u64) -> Self {
        assert!(period_ns > 0, "period must be positive");
        Self { start_ns, period_ns, next: 0, elastic: false }
    }

    /// A ticker that never skips a tick: after a stall the grid moves back by the periods that
    /// passed, so that every tick is one period of its own (a time-scaled simulation, whose
    /// time is the tick count, pauses instead of jumping).
    pub fn elastic(mut self) -> Self {
        self.elastic = true;
        self
    }

    /// The period [ns].
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Deadline of the next tick [ns].
    pub fn next_deadline_ns(&self) -> u64 {
        self.start_ns + self.next * self.period_ns
    }

    /// Sleeps until the next deadline and returns it. When we are more than a period late, the
    /// deadlines that passed are counted as missed and skipped: the grid never shifts (unless
    /// [`Ticker::elastic`]).
    pub fn wait(&mut self) -> Tick {
        sleep_until_ns(self.next_deadline_ns());
        self.tick_at(monotonic_ns())
    }

    /// The tick for a wake-up at `now_ns` (the arithmetic of [`Ticker::wait`], testable).
    pub fn tick_at(&mut self, now_ns: u64) -> Tick {
        let due = self.next;
        let elapsed = now_ns.saturating_sub(self.start_ns);
        let mut current = (elapsed / self.period_ns).max(due);
        let missed = current - due;
        if self.elastic && missed > 0 {
            self.start_ns += missed * self.period_ns;
            current = due;
        }
        let deadline_ns = self.start_ns + current * self.period_ns;
        self.next = current + 1;
        Tick { index: current, deadline_ns, lateness_ns: now_ns.saturating_sub(deadline_ns), missed }
    }
}

/// The first time at or after `now_ns` that falls `phase_ns` into a period of `period_ns` (as
/// counted from CLOCK_MONOTONIC's zero).
pub fn next_phase_ns(now_ns: u64, period_ns: u64, phase_ns: u64) -> u64 {
    let period = period_ns.max(1);
    let base = now_ns - now_ns % period + phase_ns % period;
    if base >= now_ns {
        base
    } else {
        base + period
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn on_time_ticks_miss_nothing_and_stay_on_the_grid() {
        let mut t = Ticker::new(1_000, 100);
        assert_eq!(t.tick_at(1_000), Tick { index: 0, deadline_ns: 1_000, lateness_ns: 0, missed: 0 });
        assert_eq!(t.tick_at(1_105), Tick { index: 1, deadline_ns: 1_100, lateness_ns: 5, missed: 0 });
        assert_eq!(t.next_deadline_ns(), 1_200);
    }

    #[test]
    fn a_phase_is_the_next_instant_at_that_offset_into_the_period() {
        assert_eq!(next_phase_ns(1_050, 100, 20), 1_120);
        assert_eq!(next_phase_ns(1_020, 100, 20), 1_020);
        assert_eq!(next_phase_ns(1_000, 100, 0), 1_000);
        assert_eq!(next_phase_ns(1_099, 100, 99), 1_099);
        assert_eq!(next_phase_ns(1_001, 100, 250), 1_050, "a phase past the period wraps");
    }

    #[test]
    fn a_stall_counts_missed_ticks_without_shifting_the_grid() {
        let mut t = Ticker::new(0, 100);
        t.tick_at(0);
        // woke at 350 instead of 100: ticks 1 and 2 were missed, we are in tick 3
        assert_eq!(t.tick_at(350), Tick { index: 3, deadline_ns: 300, lateness_ns: 50, missed: 2 });
        assert_eq!(t.next_deadline_ns(), 400);
    }

    #[test]
    fn an_elastic_ticker_moves_its_grid_instead_of_skipping() {
        let mut t = Ticker::new(0, 100).elastic();
        t.tick_at(0);
        // woke at 350 instead of 100: two periods passed, counted, and tick 1 is due now
        assert_eq!(t.tick_at(350), Tick { index: 1, deadline_ns: 300, lateness_ns: 50, missed: 2 });
        assert_eq!(t.next_deadline_ns(), 400);
        assert_eq!(t.tick_at(401), Tick { index: 2, deadline_ns: 400, lateness_ns: 1, missed: 0 });
    }

    #[test]
    fn real_sleep_holds_the_deadline() {
        let start = monotonic_ns();
        let mut t = Ticker::new(start, 2_000_000);
        let mut last = t.wait();
        for _ in 0..5 {
            last = t.wait();
        }
        assert!(monotonic_ns() >= start + 10_000_000);
        assert!(last.index >= 5);
    }
}
