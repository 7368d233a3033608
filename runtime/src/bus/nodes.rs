//! A robot's nodes: who is connected (alive or dead), the roles a robot has one process for
//! and their claims, and the removal of dead peers' resources (the janitor's job).

use iceoryx2::node::{NodeDetails, NodeView};
use iceoryx2::prelude::*;

use super::{iox, Bus, BusError, Svc};

/// Whether a node of this robot is alive.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Peer {
    /// The node name, `<robot>/<role>`.
    pub name: String,
    /// Alive (false: died without cleaning up).
    pub alive: bool,
    /// The process that made it.
    pub pid: Option<i32>,
    /// The node's unique id.
    pub id: u128,
}

/// The roles a robot has one process for: a second one is refused before it starts anything.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The robot side: `plant-sim` or `bridge-serial` (one of them per robot).
    RobotSide,
    /// `controller`.
    Controller,
    /// `recorder`.
    Recorder,
}

impl Role {
    /// The node roles (`<robot>/<role>`) that hold it.
    pub fn holders(self) -> &'static [&'static str] {
        match self {
            Role::RobotSide => &["plant-sim", "bridge-serial"],
            Role::Controller => &["controller"],
            Role::Recorder => &["recorder"],
        }
    }

    /// What it is called in an error.
    pub fn name(self) -> &'static str {
        match self {
            Role::RobotSide => "robot side (plant-sim or bridge-serial)",
            Role::Controller => "controller",
            Role::Recorder => "recorder",
        }
    }
}

impl Bus {
    /// Removes the resources of this robot's dead nodes (`<robot>/...`; another robot's are its
    /// own processes' business); returns how many were cleaned.
    pub fn cleanup_dead_nodes(&self) -> u64 {
        let prefix = format!("{}/", self.robot);
        let mut dead = vec![];
        let listed = Node::<Svc>::list(self.node.config(), |state| {
            if let NodeState::Dead(v) = state {
                if v.details().as_ref().is_some_and(|d| d.name().to_string().starts_with(&prefix)) {
                    dead.push(v);
                }
            }
            CallbackProgression::Continue
        });
        if listed.is_err() {
            return 0;
        }
        // a process's janitor node dies with it: it is removed, but the process counts once
        let mut processes = 0;
        for v in dead {
            let janitor = v.details().as_ref().is_some_and(|d| d.name().to_string().ends_with("-janitor"));
            if v.try_remove_stale_resources().is_ok() && !janitor {
                processes += 1;
            }
        }
        processes
    }

    /// The nodes of this robot that iceoryx2 knows, alive or dead.
    pub fn peers(&self) -> Result<Vec<Peer>, BusError> {
        let prefix = format!("{}/", self.robot);
        let mut out = vec![];
        let name_of = |d: &Option<NodeDetails>| d.as_ref().map(|d| d.name().to_string());
        Node::<Svc>::list(self.node.config(), |state| {
            let (name, alive, id) = match &state {
                NodeState::Alive(v) => (name_of(v.details()), true, Some(*v.id())),
                NodeState::Dead(v) => (name_of(v.details()), false, Some(*v.id())),
                _ => (None, false, None),
            };
            if let (Some(n), Some(id)) = (name.filter(|n| n.starts_with(&prefix)), id) {
                let pid = id.pid::<Svc>().ok().map(|p| p.value());
                out.push(Peer { name: n, alive, pid, id: id.value() });
            }
            CallbackProgression::Continue
        })
        .map_err(iox("list nodes"))?;
        Ok(out)
    }

    /// The live process (other than this one) that holds `role` for this robot, if any.
    pub fn holder(&self, role: Role) -> Result<Option<Peer>, BusError> {
        let me = self.node.id().value();
        let names: Vec<String> = role.holders().iter().map(|r| format!("{}/{r}", self.robot)).collect();
        Ok(self.peers()?.into_iter().find(|p| p.alive && p.id != me && names.contains(&p.name)))
    }

    /// Refuses to go on when another live process holds `role` for this robot, naming it.
    pub fn claim(&self, role: Role) -> Result<(), BusError> {
        match self.holder(role)? {
            Some(p) => {
                Err(BusError::RoleTaken { robot: self.robot.clone(), role: role.name(), holder: p.name, pid: p.pid })
            }
            None => Ok(()),
        }
    }
}
