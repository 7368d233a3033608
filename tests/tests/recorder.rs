//! The flight recorder as real processes: `recorder` next to `plant-sim run` and `controller
//! run`, killed with -9 twenty times in the middle of writing (every file reads back, at most
//! its last frame torn); `replay` bit-identical on a complete recording and a what-if with other
//! gains; `export --csv` with one row per recorded message; `sim-system` recording by default.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use recorder::record::Record;
use system_tests::{bin, robot_id, scenario_path, Csv, Lanes, Proc, TempDir};

/// Each test has its own robot and directory, so they run beside each other; alone: the lock-step recording (it spins both cores) and the paused recorder (its gap's length).
static LANES: Lanes = Lanes::new();

const S: Duration = Duration::from_secs(1);

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn stop(p: &mut Proc) {
    p.interrupt();
    let st =
        p.wait_exit(15 * S).unwrap_or_else(|| panic!("{} did not stop:\n{}\n{}", p.name, p.stderr(), p.backtrace()));
    assert_eq!(st.code(), Some(0), "{} exit {st}:\n{}", p.name, p.stderr());
}

/// plant and controller on `robot` at `period_ms`.
fn system(robot: &str, dir: &Path, period_ms: &str) -> (Proc, Proc) {
    let plant = Proc::spawn("plant", &bin("plant-sim"), &["run", "--robot", robot, "--period-ms", period_ms], dir);
    plant.wait_for("running in real time", 20 * S);
    let ctl = Proc::spawn("controller", &bin("controller"), &["run", "--robot", robot], dir);
    ctl.wait_for("tracking started", 20 * S);
    (plant, ctl)
}

#[test]
fn twenty_kill_9s_in_the_middle_of_writing_leave_every_file_readable() {
    let _g = LANES.beside();
    let dir = TempDir::new("rec-kill");
    let robot = robot_id("reckill");
    // 1 kHz: about 3000 frames a second, so a kill lands while frames are being written (this
    // test once found a plant that did not stop after them: a listener wait of under 1 us that
    // blocked for good, runtime/src/bus.rs)
    let (mut plant, mut ctl) = system(&robot, dir.path(), "1");
    let out = dir.path().join("recording");
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(9);
    for _ in 0..20 {
        let mut r = Proc::spawn("recorder", &bin("recorder"), &["--robot", &robot, "--out", s(&out)], dir.path());
        r.wait_for("recording", 20 * S);
        // at least 150 states in each file
        std::thread::sleep(Duration::from_millis(rng.random_range(150..400)));
        r.kill9();
    }
    stop(&mut ctl);
    stop(&mut plant);
    let files = recorder::writer::files(&out).unwrap();
    assert_eq!(files.len(), 20, "one file per recorder run, none overwritten");
    let mut torn = 0;
    for (i, p) in &files {
        let rec = recorder::reader::read(p).unwrap_or_else(|e| panic!("{e}"));
        let h = rec.header.as_ref().unwrap_or_else(|| panic!("{}: no header", p.display()));
        assert_eq!((h.file_index, h.robot.as_str()), (*i, robot.as_str()));
        assert_eq!(rec.stats.corrupt, 0, "{}: corrupt frames", p.display());
        assert!(rec.stats.torn <= 1, "{}: at most the frame being written is torn", p.display());
        torn += rec.stats.torn;
        let seqs: Vec<u64> = rec
            .records
            .iter()
            .filter_map(|r| if let Record::State { msg, .. } = r { Some(msg.seq) } else { None })
            .collect();
        assert!(seqs.len() > 20, "{}: {} states", p.display(), seqs.len());
        assert!(seqs.windows(2).all(|w| w[1] > w[0]), "{}: states in order", p.display());
        // a write(2) per frame is not torn by a kill; a crash of the machine can cut a file
        // anywhere: cut a copy at a random byte and it reads up to the cut
        let bytes = std::fs::read(p).unwrap();
        let cut = rng.random_range(1..bytes.len());
        let mut part = recorder::reader::Recording::default();
        recorder::reader::read_bytes(&mut bytes[..cut].to_vec(), &mut part).unwrap();
        assert_eq!(part.stats.corrupt, 0);
        assert!(part.stats.torn <= 1);
        assert_eq!(part.records[..], rec.records[..part.records.len()], "a cut file reads as a prefix");
    }
    eprintln!("20 kills: {torn} files ended in a torn frame");
    // the folder reads as one recording too
    let all = recorder::reader::read(&out).unwrap();
    assert_eq!(all.stats.files, 20);
}

