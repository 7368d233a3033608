//! What plant-sim's real-time loop starts from: the core's timing, the first tick, the loop
//! watch's limits and the scenario's world with the collision guard on its sonar ring.

use plant_sim::node::Timing;
use plant_sim::world::World;
use shared_types::collision_guard::{CollisionGuard, GuardRules};
use shared_types::command_check::CommandRules;
use tracing::info;

use crate::Settings;

/// The core's timing: the period, the time scale, the command timeout and the command rules.
pub fn timing(s: &Settings, start: u64, period_ns: u64) -> Timing {
    Timing {
        period_s: s.period_s,
        time_scale: s.time_scale,
        command_timeout_ns: (s.command_timeout_s * 1e9).round() as u64,
        start_ns: start,
        rules: CommandRules::new(&s.loaded.run.plant.limits, s.loaded.scenario.runtime.command_bound_factor, period_ns),
    }
}

/// The scenario's world (`--map` over `[world] map`) and the collision guard on its sonar ring.
pub fn world_and_guard(s: &Settings, start: u64) -> Result<(World, CollisionGuard), String> {
    let sc = &s.loaded.scenario;
    let world = World::from_config(&sc.world, &sc.sensors, sc.guard.radius_m, s.map.as_deref(), 40.0, start)?;
    let walls = world.map().lines.len();
    if walls > 0 {
        info!(walls, "plant-sim: the robot's world has {walls} walls");
    }
    Ok((world, CollisionGuard::new(GuardRules::new(&sc.guard, sc.sensors.layout(), s.period_s))))
}

/// The loop watch's limits: ten periods (at least 1 s) to warn, twenty (at least 3 s) to exit.
pub fn watch_limits(s: &Settings) -> runtime::loop_watch::Limits {
    let period_wall = std::time::Duration::from_secs_f64(s.period_s / s.time_scale);
    let (warn_after, exit_after) = (
        (10 * period_wall).max(std::time::Duration::from_secs(1)),
        (20 * period_wall).max(std::time::Duration::from_secs(3)),
    );
    runtime::loop_watch::Limits { warn_after, exit_after }
}

/// The first tick: now, or at the given phase of the period (within one period from now).
pub fn first_tick(s: &Settings, period_ns: u64) -> u64 {
    let now = runtime::clock::monotonic_ns();
    match s.phase_s {
        Some(p) => runtime::clock::next_phase_ns(now, period_ns, (p * 1e9).round() as u64),
        None => now,
    }
}
