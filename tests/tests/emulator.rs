//! The firmware emulator (`arcos`) as ARIA programs meet it: each test starts the
//! real emulator on a pseudo-terminal and drives it through our protocol library's client link,
//! as a client program drives a robot: position commands (HEAD, MOVE), the profile's
//! acceleration and deceleration, E_STOP, IOREQUEST, CONFIG, sonar on a map, stalls and
//! bumpers, and a client killed mid-drive.

use std::path::{Path, PathBuf};
use std::time::Duration;

use aria_protocol::command::id;
use aria_protocol::link::LinkConfig;
use aria_protocol::units::th_to_rad;
use system_tests::aria_client::{AriaClient, Seen};
use system_tests::{bin, Csv, Proc, TempDir};

const S: Duration = Duration::from_secs(1);

/// A client that steers by position commands: no velocity refresh (it would cancel them).
fn position_client() -> LinkConfig {
    LinkConfig { setpoint_refresh_ns: u64::MAX / 4, ..Default::default() }
}

struct Emu {
    proc: Proc,
    tty: PathBuf,
    log: PathBuf,
    _dir: TempDir,
}

fn emulator(name: &str, extra: &[&str], map: Option<&str>) -> Emu {
    let dir = TempDir::new(name);
    let tty = dir.path().join("robot-tty");
    let log = dir.path().join("emulator.csv");
    let map_path = dir.path().join("world.map");
    let mut args = vec!["--pty", tty.to_str().unwrap(), "--log", log.to_str().unwrap()];
    if let Some(text) = map {
        std::fs::write(&map_path, text).unwrap();
        args.extend(["--map", map_path.to_str().unwrap()]);
    }
    args.extend_from_slice(extra);
    let proc = Proc::spawn("emulator", &bin("arcos"), &args, dir.path());
    proc.wait_for("firmware emulator", 20 * S);
    Emu { proc, tty, log, _dir: dir }
}

fn connect(e: &Emu, cfg: LinkConfig) -> AriaClient {
    AriaClient::connect(&e.tty, cfg, 10 * S).unwrap_or_else(|err| panic!("{err}\nemulator:\n{}", e.proc.stderr()))
}

/// Translational velocity [mm/s] a SIP reports.
fn vel(s: &Seen) -> f64 {
    (s.sip.l_vel as f64 + s.sip.r_vel as f64) / 2.0
}

fn stopped_after(c: &mut AriaClient, timeout: Duration) -> bool {
    let start = c.sips.len();
    c.run_until(timeout, |c| c.sips.len() > start + 2 && !c.last().sip.moving)
}

fn deg(rad: f64) -> f64 {
    rad.to_degrees()
}

#[test]
fn head_to_90_degrees_settles_within_a_degree_at_the_setrv_speed() {
    let e = emulator("emu-head", &[], None);
    let mut c = connect(&e, position_client());
    c.run_for(S / 2);
    c.command(id::HEAD, 90);
    assert!(c.run_until(3 * S, |c| c.last().sip.moving), "HEAD starts a turn");
    assert!(stopped_after(&mut c, 10 * S), "the turn ends");
    c.run_for(S / 2);
    let last = c.last();
    let heading = deg(th_to_rad(last.sip.th));
    assert!((heading - 90.0).abs() < 1.0, "settled at {heading:.2} deg");
    assert_eq!(last.sip.control, 1024, "CONTROL reports the heading setpoint (90 deg)");
    let peak = c.sips.iter().filter_map(|s| s.sip.tail.map(|t| t.rot_vel_x10.abs())).max().unwrap();
    assert!(peak <= 1000 && peak > 900, "turned at the SETRV speed (100 deg/s): peak {} deg/s", peak as f64 / 10.0);
    // DHEAD is relative to the heading, DCHEAD to the setpoint
    c.command(id::DHEAD, -45);
    assert!(stopped_after(&mut c, 10 * S));
    c.command(id::DCHEAD, -45);
    assert!(stopped_after(&mut c, 10 * S));
    c.run_for(S / 2);
    let heading = deg(th_to_rad(c.last().sip.th));
    assert!(heading.abs() < 1.0, "back to 0 deg: {heading:.2}");
    // a velocity command cancels the heading
    c.velocity(0, 20);
    c.run_for(2 * S);
    assert!(deg(th_to_rad(c.last().sip.th)) > 10.0, "RVEL turns past the old setpoint");
    c.close();
}

