//! `fleet-bench`: what running many robots on one host costs, measured on the real processes:
//! `sim-system --robots N` in real time (each robot its own `plant-sim run` and `controller run`
//! at the scenario's rate, the built-in author-eight's 10 Hz, and one `recorder` for all).
//!
//! For each N it reports, over the steady part of the run (from `--warmup-s` to 2 s before the
//! end):
//! - CPU per robot: the plant's and the controller's user + system time over wall time (from
//!   /proc), summed over the robots and divided by N; the recorder's and the whole tree's too;
//! - memory per robot: the proportional set size (PSS, from /proc/PID/smaps_rollup, which
//!   shares the iceoryx2 segments and the binaries' pages fairly) of a robot's two processes;
//! - the state-to-command latency the plants measured, every period of every robot in the same
//!   steady window (the plant logs' `latency_us` column), as p50, p99, p99.9 and max over all;
//! - missed deadlines: the states not answered within their period and the ticks the plants
//!   woke too late for, summed over the robots (each plant's run totals line).
//!
//! `cargo build --release && target/release/fleet-bench` (N = 1, 10, 50; 30 s each). The table
//! goes to stdout (markdown); `--json` prints one JSON object per N instead.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Parser;
use system_tests::stall_probe::StallProbe;
use system_tests::{bin, robot_id, Proc, TempDir};

#[derive(Parser, Debug)]
#[command(
    name = "fleet-bench",
    version,
    about = "CPU, memory and latency per robot for fleets of N robots on this host"
)]
struct Cli {
    /// Fleet sizes to run.
    #[arg(long, value_delimiter = ',', default_value = "1,10,50")]
    robots: Vec<u32>,
    /// Seconds of real time per fleet.
    #[arg(long, default_value_t = 30.0)]
    duration_s: f64,
    /// Seconds left out at the start (the processes starting) of the CPU figures.
    #[arg(long, default_value_t = 6.0)]
    warmup_s: f64,
    /// One JSON object per fleet instead of the markdown table.
    #[arg(long)]
    json: bool,
    /// Where the binaries are (default: next to this one, or built by cargo under cargo).
    #[arg(long)]
    bin_dir: Option<PathBuf>,
    /// Run the fleets without their recorder (`sim-system --no-record`): what the recorder adds.
    #[arg(long)]
    no_record: bool,
    /// Without the stall probes (one SCHED_FIFO 99 thread per CPU, waking every millisecond,
    /// that note the machine's own stalls: `system_tests::stall_probe`).
    #[arg(long)]
    no_probe: bool,
}

/// A probe's wake-up this late is a stall of the machine [ns].
const STALL_NS: u64 = 500_000;

/// A process of the tree: its name (`comm`) and its CPU time so far [clock ticks].
fn stat(pid: u32) -> Option<(u32, String, u64)> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let (open, close) = (s.find('(')?, s.rfind(')')?);
    let comm = s[open + 1..close].to_string();
    let f: Vec<&str> = s[close + 1..].split_whitespace().collect();
    // after the comm field: state 0, ppid 1, utime 11, stime 12
    let num = |i: usize| f.get(i).and_then(|v| v.parse::<u64>().ok());
    Some((num(1)? as u32, comm, num(11)? + num(12)?))
}

/// The processes under `root` (itself included): pid -> (name, CPU ticks).
fn tree(root: u32) -> HashMap<u32, (String, u64)> {
    let mut all = HashMap::new();
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        if let Some(pid) = e.file_name().to_str().and_then(|n| n.parse::<u32>().ok()) {
            if let Some((ppid, comm, ticks)) = stat(pid) {
                all.insert(pid, (ppid, comm, ticks));
            }
        }
    }
    let mut out = HashMap::new();
    let mut frontier = vec![root];
    while let Some(p) = frontier.pop() {
        if let Some((_, comm, ticks)) = all.get(&p) {
            out.insert(p, (comm.clone(), *ticks));
        }
        frontier.extend(all.iter().filter(|(_, v)| v.0 == p).map(|(k, _)| *k));
    }
    out
}

/// PSS of a process [kB].
fn pss_kb(pid: u32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/smaps_rollup")).unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("Pss:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

/// The `q` quantile of `sorted` (NaN when empty).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted.get(((sorted.len() as f64 * q) as usize).min(sorted.len().saturating_sub(1))).copied().unwrap_or(f64::NAN)
}

fn clock_ticks() -> f64 {
    // SAFETY: sysconf has no preconditions.
    let t = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if t > 0 {
        t as f64
    } else {
        100.0
    }
}

