//! `ros2-gateway`: one robot's streams on ROS 2 (DDS/RTPS, RustDDS through ros2-client), in
//! the namespace `/<robot>`:
//!
//! | topic | type | from |
//! |---|---|---|
//! | `odom` | `nav_msgs/Odometry` | every state (`<robot>/state`) |
//! | `/tf` | `tf2_msgs/TFMessage` (`odom -> base_link`) | every state |
//! | `cmd_vel_out` | `geometry_msgs/TwistStamped` | every command the controller sent |
//! | `diagnostics` | `diagnostic_msgs/DiagnosticArray` | once a second: link, loop, gateway |
//! | `mission_status` | `diagnostic_msgs/DiagnosticStatus` (latched) | every mission status |
//! | `plan` (with `--accept-paths`) | `nav_msgs/Path`, taken as a waypoint mission | ROS 2 |
//! | `cmd_vel` (with `--allow-teleop`) | `geometry_msgs/Twist`, teleoperation | ROS 2 |
//! | `follow_path` (with `--accept-paths`) | `nav2_msgs/action/FollowPath`, Nav2's controller action | ROS 2 |
//!
//! The loop polls the robot's subscribers every `--poll-ms` and DDS's readers; nothing it does
//! reaches the control loop but a mission request, which the controller answers between steps.

mod action;
mod plan_topic;

use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, Subscription,
};
use ros2_gateway::health::Health;
use ros2_gateway::msgs::{DiagnosticArray, DiagnosticStatus, Odometry, Path, TfMessage, Twist, TwistStamped};
use ros2_gateway::odometry::{self, Frames, TimeMap, Uncertainty};
use ros2_gateway::{plan, qos};
use runtime::bus::{
    CommandSubscriber, DiagnosticsSubscriber, MissionClient, MissionStatusSubscriber, StateSubscriber,
    TelemetrySubscriber, TAP_BUFFER,
};
use runtime::clock::monotonic_ns;
use runtime::monitor::Every;
use tracing::{info, warn};

const BIN: &str = "ros2-gateway";

/// Serves one robot on ROS 2: odometry, tf, commands, diagnostics and the mission status out;
/// paths in with --accept-paths.
#[derive(Parser, Debug)]
#[command(name = "ros2-gateway", version)]
struct Args {
    #[command(flatten)]
    common: runtime::cli::CommonArgs,
    /// ROS 2 domain id (default: $ROS_DOMAIN_ID, else 0).
    #[arg(long)]
    domain_id: Option<u16>,
    /// The robot's ROS 2 namespace (default: the robot id, with every character a ROS name
    /// does not allow made `_`).
    #[arg(long)]
    namespace: Option<String>,
    /// Prefix of the frame ids (`<prefix>/odom`, `<prefix>/base_link`), for several robots in
    /// one tf tree (default: none, REP 105's `odom` and `base_link`).
    #[arg(long, default_value = "")]
    frame_prefix: String,
    /// Take a `nav_msgs/Path` on the plan topic as a mission: anything from the network that
    /// moves the robot is off unless asked for.
    #[arg(long)]
    accept_paths: bool,
    /// The topic paths come on (relative: in the robot's namespace).
    #[arg(long, default_value = "plan")]
    plan_topic: String,
    /// How the follow_path action's services are mapped onto DDS: `cyclone` (rmw_cyclonedds_cpp:
    /// the client's id and a sequence number before each request's fields) or `fastrtps`
    /// (rmw_fastrtps_cpp, the RPC over DDS "enhanced" mapping: the sample identity in the
    /// inline QoS). The peer's RMW decides; Nav2's peers on one host usually share one.
    #[arg(long, value_enum, default_value_t = Mapping::Cyclone)]
    service_mapping: Mapping,
    /// Poses within this of the simplified path are dropped [m].
    #[arg(long, default_value_t = plan::Thinning::default().tolerance_m)]
    path_tolerance_m: f64,
    /// A path (or follow_path goal) whose first pose is within this of the robot's axle
    /// replaces the rest of the mission in force without a stop (a replanned path); one that
    /// starts farther away is a new mission, started from rest [m].
    #[arg(long, default_value_t = 0.5)]
    replan_max_offset_m: f64,
    /// A path in another frame than `odom` is taken through the transform at its stamp, or the
    /// newest one when the stamp is at most this much newer [ms].
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(0..=60_000))]
    tf_max_age_ms: u64,
    /// Kept waypoints are at least this far apart [m].
    #[arg(long, default_value_t = plan::Thinning::default().min_spacing_m)]
    path_min_spacing_m: f64,
    /// Standard deviation of the odometry's x and y, for the pose covariance [m].
    #[arg(long, default_value_t = Uncertainty::default().position_var.sqrt())]
    position_stddev_m: f64,
    /// Standard deviation of the odometry's heading [rad].
    #[arg(long, default_value_t = Uncertainty::default().heading_var.sqrt())]
    heading_stddev_rad: f64,
    /// Take `geometry_msgs/Twist` on `cmd_vel` as teleoperation: the controller yields to it
    /// (the mission in force is cancelled), the robot side's limits and timeouts still apply.
    #[arg(long)]
    allow_teleop: bool,
    /// When `cmd_vel` has been silent this long, the gateway sends the robot a stop [ms].
    #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u64).range(10..=5000))]
    teleop_timeout_ms: u64,
    /// How often the robot's streams are polled [ms].
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..=1000))]
    poll_ms: u64,
}

