//! The iceoryx2 services of one robot, and the ports the processes use.
//!
//! Service names are built here, and only here, from the robot id: `<robot>/state`,
//! `<robot>/cmd`, `<robot>/telemetry`, plus the wake-up events `<robot>/state/ready` and
//! `<robot>/cmd/ready`. Two robots, or two tests in parallel, never share a service.
//!
//! Options, chosen on purpose:
//! - Every service has exactly one publisher (`max_publishers = 1`): one robot source (the
//!   simulator or the bridge) and one controller. A second controller is refused with
//!   [`BusError::AlreadyPublished`], not silently mixed into the command stream.
//! - Safe overflow everywhere: the latest value wins and a publisher never blocks on a slow or
//!   dead subscriber (a real-time loop must not wait for a recorder).
//! - `state`: history 1 (a late joiner gets the current state at once), subscriber buffers up
//!   to 64 (the controller asks for 1: it answers the newest state; recorders take more).
//! - `cmd`: history 0, so a command never outlives the controller that sent it: a restarted
//!   plant or bridge must not act on an old command. Buffers up to 8.
//! - `telemetry`: history 0, buffers up to 256 for recorders.
//! - Events: plain notify/wake-up; the payload travels over pub/sub.
//!
//! Dead nodes (a peer killed with -9) leave their resources behind; [`Bus::open`] removes them
//! before creating ports, so that a restarted process reconnects (and a restarted controller is
//! not refused by the publisher slot of its dead predecessor). [`Bus::cleanup_dead_nodes`] does
//! it again on demand and tells how many died; a [`Janitor`] does it periodically in a thread
//! of its own, so that a slow or stuck cleanup (file system work on a dead peer's resources)
//! never holds up a loop.

use std::time::Duration;

use iceoryx2::port::backpressure_strategy::BackpressureStrategy;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use shared_types::{ControllerSnapshot, Diagnostics, Ranges, RobotState, Telemetry, TeleopCommand, VelocityCommand};

mod ahead;
pub mod degraded;
mod events;
pub use events::RecordsReady;
#[macro_use]
mod ports;
mod janitor;
mod mission;
mod nodes;
mod root;
mod wakeset;

pub use ahead::{connect, Connect, ConnectAhead};
pub use janitor::Janitor;
pub use mission::{
    MissionClient, MissionKeeper, MissionRecordPublisher, MissionServer, MissionStatusPublisher,
    MissionStatusSubscriber,
};
pub use nodes::{Peer, Role};
pub use ports::*;
use root::config_for;
pub use root::{root_dir, ROOT_ENV};
pub use wakeset::{Attached, WakeSet};

type Svc = ipc::Service;

/// The deepest buffer a subscriber of the robot's streams may ask for: a bystander (the
/// recorder, the live view, the gateway) that cannot run for a while, as in a lock-step burst
/// on a shared core, catches up without losing a message as long as the burst is shorter
/// (2048 periods: the whole 200 s of the built-in scenario). Each publisher's shared memory
/// holds that many samples per subscriber it may have.
pub const TAP_BUFFER: usize = 2048;

/// Periods of ranges a subscriber may keep unread (a sample is 1.6 kB: 12.8 s at 10 Hz).
pub const RANGES_BUFFER: usize = 128;

/// Why a bus operation failed.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The robot id cannot name services.
    #[error("invalid robot id `{0}`: use 1 to 48 ASCII letters, digits, '-' or '_'")]
    RobotId(String),
    /// Another process already publishes this stream.
    #[error("robot `{robot}` already has a {stream} publisher (is another {who} running for it?); refusing to start a second one")]
    AlreadyPublished {
        /// The robot id.
        robot: String,
        /// Which stream.
        stream: &'static str,
        /// What kind of process would publish it.
        who: &'static str,
    },
    /// Another live process already holds the role.
    #[error("robot `{robot}` already has a {role}: `{holder}`{} is running for it; stop it first or use another --robot", pid.map_or(String::new(), |p| format!(" (pid {p})")))]
    RoleTaken {
        /// The robot id.
        robot: String,
        /// The role.
        role: &'static str,
        /// The node that holds it.
        holder: String,
        /// Its process id.
        pid: Option<i32>,
    },
    /// The iceoryx2 root directory cannot be used by this user.
    #[error("the iceoryx2 root directory {dir}: {why}")]
    Root {
        /// The directory.
        dir: String,
        /// What is wrong with it.
        why: String,
    },
    /// Any other iceoryx2 failure, with what we were doing.
    #[error("iceoryx2: {context}: {message}")]
    Iceoryx {
        /// What we were doing.
        context: String,
        /// iceoryx2's error.
        message: String,
    },
}

