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

/// Where POSIX shared memory lives (iceoryx2's segments and connections: `iox2_*`).
pub const SHM_DIR: &str = "/dev/shm";

/// How long a segment may stay half-made (created, not yet sized) before it counts as left
/// by a process that stopped or died between `shm_open` and `ftruncate`.
pub const UNFINISHED_AFTER: std::time::Duration = std::time::Duration::from_secs(2);

/// Removes the iceoryx2 segments in `dir` that a process created and never finished: empty
/// (size 0), still without the owner's read permission (iceoryx2 grants it once a segment is
/// initialized), and older than `min_age`. iceoryx2 0.10 waits without end to open such a
/// segment (its open loop treats a zero-sized mapping as "not yet" and has no timeout there),
/// and the removal of a dead peer's resources opens every connection of that peer: a tool
/// stopped or killed in the middle of connecting would hang every later cleanup (a new tool's
/// start, a process's exit, the janitor) for good. Nothing can use such a segment; a live
/// creator sizes it within microseconds. Returns how many were removed.
pub fn remove_unfinished_segments(dir: &std::path::Path, min_age: std::time::Duration) -> usize {
    use std::os::unix::fs::PermissionsExt;
    let Ok(entries) = std::fs::read_dir(dir) else { return 0 };
    let now = std::time::SystemTime::now();
    let mut removed = 0;
    for e in entries.flatten() {
        let name = e.file_name();
        if !name.to_str().is_some_and(|n| n.starts_with("iox2_")) {
            continue;
        }
        let Ok(meta) = e.metadata() else { continue };
        let unfinished = meta.is_file() && meta.len() == 0 && meta.permissions().mode() & 0o400 == 0;
        let old = meta.modified().ok().and_then(|m| now.duration_since(m).ok()).is_some_and(|a| a >= min_age);
        if unfinished && old && std::fs::remove_file(e.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// Whether a node of the node directory of `config` is dead (its resources left behind).
pub(super) fn any_dead(config: &iceoryx2::config::Config) -> bool {
    let mut dead = false;
    let _ = Node::<Svc>::list(config, |state| {
        dead |= matches!(state, NodeState::Dead(_));
        if dead {
            CallbackProgression::Stop
        } else {
            CallbackProgression::Continue
        }
    });
    dead
}

/// Before iceoryx2 removes dead nodes' resources on its own (a node made, a node dropped): the
/// half-made segments it would wait on for good, when there is a dead node to clean at all.
pub(super) fn before_cleanup(config: &iceoryx2::config::Config) {
    if any_dead(config) {
        remove_unfinished_segments(std::path::Path::new(SHM_DIR), UNFINISHED_AFTER);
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
        if listed.is_err() || dead.is_empty() {
            return 0;
        }
        // only then (a scan of the host's segments costs; dead peers are rare)
        let unfinished = remove_unfinished_segments(std::path::Path::new(SHM_DIR), UNFINISHED_AFTER);
        if unfinished > 0 {
            tracing::info!(robot = %self.robot, unfinished, "removed segments a stopped or dead process never finished");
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;
    use std::time::{Duration, SystemTime};

    #[test]
    fn only_old_empty_unreadable_iceoryx2_segments_are_removed() {
        let dir = std::env::temp_dir().join(format!("unfinished-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let old = SystemTime::now() - Duration::from_secs(10);
        let make = |name: &str, len: u64, mode: u32, at: SystemTime| {
            let p = dir.join(name);
            let f = std::fs::File::create(&p).unwrap();
            f.set_len(len).unwrap();
            f.set_modified(at).unwrap();
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).unwrap();
        };
        make("iox2_abc_1.connection", 0, 0o200, old); // left half-made: removed
        make("iox2_abc_2.connection", 0, 0o600, old); // initialized (readable), however empty
        make("iox2_abc_3.connection", 64, 0o200, old); // sized: its creator got further
        make("iox2_abc_4.connection", 0, 0o200, SystemTime::now()); // being made right now
        make("other_5", 0, 0o200, old); // not iceoryx2's
        assert_eq!(remove_unfinished_segments(&dir, Duration::from_secs(2)), 1);
        let mut left: Vec<String> =
            std::fs::read_dir(&dir).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect();
        left.sort();
        assert_eq!(left, ["iox2_abc_2.connection", "iox2_abc_3.connection", "iox2_abc_4.connection", "other_5"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
