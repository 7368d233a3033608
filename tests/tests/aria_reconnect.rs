//! Issue 28 (4): an ARIA program connects whenever it starts after a dead one. A client that
//! connects as ARIA's `asyncConnectHandler` does (`system_tests::aria_connect`: flush, 75 ms,
//! one packet per sync step, a drain only after a "stopped" SIP) drives at 300 mm/s and is
//! killed; another is started before the firmware's watchdog halts the robot, during the
//! deceleration after the halt, and at rest, on the emulator's pty and over TCP. Each connects
//! within its first two attempts, and the dead client's velocity never comes back.

use std::fs::{File, OpenOptions};
use std::net::TcpStream;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::time::Duration;

use system_tests::aria_connect::{AriaConnect, Attempt, Port, Seen};
use system_tests::{bin, Proc, TempDir};

const S: Duration = Duration::from_secs(1);

fn open_pty(path: &Path) -> File {
    let f =
        OpenOptions::new().read(true).write(true).custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK).open(path).unwrap();
    system_tests::aria_client::raw(&f).unwrap();
    f
}

/// Up to `n` attempts; the attempts made.
fn connect<P: Port>(c: &mut AriaConnect<P>, n: usize) -> Vec<Attempt> {
    let mut made = vec![];
    for _ in 0..n {
        let a = c.attempt();
        let done = a.connected;
        made.push(a);
        if done {
            break;
        }
    }
    made
}

/// One round: a client drives at 300 mm/s and dies; another starts `delay` later, connects and
/// listens 1.5 s. Returns its attempts and the SIPs it saw.
fn round<P: Port>(open: &dyn Fn() -> P, delay: Duration) -> (Vec<Attempt>, Vec<Seen>) {
    let mut dead = AriaConnect::new(open());
    let made = connect(&mut dead, 3);
    assert!(made.last().is_some_and(|a| a.connected), "the first client connects: {made:?}");
    let seen = dead.drive(300, 2 * S);
    assert!(seen.iter().any(|s| s.2 >= 299.0), "it drives at 300 mm/s: {:?}", seen.last());
    drop(dead.into_port());
    std::thread::sleep(delay);
    let mut next = AriaConnect::new(open());
    let made = connect(&mut next, 2);
    let seen = if made.last().is_some_and(|a| a.connected) { next.listen(S + S / 2) } else { vec![] };
    next.close();
    // the emulator takes the CLOSE before the next round's client opens the port
    std::thread::sleep(Duration::from_millis(300));
    (made, seen)
}

/// The dead client's velocity never comes back: from the first SIP the new client sees, the
/// speed only falls (within the SIP's resolution), and the robot is at rest at the end.
fn check(what: &str, made: &[Attempt], seen: &[Seen]) {
    assert!(made.last().is_some_and(|a| a.connected), "{what}: no connection in two attempts: {made:?}");
    assert!(seen.len() >= 10, "{what}: SIPs after OPEN: {seen:?}");
    for w in seen.windows(2) {
        assert!(w[1].2.abs() <= w[0].2.abs() + 1.0, "{what}: the speed rose again: {seen:?}");
    }
    assert_eq!(seen.last().unwrap().2, 0.0, "{what}: at rest at the end: {seen:?}");
}

struct Emu {
    proc: Proc,
    _dir: TempDir,
    tty: PathBuf,
}

fn emulator(name: &str, extra: &[&str]) -> Emu {
    let dir = TempDir::new(name);
    let tty = dir.path().join("robot-tty");
    let mut args = vec!["--pty", tty.to_str().unwrap()];
    args.extend_from_slice(extra);
    let proc = Proc::spawn("emulator", &bin("arcos"), &args, dir.path());
    proc.wait_for("firmware emulator", 20 * S);
    Emu { proc, _dir: dir, tty }
}

/// The window that failed (3 of 14 starts): the new client started 2.0-2.3 s after the death,
/// as the watchdog halts the robot (the pulse watchdog at 2 s, its default then) and it
/// decelerates from 300 mm/s; 20 starts on the pty.
#[test]
fn an_aria_client_started_while_the_halted_robot_decelerates_connects() {
    // four emulators, each with its own pty, take five starts each at once (the rounds are
    // mostly waiting: the 20 starts in a quarter of the time)
    let lanes: Vec<_> = (0..4u32)
        .map(|lane| {
            std::thread::spawn(move || {
                let e = emulator(&format!("aria-decel-{lane}"), &["--pulse-watchdog-ms", "2000"]);
                let tty = e.tty.clone();
                let open = move || open_pty(&tty);
                let mut report = vec![];
                for k in (lane * 5)..(lane * 5 + 5) {
                    let delay = Duration::from_millis(2000 + 300 * k as u64 / 19);
                    let (made, seen) = round(&open, delay);
                    report.push(format!(
                        "{:?}: {} attempt(s), {:?}",
                        delay,
                        made.len(),
                        made.iter().map(|a| a.read.clone()).collect::<Vec<_>>()
                    ));
                    check(&format!("start {k} after {delay:?}\n{}", e.proc.stderr()), &made, &seen);
                }
                report
            })
        })
        .collect();
    let mut report = vec![];
    for l in lanes {
        match l.join() {
            Ok(r) => report.extend(r),
            Err(panic) => std::panic::resume_unwind(panic),
        }
    }
    println!("{}", report.join("\n"));
}

/// With the default pulse watchdog (1 s: the robot halts 1 s after the dead client's last VEL
/// and is at rest 1 s later): before the halt (the dead client's session still open, the
/// robot moving), during the deceleration and at rest, on the pty and over TCP (where the dead
/// client's socket closes its session at once).
#[test]
fn an_aria_client_connects_before_the_halt_and_at_rest_on_the_pty_and_over_tcp() {
    let e = emulator("aria-windows", &[]);
    let tty = e.tty.clone();
    let open = move || open_pty(&tty);
    for ms in [300u64, 700, 1150, 1500, 2500, 4000] {
        let (made, seen) = round(&open, Duration::from_millis(ms));
        check(&format!("pty, {ms} ms after the death\n{}", e.proc.stderr()), &made, &seen);
    }
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let addr = format!("127.0.0.1:{port}");
    let dir = TempDir::new("aria-tcp");
    let proc = Proc::spawn("emulator", &bin("arcos"), &["--tcp", &addr], dir.path());
    proc.wait_for("firmware emulator", 20 * S);
    let open = move || {
        let s = TcpStream::connect(&addr).unwrap();
        s.set_nonblocking(true).unwrap();
        s
    };
    for ms in [300u64, 1500, 2150, 4000] {
        let (made, seen) = round(&open, Duration::from_millis(ms));
        check(&format!("tcp, {ms} ms after the death\n{}", proc.stderr()), &made, &seen);
    }
}
