//! `loop-bench`: measures, in one run on this machine, the state-to-command round trip through
//! the real `controller` process (busy-poll and event modes) next to a bare iceoryx2 echo of the
//! same payloads (the baseline), and the lock-step real-time factor of the 20-hour scenario.
//!
//! The harness plays the robot: it stamps a `RobotState`, publishes it, and waits for the
//! `VelocityCommand` answering it; the round trip is the time until that command is received.
//! The baseline child (`loop-bench echo`) answers each state at once without computing anything.
//! Both peers run at the same time and are measured in alternating blocks (the idle one paused
//! with SIGSTOP), so that the ratio compares them on the same machine state.
//! With two cores the harness runs on CPU 0 and the peer on CPU 1 (busy-pollers sharing a core
//! starve each other). Run it with `cargo run --release -p system-tests --bin loop-bench`.

use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use clap::{Parser, Subcommand};
use runtime::clock::monotonic_ns;
use runtime::monitor::Latency;
use runtime::Bus;
use shared_types::{RobotState, VelocityCommand};

#[derive(Parser, Debug)]
#[command(
    name = "loop-bench",
    version,
    about = "Round-trip latency of the controller process vs a bare iceoryx2 echo; lock-step real-time factor"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Cmd>,
    /// Round trips measured per configuration.
    #[arg(long, default_value_t = 20_000)]
    samples: u32,
    /// Round trips discarded first (spread over the blocks).
    #[arg(long, default_value_t = 2_000)]
    warmup: u32,
    /// Blocks per configuration: the echo and the controller are measured in alternation.
    #[arg(long, default_value_t = 20)]
    blocks: u32,
    /// Skip the 20-hour lock-step run.
    #[arg(long)]
    no_lockstep: bool,
    /// Measure only this wait mode: `busy-poll` or `event` (default: both).
    #[arg(long)]
    only: Option<String>,
    /// Run the harness and both peers under SCHED_FIFO at this priority (their `--rt-priority`).
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=99))]
    rt_priority: Option<u8>,
    /// Where the binaries are (default: next to this one, or built by cargo under cargo).
    #[arg(long)]
    bin_dir: Option<PathBuf>,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// The bare baseline: answer every state with a command at once.
    Echo {
        #[arg(long)]
        robot: String,
        #[arg(long)]
        busy_poll: bool,
        #[command(flatten)]
        rt: runtime::realtime::RtArgs,
    },
}

