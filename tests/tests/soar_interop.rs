//! Interoperability with an independent client: the `soar` package's ARCOS client (PyPI,
//! serial only) drives our firmware emulator through a pseudo-terminal: CLOSE before sync,
//! sync, bare OPEN, PULSE thread, SONAR flags, CONFIG, IOREQUEST, and a VEL that moves the robot.
//!
//! The client runs from the tests' virtual environment (`system_tests::test_python`).

use std::process::Command;
use std::time::Duration;

use system_tests::{bin, test_python, workspace_root, Proc, TempDir};

#[test]
fn the_soar_arcos_client_drives_our_emulator_over_a_pty() {
    let python = test_python();
    let dir = TempDir::new("soar");
    let tty = dir.path().join("robot-tty");
    let tty_s = tty.to_str().unwrap();
    // soar sends VEL once and then only pulses for 2.5 s: the pulse watchdog (2 s) would halt it
    let e = Proc::spawn("emulator", &bin("arcos"), &["--pty", tty_s, "--pulse-watchdog-ms", "0"], dir.path());
    e.wait_for("firmware emulator", Duration::from_secs(20));
    let script = workspace_root().join("tests").join("interop").join("soar_client.py");
    let out = Command::new(&python).arg(&script).arg(tty_s).output().expect("run the soar client");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "soar client failed:\n{stdout}\n{stderr}\nemulator:\n{}", e.stderr());
    assert!(stdout.contains("soar interop: all checks passed"), "{stdout}");
    let emu = e.stderr();
    // soar writes a CLOSE, closes and reopens the port, then flushes its output queue
    // (tcflush): when the emulator has not read the CLOSE by then, soar itself discards it. So
    // the emulator either ignored it or never got it; it never took it for a session command.
    // (link_server.rs checks the ignore itself deterministically.)
    let ignored = emu.contains("ignored a CLOSE before sync");
    eprintln!("pre-sync CLOSE reached the emulator: {ignored}");
    assert_eq!(emu.matches("session closed").count(), 1, "one session, closed once by soar's disconnect:\n{emu}");
    assert!(emu.contains("session open") && emu.contains("session closed"), "{emu}");
}
