//! CONFIGpac (section 2.6): the robot's configuration as the firmware reports it.

use super::{ShortStr, SipError, CONFIG_PAC};
use crate::packet::{Packet, Payload, Reader, TooLong};

/// CONFIGpac (0x20), the fields ARIA reads, in its order; a truncated packet leaves zeros.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[allow(missing_docs)]
pub struct ConfigPac {
    pub robot_type: ShortStr,
    pub subtype: ShortStr,
    pub serial: ShortStr,
    pub four_mots: u8,
    pub rot_vel_top: u16,
    pub trans_vel_top: u16,
    pub rot_acc_top: u16,
    pub trans_acc_top: u16,
    pub pwm_max: u16,
    pub name: ShortStr,
    pub sip_cycle_ms: u8,
    pub host_baud: u8,
    pub aux1_baud: u8,
    pub has_gripper: u16,
    pub front_sonar: u16,
    pub rear_sonar: u8,
    pub low_battery: u16,
    pub rev_count: u16,
    /// Firmware watchdog [ms] (2000 by default).
    pub watchdog_ms: u16,
    pub p2mpacs: u8,
    pub stall_val: u16,
    pub stall_count: u16,
    pub joy_vel: u16,
    pub joy_rvel: u16,
    pub rot_vel_max: u16,
    pub trans_vel_max: u16,
    pub rot_accel: u16,
    pub rot_decel: u16,
    pub rot_kp: u16,
    pub rot_kv: u16,
    pub rot_ki: u16,
    pub trans_accel: u16,
    pub trans_decel: u16,
    pub trans_kp: u16,
    pub trans_kv: u16,
    pub trans_ki: u16,
    pub front_bumps: u8,
    pub rear_bumps: u8,
    pub charger: u8,
    pub sonar_cycle: u8,
    pub autobaud: u8,
    pub gyro_type: u8,
    pub drift_factor: i16,
    pub aux2_baud: u8,
    pub aux3_baud: u8,
    pub ticks_mm: u16,
    pub shutdown_volts: u16,
    pub firmware_version: ShortStr,
    pub gyro_cw: u16,
    pub gyro_ccw: u16,
    pub kinematics_delay: u8,
    pub lat_vel_top: u16,
    pub lat_acc_top: u16,
    pub lat_vel_max: u16,
    pub lat_accel: u16,
    pub lat_decel: u16,
    pub charge_threshold: u16,
}

macro_rules! config_fields {
    ($m:ident) => {
        $m!(str robot_type); $m!(str subtype); $m!(str serial); $m!(u8 four_mots);
        $m!(u16 rot_vel_top); $m!(u16 trans_vel_top); $m!(u16 rot_acc_top); $m!(u16 trans_acc_top);
        $m!(u16 pwm_max); $m!(str name); $m!(u8 sip_cycle_ms); $m!(u8 host_baud); $m!(u8 aux1_baud);
        $m!(u16 has_gripper); $m!(u16 front_sonar); $m!(u8 rear_sonar); $m!(u16 low_battery);
        $m!(u16 rev_count); $m!(u16 watchdog_ms); $m!(u8 p2mpacs); $m!(u16 stall_val);
        $m!(u16 stall_count); $m!(u16 joy_vel); $m!(u16 joy_rvel); $m!(u16 rot_vel_max);
        $m!(u16 trans_vel_max); $m!(u16 rot_accel); $m!(u16 rot_decel); $m!(u16 rot_kp);
        $m!(u16 rot_kv); $m!(u16 rot_ki); $m!(u16 trans_accel); $m!(u16 trans_decel);
        $m!(u16 trans_kp); $m!(u16 trans_kv); $m!(u16 trans_ki); $m!(u8 front_bumps);
        $m!(u8 rear_bumps); $m!(u8 charger); $m!(u8 sonar_cycle); $m!(u8 autobaud);
        $m!(u8 gyro_type); $m!(i16 drift_factor); $m!(u8 aux2_baud); $m!(u8 aux3_baud);
        $m!(u16 ticks_mm); $m!(u16 shutdown_volts); $m!(str firmware_version); $m!(u16 gyro_cw);
        $m!(u16 gyro_ccw); $m!(u8 kinematics_delay); $m!(u16 lat_vel_top); $m!(u16 lat_acc_top);
        $m!(u16 lat_vel_max); $m!(u16 lat_accel); $m!(u16 lat_decel); $m!(u16 charge_threshold);
    };
}

impl ConfigPac {
    /// Decodes CONFIGpac; like ARIA, fields past the end of a truncated packet stay zero.
    pub fn decode(p: &Packet) -> Result<ConfigPac, SipError> {
        if p.id() != CONFIG_PAC {
            return Err(SipError::WrongType(p.id(), "CONFIGpac (0x20)"));
        }
        let mut r = Reader::new(p.payload());
        let mut c = ConfigPac::default();
        let mut done = false;
        macro_rules! read {
            (str $f:ident) => {
                if !done {
                    match r.cstr() {
                        Some(s) => c.$f = ShortStr::new(s),
                        None => done = true,
                    }
                }
            };
            ($t:ident $f:ident) => {
                if !done {
                    match r.$t() {
                        Some(v) => c.$f = v,
                        None => done = true,
                    }
                }
            };
        }
        config_fields!(read);
        let _ = done;
        Ok(c)
    }

    /// Encodes every field through CHARGE_THRESHOLD (as AMRISim does).
    pub fn encode(&self) -> Result<Packet, TooLong> {
        let mut p = Payload::default();
        macro_rules! write {
            (str $f:ident) => {
                p.cstr(self.$f.as_bytes());
            };
            ($t:ident $f:ident) => {
                p.$t(self.$f);
            };
        }
        config_fields!(write);
        p.packet(CONFIG_PAC)
    }
}
