//! Lock-step: state k is published only after the command answering state k-1 arrived; simulated
//! time advances one period per exchange, as fast as the two processes go. The same `Plant` and
//! `Controller` steps as the in-process runner, with the same timestamps (k * period), give the
//! same numbers bit for bit.

use std::time::{Duration, Instant};

use runtime::Bus;
use shared_types::config::WaitMode;
use tracing::{info, warn};

use crate::{Parts, Settings};

pub fn run(
    bus: &Bus,
    parts: Parts,
    s: &Settings,
    stop: &runtime::shutdown::Stop,
) -> Result<(), Box<dyn std::error::Error>> {
    let Parts { mut plant, state_pub, state_ready, records_ready, cmd_sub, cmd_ready, mut log } = parts;

    let duration = s.duration_s.unwrap_or(s.loaded.scenario.duration_s);
    let n = (duration / s.period_s).round() as u64;
    let period_ns = (s.period_s * 1e9).round() as u64;

    info!(robot = bus.robot(), periods = n, "lock-step: waiting for a controller");
    while bus.state_subscriber_count()? == 0 || bus.command_publisher_count()? == 0 {
        if stop.requested() {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let started = Instant::now();
    'run: for k in 0..=n {
        let now_ns = k * period_ns;
        let state = plant.measure(now_ns);
        let true_state = *plant.true_state();
        state_pub.send(state)?;
        state_ready.notify()?;
        let waiting_since = Instant::now();
        let mut warned = false;
        let cmd = loop {
            if let Some(c) = std::iter::from_fn(|| cmd_sub.receive().transpose()).find(|c| match c {
                Ok(c) => c.state_seq == state.seq,
                Err(_) => true,
            }) {
                break c?;
            }
            if stop.requested() {
                break 'run;
            }
            // a controller that joins now gets the state it must answer
            state_pub.update_connections()?;
            if !warned && waiting_since.elapsed() > Duration::from_secs(5) {
                warn!(state = state.seq, "lock-step: no answer to state {} for 5 s; still waiting", state.seq);
                warned = true;
            }
            match s.wait {
                WaitMode::Event => {
                    cmd_ready.wait(Duration::from_millis(100))?;
                }
                WaitMode::BusyPoll => std::hint::spin_loop(),
            }
        };
        // the tools, once the answer is in
        records_ready.notify()?;
        if let Some(l) = &mut log {
            l.row(now_ns as f64 * 1e-9, state.seq, &true_state, &cmd, now_ns, None)?;
        }
        if k < n {
            plant.step(s.period_s, &cmd);
        }
    }
    if let Some(l) = log {
        l.close()?;
    }
    let wall = started.elapsed().as_secs_f64();
    info!(
        periods = n,
        wall_s = wall,
        real_time_factor = duration / wall,
        "lock-step run done: {duration} s simulated in {wall:.3} s ({:.0}x real time)",
        duration / wall
    );
    // A tool beside the controller (a recorder) takes its states out of this process's segment,
    // which goes with the process: keep it a while for a tool that has not run yet. A busy-poll
    // run of the 200 s eight takes ~50 ms, while the two loops spin on both cores and a
    // normal-priority recorder may wait that long for one; its states were then lost, all of
    // them (`recorder.rs` `a_lockstep_run_is_recorded_without_a_miss_and_replays_bit_identically`,
    // 1 run in 3 on this VM).
    if bus.state_subscriber_count()? > 1 {
        std::thread::sleep(LINGER);
    }
    Ok(())
}

/// How long the state publisher stays after a lock-step run when a tool listens beside the
/// controller.
const LINGER: Duration = Duration::from_millis(500);
