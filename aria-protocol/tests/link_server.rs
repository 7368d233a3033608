//! The client link against the firmware server, in memory with a simulated clock: every
//! handshake quirk and fault as a test that runs in microseconds, with no port and no sleeps.

use aria_protocol::command::{self, id};
use aria_protocol::link::{Link, LinkConfig, LinkEvent, LinkState};
use aria_protocol::server::{Mode, Server, ServerConfig, ServerEvent};

const MS: u64 = 1_000_000;

struct World {
    link: Link,
    server: Server,
    now: u64,
    /// deliver server -> link bytes (false: the robot went silent)
    downlink: bool,
    events: Vec<LinkEvent>,
    server_events: Vec<ServerEvent>,
    next_sip: u64,
}

impl World {
    fn new(cfg: LinkConfig) -> World {
        World {
            link: Link::new(cfg),
            server: Server::new(ServerConfig::p3dx("emu", "p3dx-sh")),
            now: 0,
            downlink: true,
            events: vec![],
            server_events: vec![],
            next_sip: 100 * MS,
        }
    }

    fn pump(&mut self) {
        for _ in 0..100 {
            let mut moved = false;
            while let Some(p) = self.link.poll_transmit() {
                self.server.handle_input(self.now, p.bytes());
                moved = true;
            }
            while let Some(p) = self.server.poll_transmit() {
                if self.downlink {
                    self.link.handle_input(self.now, p.bytes());
                }
                moved = true;
            }
            while let Some(e) = self.link.poll_event() {
                self.events.push(e);
            }
            while let Some(e) = self.server.poll_event() {
                self.server_events.push(e);
            }
            if !moved {
                return;
            }
        }
    }

    /// Advances the clock by `ms` in 10 ms steps, with SIPs every 100 ms while open.
    fn run(&mut self, ms: u64) {
        let end = self.now + ms * MS;
        while self.now < end {
            self.now += 10 * MS;
            if self.link.poll_timeout().is_some_and(|t| self.now >= t) {
                self.link.handle_timeout(self.now);
            }
            self.server.handle_timeout(self.now);
            // a stiff servo: the wheels follow the profile exactly
            let vel = self.server.wheel_setpoint();
            self.server.servo(self.now, (1.0, 2.0, 0.5), vel);
            if self.now >= self.next_sip {
                self.next_sip += 100 * MS;
                self.server.sip((1.0, 2.0, 0.5), self.server.wheel_setpoint());
            }
            self.pump();
        }
    }

    fn connected(&self) -> usize {
        self.events.iter().filter(|e| matches!(e, LinkEvent::Connected { .. })).count()
    }
}

#[test]
fn handshake_connects_with_identity_config_and_limits() {
    let mut w = World::new(LinkConfig::default());
    w.link.start(0);
    w.pump();
    w.run(300);
    assert_eq!(w.link.state(), LinkState::Connected);
    assert_eq!(w.server.mode(), Mode::Open);
    let Some(LinkEvent::Connected { identity, units, units_known, config }) =
        w.events.iter().find(|e| matches!(e, LinkEvent::Connected { .. })).copied()
    else {
        panic!("no Connected event: {:?}", w.events)
    };
    assert_eq!(identity.subclass.as_str(), "p3dx-sh");
    assert!(units_known && units.dist_conv == 1.0);
    assert_eq!(config.expect("CONFIG answered").watchdog_ms, 2000);
    // SETA/SETV/SETRV from the link config reached the firmware
    let (t, r) = (w.server.limits(0), w.server.limits(1));
    assert!((t.vel_max - 0.75).abs() < 1e-9 && (t.accel - 0.3).abs() < 1e-9 && (t.decel - 0.3).abs() < 1e-9);
    assert!((r.vel_max - 100f64.to_radians()).abs() < 1e-9);
    assert!(w.server.motors_enabled());
    // and SIPs flow as events
    assert!(w.events.iter().filter(|e| matches!(e, LinkEvent::Sip(_))).count() >= 2);
}

#[test]
fn a_robot_left_open_is_closed_and_resynced() {
    let mut w = World::new(LinkConfig::default());
    // a previous session left the server open
    w.server.handle_input(0, command::bare(0).bytes());
    w.server.handle_input(0, command::bare(1).bytes());
    w.server.handle_input(0, command::bare(2).bytes());
    w.server.handle_input(0, command::int(id::OPEN, 1).bytes());
    while w.server.poll_transmit().is_some() {}
    assert_eq!(w.server.mode(), Mode::Open);
    // its SIPs arrive while we sync
    w.link.start(0);
    w.run(150); // a SIP at 100 ms lands while waiting for the SYNC0 echo
    assert!(w.events.contains(&LinkEvent::WasOpen), "{:?}", w.events);
    w.run(2000);
    assert_eq!(w.link.state(), LinkState::Connected, "{:?}", w.events);
}

