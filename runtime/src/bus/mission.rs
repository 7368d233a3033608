//! The mission services of a robot:
//!
//! - `<robot>/mission`: request-response (iceoryx2's), the controller the one server, any tool a
//!   client (the `mission` CLI, the ROS 2 gateway). At most 16 clients with 2 requests each in
//!   flight; an overflowing client loses its oldest request, never blocks the controller.
//! - `<robot>/mission/status`: the mission in force and its progress, history 1, so a late tool
//!   sees it at once.
//! - `<robot>/mission/record` and `<robot>/mission/kept`: the controller hands the robot side
//!   the mission in force; the robot side keeps the newest and republishes it with history 1,
//!   so that a controller killed and restarted takes it up again.

use std::time::{Duration, Instant};

use iceoryx2::port::client::Client;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::server::Server;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::request_response;
use shared_types::mission::{MissionRecord, MissionReply, MissionRequest, MissionStatus};

use super::{degraded, iox, Bus, BusError, Svc};

type Factory = request_response::PortFactory<Svc, MissionRequest, (), MissionReply, ()>;

publisher_port!(MissionStatusPublisher, MissionStatus, "Publishes the mission status.");
subscriber_port!(MissionStatusSubscriber, MissionStatus, "Receives the mission status.");
publisher_port!(MissionRecordPublisher, MissionRecord, "Publishes a mission record (to keep, or kept).");
subscriber_port!(MissionRecordSubscriber, MissionRecord, "Receives mission records.");

/// The controller's side of `<robot>/mission`.
pub struct MissionServer {
    server: Server<Svc, MissionRequest, (), MissionReply, ()>,
}

impl MissionServer {
    /// Answers at most `max` waiting requests with `answer`; how many were answered.
    pub fn serve(
        &self,
        max: usize,
        mut answer: impl FnMut(&MissionRequest) -> MissionReply,
    ) -> Result<usize, BusError> {
        let mut n = 0;
        while n < max {
            let Some(active) = self.server.receive().map_err(iox("receive a mission request"))? else { break };
            let reply = answer(&active);
            // a client that left before its answer is not an error of ours
            let _ = active.send_copy(reply);
            n += 1;
        }
        Ok(n)
    }
}

/// A tool's side of `<robot>/mission`.
pub struct MissionClient {
    client: Client<Svc, MissionRequest, (), MissionReply, ()>,
    factory: Factory,
}

impl MissionClient {
    /// Whether a controller serves the missions.
    pub fn served(&self) -> bool {
        self.factory.dynamic_config().number_of_servers() > 0
    }

    /// Sends `req` without waiting for its answer (a snapshot request: the answer is the
    /// snapshot itself, on `<robot>/snapshot`).
    pub fn ask(&self, req: &MissionRequest) -> Result<(), BusError> {
        self.client.send_copy(*req).map(drop).map_err(iox("send a request"))
    }

