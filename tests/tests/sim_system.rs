//! The main job, `sim-system`, as a user runs it: a run that ends cleanly, a launcher killed
//! with -9 that takes its children with it, and bad input refused before anything starts.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use system_tests::{bin, robot_id, Csv, Lanes, TempDir};

/// Each test has its own robot and directory, so they run beside each other; alone: the headline run (at 10x, its figures against the experiment's).
static LANES: Lanes = Lanes::new();

/// The child pids of `pid` (Linux /proc).
fn children(pid: u32) -> Vec<u32> {
    std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children"))
        .unwrap_or_default()
        .split_whitespace()
        .filter_map(|p| p.parse().ok())
        .collect()
}

fn alive(pid: u32) -> bool {
    // a zombie (reaped by init soon) counts as gone
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| !s.rsplit(')').next().unwrap_or("").trim_start().starts_with('Z'))
        .unwrap_or(false)
}

#[test]
fn a_short_run_drives_the_robot_and_stops_cleanly() {
    let _g = LANES.beside();
    let dir = TempDir::new("sim-system");
    let robot = robot_id("simsys");
    let out = Command::new(bin("sim-system"))
        .args(["--robot", &robot, "--duration-s", "4", "--time-scale", "1", "--out"])
        .arg(dir.path())
        .env("RUST_LOG", "info")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("sent a final zero command"), "{stderr}");
    assert!(stderr.contains("robot at rest"), "{stderr}");
    assert!(!stderr.contains("no fresh command"), "a clean stop is not a lost command stream:\n{stderr}");
    let plant = Csv::read(&dir.path().join("plant.csv"));
    let (u_ref, u) = (plant.f64s("u_ref"), plant.f64s("u"));
    assert!(u_ref.iter().any(|v| *v != 0.0), "the controller drove the robot");
    assert!(u.last().unwrap().abs() < 1e-3, "at rest at the end: u = {}", u.last().unwrap());
    let ctl = Csv::read(&dir.path().join("controller.csv"));
    assert!(ctl.rows.len() > 25, "the controller answered the states: {} rows", ctl.rows.len());
}

#[test]
fn the_default_run_shows_the_headline_before_and_after_adaptation() {
    let _g = LANES.alone();
    let dir = TempDir::new("sim-system-default");
    let robot = robot_id("simsysdefault");
    let sim_system = bin("sim-system"); // before the clock: bin() may build the workspace
    let t = Instant::now();
    let out = Command::new(sim_system).args(["--robot", &robot, "--out"]).arg(dir.path()).output().unwrap();
    let wall = t.elapsed().as_secs_f64();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("200 s of `author-eight` at 10x"), "{stderr}");
    assert!(wall < 40.0, "the default run takes about 20 s: {wall:.1} s");
    // the headline is on stdout, the logs on stderr
    let window = |label: &str| -> f64 {
        let line = stdout.lines().find(|l| l.contains(label)).unwrap_or_else(|| panic!("no `{label}` line:\n{stdout}"));
        line.split(": ").nth(1).and_then(|x| x.split(' ').next()).and_then(|x| x.parse().ok()).unwrap()
    };
    // the author's figures (controller-reference.md section 4), through the processes at 10x
    let before = window("before adaptation");
    let after = window("with adaptation");
    assert!((0.16..0.23).contains(&before), "60-100 s: {before}");
    assert!(after < 0.045, "170-200 s: {after}");
    for plot in ["distance_error.png", "adaptive_path.png", "adaptive_theta.png"] {
        assert!(dir.path().join(plot).exists(), "{plot}");
        assert!(stdout.contains(plot));
    }
    let ctl = Csv::read(&dir.path().join("controller.csv"));
    let t = ctl.f64s("t");
    assert!(t[0] < 0.15, "the first state is answered: the trajectory starts at {}", t[0]);
}

