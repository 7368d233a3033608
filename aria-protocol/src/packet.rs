//! Packet framing (aria-protocol.md section 2): `FA FB COUNT ID payload CKS_HI CKS_LO`, where
//! COUNT counts the bytes after itself (ID + payload + 2) and the checksum covers ID..payload.
//!
//! [`Decoder`] is a streaming parser: feed it whatever the transport read (split anywhere,
//! with garbage between packets); it resynchronises on the next `FA FB`, drops packets with a
//! bad checksum or an impossible COUNT, counts each kind of defect, and never panics. It does
//! not allocate: packets are fixed-size values.

/// The two header bytes.
pub const HEADER: [u8; 2] = [0xFA, 0xFB];
/// Smallest valid COUNT: an ID and a checksum.
pub const MIN_COUNT: u8 = 3;
/// Largest COUNT accepted on receive (the AROS manual's maximum; ARIA and our encoder keep
/// to 200, see [`MAX_SEND_COUNT`]).
pub const MAX_COUNT: u8 = 249;
/// Largest COUNT we send.
pub const MAX_SEND_COUNT: u8 = 200;

/// The checksum of section 2.1: big-endian 16-bit words summed modulo 0x10000, a lone last
/// byte XORed into the low byte.
pub fn checksum(body: &[u8]) -> u16 {
    let mut c: u16 = 0;
    let mut pairs = body.chunks_exact(2);
    for p in &mut pairs {
        c = c.wrapping_add(u16::from_be_bytes([p[0], p[1]]));
    }
    if let [last] = pairs.remainder() {
        c ^= *last as u16;
    }
    c
}

/// One whole packet, header and checksum included.
#[derive(Clone, Copy)]
pub struct Packet {
    buf: [u8; 3 + MAX_COUNT as usize],
    len: usize,
}

impl PartialEq for Packet {
    fn eq(&self, other: &Self) -> bool {
        self.bytes() == other.bytes()
    }
}

impl core::fmt::Debug for Packet {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "Packet(")?;
        for (i, b) in self.bytes().iter().enumerate() {
            write!(f, "{}{b:02X}", if i == 0 { "" } else { " " })?;
        }
        write!(f, ")")
    }
}

/// The payload does not fit in one packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("payload of {0} bytes does not fit in one packet (COUNT would exceed {MAX_SEND_COUNT})")]
pub struct TooLong(pub usize);

impl Packet {
    /// A packet with `id` and `payload`, framed and checksummed.
    pub fn new(id: u8, payload: &[u8]) -> Result<Packet, TooLong> {
        let count = 1 + payload.len() + 2;
        if count > MAX_SEND_COUNT as usize {
            return Err(TooLong(payload.len()));
        }
        let mut p = Packet { buf: [0; 3 + MAX_COUNT as usize], len: 3 + count };
        p.buf[..2].copy_from_slice(&HEADER);
        p.buf[2] = count as u8;
        p.buf[3] = id;
        p.buf[4..4 + payload.len()].copy_from_slice(payload);
        let c = checksum(&p.buf[3..4 + payload.len()]);
        p.buf[4 + payload.len()..p.len].copy_from_slice(&c.to_be_bytes());
        Ok(p)
    }

    /// The packet ID (command number or SIP type).
    pub fn id(&self) -> u8 {
        self.buf[3]
    }

    /// The bytes between the ID and the checksum.
    pub fn payload(&self) -> &[u8] {
        &self.buf[4..self.len - 2]
    }

    /// The whole frame, as sent on the wire.
    pub fn bytes(&self) -> &[u8] {
        &self.buf[..self.len]
    }
}

/// A payload under construction (little-endian integers, NUL-terminated strings).
#[derive(Clone, Copy)]
pub struct Payload {
    buf: [u8; MAX_SEND_COUNT as usize],
    len: usize,
    overflow: bool,
}

impl Default for Payload {
    fn default() -> Self {
        Self { buf: [0; MAX_SEND_COUNT as usize], len: 0, overflow: false }
    }
}

