//! The simulator process's real-time core: the plant on the tick grid, the commands as they
//! arrive, and safety layer 2 of DESIGN.md (the command timeout and the limits, whatever is
//! sent).
//!
//! One state per tick; the command that answered the previous state is applied over the period
//! that just ended. A command acts while it is fresh: when it is older than the command timeout
//! (measured on its own age, not on the tick grid) the zero acts from that moment, and the
//! robot decelerates at its limit. A stop is always obeyed; any other command must answer the
//! state just published or the one before, and never one older than already applied.
//!
//! Sans-IO: the shell (`src/bin/plant-sim/realtime.rs`) owns the clock, the ticker and the
//! ports, and calls [`RealTimePlant::handle_tick`], [`RealTimePlant::publish`],
//! [`RealTimePlant::handle_command`] and [`RealTimePlant::handle_timeout`] with the time.
//! Nothing here allocates or does I/O; the log rows come back as values.

use shared_types::collision_guard::CollisionGuard;
use shared_types::command_check::{CommandRules, Judgement};
use shared_types::{Ranges, RobotState, VelocityCommand};

use crate::world::World;
use crate::{ModelState, Plant};

mod status;
mod world;

pub use status::StopCause;

/// How the core runs.
#[derive(Debug, Clone, Copy)]
pub struct Timing {
    /// Simulated time per tick [s].
    pub period_s: f64,
    /// Simulated seconds per wall second (1: real time).
    pub time_scale: f64,
    /// A command older than this stops the robot [ns]: wall time in real time; simulated time
    /// when time-scaled (a time-scaled run counts its timeouts in the time it simulates, so a
    /// busy host that delays the answers does not turn them into stops).
    pub command_timeout_ns: u64,
    /// The monotonic time the run started [ns]: the session start.
    pub start_ns: u64,
    /// What a command must be to be taken (plausibility, stamps).
    pub rules: CommandRules,
}

/// A row of the plant's log: the true state at the start of a stretch and the command that
/// acted over it, from `mono_ns`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogRow {
    /// Trajectory time [s].
    pub t: f64,
    /// The state's sequence number.
    pub seq: u64,
    /// The true state.
    pub state: ModelState,
    /// The command acting.
    pub command: VelocityCommand,
    /// The monotonic time it acted from [ns].
    pub mono_ns: u64,
    /// The state-to-command latency of the answer to this state, when it was answered within
    /// its period [ns] (on the first row of the stretch only).
    pub latency_ns: Option<u64>,
}

/// The command stream went stale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stale {
    /// The age of the last command [ns].
    pub age_ns: u64,
    /// Expected: the robot is stopping, or the last command was a stop.
    pub expected: bool,
}

/// What became of a received command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Received {
    /// It answers the state just published: it acts.
    Answered {
        /// Publication to arrival [ns].
        latency_ns: u64,
    },
    /// It answers an earlier state (or is a stop): it acts, late.
    Late,
    /// Beyond the plausibility bound: a fault, taken as a stop (the robot comes to rest along
    /// its limits; only a plausible command moves it again).
    Implausible {
        /// What it asked for.
        u: f64,
        /// What it asked for.
        w: f64,
    },
    /// Dropped: stamped before the state it answers, or ahead of the clock by over a period.
    Misstamped {
        /// Its stamp [ns].
        stamp_ns: u64,
        /// The clock when it came [ns].
        now_ns: u64,
    },
    /// Dropped: it answers state `answers` while `current` is the newest published.
    Dropped {
        /// The state it answers.
        answers: u64,
        /// The newest state.
        current: u64,
        /// That state was never published.
        unknown: bool,
    },
}

/// Counts of one summary interval.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Counts {
    /// States published.
    pub states: u64,
    /// States answered within their period.
    pub answered: u64,
    /// States not answered before the next tick.
    pub unanswered: u64,
    /// Commands that answered an earlier state.
    pub late: u64,
    /// Commands dropped.
    pub dropped: u64,
    /// Ticks missed (late wake-ups).
    pub missed_ticks: u64,
    /// Commands beyond the plausibility bound.
    pub implausible: u64,
    /// Commands dropped for their stamp.
    pub misstamped: u64,
}