/// The RMW whose service mapping the follow_path action speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Mapping {
    /// rmw_cyclonedds_cpp.
    Cyclone,
    /// rmw_fastrtps_cpp (and rmw_connextdds in its "extended" mapping).
    Fastrtps,
}

fn main() -> ExitCode {
    let args = runtime::cli::parse::<Args>(BIN);
    runtime::logging::init(args.common.json);
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => runtime::cli::fail(BIN, e),
    }
}

struct Ros {
    node: Node,
    odom: Publisher<Odometry>,
    tf: Publisher<TfMessage>,
    cmd: Publisher<TwistStamped>,
    diag: Publisher<DiagnosticArray>,
    mission: Publisher<DiagnosticStatus>,
    /// What the sonar sees (`sensor_msgs/PointCloud2` in base_link) and the discs' frames.
    ranges: Publisher<ros2_msgs::msgs::PointCloud2>,
    tf_static: Publisher<TfMessage>,
    plan: Option<Subscription<Path>>,
    cmd_vel: Option<Subscription<Twist>>,
    /// Nav2's `follow_path` action.
    follow: Option<action::FollowPath>,
    /// `/tf` and `/tf_static`, read (with `--accept-paths`) for paths in other frames.
    tf_in: Option<(Subscription<TfMessage>, Subscription<TfMessage>)>,
}

