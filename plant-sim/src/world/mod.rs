//! The simulated robot's world, one model for plant-sim and the firmware emulator: walls from
//! an ARIA map ([`map`]), walls that appear at a time, the sonar ring on them ([`sonar`]), and
//! the contact rule: a body that would go into a wall stays where it was, its wheels stalled,
//! and the bumper segment facing the wall is pressed.
//!
//! Sans-IO and bounded per step: a wall's appearance pushes one segment (allocating once, when
//! it appears), nothing else allocates.

pub mod map;
pub mod sonar;

pub use map::{Map, Segment};
pub use sonar::{SonarConfig, SonarRing};

use std::path::Path;

use shared_types::config::{SensorsConfig, WorldConfig};
use shared_types::sonar::MAX_DISCS;
use shared_types::{RangeReading, Ranges};

use crate::{ModelState, Plant};

/// A wall this close to the body [m] presses a bumper.
pub const CONTACT_M: f64 = 0.005;

/// Stall bits: both wheels (bits 0 and 8 of STALL AND BUMPERS).
pub const STALLED_BITS: u16 = 0x0101;

/// A wall that appears at a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Appearing {
    /// When [ns, on the clock the world is advanced with].
    pub at_ns: u64,
    /// The wall.
    pub wall: Segment,
}

/// The world around one robot.
#[derive(Debug, Clone)]
pub struct World {
    map: Map,
    radius_m: f64,
    sonar: SonarRing,
    /// Still to appear, earliest first.
    appear: Vec<Appearing>,
    next: usize,
    stall_bumpers: u16,
}

impl World {
    /// The scenario's world: `map` (`--map`) or `[world] map`, or open space; `[world] appear`
    /// counted from `start_ns`; the ring of `[sensors]` firing every `cycle_ms`; a body of
    /// `radius_m`. A map that cannot be read or parsed is an error naming the file and line.
    pub fn from_config(
        world: &WorldConfig,
        sensors: &SensorsConfig,
        radius_m: f64,
        map: Option<&Path>,
        cycle_ms: f64,
        start_ns: u64,
    ) -> Result<World, String> {
        let path = map.map(Path::to_path_buf).or_else(|| world.map.as_ref().map(Into::into));
        let walls = match &path {
            Some(p) => Map::load(p)?,
            None => Map::default(),
        };
        let sonar = SonarRing::new(SonarConfig {
            layout: sensors.layout(),
            cycle_ms,
            noise_mm: world.sonar_noise_mm.unwrap_or(10.0),
            seed: world.sonar_seed.unwrap_or(1),
        });
        let m = |v: f64| v / 1000.0;
        let appear = world
            .appear
            .iter()
            .map(|a| Appearing {
                at_ns: start_ns + (a.at_s * 1e9) as u64,
                wall: Segment { a: (m(a.wall_mm[0]), m(a.wall_mm[1])), b: (m(a.wall_mm[2]), m(a.wall_mm[3])) },
            })
            .collect();
        Ok(World::new(walls, radius_m, sonar, appear))
    }

    /// Open space around the P3-DX ring (no wall: every reading is no echo).
    pub fn open() -> World {
        World::new(Map::default(), shared_types::sonar::P3DX_RADIUS_M, SonarRing::new(SonarConfig::default()), vec![])
    }

    /// `map` with walls `appear` to come, a body of `radius_m`, and the sonar `sonar`.
    pub fn new(map: Map, radius_m: f64, sonar: SonarRing, mut appear: Vec<Appearing>) -> Self {
        appear.sort_by_key(|a| a.at_ns);
        Self { map, radius_m, sonar, appear, next: 0, stall_bumpers: 0 }
    }

    /// The walls now.
    pub fn map(&self) -> &Map {
        &self.map
    }

    /// The sonar.
    pub fn sonar(&self) -> &SonarRing {
        &self.sonar
    }

    /// The walls due by `now` [ns] appear; returns the last of them (for the log).
    pub fn appear_due(&mut self, now: u64) -> Option<Segment> {
        let mut last = None;
        while let Some(a) = self.appear.get(self.next).filter(|a| a.at_ns <= now) {
            self.map.lines.push(a.wall);
            last = Some(a.wall);
            self.next += 1;
        }
        last
    }

    /// After `plant` stepped from `before`: a body that went into a wall is put back there
    /// with its wheels stalled; a wall within [`CONTACT_M`] presses the bumper segment facing
    /// it. Returns whether the wheels stalled.
    pub fn after_step(&mut self, plant: &mut Plant, before: &ModelState) -> bool {
        let after = *plant.true_state();
        let clearance = |s: &ModelState| self.map.nearest((s[0], s[1])).map_or(f64::INFINITY, |(_, d)| d);
        let (d0, d1) = (clearance(before), clearance(&after));
        let mut stalled = false;
        if d1 < self.radius_m && d1 < d0 {
            // the body would go into the wall: it stays, the pushing wheels stall
            plant.stall(before);
            self.stall_bumpers |= STALLED_BITS;
            stalled = true;
        }
        let s = *plant.true_state();
        if let Some((q, d)) = self.map.nearest((s[0], s[1])) {
            if d <= self.radius_m + CONTACT_M {
                self.stall_bumpers |= bumper_bit(wrap((q.1 - s[1]).atan2(q.0 - s[0]) - s[2]));
            }
        }
        stalled
    }

    /// Fires the sonar arrays due at `now` [ns] from the true pose (`enabled`: whether a disc's
    /// array is on).
    pub fn fire_due(&mut self, now: u64, pose: (f64, f64, f64), enabled: impl Fn(u8) -> bool) {
        self.sonar.fire_due(now, &self.map, pose, enabled);
    }

