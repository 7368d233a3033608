//! `cargo bench -p bridge-serial`: SIP decode (framing + checksum + fields) and command encode
//! throughput.

use std::hint::black_box;

use aria_protocol::command::{self, id};
use aria_protocol::packet::Decoder;
use aria_protocol::sip::{Sip, SipTail};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};

fn sip_bytes() -> Vec<u8> {
    let mut s = Sip {
        x: 1234,
        y: 65000,
        th: -1000,
        l_vel: 300,
        r_vel: 310,
        battery: 130,
        flags: 0x1F,
        sonar_count: 16,
        io: Some([0, 0, 0, 0xFF, 0xFF]),
        tail: Some(SipTail { battery_x10: 130, rot_vel_x10: 57, temperature: -127, ..Default::default() }),
        ..Default::default()
    };
    for i in 0..16 {
        s.sonars[i] = (i as u8, 5000);
    }
    s.encode().unwrap().bytes().to_vec()
}

fn benches(c: &mut Criterion) {
    let one = sip_bytes();
    let stream: Vec<u8> = one.iter().cycle().take(one.len() * 100).copied().collect();
    let mut g = c.benchmark_group("SIP decode");
    g.throughput(Throughput::Elements(100));
    g.bench_function("100 SIPs (89 B each): frame + checksum + fields", |b| {
        let mut d = Decoder::new();
        b.iter(|| {
            let mut n = 0u32;
            d.feed(black_box(&stream), |p| {
                if let Ok(s) = Sip::decode(p) {
                    n += s.x as u32;
                }
            });
            black_box(n)
        })
    });
    g.finish();
    let mut g = c.benchmark_group("command encode");
    g.throughput(Throughput::Elements(2));
    g.bench_function("VEL + RVEL", |b| {
        let mut v = 0i32;
        b.iter(|| {
            v = (v + 7) % 1500 - 750;
            black_box((command::int(id::VEL, black_box(v)), command::int(id::RVEL, black_box(-v / 10))))
        })
    });
    g.finish();
}

criterion_group!(protocol, benches);
criterion_main!(protocol);
