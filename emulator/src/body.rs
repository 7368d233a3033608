//! The robot's body in the world: the model driven by the wheel velocities the firmware sets,
//! stopped by the walls, with the stall and bumper bits a contact gives.

use aria_protocol::motion::wrap;
use plant_sim::{ModelState, Plant};
use shared_types::VelocityCommand;

use crate::world::Map;

/// The P3-DX's radius [m] (ARIA `RobotRadius 250`), the body the walls stop.
pub const ROBOT_RADIUS: f64 = 0.25;
/// A wall this close to the body [m] presses a bumper.
pub const CONTACT: f64 = 0.005;

/// The robot under the firmware: the model, the wheel command in force, the walls.
#[derive(Debug, Clone)]
pub struct Body {
    plant: Plant,
    /// The wheel velocities (u, w) the servo set, in force since `integrated_to` [ns].
    acting: VelocityCommand,
    integrated_to: u64,
    map: Map,
    /// Stall and bumper bits since the last SIP.
    stall_bumpers: u16,
}

impl Body {
    /// The model `plant` among the walls of `map`, at rest at `now` [ns].
    pub fn new(plant: Plant, map: Map, now: u64) -> Self {
        Self { plant, acting: VelocityCommand::default(), integrated_to: now, map, stall_bumpers: 0 }
    }

    /// The true state.
    pub fn state(&self) -> &ModelState {
        self.plant.true_state()
    }

    /// The walls.
    pub fn map(&self) -> &Map {
        &self.map
    }

    /// The wheel velocities (u [m/s], w [rad/s]) from now on.
    pub fn drive(&mut self, u: f64, w: f64) {
        self.acting = VelocityCommand { u_ref: u, w_ref: w, ..Default::default() };
    }

    /// The stall and bumper bits since the last call.
    pub fn take_stall_bumpers(&mut self) -> u16 {
        std::mem::take(&mut self.stall_bumpers)
    }

    /// Integrates the model up to `to` [ns] with the wheel command in force; a wall stops it.
    /// Returns whether the wheels stalled.
    pub fn advance(&mut self, to: u64) -> bool {
        if to <= self.integrated_to {
            return false;
        }
        let before: ModelState = *self.plant.true_state();
        self.plant.step((to - self.integrated_to) as f64 * 1e-9, &self.acting);
        self.integrated_to = to;
        let after = *self.plant.true_state();
        let clearance = |s: &ModelState| self.map.nearest((s[0], s[1])).map_or(f64::INFINITY, |(_, d)| d);
        let (d0, d1) = (clearance(&before), clearance(&after));
        let mut stalled = false;
        if d1 < ROBOT_RADIUS && d1 < d0 {
            // the body would go into the wall: it stays, the pushing wheels stall
            self.plant.stall(&before);
            self.stall_bumpers |= 0x0101;
            stalled = true;
        }
        let s = *self.plant.true_state();
        if let Some((q, d)) = self.map.nearest((s[0], s[1])) {
            if d <= ROBOT_RADIUS + CONTACT {
                self.stall_bumpers |= bumper_bit(wrap((q.1 - s[1]).atan2(q.0 - s[0]) - s[2]));
            }
        }
        stalled
    }
}

/// The bumper segment that a contact at `bearing` [rad, robot frame] presses: 5 front segments
/// (bits 9-13) across -90..90 deg and 5 rear ones (bits 1-5), each numbered from the robot's
/// right.
pub fn bumper_bit(bearing: f64) -> u16 {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (front, b) = if bearing.abs() <= FRAC_PI_2 { (true, bearing) } else { (false, wrap(bearing - PI)) };
    let seg = (((b + FRAC_PI_2) / (PI / 5.0)).floor() as i32).clamp(0, 4) as u16;
    if front {
        1 << (9 + seg)
    } else {
        // behind the robot, its right is on the left of the rear-facing bearing
        1 << (1 + (4 - seg))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bumper_segments_count_from_the_robots_right() {
        assert_eq!(bumper_bit(0.0), 1 << 11, "dead ahead: the middle front segment");
        assert_eq!(bumper_bit(-1.5), 1 << 9, "front right");
        assert_eq!(bumper_bit(1.5), 1 << 13, "front left");
        assert_eq!(bumper_bit(std::f64::consts::PI), 1 << 3, "dead astern: the middle rear segment");
    }
}