    /// Sends `req` and waits up to `timeout` for its answer (`None`: no answer in time).
    pub fn request(&self, req: &MissionRequest, timeout: Duration) -> Result<Option<MissionReply>, BusError> {
        let pending = self.client.send_copy(*req).map_err(iox("send a mission request"))?;
        let until = Instant::now() + timeout;
        while Instant::now() < until {
            if let Some(r) = pending.receive().map_err(iox("receive a mission reply"))? {
                return Ok(Some(*r));
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Ok(None)
    }
}

/// What the robot side does for the missions: it keeps the controller's newest record.
pub struct MissionKeeper {
    records: MissionRecordSubscriber,
    kept: MissionRecordPublisher,
}

impl MissionKeeper {
    /// Republishes the newest record the controller sent, if any came, and hands the kept one
    /// to a controller that just subscribed (its history); whether a new one came.
    pub fn pump(&self) -> Result<bool, BusError> {
        let (newest, _) = self.records.latest()?;
        if let Some(r) = newest {
            self.kept.send(r)?;
        }
        self.kept.update_connections()?;
        Ok(newest.is_some())
    }
}

impl Bus {
    fn mission_service(&self) -> Result<Factory, BusError> {
        let name = Self::service_name(&format!("{}/mission", self.robot))?;
        let mut last = None;
        for _ in 0..50 {
            match self
                .node
                .service_builder(&name)
                .request_response::<MissionRequest, MissionReply>()
                .max_servers(1)
                .max_clients(16)
                .max_active_requests_per_client(2)
                .max_response_buffer_size(2)
                .enable_safe_overflow_for_requests(true)
                .enable_safe_overflow_for_responses(true)
                .open_or_create()
            {
                Ok(f) => return Ok(f),
                Err(e) => last = Some(e),
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Err(iox("open the mission service")(last))
    }

    /// The controller's mission server: refused when another controller serves this robot.
    pub fn mission_server(&self) -> Result<MissionServer, BusError> {
        let f = self.mission_service()?;
        let server = f
            .server_builder()
            .set_request_degradation_handler(degraded::handler(&self.robot, "mission requests"))
            .set_response_degradation_handler(degraded::handler(&self.robot, "mission replies"))
            .create()
            .map_err(|e| match e {
                iceoryx2::service::port_factory::server::ServerCreateError::ExceedsMaxSupportedServers => {
                    BusError::AlreadyPublished { robot: self.robot.clone(), stream: "mission", who: "controller" }
                }
                e => iox("create the mission server")(e),
            })?;
        Ok(MissionServer { server })
    }

    /// A mission client.
    pub fn mission_client(&self) -> Result<MissionClient, BusError> {
        let factory = self.mission_service()?;
        let client = factory
            .client_builder()
            .set_request_degradation_handler(degraded::handler(&self.robot, "mission requests"))
            .set_response_degradation_handler(degraded::handler(&self.robot, "mission replies"))
            .create()
            .map_err(iox("create a mission client"))?;
        Ok(MissionClient { client, factory })
    }

    /// The mission status publisher (the controller).
    pub fn mission_status_publisher(&self) -> Result<MissionStatusPublisher, BusError> {
        let f = self.pubsub::<MissionStatus>(&format!("{}/mission/status", self.robot), 1, 16)?;
        Ok(MissionStatusPublisher(self.publisher(&f, "mission status", "controller")?))
    }

    /// A mission status subscriber (the newest first: history 1).
    pub fn mission_status_subscriber(&self) -> Result<MissionStatusSubscriber, BusError> {
        let f = self.pubsub::<MissionStatus>(&format!("{}/mission/status", self.robot), 1, 16)?;
        let s = self.subscriber(&f, 16, "create mission status subscriber")?;
        Ok(MissionStatusSubscriber(s))
    }

    /// The controller's records for the robot side to keep.
    pub fn mission_record_publisher(&self) -> Result<MissionRecordPublisher, BusError> {
        let f = self.pubsub::<MissionRecord>(&format!("{}/mission/record", self.robot), 1, 2)?;
        Ok(MissionRecordPublisher(self.publisher(&f, "mission record", "controller")?))
    }

    /// The robot side's keeper of the controller's records.
    pub fn mission_keeper(&self) -> Result<MissionKeeper, BusError> {
        let f = self.pubsub::<MissionRecord>(&format!("{}/mission/record", self.robot), 1, 2)?;
        let records = MissionRecordSubscriber(self.subscriber(&f, 2, "create mission record subscriber")?);
        let k = self.pubsub::<MissionRecord>(&format!("{}/mission/kept", self.robot), 1, 2)?;
        let kept = MissionRecordPublisher(self.publisher(&k, "kept mission", "simulator or bridge")?);
        // "nothing kept" (next id 0: a controller's record always has one) first: a controller starting beside a fresh robot side
        // gets an answer at once rather than waiting out its patience for a history
        kept.send(MissionRecord::default())?;
        Ok(MissionKeeper { records, kept })
    }

    /// The kept record, as a restarted controller reads it (waits up to `wait` for the keeper's
    /// history to arrive; the keeper always holds one, "nothing kept" having next id 0, so
    /// the wait is long only when the robot side is stalled).
    pub fn kept_mission(&self, wait: Duration) -> Result<Option<Box<MissionRecord>>, BusError> {
        let k = self.pubsub::<MissionRecord>(&format!("{}/mission/kept", self.robot), 1, 2)?;
        if k.dynamic_config().number_of_publishers() == 0 {
            return Ok(None);
        }
        let sub = MissionRecordSubscriber(self.subscriber(&k, 2, "create kept mission subscriber")?);
        let until = Instant::now() + wait;
        loop {
            let (newest, _) = sub.latest()?;
            if let Some(r) = newest {
                return Ok((r.next_id != 0).then(|| Box::new(r)));
            }
            if Instant::now() >= until {
                return Ok(None);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}