/// A recorded run: plant + controller + recorder for `secs`, the recorder stopped last.
fn recorded_run(dir: &Path, robot: &str, secs: u32) -> std::path::PathBuf {
    let out = dir.join("recording");
    let mut r = Proc::spawn("recorder", &bin("recorder"), &["--robot", robot, "--out", s(&out)], dir);
    r.wait_for("recording", 20 * S);
    let (mut plant, mut ctl) = system(robot, dir, "20");
    std::thread::sleep(secs * S);
    stop(&mut ctl);
    stop(&mut plant);
    std::thread::sleep(S / 5);
    stop(&mut r);
    assert!(r.stderr().contains("recorder stopped"), "{}", r.stderr());
    out
}

#[test]
fn replay_is_bit_identical_and_a_what_if_shows_both_runs() {
    let _g = LANES.beside();
    let dir = TempDir::new("rec-replay");
    let robot = robot_id("recreplay");
    let out = recorded_run(dir.path(), &robot, 4);
    let o = Command::new(bin("replay")).arg(&out).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("all bit-identical to the recording"), "{stdout}");
    let steps: u64 =
        stdout.split(" steps").next().and_then(|a| a.rsplit('(').next()).and_then(|n| n.parse().ok()).unwrap();
    assert!(steps > 100, "{stdout}");
    // what-if: three times the kinematic gains on the same states
    let text = std::fs::read_to_string(scenario_path("author-eight")).unwrap();
    let stiffer = text.replace("kx = 0.1, ky = 0.1", "kx = 0.3, ky = 0.3");
    assert_ne!(text, stiffer);
    let cfg = dir.path().join("stiffer.toml");
    std::fs::write(&cfg, stiffer).unwrap();
    let csv_dir = dir.path().join("whatif");
    let o = Command::new(bin("replay")).arg(&out).args(["--config", s(&cfg), "--out", s(&csv_dir)]).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("what-if") && stdout.contains("mean distance error"), "{stdout}");
    let differ: u64 = stdout
        .split("commands that differ: ")
        .nth(1)
        .and_then(|x| x.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap();
    assert!(differ > 0, "other gains give other commands:\n{stdout}");
    let csv = Csv::read(&csv_dir.join("replay.csv"));
    assert_eq!(csv.rows.len() as u64, steps);
    let (a, b) = (csv.f64s("u_ref_recorded"), csv.f64s("u_ref_replayed"));
    assert!(a.iter().zip(&b).any(|(x, y)| x != y));
}

#[test]
fn export_writes_one_row_per_message_and_the_latency_histogram() {
    let _g = LANES.beside();
    let dir = TempDir::new("rec-export");
    let robot = robot_id("recexport");
    let out = recorded_run(dir.path(), &robot, 2);
    let rec = recorder::reader::read(&out).unwrap();
    let count = |k: &str| rec.records.iter().filter(|r| r.stream() == k).count();
    let csv_dir = dir.path().join("csv");
    let o = Command::new(bin("export")).arg(&out).args(["--csv", s(&csv_dir)]).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}{}", String::from_utf8_lossy(&o.stderr));
    for k in ["state", "cmd", "telemetry", "ranges"] {
        let c = Csv::read(&csv_dir.join(format!("{k}.csv")));
        assert_eq!(c.rows.len(), count(k), "{k}");
        assert!(c.rows.len() > 50, "{k}: {}", c.rows.len());
    }
    // open space: every disc read reads its maximum (5 m)
    let ranges = Csv::read(&csv_dir.join("ranges.csv"));
    let r3: Vec<f64> = ranges.present_f64s("range_3").into_iter().filter(|r| !r.is_nan()).collect();
    assert!(!r3.is_empty() && r3.iter().all(|r| *r == 5.0), "{:?}", &r3[..r3.len().min(5)]);
    assert!(stdout.contains("state -> command") && stdout.contains("samples"), "{stdout}");
    // the histogram was rebuilt from the recording: one sample per answered state
    let n: usize = stdout
        .lines()
        .find(|l| l.contains("state -> command"))
        .and_then(|l| l.rsplit('(').next())
        .and_then(|x| x.split(' ').next())
        .and_then(|x| x.parse().ok())
        .unwrap();
    assert!(n > 50 && n <= count("cmd"), "{stdout}");
    // a file that is not a recording is refused with its name
    let bad = dir.path().join("bad.rec");
    std::fs::write(&bad, b"not a recording\n").unwrap();
    let o = Command::new(bin("export")).arg(&bad).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("bad.rec"), "{err}");
}