impl Payload {
    /// Appends raw bytes.
    pub fn bytes(&mut self, b: &[u8]) -> &mut Self {
        let room = self.buf.len() - 3;
        if self.len + b.len() > room {
            self.overflow = true;
        } else {
            self.buf[self.len..self.len + b.len()].copy_from_slice(b);
            self.len += b.len();
        }
        self
    }
    /// Appends a byte.
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.bytes(&[v])
    }
    /// Appends a signed byte.
    pub fn i8(&mut self, v: i8) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }
    /// Appends a little-endian u16.
    pub fn u16(&mut self, v: u16) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }
    /// Appends a little-endian i16.
    pub fn i16(&mut self, v: i16) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }
    /// Appends a little-endian i32.
    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }
    /// Appends a little-endian u32.
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }
    /// Appends a NUL-terminated string.
    pub fn cstr(&mut self, s: &[u8]) -> &mut Self {
        self.bytes(s).u8(0)
    }
    /// Frames the payload as packet `id`.
    pub fn packet(&self, id: u8) -> Result<Packet, TooLong> {
        if self.overflow {
            return Err(TooLong(self.len + 1));
        }
        Packet::new(id, &self.buf[..self.len])
    }
}

/// A little-endian reader over a payload that reports running off the end instead of panicking.
#[derive(Debug, Clone, Copy)]
pub struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    /// Reads `data` from the start.
    pub fn new(data: &'a [u8]) -> Self {
        Self { data, pos: 0 }
    }
    /// Bytes left.
    pub fn remaining(&self) -> usize {
        self.data.len() - self.pos
    }
    /// Current offset.
    pub fn offset(&self) -> usize {
        self.pos
    }
    fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
        let b = self.data.get(self.pos..self.pos + N)?;
        self.pos += N;
        b.try_into().ok()
    }
    /// A byte.
    pub fn u8(&mut self) -> Option<u8> {
        self.take::<1>().map(|b| b[0])
    }
    /// A signed byte.
    pub fn i8(&mut self) -> Option<i8> {
        self.take::<1>().map(|b| b[0] as i8)
    }
    /// A little-endian u16.
    pub fn u16(&mut self) -> Option<u16> {
        self.take::<2>().map(u16::from_le_bytes)
    }
    /// A little-endian i16.
    pub fn i16(&mut self) -> Option<i16> {
        self.take::<2>().map(i16::from_le_bytes)
    }
    /// A little-endian i32.
    pub fn i32(&mut self) -> Option<i32> {
        self.take::<4>().map(i32::from_le_bytes)
    }
    /// A little-endian u32.
    pub fn u32(&mut self) -> Option<u32> {
        self.take::<4>().map(u32::from_le_bytes)
    }
    /// A NUL-terminated string (the NUL consumed, not returned); `None` without a NUL.
    pub fn cstr(&mut self) -> Option<&'a [u8]> {
        let rest = &self.data[self.pos..];
        let n = rest.iter().position(|&b| b == 0)?;
        self.pos += n + 1;
        Some(&rest[..n])
    }
}

/// What the decoder has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecodeStats {
    /// Good packets.
    pub packets: u64,
    /// Packets dropped for a checksum mismatch.
    pub bad_checksum: u64,
    /// Headers with an impossible COUNT (below 3 or above 249).
    pub bad_length: u64,
    /// Bytes skipped while looking for a header.
    pub garbage_bytes: u64,
    /// Partial packets abandoned because they did not complete in time (a corrupted COUNT).
    pub timed_out: u64,
}

/// A partial packet older than this is abandoned and the bytes after its FA rescanned: the
/// longest legal packet (252 bytes) takes 263 ms at 9600 baud.
pub const PARTIAL_TIMEOUT_NS: u64 = 500_000_000;

/// The streaming packet decoder.
pub struct Decoder {
    buf: [u8; 1024],
    len: usize,
    stats: DecodeStats,
    max_count: u8,
    /// When the partial packet at the front of the buffer started arriving [ns].
    partial_since: Option<u64>,
}

impl Default for Decoder {
    fn default() -> Self {
        Self { buf: [0; 1024], len: 0, stats: DecodeStats::default(), max_count: MAX_COUNT, partial_since: None }
    }
}

impl Decoder {
    /// A decoder with an empty buffer.
    pub fn new() -> Self {
        Self::default()
    }

