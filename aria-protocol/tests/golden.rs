//! The spec's byte examples (tests/data/golden.txt) against our encoder and decoders.

use std::collections::HashMap;

use aria_protocol::command::{self, decode_arg, id, split_vel2, Arg};
use aria_protocol::packet::{checksum, Decoder, Packet};
use aria_protocol::sip::{Identity, Sip};

fn golden() -> HashMap<String, Vec<u8>> {
    let text = include_str!("data/golden.txt");
    text.lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| {
            let (name, hex) = l.split_once('|').expect("name | hex");
            let bytes = hex.split_whitespace().map(|h| u8::from_str_radix(h, 16).expect("hex byte")).collect();
            (name.trim().to_string(), bytes)
        })
        .collect()
}

fn decode_one(bytes: &[u8]) -> Packet {
    let mut d = Decoder::new();
    let mut out = vec![];
    d.feed(bytes, |p| out.push(*p));
    assert_eq!(out.len(), 1, "exactly one packet in {bytes:02X?}; stats {:?}", d.stats());
    out[0]
}

#[test]
fn commands_encode_to_the_golden_bytes() {
    let g = golden();
    assert_eq!(command::bare(command::SYNC0).bytes(), &g["sync0"][..]);
    assert_eq!(command::bare(command::SYNC1).bytes(), &g["sync1"][..]);
    assert_eq!(command::int(id::ENABLE, 1).bytes(), &g["enable_1"][..]);
    assert_eq!(command::int(id::VEL, 300).bytes(), &g["vel_plus_300"][..]);
    assert_eq!(command::int(id::VEL, -300).bytes(), &g["vel_minus_300"][..]);
    assert_eq!(command::int(id::RVEL, -20).bytes(), &g["rvel_minus_20"][..]);
    assert_eq!(command::string(42, b"hi").unwrap().bytes(), &g["str_42_hi"][..]);
    // VEL2, left -100 mm/s, right +200 mm/s, divisor 20: ARIA's packing
    assert_eq!(command::vel2(-5, 10).bytes(), &g["vel2_aria"][..]);
}

#[test]
fn the_odd_length_checksum_xors_the_last_byte() {
    // str cmd 42 "hi": 0x2A2B + 0x0268 = 0x2C93, then ^ 0x69 = 0x2CFA
    assert_eq!(checksum(&[0x2A, 0x2B, 0x02, 0x68, 0x69]), 0x2CFA);
    assert_eq!(checksum(&[0x00]), 0x0000);
    assert_eq!(checksum(&[0x01]), 0x0001);
}

#[test]
fn both_vel2_forms_decode_to_the_same_wheels() {
    let g = golden();
    for name in ["vel2_player", "vel2_aria"] {
        let p = decode_one(&g[name]);
        assert_eq!(p.id(), id::VEL2);
        let word = decode_arg(p.payload()).int().unwrap();
        assert_eq!(split_vel2(word), (-5, 10), "{name}: left -100 mm/s, right +200 mm/s at divisor 20");
    }
}

#[test]
fn amrisim_identity_and_sip_decode() {
    let g = golden();
    let id = Identity::decode(&decode_one(&g["amrisim_sync2"])).unwrap();
    assert_eq!((id.name.as_str(), id.class.as_str(), id.subclass.as_str()), ("AMRISim", "Pioneer", "p3dx"));
    assert_eq!(id.encode().unwrap().bytes(), &g["amrisim_sync2"][..]);

    let p = decode_one(&g["amrisim_sip"]);
    let s = Sip::decode(&p).unwrap();
    assert_eq!((s.x, s.y, s.th, s.l_vel, s.r_vel), (0, 0, 0, 0, 0));
    assert_eq!(s.battery, 130);
    assert_eq!(s.flags, 0x001F);
    assert!(s.motors_enabled() && !s.estop());
    assert_eq!(s.sonar_count, 16);
    assert!(s.sonars[..16].iter().enumerate().all(|(i, &(n, r))| n as usize == i && r == 5000));
    assert_eq!(s.io, Some([0, 0, 0, 0xFF, 0xFF]));
    let tail = s.tail.unwrap();
    assert_eq!((tail.battery_x10, tail.rot_vel_x10, tail.temperature, tail.state_of_charge), (130, 0, -127, 0));
    // and our encoder reproduces AMRISim's bytes exactly
    assert_eq!(s.encode().unwrap().bytes(), &g["amrisim_sip"][..]);
}

#[test]
fn string_argument_decodes() {
    let g = golden();
    let p = decode_one(&g["str_42_hi"]);
    assert_eq!(decode_arg(p.payload()), Arg::Str(b"hi"));
}
