//! Property tests of the framing: round trips, and garbage, bit flips, truncation and split
//! reads never panic and the decoder resynchronises on the next good packet.

use aria_protocol::command::{self, decode_arg, Arg};
use aria_protocol::packet::{Decoder, Packet};
use aria_protocol::sip::{ConfigPac, Sip, SipTail};
use proptest::prelude::*;

fn decode_all(chunks: &[&[u8]]) -> (Vec<Packet>, Decoder) {
    let mut d = Decoder::new();
    let mut out = vec![];
    for c in chunks {
        d.feed(c, |p| out.push(*p));
    }
    (out, d)
}

/// What a resynchronising decoder owes after `garbage` followed by `copies` of `next`: every
/// copy of `next` comes out except those that a candidate starting in the garbage covers when
/// that candidate passes the 16-bit checksum (the protocol cannot tell such a collision, 1 in
/// 65536, from a packet). Checks `out` against that, by position in `bytes`.
fn check_resync(
    bytes: &[u8],
    garbage: usize,
    next: &Packet,
    copies: usize,
    out: &[Packet],
) -> Result<(), TestCaseError> {
    let n = next.bytes().len();
    let mut cursor = 0;
    let mut others = vec![];
    let mut recovered = 0;
    for q in out {
        let len = q.bytes().len();
        let at = (cursor..=bytes.len() - len).find(|&i| &bytes[i..i + len] == q.bytes());
        let at = at.ok_or_else(|| TestCaseError::fail(format!("{q:?} is not in the stream after byte {cursor}")))?;
        if at >= garbage && (at - garbage).is_multiple_of(n) && q == next {
            recovered += 1;
        } else {
            prop_assert!(at < garbage, "a packet other than the clean ones starts at byte {at}, after the garbage");
            others.push(at..at + len);
        }
        cursor = at + len;
    }
    let owed =
        (0..copies).map(|k| garbage + k * n).filter(|&s| !others.iter().any(|o| o.start < s + n && s < o.end)).count();
    prop_assert_eq!(recovered, owed, "copies of next out of {} ({} colliding candidates)", copies, others.len());
    Ok(())
}

fn packet() -> impl Strategy<Value = Packet> {
    (any::<u8>(), prop::collection::vec(any::<u8>(), 0..190))
        .prop_map(|(id, payload)| Packet::new(id, &payload).unwrap())
}

