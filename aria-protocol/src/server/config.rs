//! The emulated robot's settings: its identity and CONFIGpac (a P3-DX by default, with the
//! scenario's limits).

use crate::sip::{self, ConfigPac, Identity};
use crate::units::Units;

/// Emulator settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServerConfig {
    /// SYNC2 reply.
    pub identity: Identity,
    /// CONFIGpac contents (WATCHDOG and SIPCYCLE are used by the server too).
    pub config: ConfigPac,
    /// Unit factors of the emulated model.
    pub units: Units,
    /// Implement the watchdog halt (the real firmware does; AMRISim does not).
    pub watchdog: bool,
    /// Halt a robot driven on a velocity setpoint whose session has sent nothing but PULSE/SYNC0
    /// for this long [ms]
    /// (0: off, as the real firmware, which takes any packet as a sign of life). A client that
    /// died with its keep-alive alive, or a new client's SYNC0s landing in a dead client's
    /// session, then cannot keep the robot moving past it.
    pub pulse_watchdog_ms: u16,
}

/// The pulse watchdog's default [ms]: twice the 500 ms at which ARIA's state reflection (and
/// bridge-serial's link) resend the velocity, so no live client of those is halted, and short
/// enough that a new ARIA program whose SYNC0s land in a dead client's moving session (it reads
/// a "moving" SIP for each and gives up after 10) sees the halt within its first two attempts.
pub const PULSE_WATCHDOG_MS: u16 = 1000;

impl ServerConfig {
    /// A P3-DX ("p3dx-sh": mm units) named `name`, serial "EMU" (not "SIM": ARIA would then
    /// expect in-band laser packets), watchdog 2000 ms, SIP cycle 100 ms, sonar cycle 40 ms,
    /// limits as ARIA's defaults until [`ServerConfig::with_robot_limits`].
    pub fn p3dx(name: &str, subclass: &'static str) -> Self {
        let s = sip::ShortStr::new;
        let config = ConfigPac {
            robot_type: s(b"Pioneer"),
            subtype: s(subclass.as_bytes()),
            serial: s(b"EMU"),
            rot_vel_top: 500,
            trans_vel_top: 2200,
            rot_acc_top: 500,
            trans_acc_top: 2000,
            pwm_max: 1000,
            name: s(name.as_bytes()),
            sip_cycle_ms: 100,
            watchdog_ms: 2000,
            rot_vel_max: 300,
            trans_vel_max: 1500,
            rot_accel: 100,
            rot_decel: 100,
            trans_accel: 300,
            trans_decel: 300,
            front_sonar: 1,
            low_battery: 110,
            rev_count: 16570,
            stall_val: 300,
            stall_count: 150,
            front_bumps: 5,
            rear_bumps: 5,
            sonar_cycle: 40,
            // the working PID constants (ARCOS FLASH parameters): reported so that clients that
            // show or tune them see plausible values; the emulated servo does not use them
            rot_kp: 40,
            rot_kv: 20,
            rot_ki: 0,
            trans_kp: 40,
            trans_kv: 20,
            trans_ki: 0,
            autobaud: 0,
            ticks_mm: 128,
            firmware_version: s(b"emu-1"),
            ..ConfigPac::default()
        };
        Self {
            identity: Identity { name: s(name.as_bytes()), class: s(b"Pioneer"), subclass: s(subclass.as_bytes()) },
            config,
            units: Units::for_subclass(subclass).expect("known subclass"),
            watchdog: true,
            pulse_watchdog_ms: PULSE_WATCHDOG_MS,
        }
    }

    /// The robot's real limits (the scenario's): the TOP fields, which nothing exceeds, and the
    /// working maxima, accelerations and decelerations the robot starts with. Velocities in
    /// m/s and rad/s, accelerations in m/s^2 and rad/s^2.
    pub fn with_robot_limits(mut self, u_max: f64, w_max: f64, du_max: f64, dw_max: f64) -> Self {
        let mm = |v: f64| (v * 1000.0).round().clamp(1.0, u16::MAX as f64) as u16;
        let deg = |v: f64| v.to_degrees().round().clamp(1.0, u16::MAX as f64) as u16;
        let c = &mut self.config;
        (c.trans_vel_top, c.trans_vel_max) = (mm(u_max), mm(u_max));
        (c.trans_acc_top, c.trans_accel, c.trans_decel) = (mm(du_max), mm(du_max), mm(du_max));
        (c.rot_vel_top, c.rot_vel_max) = (deg(w_max), deg(w_max));
        (c.rot_acc_top, c.rot_accel, c.rot_decel) = (deg(dw_max), deg(dw_max), deg(dw_max));
        self
    }
}