    /// A decoder that treats any COUNT above `max` as impossible. The firmware side uses
    /// [`MAX_SEND_COUNT`]: clients keep their commands within it, so a longer COUNT is a
    /// corrupted byte, not a packet to wait for.
    pub fn with_max_count(max: u8) -> Self {
        Self { max_count: max.clamp(MIN_COUNT, MAX_COUNT), ..Self::default() }
    }

    /// Counters so far.
    pub fn stats(&self) -> DecodeStats {
        self.stats
    }

    /// Forgets buffered bytes (e.g. after the transport was reopened); keeps the counters.
    pub fn reset(&mut self) {
        self.len = 0;
    }

    fn drop_front(&mut self, n: usize) {
        self.buf.copy_within(n..self.len, 0);
        self.len -= n;
    }

    /// Feeds `data` and calls `on_packet` for every good packet in it, in order (no clock: a
    /// partial packet waits for its bytes however long it takes).
    pub fn feed(&mut self, data: &[u8], on_packet: impl FnMut(&Packet)) {
        self.feed_inner(None, data, on_packet);
    }

    /// [`feed`](Self::feed) at monotonic time `now_ns`: a partial packet that has not completed
    /// within [`PARTIAL_TIMEOUT_NS`] is abandoned, so that a corrupted COUNT costs at most that
    /// long, however slowly the bytes come.
    pub fn feed_at(&mut self, now_ns: u64, data: &[u8], on_packet: impl FnMut(&Packet)) {
        self.feed_inner(Some(now_ns), data, on_packet);
    }

    fn feed_inner(&mut self, now: Option<u64>, mut data: &[u8], mut on_packet: impl FnMut(&Packet)) {
        if let (Some(now), Some(since)) = (now, self.partial_since) {
            if now.saturating_sub(since) > PARTIAL_TIMEOUT_NS && self.len > 0 {
                self.stats.timed_out += 1;
                self.drop_front(1);
                self.partial_since = None;
                self.parse(now, true, &mut on_packet);
            }
        }
        while !data.is_empty() {
            let n = data.len().min(self.buf.len() - self.len);
            self.buf[self.len..self.len + n].copy_from_slice(&data[..n]);
            self.len += n;
            data = &data[n..];
            self.parse(now.unwrap_or(0), false, &mut on_packet);
        }
        if now.is_none() {
            self.partial_since = None;
        }
    }

    /// The offset of the first complete packet with a valid checksum at or after `from`.
    fn next_valid(&self, from: usize) -> Option<usize> {
        let b = &self.buf[..self.len];
        (from..self.len.saturating_sub(2)).find(|&j| {
            if b[j] != HEADER[0] || b[j + 1] != HEADER[1] || !(MIN_COUNT..=self.max_count).contains(&b[j + 2]) {
                return false;
            }
            let total = 3 + b[j + 2] as usize;
            j + total <= self.len
                && checksum(&b[j + 3..j + total - 2]) == u16::from_be_bytes([b[j + total - 2], b[j + total - 1]])
        })
    }

