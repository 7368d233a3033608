//! `fault-bench`: kill -9 trials of the controller, timed from the kill to the zero setpoint on
//! the wheels and to the robot at rest, per mode:
//! - `event`: `plant-sim run` and `controller run` sleeping on events;
//! - `busy-poll`: both spinning (punctual ticks: the timeout must hold without late wake-ups);
//! - `serial`: controller -> `bridge-serial` -> firmware emulator over a pseudo-terminal (the
//!   wheel setpoint is the emulator's).
//!
//! Each trial starts the processes, lets them track for a random 1-2 s (so the kill falls at
//! any phase of the period), kills the controller with SIGKILL, and reads the wheels' log
//! (`mono_ns`: when each setpoint took effect). Run it with
//! `cargo run --release -p system-tests --bin fault-bench -- --trials 20`.

use std::path::Path;
use std::time::Duration;

use clap::Parser;
use runtime::clock::monotonic_ns;
use system_tests::{bin, robot_id, stop_times, Csv, Proc, StopTimes, TempDir};

#[derive(Parser, Debug)]
#[command(about = "kill -9 of the controller: time to the zero setpoint at the wheels and to rest, per mode")]
struct Cli {
    /// Trials per mode.
    #[arg(long, default_value_t = 20)]
    trials: u32,
    /// Modes to run (event, busy-poll, serial).
    #[arg(long, value_delimiter = ',', default_value = "event,busy-poll,serial")]
    modes: Vec<String>,
    /// Extra flags for every process (e.g. `--rt-priority 50` where supported).
    #[arg(long, allow_hyphen_values = true)]
    extra: Vec<String>,
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// One trial in `mode`; the stop times, or why it failed.
fn trial(mode: &str, k: u32, extra: &[String]) -> Result<StopTimes, String> {
    let dir = TempDir::new(&format!("fault-{mode}"));
    let robot = robot_id(&format!("fault{k}"));
    let wheels = dir.path().join("wheels.csv");
    let extra: Vec<&str> = extra.iter().map(String::as_str).collect();
    let busy: &[&str] = if mode == "busy-poll" { &["--busy-poll"] } else { &[] };
    let mut procs: Vec<Proc> = vec![];
    match mode {
        "event" | "busy-poll" => {
            let mut args = vec!["run", "--robot", &robot, "--log", s(&wheels)];
            args.extend_from_slice(busy);
            args.extend_from_slice(&extra);
            procs.push(Proc::spawn("plant", &bin("plant-sim"), &args, dir.path()));
        }
        "serial" => {
            let tty = dir.path().join("tty");
            let e = Proc::spawn(
                "emulator",
                &bin("arcos"),
                &["--motion", "paper", "--pty", s(&tty), "--log", s(&wheels)],
                dir.path(),
            );
            e.wait_for("firmware emulator", Duration::from_secs(20));
            procs.push(e);
            let mut args = vec!["run", "--robot", &robot, "--pty", s(&tty)];
            args.extend_from_slice(&extra);
            procs.push(Proc::spawn("bridge", &bin("bridge-serial"), &args, dir.path()));
        }
        other => return Err(format!("unknown mode `{other}`: use event, busy-poll or serial")),
    }
    let mut args = vec!["run", "--robot", &robot];
    args.extend_from_slice(busy);
    args.extend_from_slice(&extra);
    let mut c = Proc::spawn("controller", &bin("controller"), &args, dir.path());
    c.wait_for("tracking started", Duration::from_secs(30));
    // a random phase: 1-2 s of tracking, from the clock's low bits
    std::thread::sleep(Duration::from_millis(1000 + monotonic_ns() % 1000));
    let killed_at = monotonic_ns();
    c.kill9();
    std::thread::sleep(Duration::from_millis(3500));
    for p in procs.iter().rev() {
        p.interrupt();
    }
    for p in procs.iter_mut().rev() {
        p.wait_exit(Duration::from_secs(15));
    }
    stop_times(&Csv::read(&wheels), killed_at).ok_or_else(|| "no zero setpoint after the kill".to_string())
}

fn main() {
    let cli = Cli::parse();
    println!("| mode | trials | kill -> zero at the wheels [ms] min / median / max | within 300 ms | kill -> at rest [ms] min / median / max |");
    println!("|---|---|---|---|---|");
    for mode in &cli.modes {
        let mut zero = vec![];
        let mut rest = vec![];
        let mut failed = 0;
        for k in 0..cli.trials {
            match trial(mode, k, &cli.extra) {
                Ok(t) => {
                    zero.push(t.to_zero_ms);
                    rest.push(t.to_rest_ms.unwrap_or(f64::INFINITY));
                }
                Err(e) => {
                    eprintln!("{mode} trial {k}: {e}");
                    failed += 1;
                }
            }
        }
        let stats = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            if v.is_empty() {
                return "-".to_string();
            }
            format!("{:.0} / {:.0} / {:.0}", v[0], v[v.len() / 2], v[v.len() - 1])
        };
        let within = zero.iter().filter(|z| **z <= 300.0).count();
        println!(
            "| {mode} | {}{} | {} | {within} of {} | {} |",
            zero.len(),
            if failed > 0 { format!(" ({failed} failed)") } else { String::new() },
            stats(&mut zero),
            cli.trials,
            stats(&mut rest)
        );
    }
}
