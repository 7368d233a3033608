//! The collision guard (DESIGN.md safety layer 0): the one rule plant-sim and the bridge apply
//! to every command before it reaches the wheels, whatever sent it (the controller,
//! teleoperation, a stray publisher). Like [`crate::command_check`], it is sans-IO: readings,
//! odometry and time are arguments, nothing allocates.
//!
//! - **What it knows.** Each disc's last reading, placed in the odometry frame with the pose
//!   odometry had when it was read (interpolated in a short pose history), and brought into the
//!   robot's frame with the pose now. An echo is an obstacle point on the disc's axis (as ARIA's
//!   range devices place it); no echo (the maximum) is free space; the bumpers from the STALL
//!   AND BUMPERS bits.
//! - **Free distance.** Along the arc the command asks for (u, w: a circle of radius u / w about
//!   (0, u / w) in `base_link`, a line when w = 0), the arc length the footprint (a circle of
//!   `radius_m` about the axle centre) inflated by the standoff can travel before it touches an
//!   obstacle point; in closed form per point.
//! - **Speed allowed.** The robot must still stop before the standoff at `decel_mps2`, counting
//!   the link's latency, one period and the robot's velocity response time (T):
//!   the robot goes on at its measured speed for T, then brakes from the command:
//!   u <= sqrt(2 decel (free - |u_measured| T)). The braking distance from the measured speed
//!   is v T + v^2 / (2 decel). Within the slow zone
//!   the speed is capped at `slow_speed_mps`; moving into a sector whose discs are unknown (no
//!   reading for `max_age_s`, a disc that never answered, an invalid reading, sonar off), at
//!   `unknown_speed_mps`. A slowed command keeps its arc (u and w scaled together); a stopped one
//!   keeps only its turn in place (w), which sweeps nothing new with a circular footprint.
//! - **Away is free.** Points behind the motion never limit it: backing away from a wall, or
//!   driving away from what is behind, is not limited.
//! - **Bumpers.** A pressed front bumper stops the robot at once and allows only backing (u < 0);
//!   a pressed rear one only u > 0; both, neither. Turning in place stays allowed (a circular
//!   footprint turning about its centre pushes into nothing), as ARIA's `ArActionBumpers`
//!   backs and turns away.
//!
//! Known limits (documented in the README): a disc that is dead but reads the maximum looks like
//! free space; its neighbours' beams overlap its own, so a wall dead ahead is still seen. An
//! obstacle between two beams, below or above the ring is not seen at all.

use crate::config::GuardConfig;
use crate::messages::{
    GuardStatus, Ranges, GUARD_BUMPER, GUARD_LIMITING, GUARD_ON, GUARD_STOPPED, GUARD_UNKNOWN, RANGE_ECHO,
    RANGE_NO_ECHO,
};
use crate::sonar::{bumpers, SonarLayout, MAX_DISCS};

/// The guard's settings, resolved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuardRules {
    /// Whether it acts at all.
    pub on: bool,
    /// Footprint radius [m].
    pub radius_m: f64,
    /// Stop zone [m].
    pub standoff_m: f64,
    /// Slow zone [m] (> standoff).
    pub slow_zone_m: f64,
    /// Speed cap in the slow zone [m/s].
    pub slow_speed_mps: f64,
    /// Deceleration counted on [m/s^2].
    pub decel_mps2: f64,
    /// Reaction time before braking: latency, one period and the velocity response [s].
    pub react_s: f64,
    /// Readings older than this are unknown [ns].
    pub max_age_ns: u64,
    /// Speed cap towards unknown sectors [m/s].
    pub unknown_speed_mps: f64,
    /// Half-width of the sector a disc counts for [rad].
    pub sector_rad: f64,
    /// The ring.
    pub layout: SonarLayout,
}

impl GuardRules {
    /// From the scenario's `[guard]`, the ring, and the period [s].
    pub fn new(cfg: &GuardConfig, layout: SonarLayout, period_s: f64) -> Self {
        Self {
            on: cfg.on(&layout),
            radius_m: cfg.radius_m,
            standoff_m: cfg.standoff_m,
            slow_zone_m: cfg.slow_zone_m,
            slow_speed_mps: cfg.slow_speed_mps,
            decel_mps2: cfg.decel_mps2,
            react_s: cfg.latency_s + period_s + cfg.response_s,
            max_age_ns: (cfg.max_age_s * 1e9) as u64,
            unknown_speed_mps: cfg.unknown_speed_mps,
            sector_rad: cfg.sector_deg.to_radians(),
            layout,
        }
    }