#[derive(Debug, Default)]
struct Fleet {
    n: u32,
    robot_cpu_pct: f64,
    recorder_cpu_pct: f64,
    total_cpu_pct: f64,
    robot_pss_mb: f64,
    total_pss_mb: f64,
    p50_us: f64,
    p99_us: f64,
    p999_us: f64,
    max_us: f64,
    plants_reporting: usize,
    answers: usize,
    /// States of the steady window not answered within their period.
    steady_unanswered: u64,
    states: u64,
    unanswered: u64,
    missed_ticks: u64,
    exit: Option<i32>,
    /// The latency's p99 and max over the answers no stall of the machine overlapped.
    clear_p99_us: f64,
    clear_max_us: f64,
    /// Answers a stall overlapped.
    in_stall: usize,
    /// The stall probes' total late time [s] and longest stall [ms] over the steady window.
    stalled_s: f64,
    longest_stall_ms: f64,
    probe_fifo: bool,
}

/// The plants' run totals from the launcher's (JSON-lines) stderr: one stats object each.
fn run_totals(stderr: &str) -> Vec<serde_json::Value> {
    stderr
        .lines()
        .filter(|l| l.starts_with('{'))
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| v.get("stats").filter(|s| s.is_object()).cloned())
        .filter(|s: &serde_json::Value| s["scope"] == "run")
        .collect()
}

fn measure(n: u32, cli: &Cli) -> Result<Fleet, String> {
    let dir = TempDir::new("fleet");
    let robot = robot_id(&format!("fleet{n}"));
    let out = dir.path().join("out");
    let (d, robots) = (cli.duration_s.to_string(), n.to_string());
    let mut args = vec![
        "--robot",
        &robot,
        "--robots",
        &robots,
        "--time-scale",
        "1",
        "--duration-s",
        &d,
        "--json",
        "--out",
        out.to_str().unwrap(),
    ];
    if cli.no_record {
        args.push("--no-record");
    }
    let mut sys = Proc::spawn("sim-system", &bin("sim-system"), &args, dir.path());
    let (t0, mono0) = (Instant::now(), runtime::clock::monotonic_ns());
    let (from, to) = (cli.warmup_s, (cli.duration_s - 2.0).max(cli.warmup_s + 1.0));
    std::thread::sleep(Duration::from_secs_f64(from));
    let (a, ta) = (tree(sys.pid()), t0.elapsed().as_secs_f64());
    let probe = (!cli.no_probe).then(|| StallProbe::start(STALL_NS));
    std::thread::sleep(Duration::from_secs_f64((to - ta).max(1.0)));
    let (b, tb) = (tree(sys.pid()), t0.elapsed().as_secs_f64());
    let stalls = probe.map(StallProbe::stop);
    let pss: HashMap<u32, u64> = b.keys().map(|&p| (p, pss_kb(p))).collect();
    let exit = sys.wait_exit(Duration::from_secs_f64(cli.duration_s * 3.0 + 60.0)).and_then(|s| s.code());
    let hz = clock_ticks();
    let wall = tb - ta;
    let cpu = |names: &[&str]| -> f64 {
        let ticks: u64 = b
            .iter()
            .filter(|(_, (c, _))| names.is_empty() || names.contains(&c.as_str()))
            .map(|(p, (_, t1))| t1 - a.get(p).map_or(*t1, |x| x.1.min(*t1)))
            .sum();
        100.0 * ticks as f64 / hz / wall
    };
    let mem = |names: &[&str]| -> f64 {
        let kb: u64 =
            b.iter().filter(|(_, (c, _))| names.is_empty() || names.contains(&c.as_str())).map(|(p, _)| pss[p]).sum();
        kb as f64 / 1024.0
    };
    let robots = ["plant-sim", "controller"];
    let mut f = Fleet {
        n,
        robot_cpu_pct: cpu(&robots) / n as f64,
        recorder_cpu_pct: cpu(&["recorder"]),
        total_cpu_pct: cpu(&[]),
        robot_pss_mb: mem(&robots) / n as f64,
        total_pss_mb: mem(&[]),
        exit,
        ..Fleet::default()
    };
    let totals = run_totals(&sys.stderr());
    let (mut lat, mut clear) = (vec![], vec![]);
    for i in 0..n {
        let log = system_tests::Csv::read(&out.join(format!("{robot}-{i}")).join("plant.csv"));
        let (l, at, seq) = (log.col("latency_us"), log.col("mono_ns"), log.col("state_seq"));
        let (from_ns, to_ns) = (mono0 + (ta * 1e9) as u64, mono0 + (tb * 1e9) as u64);
        let mut last_seq = None;
        for r in &log.rows {
            // a stretch's second row (its command went stale) repeats the state's seq
            let first = last_seq != Some(&r[seq]);
            last_seq = Some(&r[seq]);
            let steady = r[at].parse::<u64>().is_ok_and(|t| (from_ns..to_ns).contains(&t));
            match (steady && first, r[l].parse::<f64>()) {
                (true, Ok(v)) => {
                    lat.push(v);
                    let from = r[at].parse::<u64>().unwrap_or(0);
                    if !stalls.as_ref().is_some_and(|s| s.overlaps(from, from + (v * 1e3) as u64)) {
                        clear.push(v);
                    }
                }
                (true, Err(_)) => f.steady_unanswered += 1,
                _ => {}
            }
        }
    }
    lat.sort_by(f64::total_cmp);
    let q = |q| quantile(&lat, q);
    (f.p50_us, f.p99_us, f.p999_us) = (q(0.5), q(0.99), q(0.999));
    f.max_us = lat.last().copied().unwrap_or(f64::NAN);
    f.answers = lat.len();
    clear.sort_by(f64::total_cmp);
    (f.clear_p99_us, f.clear_max_us) = (quantile(&clear, 0.99), clear.last().copied().unwrap_or(f64::NAN));
    f.in_stall = lat.len() - clear.len();
    if let Some(s) = &stalls {
        (f.stalled_s, f.longest_stall_ms) = s.summary();
        f.probe_fifo = s.fifo;
    }
    let sum = |k: &str| totals.iter().map(|s| s[k].as_u64().unwrap_or(0)).sum::<u64>();
    f.plants_reporting = totals.len();
    (f.states, f.unanswered, f.missed_ticks) = (sum("states"), sum("unanswered"), sum("missed_ticks"));
    if totals.len() != n as usize {
        return Err(format!(
            "{} of {n} plants reported their run totals (sim-system exit {exit:?}); stderr ends:\n{}",
            totals.len(),
            sys.stderr().lines().rev().take(10).collect::<Vec<_>>().join("\n")
        ));
    }
    Ok(f)
}

