//! Logging through `tracing`: filtered by `RUST_LOG` (default `info`), human-readable on stderr,
//! or JSON lines for machines. iceoryx2's own messages come through the same subscriber.
//!
//! In JSON, a live summary's figures (the `stats` field, one JSON object that
//! [`crate::summary::Summary`] builds) are written as that object, not as a string holding it,
//! so that a log shipper or `jq` reads numbers: `jq .stats.latency_p99_us`.

use std::io::IsTerminal;

use tracing::{Event, Subscriber};
use tracing_subscriber::fmt::format::{self, FormatEvent, FormatFields, Writer};
use tracing_subscriber::fmt::FmtContext;
use tracing_subscriber::registry::LookupSpan;
use tracing_subscriber::EnvFilter;

/// Installs the global subscriber.
pub fn init(json: bool) {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr);
    if json {
        builder
            .fmt_fields(format::JsonFields::new())
            .event_format(StatsAsObject(format().json().flatten_event(true)))
            .init();
    } else {
        // colours only on a terminal: piped logs stay greppable
        builder.with_target(false).with_ansi(std::io::stderr().is_terminal()).init();
    }
}

fn format() -> format::Format {
    format::Format::default()
}

/// The JSON event format with its `stats` string field written as the JSON object it holds.
struct StatsAsObject<F>(F);

impl<S, N, F> FormatEvent<S, N> for StatsAsObject<F>
where
    S: Subscriber + for<'a> LookupSpan<'a>,
    N: for<'a> FormatFields<'a> + 'static,
    F: FormatEvent<S, N>,
{
    fn format_event(&self, ctx: &FmtContext<'_, S, N>, mut writer: Writer<'_>, event: &Event<'_>) -> std::fmt::Result {
        let mut line = String::new();
        self.0.format_event(ctx, Writer::new(&mut line), event)?;
        writer.write_str(&stats_as_object(line))
    }
}

/// `line` (one JSON object and its newline) with a `stats` string that holds a JSON object
/// replaced by that object; any other line as it is.
fn stats_as_object(line: String) -> String {
    if !line.contains("\"stats\":\"{") {
        return line;
    }
    let Ok(mut v) = serde_json::from_str::<serde_json::Value>(line.trim_end()) else { return line };
    let inner = v.get("stats").and_then(|s| s.as_str()).and_then(|s| serde_json::from_str::<serde_json::Value>(s).ok());
    match inner {
        Some(obj) if obj.is_object() => {
            v["stats"] = obj;
            let mut out = v.to_string();
            out.push('\n');
            out
        }
        _ => line,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_summary_s_stats_become_an_object_of_numbers() {
        let line =
            "{\"level\":\"INFO\",\"stats\":\"{\\\"latency_p50_us\\\":12.5,\\\"states\\\":10}\",\"message\":\"m\"}\n";
        let out = stats_as_object(line.to_string());
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(v["stats"]["latency_p50_us"], 12.5);
        assert_eq!(v["stats"]["states"], 10);
        assert_eq!(v["message"], "m");
        assert!(out.ends_with('\n'));
        // anything else as it is
        for other in ["{\"stats\":\"not json\"}\n", "{\"message\":\"x\"}\n", "not json {\"stats\":\"{\n"] {
            assert_eq!(stats_as_object(other.to_string()), other);
        }
    }
}
