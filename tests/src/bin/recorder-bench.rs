//! `recorder-bench`: what the flight recorder keeps up with, measured with the real `recorder`
//! process on a robot whose streams the bench publishes itself (a state, a command and a
//! telemetry sample per period, as plant-sim and the controller would).
//!
//! - Sustained: periods at a fixed rate for a few seconds; the messages written per second,
//!   the recorder's CPU (user + system time over wall time, from /proc) and its misses.
//! - Burst: the recorder stopped (SIGSTOP) while N periods go out back to back, then let go:
//!   the largest N it takes without a miss is its buffers' depth (`runtime::bus::TAP_BUFFER`).
//!
//! `cargo build --release && target/release/recorder-bench` (it finds `recorder` next to
//! itself, or `--bin-dir`).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Parser;
use runtime::clock::monotonic_ns;
use shared_types::{RobotState, Telemetry, VelocityCommand};
use system_tests::{bin, robot_id, Proc, TempDir};

#[derive(Parser, Debug)]
#[command(
    name = "recorder-bench",
    version,
    about = "The recorder's sustained rate, its CPU, and its worst burst without a miss"
)]
struct Cli {
    /// Periods per second to try, sustained.
    #[arg(long, value_delimiter = ',', default_value = "1000,10000,50000,100000")]
    rates: Vec<u64>,
    /// Seconds per sustained rate.
    #[arg(long, default_value_t = 3.0)]
    seconds: f64,
    /// Burst lengths to try [periods].
    #[arg(long, value_delimiter = ',', default_value = "1024,2048,2049,4096")]
    bursts: Vec<u64>,
    /// Where the binaries are (default: next to this one, or built by cargo under cargo).
    #[arg(long)]
    bin_dir: Option<PathBuf>,
}

/// CPU time of a process so far [s] (utime + stime).
fn cpu_s(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let f: Vec<&str> = stat.rsplit(')').next().unwrap_or("").split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // after the comm field: state is 0, utime 11, stime 12
    (ticks(11) + ticks(12)) / 100.0
}

struct Run {
    written: u64,
    missed: u64,
    cpu: f64,
    wall: f64,
}

/// The recorder's final counts: messages written and missed.
fn counts(r: &Proc) -> (u64, u64) {
    let err = r.stderr();
    let line = err.lines().rev().find(|l| l.contains("recorder stopped")).unwrap_or("").to_string();
    let num = |key: &str| -> u64 {
        let k = format!(" {key}=");
        line.find(&k).map_or(0, |i| {
            line[i + k.len()..].split(|c: char| !c.is_ascii_digit()).next().unwrap_or("0").parse().unwrap_or(0)
        })
    };
    (num("states") + num("commands") + num("telemetry"), num("states_missed") + num("commands_missed"))
}

/// Publishes `periods` periods at `rate` per second (0: back to back); `pause`: the recorder is
/// stopped while they go out.
fn run(periods: u64, rate: u64, pause: bool) -> Result<Run, String> {
    let dir = TempDir::new("recbench");
    let robot = robot_id("recbench");
    let out = dir.path().join("recording");
    let mut r =
        Proc::spawn("recorder", &bin("recorder"), &["--robot", &robot, "--out", out.to_str().unwrap()], dir.path());
    r.wait_for("recording", Duration::from_secs(20));
    let bus = runtime::Bus::open(&robot, "bench").map_err(|e| e.to_string())?;
    let (sp, sr) =
        (bus.state_publisher().map_err(|e| e.to_string())?, bus.state_ready_notifier().map_err(|e| e.to_string())?);
    let cp = bus.command_publisher().map_err(|e| e.to_string())?;
    let tp = bus.telemetry_publisher().map_err(|e| e.to_string())?;
    // the recorder's subscribers connect before the first send
    std::thread::sleep(Duration::from_millis(300));
    sp.update_connections().map_err(|e| e.to_string())?;
    if pause {
        r.signal(libc::SIGSTOP);
    }
    let cpu0 = cpu_s(r.pid());
    let t0 = Instant::now();
    for k in 1..=periods {
        let now = monotonic_ns();
        sp.send(RobotState { timestamp_ns: now, seq: k, ..Default::default() }).map_err(|e| e.to_string())?;
        cp.send(VelocityCommand { timestamp_ns: now, seq: k, state_seq: k, u_ref: 0.1, w_ref: 0.0 })
            .map_err(|e| e.to_string())?;
        tp.send(Telemetry { timestamp_ns: now, state_seq: k, ..Default::default() }).map_err(|e| e.to_string())?;
        if k % 16 == 0 {
            let _ = sr.notify();
        }
        if rate > 0 {
            let due = t0 + Duration::from_secs_f64(k as f64 / rate as f64);
            while Instant::now() < due {
                std::hint::spin_loop();
            }
        }
    }
    let _ = sr.notify();
    if pause {
        r.signal(libc::SIGCONT);
    }
    let wall = t0.elapsed().as_secs_f64();
    std::thread::sleep(Duration::from_millis(500));
    let cpu = cpu_s(r.pid()) - cpu0;
    r.interrupt();
    r.wait_exit(Duration::from_secs(15));
    // what did not reach the file, of what was sent (a lost head shows here, not as a gap)
    let (written, gaps) = counts(&r);
    let missed = (3 * periods).saturating_sub(written).max(gaps);
    Ok(Run { written, missed, cpu, wall })
}

fn main() {
    let cli = Cli::parse();
    if let Some(d) = &cli.bin_dir {
        system_tests::set_bin_dir(d.clone());
    }
    let _ = bin("recorder");
    println!("| sustained [periods/s] | messages written/s | missed | recorder CPU [% of a core] |");
    println!("|---|---|---|---|");
    for &rate in &cli.rates {
        let periods = (rate as f64 * cli.seconds) as u64;
        match run(periods, rate, false) {
            Ok(r) => println!(
                "| {rate} | {:.0} | {} | {:.1} |",
                r.written as f64 / r.wall.max(1e-9),
                r.missed,
                100.0 * r.cpu / r.wall.max(1e-9)
            ),
            Err(e) => println!("| {rate} | failed: {e} | | |"),
        }
    }
    println!();
    println!("| burst, recorder stopped [periods] | messages | written | missed |");
    println!("|---|---|---|---|");
    for &n in &cli.bursts {
        match run(n, 0, true) {
            Ok(r) => println!("| {n} | {} | {} | {} |", 3 * n, r.written, r.missed),
            Err(e) => println!("| {n} | failed: {e} | | |"),
        }
    }
    println!("(the buffers hold {} periods per stream)", runtime::bus::TAP_BUFFER);
}
