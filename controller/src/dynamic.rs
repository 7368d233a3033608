//! The dynamic compensation: turns the kinematic law's v_c into the command v_ref = R theta^
//! sent to the robot's velocity loops, where R is a 2x6 regressor linear in theta.
//!
//! Two forms (controller-reference.md section 3), selectable per scenario:
//!
//! ```text
//! 2008 (paper eqs. 7-9):  s = v_c' + K v~
//!     G = [ s1 0  -w^2  u  0    0 ;  0 s2  0  0  u w  w ]
//! later form (ICAR 2009, JIRS 2017; used by the author's adaptive example):
//!     s = v_c' + L tanh(K v~ / L)
//!     Y = [ s1 0  -w w_c  u_c  0  0 ;  0 s2  (u_c w - u w_c)  0  u w_c  w_c ]
//! ```
//!
//! with v~ = v_c - v. Typo fixed from the paper text: eq. (7) prints theta_2 in third position;
//! it is theta_3.

use shared_types::config::{CompensationForm, DynamicConfig};

use crate::{Regressor, Vec2, Vec6};

/// The compensation with its form and gains k_u, k_w (and l_u, l_w for the later form).
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct DynamicCompensation {
    cfg: DynamicConfig,
}

/// One sample of the compensation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CompensationOutput {
    /// v_ref = [u_ref, w_ref].
    pub v_ref: Vec2,
    /// The regressor R with v_ref = R theta^ (zero for kinematic-only).
    pub regressor: Regressor,
    /// v~ = v_c - v.
    pub v_tilde: Vec2,
    /// s, the commanded acceleration (zero for kinematic-only).
    pub s: Vec2,
}

/// Eq. (8): G(s, u, w) of the 2008 law.
pub fn regressor_2008(s: Vec2, v: Vec2) -> Regressor {
    let (u, w) = (v.x, v.y);
    #[rustfmt::skip]
    let g = Regressor::new(
        s.x, 0.0, -w * w, u,   0.0,   0.0,
        0.0, s.y, 0.0,    0.0, u * w, w,
    );
    g
}

/// The later form's Y(s, v, v_c): v_ref = H s + C(v) v_c + F(v) v_c regrouped linearly in theta,
/// with H = diag(th1, th2), C = [0 -th3 w; th3 w 0], F = diag(th4, th6 + (th5 - th3) u).
pub fn regressor_later(s: Vec2, v: Vec2, v_c: Vec2) -> Regressor {
    let (u, w) = (v.x, v.y);
    let (uc, wc) = (v_c.x, v_c.y);
    #[rustfmt::skip]
    let y = Regressor::new(
        s.x, 0.0, -w * wc,          uc,  0.0,    0.0,
        0.0, s.y, uc * w - u * wc,  0.0, u * wc, wc,
    );
    y
}

/// Eq. (6)'s regressor: the model written as v_ref = [u' 0 -w^2 u 0 0 ; 0 w' 0 0 u w w] theta.
pub fn model_regressor(v_dot: Vec2, v: Vec2) -> Regressor {
    regressor_2008(v_dot, v)
}

impl DynamicCompensation {
    /// A compensation of the configured form.
    pub fn new(cfg: DynamicConfig) -> Self {
        Self { cfg }
    }

    /// The form in use.
    pub fn form(&self) -> CompensationForm {
        self.cfg.form
    }

    /// s = [s1, s2]: the 2008 law's sigma (eq. 7) or the later form's saturated version.
    pub fn s(&self, v_c_dot: Vec2, v_tilde: Vec2) -> Vec2 {
        let c = &self.cfg;
        match c.form {
            CompensationForm::Later => Vec2::new(
                v_c_dot.x + c.lu * (c.ku / c.lu * v_tilde.x).tanh(),
                v_c_dot.y + c.lw * (c.kw / c.lw * v_tilde.y).tanh(),
            ),
            _ => Vec2::new(v_c_dot.x + c.ku * v_tilde.x, v_c_dot.y + c.kw * v_tilde.y),
        }
    }

    /// v_ref = R theta^ for desired velocities `v_c` (rate `v_c_dot`), measured `v`.
    pub fn compensate(&self, v_c: Vec2, v_c_dot: Vec2, v: Vec2, theta_hat: &Vec6) -> CompensationOutput {
        self.compensate_clipped(v_c, v_c_dot, v, theta_hat, None)
    }

