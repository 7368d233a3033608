//! The firmware side of the protocol (ARCOS-like), sans-IO, for the robot-firmware emulator
//! around the plant model: wait mode with sync echoes, the SYNC2 identity, OPEN/CLOSE with or
//! without argument, CONFIG, the velocity and position commands (VEL, RVEL, ROTATE, VEL2, MOVE,
//! HEAD, DHEAD, DCHEAD) through the firmware's profile ([`crate::motion`]), SETV/SETRV and
//! SETA/SETRA with acceleration and deceleration apart, ENABLE, STOP, E_STOP at the top
//! deceleration, SETO, SONAR flags, IOREQUEST 0/1/2, ENCODER, and the real firmware watchdog
//! (halt after WATCHDOG ms without any packet, resume when packets return).
//!
//! The emulator calls [`Server::servo`] with the true pose at the firmware's servo rate and
//! drives the wheels with what it returns, and hands the pose and the sensors to
//! [`Server::sip`] every SIP cycle.

use std::collections::VecDeque;

use crate::command::{self, decode_arg, id, split_vel2, Arg};
use crate::motion::{wrap, AxisLimits, AxisMode, Motion};
use crate::packet::{DecodeStats, Decoder, Packet};
use crate::sip::{self, ConfigPac, Identity, IoPac, Sip, SipTail, FLAG_ESTOP, FLAG_MOTORS};
use crate::units::{rad_to_th, Units};

const MS: u64 = 1_000_000;

/// What the server does in each mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Wait mode: echoing syncs; `next` is the sync step expected.
    Wait {
        /// 0, 1 or 2.
        next: u8,
    },
    /// Synced (identity sent); waiting for OPEN.
    Synced,
    /// Servers open: SIPs stream.
    Open,
}

/// Notable things for the emulator's log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ServerEvent {
    /// OPEN received: SIPs start.
    Opened,
    /// CLOSE received (or the client left): back to wait mode, robot stopped.
    Closed,
    /// No packet for the watchdog time: the robot halts.
    WatchdogHalt,
    /// Packets are back after a watchdog halt: motion resumes.
    WatchdogResume,
    /// A CLOSE before sync, ignored.
    IgnoredPreSyncClose,
    /// E_STOP received.
    EStop,
    /// HOSTBAUD: the client asks to continue at this baud rate.
    HostBaud(u32),
}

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
}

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

/// What the emulator's sensors report in a SIP.
#[derive(Debug, Clone, Copy, Default)]
pub struct Sensors<'a> {
    /// New sonar readings since the last SIP: (disc number, range [mm]). At most 16 go in a
    /// SIP (as AMRISim, to keep it under 200 bytes); the emulator fires no more than that.
    pub sonars: &'a [(u8, u16)],
    /// STALL AND BUMPERS: bit 0 left wheel stalled, bits 1-7 rear bumpers, bit 8 right wheel
    /// stalled, bits 9-15 front bumpers.
    pub stall_bumpers: u16,
}

/// Speeds below the SIP's resolution (1 mm/s per wheel, 0.1 deg/s ROTVEL) count as stopped.
const STOPPED: (f64, f64) = (0.5e-3, 0.05 * core::f64::consts::PI / 180.0);

/// The firmware state machine.
pub struct Server {
    cfg: ServerConfig,
    mode: Mode,
    decoder: Decoder,
    out: VecDeque<Packet>,
    events: VecDeque<ServerEvent>,
    last_rx: u64,
    halted: bool,
    motors: bool,
    estop: bool,
    sonar_flags: u16,
    motion: Motion,
    /// The last servo call [ns] and the true pose then (x, y, psi) and velocities (u, w).
    servo_at: Option<u64>,
    pose: (f64, f64, f64),
    vel: (f64, f64),
    io_stream: bool,
    /// The sensors' stall and bumper bits at the last SIP.
    stall_bumpers: u16,
    encoders: u8,
    origin: (f64, f64, f64),
    wheel_mm: (f64, f64),
    commands: u64,
    ignored: u64,
}

impl Server {
    /// A server in wait mode.
    pub fn new(cfg: ServerConfig) -> Self {
        let c = &cfg.config;
        let mm = |v: u16| v as f64 / 1000.0;
        let deg = |v: u16| (v as f64).to_radians();
        let motion = Motion::new(
            AxisLimits { vel_max: mm(c.trans_vel_max), accel: mm(c.trans_accel), decel: mm(c.trans_decel) },
            AxisLimits { vel_max: deg(c.rot_vel_max), accel: deg(c.rot_accel), decel: deg(c.rot_decel) },
            [mm(c.trans_acc_top), deg(c.rot_acc_top)],
        );
        Self {
            cfg,
            mode: Mode::Wait { next: 0 },
            decoder: Decoder::with_max_count(crate::packet::MAX_SEND_COUNT),
            out: VecDeque::with_capacity(64),
            events: VecDeque::with_capacity(32),
            last_rx: 0,
            halted: false,
            motors: false,
            estop: false,
            sonar_flags: 0,
            motion,
            servo_at: None,
            pose: (0.0, 0.0, 0.0),
            vel: (0.0, 0.0),
            io_stream: false,
            stall_bumpers: 0,
            encoders: 0,
            origin: (0.0, 0.0, 0.0),
            wheel_mm: (0.0, 0.0),
            commands: 0,
            ignored: 0,
        }
    }

