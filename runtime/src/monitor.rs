//! Latency monitoring: histograms reported as p50/p90/p99/p99.9/max (never means: the VM stalls
//! 100-170 ms twice a second, so the tail says more than the average), and warnings that carry
//! numbers but cannot flood the log.
//!
//! Recording does not allocate (the histogram is sized at creation); formatting a summary does,
//! once every few seconds, outside the per-cycle path.

use hdrhistogram::Histogram;

/// A latency histogram in nanoseconds, from 1 ns to 60 s, 3 significant digits.
#[derive(Debug, Clone)]
pub struct Latency {
    hist: Histogram<u64>,
}

impl Default for Latency {
    fn default() -> Self {
        Self::new()
    }
}

impl Latency {
    /// An empty histogram.
    pub fn new() -> Self {
        Self { hist: Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("valid histogram bounds") }
    }

    /// Records one value [ns] (clamped into range).
    pub fn record_ns(&mut self, v: u64) {
        self.hist.saturating_record(v.max(1));
    }

    /// How many values were recorded.
    pub fn count(&self) -> u64 {
        self.hist.len()
    }

    /// The value at quantile `q` (0..1) [ns].
    pub fn quantile_ns(&self, q: f64) -> u64 {
        self.hist.value_at_quantile(q)
    }

    /// The largest value [ns].
    pub fn max_ns(&self) -> u64 {
        self.hist.max()
    }

    /// The value at quantile `q` in microseconds, to 0.1 us (for structured log fields).
    pub fn q_us(&self, q: f64) -> f64 {
        (self.hist.value_at_quantile(q) as f64 / 100.0).round() / 10.0
    }

    /// The largest value in microseconds, to 0.1 us.
    pub fn max_us(&self) -> f64 {
        (self.hist.max() as f64 / 100.0).round() / 10.0
    }

    /// `p50 .. p90 .. p99 .. p99.9 .. max .. us (n)`.
    pub fn summary_us(&self) -> String {
        if self.hist.is_empty() {
            return "no samples".into();
        }
        let us = |q: f64| self.hist.value_at_quantile(q) as f64 / 1e3;
        format!(
            "p50 {:.1} p90 {:.1} p99 {:.1} p99.9 {:.1} max {:.1} us (n={})",
            us(0.5),
            us(0.9),
            us(0.99),
            us(0.999),
            self.hist.max() as f64 / 1e3,
            self.hist.len()
        )
    }

    /// Adds every value of `other`.
    pub fn merge(&mut self, other: &Latency) {
        // same bounds on both sides: adding cannot fail
        let _ = self.hist.add(&other.hist);
    }

    /// Forgets everything (start of a new summary interval).
    pub fn reset(&mut self) {
        self.hist.reset();
    }
}

/// "Is it time?" for periodic work such as summaries.
#[derive(Debug, Clone)]
pub struct Every {
    interval_ns: u64,
    next_ns: u64,
}

impl Every {
    /// First due `interval_ns` after `now_ns`.
    pub fn new(now_ns: u64, interval_ns: u64) -> Self {
        Self { interval_ns, next_ns: now_ns + interval_ns }
    }

    /// True once per interval.
    pub fn due(&mut self, now_ns: u64) -> bool {
        if now_ns < self.next_ns {
            return false;
        }
        self.next_ns = now_ns + self.interval_ns;
        true
    }
}

/// Lets a warning through at most once per interval and counts the ones held back.
#[derive(Debug, Clone)]
pub struct RateLimit {
    interval_ns: u64,
    last_ns: Option<u64>,
    held_back: u64,
}

impl RateLimit {
    /// At most one per `interval_ns`.
    pub fn new(interval_ns: u64) -> Self {
        Self { interval_ns, last_ns: None, held_back: 0 }
    }

    /// `Some(n)` if the warning may be emitted now, with `n` warnings held back since the last.
    pub fn allow(&mut self, now_ns: u64) -> Option<u64> {
        match self.last_ns {
            Some(last) if now_ns < last + self.interval_ns => {
                self.held_back += 1;
                None
            }
            _ => {
                self.last_ns = Some(now_ns);
                Some(std::mem::take(&mut self.held_back))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_a_known_distribution() {
        let mut l = Latency::new();
        for v in 1..=1000u64 {
            l.record_ns(v * 1000);
        }
        assert!((l.quantile_ns(0.5) as f64 - 500_000.0).abs() < 1000.0);
        assert!((l.quantile_ns(0.99) as f64 - 990_000.0).abs() < 2000.0);
        assert!(l.summary_us().starts_with("p50 50"), "{}", l.summary_us());
        l.reset();
        assert_eq!(l.count(), 0);
    }

    #[test]
    fn rate_limit_counts_what_it_holds_back() {
        let mut r = RateLimit::new(100);
        assert_eq!(r.allow(0), Some(0));
        assert_eq!(r.allow(10), None);
        assert_eq!(r.allow(50), None);
        assert_eq!(r.allow(120), Some(2));
    }

    #[test]
    fn every_fires_once_per_interval() {
        let mut e = Every::new(0, 10);
        assert!(!e.due(5));
        assert!(e.due(10));
        assert!(!e.due(15));
        assert!(e.due(21));
    }
}
