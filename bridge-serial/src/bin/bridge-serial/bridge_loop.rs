//! The bridge's loop: drive the sans-IO link with the transport's bytes and the clock, turn
//! SIPs into robot states, and commands into setpoints through the command guard.

use std::time::Duration;

use aria_protocol::link::{Link, LinkConfig, LinkEvent, LinkState, MotionLimits};
use aria_protocol::units::{Odometry, Units};
use bridge_serial::watchdog::{CommandGuard, Limits, Verdict};
use runtime::clock::monotonic_ns;
use runtime::loop_watch::{self, LoopWatch};
use runtime::monitor::{Every, Latency, RateLimit};
use shared_types::messages::{DIAG_BUMPED, DIAG_ESTOP, DIAG_MOTORS_ENABLED, DIAG_STALLED, DIAG_WATCHDOG_STOP};
use shared_types::{Diagnostics, RobotState};
use tracing::{debug, info, warn};

use crate::transport::{Spec, Transport};
use crate::RunArgs;

fn link_state_code(s: LinkState) -> u32 {
    match s {
        LinkState::Idle => 0,
        LinkState::Syncing { .. } => 1,
        LinkState::Draining { .. } => 2,
        LinkState::AwaitConfig { .. } | LinkState::SwitchingBaud { .. } => 3,
        LinkState::Connected => 4,
        LinkState::Backoff { .. } => 5,
    }
}

runtime::loop_stages! {
    EVENTS = "handle the link's events and publish the state",
    RECEIVE = "receive the commands",
    WRITE = "write to the robot",
    WAIT = "wait for the command",
    READ = "read the robot link",
    REPORT = "report",
    CLOSE = "close the robot link",
}

