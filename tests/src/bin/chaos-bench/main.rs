//! `chaos-bench`: whether what other processes do on a robot's bus can stall its loops (issue
//! 28). One robot runs in real time (`plant-sim run --period-ms 10` and `controller run`,
//! following the built-in scenario's eight; by default as the installed units run them:
//! `--rt-priority 80` / `70`, `--cpu 1`, `--mlock`) and, in interleaved phases of equal length,
//! nothing else happens (quiet) or a storm of bystanders does (`storm.rs`):
//!
//! - `mission status` every 50 ms;
//! - a `recorder` and a `viewer` started and stopped (SIGINT) every second;
//! - a Foxglove client connecting to a standing viewer and leaving at 20 Hz;
//! - a `mission status` SIGSTOPped 1-20 ms after it started (in the middle of connecting) every
//!   second, left stopped 2 s, then killed;
//! - a `mission status` killed with -9 2-40 ms after it started (mid-request) every 200 ms;
//! - a `mission status` of another user (`nobody`, through `setpriv`; root only) every second:
//!   refused at start;
//! - 1000 mission requests per second from one client.
//!
//! For each phase it reports, from the plant's log (every period it published a state): the
//! periods, those not answered within their period, and the state-to-command latency's p50 /
//! p99 / max; for the storms, the ratio of their p99 to the quiet phases' p99 in the same run,
//! and the bystander events just before the storms' slowest periods.
//! Target (issue 28): no unanswered period, the storms' p99 within 1.5x of the quiet phases'.
//!
//! `cargo build --release && target/release/chaos-bench` (3 rounds of 10 s quiet + 10 s storm);
//! `--json` prints one JSON object (the test's short version reads it).

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::Arc;
use std::time::{Duration, Instant};

use clap::Parser;
use system_tests::{bin, robot_id, Csv, Proc, TempDir};

#[derive(Parser, Debug)]
#[command(
    name = "chaos-bench",
    version,
    about = "A robot's loops in quiet phases and in storms of bystanders on its bus"
)]
struct Cli {
    /// Seconds per phase.
    #[arg(long, default_value_t = 10.0)]
    phase_s: f64,
    /// Rounds of one quiet phase and one storm.
    #[arg(long, default_value_t = 3)]
    rounds: u32,
    /// The plant's period [ms] (the controller answers each state): 10 ms gives a phase of 10 s
    /// a thousand periods, enough for a p99 that is not one period's luck.
    #[arg(long, default_value_t = 10.0)]
    period_ms: f64,
    /// Seconds before the first phase (the processes starting).
    #[arg(long, default_value_t = 4.0)]
    warmup_s: f64,
    /// Run the robot's processes at normal priority, unpinned (default: SCHED_FIFO on CPU 1,
    /// memory locked, as `deploy/pioneer.env.example` has it).
    #[arg(long)]
    no_rt: bool,
    /// With the real-time options, leave out `--mlock`.
    #[arg(long)]
    no_mlock: bool,
    /// Which bystanders storm (default: all): status, recorder-viewer, client, sigstop, kill,
    /// outsider, flood; one at a time finds which of them a tail comes from. Not in the default:
    /// viewer or recorder, one standing for the storm (no clients); cpu, a thread that burns CPU 0 half the time and touches nothing of the robot's (what
    /// any load on the other core does to the loops on this VM).
    #[arg(long, value_delimiter = ',', default_value = "status,recorder-viewer,client,sigstop,kill,outsider,flood")]
    bystanders: Vec<String>,
    /// Keep the robot's logs (plant.csv, controller.csv) and the bystanders' events there.
    #[arg(long)]
    keep: Option<PathBuf>,
    /// One JSON object instead of the markdown table.
    #[arg(long)]
    json: bool,
    /// Where the binaries are (default: next to this one, or built by cargo under cargo).
    #[arg(long)]
    bin_dir: Option<PathBuf>,
}

mod storm;
use storm::{storm, Counts};

/// One phase's figures.
#[derive(Debug, Clone, Default)]
struct Phase {
    storm: bool,
    from_ns: u64,
    to_ns: u64,
    periods: u64,
    unanswered: u64,
    lat: Vec<f64>,
    /// When each of `lat` was published (monotonic ns).
    at: Vec<u64>,
}

