//! The client side of the link as a sans-IO state machine (section 2.3, 2.5, section 5):
//! bytes and `now` in, packets to send, events and the next deadline out. The transport
//! (serial port, TCP socket, pseudo-terminal) lives elsewhere and does not matter here.
//!
//! ```text
//! Syncing(0) --echo--> Syncing(1) --echo--> Syncing(2) --identity--> OPEN, CONFIG
//!   ^  | SIP during sync: CLOSE, drain, restart          AwaitConfig --CONFIG or 1 s--> Connected
//!   |  | no answer: retry the step; too many: Backoff      Connected: ENABLE 1, SETA/SETRA/SETV/SETRV,
//!   +--+-- Backoff (exponential) <-- link lost (silence) -- PULSE when idle, setpoint refresh
//! ```
//!
//! Times are monotonic nanoseconds supplied by the caller.

use std::collections::VecDeque;

use crate::command::{self, id};
use crate::packet::{DecodeStats, Decoder, Packet};
use crate::sip::{ConfigPac, Identity, IoPac, Sip, CONFIG_PAC, IO_PAC, SIP_MOVING, SIP_STOPPED};
use crate::units::Units;

const MS: u64 = 1_000_000;

mod types;

pub use types::{hostbaud_code, LinkConfig, LinkEvent, LinkState, LinkStats, MotionLimits};

/// The link.
pub struct Link {
    cfg: LinkConfig,
    state: LinkState,
    decoder: Decoder,
    out: VecDeque<Packet>,
    events: VecDeque<LinkEvent>,
    identity: Option<Identity>,
    units: Units,
    units_known: bool,
    config: Option<ConfigPac>,
    last_rx: u64,
    last_tx: u64,
    last_setpoint_tx: u64,
    /// (VEL mm/s, RVEL deg/s).
    setpoint: (i32, i32),
    keepalive: bool,
    backoff_ns: u64,
    stats: LinkStats,
    /// The rate to announce with `SetBaud` once HOSTBAUD has been handed to the driver.
    pending_baud: Option<u32>,
}

impl Link {
    /// A link that starts syncing at `start`.
    pub fn new(cfg: LinkConfig) -> Self {
        Self {
            cfg,
            state: LinkState::Idle,
            decoder: Decoder::new(),
            out: VecDeque::with_capacity(64),
            events: VecDeque::with_capacity(32),
            identity: None,
            units: cfg.fallback_units,
            units_known: false,
            config: None,
            last_rx: 0,
            last_tx: 0,
            last_setpoint_tx: 0,
            setpoint: (0, 0),
            keepalive: true,
            backoff_ns: cfg.backoff_initial_ns,
            stats: LinkStats::default(),
            pending_baud: None,
        }
    }

    /// The state.
    pub fn state(&self) -> LinkState {
        self.state
    }
    /// Decoder counters (packets, bad checksums, bad lengths, garbage).
    pub fn decode_stats(&self) -> DecodeStats {
        self.decoder.stats()
    }
    /// Link counters.
    pub fn stats(&self) -> LinkStats {
        self.stats
    }
    /// The units in use.
    pub fn units(&self) -> Units {
        self.units
    }
    /// The robot's CONFIG, if it sent one.
    pub fn config(&self) -> Option<ConfigPac> {
        self.config
    }

    fn send(&mut self, p: Packet, now: u64) {
        crate::push_bounded(&mut self.out, p);
        self.last_tx = now;
    }

    fn event(&mut self, e: LinkEvent) {
        crate::push_bounded(&mut self.events, e);
    }

    /// Starts (or restarts) the connection: asks the driver to open the transport and syncs.
    pub fn start(&mut self, now: u64) {
        self.decoder.reset();
        self.event(LinkEvent::Reopen);
        self.begin_sync(now);
    }

    fn begin_sync(&mut self, now: u64) {
        self.identity = None;
        self.config = None;
        self.state = LinkState::Syncing { step: 0, tries: 1, deadline: now + self.cfg.step_timeout_ns };
        self.send(command::bare(command::SYNC0), now);
    }

    fn back_off(&mut self, now: u64) {
        self.state = LinkState::Backoff { until: now + self.backoff_ns };
        self.backoff_ns = (self.backoff_ns * 2).min(self.cfg.backoff_max_ns);
        self.out.clear();
    }

    /// The transport reported EOF or an error: the link is lost now.
    pub fn handle_transport_lost(&mut self, now: u64) {
        if matches!(self.state, LinkState::Idle | LinkState::Backoff { .. }) {
            return;
        }
        if self.state == LinkState::Connected {
            self.stats.losses += 1;
            self.event(LinkEvent::Lost { silent_ns: now.saturating_sub(self.last_rx), closed: true });
        }
        self.back_off(now);
    }

    /// Bytes arrived from the robot.
    pub fn handle_input(&mut self, now: u64, bytes: &[u8]) {
        let mut decoder = std::mem::take(&mut self.decoder);
        decoder.feed_at(now, bytes, |p| self.on_packet(now, p));
        self.decoder = decoder;
    }

