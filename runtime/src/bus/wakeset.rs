//! Many wake-ups waited on at once: an iceoryx2 `WaitSet` over their listeners' file
//! descriptors, so that a process serving many robots (the fleet's recorder) sleeps until one
//! of them has something, and then looks at that one only.
//!
//! ```ignore
//! let set = WakeSet::new()?;                     // owns the WaitSet
//! let listeners: Vec<WakeupListener> = ...;      // one per robot
//! let attached = set.attach(&listeners)?;        // the guards, borrowing both
//! attached.wait(Duration::from_millis(250), |i| ready[i] = true)?;
//! ```

use std::time::Duration;

use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::prelude::*;
use iceoryx2::waitset::{WaitSet, WaitSetGuard};

use super::{iox, BusError, Svc, WakeupListener};

/// The WaitSet (it must outlive its attachments: [`WakeSet::attach`] borrows it).
pub struct WakeSet(WaitSet<Svc>);

/// Listeners attached to a [`WakeSet`], by their index in the slice given.
pub struct Attached<'a> {
    set: &'a WaitSet<Svc>,
    guards: Vec<WaitSetGuard<'a, 'a, Svc>>,
    listeners: &'a [WakeupListener],
}

impl WakeSet {
    /// A WaitSet that leaves signals to the process (its stop flag): a signal ends a wait early.
    pub fn new() -> Result<WakeSet, BusError> {
        let ws = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(iox("create the wait set"))?;
        Ok(WakeSet(ws))
    }

    /// Attaches every listener of `listeners` (at most the WaitSet's capacity).
    pub fn attach<'a>(&'a self, listeners: &'a [WakeupListener]) -> Result<Attached<'a>, BusError> {
        if listeners.len() > self.0.capacity() {
            return Err(BusError::Iceoryx {
                context: "attach wake-ups".into(),
                message: format!("{} listeners, the wait set takes {}", listeners.len(), self.0.capacity()),
            });
        }
        let mut guards = Vec::with_capacity(listeners.len());
        for l in listeners {
            guards.push(self.0.attach_notification(&l.0).map_err(iox("attach a wake-up"))?);
        }
        Ok(Attached { set: &self.0, guards, listeners })
    }
}

impl Attached<'_> {
    /// Blocks until at least one listener is notified or `timeout` passed (or a signal came);
    /// calls `ready(i)` for each notified listener `i`, its notifications drained (so that the
    /// next wait blocks again). Returns how many were notified.
    pub fn wait(&self, timeout: Duration, mut ready: impl FnMut(usize)) -> Result<usize, BusError> {
        let mut n = 0;
        let mut fault = None;
        let on_event = |id: WaitSetAttachmentId<Svc>| {
            if let Some(i) = self.guards.iter().position(|g| id.has_event_from(g)) {
                match self.listeners[i].0.try_wait(|_| {}) {
                    Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
                    Err(e) => fault = Some(iox("drain a wake-up")(e)),
                }
                n += 1;
                ready(i);
            }
            CallbackProgression::Continue
        };
        match self.set.wait_and_process_once_with_timeout(on_event, timeout) {
            Ok(_) => {}
            Err(e) => return Err(iox("wait on the wake-ups")(e)),
        }
        match fault {
            Some(e) => Err(e),
            None => Ok(n),
        }
    }

    /// How many listeners are attached.
    pub fn len(&self) -> usize {
        self.guards.len()
    }

    /// Whether none is.
    pub fn is_empty(&self) -> bool {
        self.guards.is_empty()
    }
}
