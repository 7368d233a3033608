//! Where a robot's range sensors sit: the sonar ring's discs in `base_link` (x forward, y left,
//! from the centre of rotation, the wheel-axle centre of the paper's Fig. 1), and the bumper
//! bits of the ARCOS SIP's STALL AND BUMPERS word (aria-protocol.md 2.6).
//!
//! One table for the emulator, plant-sim's world, the bridge, the guard and the ROS 2 gateway's
//! static transforms: the P3-DX's by default, another robot's from the scenario
//! (`[sensors] discs`).

use serde::{Deserialize, Serialize};

/// Discs a ring may have (ARCOS numbers them in a byte; the SIP carries up to 32 per cycle).
pub const MAX_DISCS: usize = 32;

/// One transducer: its position [m] and the direction it faces [rad, + = CCW] in `base_link`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Disc {
    /// Forward of the axle centre [m].
    pub x_m: f64,
    /// Left of it [m].
    pub y_m: f64,
    /// Facing [rad].
    pub th_rad: f64,
}

const fn disc(x_mm: f64, y_mm: f64, th_deg: f64) -> Disc {
    Disc { x_m: x_mm / 1000.0, y_m: y_mm / 1000.0, th_rad: th_deg * (std::f64::consts::PI / 180.0) }
}

/// The P3-DX's 16 discs (ARIA `p3dx-sh.p`, `SonarUnit <n> <x mm> <y mm> <th deg>`): 0-7 the
/// front array from left to right, 8-15 the rear array from right to left.
pub const P3DX: [Disc; 16] = [
    disc(69.0, 136.0, 90.0),
    disc(114.0, 119.0, 50.0),
    disc(148.0, 78.0, 30.0),
    disc(166.0, 27.0, 10.0),
    disc(166.0, -27.0, -10.0),
    disc(148.0, -78.0, -30.0),
    disc(114.0, -119.0, -50.0),
    disc(69.0, -136.0, -90.0),
    disc(-157.0, -136.0, -90.0),
    disc(-203.0, -119.0, -130.0),
    disc(-237.0, -78.0, -150.0),
    disc(-255.0, -27.0, -170.0),
    disc(-255.0, 27.0, 170.0),
    disc(-237.0, 78.0, 150.0),
    disc(-203.0, 119.0, 130.0),
    disc(-157.0, 136.0, 90.0),
];

/// The P3-DX's body radius [m] (ARIA `RobotRadius 250`): the footprint the walls stop and the
/// guard keeps clear, a circle about the axle centre.
pub const P3DX_RADIUS_M: f64 = 0.25;

/// A ring: up to [`MAX_DISCS`] discs, fixed size (no allocation on the control path).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SonarLayout {
    discs: [Disc; MAX_DISCS],
    len: usize,
    /// No echo within this reads as this [m].
    pub max_range_m: f64,
    /// The full beam width [rad].
    pub beam_rad: f64,
}

impl SonarLayout {
    /// The P3-DX's ring: 5 m, 30 degree beams.
    pub const fn p3dx() -> Self {
        Self::from_discs(&P3DX, 5.0, 30.0 * (std::f64::consts::PI / 180.0))
    }

    /// A ring of these discs (at most [`MAX_DISCS`]; more are ignored: configuration refuses them).
    pub const fn from_discs(d: &[Disc], max_range_m: f64, beam_rad: f64) -> Self {
        let mut discs = [Disc { x_m: 0.0, y_m: 0.0, th_rad: 0.0 }; MAX_DISCS];
        let len = if d.len() < MAX_DISCS { d.len() } else { MAX_DISCS };
        let mut i = 0;
        while i < len {
            discs[i] = d[i];
            i += 1;
        }
        Self { discs, len, max_range_m, beam_rad }
    }

    /// No sonar.
    pub const fn none() -> Self {
        Self::from_discs(&[], 5.0, 0.5)
    }

    /// The discs.
    pub fn discs(&self) -> &[Disc] {
        &self.discs[..self.len]
    }

    /// Number of discs.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the ring has no disc.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// The front bumper's bits of STALL AND BUMPERS (9-15).
pub const FRONT_BUMPERS: u16 = 0xFE00;
/// The rear bumper's bits (1-7).
pub const REAR_BUMPERS: u16 = 0x00FE;

/// (front pressed, rear pressed) from the SIP's STALL AND BUMPERS word.
pub fn bumpers(stall_bumpers: u16) -> (bool, bool) {
    (stall_bumpers & FRONT_BUMPERS != 0, stall_bumpers & REAR_BUMPERS != 0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_p3dx_ring_is_symmetric_and_in_metres() {
        let r = SonarLayout::p3dx();
        assert_eq!(r.len(), 16);
        for i in 0..8 {
            let (a, b) = (r.discs()[i], r.discs()[7 - i]);
            assert!(
                (a.x_m - b.x_m).abs() < 1e-12 && (a.y_m + b.y_m).abs() < 1e-12 && (a.th_rad + b.th_rad).abs() < 1e-12
            );
        }
        assert!((r.discs()[3].x_m - 0.166).abs() < 1e-12 && (r.discs()[3].th_rad - 10f64.to_radians()).abs() < 1e-12);
        assert_eq!(bumpers(1 << 11), (true, false));
        assert_eq!(bumpers(1 << 3 | 1), (false, true), "bit 0 is a stalled wheel, not a bumper");
    }
}