    /// Decodes what the buffer holds. `salvage` (after a timeout): the buffered bytes are old,
    /// so an incomplete candidate followed by another header is a corrupted COUNT too, and is
    /// skipped rather than waited for; only the last header may still be a packet in progress.
    fn parse(&mut self, now: u64, salvage: bool, on_packet: &mut impl FnMut(&Packet)) {
        loop {
            // find the header
            let start = (0..self.len).find(|&i| self.buf[i] == HEADER[0]).unwrap_or(self.len);
            if start > 0 {
                self.stats.garbage_bytes += start as u64;
                self.drop_front(start);
            }
            if self.len < 3 {
                self.partial_since = (self.len > 0).then(|| self.partial_since.unwrap_or(now));
                return;
            }
            if self.buf[1] != HEADER[1] {
                self.stats.garbage_bytes += 1;
                self.drop_front(1);
                continue;
            }
            let count = self.buf[2];
            if !(MIN_COUNT..=self.max_count).contains(&count) {
                self.stats.bad_length += 1;
                self.drop_front(1);
                continue;
            }
            let total = 3 + count as usize;
            if self.len < total {
                // a complete, valid packet behind an incomplete candidate: the candidate was a
                // corrupted COUNT (garbage that looked like a header), whatever it claimed;
                // resynchronise on the packet at once rather than wait for the COUNT's bytes
                if let Some(j) = self.next_valid(2) {
                    self.stats.garbage_bytes += j as u64;
                    self.drop_front(j);
                    continue;
                }
                if salvage && self.buf[2..self.len].windows(2).any(|w| w == HEADER) {
                    self.stats.timed_out += 1;
                    self.drop_front(1);
                    continue;
                }
                self.partial_since = Some(self.partial_since.unwrap_or(now));
                return;
            }
            self.partial_since = None;
            let body = &self.buf[3..total - 2];
            let sent = u16::from_be_bytes([self.buf[total - 2], self.buf[total - 1]]);
            if checksum(body) != sent {
                self.stats.bad_checksum += 1;
                // the bad "packet" may have swallowed the start of a good one: rescan after FA
                self.drop_front(1);
                continue;
            }
            let mut p = Packet { buf: [0; 3 + MAX_COUNT as usize], len: total };
            p.buf[..total].copy_from_slice(&self.buf[..total]);
            self.stats.packets += 1;
            self.drop_front(total);
            on_packet(&p);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    /// The decoders run overflow-checked in every profile their tests and the fuzz targets run
    /// in (release too: the workspace's Cargo.toml), so a slip in their arithmetic fails there.
    #[test]
    fn integer_overflow_panics_in_this_build() {
        let count: u8 = std::hint::black_box(u8::MAX);
        assert!(std::panic::catch_unwind(|| count + 1).is_err(), "overflow checks are off");
    }

    #[test]
    fn a_corrupted_count_costs_no_clean_packet() {
        // `fa fb f9` (COUNT 249) then SYNC0 every 100 ms: the first SYNC0 is complete and valid
        // behind the candidate, which is taken for the garbage it is at once (it used to wait
        // 500 ms, and a nested header restarted the wait)
        let sync0 = Packet::new(0, &[]).unwrap();
        let mut d = Decoder::new();
        let mut got = vec![];
        d.feed_at(0, &[0xFA, 0xFB, 0xF9], |p| got.push(*p));
        let mut t = 0;
        while got.is_empty() && t < 5_000 * MS {
            t += 100 * MS;
            d.feed_at(t, sync0.bytes(), |p| got.push(*p));
        }
        assert_eq!(t, 100 * MS, "recovered after {} ms", t / MS);
        assert_eq!(got[0], sync0);
        assert_eq!(d.stats().garbage_bytes, 3);
    }

    #[test]
    fn a_partial_packet_with_nothing_valid_behind_it_is_abandoned_after_the_timeout() {
        // a header with COUNT 249 and then bytes that never make a packet: after 500 ms the
        // candidate goes and the bytes behind it are rescanned
        let mut d = Decoder::new();
        d.feed_at(0, &[0xFA, 0xFB, 0xF9, 1, 2, 3], |_| {});
        d.feed_at(600 * MS, &[4, 5], |_| {});
        assert_eq!(d.stats().timed_out, 1);
    }

    #[test]
    fn the_firmware_side_refuses_counts_no_client_sends() {
        let sync0 = Packet::new(0, &[]).unwrap();
        let mut d = Decoder::with_max_count(MAX_SEND_COUNT);
        let mut got = vec![];
        let mut bytes = vec![0xFA, 0xFB, 0xF9];
        bytes.extend_from_slice(sync0.bytes());
        d.feed(&bytes, |p| got.push(*p));
        assert_eq!(got, vec![sync0], "COUNT 249 is dropped at once");
        assert_eq!(d.stats().bad_length, 1);
    }

    #[test]
    fn a_slow_but_complete_packet_is_not_abandoned() {
        let p = Packet::new(0x32, &[7; 100]).unwrap();
        let mut d = Decoder::new();
        let mut got = vec![];
        for (i, b) in p.bytes().iter().enumerate() {
            // 9600 baud: about 1 ms a byte
            d.feed_at(i as u64 * MS, &[*b], |q| got.push(*q));
        }
        assert_eq!(got, vec![p]);
    }
}
