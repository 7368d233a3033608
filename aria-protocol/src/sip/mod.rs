//! Server packets (aria-protocol.md sections 2.3, 2.6, 2.8, 2.9): the standard SIP with its
//! optional tail, the SYNC2 identity, CONFIGpac, ENCODERpac and IOpac. Decoders check lengths
//! and report what is missing; encoders are what the firmware emulator sends.

use crate::packet::{Packet, Payload, Reader, TooLong};

/// Standard SIP, motors stopped.
pub const SIP_STOPPED: u8 = 0x32;
/// Standard SIP, moving.
pub const SIP_MOVING: u8 = 0x33;
/// CONFIGpac.
pub const CONFIG_PAC: u8 = 0x20;
/// ENCODERpac.
pub const ENCODER_PAC: u8 = 0x90;
/// IOpac.
pub const IO_PAC: u8 = 0xF0;

mod config;

pub use config::ConfigPac;

/// FLAGS bit 0: motors enabled.
pub const FLAG_MOTORS: u16 = 1 << 0;
/// FLAGS bits 1-4: sonar arrays enabled.
pub const FLAG_SONARS: u16 = 0b1_1110;
/// FLAGS bit 5: e-stop pressed (ARIA's reading).
pub const FLAG_ESTOP: u16 = 1 << 5;

/// A short string from a packet (robot names and the like), stored inline.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct ShortStr {
    buf: [u8; 40],
    len: u8,
}

impl Default for ShortStr {
    fn default() -> Self {
        Self { buf: [0; 40], len: 0 }
    }
}

impl ShortStr {
    /// From bytes (truncated at 40).
    pub fn new(b: &[u8]) -> Self {
        let n = b.len().min(40);
        let mut s = Self { buf: [0; 40], len: n as u8 };
        s.buf[..n].copy_from_slice(&b[..n]);
        s
    }
    /// The bytes.
    pub fn as_bytes(&self) -> &[u8] {
        &self.buf[..self.len as usize]
    }
    /// As text (lossy for non-UTF-8 names).
    pub fn as_str(&self) -> &str {
        core::str::from_utf8(self.as_bytes()).unwrap_or("<non-utf8>")
    }
}

impl core::fmt::Debug for ShortStr {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

/// Why a server packet could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SipError {
    /// Not the packet type expected.
    #[error("packet type 0x{0:02X} is not a {1}")]
    WrongType(u8, &'static str),
    /// The packet ends before a required field.
    #[error("{what} truncated: field `{field}` at payload offset {offset} is missing")]
    Truncated {
        /// Which packet.
        what: &'static str,
        /// The first missing field.
        field: &'static str,
        /// Its offset in the payload.
        offset: usize,
    },
}

fn need<T>(v: Option<T>, what: &'static str, field: &'static str, r: &Reader) -> Result<T, SipError> {
    v.ok_or(SipError::Truncated { what, field, offset: r.offset() })
}

/// The optional ARCOS tail of a SIP (present on SH-based firmware and simulators).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SipTail {
    /// Battery [dV].
    pub battery_x10: u16,
    /// Charge state (-1 unknown, 0 not charging, ...).
    pub charge_state: i8,
    /// Rotational velocity [0.1 deg/s].
    pub rot_vel_x10: i16,
    /// Controller fault flags.
    pub fault_flags: u16,
    /// Lateral velocity [mm/s].
    pub lat_vel: i16,
    /// Temperature [degC]; -127 for none.
    pub temperature: i8,
    /// State of charge [%].
    pub state_of_charge: u8,
}

/// A standard SIP (0x32 / 0x33). Fields after DIGOUT are optional: decoded only when present.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Sip {
    /// True for 0x33 (moving).
    pub moving: bool,
    /// Raw XPOS counter (wraps; see `units::Odometry`).
    pub x: u16,
    /// Raw YPOS counter.
    pub y: u16,
    /// THPOS in angle units (4096 per revolution).
    pub th: i16,
    /// Left wheel velocity [VelConv units].
    pub l_vel: i16,
    /// Right wheel velocity.
    pub r_vel: i16,
    /// Battery [dV] (0 when reported as state of charge).
    pub battery: u8,
    /// Stall and bumper bits.
    pub stall_bumpers: u16,
    /// Heading setpoint [angle units].
    pub control: i16,
    /// FLAGS.
    pub flags: u16,
    /// Compass [2 deg].
    pub compass: u8,
    /// Number of sonar readings in this SIP.
    pub sonar_count: u8,
    /// The readings (disc, range) for the first `sonar_count` entries.
    pub sonars: [(u8, u16); 32],
    /// GRIP_STATE .. DIGOUT, when present.
    pub io: Option<[u8; 5]>,
    /// The ARCOS tail through STATEOFCHARGE, when present.
    pub tail: Option<SipTail>,
}