proptest! {
    // nothing a test run does writes into the repository (no regression files)
    #![proptest_config(ProptestConfig { failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn packets_round_trip_through_any_split(ps in prop::collection::vec(packet(), 1..8), cut in any::<prop::sample::Index>()) {
        let bytes: Vec<u8> = ps.iter().flat_map(|p| p.bytes().to_vec()).collect();
        let at = cut.index(bytes.len() + 1);
        let (out, d) = decode_all(&[&bytes[..at], &bytes[at..]]);
        prop_assert_eq!(&out, &ps);
        prop_assert_eq!(d.stats().bad_checksum + d.stats().bad_length + d.stats().garbage_bytes, 0);
    }

    /// Whatever the garbage (a header with any COUNT, nested headers, bit noise), the clean
    /// packets after it all come out the moment each is complete, or all but the one the
    /// garbage overlaps, fed in any chunks (issue 18: a burst used to cost a second of them).
    #[test]
    fn after_any_garbage_every_clean_packet_comes_out_at_once(
        junk in prop::collection::vec(prop_oneof![any::<u8>(), Just(0xFAu8), Just(0xFBu8)], 0..300),
        ps in prop::collection::vec(packet(), 1..12),
        chunk in 1usize..64,
    ) {
        let mut d = Decoder::new();
        let mut out = vec![];
        let mut t = 0;
        d.feed_at(t, &junk, |p| out.push(*p));
        let before = out.len();
        let mut late = 0;
        for p in &ps {
            for c in p.bytes().chunks(chunk) {
                t += 1_000_000;
                d.feed_at(t, c, |q| out.push(*q));
            }
            // each clean packet is out by the time its last byte is in (or it overlaps the junk)
            late += (!out[before..].contains(p)) as usize;
        }
        let got: Vec<&Packet> = out[before..].iter().filter(|x| ps.contains(x)).collect();
        prop_assert!(got.len() + 1 >= ps.len(), "{} of {} clean packets after {} junk bytes", got.len(), ps.len(), junk.len());
        prop_assert!(late <= 1, "{late} packets came out late");
    }

    #[test]
    fn byte_by_byte_feeding_gives_the_same_packets(ps in prop::collection::vec(packet(), 1..5)) {
        let bytes: Vec<u8> = ps.iter().flat_map(|p| p.bytes().to_vec()).collect();
        let chunks: Vec<&[u8]> = bytes.chunks(1).collect();
        let (out, _) = decode_all(&chunks);
        prop_assert_eq!(out, ps);
    }

    #[test]
    fn garbage_before_and_between_never_hides_a_good_packet(
        junk in prop::collection::vec(any::<u8>(), 0..600), p in packet(), junk2 in prop::collection::vec(any::<u8>(), 0..50),
    ) {
        // the good packet follows the junk. Junk ending in a header with a long COUNT holds the
        // decoder until that many bytes came (the stream goes on: SIPs keep arriving), then it
        // fails its checksum and the decoder rescans: every copy of the good packet comes out.
        let copies = 260 / p.bytes().len() + 2;
        let mut bytes = junk.clone();
        for _ in 0..copies {
            bytes.extend_from_slice(p.bytes());
        }
        let (out, _) = decode_all(&[&bytes]);
        prop_assert!(out.iter().filter(|x| **x == p).count() >= copies, "lost the good packet after {} junk bytes", junk.len());
        // and junk after it does not panic
        let mut d = Decoder::new();
        d.feed(&bytes, |_| {});
        d.feed(&junk2, |_| {});
    }

    #[test]
    fn a_bit_flip_drops_only_the_damaged_packet(p1 in packet(), p2 in packet(), bit in any::<prop::sample::Index>()) {
        let mut damaged = p1.bytes().to_vec();
        let b = bit.index(damaged.len() * 8);
        damaged[b / 8] ^= 1 << (b % 8);
        // a flipped COUNT makes the decoder wait for more bytes: the stream goes on (SIPs keep
        // coming), so follow with enough copies of p2 to complete any bogus length
        let copies = 260 / p2.bytes().len() + 2;
        let mut bytes = damaged;
        for _ in 0..copies {
            bytes.extend_from_slice(p2.bytes());
        }
        let (out, _) = decode_all(&[&bytes]);
        // every copy of p2 survives (but those under a checksum collision); the damaged p1 is gone
        check_resync(&bytes, p1.bytes().len(), &p2, copies, &out)?;
        prop_assert!(!out.contains(&p1) || p1 == p2);
    }

    #[test]
    fn truncation_never_panics_and_the_next_packet_resyncs(p in packet(), keep in any::<prop::sample::Index>(), next in packet()) {
        let cut = keep.index(p.bytes().len());
        let mut bytes = p.bytes()[..cut].to_vec();
        let copies = 260 / next.bytes().len() + 2;
        for _ in 0..copies {
            bytes.extend_from_slice(next.bytes());
        }
        let (out, _) = decode_all(&[&bytes]);
        // the truncated packet waits for bytes, fails its checksum, and the decoder rescans:
        // every following packet is recovered, but for the one case the protocol cannot tell
        // (the truncated header's COUNT of bytes passing the checksum: the original packet
        // rebuilt from a cut-off tail equal to the start of `next`, or a plain collision)
        check_resync(&bytes, cut, &next, copies, &out)?;
    }

    #[test]
    fn random_payloads_never_panic_any_decoder(payload in prop::collection::vec(any::<u8>(), 0..190), id in any::<u8>()) {
        let p = Packet::new(id, &payload).unwrap();
        let _ = Sip::decode(&Packet::new(0x32, &payload).unwrap());
        let _ = ConfigPac::decode(&Packet::new(0x20, &payload).unwrap());
        let _ = aria_protocol::sip::Identity::decode(&Packet::new(2, &payload).unwrap());
        let _ = aria_protocol::sip::IoPac::decode(&Packet::new(0xF0, &payload).unwrap());
        let _ = decode_arg(p.payload());
    }

    #[test]
    fn integer_commands_round_trip(v in -65535i32..=65535, id in any::<u8>()) {
        let p = command::int(id, v);
        prop_assert_eq!(decode_arg(p.payload()), Arg::Int(v));
    }

    #[test]
    fn sips_round_trip(x in any::<u16>(), y in any::<u16>(), th in -2048i16..2048, l in any::<i16>(), r in any::<i16>(),
                       flags in any::<u16>(), n in 0u8..16, tail in any::<bool>(), rot in any::<i16>()) {
        let mut s = Sip { x, y, th, l_vel: l, r_vel: r, flags, sonar_count: n, battery: 120, io: Some([1, 2, 3, 4, 5]), ..Default::default() };
        for i in 0..n as usize { s.sonars[i] = (i as u8, 1000 + i as u16); }
        if tail { s.tail = Some(SipTail { rot_vel_x10: rot, temperature: -3, state_of_charge: 77, ..Default::default() }); }
        let back = Sip::decode(&s.encode().unwrap()).unwrap();
        prop_assert_eq!(back, s);
    }
}

