//! The bridge's core: the ARIA client link (`aria_protocol::link`) with the robot's odometry,
//! the command guard between the controller and the wheels, and the robot states and
//! diagnostics the bus gets.
//!
//! Sans-IO: the shell (`src/bin/bridge-serial`) reads and writes the transport, publishes and
//! logs; it hands the bytes and the time in ([`BridgeNode::handle_input`],
//! [`BridgeNode::handle_command`], [`BridgeNode::handle_timeout`]) and takes what comes out
//! ([`BridgeNode::poll_output`], [`BridgeNode::poll_transmit`]). Each SIP becomes a
//! [`RobotState`]: the axle-centre pose in metres and radians from the unwrapped odometry
//! counters (units from the robot's subclass), u and w from the wheel speeds or ROTVEL. Each
//! connection is a new odometry epoch; the session starts with the bridge.
//!
//! Each SIP's sonar readings and bumpers become the period's [`Ranges`] (the ring's layout from
//! the scenario), and feed the collision guard (`shared_types::collision_guard`), which every
//! command passes before the limits and the ramp; at each SIP the command in force is guarded
//! again on the new ranges, so a robot whose controller went quiet still stops for a wall.

use aria_protocol::link::{Link, LinkConfig, LinkEvent, LinkState};
use aria_protocol::packet::Packet;
use aria_protocol::units::{Odometry, Units};
use shared_types::messages::{DIAG_BUMPED, DIAG_ESTOP, DIAG_MOTORS_ENABLED, DIAG_STALLED, DIAG_WATCHDOG_STOP};
use shared_types::{Diagnostics, RangeReading, Ranges, RobotState, VelocityCommand};

use shared_types::collision_guard::CollisionGuard;
use shared_types::command_check::{CommandRules, Judgement};
use shared_types::messages::DIAG_COMMAND_FAULT;

use crate::watchdog::{CommandGuard, Limits, Verdict};

/// What became of a command from the controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Taken {
    /// The guard's verdict (a setpoint sent, or stale).
    Guard(Verdict),
    /// Beyond the plausibility bound: a fault, the robot brought to rest along its limits
    /// (`sent` is the ramped setpoint) until a plausible command comes.
    Implausible {
        /// What it asked for.
        u: f64,
        /// What it asked for.
        w: f64,
    },
    /// Dropped: stamped before the state it answers or ahead of the clock by over a period.
    Misstamped {
        /// Its stamp [ns].
        stamp_ns: u64,
    },
}

/// What the shell must do or say, in order.
// Outputs pass one at a time; boxing the large variant would allocate per connect.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Output {
    /// Publish this state (a SIP arrived).
    State(RobotState),
    /// The link's own events, as `aria_protocol::link` says them (reopen the transport, drop it
    /// on `Lost` and `SyncFailed`, switch the baud rate, log the rest); never `Sip` or `Io`.
    Link(LinkEvent),
    /// The command timeout fired: the robot is being stopped.
    CommandTimeout {
        /// Time since the last command [ns].
        silent_ns: u64,
    },
}

/// The bridge's core.
pub struct BridgeNode {
    link: Link,
    guard: CommandGuard,
    odometry: Odometry,
    units: Units,
    seq: u64,
    session_start: u64,
    epoch: u32,
    last_sip_ns: u64,
    /// SIP arrival of the state the last accepted command answered, until it is on the wire.
    answered_sip: Option<u64>,
    answered_seq: u64,
    diag: Diagnostics,
    sips: u64,
    timed_out: Option<u64>,
    rules: CommandRules,
    prev_sip_ns: u64,
    implausible: u64,
    misstamped: u64,
    fault: bool,
    collision: CollisionGuard,
    ranges: Ranges,
    /// The last plausible command (before the collision guard): guarded again at each SIP.
    requested: Option<(f64, f64)>,
}