#[derive(Debug, Clone, Copy)]
struct Acting {
    cmd: VelocityCommand,
    /// Monotonic arrival [ns].
    arrival_ns: u64,
    /// The plant's simulated time at the arrival [s].
    arrival_sim: f64,
}

/// The published state the next period starts from.
#[derive(Debug, Clone, Copy)]
struct Published {
    seq: u64,
    true_state: ModelState,
    t: f64,
    at_ns: u64,
}

/// The plant in real time.
#[derive(Debug, Clone)]
pub struct RealTimePlant {
    plant: Plant,
    timing: Timing,
    epoch: u32,
    /// The newest accepted command; it acts while fresh (younger than the timeout).
    latest: Option<Acting>,
    fresh: bool,
    /// When, within the period being waited out, the command went stale.
    stale_at: Option<u64>,
    last_applied_seq: u64,
    answered: bool,
    /// The answer's latency, once the state just published was answered.
    answer_latency_ns: Option<u64>,
    prev: Option<Published>,
    /// The state published before `prev`: (seq, monotonic publication) for the stamp check.
    before_prev: Option<(u64, u64)>,
    stopping_since: Option<u64>,
    counts: Counts,
    totals: Counts,
    /// The last command taken was implausible: held stopped until a plausible one comes.
    fault: bool,
    /// The robot's world (walls, sonar, bumpers) and the collision guard on its ranges.
    world: World,
    guard: CollisionGuard,
    /// What the robot sensed over the period that ended, for the bus.
    ranges: Ranges,
}

impl RealTimePlant {
    /// The core around `plant`, in `world`, with every command through `guard`.
    pub fn new(plant: Plant, timing: Timing, world: World, guard: CollisionGuard) -> Self {
        Self {
            plant,
            timing,
            // a restarted plant is a new odometry frame (and a new session)
            epoch: (timing.start_ns / 1_000_000) as u32 | 1,
            latest: None,
            fresh: false,
            stale_at: None,
            last_applied_seq: 0,
            answered: true,
            answer_latency_ns: None,
            prev: None,
            before_prev: None,
            stopping_since: None,
            counts: Counts::default(),
            totals: Counts::default(),
            fault: false,
            world,
            guard,
            ranges: Ranges::default(),
        }
    }

