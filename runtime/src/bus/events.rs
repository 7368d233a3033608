//! A robot's wake-up events: the controller's on a new state (`<robot>/state/ready`, on the
//! loop's critical path), the robot side's on a new command (`<robot>/cmd/ready`), and the
//! live view's once a period's messages are out (`<robot>/records/ready`, notified after the
//! period's answer, so that waking it on another core never delays the answer).

use iceoryx2::prelude::*;

use super::{iox, Bus, BusError, Wakeup, WakeupListener};

impl Bus {
    /// Notifier for "a new state was published".
    pub fn state_ready_notifier(&self) -> Result<Wakeup, BusError> {
        Ok(Wakeup(self.event(&self.names.state_ready)?.notifier_builder().create().map_err(iox("create notifier"))?))
    }

    /// Listener for "a new state was published".
    pub fn state_ready_listener(&self) -> Result<WakeupListener, BusError> {
        Ok(WakeupListener(
            self.event(&self.names.state_ready)?.listener_builder().create().map_err(iox("create listener"))?,
        ))
    }

    /// Notifier for "the period's messages are out" (the robot side's loop, after the answer).
    pub fn records_ready_notifier(&self) -> Result<Wakeup, BusError> {
        Ok(Wakeup(self.event(&self.names.records_ready)?.notifier_builder().create().map_err(iox("create notifier"))?))
    }

    /// Listener for "the period's messages are out" (a tool's wake-up).
    pub fn records_ready_listener(&self) -> Result<WakeupListener, BusError> {
        Ok(WakeupListener(
            self.event(&self.names.records_ready)?.listener_builder().create().map_err(iox("create listener"))?,
        ))
    }

    /// Notifier for "a new command was published".
    pub fn command_ready_notifier(&self) -> Result<Wakeup, BusError> {
        Ok(Wakeup(self.event(&self.names.command_ready)?.notifier_builder().create().map_err(iox("create notifier"))?))
    }

    /// Listener for "a new command was published".
    pub fn command_ready_listener(&self) -> Result<WakeupListener, BusError> {
        Ok(WakeupListener(
            self.event(&self.names.command_ready)?.listener_builder().create().map_err(iox("create listener"))?,
        ))
    }

    /// How many listen for new states (the controller's wake-up, a recorder's): a launcher
    /// starts the plant once its controller and recorder listen, so that the first state is
    /// answered and recorded.
    pub fn state_listener_count(&self) -> Result<usize, BusError> {
        Ok(self.event(&self.names.state_ready)?.dynamic_config().number_of_listeners())
    }
}

/// The live view's wake-up as a robot side's loop gives it: due once a state is out, notified
/// once that state's answer is in (or no longer awaited), never between the two.
pub struct RecordsReady {
    notifier: Wakeup,
    due: bool,
}

impl RecordsReady {
    /// A state went out.
    pub fn state_published(&mut self) {
        self.due = true;
    }

    /// Notifies the live view if a state is out and `answered` (its answer in, or given up).
    pub fn notify_if_due(&mut self, answered: bool) -> Result<(), BusError> {
        if self.due && answered {
            self.due = false;
            self.notifier.notify()?;
        }
        Ok(())
    }
}

impl Bus {
    /// [`RecordsReady`] over [`Bus::records_ready_notifier`].
    pub fn records_ready(&self) -> Result<RecordsReady, BusError> {
        Ok(RecordsReady { notifier: self.records_ready_notifier()?, due: false })
    }
}
