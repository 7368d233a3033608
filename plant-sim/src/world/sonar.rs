//! A sonar ring on a [`Map`] (the P3-DX's by default: `shared_types::sonar::P3DX`, ARIA's
//! `p3dx-sh.p`), fired as ARCOS fires it: every sonar cycle (CONFIG SONARCYCLE, 40 ms) each
//! enabled array of 8 discs fires its next disc in its polling sequence (front 0..7, rear
//! 8..15), and the SIP carries the readings taken since the last one.
//!
//! A reading is the nearest wall within the beam (a cone of the layout's beam width, sampled
//! by rays), plus Gaussian noise; no echo within the maximum range reads as the maximum (as
//! AMRISim reports 5000 mm).

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;
use shared_types::sonar::{SonarLayout, MAX_DISCS};

use super::Map;

/// Discs per array (ARCOS fires one per array per cycle).
const ARRAY: usize = 8;
/// Arrays a ring of [`MAX_DISCS`] has.
const ARRAYS: usize = MAX_DISCS / ARRAY;

/// Sonar settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SonarConfig {
    /// The discs, the maximum range and the beam.
    pub layout: SonarLayout,
    /// Time between firings of one array [ms] (SONARCYCLE).
    pub cycle_ms: f64,
    /// Standard deviation of the range noise [mm].
    pub noise_mm: f64,
    /// Noise seed (the same seed gives the same readings).
    pub seed: u64,
}

impl Default for SonarConfig {
    fn default() -> Self {
        Self { layout: SonarLayout::p3dx(), cycle_ms: 40.0, noise_mm: 10.0, seed: 1 }
    }
}

impl SonarConfig {
    /// The maximum range [mm].
    pub fn max_range_mm(&self) -> f64 {
        self.layout.max_range_m * 1000.0
    }
}

/// Rays per beam.
const RAYS: usize = 7;

/// The ring: its schedule, the readings waiting for the next SIP.
#[derive(Debug, Clone)]
pub struct SonarRing {
    cfg: SonarConfig,
    next_fire_ns: Option<u64>,
    /// Position in each array's polling sequence (front, rear, ...).
    index: [usize; ARRAYS],
    rng: Pcg64Mcg,
    /// (disc, range [mm], fired at [ns]).
    readings: [(u8, u16, u64); MAX_DISCS],
    count: usize,
}

impl SonarRing {
    /// A ring with these settings.
    pub fn new(cfg: SonarConfig) -> Self {
        Self {
            cfg,
            next_fire_ns: None,
            index: [0; ARRAYS],
            rng: Pcg64Mcg::seed_from_u64(cfg.seed),
            readings: [(0, 0, 0); MAX_DISCS],
            count: 0,
        }
    }

    /// The range [mm] disc `disc` reads at robot pose (x [m], y [m], psi [rad]), noise-free.
    pub fn range_mm(&self, map: &Map, pose: (f64, f64, f64), disc: usize) -> f64 {
        let u = self.cfg.layout.discs()[disc];
        let (s, c) = pose.2.sin_cos();
        let (sx, sy) = (u.x_m, u.y_m);
        let o = (pose.0 + c * sx - s * sy, pose.1 + s * sx + c * sy);
        let max = self.cfg.layout.max_range_m;
        let half = self.cfg.layout.beam_rad / 2.0;
        let dir = pose.2 + u.th_rad;
        let hit = (0..RAYS)
            .filter_map(|i| {
                let off = if RAYS > 1 { -half + 2.0 * half * i as f64 / (RAYS - 1) as f64 } else { 0.0 };
                map.ray(o, dir + off, max)
            })
            .fold(f64::INFINITY, f64::min);
        if hit.is_finite() {
            hit * 1000.0
        } else {
            self.cfg.max_range_mm()
        }
    }

    /// The settings.
    pub fn config(&self) -> &SonarConfig {
        &self.cfg
    }

