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

use crate::command::{self, decode_arg, id};
use crate::motion::{AxisLimits, AxisMode, Motion};
use crate::packet::{DecodeStats, Decoder, Packet};
use crate::sip;

mod commands;
mod config;
mod report;

pub use config::{ServerConfig, PULSE_WATCHDOG_MS};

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
    /// A moving robot's session sent nothing but PULSE/SYNC0 for the pulse watchdog's time:
    /// the robot halts.
    PulseOnlyHalt {
        /// The pulse watchdog's time [ms].
        after_ms: u16,
    },
    /// Packets are back after a watchdog halt: motion resumes.
    WatchdogResume,
    /// A CLOSE before sync, ignored.
    IgnoredPreSyncClose,
    /// E_STOP received.
    EStop,
    /// HOSTBAUD: the client asks to continue at this baud rate.
    HostBaud(u32),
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
    /// The last packet that was not PULSE/SYNC0 [ns].
    last_command_rx: u64,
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
            last_command_rx: 0,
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
        if p.id() != 0 {
            self.last_command_rx = now;
        }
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
        if !(self.cfg.watchdog && self.mode == Mode::Open && !self.halted) {
            return;
        }
        let wd = self.cfg.config.watchdog_ms as u64 * MS;
        if wd > 0 && now.saturating_sub(self.last_rx) >= wd {
            self.halted = true;
            self.event(ServerEvent::WatchdogHalt);
            return;
        }
        // driven on a velocity setpoint, on nothing but PULSE/SYNC0 since: a dead client's
        // keep-alive, or a new client's handshake in a dead client's session (the same bytes);
        // halt, and the next SYNC0 starts the new session. Position commands (MOVE, HEAD) end
        // by themselves and are left to finish.
        let pw = self.cfg.pulse_watchdog_ms as u64 * MS;
        let velocity = |axis: usize| matches!(self.motion.mode(axis), AxisMode::Velocity(v) if v != 0.0);
        let moving = velocity(0) || velocity(1);
        if pw > 0 && moving && now.saturating_sub(self.last_command_rx) >= pw {
            self.halted = true;
            self.event(ServerEvent::PulseOnlyHalt { after_ms: self.cfg.pulse_watchdog_ms });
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

    /// The next packet to write.
    pub fn poll_transmit(&mut self) -> Option<Packet> {
        self.out.pop_front()
    }

    /// The next event.
    pub fn poll_event(&mut self) -> Option<ServerEvent> {
        self.events.pop_front()
    }
}
