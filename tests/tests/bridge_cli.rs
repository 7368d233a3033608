//! `bridge-serial run` refuses a link that can never work, with the link named and a non-zero
//! exit, instead of retrying forever; a link that may come back is retried.

use std::process::Command;
use std::time::{Duration, Instant};

use system_tests::{bin, robot_id, Proc, TempDir};

fn refused(args: &[&str], needle: &str) {
    // the binary first (bin() may build the workspace), then the clock: the refusal's time
    let bridge = bin("bridge-serial");
    let t = Instant::now();
    let out = Command::new(bridge).arg("run").args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} accepted:\n{stderr}");
    assert!(stderr.contains(needle), "{args:?}: {stderr}");
    assert!(t.elapsed() < Duration::from_secs(20), "{args:?} took {:?}", t.elapsed());
}

#[test]
fn links_that_can_never_work_are_refused_by_name() {
    let robot = robot_id("bridgecli");
    let r = ["--robot", robot.as_str()];
    refused(&[&r[..], &["--tcp", "127.0.0.1"]].concat(), "expected host:port");
    refused(&[&r[..], &["--tcp", "127.0.0.1:http"]].concat(), "not a port number");
    refused(&[&r[..], &["--tcp", "nohost.invalid:8101"]].concat(), "cannot resolve host `nohost.invalid`");
    refused(&[&r[..], &["--serial", "/dev/does-not-exist"]].concat(), "/dev/does-not-exist");
    refused(&[&r[..], &["--serial", "/dev/null"]].concat(), "not a serial device");
    refused(&[&r[..], &["--serial", "/etc/hostname"]].concat(), "not a serial device");
    refused(&[&r[..], &["--serial", "/dev/ttyS0", "--baud", "0"]].concat(), "not a standard rate");
    refused(&[&r[..], &["--serial", "/dev/ttyS0", "--baud", "12345"]].concat(), "not a standard rate");
}

#[test]
fn a_closed_port_is_retried() {
    let dir = TempDir::new("bridge-retry");
    let robot = robot_id("bridgeretry");
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let addr = format!("127.0.0.1:{port}");
    let mut b = Proc::spawn("bridge", &bin("bridge-serial"), &["run", "--robot", &robot, "--tcp", &addr], dir.path());
    b.wait_for("retrying", Duration::from_secs(20));
    std::thread::sleep(Duration::from_secs(1));
    assert!(b.alive(), "a closed port may open later: the bridge keeps trying\n{}", b.stderr());
}