fn ros(args: &Args, ns: &str) -> Result<Ros, String> {
    let domain = match args.domain_id {
        Some(d) => d,
        None => match std::env::var("ROS_DOMAIN_ID") {
            Ok(v) => v.trim().parse().map_err(|_| format!("ROS_DOMAIN_ID={v:?} is not a domain id (0-232)"))?,
            Err(_) => 0,
        },
    };
    if domain > 232 {
        return Err(format!("--domain-id {domain}: ROS 2 domain ids are 0-232"));
    }
    let context = Context::with_options(ContextOptions::new().domain_id(domain))
        .map_err(|e| format!("start DDS on domain {domain}: {e:?}"))?;
    let ns_abs = format!("/{ns}");
    let mut node = context
        .new_node(
            NodeName::new(&ns_abs, "ros2_gateway").map_err(|e| format!("--namespace {ns:?}: {e:?}"))?,
            NodeOptions::new().enable_rosout(false),
        )
        .map_err(|e| format!("create the ROS 2 node: {e:?}"))?;
    let name = |base: &str| Name::new(&ns_abs, base).map_err(|e| format!("topic {ns_abs}/{base}: {e:?}"));
    let topic = |node: &Node, n: Name, pkg: &str, ty: &str, q: &ros2_client::QosProfile| {
        node.create_topic(&n, MessageTypeName::new(pkg, ty), q).map_err(|e| format!("topic {pkg}/{ty}: {e:?}"))
    };
    let err = |what: &'static str| move |e| format!("create the {what} publisher: {e:?}");
    let t = topic(&node, name("odom")?, "nav_msgs", "Odometry", &qos::sensor_data())?;
    let odom = node.create_publisher(&t, None).map_err(err("odom"))?;
    let t = topic(&node, Name::new("/", "tf").map_err(|e| format!("{e:?}"))?, "tf2_msgs", "TFMessage", &qos::tf())?;
    let tf = node.create_publisher(&t, None).map_err(err("tf"))?;
    let t = topic(&node, name("cmd_vel_out")?, "geometry_msgs", "TwistStamped", &qos::sensor_data())?;
    let cmd = node.create_publisher(&t, None).map_err(err("cmd_vel_out"))?;
    let t = topic(&node, name("diagnostics")?, "diagnostic_msgs", "DiagnosticArray", &qos::default())?;
    let diag = node.create_publisher(&t, None).map_err(err("diagnostics"))?;
    let t = topic(&node, name("mission_status")?, "diagnostic_msgs", "DiagnosticStatus", &qos::latched())?;
    let mission = node.create_publisher(&t, None).map_err(err("mission_status"))?;
    let t = topic(&node, name("ranges")?, "sensor_msgs", "PointCloud2", &qos::sensor_data())?;
    let ranges = node.create_publisher(&t, None).map_err(err("ranges"))?;
    let t = topic(
        &node,
        Name::new("/", "tf_static").map_err(|e| format!("{e:?}"))?,
        "tf2_msgs",
        "TFMessage",
        &qos::latched(),
    )?;
    let tf_static = node.create_publisher(&t, None).map_err(err("tf_static"))?;
    let plan = if args.accept_paths {
        let n = if args.plan_topic.starts_with('/') {
            Name::parse(&args.plan_topic)
        } else {
            Name::new(&ns_abs, &args.plan_topic)
        }
        .map_err(|e| format!("--plan-topic {:?}: {e:?}", args.plan_topic))?;
        let t = topic(&node, n, "nav_msgs", "Path", &qos::inbound())?;
        Some(node.create_subscription(&t, None).map_err(|e| format!("subscribe to the plan topic: {e:?}"))?)
    } else {
        None
    };
    let cmd_vel = if args.allow_teleop {
        let t = topic(&node, name("cmd_vel")?, "geometry_msgs", "Twist", &qos::inbound())?;
        Some(node.create_subscription(&t, None).map_err(|e| format!("subscribe to cmd_vel: {e:?}"))?)
    } else {
        None
    };
    let follow = if args.accept_paths {
        let mapping = match args.service_mapping {
            Mapping::Cyclone => ros2_client::ServiceMapping::Cyclone,
            Mapping::Fastrtps => ros2_client::ServiceMapping::Enhanced,
        };
        Some(action::FollowPath::new(&mut node, &ns_abs, mapping, monotonic_ns())?)
    } else {
        None
    };
    let tf_in = if args.accept_paths {
        let mut subs = vec![];
        for (base, latched) in [("tf", false), ("tf_static", true)] {
            let q = qos::tf_listener(latched);
            let t = topic(&node, Name::new("/", base).map_err(|e| format!("{e:?}"))?, "tf2_msgs", "TFMessage", &q)?;
            subs.push(node.create_subscription(&t, Some(q)).map_err(|e| format!("subscribe to /{base}: {e:?}"))?);
        }
        let stat = subs.pop().expect("two");
        Some((subs.pop().expect("two"), stat))
    } else {
        None
    };
    Ok(Ros { node, odom, tf, cmd, diag, mission, ranges, tf_static, plan, cmd_vel, follow, tf_in })
}

struct Streams {
    states: StateSubscriber,
    cmds: CommandSubscriber,
    tel: TelemetrySubscriber,
    link: DiagnosticsSubscriber,
    ranges: runtime::bus::RangesSubscriber,
    mission: MissionStatusSubscriber,
    client: Option<MissionClient>,
    teleop: Option<runtime::bus::TeleopPublisher>,
}