fn pin_self(cpu: usize) {
    // SAFETY: a zeroed cpu_set_t is valid; CPU_SET and sched_setaffinity only touch it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

/// CPUs of the machine, read once before any pinning narrows what this process sees.
fn cores() -> usize {
    static CORES: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

fn spawn_pinned(mut cmd: Command) -> Child {
    if cores() >= 2 {
        // SAFETY: pre_exec runs in the forked child before exec; it only calls async-signal-safe
        // sched_setaffinity.
        unsafe {
            cmd.pre_exec(|| {
                pin_self(1);
                Ok(())
            });
        }
    }
    cmd.stdout(Stdio::null()).stderr(Stdio::null()).spawn().expect("spawn peer")
}

fn echo(robot: &str, busy: bool) -> Result<(), Box<dyn std::error::Error>> {
    let stop = runtime::shutdown::Stop::on_signals()?;
    let bus = Bus::open(robot, "echo")?;
    let cmd_pub = bus.command_publisher()?;
    let cmd_ready = bus.command_ready_notifier()?;
    let state_sub = bus.state_subscriber(1)?;
    let state_ready = bus.state_ready_listener()?;
    let mut seq = 0;
    while !stop.requested() {
        if !busy {
            state_ready.wait(Duration::from_millis(100))?;
        }
        while let Some(s) = state_sub.receive()? {
            seq += 1;
            cmd_pub.send(VelocityCommand {
                timestamp_ns: monotonic_ns(),
                seq,
                state_seq: s.seq,
                u_ref: s.u,
                w_ref: s.w,
            })?;
            cmd_ready.notify()?;
        }
    }
    Ok(())
}

/// Plays the robot against whatever answers on one robot id.
struct Harness {
    bus: Bus,
    state_pub: runtime::bus::StatePublisher,
    state_ready: runtime::bus::Wakeup,
    cmd_sub: runtime::bus::CommandSubscriber,
    cmd_ready: runtime::bus::WakeupListener,
    seq: u64,
    session_start: u64,
}

impl Harness {
    fn connect(robot: &str) -> Result<Self, Box<dyn std::error::Error>> {
        let bus = Bus::open(robot, "bench-robot")?;
        let h = Harness {
            state_pub: bus.state_publisher()?,
            state_ready: bus.state_ready_notifier()?,
            cmd_sub: bus.command_subscriber(8)?,
            cmd_ready: bus.command_ready_listener()?,
            bus,
            seq: 0,
            session_start: monotonic_ns(),
        };
        let t = Instant::now();
        while h.bus.state_subscriber_count()? == 0 || h.bus.command_publisher_count()? == 0 {
            if t.elapsed() > Duration::from_secs(30) {
                return Err("the peer did not connect within 30 s".into());
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        std::thread::sleep(Duration::from_millis(200));
        Ok(h)
    }

    /// `warmup` round trips discarded, then `samples` recorded into `hist`.
    fn block(
        &mut self,
        busy: bool,
        warmup: u32,
        samples: u32,
        hist: &mut Latency,
    ) -> Result<(), Box<dyn std::error::Error>> {
        for k in 0..warmup + samples {
            self.seq += 1;
            let i = self.seq;
            let t0 = monotonic_ns();
            // a session that starts with the harness: the controller runs from t = 0, the same
            // law in the same regime on every run (the reference and the estimate depend on t)
            let s = RobotState {
                timestamp_ns: t0,
                seq: i,
                u: 0.1,
                session_start_ns: self.session_start,
                ..Default::default()
            };
            self.state_pub.send(s)?;
            self.state_ready.notify()?;
            let deadline = t0 + 2_000_000_000;
            'answer: loop {
                while let Some(c) = self.cmd_sub.receive()? {
                    if c.state_seq == i {
                        break 'answer;
                    }
                }
                if monotonic_ns() > deadline {
                    return Err(format!("no answer to state {i} within 2 s").into());
                }
                if !busy {
                    self.cmd_ready.wait(Duration::from_millis(10))?;
                }
            }
            if k >= warmup {
                hist.record_ns(monotonic_ns() - t0);
            }
        }
        Ok(())
    }
}

fn signal(c: &Child, sig: i32) {
    // SAFETY: signalling our own child.
    unsafe { libc::kill(c.id() as libc::pid_t, sig) };
}

/// A sibling binary: next to this one when installed, built by cargo under cargo, or in
/// `--bin-dir`.
fn sibling(name: &str) -> PathBuf {
    system_tests::bin(name)
}

fn stop_child(mut c: Child) {
    // SAFETY: signalling our own child.
    unsafe { libc::kill(c.id() as libc::pid_t, libc::SIGINT) };
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(5) {
        if let Ok(Some(_)) = c.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = c.kill();
    let _ = c.wait();
}

fn row(name: &str, h: &Latency) {
    let us = |q: f64| h.quantile_ns(q) as f64 / 1e3;
    println!(
        "{name:<34} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>10.1}",
        us(0.5),
        us(0.9),
        us(0.99),
        us(0.999),
        h.max_ns() as f64 / 1e3
    );
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cli = Cli::parse();
    if let Some(Cmd::Echo { robot, busy_poll, rt }) = &cli.command {
        if cores() >= 2 {
            pin_self(1);
        }
        rt.apply("loop-bench echo");
        return echo(robot, *busy_poll);
    }
    if let Some(d) = &cli.bin_dir {
        system_tests::set_bin_dir(d.clone());
    }
    if cores() >= 2 {
        pin_self(0);
    }
    let rt = runtime::realtime::RtArgs { rt_priority: cli.rt_priority, ..Default::default() };
    let applied = rt.apply("loop-bench");
    if let Some(w) = applied.warnings.first() {
        return Err(w.clone().into());
    }
    println!("scheduling: {}", cli.rt_priority.map_or("SCHED_OTHER".to_string(), |p| format!("SCHED_FIFO {p}")));
    let controller = sibling("controller");
    if !controller.exists() {
        return Err(
            format!("{} not found: build the workspace first (cargo build --release)", controller.display()).into()
        );
    }
    println!("state -> command round trip, {} samples after {} warm-up, {} cores", cli.samples, cli.warmup, cores());
    println!("{:<34} {:>9} {:>9} {:>9} {:>9} {:>10}", "configuration [us]", "p50", "p90", "p99", "p99.9", "max");
    for busy in [true, false] {
        let mode = if busy { "busy-poll" } else { "event" };
        if cli.only.as_deref().is_some_and(|o| o != mode) {
            continue;
        }
        // both peers run at once on the peer core; the one not being measured is paused
        // (SIGSTOP), and the two are measured in alternating blocks, so that both see the same
        // machine (the VM's load changes from second to second)
        let echo_robot = format!("bench{}-echo-{mode}", std::process::id());
        let mut cmd = Command::new(std::env::current_exe()?);
        cmd.args(["echo", "--robot", &echo_robot]);
        let ctl_robot = format!("bench{}-ctl-{mode}", std::process::id());
        let mut c2 = Command::new(&controller);
        c2.args(["run", "--robot", &ctl_robot]);
        if busy {
            cmd.arg("--busy-poll");
            c2.arg("--busy-poll");
        }
        cmd.args(rt.to_args());
        c2.args(rt.to_args());
        let echo_child = spawn_pinned(cmd);
        let ctl_child = spawn_pinned(c2);
        let run = || -> Result<(Latency, Latency, f64), Box<dyn std::error::Error>> {
            let mut he = Harness::connect(&echo_robot)?;
            let mut hc = Harness::connect(&ctl_robot)?;
            let (mut base, mut ours) = (Latency::new(), Latency::new());
            let blocks = cli.blocks.max(1);
            let per = (cli.samples / blocks).max(1);
            let warm = (cli.warmup / blocks).max(10);
            // each pair of adjacent blocks gives a ratio; their median is the run's figure
            let mut ratios = vec![];
            for _ in 0..blocks {
                let mut p50 = [0u64; 2];
                for (k, (h, hist, run_c, stop_c)) in
                    [(&mut he, &mut base, &echo_child, &ctl_child), (&mut hc, &mut ours, &ctl_child, &echo_child)]
                        .into_iter()
                        .enumerate()
                {
                    signal(stop_c, libc::SIGSTOP);
                    signal(run_c, libc::SIGCONT);
                    let mut block = Latency::new();
                    h.block(busy, warm, per, &mut block)?;
                    p50[k] = block.quantile_ns(0.5);
                    hist.merge(&block);
                }
                ratios.push(p50[1] as f64 / p50[0].max(1) as f64);
            }
            ratios.sort_by(f64::total_cmp);
            signal(&echo_child, libc::SIGCONT);
            signal(&ctl_child, libc::SIGCONT);
            Ok((base, ours, ratios[ratios.len() / 2]))
        };
        let result = run();
        signal(&echo_child, libc::SIGCONT);
        signal(&ctl_child, libc::SIGCONT);
        stop_child(echo_child);
        stop_child(ctl_child);
        let (base, ours, block_ratio) = result?;
        row(&format!("bare iceoryx2 echo, {mode}"), &base);
        row(&format!("controller process, {mode}"), &ours);
        println!(
            "{:<34} {:>9.2}x (target <= 1.3x at p50); median of the {} block pairs {:.2}x",
            format!("ratio at p50, {mode}"),
            ours.quantile_ns(0.5) as f64 / base.quantile_ns(0.5) as f64,
            cli.blocks.max(1),
            block_ratio
        );
        // the machine's own speed changes from run to run (the baseline is bimodal on this VM);
        // what the controller adds does not
        println!(
            "{:<34} {:>9.2} us",
            format!("added by the controller at p50, {mode}"),
            (ours.quantile_ns(0.5) as f64 - base.quantile_ns(0.5) as f64) / 1e3
        );
    }

    if !cli.no_lockstep {
        // the scenario is built in: an installed loop-bench needs no source tree
        let scenario = std::env::temp_dir().join(format!("loop-bench-{}-longterm.toml", std::process::id()));
        std::fs::write(&scenario, include_str!("../../../scenarios/paper-longterm.toml"))?;
        let s = shared_types::config::Scenario::load(&scenario)?;
        // busy-poll on both sides: the event wake-up (~90 us across cores) would dominate
        let robot = format!("bench{}-lockstep", std::process::id());
        let mut c = Command::new(&controller);
        c.args(["run", "--robot", &robot, "--busy-poll", "--config"]).arg(&scenario);
        let mut p = Command::new(sibling("plant-sim"));
        p.args(["run", "--lockstep", "--busy-poll", "--robot", &robot, "--config"]).arg(&scenario);
        let ctl = spawn_pinned(c);
        let t = Instant::now();
        let st = p.stdout(Stdio::null()).stderr(Stdio::null()).status();
        let wall = t.elapsed().as_secs_f64();
        stop_child(ctl);
        let st = st?;
        if !st.success() {
            return Err(format!("lock-step plant-sim failed: {st}").into());
        }
        let _ = std::fs::remove_file(&scenario);
        println!(
            "lock-step paper-longterm ({} s simulated, busy-poll): {wall:.2} s wall, real-time factor {:.0}x (target > 5000x)",
            s.duration_s,
            s.duration_s / wall
        );
    }
    Ok(())
}