#[test]
fn keepalive_holds_off_the_firmware_watchdog_and_its_absence_halts_then_resumes() {
    let mut w = World::new(LinkConfig::default());
    // the real firmware's watchdog alone (the emulator's pulse watchdog would halt first)
    w.server = Server::new(ServerConfig { pulse_watchdog_ms: 0, ..ServerConfig::p3dx("emu", "p3dx-sh") });
    w.link.start(0);
    w.run(300);
    w.link.set_velocity(w.now, 300, 10);
    w.run(10);
    assert!((w.server.commanded().0 - 0.3).abs() < 1e-9);
    w.run(5000);
    assert!(!w.server.halted(), "PULSE and setpoint refresh keep the watchdog quiet");
    assert!((w.server.commanded().0 - 0.3).abs() < 1e-9);

    w.link.set_keepalive(false);
    w.run(2500);
    assert!(w.server.halted(), "2 s of silence halts the robot");
    assert_eq!(w.server.commanded(), (0.0, 0.0));
    assert!(w.server_events.contains(&ServerEvent::WatchdogHalt));
    // communication restored: motion resumes by itself
    w.link.set_keepalive(true);
    w.link.set_velocity(w.now, 300, 10);
    w.run(10);
    assert!(!w.server.halted());
    assert!(w.server_events.contains(&ServerEvent::WatchdogResume));
    assert!((w.server.commanded().0 - 0.3).abs() < 1e-9);
}

#[test]
fn after_a_watchdog_halt_a_new_clients_sync_ends_the_old_session_and_connects_at_once() {
    let mut w = World::new(LinkConfig::default());
    w.link.start(0);
    w.run(300);
    w.link.set_velocity(w.now, 250, 0);
    w.run(10);
    assert!((w.server.commanded().0 - 0.25).abs() < 1e-9);
    // the client dies mid-drive: nothing more comes from it, the firmware halts
    let t = w.now;
    w.server.handle_timeout(t + 2100 * MS);
    assert!(w.server.halted());
    // a new client starts its handshake: SYNC0 is echoed, the old velocity never comes back
    w.server.handle_input(t + 2200 * MS, command::bare(0).bytes());
    assert_eq!(w.server.commanded(), (0.0, 0.0), "the dead client's velocity stays stopped");
    assert!(!w.server.is_open());
    assert_eq!(w.server.poll_transmit().map(|p| p.id()), Some(0), "SYNC0 echoed at the first attempt");
    w.server.handle_input(t + 2300 * MS, command::bare(1).bytes());
    assert_eq!(w.server.poll_transmit().map(|p| p.id()), Some(1));
    w.server.handle_input(t + 2400 * MS, command::bare(2).bytes());
    assert!(w.server.poll_transmit().is_some(), "identity after SYNC2");
    w.server.handle_input(t + 2500 * MS, command::bare(id::OPEN).bytes());
    assert!(w.server.is_open());
    assert_eq!(w.server.commanded(), (0.0, 0.0), "a new session starts at rest, motors off");
}

#[test]
fn silence_declares_the_link_lost_and_it_reconnects_with_backoff() {
    let mut w = World::new(LinkConfig::default());
    w.link.start(0);
    w.run(300);
    assert_eq!(w.connected(), 1);
    w.downlink = false;
    w.run(1200);
    assert!(
        w.events.iter().any(|e| matches!(e, LinkEvent::Lost { silent_ns, closed: false } if *silent_ns >= 1000 * MS)),
        "{:?}",
        w.events
    );
    assert!(matches!(w.link.state(), LinkState::Backoff { .. } | LinkState::Syncing { .. }));
    // the robot comes back (it was still open: the link closes and resyncs)
    w.downlink = true;
    w.run(6000);
    assert_eq!(w.link.state(), LinkState::Connected, "{:?}", w.events);
    assert_eq!(w.connected(), 2);
    assert!(w.events.iter().filter(|e| **e == LinkEvent::Reopen).count() >= 2, "the driver is told to reopen");
}