fn run(args: Args) -> Result<(), Box<dyn std::error::Error>> {
    let loaded = args.common.load()?;
    let robot = args.common.robot.clone();
    let ns = args.namespace.clone().unwrap_or_else(|| ros2_msgs::ros_name(&robot));
    for (flag, v) in [
        ("--path-tolerance-m", args.path_tolerance_m),
        ("--path-min-spacing-m", args.path_min_spacing_m),
        ("--position-stddev-m", args.position_stddev_m),
        ("--heading-stddev-rad", args.heading_stddev_rad),
        ("--replan-max-offset-m", args.replan_max_offset_m),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(format!("{flag} {v}: must be a finite number >= 0").into());
        }
    }
    let thin = plan::Thinning { tolerance_m: args.path_tolerance_m, min_spacing_m: args.path_min_spacing_m };
    let unc = Uncertainty {
        position_var: args.position_stddev_m.powi(2),
        heading_var: args.heading_stddev_rad.powi(2),
        ..Uncertainty::default()
    };
    let a = loaded.run.controller.a;
    let stop = runtime::shutdown::Stop::on_signals()?;
    let bus = runtime::Bus::open(&robot, "ros2-gateway")?;
    let io = Streams {
        states: bus.state_subscriber(TAP_BUFFER)?,
        cmds: bus.command_subscriber(TAP_BUFFER)?,
        tel: bus.telemetry_subscriber(TAP_BUFFER)?,
        link: bus.diagnostics_subscriber(TAP_BUFFER)?,
        ranges: bus.ranges_subscriber(16)?,
        mission: bus.mission_status_subscriber()?,
        client: if args.accept_paths { Some(bus.mission_client()?) } else { None },
        teleop: if args.allow_teleop { Some(bus.teleop_publisher()?) } else { None },
    };
    let mut ros = ros(&args, &ns)?;
    let frames = Frames::new(&args.frame_prefix);
    let time = TimeMap::now(monotonic_ns());
    info!(
        robot, namespace = %format!("/{ns}"), domain = ros.node.domain_id(), odom = %frames.odom,
        base_link = %frames.base_link, accept_paths = args.accept_paths, "serving the robot on ROS 2"
    );
    // the sonar ring's frames, once: latched for RViz and late subscribers
    let discs = ros2_msgs::ranges::disc_transforms(&loaded.scenario.sensors.layout(), &time, &frames, monotonic_ns());
    let mut health = Health::new(&robot);
    note(&mut health, &robot, ros.tf_static.publish(TfMessage { transforms: discs }));
    let mut every_s = Every::new(monotonic_ns(), 1_000_000_000);
    let mut last_axle: Option<[f64; 3]> = None;
    let mut last_speed = 0.0;
    let mut published = 0u64;
    let mut request_id = 0u64;
    let mut teleop = ros2_gateway::teleop::Teleop::new(args.teleop_timeout_ms * 1_000_000);
    let mut tfbuf = ros2_gateway::tf::TfBuffer::default();
    let tf_max_age_ns = args.tf_max_age_ms as i128 * 1_000_000;
    while !stop.requested() {
        while let Some(s) = io.states.receive()? {
            note(&mut health, &robot, ros.odom.publish(odometry::odometry(&s, &time, &frames, &unc)));
            let tf = TfMessage { transforms: vec![odometry::transform(&s, &time, &frames)] };
            note(&mut health, &robot, ros.tf.publish(tf));
            last_axle = Some([s.x, s.y, s.psi]);
            last_speed = s.u.abs();
            health.on_state(&s);
            published += 1;
        }
        while let Some(r) = io.ranges.receive()? {
            note(&mut health, &robot, ros.ranges.publish(ros2_msgs::ranges::cloud(&r, &time, &frames)));
        }
        while let Some(c) = io.cmds.receive()? {
            note(&mut health, &robot, ros.cmd.publish(odometry::command(&c, &time, &frames)));
            health.on_command(&c);
        }
        if let (Some(t), _) = io.tel.latest()? {
            health.on_telemetry(&t);
        }
        if let (Some(d), _) = io.link.latest()? {
            health.on_link(&d);
        }
        if let (Some(m), _) = io.mission.latest()? {
            health.on_mission(&m);
            if let Some(f) = &mut ros.follow {
                f.on_mission(&m);
            }
            if let Some(st) = health.mission_status() {
                note(&mut health, &robot, ros.mission.publish(st));
            }
        }
        if let Some((dynamic, stat)) = &ros.tf_in {
            // a bounded drain: a flood of transforms is left in the readers' history, not here
            for (sub, is_static) in [(dynamic, false), (stat, true)] {
                for _ in 0..1000 {
                    match sub.take() {
                        Ok(Some((m, _))) => m.transforms.iter().for_each(|t| tfbuf.insert(t, is_static)),
                        Ok(None) => break,
                        Err(_) => tfbuf.refused += 1,
                    }
                }
            }
            health.counts.tf_refused = tfbuf.refused;
        }
        if let (Some(sub), Some(client)) = (&ros.plan, &io.client) {
            // the newest path only; older ones waiting behind it are dropped and counted
            let mut newest = None;
            loop {
                match sub.take() {
                    Ok(Some((p, _))) => {
                        if newest.replace(p).is_some() {
                            health.counts.paths_dropped += 1;
                        }
                    }
                    Ok(None) => break,
                    Err(e) => {
                        // undecodable bytes from the network: counted, never trusted
                        health.counts.paths_refused += 1;
                        health.last_refusal = format!("a path that does not decode: {e:?}");
                        warn!(robot, error = ?e, "a plan message did not decode");
                        break;
                    }
                }
            }
            if let Some(p) = newest {
                request_id += 1;
                let ctx = plan_topic::PathCtx {
                    frames: &frames,
                    a,
                    thin: &thin,
                    replan_max_offset_m: args.replan_max_offset_m,
                    tf: &tfbuf,
                    tf_max_age_ns,
                };
                plan_topic::take_path(&p, &ctx, last_axle, client, request_id, &mut health, &robot);
            }
        }
        if let (Some(f), Some(client)) = (&mut ros.follow, &io.client) {
            let r = action::Robot {
                name: &robot,
                frames: &frames,
                time: &time,
                client,
                axle: last_axle,
                speed: last_speed,
                a,
                thin: &thin,
                now_ns: monotonic_ns(),
                replan_max_offset_m: args.replan_max_offset_m,
                tf: &tfbuf,
                tf_max_age_ns,
            };
            f.poll(&r, &mut request_id);
            health.counts.action = f.counts;
            if !f.last_refusal.is_empty() {
                health.last_refusal.clone_from(&f.last_refusal);
            }
        }
        if let (Some(sub), Some(p)) = (&ros.cmd_vel, &io.teleop) {
            let mut taken = 0u64;
            loop {
                match sub.take() {
                    Ok(Some((tw, _))) => {
                        taken += 1;
                        teleop.take(monotonic_ns(), &tw);
                    }
                    Ok(None) => break,
                    Err(e) => {
                        teleop.refused += 1;
                        warn!(robot, error = ?e, "a cmd_vel message did not decode");
                        break;
                    }
                }
            }
            health.counts.teleop_dropped += taken.saturating_sub(1);
            if let Some(cmd) = teleop.poll(monotonic_ns()) {
                p.send(cmd)?;
                if cmd.u == 0.0 && cmd.w == 0.0 && teleop.stopped() {
                    info!(robot, "cmd_vel went silent: sent the robot a stop");
                }
            }
            (health.counts.teleop_refused, health.counts.teleop_sent) = (teleop.refused, teleop.sent);
        }
        if every_s.due(monotonic_ns()) {
            let a = health.array(time.stamp(monotonic_ns()));
            note(&mut health, &robot, ros.diag.publish(a));
        }
        std::thread::sleep(Duration::from_millis(args.poll_ms));
    }
    let c = health.counts;
    info!(
        robot,
        states = published,
        paths_accepted = c.paths_accepted,
        paths_refused = c.paths_refused,
        paths_dropped = c.paths_dropped,
        publish_errors = c.publish_errors,
        "gateway stopped"
    );
    Ok(())
}

/// Counts a failed publish (a full reliable window, a DDS error) and logs the first and then
/// every power of two of them: the gateway drops rather than waits.
fn note<M>(health: &mut Health, robot: &str, r: Result<(), ros2_client::WriteError<M>>) {
    if let Err(e) = r {
        health.counts.publish_errors += 1;
        let n = health.counts.publish_errors;
        if n.is_power_of_two() {
            let what = match e {
                ros2_client::WriteError::WouldBlock { .. } => "the reliable send window is full".to_string(),
                e => e.to_string().chars().take(200).collect(),
            };
            warn!(robot, count = n, "could not publish on ROS 2: {what}");
        }
    }
}
