//! Unit conversions (aria-protocol.md section 2.7) chosen from the SYNC2 subclass, and the
//! odometry unwrap ARIA does: x, y arrive as free-running 16-bit counters; ARIA masks them to
//! 15 bits and takes per-SIP differences, folding jumps beyond +-0x1000 by 0x8000.
//! Heading uses AngleConv = 2 pi / 4096 exactly (not the .p files' rounded 0.00153).

/// Radians per THPOS unit: 2 pi / 4096.
pub const ANGLE_CONV: f64 = core::f64::consts::TAU / 4096.0;

/// The conversion factors of one robot model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Units {
    /// Subclass the factors belong to.
    pub subclass: &'static str,
    /// mm per XPOS/YPOS unit.
    pub dist_conv: f64,
    /// mm/s per wheel velocity unit.
    pub vel_conv: f64,
    /// rad/s per (R - L)/2 velocity unit.
    pub diff_conv: f64,
    /// mm per sonar range unit.
    pub range_conv: f64,
    /// mm/s per VEL2 byte unit.
    pub vel2_divisor: f64,
}

/// The models we know (ARIA's params/*.p).
pub const MODELS: &[Units] = &[
    Units { subclass: "p3dx", dist_conv: 0.485, vel_conv: 1.0, diff_conv: 0.0056, range_conv: 1.0, vel2_divisor: 20.0 },
    Units {
        subclass: "p3dx-sh",
        dist_conv: 1.0,
        vel_conv: 1.0,
        diff_conv: 0.0056,
        range_conv: 1.0,
        vel2_divisor: 20.0,
    },
    Units { subclass: "p3at", dist_conv: 0.465, vel_conv: 1.0, diff_conv: 0.0034, range_conv: 1.0, vel2_divisor: 20.0 },
    Units {
        subclass: "p3at-sh",
        dist_conv: 1.0,
        vel_conv: 1.0,
        diff_conv: 0.0034,
        range_conv: 1.0,
        vel2_divisor: 20.0,
    },
    Units {
        subclass: "p2dx",
        dist_conv: 0.84,
        vel_conv: 1.0,
        diff_conv: 0.0056,
        range_conv: 0.268,
        vel2_divisor: 20.0,
    },
];

impl Units {
    /// The factors for `subclass` (case-insensitive, as ARIA lower-cases it).
    pub fn for_subclass(subclass: &str) -> Option<Units> {
        MODELS.iter().copied().find(|m| m.subclass.eq_ignore_ascii_case(subclass))
    }
}

/// Heading in angle units -> radians in (-pi, pi].
pub fn th_to_rad(th: i16) -> f64 {
    th as f64 * ANGLE_CONV
}

/// Radians -> THPOS normalised to [-2048, 2047]; any f64 is accepted (a non-finite heading
/// reports 0).
pub fn rad_to_th(rad: f64) -> i16 {
    if !rad.is_finite() {
        return 0;
    }
    // reduce in floating point first: the angle-unit count of a huge heading overflows i64
    let units = (rad / ANGLE_CONV).round().rem_euclid(4096.0) as i64;
    (((units + 2048).rem_euclid(4096)) - 2048) as i16
}

#[cfg(test)]
mod rad_to_th_tests {
    use super::*;

    #[test]
    fn any_heading_maps_into_the_counter_range() {
        for rad in [0.0, 1e20, -1e20, f64::MAX, f64::MIN, f64::INFINITY, f64::NAN, 5e-324, std::f64::consts::PI] {
            let th = rad_to_th(rad);
            assert!((-2048..=2047).contains(&th), "{rad} -> {th}");
        }
        assert_eq!(rad_to_th(std::f64::consts::FRAC_PI_2), 1024);
        assert_eq!(rad_to_th(-std::f64::consts::FRAC_PI_2 + 4.0 * std::f64::consts::TAU), -1024);
    }
}

/// ARIA's 15-bit odometry unwrap of one counter.
fn unwrap_delta(prev: u16, now: u16) -> i32 {
    let d = (now & 0x7FFF) as i32 - (prev & 0x7FFF) as i32;
    if d > 0x1000 {
        d - 0x8000
    } else if d < -0x1000 {
        d + 0x8000
    } else {
        d
    }
}

