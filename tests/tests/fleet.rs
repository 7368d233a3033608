//! Many robots on one host: `sim-system --robots N` runs N robots, each its own plant and
//! controller process, with one recorder for all; their ticks are spread over the period; each
//! robot's run is the same closed loop as a robot run alone; a fleet whose robot id is taken is
//! refused before anything starts. And the iceoryx2 root: a user that cannot write it gets an
//! error naming the directory and the fix, and `PIONEER_IOX2_ROOT` moves it.

use std::process::{Command, Output, Stdio};
use std::time::Duration;

use runtime::cli::EXIT_ERROR;
use system_tests::{bin, robot_id, Csv, Proc, TempDir};

fn output(name: &str, args: &[&str]) -> Output {
    Command::new(bin(name)).args(args).stdin(Stdio::null()).output().unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn a_fleet_runs_each_robot_as_its_own_system_with_one_recorder() {
    let dir = TempDir::new("fleet");
    let robot = robot_id("fleet");
    let out = dir.path().join("out");
    let o = output(
        "sim-system",
        &["--robot", &robot, "--robots", "3", "--duration-s", "20", "--out", out.to_str().unwrap()],
    );
    let (stdout, stderr) = (text(&o.stdout), text(&o.stderr));
    assert_eq!(o.status.code(), Some(0), "stdout:\n{stdout}\nstderr:\n{stderr}");
    let ids: Vec<String> = (0..3).map(|i| format!("{robot}-{i}")).collect();
    // one headline per robot, on stdout, each its own robot's; the same closed loop for all
    let mut headlines = vec![];
    for id in &ids {
        let mine: Vec<&str> = stdout.lines().filter(|l| l.starts_with(&format!("{id}: "))).collect();
        assert!(mine.iter().any(|l| l.contains("periods answered in time")), "{id}:\n{stdout}");
        let mean = mine.iter().find(|l| l.contains("mean distance error")).unwrap_or_else(|| panic!("{stdout}"));
        headlines.push(mean.trim_start_matches(&format!("{id}: ")).to_string());
    }
    assert!(headlines.iter().all(|h| h == &headlines[0]), "every robot ran the same closed loop: {headlines:?}");
    // one process per robot and role: three plants and three controllers said they stopped
    assert_eq!(stderr.matches("controller stopped: sent a final zero command").count(), 3, "{stderr}");
    assert_eq!(stderr.matches("plant-sim stopped; robot at rest").count(), 3, "{stderr}");
    // one recorder for all: one process's lines for each robot's recording
    assert_eq!(stderr.matches("recorder exit 0").count(), 1, "{stderr}");
    let mut phases = vec![];
    for id in &ids {
        let log = Csv::read(&out.join(id).join("plant.csv"));
        assert!(log.rows.len() > 150, "{id}: {} rows", log.rows.len());
        // the plant logs each answer's latency (every period was answered in time: the headline)
        let lat = log.present_f64s("latency_us");
        assert!(lat.len() > 150 && lat.iter().all(|v| *v > 0.0 && *v < 250_000.0), "{id}: latencies {lat:?}");
        // the median phase of the states' publication in the 10 ms (wall) period: a late tick
        // (a stall, a busy test machine) moves one row, not the grid
        let mut phase: Vec<f64> = log.f64s("mono_ns").iter().map(|&t| (t as u64 % 10_000_000) as f64 / 1e6).collect();
        phase.sort_by(f64::total_cmp);
        phases.push(phase[phase.len() / 2]);
        let rec = out.join("recording").join(id);
        assert!(std::fs::read_dir(&rec).unwrap().count() >= 1, "{id}: a recording in {}", rec.display());
        // each robot's recording stands alone: it replays
        let r = output("replay", &[rec.to_str().unwrap()]);
        assert_eq!(r.status.code(), Some(0), "{id}: replay:\n{}{}", text(&r.stdout), text(&r.stderr));
    }
    // the ticks are spread over the 10 ms (wall) period: a third of it apart, give or take
    // a wake-up
    for (i, a) in phases.iter().enumerate() {
        for b in &phases[i + 1..] {
            let d = (a - b).abs().min(10.0 - (a - b).abs());
            assert!(d > 1.5, "ticks spread over the period: phases {phases:?} ms");
        }
    }
}

#[test]
fn a_fleet_whose_robot_is_taken_is_refused_before_anything_starts() {
    let dir = TempDir::new("fleet-taken");
    let robot = robot_id("fleettaken");
    let taken = format!("{robot}-1");
    let p = Proc::spawn("plant", &bin("plant-sim"), &["run", "--robot", &taken], dir.path());
    p.wait_for("running in real time", Duration::from_secs(20));
    let out = dir.path().join("out");
    let o = output("sim-system", &["--robot", &robot, "--robots", "3", "--out", out.to_str().unwrap()]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(EXIT_ERROR as i32), "{err}");
    assert!(err.contains(&format!("robot `{taken}` already has a robot side")), "{err}");
    assert!(err.contains(&format!("pid {}", p.pid())), "{err}");
    assert!(!out.exists(), "nothing started: {} exists", out.display());
    // the recorder of a fleet likewise claims every robot before it records any
    let r = dir.path().join("rec");
    let rec = Proc::spawn("recorder", &bin("recorder"), &["--robot", &taken, "--out", r.to_str().unwrap()], dir.path());
    rec.wait_for("recording", Duration::from_secs(20));
    let r2 = dir.path().join("rec2");
    let o = output("recorder", &["--robot", &robot, "--robots", "2", "--out", r2.to_str().unwrap()]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(EXIT_ERROR as i32), "{err}");
    assert!(
        err.contains(&format!("robot `{taken}` already has a recorder")) && err.contains(&format!("pid {}", rec.pid())),
        "{err}"
    );
    assert!(!r2.exists(), "no recording of {robot}-0 was made: {}", r2.display());
    // a fleet too large or empty is bad input
    for n in ["0", "100000"] {
        let o = output("sim-system", &["--robot", &robot, "--robots", n, "--out", out.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(EXIT_ERROR as i32), "{}", text(&o.stderr));
        assert!(text(&o.stderr).contains("--robots"), "{}", text(&o.stderr));
    }
}

/// Whether this test may run processes as nobody (root, with setpriv); says why not.
fn can_run_as_nobody() -> bool {
    // SAFETY: geteuid has no preconditions.
    let ok = unsafe { libc::geteuid() } == 0 && Command::new("setpriv").arg("--version").output().is_ok();
    if !ok {
        eprintln!("skipped: needs root (to run as nobody) and setpriv");
    }
    ok
}

/// Makes `dir`, owned by nobody.
fn nobodys_dir(dir: &std::path::Path) -> std::path::PathBuf {
    std::fs::create_dir(dir).unwrap();
    let c = std::ffi::CString::new(dir.to_str().unwrap()).unwrap();
    // SAFETY: chown of a path we made.
    assert_eq!(unsafe { libc::chown(c.as_ptr(), 65534, 65534) }, 0);
    dir.to_path_buf()
}

/// Runs `bin args` as user nobody with `env`.
fn as_nobody(name: &str, args: &[&str], env: &[(&str, &str)]) -> Output {
    let b = bin(name);
    let mut cmd = Command::new("setpriv");
    cmd.args(["--reuid=65534", "--regid=65534", "--clear-groups"]).arg(&b).args(args);
    // the binaries are built: a launcher under cargo would build them again, as nobody
    cmd.env_remove("CARGO");
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.stdin(Stdio::null()).output().unwrap()
}

#[test]
fn a_root_directory_this_user_cannot_write_is_named_with_the_fix() {
    if !can_run_as_nobody() {
        return;
    }
    let dir = TempDir::new("iox-root");
    // a root-owned directory, mode 0750, as a root process would have left /tmp/iceoryx2
    let stale = dir.path().join("stale");
    std::fs::create_dir(&stale).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&stale, std::fs::Permissions::from_mode(0o750)).unwrap();
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
    let robot = robot_id("ioxroot");
    let root = stale.to_str().unwrap();
    for (name, args) in [("controller", vec!["run", "--robot", &robot]), ("plant-sim", vec!["run", "--robot", &robot])]
    {
        let o = as_nobody(name, &args, &[("PIONEER_IOX2_ROOT", root)]);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(EXIT_ERROR as i32), "{name}: {err}");
        assert!(err.starts_with(&format!("{name}: error: the iceoryx2 root directory {root}")), "{name}: {err}");
        assert!(err.contains("not writable by uid 65534") && err.contains("PIONEER_IOX2_ROOT"), "{name}: {err}");
    }
    // a root whose parent is missing (a /run/pioneer that systemd did not make): the parent is
    // named, and no stale directory is to be removed
    let missing = dir.path().join("no-such-run/iceoryx2");
    let o = as_nobody("mission", &["--robot", &robot, "status"], &[("PIONEER_IOX2_ROOT", missing.to_str().unwrap())]);
    let err = text(&o.stderr);
    assert_ne!(o.status.code(), Some(0), "{err}");
    let parent = dir.path().join("no-such-run");
    assert!(err.contains(&format!("its parent {} is missing", parent.display())), "{err}");
    assert!(!err.contains("rm -r"), "nothing to remove: {err}");
    // a directory the user owns: made with its permissions, and the processes run there
    let own = nobodys_dir(&dir.path().join("own"));
    let root = own.join("iceoryx2");
    let root_s = root.to_str().unwrap();
    let o = as_nobody(
        "sim-system",
        &["--robot", &robot, "--duration-s", "5", "--no-record", "--out", own.join("out").to_str().unwrap()],
        &[("PIONEER_IOX2_ROOT", root_s)],
    );
    let (out, err) = (text(&o.stdout), text(&o.stderr));
    // both processes ran their course there; 5 says a VM stall disturbed a period of the 10x
    // run (its figures then differ from the in-process runner's), which is not this test's matter
    match o.status.code() {
        Some(0) => {}
        Some(5) => assert!(out.contains("periods disturbed"), "{out}{err}"),
        c => panic!("sim-system exited {c:?}: {out}{err}"),
    }
    assert!(err.contains("controller exit 0, plant-sim exit 0"), "{out}{err}");
    use std::os::unix::fs::MetadataExt;
    assert_eq!(std::fs::metadata(&root).unwrap().uid(), 65534, "the root directory is the user's");
    assert!(root.join("nodes").join(&robot).is_dir(), "the robot's nodes live in their own directory");
}