impl Phase {
    fn q(&self, q: f64) -> f64 {
        let mut l = self.lat.clone();
        l.sort_by(f64::total_cmp);
        l.get(((l.len() as f64 * q) as usize).min(l.len().saturating_sub(1))).copied().unwrap_or(f64::NAN)
    }
    fn max(&self) -> f64 {
        self.lat.iter().copied().fold(f64::NAN, f64::max)
    }
    fn merged(phases: &[Phase], storm: bool) -> Phase {
        let mut m = Phase { storm, ..Phase::default() };
        for p in phases.iter().filter(|p| p.storm == storm) {
            (m.periods, m.unanswered) = (m.periods + p.periods, m.unanswered + p.unanswered);
            m.lat.extend(&p.lat);
            m.at.extend(&p.at);
        }
        m
    }
}

/// Every period of the plant's log that falls in a phase.
fn read_phases(log: &Csv, phases: &mut [Phase]) {
    let (l, at, seq) = (log.col("latency_us"), log.col("mono_ns"), log.col("state_seq"));
    let mut last_seq = None;
    for r in &log.rows {
        // a stretch's second row (its command went stale) repeats the state's seq
        let first = last_seq != Some(&r[seq]);
        last_seq = Some(&r[seq]);
        let Ok(t) = r[at].parse::<u64>() else { continue };
        let Some(p) = phases.iter_mut().find(|p| (p.from_ns..p.to_ns).contains(&t)) else { continue };
        if !first {
            continue;
        }
        p.periods += 1;
        match r[l].parse::<f64>() {
            Ok(v) => {
                p.lat.push(v);
                p.at.push(t);
            }
            Err(_) => p.unanswered += 1,
        }
    }
}