impl Sip {
    /// Motors enabled (FLAGS bit 0).
    pub fn motors_enabled(&self) -> bool {
        self.flags & FLAG_MOTORS != 0
    }
    /// E-stop pressed (FLAGS bit 5).
    pub fn estop(&self) -> bool {
        self.flags & FLAG_ESTOP != 0
    }
    /// Left or right wheel stalled.
    pub fn stalled(&self) -> bool {
        self.stall_bumpers & 0x0101 != 0
    }
    /// Any bumper segment pressed.
    pub fn bumped(&self) -> bool {
        self.stall_bumpers & 0xFEFE != 0
    }

    /// Decodes a standard SIP: through SONAR readings required (as ARIA), the rest if present.
    pub fn decode(p: &Packet) -> Result<Sip, SipError> {
        const W: &str = "SIP";
        if p.id() != SIP_STOPPED && p.id() != SIP_MOVING {
            return Err(SipError::WrongType(p.id(), "standard SIP (0x32/0x33)"));
        }
        let mut r = Reader::new(p.payload());
        let mut s = Sip { moving: p.id() == SIP_MOVING, ..Default::default() };
        s.x = need(r.u16(), W, "XPOS", &r)?;
        s.y = need(r.u16(), W, "YPOS", &r)?;
        s.th = need(r.i16(), W, "THPOS", &r)?;
        s.l_vel = need(r.i16(), W, "L VEL", &r)?;
        s.r_vel = need(r.i16(), W, "R VEL", &r)?;
        s.battery = need(r.u8(), W, "BATTERY", &r)?;
        s.stall_bumpers = need(r.u16(), W, "STALL AND BUMPERS", &r)?;
        s.control = need(r.i16(), W, "CONTROL", &r)?;
        s.flags = need(r.u16(), W, "FLAGS", &r)?;
        s.compass = need(r.u8(), W, "COMPASS", &r)?;
        s.sonar_count = need(r.u8(), W, "SONAR COUNT", &r)?;
        for i in 0..s.sonar_count as usize {
            let num = need(r.u8(), W, "sonar NUM", &r)?;
            let range = need(r.u16(), W, "sonar RANGE", &r)?;
            if i < 32 {
                s.sonars[i] = (num, range);
            }
        }
        s.sonar_count = s.sonar_count.min(32);
        if r.remaining() >= 5 {
            s.io = Some([
                r.u8().unwrap_or(0),
                r.u8().unwrap_or(0),
                r.u8().unwrap_or(0),
                r.u8().unwrap_or(0),
                r.u8().unwrap_or(0),
            ]);
        }
        if s.io.is_some() && r.remaining() >= 11 {
            let mut t = SipTail {
                battery_x10: r.u16().unwrap_or(0),
                charge_state: r.i8().unwrap_or(-1),
                rot_vel_x10: r.i16().unwrap_or(0),
                fault_flags: r.u16().unwrap_or(0),
                lat_vel: r.i16().unwrap_or(0),
                temperature: -127,
                state_of_charge: 0,
            };
            t.temperature = r.i8().unwrap_or(-127);
            t.state_of_charge = r.u8().unwrap_or(0);
            s.tail = Some(t);
        }
        Ok(s)
    }

    /// Encodes the SIP (with the io block and tail when set).
    pub fn encode(&self) -> Result<Packet, TooLong> {
        let mut p = Payload::default();
        p.u16(self.x).u16(self.y).i16(self.th).i16(self.l_vel).i16(self.r_vel).u8(self.battery);
        p.u16(self.stall_bumpers).i16(self.control).u16(self.flags).u8(self.compass).u8(self.sonar_count);
        for &(n, r) in &self.sonars[..self.sonar_count.min(32) as usize] {
            p.u8(n).u16(r);
        }
        if let Some(io) = self.io {
            p.bytes(&io);
            if let Some(t) = self.tail {
                p.u16(t.battery_x10).i8(t.charge_state).i16(t.rot_vel_x10).u16(t.fault_flags).i16(t.lat_vel);
                p.i8(t.temperature).u8(t.state_of_charge);
            }
        }
        p.packet(if self.moving { SIP_MOVING } else { SIP_STOPPED })
    }
}

