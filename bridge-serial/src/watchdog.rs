//! The bridge's own safety layer (DESIGN.md layer 2), independent of the firmware's: what the
//! robot may be told, whatever the controller sends.
//!
//! - A command watchdog: no fresh command within the timeout (default 300 ms) -> stop.
//! - Stale commands (answering a state older than the previous one) and commands answering a
//!   state never published are dropped; a stop is always obeyed.
//! - A command with any non-finite component is a stop (both components zero, then ramped down
//!   at the acceleration limits like any other setpoint).
//! - Limits: every setpoint is clamped to the configured velocity limits and its change per
//!   second to the acceleration limits, so a jump in the command becomes a ramp on the wheels.

/// Velocity and acceleration limits in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// |u| [m/s].
    pub u_max: f64,
    /// |w| [rad/s].
    pub w_max: f64,
    /// |u'| [m/s^2].
    pub du_max: f64,
    /// |w'| [rad/s^2].
    pub dw_max: f64,
}

/// What to do with an incoming command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// Send this setpoint (u [m/s], w [rad/s]), already limited.
    Send(f64, f64),
    /// Dropped: it answers state `answers` while `current` is the newest published (older than
    /// the previous one, or newer than any published).
    Stale {
        /// The state it answers.
        answers: u64,
        /// The newest state.
        current: u64,
    },
}

/// The watchdog, the stale filter and the limiter.
#[derive(Debug, Clone)]
pub struct CommandGuard {
    limits: Limits,
    timeout_ns: u64,
    last_cmd_ns: Option<u64>,
    last_sent: (f64, f64),
    last_sent_ns: Option<u64>,
    stopped: bool,
    stale: u64,
}

impl CommandGuard {
    /// A guard with `limits` and a command timeout.
    pub fn new(limits: Limits, timeout_ns: u64) -> Self {
        Self {
            limits,
            timeout_ns,
            last_cmd_ns: None,
            last_sent: (0.0, 0.0),
            last_sent_ns: None,
            stopped: true,
            stale: 0,
        }
    }

    /// Commands dropped as stale so far.
    pub fn stale_count(&self) -> u64 {
        self.stale
    }

    /// Whether the robot is held stopped (no fresh command).
    pub fn stopped(&self) -> bool {
        self.stopped
    }

    /// A command (u_ref, w_ref) answering state `answers` arrived at `now`; `current` is the
    /// newest state published.
    pub fn command(&mut self, now: u64, u_ref: f64, w_ref: f64, answers: u64, current: u64) -> Verdict {
        let is_stop = u_ref == 0.0 && w_ref == 0.0;
        if !is_stop && (answers.saturating_add(1) < current || answers > current) {
            self.stale += 1;
            return Verdict::Stale { answers, current };
        }
        self.last_cmd_ns = Some(now);
        self.stopped = false;
        let (u, w) = self.limit(now, u_ref, w_ref);
        Verdict::Send(u, w)
    }

    /// The command in force, limited again at `now` (the collision guard changed its verdict
    /// on new ranges): the setpoint to send, ramped; none while the robot is held stopped. The
    /// command timeout is not renewed.
    pub fn resend(&mut self, now: u64, u_ref: f64, w_ref: f64) -> Option<(f64, f64)> {
        (!self.stopped).then(|| self.limit(now, u_ref, w_ref))
    }

    /// The setpoint last sent (u [m/s], w [rad/s]).
    pub fn last_sent(&self) -> (f64, f64) {
        self.last_sent
    }

    fn limit(&mut self, now: u64, u_ref: f64, w_ref: f64) -> (f64, f64) {
        let l = &self.limits;
        let (u_ref, w_ref) = if u_ref.is_finite() && w_ref.is_finite() { (u_ref, w_ref) } else { (0.0, 0.0) };
        let mut u = u_ref.clamp(-l.u_max, l.u_max);
        let mut w = w_ref.clamp(-l.w_max, l.w_max);
        if let Some(t) = self.last_sent_ns {
            let dt = now.saturating_sub(t) as f64 * 1e-9;
            let (pu, pw) = self.last_sent;
            // the ramp's sum can round one ulp past the limit it approaches: clamp it again
            u = (pu + (u - pu).clamp(-l.du_max * dt, l.du_max * dt)).clamp(-l.u_max, l.u_max);
            w = (pw + (w - pw).clamp(-l.dw_max * dt, l.dw_max * dt)).clamp(-l.w_max, l.w_max);
        }
        self.last_sent = (u, w);
        self.last_sent_ns = Some(now);
        (u, w)
    }