#[test]
fn killing_the_launcher_stops_its_children() {
    let _g = LANES.beside();
    let dir = TempDir::new("sim-system-kill");
    let robot = robot_id("simsyskill");
    let mut launcher = Command::new(bin("sim-system"))
        .args(["--robot", &robot, "--duration-s", "60", "--time-scale", "1", "--out"])
        .arg(dir.path())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t = Instant::now();
    let kids = loop {
        let k = children(launcher.id());
        if k.len() >= 3 || t.elapsed() > Duration::from_secs(30) {
            break k;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    assert_eq!(kids.len(), 3, "recorder, controller and plant started: {kids:?}");
    std::thread::sleep(Duration::from_secs(2));
    launcher.kill().unwrap();
    launcher.wait().unwrap();
    let t = Instant::now();
    while kids.iter().any(|&k| alive(k)) && t.elapsed() < Duration::from_secs(15) {
        std::thread::sleep(Duration::from_millis(100));
    }
    for &k in &kids {
        assert!(!alive(k), "child {k} outlived the launcher killed with -9");
    }
    // they stopped cleanly: the plant braked the robot to rest
    let plant = Csv::read(&dir.path().join("plant.csv"));
    assert!(plant.f64s("u").last().unwrap().abs() < 1e-3);
}

#[test]
fn bad_input_is_refused_before_anything_starts() {
    let dir = TempDir::new("sim-system-bad");
    let missing = dir.path().join("missing.toml");
    for (args, needle) in [
        (vec!["--robot", "no spaces allowed"], "invalid robot id"),
        (vec!["--config", missing.to_str().unwrap()], "missing.toml"),
        (vec!["--duration-s", "-1"], "finite, positive"),
        (vec!["--duration-s", "0"], "finite, positive"),
        (vec!["--duration-s", "nan"], "finite, positive"),
    ] {
        let out = Command::new(bin("sim-system")).args(&args).arg("--out").arg(dir.path()).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} accepted");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
        assert!(!dir.path().join("plant.csv").exists(), "{args:?}: a process was started");
    }
}

#[test]
fn plant_sim_refuses_durations_and_timeouts_that_cannot_work() {
    for (args, needle) in [
        (vec!["run", "--duration-s", "0"], "finite, positive"),
        (vec!["run", "--duration-s", "-1"], "finite, positive"),
        (vec!["run", "--command-timeout-ms", "50"], "at least two periods"),
        (vec!["run", "--period-ms", "100", "--command-timeout-ms", "150"], "at least two periods"),
        (vec!["arcos", "--pty", "/nonexistent-dir/tty"], "--pty /nonexistent-dir/tty"),
        (vec!["arcos", "--tcp", "1.2.3.4.5:80"], "--tcp 1.2.3.4.5:80"),
    ] {
        // `arcos ...` is the emulator's own binary now
        let (b, args) = if args[0] == "arcos" { ("arcos", &args[1..]) } else { ("plant-sim", &args[..]) };
        let out = Command::new(bin(b)).args(args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
    // every binary describes itself, not its library
    for (b, words) in [
        ("sim-system", "plant-sim and controller"),
        ("experiment", "scenario"),
        ("bridge-serial", "robot link"),
        ("identify", "Identifies"),
        ("arcos", "firmware emulator"),
    ] {
        let help = String::from_utf8_lossy(&Command::new(bin(b)).arg("--help").output().unwrap().stdout).to_string();
        assert!(help.contains(words), "{b} --help:\n{help}");
    }
    let out = Command::new(bin("controller")).args(["run", "--state-timeout-ms", "20"]).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("controller: error:") && stderr.contains("at least two periods"), "{stderr}");
}

/// The paper's law on a robot with two periods of command delay winds up (theta^_2 far beyond
/// any robot's): the controller says so at run time, once, with the cause and the remedy, and
/// then in its summaries; on the author's example as shipped it says nothing of the kind.
#[test]
fn the_controller_warns_when_adaptation_leaves_the_physical_range() {
    let _g = LANES.beside();
    let run = |robot: &str, sets: &[&str]| {
        let dir = TempDir::new("sim-system-health");
        let mut cmd = Command::new(bin("sim-system"));
        cmd.args(["--robot", robot, "--duration-s", "150", "--time-scale", "10", "--no-record", "--out"])
            .arg(dir.path())
            .env("RUST_LOG", "info");
        for s in sets {
            cmd.args(["--set", s]);
        }
        let out = cmd.output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr).to_string();
        assert!(out.status.success(), "{stderr}");
        stderr
    };
    let delayed = run(
        &robot_id("simhealth"),
        &["plant.delay_periods=2", "controller.adaptation.start_s=0", "runtime.summary_every_s=2"],
    );
    let starts: Vec<&str> = delayed.lines().filter(|l| l.contains("adaptation: theta^_")).collect();
    assert_eq!(starts.len(), 1, "the finding is reported once when it starts:\n{delayed}");
    assert!(
        starts[0].contains("left the physical range") && starts[0].contains("law = \"robust\""),
        "cause and remedy named: {}",
        starts[0]
    );
    let summaries = delayed.lines().filter(|l| l.contains("mean distance error") && l.contains("warning")).count();
    assert!(summaries >= 2, "the summaries carry it while it lasts:\n{delayed}");
    // the author's example as shipped (adaptation from 100 s)
    let plain = run(&robot_id("simhealthok"), &[]);
    // (within the run: once the plant brakes at the end of its duration it ignores the commands
    // while the controller, which does not know the duration, still answers and adapts)
    let within: Vec<&str> = plain
        .lines()
        .filter(|l| l.contains("adaptation:"))
        .filter(|l| l.rsplit("seq=").next().and_then(|x| x.trim().parse::<u64>().ok()).is_none_or(|seq| seq <= 1500))
        .collect();
    assert!(within.is_empty(), "no finding on the author's example:\n{within:?}");
}