impl BridgeNode {
    /// A link with `cfg`, commands through `collision`, then `limits` and `command_timeout_ns`;
    /// the session starts at `now`.
    pub fn new(
        cfg: LinkConfig,
        limits: Limits,
        command_timeout_ns: u64,
        rules: CommandRules,
        collision: CollisionGuard,
        now: u64,
    ) -> Self {
        let link = Link::new(cfg);
        let units = link.units();
        Self {
            link,
            guard: CommandGuard::new(limits, command_timeout_ns),
            odometry: Odometry::new(units),
            units,
            seq: 0,
            session_start: now,
            epoch: (now / 1_000_000) as u32,
            last_sip_ns: 0,
            answered_sip: None,
            answered_seq: 0,
            diag: Diagnostics::default(),
            sips: 0,
            timed_out: None,
            rules,
            prev_sip_ns: 0,
            implausible: 0,
            misstamped: 0,
            fault: false,
            collision,
            ranges: Ranges::default(),
            requested: None,
        }
    }

    /// The collision guard (its status, counts).
    pub fn collision(&self) -> &CollisionGuard {
        &self.collision
    }

    /// The collision guard, to take its news.
    pub fn collision_mut(&mut self) -> &mut CollisionGuard {
        &mut self.collision
    }

    /// What the robot sensed with the last SIP (publish it with the state).
    pub fn ranges(&self) -> &Ranges {
        &self.ranges
    }

    /// Starts connecting at `now`.
    pub fn start(&mut self, now: u64) {
        self.link.start(now);
    }

    /// The link's state.
    pub fn link_state(&self) -> LinkState {
        self.link.state()
    }

    /// The command guard.
    pub fn guard(&self) -> &CommandGuard {
        &self.guard
    }

    /// Bytes from the robot at `now`.
    pub fn handle_input(&mut self, now: u64, bytes: &[u8]) {
        self.link.handle_input(now, bytes);
    }

    /// The transport closed, failed or could not open.
    pub fn handle_transport_lost(&mut self, now: u64) {
        self.link.handle_transport_lost(now);
        self.odometry.reset();
    }

    /// At `now`: the link's timers (sync retries, keep-alive, link loss, backoff).
    pub fn handle_timeout(&mut self, now: u64) {
        if self.link.poll_timeout().is_some_and(|t| now >= t) {
            self.link.handle_timeout(now);
        }
    }

    /// At `now`, after the commands waiting were handled: the command timeout. When it fires
    /// the robot is told zero and the keep-alive stops; [`Output::CommandTimeout`] says so.
    pub fn check_commands(&mut self, now: u64) {
        if let Some(silent) = self.guard.check(now) {
            self.link.set_velocity(now, 0, 0);
            // no keep-alive while commands are stale: the firmware watchdog is the next layer
            self.link.set_keepalive(false);
            self.timed_out = Some(silent);
        }
    }

    /// The next deadline of the link's timers or of the command timeout [ns].
    pub fn poll_timeout(&self) -> Option<u64> {
        self.link.poll_timeout().into_iter().chain(self.guard.deadline()).min()
    }

    /// A command from the controller, received at `at`: the guard's verdict; a setpoint to
    /// send is queued on the link.
    pub fn handle_command(&mut self, at: u64, cmd: &VelocityCommand) -> Taken {
        let published = if cmd.state_seq == self.seq && self.seq > 0 {
            Some(self.last_sip_ns)
        } else if cmd.state_seq + 1 == self.seq {
            Some(self.prev_sip_ns)
        } else {
            None
        };
        let implausible = match self.rules.judge(cmd, published, at) {
            Judgement::StampedAhead | Judgement::StampedBeforeState => {
                self.misstamped += 1;
                return Taken::Misstamped { stamp_ns: cmd.timestamp_ns };
            }
            Judgement::Implausible => true,
            Judgement::Plausible | Judgement::NonFinite => false,
        };
        // a fault is a stop (ramped at the limits); only a plausible motion clears it
        let (u, w) = if implausible { (0.0, 0.0) } else { (cmd.u_ref, cmd.w_ref) };
        // safety layer 0: what the ranges allow, whatever was sent (non-finite: a stop)
        let (u, w) = if u.is_finite() && w.is_finite() { (u, w) } else { (0.0, 0.0) };
        self.requested = Some((u, w));
        let (u, w) = self.collision.limit(at, u, w);
        if implausible {
            self.implausible += 1;
            self.fault = true;
        } else if u != 0.0 || w != 0.0 {
            self.fault = false;
        }
        let verdict = self.guard.command(at, u, w, cmd.state_seq, self.seq);
        if let Verdict::Send(u, w) = verdict {
            if self.link.state() == LinkState::Connected {
                self.link.set_keepalive(true);
            }
            self.link.set_velocity(at, (u * 1000.0).round() as i32, w.to_degrees().round() as i32);
            if cmd.state_seq == self.seq && self.last_sip_ns > 0 {
                self.answered_sip = Some(self.last_sip_ns);
                self.answered_seq = self.seq;
            }
        }
        if implausible && matches!(verdict, Verdict::Send(..)) {
            return Taken::Implausible { u: cmd.u_ref, w: cmd.w_ref };
        }
        Taken::Guard(verdict)
    }