#[test]
fn sync_failure_backs_off_exponentially() {
    let mut w = World::new(LinkConfig::default());
    w.downlink = false;
    w.link.start(0);
    w.run(20_000);
    let fails = w.events.iter().filter(|e| matches!(e, LinkEvent::SyncFailed { step: 0 })).count();
    // 3 s per failed attempt + 0.25, 0.5, 1, 2, 4, 4 ... s of backoff: about 4 attempts in 20 s
    assert!((3..=5).contains(&fails), "{fails} failures in 20 s");
    assert_eq!(w.link.stats().sync_failures as usize, fails);
}

#[test]
fn clean_close_stops_disables_and_closes() {
    let mut w = World::new(LinkConfig::default());
    w.link.start(0);
    w.run(300);
    w.link.set_velocity(w.now, 400, -30);
    w.run(10);
    assert!(w.server.commanded().0 > 0.0);
    w.link.close(w.now);
    w.pump();
    assert_eq!(w.server.mode(), Mode::Wait { next: 0 });
    assert!(!w.server.motors_enabled());
    assert_eq!(w.server.commanded(), (0.0, 0.0));
    assert!(w.server_events.contains(&ServerEvent::Closed));
}

#[test]
fn pre_sync_close_is_ignored_and_bare_or_argument_forms_both_open() {
    for open in [command::bare(id::OPEN), command::int(id::OPEN, 1)] {
        let mut s = Server::new(ServerConfig::p3dx("emu", "p3dx"));
        s.handle_input(0, command::bare(id::CLOSE).bytes()); // Soar's CLOSE before syncing
        assert_eq!(s.poll_transmit(), None, "no reply to a pre-sync CLOSE");
        assert_eq!(s.poll_event(), Some(ServerEvent::IgnoredPreSyncClose));
        for step in 0..3 {
            s.handle_input(0, command::bare(step).bytes());
            let reply = s.poll_transmit().expect("echo or identity");
            assert_eq!(reply.id(), step);
        }
        s.handle_input(0, open.bytes());
        assert!(s.is_open());
        s.handle_input(0, command::int(id::CONFIG, 1).bytes());
        assert_eq!(s.poll_transmit().unwrap().id(), 0x20);
        s.handle_input(0, command::bare(id::CONFIG).bytes());
        assert_eq!(s.poll_transmit().unwrap().id(), 0x20);
    }
}

#[test]
fn vel2_mode_reaches_the_same_wheel_setpoint() {
    let mut w = World::new(LinkConfig { use_vel2: true, ..Default::default() });
    w.link.start(0);
    w.run(300);
    w.link.set_velocity(w.now, 400, 20);
    w.run(10);
    let (u, r) = w.server.commanded();
    // VEL2 quantises each wheel to 20 mm/s
    assert!((u - 0.4).abs() <= 0.02, "u {u}");
    assert!((r - 20f64.to_radians()).abs() <= 0.02 * 0.0056 * 1000.0, "w {r}");
}

#[test]
fn estop_sonar_and_io_requests() {
    let mut w = World::new(LinkConfig::default());
    w.link.start(0);
    w.run(300);
    w.server.handle_input(w.now, command::int(id::SONAR, 1).bytes());
    w.server.handle_input(w.now, command::int(id::IOREQUEST, 1).bytes());
    assert_eq!(w.server.poll_transmit().map(|p| p.id()), Some(0xF0));
    w.link.set_velocity(w.now, 300, 0);
    w.run(10);
    w.server.handle_input(w.now, command::bare(id::ESTOP).bytes());
    assert_eq!(w.server.commanded(), (0.0, 0.0));
    w.events.clear();
    w.run(200);
    let sip = w.events.iter().find_map(|e| if let LinkEvent::Sip(s) = e { Some(*s) } else { None }).unwrap();
    assert!(sip.estop() && sip.flags & 0b1_1110 == 0b1_1110, "flags {:#x}", sip.flags);
}

