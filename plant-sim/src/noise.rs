//! Seeded Gaussian measurement noise: the same seed gives the same sequence on every run and
//! every machine (PCG generator), so noisy scenarios stay reproducible.

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;
use shared_types::config::NoiseConfig;
use shared_types::RobotState;

/// Adds noise to measured states.
#[derive(Debug, Clone)]
pub struct MeasurementNoise {
    cfg: NoiseConfig,
    rng: Pcg64Mcg,
}

impl MeasurementNoise {
    /// A generator seeded from `cfg.seed`.
    pub fn new(cfg: NoiseConfig) -> Self {
        Self { cfg, rng: Pcg64Mcg::seed_from_u64(cfg.seed) }
    }

    fn normal(&mut self, std: f64) -> f64 {
        if std == 0.0 {
            return 0.0;
        }
        let z: f64 = StandardNormal.sample(&mut self.rng);
        std * z
    }

    /// Perturbs pose and velocities of `s` in place.
    pub fn apply(&mut self, s: &mut RobotState) {
        s.x += self.normal(self.cfg.pos_std_m);
        s.y += self.normal(self.cfg.pos_std_m);
        s.psi += self.normal(self.cfg.psi_std_rad);
        s.u += self.normal(self.cfg.u_std);
        s.w += self.normal(self.cfg.w_std);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_noise_and_roughly_the_configured_spread() {
        let cfg = NoiseConfig::default();
        let (mut a, mut b) = (MeasurementNoise::new(cfg), MeasurementNoise::new(cfg));
        let mut sum_sq = 0.0;
        let n = 20_000;
        for _ in 0..n {
            let (mut s1, mut s2) = (RobotState::default(), RobotState::default());
            a.apply(&mut s1);
            b.apply(&mut s2);
            assert_eq!(s1, s2);
            assert_eq!(s1.psi, 0.0);
            sum_sq += s1.x * s1.x;
        }
        let std = (sum_sq / n as f64).sqrt();
        assert!((std - 0.01).abs() < 0.0005, "std {std}");
        let mut c = MeasurementNoise::new(NoiseConfig { seed: 2, ..cfg });
        let mut s3 = RobotState::default();
        c.apply(&mut s3);
        let mut d = MeasurementNoise::new(cfg);
        let mut s4 = RobotState::default();
        d.apply(&mut s4);
        assert_ne!(s3, s4);
    }
}
