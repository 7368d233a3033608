//! Frames: `COBS(postcard(record) ++ crc32_le(postcard(record))) ++ 0x00`.
//!
//! The zero byte delimits frames (COBS output has none), so a reader finds the next frame after
//! any damage. The CRC-32 (IEEE) tells a whole frame from a torn or corrupted one.

use crate::record::Record;

/// A record larger than this is refused (the largest, a header with a big scenario, is far
/// below).
pub const MAX_RECORD: usize = 1 << 20;

/// Why a frame was not read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// COBS decoding failed.
    Cobs,
    /// Shorter than a CRC.
    Short,
    /// The CRC does not match.
    Crc,
    /// postcard could not decode the payload.
    Decode,
}

/// Encodes records into frames, reusing its buffers.
#[derive(Debug, Default)]
pub struct Encoder {
    raw: Vec<u8>,
    out: Vec<u8>,
}

impl Encoder {
    /// The frame for `r`, delimiter included.
    pub fn frame(&mut self, r: &Record) -> Result<&[u8], postcard::Error> {
        self.raw.clear();
        self.raw = postcard::to_extend(r, std::mem::take(&mut self.raw))?;
        if self.raw.len() > MAX_RECORD {
            return Err(postcard::Error::SerializeBufferFull);
        }
        let crc = crc32fast::hash(&self.raw);
        self.raw.extend_from_slice(&crc.to_le_bytes());
        self.out.resize(cobs::max_encoding_length(self.raw.len()) + 1, 0);
        let n = cobs::encode(&self.raw, &mut self.out);
        self.out[n] = 0;
        Ok(&self.out[..=n])
    }
}

/// Decodes one frame's bytes (without its delimiter) in place.
pub fn decode(frame: &mut [u8]) -> Result<Record, FrameError> {
    let n = cobs::decode_in_place(frame).map_err(|_| FrameError::Cobs)?;
    if n < 4 {
        return Err(FrameError::Short);
    }
    let (body, crc) = frame[..n].split_at(n - 4);
    let want = u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]);
    if crc32fast::hash(body) != want {
        return Err(FrameError::Crc);
    }
    // a record of an older format that the current one no longer reads (diagnostics without
    // the guard's counters, or without the fault counters) is read as that format wrote it
    postcard::from_bytes(body)
        .or_else(|_| postcard::from_bytes::<crate::record::v3::RecordV3>(body).map(Record::from))
        .or_else(|_| postcard::from_bytes::<crate::record::v1::RecordV1>(body).map(Record::from))
        .map_err(|_| FrameError::Decode)
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::RobotState;

    #[test]
    fn a_format_1_diagnostics_record_still_reads() {
        // format 1's encoding of Record::Diagnostics: variant 4, rx_ns, then 12 fields
        #[derive(serde::Serialize)]
        enum Old {
            _H,
            _S,
            _C,
            _T,
            Diagnostics { rx_ns: u64, msg: (u64, f64, u32, u32, u32, u32, u64, u64, u64, u64, u64, u64) },
        }
        let old = Old::Diagnostics { rx_ns: 9, msg: (1, 12.5, 0, 1, 4, 0, 10, 1, 2, 3, 4, 5) };
        let mut body = postcard::to_allocvec(&old).unwrap();
        body.extend_from_slice(&crc32fast::hash(&body).to_le_bytes());
        let mut frame = cobs::encode_vec(&body);
        match decode(&mut frame).unwrap() {
            Record::Diagnostics { rx_ns, msg } => {
                assert_eq!((rx_ns, msg.packets, msg.stale_commands, msg.implausible_commands), (9, 10, 5, 0));
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_format_3_diagnostics_record_still_reads_and_ranges_round_trip() {
        // formats 2 and 3's Record::Diagnostics: variant 4, rx_ns, then 14 fields
        #[derive(serde::Serialize)]
        enum Old {
            _H,
            _S,
            _C,
            _T,
            #[allow(clippy::type_complexity)]
            Diagnostics {
                rx_ns: u64,
                msg: (u64, f64, u32, u32, u32, u32, u64, u64, u64, u64, u64, u64, u64, u64),
            },
        }
        let old = Old::Diagnostics { rx_ns: 9, msg: (1, 12.5, 0, 1, 4, 0, 10, 1, 2, 3, 4, 5, 6, 7) };
        let mut body = postcard::to_allocvec(&old).unwrap();
        body.extend_from_slice(&crc32fast::hash(&body).to_le_bytes());
        let mut frame = cobs::encode_vec(&body);
        match decode(&mut frame).unwrap() {
            Record::Diagnostics { rx_ns, msg } => {
                assert_eq!((rx_ns, msg.packets, msg.implausible_commands, msg.misstamped_commands), (9, 10, 6, 7));
                assert_eq!((msg.guard_limited, msg.guard_stopped, msg.invalid_ranges), (0, 0, 0));
            }
            other => panic!("{other:?}"),
        }
        let mut ranges =
            shared_types::Ranges { timestamp_ns: 5, state_seq: 2, stall_bumpers: 1 << 11, ..Default::default() };
        let layout = shared_types::sonar::SonarLayout::p3dx();
        ranges.push(shared_types::RangeReading::of_disc(&layout, 3, 812.0, 4));
        let r = Record::Ranges { rx_ns: 6, msg: ranges };
        let mut enc = Encoder::default();
        let mut f = enc.frame(&r).unwrap().to_vec();
        f.pop();
        assert_eq!(decode(&mut f).unwrap(), r);
    }

    #[test]
    fn a_frame_round_trips_and_any_flipped_bit_is_caught() {
        let r = Record::State { rx_ns: 7, msg: RobotState { seq: 3, x: 1.5, ..Default::default() } };
        let mut enc = Encoder::default();
        let f = enc.frame(&r).unwrap().to_vec();
        assert_eq!(*f.last().unwrap(), 0);
        assert!(!f[..f.len() - 1].contains(&0), "COBS leaves no zero inside the frame");
        let mut body = f[..f.len() - 1].to_vec();
        assert_eq!(decode(&mut body).unwrap(), r);
        for i in 0..f.len() - 1 {
            for bit in 0..8 {
                let mut b = f[..f.len() - 1].to_vec();
                b[i] ^= 1 << bit;
                if b.contains(&0) {
                    continue; // a new delimiter: the reader splits there
                }
                assert!(decode(&mut b).is_err(), "flip of bit {bit} in byte {i} went unnoticed");
            }
        }
    }
}
