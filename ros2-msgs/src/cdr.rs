//! CDR as rmw writes a ROS 2 message: the encapsulation header `00 01 00 00` (plain CDR,
//! little endian) and the message, each field aligned to its size from the start of the body.

use serde::Serialize;

/// The encapsulation header of little-endian plain CDR (`CDR_LE`).
pub const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// `msg` as one CDR sample (header included), appended to `out`.
pub fn encode_into<T: Serialize>(msg: &T, out: &mut Vec<u8>) -> Result<(), String> {
    out.extend_from_slice(&CDR_LE);
    cdr_encoding::to_writer::<T, byteorder::LittleEndian, _>(&mut *out, msg).map_err(|e| e.to_string())
}

/// `msg` as one CDR sample (header included).
pub fn encode<T: Serialize>(msg: &T) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(256);
    encode_into(msg, &mut out)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::{Header, Odometry, Time};

    #[test]
    fn an_odometry_round_trips_and_is_laid_out_as_rmw_lays_it_out() {
        let o = Odometry {
            header: Header { stamp: Time { sec: 7, nanosec: 9 }, frame_id: "odom".into() },
            child_frame_id: "base_link".into(),
            ..Default::default()
        };
        let bytes = encode(&o).unwrap();
        assert_eq!(&bytes[..4], &CDR_LE);
        // sec, nanosec, then the string: length 5 (with its NUL), "odom\0"
        assert_eq!(&bytes[4..12], &[7, 0, 0, 0, 9, 0, 0, 0]);
        assert_eq!(&bytes[12..21], &[5, 0, 0, 0, b'o', b'd', b'o', b'm', 0]);
        let (back, _) = cdr_encoding::from_bytes::<Odometry, byteorder::LittleEndian>(&bytes[4..]).unwrap();
        assert_eq!(back, o);
    }
}
