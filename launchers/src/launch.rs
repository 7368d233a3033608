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
        progress: Option<&Progress>,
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
        if let Some(p) = progress {
            p.prepare(&mut cmd);
        }
        let mut child = spawn_bound(cmd)?;
        if let Some(p) = progress {
            p.attach(&mut child);
        }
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
    /// Without --config: the built-in deploy profile (scenarios/deploy.toml: idle at start,
    /// missions tracked to the centimetre) instead of the paper's example.
    #[arg(long)]
    pub deploy: bool,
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
        if self.deploy {
            cmd.arg("--deploy");
        }
    }
}

/// A progress bar on the launcher's terminal, for runs of a known length: the children's
/// stderr is passed through the launcher line by line, so their logs print above the bar,
/// whole, and none is lost. Off (the children's stderr left as it is) when stderr is not a
/// terminal or the run is short.
pub struct Progress {
    bar: Option<indicatif::ProgressBar>,
    scale: f64,
    readers: std::sync::Mutex<Vec<std::thread::JoinHandle<()>>>,
}

impl Progress {
    /// A bar over `total_s` of simulated time run `scale` times faster than real time; none
    /// when stderr is not a terminal or the run takes under 3 s of wall time.
    pub fn new(total_s: Option<f64>, scale: f64) -> Progress {
        use std::io::IsTerminal;
        let bar = total_s.filter(|t| t.is_finite() && t / scale >= 3.0 && std::io::stderr().is_terminal()).map(|t| {
            let bar = indicatif::ProgressBar::new(t.round() as u64);
            let style = indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} s simulated, {elapsed} ({msg})")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar());
            bar.set_style(style);
            bar.set_message(format!("{scale}x"));
            bar
        });
        Progress { bar, scale, readers: std::sync::Mutex::new(vec![]) }
    }

    /// Whether the bar shows.
    pub fn shown(&self) -> bool {
        self.bar.is_some()
    }

    /// Makes `cmd`'s stderr a pipe the bar reads (when it shows).
    pub fn prepare(&self, cmd: &mut Command) {
        if self.bar.is_some() {
            cmd.stderr(std::process::Stdio::piped());
        }
    }

    /// Passes `child`'s stderr through, line by line, above the bar.
    pub fn attach(&self, child: &mut Child) {
        let (Some(bar), Some(err)) = (self.bar.clone(), child.stderr.take()) else { return };
        let t = std::thread::spawn(move || {
            use std::io::{BufRead, Write};
            for line in std::io::BufReader::new(err).lines() {
                let Ok(line) = line else { break };
                // suspend runs the closure whether the bar still shows or not: no line is lost
                bar.suspend(|| {
                    let _ = writeln!(std::io::stderr(), "{line}");
                });
            }
        });
        if let Ok(mut r) = self.readers.lock() {
            r.push(t);
        }
    }

    /// The run has gone on for `wall_s` of wall time.
    pub fn at(&self, wall_s: f64) {
        if let Some(b) = &self.bar {
            b.set_position(((wall_s * self.scale).round() as u64).min(b.length().unwrap_or(0)));
        }
    }

    /// Clears the bar and waits for the children's last lines (call once they exited).
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
        let readers = self.readers.lock().map(|mut r| std::mem::take(&mut *r)).unwrap_or_default();
        for t in readers {
            let _ = t.join();
        }
    }
}
