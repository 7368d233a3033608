//! Helpers for the system tests: where the shipped scenarios are, and the real binaries.

pub mod aria_client;
pub mod aria_connect;
pub mod stall_probe;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{OnceLock, RwLock, RwLockReadGuard, RwLockWriteGuard};

/// The workspace root.
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ sits in the workspace").to_path_buf()
}

/// A shipped scenario file.
pub fn scenario_path(name: &str) -> PathBuf {
    workspace_root().join("scenarios").join(format!("{name}.toml"))
}

/// Where [`bin`] finds the binaries when set (a tool's `--bin-dir`).
static BIN_DIR: OnceLock<PathBuf> = OnceLock::new();

/// Takes the binaries from `dir` (an installed copy) instead of looking for them.
pub fn set_bin_dir(dir: PathBuf) {
    let _ = BIN_DIR.set(dir);
}

/// Path of a workspace binary.
///
/// - With [`set_bin_dir`]: there.
/// - Under cargo (a test, or `cargo run` of a bench tool): built once per process with the same
///   profile, then taken from the profile's folder. Cargo only builds the binaries of a test's
///   own package; these tests drive the binaries of the other packages, so they ask cargo for
///   them (a no-op when they are up to date).
/// - Otherwise (an installed tool, no cargo): next to the running executable.
pub fn bin(name: &str) -> PathBuf {
    if let Some(dir) = BIN_DIR.get() {
        return dir.join(name);
    }
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    let dir = BUILT.get_or_init(|| {
        // target/<profile>/deps/<test-exe> (a test) or target/<profile>/<bin> (a bench binary)
        let exe = std::env::current_exe().expect("current exe");
        let mut profile_dir = exe.parent().expect("target/<profile>").to_path_buf();
        if profile_dir.file_name().is_some_and(|n| n == "deps") {
            profile_dir.pop();
        }
        let Ok(cargo) = std::env::var("CARGO") else {
            // an installed copy: the siblings are where it is
            return profile_dir;
        };
        let profile = profile_dir.file_name().and_then(|n| n.to_str()).unwrap_or("debug").to_string();
        let mut cmd = Command::new(cargo);
        // `--bins` as the launchers' own build of their siblings (`launch::sibling_binaries`,
        // run by sim-system when CARGO is set, as it is in a test's children). It resolves
        // features without the dev-dependencies, the suite with them; `runtime` and
        // `ros2-gateway` ask for what proptest and criterion turn on, so the two agree and this
        // reuses every artifact of the suite's build (the layout test checks it; before, it built
        // 17 crates again, 3.5 min in CI).
        cmd.current_dir(workspace_root()).args(["build", "--workspace", "--bins", "--quiet"]);
        if profile != "debug" {
            cmd.args(["--profile", &profile]);
        }
        let status = cmd.status().expect("run cargo build");
        assert!(status.success(), "cargo build of the binaries failed");
        profile_dir
    });
    dir.join(name)
}

/// The tests' Python: a virtual environment in `target/test-venv` with the PyPI packages the
/// interoperability tests use (created here when missing; `.ci/run` creates it up front):
/// the `soar` ARCOS client without its plotting dependencies, `pyserial`, the official `mcap`
/// reader, `websockets` (a Foxglove WebSocket client) and `cyclonedds` (Eclipse Cyclone DDS,
/// the ROS 2 gateway's peer).
pub fn test_python() -> PathBuf {
    let venv = workspace_root().join("target").join("test-venv");
    let python = venv.join("bin").join("python");
    let ready = Command::new(&python)
        .args(["-c", "import serial, soar, mcap, websockets, cyclonedds.domain, mcap_ros2, rosbags"])
        .status()
        .is_ok_and(|s| s.success());
    if !ready {
        let st = Command::new("python3").args(["-m", "venv"]).arg(&venv).status().expect("python3 -m venv");
        assert!(st.success(), "creating the venv at {} failed (Debian: apt-get install python3-venv)", venv.display());
        // soar last and without its dependencies (plotting), so that pip has nothing to complain about
        for args in [
            &[
                "pyserial>=3,<4",
                "mcap==1.6.0",
                "websockets==15.0.1",
                "cyclonedds==11.0.1",
                "mcap-ros2-support==0.5.5",
                "rosbags==0.10.11",
            ][..],
            &["--no-deps", "soar==1.5.2"][..],
        ] {
            let st = Command::new(&python)
                .args(["-m", "pip", "install", "--quiet"])
                .args(args)
                .status()
                .expect("pip install");
            assert!(st.success(), "pip install {args:?} into {} failed", venv.display());
        }
    }
    python
}

/// How the tests of one file share the machine (libtest runs two at a time here): a test whose
/// assertion is about time or load (a latency, a rate under load) runs `alone`, with no other
/// test of its file; one whose assertions hold beside a neighbour (each on its own robot, domain
/// and directories) runs `beside` the others. A panicking test releases its lane.
pub struct Lanes(RwLock<()>);

