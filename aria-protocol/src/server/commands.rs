//! The commands the firmware side obeys once the session is open (section 2.4): motion (VEL,
//! RVEL, ROTATE, VEL2, MOVE, HEAD, DHEAD, DCHEAD, STOP, E_STOP), the profile (SETV, SETRV, SETA,
//! SETRA, never above the robot's TOP), ENABLE, SETO, CONFIG, SONAR, ENCODER, HOSTBAUD and
//! IOREQUEST.

use super::{Server, ServerEvent};
use crate::command::{id, split_vel2, Arg};
use crate::sip;

impl Server {
    pub(super) fn command(&mut self, cmd: u8, arg: Arg) {
        self.commands += 1;
        let v = arg.int();
        match (cmd, v) {
            (id::PULSE, _) | (id::OPEN, _) => {}
            (id::CLOSE, _) => {
                self.close_session();
                self.event(ServerEvent::Closed);
            }
            (id::ENABLE, Some(e)) => {
                self.motors = e != 0;
                if self.motors {
                    self.estop = false;
                }
            }
            (id::SETA, Some(a)) => self.set_accel(0, a as f64 / 1000.0),
            (id::SETRA, Some(a)) => self.set_accel(1, (a as f64).to_radians()),
            (id::SETV, Some(v)) => self.set_vel_max(0, v.max(0) as f64 / 1000.0),
            (id::SETRV, Some(v)) => self.set_vel_max(1, (v.max(0) as f64).to_radians()),
            (id::VEL, Some(v)) => self.motion.set_velocity(v as f64 / 1000.0),
            // ROTATE is RVEL (section 2.4: "same as RVEL in ARIA/AMRISim")
            (id::RVEL, Some(r)) | (id::ROTATE, Some(r)) => self.motion.set_rot_velocity((r as f64).to_radians()),
            (id::VEL2, Some(word)) => {
                // ARCOS recomposes VEL2 into translation and rotation
                let (l, r) = split_vel2(word);
                let div = self.cfg.units.vel2_divisor;
                let (l, r) = (l as f64 * div, r as f64 * div);
                self.motion.set_velocity((l + r) / 2000.0);
                self.motion.set_rot_velocity((r - l) / 2.0 * self.cfg.units.diff_conv);
            }
            (id::MOVE, Some(mm)) => self.motion.move_by(mm as f64 / 1000.0),
            (id::HEAD, Some(deg)) => self.motion.head_to((deg as f64).to_radians() + self.odometry_origin().2),
            (id::DHEAD, Some(deg)) => self.motion.head_to(self.pose.2 + (deg as f64).to_radians()),
            (id::DCHEAD, Some(deg)) => self.motion.adjust_heading((deg as f64).to_radians(), self.pose.2),
            (id::STOP, _) => self.motion.stop(),
            (id::ESTOP, _) | (57, _) => {
                self.motion.stop();
                self.estop = true;
                self.event(ServerEvent::EStop);
            }
            (id::SETO, _) => self.origin = (f64::NAN, f64::NAN, f64::NAN), // taken at the next SIP
            (id::CONFIG, _) => self.send_config(),
            (id::SONAR, Some(s)) => {
                // 1 = all arrays, 0 = none; ARCOS uses bits 1-3 to pick an array
                self.sonar_flags = if s == 0 {
                    0
                } else if s == 1 {
                    sip::FLAG_SONARS
                } else {
                    (s as u16) & 0b1110
                };
            }
            (id::ENCODER, Some(e)) => self.encoders = e.clamp(0, 2) as u8,
            (id::HOSTBAUD, Some(code)) => {
                if let Some(&baud) = [9600u32, 19200, 38400, 57600, 115200].get(code.max(0) as usize) {
                    self.event(ServerEvent::HostBaud(baud));
                }
            }
            (id::IOREQUEST, v) => {
                // 0 stops the stream, 1 asks for one packet, 2 for one every SIP cycle
                let v = v.unwrap_or(1);
                self.io_stream = v >= 2;
                if v >= 1 {
                    self.send_io();
                }
            }
            _ => {
                self.commands -= 1;
                self.ignored += 1;
            }
        }
    }

    /// SETA / SETRA: positive sets the acceleration, negative the deceleration, 0 nothing;
    /// never above the robot's top (CONFIG TRANSACCTOP / ROTACCTOP).
    fn set_accel(&mut self, axis: usize, a: f64) {
        let c = &self.cfg.config;
        let top = if axis == 0 { c.trans_acc_top as f64 / 1000.0 } else { (c.rot_acc_top as f64).to_radians() };
        let mut l = self.motion.limits(axis);
        if a > 0.0 {
            l.accel = a.min(top);
        } else if a < 0.0 {
            l.decel = (-a).min(top);
        }
        self.motion.set_limits(axis, l);
    }

    /// SETV / SETRV: the maximum speed, never above the robot's top (CONFIG TRANSVELTOP /
    /// ROTVELTOP).
    fn set_vel_max(&mut self, axis: usize, v: f64) {
        let c = &self.cfg.config;
        let top = if axis == 0 { c.trans_vel_top as f64 / 1000.0 } else { (c.rot_vel_top as f64).to_radians() };
        let mut l = self.motion.limits(axis);
        l.vel_max = v.min(top);
        self.motion.set_limits(axis, l);
    }
}