    /// The plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    fn scaled(&self) -> bool {
        self.timing.time_scale != 1.0
    }

    /// The simulated clock [ns]: the session start plus the plant's simulated time.
    pub fn simulated_ns(&self) -> u64 {
        self.timing.start_ns + (self.plant.time() * 1e9) as u64
    }

    /// Starts bringing the robot to rest along its limits (a stop request, the duration).
    pub fn request_stop(&mut self, now: u64) {
        self.stopping_since.get_or_insert(now);
    }

    /// Whether the robot is being brought to rest.
    pub fn stopping(&self) -> bool {
        self.stopping_since.is_some()
    }

    /// Whether the true velocities are zero (to 1e-4).
    pub fn at_rest(&self) -> bool {
        let s = self.plant.true_state();
        s[3].abs() < 1e-4 && s[4].abs() < 1e-4
    }

    /// Whether the run is over at `now`: stopping and at rest, or braking for over 5 s.
    pub fn done(&self, now: u64) -> bool {
        self.stopping_since.is_some_and(|since| self.at_rest() || now > since + 5_000_000_000)
    }

    /// Whether the state last published was answered.
    pub fn answered(&self) -> bool {
        self.answered
    }

    /// When the command in force goes stale [ns], while it is fresh (real time; time-scaled,
    /// it goes stale at a tick, in simulated time).
    pub fn poll_timeout(&self) -> Option<u64> {
        if self.scaled() {
            return None;
        }
        self.latest.filter(|_| self.fresh).map(|a| a.arrival_ns + self.timing.command_timeout_ns)
    }

    /// Marks the command stale at `now` if its age passed the timeout (simulated age when
    /// time-scaled); says so once.
    pub fn handle_timeout(&mut self, now: u64) -> Option<Stale> {
        let a = self.latest?;
        let due = if self.scaled() {
            self.plant.time() - a.arrival_sim >= self.timing.command_timeout_ns as f64 * 1e-9 - 1e-9
        } else {
            now >= a.arrival_ns + self.timing.command_timeout_ns
        };
        if !(self.fresh && due) {
            return None;
        }
        self.fresh = false;
        self.stale_at = Some(now);
        let was_stop = a.cmd.u_ref == 0.0 && a.cmd.w_ref == 0.0;
        Some(Stale { age_ns: now.saturating_sub(a.arrival_ns), expected: self.stopping() || was_stop })
    }

    /// A tick at `now`, `missed` ticks late: applies the period that ended (the command while
    /// it was fresh, zero from when it went stale or while stopping). Returns the log rows of
    /// the stretch (one, or two when the command went stale within it).
    pub fn handle_tick(&mut self, now: u64, missed: u64) -> [Option<LogRow>; 2] {
        self.counts.missed_ticks += missed;
        let Some(p) = self.prev else { return [None, None] };
        if !self.answered {
            self.counts.unanswered += 1;
        }
        // a skipped tick's period is integrated with the one that follows (an elastic, time-
        // scaled ticker skips none)
        let skipped = if self.scaled() { 0 } else { missed };
        let total = self.timing.period_s * (1 + skipped) as f64;
        let zero = VelocityCommand::zero(now, 0, 0);
        let acting = match self.latest {
            Some(a) if !self.stopping() && (self.fresh || self.stale_at.is_some()) => a.cmd,
            _ => zero,
        };
        // safety layer 0: what the ranges allow, whatever was sent
        let acting = self.guarded(now, acting);
        let latency_ns = self.answer_latency_ns;
        let row = |t, state, command, mono_ns, latency_ns| {
            Some(LogRow { t, seq: p.seq, state, command, mono_ns, latency_ns })
        };
        match self.stale_at.take() {
            Some(at) if acting != zero => {
                let head = (at.saturating_sub(p.at_ns) as f64 * 1e-9 * self.timing.time_scale).clamp(0.0, total);
                let first = row(p.t, p.true_state, acting, p.at_ns, latency_ns);
                self.advance(head, &acting);
                let second = row(p.t + head, *self.plant.true_state(), zero, at, None);
                if total > head {
                    self.advance(total - head, &zero);
                }
                [first, second]
            }
            _ => {
                self.advance(total, &acting);
                [row(p.t, p.true_state, acting, p.at_ns, latency_ns), None]
            }
        }
    }

    /// The state to publish at `published_at` [ns] (time-scaled: stamped with simulated time).
    pub fn publish(&mut self, published_at: u64) -> RobotState {
        let start = self.timing.start_ns;
        let stamp = if self.scaled() { start + (self.plant.time() * 1e9).round() as u64 } else { published_at };
        let mut state = self.plant.measure(stamp);
        state.session_start_ns = start;
        state.epoch = self.epoch;
        // what the robot sensed since the last state, on the states' clock (at the first state,
        // a whole scan of the ring: the robot does not start blind)
        let sim_now = self.simulated_ns();
        if self.prev.is_none() {
            let s = *self.plant.true_state();
            self.world.fire_all(sim_now, (s[0], s[1], s[2]));
        }
        self.ranges =
            self.world.take_ranges(stamp, state.seq, |fired| stamp.saturating_sub(sim_now.saturating_sub(fired)));
        self.guard.observe_odometry(stamp, state.epoch, state.x, state.y, state.psi, state.u);
        self.guard.observe_ranges(&self.ranges);
        state.guard = self.guard.status().encode();
        self.counts.states += 1;
        self.answered = false;
        self.answer_latency_ns = None;
        self.before_prev = self.prev.map(|p| (p.seq, p.at_ns));
        self.prev = Some(Published {
            seq: state.seq,
            true_state: *self.plant.true_state(),
            t: state.timestamp_ns.saturating_sub(start) as f64 * 1e-9,
            at_ns: published_at,
        });
        state
    }

    /// Until when to wait for the answer: the next tick, or earlier when the command in force
    /// goes stale before it.
    pub fn deadline(&self, tick_at: u64) -> u64 {
        self.poll_timeout().map_or(tick_at, |t| t.min(tick_at))
    }

    /// A command received at `arrival` [ns]. Returns what became of it, and whether it
    /// (re-)established the command stream.
    pub fn handle_command(&mut self, arrival: u64, mut c: VelocityCommand) -> (Received, bool) {
        let current = self.prev.map_or(0, |p| p.seq);
        let published = match (self.prev, self.before_prev) {
            (Some(p), _) if p.seq == c.state_seq => Some(p.at_ns),
            (_, Some((seq, at))) if seq == c.state_seq => Some(at),
            _ => None,
        };
        let mut implausible = None;
        match self.timing.rules.judge(&c, published, arrival) {
            Judgement::StampedAhead | Judgement::StampedBeforeState => {
                self.counts.misstamped += 1;
                return (Received::Misstamped { stamp_ns: c.timestamp_ns, now_ns: arrival }, false);
            }
            Judgement::Implausible => {
                self.counts.implausible += 1;
                implausible = Some((c.u_ref, c.w_ref));
                (c.u_ref, c.w_ref) = (0.0, 0.0);
            }
            Judgement::Plausible | Judgement::NonFinite => {}
        }
        let is_stop = c.u_ref == 0.0 && c.w_ref == 0.0;
        let unknown = c.state_seq == 0 || c.state_seq > current;
        let old = c.state_seq < self.last_applied_seq || c.state_seq.saturating_add(1) < current;
        if !is_stop && (unknown || old) {
            self.counts.dropped += 1;
            return (Received::Dropped { answers: c.state_seq, current, unknown }, false);
        }
        let received = if c.state_seq == current {
            self.answered = true;
            self.counts.answered += 1;
            let latency_ns = arrival.saturating_sub(self.prev.map_or(arrival, |p| p.at_ns));
            self.answer_latency_ns = Some(latency_ns);
            Received::Answered { latency_ns }
        } else {
            if !is_stop {
                self.counts.late += 1;
            }
            Received::Late
        };
        let established = !self.fresh;
        self.last_applied_seq = self.last_applied_seq.max(c.state_seq);
        self.latest = Some(Acting { cmd: c, arrival_ns: arrival, arrival_sim: self.plant.time() });
        self.fresh = true;
        self.stale_at = None;
        if !is_stop {
            self.fault = false;
        }
        match implausible {
            Some((u, w)) => {
                self.fault = true;
                (Received::Implausible { u, w }, established)
            }
            None => (received, established),
        }
    }

    /// Whether an implausible command holds the robot stopped.
    pub fn fault(&self) -> bool {
        self.fault
    }

    /// The counts since the last call.
    pub fn take_counts(&mut self) -> Counts {
        let c = std::mem::take(&mut self.counts);
        let t = &mut self.totals;
        (t.states, t.answered, t.unanswered, t.late) =
            (t.states + c.states, t.answered + c.answered, t.unanswered + c.unanswered, t.late + c.late);
        (t.dropped, t.missed_ticks, t.implausible, t.misstamped) = (
            t.dropped + c.dropped,
            t.missed_ticks + c.missed_ticks,
            t.implausible + c.implausible,
            t.misstamped + c.misstamped,
        );
        c
    }

    /// The counts since the start (up to the last [`Self::take_counts`]).
    pub fn totals(&self) -> Counts {
        self.totals
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::collision_guard::GuardRules;
    use shared_types::config::{Limits, PlantConfig};
    use shared_types::sonar::SonarLayout;

    const MS: u64 = 1_000_000;

    fn core() -> RealTimePlant {
        let plant = Plant::new(&PlantConfig::default(), 0.15).unwrap();
        let rules = CommandRules::new(&Limits::default(), 2.0, 100 * MS);
        RealTimePlant::new(
            plant,
            Timing { period_s: 0.1, time_scale: 1.0, command_timeout_ns: 250 * MS, start_ns: 0, rules },
            World::open(),
            unguarded(),
        )
    }

    /// The guard switched off: these tests are about the command stream.
    pub(super) fn unguarded() -> CollisionGuard {
        let cfg = shared_types::config::GuardConfig { enabled: Some(false), ..Default::default() };
        CollisionGuard::new(GuardRules::new(&cfg, SonarLayout::p3dx(), 0.1))
    }

    fn cmd(state_seq: u64, u: f64) -> VelocityCommand {
        VelocityCommand { timestamp_ns: 0, seq: state_seq, state_seq, u_ref: u, w_ref: 0.0 }
    }

    /// `c` as a controller stamps it: when it sends it.
    fn at(t: u64, c: VelocityCommand) -> VelocityCommand {
        VelocityCommand { timestamp_ns: t, ..c }
    }

    #[test]
    fn an_answer_acts_over_the_next_period_and_is_counted() {
        let mut c = core();
        assert_eq!(c.handle_tick(0, 0), [None, None], "nothing to apply before the first state");
        let s = c.publish(0);
        assert!(!c.answered());
        let (r, established) = c.handle_command(2 * MS, at(2 * MS, cmd(s.seq, 0.3)));
        assert_eq!(r, Received::Answered { latency_ns: 2 * MS });
        assert!(established && c.answered());
        let rows = c.handle_tick(100 * MS, 0);
        assert_eq!(rows[0].unwrap().command.u_ref, 0.3);
        assert_eq!(rows[0].unwrap().latency_ns, Some(2 * MS), "the log row carries the answer's latency");
        assert!(rows[1].is_none());
        assert!(c.plant().true_state()[3] > 0.0, "the robot speeds up");
        // the next state goes unanswered: its row has no latency
        c.publish(100 * MS);
        assert_eq!(c.handle_tick(200 * MS, 0)[0].unwrap().latency_ns, None);
        let n = c.take_counts();
        assert_eq!((n.states, n.answered, n.unanswered), (2, 1, 1));
    }

    #[test]
    fn a_command_that_goes_stale_within_a_period_gives_way_to_zero_from_that_moment() {
        let mut c = core();
        c.handle_tick(0, 0);
        let s = c.publish(0);
        c.handle_command(0, at(0, cmd(s.seq, 0.3)));
        assert_eq!(c.poll_timeout(), Some(250 * MS));
        assert_eq!(c.deadline(100 * MS), 100 * MS);
        assert_eq!(c.deadline(300 * MS), 250 * MS, "wake when the command goes stale");
        c.handle_tick(100 * MS, 0);
        c.publish(100 * MS);
        c.handle_tick(200 * MS, 0);
        c.publish(200 * MS);
        assert!(c.handle_timeout(249 * MS).is_none());
        let st = c.handle_timeout(260 * MS).expect("stale");
        assert_eq!(st, Stale { age_ns: 260 * MS, expected: false });
        assert!(c.handle_timeout(270 * MS).is_none(), "once");
        let rows = c.handle_tick(300 * MS, 0);
        let (a, b) = (rows[0].unwrap(), rows[1].unwrap());
        assert_eq!((a.command.u_ref, a.mono_ns), (0.3, 200 * MS));
        assert_eq!((b.command.u_ref, b.mono_ns), (0.0, 260 * MS));
        assert!((b.t - (a.t + 0.06)).abs() < 1e-9, "the zero acts from 60 ms into the period");
        assert_eq!(c.take_counts().unanswered, 2);
    }

    #[test]
    fn commands_for_unknown_or_old_states_are_dropped_but_a_stop_is_always_obeyed() {
        let mut c = core();
        for k in 0..3 {
            c.handle_tick(k * 100 * MS, 0);
            c.publish(k * 100 * MS);
        }
        // states 1..3 published; 3 is current
        let drop = |r: (Received, bool)| matches!(r.0, Received::Dropped { .. });
        assert!(drop(c.handle_command(300 * MS, at(300 * MS, cmd(4, 0.3)))), "never published");
        assert!(drop(c.handle_command(300 * MS, at(300 * MS, cmd(0, 0.3)))), "answers no state");
        assert!(drop(c.handle_command(300 * MS, at(300 * MS, cmd(1, 0.3)))), "older than the previous state");
        assert_eq!(c.handle_command(300 * MS, at(300 * MS, cmd(2, 0.3))).0, Received::Late);
        assert_eq!(
            c.handle_command(300 * MS, at(300 * MS, cmd(1, 0.0))).0,
            Received::Late,
            "a stop for an old state is obeyed"
        );
        let n = c.take_counts();
        assert_eq!((n.dropped, n.late), (3, 1));
    }

    #[test]
    fn stopping_brings_the_robot_to_rest_and_ends_the_run() {
        let mut c = core();
        c.handle_tick(0, 0);
        let s = c.publish(0);
        c.handle_command(0, at(0, cmd(s.seq, 0.5)));
        let mut t = 0;
        for _ in 0..20 {
            t += 100 * MS;
            c.handle_tick(t, 0);
            let s = c.publish(t);
            c.handle_command(t, at(t, cmd(s.seq, 0.5)));
        }
        assert!(!c.at_rest());
        c.request_stop(t);
        while !c.done(t) {
            t += 100 * MS;
            let rows = c.handle_tick(t, 0);
            assert_eq!(rows[0].unwrap().command.u_ref, 0.0, "stopping: zero acts, whatever was sent");
            let s = c.publish(t);
            c.handle_command(t, at(t, cmd(s.seq, 0.5)));
        }
        assert!(c.at_rest(), "at rest within 5 s");
    }
}

