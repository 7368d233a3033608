//! The controller's mission ports: the request server, the status, and the record the robot
//! side keeps. Requests are answered between control steps, a bounded number at a time, so a
//! flood of them can delay the next one but never a command.

use controller::node::ControlNode;
use runtime::bus::{MissionRecordPublisher, MissionServer, MissionStatusPublisher};
use runtime::{Bus, BusError};
use shared_types::mission::{MissionState, MissionStatus};
use tracing::{info, warn};

/// The ports.
pub struct MissionPorts {
    server: MissionServer,
    status: MissionStatusPublisher,
    record: MissionRecordPublisher,
    per_step: usize,
    last: (u64, u32),
}

impl MissionPorts {
    /// Opens them; takes up the record the robot side kept for `node`, if any (a restart).
    pub fn open(bus: &Bus, node: &mut ControlNode, per_step: usize) -> Result<MissionPorts, BusError> {
        let ports = MissionPorts {
            server: bus.mission_server()?,
            status: bus.mission_status_publisher()?,
            record: bus.mission_record_publisher()?,
            per_step,
            last: (0, u32::MAX),
        };
        if let Some(kept) = bus.kept_mission(std::time::Duration::from_secs(2))? {
            info!(
                mission = kept.mission_id,
                state = MissionState::from_code(kept.state).name(),
                "the robot side kept a mission: taking it up at its session's first state"
            );
            node.controller_mut().restore_mission(kept);
        }
        Ok(ports)
    }

    /// Answers the requests waiting (at most the per-step bound), then publishes the status
    /// and, when it changed, the record.
    pub fn serve(&mut self, node: &mut ControlNode, now: u64) -> Result<(), BusError> {
        self.server.serve(self.per_step, |req| {
            let r = node.handle_request(req);
            let state = MissionState::from_code(r.state).name();
            if r.accepted == 1 {
                info!(
                    request = req.request_id,
                    op = req.op,
                    mission = r.mission_id,
                    state,
                    "mission request taken {}",
                    r.reason.as_str()
                );
            } else {
                warn!(request = req.request_id, op = req.op, "mission request refused: {}", r.reason.as_str());
            }
            r
        })?;
        let st = node.mission_status(now);
        self.say(&st);
        self.status.send(st)?;
        if let Some(r) = node.take_mission_record(now) {
            self.record.send(*r)?;
        }
        Ok(())
    }

    /// Logs a mission's change of state.
    fn say(&mut self, st: &MissionStatus) {
        if (st.mission_id, st.state) == self.last {
            return;
        }
        self.last = (st.mission_id, st.state);
        let state = MissionState::from_code(st.state);
        let (id, reason) = (st.mission_id, st.reason.as_str());
        match state {
            MissionState::Failed => warn!(mission = id, "mission {id} failed: {reason}"),
            MissionState::Idle => info!("no mission: holding still"),
            s => info!(
                mission = id,
                name = st.name.as_str(),
                "mission {id} {}{}{reason}",
                s.name(),
                if reason.is_empty() { "" } else { ": " }
            ),
        }
    }
}
