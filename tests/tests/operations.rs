//! Operations as an operator meets them: every binary names itself and fails in one style with
//! the README's exit codes; help texts say the real defaults; a robot id whose role is taken is
//! refused before anything starts, naming the holder; any scenario key can be set from the
//! command line; and the main job tells the truth on a busy host.

use std::process::{Command, Output, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use runtime::cli::{EXIT_ERROR, EXIT_PEER, EXIT_UNREACHABLE, TIMEOUT_PERIODS};
use system_tests::{bin, robot_id, Csv, Proc, TempDir};

static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// Every binary a user runs, with the subcommand that takes the run options.
const BINARIES: &[(&str, &[&str])] = &[
    ("controller", &["run"]),
    ("mission", &["status"]),
    ("plant-sim", &["run"]),
    ("bridge-serial", &["run"]),
    ("arcos", &[]),
    ("experiment", &[]),
    ("identify", &[]),
    ("sim-system", &[]),
    ("robot-system", &[]),
    ("recorder", &[]),
    ("replay", &[]),
    ("export", &[]),
    ("viewer", &[]),
    ("ros2-gateway", &[]),
];

fn output(name: &str, args: &[&str]) -> Output {
    Command::new(bin(name)).args(args).stdin(Stdio::null()).output().unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn every_binary_names_itself_and_reports_a_bad_command_line_in_one_style() {
    for &(name, sub) in BINARIES {
        let out = output(name, &["--version"]);
        assert!(out.status.success(), "{name} --version: {}", text(&out.stderr));
        let version = text(&out.stdout);
        assert!(version.starts_with(&format!("{name} ")), "{name} --version printed {version:?}");

        let args: Vec<&str> = sub.iter().copied().chain(["--no-such-flag"]).collect();
        let out = output(name, &args);
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(EXIT_ERROR as i32), "{name} {args:?}: {err}");
        let first = err.lines().next().unwrap_or("");
        assert!(first.starts_with(&format!("{name}: error: ")), "{name}: {err:?}");
        assert!(first.contains("--no-such-flag"), "{name}: the error names the flag: {first}");
        assert!(out.stdout.is_empty(), "{name}: errors go to stderr");
    }
}

#[test]
fn help_texts_say_the_defaults_the_processes_use() {
    // the timeouts default to TIMEOUT_PERIODS periods of the state stream
    let periods = format!("{TIMEOUT_PERIODS} ");
    for (name, flag) in [
        ("plant-sim", "--command-timeout-ms"),
        ("controller", "--state-timeout-ms"),
        ("bridge-serial", "--command-timeout-ms"),
    ] {
        let help = text(&output(name, &["run", "--help"]).stdout);
        let para =
            help.split("\n\n").find(|p| p.contains(flag)).unwrap_or_else(|| panic!("{name}: no {flag}:\n{help}"));
        assert!(para.contains(&periods), "{name} {flag} says the default ({periods}periods):\n{para}");
    }
    // the robot id and the scenario every launcher and process falls back to
    // (robot-system runs the deploy profile; the others the paper's example)
    let (paper, deploy) = (shared_types::config::Scenario::default(), shared_types::config::Scenario::deploy());
    for (name, default) in
        [("sim-system", &paper), ("robot-system", &deploy), ("plant-sim run", &paper), ("controller run", &paper)]
    {
        let mut words = name.split(' ');
        let b = words.next().unwrap();
        let args: Vec<&str> = words.chain(["--help"]).collect();
        let help = text(&output(b, &args).stdout);
        assert!(help.contains("[default: pioneer]"), "{name}: robot id default:\n{help}");
        assert!(help.contains(&default.name), "{name}: the built-in scenario `{}` is named:\n{help}", default.name);
    }
}

#[test]
fn a_robot_id_whose_role_is_taken_is_refused_before_anything_starts() {
    let _g = serial();
    let dir = TempDir::new("role-taken");
    let robot = robot_id("roletaken");
    let plant_log = dir.path().join("plant.csv");
    let p = Proc::spawn(
        "plant",
        &bin("plant-sim"),
        &["run", "--robot", &robot, "--log", plant_log.to_str().unwrap()],
        dir.path(),
    );
    p.wait_for("running in real time", Duration::from_secs(20));
    let pid = format!("pid {}", p.pid());

    // a second robot side of either kind, and whole systems, are refused naming the plant
    let out_dir = dir.path().join("second");
    let out_str = out_dir.to_str().unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let tcp = format!("127.0.0.1:{port}");
    for args in [
        vec!["plant-sim", "run", "--robot", &robot],
        vec!["bridge-serial", "run", "--robot", &robot, "--tcp", &tcp],
        vec!["sim-system", "--robot", &robot, "--out", out_str],
        vec!["robot-system", "--robot", &robot, "--tcp", &tcp, "--out", out_str],
    ] {
        let t = Instant::now();
        let out = output(args[0], &args[1..]);
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(EXIT_ERROR as i32), "{args:?}: {err}");
        assert!(err.contains(&format!("robot `{robot}` already has a robot side")), "{args:?}: {err}");
        assert!(err.contains(&pid), "{args:?} names the holder's {pid}: {err}");
        assert_eq!(err.lines().filter(|l| l.contains("error")).count(), 1, "{args:?}: one line: {err}");
        assert!(t.elapsed() < Duration::from_secs(10), "{args:?} took {:?}", t.elapsed());
        assert!(!out_dir.exists(), "{args:?} started something: {} exists", out_dir.display());
    }
    // the plant never heard a command from them, and runs on
    std::thread::sleep(Duration::from_millis(300));
    let mut p = p;
    assert!(p.alive(), "the running plant is untouched:\n{}", p.stderr());
    p.interrupt();
    assert!(p.wait_exit(Duration::from_secs(10)).is_some_and(|s| s.success()), "{}", p.stderr());
    let log = Csv::read(&plant_log);
    assert!(log.f64s("u_ref").iter().chain(&log.f64s("w_ref")).all(|v| *v == 0.0), "no command reached the plant");

    // a controller likewise: the second one is refused naming the first
    let c = Proc::spawn("controller", &bin("controller"), &["run", "--robot", &robot], dir.path());
    c.wait_for("controller ready", Duration::from_secs(20));
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(10) {
        let out = output("controller", &["run", "--robot", &robot]);
        let err = text(&out.stderr);
        if err.contains("already has a controller") {
            assert_eq!(out.status.code(), Some(EXIT_ERROR as i32), "{err}");
            assert!(err.contains(&format!("pid {}", c.pid())), "{err}");
            return;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    panic!("a second controller was not refused");
}

#[test]
fn scenario_keys_set_on_the_command_line_reach_every_process_and_are_validated() {
    let _g = serial();
    let dir = TempDir::new("set-keys");
    let robot = robot_id("setkeys");
    // a bad key or value: refused like the file would be, naming the override, nothing started
    for (set, needle) in [
        ("controller.nonsense=1", "nonsense"),
        ("plant.limits.u_max=-1", "plant.limits.u_max"),
        ("controller.adaptation.law=fastest", "fastest"),
    ] {
        let out = output("sim-system", &["--robot", &robot, "--set", set, "--out", dir.path().to_str().unwrap()]);
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(EXIT_ERROR as i32), "--set {set}: {err}");
        assert!(err.contains(needle) && err.contains("--set"), "--set {set}: {err}");
        assert!(!dir.path().join("plant.csv").exists(), "--set {set}: a process was started");
    }
    // a good one reaches the plant (which enforces it) and the controller
    let out = Command::new(bin("sim-system"))
        .args(["--robot", &robot, "--duration-s", "6", "--no-record", "--set", "plant.limits.u_max=0.12", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success() || out.status.code() == Some(5), "{}", text(&out.stderr));
    let plant = Csv::read(&dir.path().join("plant.csv"));
    let u = plant.f64s("u");
    let top = u.iter().cloned().fold(0.0, f64::max);
    assert!(top <= 0.12 + 1e-9, "the plant's limit from --set holds: u reached {top}");
    let ctl = Csv::read(&dir.path().join("controller.csv"));
    let u_ref = ctl.f64s("u_ref");
    let top_ref = u_ref.iter().cloned().fold(0.0, f64::max);
    // the controller knows the plant's limits (controller.limits unset) and saturates at them
    assert!(
        top_ref <= 0.12 + 1e-9 && top_ref > 0.11,
        "the controller's limit from --set holds: u_ref reached {top_ref}"
    );
}

#[test]
fn robot_system_and_the_bridge_give_up_on_an_unreachable_robot_with_exit_3() {
    let dir = TempDir::new("unreachable");
    let robot = robot_id("unreach");
    // a port that accepts and never answers: the robot is there but says nothing
    let silent = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let tcp = format!("127.0.0.1:{}", silent.local_addr().unwrap().port());
    // a closed port: nothing there at all
    let closed = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let closed = format!("127.0.0.1:{closed}");
    for link in [&tcp, &closed] {
        for args in [
            vec!["bridge-serial", "run", "--robot", &robot, "--tcp", link, "--connect-timeout-s", "2"],
            vec![
                "robot-system",
                "--robot",
                &robot,
                "--tcp",
                link,
                "--connect-timeout-s",
                "2",
                "--no-record",
                "--out",
                dir.path().to_str().unwrap(),
            ],
        ] {
            let t = Instant::now();
            let out = output(args[0], &args[1..]);
            let err = text(&out.stderr);
            assert_eq!(out.status.code(), Some(EXIT_UNREACHABLE as i32), "{args:?}: {err}");
            assert!(err.contains(link.as_str()), "{args:?} names the link: {err}");
            assert!(t.elapsed() < Duration::from_secs(15), "{args:?} took {:?}", t.elapsed());
        }
    }
}

/// The child pids of `pid` with their command names.
fn children(pid: u32) -> Vec<(u32, String)> {
    std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children"))
        .unwrap_or_default()
        .split_whitespace()
        .filter_map(|p| p.parse().ok())
        .map(|p: u32| (p, std::fs::read_to_string(format!("/proc/{p}/comm")).unwrap_or_default().trim().to_string()))
        .collect()
}

#[test]
fn a_launcher_whose_child_dies_exits_1_and_stops_the_rest() {
    let _g = serial();
    let dir = TempDir::new("child-died");
    let robot = robot_id("childdied");
    let mut launcher = Command::new(bin("sim-system"))
        .args(["--robot", &robot, "--duration-s", "60", "--time-scale", "1", "--no-record", "--out"])
        .arg(dir.path())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t = Instant::now();
    let kids = loop {
        let k = children(launcher.id());
        if k.len() >= 2 || t.elapsed() > Duration::from_secs(30) {
            break k;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let plant = kids.iter().find(|(_, c)| c == "plant-sim").unwrap_or_else(|| panic!("no plant-sim child: {kids:?}"));
    std::thread::sleep(Duration::from_secs(2));
    unsafe { libc::kill(plant.0 as i32, libc::SIGKILL) };
    let t = Instant::now();
    let status = loop {
        if let Some(s) = launcher.try_wait().unwrap() {
            break s;
        }
        assert!(t.elapsed() < Duration::from_secs(20), "the launcher went on without its plant");
        std::thread::sleep(Duration::from_millis(100));
    };
    let mut err = String::new();
    std::io::Read::read_to_string(launcher.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(EXIT_PEER as i32), "{err}");
    assert!(err.contains("plant-sim"), "names the child that died: {err}");
    for (k, c) in &kids {
        assert!(
            !std::path::Path::new(&format!("/proc/{k}/comm")).exists() || *c == "plant-sim" || zombie(*k),
            "{c} ({k}) left running"
        );
    }
}

fn zombie(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| s.rsplit(')').next().unwrap_or("").trim_start().starts_with('Z'))
        .unwrap_or(true)
}

/// A CPU-bound process beside the run (killed on drop).
struct Hog(std::process::Child);

impl Hog {
    fn start() -> Hog {
        Hog(Command::new("sh").args(["-c", "while :; do :; done"]).spawn().unwrap())
    }
}

impl Drop for Hog {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The headline figure `label: X m` of sim-system's stdout.
fn figure(stdout: &str, label: &str) -> Option<String> {
    let line = stdout.lines().find(|l| l.contains(label))?;
    Some(line.split(": ").nth(1)?.split(' ').next()?.to_string())
}

#[test]
fn on_a_busy_host_the_main_job_equals_the_experiment_or_says_which_periods_were_disturbed() {
    let _g = serial();
    let dir = TempDir::new("busy-host");
    let robot = robot_id("busyhost");
    let exp = output("experiment", &["--out", dir.path().join("exp").to_str().unwrap()]);
    assert!(exp.status.success(), "{}", text(&exp.stderr));
    let exp = text(&exp.stdout);
    // two CPU-bound processes on this 2-core machine
    let hogs = [Hog::start(), Hog::start()];
    let out = Command::new(bin("sim-system"))
        .args(["--robot", &robot, "--no-record", "--out"])
        .arg(dir.path().join("sys"))
        .output()
        .unwrap();
    drop(hogs);
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    for (window, label) in [("[60-100 s] ", "before adaptation"), ("[170-200 s] ", "with adaptation")] {
        let e = exp.split(window).nth(1).and_then(|x| x.split(' ').next()).map(str::to_string);
        let s = figure(&stdout, label);
        assert!(e.is_some() && s.is_some(), "`{label}`:\nexperiment:\n{exp}\nsim-system:\n{stdout}\n{stderr}");
        match out.status.code() {
            // every period answered in time: the run is the experiment, to the printed digit
            Some(0) => {
                assert_eq!(e, s, "`{label}`:\nexperiment:\n{exp}\nsim-system:\n{stdout}");
                assert!(stdout.contains("periods answered in time"), "{stdout}");
            }
            // or the headline says how many periods were disturbed
            Some(5) => assert!(stdout.contains("periods disturbed"), "{stdout}\n{stderr}"),
            c => panic!("sim-system exited {c:?}:\n{stdout}\n{stderr}"),
        }
    }
}

/// What a terminal shows of `bytes`: escape sequences removed, carriage returns as line ends.
fn on_screen(bytes: &[u8]) -> Vec<String> {
    let t = String::from_utf8_lossy(bytes);
    let mut out = String::new();
    let mut chars = t.chars().peekable();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            // CSI: ESC [ params final-byte
            if chars.peek() == Some(&'[') {
                chars.next();
                for d in chars.by_ref() {
                    if d.is_ascii_alphabetic() {
                        break;
                    }
                }
            }
        } else if c == '\r' {
            out.push('\n');
        } else {
            out.push(c);
        }
    }
    out.lines().map(str::to_string).filter(|l| !l.trim().is_empty()).collect()
}

/// Runs the shell command `line` on a pseudo-terminal (`script`): its exit status and the
/// screen's lines.
fn on_a_terminal(line: &str, dir: &std::path::Path) -> (std::process::ExitStatus, Vec<String>) {
    let typescript = dir.join("typescript");
    let st = Command::new("script")
        .args(["-qec", line])
        .arg(&typescript)
        .env_remove("CARGO")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .status()
        .unwrap();
    (st, on_screen(&std::fs::read(&typescript).unwrap()))
}

/// `sim-system`'s exit: 0, or 5 when the headline names the periods a time-scaled run acted on a
/// late or stale command (the README's exit table); anything else fails.
fn assert_done_or_disturbed(code: Option<i32>, all: &str) {
    match code {
        Some(0) => {}
        Some(5) => assert!(all.contains("periods disturbed"), "exit 5 without the disturbed periods named:\n{all}"),
        other => panic!("exit {other:?}:\n{all}"),
    }
}

#[test]
fn a_long_run_on_a_terminal_shows_a_progress_bar_with_the_logs_above_it_whole() {
    let _g = serial();
    if Command::new("script").arg("--version").output().is_err() {
        eprintln!("skipped: no `script` (util-linux) for a pseudo-terminal");
        return;
    }
    let dir = TempDir::new("progress");
    let robot = robot_id("progress");
    let out = dir.path().join("out");
    let line =
        format!("{} --robot {robot} --duration-s 40 --no-record --out {}", bin("sim-system").display(), out.display());
    let (st, screen) = on_a_terminal(&line, dir.path());
    let all = screen.join("\n");
    // a time-scaled run on a loaded host may act on a late command: exit 5, said in the headline
    assert_done_or_disturbed(st.code(), &all);
    assert!(screen.iter().any(|l| l.contains("/40 s simulated")), "a bar on the terminal:\n{all}");
    // the children's logs pass through the launcher whole, above the bar, none lost
    for whole in [
        "controller ready; waiting for the first state",
        "plant-sim stopped; robot at rest",
        "controller stopped: sent a final zero command",
    ] {
        assert!(screen.iter().any(|l| l.contains(whole) && !l.contains("simulated")), "`{whole}`:\n{all}");
    }
    assert!(screen.iter().any(|l| l.starts_with("mean distance error over 40 s")), "the headline:\n{all}");
    // not on a terminal: no bar
    let o =
        output("sim-system", &["--robot", &robot, "--duration-s", "40", "--no-record", "--out", out.to_str().unwrap()]);
    assert_done_or_disturbed(o.status.code(), &format!("{}{}", text(&o.stdout), text(&o.stderr)));
    assert!(!text(&o.stderr).contains("s simulated"), "{}", text(&o.stderr));
    assert!(text(&o.stderr).contains("controller ready"), "the children's logs as before");
}

/// With `--json`, a live summary's figures are a JSON object of numbers, not a string holding
/// one (issue 28): what a log shipper or `jq .stats.mean_dist_error_m` reads.
#[test]
fn json_logs_carry_the_summaries_figures_as_numbers() {
    let _g = serial();
    let dir = TempDir::new("json-stats");
    let robot = robot_id("jsonstats");
    let o = output(
        "sim-system",
        &["--robot", &robot, "--json", "--duration-s", "60", "--no-record", "--out", dir.path().to_str().unwrap()],
    );
    let err = text(&o.stderr);
    assert!(o.status.success(), "{err}");
    let stats: Vec<serde_json::Value> = err
        .lines()
        .filter(|l| l.starts_with('{'))
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| v.get("stats").cloned())
        .collect();
    assert!(!stats.is_empty(), "no summary in the JSON logs:\n{err}");
    for s in &stats {
        assert!(s.is_object(), "stats as an object: {s}");
    }
    let with_error = stats.iter().find(|s| s.get("mean_dist_error_m").is_some()).unwrap_or_else(|| panic!("{stats:?}"));
    assert!(with_error["mean_dist_error_m"].is_f64(), "a number: {with_error}");
}

/// `mission send --wait` on a terminal draws one progress bar (issue 26): the state lines are
/// printed once each above it, never one per percent, and the bar reaches the mission's end.
#[test]
fn mission_send_wait_on_a_terminal_shows_one_progress_bar() {
    let _g = serial();
    if Command::new("script").arg("--version").output().is_err() {
        eprintln!("skipped: no `script` (util-linux) for a pseudo-terminal");
        return;
    }
    let dir = TempDir::new("mission-bar");
    let robot = robot_id("missionbar");
    let plant_log = dir.path().join("plant.csv");
    let p = Proc::spawn(
        "plant",
        &bin("plant-sim"),
        &["run", "--robot", &robot, "--time-scale", "5", "--log", plant_log.to_str().unwrap()],
        dir.path(),
    );
    p.wait_for("plant-sim running", Duration::from_secs(30));
    let c = Proc::spawn("controller", &bin("controller"), &["run", "--robot", &robot, "--deploy"], dir.path());
    c.wait_for("first state", Duration::from_secs(30));
    let line = format!("{} --robot {robot} send --path 1.5,0 --name bar --wait", bin("mission").display());
    let (st, screen) = on_a_terminal(&line, dir.path());
    let all = screen.join("\n");
    // a time-scaled run on a loaded host may act on a late command: exit 5, said in the headline
    assert_done_or_disturbed(st.code(), &all);
    // the bar: its message names the mission and the time left; it was redrawn as it moved
    let bars = screen.iter().filter(|l| l.contains("% mission ") && l.contains("s left")).count();
    assert!(bars >= 2, "a bar on the terminal:\n{all}");
    // the state lines once each: active and succeeded (not one line per percent)
    let lines = |state: &str| screen.iter().filter(|l| l.starts_with("mission ") && l.contains(state)).count();
    assert_eq!((lines(") active "), lines(") succeeded ")), (1, 1), "{all}");
}
