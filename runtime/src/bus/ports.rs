//! The ports of a robot's services: one concrete publisher and subscriber type per message (so
//! iceoryx2's generic code is instantiated once, here), and the wake-up events.

use std::time::Duration;

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use shared_types::{ControllerSnapshot, Diagnostics, Ranges, RobotState, Telemetry, TeleopCommand, VelocityCommand};

use super::{iox, BusError, Svc};

macro_rules! publisher_port {
    ($name:ident, $t:ty, $doc:literal) => {
        #[doc = $doc]
        pub struct $name(pub(super) Publisher<Svc, $t, ()>);

        impl $name {
            /// Publishes one message (zero-copy: written straight into shared memory).
            pub fn send(&self, value: $t) -> Result<(), BusError> {
                let sample = self.0.loan_uninit().map_err(iox(concat!("loan ", stringify!($t))))?;
                sample.write_payload(value).send().map_err(iox(concat!("send ", stringify!($t))))?;
                Ok(())
            }

            /// Connects subscribers that joined since the last send and hands them the history
            /// (the newest message, for a late controller): call it while waiting.
            pub fn update_connections(&self) -> Result<(), BusError> {
                use iceoryx2::port::update_connections::UpdateConnections;
                self.0.update_connections().map_err(iox(concat!("connect ", stringify!($t))))
            }
        }

        impl super::ahead::Connect for $name {
            fn update_connections(&self) -> Result<(), BusError> {
                $name::update_connections(self)
            }
        }
    };
}

macro_rules! subscriber_port {
    ($name:ident, $t:ty, $doc:literal) => {
        #[doc = $doc]
        pub struct $name(pub(super) Subscriber<Svc, $t, ()>);

        impl $name {
            /// The next buffered message, if any.
            pub fn receive(&self) -> Result<Option<$t>, BusError> {
                Ok(self.0.receive().map_err(iox(concat!("receive ", stringify!($t))))?.map(|s| *s))
            }

            /// The next buffered message, if any, handed to `f` where it lies in shared memory
            /// (no copy: for large messages, whose move would copy all of them, even `None`).
            #[allow(dead_code)] // generated for every subscriber; used where a message is large
            pub fn receive_with<R>(&self, f: impl FnOnce(&$t) -> R) -> Result<Option<R>, BusError> {
                Ok(self.0.receive().map_err(iox(concat!("receive ", stringify!($t))))?.map(|s| f(&*s)))
            }

            /// Drains the buffer and returns the newest message and how many were drained.
            pub fn latest(&self) -> Result<(Option<$t>, u32), BusError> {
                let mut last = None;
                let mut n = 0;
                while let Some(v) = self.receive()? {
                    last = Some(v);
                    n += 1;
                }
                Ok((last, n))
            }
        }
    };
}

publisher_port!(StatePublisher, RobotState, "Publishes robot states.");
publisher_port!(CommandPublisher, VelocityCommand, "Publishes velocity commands (one per robot).");
publisher_port!(TelemetryPublisher, Telemetry, "Publishes controller telemetry.");
publisher_port!(DiagnosticsPublisher, Diagnostics, "Publishes robot-link diagnostics.");
subscriber_port!(DiagnosticsSubscriber, Diagnostics, "Receives robot-link diagnostics.");
subscriber_port!(StateSubscriber, RobotState, "Receives robot states.");
subscriber_port!(CommandSubscriber, VelocityCommand, "Receives velocity commands.");
subscriber_port!(TelemetrySubscriber, Telemetry, "Receives controller telemetry.");
publisher_port!(SnapshotPublisher, ControllerSnapshot, "Publishes controller snapshots.");
subscriber_port!(SnapshotSubscriber, ControllerSnapshot, "Receives controller snapshots.");
publisher_port!(TeleopPublisher, TeleopCommand, "Publishes an operator's velocities (the ROS 2 gateway).");
subscriber_port!(TeleopSubscriber, TeleopCommand, "Receives an operator's velocities (the controller).");
publisher_port!(RangesPublisher, Ranges, "Publishes what the robot sensed (sonar ranges, bumpers).");
subscriber_port!(RangesSubscriber, Ranges, "Receives what the robot sensed.");

/// Wakes the peers waiting on an event.
pub struct Wakeup(pub(super) Notifier<Svc>);

impl Wakeup {
    /// Wakes every listener.
    pub fn notify(&self) -> Result<(), BusError> {
        self.0.notify().map_err(iox("notify"))?;
        Ok(())
    }
}

impl super::ahead::Connect for Wakeup {
    /// Connects the listeners that joined since the last notify, lets go of those that left.
    fn update_connections(&self) -> Result<(), BusError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.0.update_connections().map_err(iox("connect listeners"))
    }
}

/// Waits on an event.
pub struct WakeupListener(pub(super) Listener<Svc>);

impl WakeupListener {
    /// Blocks until notified or `timeout` passed; returns whether a notification came.
    /// Pending notifications are drained, so the next wait blocks again.
    pub fn wait(&self, timeout: Duration) -> Result<bool, BusError> {
        // iceoryx2 0.10 sets the timeout as the socket's SO_RCVTIMEO in whole microseconds, and
        // a zero timeval there means "block forever": a wait of under 1 us would sleep until the
        // next notification, which never comes once the peer is gone (a plant stopping after
        // its controller blocked there). Under 1 us, look without waiting.
        if timeout < Duration::from_micros(1) {
            return match self.0.try_wait(|_| {}) {
                Ok(n) => Ok(n > 0),
                Err(ListenerWaitError::InterruptSignal) => Ok(false),
                Err(e) => Err(iox("wait for event")(e)),
            };
        }
        match self.0.timed_wait(|_| {}, timeout) {
            Ok(n) => Ok(n > 0),
            // a signal (Ctrl-C) interrupted the wait: the caller checks its stop flag
            Err(ListenerWaitError::InterruptSignal) => Ok(false),
            Err(e) => Err(iox("wait for event")(e)),
        }
    }

    /// Drains pending notifications without blocking.
    pub fn drain(&self) -> Result<(), BusError> {
        match self.0.try_wait(|_| {}) {
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
            Err(e) => Err(iox("drain event")(e)),
        }
    }
}