fn iox<E: core::fmt::Debug>(context: impl Into<String>) -> impl FnOnce(E) -> BusError {
    move |e| BusError::Iceoryx { context: context.into(), message: format!("{e:?}") }
}

/// The names of one robot's services.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    /// Robot states (plant-sim or bridge -> controller, recorders).
    pub state: String,
    /// "A new state was published" event: the controller's wake-up, on the loop's critical path.
    pub state_ready: String,
    /// "The period's messages are out" event: the live view's wake-up, notified by the robot
    /// side's loop once the period's command is in (or its wait ended), so that waking it on
    /// another core never delays the controller's answer.
    pub records_ready: String,
    /// Velocity commands (controller -> plant-sim or bridge).
    pub command: String,
    /// "A new command was published" event.
    pub command_ready: String,
    /// Controller telemetry (controller -> recorders, tools).
    pub telemetry: String,
    /// Robot-link diagnostics (bridge -> tools).
    pub diagnostics: String,
    /// What the robot sensed: sonar ranges and bumpers (plant-sim or bridge -> tools).
    pub ranges: String,
}

impl ServiceNames {
    /// The names for `robot`, which must be a valid id.
    pub fn for_robot(robot: &str) -> Result<Self, BusError> {
        let valid = !robot.is_empty()
            && robot.len() <= 48
            && robot.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        if !valid {
            return Err(BusError::RobotId(robot.to_string()));
        }
        Ok(Self {
            state: format!("{robot}/state"),
            state_ready: format!("{robot}/state/ready"),
            records_ready: format!("{robot}/records/ready"),
            command: format!("{robot}/cmd"),
            command_ready: format!("{robot}/cmd/ready"),
            telemetry: format!("{robot}/telemetry"),
            diagnostics: format!("{robot}/diagnostics"),
            ranges: format!("{robot}/ranges"),
        })
    }
}

/// A process's connection to one robot's services.
pub struct Bus {
    node: Node<Svc>,
    robot: String,
    names: ServiceNames,
}

impl Drop for Bus {
    fn drop(&mut self) {
        // the node's drop removes dead nodes' resources: not through a half-made segment
        nodes::before_cleanup(self.node.config());
    }
}

impl Bus {
    /// Joins the services of `robot` as `<robot>/<role>`, after removing dead nodes' resources.
    pub fn open(robot: &str, role: &str) -> Result<Self, BusError> {
        let names = ServiceNames::for_robot(robot)?;
        let node_name = NodeName::new(&format!("{robot}/{role}")).map_err(iox("node name"))?;
        let config = config_for(robot)?;
        // iceoryx2 removes dead nodes' resources when a node is made and when it goes: first
        // the half-made segments it would wait on for good, if any node is dead (`nodes.rs`)
        nodes::before_cleanup(&config);
        let node = NodeBuilder::new()
            .name(&node_name)
            // built-in defaults (no config-file lookup, and no warning about a missing one) but
            // for the root and the robot's node directory
            .config(&config)
            // ctrlc owns SIGINT/SIGTERM (iceoryx2-notes.md)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(iox("create node"))?;
        let bus = Self { node, robot: robot.to_string(), names };
        let dead = bus.cleanup_dead_nodes();
        if dead > 0 {
            tracing::info!(robot, dead, "removed the resources of dead processes");
        }
        Ok(bus)
    }

    /// The robot id.
    pub fn robot(&self) -> &str {
        &self.robot
    }

    /// The service names.
    pub fn names(&self) -> &ServiceNames {
        &self.names
    }

    fn service_name(name: &str) -> Result<ServiceName, BusError> {
        ServiceName::new(name).map_err(iox(format!("service name {name}")))
    }

    fn pubsub<T: core::fmt::Debug + ZeroCopySend>(
        &self,
        name: &str,
        history: usize,
        max_buffer: usize,
    ) -> Result<publish_subscribe::PortFactory<Svc, T, ()>, BusError> {
        self.pubsub_for(name, history, max_buffer, 8)
    }