#[test]
fn the_mcap_export_passes_the_official_reader() {
    let _g = LANES.beside();
    let dir = TempDir::new("rec-mcap");
    let robot = robot_id("recmcap");
    let out = recorded_run(dir.path(), &robot, 2);
    let rec = recorder::reader::read(&out).unwrap();
    let count = |k: &str| rec.records.iter().filter(|r| r.stream() == k).count();
    // the latency channel: one message per recorded state answered by a command (a stop
    // command after it is not an answer)
    let mut states = std::collections::HashMap::new();
    let mut answered = std::collections::HashSet::new();
    for r in &rec.records {
        match r {
            Record::State { msg, .. } => {
                states.insert(msg.seq, msg.timestamp_ns);
            }
            Record::Command { msg, .. } if states.get(&msg.state_seq).is_some_and(|&ts| msg.timestamp_ns >= ts) => {
                answered.insert(msg.state_seq);
            }
            _ => {}
        }
    }
    let answered = answered.len();
    // the sonar's echoes are drawn from the robot's pose: from the first state on; the discs'
    // static transforms go out as each disc is first read
    let (mut seen_state, mut echoes, mut discs, mut statics) = (false, 0, 0u32, 0);
    for r in &rec.records {
        match r {
            Record::State { .. } => seen_state = true,
            Record::Ranges { msg, .. } => {
                echoes += seen_state as usize;
                let new = msg.used().iter().fold(0u32, |m, e| m | 1 << e.disc) & !discs;
                statics += (new != 0) as usize;
                discs |= new;
            }
            _ => {}
        }
    }
    assert!(
        count("ranges") > 50 && discs == 0xFFFF,
        "plant-sim publishes its 16 discs' ranges each period: {discs:#x}"
    );
    let expected = format!(
        r#"{{"/robot/pose": {st}, "/state": {st}, "/cmd": {cmd}, "/telemetry": {tel}, "/reference/pose": {tel}, "/reference/path": 1, "/latency": {answered}, "/ranges": {ranges}, "/ranges/echoes": {echoes}}}"#,
        st = count("state"),
        cmd = count("cmd"),
        tel = count("telemetry"),
        ranges = count("ranges"),
    );
    let mcap = dir.path().join("run.mcap");
    let o = Command::new(bin("export")).arg(&out).args(["--mcap", s(&mcap)]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let py = system_tests::test_python();
    let script = system_tests::workspace_root().join("tests").join("interop").join("check_mcap.py");
    let o = Command::new(&py).arg(&script).arg(&mcap).arg(&expected).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("mcap check: ok"), "{stdout}");

    // the same recording as ROS 2 messages, decoded by mcap-ros2-support and by rosbags
    let ns = ros2_msgs::ros_name(&robot);
    let expected = format!(
        r#"{{"/{ns}/odom": {st}, "/tf": {st}, "/{ns}/cmd_vel_out": {cmd}, "/{ns}/reference": {tel}, "/{ns}/diagnostics": {diag}, "/{ns}/ranges": {ranges}, "/tf_static": {statics}}}"#,
        st = count("state"),
        cmd = count("cmd"),
        tel = count("telemetry"),
        diag = count("diagnostics"),
        ranges = count("ranges"),
    );
    let ros2 = dir.path().join("run-ros2.mcap");
    let o = Command::new(bin("export")).arg(&out).args(["--mcap", s(&ros2), "--ros2"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!dir.path().join("run-ros2.mcap.part").exists(), "the partial file is renamed when complete");
    let o = Command::new(&py).arg(&script).arg(&ros2).arg(&expected).arg("--ros2").output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("mcap check: ok") && stdout.contains("nav_msgs/msg/Odometry"), "{stdout}");
}

