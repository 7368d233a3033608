//! Interoperability with an independent client: the `soar` package's ARCOS client (PyPI,
//! serial only) drives our firmware emulator through a pseudo-terminal: CLOSE before sync,
//! sync, bare OPEN, PULSE thread, SONAR flags, CONFIG, IOREQUEST, and a VEL that moves the robot.
//!
//! The client runs from a virtual environment in `target/soar-venv`, created here when missing
//! (`.ci/run` creates it up front): `soar==1.5.2` without its plotting dependencies, and
//! `pyserial<4`.

use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

use system_tests::{bin, workspace_root, Proc, TempDir};

fn soar_python() -> PathBuf {
    let venv = workspace_root().join("target").join("soar-venv");
    let python = venv.join("bin").join("python");
    let ready = Command::new(&python).args(["-c", "import serial, soar"]).status().is_ok_and(|s| s.success());
    if !ready {
        let st = Command::new("python3").args(["-m", "venv"]).arg(&venv).status().expect("python3 -m venv");
        assert!(st.success(), "creating the venv at {} failed", venv.display());
        let st = Command::new(&python)
            .args(["-m", "pip", "install", "--quiet", "--no-deps", "soar==1.5.2", "pyserial>=3,<4"])
            .status()
            .expect("pip install");
        assert!(st.success(), "installing soar into {} failed", venv.display());
    }
    python
}

#[test]
fn the_soar_arcos_client_drives_our_emulator_over_a_pty() {
    let python = soar_python();
    let dir = TempDir::new("soar");
    let tty = dir.path().join("robot-tty");
    let tty_s = tty.to_str().unwrap();
    let e = Proc::spawn("emulator", &bin("plant-sim"), &["arcos", "--pty", tty_s], dir.path());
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