    /// Whether a state is out and not yet answered (within 20 ms of its SIP): the shell then
    /// waits for the controller's command rather than for robot bytes.
    pub fn awaiting_answer(&self, now: u64) -> bool {
        self.seq > self.answered_seq && now < self.last_sip_ns + 20_000_000
    }

    /// The next packet for the robot.
    pub fn poll_transmit(&mut self) -> Option<Packet> {
        self.link.poll_transmit()
    }

    /// The packets were written at `now`: the SIP-to-command latency of the answered state,
    /// once.
    pub fn written(&mut self, now: u64) -> Option<u64> {
        self.answered_sip.take().map(|sip_at| now.saturating_sub(sip_at))
    }

    /// The next output, with `now` the time a SIP's state is stamped with.
    pub fn poll_output(&mut self, now: u64) -> Option<Output> {
        if let Some(silent_ns) = self.timed_out.take() {
            return Some(Output::CommandTimeout { silent_ns });
        }
        loop {
            let out = match self.link.poll_event()? {
                ev @ LinkEvent::Connected { units, .. } => {
                    self.units = units;
                    // fresh odometry from the robot's counters: a new frame for the controller
                    self.odometry = Odometry::new(units);
                    self.epoch = self.epoch.wrapping_add(1);
                    self.answered_sip = None;
                    Output::Link(ev)
                }
                LinkEvent::Sip(sip) => {
                    let (x, y, psi) = self.odometry.update(sip.x, sip.y, sip.th);
                    let u = (sip.l_vel as f64 + sip.r_vel as f64) / 2.0 * self.units.vel_conv / 1000.0;
                    let w = match sip.tail {
                        Some(tail) => (tail.rot_vel_x10 as f64 / 10.0).to_radians(),
                        None => {
                            (sip.r_vel as f64 - sip.l_vel as f64) / 2.0 * self.units.vel_conv * self.units.diff_conv
                        }
                    };
                    self.seq += 1;
                    self.prev_sip_ns = self.last_sip_ns;
                    self.last_sip_ns = now;
                    self.sips += 1;
                    self.sensed(now, &sip, (x, y, psi, u));
                    let d = &mut self.diag;
                    d.battery_v = sip.tail.map_or(sip.battery as f64, |t| t.battery_x10 as f64) / 10.0;
                    d.stall_bumpers = sip.stall_bumpers as u32;
                    let flag = |on: bool, f: u32| if on { f } else { 0 };
                    d.flags = flag(sip.motors_enabled(), DIAG_MOTORS_ENABLED)
                        | flag(sip.estop(), DIAG_ESTOP)
                        | flag(sip.stalled(), DIAG_STALLED)
                        | flag(sip.bumped(), DIAG_BUMPED)
                        | flag(self.guard.stopped(), DIAG_WATCHDOG_STOP)
                        | flag(self.fault, DIAG_COMMAND_FAULT);
                    Output::State(RobotState {
                        timestamp_ns: now,
                        seq: self.seq,
                        x,
                        y,
                        psi,
                        u,
                        w,
                        epoch: self.epoch,
                        guard: self.collision.status().encode(),
                        session_start_ns: self.session_start,
                    })
                }
                ev @ LinkEvent::Lost { .. } => {
                    // an answer pending across the outage is not a latency sample
                    self.answered_sip = None;
                    self.odometry.reset();
                    Output::Link(ev)
                }
                // the bridge asks for no IOpac
                LinkEvent::Io(_) => continue,
                ev => Output::Link(ev),
            };
            return Some(out);
        }
    }

