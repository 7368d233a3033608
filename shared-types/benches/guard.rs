//! `cargo bench -p shared-types --bench guard`: the collision guard's cost per command, with the
//! P3-DX ring's 16 discs seeing a wall (the common case near an obstacle) and in the open, and
//! the period's update (odometry and a SIP's readings).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use shared_types::collision_guard::{CollisionGuard, GuardRules};
use shared_types::config::GuardConfig;
use shared_types::messages::{RANGE_ECHO, RANGE_NO_ECHO};
use shared_types::sonar::{SonarLayout, P3DX};
use shared_types::{RangeReading, Ranges};

const MS: u64 = 1_000_000;

/// The ring's readings of a wall across x = `wall` from the robot at the origin facing +x.
fn readings(wall: f64, t: u64) -> Ranges {
    let mut r = Ranges { timestamp_ns: t, max_range_m: 5.0, ..Default::default() };
    for (i, d) in P3DX.iter().enumerate() {
        let range = if d.th_rad.cos() > 1e-9 { (wall - d.x_m) / d.th_rad.cos() } else { f64::INFINITY };
        let (range_m, status) = if range < 5.0 { (range, RANGE_ECHO) } else { (5.0, RANGE_NO_ECHO) };
        let (x_m, y_m, th_rad) = (d.x_m, d.y_m, d.th_rad);
        r.push(RangeReading { read_ns: t, x_m, y_m, th_rad, range_m, disc: i as u32, status });
    }
    r
}

fn guard(c: &mut Criterion) {
    let rules = GuardRules::new(&GuardConfig::default(), SonarLayout::p3dx(), 0.1);
    for (name, wall) in [("near a wall", 1.0), ("in the open", 100.0)] {
        let mut g = CollisionGuard::new(rules);
        let t = 1000 * MS;
        g.observe_odometry(t, 1, 0.0, 0.0, 0.0, 0.3);
        g.observe_ranges(&readings(wall, t));
        let mut k = 0u64;
        c.bench_function(&format!("guard a command ({name}, arc)"), |b| {
            b.iter(|| {
                k += 1;
                let w = if k.is_multiple_of(2) { 0.3 } else { -0.2 };
                black_box(g.limit(black_box(t + 1), black_box(0.5), black_box(w)))
            })
        });
    }
    let mut g = CollisionGuard::new(rules);
    let r = readings(1.0, 1000 * MS);
    let mut t = 1000 * MS;
    c.bench_function("guard a period's odometry and 16 readings", |b| {
        b.iter(|| {
            t += 100 * MS;
            g.observe_odometry(t, 1, 0.0, 0.0, 0.0, 0.3);
            g.observe_ranges(black_box(&r));
        })
    });
}

criterion_group!(benches, guard);
criterion_main!(benches);
