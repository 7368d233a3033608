//! The geometry of a run for the point of interest h: the waypoints thinned to the path's
//! tolerance (Ramer-Douglas-Peucker), then each corner rounded by the circular arc tangent to
//! both of its sides that stays within the tolerance of the corner, cut into short pieces.
//!
//! Along the pieces, the heading's lag behind h's direction of travel, e = phi - psi, is
//! purely geometric: h' = A(psi) (u, w) gives w = v sin(e) / a, so de/ds = kappa - sin(e) / a
//! whatever the speed v. It settles at sin(e) = a kappa on an arc and decays over about a on a
//! straight. Each piece's speed cap follows from it: |w| = v |sin e| / a <= w_max, and
//! |u| = v |cos e| <= v.

use crate::Vec2;

/// Pieces are at most this long, so that a cap set by the lag where a piece starts is lifted
/// soon after the lag has decayed [m].
pub const PIECE_MAX_M: f64 = 0.1;

/// A stretch of h's path: a straight or an arc.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Shape {
    /// From `from` along the unit vector `dir`.
    Line { from: Vec2, dir: Vec2 },
    /// On the circle of radius `r` about `center`, from the angle `ang0`, turning by `sign`.
    Arc { center: Vec2, r: f64, ang0: f64, sign: f64 },
}

impl Shape {
    /// Position, unit tangent and curvature (signed, left positive) at `x` along it.
    pub fn at(&self, x: f64) -> (Vec2, Vec2, f64) {
        match *self {
            Shape::Line { from, dir } => (from + dir * x, dir, 0.0),
            Shape::Arc { center, r, ang0, sign } => {
                let (s, c) = (ang0 + sign * x / r).sin_cos();
                (center + Vec2::new(c, s) * r, Vec2::new(-s, c) * sign, sign / r)
            }
        }
    }
}

/// A piece: its shape from its own start, and its length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Piece {
    pub shape: Shape,
    pub len: f64,
}

/// The indices of `pts` that Ramer-Douglas-Peucker keeps at `tol`: the first and the last, and
/// every point farther than `tol` from the chord of the points kept around it. Iterative (a
/// path of ten thousand points needs no deep recursion).
pub fn simplify(pts: &[Vec2], tol: f64) -> Vec<usize> {
    let n = pts.len();
    if n <= 2 {
        return (0..n).collect();
    }
    let mut keep = vec![false; n];
    keep[0] = true;
    keep[n - 1] = true;
    let mut stack = vec![(0usize, n - 1)];
    while let Some((i, j)) = stack.pop() {
        let (a, b) = (pts[i], pts[j]);
        let ab = b - a;
        let l2 = ab.norm_squared();
        let mut worst = (0.0, 0);
        for (k, p) in pts.iter().enumerate().take(j).skip(i + 1) {
            let d = if l2 < 1e-18 {
                (p - a).norm()
            } else {
                let t = ((p - a).dot(&ab) / l2).clamp(0.0, 1.0);
                (p - (a + ab * t)).norm()
            };
            if d > worst.0 {
                worst = (d, k);
            }
        }
        if worst.0 > tol {
            keep[worst.1] = true;
            stack.push((i, worst.1));
            stack.push((worst.1, j));
        }
    }
    (0..n).filter(|&k| keep[k]).collect()
}

/// The turn at a corner from `d_in` to `d_out` (unit vectors): signed angle [rad].
pub fn turn(d_in: Vec2, d_out: Vec2) -> f64 {
    (d_in.x * d_out.y - d_in.y * d_out.x).atan2(d_in.dot(&d_out))
}

