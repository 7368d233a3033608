//! Real-time options of each process: SCHED_FIFO priority, CPU affinity and memory locking.
//! Each is applied once at start; a missing privilege is a warning that names the capability,
//! and the process runs on without it.
//!
//! - `--rt-priority N` (1-99): `sched_setscheduler(SCHED_FIFO, N)`; needs CAP_SYS_NICE (or an
//!   RLIMIT_RTPRIO of at least N).
//! - `--cpu N`: `sched_setaffinity` to CPU N (pair it with `isolcpus=` or a cpuset).
//! - `--mlock`: `mlockall(MCL_CURRENT | MCL_FUTURE)`: no page fault on the loop's memory;
//!   needs CAP_IPC_LOCK (or an RLIMIT_MEMLOCK that covers the process).

use tracing::{info, warn};

/// The options, flattened into each process's `run` arguments.
#[derive(clap::Args, Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RtArgs {
    /// Run the loop thread under SCHED_FIFO at this priority (1-99); needs CAP_SYS_NICE.
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=99))]
    pub rt_priority: Option<u8>,
    /// Pin the process to this CPU (0-based).
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Lock all memory (current and future) in RAM; needs CAP_IPC_LOCK.
    #[arg(long)]
    pub mlock: bool,
}

/// What was applied and what was not.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Applied {
    /// SCHED_FIFO at this priority.
    pub priority: Option<u8>,
    /// Pinned to this CPU.
    pub cpu: Option<usize>,
    /// Memory locked.
    pub mlock: bool,
    /// One line per option that could not be applied.
    pub warnings: Vec<String>,
}

/// The least RLIMIT_MEMLOCK under which `--mlock` locks without CAP_IPC_LOCK: every later
/// mapping (a thread's stack, an iceoryx2 segment) counts against it, and one that does not fit
/// fails (the process could not even start its signal thread).
const MEMLOCK_NEEDED: u64 = 512 << 20;

/// Why `--mlock` should not lock: without CAP_IPC_LOCK, a finite RLIMIT_MEMLOCK below
/// [`MEMLOCK_NEEDED`]. None: lock.
fn memlock_too_small() -> Option<String> {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let cap_eff = status
        .lines()
        .find_map(|l| l.strip_prefix("CapEff:"))
        .and_then(|v| u64::from_str_radix(v.trim(), 16).ok())
        .unwrap_or(0);
    // CAP_IPC_LOCK is capability 14 (linux/capability.h)
    if cap_eff & (1 << 14) != 0 {
        return None;
    }
    let mut lim = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: getrlimit writes the struct we pass.
    if unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut lim) } != 0 {
        return None;
    }
    (lim.rlim_cur != libc::RLIM_INFINITY && lim.rlim_cur < MEMLOCK_NEEDED).then(|| {
        format!(
            "--mlock: RLIMIT_MEMLOCK is {} KiB, too small to lock this process's future memory, and no CAP_IPC_LOCK \
             (systemd: LimitMEMLOCK=infinity); running with pageable memory",
            lim.rlim_cur / 1024
        )
    })
}

fn errno() -> std::io::Error {
    std::io::Error::last_os_error()
}