    /// A SIP at `now` with the odometry it gave: its sonar readings and bumpers become the
    /// period's ranges, the guard sees them, and the command in force is guarded again (a
    /// changed verdict is sent at once).
    fn sensed(&mut self, now: u64, sip: &aria_protocol::sip::Sip, (x, y, psi, u): (f64, f64, f64, f64)) {
        let layout = self.collision.rules().layout;
        let mut r = Ranges {
            timestamp_ns: now,
            state_seq: self.seq,
            max_range_m: layout.max_range_m,
            stall_bumpers: sip.stall_bumpers as u32,
            ..Ranges::default()
        };
        for &(disc, range) in &sip.sonars[..(sip.sonar_count as usize).min(sip.sonars.len())] {
            r.push(RangeReading::of_disc(&layout, disc, range as f64 * self.units.range_conv, now));
        }
        self.ranges = r;
        self.collision.observe_odometry(now, self.epoch, x, y, psi, u);
        self.collision.observe_ranges(&self.ranges);
        // only a verdict that changes the command and is stricter than what is sent goes out at
        // once (a resend restarts the ramp's clock: the controller's answer a millisecond later
        // could then hardly change the setpoint)
        if let Some((u_ref, w_ref)) = self.requested {
            let (gu, gw) = self.collision.limit(now, u_ref, w_ref);
            let (sent_u, _) = self.guard.last_sent();
            let changed = (gu - u_ref).abs() > 1e-9;
            if changed && gu.abs() + 1e-9 < sent_u.abs() {
                if let Some((su, sw)) = self.guard.resend(now, gu, gw) {
                    self.link.set_velocity(now, (su * 1000.0).round() as i32, sw.to_degrees().round() as i32);
                }
            }
        }
    }

    /// The diagnostics at `now` (link state, decoder and link counters, the last SIP's bits),
    /// and the SIPs since the last call.
    pub fn diagnostics(&mut self, now: u64) -> (Diagnostics, u64) {
        let (d, l) = (self.link.decode_stats(), self.link.stats());
        self.diag = Diagnostics {
            timestamp_ns: now,
            link_state: link_state_code(self.link.state()),
            packets: d.packets,
            bad_checksum: d.bad_checksum,
            bad_length: d.bad_length,
            garbage_bytes: d.garbage_bytes,
            link_losses: l.losses,
            stale_commands: self.guard.stale_count(),
            implausible_commands: self.implausible,
            misstamped_commands: self.misstamped,
            ..self.diag
        }
        .with_guard(&self.collision.counts());
        (self.diag, std::mem::take(&mut self.sips))
    }

    /// The clean close: zero velocity, motors off, CLOSE (then drain [`Self::poll_transmit`]).
    pub fn close(&mut self, now: u64) {
        self.link.close(now);
    }
}

