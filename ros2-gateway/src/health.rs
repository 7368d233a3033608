//! What `diagnostics` (`diagnostic_msgs/DiagnosticArray`) and `mission_status` report: the
//! robot link (the robot side's [`Diagnostics`]), the control loop (state-to-command latency
//! percentiles, states left unanswered, the estimates theta^ and the clamped steps, from the
//! commands and the [`Telemetry`]), the mission in force, and the gateway's own counts (paths
//! taken and refused, messages dropped). Fed message by message; read once a second.

use runtime::monitor::Latency;
use shared_types::messages::{DIAG_ESTOP, DIAG_STALLED};
use shared_types::mission::{MissionKind, MissionState, MissionStatus};
use shared_types::{Diagnostics, RobotState, Telemetry, VelocityCommand};

use crate::msgs::{level, DiagnosticArray, DiagnosticStatus, Header, KeyValue, Time};

/// States remembered to match the commands that answer them.
const RING: usize = 32;

/// The gateway's own counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GatewayCounts {
    /// Paths sent on as missions and accepted.
    pub paths_accepted: u64,
    /// Paths refused (by the gateway or the controller).
    pub paths_refused: u64,
    /// Paths dropped unread because they came faster than one per loop.
    pub paths_dropped: u64,
    /// ROS 2 messages that could not be published.
    pub publish_errors: u64,
    /// Operator commands passed to the controller (teleoperation).
    pub teleop_sent: u64,
    /// Operator commands refused (not finite, or undecodable).
    pub teleop_refused: u64,
    /// Operator commands overtaken by a newer one within one poll.
    pub teleop_dropped: u64,
    /// The follow_path action's.
    pub action: crate::follow_path::ActionCounts,
    /// Transforms of `/tf` and `/tf_static` not kept (not finite, a frame to itself, too many
    /// frames).
    pub tf_refused: u64,
}

/// The accumulated figures.
pub struct Health {
    robot: String,
    ring: [(u64, u64, bool); RING],
    latency: Latency,
    states: u64,
    unanswered: u64,
    telemetry: Option<Telemetry>,
    link: Option<Diagnostics>,
    mission: Option<MissionStatus>,
    /// The gateway's counts.
    pub counts: GatewayCounts,
    /// The last refusal (a path the gateway or the controller would not take).
    pub last_refusal: String,
}

impl Health {
    /// Nothing seen yet.
    pub fn new(robot: &str) -> Health {
        Health {
            robot: robot.into(),
            ring: [(u64::MAX, 0, false); RING],
            latency: Latency::new(),
            states: 0,
            unanswered: 0,
            telemetry: None,
            link: None,
            mission: None,
            counts: GatewayCounts::default(),
            last_refusal: String::new(),
        }
    }

    /// A state came.
    pub fn on_state(&mut self, s: &RobotState) {
        let slot = &mut self.ring[(s.seq % RING as u64) as usize];
        if slot.0 != u64::MAX && !slot.2 {
            self.unanswered += 1;
        }
        *slot = (s.seq, s.timestamp_ns, false);
        self.states += 1;
    }

    /// A command came: its latency from the state it answers, if that is remembered.
    pub fn on_command(&mut self, c: &VelocityCommand) {
        let slot = &mut self.ring[(c.state_seq % RING as u64) as usize];
        if slot.0 == c.state_seq && !slot.2 {
            slot.2 = true;
            self.latency.record_ns(c.timestamp_ns.saturating_sub(slot.1));
        }
    }

    /// Telemetry came.
    pub fn on_telemetry(&mut self, t: &Telemetry) {
        self.telemetry = Some(*t);
    }

    /// The robot side's diagnostics came.
    pub fn on_link(&mut self, d: &Diagnostics) {
        self.link = Some(*d);
    }

    /// A mission status came.
    pub fn on_mission(&mut self, m: &MissionStatus) {
        self.mission = Some(*m);
    }

    /// The mission status as a `DiagnosticStatus` (what `mission_status` carries), if one came.
    pub fn mission_status(&self) -> Option<DiagnosticStatus> {
        let m = self.mission.as_ref()?;
        let state = MissionState::from_code(m.state);
        let lvl = match state {
            MissionState::Failed => level::ERROR,
            MissionState::Paused | MissionState::Cancelled | MissionState::Blocked => level::WARN,
            _ => level::OK,
        };
        Some(DiagnosticStatus {
            level: lvl,
            name: format!("{}: mission", self.robot),
            message: if m.reason.as_str().is_empty() {
                state.name().to_string()
            } else {
                format!("{}: {}", state.name(), m.reason.as_str())
            },
            hardware_id: self.robot.clone(),
            values: vec![
                kv("id", m.mission_id),
                kv("state", state.name()),
                kv("kind", MissionKind::name(m.kind)),
                kv("name", m.name.as_str()),
                kv("queued", m.queued),
                kv("fraction", format!("{:.4}", m.fraction)),
                kv("dist_error_m", format!("{:.4}", m.dist_error_m)),
                kv("mean_dist_error_m", format!("{:.4}", m.mean_dist_error_m)),
                kv("time_left_s", format!("{:.2}", m.time_left_s)),
                kv("elapsed_s", format!("{:.2}", m.elapsed_s)),
                kv("reason", m.reason.as_str()),
            ],
        })
    }