#[cfg(test)]
mod fault_tests {
    use super::*;
    use shared_types::config::{Limits, PlantConfig};

    const MS: u64 = 1_000_000;

    #[test]
    fn an_absurd_command_stops_the_robot_and_only_a_plausible_one_moves_it_again() {
        let plant = Plant::new(&PlantConfig::default(), 0.15).unwrap();
        let rules = CommandRules::new(&Limits::default(), 2.0, 100 * MS);
        let timing = Timing { period_s: 0.1, time_scale: 1.0, command_timeout_ns: 250 * MS, start_ns: 0, rules };
        let mut c = RealTimePlant::new(plant, timing, World::open(), super::tests::unguarded());
        let mut t = 0;
        let drive = |c: &mut RealTimePlant, u: f64, t: &mut u64| {
            *t += 100 * MS;
            c.handle_tick(*t, 0);
            let s = c.publish(*t);
            c.handle_command(
                *t + MS,
                VelocityCommand { timestamp_ns: *t + MS, seq: s.seq, state_seq: s.seq, u_ref: u, w_ref: 0.0 },
            )
        };
        for _ in 0..30 {
            drive(&mut c, 0.5, &mut t);
        }
        assert!(c.plant().true_state()[3] > 0.4);
        let (r, _) = drive(&mut c, 1e308, &mut t);
        assert_eq!(r, Received::Implausible { u: 1e308, w: 0.0 });
        assert!(c.fault());
        let mut speeds = vec![];
        for _ in 0..40 {
            drive(&mut c, -f64::MAX, &mut t);
            speeds.push(c.plant().true_state()[3]);
        }
        assert!(speeds.windows(2).all(|w| w[1] <= w[0] + 1e-12), "it decelerates: {speeds:?}");
        assert!(c.at_rest(), "and comes to rest: {}", speeds.last().unwrap());
        drive(&mut c, 0.3, &mut t);
        assert!(!c.fault(), "a plausible command clears the fault");
        assert_eq!(c.take_counts().implausible, 41);
    }

