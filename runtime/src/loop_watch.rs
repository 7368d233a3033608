//! The watchdog of a process's own real-time loop, in a thread of its own.
//!
//! The loop marks each stage it enters ([`LoopWatch::enter`]: one atomic store, no clock read,
//! no allocation, no I/O). The watch thread looks a tenth of its shorter limit apart (10-100
//! ms) and times what it sees:
//! - a stage that lasts longer than `warn_after` is logged once, by name, while it lasts ("the
//!   loop has been in `publish the state` for 1.2 s"), and again with its length when the loop
//!   moves on: a stall inside a library call is named, not guessed at;
//! - once a stop was requested (Ctrl-C, SIGTERM, the launcher), a stage that lasts longer than
//!   `exit_after` ends the process with [`STUCK_EXIT_CODE`] after logging it. A stop request
//!   always ends the process: a robot link whose loop is stuck is closed (the firmware's
//!   watchdog stops the wheels), and a simulator cannot hang its launcher.

use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use crate::clock::monotonic_ns;
use crate::shutdown::Stop;

/// Declares a loop's stages: `loop_stages! { WAIT = "wait for the state", ... }` gives the
/// constants `WAIT = 0, ...` for [`LoopWatch::enter`] and `STAGES`, their names, for
/// [`LoopWatch::start`].
#[macro_export]
macro_rules! loop_stages {
    ($($id:ident = $name:literal),+ $(,)?) => {
        /// The loop's stages, for its watch.
        const STAGES: &[&str] = &[$($name),+];
        $crate::loop_stages!(@index 0usize; $($id),+);
    };
    (@index $n:expr; $id:ident $(, $rest:ident)*) => {
        const $id: usize = $n;
        $crate::loop_stages!(@index $n + 1usize; $($rest),*);
    };
    (@index $n:expr;) => {};
}

/// The exit code of a process whose loop was stuck after a stop request.
pub const STUCK_EXIT_CODE: i32 = crate::cli::EXIT_STUCK as i32;

#[derive(Debug)]
struct Shared {
    /// The stage entered last (low byte) and how many stages were entered before it.
    mark: AtomicU64,
    quit: AtomicBool,
}

/// Watches one loop (marked from one thread); dropped, its thread ends.
#[derive(Debug)]
pub struct LoopWatch {
    shared: Arc<Shared>,
    entered: Cell<u64>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// The watch's thresholds.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// A stage this long is logged.
    pub warn_after: Duration,
    /// After a stop request, a stage this long ends the process.
    pub exit_after: Duration,
}