/// Issue 28 (1, 2): a robot whose processes run as nobody, and root beside it. Root's tool is
/// refused at start, before any port, naming the bus's owner and the fix (iceoryx2 0.10's
/// segments are their owner's alone: it could connect to none). A program of root's that is not
/// ours (`stranger`: plain iceoryx2, a new subscriber and mission client every 200 ms) makes the
/// robot's processes try to connect to segments they may not map: that used to hold their loops
/// for iceoryx2's 1 s creation timeout per port (20-48 of 50 periods unanswered in 5 s, the robot
/// stopped); now a port setup gives up within 10 ms, the failure is named in one line with the
/// other user, and every period is answered.
#[test]
fn tools_of_another_user_do_not_stall_the_loops() {
    if !can_run_as_nobody() {
        return;
    }
    let dir = TempDir::new("bystander");
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
    let own = nobodys_dir(&dir.path().join("own"));
    let root = own.join("iceoryx2").to_str().unwrap().to_string();
    let robot = robot_id("bystander");
    let out = own.join("out").to_str().unwrap().to_string();
    let (mission, stranger) = (bin("mission"), bin("stranger"));
    let (r, o) = (robot.clone(), root.clone());
    let system = std::thread::spawn(move || {
        as_nobody(
            "sim-system",
            &["--robot", &r, "--idle", "--duration-s", "12", "--time-scale", "1", "--no-record", "--out", &out],
            &[("PIONEER_IOX2_ROOT", &o)],
        )
    });
    // the robot's processes are up (their node directory made, as nobody) and running
    let nodes = own.join("iceoryx2").join("nodes").join(&robot);
    let t0 = std::time::Instant::now();
    while !nodes.is_dir() && t0.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_secs(2));
    // root's tool: refused at once, naming who owns the bus
    let o = Command::new(&mission)
        .args(["--robot", &robot, "status"])
        .env("PIONEER_IOX2_ROOT", &root)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let said = text(&o.stderr);
    assert_ne!(o.status.code(), Some(0), "{said}");
    assert!(
        said.contains("belongs to uid 65534 (nobody")
            && said.contains("runs as uid 0 (root)")
            && said.contains("sudo -u nobody"),
        "{said}"
    );
    // root's own program on that bus
    let o = Command::new(&stranger).args([robot.as_str(), "6"]).env("PIONEER_IOX2_ROOT", &root).output().unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stdout).contains("subscribers and clients made"), "{}", text(&o.stdout));
    let o = system.join().unwrap();
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    let unanswered: u64 =
        err.split("unanswered ").skip(1).filter_map(|s| s.split_whitespace().next()?.parse::<u64>().ok()).sum();
    assert_eq!(unanswered, 0, "every period answered while root's ports came and went:\n{err}");
    assert!(err.contains("could not be connected") && err.contains("uid 0 (root)"), "named with the user: {err}");
    assert!(!err.contains("origin="), "no dump of iceoryx2's structures: {err}");
}

