//! The firmware side of the protocol (ARCOS-like), sans-IO, for the robot-firmware emulator
//! around the plant model: wait mode with sync echoes, the SYNC2 identity, OPEN/CLOSE with or
//! without argument, CONFIG, the motion commands and limits, ENABLE, E_STOP, SETO, SONAR flags,
//! IOREQUEST, ENCODER, and the real firmware watchdog (halt after WATCHDOG ms without any packet,
//! resume when packets return). The emulator asks [`Server::wheel_setpoint`] what the wheels
//! should do and hands the true pose to [`Server::sip`] every SIP cycle.

use std::collections::VecDeque;

use crate::command::{self, decode_arg, id, split_vel2, Arg};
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
    /// expect in-band laser packets), watchdog 2000 ms, SIP cycle 100 ms, limits as ARIA's.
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
}

/// Motion limits set by the client (SETV/SETA/SETRV/SETRA), SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServerLimits {
    /// |u| [m/s].
    pub u_max: f64,
    /// Acceleration [m/s^2].
    pub du_max: f64,
    /// |w| [rad/s].
    pub w_max: f64,
    /// Angular acceleration [rad/s^2].
    pub dw_max: f64,
}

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
    /// VEL [mm/s], RVEL [deg/s].
    setpoint: (f64, f64),
    limits: ServerLimits,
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
        let limits = ServerLimits {
            u_max: c.trans_vel_max as f64 / 1000.0,
            du_max: c.trans_accel as f64 / 1000.0,
            w_max: (c.rot_vel_max as f64).to_radians(),
            dw_max: (c.rot_accel as f64).to_radians(),
        };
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
            setpoint: (0.0, 0.0),
            limits,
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
    /// Limits set by the client.
    pub fn limits(&self) -> ServerLimits {
        self.limits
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
        self.setpoint = (0.0, 0.0);
        self.motors = false;
        self.encoders = 0;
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
            (id::SETA, Some(a)) if a != 0 => {
                self.limits.du_max = (a.unsigned_abs() as f64 / 1000.0).min(self.top_accel())
            }
            (id::SETV, Some(s)) => {
                self.limits.u_max = (s.max(0) as f64 / 1000.0).min(self.cfg.config.trans_vel_top as f64 / 1000.0)
            }
            (id::SETRA, Some(a)) if a != 0 => {
                self.limits.dw_max =
                    (a.unsigned_abs() as f64).to_radians().min((self.cfg.config.rot_acc_top as f64).to_radians())
            }
            (id::SETRV, Some(s)) => {
                self.limits.w_max =
                    (s.max(0) as f64).to_radians().min((self.cfg.config.rot_vel_top as f64).to_radians())
            }
            (id::VEL, Some(vel)) => self.setpoint.0 = vel as f64,
            (id::RVEL, Some(r)) | (id::ROTATE, Some(r)) => self.setpoint.1 = r as f64,
            (id::VEL2, Some(word)) => {
                // ARCOS recomposes VEL2 into translation and rotation
                let (l, r) = split_vel2(word);
                let div = self.cfg.units.vel2_divisor;
                let (l, r) = (l as f64 * div, r as f64 * div);
                self.setpoint = ((l + r) / 2.0, ((r - l) / 2.0 * self.cfg.units.diff_conv).to_degrees());
            }
            (id::STOP, _) => self.setpoint = (0.0, 0.0),
            (id::ESTOP, _) | (57, _) => {
                self.setpoint = (0.0, 0.0);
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
            (id::IOREQUEST, _) => {
                let io = IoPac {
                    n_dig_in: 4,
                    dig_in: [0xFF, 0, 0, 0, 0, 0, 0, 0],
                    n_dig_out: 1,
                    dig_out: [0xFF; 8],
                    n_analog: 0,
                    ..Default::default()
                };
                if let Ok(p) = io.encode() {
                    self.send(p);
                }
            }
            _ => {
                self.commands -= 1;
                self.ignored += 1;
            }
        }
    }

    fn top_accel(&self) -> f64 {
        self.cfg.config.trans_acc_top as f64 / 1000.0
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

    /// What the wheels' velocity loops should follow now: (u [m/s], w [rad/s]); zero unless
    /// the session is open, the motors enabled, no e-stop and no watchdog halt. Clamped to the
    /// client's SETV/SETRV.
    pub fn wheel_setpoint(&self) -> (f64, f64) {
        if self.mode != Mode::Open || !self.motors || self.estop || self.halted {
            return (0.0, 0.0);
        }
        let u = (self.setpoint.0 / 1000.0).clamp(-self.limits.u_max, self.limits.u_max);
        let w = self.setpoint.1.to_radians().clamp(-self.limits.w_max, self.limits.w_max);
        (u, w)
    }

    /// Queues the SIP for true pose (x [m], y [m], psi [rad]) and velocities (u [m/s], w
    /// [rad/s]) of the axle centre, plus ENCODERpac when requested. Odometry is reported
    /// relative to the last SETO, as wrapping 16-bit counters.
    pub fn sip(&mut self, pose: (f64, f64, f64), vel: (f64, f64)) {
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
        let moving = vel.0.abs() > 1e-4 || vel.1.abs() > 1e-4;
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
