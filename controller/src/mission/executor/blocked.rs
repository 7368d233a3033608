//! A mission the collision guard holds up: blocked while the guard slows or stops the robot
//! (its time ramps to rest, as on pause), resumed once the way has been clear for
//! `blocked_clear_s`, failed after `blocked_fail_s` with the reason.

use shared_types::messages::{GuardStatus, GUARD_BUMPER, GUARD_STOPPED, GUARD_UNKNOWN};

use super::*;

/// A mission the collision guard holds up.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub(super) struct Blocked {
    since: f64,
    clear_since: Option<f64>,
    pub(super) why: Text,
    /// Which of the guard's reasons `why` says (bumper, stopped, unknown, slowed).
    cause: u8,
}

/// The guard's reason, as a rank: a bumper, an obstacle within the standoff, an unknown sector,
/// a slow-down.
fn guard_cause(g: &GuardStatus) -> u8 {
    if g.flags & GUARD_BUMPER != 0 {
        4
    } else if g.flags & GUARD_STOPPED != 0 {
        3
    } else if g.flags & GUARD_UNKNOWN != 0 {
        2
    } else {
        1
    }
}

/// Why the guard holds the robot, in words (made once, when the mission becomes blocked).
fn guard_reason(g: &GuardStatus) -> String {
    if g.flags & GUARD_BUMPER != 0 {
        "bumper pressed".into()
    } else if g.flags & GUARD_STOPPED != 0 {
        format!("obstacle {:.2} m ahead", g.clearance_m)
    } else if g.flags & GUARD_UNKNOWN != 0 {
        "sonar sector unknown: speed capped".into()
    } else {
        format!("slowed: obstacle {:.2} m ahead", g.clearance_m)
    }
}

impl Missions {
    /// After the step at `t`: the collision guard's verdict on the period that ended. An active
    /// mission it limited or stopped is blocked (its time ramps to rest, as on pause); a blocked
    /// one resumes once the way has been clear for `blocked_clear_s`, and a runtime mission
    /// fails when blocked for `blocked_fail_s` (the scenario's trajectory waits, as it never
    /// fails).
    pub fn guarded(&mut self, t: f64, guard: GuardStatus) {
        let cfg = self.cfg;
        let slope = match &self.current {
            Some(c) => self.slope(c),
            None => return,
        };
        let Some(c) = &mut self.current else { return };
        if c.stopping.is_some() {
            return;
        }
        let intervened = guard.intervened();
        match (c.state, c.blocked.as_mut()) {
            (MissionState::Active, _) if intervened => {
                c.time.ramp_to(t, 0.0, slope);
                c.state = MissionState::Blocked;
                let (why, cause) = (Text::new(&guard_reason(&guard)), guard_cause(&guard));
                c.blocked = Some(Blocked { since: t, clear_since: None, why, cause });
                self.record_due = true;
            }
            (MissionState::Blocked, Some(b)) => {
                if intervened {
                    b.clear_since = None;
                    // the reason is told again when it changes (made then, not every period)
                    let cause = guard_cause(&guard);
                    if cause != b.cause {
                        (b.why, b.cause) = (Text::new(&guard_reason(&guard)), cause);
                    }
                } else if t - *b.clear_since.get_or_insert(t) >= cfg.blocked_clear_s {
                    c.time.ramp_to(t, 1.0, slope);
                    c.state = MissionState::Active;
                    c.blocked = None;
                    // the error and stall clocks start afresh
                    (c.high_since, c.stall_since) = (None, None);
                    self.record_due = true;
                    return;
                }
                let blocked_for = t - b.since;
                if blocked_for >= cfg.blocked_fail_s && !c.scenario {
                    let why = format!("blocked for {blocked_for:.1} s by the collision guard: {}", b.why.as_str());
                    self.end(MissionState::Failed, &why);
                }
            }
            (MissionState::Blocked, None) => {
                // restored from a record: blocked from now
                let (why, cause) = (Text::new(&guard_reason(&guard)), guard_cause(&guard));
                c.blocked = Some(Blocked { since: t, clear_since: None, why, cause });
            }
            _ => {}
        }
    }
}
