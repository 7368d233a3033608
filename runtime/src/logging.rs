//! Logging through `tracing`: filtered by `RUST_LOG` (default `info`), human-readable on stderr,
//! or JSON lines for machines. iceoryx2's own messages come through the same subscriber.

use std::io::IsTerminal;

use tracing_subscriber::EnvFilter;

/// Installs the global subscriber.
pub fn init(json: bool) {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr);
    if json {
        builder.json().flatten_event(true).init();
    } else {
        // colours only on a terminal: piped logs stay greppable
        builder.with_target(false).with_ansi(std::io::stderr().is_terminal()).init();
    }
}