#[test]
fn hostbaud_switch_when_the_robot_offers_autobaud_and_revert_when_it_goes_silent() {
    // the robot says AUTOBAUD = 2 and we are a serial link at 9600: switch to 38400
    for answers in [true, false] {
        let mut cfg = ServerConfig::p3dx("emu", "p3dx-sh");
        cfg.config.autobaud = 2;
        let mut w = World::new(LinkConfig { serial_baud: Some(9600), ..Default::default() });
        w.server = Server::new(cfg);
        w.link.start(0);
        w.run(50);
        // after CONFIG + HOSTBAUD the robot is silent (wrong rate) or answers
        w.downlink = answers;
        w.run(1000);
        w.downlink = true;
        w.run(300);
        assert!(w.server_events.contains(&ServerEvent::HostBaud(38400)), "{:?}", w.server_events);
        let bauds: Vec<u32> = w
            .events
            .iter()
            .filter_map(|e| if let LinkEvent::SetBaud { baud } = e { Some(*baud) } else { None })
            .collect();
        if answers {
            assert_eq!(bauds, vec![38400]);
        } else {
            assert_eq!(bauds, vec![38400, 9600], "reverted after 900 ms of silence");
        }
        assert_eq!(w.link.state(), LinkState::Connected);
    }
    // over TCP (no serial rate) nothing is switched
    let mut cfg = ServerConfig::p3dx("emu", "p3dx-sh");
    cfg.config.autobaud = 2;
    let mut w = World::new(LinkConfig::default());
    w.server = Server::new(cfg);
    w.link.start(0);
    w.run(500);
    assert!(!w.events.iter().any(|e| matches!(e, LinkEvent::SetBaud { .. })));
}

/// Issue 18: a client at 300 mm/s dies; a new ARIA client that never CLOSEs (it only resyncs
/// on a "stopped" SIP) sends SYNC0 every 100 ms into the dead client's open session. Each one
/// is a PULSE to the firmware: without the pulse watchdog the robot drove on for good.
#[test]
fn a_new_clients_sync0s_in_a_moving_dead_session_halt_it_and_the_new_client_syncs() {
    let mut w = World::new(LinkConfig::default());
    w.link.start(0);
    w.run(300);
    w.link.set_velocity(w.now, 300, 0);
    w.run(1500);
    assert!((w.server.wheel_setpoint().0 - 0.3).abs() < 1e-9, "cruising at 300 mm/s");
    let died = w.now;
    // the client dies (its link is dropped); 700 ms later the new one starts syncing
    w.now += 700 * MS;
    let mut echoed_at = None;
    for k in 0..51u64 {
        w.now += 100 * MS;
        w.server.handle_timeout(w.now);
        let v = w.server.wheel_setpoint();
        w.server.servo(w.now, (0.0, 0.0, 0.0), v);
        w.server.handle_input(w.now, command::bare(0).bytes());
        while let Some(p) = w.server.poll_transmit() {
            if p.id() == 0 && p.payload().is_empty() {
                echoed_at.get_or_insert((k, w.now));
            }
        }
        if echoed_at.is_some() {
            break;
        }
    }
    let (tries, at) = echoed_at.expect("the new client's SYNC0 is echoed within its 51 tries");
    let after = (at - died) as f64 / 1e9;
    assert!(after <= 2.0 + 0.25, "the dead session ended {after:.2} s after the death ({tries} tries)");
    assert!(matches!(w.server.mode(), Mode::Wait { next: 1 }), "{:?}", w.server.mode());
    // the old session's velocity is gone: the new one starts at rest
    w.server.handle_input(w.now, command::bare(1).bytes());
    w.server.handle_input(w.now, command::bare(2).bytes());
    w.server.handle_input(w.now, command::int(id::OPEN, 1).bytes());
    assert_eq!(w.server.mode(), Mode::Open);
    assert_eq!(w.server.commanded(), (0.0, 0.0), "the dead client's velocity never comes back");
}

#[test]
fn a_session_that_only_pulses_at_rest_is_kept_and_with_the_pulse_watchdog_off_a_moving_one_too() {
    for pulse_ms in [2000u16, 0] {
        let mut w = World::new(LinkConfig::default());
        w.server = Server::new(ServerConfig { pulse_watchdog_ms: pulse_ms, ..ServerConfig::p3dx("emu", "p3dx-sh") });
        w.link.start(0);
        w.run(300);
        // at rest, pulses alone keep the session: no halt however long
        for _ in 0..50 {
            w.now += 100 * MS;
            w.server.handle_timeout(w.now);
            w.server.handle_input(w.now, command::bare(0).bytes());
        }
        assert!(!w.server.halted(), "pulse watchdog {pulse_ms}: at rest");
        // moving on VEL once and then pulses (Soar's way): halted only with the pulse watchdog on
        w.server.handle_input(w.now, command::int(id::VEL, 200).bytes());
        for _ in 0..30 {
            w.now += 100 * MS;
            w.server.handle_timeout(w.now);
            let v = w.server.wheel_setpoint();
            w.server.servo(w.now, (0.0, 0.0, 0.0), v);
            w.server.handle_input(w.now, command::bare(0).bytes());
        }
        assert_eq!(w.server.halted() || w.server.mode() != Mode::Open, pulse_ms > 0, "pulse watchdog {pulse_ms} ms");
    }
}
