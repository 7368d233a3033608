//! A program of another user on a robot's bus, for `tests/tests/fleet.rs`: it opens the robot's
//! state and mission services with plain iceoryx2 (our `Bus` refuses another user's bus at start,
//! before any port; a program that is not ours does not), and makes a new subscriber and mission
//! client every 200 ms, so that the robot's processes try to connect to ports whose segments they
//! may not map.
//!
//! `stranger ROBOT SECONDS`, with `PIONEER_IOX2_ROOT` the robot's root.

use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use iceoryx2_bb_system_types::path::Path;
use shared_types::mission::{MissionReply, MissionRequest};
use shared_types::RobotState;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let (robot, seconds) = match args.as_slice() {
        [_, r, s] => (r.clone(), s.parse::<f64>()?),
        _ => return Err("usage: stranger ROBOT SECONDS".into()),
    };
    let root = std::env::var("PIONEER_IOX2_ROOT")?;
    let mut config = iceoryx2::config::Config::default();
    config.global.set_root_path(&Path::new(root.trim_end_matches('/').as_bytes()).map_err(|e| format!("{e:?}"))?);
    config.global.node.directory = Path::new(format!("nodes/{robot}").as_bytes()).map_err(|e| format!("{e:?}"))?;
    let node = NodeBuilder::new().config(&config).create::<ipc::Service>().map_err(|e| format!("{e:?}"))?;
    let names = runtime::bus::ServiceNames::for_robot(&robot)?;
    let name = |n: &str| ServiceName::new(n).map_err(|e| format!("{e:?}"));
    let state = node
        .service_builder(&name(&names.state)?)
        .publish_subscribe::<RobotState>()
        .open()
        .map_err(|e| format!("open state: {e:?}"))?;
    let mission = node
        .service_builder(&name(&format!("{robot}/mission"))?)
        .request_response::<MissionRequest, MissionReply>()
        .open()
        .map_err(|e| format!("open mission: {e:?}"))?;
    let end = Instant::now() + Duration::from_secs_f64(seconds);
    let mut made = 0;
    while Instant::now() < end {
        let s = state.subscriber_builder().create().map_err(|e| format!("{e:?}"))?;
        let c = mission.client_builder().create().map_err(|e| format!("{e:?}"))?;
        let _ = s.receive();
        std::thread::sleep(Duration::from_millis(200));
        drop((s, c));
        made += 1;
    }
    println!("stranger: {made} subscribers and clients made");
    Ok(())
}