/// The SYNC2 reply: robot name, class and subclass.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Identity {
    /// Robot name ("MobileSim", a serial-number name, ...).
    pub name: ShortStr,
    /// Class ("Pioneer").
    pub class: ShortStr,
    /// Subclass ("p3dx", "p3dx-sh", ...): decides the unit factors.
    pub subclass: ShortStr,
}

impl Identity {
    /// Decodes packet ID 2 with three NUL-terminated strings.
    pub fn decode(p: &Packet) -> Result<Identity, SipError> {
        const W: &str = "SYNC2 identity";
        if p.id() != 2 {
            return Err(SipError::WrongType(p.id(), "SYNC2 reply"));
        }
        let mut r = Reader::new(p.payload());
        let name = ShortStr::new(need(r.cstr(), W, "name", &r)?);
        let class = ShortStr::new(need(r.cstr(), W, "class", &r)?);
        let subclass = ShortStr::new(need(r.cstr(), W, "subclass", &r)?);
        Ok(Identity { name, class, subclass })
    }

    /// Encodes the SYNC2 reply.
    pub fn encode(&self) -> Result<Packet, TooLong> {
        Payload::default()
            .cstr(self.name.as_bytes())
            .cstr(self.class.as_bytes())
            .cstr(self.subclass.as_bytes())
            .packet(2)
    }
}

/// ENCODERpac (0x90): raw wheel ticks.
pub fn encode_encoders(left: i32, right: i32) -> Packet {
    Payload::default().i32(left).i32(right).packet(ENCODER_PAC).expect("8 bytes fit")
}

/// Decodes ENCODERpac into (left, right) ticks.
pub fn decode_encoders(p: &Packet) -> Result<(i32, i32), SipError> {
    if p.id() != ENCODER_PAC {
        return Err(SipError::WrongType(p.id(), "ENCODERpac (0x90)"));
    }
    let mut r = Reader::new(p.payload());
    Ok((need(r.i32(), "ENCODERpac", "left", &r)?, need(r.i32(), "ENCODERpac", "right", &r)?))
}

/// Reads a count byte and that many values, keeping the first `out.len()` of them.
fn read_counted<'a, T: Copy>(
    r: &mut Reader<'a>,
    count_field: &'static str,
    field: &'static str,
    out: &mut [T],
    read: impl Fn(&mut Reader<'a>) -> Option<T>,
) -> Result<u8, SipError> {
    let n = need(r.u8(), "IOpac", count_field, r)?;
    for i in 0..n as usize {
        let v = need(read(r), "IOpac", field, r)?;
        if let Some(slot) = out.get_mut(i) {
            *slot = v;
        }
    }
    Ok(n.min(out.len() as u8))
}

/// IOpac (0xF0) contents: digital inputs, digital outputs, analog inputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct IoPac {
    /// Digital input bytes (P3: DIGIN, FRONTBUMPS, REARBUMPS, IRS) and how many.
    pub dig_in: [u8; 8],
    /// Number of digital input bytes.
    pub n_dig_in: u8,
    /// Digital output bytes.
    pub dig_out: [u8; 8],
    /// Number of digital output bytes.
    pub n_dig_out: u8,
    /// Analog inputs.
    pub analog: [u16; 8],
    /// Number of analog inputs.
    pub n_analog: u8,
}

impl IoPac {
    /// Encodes IOpac.
    pub fn encode(&self) -> Result<Packet, TooLong> {
        let mut p = Payload::default();
        p.u8(self.n_dig_in).bytes(&self.dig_in[..self.n_dig_in.min(8) as usize]);
        p.u8(self.n_dig_out).bytes(&self.dig_out[..self.n_dig_out.min(8) as usize]);
        p.u8(self.n_analog);
        for a in &self.analog[..self.n_analog.min(8) as usize] {
            p.u16(*a);
        }
        p.packet(IO_PAC)
    }

    /// Decodes IOpac (at most 8 of each kind kept).
    pub fn decode(p: &Packet) -> Result<IoPac, SipError> {
        if p.id() != IO_PAC {
            return Err(SipError::WrongType(p.id(), "IOpac (0xF0)"));
        }
        let mut r = Reader::new(p.payload());
        let mut io = IoPac::default();
        io.n_dig_in = read_counted(&mut r, "nDigIn", "digital input", &mut io.dig_in, Reader::u8)?;
        io.n_dig_out = read_counted(&mut r, "nDigOut", "digital output", &mut io.dig_out, Reader::u8)?;
        io.n_analog = read_counted(&mut r, "nAn", "analog", &mut io.analog, Reader::u16)?;
        Ok(io)
    }
}
