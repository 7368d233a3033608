//! `fault-bench`: kill -9 trials, timed from the kill to the robot stopping, per mode:
//! - `event`: `plant-sim run` and `controller run` sleeping on events; the controller is killed,
//!   the plant's command timeout stops the wheels;
//! - `busy-poll`: both spinning (punctual ticks: the timeout must hold without late wake-ups);
//! - `serial`: controller -> `bridge-serial` -> firmware emulator over a pseudo-terminal (the
//!   wheel setpoint is the emulator's; the bridge's command timeout stops them);
//! - `state-timeout`: the plant is killed; the controller's state timeout publishes a zero
//!   command (the bench subscribes to the robot's services and times it).
//!
//! Each trial starts the processes, lets them track for a random 1-2 s (so the kill falls at
//! any phase of the period), kills one with SIGKILL, and reads when the zero took effect. It
//! reports the kill-to-zero times against the 300 ms promise, and the timeout's own lateness:
//! how long after the timeout was due (the last command's or state's time plus the timeout) the
//! zero came. `--load N` runs N CPU-bound processes beside the system, as a busy robot computer
//! would.
//!
//! It works from an installed copy: it finds its sibling binaries next to itself (or takes
//! `--bin-dir`), uses the built-in scenario, and writes nothing but its temporary folders.
//! `cargo run --release -p system-tests --bin fault-bench -- --trials 20 --load 2`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use clap::{Parser, Subcommand};
use runtime::clock::monotonic_ns;
use system_tests::{bin, robot_id, stop_times, Csv, Proc, TempDir};

/// The default timeouts (2.5 periods of 100 ms).
const TIMEOUT_MS: f64 = 250.0;

#[derive(Parser, Debug)]
#[command(
    name = "fault-bench",
    version,
    about = "kill -9 trials: time to the zero at the wheels, and the timeouts' lateness, per mode"
)]
struct Cli {
    #[command(subcommand)]
    hog: Option<Hog>,
    /// Trials per mode.
    #[arg(long, default_value_t = 20)]
    trials: u32,
    /// Modes to run (event, busy-poll, serial, state-timeout).
    #[arg(long, value_delimiter = ',', default_value = "event,busy-poll,serial,state-timeout")]
    modes: Vec<String>,
    /// CPU-bound processes to run beside the system (0: an otherwise idle machine).
    #[arg(long, default_value_t = 0)]
    load: u32,
    /// Where the binaries are (default: next to this one, or built by cargo under cargo).
    #[arg(long)]
    bin_dir: Option<PathBuf>,
    /// Extra flags for every process (e.g. `--rt-priority 50` where supported).
    #[arg(long, allow_hyphen_values = true)]
    extra: Vec<String>,
}