    /// The highest speed [m/s] to command with `free` [m] ahead while the robot moves at
    /// `v_now`: it goes on at `v_now` for the reaction time T (the wheels lag the command), then
    /// brakes from the command at `decel`, and stops 5 cm short of the standoff:
    /// sqrt(2 decel (free - |v_now| T - 0.05)).
    pub fn speed_allowed(&self, free: f64, v_now: f64) -> f64 {
        let room = free - v_now.abs() * self.react_s - STOP_MARGIN_M;
        if room <= 0.0 {
            return 0.0;
        }
        (2.0 * self.decel_mps2 * room).sqrt()
    }

    /// The distance [m] a robot at speed `v` needs to stop: v T + v^2 / (2 decel), and 5 cm.
    pub fn stopping_distance(&self, v: f64) -> f64 {
        let v = v.abs();
        v * self.react_s + v * v / (2.0 * self.decel_mps2) + STOP_MARGIN_M
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Never,
    Echo,
    NoEcho,
    Invalid,
}

#[derive(Debug, Clone, Copy)]
struct Seen {
    at_ns: u64,
    /// The obstacle point in the odometry frame (an echo).
    p: (f64, f64),
    kind: Kind,
}

/// Counts of the guard's interventions and of the readings it could not use.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GuardCounts {
    /// Commands guarded.
    pub commands: u64,
    /// Commands slowed (braking distance, slow zone, unknown sector).
    pub limited: u64,
    /// Commands stopped (within the standoff).
    pub stopped: u64,
    /// Commands refused or stopped by a pressed bumper.
    pub bumper: u64,
    /// Commands capped because a sector they move into is unknown.
    pub unknown: u64,
    /// Readings that were not readings (range 0, above the maximum, unknown disc, overflow).
    pub invalid_readings: u64,
}

/// Something to say once (the shell logs it, rate-limited).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GuardNews {
    /// These discs (a bit per disc) became unknown: stale, silent or invalid.
    Unknown(u32),
    /// Every disc reads again.
    AllKnown,
    /// A bumper was pressed (front, rear).
    Bumped(bool, bool),
    /// The bumpers were released.
    Released,
}

const POSES: usize = 16;

/// The braking curve ends this short of the standoff [m].
const STOP_MARGIN_M: f64 = 0.05;

/// A command changed by less than this [m/s] is not flagged as limited or stopped (still
/// counted).
const NOTICE_MPS: f64 = 0.01;

/// Below this the braking curve's speed is a stop [m/s]: no creeping up on the standoff.
const MIN_SPEED_MPS: f64 = 0.04;

/// A robot the guard stopped moves towards the obstacle again only when this much more room
/// [m] has opened before it (hysteresis: the sonar's noise does not inch it forward).
const RESUME_ROOM_M: f64 = 0.05;

/// The guard's state.
#[derive(Debug, Clone)]
pub struct CollisionGuard {
    rules: GuardRules,
    seen: [Seen; MAX_DISCS],
    /// Odometry history: (time, x, y, psi), a ring.
    poses: [(u64, f64, f64, f64); POSES],
    /// The measured linear velocity at the latest pose [m/s].
    u_measured: f64,
    n_poses: usize,
    head: usize,
    epoch: Option<u32>,
    bumped: (bool, bool),
    unknown_mask: u32,
    news: Option<GuardNews>,
    last: GuardStatus,
    counts: GuardCounts,
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

impl CollisionGuard {
    /// A guard with `rules`, knowing nothing yet (every sector unknown).
    pub fn new(rules: GuardRules) -> Self {
        Self {
            rules,
            seen: [Seen { at_ns: 0, p: (0.0, 0.0), kind: Kind::Never }; MAX_DISCS],
            poses: [(0, 0.0, 0.0, 0.0); POSES],
            u_measured: 0.0,
            n_poses: 0,
            head: 0,
            epoch: None,
            bumped: (false, false),
            unknown_mask: 0,
            news: None,
            last: GuardStatus { flags: if rules.on { GUARD_ON } else { 0 }, clearance_m: rules.layout.max_range_m },
            counts: GuardCounts::default(),
        }
    }

    /// The rules.
    pub fn rules(&self) -> &GuardRules {
        &self.rules
    }

    /// Whether it acts.
    pub fn on(&self) -> bool {
        self.rules.on
    }