    /// When the command in force goes stale (the caller wakes then to call [`check`](Self::check)).
    pub fn deadline(&self) -> Option<u64> {
        match self.last_cmd_ns {
            Some(t) if !self.stopped => Some(t.saturating_add(self.timeout_ns).saturating_add(1)),
            _ => None,
        }
    }

    /// Checks the timeout at `now`: returns the silence [ns] once when the robot must be
    /// stopped (the caller sends a zero setpoint and logs it).
    pub fn check(&mut self, now: u64) -> Option<u64> {
        let last = self.last_cmd_ns?;
        let silent = now.saturating_sub(last);
        if !self.stopped && silent > self.timeout_ns {
            self.stopped = true;
            self.last_sent = (0.0, 0.0);
            self.last_sent_ns = None;
            return Some(silent);
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { failure_persistence: None, cases: 2000, ..ProptestConfig::default() })]

        /// The setpoint never exceeds a limit, in any float rounding, whatever the commands
        /// and their timing (issue 18: 0.7500000000000001 > 0.75 came out of the ramp).
        #[test]
        fn the_setpoint_never_exceeds_a_limit(
            steps in prop::collection::vec((prop_oneof![-2.0f64..2.0, Just(0.75), Just(-0.75), Just(1.745), Just(f64::MAX)],
                prop_oneof![-4.0f64..4.0, Just(1.745), Just(-1.745)], 0u64..400_000_000), 1..60),
            u_max in prop_oneof![Just(0.75), 0.01f64..3.0], w_max in prop_oneof![Just(1.745), 0.01f64..5.0],
        ) {
            let lim = Limits { u_max, w_max, du_max: 0.3, dw_max: 1.745 };
            let mut g = CommandGuard::new(lim, 300 * MS);
            let mut t = 0;
            for (k, (u, w, dt)) in steps.into_iter().enumerate() {
                t += dt;
                if let Verdict::Send(su, sw) = g.command(t, u, w, k as u64, k as u64) {
                    prop_assert!(su.abs() <= u_max && sw.abs() <= w_max, "{su} {sw} beyond {u_max} {w_max}");
                }
            }
        }
    }

    const MS: u64 = 1_000_000;

    fn guard() -> CommandGuard {
        CommandGuard::new(Limits { u_max: 0.75, w_max: 1.745, du_max: 0.3, dw_max: 1.745 }, 300 * MS)
    }

    #[test]
    fn velocities_are_clamped_and_steps_become_ramps() {
        let mut g = guard();
        assert_eq!(g.command(0, 5.0, -9.0, 1, 1), Verdict::Send(0.75, -1.745));
        // one non-finite component stops both, ramped down at the limits
        assert_eq!(g.command(100 * MS, f64::NAN, 0.5, 2, 2), Verdict::Send(0.75 - 0.03, -1.745 + 0.1745));
        let Verdict::Send(u, _) = g.command(200 * MS, -0.75, 0.0, 3, 3) else { panic!() };
        assert!((u - (0.72 - 0.03)).abs() < 1e-12);
    }

    #[test]
    fn stale_commands_are_dropped() {
        let mut g = guard();
        assert!(matches!(g.command(0, 0.1, 0.0, 9, 10), Verdict::Send(..)), "one period late is still fresh");
        assert_eq!(g.command(0, 0.1, 0.0, 8, 10), Verdict::Stale { answers: 8, current: 10 });
        assert_eq!(g.stale_count(), 1);
        assert_eq!(g.command(0, 0.1, 0.0, u64::MAX, 10), Verdict::Stale { answers: u64::MAX, current: 10 });
        assert_eq!(g.command(0, 0.1, 0.0, 11, 10), Verdict::Stale { answers: 11, current: 10 }, "never published");
        assert_eq!(g.command(1000 * MS, 0.0, 0.0, 3, 10), Verdict::Send(0.0, 0.0), "a stop is always obeyed");
    }

    #[test]
    fn silence_stops_once_and_a_new_command_restarts() {
        let mut g = guard();
        assert_eq!(g.check(10 * MS), None, "no command yet: nothing to time out");
        g.command(0, 0.1, 0.0, 1, 1);
        assert_eq!(g.deadline(), Some(300 * MS + 1));
        assert_eq!(g.check(300 * MS), None);
        assert_eq!(g.check(301 * MS), Some(301 * MS));
        assert_eq!(g.deadline(), None);
        assert!(g.stopped());
        assert_eq!(g.check(500 * MS), None, "reported once");
        assert!(matches!(g.command(600 * MS, 0.1, 0.0, 5, 5), Verdict::Send(..)));
        assert!(!g.stopped());
    }
}