#[derive(Subcommand, Debug)]
enum Hog {
    /// (internal) spin on a core until killed.
    Hog,
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// What one trial measured [ms].
struct Trial {
    to_zero: f64,
    to_rest: Option<f64>,
    /// The zero's lateness after the timeout was due.
    late: f64,
}

/// The time the last command before the zero took effect [ns], from the wheels' log.
fn last_command_ns(log: &Csv, killed_at: u64) -> Option<f64> {
    let (mono, u_ref, w_ref) = (log.f64s("mono_ns"), log.f64s("u_ref"), log.f64s("w_ref"));
    (0..mono.len())
        .filter(|&i| mono[i] < killed_at as f64 && (u_ref[i] != 0.0 || w_ref[i] != 0.0))
        .map(|i| mono[i])
        .next_back()
}

fn trial(mode: &str, k: u32, extra: &[String]) -> Result<Trial, String> {
    if mode == "state-timeout" {
        return state_timeout(k, extra);
    }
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
        other => return Err(format!("unknown mode `{other}`: use event, busy-poll, serial or state-timeout")),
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
    let log = Csv::read(&wheels);
    let t = stop_times(&log, killed_at).ok_or_else(|| "no zero setpoint after the kill".to_string())?;
    let last = last_command_ns(&log, killed_at).ok_or("no command before the kill")?;
    let late = (killed_at as f64 + t.to_zero_ms * 1e6 - last) / 1e6 - TIMEOUT_MS;
    Ok(Trial { to_zero: t.to_zero_ms, to_rest: t.to_rest_ms, late })
}

/// The plant is killed; the bench, a subscriber of the robot's services, times the controller's
/// zero command against the last state.
fn state_timeout(k: u32, extra: &[String]) -> Result<Trial, String> {
    let dir = TempDir::new("fault-state");
    let robot = robot_id(&format!("faultst{k}"));
    let extra: Vec<&str> = extra.iter().map(String::as_str).collect();
    let mut args = vec!["run", "--robot", &robot];
    args.extend_from_slice(&extra);
    let mut p = Proc::spawn("plant", &bin("plant-sim"), &args, dir.path());
    p.wait_for("plant-sim running", Duration::from_secs(30));
    let c = Proc::spawn("controller", &bin("controller"), &args, dir.path());
    c.wait_for("tracking started", Duration::from_secs(30));
    let bus = runtime::Bus::open(&robot, "fault-bench").map_err(|e| e.to_string())?;
    let states = bus.state_subscriber(64).map_err(|e| e.to_string())?;
    let cmds = bus.command_subscriber(64).map_err(|e| e.to_string())?;
    std::thread::sleep(Duration::from_millis(1000 + monotonic_ns() % 1000));
    let mut last_state = 0u64;
    while let Ok((Some(s), _)) = states.latest() {
        last_state = s.timestamp_ns;
    }
    let killed_at = monotonic_ns();
    p.kill9();
    let until = Instant::now() + Duration::from_secs(2);
    let mut zero_at = None;
    while Instant::now() < until && zero_at.is_none() {
        if let Ok((Some(s), _)) = states.latest() {
            last_state = last_state.max(s.timestamp_ns);
        }
        while let Ok(Some(cmd)) = cmds.receive() {
            if cmd.u_ref == 0.0 && cmd.w_ref == 0.0 && cmd.timestamp_ns > killed_at {
                zero_at = Some(monotonic_ns());
            }
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    drop(c);
    let zero_at = zero_at.ok_or("no zero command after the plant's kill")?;
    Ok(Trial {
        to_zero: (zero_at - killed_at) as f64 / 1e6,
        to_rest: None,
        late: (zero_at.saturating_sub(last_state)) as f64 / 1e6 - TIMEOUT_MS,
    })
}

fn hogs(n: u32) -> Vec<Child> {
    (0..n)
        .filter_map(|_| {
            Command::new(std::env::current_exe().ok()?)
                .arg("hog")
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .ok()
        })
        .collect()
}

fn stats(v: &mut [f64]) -> String {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return "-".to_string();
    }
    format!("{:.0} / {:.0} / {:.0}", v[0], v[v.len() / 2], v[v.len() - 1])
}

fn main() {
    let cli = Cli::parse();
    if cli.hog.is_some() {
        let mut x = 0u64;
        loop {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
    }
    if let Some(d) = &cli.bin_dir {
        system_tests::set_bin_dir(d.clone());
    }
    // the binaries first (under cargo: built now, not during a trial)
    let _ = bin("controller");
    let mut load = hogs(cli.load);
    println!("{} CPU-bound processes beside the system; timeouts {TIMEOUT_MS} ms", load.len());
    println!("| mode | trials | kill -> zero [ms] min / median / max | within 300 ms | worst margin to 300 ms | timeout late [ms] min / median / max | kill -> at rest [ms] |");
    println!("|---|---|---|---|---|---|---|");
    for mode in &cli.modes {
        let (mut zero, mut rest, mut late, mut failed) = (vec![], vec![], vec![], 0);
        for k in 0..cli.trials {
            match trial(mode, k, &cli.extra) {
                Ok(t) => {
                    zero.push(t.to_zero);
                    late.push(t.late);
                    rest.extend(t.to_rest);
                }
                Err(e) => {
                    eprintln!("{mode} trial {k}: {e}");
                    failed += 1;
                }
            }
        }
        let within = zero.iter().filter(|z| **z <= 300.0).count();
        let worst = zero.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let margin = if worst.is_finite() { format!("{:.0} ms", 300.0 - worst) } else { "-".into() };
        let failed = if failed > 0 { format!(" ({failed} failed)") } else { String::new() };
        println!(
            "| {mode} | {}{failed} | {} | {within} of {} | {margin} | {} | {} |",
            zero.len(),
            stats(&mut zero),
            cli.trials,
            stats(&mut late),
            stats(&mut rest)
        );
    }
    for h in &mut load {
        let _ = h.kill();
        let _ = h.wait();
    }
}
