//! Starting and stopping the processes of one robot, for the launchers (`sim-system`,
//! `robot-system`): the sibling binaries, children that die with the launcher, the operator's
//! stop (SIGINT, then a bounded wait, then SIGKILL).

use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// The sibling binaries `(package, binary)` next to this executable. Under `cargo run` they are
/// built first (cargo builds only the package of the binary it runs), in the same profile, with
/// the rest of the workspace's binaries.
pub fn sibling_binaries(wanted: &[(&str, &str)]) -> Result<Vec<PathBuf>, String> {
    let exe = std::env::current_exe().map_err(|e| format!("cannot locate myself: {e}"))?;
    let dir = exe.parent().ok_or("executable has no folder")?.to_path_buf();
    if let Ok(cargo) = std::env::var("CARGO") {
        // the whole workspace's binaries, as the tests build them: a subset of the packages
        // would unify the dependencies' features differently and rebuild them every time
        let mut cmd = Command::new(cargo);
        cmd.args(["build", "--quiet", "--workspace", "--bins"]);
        match dir.file_name().and_then(|n| n.to_str()) {
            Some("debug") | None => {}
            Some(profile) => {
                cmd.args(["--profile", profile]);
            }
        }
        let st = cmd.status().map_err(|e| format!("cannot run cargo build: {e}"))?;
        if !st.success() {
            let names: Vec<&str> = wanted.iter().map(|w| w.1).collect();
            return Err(format!("cargo build of {} failed", names.join(", ")));
        }
    }
    let bins: Vec<PathBuf> = wanted.iter().map(|(_, b)| dir.join(b)).collect();
    for b in &bins {
        if !b.exists() {
            return Err(format!("{} not found (build the workspace: cargo build --release)", b.display()));
        }
    }
    Ok(bins)
}

/// Starts `cmd` as a child that gets SIGINT (a clean stop: the controller sends its final zero,
/// the plant and the bridge bring the robot to rest) when the launcher dies, however it dies,
/// kill -9 included (PR_SET_PDEATHSIG).
pub fn spawn_bound(mut cmd: Command) -> Result<Child, String> {
    let parent = std::process::id() as libc::pid_t;
    let what = format!("{:?}", cmd.get_program());
    // SAFETY: prctl and getppid are async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGINT as libc::c_ulong, 0, 0, 0) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // the launcher may have died before prctl: then stop at once
            if libc::getppid() != parent {
                return Err(std::io::Error::other("the launcher exited before the child started"));
            }
            Ok(())
        });
    }
    cmd.spawn().map_err(|e| format!("cannot start {what}: {e}"))
}

/// SIGINT to a child: the stop an operator's Ctrl-C gives.
pub fn interrupt(child: &Child) {
    // SAFETY: sending a signal to our own child's pid.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
}

/// Waits up to `limit` for the child to exit; kills it after that. Its exit code (None when
/// killed by a signal).
pub fn reap(child: &mut Child, limit: Duration) -> Option<i32> {
    let t = Instant::now();
    while t.elapsed() < limit {
        if let Ok(Some(st)) = child.try_wait() {
            return st.code();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    child.wait().ok().and_then(|s| s.code())
}

/// An exit code for the launcher's summary line.
pub fn describe(code: Option<i32>) -> String {
    code.map_or("killed".into(), |c| c.to_string())
}

/// The launcher's flight recorder: started first, so that it subscribes before the first state,
/// and stopped last, so that it drains what the others sent on their way out.
pub struct Recorder {
    child: Child,
    /// The recording's folder.
    pub out: PathBuf,
}

impl Recorder {
    /// Starts `bin` recording `robot` (or the fleet of `robots` named after it) into `out`,
    /// with the scenario `config` (and the flags' run and overrides) in its header.
    pub fn start(
        bin: &std::path::Path,
        robot: &str,
        robots: Option<u32>,
        out: PathBuf,
        config: Option<&std::path::Path>,
        flags: &ScenarioFlags,
    ) -> Result<Recorder, String> {
        let mut cmd = Command::new(bin);
        cmd.args(["--robot", robot]).arg("--out").arg(&out);
        if let Some(n) = robots {
            cmd.args(["--robots", &n.to_string()]);
        }
        if let Some(c) = config {
            cmd.arg("--config").arg(c);
        }
        flags.pass(&mut cmd);
        let child = spawn_bound(cmd)?;
        // it subscribes before the others publish
        std::thread::sleep(Duration::from_millis(200));
        Ok(Recorder { child, out })
    }

    /// Stops it (SIGINT, 5 s) once the others have stopped; its exit code.
    pub fn stop(mut self) -> Option<i32> {
        std::thread::sleep(Duration::from_millis(100));
        interrupt(&self.child);
        reap(&mut self.child, Duration::from_secs(5))
    }
}

/// Refuses, before anything starts, a robot id whose roles are taken: each of `roles` must be
/// free, or the error names the process that holds it.
pub fn check_roles(robot: &str, launcher: &str, roles: &[runtime::bus::Role]) -> Result<(), String> {
    let bus = runtime::Bus::open(robot, &format!("{launcher}-check")).map_err(|e| e.to_string())?;
    for &r in roles {
        bus.claim(r).map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Flags a launcher passes on to every child that reads the scenario.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ScenarioFlags {
    /// Which run of the scenario (default: the first).
    #[arg(long)]
    pub run: Option<String>,
    /// Set a scenario key, as the file would: `--set controller.adaptation.law=robust`
    /// (repeatable; validated like the file, passed to every process).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// JSON-lines logs from every process.
    #[arg(long)]
    pub json: bool,
}

impl ScenarioFlags {
    /// Adds them to a child's command line.
    pub fn pass(&self, cmd: &mut Command) {
        if let Some(r) = &self.run {
            cmd.args(["--run", r]);
        }
        for s in &self.set {
            cmd.args(["--set", s]);
        }
        if self.json {
            cmd.arg("--json");
        }
    }
}