    #[test]
    fn commands_stamped_before_their_state_or_ahead_of_the_clock_are_dropped() {
        let plant = Plant::new(&PlantConfig::default(), 0.15).unwrap();
        let rules = CommandRules::new(&Limits::default(), 2.0, 100 * MS);
        let timing = Timing { period_s: 0.1, time_scale: 1.0, command_timeout_ns: 250 * MS, start_ns: 0, rules };
        let mut c = RealTimePlant::new(plant, timing, World::open(), super::tests::unguarded());
        c.handle_tick(1000 * MS, 0);
        let s = c.publish(1000 * MS);
        let cmd =
            |stamp: u64| VelocityCommand { timestamp_ns: stamp, seq: 1, state_seq: s.seq, u_ref: 0.3, w_ref: 0.0 };
        for stamp in [0, 999 * MS, u64::MAX, 1200 * MS] {
            assert!(matches!(c.handle_command(1001 * MS, cmd(stamp)).0, Received::Misstamped { .. }), "{stamp}");
        }
        assert!(matches!(c.handle_command(1001 * MS, cmd(1001 * MS)).0, Received::Answered { .. }));
        let n = c.take_counts();
        assert_eq!((n.misstamped, n.answered), (4, 1));
    }
}

#[cfg(test)]
mod world_tests {
    use super::*;
    use crate::world::{Map, SonarConfig, SonarRing};
    use shared_types::collision_guard::GuardRules;
    use shared_types::config::{GuardConfig, Limits, PlantConfig, Scenario};
    use shared_types::sonar::SonarLayout;