/// The link state as the diagnostics' code.
pub fn link_state_code(s: LinkState) -> u32 {
    match s {
        LinkState::Idle => 0,
        LinkState::Syncing { .. } => 1,
        LinkState::Draining { .. } => 2,
        LinkState::AwaitConfig { .. } | LinkState::SwitchingBaud { .. } => 3,
        LinkState::Connected => 4,
        LinkState::Backoff { .. } => 5,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aria_protocol::server::{Server, ServerConfig};
    use shared_types::collision_guard::GuardRules;
    use shared_types::sonar::SonarLayout;

    const MS: u64 = 1_000_000;

    /// The collision guard switched off: these tests are about the link and the commands.
    fn unguarded() -> CollisionGuard {
        let cfg = shared_types::config::GuardConfig { enabled: Some(false), ..Default::default() };
        CollisionGuard::new(GuardRules::new(&cfg, SonarLayout::p3dx(), 0.1))
    }

    /// The bridge's core against the firmware side, in memory, with a simulated clock.
    struct World {
        node: BridgeNode,
        robot: Server,
        now: u64,
        states: Vec<RobotState>,
        outputs: Vec<Output>,
        /// The SIPs carry the whole ring reading (disc, mm) this (else no sonar).
        sonar: Option<u16>,
    }

    impl World {
        fn new() -> World {
            World::with(unguarded(), None)
        }

        fn with(guard: CollisionGuard, sonar: Option<u16>) -> World {
            let limits = Limits { u_max: 0.75, w_max: 1.745, du_max: 0.3, dw_max: 1.745 };
            let rules = CommandRules::new(&shared_types::config::Limits::default(), 2.0, 100 * MS);
            let mut node = BridgeNode::new(LinkConfig::default(), limits, 250 * MS, rules, guard, 0);
            node.start(0);
            let robot = Server::new(ServerConfig::p3dx("emu", "p3dx-sh"));
            World { node, robot, now: 0, states: vec![], outputs: vec![], sonar }
        }

        /// `ms` of time in 10 ms steps: timers, outputs, packets both ways, a SIP every 100 ms.
        fn run(&mut self, ms: u64, mut each: impl FnMut(&mut BridgeNode, u64, Option<&RobotState>)) {
            let end = self.now + ms * MS;
            while self.now < end {
                self.now += 10 * MS;
                self.node.handle_timeout(self.now);
                self.robot.handle_timeout(self.now);
                let v = self.robot.wheel_setpoint();
                self.robot.servo(self.now, (0.0, 0.0, 0.0), v);
                if self.now.is_multiple_of(100 * MS) {
                    match self.sonar {
                        Some(mm) => {
                            let ring: Vec<(u8, u16)> = (0..16).map(|d| (d, mm)).collect();
                            let sensors = aria_protocol::server::Sensors { sonars: &ring, stall_bumpers: 0 };
                            self.robot.sip_with((0.5, -0.25, 0.3), v, &sensors);
                        }
                        None => self.robot.sip((0.5, -0.25, 0.3), v),
                    }
                }
                while let Some(p) = self.robot.poll_transmit() {
                    self.node.handle_input(self.now, p.bytes());
                }
                let mut last = None;
                while let Some(o) = self.node.poll_output(self.now) {
                    match o {
                        Output::State(s) => {
                            self.states.push(s);
                            last = Some(s);
                        }
                        other => self.outputs.push(other),
                    }
                }
                each(&mut self.node, self.now, last.as_ref());
                self.node.check_commands(self.now);
                while let Some(p) = self.node.poll_transmit() {
                    self.robot.handle_input(self.now, p.bytes());
                }
            }
        }
    }

    #[test]
    fn sips_become_states_and_commands_reach_the_wheels_until_they_stop() {
        let mut w = World::new();
        w.run(1500, |_, _, _| {});
        assert!(w.outputs.iter().any(|o| matches!(o, Output::Link(LinkEvent::Connected { .. }))), "{:?}", w.outputs);
        let s = *w.states.last().expect("states from SIPs");
        assert!((s.x - 0.5).abs() < 1e-3 && (s.y + 0.25).abs() < 1e-3 && (s.psi - 0.3).abs() < 2e-3, "{s:?}");
        assert_eq!(s.session_start_ns, 0);
        // the controller answers every state with 0.2 m/s for 1 s
        w.run(1000, |node, now, state| {
            if let Some(s) = state {
                let cmd = VelocityCommand { timestamp_ns: now, seq: s.seq, state_seq: s.seq, u_ref: 0.2, w_ref: 0.0 };
                assert!(matches!(node.handle_command(now, &cmd), Taken::Guard(Verdict::Send(..))));
            }
        });
        assert!((w.robot.commanded().0 - 0.2).abs() < 1e-9, "the firmware got VEL 200");
        assert!(w.outputs.iter().all(|o| !matches!(o, Output::CommandTimeout { .. })));
        // the controller goes silent: within the timeout the robot is told zero
        w.run(400, |_, _, _| {});
        let timeouts: Vec<_> = w.outputs.iter().filter(|o| matches!(o, Output::CommandTimeout { .. })).collect();
        assert_eq!(timeouts.len(), 1, "{:?}", w.outputs);
        assert_eq!(w.robot.commanded().0, 0.0, "zero on the wire");
        assert!(w.node.guard().stopped());
    }

    #[test]
    fn an_absurd_command_ramps_the_robot_to_rest_and_is_counted() {
        let mut w = World::new();
        w.run(1500, |_, _, _| {});
        let answer = |u: f64| {
            move |node: &mut BridgeNode, now: u64, state: Option<&RobotState>| {
                if let Some(s) = state {
                    let cmd = VelocityCommand { timestamp_ns: now, seq: s.seq, state_seq: s.seq, u_ref: u, w_ref: 0.0 };
                    node.handle_command(now, &cmd);
                }
            }
        };
        w.run(3000, answer(0.4));
        assert!((w.robot.commanded().0 - 0.4).abs() < 1e-9);
        let mut taken = vec![];
        w.run(3000, |node, now, state| {
            if let Some(s) = state {
                let cmd = VelocityCommand { timestamp_ns: now, seq: s.seq, state_seq: s.seq, u_ref: 1e308, w_ref: 0.0 };
                taken.push(node.handle_command(now, &cmd));
            }
        });
        assert!(matches!(taken[0], Taken::Implausible { u: 1e308, .. }), "{:?}", taken[0]);
        assert_eq!(w.robot.commanded().0, 0.0, "brought to rest, not driven at the limit");
        let (d, _) = w.node.diagnostics(w.now);
        assert_eq!(d.implausible_commands, taken.len() as u64);
        assert_ne!(d.flags & DIAG_COMMAND_FAULT, 0);
        // a command stamped an hour ahead is dropped and counted
        let s = *w.states.last().unwrap();
        let ahead =
            VelocityCommand { timestamp_ns: w.now + 3_600_000 * MS, seq: 1, state_seq: s.seq, u_ref: 0.2, w_ref: 0.0 };
        assert!(matches!(w.node.handle_command(w.now, &ahead), Taken::Misstamped { .. }));
        w.run(500, answer(0.2));
        let (d, _) = w.node.diagnostics(w.now);
        assert_eq!(
            (d.misstamped_commands, d.flags & DIAG_COMMAND_FAULT),
            (1, 0),
            "a plausible command clears the fault"
        );
    }

    /// In open space (every disc reads its maximum) the collision guard changes nothing: the
    /// wheels get the very setpoints they get without it, speeding up and slowing down; with a
    /// wall 0.2 m ahead of the discs (every disc reads 200 mm: inside the standoff) the robot is
    /// stopped, and the states and the diagnostics say so.
    #[test]
    fn the_guard_changes_nothing_in_the_open_and_stops_the_robot_at_a_wall() {
        let on = || CollisionGuard::new(GuardRules::new(&Default::default(), SonarLayout::p3dx(), 0.1));
        let drive = |w: &mut World| {
            let mut wheels = vec![];
            w.run(1500, |_, _, _| {});
            for (u, ms) in [(0.5, 2000), (0.1, 1500), (0.4, 1000)] {
                w.run(ms, |node, now, state| {
                    if let Some(s) = state {
                        let cmd =
                            VelocityCommand { timestamp_ns: now, seq: s.seq, state_seq: s.seq, u_ref: u, w_ref: 0.1 };
                        node.handle_command(now, &cmd);
                    }
                });
                wheels.push(w.robot.commanded());
            }
            wheels
        };
        let (mut open, mut off) = (World::with(on(), Some(5000)), World::new());
        assert_eq!(drive(&mut open), drive(&mut off), "open space: the same setpoints with and without the guard");
        assert!(open.states.iter().all(|s| s.guard().flags == shared_types::messages::GUARD_ON), "no intervention");
        assert_eq!(open.node.ranges().count, 16, "the SIP's readings on the bus");
        let mut wall = World::with(on(), Some(200));
        drive(&mut wall);
        assert_eq!(wall.robot.commanded().0, 0.0, "stopped short of the wall");
        let flags = wall.states.last().unwrap().guard().flags;
        assert_ne!(flags & shared_types::messages::GUARD_STOPPED, 0, "{flags:#x}");
        let (d, _) = wall.node.diagnostics(wall.now);
        assert!(d.guard_stopped > 0, "{d:?}");
    }

    #[test]
    fn a_command_for_a_state_never_published_is_dropped() {
        let mut w = World::new();
        w.run(1500, |_, _, _| {});
        let newest = w.states.last().unwrap().seq;
        let cmd = VelocityCommand { timestamp_ns: w.now, state_seq: newest + 5, u_ref: 0.3, ..Default::default() };
        assert_eq!(
            w.node.handle_command(w.now, &cmd),
            Taken::Guard(Verdict::Stale { answers: newest + 5, current: newest })
        );
        assert_eq!(w.node.guard().stale_count(), 1);
    }
}
