//! The collision guard with the real processes (issue 24): plant-sim with a map, and the firmware
//! emulator's walls behind bridge-serial on a pseudo-terminal. Missions straight at a wall at
//! three speeds come to rest at least the standoff from it; a killed controller and a stray
//! publisher sending the top speed at the wall are held by the guard in the process that
//! commands the wheels.

use std::process::Command;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use runtime::clock::monotonic_ns;
use runtime::Bus;
use shared_types::VelocityCommand;
use system_tests::{bin, robot_id, workspace_root, Csv, Proc, TempDir};

static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

const S: Duration = Duration::from_secs(1);
/// The front wall of `maps/room.map` [m], the P3-DX's radius, the guard's default standoff and
/// the deploy profile's distance a from the axle to the point of interest the logs record.
const WALL_X: f64 = 4.5;
const RADIUS: f64 = 0.25;
const STANDOFF: f64 = 0.10;
const A: f64 = 0.2;

fn room() -> String {
    workspace_root().join("maps/room.map").to_str().unwrap().to_string()
}

/// The body's gap to the front wall at each row of a state log (its x is the point of interest).
fn gaps(log: &Csv) -> Vec<f64> {
    log.f64s("x").iter().map(|h| WALL_X - (h - A) - RADIUS).collect()
}

/// `mission send ...` for `robot`; its exit code and its output.
fn mission(robot: &str, args: &[&str]) -> (Option<i32>, String) {
    let o = Command::new(bin("mission")).args(["--robot", robot]).args(args).output().unwrap();
    (o.status.code(), format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr)))
}

