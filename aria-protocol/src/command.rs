//! Client commands (aria-protocol.md section 2.4): the command table with each argument type,
//! the encoder, and the lenient argument decoder the firmware emulator uses.
//!
//! Argument encodings (section 2.2): none; `0x3B` + u16 LE for a positive integer; `0x1B` +
//! |v| LE for a negative one (the server negates it); `0x2B` + length + chars for a string.

use crate::packet::{Packet, Payload, TooLong};

/// Type byte of a positive integer argument.
pub const ARGINT: u8 = 0x3B;
/// Type byte of a negative integer argument (magnitude follows).
pub const ARGNINT: u8 = 0x1B;
/// Type byte of a string argument.
pub const ARGSTR: u8 = 0x2B;

/// How a command's argument is encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArgKind {
    /// No argument (COUNT = 3). Some accept an optional int (OPEN, CLOSE, CONFIG).
    None,
    /// Unsigned integer (0x3B + u16).
    Int,
    /// Signed integer (0x3B or 0x1B + magnitude).
    SInt,
    /// String (0x2B + length + bytes).
    Str,
    /// Two signed bytes packed into a signed word (VEL2).
    TwoBytes,
    /// Simulator-specific layout (SIM_SET_POSE: type byte + 3 x i32).
    Special,
}

/// One row of the command table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CommandSpec {
    /// Command number.
    pub id: u8,
    /// Name in ArCommands.h.
    pub name: &'static str,
    /// Argument type.
    pub arg: ArgKind,
}

macro_rules! commands {
    ($($id:literal $name:ident $arg:ident;)*) => {
        /// Command numbers.
        #[allow(missing_docs)]
        pub mod id {
            $(pub const $name: u8 = $id;)*
        }
        /// The whole table, in command-number order.
        pub const COMMANDS: &[CommandSpec] = &[$(CommandSpec { id: $id, name: stringify!($name), arg: ArgKind::$arg },)*];
    };
}

commands! {
    0 PULSE None; 1 OPEN None; 2 CLOSE None; 3 POLLING Str; 4 ENABLE Int; 5 SETA SInt; 6 SETV Int;
    7 SETO None; 8 MOVE SInt; 9 ROTATE SInt; 10 SETRV Int; 11 VEL SInt; 12 HEAD Int; 13 DHEAD SInt;
    15 SAY Str; 17 JOYINFO Int; 18 CONFIG None; 19 ENCODER Int; 20 SETRVDIR Int; 21 RVEL SInt;
    22 DCHEAD SInt; 23 SETRA SInt; 28 SONAR Int; 29 STOP None; 30 DIGOUT Int; 32 VEL2 TwoBytes;
    33 GRIPPER Int; 35 ADSEL Int; 36 GRIPPERVAL Int; 37 GRIPPERPACREQUEST Int; 40 IOREQUEST Int;
    42 TTY2 Str; 43 GETAUX Int; 44 BUMPSTALL Int; 47 JOYDRIVE Int; 48 SONARCYCLE Int; 50 HOSTBAUD Int;
    51 AUX1BAUD Int; 52 AUX2BAUD Int; 55 ESTOP None; 58 GYRO Int; 60 TTY4 Str; 61 GETAUX3 Int;
    62 BATTERYINFO Int; 65 CALCOMP Int; 66 TTY3 Str; 67 GETAUX2 Int; 68 CHARGE Int; 82 ROTKP Int;
    83 ROTKV Int; 84 ROTKI Int; 85 TRANSKP Int; 86 TRANSKV Int; 87 TRANSKI Int; 88 REVCOUNT Int;
    89 DRIFTFACTOR Int; 92 SOUNDTOG Int; 93 TICKSMM Int; 110 LATVEL SInt; 113 LATACCEL SInt;
    224 SIM_SET_POSE Special; 225 SIM_RESET None; 230 SIM_LRF_ENABLE Int; 231 SIM_LRF_SET_FOV_START Int;
    232 SIM_LRF_SET_FOV_END Int; 233 SIM_LRF_SET_RES Int; 236 SIM_CTRL Int; 237 SIM_STAT None;
    238 SIM_MESSAGE Str; 239 SIM_EXIT Int; 250 BATTEST Int; 253 RESET None; 255 MAINTENANCE None;
}

/// The sync steps share numbers with PULSE, OPEN and CLOSE.
pub const SYNC0: u8 = 0;
/// Sync step 1.
pub const SYNC1: u8 = 1;
/// Sync step 2.
pub const SYNC2: u8 = 2;

/// The table row of command `id`.
pub fn spec(id: u8) -> Option<&'static CommandSpec> {
    COMMANDS.iter().find(|c| c.id == id)
}

/// A command without argument.
pub fn bare(id: u8) -> Packet {
    Packet::new(id, &[]).expect("an empty payload fits")
}