    /// The mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }
    /// Whether SIPs should stream.
    pub fn is_open(&self) -> bool {
        self.mode == Mode::Open
    }
    /// Decoder counters.
    pub fn decode_stats(&self) -> DecodeStats {
        self.decoder.stats()
    }
    /// Commands handled and commands ignored (unknown or not applicable).
    pub fn command_counts(&self) -> (u64, u64) {
        (self.commands, self.ignored)
    }
    /// The translational (0) or rotational (1) limits in force (SETV/SETA/SETRV/SETRA).
    pub fn limits(&self, axis: usize) -> AxisLimits {
        self.motion.limits(axis)
    }
    /// The firmware's motion state (modes, profile).
    pub fn motion(&self) -> &Motion {
        &self.motion
    }
    /// Whether the robot may drive: open, motors on, no watchdog halt.
    fn drive(&self) -> bool {
        self.mode == Mode::Open && self.motors && !self.halted
    }
    /// Whether sonar disc `disc` fires: its array (discs 0-7 front: FLAGS bit 1; 8-15 rear:
    /// bit 2) is enabled.
    pub fn sonar_enabled(&self, disc: u8) -> bool {
        self.mode == Mode::Open && self.sonar_flags & (1 << (1 + (disc / 8).min(3))) != 0
    }
    /// Whether the watchdog has halted the robot.
    pub fn halted(&self) -> bool {
        self.halted
    }
    /// Whether the motors are enabled.
    pub fn motors_enabled(&self) -> bool {
        self.motors
    }

    fn send(&mut self, p: Packet) {
        crate::push_bounded(&mut self.out, p);
    }

    fn event(&mut self, e: ServerEvent) {
        crate::push_bounded(&mut self.events, e);
    }

    /// The client went away (TCP closed): back to wait mode, robot stopped.
    pub fn handle_client_gone(&mut self) {
        if self.mode == Mode::Open {
            self.event(ServerEvent::Closed);
        }
        self.close_session();
        self.decoder.reset();
    }

    fn close_session(&mut self) {
        self.mode = Mode::Wait { next: 0 };
        self.motion.stop();
        self.motors = false;
        self.encoders = 0;
        self.io_stream = false;
    }

    /// Bytes from the client.
    pub fn handle_input(&mut self, now: u64, bytes: &[u8]) {
        let mut decoder = std::mem::take(&mut self.decoder);
        decoder.feed_at(now, bytes, |p| self.on_packet(now, p));
        self.decoder = decoder;
    }

    fn on_packet(&mut self, now: u64, p: &Packet) {
        self.last_rx = now;
        if self.halted {
            self.halted = false;
            if self.mode == Mode::Open && p.id() == 0 {
                // After a watchdog halt a bare SYNC0 (the same ID as PULSE) is taken as a new
                // client's handshake, not as the dead one's session coming back: the old session
                // ends with the robot stopped, and the new client syncs at its first attempt.
                // The spec only says motion resumes when communication is restored; a client
                // that resumes with a command (VEL, ...) still resumes its session. This is the
                // safe choice where the documents are silent: a silent client's velocity is
                // never brought back by somebody else's sync.
                self.close_session();
                self.event(ServerEvent::Closed);
            } else {
                self.event(ServerEvent::WatchdogResume);
            }
        }
        let arg = decode_arg(p.payload());
        match self.mode {
            Mode::Wait { next } => match p.id() {
                0 => {
                    self.send(command::bare(0));
                    self.mode = Mode::Wait { next: 1 };
                }
                1 if next == 1 => {
                    self.send(command::bare(1));
                    self.mode = Mode::Wait { next: 2 };
                }
                2 if next == 2 => {
                    if let Ok(pk) = self.cfg.identity.encode() {
                        self.send(pk);
                    }
                    self.mode = Mode::Synced;
                }
                2 => {
                    // a CLOSE before sync (Soar sends one): ignore it
                    self.event(ServerEvent::IgnoredPreSyncClose);
                    self.mode = Mode::Wait { next: 0 };
                }
                // out of sequence: restart at SYNC0 (what the spec says ARCOS does)
                _ => self.mode = Mode::Wait { next: 0 },
            },
            Mode::Synced => match p.id() {
                id::OPEN => {
                    self.mode = Mode::Open;
                    // ARCOS starts the sonar with the servers (Player turns it off with SONAR 0)
                    self.sonar_flags = sip::FLAG_SONARS;
                    self.event(ServerEvent::Opened);
                }
                0 => {
                    // the client restarts the handshake
                    self.send(command::bare(0));
                    self.mode = Mode::Wait { next: 1 };
                }
                id::CONFIG => self.send_config(),
                _ => self.ignored += 1,
            },
            Mode::Open => self.command(p.id(), arg),
        }
    }

