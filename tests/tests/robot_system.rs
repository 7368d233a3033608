//! The onboard side as an operator runs it: `robot-system` (bridge + controller) on the
//! firmware emulator's pseudo-terminal standing in for the robot's serial port; a launcher
//! killed with -9 that leaves the robot stopped; the real-time options without the privilege;
//! and the systemd units in `deploy/`, checked by `systemd-analyze verify`.

use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use system_tests::{bin, robot_id, workspace_root, Csv, Proc, TempDir};

static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

const S: Duration = Duration::from_secs(1);

fn emulator(dir: &TempDir) -> (Proc, String, std::path::PathBuf) {
    let tty = dir.path().join("robot-tty").to_str().unwrap().to_string();
    let log = dir.path().join("emulator.csv");
    let e = Proc::spawn(
        "emulator",
        &bin("arcos"),
        &["--motion", "paper", "--pty", &tty, "--log", log.to_str().unwrap()],
        dir.path(),
    );
    e.wait_for("firmware emulator", 20 * S);
    (e, tty, log)
}

#[test]
fn robot_system_drives_the_robot_over_its_serial_link_and_stops_cleanly() {
    let _g = serial();
    let dir = TempDir::new("robot-system");
    let (mut e, tty, log) = emulator(&dir);
    let robot = robot_id("robotsys");
    let out_dir = dir.path().join("out");
    let out = Command::new(bin("robot-system"))
        .args(["--robot", &robot, "--pty", &tty, "--duration-s", "6", "--drive-trajectory", "--out"])
        .arg(&out_dir)
        .env("RUST_LOG", "info")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("robot connected"), "the bridge's summaries come through:\n{stderr}");
    assert!(stderr.contains("sent a final zero command"), "{stderr}");
    assert!(stderr.contains("controller exit 0, bridge-serial exit 0"), "{stderr}");
    let ctl = Csv::read(&out_dir.join("controller.csv"));
    assert!(ctl.rows.len() > 20, "the controller answered the SIPs: {} rows", ctl.rows.len());
    // the bridge's CLOSE stops the robot: the profile decelerates (from up to 0.7 m/s at 0.3
    // m/s^2 under the deploy profile's gains), eq. (1) decays (tau 0.26 s)
    std::thread::sleep(5 * S);
    assert!(e.stderr().contains("session closed"), "the bridge closed the session:\n{}", e.stderr());
    e.interrupt();
    e.wait_exit(10 * S);
    let emu = Csv::read(&log);
    let (u_ref, u) = (emu.f64s("u_ref"), emu.f64s("u"));
    assert!(u_ref.iter().any(|v| *v > 0.05), "the robot was driven");
    assert_eq!(*u_ref.last().unwrap(), 0.0, "stopped at the end");
    assert!(u.last().unwrap().abs() < 1e-3, "at rest at the end: {:?}", &u[u.len().saturating_sub(40)..]);
}