#[test]
fn move_500_mm_stops_within_5_mm_along_the_profile() {
    let e = emulator("emu-move", &[], None);
    let mut c = connect(&e, position_client());
    c.run_for(S / 2);
    let x0 = c.last().pose.0;
    c.command(id::MOVE, 500);
    assert!(c.run_until(3 * S, |c| c.last().sip.moving));
    assert!(stopped_after(&mut c, 15 * S), "the move ends");
    c.run_for(S / 2);
    let moved = (c.last().pose.0 - x0) * 1000.0;
    assert!((moved - 500.0).abs() < 5.0, "moved {moved:.1} mm");
    let peak = c.sips.iter().map(vel).fold(0.0, f64::max);
    assert!(peak <= 750.0 + 1.0, "at most the SETV speed: {peak}");
    // backwards, then a VEL cancels a MOVE
    c.command(id::MOVE, -300);
    c.run_for(S / 2);
    c.velocity(0, 0);
    assert!(stopped_after(&mut c, 5 * S));
    let back = (c.last().pose.0 - x0) * 1000.0;
    assert!(back > 250.0 && back < 480.0, "the MOVE was cut short by VEL 0: at {back:.0} mm");
    c.close();
}

#[test]
fn acceleration_and_deceleration_are_kept_apart_and_e_stop_uses_the_top_deceleration() {
    let e = emulator("emu-accel", &[], None);
    let mut c = connect(&e, LinkConfig::default());
    let cfg = c.config.expect("CONFIG answered");
    // CONFIG reports the scenario's robot: 0.75 m/s, 100 deg/s, 0.3 m/s^2, 100 deg/s^2
    assert_eq!((cfg.trans_vel_top, cfg.trans_vel_max, cfg.trans_acc_top), (750, 750, 300));
    assert_eq!((cfg.rot_vel_top, cfg.rot_vel_max, cfg.rot_acc_top), (100, 100, 100));
    assert_eq!((cfg.trans_accel, cfg.trans_decel), (300, 300));
    assert!(cfg.trans_kp > 0 && cfg.rot_kp > 0, "PID fields are set");
    c.command(id::SETA, 100);
    c.command(id::SETA, -1000); // a deceleration: the acceleration stays 100
    c.velocity(200, 0);
    let t0 = c.t();
    assert!(c.run_until(5 * S, |c| vel(&c.last()) >= 199.0), "reaches 200 mm/s");
    let ramp = c.t() - t0;
    assert!(ramp > 1.7, "accelerated at 100 mm/s^2, not 300: {ramp:.2} s to 200 mm/s");
    // the deceleration (clamped to the top, 300) stops it in about 0.7 s
    c.velocity(0, 0);
    let t0 = c.t();
    assert!(stopped_after(&mut c, 5 * S));
    assert!(c.t() - t0 < 1.3, "decelerated at 300 mm/s^2: {:.2} s", c.t() - t0);
    // a gentle deceleration, then E_STOP: it stops at the top deceleration anyway
    c.command(id::SETA, 300);
    c.command(id::SETA, -50);
    c.velocity(300, 0);
    assert!(c.run_until(5 * S, |c| vel(&c.last()) >= 299.0));
    c.bare(id::ESTOP);
    let t0 = c.t();
    assert!(stopped_after(&mut c, 8 * S));
    let took = c.t() - t0;
    assert!(took < 1.6, "E_STOP at 300 mm/s^2 (1 s), not the 50 mm/s^2 set (6 s): {took:.2} s");
    assert!(c.last().sip.estop());
    c.close();
}

#[test]
fn iorequest_0_1_2_stop_answer_once_and_stream() {
    let e = emulator("emu-io", &[], None);
    let mut c = connect(&e, LinkConfig::default());
    c.command(id::IOREQUEST, 1);
    c.run_for(S);
    assert_eq!(c.ios.len(), 1, "IOREQUEST 1: one IOpac");
    c.command(id::IOREQUEST, 2);
    c.run_for(2 * S);
    let streamed = c.ios.len() - 1;
    assert!((15..=25).contains(&streamed), "IOREQUEST 2: one per SIP cycle, {streamed} in 2 s");
    c.command(id::IOREQUEST, 0);
    c.run_for(S / 2);
    let n = c.ios.len();
    c.run_for(S);
    assert_eq!(c.ios.len(), n, "IOREQUEST 0 stops the stream");
    assert_eq!(c.ios[0].1.n_dig_in, 4);
    c.close();
}

/// A wall across x = 2 m, 4 m long.
const WALL: &str = "2D-Map\nNumLines: 1\nLINES\n2000 -2000 2000 2000\nDATA\n";