    /// The array `diagnostics` carries, stamped `stamp`.
    pub fn array(&self, stamp: Time) -> DiagnosticArray {
        let mut status = vec![self.link_status(), self.control_status(), self.gateway_status()];
        status.extend(self.mission_status());
        DiagnosticArray { header: Header { stamp, frame_id: String::new() }, status }
    }

    fn link_status(&self) -> DiagnosticStatus {
        let name = format!("{}: robot link", self.robot);
        let Some(d) = &self.link else {
            return DiagnosticStatus {
                level: level::STALE,
                name,
                message: "no diagnostics from the robot side yet".into(),
                hardware_id: self.robot.clone(),
                values: vec![],
            };
        };
        let (lvl, message) = match () {
            _ if d.flags & DIAG_ESTOP != 0 => (level::ERROR, "e-stop pressed"),
            _ if d.flags & DIAG_STALLED != 0 => (level::WARN, "a wheel is stalled"),
            _ if d.link_state != 4 && d.packets > 0 => (level::WARN, "not connected"),
            _ => (level::OK, "ok"),
        };
        DiagnosticStatus {
            level: lvl,
            name,
            message: message.into(),
            hardware_id: self.robot.clone(),
            values: vec![
                kv("link_state", d.link_state),
                kv("battery_v", format!("{:.2}", d.battery_v)),
                kv("flags", format!("{:#x}", d.flags)),
                kv("packets", d.packets),
                kv("bad_checksum", d.bad_checksum),
                kv("link_losses", d.link_losses),
                kv("stale_commands", d.stale_commands),
                kv("implausible_commands", d.implausible_commands),
                kv("misstamped_commands", d.misstamped_commands),
            ],
        }
    }

    fn control_status(&self) -> DiagnosticStatus {
        let name = format!("{}: control loop", self.robot);
        let mut values = vec![
            kv("states", self.states),
            kv("unanswered_states", self.unanswered),
            kv("latency_p50_us", format!("{:.1}", self.latency.q_us(0.5))),
            kv("latency_p99_us", format!("{:.1}", self.latency.q_us(0.99))),
            kv("latency_max_us", format!("{:.1}", self.latency.max_us())),
        ];
        let (lvl, message) = match &self.telemetry {
            None => (level::STALE, "no telemetry from the controller yet".to_string()),
            Some(t) => {
                for (i, th) in t.theta_hat.iter().enumerate() {
                    values.push(kv(&format!("theta_hat_{}", i + 1), format!("{th:.6e}")));
                }
                values.push(kv("dist_error_m", format!("{:.4}", t.dist_error)));
                values.push(kv("saturated_steps", t.saturated_steps));
                let share = if self.states > 0 { t.saturated_steps as f64 / self.states as f64 } else { 0.0 };
                if share > 0.2 {
                    (level::WARN, format!("{:.0}% of the steps clamped to a limit", share * 100.0))
                } else {
                    (level::OK, "ok".to_string())
                }
            }
        };
        DiagnosticStatus { level: lvl, name, message, hardware_id: self.robot.clone(), values }
    }

    fn gateway_status(&self) -> DiagnosticStatus {
        let c = &self.counts;
        DiagnosticStatus {
            level: if c.paths_refused + c.action.goals_invalid > 0 { level::WARN } else { level::OK },
            name: format!("{}: ros2 gateway", self.robot),
            message: if self.last_refusal.is_empty() {
                "ok".into()
            } else {
                format!("last path refused: {}", self.last_refusal)
            },
            hardware_id: self.robot.clone(),
            values: vec![
                kv("paths_accepted", c.paths_accepted),
                kv("paths_refused", c.paths_refused),
                kv("paths_dropped", c.paths_dropped),
                kv("publish_errors", c.publish_errors),
                kv("teleop_sent", c.teleop_sent),
                kv("teleop_refused", c.teleop_refused),
                kv("teleop_dropped", c.teleop_dropped),
                kv("goals_taken", c.action.goals_taken),
                kv("goals_invalid", c.action.goals_invalid),
                kv("goals_superseded", c.action.goals_superseded),
                kv("action_malformed", c.action.malformed),
                kv("cancels", c.action.cancels),
                kv("action_send_errors", c.action.send_errors),
                kv("reanchors", c.action.reanchors),
                kv("tf_refused", c.tf_refused),
            ],
        }
    }
}

fn kv(key: &str, value: impl ToString) -> KeyValue {
    KeyValue { key: key.into(), value: value.to_string() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latency_and_unanswered_states_are_counted() {
        let mut h = Health::new("r");
        for seq in 1..=100u64 {
            h.on_state(&RobotState { seq, timestamp_ns: seq * 1_000_000, ..Default::default() });
            if seq % 10 != 0 {
                h.on_command(&VelocityCommand {
                    state_seq: seq,
                    timestamp_ns: seq * 1_000_000 + 200_000,
                    ..Default::default()
                });
            }
        }
        // a duplicate answer is not counted twice
        h.on_command(&VelocityCommand { state_seq: 99, timestamp_ns: 99_000_000 + 900_000, ..Default::default() });
        assert_eq!(h.latency.count(), 90);
        assert!((h.latency.q_us(0.5) - 200.0).abs() < 1.0);
        // the states pushed out of the ring unanswered (those of the last RING are not judged yet)
        assert_eq!(h.unanswered, (100 - RING as u64) / 10);
        let a = h.array(Time::default());
        assert_eq!(a.status.len(), 3, "no mission yet");
        assert_eq!(a.status[0].level, level::STALE);
    }
}
