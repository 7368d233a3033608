//! Quantisation of the reported state (`[plant] quantize`), as a firmware or a simulator
//! reports it: what the controller measures is rounded, the robot itself is not.

use shared_types::config::Quantization;
use shared_types::RobotState;

/// Rounds `v` to the nearest multiple of `step`.
fn round_to(v: f64, step: f64) -> f64 {
    (v / step).round() * step
}

/// Rounds the measured pose and velocities of `s` to the resolution `q`.
pub fn quantize(s: &mut RobotState, q: Quantization) {
    let deg = std::f64::consts::PI / 180.0;
    let (psi_step, w_step) = match q {
        Quantization::None => return,
        Quantization::MmDeg => (deg, deg),
        // THPOS in 2 pi/4096 angle units; ROTVEL in 0.1 deg/s (aria-protocol.md 2.6)
        Quantization::Firmware => (std::f64::consts::TAU / 4096.0, 0.1 * deg),
    };
    s.x = round_to(s.x, 1e-3);
    s.y = round_to(s.y, 1e-3);
    s.u = round_to(s.u, 1e-3);
    s.psi = round_to(s.psi, psi_step);
    s.w = round_to(s.w, w_step);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounds_to_the_reported_units() {
        let raw = RobotState { x: 1.23456, y: -0.0004, psi: 0.5, u: 0.12345, w: 0.3, ..Default::default() };
        let mut a = raw;
        quantize(&mut a, Quantization::MmDeg);
        assert!((a.x - 1.235).abs() < 1e-12 && a.y.abs() < 1e-12 && (a.u - 0.123).abs() < 1e-12);
        assert!((a.psi.to_degrees() - 29.0).abs() < 1e-9 && (a.w.to_degrees() - 17.0).abs() < 1e-9);
        let mut f = raw;
        quantize(&mut f, Quantization::Firmware);
        assert!((f.psi * 4096.0 / std::f64::consts::TAU - 326.0).abs() < 1e-9);
        assert!((f.w.to_degrees() - 17.2).abs() < 1e-9);
        let mut n = raw;
        quantize(&mut n, Quantization::None);
        assert_eq!(n, raw);
    }
}
