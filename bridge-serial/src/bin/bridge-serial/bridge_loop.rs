//! The bridge's loop, a shell around `bridge_serial::node::BridgeNode`: the link's timers and
//! outputs (publish states, open and drop the transport), the controller's commands through the
//! guard, the packets written, then a wait: for the controller's answer right after a state,
//! else for the robot's bytes.

use std::time::Duration;

use bridge_serial::node::{BridgeNode, Output};
use bridge_serial::watchdog::Limits;
use runtime::clock::monotonic_ns;
use runtime::guard_log::GuardLog;
use runtime::loop_watch::{self, LoopWatch};
use runtime::monitor::{Every, Latency, RateLimit};
use runtime::summary::Summary;
use shared_types::collision_guard::{CollisionGuard, GuardRules};
use shared_types::command_check::CommandRules;
use tracing::{debug, info, warn};

use crate::robot_link::RobotLink;
use crate::transport::Spec;
use crate::RunArgs;

runtime::loop_stages! {
    EVENTS = "handle the link's events and publish the state",
    RECEIVE = "receive the commands",
    WRITE = "write to the robot",
    WAIT = "wait for the command",
    READ = "read the robot link",
    REPORT = "report",
    CLOSE = "close the robot link",
}

/// Runs the bridge until a stop request; whether the robot ever connected (false: it never
/// answered, or not within `--connect-timeout-s`).
pub fn run(args: RunArgs) -> Result<bool, Box<dyn std::error::Error>> {
    let (mut node, spec, timeout_s) = node(&args)?;

    let stop = runtime::shutdown::Stop::on_signals()?;
    let bus = runtime::Bus::open(&args.common.robot, "bridge-serial")?;
    // one bridge-serial per robot: refused, naming the one that runs, before anything starts
    bus.claim(runtime::bus::Role::RobotSide)?;
    let janitor = runtime::bus::Janitor::start(&args.common.robot, "bridge-serial", Duration::from_secs(5))?;
    let (state_pub, state_ready, diag_pub) =
        (bus.state_publisher()?, bus.state_ready_notifier()?, bus.diagnostics_publisher()?);
    // the live view's wake-up, once the answer is written: waking it must not delay the answer
    let mut records_ready = bus.records_ready()?;
    let ranges_pub = bus.ranges_publisher()?;
    let mut guard_log = GuardLog::start(node.collision(), "bridge-serial", 5.0, monotonic_ns());
    let (cmd_sub, cmd_ready) = (bus.command_subscriber(8)?, bus.command_ready_listener()?);
    // the robot side keeps the controller's mission record for a restarted controller
    let keeper = bus.mission_keeper()?;
    info!(robot = bus.robot(), link = %spec, "bridge-serial starting");

    let mut link = RobotLink::new(spec);
    let (mut latency, mut line) = (Latency::new(), Summary::new());
    let mut summary = Every::new(monotonic_ns(), 5_000_000_000);
    let mut stale_warn = RateLimit::new(1_000_000_000);
    let timeout_ms = runtime::cli::ms(timeout_s);
    node.start(monotonic_ns());
    // stuck after a stop request, the process exits, which closes the link (the firmware's
    // watchdog then stops the wheels)
    let limits = loop_watch::Limits { warn_after: Duration::from_secs(1), exit_after: Duration::from_secs(3) };
    let watch = LoopWatch::start("bridge-serial", STAGES, limits, stop.clone());
    let give_up = args.connect_timeout_s.map(|s| monotonic_ns() + (s * 1e9) as u64);
    while !stop.requested() {
        if !link.connected && give_up.is_some_and(|g| monotonic_ns() > g) {
            warn!(link = %link.spec(), "the robot did not answer within --connect-timeout-s: giving up");
            break;
        }
        watch.enter(EVENTS);
        link.catch_up(&mut node);
        node.handle_timeout(monotonic_ns());
        while let Some(out) = node.poll_output(monotonic_ns()) {
            match out {
                Output::State(state) => {
                    state_pub.send(state)?;
                    ranges_pub.send(*node.ranges())?;
                    state_ready.notify()?;
                    records_ready.state_published();
                    debug!(seq = state.seq, x = state.x, y = state.y, psi = state.psi, u = state.u, w = state.w, "SIP");
                }
                Output::Link(ev) => link.on_event(&mut node, ev, monotonic_ns()),
                Output::CommandTimeout { silent_ns } => crate::report::command_timeout(silent_ns, timeout_ms),
            }
        }

        watch.enter(RECEIVE);
        while let Some(cmd) = cmd_sub.receive()? {
            let taken = node.handle_command(monotonic_ns(), &cmd);
            crate::report::command(&taken, &mut stale_warn, monotonic_ns());
        }
        node.check_commands(monotonic_ns());

        watch.enter(WRITE);
        link.write(&mut node, &mut latency);
        records_ready.notify_if_due(!node.awaiting_answer(monotonic_ns()))?;

        // wait: for the controller's answer right after a state, else for robot bytes, and
        // wake for the link's timers and the command watchdog's deadline
        let now = monotonic_ns();
        let until = node.poll_timeout().map_or(10_000_000, |t| t.saturating_sub(now)).min(10_000_000);
        watch.enter(WAIT);
        if !node.awaiting_answer(now) {
            // the tools that joined or left, connected (let go) while no state awaits its
            // answer, not in the next state's send
            runtime::bus::connect(&[&state_pub, &ranges_pub, &state_ready])?;
        } else if cmd_ready.wait(Duration::from_nanos(until.clamp(100_000, 20_000_000)))? {
            continue;
        }
        watch.enter(READ);
        link.read(&mut node, until);

        watch.enter(REPORT);
        keeper.pump()?;
        guard_log.period(monotonic_ns(), node.collision_mut());
        if summary.due(monotonic_ns()) {
            let (diag, sips) = node.diagnostics(monotonic_ns());
            diag_pub.send(diag)?;
            crate::report::summary(&mut line, node.link_state().name(), &latency, &diag, sips);
            latency.reset();
            janitor.report();
        }
    }

    // clean close: zero velocity, motors off, CLOSE
    watch.enter(CLOSE);
    link.close(&mut node);
    // the ports and the janitor go while the watch still looks
    drop((state_pub, ranges_pub, state_ready, records_ready, diag_pub, cmd_sub, cmd_ready, keeper, janitor));
    drop(watch);
    guard_log.totals(node.collision());
    info!("bridge-serial stopped: robot link closed");
    Ok(link.connected)
}

