//! The robot's body in the world: the model driven by the wheel velocities the firmware sets,
//! among the walls of `plant_sim::world` (the one world model plant-sim also uses), with the
//! stall and bumper bits a contact gives.

use plant_sim::world::World;
use plant_sim::{ModelState, Plant};
use shared_types::VelocityCommand;

/// The robot under the firmware: the model, the wheel command in force, the world.
#[derive(Debug, Clone)]
pub struct Body {
    plant: Plant,
    /// The wheel velocities (u, w) the servo set, in force since `integrated_to` [ns].
    acting: VelocityCommand,
    integrated_to: u64,
    world: World,
}

impl Body {
    /// The model `plant` in `world`, at rest at `now` [ns].
    pub fn new(plant: Plant, world: World, now: u64) -> Self {
        Self { plant, acting: VelocityCommand::default(), integrated_to: now, world }
    }

    /// The true state.
    pub fn state(&self) -> &ModelState {
        self.plant.true_state()
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The world, to fire the sonar in and take what it sensed.
    pub fn world_mut(&mut self) -> &mut World {
        &mut self.world
    }

    /// The wheel velocities (u [m/s], w [rad/s]) from now on.
    pub fn drive(&mut self, u: f64, w: f64) {
        self.acting = VelocityCommand { u_ref: u, w_ref: w, ..Default::default() };
    }

    /// Integrates the model up to `to` [ns] with the wheel command in force; a wall stops it.
    /// Returns whether the wheels stalled.
    pub fn advance(&mut self, to: u64) -> bool {
        if to <= self.integrated_to {
            return false;
        }
        self.world.appear_due(to);
        let before: ModelState = *self.plant.true_state();
        self.plant.step((to - self.integrated_to) as f64 * 1e-9, &self.acting);
        self.integrated_to = to;
        self.world.after_step(&mut self.plant, &before)
    }
}