    fn on_packet(&mut self, now: u64, p: &Packet) {
        self.last_rx = now;
        let is_sip = p.id() == SIP_STOPPED || p.id() == SIP_MOVING;
        match self.state {
            LinkState::Syncing { step, .. } => {
                if is_sip {
                    // still open from a previous session: close it and start over
                    self.event(LinkEvent::WasOpen);
                    self.send(command::int(id::CLOSE, 1), now);
                    self.state = LinkState::Draining { until: now + 200 * MS };
                } else if p.id() == step && step < 2 {
                    let next = step + 1;
                    self.state = LinkState::Syncing { step: next, tries: 1, deadline: now + self.cfg.step_timeout_ns };
                    self.send(command::bare(next), now);
                } else if p.id() == 2 && step == 2 {
                    if let Ok(identity) = Identity::decode(p) {
                        self.identity = Some(identity);
                        match Units::for_subclass(identity.subclass.as_str()) {
                            Some(u) => (self.units, self.units_known) = (u, true),
                            None => (self.units, self.units_known) = (self.cfg.fallback_units, false),
                        }
                        self.send(command::bare(id::OPEN), now);
                        self.send(command::bare(id::CONFIG), now);
                        self.state = LinkState::AwaitConfig { deadline: now + self.cfg.config_wait_ns };
                    }
                }
            }
            LinkState::AwaitConfig { .. } => {
                if p.id() == CONFIG_PAC {
                    self.config = ConfigPac::decode(p).ok();
                    let autobaud = self.config.is_some_and(|c| c.autobaud == 2);
                    let target = self.cfg.switch_to_baud;
                    match (self.cfg.serial_baud, hostbaud_code(target)) {
                        (Some(from), Some(code)) if autobaud && from < target => {
                            self.send(command::int(id::HOSTBAUD, code), now);
                            self.pending_baud = Some(target);
                            self.send(command::bare(id::PULSE), now);
                            self.state = LinkState::SwitchingBaud { from, deadline: now + 900 * MS };
                        }
                        _ => self.connected(now),
                    }
                }
            }
            LinkState::SwitchingBaud { .. } => {
                // anything at the new rate: the switch worked
                self.cfg.serial_baud = Some(self.cfg.switch_to_baud);
                self.connected(now);
            }
            LinkState::Connected => {
                if is_sip {
                    match Sip::decode(p) {
                        Ok(s) => self.event(LinkEvent::Sip(s)),
                        Err(_) => self.stats.bad_sips += 1,
                    }
                } else if p.id() == CONFIG_PAC {
                    self.config = ConfigPac::decode(p).ok();
                } else if p.id() == IO_PAC {
                    if let Ok(io) = IoPac::decode(p) {
                        self.event(LinkEvent::Io(io));
                    }
                }
            }
            LinkState::Idle | LinkState::Draining { .. } | LinkState::Backoff { .. } => {}
        }
    }

    fn connected(&mut self, now: u64) {
        self.state = LinkState::Connected;
        // the silence that counts toward a loss starts with the connection
        self.last_rx = self.last_rx.max(now);
        self.stats.connects += 1;
        self.backoff_ns = self.cfg.backoff_initial_ns;
        let l = self.cfg.limits;
        self.send(command::int(id::ENABLE, 1), now);
        self.send(command::int(id::SETA, l.trans_accel as i32), now);
        self.send(command::int(id::SETA, -(l.trans_decel as i32)), now);
        self.send(command::int(id::SETRA, l.rot_accel as i32), now);
        self.send(command::int(id::SETRA, -(l.rot_decel as i32)), now);
        self.send(command::int(id::SETV, l.trans_vel_max as i32), now);
        self.send(command::int(id::SETRV, l.rot_vel_max as i32), now);
        self.send_setpoint(now);
        self.event(LinkEvent::Connected {
            identity: self.identity.unwrap_or_default(),
            units: self.units,
            units_known: self.units_known,
            config: self.config,
        });
    }

    fn send_setpoint(&mut self, now: u64) {
        let (v, w) = self.setpoint;
        if self.cfg.use_vel2 {
            // wheel speeds from (v, w): R - L = 2 w / DiffConv (section 2.7), in VEL2 units
            let half = (w as f64).to_radians() / self.units.diff_conv;
            let div = self.units.vel2_divisor;
            let l = ((v as f64 - half) / div).round() as i32;
            let r = ((v as f64 + half) / div).round() as i32;
            self.send(command::vel2(l, r), now);
        } else {
            self.send(command::int(id::VEL, v), now);
            self.send(command::int(id::RVEL, w), now);
        }
        self.last_setpoint_tx = now;
    }

    /// The motion setpoint: VEL [mm/s] and RVEL [deg/s], clamped to the configured limits and
    /// sent at once when connected (and re-sent every `setpoint_refresh_ns`).
    pub fn set_velocity(&mut self, now: u64, vel_mm_s: i32, rvel_deg_s: i32) {
        let l = self.cfg.limits;
        self.setpoint = (
            vel_mm_s.clamp(-(l.trans_vel_max as i32), l.trans_vel_max as i32),
            rvel_deg_s.clamp(-(l.rot_vel_max as i32), l.rot_vel_max as i32),
        );
        if self.state == LinkState::Connected {
            self.send_setpoint(now);
        }
    }

