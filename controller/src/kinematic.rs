//! The kinematic controller, paper eq. (4), on the point of interest h at distance a ahead of
//! the wheel axle:
//!
//! ```text
//! v_c = A^-1(psi) [ x_d' + l_x tanh(k_x/l_x x~) ;  y_d' + l_y tanh(k_y/l_y y~) ]
//! A^-1 = [ cos psi  sin psi ; -sin psi / a  cos psi / a ]        (inverse of eq. 2's A)
//! ```
//!
//! Owns nothing but the gains and a; the dynamic part lives in `dynamic.rs`.

use shared_types::config::KinematicGains;

use crate::{RefPoint, Vec2};

/// Eq. (4) with its gains and the distance a.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct KinematicLaw {
    gains: KinematicGains,
    a: f64,
}

/// sin psi and cos psi, evaluated once per step and shared by eq. (2), eq. (4) and its rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Heading {
    /// psi [rad].
    pub psi: f64,
    /// sin psi.
    pub sin: f64,
    /// cos psi.
    pub cos: f64,
}

impl Heading {
    /// The heading psi.
    pub fn of(psi: f64) -> Self {
        let (sin, cos) = psi.sin_cos();
        Self { psi, sin, cos }
    }
}

/// What eq. (4) produced for one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KinematicOutput {
    /// v_c = [u_c, w_c] [m/s, rad/s].
    pub v_c: Vec2,
    /// h~ = h_d - h [m].
    pub h_tilde: Vec2,
    /// The saturated terms [l_x tanh(k_x/l_x x~), l_y tanh(k_y/l_y y~)] [m/s].
    pub saturated: Vec2,
    /// [tanh(k_x/l_x x~), tanh(k_y/l_y y~)], for the rate's sech^2 = 1 - tanh^2.
    tanh: Vec2,
}

impl KinematicLaw {
    /// A law with gains k_x, k_y, l_x, l_y and distance a.
    pub fn new(gains: KinematicGains, a: f64) -> Self {
        Self { gains, a }
    }

    /// The gains k_x, k_y, l_x, l_y.
    pub fn gains(&self) -> KinematicGains {
        self.gains
    }

    /// The distance a [m].
    pub fn a(&self) -> f64 {
        self.a
    }

    /// h: the point of interest, a ahead of the axle centre (x, y) along the heading.
    pub fn point_of_interest(&self, x: f64, y: f64, hd: Heading) -> Vec2 {
        Vec2::new(x + self.a * hd.cos, y + self.a * hd.sin)
    }

    /// Eq. (2): h' = A(psi) v.
    pub fn h_dot(&self, hd: Heading, v: Vec2) -> Vec2 {
        let (s, c) = (hd.sin, hd.cos);
        Vec2::new(v.x * c - self.a * v.y * s, v.x * s + self.a * v.y * c)
    }

    fn a_inv_times(&self, hd: Heading, q: Vec2) -> Vec2 {
        let (s, c) = (hd.sin, hd.cos);
        Vec2::new(c * q.x + s * q.y, (-s * q.x + c * q.y) / self.a)
    }

    /// Eq. (4): v_c for the point of interest `h` with heading `hd` and reference `r`.
    pub fn command(&self, h: Vec2, hd: Heading, r: &RefPoint) -> KinematicOutput {
        let g = &self.gains;
        let h_tilde = r.pos - h;
        let tanh = Vec2::new((g.kx / g.lx * h_tilde.x).tanh(), (g.ky / g.ly * h_tilde.y).tanh());
        let saturated = Vec2::new(g.lx * tanh.x, g.ly * tanh.y);
        let v_c = self.a_inv_times(hd, r.vel + saturated);
        KinematicOutput { v_c, h_tilde, saturated, tanh }
    }