pub fn run(args: RunArgs) -> Result<(), Box<dyn std::error::Error>> {
    let loaded = args.common.load()?;
    let lim = loaded.run.plant.limits;
    let spec = match (&args.tcp, &args.serial, &args.pty) {
        (Some(a), _, _) => Spec::Tcp(a.clone()),
        (_, Some(p), _) | (_, _, Some(p)) => Spec::Serial(p.clone(), args.baud),
        _ => unreachable!("clap requires one of --tcp, --serial, --pty"),
    };
    // a pty path may appear later (the emulator starting); anything else is checked now
    if args.pty.is_none() {
        spec.check()?;
    }
    let cfg = LinkConfig {
        link_lost_ns: (args.link_lost_ms * 1e9) as u64,
        use_vel2: args.vel2,
        serial_baud: match &spec {
            Spec::Serial(_, baud) if !args.no_hostbaud => Some(*baud),
            _ => None,
        },
        limits: MotionLimits {
            trans_vel_max: (lim.u_max * 1000.0).round() as u16,
            trans_accel: (lim.du_max * 1000.0).round() as u16,
            trans_decel: (lim.du_max * 1000.0).round() as u16,
            rot_vel_max: lim.w_max.to_degrees().round() as u16,
            rot_accel: lim.dw_max.to_degrees().round() as u16,
            rot_decel: lim.dw_max.to_degrees().round() as u16,
        },
        ..LinkConfig::default()
    };
    let limits = Limits { u_max: lim.u_max, w_max: lim.w_max, du_max: lim.du_max, dw_max: lim.dw_max };
    let command_timeout_s = runtime::cli::safety_timeout(
        "--command-timeout-ms",
        args.command_timeout_ms,
        loaded.scenario.runtime.command_timeout_s,
        loaded.scenario.process_period_s(),
    )?;
    let mut guard = CommandGuard::new(limits, (command_timeout_s * 1e9) as u64);

    let stop = runtime::shutdown::Stop::on_signals()?;
    let bus = runtime::Bus::open(&args.common.robot, "bridge-serial")?;
    let janitor = runtime::bus::Janitor::start(&args.common.robot, "bridge-serial", std::time::Duration::from_secs(5))?;
    let state_pub = bus.state_publisher()?;
    let state_ready = bus.state_ready_notifier()?;
    let diag_pub = bus.diagnostics_publisher()?;
    let cmd_sub = bus.command_subscriber()?;
    let cmd_ready = bus.command_ready_listener()?;
    info!(robot = bus.robot(), link = %spec, "bridge-serial starting");

    let mut link = Link::new(cfg);
    let mut transport: Option<Transport> = None;
    let mut odometry = Odometry::new(Units::for_subclass("p3dx-sh").expect("known"));
    let mut units = link.units();
    let mut seq = 0u64;
    // the mission starts with the bridge; each connection is a new odometry epoch
    let session_start = monotonic_ns();
    let mut epoch = (session_start / 1_000_000) as u32;
    let mut last_sip_ns = 0u64;
    let mut buf = [0u8; 512];
    let mut latency = Latency::new();
    let mut summary = Every::new(monotonic_ns(), 5_000_000_000);
    let mut open_warn = RateLimit::new(5_000_000_000);
    let mut stale_warn = RateLimit::new(1_000_000_000);
    let mut diag = Diagnostics::default();
    let mut sips = 0u64;
    // SIP arrival of the state the last accepted command answered, until it is on the wire
    let mut answered_sip: Option<u64> = None;
    let mut answered_seq = 0u64;
    link.start(monotonic_ns());
    // the loop's own watchdog: a stalled stage is named; stuck after a stop request, the
    // process exits, which closes the link (the firmware's watchdog then stops the wheels)
    let watch = LoopWatch::start(
        "bridge-serial",
        STAGES,
        loop_watch::Limits { warn_after: Duration::from_secs(1), exit_after: Duration::from_secs(3) },
        stop.clone(),
    );

    while !stop.requested() {
        watch.enter(EVENTS);
        let now = monotonic_ns();
        if link.poll_timeout().is_some_and(|t| now >= t) {
            link.handle_timeout(now);
        }
        while let Some(ev) = link.poll_event() {
            match ev {
                LinkEvent::Reopen => {
                    transport = None;
                    match Transport::open(&spec) {
                        Ok(t) => {
                            info!(link = %spec, "transport open; syncing");
                            transport = Some(t);
                        }
                        Err(e) => {
                            if let Some(held) = open_warn.allow(now) {
                                warn!(link = %spec, held_back = held, "cannot open the robot link: {e}; retrying");
                            }
                            link.handle_transport_lost(now);
                        }
                    }
                }
                LinkEvent::Connected { identity, units: u, units_known, config } => {
                    units = u;
                    // fresh odometry from the robot's counters: a new frame for the controller
                    odometry = Odometry::new(u);
                    epoch = epoch.wrapping_add(1);
                    answered_sip = None;
                    if !units_known {
                        warn!(
                            subclass = identity.subclass.as_str(),
                            fallback = u.subclass,
                            "unknown robot subclass: using fallback units"
                        );
                    }
                    info!(
                        name = identity.name.as_str(),
                        class = identity.class.as_str(),
                        subclass = identity.subclass.as_str(),
                        dist_conv = u.dist_conv,
                        watchdog_ms = config.map(|c| c.watchdog_ms),
                        sip_cycle_ms = config.map(|c| c.sip_cycle_ms),
                        "robot connected"
                    );
                }
                LinkEvent::Sip(sip) => {
                    let t = monotonic_ns();
                    let (x, y, psi) = odometry.update(sip.x, sip.y, sip.th);
                    let u = (sip.l_vel as f64 + sip.r_vel as f64) / 2.0 * units.vel_conv / 1000.0;
                    let w = match sip.tail {
                        Some(tail) => (tail.rot_vel_x10 as f64 / 10.0).to_radians(),
                        None => (sip.r_vel as f64 - sip.l_vel as f64) / 2.0 * units.vel_conv * units.diff_conv,
                    };
                    seq += 1;
                    state_pub.send(RobotState {
                        timestamp_ns: t,
                        seq,
                        x,
                        y,
                        psi,
                        u,
                        w,
                        epoch,
                        _pad: 0,
                        session_start_ns: session_start,
                    })?;
                    state_ready.notify()?;
                    last_sip_ns = t;
                    sips += 1;
                    diag.battery_v = sip.tail.map_or(sip.battery as f64, |t| t.battery_x10 as f64) / 10.0;
                    diag.stall_bumpers = sip.stall_bumpers as u32;
                    diag.flags = (if sip.motors_enabled() { DIAG_MOTORS_ENABLED } else { 0 })
                        | (if sip.estop() { DIAG_ESTOP } else { 0 })
                        | (if sip.stalled() { DIAG_STALLED } else { 0 })
                        | (if sip.bumped() { DIAG_BUMPED } else { 0 })
                        | (if guard.stopped() { DIAG_WATCHDOG_STOP } else { 0 });
                    debug!(seq, x, y, psi, u, w, "SIP");
                }
                LinkEvent::Lost { silent_ns, closed } => {
                    let ago_ms = silent_ns as f64 / 1e6;
                    if closed {
                        debug!(last_packet_ms_ago = ago_ms, "robot link closed (last packet {ago_ms:.0} ms ago)");
                    } else {
                        warn!(silent_ms = ago_ms, "robot link lost: no packet for {ago_ms:.0} ms; reconnecting");
                    }
                    // an answer pending across the outage is not a latency sample
                    answered_sip = None;
                    transport = None;
                    odometry.reset();
                }
                LinkEvent::SyncFailed { step } => {
                    if let Some(held) = open_warn.allow(now) {
                        warn!(step, held_back = held, "no answer to SYNC{step}; retrying with backoff");
                    }
                    transport = None;
                }
                // the bridge asks for no IOpac
                LinkEvent::Io(_) => {}
                LinkEvent::WasOpen => info!("the robot was still open from an earlier session: closing and resyncing"),
                LinkEvent::SetBaud { baud } => {
                    info!(baud, "switching the serial line to {baud} baud (HOSTBAUD)");
                    if let Some(t) = transport.as_mut() {
                        if let Err(e) = t.set_baud(baud) {
                            warn!(baud, "cannot change the baud rate: {e}");
                        }
                    }
                }
            }
        }

        // commands from the controller
        watch.enter(RECEIVE);
        while let Some(cmd) = cmd_sub.receive()? {
            let at = monotonic_ns();
            match guard.command(at, cmd.u_ref, cmd.w_ref, cmd.state_seq, seq) {
                Verdict::Send(u, w) => {
                    if link.state() == LinkState::Connected {
                        link.set_keepalive(true);
                    }
                    link.set_velocity(at, (u * 1000.0).round() as i32, w.to_degrees().round() as i32);
                    if cmd.state_seq == seq && last_sip_ns > 0 {
                        answered_sip = Some(last_sip_ns);
                        answered_seq = seq;
                    }
                }
                Verdict::Stale { answers, current } => {
                    if let Some(held) = stale_warn.allow(at) {
                        warn!(
                            answers,
                            current,
                            held_back = held,
                            "dropped a command answering state {answers}: state {current} is current"
                        );
                    }
                }
            }
        }
        if let Some(silent) = guard.check(monotonic_ns()) {
            warn!(
                silent_ms = silent as f64 / 1e6,
                timeout_ms = runtime::cli::ms(command_timeout_s),
                "no fresh command for {:.0} ms (timeout {:.0} ms): stopping the robot",
                silent as f64 / 1e6,
                command_timeout_s * 1e3
            );
            link.set_velocity(monotonic_ns(), 0, 0);
            // no keep-alive while commands are stale: the firmware watchdog is the next layer
            link.set_keepalive(false);
        }

        // write what the link wants to send
        watch.enter(WRITE);
        if let Some(t) = transport.as_mut() {
            while let Some(p) = link.poll_transmit() {
                if let Err(e) = t.write_all(p.bytes()) {
                    warn!("write to the robot failed: {e}");
                    link.handle_transport_lost(monotonic_ns());
                    transport = None;
                    break;
                }
            }
            if let Some(sip_at) = answered_sip.take() {
                latency.record_ns(monotonic_ns().saturating_sub(sip_at));
            }
        } else {
            while link.poll_transmit().is_some() {}
        }

        // wait: for the controller's answer right after a state, else for robot bytes
        let now = monotonic_ns();
        // wake for the link's timers and for the command watchdog's deadline
        let until_timer = link
            .poll_timeout()
            .into_iter()
            .chain(guard.deadline())
            .map(|t| t.saturating_sub(now))
            .min()
            .unwrap_or(10_000_000)
            .min(10_000_000);
        // a state is out and unanswered: sleep on the command event, and handle the answer
        // as soon as it comes rather than after a read of the robot link
        let awaiting = seq > answered_seq && now < last_sip_ns + 20_000_000;
        watch.enter(WAIT);
        if awaiting && cmd_ready.wait(Duration::from_nanos(until_timer.clamp(100_000, 20_000_000)))? {
            continue;
        }
        watch.enter(READ);
        if let Some(t) = transport.as_mut() {
            match t.read_timeout(&mut buf, Duration::from_nanos(until_timer.clamp(100_000, 5_000_000))) {
                Ok(n) if n > 0 => link.handle_input(monotonic_ns(), &buf[..n]),
                Ok(_) => {}
                Err(e) => {
                    warn!("robot link closed: {e}; reconnecting");
                    link.handle_transport_lost(monotonic_ns());
                    transport = None;
                    odometry.reset();
                }
            }
        } else {
            std::thread::sleep(Duration::from_nanos(until_timer.clamp(100_000, 10_000_000)));
        }

        watch.enter(REPORT);
        let now = monotonic_ns();
        if summary.due(now) {
            let d = link.decode_stats();
            let l = link.stats();
            diag = Diagnostics {
                timestamp_ns: now,
                link_state: link_state_code(link.state()),
                packets: d.packets,
                bad_checksum: d.bad_checksum,
                bad_length: d.bad_length,
                garbage_bytes: d.garbage_bytes,
                link_losses: l.losses,
                stale_commands: guard.stale_count(),
                ..diag
            };
            diag_pub.send(diag)?;
            info!(
                sip_to_command_p50_us = latency.q_us(0.5),
                sip_to_command_p99_us = latency.q_us(0.99),
                sip_to_command_max_us = latency.max_us(),
                n = latency.count(),
                sips,
                losses = l.losses,
                stale_commands = guard.stale_count(),
                "link {} | SIP->command {} | SIPs {} | packets {} bad checksum {} bad length {} garbage {} | losses {} stale commands {}",
                link.state().name(),
                latency.summary_us(),
                sips,
                d.packets,
                d.bad_checksum,
                d.bad_length,
                d.garbage_bytes,
                l.losses,
                guard.stale_count()
            );
            latency.reset();
            sips = 0;
            let dead = janitor.take_dead();
            if dead > 0 {
                warn!(dead, "a process of this robot died: removed its stale iceoryx2 resources");
            }
        }
    }

    // clean close: zero velocity, motors off, CLOSE
    watch.enter(CLOSE);
    link.close(monotonic_ns());
    if let Some(t) = transport.as_mut() {
        while let Some(p) = link.poll_transmit() {
            let _ = t.write_all(p.bytes());
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    // the ports and the janitor go while the watch still looks
    drop((state_pub, state_ready, diag_pub, cmd_sub, cmd_ready, janitor));
    drop(watch);
    info!("bridge-serial stopped: robot link closed");
    Ok(())
}