    /// Fires every array whose cycle is due at `now` [ns] (`enabled` tells whether a disc's
    /// array is on), at robot pose `pose`, and keeps the readings for the next SIP.
    pub fn fire_due(&mut self, now: u64, map: &Map, pose: (f64, f64, f64), enabled: impl Fn(u8) -> bool) {
        let cycle = (self.cfg.cycle_ms * 1e6) as u64;
        let next = *self.next_fire_ns.get_or_insert(now);
        if now < next {
            return;
        }
        // one firing per due cycle; after a stall, no burst of catch-up firings
        self.next_fire_ns = Some(if now - next > cycle { now + cycle } else { next + cycle });
        let n = self.cfg.layout.len();
        for array in 0..n.div_ceil(ARRAY) {
            let size = (n - array * ARRAY).min(ARRAY);
            let disc = (array * ARRAY + self.index[array] % size) as u8;
            self.index[array] = (self.index[array] + 1) % size;
            if !enabled(disc) {
                continue;
            }
            let clean = self.range_mm(map, pose, disc as usize);
            let max_mm = self.cfg.max_range_mm();
            let noisy = if clean < max_mm && self.cfg.noise_mm > 0.0 {
                let z: f64 = StandardNormal.sample(&mut self.rng);
                clean + self.cfg.noise_mm * z
            } else {
                clean
            };
            // an echo closer than 1 mm reads 1 mm: 0 is no reading
            let r = noisy.round().clamp(1.0, max_mm.min(u16::MAX as f64)) as u16;
            if self.count == self.readings.len() {
                self.readings.copy_within(1.., 0);
                self.count -= 1;
            }
            self.readings[self.count] = (disc, r, now);
            self.count += 1;
        }
    }

    /// Fires every disc once at `now` [ns] from `pose` (a simulated robot's first scan at
    /// power-on, so that it does not start blind); the schedule is not moved.
    pub fn fire_all(&mut self, now: u64, map: &Map, pose: (f64, f64, f64)) {
        for disc in 0..self.cfg.layout.len() {
            let r = self.range_mm(map, pose, disc).round().clamp(1.0, self.cfg.max_range_mm().min(u16::MAX as f64));
            if self.count == self.readings.len() {
                self.readings.copy_within(1.., 0);
                self.count -= 1;
            }
            self.readings[self.count] = (disc as u8, r as u16, now);
            self.count += 1;
        }
    }

    /// Fires every cycle due up to `now` [ns] at its own time, from `pose`, every array on.
    pub fn fire_until(&mut self, now: u64, map: &Map, pose: (f64, f64, f64)) {
        let cycle = ((self.cfg.cycle_ms * 1e6) as u64).max(1);
        let first = *self.next_fire_ns.get_or_insert(now);
        let mut t = first;
        while t <= now {
            self.fire_due(t, map, pose, |_| true);
            t += cycle;
        }
    }

    /// The readings since the last call (disc, range [mm], fired at [ns]), oldest first;
    /// clears them.
    pub fn take(&mut self) -> ([(u8, u16, u64); MAX_DISCS], usize) {
        let out = (self.readings, self.count);
        self.count = 0;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall() -> Map {
        Map::parse("LINES\n2000 -3000 2000 3000\n").unwrap()
    }

    #[test]
    fn front_discs_see_the_wall_at_its_perpendicular_distance_and_rear_ones_see_nothing() {
        let ring = SonarRing::new(SonarConfig::default());
        let m = wall();
        // discs 3 and 4 face +-10 deg: the 30 deg beam contains the perpendicular
        for d in [3, 4] {
            assert!((ring.range_mm(&m, (0.0, 0.0, 0.0), d) - 1834.0).abs() < 1e-6);
        }
        assert_eq!(ring.range_mm(&m, (0.0, 0.0, 0.0), 11), 5000.0);
        // turned around, the rear array sees it
        assert!(ring.range_mm(&m, (0.0, 0.0, std::f64::consts::PI), 11) < 2000.0);
    }

    #[test]
    fn each_array_fires_one_disc_per_cycle_in_sequence() {
        let mut ring = SonarRing::new(SonarConfig { noise_mm: 0.0, ..Default::default() });
        let m = wall();
        for k in 0..3u64 {
            ring.fire_due(k * 40_000_000, &m, (0.0, 0.0, 0.0), |_| true);
            ring.fire_due(k * 40_000_000 + 1, &m, (0.0, 0.0, 0.0), |_| true); // not due again
        }
        let (r, n) = ring.take();
        let discs: Vec<u8> = r[..n].iter().map(|x| x.0).collect();
        assert_eq!(r[1].2, 0, "each reading keeps when it was fired");
        assert_eq!(r[5].2, 80_000_000);
        assert_eq!(discs, [0, 8, 1, 9, 2, 10]);
        assert_eq!(ring.take().1, 0);
        ring.fire_due(120_000_000, &m, (0.0, 0.0, 0.0), |d| d < 8);
        let (r, n) = ring.take();
        assert_eq!(&r[..n], &[(3, 1834, 120_000_000)], "rear array off: only the front fired");
    }
}