    /// The verdict on the last command guarded.
    pub fn status(&self) -> GuardStatus {
        self.last
    }

    /// The counts so far.
    pub fn counts(&self) -> GuardCounts {
        self.counts
    }

    /// Something to say, once.
    pub fn take_news(&mut self) -> Option<GuardNews> {
        self.news.take()
    }

    /// Discs (a bit each) whose sector is unknown at the last command.
    pub fn unknown_discs(&self) -> u32 {
        self.unknown_mask
    }

    /// Odometry at `at_ns`: the pose (axle centre, heading) in frame `epoch` and the measured
    /// linear velocity `u`. A new epoch is a new frame: what was seen in the old one is forgotten.
    pub fn observe_odometry(&mut self, at_ns: u64, epoch: u32, x: f64, y: f64, psi: f64, u: f64) {
        self.u_measured = if u.is_finite() { u } else { 0.0 };
        if self.epoch != Some(epoch) {
            self.epoch = Some(epoch);
            self.n_poses = 0;
            for s in &mut self.seen {
                s.kind = Kind::Never;
            }
        }
        if !(x.is_finite() && y.is_finite() && psi.is_finite()) {
            return;
        }
        self.poses[self.head] = (at_ns, x, y, psi);
        self.head = (self.head + 1) % POSES;
        self.n_poses = (self.n_poses + 1).min(POSES);
    }

    fn latest_pose(&self) -> Option<(u64, f64, f64, f64)> {
        (self.n_poses > 0).then(|| self.poses[(self.head + POSES - 1) % POSES])
    }

    /// The pose odometry had at `t` (linear between the two poses about it; the nearest outside).
    fn pose_at(&self, t: u64) -> Option<(f64, f64, f64)> {
        let mut before: Option<(u64, f64, f64, f64)> = None;
        let mut after: Option<(u64, f64, f64, f64)> = None;
        for i in 0..self.n_poses {
            let p = self.poses[(self.head + POSES - 1 - i) % POSES];
            if p.0 <= t {
                before = Some(p);
                break;
            }
            after = Some(p);
        }
        match (before, after) {
            (Some(b), Some(a)) if a.0 > b.0 => {
                let f = (t - b.0) as f64 / (a.0 - b.0) as f64;
                Some((b.1 + f * (a.1 - b.1), b.2 + f * (a.2 - b.2), b.3 + f * (a.3 - b.3)))
            }
            (Some(p), _) | (None, Some(p)) => Some((p.1, p.2, p.3)),
            (None, None) => None,
        }
    }

    /// What the robot sensed (after the odometry of the same period): each reading placed in the
    /// odometry frame, the bumpers.
    pub fn observe_ranges(&mut self, r: &Ranges) {
        let (front, rear) = bumpers((r.stall_bumpers & 0xFFFF) as u16);
        if (front, rear) != self.bumped {
            self.news = Some(if front || rear { GuardNews::Bumped(front, rear) } else { GuardNews::Released });
            self.bumped = (front, rear);
        }
        for reading in r.used() {
            let i = reading.disc as usize;
            let Some(disc) = self.rules.layout.discs().get(i).copied() else {
                self.counts.invalid_readings += 1;
                continue;
            };
            let pose = self.pose_at(reading.read_ns);
            let seen = &mut self.seen[i];
            seen.at_ns = reading.read_ns;
            match reading.status {
                RANGE_NO_ECHO => seen.kind = Kind::NoEcho,
                RANGE_ECHO if reading.range_m.is_finite() && reading.range_m > 0.0 => {
                    let Some((x, y, psi)) = pose else {
                        seen.kind = Kind::Never;
                        continue;
                    };
                    let (bx, by) = (
                        disc.x_m + reading.range_m * disc.th_rad.cos(),
                        disc.y_m + reading.range_m * disc.th_rad.sin(),
                    );
                    let (s, c) = psi.sin_cos();
                    seen.p = (x + c * bx - s * by, y + s * bx + c * by);
                    seen.kind = Kind::Echo;
                }
                _ => {
                    seen.kind = Kind::Invalid;
                    self.counts.invalid_readings += 1;
                }
            }
        }
    }