/// The viewer speaks the protocol under both its names, to several clients at once: the
/// current `foxglove.sdk.v1` and the former `foxglove.websocket.v1` (Lichtblick, older
/// Foxglove clients, the ws-protocol libraries), and a client that connects and says nothing
/// costs the others nothing; each client keeps up with the robot's rate.
#[test]
fn the_live_view_serves_decodable_messages_to_foxglove_websocket_clients_of_both_subprotocols() {
    let _g = LANES.beside();
    let dir = TempDir::new("viewer");
    let robot = robot_id("viewer");
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port().to_string();
    let mut v = Proc::spawn("viewer", &bin("viewer"), &["--robot", &robot, "--port", &port], dir.path());
    v.wait_for("serving the robot live", 20 * S);
    let (mut plant, mut ctl) = system(&robot, dir.path(), "50");
    // a client that connects and stalls, before the others
    let stalled = std::net::TcpStream::connect(format!("127.0.0.1:{port}")).unwrap();
    let py = system_tests::test_python();
    let script = system_tests::workspace_root().join("tests").join("interop").join("foxglove_client.py");
    let clients: Vec<_> = ["foxglove.sdk.v1", "foxglove.websocket.v1", "foxglove.websocket.v1"]
        .iter()
        .map(|sub| {
            // the robot sends 20 states a second; each client must get at least 16 poses a second
            let c = Command::new(&py)
                .arg(&script)
                .arg(&port)
                .arg(sub)
                .arg("16")
                .stdout(std::process::Stdio::piped())
                .spawn();
            (sub, c.unwrap())
        })
        .collect();
    for (sub, c) in clients {
        let o = c.wait_with_output().unwrap();
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{sub}: {stdout}\nviewer:\n{}", v.stderr());
        assert!(stdout.contains(&format!("foxglove client ({sub}): ok, 10 channels")), "{stdout}");
        eprint!("{stdout}");
    }
    drop(stalled);
    // a client the server refuses (a plain HTTP request, no WebSocket upgrade): counted as
    // refused, not among the clients served (issue 28)
    {
        use std::io::{Read, Write};
        let mut c = std::net::TcpStream::connect(format!("127.0.0.1:{port}")).unwrap();
        let head = "GET / HTTP/1.1\r\nHost: x\r\n\r\n";
        c.write_all(head.as_bytes()).unwrap();
        c.set_read_timeout(Some(5 * S)).unwrap();
        let mut resp = [0u8; 64];
        let n = c.read(&mut resp).unwrap_or(0);
        let line = String::from_utf8_lossy(&resp[..n]).to_string();
        assert!(!line.starts_with("HTTP/1.1 101"), "refused: {line}");
    }
    stop(&mut ctl);
    stop(&mut plant);
    stop(&mut v);
    let err = v.stderr();
    assert!(err.contains("sdk_clients=1") && err.contains("websocket_v1_clients=2"), "{err}");
    assert!(err.contains("refused_clients=1"), "{err}");
}

#[test]
fn sim_system_records_by_default_and_not_with_no_record() {
    let _g = LANES.beside();
    let dir = TempDir::new("rec-simsys");
    let robot = robot_id("recsimsys");
    let t = Instant::now();
    let o = Command::new(bin("sim-system"))
        .args(["--robot", &robot, "--duration-s", "3", "--time-scale", "1", "--out", s(dir.path())])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    let rec = recorder::reader::read(&dir.path().join("recording")).unwrap_or_else(|e| panic!("{e}\n{stderr}"));
    assert!(rec.records.iter().filter(|r| r.stream() == "state").count() > 20, "{stderr}");
    assert!(rec.records.iter().any(|r| r.stream() == "cmd"));
    let o = Command::new(bin("replay")).arg(dir.path().join("recording")).output().unwrap();
    assert!(String::from_utf8_lossy(&o.stdout).contains("bit-identical"), "{}", String::from_utf8_lossy(&o.stdout));
    let dir2 = TempDir::new("rec-simsys-off");
    let o = Command::new(bin("sim-system"))
        .args(["--robot", &robot, "--duration-s", "2", "--time-scale", "1", "--no-record", "--out", s(dir2.path())])
        .output()
        .unwrap();
    assert!(o.status.success());
    assert!(!dir2.path().join("recording").exists());
    eprintln!("{:.1} s", t.elapsed().as_secs_f64());
}

