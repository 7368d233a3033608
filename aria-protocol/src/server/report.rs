//! What the firmware side reports: the SIP every cycle (odometry as wrapping counters relative
//! to the last SETO, the sonar readings, the stall and bumper bits), IOpac and ENCODERpac.

use super::{Mode, Sensors, Server, STOPPED};
use crate::motion::{wrap, AxisMode};
use crate::sip::{self, IoPac, Sip, SipTail, FLAG_ESTOP, FLAG_MOTORS};
use crate::units::rad_to_th;

impl Server {
    /// Queues the SIP for true pose (x [m], y [m], psi [rad]) and velocities (u [m/s], w
    /// [rad/s]) of the axle centre, without sensors.
    pub fn sip(&mut self, pose: (f64, f64, f64), vel: (f64, f64)) {
        self.sip_with(pose, vel, &Sensors::default());
    }

    /// Queues the SIP for the true pose and velocities, with the sonar readings and the stall
    /// and bumper bits, then IOpac when streaming and ENCODERpac when requested. Odometry is
    /// reported relative to the last SETO, as wrapping 16-bit counters; CONTROL is the heading
    /// setpoint (the current heading when none is held). The SIP says "moving" (0x33) while the
    /// firmware drives and the profile or the wheels are moving at the SIP's resolution or more;
    /// a robot the watchdog halted says "stopped" (0x32): its servers no longer drive it, and
    /// the velocities show it slowing to rest. That is also what a new ARIA program needs to
    /// end the dead client's session: `asyncConnectHandler` closes a session and drains the link
    /// on a "stopped" SIP only; a "moving" one met in place of its sync echo leaves it reading
    /// every reply one packet late (`tests/tests/aria_reconnect.rs`).
    pub fn sip_with(&mut self, pose: (f64, f64, f64), vel: (f64, f64), sensors: &Sensors) {
        if self.mode != Mode::Open {
            return;
        }
        if self.origin.0.is_nan() {
            self.origin = pose;
        }
        let (ox, oy, oth) = self.origin;
        let (dx, dy) = (pose.0 - ox, pose.1 - oy);
        let (s, c) = (-oth).sin_cos();
        let (x, y, th) = (c * dx - s * dy, s * dx + c * dy, pose.2 - oth);
        let u = &self.cfg.units;
        let counter = |m: f64| ((m * 1000.0 / u.dist_conv).round() as i64) as u16;
        let v_mm = vel.0 * 1000.0;
        let half = vel.1 / u.diff_conv; // (R - L)/2 in mm/s
        let (pu, pw) = self.motion.profiled();
        let moving = !self.halted && (pu != 0.0 || pw != 0.0 || vel.0.abs() >= STOPPED.0 || vel.1.abs() >= STOPPED.1);
        let control = match self.motion.mode(1) {
            AxisMode::Position(h) => wrap(h - oth),
            AxisMode::Velocity(_) => th,
        };
        self.stall_bumpers = sensors.stall_bumpers;
        let mut sonars = [(0u8, 0u16); 32];
        let n = sensors.sonars.len().min(16);
        sonars[..n].copy_from_slice(&sensors.sonars[..n]);
        let mut flags = self.sonar_flags;
        if self.motors {
            flags |= FLAG_MOTORS;
        }
        if self.estop {
            flags |= FLAG_ESTOP;
        }
        let sip = Sip {
            moving,
            x: counter(x),
            y: counter(y),
            th: rad_to_th(th),
            control: rad_to_th(control),
            stall_bumpers: sensors.stall_bumpers,
            sonar_count: n as u8,
            sonars,
            l_vel: ((v_mm - half) / u.vel_conv).round() as i16,
            r_vel: ((v_mm + half) / u.vel_conv).round() as i16,
            battery: 130,
            flags,
            io: Some([0, 0, 0, 0xFF, 0xFF]),
            tail: Some(SipTail {
                battery_x10: 130,
                charge_state: 0,
                rot_vel_x10: (vel.1.to_degrees() * 10.0).round() as i16,
                fault_flags: 0,
                lat_vel: 0,
                temperature: -127,
                state_of_charge: 90,
            }),
            ..Default::default()
        };
        if let Ok(p) = sip.encode() {
            self.send(p);
        }
        if self.io_stream {
            self.send_io();
        }
        let cycle_s = self.cfg.config.sip_cycle_ms as f64 / 1000.0;
        self.wheel_mm.0 += (v_mm - half) * cycle_s;
        self.wheel_mm.1 += (v_mm + half) * cycle_s;
        if self.encoders > 0 {
            let ticks = |mm: f64| (mm * self.cfg.config.ticks_mm as f64) as i32;
            self.send(sip::encode_encoders(ticks(self.wheel_mm.0), ticks(self.wheel_mm.1)));
            if self.encoders == 1 {
                self.encoders = 0;
            }
        }
    }

    /// IOpac: DIGIN, FRONTBUMPS, REARBUMPS, IRS (section 2.9), one digital output.
    pub(super) fn send_io(&mut self) {
        let sb = self.stall_bumpers;
        let (front, rear) = (((sb >> 9) & 0x7F) as u8, ((sb >> 1) & 0x7F) as u8);
        let io = IoPac {
            n_dig_in: 4,
            dig_in: [0xFF, front, rear, 0, 0, 0, 0, 0],
            n_dig_out: 1,
            dig_out: [0xFF; 8],
            n_analog: 0,
            ..Default::default()
        };
        if let Ok(p) = io.encode() {
            self.send(p);
        }
    }
}