/// The bystander storm (`chaos-bench`, short): the robot answers every period of its storms
/// while every kind of bystander did what it does: `mission status` runs, recorders and viewers
/// come and go, Foxglove clients connect, tools are SIGSTOPped mid-connect and killed with -9
/// mid-request, another user's tool is refused, and a client floods mission requests. The p99
/// against the quiet phases is the bench's figure, not asserted here (a timing on a shared VM).
#[test]
fn a_storm_of_bystanders_leaves_no_period_unanswered() {
    let o = output("chaos-bench", &["--rounds", "1", "--phase-s", "4", "--period-ms", "20", "--json"]);
    let (stdout, stderr) = (text(&o.stdout), text(&o.stderr));
    assert!(o.status.success(), "{stdout}\n{stderr}");
    let r: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("{e}: {stdout}"));
    assert_eq!(r["exit"], 0, "the plant ran to its end: {r}");
    // 4 s at 50 Hz in each phase, give or take the storm's own end
    for phase in ["quiet", "storm"] {
        assert!(r[phase]["periods"].as_u64().unwrap_or(0) >= 180, "{phase}: {r}");
    }
    assert_eq!(r["storm"]["unanswered"], 0, "every period of the storm answered: {r}");
    let b = &r["bystanders"];
    // the loop's wake-up on a new state reaches the controller and a recorder only: the
    // viewers (two at times) wait for the period's records, notified after the answer (waking
    // one on the other core took the plant's loop up to 10 ms on this VM)
    let listeners = b["state_listeners_max"].as_u64().unwrap_or(99);
    assert!((1..=2).contains(&listeners), "the controller and at most one recorder listen for states: {b}");
    let n = |k: &str| b[k].as_u64().unwrap_or(0);
    assert!(n("status_runs") >= 40 && n("status_ok") >= 30, "mission status every 50 ms, answered: {b}");
    assert!(n("recorders") >= 3 && n("viewers") >= 3, "a recorder and a viewer every second: {b}");
    assert!(n("clients") >= 40 && n("clients_upgraded") == n("clients"), "viewer clients at 20 Hz, each served: {b}");
    assert!(n("stopped") >= 3 && n("killed") >= 15, "tools stopped mid-connect and killed mid-request: {b}");
    assert!(n("flood_sent") >= 3000, "1000 mission requests a second: {b}");
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } == 0 {
        assert!(n("outsider_runs") >= 3 && n("outsider_refused") == n("outsider_runs"), "another user refused: {b}");
    }
}
