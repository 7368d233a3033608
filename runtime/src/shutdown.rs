//! The stop flag: set by Ctrl-C (SIGINT) or SIGTERM through `ctrlc`; the loops poll it.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// A cloneable stop flag.
#[derive(Debug, Clone, Default)]
pub struct Stop(Arc<AtomicBool>);

impl Stop {
    /// Installs the signal handler and returns the flag it sets.
    pub fn on_signals() -> Result<Self, ctrlc::Error> {
        let stop = Stop::default();
        let flag = stop.0.clone();
        ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))?;
        Ok(stop)
    }

    /// Whether a stop was requested.
    pub fn requested(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }

    /// Requests a stop (e.g. at the end of a lock-step run).
    pub fn request(&self) {
        self.0.store(true, Ordering::SeqCst)
    }
}
