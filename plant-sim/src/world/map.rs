//! The emulated robot's world: line segments read from an ARIA map file's `LINES` section, with
//! the geometry the sonar and the bumpers need (a ray's first hit, a point's clearance).
//!
//! Map format (ARIA `.map`, the part we read): any header lines, then a line `LINES`, then one
//! segment per line as `x1 y1 x2 y2` in mm, until the next section keyword (`DATA`, ...) or the
//! end of the file. Coordinates are the world frame the scenario's initial pose is given in.

use std::path::Path;

/// A wall segment [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// One end (x, y) [m].
    pub a: (f64, f64),
    /// The other end [m].
    pub b: (f64, f64),
}

/// A map: the walls.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Map {
    /// The segments.
    pub lines: Vec<Segment>,
}

/// Coordinates beyond this [mm] are refused (1000 km: a typo, not a building).
const MAX_MM: f64 = 1e9;

impl Map {
    /// Reads a map file; errors name the file and the line.
    pub fn load(path: &Path) -> Result<Map, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("--map {}: cannot read: {e}", path.display()))?;
        Map::parse(&text).map_err(|e| format!("--map {}: {e}", path.display()))
    }

    /// Parses the `LINES` section of a map's text.
    pub fn parse(text: &str) -> Result<Map, String> {
        let mut lines = text.lines().enumerate();
        if !lines.by_ref().any(|(_, l)| l.trim() == "LINES") {
            return Err("no `LINES` section (expected a line `LINES`, then `x1 y1 x2 y2` in mm per line)".into());
        }
        let mut map = Map::default();
        for (i, l) in lines {
            let l = l.trim();
            if l.is_empty() || l.starts_with(';') || l.starts_with('#') {
                continue;
            }
            if l.starts_with(|c: char| c.is_ascii_alphabetic()) {
                break; // the next section (DATA, ...)
            }
            let v: Vec<&str> = l.split_whitespace().collect();
            let nums: Option<Vec<f64>> = v.iter().map(|s| s.parse::<f64>().ok()).collect();
            match nums {
                Some(n) if n.len() == 4 && n.iter().all(|x| x.is_finite() && x.abs() <= MAX_MM) => {
                    let m = |x: f64| x / 1000.0;
                    map.lines.push(Segment { a: (m(n[0]), m(n[1])), b: (m(n[2]), m(n[3])) });
                }
                _ => {
                    return Err(format!(
                        "line {}: `{l}` is not a segment: expected four numbers `x1 y1 x2 y2` in mm (|value| <= 1e9)",
                        i + 1
                    ))
                }
            }
        }
        if map.lines.is_empty() {
            return Err("the `LINES` section has no segment".into());
        }
        Ok(map)
    }

    /// Distance [m] along the ray from `o` in direction `dir` [rad] to the first wall, if any
    /// within `max` [m].
    pub fn ray(&self, o: (f64, f64), dir: f64, max: f64) -> Option<f64> {
        let (s, c) = dir.sin_cos();
        let mut best: Option<f64> = None;
        for seg in &self.lines {
            let (ex, ey) = (seg.b.0 - seg.a.0, seg.b.1 - seg.a.1);
            let den = c * ey - s * ex;
            if den.abs() < 1e-12 {
                continue; // parallel
            }
            let (qx, qy) = (seg.a.0 - o.0, seg.a.1 - o.1);
            let t = (qx * ey - qy * ex) / den; // along the ray
            let u = (qx * s - qy * c) / den; // along the segment
            if t >= 0.0 && t <= max && (0.0..=1.0).contains(&u) && best.is_none_or(|b| t < b) {
                best = Some(t);
            }
        }
        best
    }

    /// The nearest wall point to `p` and its distance [m]; None without walls.
    pub fn nearest(&self, p: (f64, f64)) -> Option<((f64, f64), f64)> {
        let mut best: Option<((f64, f64), f64)> = None;
        for seg in &self.lines {
            let (ex, ey) = (seg.b.0 - seg.a.0, seg.b.1 - seg.a.1);
            let len2 = ex * ex + ey * ey;
            let t =
                if len2 > 0.0 { (((p.0 - seg.a.0) * ex + (p.1 - seg.a.1) * ey) / len2).clamp(0.0, 1.0) } else { 0.0 };
            let q = (seg.a.0 + t * ex, seg.a.1 + t * ey);
            let d = (p.0 - q.0).hypot(p.1 - q.1);
            if best.is_none_or(|(_, bd)| d < bd) {
                best = Some((q, d));
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ROOM: &str =
        "2D-Map\nLineMinPos: -2000 -2000\nNumLines: 2\nLINES\n2000 -2000 2000 2000\n-2000 1000 2000 1000\nDATA\n1 2\n";

    #[test]
    fn reads_the_lines_section_in_mm() {
        let m = Map::parse(ROOM).unwrap();
        assert_eq!(m.lines.len(), 2);
        assert_eq!(m.lines[0], Segment { a: (2.0, -2.0), b: (2.0, 2.0) });
    }

    #[test]
    fn the_shipped_example_map_reads() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../maps/room.map");
        let m = Map::load(&p).unwrap();
        assert_eq!(m.lines.len(), 8);
        // the robot starts at the origin with 1.5 m of room behind it
        assert!((m.ray((0.0, 0.0), std::f64::consts::PI, 5.0).unwrap() - 1.5).abs() < 1e-12);
    }

    #[test]
    fn the_corridor_has_a_box_in_the_robots_way() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../maps/corridor.map");
        let m = Map::load(&p).unwrap();
        assert_eq!(m.lines.len(), 8);
        // straight ahead of the start the box's near face at 4 m (its right edge on the axis)
        assert!((m.ray((0.0, 0.1), 0.0, 10.0).unwrap() - 4.0).abs() < 1e-12);
        assert!((m.ray((0.0, -0.4), 0.0, 20.0).unwrap() - 10.0).abs() < 1e-12, "the right lane runs to the end");
    }

    #[test]
    fn bad_maps_name_the_line() {
        let e = Map::parse("LINES\n1 2 3\n").unwrap_err();
        assert!(e.contains("line 2") && e.contains("`1 2 3`"), "{e}");
        assert!(Map::parse("2D-Map\n").unwrap_err().contains("no `LINES`"));
        assert!(Map::parse("LINES\nDATA\n").unwrap_err().contains("no segment"));
        assert!(Map::parse("LINES\n1 2 3 nan\n").is_err());
    }

    #[test]
    fn rays_hit_the_first_wall_and_clearance_is_the_perpendicular() {
        let m = Map::parse(ROOM).unwrap();
        assert!((m.ray((0.0, 0.0), 0.0, 5.0).unwrap() - 2.0).abs() < 1e-12);
        assert!((m.ray((0.0, 0.0), std::f64::consts::FRAC_PI_2, 5.0).unwrap() - 1.0).abs() < 1e-12);
        assert_eq!(m.ray((0.0, 0.0), std::f64::consts::PI, 5.0), None);
        assert_eq!(m.ray((0.0, 0.0), 0.0, 1.5), None, "beyond the maximum range");
        let (q, d) = m.nearest((1.5, 0.0)).unwrap();
        assert!((d - 0.5).abs() < 1e-12 && (q.0 - 2.0).abs() < 1e-12);
    }
}