/// The recorder's last summary: (states, states missed, commands, commands missed).
fn recorded(r: &Proc) -> (u64, u64, u64, u64) {
    let err = r.stderr();
    let line = err.lines().rev().find(|l| l.contains("recorder stopped")).unwrap_or_else(|| panic!("{err}"));
    // the structured fields: `states=2001 states_missed=0 ...`
    let num = |key: &str| -> u64 {
        let k = format!(" {key}=");
        let i = line.find(&k).unwrap_or_else(|| panic!("no `{key}` in {line}")) + k.len();
        line[i..].split(|c: char| !c.is_ascii_digit()).next().unwrap().parse().unwrap()
    };
    (num("states"), num("states_missed"), num("commands"), num("commands_missed"))
}

/// Issue 19: a lock-step run goes in bursts as fast as the two processes go, and the recorder,
/// a bystander on a shared core, fell behind (355 states and 902 commands of 2000 lost with
/// busy-polling). It loses nothing now, in either wait mode, and the run replays bit for bit.
#[test]
fn a_lockstep_run_is_recorded_without_a_miss_and_replays_bit_identically() {
    let _g = LANES.alone();
    for mode in ["event", "busy-poll"] {
        let dir = TempDir::new("rec-lockstep");
        let robot = robot_id("reclock");
        let out = dir.path().join("recording");
        let mut r = Proc::spawn("recorder", &bin("recorder"), &["--robot", &robot, "--out", s(&out)], dir.path());
        r.wait_for("recording", 20 * S);
        let busy: &[&str] = if mode == "busy-poll" { &["--busy-poll"] } else { &[] };
        let mut args = vec!["run", "--robot", &robot];
        args.extend_from_slice(busy);
        let mut c = Proc::spawn("controller", &bin("controller"), &args, dir.path());
        c.wait_for("waiting for the first state", 20 * S);
        let mut pargs = vec!["run", "--robot", &robot, "--lockstep"];
        pargs.extend_from_slice(busy);
        let t = Instant::now();
        let mut p = Proc::spawn("plant", &bin("plant-sim"), &pargs, dir.path());
        let done = p.wait_exit(120 * S).expect("the lock-step run ends");
        eprintln!("{mode}: the lock-step run took {:.1} s", t.elapsed().as_secs_f64());
        assert!(done.success(), "{}", p.stderr());
        stop(&mut c);
        std::thread::sleep(S / 2);
        stop(&mut r);
        let (states, states_missed, cmds, cmds_missed) = recorded(&r);
        eprintln!("{mode}: states {states} (missed {states_missed}), commands {cmds} (missed {cmds_missed})");
        assert_eq!((states_missed, cmds_missed), (0, 0), "{mode}: {}", r.stderr());
        assert!(states >= 2000 && cmds >= 2000, "{mode}: the whole 200 s: {states} states, {cmds} commands");
        let o = Command::new(bin("replay")).arg(&out).output().unwrap();
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert_eq!(o.status.code(), Some(0), "{mode}: {stdout}");
        assert!(stdout.contains("all bit-identical") && !stdout.contains("gaps"), "{mode}: {stdout}");
    }
}