#[test]
fn sonar_reads_a_known_wall_within_its_noise_in_the_firing_order() {
    let e = emulator("emu-sonar", &["--sonar-noise-mm", "10"], Some(WALL));
    let mut c = connect(&e, LinkConfig::default());
    c.run_for(2 * S);
    let readings: Vec<(u8, u16)> =
        c.sips.iter().flat_map(|s| s.sip.sonars[..s.sip.sonar_count as usize].to_vec()).collect();
    assert!(readings.len() >= 80, "about 50 readings a second: {}", readings.len());
    // the arrays fire in their polling sequence: front 0..7 and rear 8..15 in turn
    let front: Vec<u8> = readings.iter().map(|r| r.0).filter(|&d| d < 8).collect();
    assert!(front.windows(2).all(|w| w[1] == (w[0] + 1) % 8), "front order {front:?}");
    assert!(c.sips.iter().all(|s| s.sip.sonar_count <= 16));
    // discs 3 and 4 face +-10 deg from x = 166 mm: the wall is 1834 mm away; sigma 10 mm
    for disc in [3u8, 4] {
        let r: Vec<f64> = readings.iter().filter(|r| r.0 == disc).map(|r| r.1 as f64).collect();
        assert!(r.len() >= 3, "disc {disc} fired: {r:?}");
        assert!(r.iter().all(|v| (v - 1834.0).abs() < 40.0), "disc {disc}: {r:?}");
    }
    // the rear discs see nothing within the range
    assert!(readings.iter().filter(|r| r.0 >= 8).all(|r| r.1 == 5000));
    // SONAR 0 turns them off
    c.command(id::SONAR, 0);
    c.run_for(S / 2);
    let n = c.sips.len();
    c.run_for(S);
    assert!(c.sips[n..].iter().all(|s| s.sip.sonar_count == 0 && s.sip.flags & 0x1E == 0));
    c.close();
}

#[test]
fn a_robot_driving_into_a_wall_stalls_and_reports_its_front_bumpers() {
    let e = emulator("emu-stall", &[], Some(WALL));
    let mut c = connect(&e, LinkConfig::default());
    c.velocity(400, 0);
    assert!(c.run_until(15 * S, |c| c.last().sip.stalled()), "stalls at the wall");
    c.run_for(S);
    let s = c.last();
    // the body (radius 250 mm) stops at the wall: the axle at 1.75 m
    assert!((s.pose.0 - 1.75).abs() < 0.01, "stopped at x = {:.3} m", s.pose.0);
    assert!(
        s.sip.stalled() && s.sip.stall_bumpers & 0xFE00 != 0,
        "stall and front bumper bits: {:#06x}",
        s.sip.stall_bumpers
    );
    assert_eq!(s.sip.stall_bumpers & 0x00FE, 0, "no rear bumper");
    assert!(s.sip.stall_bumpers & (1 << 11) != 0, "the middle front segment: {:#06x}", s.sip.stall_bumpers);
    // backing off frees it
    c.velocity(-200, 0);
    c.run_for(2 * S);
    let s = c.last();
    assert!(s.pose.0 < 1.6 && !s.sip.stalled() && !s.sip.bumped(), "{:.3} {:#06x}", s.pose.0, s.sip.stall_bumpers);
    c.close();
}

#[test]
fn a_killed_client_leaves_the_robot_stopped_and_a_new_client_connects_at_once() {
    let e = emulator("emu-kill", &[], None);
    let mut a = connect(&e, LinkConfig::default());
    a.velocity(250, 0);
    assert!(a.run_until(5 * S, |c| vel(&c.last()) >= 249.0));
    let died = runtime::clock::monotonic_ns();
    a.die();
    std::thread::sleep(Duration::from_millis(2500));
    // after the pulse watchdog (1 s without a command while driving on a velocity; the
    // firmware's own watchdog would wait 2 s) it decelerates at 300 mm/s^2: stopped 0.83 s later
    let mut b = connect(&e, LinkConfig::default());
    assert_eq!((b.connects, b.sync_failures), (1, 0), "the new client connected at its first attempt");
    assert!(b.run_until(2 * S, |c| c.sips.len() > 3 && !c.last().sip.moving), "the new session reports stopped");
    b.run_for(2 * S);
    assert!(b.sips.iter().all(|s| vel(s) == 0.0 && !s.sip.moving), "the dead client's velocity never came back");
    // immediately after a death too (the old session still open, no halt yet)
    b.velocity(250, 0);
    assert!(b.run_until(5 * S, |c| vel(&c.last()) >= 249.0));
    b.die();
    let mut c = connect(&e, LinkConfig::default());
    assert_eq!((c.connects, c.sync_failures), (1, 0));
    c.run_for(2 * S);
    assert!(!c.last().sip.moving && vel(&c.last()) == 0.0, "the new session starts at rest");
    c.close();
    std::thread::sleep(S / 2);
    let mut p = e.proc;
    p.interrupt();
    assert!(p.wait_exit(10 * S).is_some());
    // from the emulator's log: at rest by watchdog + v/decel after the first death
    let log = Csv::read(&e.log);
    let (mono, u) = (log.f64s("mono_ns"), log.f64s("u"));
    let rest = (0..mono.len()).find(|&i| mono[i] > died as f64 && u[i] == 0.0).expect("came to rest");
    let after_ms = (mono[rest] - died as f64) / 1e6;
    assert!(after_ms < 1000.0 + 834.0 + 150.0, "at rest {after_ms:.0} ms after the death");
    // (the watchdog counts from the last VEL, which the link refreshes every 500 ms)
    assert!(after_ms > 1000.0 - 500.0 + 834.0 - 150.0, "the firmware waited for its watchdog: {after_ms:.0} ms");
}