/// An integer command: 0x3B + v, or 0x1B + |v| for a negative `v` (ARIA's `comInt`).
/// `v` is clamped to the 16-bit magnitude range.
pub fn int(id: u8, v: i32) -> Packet {
    let mag = v.unsigned_abs().min(u16::MAX as u32) as u16;
    let ty = if v < 0 { ARGNINT } else { ARGINT };
    let m = mag.to_le_bytes();
    Packet::new(id, &[ty, m[0], m[1]]).expect("3 bytes fit")
}

/// A string command in the manual's form: 0x2B, length, characters.
pub fn string(id: u8, s: &[u8]) -> Result<Packet, TooLong> {
    if s.len() > 255 {
        return Err(TooLong(s.len()));
    }
    Payload::default().u8(ARGSTR).u8(s.len() as u8).bytes(s).packet(id)
}

/// VEL2 as ARIA sends it: `(left << 8) + right` packed as a signed short and sent with
/// `int` (so a negative left wheel gives 0x1B + magnitude). Wheel speeds are in VEL2 units
/// (mm/s divided by Vel2Divisor) and clamped to a signed byte.
pub fn vel2(left_units: i32, right_units: i32) -> Packet {
    let l = left_units.clamp(-128, 127) as i8 as u8;
    let r = right_units.clamp(-128, 127) as i8 as u8;
    int(id::VEL2, i16::from_be_bytes([l, r]) as i32)
}

/// A decoded command argument.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arg<'a> {
    /// No argument bytes.
    None,
    /// An integer (sign applied).
    Int(i32),
    /// A string (without length byte or trailing NUL).
    Str(&'a [u8]),
    /// Bytes that fit no form (kept for lenient handlers).
    Raw(&'a [u8]),
}

impl Arg<'_> {
    /// The integer, if there is one.
    pub fn int(&self) -> Option<i32> {
        match self {
            Arg::Int(v) => Some(*v),
            _ => None,
        }
    }
}

/// Decodes a command's argument as a lenient server does: an int type byte with 2 bytes (sign
/// from the type byte), a string in any of the three client forms (length-prefixed,
/// length-prefixed with NUL, NUL-terminated without length), or nothing.
pub fn decode_arg(payload: &[u8]) -> Arg<'_> {
    match payload {
        [] => Arg::None,
        [ARGINT, lo, hi, ..] => Arg::Int(u16::from_le_bytes([*lo, *hi]) as i32),
        [ARGNINT, lo, hi, ..] => Arg::Int(-(u16::from_le_bytes([*lo, *hi]) as i32)),
        [ARGSTR, rest @ ..] => {
            // the length byte is authoritative when plausible
            if let [len, chars @ ..] = rest {
                let n = *len as usize;
                if n <= chars.len() && chars[n..].iter().all(|&b| b == 0) && !chars[..n].contains(&0) {
                    return Arg::Str(&chars[..n]);
                }
            }
            let end = rest.iter().position(|&b| b == 0).unwrap_or(rest.len());
            Arg::Str(&rest[..end])
        }
        other => Arg::Raw(other),
    }
}

/// VEL2's wheels from the decoded signed word: (left, right) in VEL2 units.
pub fn split_vel2(word: i32) -> (i8, i8) {
    let [l, r] = (word as i16).to_be_bytes();
    (l as i8, r as i8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_is_ordered_unique_and_names_the_key_commands() {
        for w in COMMANDS.windows(2) {
            assert!(w[0].id < w[1].id, "{:?} then {:?}", w[0], w[1]);
        }
        assert_eq!(spec(11).unwrap().name, "VEL");
        assert_eq!(spec(32).unwrap().arg, ArgKind::TwoBytes);
        assert_eq!(spec(255).unwrap().name, "MAINTENANCE");
        assert!(spec(14).is_none());
    }

    #[test]
    fn every_command_encodes_and_decodes_with_its_argument_type() {
        for c in COMMANDS {
            let p = match c.arg {
                ArgKind::None | ArgKind::Special => bare(c.id),
                ArgKind::Int => int(c.id, 1234),
                ArgKind::SInt => int(c.id, -1234),
                ArgKind::TwoBytes => vel2(-5, 10),
                ArgKind::Str => string(c.id, b"abc").unwrap(),
            };
            assert_eq!(p.id(), c.id);
            let arg = decode_arg(p.payload());
            match c.arg {
                ArgKind::None | ArgKind::Special => assert_eq!(arg, Arg::None),
                ArgKind::Int => assert_eq!(arg, Arg::Int(1234)),
                ArgKind::SInt => assert_eq!(arg, Arg::Int(-1234)),
                ArgKind::TwoBytes => assert_eq!(split_vel2(arg.int().unwrap()), (-5, 10)),
                ArgKind::Str => assert_eq!(arg, Arg::Str(b"abc")),
            }
        }
    }

    #[test]
    fn all_three_string_forms_decode() {
        assert_eq!(decode_arg(&[ARGSTR, 2, b'h', b'i']), Arg::Str(b"hi")); // manual / P2OS
        assert_eq!(decode_arg(&[ARGSTR, 2, b'h', b'i', 0]), Arg::Str(b"hi")); // ARIA
        assert_eq!(decode_arg(&[ARGSTR, b'h', b'i', 0]), Arg::Str(b"hi")); // Soar
    }
}
