use super::*;
use crate::messages::{RangeReading, RANGE_INVALID};

const MS: u64 = 1_000_000;

fn rules() -> GuardRules {
    GuardRules::new(&GuardConfig::default(), SonarLayout::p3dx(), 0.1)
}

/// Every disc of the P3-DX ring reading what a straight wall at x = `wall` (robot at pose
/// `pose`) gives on its axis, or no echo; read at `t`.
fn ring_on_wall(pose: (f64, f64, f64), wall: f64, t: u64) -> Ranges {
    let mut r = Ranges { timestamp_ns: t, max_range_m: 5.0, ..Default::default() };
    for (i, d) in crate::sonar::P3DX.iter().enumerate() {
        let (s, c) = pose.2.sin_cos();
        let ox = pose.0 + c * d.x_m - s * d.y_m;
        let dir = pose.2 + d.th_rad;
        let range = if dir.cos() > 1e-9 { (wall - ox) / dir.cos() } else { f64::INFINITY };
        let (range_m, status) = if range > 0.0 && range < 5.0 { (range, RANGE_ECHO) } else { (5.0, RANGE_NO_ECHO) };
        r.push(RangeReading { read_ns: t, x_m: d.x_m, y_m: d.y_m, th_rad: d.th_rad, range_m, disc: i as u32, status });
    }
    r
}

fn guard_at(pose: (f64, f64, f64), wall: f64, t: u64) -> CollisionGuard {
    let mut g = CollisionGuard::new(rules());
    g.observe_odometry(t, 1, pose.0, pose.1, pose.2, 0.0);
    g.observe_ranges(&ring_on_wall(pose, wall, t));
    g
}

/// The free arc length by marching along the arc in 0.1 mm steps.
fn marched(u: f64, w: f64, r: f64, p: (f64, f64), horizon: f64) -> f64 {
    let ds = 1e-4;
    let (mut x, mut y, mut th, mut s) = (0.0f64, 0.0f64, 0.0f64, 0.0);
    let k = w / u;
    while s < horizon {
        if (p.0 - x).hypot(p.1 - y) < r {
            return s;
        }
        let step = ds * u.signum();
        x += step * th.cos();
        y += step * th.sin();
        th += step * k;
        s += ds;
    }
    horizon
}

#[test]
fn the_free_arc_length_is_the_marched_one() {
    let r = 0.35;
    let mut checked = 0;
    for &(u, w) in &[(0.5, 0.0), (0.5, 0.5), (0.5, -1.0), (-0.3, 0.4), (0.2, 1.5), (-0.5, 0.0), (0.7, -0.2)] {
        for i in 0..9 {
            for j in 0..9 {
                let p = (-2.0 + 0.5 * i as f64, -2.0 + 0.5 * j as f64);
                if p.0.hypot(p.1) < r + 0.01 {
                    continue;
                }
                let exact = free_along(u, w, r, std::iter::once(p), 3.0);
                let m = marched(u, w, r, p, 3.0);
                assert!((exact - m).abs() < 2e-3, "u {u} w {w} point {p:?}: closed form {exact}, marched {m}");
                checked += 1;
            }
        }
    }
    assert!(checked > 400);
}