#[test]
fn config_round_trips_and_a_truncated_one_leaves_zeros() {
    let c = aria_protocol::server::ServerConfig::p3dx("emu", "p3dx-sh").config;
    let p = c.encode().unwrap();
    assert_eq!(ConfigPac::decode(&p).unwrap(), c);
    // Soar-style: only up to TRANSVELMAX is needed; cut the packet there
    let cut = Packet::new(0x20, &p.payload()[..40]).unwrap();
    let d = ConfigPac::decode(&cut).unwrap();
    assert_eq!(d.robot_type.as_str(), "Pioneer");
    assert_eq!(d.charge_threshold, 0);
    assert!(p.bytes()[2] as usize <= 200, "COUNT <= 200");
}

#[test]
fn impossible_lengths_are_counted_not_trusted() {
    let (out, d) = decode_all(&[&[0xFA, 0xFB, 0x02, 0x00, 0x00], &[0xFA, 0xFB, 0xFF, 1, 2, 3]]);
    assert!(out.is_empty());
    assert_eq!(d.stats().bad_length, 2);
    let (_, d) = decode_all(&[&[0xFA, 0xFB, 0x03, 0x00, 0x12, 0x34]]);
    assert_eq!(d.stats().bad_checksum, 1);
}

/// The burst that used to cost a second of clean packets (issue 18): nested headers with
/// COUNTs of 41, 85 and 249 restarted the partial-packet timer one after another.
#[test]
fn the_nested_header_burst_costs_no_clean_packet() {
    let hex = "fafb291bfafb550c06151b1400291bfafbf9060c3b5a00663b";
    let burst: Vec<u8> = (0..hex.len()).step_by(2).map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap()).collect();
    for max in [None, Some(aria_protocol::packet::MAX_SEND_COUNT)] {
        let mut d = max.map_or_else(Decoder::new, Decoder::with_max_count);
        d.feed_at(0, &burst, |_| {});
        let good = Packet::new(0x32, &[1, 2, 3]).unwrap();
        let mut got = vec![];
        for k in 1..=10u64 {
            d.feed_at(k * 100_000_000, good.bytes(), |p| got.push((k, *p == good)));
        }
        assert_eq!(got, (1..=10).map(|k| (k, true)).collect::<Vec<_>>(), "max COUNT {max:?}");
    }
}

/// The input on which CI found the truncation property too strict: a packet cut after 122 of
/// its 178 bytes, whose header's COUNT, completed by the next packets' bytes, passes the 16-bit
/// checksum by chance. The decoder cannot tell it from a packet: it emits it, and the one copy
/// of `next` wholly inside it and the one it cuts are lost; the five after it come out.
#[test]
fn a_checksum_collision_costs_only_the_packets_it_overlaps() {
    let unhex = |s: &str| s.split_whitespace().map(|h| u8::from_str_radix(h, 16).unwrap()).collect::<Vec<u8>>();
    let p = unhex(
        "FA FB AF CE F8 AC D8 5C BF 6A 04 74 44 FB 9E B6 52 6A C6 C1 62 F4 22 BC 36 8D 03 76 9B 9A 33 FE C3 06 12 11 \
         BA 2E FB CB EB 2F B4 22 EE 6C 62 45 F7 B0 3C A0 C4 C6 6B CB 70 CD DA 4C 0E 85 F6 C1 A5 FC 3E 04 EF C8 71 55 \
         E5 A7 B4 75 92 18 9E DE C3 B7 A4 9B 70 08 C6 65 42 51 C6 FD 96 C2 4C 8E E5 42 F2 74 8A 6E CA 71 F1 F6 95 BB \
         21 1D 0E E4 3E 1C 30 82 FA CD 73 72 8F 27",
    );
    let next = unhex(
        "FA FB 30 F1 85 5C 66 64 3A E4 96 2B FE 27 E3 6E 53 3F 82 5C B4 5A A6 62 01 1B DD 17 1A 70 F8 E7 9F 39 4E 13 \
         D8 D9 D8 ED B6 13 28 ED 0F 6E AF 29 C5 EA B9",
    );
    assert_eq!(p.len(), 122);
    let mut bytes = p.clone();
    for _ in 0..7 {
        bytes.extend_from_slice(&next);
    }
    let (out, d) = decode_all(&[&bytes]);
    assert_eq!(out.len(), 6, "{:?}", d.stats());
    assert_eq!(out[0].bytes(), &bytes[..178], "the colliding candidate");
    assert!(out[1..].iter().all(|q| q.bytes() == &next[..]));
}
