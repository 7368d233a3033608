//! The bystanders of `chaos-bench`'s storms, each in a thread of its own, and what they did.

use std::io::{Read, Write};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::Arc;
use std::time::{Duration, Instant};

use system_tests::bin;

/// What the bystanders did in the storms, summed.
#[derive(Default)]
pub struct Counts {
    pub status_runs: AtomicU64,
    pub status_ok: AtomicU64,
    pub recorders: AtomicU64,
    pub viewers: AtomicU64,
    pub clients: AtomicU64,
    pub clients_upgraded: AtomicU64,
    pub stopped: AtomicU64,
    pub killed: AtomicU64,
    pub outsider_runs: AtomicU64,
    pub outsider_refused: AtomicU64,
    pub flood_sent: AtomicU64,
    pub flood_failed: AtomicU64,
    /// The most processes seen listening for the robot's states (the loop's critical-path
    /// wake-up: the controller and a recorder, not the viewers).
    pub state_listeners_max: AtomicU64,
    /// What each bystander did when (monotonic ns), for the spikes' neighbours.
    pub events: std::sync::Mutex<Vec<(u64, &'static str)>>,
}

impl Counts {
    fn event(&self, what: &'static str) {
        if let Ok(mut e) = self.events.lock() {
            e.push((runtime::clock::monotonic_ns(), what));
        }
    }
}

fn add(c: &AtomicU64) {
    c.fetch_add(1, Relaxed);
}

/// A small jitter source (no need for a good one).
struct Jitter(u64);

impl Jitter {
    fn ms(&mut self, lo: u64, hi: u64) -> Duration {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        Duration::from_millis(lo + (self.0 >> 33) % (hi - lo + 1))
    }
}

fn quiet(cmd: &mut Command) -> &mut Command {
    cmd.stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::null())
}

fn status(robot: &str) -> Command {
    let mut c = Command::new(bin("mission"));
    c.args(["--robot", robot, "--timeout-s", "1", "status"]);
    quiet(&mut c);
    c
}

fn signal(child: &Child, sig: i32) {
    // SAFETY: kill(2) on a child we have not reaped yet.
    unsafe { libc::kill(child.id() as i32, sig) };
}

/// Reaps the children that ended; `ok` counts those that exited 0.
fn reap(children: &mut Vec<Child>, ok: &AtomicU64) {
    children.retain_mut(|c| match c.try_wait() {
        Ok(Some(st)) => {
            if st.success() {
                add(ok);
            }
            false
        }
        Ok(None) => true,
        Err(_) => false,
    });
}