#[test]
fn a_wall_ahead_slows_then_stops_the_robot_and_backing_away_or_turning_is_free() {
    let t = 1000 * MS;
    // the wall 1.2 m ahead: the body's edge 0.95 m from it, free 0.85 m beyond the standoff
    let mut g = guard_at((0.0, 0.0, 0.0), 1.2, t);
    let (u, w) = g.limit(t, 0.75, 0.0);
    // the axis of discs 3 and 4 meets the wall 0.26 m to the side: the free distance is
    // measured to those points (0.92 m), a little more than straight ahead (0.85 m)
    let free = g.status().clearance_m - 0.1;
    assert!(free > 0.85 && free < 0.95, "free {free}");
    assert!((u - g.rules().speed_allowed(free, 0.0)).abs() < 1e-12 && u < 0.75, "u {u}");
    assert_eq!(w, 0.0);
    assert_ne!(g.status().flags & GUARD_LIMITING, 0);
    // 0.3 m from the wall: inside the standoff + reaction: stopped
    let mut g = guard_at((1.65, 0.0, 0.0), 2.0, t);
    assert_eq!(g.limit(t, 0.3, 0.2), (0.0, 0.2), "stopped, but turning in place is kept");
    assert_ne!(g.status().flags & GUARD_STOPPED, 0);
    assert_eq!(g.limit(t, -0.3, 0.1), (-0.3, 0.1), "backing away is never limited");
    assert_eq!(g.limit(t, 0.0, 1.0), (0.0, 1.0), "turning in place is never limited");
    let c = g.counts();
    assert_eq!((c.commands, c.stopped, c.limited), (3, 1, 0));
}

#[test]
fn a_wall_alongside_at_half_a_metre_limits_nothing() {
    let t = 1000 * MS;
    // the wall along y = 0.5: read with the ring turned by 90 degrees, as if the wall were ahead
    let mut g = CollisionGuard::new(rules());
    g.observe_odometry(t, 1, 0.0, 0.0, 0.0, 0.0);
    let mut r = ring_on_wall((0.0, 0.0, -std::f64::consts::FRAC_PI_2), 0.5, t);
    for x in r.readings.iter_mut() {
        // the same ranges, but the discs are where they are on the robot facing +x
        let d = crate::sonar::P3DX[x.disc as usize];
        x.range_m = if d.th_rad.sin() > 1e-9 { ((0.5 - d.y_m) / d.th_rad.sin()).min(5.0) } else { 5.0 };
        x.status = if x.range_m < 5.0 { RANGE_ECHO } else { RANGE_NO_ECHO };
    }
    g.observe_ranges(&r);
    for &(u, w) in &[(0.75, 0.0), (0.5, 0.1), (0.5, -0.3), (-0.5, 0.0)] {
        assert_eq!(g.limit(t, u, w), (u, w), "u {u} w {w}");
    }
    assert_eq!(g.counts().limited + g.counts().stopped, 0);
}

#[test]
fn a_robot_braking_under_the_guard_rests_outside_the_standoff_from_any_speed() {
    // a robot at 10 Hz: the command acts after 50 ms, its setpoint ramps at du_max = 0.3 (the
    // guard counts on 0.25), and its speed follows the setpoint with a first-order lag of 0.26 s
    // (paper eq. (1), the P3-DX's theta_1 / theta_4)
    for v0 in [0.2, 0.3, 0.45, 0.6, 0.75] {
        let mut g = CollisionGuard::new(rules());
        let wall = 4.0;
        let (mut x, mut v, mut before, mut setpoint) = (0.0f64, v0, v0, v0);
        let mut t = 0;
        for _ in 0..800 {
            g.observe_odometry(t, 1, x, 0.0, 0.0, v);
            g.observe_ranges(&ring_on_wall((x, 0.0, 0.0), wall, t));
            let (u, _) = g.limit(t, v0, 0.0);
            // latency: 50 ms more of the command before, then the ramp towards u
            let dt = 0.01;
            for k in 0..10 {
                let target = if k < 5 { before } else { u };
                setpoint += (target - setpoint).clamp(-0.3 * dt, 0.3 * dt);
                v += (setpoint - v) * dt / 0.26;
                x += v * dt;
            }
            before = u;
            t += 100 * MS;
        }
        let gap = wall - x - 0.25;
        assert!(v.abs() < 1e-6, "from {v0} m/s it comes to rest: v {v}");
        assert!(gap >= 0.1 - 1e-6, "from {v0} m/s it rests {gap:.3} m from the wall (standoff 0.1)");
        assert!(gap < 0.25, "and not far short of it: {gap:.3} m");
    }
}

