//! A tap on a robot's services: a subscriber to each (state, commands, telemetry,
//! diagnostics, ranges, the controller's snapshots) and a wake-up, drained as [`Record`]s. The
//! recorder and the live view both read the bus through it.

use std::time::Duration;

use runtime::bus::{
    CommandSubscriber, DiagnosticsSubscriber, RangesSubscriber, SnapshotSubscriber, StateSubscriber,
    TelemetrySubscriber, WakeupListener, RANGES_BUFFER, TAP_BUFFER,
};
use runtime::{Bus, BusError};

use crate::record::Record;

/// The subscribers.
pub struct Tap {
    states: StateSubscriber,
    cmds: CommandSubscriber,
    tel: TelemetrySubscriber,
    diag: DiagnosticsSubscriber,
    ranges: RangesSubscriber,
    /// The controller's snapshots (the recorder's tap only: the service takes few subscribers).
    snap: Option<SnapshotSubscriber>,
    /// The wake-up (taken out by a process that waits on many taps at once).
    wake: Option<WakeupListener>,
}

impl Tap {
    /// Subscribes to every service of the bus's robot, woken once a period's messages are out
    /// (`records_ready`, after the period's answer: the live view; waking it with the state
    /// cost the robot side's loop milliseconds on this VM, `chaos-bench`).
    pub fn open(bus: &Bus) -> Result<Tap, BusError> {
        Self::woken_by(bus, bus.records_ready_listener()?)
    }

    /// [`Tap::open`] with the controller's snapshots too, woken with each new state
    /// (`state_ready`, beside the controller): the recorder. Woken after the answer instead, a
    /// recorder of 100 robots raised their p99 from 0.4 to 4.6 ms (`fleet-bench`).
    pub fn open_with_snapshots(bus: &Bus) -> Result<Tap, BusError> {
        Ok(Tap { snap: Some(bus.snapshot_subscriber()?), ..Self::woken_by(bus, bus.state_ready_listener()?)? })
    }

    fn woken_by(bus: &Bus, wake: WakeupListener) -> Result<Tap, BusError> {
        Ok(Tap {
            states: bus.state_subscriber(TAP_BUFFER)?,
            cmds: bus.command_subscriber(TAP_BUFFER)?,
            tel: bus.telemetry_subscriber(TAP_BUFFER)?,
            diag: bus.diagnostics_subscriber(TAP_BUFFER)?,
            ranges: bus.ranges_subscriber(RANGES_BUFFER)?,
            snap: None,
            wake: Some(wake),
        })
    }

    /// Waits for a period's messages, at most `timeout` (at once when the wake-up was taken).
    pub fn wait(&self, timeout: Duration) -> Result<(), BusError> {
        match &self.wake {
            Some(w) => w.wait(timeout).map(|_| ()),
            None => Ok(()),
        }
    }

    /// Takes the wake-up out, to wait on it with others (a
    /// [`runtime::bus::WakeSet`]); [`Tap::wait`] returns at once afterwards.
    pub fn take_wake(&mut self) -> Option<WakeupListener> {
        self.wake.take()
    }

    /// Hands every buffered message to `f`, stamped by `now` (the monotonic time [ns] at which
    /// each is taken): states, then commands, telemetry and diagnostics.
    pub fn drain(&self, now: impl Fn() -> u64, mut f: impl FnMut(Record)) -> Result<(), BusError> {
        while let Some(msg) = self.states.receive()? {
            f(Record::State { rx_ns: now(), msg });
        }
        while let Some(msg) = self.cmds.receive()? {
            f(Record::Command { rx_ns: now(), msg });
        }
        while let Some(msg) = self.tel.receive()? {
            f(Record::Telemetry { rx_ns: now(), msg });
        }
        while let Some(msg) = self.diag.receive()? {
            f(Record::Diagnostics { rx_ns: now(), msg });
        }
        while let Some(msg) = self.ranges.receive()? {
            f(Record::Ranges { rx_ns: now(), msg });
        }
        // a snapshot is read where it lies (256 KiB: moving even an empty Option of one copies
        // them all, on every drain), only its used bytes copied out
        if let Some(snap) = &self.snap {
            while let Some(r) = snap.receive_with(|m| Record::Snapshot {
                rx_ns: now(),
                state_seq: m.state_seq,
                command_seq: m.command_seq,
                format: m.format,
                bytes: m.used().to_vec(),
            })? {
                f(r);
            }
        }
        Ok(())
    }
}