fn main() {
    let cli = Cli::parse();
    if let Some(d) = &cli.bin_dir {
        system_tests::set_bin_dir(d.clone());
    }
    let _ = bin("sim-system");
    if !cli.json {
        println!(
            "| robots | CPU per robot [% of a core] | recorder CPU [%] | all CPU [%] | PSS per robot [MB] | all PSS [MB] | latency p50 / p99 / p99.9 / max [us] | answers | unanswered (steady / whole run) | missed ticks | outside the machine's stalls: p99 / max [us] (answers in a stall) | stalled [s] / longest [ms] |"
        );
        println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    }
    for &n in &cli.robots {
        match measure(n, &cli) {
            Ok(f) if cli.json => println!(
                "{}",
                serde_json::json!({
                    "robots": f.n, "cpu_per_robot_pct": f.robot_cpu_pct, "recorder_cpu_pct": f.recorder_cpu_pct,
                    "total_cpu_pct": f.total_cpu_pct, "pss_per_robot_mb": f.robot_pss_mb, "total_pss_mb": f.total_pss_mb,
                    "latency_p50_us": f.p50_us, "latency_p99_us": f.p99_us, "latency_p999_us": f.p999_us,
                    "latency_max_us": f.max_us, "states": f.states, "answers": f.answers,
                    "steady_unanswered": f.steady_unanswered, "unanswered": f.unanswered,
                    "missed_ticks": f.missed_ticks, "exit": f.exit,
                    "clear_latency_p99_us": f.clear_p99_us, "clear_latency_max_us": f.clear_max_us,
                    "answers_in_stall": f.in_stall, "stalled_s": f.stalled_s,
                    "longest_stall_ms": f.longest_stall_ms, "probe_fifo": f.probe_fifo,
                })
            ),
            Ok(f) => {
                if !f.probe_fifo && !cli.no_probe {
                    eprintln!("fleet-bench: SCHED_FIFO refused to the stall probes: their late wake-ups include their own scheduling");
                }
                println!(
                "| {} | {:.2} | {:.2} | {:.1} | {:.1} | {:.0} | {:.0} / {:.0} / {:.0} / {:.0} | {} | {} / {} | {} | {:.0} / {:.0} ({}) | {:.2} / {:.1} |",
                f.n,
                f.robot_cpu_pct,
                f.recorder_cpu_pct,
                f.total_cpu_pct,
                f.robot_pss_mb,
                f.total_pss_mb,
                f.p50_us,
                f.p99_us,
                f.p999_us,
                f.max_us,
                f.answers,
                f.steady_unanswered,
                f.unanswered,
                f.missed_ticks,
                f.clear_p99_us,
                f.clear_max_us,
                f.in_stall,
                f.stalled_s,
                f.longest_stall_ms
            )
            }
            Err(e) => println!("| {n} | failed: {e} |"),
        }
    }
    if !cli.json {
        println!("(latency: state published to its answer received, every answered period of every robot in the steady window; a stall: a SCHED_FIFO 99 probe thread on a CPU woke over 0.5 ms late)");
    }
}