/// The pieces of the polyline `poly` (consecutive points distinct) with each interior corner
/// rounded within `tol`: the arc's radius is the largest that keeps its middle within `tol` of
/// the corner and its tangent points within half of either side.
pub fn rounded(poly: &[Vec2], tol: f64) -> Vec<Piece> {
    let n = poly.len();
    let dirs: Vec<Vec2> = poly.windows(2).map(|w| (w[1] - w[0]).normalize()).collect();
    let lens: Vec<f64> = poly.windows(2).map(|w| (w[1] - w[0]).norm()).collect();
    // per interior corner: (tangent length, radius, signed turn)
    let corners: Vec<(f64, f64, f64)> = (1..n.saturating_sub(1))
        .map(|k| {
            let delta = turn(dirs[k - 1], dirs[k]);
            let half = 0.5 * delta.abs();
            if half < 1e-9 {
                return (0.0, 0.0, 0.0);
            }
            let r_tol = tol / (1.0 / half.cos() - 1.0);
            let r_len = 0.5 * lens[k - 1].min(lens[k]) / half.tan();
            let r = r_tol.min(r_len);
            (r * half.tan(), r, delta)
        })
        .collect();
    let mut pieces = Vec::with_capacity(4 * n);
    let mut push = |shape: Shape, len: f64| {
        let parts = (len / PIECE_MAX_M).ceil().max(1.0) as usize;
        for p in 0..parts {
            let x = len * p as f64 / parts as f64;
            let (from, _, _) = shape.at(x);
            let shape = match shape {
                Shape::Line { dir, .. } => Shape::Line { from, dir },
                Shape::Arc { center, r, ang0, sign } => Shape::Arc { center, r, ang0: ang0 + sign * x / r, sign },
            };
            pieces.push(Piece { shape, len: len / parts as f64 });
        }
    };
    for k in 0..n - 1 {
        let t_start = if k == 0 { 0.0 } else { corners[k - 1].0 };
        let t_end = if k + 1 == n - 1 { 0.0 } else { corners[k].0 };
        let len = lens[k] - t_start - t_end;
        if len > 1e-9 {
            push(Shape::Line { from: poly[k] + dirs[k] * t_start, dir: dirs[k] }, len);
        }
        if k + 1 < n - 1 {
            let (t, r, delta) = corners[k];
            if t > 0.0 {
                let sign = delta.signum();
                let a = poly[k + 1] - dirs[k] * t;
                let normal = Vec2::new(-dirs[k].y, dirs[k].x) * sign;
                let center = a + normal * r;
                let ang0 = (a - center).y.atan2((a - center).x);
                push(Shape::Arc { center, r, ang0, sign }, r * delta.abs());
            }
        }
    }
    pieces
}

/// The lag e along `piece` from `e0`, by RK4 in arc length: its value at the end and the
/// largest |sin e| on the way.
pub fn lag_over(piece: &Piece, e0: f64, a: f64) -> (f64, f64) {
    let kappa = piece.shape.at(0.0).2;
    let steps = (piece.len / (a / 20.0).min(0.005)).ceil().max(1.0) as usize;
    let h = piece.len / steps as f64;
    let f = |e: f64| kappa - e.sin() / a;
    let (mut e, mut worst) = (e0, e0.sin().abs());
    for _ in 0..steps {
        let k1 = f(e);
        let k2 = f(e + 0.5 * h * k1);
        let k3 = f(e + 0.5 * h * k2);
        let k4 = f(e + h * k3);
        let mid = e + 0.5 * h * k1;
        e += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        worst = worst.max(e.sin().abs()).max(mid.sin().abs());
    }
    (e, worst)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn simplification_keeps_the_corners_and_drops_centimetre_noise() {
        // an L of 5 cm steps with +-1 cm zig-zag noise
        let mut pts = vec![];
        for k in 0..=20 {
            pts.push(Vec2::new(0.05 * k as f64, if k % 2 == 0 { 0.005 } else { -0.005 }));
        }
        for k in 1..=20 {
            pts.push(Vec2::new(1.0 + if k % 2 == 0 { 0.005 } else { -0.005 }, 0.05 * k as f64));
        }
        let kept = simplify(&pts, 0.015);
        assert_eq!(kept.len(), 3, "{kept:?}");
        assert_eq!(kept[1], 20);
    }

    #[test]
    fn a_rounded_corner_is_tangent_and_within_the_tolerance() {
        let poly = [Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), Vec2::new(1.0, 1.0)];
        let pieces = rounded(&poly, 0.02);
        let mut last = pieces[0].shape.at(0.0);
        let mut nearest = f64::INFINITY;
        for p in &pieces {
            let (start, tangent, _) = p.shape.at(0.0);
            assert!((start - last.0).norm() < 1e-9 && (tangent - last.1).norm() < 1e-9, "continuous and tangent");
            last = p.shape.at(p.len);
            for k in 0..=20 {
                nearest = nearest.min((p.shape.at(p.len * k as f64 / 20.0).0 - poly[1]).norm());
            }
        }
        assert!((last.0 - poly[2]).norm() < 1e-9);
        assert!(nearest <= 0.02 + 1e-9 && nearest > 0.019, "{nearest}");
    }

    #[test]
    fn the_lag_settles_where_sin_e_is_a_kappa() {
        let arc = Piece { shape: Shape::Arc { center: Vec2::zeros(), r: 0.5, ang0: 0.0, sign: 1.0 }, len: 5.0 };
        let (e, worst) = lag_over(&arc, 0.0, 0.2);
        assert!((e.sin() - 0.4).abs() < 1e-6 && worst <= 0.4 + 1e-6, "{e} {worst}");
    }
}