/// Issue 19: a recording with a gap (the recorder paused with SIGSTOP longer than its buffers
/// hold at 1 kHz) gets the gap named by replay (exit 5). The recorder asked the controller for
/// a snapshot when it saw the gap (issue 20), so replay takes up again from it: bit-identical
/// before the gap and after the snapshot.
#[test]
fn a_recorder_paused_too_long_leaves_a_gap_that_replay_names() {
    let _g = LANES.alone();
    let dir = TempDir::new("rec-gap");
    let robot = robot_id("recgap");
    let out = dir.path().join("recording");
    let mut r = Proc::spawn("recorder", &bin("recorder"), &["--robot", &robot, "--out", s(&out)], dir.path());
    r.wait_for("recording", 20 * S);
    let (mut plant, mut ctl) = system(&robot, dir.path(), "1");
    std::thread::sleep(S);
    // paused 4 s: at the 850-1000 Hz this VM's plant keeps at 1 ms, 1300-2000 states more than
    // the 2048-deep buffers hold; then 2 s for replay to take up after the snapshot
    r.signal(libc::SIGSTOP);
    std::thread::sleep(4 * S);
    r.signal(libc::SIGCONT);
    std::thread::sleep(2 * S);
    stop(&mut ctl);
    stop(&mut plant);
    std::thread::sleep(S / 2);
    stop(&mut r);
    let (_, states_missed, _, cmds_missed) = recorded(&r);
    assert!(states_missed > 500 && cmds_missed > 500, "4 s at 1 kHz overflow 2048-deep buffers: {}", r.stderr());
    let o = Command::new(bin("replay")).arg(&out).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(5), "{stdout}");
    assert!(stdout.contains("the recording has gaps") && stdout.contains("states missing"), "{stdout}");
    assert!(r.stderr().contains("asked the controller for a snapshot"), "{}", r.stderr());
    assert!(stdout.contains("replayed from the controller's snapshots after states"), "{stdout}");
    assert!(stdout.contains("replayed around the gaps: all bit-identical"), "{stdout}");
    // more than the stretch before the gap was replayed: the second after it too
    let n: u64 = stdout
        .split("replayed around the gaps")
        .next()
        .and_then(|h| h.rsplit("  ").next())
        .and_then(|l| l.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    assert!(n > 1500, "{n} commands replayed: {stdout}");
}

/// The nice value of each thread of process `pid` (field 19 of /proc/PID/task/TID/stat).
fn nice_values(pid: u32) -> Vec<i64> {
    let mut v = vec![];
    for t in std::fs::read_dir(format!("/proc/{pid}/task")).unwrap().flatten() {
        let stat = std::fs::read_to_string(t.path().join("stat")).unwrap_or_default();
        // after the command's closing parenthesis: state is field 3, nice field 19
        if let Some(rest) = stat.rsplit_once(") ").map(|(_, r)| r) {
            if let Some(n) = rest.split_whitespace().nth(16).and_then(|f| f.parse().ok()) {
                v.push(n);
            }
        }
    }
    assert!(!v.is_empty(), "no threads read for pid {pid}");
    v
}

/// A recorder started after the others records everything from its start at 1 kHz.
#[test]
fn a_recorder_started_late_misses_nothing_from_its_start() {
    let _g = LANES.beside();
    let dir = TempDir::new("rec-late");
    let robot = robot_id("reclate");
    let (mut plant, mut ctl) = system(&robot, dir.path(), "1");
    std::thread::sleep(S);
    let out = dir.path().join("recording");
    let mut r = Proc::spawn("recorder", &bin("recorder"), &["--robot", &robot, "--out", s(&out)], dir.path());
    r.wait_for("recording", 20 * S);
    // a bystander: nice 10 (its default `--nice`), every thread of it, so the loops run first
    let nice = nice_values(r.pid());
    assert!(nice.iter().all(|&n| n == 10), "the recorder's threads' nice values: {nice:?}");
    // 4 s at 1 kHz: the counts below ask for 2.5 s of them (a controller that skipped states
    // in a VM stall, as one did in a full run, answers fewer; what is sent is all recorded)
    std::thread::sleep(4 * S);
    stop(&mut ctl);
    stop(&mut plant);
    std::thread::sleep(S / 2);
    stop(&mut r);
    let (states, states_missed, cmds, cmds_missed) = recorded(&r);
    assert!(states > 2500 && cmds > 2500, "{states} {cmds}");
    assert_eq!((states_missed, cmds_missed), (0, 0), "{}", r.stderr());
    // the controller ran a second before the recording: the recorder asked it for a snapshot,
    // and replay reproduces everything from it bit for bit (issue 20)
    let o = Command::new(bin("replay")).arg(&out).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("the recording starts mid-run") && stdout.contains("replayed from the snapshot"),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("all bit-identical to the recording"), "{stdout}");
    assert_eq!(o.status.code(), Some(0), "{stdout}");
}