#[test]
fn firmware_motion_reaches_the_setpoint_and_paper_motion_follows_eq_1() {
    let rate = |motion: &str| {
        let e = emulator(&format!("emu-{motion}"), &["--motion", motion], None);
        let mut c = connect(&e, LinkConfig::default());
        c.velocity(0, 50);
        c.run_for(3 * S);
        let r = c.last().sip.tail.unwrap().rot_vel_x10 as f64 / 10.0;
        c.close();
        r
    };
    let firmware = rate("firmware");
    assert!((firmware - 50.0).abs() < 0.11, "the firmware's speed loop reaches 50 deg/s: {firmware}");
    let paper = rate("paper");
    // eq. (1) at steady state: w = w_ref / theta_6 (theta_6 = 1.0768 for the author's P3-DX)
    assert!((paper - 50.0 / 1.0768).abs() < 0.5, "paper: {paper}");
}

#[test]
fn bad_maps_are_refused_with_the_line() {
    let dir = TempDir::new("emu-badmap");
    let map = dir.path().join("bad.map");
    std::fs::write(&map, "LINES\n0 0 1000\n").unwrap();
    let tty = dir.path().join("tty");
    let out = std::process::Command::new(bin("arcos"))
        .args(["--pty", tty.to_str().unwrap(), "--map", map.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("bad.map") && err.contains("line 2"), "{err}");
    assert!(!Path::new(&tty).exists(), "nothing was started");
}

/// Issue 18: an ARIA program driving at 300 mm/s is killed and started again 0.7 s later,
/// while the robot still moves. Its SYNC0s landed in the dead session as PULSEs and fed its
/// watchdog: "Could not connect", and the robot drove on. Now the pulse watchdog halts it, the
/// next SYNC0 starts the new session, and the dead client's velocity never comes back.
#[test]
fn an_aria_program_restarted_while_the_robot_moves_connects_and_the_robot_stops() {
    let e = emulator("emu-aria-restart", &[], None);
    let mut a = connect(&e, LinkConfig::default());
    a.velocity(300, 0);
    assert!(a.run_until(5 * S, |c| vel(&c.last()) >= 299.0));
    let died = runtime::clock::monotonic_ns();
    a.die();
    std::thread::sleep(Duration::from_millis(700));
    let (tries, connected_at, port) =
        system_tests::aria_client::aria_style_connect(&e.tty).unwrap_or_else(|why| panic!("{why}"));
    let after = connected_at.elapsed();
    eprintln!("the restarted ARIA-style client connected after {tries} SYNC0 tries");
    // listen to the new session's SIPs for 2 s: the robot is stopped, and stays so
    std::thread::sleep(2 * S - after.min(2 * S));
    drop(port);
    let mut p = e.proc;
    p.interrupt();
    assert!(p.wait_exit(10 * S).is_some());
    let log = Csv::read(&e.log);
    let (mono, u, u_ref) = (log.f64s("mono_ns"), log.f64s("u"), log.f64s("u_ref"));
    let rest = (0..mono.len()).find(|&i| mono[i] > died as f64 && u[i] == 0.0).expect("came to rest");
    let rest_ms = (mono[rest] - died as f64) / 1e6;
    // the pulse watchdog (1 s; the firmware watchdog 2 s) and then the deceleration from 300 mm/s
    // at 300 mm/s^2 (1 s)
    assert!(rest_ms < 2000.0 + 1000.0 + 300.0, "at rest {rest_ms:.0} ms after the death");
    assert!((rest..mono.len()).all(|i| u_ref[i] == 0.0 && u[i] == 0.0), "the dead client's velocity never came back");
}