impl RtArgs {
    /// Applies the options to the calling thread and process, logging what happened; never
    /// fails: each option it cannot apply is a warning naming what is missing.
    pub fn apply(&self, process: &str) -> Applied {
        let mut a = Applied::default();
        if self.cpu.is_some() {
            // the CPUs the process had, for its helper threads ([`off_the_loop`])
            // SAFETY: sched_getaffinity writes the set we pass, of the size we pass.
            unsafe {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) == 0 {
                    let _ = ORIGINAL_CPUS.set(CpuSet(set));
                }
            }
        }
        if let Some(cpu) = self.cpu {
            let n = std::thread::available_parallelism().map_or(1, |n| n.get());
            // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET writes within it for
            // cpu < CPU_SETSIZE, checked first.
            let r = unsafe {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                if cpu < libc::CPU_SETSIZE as usize {
                    libc::CPU_SET(cpu, &mut set);
                    libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
                } else {
                    -1
                }
            };
            if r == 0 {
                a.cpu = Some(cpu);
            } else {
                a.warnings.push(format!(
                    "--cpu {cpu}: cannot pin to CPU {cpu} ({}; this machine shows {n} CPUs, 0-{}): running unpinned",
                    errno(),
                    n.saturating_sub(1)
                ));
            }
        }
        if let Some(w) = self.mlock.then(memlock_too_small).flatten() {
            a.warnings.push(w);
        } else if self.mlock {
            // SAFETY: mlockall has no memory-safety preconditions.
            if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
                a.mlock = true;
            } else {
                a.warnings.push(format!(
                    "--mlock: mlockall failed ({}): needs CAP_IPC_LOCK or a larger RLIMIT_MEMLOCK \
                     (systemd: LimitMEMLOCK=infinity); running with pageable memory",
                    errno()
                ));
            }
        }
        if let Some(p) = self.rt_priority {
            let param = libc::sched_param { sched_priority: p as i32 };
            // SAFETY: a valid sched_param for the calling thread.
            if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
                a.priority = Some(p);
            } else {
                a.warnings.push(format!(
                    "--rt-priority {p}: SCHED_FIFO refused ({}): needs CAP_SYS_NICE or RLIMIT_RTPRIO >= {p} \
                     (systemd: AmbientCapabilities=CAP_SYS_NICE or LimitRTPRIO={p}); running under SCHED_OTHER",
                    errno()
                ));
            }
        }
        for w in &a.warnings {
            warn!(process, "{w}");
        }
        if a.priority.is_some() || a.cpu.is_some() || a.mlock {
            info!(process, rt_priority = ?a.priority, cpu = ?a.cpu, mlock = a.mlock, "real-time options applied");
        }
        a
    }

    /// The options as command-line arguments (for a launcher to pass on).
    pub fn to_args(&self) -> Vec<String> {
        let mut v = vec![];
        if let Some(p) = self.rt_priority {
            v.extend(["--rt-priority".to_string(), p.to_string()]);
        }
        if let Some(c) = self.cpu {
            v.extend(["--cpu".to_string(), c.to_string()]);
        }
        if self.mlock {
            v.push("--mlock".into());
        }
        v
    }
}

/// The affinity a process had before `--cpu` pinned it.
struct CpuSet(libc::cpu_set_t);

// SAFETY: a cpu_set_t is a plain bit array.
unsafe impl Sync for CpuSet {}
unsafe impl Send for CpuSet {}

static ORIGINAL_CPUS: std::sync::OnceLock<CpuSet> = std::sync::OnceLock::new();

/// For a helper thread of a real-time process (the janitor, the loop's watch), called first
/// in the thread: it leaves what it inherited from the loop's thread, SCHED_FIFO and the pinned
/// CPU, for SCHED_OTHER on the CPUs the process had before `--cpu`. Its work (removing a dead
/// peer's files, logging) then never preempts the loop on the loop's core, and a loop that
/// spins on its core does not starve the watch that would name it. Nothing to do (and
/// nothing done) when the process applied no real-time option.
pub fn off_the_loop() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: sched_getscheduler and sched_setscheduler on the calling thread (0), with a
    // valid sched_param; sched_setaffinity with a set of the size we pass.
    unsafe {
        if libc::sched_getscheduler(0) == libc::SCHED_FIFO {
            libc::sched_setscheduler(0, libc::SCHED_OTHER, &param);
        }
        if let Some(set) = ORIGINAL_CPUS.get() {
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set.0);
        }
    }
}

/// Lowers the calling thread's CPU priority to nice value `nice` (1-19), for a bystander such
/// as the recorder: when it and a control loop are runnable on the same core, the loop runs
/// first. Threads started afterwards inherit it, so call it before any (0: nothing changes).
/// Raising one's own nice value needs no privilege; a refusal is returned as a warning.
pub fn yield_to_loops(nice: i32) -> Result<(), String> {
    if nice == 0 {
        return Ok(());
    }
    if !(1..=19).contains(&nice) {
        return Err(format!("--nice {nice}: a bystander's nice value is 1-19 (0: unchanged)"));
    }
    // SAFETY: setpriority has no memory-safety preconditions; who = 0 is the calling thread.
    if unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, nice) } == 0 {
        Ok(())
    } else {
        Err(format!("--nice {nice}: setpriority refused ({}): running at the default priority", errno()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cpu_that_does_not_exist_is_a_warning_and_the_process_runs_on() {
        let a = RtArgs { cpu: Some(4000), ..Default::default() }.apply("test");
        assert_eq!(a.cpu, None);
        assert!(a.warnings[0].contains("--cpu 4000") && a.warnings[0].contains("unpinned"), "{:?}", a.warnings);
    }

    #[test]
    fn nothing_asked_nothing_done() {
        assert_eq!(RtArgs::default().apply("test"), Applied::default());
        assert!(RtArgs::default().to_args().is_empty());
        let r = RtArgs { rt_priority: Some(10), cpu: Some(1), mlock: true };
        assert_eq!(r.to_args(), ["--rt-priority", "10", "--cpu", "1", "--mlock"]);
    }
}
