//! The dynamic-model parameter vector theta = [theta_1 .. theta_6] of paper eq. (1) and the
//! identified sets of controller-reference.md section 2 as named presets.
//!
//! Units: theta_1 [s], theta_2 [s], theta_3 [s m/rad^2], theta_4 [-], theta_5 [s/m], theta_6 [-].

use serde::{Deserialize, Serialize};

/// theta = [theta_1 .. theta_6] (index 0 is theta_1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Theta(pub [f64; 6]);

impl Theta {
    /// theta_i with the paper's 1-based index.
    pub fn get(&self, i: usize) -> f64 {
        self.0[i - 1]
    }

    /// Each component divided by `k` (the author's example starts from true / 1.5).
    pub fn divided_by(self, k: f64) -> Theta {
        Theta(self.0.map(|v| v / k))
    }

    /// Component-wise product with `factors` (a model mismatch, e.g. 15% more friction).
    pub fn scaled(self, factors: [f64; 6]) -> Theta {
        let mut out = self.0;
        for (o, f) in out.iter_mut().zip(factors) {
            *o *= f;
        }
        Theta(out)
    }

    /// Paper section 2: theta_1, theta_2, theta_4, theta_6 are positive for every physical robot.
    /// Returns the 1-based index of the first component that is not, or that is not finite.
    pub fn first_unphysical(&self) -> Option<usize> {
        for (i, v) in self.0.iter().enumerate() {
            if !v.is_finite() {
                return Some(i + 1);
            }
        }
        [1, 2, 4, 6].into_iter().find(|&i| self.get(i) <= 0.0)
    }
}

/// A named identified parameter set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Preset {
    /// Name used in configuration files.
    pub name: &'static str,
    /// What was identified.
    pub description: &'static str,
    /// The identified theta.
    pub theta: Theta,
}

/// All presets of controller-reference.md section 2, in its order.
pub const PRESETS: &[Preset] = &[
    Preset {
        name: "p3dx-laser",
        description: "Pioneer 3-DX with SICK laser (the default plant)",
        theta: Theta([0.2604, 0.2509, -0.000499, 0.9965, 0.00263, 1.0768]),
    },
    Preset {
        name: "p3dx",
        description: "Pioneer 3-DX without laser",
        theta: Theta([0.5338, 0.2168, -0.0134, 0.9560, -0.0843, 1.0590]),
    },
    Preset {
        name: "p3dx-2",
        description: "Pioneer 3-DX, second identification",
        theta: Theta([0.2183, 0.1918, -0.0050, 0.9993, -0.0279, 1.0142]),
    },
    Preset {
        name: "p2",
        description: "Pioneer 2, no onboard computer",
        theta: Theta([0.1992, 0.13736, 0.001954, 0.9907, 0.01554, 0.9866]),
    },
    Preset {
        name: "p2-pc",
        description: "Pioneer 2, with onboard computer",
        theta: Theta([0.3037, 0.2768, -0.0004018, 0.9835, 0.003818, 1.0725]),
    },
    Preset {
        name: "wheelchair-55",
        description: "Robotic wheelchair with a 55 kg person",
        theta: Theta([0.3759, 0.0188, 0.0128, 1.0027, -0.0015, 0.9808]),
    },
    Preset {
        name: "wheelchair-125",
        description: "Robotic wheelchair with a 125 kg person",
        theta: Theta([0.4263, 0.0289, 0.0058, 0.9883, 0.0134, 0.9931]),
    },
    Preset {
        name: "khepera3",
        description: "Khepera III",
        theta: Theta([0.0228, 0.0568, -0.0001, 1.0030, 0.0732, 0.9981]),
    },
];

/// Looks a preset up by name.
pub fn preset(name: &str) -> Option<&'static Preset> {
    PRESETS.iter().find(|p| p.name == name)
}

/// The preset names, comma-separated, for error messages.
pub fn preset_names() -> String {
    PRESETS.iter().map(|p| p.name).collect::<Vec<_>>().join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_is_physical() {
        for p in PRESETS {
            assert_eq!(p.theta.first_unphysical(), None, "{}", p.name);
        }
    }

    #[test]
    fn reference_time_constants_of_the_default_plant() {
        // controller-reference.md: theta_1/theta_4 ~ 0.26 s, theta_2/theta_6 ~ 0.23 s.
        let t = preset("p3dx-laser").unwrap().theta;
        assert!((t.get(1) / t.get(4) - 0.26).abs() < 0.01);
        assert!((t.get(2) / t.get(6) - 0.23).abs() < 0.01);
    }

    #[test]
    fn unphysical_sets_are_found() {
        let mut t = preset("p2").unwrap().theta;
        t.0[0] = 0.0;
        assert_eq!(t.first_unphysical(), Some(1));
        t.0[0] = f64::NAN;
        assert_eq!(t.first_unphysical(), Some(1));
        let mut t = preset("p2").unwrap().theta;
        t.0[5] = -1.0;
        assert_eq!(t.first_unphysical(), Some(6));
    }
}