/// Stops a child with SIGINT, or SIGKILL after 3 s.
fn stop(mut c: Child) {
    signal(&c, libc::SIGINT);
    let until = Instant::now() + Duration::from_secs(3);
    while Instant::now() < until {
        if let Ok(Some(_)) = c.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let _ = c.kill();
    let _ = c.wait();
}

/// A viewer on a free port, and that port once it says it serves.
fn viewer(robot: &str, dir: &Path, n: u64) -> Option<(Child, u16)> {
    let log = dir.join(format!("viewer-{n}.stderr"));
    let child = Command::new(bin("viewer"))
        .args(["--robot", robot, "--port", "0"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).ok()?)
        .spawn()
        .ok()?;
    let until = Instant::now() + Duration::from_secs(5);
    while Instant::now() < until {
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        if let Some(port) = text.split("ws://127.0.0.1:").nth(1).and_then(|s| s.split(' ').next()?.parse().ok()) {
            return Some((child, port));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    stop(child);
    None
}

/// A Foxglove client's opening handshake; whether the viewer upgraded the connection.
fn client(port: u16) -> bool {
    let Ok(mut s) = std::net::TcpStream::connect(("127.0.0.1", port)) else { return false };
    let _ = s.set_read_timeout(Some(Duration::from_millis(500)));
    let req = format!(
        "GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
         Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n"
    );
    if s.write_all(req.as_bytes()).is_err() {
        return false;
    }
    let mut buf = [0u8; 512];
    let n = s.read(&mut buf).unwrap_or(0);
    String::from_utf8_lossy(&buf[..n]).starts_with("HTTP/1.1 101")
}

/// One storm until `end`: every bystander in a thread of its own.
pub fn storm(robot: &str, dir: &Path, end: Instant, counts: &Arc<Counts>, round: u32, only: &[String]) {
    // SAFETY: geteuid has no preconditions.
    let root = unsafe { libc::geteuid() } == 0 && Command::new("setpriv").arg("--version").output().is_ok();
    let on = |k: &str| only.iter().any(|o| o == k);
    std::thread::scope(|s| {
        on("status").then(|| {
            s.spawn(|| {
                let mut running = vec![];
                while Instant::now() < end {
                    if let Ok(c) = status(robot).spawn() {
                        running.push(c);
                        add(&counts.status_runs);
                        counts.event("mission status started");
                    }
                    reap(&mut running, &counts.status_ok);
                    std::thread::sleep(Duration::from_millis(50));
                }
                running.into_iter().for_each(stop);
            })
        });
        on("recorder-viewer").then(|| {
            s.spawn(|| {
                let mut n = 0;
                while Instant::now() < end {
                    let out = dir.join(format!("rec-{round}-{n}"));
                    let rec = quiet(Command::new(bin("recorder")).args(["--robot", robot, "--out"]).arg(&out)).spawn();
                    let view = viewer(robot, dir, round as u64 * 1000 + n);
                    add(&counts.recorders);
                    add(&counts.viewers);
                    counts.event("recorder and viewer started");
                    std::thread::sleep(Duration::from_secs(1));
                    counts.event("recorder and viewer stopped");
                    rec.into_iter().for_each(stop);
                    view.into_iter().for_each(|(c, _)| stop(c));
                    n += 1;
                }
            })
        });
        on("client").then(|| {
            s.spawn(|| {
                let Some((standing, port)) = viewer(robot, dir, round as u64 * 1000 + 999) else { return };
                while Instant::now() < end {
                    add(&counts.clients);
                    counts.event("viewer client connected");
                    if client(port) {
                        add(&counts.clients_upgraded);
                    }
                    std::thread::sleep(Duration::from_millis(50));
                }
                stop(standing);
            })
        });
        on("sigstop").then(|| {
            s.spawn(|| {
                let mut j = Jitter(round as u64 + 7);
                let mut held: Vec<(Instant, Child)> = vec![];
                while Instant::now() < end {
                    if let Ok(c) = status(robot).spawn() {
                        std::thread::sleep(j.ms(1, 20));
                        signal(&c, libc::SIGSTOP);
                        add(&counts.stopped);
                        counts.event("tool SIGSTOPped");
                        held.push((Instant::now(), c));
                    }
                    std::thread::sleep(Duration::from_secs(1));
                    held.retain_mut(|(at, c)| {
                        let keep = at.elapsed() < Duration::from_secs(2);
                        if !keep {
                            let _ = c.kill();
                            let _ = c.wait();
                        }
                        keep
                    });
                }
                for (_, mut c) in held {
                    let _ = c.kill();
                    let _ = c.wait();
                }
            })
        });
        on("kill").then(|| {
            s.spawn(|| {
                let mut j = Jitter(round as u64 + 11);
                while Instant::now() < end {
                    if let Ok(mut c) = status(robot).spawn() {
                        std::thread::sleep(j.ms(2, 40));
                        let _ = c.kill();
                        let _ = c.wait();
                        add(&counts.killed);
                        counts.event("tool killed with -9");
                    }
                    std::thread::sleep(Duration::from_millis(200));
                }
            })
        });
        if root && on("outsider") {
            s.spawn(|| {
                while Instant::now() < end {
                    let o = Command::new("setpriv")
                        .args(["--reuid=65534", "--regid=65534", "--clear-groups", "--"])
                        .arg(bin("mission"))
                        .args(["--robot", robot, "--timeout-s", "1", "status"])
                        .stdin(Stdio::null())
                        .output();
                    add(&counts.outsider_runs);
                    counts.event("outsider ran");
                    // refused at start, naming the user it runs as (the root it cannot write, or
                    // the robot's node directory of another user)
                    if o.is_ok_and(|o| !o.status.success() && String::from_utf8_lossy(&o.stderr).contains("uid 65534"))
                    {
                        add(&counts.outsider_refused);
                    }
                    std::thread::sleep(Duration::from_secs(1));
                }
            });
        }
        on("viewer").then(|| {
            s.spawn(|| {
                let Some((standing, _)) = viewer(robot, dir, round as u64 * 1000 + 998) else { return };
                std::thread::sleep(end.saturating_duration_since(Instant::now()));
                stop(standing);
            })
        });
        on("recorder").then(|| {
            s.spawn(|| {
                let out = dir.join(format!("rec-standing-{round}"));
                let rec = quiet(Command::new(bin("recorder")).args(["--robot", robot, "--out"]).arg(&out)).spawn();
                std::thread::sleep(end.saturating_duration_since(Instant::now()));
                rec.into_iter().for_each(stop);
            })
        });
        on("cpu").then(|| {
            s.spawn(|| {
                // SAFETY: a zeroed cpu_set_t is the empty set; CPU 0 is within it.
                unsafe {
                    let mut set: libc::cpu_set_t = std::mem::zeroed();
                    libc::CPU_SET(0, &mut set);
                    libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
                }
                let mut x = 0u64;
                while Instant::now() < end {
                    let burn = Instant::now() + Duration::from_millis(5);
                    while Instant::now() < burn {
                        x = std::hint::black_box(x.wrapping_mul(31).wrapping_add(1));
                    }
                    std::thread::sleep(Duration::from_millis(5));
                }
            })
        });
        s.spawn(|| {
            let Ok(bus) = runtime::Bus::open(robot, &format!("chaos-probe-{round}")) else { return };
            while Instant::now() < end {
                if let Ok(n) = bus.state_listener_count() {
                    counts.state_listeners_max.fetch_max(n as u64, Relaxed);
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        });
        on("flood").then(|| {
            s.spawn(|| {
                let Ok(bus) = runtime::Bus::open(robot, &format!("chaos-flood-{round}")) else { return };
                let Ok(client) = bus.mission_client() else { return };
                let mut next = Instant::now();
                let mut id = 0u64;
                while Instant::now() < end {
                    id += 1;
                    let req = shared_types::mission::MissionRequest::simple(id, shared_types::mission::op::STATUS);
                    match client.ask(&req) {
                        Ok(()) => add(&counts.flood_sent),
                        Err(_) => add(&counts.flood_failed),
                    }
                    next += Duration::from_millis(1);
                    std::thread::sleep(next.saturating_duration_since(Instant::now()));
                }
            })
        });
    });
}