/// Answers every state of `robot` with `u` [m/s] straight ahead for `secs`, as a stray
/// publisher would (once the killed controller's publisher has been cleaned up).
fn stray(robot: &str, u: f64, secs: f64) {
    let bus = Bus::open(robot, "stray").unwrap();
    let t0 = Instant::now();
    let cmd_pub = loop {
        match bus.command_publisher() {
            Ok(p) => break p,
            Err(e) => {
                assert!(t0.elapsed() < 20 * S, "the dead controller's publisher was never cleaned up: {e}");
                std::thread::sleep(S / 5);
            }
        }
    };
    let (ready, states) = (bus.command_ready_notifier().unwrap(), bus.state_subscriber(1).unwrap());
    let t = Instant::now();
    let mut last = 0;
    while t.elapsed().as_secs_f64() < secs {
        if let (Some(s), _) = states.latest().unwrap() {
            if s.seq != last {
                last = s.seq;
                let now = monotonic_ns();
                cmd_pub
                    .send(VelocityCommand { timestamp_ns: now, seq: s.seq, state_seq: s.seq, u_ref: u, w_ref: 0.0 })
                    .unwrap();
                ready.notify().unwrap();
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Issue 24: on plant-sim with the room's map, a goto 1.5 m beyond the front wall at 0.3 m/s,
/// 0.45 m/s and the top speed: blocked, at rest at least the standoff from the wall, no contact;
/// the mission fails after `blocked_fail_s` saying why.
#[test]
fn missions_at_a_wall_on_plant_sim_rest_short_of_it_at_every_speed() {
    let _g = serial();
    let mut table = vec![];
    for (fraction, speed) in [(0.4, 0.3), (0.6, 0.45), (1.0, 0.75)] {
        let dir = TempDir::new("guard-plant-wall");
        let robot = robot_id("guardwall");
        let out = dir.path().join("out");
        let sets = [
            format!("controller.mission.speed_fraction={fraction}"),
            "controller.mission.blocked_fail_s=4".to_string(),
        ];
        let mut sim = Proc::spawn(
            "sim-system",
            &bin("sim-system"),
            &[
                "--robot",
                &robot,
                "--deploy",
                "--idle",
                "--map",
                &room(),
                "--time-scale",
                "4",
                "--duration-s",
                "80",
                "--no-record",
                "--out",
                out.to_str().unwrap(),
                "--set",
                &sets[0],
                "--set",
                &sets[1],
            ],
            dir.path(),
        );
        sim.wait_for("collision guard on", 30 * S);
        std::thread::sleep(S);
        let (code, said) = mission(&robot, &["send", "--goto", "6,0", "--wait"]);
        assert_eq!(code, Some(5), "the mission fails, blocked: {said}");
        assert!(said.contains("blocked for") && said.contains("obstacle") && said.contains("m ahead"), "{said}");
        assert!(said.contains("blocked"), "the status showed it blocked: {said}");
        sim.interrupt();
        sim.wait_exit(30 * S).expect("sim-system stops");
        let log = Csv::read(&out.join("plant.csv"));
        let top = log.f64s("u").iter().cloned().fold(0.0, f64::max);
        let g = gaps(&log);
        let (closest, rest) = (g.iter().cloned().fold(f64::INFINITY, f64::min), *g.last().unwrap());
        eprintln!(
            "plant-sim, at {speed} m/s (reached {top:.2}): rests {rest:.3} m from the wall, closest {closest:.3} m"
        );
        assert!(top > speed - 0.03, "it reached the mission's speed: {top}");
        assert!(closest >= STANDOFF, "at {speed} m/s it came within {closest:.3} m of the wall");
        assert!(!sim.stderr().contains("bumper pressed"), "no bumper: {}", sim.stderr());
        table.push((speed, rest));
    }
    eprintln!("| speed [m/s] | rest distance from the wall [m] |");
    for (s, r) in table {
        eprintln!("| {s} | {r:.3} |");
    }
}

/// Issue 24: the controller killed with -9 mid-mission, then a stray publisher sending 0.75 m/s
/// at the wall for 15 s: plant-sim's guard holds the robot short of it.
#[test]
fn a_killed_controller_and_a_stray_publisher_at_the_wall_are_held_by_plant_sim() {
    let _g = serial();
    let dir = TempDir::new("guard-plant-stray");
    let robot = robot_id("guardstray");
    let log = dir.path().join("plant.csv");
    let mut p = Proc::spawn(
        "plant",
        &bin("plant-sim"),
        &["run", "--robot", &robot, "--deploy", "--map", &room(), "--log", log.to_str().unwrap()],
        dir.path(),
    );
    p.wait_for("plant-sim running", 30 * S);
    let mut c =
        Proc::spawn("controller", &bin("controller"), &["run", "--robot", &robot, "--deploy", "--idle"], dir.path());
    c.wait_for("controller", 30 * S);
    let (code, said) = mission(&robot, &["send", "--goto", "6,0"]);
    assert_eq!(code, Some(0), "{said}");
    std::thread::sleep(3 * S);
    c.kill9();
    stray(&robot, 0.75, 15.0);
    std::thread::sleep(S);
    p.interrupt();
    p.wait_exit(20 * S).expect("plant-sim stops");
    let rows = Csv::read(&log);
    let g = gaps(&rows);
    let closest = g.iter().cloned().fold(f64::INFINITY, f64::min);
    let top = rows.f64s("u").iter().cloned().fold(0.0, f64::max);
    eprintln!("stray 0.75 m/s at the wall on plant-sim: reached {top:.2} m/s, closest {closest:.3} m");
    assert!(top > 0.6, "the stray publisher did drive it: {top}");
    assert!(closest >= STANDOFF, "the guard held the robot {closest:.3} m from the wall\n{}", p.stderr());
}

/// Issue 24: the same through the bridge: the firmware emulator (the room's walls, its P3-DX
/// sonar in the SIPs) on a pseudo-terminal, bridge-serial, the controller with the deploy
/// profile. A goto beyond the wall rests short of it; then the controller is killed and a stray
/// publisher sends 0.75 m/s at the wall: the bridge's guard holds.
#[test]
fn behind_the_bridge_the_emulators_sonar_keeps_the_robot_off_its_wall() {
    let _g = serial();
    let dir = TempDir::new("guard-bridge");
    let tty = dir.path().join("robot-tty").to_str().unwrap().to_string();
    let elog = dir.path().join("emulator.csv");
    let deploy = workspace_root().join("scenarios/deploy.toml").to_str().unwrap().to_string();
    let mut e = Proc::spawn(
        "emulator",
        &bin("arcos"),
        &["--motion", "paper", "--pty", &tty, "--map", &room(), "--config", &deploy, "--log", elog.to_str().unwrap()],
        dir.path(),
    );
    e.wait_for("firmware emulator", 20 * S);
    let robot = robot_id("guardbridge");
    let mut b = Proc::spawn(
        "bridge",
        &bin("bridge-serial"),
        &["run", "--robot", &robot, "--pty", &tty, "--deploy"],
        dir.path(),
    );
    b.wait_for("collision guard on", 20 * S);
    let mut c = Proc::spawn(
        "controller",
        &bin("controller"),
        &["run", "--robot", &robot, "--deploy", "--idle", "--set", "controller.mission.blocked_fail_s=4"],
        dir.path(),
    );
    c.wait_for("controller", 30 * S);
    std::thread::sleep(2 * S);
    let (code, said) = mission(&robot, &["send", "--goto", "6,0", "--wait"]);
    assert_eq!(code, Some(5), "blocked, then failed: {said}");
    assert!(said.contains("obstacle"), "{said}");
    let rest = *gaps(&Csv::read(&elog)).last().unwrap();
    c.kill9();
    stray(&robot, 0.75, 8.0);
    std::thread::sleep(S);
    b.interrupt();
    b.wait_exit(20 * S).expect("the bridge stops");
    e.interrupt();
    e.wait_exit(20 * S);
    let log = Csv::read(&elog);
    let g = gaps(&log);
    let closest = g.iter().cloned().fold(f64::INFINITY, f64::min);
    eprintln!("emulator behind the bridge: the goto rests {rest:.3} m from the wall; with the stray at 0.75 m/s, closest {closest:.3} m");
    assert!(rest >= STANDOFF && closest >= STANDOFF, "rest {rest:.3}, closest {closest:.3}\n{}", b.stderr());
}

/// A malformed map is refused at start with its file and line; a configuration that would make
/// the guard ineffective is refused naming the key.
#[test]
fn a_bad_map_or_an_ineffective_guard_is_refused_at_start() {
    let dir = TempDir::new("guard-bad-map");
    let bad = dir.path().join("bad.map");
    std::fs::write(&bad, "2D-Map\nLINES\n0 0 1000 0\n0 0 1000\n").unwrap();
    let robot = robot_id("guardbadmap");
    let o = Command::new(bin("plant-sim"))
        .args(["run", "--robot", &robot, "--map", bad.to_str().unwrap(), "--duration-s", "1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("bad.map") && err.contains("line 4") && err.contains("`0 0 1000`"), "{err}");
    for (set, key) in [
        ("guard.standoff_m=-0.1", "guard.standoff_m"),
        ("guard.slow_zone_m=0.05", "guard.slow_zone_m"),
        ("guard.decel_mps2=2.0", "guard.decel_mps2"),
    ] {
        let o = Command::new(bin("plant-sim"))
            .args(["run", "--robot", &robot, "--set", set, "--duration-s", "1"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(key), "{set}: {err}");
    }
}