    /// d/dt of eq. (4), analytically, from that step's `out`: with q = h_d' + L tanh(K h~ / L),
    /// v_c' = (dA^-1/dt) q + A^-1 q', psi' = w, q'_i = h_d''_i + k_i sech^2(k_i h~_i / l_i) h~'_i and
    /// h~' = h_d' - A(psi) v. Needs the reference's second derivative and the measured v.
    pub fn command_rate(&self, out: &KinematicOutput, hd: Heading, v: Vec2, r: &RefPoint) -> Vec2 {
        let g = &self.gains;
        let q = r.vel + out.saturated;
        let h_tilde_dot = r.vel - self.h_dot(hd, v);
        let sech2 = |t: f64| 1.0 - t.powi(2);
        let q_dot = Vec2::new(
            r.acc.x + g.kx * sech2(out.tanh.x) * h_tilde_dot.x,
            r.acc.y + g.ky * sech2(out.tanh.y) * h_tilde_dot.y,
        );
        let (s, c) = (hd.sin, hd.cos);
        let w = v.y;
        let d_ainv_q = Vec2::new(w * (-s * q.x + c * q.y), w * (-c * q.x - s * q.y) / self.a);
        d_ainv_q + self.a_inv_times(hd, q_dot)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn law() -> KinematicLaw {
        KinematicLaw::new(KinematicGains { kx: 0.4, ky: 0.3, lx: 0.2, ly: 0.25 }, 0.2)
    }

    fn reference(px: f64, py: f64, vx: f64, vy: f64) -> RefPoint {
        RefPoint { pos: Vec2::new(px, py), vel: Vec2::new(vx, vy), acc: Vec2::zeros() }
    }

    proptest! {
    // nothing a test run does writes into the repository (no regression files)
    #![proptest_config(ProptestConfig { failure_persistence: None, ..ProptestConfig::default() })]

        /// The saturated terms never exceed l_x, l_y, however large the error.
        #[test]
        fn tanh_terms_stay_within_l(ex in -1e6f64..1e6, ey in -1e6f64..1e6, psi in -10.0f64..10.0) {
            let k = law();
            let out = k.command(Vec2::zeros(), Heading::of(psi), &reference(ex, ey, 0.0, 0.0));
            prop_assert!(out.saturated.x.abs() <= 0.2 + 1e-12);
            prop_assert!(out.saturated.y.abs() <= 0.25 + 1e-12);
        }

        /// Section 3.2: under perfect velocity tracking (v = v_c), h~' = -L tanh(K h~ / L), so
        /// V = h~^T h~ / 2 has V' = h~^T h~' < 0 for every non-zero error.
        #[test]
        fn lyapunov_function_decreases_under_perfect_velocity_tracking(
            ex in -5.0f64..5.0, ey in -5.0f64..5.0, psi in -3.2f64..3.2,
            vx in -0.5f64..0.5, vy in -0.5f64..0.5,
        ) {
            prop_assume!(ex.abs() + ey.abs() > 1e-6);
            let k = law();
            let h = Vec2::new(0.3, -0.1);
            let r = reference(h.x + ex, h.y + ey, vx, vy);
            let out = k.command(h, Heading::of(psi), &r);
            // Perfect tracking: the robot moves with v = v_c, so h' = A v_c (eq. 2).
            let h_tilde_dot = r.vel - k.h_dot(Heading::of(psi), out.v_c);
            let v_dot = out.h_tilde.dot(&h_tilde_dot);
            prop_assert!(v_dot < 0.0, "V' = {v_dot}");
            // and h~' is exactly the closed loop of eq. (5)
            prop_assert!((h_tilde_dot + out.saturated).norm() < 1e-9);
        }

        /// The analytic derivative agrees with a central difference along a true motion.
        #[test]
        fn analytic_rate_matches_numerical_derivative(
            ex in -1.0f64..1.0, ey in -1.0f64..1.0, psi in -3.0f64..3.0,
            u in -0.5f64..0.5, w in -1.0f64..1.0,
        ) {
            let k = law();
            let omega = 0.25;
            let eight = |t: f64| RefPoint {
                pos: Vec2::new(ex + (2.0 * omega * t).sin(), ey + (omega * t).cos() - 1.0),
                vel: Vec2::new(2.0 * omega * (2.0 * omega * t).cos(), -omega * (omega * t).sin()),
                acc: Vec2::new(-4.0 * omega * omega * (2.0 * omega * t).sin(), -omega * omega * (omega * t).cos()),
            };
            let v = Vec2::new(u, w);
            // Robot at (0,0) heading psi moving with constant v: exact kinematics for small dt.
            let pose = |t: f64| {
                let p = psi + w * t;
                let (x, y) = if w.abs() < 1e-12 {
                    (u * t * psi.cos(), u * t * psi.sin())
                } else {
                    (u / w * (p.sin() - psi.sin()), -u / w * (p.cos() - psi.cos()))
                };
                (k.point_of_interest(x, y, Heading::of(p)), Heading::of(p))
            };
            let dt = 1e-5;
            let (hp, pp) = pose(dt);
            let (hm, pm) = pose(-dt);
            let numeric = (k.command(hp, pp, &eight(dt)).v_c - k.command(hm, pm, &eight(-dt)).v_c) / (2.0 * dt);
            let (h0, p0) = pose(0.0);
            let out = k.command(h0, p0, &eight(0.0));
            let analytic = k.command_rate(&out, p0, v, &eight(0.0));
            prop_assert!((numeric - analytic).norm() < 1e-5 * (1.0 + analytic.norm()), "{numeric} vs {analytic}");
        }
    }

    #[test]
    fn zero_error_and_zero_reference_velocity_give_zero_command() {
        // Paper Note 1: w_c = 0 when x~ = y~ = 0 and x_d' = y_d' = 0.
        let k = law();
        let h = Vec2::new(1.0, 2.0);
        let out = k.command(h, Heading::of(0.7), &reference(1.0, 2.0, 0.0, 0.0));
        assert_eq!(out.v_c, Vec2::zeros());
    }
}