#[test]
fn a_pressed_bumper_stops_at_once_and_allows_only_motion_away() {
    let t = 1000 * MS;
    let mut g = guard_at((0.0, 0.0, 0.0), 10.0, t);
    let mut r = ring_on_wall((0.0, 0.0, 0.0), 10.0, t);
    r.stall_bumpers = 1 << 11; // front middle
    g.observe_ranges(&r);
    assert_eq!(g.take_news(), Some(GuardNews::Bumped(true, false)));
    assert_eq!(g.limit(t, 0.5, 0.0), (0.0, 0.0), "forward refused");
    assert_eq!(g.limit(t, 0.5, 0.3), (0.0, 0.3), "forward refused, the turn in place kept");
    assert_eq!(g.limit(t, 0.0, 0.5), (0.0, 0.5), "turning in place allowed");
    assert_eq!(g.limit(t, -0.2, 0.1), (-0.2, 0.1), "backing away allowed");
    assert_ne!(g.status().flags & GUARD_BUMPER, 0);
    r.stall_bumpers = 1 << 3; // rear middle
    g.observe_ranges(&r);
    assert_eq!(g.limit(t, -0.2, 0.0), (0.0, 0.0));
    assert_eq!(g.limit(t, 0.2, 0.0), (0.2, 0.0));
    r.stall_bumpers = 1 << 3 | 1 << 11; // both
    g.observe_ranges(&r);
    assert_eq!(g.limit(t, 0.2, 0.0), (0.0, 0.0));
    assert_eq!(g.limit(t, -0.2, 0.4), (0.0, 0.4));
    r.stall_bumpers = 1 | 1 << 8; // stalled wheels only: no bumper
    g.observe_ranges(&r);
    assert_eq!(g.take_news(), Some(GuardNews::Released));
    assert_eq!(g.limit(t, 0.3, 0.0), (0.3, 0.0));
    assert_eq!(g.counts().bumper, 5);
}

#[test]
fn silent_stale_or_invalid_discs_make_their_sector_unknown_and_cap_the_speed() {
    let t = 1000 * MS;
    let mut g = CollisionGuard::new(rules());
    g.observe_odometry(t, 1, 0.0, 0.0, 0.0, 0.0);
    let cap = g.rules().unknown_speed_mps;
    assert_eq!(g.limit(t, 0.5, 0.0).0, cap, "nothing read yet: every sector unknown");
    assert_ne!(g.status().flags & GUARD_UNKNOWN, 0);
    assert!(matches!(g.take_news(), Some(GuardNews::Unknown(m)) if m != 0));
    g.observe_ranges(&ring_on_wall((0.0, 0.0, 0.0), 10.0, t));
    assert_eq!(g.limit(t, 0.5, 0.0), (0.5, 0.0), "all read: free");
    assert_eq!(g.take_news(), Some(GuardNews::AllKnown));
    assert_eq!(g.limit(t + 1500 * MS, 0.5, 0.0).0, cap, "older than max_age_s: unknown again");
    // a disc stuck at 0 and a disc the ring does not have
    let mut g = guard_at((0.0, 0.0, 0.0), 10.0, t);
    let mut r = Ranges { count: 0, ..Default::default() };
    r.push(RangeReading { read_ns: t, range_m: 0.0, disc: 3, status: RANGE_INVALID, ..Default::default() });
    r.push(RangeReading { read_ns: t, range_m: 1.0, disc: 40, status: RANGE_ECHO, ..Default::default() });
    g.observe_ranges(&r);
    assert_eq!(g.counts().invalid_readings, 2);
    assert_eq!(g.limit(t, 0.5, 0.0).0, cap, "disc 3 faces ahead: the front is unknown");
    assert_eq!(g.unknown_discs(), 1 << 3);
    assert_eq!(g.limit(t, -0.5, 0.0), (-0.5, 0.0), "the rear is known");
}

