//! The free distance along a commanded arc: how far the footprint (a circle about the axle
//! centre) can travel along (u, w) before it touches a point, in closed form per point (the
//! guard's geometry; tested against a fine march in `tests.rs`).

/// The footprint's free arc length along (u, w) among `points` (robot frame), inflated radius
/// `r`; `horizon` when nothing is in the way. Points behind the motion do not count.
pub fn free_along(u: f64, w: f64, r: f64, points: impl Iterator<Item = (f64, f64)>, horizon: f64) -> f64 {
    let mut free = horizon;
    if u == 0.0 {
        return free; // turning in place: a circle about its centre sweeps nothing new
    }
    let s = u.signum();
    let k = w / u;
    for (px, py) in points {
        let d2 = px * px + py * py;
        if d2 < r * r {
            // inside the inflated footprint: only motion towards it is refused
            if s * px > 0.0 {
                return 0.0;
            }
            continue;
        }
        let d = if k.abs() < 1e-6 {
            let ahead = s * px;
            if ahead <= 0.0 || py.abs() >= r {
                continue;
            }
            ahead - (r * r - py * py).sqrt()
        } else {
            // the axle turns about c = (0, 1/k) at the robot's rate w
            let cy = 1.0 / k;
            let rho = cy.abs();
            let (dx, dy) = (px, py - cy);
            let dd = dx.hypot(dy);
            let cos_gap = (rho * rho + dd * dd - r * r) / (2.0 * rho * dd);
            if cos_gap >= 1.0 {
                continue; // the circle of travel passes farther than r from the point
            }
            let gap = cos_gap.max(-1.0).acos();
            // the angle the axle's radius vector a0 = (0, -cy) turns, in w's sense, onto dp
            let a0 = (-cy).atan2(0.0);
            let sigma = w.signum();
            let beta = (sigma * (dy.atan2(dx) - a0)).rem_euclid(std::f64::consts::TAU);
            let phi = beta - gap;
            if phi < 0.0 {
                // numerically at the contact circle already: treat as touching if ahead
                if s * px > 0.0 {
                    return 0.0;
                }
                continue;
            }
            phi * rho
        };
        free = free.min(d.max(0.0));
    }
    free
}
