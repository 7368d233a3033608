//! The robot side's world and collision guard in the real-time core: the period stepped among
//! the walls (contact, the sonar firing when due), the guard's verdict on the command that acts,
//! and what the robot sensed for the bus.

use shared_types::collision_guard::CollisionGuard;
use shared_types::{Ranges, VelocityCommand};

use super::RealTimePlant;
use crate::world::World;

/// With walls about, the period is integrated in steps of at most this [s], each checked for
/// contact and each firing the sonar when due.
const WORLD_STEP_S: f64 = 0.005;

impl RealTimePlant {
    /// The collision guard (its status and counts).
    pub fn guard(&self) -> &CollisionGuard {
        &self.guard
    }

    /// The collision guard, to take its news.
    pub fn guard_mut(&mut self) -> &mut CollisionGuard {
        &mut self.guard
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// What the robot sensed over the period the last published state ends.
    pub fn ranges(&self) -> &Ranges {
        &self.ranges
    }

    /// Steps the plant `dt` [s] under `cmd` in the world: with walls, in short steps each
    /// checked for contact, the sonar firing when due from the true pose; in open space in one
    /// step (as without a world: the same numbers), the sonar's firings of the period after it.
    pub(super) fn advance(&mut self, dt: f64, cmd: &VelocityCommand) {
        self.plant.command(cmd);
        if self.world.map().lines.is_empty() && !self.world.walls_to_come() {
            self.plant.integrate(dt);
            let s = *self.plant.true_state();
            self.world.fire_until(self.simulated_ns(), (s[0], s[1], s[2]));
            return;
        }
        let mut left = dt;
        while left > 1e-12 {
            let h = left.min(WORLD_STEP_S);
            let before = *self.plant.true_state();
            self.plant.integrate(h);
            left -= h;
            let now = self.simulated_ns();
            self.world.appear_due(now);
            self.world.after_step(&mut self.plant, &before);
            let s = *self.plant.true_state();
            self.world.fire_until(now, (s[0], s[1], s[2]));
        }
    }

    /// The clock states are stamped with [ns]: wall time in real time, simulated when scaled.
    pub(super) fn stamp_clock(&self, now: u64) -> u64 {
        if self.scaled() {
            self.simulated_ns()
        } else {
            now
        }
    }

    /// The guard's verdict on `cmd` at `now`: what the wheels get.
    pub(super) fn guarded(&mut self, now: u64, cmd: VelocityCommand) -> VelocityCommand {
        let (u, w) = self.guard.limit(self.stamp_clock(now), cmd.u_ref, cmd.w_ref);
        VelocityCommand { u_ref: u, w_ref: w, ..cmd }
    }
}