impl LoopWatch {
    /// Starts watching the loop of `process`, whose stages are `stages` (indexed by
    /// [`LoopWatch::enter`]), against `stop`.
    pub fn start(process: &'static str, stages: &'static [&'static str], limits: Limits, stop: Stop) -> LoopWatch {
        let shared = Arc::new(Shared { mark: AtomicU64::new(0), quit: AtomicBool::new(false) });
        let s = shared.clone();
        let thread = std::thread::Builder::new()
            .name(format!("{process}-loop-watch"))
            .spawn(move || {
                // beside the loop, not on its core: a loop that spins there does not starve it
                crate::realtime::off_the_loop();
                watch(process, stages, limits, &stop, &s)
            })
            .ok();
        if thread.is_none() {
            tracing::warn!(process, "could not start the loop watch thread: the loop runs unwatched");
        }
        LoopWatch { shared, entered: Cell::new(0), thread }
    }

    /// The loop enters stage `stage` (< 256) now.
    #[inline]
    pub fn enter(&self, stage: usize) {
        let n = self.entered.get().wrapping_add(1);
        self.entered.set(n);
        self.shared.mark.store(n << 8 | (stage as u64 & 0xff), Ordering::Relaxed);
    }
}

impl Drop for LoopWatch {
    fn drop(&mut self) {
        self.shared.quit.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}

fn watch(process: &'static str, stages: &'static [&'static str], limits: Limits, stop: &Stop, s: &Shared) {
    let name = |k: usize| stages.get(k).copied().unwrap_or("an unnamed stage");
    let warn_ns = limits.warn_after.as_nanos() as u64;
    let exit_ns = limits.exit_after.as_nanos() as u64;
    // it looks a tenth of the shorter limit apart (10-100 ms: 10 times a second for the
    // controller's 1 s; it was every 50 ms whatever the limits, 20 wake-ups a second per
    // process, a fleet's largest source of them after the loops'); parked, so Drop ends it at once
    let look =
        Duration::from_nanos(warn_ns.min(exit_ns) / 10).clamp(Duration::from_millis(10), Duration::from_millis(100));
    // the mark seen last, since when (the watch's own clock: within `look`)
    let (mut seen, mut since) = (s.mark.load(Ordering::Relaxed), monotonic_ns());
    let mut reported = false;
    while !s.quit.load(Ordering::Relaxed) {
        std::thread::park_timeout(look);
        if s.quit.load(Ordering::Relaxed) {
            break;
        }
        let mark = s.mark.load(Ordering::Relaxed);
        let now = monotonic_ns();
        if mark != seen {
            if reported {
                let k = (seen & 0xff) as usize;
                tracing::warn!(
                    process,
                    stage = name(k),
                    held_s = now.saturating_sub(since) as f64 / 1e9,
                    "the loop moved on after {:.1} s in `{}`",
                    now.saturating_sub(since) as f64 / 1e9,
                    name(k)
                );
                reported = false;
            }
            (seen, since) = (mark, now);
            continue;
        }
        let stage = (mark & 0xff) as usize;
        let held = now.saturating_sub(since);
        if held >= warn_ns && !reported {
            tracing::warn!(
                process,
                stage = name(stage),
                held_s = held as f64 / 1e9,
                "the loop has been in `{}` for {:.1} s",
                name(stage),
                held as f64 / 1e9
            );
            reported = true;
        }
        if stop.requested() && held >= exit_ns {
            tracing::error!(
                process,
                stage = name(stage),
                held_s = held as f64 / 1e9,
                "stop requested, and the loop has been stuck in `{}` for {:.1} s: exiting (code {STUCK_EXIT_CODE})",
                name(stage),
                held as f64 / 1e9
            );
            std::process::exit(STUCK_EXIT_CODE);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_loop_that_moves_is_left_alone() {
        let stop = Stop::default();
        let w = LoopWatch::start(
            "test",
            &["a", "b"],
            // 1 s: far above this machine's stalls (100-170 ms), well below the loop's 2.5 s
            Limits { warn_after: Duration::from_millis(500), exit_after: Duration::from_secs(1) },
            stop.clone(),
        );
        stop.request();
        for k in 0..125 {
            w.enter(k % 2);
            std::thread::sleep(Duration::from_millis(20));
        }
        // still here after 2.5 s: a loop that moves is never ended, stop requested or not
    }

    /// A fleet runs hundreds of these: the watch wakes a tenth of its shorter limit apart (it
    /// woke every 50 ms whatever the limits, 20 times a second).
    #[test]
    fn the_watch_looks_a_tenth_of_its_limit_apart() {
        let w = LoopWatch::start(
            "tenth",
            &["a"],
            Limits { warn_after: Duration::from_secs(1), exit_after: Duration::from_secs(3) },
            Stop::default(),
        );
        std::thread::sleep(Duration::from_millis(50));
        let wakeups = || crate::test_threads::wakeups("tenth-loop-watch").expect("the watch thread");
        let before = wakeups();
        std::thread::sleep(Duration::from_secs(2));
        let n = wakeups() - before;
        // 20 in 2 s at 100 ms apart (the machine's stalls may take a few); 40 at 50 ms
        assert!((10..=24).contains(&n), "the watch woke {n} times in 2 s");
        drop(w);
    }

    /// In a child process (this test binary run again): a loop stuck in stage 1 after a stop
    /// request.
    fn stuck_child() {
        crate::logging::init(false);
        let stop = Stop::default();
        let w = LoopWatch::start(
            "test",
            &["wait for the tick", "publish the state"],
            Limits { warn_after: Duration::from_millis(100), exit_after: Duration::from_millis(300) },
            stop.clone(),
        );
        w.enter(1);
        stop.request();
        std::thread::sleep(Duration::from_secs(10));
        std::process::exit(0);
    }

    #[test]
    fn a_loop_stuck_after_a_stop_request_ends_the_process_naming_the_stage() {
        if std::env::var_os("LOOP_WATCH_CHILD").is_some() {
            stuck_child();
        }
        let t = std::time::Instant::now();
        let out = std::process::Command::new(std::env::current_exe().unwrap())
            .args(["--exact", "loop_watch::tests::a_loop_stuck_after_a_stop_request_ends_the_process_naming_the_stage"])
            .env("LOOP_WATCH_CHILD", "1")
            .env("RUST_LOG", "warn")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(STUCK_EXIT_CODE), "{err}");
        assert!(t.elapsed() < Duration::from_secs(5), "ended at once, not after the 10 s sleep");
        assert!(err.contains("the loop has been in `publish the state`"), "{err}");
        assert!(err.contains("stuck in `publish the state`"), "{err}");
    }
}