#[test]
fn killing_robot_system_stops_the_robot_through_its_children() {
    let _g = serial();
    let dir = TempDir::new("robot-system-kill");
    let (mut e, tty, log) = emulator(&dir);
    let robot = robot_id("robotsyskill");
    let mut launcher = Command::new(bin("robot-system"))
        .args(["--robot", &robot, "--pty", &tty, "--drive-trajectory", "--out"])
        .arg(dir.path().join("out"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let pid = launcher.id();
    let children = || -> Vec<u32> {
        std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children"))
            .unwrap_or_default()
            .split_whitespace()
            .filter_map(|p| p.parse().ok())
            .collect()
    };
    // tracking for a while
    let t = Instant::now();
    while t.elapsed() < 60 * S && !(e.stderr().contains("session open") && children().len() == 3) {
        std::thread::sleep(S / 10);
    }
    std::thread::sleep(4 * S);
    let kids = children();
    assert_eq!(kids.len(), 3, "recorder, bridge and controller");
    let killed = runtime::clock::monotonic_ns();
    launcher.kill().unwrap();
    launcher.wait().unwrap();
    let t = Instant::now();
    while t.elapsed() < 10 * S && kids.iter().any(|k| std::path::Path::new(&format!("/proc/{k}/cmdline")).exists()) {
        std::thread::sleep(S / 10);
    }
    std::thread::sleep(S);
    e.interrupt();
    e.wait_exit(10 * S);
    let emu = Csv::read(&log);
    let (mono, u_ref) = (emu.f64s("mono_ns"), emu.f64s("u_ref"));
    let zero = (0..mono.len()).find(|&i| mono[i] >= killed as f64 && u_ref[i] == 0.0).expect("a zero setpoint");
    let ms = (mono[zero] - killed as f64) / 1e6;
    // the children get SIGINT: the controller's final zero reaches the wheels through the bridge
    assert!(ms < 300.0, "zero setpoint {ms:.0} ms after the launcher's kill -9");
    assert!((zero..mono.len()).all(|i| u_ref[i] == 0.0), "stays stopped");
    assert!(e.stderr().contains("session closed"), "the bridge closed the link:\n{}", e.stderr());
}

#[test]
fn real_time_options_without_their_privilege_warn_and_run_on() {
    // a CPU that does not exist is refused by the kernel for root too; the process runs on
    let dir = TempDir::new("rt-options");
    let robot = robot_id("rtopt");
    let out = Command::new(bin("plant-sim"))
        .args(["run", "--robot", &robot, "--duration-s", "0.5", "--cpu", "4000"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("--cpu 4000") && stderr.contains("running unpinned"), "{stderr}");
    // unprivileged (a user without CAP_SYS_NICE): SCHED_FIFO and mlockall are refused with the
    // capability named, and the process still starts
    // without the capabilities (root with an empty bounding set: CAP_SYS_NICE and CAP_IPC_LOCK
    // gone), SCHED_FIFO and mlockall are refused with the capability named, and the plant runs
    let o = Command::new("setpriv")
        .args(["--inh-caps=-all", "--bounding-set=-all"])
        .arg(bin("plant-sim"))
        .args(["run", "--robot", &robot, "--rt-priority", "50", "--mlock", "--duration-s", "1"])
        .env("RUST_LOG", "info")
        .current_dir(dir.path())
        .output()
        .expect("setpriv (util-linux)");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(stderr.contains("CAP_SYS_NICE") && stderr.contains("running under SCHED_OTHER"), "{stderr}");
    assert!(stderr.contains("CAP_IPC_LOCK"), "{stderr}");
    assert!(stderr.contains("plant-sim running in real time") && stderr.contains("robot at rest"), "ran on:\n{stderr}");
}

/// A real-time process's helper threads (the janitor that removes dead peers' files, the loop's
/// watch) leave the loop's SCHED_FIFO priority and pinned core: a storm of tools killed with -9
/// gives the janitor work, and it must not preempt the loop on its core (issue 28).
#[test]
fn the_helper_threads_of_a_real_time_process_run_off_the_loops_core() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 || std::thread::available_parallelism().map_or(1, |n| n.get()) < 2 {
        eprintln!("skipped: SCHED_FIFO and a second CPU need root and two cores");
        return;
    }
    let dir = TempDir::new("rt-threads");
    let robot = robot_id("rtthreads");
    let mut plant = Proc::spawn(
        "plant-sim",
        &bin("plant-sim"),
        &["run", "--robot", &robot, "--duration-s", "3", "--rt-priority", "60", "--cpu", "1"],
        dir.path(),
    );
    plant.wait_for("plant-sim running in real time", Duration::from_secs(10));
    std::thread::sleep(Duration::from_millis(300));
    let mut threads = vec![];
    for t in std::fs::read_dir(format!("/proc/{}/task", plant.pid())).unwrap().flatten() {
        let comm = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default().trim().to_string();
        let status = std::fs::read_to_string(t.path().join("status")).unwrap_or_default();
        let cpus = status.lines().find_map(|l| l.strip_prefix("Cpus_allowed_list:")).unwrap_or("").trim().to_string();
        // sched: the policy is field 41 of stat (after the comm in parentheses: index 38)
        let stat = std::fs::read_to_string(t.path().join("stat")).unwrap_or_default();
        let policy: u32 =
            stat.rsplit(')').next().and_then(|r| r.split_whitespace().nth(38)?.parse().ok()).unwrap_or(99);
        threads.push((comm, cpus, policy));
    }
    let _ = plant.wait_exit(Duration::from_secs(10));
    let loop_thread = threads.iter().find(|t| t.0 == "plant-sim").unwrap_or_else(|| panic!("{threads:?}"));
    assert_eq!((loop_thread.1.as_str(), loop_thread.2), ("1", 1), "the loop: SCHED_FIFO (1) on CPU 1: {threads:?}");
    for helper in ["janit", "loop-"] {
        let t =
            threads.iter().find(|t| t.0.contains(helper)).unwrap_or_else(|| panic!("no {helper} thread: {threads:?}"));
        assert_eq!(t.2, 0, "{} under SCHED_OTHER (0): {threads:?}", t.0);
        assert_ne!(t.1, "1", "{} not pinned to the loop's CPU: {threads:?}", t.0);
    }
}

#[test]
fn the_systemd_units_verify_and_bind_the_controller_to_the_bridge() {
    let deploy = workspace_root().join("deploy");
    let dir = TempDir::new("units");
    let bins = bin("controller").parent().unwrap().to_path_buf();
    let mut paths = vec![];
    for unit in ["bridge", "controller", "recorder"] {
        let text = std::fs::read_to_string(deploy.join(format!("pioneer-{unit}@.service"))).unwrap();
        assert!(text.contains("/usr/local/bin/"), "units run the installed binaries");
        // an instance of the template, running the binaries just built (verify checks they exist)
        let p = dir.path().join(format!("pioneer-{unit}@ci.service"));
        std::fs::write(&p, text.replace("/usr/local/bin/", &format!("{}/", bins.display()))).unwrap();
        paths.push(p);
    }
    let out = Command::new("systemd-analyze").arg("verify").args(&paths).output().expect("systemd-analyze (systemd)");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    // verify only warns about unknown keys and bad values: any line about our units fails
    assert!(!stderr.contains("pioneer-"), "systemd-analyze warnings:\n{stderr}");
    let ctl = std::fs::read_to_string(&paths[1]).unwrap();
    for line in ["BindsTo=pioneer-bridge@%i.service", "After=pioneer-bridge@%i.service", "Restart=on-failure"] {
        assert!(ctl.lines().any(|l| l == line), "controller unit lacks `{line}`");
    }
    for p in &paths {
        let t = std::fs::read_to_string(p).unwrap();
        assert!(t.contains("StartLimitBurst=") && t.contains("EnvironmentFile=/etc/pioneer/%i.env"));
        assert!(t.contains("KillSignal=SIGINT"), "the clean stop");
    }
    // every option the example environment file passes exists in the binaries' `run --help`
    let env = std::fs::read_to_string(deploy.join("pioneer.env.example")).unwrap();
    let help = |b: &str| {
        let o = Command::new(bin(b)).args(["run", "--help"]).output().unwrap();
        String::from_utf8_lossy(&o.stdout).to_string()
    };
    let (bh, ch) = (help("bridge-serial"), help("controller"));
    for line in env.lines().filter(|l| l.starts_with("PIONEER_")) {
        let (var, value) = line.split_once('=').unwrap();
        // double-quoted, as systemd and a shell both read it
        assert!(value.starts_with('"') && value.ends_with('"'), "{var}: quoted: {value}");
        for flag in value.trim_matches('"').split_whitespace().filter(|w| w.starts_with("--")) {
            let in_bridge = bh.contains(flag);
            let in_ctl = ch.contains(flag);
            match var {
                "PIONEER_LINK" | "PIONEER_BRIDGE_RT" => assert!(in_bridge, "{var}: bridge-serial has no {flag}"),
                "PIONEER_CONTROLLER_RT" | "PIONEER_CONTROLLER_START" => {
                    assert!(in_ctl, "{var}: controller has no {flag}")
                }
                _ => assert!(in_bridge && in_ctl, "{var}: {flag} missing in one binary"),
            }
        }
    }
}

#[test]
fn a_second_session_against_the_same_robot_starts_on_its_reference() {
    let _g = serial();
    let dir = TempDir::new("robot-system-again");
    let (mut e, tty, _log) = emulator(&dir);
    let robot = robot_id("robotagain");
    let (mut first_errors, mut means) = (vec![], vec![]);
    for session in 0..2 {
        let out_dir = dir.path().join(format!("out-{session}"));
        let out = Command::new(bin("robot-system"))
            .args(["--robot", &robot, "--pty", &tty, "--duration-s", "8", "--drive-trajectory", "--no-record", "--out"])
            .arg(&out_dir)
            .env("RUST_LOG", "info")
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "session {session}:\n{stderr}");
        let ctl = Csv::read(&out_dir.join("controller.csv"));
        let (err, x, y) = (ctl.f64s("dist_error"), ctl.f64s("x"), ctl.f64s("y"));
        eprintln!("session {session}: h at the first state ({:.2}, {:.2}), distance error {:.4} m", x[0], y[0], err[0]);
        first_errors.push(err[0]);
        means.push(err.iter().sum::<f64>() / err.len() as f64);
        if session == 1 {
            // the emulator kept the robot where the first session left it, metres from the
            // scenario's start: the trajectory was anchored there, and the controller said so
            assert!((x[0] - 0.2).hypot(y[0]) > 0.5, "the robot was left elsewhere: ({}, {})", x[0], y[0]);
            assert!(stderr.contains("trajectory starts where the robot is"), "{stderr}");
            assert!(means[1] < 1.5 * means[0] + 0.05, "and it tracks from there as the first did: {means:?}");
        }
        std::thread::sleep(3 * S);
    }
    assert!(first_errors[1] < 0.05, "the second session starts on its reference: {:.4} m", first_errors[1]);
    e.interrupt();
    e.wait_exit(10 * S);
}

/// Issue 17's servo figure, through the bridge and in real time, with the deploy profile
/// (issue 26): the emulator's firmware servo (`arcos --motion firmware`: the wheels reach the
/// profiled setpoint, eq. (1) does not describe them), `robot-system` with its defaults (the
/// deploy profile: the robust law from 0 s, the P3-DX preset, kx = ky = 1, no delay set)
/// asked to drive the author's eight for 230 s. Every 40 s window after 150 s has a mean
/// distance error of at most 0.02 m, every estimate stays inside the projection box and off
/// its edges, and the turn command changes sign less than 0.3 times a second more often than
/// the reference's own turn rate does.
#[test]
fn deploy_profile_tracks_a_firmware_servo_through_the_bridge_for_230_s() {
    // not serialised with the others: its 230 s at 10 Hz load the cores little, and the rest of
    // this file runs beside it (CI's time, issue 27). Its name sorts second, so libtest's second
    // thread starts it at once (the first takes `a_second_session...`), and the file takes
    // about 230 s, not 230 s after whatever ran before it.
    let dir = TempDir::new("robot-system-servo");
    let tty = dir.path().join("robot-tty").to_str().unwrap().to_string();
    let mut e =
        system_tests::Proc::spawn("emulator", &bin("arcos"), &["--motion", "firmware", "--pty", &tty], dir.path());
    e.wait_for("firmware emulator", 20 * S);
    let robot = robot_id("robotservo");
    let out_dir = dir.path().join("out");
    let out = Command::new(bin("robot-system"))
        .args(["--robot", &robot, "--pty", &tty, "--duration-s", "230", "--drive-trajectory", "--no-record", "--out"])
        .arg(&out_dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    e.interrupt();
    e.wait_exit(10 * S);
    let ctl = Csv::read(&out_dir.join("controller.csv"));
    let (t, err, w_ref, x_d, y_d) =
        (ctl.f64s("t"), ctl.f64s("dist_error"), ctl.f64s("w_ref"), ctl.f64s("x_d"), ctl.f64s("y_d"));
    let end = *t.last().unwrap();
    let mut from = 150.0;
    while from + 40.0 <= end + 1e-9 {
        let w: Vec<f64> =
            t.iter().zip(&err).filter(|(t, _)| (from..from + 40.0).contains(*t)).map(|(_, e)| *e).collect();
        let mean = w.iter().sum::<f64>() / w.len() as f64;
        eprintln!("mean distance error over {from:.0}-{:.0} s: {mean:.4} m", from + 40.0);
        assert!(mean <= 0.02, "mean distance error over {from:.0}-{:.0} s: {mean:.4} m", from + 40.0);
        from += 40.0;
    }
    // the projection box (the physical one, around the deploy profile's estimate)
    let cfg = shared_types::config::Scenario::deploy().controller;
    let theta0 = controller::Vec6::from(cfg.initial_estimate.resolve("x").unwrap().0);
    let (lo, hi) = controller::robust::bounds(&theta0, &cfg.adaptation.robust);
    // none rests on its box's edge once the run has settled (after 150 s); over the whole run,
    // the share of periods at an edge is reported
    for i in 0..6 {
        let th = ctl.f64s(&format!("theta_hat_{}", i + 1));
        let margin = 0.02 * (hi[i] - lo[i]);
        let at_edge = |x: &f64| *x <= lo[i] + margin || *x >= hi[i] - margin;
        let late: Vec<f64> = th.iter().zip(&t).filter(|(_, t)| **t >= 150.0).map(|(x, _)| *x).collect();
        let (min, max) = late.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(*x), b.max(*x)));
        let share = th.iter().filter(|x| at_edge(x)).count() as f64 / th.len() as f64;
        eprintln!(
            "theta^_{} after 150 s: [{min:.4}, {max:.4}] in [{:.4}, {:.4}]; at an edge {:.1}% of the run",
            i + 1,
            lo[i],
            hi[i],
            100.0 * share
        );
        assert!(!late.iter().any(at_edge), "theta^_{} at the box's edge after 150 s", i + 1);
    }
    // sign changes per second over the adapting part: the command's against the reference's
    let changes = |v: &[f64], t: &[f64]| {
        let s: Vec<f64> = v.iter().zip(t).filter(|(x, t)| **t >= 20.0 && x.abs() > 1e-3).map(|(x, _)| *x).collect();
        s.windows(2).filter(|p| p[0] * p[1] < 0.0).count() as f64 / (end - 20.0)
    };
    let heading: Vec<f64> = (1..x_d.len()).map(|k| (y_d[k] - y_d[k - 1]).atan2(x_d[k] - x_d[k - 1])).collect();
    let w_d: Vec<f64> = (1..heading.len())
        .map(|k| {
            let d = heading[k] - heading[k - 1];
            (d + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
        })
        .collect();
    let (cmd, reference) = (changes(&w_ref, &t), changes(&w_d, &t[2..]));
    eprintln!("sign changes of w_ref {cmd:.3}/s, of the reference's turn rate {reference:.3}/s");
    assert!(cmd - reference < 0.3, "the turn command chatters: {cmd:.3}/s against {reference:.3}/s");
}

/// `robot-system` as a robot team starts it (issue 26): the deploy profile, still until given
/// work, then the README's square tracked to the centimetre through the bridge, on the
/// emulator's paper motion (eq. 1 behind the firmware) and its firmware servo.
#[test]
fn robot_system_starts_still_and_tracks_the_readme_square_on_the_emulator() {
    let _g = serial();
    for motion in ["paper", "firmware"] {
        let dir = TempDir::new(&format!("robot-system-square-{motion}"));
        let tty = dir.path().join("robot-tty").to_str().unwrap().to_string();
        let mut e = Proc::spawn("emulator", &bin("arcos"), &["--motion", motion, "--pty", &tty], dir.path());
        e.wait_for("firmware emulator", 20 * S);
        let robot = robot_id(&format!("rsq{motion}"));
        let out_dir = dir.path().join("out");
        let mut rs = Command::new(bin("robot-system"))
            .args(["--robot", &robot, "--pty", &tty, "--duration-s", "60", "--no-record", "--out"])
            .arg(&out_dir)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let csv = out_dir.join("controller.csv");
        let t0 = Instant::now();
        while !csv.exists() || Csv::read(&csv).rows.len() < 20 {
            assert!(t0.elapsed() < 30 * S, "the controller answers the SIPs");
            std::thread::sleep(S / 5);
        }
        let still = Csv::read(&csv).f64s("u_ref");
        assert!(still.iter().all(|u| *u == 0.0), "{motion}: zeros only until given work");
        let o = Command::new(bin("mission"))
            .args(["--robot", &robot, "send", "--path", "1,0 1,1 0,1 0,0", "--wait"])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(0), "{motion}: {}", String::from_utf8_lossy(&o.stdout));
        // the square is done: stop robot-system as an operator does (Ctrl-C), not at its 60 s
        std::thread::sleep(S);
        let _ = Command::new("kill").args(["-INT", &rs.id().to_string()]).status();
        let st = rs.wait().unwrap();
        assert!(st.success(), "{motion}: robot-system stopped on SIGINT with {st}");
        e.interrupt();
        e.wait_exit(10 * S);
        let log = Csv::read(&csv);
        let (err, u) = (log.f64s("dist_error"), log.f64s("u_ref"));
        let (a, b) = (u.iter().position(|v| *v != 0.0).unwrap(), u.iter().rposition(|v| *v != 0.0).unwrap());
        let on = &err[a..=b];
        let mean = on.iter().sum::<f64>() / on.len() as f64;
        let max = on.iter().cloned().fold(0.0, f64::max);
        eprintln!("the README square through robot-system, --motion {motion}: mean {mean:.4} m, max {max:.4} m");
        assert!(mean <= 0.010 && max <= 0.030, "{motion}: mean {mean}, max {max}");
    }
}
