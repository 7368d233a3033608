//! The live summary every process logs every few seconds, in one format: groups separated by
//! ` | `, latencies as p50/p90/p99/p99.9/max, counters as `name n`, and the same numbers as one
//! structured field (`stats`, a JSON object) for `--json` logs and scripts.
//!
//! A loop counts into its own counters and histograms as it runs (no allocation); every summary
//! interval it builds the line from them and resets them. The buffers are reused, so a summary
//! allocates only when a line grows beyond all earlier ones.

use std::fmt::Write as _;

use crate::monitor::Latency;

/// One summary line being built.
#[derive(Debug)]
pub struct Summary {
    line: String,
    stats: String,
}

impl Default for Summary {
    fn default() -> Self {
        Self::new()
    }
}

impl Summary {
    /// Empty, with room for a typical line.
    pub fn new() -> Self {
        Self { line: String::with_capacity(512), stats: String::with_capacity(512) }
    }

    fn group(&mut self) {
        if !self.line.is_empty() {
            self.line.push_str(" | ");
        }
    }

    fn field(&mut self, key: &str, value: impl std::fmt::Display) {
        self.stats.push(if self.stats.is_empty() { '{' } else { ',' });
        let _ = write!(self.stats, "\"{key}\":{value}");
    }

    /// A latency group: `label p50 .. max .. us (n=..)`; fields `<key>_p50_us`, `_p99_us`,
    /// `_p999_us` (p99.9), `_max_us` and `<key>_n`.
    pub fn latency(&mut self, label: &str, key: &str, h: &Latency) -> &mut Self {
        self.group();
        let _ = write!(self.line, "{label} {}", h.summary_us());
        if h.count() > 0 {
            for (q, name) in [(0.5, "p50"), (0.99, "p99"), (0.999, "p999")] {
                self.field(&format_args!("{key}_{name}_us").to_string(), h.q_us(q));
            }
            self.field(&format_args!("{key}_max_us").to_string(), h.max_us());
        }
        self.field(&format_args!("{key}_n").to_string(), h.count());
        self
    }

    /// A group of counters: `name n name n ...`; each a field named after it (spaces as `_`).
    pub fn counts(&mut self, counts: &[(&str, u64)]) -> &mut Self {
        self.group();
        for (i, (name, n)) in counts.iter().enumerate() {
            let _ = write!(self.line, "{}{name} {n}", if i > 0 { " " } else { "" });
            self.field(&name.replace(' ', "_"), n);
        }
        self
    }

    /// A group with a value in metres to 0.1 mm: `label 0.0123 m`; field `key`.
    pub fn metres(&mut self, label: &str, key: &str, v: f64) -> &mut Self {
        self.group();
        let _ = write!(self.line, "{label} {v:.4} m");
        if v.is_finite() {
            self.field(key, format_args!("{v:.6}"));
        }
        self
    }

    /// A group with a word: `label value`; field `key` as a string.
    pub fn text(&mut self, label: &str, key: &str, value: &str) -> &mut Self {
        self.group();
        let _ = write!(self.line, "{label} {value}");
        self.field(key, format_args!("\"{value}\""));
        self
    }

    /// The line as built so far.
    pub fn line(&self) -> &str {
        &self.line
    }

    /// The fields as one JSON object.
    pub fn stats(&mut self) -> &str {
        if self.stats.is_empty() {
            self.stats.push('{');
        }
        if !self.stats.ends_with('}') {
            self.stats.push('}');
        }
        &self.stats
    }

    /// Logs the line at info level, with the fields as `stats`, and starts the next one.
    pub fn emit(&mut self) {
        let stats = self.stats().to_string();
        tracing::info!(stats = %stats, "{}", self.line);
        self.line.clear();
        self.stats.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn groups_counts_and_fields_in_one_format() {
        let mut l = Latency::new();
        for v in [100_000u64, 200_000, 300_000] {
            l.record_ns(v);
        }
        let mut s = Summary::new();
        s.latency("state->command", "latency", &l).counts(&[("states", 10), ("missed ticks", 2)]).metres(
            "mean distance error",
            "mean_dist_error_m",
            0.012345,
        );
        assert!(s.line().starts_with("state->command p50 200.1 p90 300.0"), "{}", s.line());
        assert!(s.line().ends_with(" | states 10 missed ticks 2 | mean distance error 0.0123 m"), "{}", s.line());
        let stats: serde_json::Value = serde_json::from_str(s.stats()).unwrap();
        assert_eq!(stats["latency_n"], 3);
        assert_eq!(stats["missed_ticks"], 2);
        assert_eq!(stats["latency_p50_us"], 200.1);
        assert_eq!(stats["mean_dist_error_m"], 0.012345);
    }

    #[test]
    fn an_empty_histogram_says_so_and_a_text_group_is_quoted() {
        let mut s = Summary::new();
        s.text("link", "link", "connected").latency("SIP->command", "sip_to_command", &Latency::new());
        assert_eq!(s.line(), "link connected | SIP->command no samples");
        let stats: serde_json::Value = serde_json::from_str(s.stats()).unwrap();
        assert_eq!(stats["link"], "connected");
        assert_eq!(stats["sip_to_command_n"], 0);
    }
}