impl Lanes {
    pub const fn new() -> Self {
        Lanes(RwLock::new(()))
    }

    pub fn alone(&self) -> RwLockWriteGuard<'_, ()> {
        self.0.write().unwrap_or_else(|e| e.into_inner())
    }

    pub fn beside(&self) -> RwLockReadGuard<'_, ()> {
        self.0.read().unwrap_or_else(|e| e.into_inner())
    }
}

impl Default for Lanes {
    fn default() -> Self {
        Self::new()
    }
}

/// A fresh temporary folder for one test, removed when dropped.
pub struct TempDir(PathBuf);

impl TempDir {
    /// Creates `$TMPDIR/<prefix>-<pid>-<n>`.
    pub fn new(prefix: &str) -> Self {
        use std::sync::atomic::{AtomicU32, Ordering};
        static N: AtomicU32 = AtomicU32::new(0);
        let p =
            std::env::temp_dir().join(format!("{prefix}-{}-{}", std::process::id(), N.fetch_add(1, Ordering::Relaxed)));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).expect("create temp dir");
        TempDir(p)
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A spawned process that is always reaped: killed (-9) and waited for when dropped, so a
/// failing test leaves nothing running. Its stderr goes to a file that tests read.
pub struct Proc {
    /// The child.
    pub child: std::process::Child,
    /// Where its stderr goes.
    pub stderr_path: PathBuf,
    /// A label for messages.
    pub name: String,
}

impl Proc {
    /// Spawns `bin args...` with stderr into `dir/<name>.stderr` and stdout discarded.
    pub fn spawn(name: &str, bin: &Path, args: &[&str], dir: &Path) -> Proc {
        Self::spawn_env(name, bin, args, dir, &[])
    }

    /// [`Proc::spawn`] with environment variables `env` set.
    pub fn spawn_env(name: &str, bin: &Path, args: &[&str], dir: &Path, env: &[(String, String)]) -> Proc {
        let stderr_path = dir.join(format!("{name}.stderr"));
        let err = std::fs::File::create(&stderr_path).expect("stderr file");
        let child = Command::new(bin)
            .args(args)
            .envs(env.iter().map(|(k, v)| (k, v)))
            .env("RUST_LOG", "info")
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .stderr(err)
            .spawn()
            .unwrap_or_else(|e| panic!("spawn {}: {e}", bin.display()));
        Proc { child, stderr_path, name: name.to_string() }
    }