/// The storms' periods slower than `over` [us], and the bystander events in the 30 ms before
/// each, by kind (a spike with none is the VM's or the robot's own).
fn tail(storms: &Phase, over: f64, events: &[(u64, &'static str)]) -> serde_json::Value {
    let mut by_kind = std::collections::BTreeMap::<&str, u64>::new();
    let mut spikes = 0;
    for (&v, &t) in storms.lat.iter().zip(&storms.at) {
        if v <= over {
            continue;
        }
        spikes += 1;
        let near: std::collections::BTreeSet<&str> =
            events.iter().filter(|(e, _)| *e <= t && t - *e < 30_000_000).map(|(_, k)| *k).collect();
        if near.is_empty() {
            *by_kind.entry("none").or_default() += 1;
        }
        for k in near {
            *by_kind.entry(k).or_default() += 1;
        }
    }
    serde_json::json!({"over_us": over, "periods": spikes, "events_in_the_30_ms_before": by_kind})
}

fn main() {
    let cli = Cli::parse();
    if let Some(d) = &cli.bin_dir {
        system_tests::set_bin_dir(d.clone());
    }
    let _ = bin("sim-system");
    let dir = TempDir::new("chaos");
    let robot = robot_id("chaos");
    let out = dir.path().join("out");
    let total = cli.warmup_s + 2.0 * cli.rounds as f64 * cli.phase_s + 3.0;
    let d = total.to_string();
    std::fs::create_dir_all(&out).expect("the output folder");
    let (plant_log, ctl_log) = (out.join("plant.csv"), out.join("controller.csv"));
    let rt = |prio: &'static str| match (cli.no_rt, cli.no_mlock) {
        (true, _) => vec![],
        (false, true) => vec!["--rt-priority", prio, "--cpu", "1"],
        (false, false) => vec!["--rt-priority", prio, "--cpu", "1", "--mlock"],
    };
    let period = cli.period_ms.to_string();
    let mut args = vec![
        "run",
        "--robot",
        &robot,
        "--time-scale",
        "1",
        "--period-ms",
        &period,
        "--duration-s",
        &d,
        "--json",
        "--log",
    ];
    args.push(plant_log.to_str().unwrap());
    args.extend(rt("80"));
    let mut plant = Proc::spawn("plant-sim", &bin("plant-sim"), &args, dir.path());
    let mut args = vec!["run", "--robot", &robot, "--json", "--log", ctl_log.to_str().unwrap()];
    args.extend(rt("70"));
    let mut ctl = Proc::spawn("controller", &bin("controller"), &args, dir.path());
    std::thread::sleep(Duration::from_secs_f64(cli.warmup_s));
    let counts = Arc::new(Counts::default());
    let mut phases = vec![];
    for round in 0..cli.rounds {
        for is_storm in [false, true] {
            let from_ns = runtime::clock::monotonic_ns();
            let end = Instant::now() + Duration::from_secs_f64(cli.phase_s);
            if is_storm {
                storm(&robot, dir.path(), end, &counts, round, &cli.bystanders);
            }
            std::thread::sleep(end.saturating_duration_since(Instant::now()));
            phases.push(Phase { storm: is_storm, from_ns, to_ns: runtime::clock::monotonic_ns(), ..Phase::default() });
        }
    }
    let exit = plant.wait_exit(Duration::from_secs_f64(total + 60.0)).and_then(|s| s.code());
    ctl.interrupt();
    let _ = ctl.wait_exit(Duration::from_secs(10));
    let log_path = plant_log;
    if !log_path.exists() {
        eprintln!("chaos-bench: no plant log at {} (plant-sim exit {exit:?}):\n{}", log_path.display(), plant.stderr());
        std::process::exit(1);
    }
    let warnings: Vec<String> = [&plant, &ctl]
        .iter()
        .flat_map(|p| p.stderr().lines().filter(|l| l.contains("\"WARN\"")).map(str::to_string).collect::<Vec<_>>())
        .collect();
    read_phases(&Csv::read(&log_path), &mut phases);
    if let Some(keep) = &cli.keep {
        let _ = std::fs::create_dir_all(keep);
        for f in ["plant.csv", "controller.csv"] {
            let _ = std::fs::copy(out.join(f), keep.join(f));
        }
        let events = counts.events.lock().map(|e| e.clone()).unwrap_or_default();
        let text: String = events.iter().map(|(t, k)| format!("{t},{k}\n")).collect();
        let _ = std::fs::write(keep.join("events.csv"), format!("mono_ns,event\n{text}"));
        let bounds: String = phases.iter().map(|p| format!("{},{},{}\n", p.from_ns, p.to_ns, p.storm)).collect();
        let _ = std::fs::write(keep.join("phases.csv"), format!("from_ns,to_ns,storm\n{bounds}"));
    }
    let (q, s) = (Phase::merged(&phases, false), Phase::merged(&phases, true));
    let tail = tail(&s, 3.0 * q.q(0.99), &counts.events.lock().map(|e| e.clone()).unwrap_or_default());
    let c = |a: &AtomicU64| a.load(Relaxed);
    let bystanders = serde_json::json!({
        "status_runs": c(&counts.status_runs), "status_ok": c(&counts.status_ok),
        "recorders": c(&counts.recorders), "viewers": c(&counts.viewers),
        "clients": c(&counts.clients), "clients_upgraded": c(&counts.clients_upgraded),
        "stopped": c(&counts.stopped), "killed": c(&counts.killed),
        "outsider_runs": c(&counts.outsider_runs), "outsider_refused": c(&counts.outsider_refused),
        "flood_sent": c(&counts.flood_sent), "flood_failed": c(&counts.flood_failed),
        "state_listeners_max": c(&counts.state_listeners_max),
    });
    let figures = |p: &Phase| serde_json::json!({"periods": p.periods, "unanswered": p.unanswered, "p50_us": p.q(0.5), "p99_us": p.q(0.99), "max_us": p.max()});
    if cli.json {
        let each: Vec<_> = phases.iter().map(|p| (if p.storm { "storm" } else { "quiet" }, figures(p))).collect();
        println!(
            "{}",
            serde_json::json!({
                "quiet": figures(&q), "storm": figures(&s), "p99_ratio": s.q(0.99) / q.q(0.99),
                "phases": each, "bystanders": bystanders, "tail": tail, "exit": exit, "rt": !cli.no_rt,
                "warnings": warnings,
            })
        );
        return;
    }
    println!("| phase | periods | unanswered | latency p50 / p99 / max [us] | p99 / quiet p99 |");
    println!("|---|---|---|---|---|");
    let row = |name: String, p: &Phase| {
        println!(
            "| {name} | {} | {} | {:.0} / {:.0} / {:.0} | {:.2} |",
            p.periods,
            p.unanswered,
            p.q(0.5),
            p.q(0.99),
            p.max(),
            p.q(0.99) / q.q(0.99)
        )
    };
    for (i, p) in phases.iter().enumerate() {
        row(format!("{} {}", if p.storm { "storm" } else { "quiet" }, i / 2 + 1), p);
    }
    row("all quiet".into(), &q);
    row("all storms".into(), &s);
    println!("bystanders: {bystanders}");
    println!("tail: {tail}");
    for w in &warnings {
        println!("warning from the robot's processes: {w}");
    }
    println!(
        "(robot {}; plant-sim exit {exit:?}; latency: state published to its answer received, as the plant logs it)",
        if cli.no_rt { "at normal priority" } else { "SCHED_FIFO on CPU 1" }
    );
}