    /// [`Bus::pubsub`] with at most `max_subscribers` (a service of large samples keeps it small).
    fn pubsub_for<T: core::fmt::Debug + ZeroCopySend>(
        &self,
        name: &str,
        history: usize,
        max_buffer: usize,
        max_subscribers: usize,
    ) -> Result<publish_subscribe::PortFactory<Svc, T, ()>, BusError> {
        let service_name = Self::service_name(name)?;
        // open_or_create can lose a race with a peer creating the same service: retry briefly
        let mut last = None;
        for _ in 0..50 {
            match self
                .node
                .service_builder(&service_name)
                .publish_subscribe::<T>()
                .max_publishers(1)
                .max_subscribers(max_subscribers)
                .history_size(history)
                .subscriber_max_buffer_size(max_buffer)
                .enable_safe_overflow(true)
                .open_or_create()
            {
                Ok(f) => return Ok(f),
                Err(e) => last = Some(e),
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Err(iox(format!("open service {name}"))(last))
    }

    fn event(&self, name: &str) -> Result<event::PortFactory<Svc>, BusError> {
        let service_name = Self::service_name(name)?;
        let mut last = None;
        for _ in 0..50 {
            match self.node.service_builder(&service_name).event().max_notifiers(4).max_listeners(8).open_or_create() {
                Ok(f) => return Ok(f),
                Err(e) => last = Some(e),
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Err(iox(format!("open event {name}"))(last))
    }

    fn publisher<T: core::fmt::Debug + ZeroCopySend>(
        &self,
        factory: &publish_subscribe::PortFactory<Svc, T, ()>,
        stream: &'static str,
        who: &'static str,
    ) -> Result<Publisher<Svc, T, ()>, BusError> {
        // a subscriber that stops reading (a dead or frozen peer) never holds up the loop: its
        // samples are dropped (the services overflow safely, and this makes it explicit)
        match factory
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .set_degradation_handler(degraded::handler(&self.robot, factory.name().as_str()))
            .create()
        {
            Ok(p) => Ok(p),
            Err(PublisherCreateError::ExceedsMaxSupportedPublishers) => {
                Err(BusError::AlreadyPublished { robot: self.robot.clone(), stream, who })
            }
            Err(e) => Err(iox(format!("create {stream} publisher"))(e)),
        }
    }

    /// A subscriber of `f` keeping at most `buffer` unread samples, with the degradation handler
    /// every port here has (`degraded.rs`); `what` names it in an error.
    fn subscriber<T: core::fmt::Debug + ZeroCopySend>(
        &self,
        f: &publish_subscribe::PortFactory<Svc, T, ()>,
        buffer: usize,
        what: &str,
    ) -> Result<Subscriber<Svc, T, ()>, BusError> {
        f.subscriber_builder()
            .set_degradation_handler(degraded::handler(&self.robot, f.name().as_str()))
            .buffer_size(buffer)
            .create()
            .map_err(iox(what))
    }

    /// `<robot>/snapshot`: 256 KiB samples, so few subscribers and a short buffer (a recorder
    /// and a tool or two; a snapshot every few seconds).
    fn snapshot_service(&self) -> Result<publish_subscribe::PortFactory<Svc, ControllerSnapshot, ()>, BusError> {
        self.pubsub_for(&format!("{}/snapshot", self.robot), 1, 2, 3)
    }

    /// The controller's snapshot publisher.
    pub fn snapshot_publisher(&self) -> Result<SnapshotPublisher, BusError> {
        let f = self.snapshot_service()?;
        Ok(SnapshotPublisher(self.publisher(&f, "snapshot", "controller")?))
    }

    /// A snapshot subscriber (the newest first: history 1).
    pub fn snapshot_subscriber(&self) -> Result<SnapshotSubscriber, BusError> {
        let f = self.snapshot_service()?;
        let s = self.subscriber(&f, 2, "create snapshot subscriber")?;
        Ok(SnapshotSubscriber(s))
    }

    /// The teleoperation publisher (the ROS 2 gateway with `--allow-teleop`; one per robot).
    pub fn teleop_publisher(&self) -> Result<TeleopPublisher, BusError> {
        let f = self.pubsub::<TeleopCommand>(&format!("{}/teleop", self.robot), 1, 4)?;
        Ok(TeleopPublisher(self.publisher(&f, "teleop", "ros2-gateway")?))
    }

    /// The controller's teleoperation subscriber (the newest few).
    pub fn teleop_subscriber(&self) -> Result<TeleopSubscriber, BusError> {
        let f = self.pubsub::<TeleopCommand>(&format!("{}/teleop", self.robot), 1, 4)?;
        let s = self.subscriber(&f, 4, "create teleop subscriber")?;
        Ok(TeleopSubscriber(s))
    }

    /// The robot-state publisher (the simulator or the bridge).
    pub fn state_publisher(&self) -> Result<StatePublisher, BusError> {
        let f = self.pubsub::<RobotState>(&self.names.state, 1, TAP_BUFFER)?;
        Ok(StatePublisher(self.publisher(&f, "state", "simulator or bridge")?))
    }

    /// A robot-state subscriber keeping at most `buffer` unread states (1: only the newest).
    pub fn state_subscriber(&self, buffer: usize) -> Result<StateSubscriber, BusError> {
        let f = self.pubsub::<RobotState>(&self.names.state, 1, TAP_BUFFER)?;
        Ok(StateSubscriber(self.subscriber(&f, buffer.clamp(1, TAP_BUFFER), "create state subscriber")?))
    }

    /// The command publisher: refused when another controller holds it.
    pub fn command_publisher(&self) -> Result<CommandPublisher, BusError> {
        let f = self.pubsub::<VelocityCommand>(&self.names.command, 0, TAP_BUFFER)?;
        Ok(CommandPublisher(self.publisher(&f, "command", "controller")?))
    }

    /// A command subscriber keeping at most `buffer` unread commands (the robot side: 8; a
    /// recorder: up to [`TAP_BUFFER`]).
    pub fn command_subscriber(&self, buffer: usize) -> Result<CommandSubscriber, BusError> {
        let f = self.pubsub::<VelocityCommand>(&self.names.command, 0, TAP_BUFFER)?;
        Ok(CommandSubscriber(self.subscriber(&f, buffer.clamp(1, TAP_BUFFER), "create command subscriber")?))
    }

    /// The telemetry publisher.
    pub fn telemetry_publisher(&self) -> Result<TelemetryPublisher, BusError> {
        let f = self.pubsub::<Telemetry>(&self.names.telemetry, 0, TAP_BUFFER)?;
        Ok(TelemetryPublisher(self.publisher(&f, "telemetry", "controller")?))
    }

    /// A telemetry subscriber buffering up to `buffer` samples.
    pub fn telemetry_subscriber(&self, buffer: usize) -> Result<TelemetrySubscriber, BusError> {
        let f = self.pubsub::<Telemetry>(&self.names.telemetry, 0, TAP_BUFFER)?;
        Ok(TelemetrySubscriber(self.subscriber(&f, buffer.clamp(1, TAP_BUFFER), "create telemetry subscriber")?))
    }

    /// The ranges publisher (the simulator or the bridge), one per robot.
    pub fn ranges_publisher(&self) -> Result<RangesPublisher, BusError> {
        let f = self.pubsub::<Ranges>(&self.names.ranges, 1, RANGES_BUFFER)?;
        Ok(RangesPublisher(self.publisher(&f, "ranges", "simulator or bridge")?))
    }

    /// A ranges subscriber keeping up to `buffer` unread periods (at most [`RANGES_BUFFER`]).
    pub fn ranges_subscriber(&self, buffer: usize) -> Result<RangesSubscriber, BusError> {
        let f = self.pubsub::<Ranges>(&self.names.ranges, 1, RANGES_BUFFER)?;
        Ok(RangesSubscriber(self.subscriber(&f, buffer.clamp(1, RANGES_BUFFER), "create ranges subscriber")?))
    }

    /// The diagnostics publisher (the bridge).
    pub fn diagnostics_publisher(&self) -> Result<DiagnosticsPublisher, BusError> {
        let f = self.pubsub::<Diagnostics>(&self.names.diagnostics, 1, TAP_BUFFER)?;
        Ok(DiagnosticsPublisher(self.publisher(&f, "diagnostics", "bridge")?))
    }

    /// A diagnostics subscriber buffering up to `buffer` samples.
    pub fn diagnostics_subscriber(&self, buffer: usize) -> Result<DiagnosticsSubscriber, BusError> {
        let f = self.pubsub::<Diagnostics>(&self.names.diagnostics, 1, TAP_BUFFER)?;
        Ok(DiagnosticsSubscriber(self.subscriber(&f, buffer.clamp(1, TAP_BUFFER), "create diagnostics subscriber")?))
    }

    /// How many subscribers the state service has (the plant waits for one in lock-step).
    pub fn state_subscriber_count(&self) -> Result<usize, BusError> {
        let f = self.pubsub::<RobotState>(&self.names.state, 1, TAP_BUFFER)?;
        Ok(f.dynamic_config().number_of_subscribers())
    }

    /// How many publishers the command service has (0: no controller connected).
    pub fn command_publisher_count(&self) -> Result<usize, BusError> {
        let f = self.pubsub::<VelocityCommand>(&self.names.command, 0, TAP_BUFFER)?;
        Ok(f.dynamic_config().number_of_publishers())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn service_names_come_from_the_robot_id() {
        let n = ServiceNames::for_robot("pioneer-2").unwrap();
        assert_eq!(n.state, "pioneer-2/state");
        assert_eq!(n.command, "pioneer-2/cmd");
        assert_eq!(n.telemetry, "pioneer-2/telemetry");
        for bad in ["", "a/b", "with space", &"x".repeat(49)] {
            assert!(matches!(ServiceNames::for_robot(bad), Err(BusError::RobotId(_))), "{bad:?}");
        }
    }
}