    /// Whether walls are still to appear.
    pub fn walls_to_come(&self) -> bool {
        self.next < self.appear.len()
    }

    /// Every disc reads once at `now` [ns] from `pose`: the first scan at power-on.
    pub fn fire_all(&mut self, now: u64, pose: (f64, f64, f64)) {
        self.sonar.fire_all(now, &self.map, pose);
    }

    /// Fires every sonar cycle due up to `now` [ns], all from `pose`, every array on (a
    /// simulation stepping in pieces: no firing is skipped).
    pub fn fire_until(&mut self, now: u64, pose: (f64, f64, f64)) {
        self.sonar.fire_until(now, &self.map, pose);
    }

    /// The readings since the last call: (disc, range [mm], fired at [ns]), oldest first.
    pub fn take_readings(&mut self) -> ([(u8, u16, u64); MAX_DISCS], usize) {
        self.sonar.take()
    }

    /// The stall and bumper bits since the last call.
    pub fn take_stall_bumpers(&mut self) -> u16 {
        std::mem::take(&mut self.stall_bumpers)
    }

    /// The readings and bits since the last call as the bus's [`Ranges`] for the state
    /// `state_seq` stamped `stamp_ns`; `read_ns` maps a firing time to the bus's clock.
    pub fn take_ranges(&mut self, stamp_ns: u64, state_seq: u64, read_ns: impl Fn(u64) -> u64) -> Ranges {
        let (readings, n) = self.take_readings();
        let layout = self.sonar.config().layout;
        let mut out = Ranges {
            timestamp_ns: stamp_ns,
            state_seq,
            max_range_m: layout.max_range_m,
            stall_bumpers: self.take_stall_bumpers() as u32,
            ..Ranges::default()
        };
        for &(disc, mm, at) in &readings[..n] {
            out.push(RangeReading::of_disc(&layout, disc, mm as f64, read_ns(at)));
        }
        out
    }
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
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
    use shared_types::config::PlantConfig;
    use shared_types::messages::{RANGE_ECHO, RANGE_INVALID, RANGE_NO_ECHO};
    use shared_types::sonar::SonarLayout;
    use shared_types::VelocityCommand;

    #[test]
    fn bumper_segments_count_from_the_robots_right() {
        assert_eq!(bumper_bit(0.0), 1 << 11, "dead ahead: the middle front segment");
        assert_eq!(bumper_bit(-1.5), 1 << 9, "front right");
        assert_eq!(bumper_bit(1.5), 1 << 13, "front left");
        assert_eq!(bumper_bit(std::f64::consts::PI), 1 << 3, "dead astern: the middle rear segment");
    }

    #[test]
    fn a_body_driven_at_a_wall_stops_at_it_with_its_front_bumper_pressed() {
        let map = Map::parse("LINES\n1000 -3000 1000 3000\n").unwrap();
        let sonar = SonarRing::new(SonarConfig { noise_mm: 0.0, ..Default::default() });
        let mut world = World::new(map, 0.25, sonar, vec![]);
        let mut plant =
            Plant::new(&PlantConfig { model: shared_types::config::PlantModel::Servo, ..Default::default() }, 0.15)
                .unwrap();
        let cmd = VelocityCommand { u_ref: 0.3, ..Default::default() };
        let mut stalled = false;
        for _ in 0..1000 {
            let before = *plant.true_state();
            plant.step(0.01, &cmd);
            stalled |= world.after_step(&mut plant, &before);
        }
        let s = plant.true_state();
        assert!(stalled && s[0] < 0.75 && s[0] > 0.74, "stopped at the wall: x {}", s[0]);
        let bits = world.take_stall_bumpers();
        assert_eq!(bits & STALLED_BITS, STALLED_BITS);
        assert_ne!(bits & (1 << 11), 0, "front middle bumper: {bits:#x}");
    }

    #[test]
    fn walls_appear_on_time_and_readings_become_ranges() {
        let map = Map::parse("LINES\n5000 -3000 5000 3000\n").unwrap();
        let sonar = SonarRing::new(SonarConfig { noise_mm: 0.0, ..Default::default() });
        let wall = Segment { a: (1.0, -1.0), b: (1.0, 1.0) };
        let mut world = World::new(map, 0.25, sonar, vec![Appearing { at_ns: 500, wall }]);
        assert_eq!(world.appear_due(499), None);
        assert_eq!(world.appear_due(500), Some(wall));
        assert_eq!(world.appear_due(10_000), None, "once");
        assert_eq!(world.map().lines.len(), 2);
        for k in 0..4u64 {
            world.fire_due(k * 40_000_000, (0.0, 0.0, 0.0), |_| true);
        }
        let r = world.take_ranges(7, 3, |t| t + 1);
        assert_eq!((r.count, r.state_seq, r.timestamp_ns), (8, 3, 7));
        let front = r.used().iter().find(|x| x.disc == 3).unwrap();
        assert_eq!(front.status, RANGE_ECHO);
        assert!((front.range_m - 0.834).abs() < 1e-9, "the perpendicular is in the beam: {front:?}");
        assert_eq!(front.read_ns, 120_000_001);
        let rear = r.used().iter().find(|x| x.disc == 11).unwrap();
        assert_eq!((rear.status, rear.range_m), (RANGE_NO_ECHO, 5.0));
        let l = SonarLayout::p3dx();
        assert_eq!(RangeReading::of_disc(&l, 3, 0.0, 0).status, RANGE_INVALID, "a range of 0 is no reading");
        assert_eq!(RangeReading::of_disc(&l, 40, 100.0, 0).status, RANGE_INVALID, "no such disc");
        assert_eq!(RangeReading::of_disc(&l, 3, 9000.0, 0).status, RANGE_NO_ECHO);
    }
}
