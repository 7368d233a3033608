//! `viewer`: the live view of one robot. It subscribes to the robot's services, as the recorder
//! does (a subscriber only, outside every control loop), and serves them over the Foxglove
//! WebSocket protocol with the channels of the MCAP export (`recorder::channels`): the pose
//! and the reference as `foxglove.PoseInFrame`, the reference path as `foxglove.PosesInFrame`,
//! and states, commands, telemetry (theta^), diagnostics and latency as JSON.
//!
//! Open Foxglove, "Open connection", "Foxglove WebSocket", `ws://127.0.0.1:8765`. Clients that
//! ask for the protocol's former name, `foxglove.websocket.v1` (Lichtblick, older Foxglove,
//! the ws-protocol libraries), are served too (`relay.rs`).

mod relay;

use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use clap::Parser;
use foxglove::{ChannelBuilder, RawChannel, Schema};
use recorder::channels::{channels, reference_path, Converter, Messages, PathTrace};
use recorder::record::Record;
use runtime::clock::monotonic_ns;
use runtime::monitor::Every;
use tracing::{info, warn};

/// Serves a robot live over the Foxglove WebSocket protocol.
#[derive(Parser, Debug)]
#[command(name = "viewer", version)]
struct Args {
    #[command(flatten)]
    common: runtime::cli::CommonArgs,
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// Port (Foxglove's default is 8765; 0 picks a free one).
    #[arg(long, default_value_t = 8765)]
    port: u16,
}

fn main() -> ExitCode {
    let args = runtime::cli::parse::<Args>("viewer");
    runtime::logging::init(args.common.json);
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => runtime::cli::fail("viewer", e),
    }
}

fn run(args: Args) -> Result<(), Box<dyn std::error::Error>> {
    let loaded = args.common.load()?;
    let mut topics: Vec<(&'static str, Arc<RawChannel>)> = vec![];
    for (topic, name, schema) in channels() {
        let ch = ChannelBuilder::new(topic)
            .message_encoding("json")
            .schema(Schema::new(name, "jsonschema", schema.into_bytes()))
            .build_raw()
            .map_err(|e| format!("channel {topic}: {e}"))?;
        topics.push((topic, ch));
    }
    let channel = |t: &str| topics.iter().find(|(n, _)| *n == t).map(|(_, c)| c.clone());
    let stop = runtime::shutdown::Stop::on_signals()?;
    let bus = runtime::Bus::open(&args.common.robot, "viewer")?;
    let tap = recorder::tap::Tap::open(&bus)?;
    // the public port is the relay's; the foxglove server listens on loopback behind it
    let public = std::net::TcpListener::bind((args.host.as_str(), args.port))
        .map_err(|e| format!("--host {} --port {}: cannot serve: {e}", args.host, args.port))?;
    let port = public.local_addr()?.port();
    let server = foxglove::WebSocketServer::new()
        .name(format!("pioneer {}", args.common.robot))
        .bind("127.0.0.1", 0)
        .start_blocking()
        .map_err(|e| format!("cannot start the WebSocket server on loopback: {e}"))?;
    let relayed = relay::start(public, std::net::SocketAddr::from(([127, 0, 0, 1], server.port())))?;
    info!(
        robot = bus.robot(),
        port,
        "serving the robot live: open ws://{}:{} in Foxglove (Open connection, Foxglove WebSocket)",
        args.host,
        port
    );
    // the per-message path allocates nothing once its buffers have grown to a cycle's size
    // (tests/tests/alloc.rs): records are converted as the tap hands them over, into one buffer
    // stamps on the Unix clock (Foxglove shows them as dates), mapped once at start
    let clock = recorder::channels::TimeMap::now(monotonic_ns());
    let mut conv = Converter::new(loaded.run.controller.a, clock);
    let mut msgs = Messages::with_capacity(64, 16 * 1024);
    let mut path = PathTrace::new(4096);
    let mut path_msg = Messages::with_capacity(1, 256 * 1024);
    let mut path_every = Every::new(monotonic_ns(), 1_000_000_000);
    let mut sent = 0u64;
    while !stop.requested() {
        tap.wait(Duration::from_millis(10))?;
        let now = monotonic_ns();
        msgs.clear();
        tap.drain(
            || now,
            |r| {
                if let Record::Telemetry { msg, .. } = &r {
                    path.push(msg.h_d);
                }
                conv.convert(&r, &mut msgs);
            },
        )?;
        for (topic, _, _, bytes) in msgs.iter() {
            if let Some(ch) = channel(topic) {
                ch.log(bytes);
                sent += 1;
            }
        }
        if path_every.due(now) && !path.points().is_empty() {
            path_msg.clear();
            reference_path(path.points(), now, &clock, &mut path_msg);
            for (topic, _, _, bytes) in path_msg.iter() {
                if let Some(ch) = channel(topic) {
                    ch.log(bytes);
                }
            }
        }
    }
    if server.client_count() > 0 {
        warn!(clients = server.client_count(), "stopping with clients connected");
    }
    server.stop().wait_blocking();
    use std::sync::atomic::Ordering::Relaxed;
    info!(
        messages = sent,
        sdk_clients = relayed.sdk.load(Relaxed),
        websocket_v1_clients = relayed.websocket_v1.load(Relaxed),
        refused_clients = relayed.refused.load(Relaxed),
        dropped_connections = relayed.dropped.load(Relaxed),
        "viewer stopped"
    );
    Ok(())
}