/// Accumulates the wrapping SIP counters into a continuous pose (metres, radians).
#[derive(Debug, Clone, Copy)]
pub struct Odometry {
    units: Units,
    last: Option<(u16, u16, i16)>,
    x_m: f64,
    y_m: f64,
    psi: f64,
}

impl Odometry {
    /// Starts at the first SIP's pose (the counters' absolute values, like ARIA's raw pose).
    pub fn new(units: Units) -> Self {
        Self { units, last: None, x_m: 0.0, y_m: 0.0, psi: 0.0 }
    }

    /// Folds in one SIP's counters and returns (x [m], y [m], psi [rad], unwrapped).
    pub fn update(&mut self, x: u16, y: u16, th: i16) -> (f64, f64, f64) {
        let mm = self.units.dist_conv / 1000.0;
        match self.last {
            None => {
                self.x_m = (x as i16) as f64 * mm;
                self.y_m = (y as i16) as f64 * mm;
                self.psi = th_to_rad(th);
            }
            Some((px, py, pth)) => {
                self.x_m += unwrap_delta(px, x) as f64 * mm;
                self.y_m += unwrap_delta(py, y) as f64 * mm;
                let mut dth = th as i32 - pth as i32;
                if dth > 2048 {
                    dth -= 4096;
                } else if dth < -2048 {
                    dth += 4096;
                }
                self.psi += dth as f64 * ANGLE_CONV;
            }
        }
        self.last = Some((x, y, th));
        (self.x_m, self.y_m, self.psi)
    }

    /// Forgets the previous SIP (after a reconnection the counters may have jumped).
    pub fn reset(&mut self) {
        self.last = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn factors_come_from_the_subclass() {
        assert_eq!(Units::for_subclass("p3dx").unwrap().dist_conv, 0.485);
        assert_eq!(Units::for_subclass("P3DX-SH").unwrap().dist_conv, 1.0);
        assert_eq!(Units::for_subclass("p2dx").unwrap().range_conv, 0.268);
        assert!(Units::for_subclass("seekur").is_none());
        // worked example: 624 units at 0.485 = 302.6 mm
        assert!((624.0 * Units::for_subclass("p3dx").unwrap().dist_conv - 302.64).abs() < 1e-9);
    }

    #[test]
    fn heading_units() {
        assert_eq!(rad_to_th(core::f64::consts::FRAC_PI_2), 1024);
        assert_eq!(rad_to_th(core::f64::consts::PI), -2048);
        assert_eq!(rad_to_th(-core::f64::consts::FRAC_PI_2), -1024);
        assert!((th_to_rad(1024) - core::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn odometry_survives_the_16_bit_wrap_in_both_directions() {
        let u = Units::for_subclass("p3dx-sh").unwrap();
        let mut o = Odometry::new(u);
        // counters just below the int16 and the 15-bit boundaries, moving +100 units a SIP
        let mut raw: u16 = 32_700;
        let mut expected = (raw as i16) as f64;
        o.update(raw, 0, 0);
        for _ in 0..1000 {
            raw = raw.wrapping_add(100);
            expected += 100.0;
            let (x, _, _) = o.update(raw, 0, 0);
            assert!((x * 1000.0 - expected).abs() < 1e-6, "x {x} vs {expected}");
        }
        for _ in 0..2000 {
            raw = raw.wrapping_sub(100);
            expected -= 100.0;
            let (x, _, _) = o.update(raw, 0, 0);
            assert!((x * 1000.0 - expected).abs() < 1e-6);
        }
    }

    #[test]
    fn heading_unwraps_across_plus_minus_pi() {
        let mut o = Odometry::new(Units::for_subclass("p3dx").unwrap());
        let mut th: i32 = 2000;
        o.update(0, 0, th as i16);
        for _ in 0..100 {
            th += 100;
            let wrapped = (((th + 2048).rem_euclid(4096)) - 2048) as i16;
            let (_, _, psi) = o.update(0, 0, wrapped);
            assert!((psi - th as f64 * ANGLE_CONV).abs() < 1e-9);
        }
    }
}