    /// The command (u, w) to send at `now_ns` in place of (u_ref, w_ref). Non-finite input is
    /// the caller's (the command check makes it a stop first).
    pub fn limit(&mut self, now_ns: u64, u_ref: f64, w_ref: f64) -> (f64, f64) {
        let rules = self.rules;
        if !rules.on {
            self.last = GuardStatus { flags: 0, clearance_m: rules.layout.max_range_m };
            return (u_ref, w_ref);
        }
        self.counts.commands += 1;
        let mut flags = GUARD_ON;
        let (front, rear) = self.bumped;
        if front || rear {
            flags |= GUARD_BUMPER;
            let towards = (front && u_ref > 0.0) || (rear && u_ref < 0.0);
            if towards {
                // stopped at once; turning in place (a circle about its centre) is kept
                self.counts.bumper += 1;
                if u_ref.abs() > NOTICE_MPS {
                    flags |= GUARD_STOPPED;
                }
                self.last = GuardStatus { flags, clearance_m: 0.0 };
                return (0.0, w_ref);
            }
        }
        // where everything seen is now, in the robot's frame
        let pose = self.latest_pose();
        let (u_travel, w_travel) = if u_ref == 0.0 { (0.0, w_ref) } else { (u_ref, w_ref) };
        let max_age = rules.max_age_ns;
        let mut unknown = 0u32;
        let travel = if u_travel >= 0.0 { 0.0 } else { std::f64::consts::PI };
        for (i, d) in rules.layout.discs().iter().enumerate() {
            let s = &self.seen[i];
            let stale = s.kind == Kind::Never || s.kind == Kind::Invalid || now_ns.saturating_sub(s.at_ns) > max_age;
            if stale && wrap(d.th_rad - travel).abs() <= rules.sector_rad {
                unknown |= 1 << i;
            }
        }
        let inflated = rules.radius_m + rules.standoff_m;
        let horizon = rules.layout.max_range_m;
        let free = match pose {
            None => 0.0,
            Some((_, x, y, psi)) => {
                let (s, c) = psi.sin_cos();
                let points = self
                    .seen
                    .iter()
                    .take(rules.layout.len())
                    .filter(|p| p.kind == Kind::Echo && now_ns.saturating_sub(p.at_ns) <= max_age);
                let points = points.map(|p| {
                    let (dx, dy) = (p.p.0 - x, p.p.1 - y);
                    (c * dx + s * dy, -s * dx + c * dy)
                });
                free_along(u_travel, w_travel, inflated, points, horizon)
            }
        };
        // the reaction is travelled at the speed the robot has (moving the other way: none)
        let v_now = if self.u_measured * u_travel > 0.0 { self.u_measured } else { 0.0 };
        let mut allowed = rules.speed_allowed(free, v_now);
        let held = self.last.flags & GUARD_STOPPED != 0;
        let resume = (2.0 * rules.decel_mps2 * RESUME_ROOM_M).sqrt();
        if allowed < MIN_SPEED_MPS || (held && allowed < resume) {
            allowed = 0.0;
        }
        if free < rules.slow_zone_m - rules.standoff_m {
            allowed = allowed.min(rules.slow_speed_mps);
        }
        // no ring at all (a guard switched on without sonar): every sector is unknown
        let blind = rules.layout.is_empty();
        if unknown != 0 || blind || pose.is_none() {
            allowed = allowed.min(rules.unknown_speed_mps);
        }
        if unknown != self.unknown_mask {
            let newly = unknown & !self.unknown_mask;
            if newly != 0 {
                self.news = Some(GuardNews::Unknown(unknown));
            } else if unknown == 0 {
                self.news = Some(GuardNews::AllKnown);
            }
            self.unknown_mask = unknown;
        }
        let speed = u_ref.abs();
        let clearance = free + rules.standoff_m;
        // a change under NOTICE_MPS is not told (the controller's law, not the wheels, decides
        // such creeps; a mission is not blocked by them)
        let noticed = speed - allowed.min(speed) > NOTICE_MPS;
        let out = if speed <= allowed {
            (u_ref, w_ref)
        } else if allowed <= 0.0 || free <= 0.0 {
            flags |= if noticed { GUARD_STOPPED } else { 0 };
            self.counts.stopped += 1;
            (0.0, w_ref)
        } else {
            flags |= if noticed { GUARD_LIMITING } else { 0 };
            self.counts.limited += 1;
            let f = allowed / speed;
            (u_ref * f, w_ref * f)
        };
        if (unknown != 0 || blind) && speed > rules.unknown_speed_mps {
            flags |= GUARD_UNKNOWN;
            self.counts.unknown += 1;
        }
        self.last = GuardStatus { flags, clearance_m: clearance };
        out
    }
}

mod free;

pub use free::free_along;

#[cfg(test)]
mod tests;
