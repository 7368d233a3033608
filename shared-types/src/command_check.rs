//! What the process that talks to the wheels (plant-sim, the bridge) makes of a command before
//! any limit is applied: the one rule both apply, so a simulated and a real robot refuse the
//! same commands.
//!
//! - A stop (both components zero) is always obeyed, whatever else is wrong with it.
//! - Non-finite: a stop (as the limits always treated it).
//! - Implausible: beyond `bound_factor` times a velocity limit (default twice). No controller
//!   asks for that; a bug or a stray publisher does. It is a fault: the robot is brought to
//!   rest along its deceleration limits, and only a plausible command moves it again. Within
//!   the bound the limits clamp, as they always did.
//! - Stamped before the state it answers, or ahead of the receiver's clock by more than a
//!   period: a command from another clock or a replayed one. Dropped and counted.

use crate::config::Limits;
use crate::VelocityCommand;

/// The verdict on one command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Judgement {
    /// Take it (the limits still apply).
    Plausible,
    /// A component is NaN or infinite: a stop.
    NonFinite,
    /// Beyond the plausibility bound: a fault, the robot stops.
    Implausible,
    /// Stamped before the state it answers: dropped.
    StampedBeforeState,
    /// Stamped ahead of the receiver's clock by more than a period: dropped.
    StampedAhead,
}

/// The rule's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandRules {
    /// |u| limit [m/s].
    pub u_max: f64,
    /// |w| limit [rad/s].
    pub w_max: f64,
    /// A command beyond this times a limit is implausible.
    pub bound_factor: f64,
    /// A stamp this far ahead of the receiver's clock is refused [ns] (one period).
    pub ahead_ns: u64,
}

impl CommandRules {
    /// The rule for `limits`, with the plausibility bound and the period.
    pub fn new(limits: &Limits, bound_factor: f64, period_ns: u64) -> Self {
        Self { u_max: limits.u_max, w_max: limits.w_max, bound_factor, ahead_ns: period_ns }
    }

    /// The verdict on `cmd`, received at `now_ns`, answering a state published at
    /// `state_published_ns` (when the receiver knows it).
    pub fn judge(&self, cmd: &VelocityCommand, state_published_ns: Option<u64>, now_ns: u64) -> Judgement {
        let (u, w) = (cmd.u_ref, cmd.w_ref);
        if u == 0.0 && w == 0.0 {
            return Judgement::Plausible;
        }
        if !(u.is_finite() && w.is_finite()) {
            return Judgement::NonFinite;
        }
        if u.abs() > self.bound_factor * self.u_max || w.abs() > self.bound_factor * self.w_max {
            return Judgement::Implausible;
        }
        if cmd.timestamp_ns > now_ns.saturating_add(self.ahead_ns) {
            return Judgement::StampedAhead;
        }
        if state_published_ns.is_some_and(|p| cmd.timestamp_ns < p) {
            return Judgement::StampedBeforeState;
        }
        Judgement::Plausible
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn rules() -> CommandRules {
        CommandRules::new(&Limits { u_max: 0.75, w_max: 1.745, du_max: 0.3, dw_max: 1.745 }, 2.0, 100 * MS)
    }

    fn cmd(at: u64, u: f64, w: f64) -> VelocityCommand {
        VelocityCommand { timestamp_ns: at, seq: 1, state_seq: 1, u_ref: u, w_ref: w }
    }

    #[test]
    fn absurd_commands_are_faults_and_within_the_bound_the_limits_clamp() {
        let r = rules();
        let now = 1000 * MS;
        for (u, w) in [(1e308, 0.0), (-f64::MAX, 0.0), (0.0, 3.6), (1.51, 0.0)] {
            assert_eq!(r.judge(&cmd(now, u, w), Some(now - MS), now), Judgement::Implausible, "{u} {w}");
        }
        for (u, w) in [(1.5, 0.0), (0.75, -3.49), (0.1, 0.2)] {
            assert_eq!(r.judge(&cmd(now, u, w), Some(now - MS), now), Judgement::Plausible, "{u} {w}");
        }
        assert_eq!(r.judge(&cmd(now, f64::NAN, 0.0), None, now), Judgement::NonFinite);
    }

    #[test]
    fn stamps_from_another_clock_are_refused_but_a_stop_is_always_obeyed() {
        let r = rules();
        let now = 1000 * MS;
        assert_eq!(r.judge(&cmd(0, 0.2, 0.0), Some(now - 50 * MS), now), Judgement::StampedBeforeState);
        assert_eq!(r.judge(&cmd(u64::MAX, 0.2, 0.0), Some(now - 50 * MS), now), Judgement::StampedAhead);
        assert_eq!(r.judge(&cmd(now + 100 * MS, 0.2, 0.0), None, now), Judgement::Plausible, "within a period");
        assert_eq!(r.judge(&cmd(u64::MAX, 0.0, 0.0), Some(now), now), Judgement::Plausible, "a stop");
        assert_eq!(r.judge(&cmd(0, 0.0, 0.0), Some(now), now), Judgement::Plausible, "a stop");
    }
}