#[test]
fn switched_off_it_passes_everything_and_a_new_frame_forgets_what_was_seen() {
    let cfg = GuardConfig { enabled: Some(false), ..GuardConfig::default() };
    let mut g = CollisionGuard::new(GuardRules::new(&cfg, SonarLayout::p3dx(), 0.1));
    assert_eq!(g.limit(0, 0.75, 0.0), (0.75, 0.0));
    assert_eq!(g.status().flags, 0);
    assert!(!GuardRules::new(&GuardConfig::default(), SonarLayout::none(), 0.1).on, "off without a ring");
    let t = 1000 * MS;
    let mut g = guard_at((1.65, 0.0, 0.0), 2.0, t);
    assert_eq!(g.limit(t, 0.3, 0.0).0, 0.0);
    g.observe_odometry(t, 2, 0.0, 0.0, 0.0, 0.0);
    assert_eq!(g.limit(t, 0.3, 0.0).0, g.rules().unknown_speed_mps, "epoch 2: nothing known");
}

#[test]
fn readings_are_placed_with_the_odometry_they_were_read_at() {
    // read 50 ms before t0 from the robot at x = 0 (the wall 1.5 m ahead); odometry knows the
    // robot at x = -0.1 at t0 - 100 ms and at x = 1.0 at t1: interpolated, x = 0.175 at the read
    let (t0, t1) = (1000 * MS, 1100 * MS);
    let clearance = |poses: &[(u64, f64)]| {
        let mut g = CollisionGuard::new(rules());
        for &(t, x) in poses {
            g.observe_odometry(t, 1, x, 0.0, 0.0, 0.0);
        }
        let mut r = ring_on_wall((0.0, 0.0, 0.0), 1.5, t0);
        for x in r.readings.iter_mut() {
            x.read_ns = t0 - 50 * MS;
        }
        g.observe_ranges(&r);
        g.limit(t1, 0.1, 0.0);
        g.status().clearance_m
    };
    let interpolated = clearance(&[(t0 - 100 * MS, -0.1), (t1, 1.0)]);
    let exact = clearance(&[(t0 - 50 * MS, 0.175), (t1, 1.0)]);
    let at_zero = clearance(&[(t0 - 50 * MS, 0.0), (t1, 1.0)]);
    assert!((interpolated - exact).abs() < 1e-9, "{interpolated} {exact}");
    assert!((interpolated - at_zero - 0.175).abs() < 1e-9, "{interpolated} {at_zero}");
    assert!(at_zero < 0.5, "the wall 0.5 m from the axle now: {at_zero}");
}

#[test]
fn a_dead_disc_reading_its_maximum_is_covered_by_its_neighbour() {
    // disc 3 is dead: it reads 5 m (no echo) whatever is there; disc 4, its mirror, still sees
    // the wall and the verdict is the intact ring's. Documented: a dead disc alone looks like
    // free space.
    let t = 1000 * MS;
    let verdict = |dead: &dyn Fn(u32) -> bool, wall: f64| {
        let mut g = CollisionGuard::new(rules());
        g.observe_odometry(t, 1, 0.0, 0.0, 0.0, 0.0);
        let mut r = ring_on_wall((0.0, 0.0, 0.0), wall, t);
        for x in r.readings.iter_mut().filter(|x| dead(x.disc)) {
            (x.range_m, x.status) = (5.0, RANGE_NO_ECHO);
        }
        g.observe_ranges(&r);
        g.limit(t, 0.5, 0.0).0
    };
    for wall in [0.38, 0.5, 0.6] {
        let intact = verdict(&|_| false, wall);
        assert!(intact < 0.5, "the wall {wall} m ahead limits: {intact}");
        assert_eq!(verdict(&|d| d == 3, wall), intact, "disc 3 dead, the wall {wall} m ahead");
    }
    assert_eq!(verdict(&|_| false, 0.38), 0.0, "stopped 0.38 m from the wall");
    assert_eq!(verdict(&|d| d == 3, 0.38), 0.0);
    assert_eq!(verdict(&|_| true, 0.38), 0.5, "every disc dead at its maximum: free space, as documented");
}
