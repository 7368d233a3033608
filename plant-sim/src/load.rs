//! The load model: the parameter set of a robot carrying a payload, derived from the physical
//! formulas of paper section 2 (no loaded Pioneer set has been published).
//!
//! From section 2 (with the typo fixed: theta_1's denominator is 2 r k_PT):
//!
//! ```text
//! theta_1 = [Ra/ka (m Rt r + 2 Ie) + 2 r k_DT] / (2 r k_PT)    = c1 m + (rotor, k_DT terms)
//! theta_3 = Ra/ka m b Rt / (2 k_PT)                            = c1 m b
//! theta_2 = [Ra/ka (Ie d^2 + 2 Rt r (Iz + m b^2)) + 2 r d k_DR] / (2 r d k_PR)
//!                                                              = c2 I_B + (rotor, k_DR terms)
//! theta_5 = Ra/ka m b Rt / (d k_PR)                            = c2 m b
//! theta_4, theta_6: motor and friction constants only, independent of m and Iz.
//! ```
//!
//! with c1 = Ra Rt / (2 ka k_PT), c2 = Ra Rt / (ka d k_PR) and I_B = Iz + m b^2 the yaw inertia
//! about the axle centre. Assumptions, stated because they decide the numbers:
//!
//! 1. The rotor inertia I_e and the servo derivative gains k_DT, k_DR are negligible next to the
//!    body terms, so the identified theta_1 = c1 m0 and theta_2 = c2 I_B0. This gives c1 and c2
//!    from the preset and the robot mass m0; it is the upper bound of the load's effect.
//! 2. The robot body is a uniform box m0 x (length x width): I_B0 = m0 (L^2 + W^2)/12 + m0 b0^2,
//!    with b0 = theta_3 / theta_1 (from the two formulas above).
//! 3. The payload is a uniform box of its own footprint whose centre is `offset_m` ahead of the
//!    axle: it adds dm to m, dm offset to m b, and dm (L^2 + W^2)/12 + dm offset^2 to I_B.
//! 4. theta_4 and theta_6 do not change (real tyre friction grows with load; not modelled).
//!
//! A zero payload returns the preset exactly.

use shared_types::config::LoadConfig;
use shared_types::Theta;

/// The parameters of the robot `base` (identified unloaded) carrying the payload `load`.
pub fn loaded_theta(base: Theta, load: &LoadConfig) -> Theta {
    let t = base.0;
    let m0 = load.robot_mass_kg;
    let dm = load.mass_kg;
    let c1 = t[0] / m0;
    let b0 = t[2] / t[0];
    let i_b0 = m0 * (load.robot_length_m.powi(2) + load.robot_width_m.powi(2)) / 12.0 + m0 * b0 * b0;
    let c2 = t[1] / i_b0;
    let di_b = dm * (load.length_m.powi(2) + load.width_m.powi(2)) / 12.0 + dm * load.offset_m.powi(2);
    let d_mb = dm * load.offset_m;
    Theta([t[0] + c1 * dm, t[1] + c2 * di_b, t[2] + c1 * d_mb, t[3], t[4] + c2 * d_mb, t[5]])
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::params::preset;

    fn p3dx() -> Theta {
        preset("p3dx-laser").unwrap().theta
    }

    #[test]
    fn unloaded_case_returns_the_identified_preset() {
        let load = LoadConfig { mass_kg: 0.0, offset_m: 0.1, ..Default::default() };
        assert_eq!(loaded_theta(p3dx(), &load), p3dx());
    }

    #[test]
    fn full_payload_scales_the_inertial_terms_only() {
        let l = LoadConfig::default(); // 23 kg centred on the axle
        let t = loaded_theta(p3dx(), &l);
        let base = p3dx();
        // theta_1 scales with total mass: (16 + 23) / 16
        assert!((t.get(1) / base.get(1) - 39.0 / 16.0).abs() < 1e-12);
        assert!(t.get(2) > 1.5 * base.get(2));
        // centred payload: m b unchanged, so theta_3 and theta_5 unchanged; friction unchanged
        assert_eq!((t.get(3), t.get(4), t.get(5), t.get(6)), (base.get(3), base.get(4), base.get(5), base.get(6)));
        assert_eq!(t.first_unphysical(), None);
    }

    #[test]
    fn payload_ahead_of_the_axle_moves_theta_3_and_theta_5() {
        let l = LoadConfig { offset_m: 0.1, ..Default::default() };
        let t = loaded_theta(p3dx(), &l);
        assert!(t.get(3) > p3dx().get(3) && t.get(5) > p3dx().get(5));
        // both come from the same m b: their increments keep the ratio c1 / c2
        let c1 = p3dx().get(1) / l.robot_mass_kg;
        assert!(((t.get(3) - p3dx().get(3)) - c1 * 23.0 * 0.1).abs() < 1e-12);
    }
}