    const MS: u64 = 1_000_000;

    /// The deploy profile's plant in a world with a wall across x = `wall`, the guard on.
    fn core(wall: f64) -> RealTimePlant {
        let sc = Scenario::deploy();
        let plant = Plant::new(&sc.plant, 0.15).unwrap();
        let rules = CommandRules::new(&Limits::default(), 2.0, 100 * MS);
        let map = Map::parse(&format!("LINES\n{0} -3000 {0} 3000\n", wall * 1000.0)).unwrap();
        let world = World::new(map, 0.25, SonarRing::new(SonarConfig::default()), vec![]);
        let guard = CollisionGuard::new(GuardRules::new(&GuardConfig::default(), SonarLayout::p3dx(), 0.1));
        let timing = Timing { period_s: 0.1, time_scale: 1.0, command_timeout_ns: 250 * MS, start_ns: 0, rules };
        RealTimePlant::new(plant, timing, world, guard)
    }

    /// Drives `c` with `u` answering every state for `s` seconds; the true axle x at the end.
    fn drive(c: &mut RealTimePlant, u: f64, s: f64, trace: bool) -> f64 {
        let mut t = 0;
        for _ in 0..(s * 10.0) as u64 {
            t += 100 * MS;
            c.handle_tick(t, 0);
            let st = c.publish(t);
            c.handle_command(
                t + MS,
                VelocityCommand { timestamp_ns: t + MS, seq: st.seq, state_seq: st.seq, u_ref: u, w_ref: 0.0 },
            );
            if trace {
                let g = st.guard();
                println!(
                    "{:.1} x {:.3} u {:.3} flags {:#x} clearance {:.3}",
                    t as f64 * 1e-9,
                    c.plant().true_state()[0],
                    st.u,
                    g.flags,
                    g.clearance_m
                );
            }
        }
        c.plant().true_state()[0]
    }

    #[test]
    fn driven_at_a_wall_at_any_speed_the_robot_rests_outside_the_standoff() {
        let _ = PlantConfig::default();
        for u in [0.3, 0.45, 0.75] {
            let mut c = core(4.5);
            let x = drive(&mut c, u, 40.0, false);
            let gap = 4.5 - x - 0.25;
            assert!((0.1..0.3).contains(&gap), "at {u} m/s it rests {gap:.3} m from the wall");
            assert!(c.at_rest());
        }
    }
}