    /// What it wrote to stderr so far.
    pub fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr_path).unwrap_or_default()
    }

    /// Sends a signal.
    pub fn signal(&self, sig: i32) {
        // SAFETY: signalling our own child.
        unsafe { libc::kill(self.child.id() as libc::pid_t, sig) };
    }

    /// The process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Ctrl-C.
    pub fn interrupt(&self) {
        self.signal(libc::SIGINT);
    }

    /// Every thread's stack, from gdb (when installed), for a process that does not stop: what
    /// a hang was doing goes into the test's failure.
    pub fn backtrace(&self) -> String {
        match Command::new("gdb")
            .args(["-p", &self.child.id().to_string(), "-batch", "-ex", "thread apply all bt"])
            .output()
        {
            Ok(o) => String::from_utf8_lossy(&o.stdout).into_owned(),
            Err(e) => format!("(no backtrace: gdb: {e})"),
        }
    }

    /// kill -9, and reap.
    pub fn kill9(&mut self) {
        self.signal(libc::SIGKILL);
        let _ = self.child.wait();
    }

    /// Whether it is still running.
    pub fn alive(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }

    /// Waits up to `limit` for the exit; `None` if still running.
    pub fn wait_exit(&mut self, limit: std::time::Duration) -> Option<std::process::ExitStatus> {
        let t = std::time::Instant::now();
        while t.elapsed() < limit {
            if let Ok(Some(st)) = self.child.try_wait() {
                return Some(st);
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        None
    }

    /// Waits up to `limit` until stderr contains `needle`; panics with the stderr otherwise.
    pub fn wait_for(&self, needle: &str, limit: std::time::Duration) {
        let t = std::time::Instant::now();
        while t.elapsed() < limit {
            if self.stderr().contains(needle) {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        panic!(
            "{} did not print `{needle}` within {limit:?}; {}; stderr:\n{}",
            self.name,
            self.where_it_is(),
            self.stderr()
        );
    }

    /// Where the process is, from /proc (no debugger needed): its state, the kernel function
    /// it waits in, its kernel stack (root) and its threads' states; for a failure's message.
    pub fn where_it_is(&self) -> String {
        let pid = self.child.id();
        let read = |f: &str| std::fs::read_to_string(format!("/proc/{pid}/{f}")).unwrap_or_default();
        let stat = read("stat");
        if stat.is_empty() {
            return format!("pid {pid} has exited");
        }
        let state = stat.rsplit(") ").next().and_then(|r| r.split(' ').next()).unwrap_or("?").to_string();
        let mut threads = vec![];
        if let Ok(dir) = std::fs::read_dir(format!("/proc/{pid}/task")) {
            for t in dir.flatten() {
                let p = t.path();
                let comm = std::fs::read_to_string(p.join("comm")).unwrap_or_default();
                let wchan = std::fs::read_to_string(p.join("wchan")).unwrap_or_default();
                threads.push(format!("{} {}", comm.trim(), wchan.trim()));
            }
        }
        format!(
            "pid {pid} state {state}, waiting in `{}`, threads [{}], kernel stack:\n{}",
            read("wchan").trim(),
            threads.join("; "),
            read("stack").trim()
        )
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if self.alive() {
            self.kill9();
        }
    }
}

/// A CSV file read into a header and rows of fields.
pub struct Csv {
    /// Column names.
    pub header: Vec<String>,
    /// Rows.
    pub rows: Vec<Vec<String>>,
}

impl Csv {
    /// Reads `path` (panics with the path on failure).
    pub fn read(path: &Path) -> Csv {
        let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
        let mut lines = text.lines();
        let header: Vec<String> = lines.next().unwrap_or_default().split(',').map(str::to_string).collect();
        let mut rows: Vec<Vec<String>> = lines.map(|l| l.split(',').map(str::to_string).collect()).collect();
        // the log of a running process may end in a partly written row
        if !text.ends_with('\n') || rows.last().is_some_and(|r| r.len() != header.len()) {
            rows.pop();
        }
        Csv { header, rows }
    }

    /// Index of a column.
    pub fn col(&self, name: &str) -> usize {
        self.header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name} in {:?}", self.header))
    }

    /// A column's numbers, its empty fields left out.
    pub fn present_f64s(&self, name: &str) -> Vec<f64> {
        let i = self.col(name);
        let cell = |r: &Vec<String>| r[i].parse().unwrap_or_else(|_| panic!("{name}: `{}` is not a number", r[i]));
        self.rows.iter().filter(|r| !r[i].is_empty()).map(cell).collect()
    }

    /// A column parsed as f64.
    pub fn f64s(&self, name: &str) -> Vec<f64> {
        let i = self.col(name);
        self.rows
            .iter()
            .map(|r| r[i].parse().unwrap_or_else(|_| panic!("{name}: `{}` is not a number", r[i])))
            .collect()
    }
}

/// A robot id unique to this test process and `name`, so parallel runs never share services.
pub fn robot_id(name: &str) -> String {
    format!("t{}-{name}", std::process::id())
}

/// When a killed command source stopped the robot, read from a plant or emulator log (the
/// `mono_ns` column: when each row's command took effect on the wheels).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StopTimes {
    /// From the kill to the first zero setpoint on the wheels [ms].
    pub to_zero_ms: f64,
    /// From the kill to the robot at rest (|u| < 1 mm/s, |w| < 0.001 rad/s) [ms].
    pub to_rest_ms: Option<f64>,
    /// The setpoint stayed zero after that.
    pub stays_zero: bool,
}

/// Reads the stop after a kill at `killed_at_ns` (CLOCK_MONOTONIC) from `log`; None when no zero
/// setpoint followed the kill.
pub fn stop_times(log: &Csv, killed_at_ns: u64) -> Option<StopTimes> {
    let (mono, u_ref, w_ref) = (log.f64s("mono_ns"), log.f64s("u_ref"), log.f64s("w_ref"));
    let (u, w) = (log.f64s("u"), log.f64s("w"));
    let k = killed_at_ns as f64;
    let zero = (0..mono.len()).find(|&i| mono[i] >= k && u_ref[i] == 0.0 && w_ref[i] == 0.0)?;
    let stays_zero = (zero..mono.len()).all(|i| u_ref[i] == 0.0 && w_ref[i] == 0.0);
    let rest = (zero..mono.len()).find(|&i| u[i].abs() < 1e-3 && w[i].abs() < 1e-3);
    Some(StopTimes { to_zero_ms: (mono[zero] - k) / 1e6, to_rest_ms: rest.map(|i| (mono[i] - k) / 1e6), stays_zero })
}

#[cfg(test)]
mod proc_tests {
    use super::*;

    #[test]
    fn where_a_process_waits_is_read_from_proc() {
        let dir = TempDir::new("where-it-is");
        let mut p = Proc::spawn("sleep", Path::new("/bin/sleep"), &["30"], dir.path());
        std::thread::sleep(std::time::Duration::from_millis(200));
        let at = p.where_it_is();
        assert!(at.contains(&format!("pid {} state S", p.pid())) && at.contains("threads [sleep "), "{at}");
        p.kill9();
        assert!(p.where_it_is().ends_with("has exited"), "{}", p.where_it_is());
    }
}
