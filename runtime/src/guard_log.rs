//! What the collision guard says in the log, the same in plant-sim and the bridge: its news once
//! each (a sector unknown, every sector known again, a bumper pressed or released), and its
//! interventions at most once per interval, as counts since the last line.

use shared_types::collision_guard::{CollisionGuard, GuardCounts, GuardNews};
use tracing::{info, warn};

/// The guard's log lines.
pub struct GuardLog {
    every_ns: u64,
    next_ns: u64,
    logged: GuardCounts,
}

impl GuardLog {
    /// Interventions are logged at most every `every_s`, from `now`; the guard's setting is
    /// said once, at start (a warning when it is off).
    pub fn start(guard: &CollisionGuard, who: &str, every_s: f64, now: u64) -> Self {
        let r = guard.rules();
        if guard.on() {
            info!(
                standoff_m = r.standoff_m,
                slow_zone_m = r.slow_zone_m,
                decel_mps2 = r.decel_mps2,
                discs = r.layout.len(),
                "{who}: collision guard on: stops {} m short of what the sonar sees, slows within {} m",
                r.standoff_m,
                r.slow_zone_m
            );
        } else {
            warn!("{who}: collision guard OFF (`[guard] enabled = false` or no sonar ring): nothing stops the robot before an obstacle");
        }
        Self { every_ns: (every_s * 1e9) as u64, next_ns: now, logged: guard.counts() }
    }

    /// After a period at `now`: the news, then the interventions when due.
    pub fn period(&mut self, now: u64, guard: &mut CollisionGuard) {
        match guard.take_news() {
            Some(GuardNews::Unknown(discs)) => warn!(
                discs = format!("{discs:#x}"),
                cap_mps = guard.rules().unknown_speed_mps,
                "collision guard: sonar discs {} give no reading (stale, silent, invalid or off): their sectors are unknown, speed capped there",
                list(discs)
            ),
            Some(GuardNews::AllKnown) => info!("collision guard: every sonar disc reads again"),
            Some(GuardNews::Bumped(front, rear)) => {
                warn!(front, rear, "collision guard: bumper pressed: stopped, only motion away from it is allowed")
            }
            Some(GuardNews::Released) => info!("collision guard: bumpers released"),
            None => {}
        }
        if now < self.next_ns {
            return;
        }
        self.next_ns = now + self.every_ns;
        let c = guard.counts();
        let l = self.logged;
        let (limited, stopped, bumper, unknown, invalid) = (
            c.limited - l.limited,
            c.stopped - l.stopped,
            c.bumper - l.bumper,
            c.unknown - l.unknown,
            c.invalid_readings - l.invalid_readings,
        );
        if limited + stopped + bumper + unknown + invalid > 0 {
            let s = guard.status();
            info!(
                limited,
                stopped,
                bumper,
                unknown,
                invalid_readings = invalid,
                clearance_m = s.clearance_m,
                "collision guard intervened: {limited} slowed, {stopped} stopped, {bumper} by a bumper, {unknown} towards unknown sectors; clearance {:.2} m",
                s.clearance_m
            );
        }
        self.logged = c;
    }

    /// The totals of the run, at the end.
    pub fn totals(&self, guard: &CollisionGuard) {
        let c = guard.counts();
        if guard.on() {
            info!(
                commands = c.commands,
                limited = c.limited,
                stopped = c.stopped,
                bumper = c.bumper,
                unknown = c.unknown,
                invalid_readings = c.invalid_readings,
                "collision guard totals: {} commands, {} slowed, {} stopped, {} by a bumper, {} towards unknown sectors, {} invalid readings",
                c.commands,
                c.limited,
                c.stopped,
                c.bumper,
                c.unknown,
                c.invalid_readings
            );
        }
    }
}

fn list(mask: u32) -> String {
    (0..32).filter(|i| mask & (1 << i) != 0).map(|i| i.to_string()).collect::<Vec<_>>().join(", ")
}