    fn send_config(&mut self) {
        if let Ok(p) = self.cfg.config.encode() {
            self.send(p);
        }
    }

    fn command(&mut self, cmd: u8, arg: Arg) {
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

    /// IOpac: DIGIN, FRONTBUMPS, REARBUMPS, IRS (section 2.9), one digital output.
    fn send_io(&mut self) {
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

    /// The odometry frame's origin in the true frame (x, y, psi): the pose at the last SETO.
    fn odometry_origin(&self) -> (f64, f64, f64) {
        if self.origin.0.is_nan() {
            self.pose
        } else {
            self.origin
        }
    }

    /// Checks the watchdog at `now`.
    pub fn handle_timeout(&mut self, now: u64) {
        let wd = self.cfg.config.watchdog_ms as u64 * MS;
        if self.cfg.watchdog
            && self.mode == Mode::Open
            && !self.halted
            && wd > 0
            && now.saturating_sub(self.last_rx) >= wd
        {
            self.halted = true;
            self.event(ServerEvent::WatchdogHalt);
        }
    }

    /// The firmware's servo cycle at `now` [ns], with the true pose (x [m], y [m], psi [rad])
    /// and velocities (u [m/s], w [rad/s]) of the axle centre: advances the position servos
    /// and the profile, and returns the velocities the wheels follow from now on (zero unless
    /// the session is open, the motors enabled and no watchdog halt; E_STOP at the top
    /// deceleration). Call it at a steady rate (the emulator: every 5 ms) and after input.
    pub fn servo(&mut self, now: u64, pose: (f64, f64, f64), vel: (f64, f64)) -> (f64, f64) {
        let dt = self.servo_at.map_or(0.0, |t| now.saturating_sub(t) as f64 * 1e-9);
        self.servo_at = Some(now);
        self.pose = pose;
        self.vel = vel;
        let (drive, estop) = (self.drive(), self.estop);
        self.motion.step(dt, pose.2, vel.0, drive, estop)
    }

    /// The emulator's wheels stalled against a wall: the profile restarts from rest.
    pub fn wheels_stalled(&mut self) {
        self.motion.stalled();
    }

    /// What the wheels follow: the profiled velocities (u [m/s], w [rad/s]) of the last servo
    /// cycle.
    pub fn wheel_setpoint(&self) -> (f64, f64) {
        self.motion.profiled()
    }

    /// What the firmware aims for now, before the profile: (u [m/s], w [rad/s]), zero unless
    /// the session is open, the motors enabled, no e-stop and no watchdog halt; velocities
    /// clamped to SETV/SETRV, position commands as their servo's velocity. This changes the
    /// moment a command arrives; the wheels follow it along the profile.
    pub fn commanded(&self) -> (f64, f64) {
        let (drive, estop) = (self.drive(), self.estop);
        let dt = 0.005;
        (self.motion.target(0, self.pose.2, drive, estop, dt), self.motion.target(1, self.pose.2, drive, estop, dt))
    }

    /// Queues the SIP for true pose (x [m], y [m], psi [rad]) and velocities (u [m/s], w
    /// [rad/s]) of the axle centre, without sensors.
    pub fn sip(&mut self, pose: (f64, f64, f64), vel: (f64, f64)) {
        self.sip_with(pose, vel, &Sensors::default());
    }

    /// Queues the SIP for the true pose and velocities, with the sonar readings and the stall
    /// and bumper bits, then IOpac when streaming and ENCODERpac when requested. Odometry is
    /// reported relative to the last SETO, as wrapping 16-bit counters; CONTROL is the heading
    /// setpoint (the current heading when none is held). The SIP says "moving" while the
    /// profile or the wheels are moving at the SIP's resolution or more.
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
        let moving = pu != 0.0 || pw != 0.0 || vel.0.abs() >= STOPPED.0 || vel.1.abs() >= STOPPED.1;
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

    /// The next packet to write.
    pub fn poll_transmit(&mut self) -> Option<Packet> {
        self.out.pop_front()
    }

    /// The next event.
    pub fn poll_event(&mut self) -> Option<ServerEvent> {
        self.events.pop_front()
    }
}