    /// [`compensate`](Self::compensate) with s clipped to `s_max` = [|u'| max, |w'| max] when
    /// given (the robust law's saturation awareness; the paper's law passes None).
    pub fn compensate_clipped(
        &self,
        v_c: Vec2,
        v_c_dot: Vec2,
        v: Vec2,
        theta_hat: &Vec6,
        s_max: Option<Vec2>,
    ) -> CompensationOutput {
        let v_tilde = v_c - v;
        if self.cfg.form == CompensationForm::KinematicOnly {
            return CompensationOutput { v_ref: v_c, regressor: Regressor::zeros(), v_tilde, s: Vec2::zeros() };
        }
        let mut s = self.s(v_c_dot, v_tilde);
        if let Some(m) = s_max {
            s = Vec2::new(s.x.clamp(-m.x, m.x), s.y.clamp(-m.y, m.y));
        }
        let regressor = match self.cfg.form {
            CompensationForm::Paper2008 => regressor_2008(s, v),
            _ => regressor_later(s, v, v_c),
        };
        CompensationOutput { v_ref: regressor * theta_hat, regressor, v_tilde, s }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn theta_strategy() -> impl Strategy<Value = Vec6> {
        prop::array::uniform6(-2.0f64..2.0).prop_map(Vec6::from)
    }

    fn vec2() -> impl Strategy<Value = Vec2> {
        (-2.0f64..2.0, -2.0f64..2.0).prop_map(|(a, b)| Vec2::new(a, b))
    }

    proptest! {
    // nothing a test run does writes into the repository (no regression files)
    #![proptest_config(ProptestConfig { failure_persistence: None, ..ProptestConfig::default() })]

        /// Eq. (8): G theta equals the explicit law (7): u_ref = th1 s1 - th3 w^2 + th4 u,
        /// w_ref = th2 s2 + th5 u w + th6 w.
        #[test]
        fn regressor_2008_reproduces_eq_7(th in theta_strategy(), s in vec2(), v in vec2()) {
            let out = regressor_2008(s, v) * th;
            let (u, w) = (v.x, v.y);
            let u_ref = th[0] * s.x - th[2] * w * w + th[3] * u;
            let w_ref = th[1] * s.y + th[4] * u * w + th[5] * w;
            prop_assert!((out.x - u_ref).abs() < 1e-12 && (out.y - w_ref).abs() < 1e-12);
        }

        /// The later form: Y theta equals H s + C(v) v_c + F(v) v_c.
        #[test]
        fn regressor_later_reproduces_the_skew_symmetric_split(th in theta_strategy(), s in vec2(), v in vec2(), vc in vec2()) {
            let out = regressor_later(s, v, vc) * th;
            let (u, w) = (v.x, v.y);
            let h = nalgebra::Matrix2::new(th[0], 0.0, 0.0, th[1]);
            let c = nalgebra::Matrix2::new(0.0, -th[2] * w, th[2] * w, 0.0);
            let f = nalgebra::Matrix2::new(th[3], 0.0, 0.0, th[5] + (th[4] - th[2]) * u);
            let expected = h * s + c * vc + f * vc;
            prop_assert!((out - expected).norm() < 1e-12);
            // C is skew-symmetric: x^T C x = 0 for every x.
            prop_assert!((vc.transpose() * c * vc)[0].abs() < 1e-12);
        }

        /// With v_c = v both forms describe the same model: Y(s, v, v) = G(s, v).
        #[test]
        fn forms_agree_when_velocity_is_tracked(s in vec2(), v in vec2()) {
            prop_assert!((regressor_later(s, v, v) - regressor_2008(s, v)).norm() < 1e-12);
        }
    }

    #[test]
    fn kinematic_only_passes_v_c_through() {
        let d = DynamicCompensation::new(DynamicConfig { form: CompensationForm::KinematicOnly, ..Default::default() });
        let out = d.compensate(Vec2::new(0.3, 0.1), Vec2::new(1.0, 1.0), Vec2::zeros(), &Vec6::repeat(1.0));
        assert_eq!(out.v_ref, Vec2::new(0.3, 0.1));
    }

    #[test]
    fn later_form_saturates_the_velocity_error_term() {
        let d = DynamicCompensation::new(DynamicConfig::default());
        let s = d.s(Vec2::zeros(), Vec2::new(100.0, -100.0));
        assert!((s.x - 1.0).abs() < 1e-12 && (s.y + 1.0).abs() < 1e-12);
    }
}