    /// Any other command (HEAD, MOVE, SETA, IOREQUEST, ...), sent at once when connected;
    /// false (and nothing sent) otherwise. A later velocity setpoint, or its refresh, cancels a
    /// position command in the firmware: a client steering by HEAD or MOVE sets
    /// `setpoint_refresh_ns` out of the way, as ARIA reflects the heading instead.
    pub fn command(&mut self, now: u64, p: Packet) -> bool {
        if self.state != LinkState::Connected {
            return false;
        }
        self.send(p, now);
        true
    }

    /// The current setpoint (VEL mm/s, RVEL deg/s).
    pub fn setpoint(&self) -> (i32, i32) {
        self.setpoint
    }

    /// Keep-alive on or off. Off: no PULSE and no setpoint refresh, so the firmware's own
    /// watchdog halts the robot if nothing else is sent (the bridge turns it off when its
    /// commands are stale, after sending a zero setpoint).
    pub fn set_keepalive(&mut self, on: bool) {
        self.keepalive = on;
    }

    /// Clean close: zero velocity, motors off, CLOSE. The driver sends what `poll_transmit` gives.
    pub fn close(&mut self, now: u64) {
        if self.state == LinkState::Connected {
            self.setpoint = (0, 0);
            self.send_setpoint(now);
            self.send(command::int(id::ENABLE, 0), now);
        }
        if !matches!(self.state, LinkState::Idle | LinkState::Backoff { .. }) {
            self.send(command::int(id::CLOSE, 1), now);
        }
        self.state = LinkState::Idle;
    }

    /// Timers: call at (or after) `poll_timeout`.
    pub fn handle_timeout(&mut self, now: u64) {
        match self.state {
            LinkState::Syncing { step, tries, deadline } if now >= deadline => {
                if tries >= self.cfg.sync_tries {
                    self.stats.sync_failures += 1;
                    self.event(LinkEvent::SyncFailed { step });
                    self.back_off(now);
                } else {
                    self.state =
                        LinkState::Syncing { step, tries: tries + 1, deadline: now + self.cfg.step_timeout_ns };
                    self.send(command::bare(step), now);
                }
            }
            LinkState::Draining { until } if now >= until => {
                self.decoder.reset();
                self.begin_sync(now);
            }
            LinkState::AwaitConfig { deadline } if now >= deadline => self.connected(now),
            LinkState::SwitchingBaud { from, deadline } if now >= deadline => {
                // silence at the new rate: revert, as ARIA does, and carry on
                self.event(LinkEvent::SetBaud { baud: from });
                self.connected(now);
            }
            LinkState::Backoff { until } if now >= until => self.start(now),
            LinkState::Connected => {
                let silent = now.saturating_sub(self.last_rx);
                if silent >= self.cfg.link_lost_ns {
                    self.stats.losses += 1;
                    self.event(LinkEvent::Lost { silent_ns: silent, closed: false });
                    self.back_off(now);
                    return;
                }
                if self.keepalive {
                    if now.saturating_sub(self.last_setpoint_tx) >= self.cfg.setpoint_refresh_ns {
                        self.send_setpoint(now);
                    }
                    if now.saturating_sub(self.last_tx) >= self.cfg.keepalive_ns {
                        self.send(command::bare(id::PULSE), now);
                    }
                }
            }
            _ => {}
        }
    }

    /// When `handle_timeout` should next be called.
    pub fn poll_timeout(&self) -> Option<u64> {
        match self.state {
            LinkState::Idle => None,
            LinkState::Syncing { deadline, .. }
            | LinkState::AwaitConfig { deadline }
            | LinkState::SwitchingBaud { deadline, .. } => Some(deadline),
            LinkState::Draining { until } | LinkState::Backoff { until } => Some(until),
            LinkState::Connected => {
                let lost = self.last_rx + self.cfg.link_lost_ns;
                if self.keepalive {
                    let refresh = self.last_setpoint_tx + self.cfg.setpoint_refresh_ns;
                    let pulse = self.last_tx + self.cfg.keepalive_ns;
                    Some(lost.min(refresh).min(pulse))
                } else {
                    Some(lost)
                }
            }
        }
    }

    /// The next packet to write.
    pub fn poll_transmit(&mut self) -> Option<Packet> {
        let p = self.out.pop_front()?;
        self.stats.sent += 1;
        if p.id() == id::HOSTBAUD {
            // the switch happens after HOSTBAUD has left at the old rate
            if let Some(baud) = self.pending_baud.take() {
                self.event(LinkEvent::SetBaud { baud });
            }
        }
        Some(p)
    }

    /// The next event.
    pub fn poll_event(&mut self) -> Option<LinkEvent> {
        self.events.pop_front()
    }
}