/// The bridge's core from the flags and the scenario: the link, the command rules, the limits,
/// the command timeout and the collision guard on the scenario's sonar ring; the link's spec
/// and the command timeout [s].
fn node(args: &RunArgs) -> Result<(BridgeNode, Spec, f64), Box<dyn std::error::Error>> {
    let loaded = args.common.load()?;
    let spec = Spec::from_args(args)?;
    let cfg = crate::link_config(args, &spec, &loaded.run.plant.limits);
    let lim = loaded.run.plant.limits;
    let limits = Limits { u_max: lim.u_max, w_max: lim.w_max, du_max: lim.du_max, dw_max: lim.dw_max };
    let sc = &loaded.scenario;
    let period_s = sc.process_period_s();
    let timeout_s = runtime::cli::safety_timeout(
        "--command-timeout-ms",
        args.command_timeout_ms,
        sc.runtime.command_timeout_s,
        period_s,
    )?;
    let rules = CommandRules::new(&lim, sc.runtime.command_bound_factor, (period_s * 1e9) as u64);
    let collision = CollisionGuard::new(GuardRules::new(&sc.guard, sc.sensors.layout(), period_s));
    let node = BridgeNode::new(cfg, limits, (timeout_s * 1e9) as u64, rules, collision, monotonic_ns());
    Ok((node, spec, timeout_s))
}
