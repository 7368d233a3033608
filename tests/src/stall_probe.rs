//! A benchmark's witness of the machine's own stalls (cyclictest in miniature): one thread per
//! CPU, pinned to it, at SCHED_FIFO 99 where allowed, wakes every millisecond at an absolute
//! deadline and notes each wake-up later than a threshold. Nothing of ours can hold a FIFO-99
//! thread off its CPU for long (only the kernel's non-preemptible sections and the hypervisor
//! can), so a latency sample whose interval overlaps such a late wake-up shares its cause with
//! the probe: the machine, not our processes. The benchmarks report their figures over every
//! sample and, beside them, over the samples no stall overlapped.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

use runtime::clock::{monotonic_ns, sleep_until_ns};

const PERIOD_NS: u64 = 1_000_000;

/// Late wake-ups, each from its deadline to when the thread ran [monotonic ns].
#[derive(Debug, Default, Clone)]
pub struct Stalls {
    /// (from, to), sorted by `from`, every CPU's together.
    pub intervals: Vec<(u64, u64)>,
    /// Whether the probes ran at SCHED_FIFO 99 (otherwise their own scheduling counts too).
    pub fifo: bool,
    pub wakeups: u64,
    /// The longest of `intervals` [ns].
    longest_ns: u64,
}

impl Stalls {
    pub fn new(mut intervals: Vec<(u64, u64)>, fifo: bool, wakeups: u64) -> Stalls {
        intervals.sort_unstable();
        let longest_ns = intervals.iter().map(|s| s.1 - s.0).max().unwrap_or(0);
        Stalls { intervals, fifo, wakeups, longest_ns }
    }

    /// Whether a stall overlaps `[from, to]`.
    pub fn overlaps(&self, from: u64, to: u64) -> bool {
        // sorted by start: those starting after `to` cannot overlap, nor those starting more
        // than the longest stall before `from`
        let end = self.intervals.partition_point(|s| s.0 <= to);
        self.intervals[..end].iter().rev().take_while(|s| s.0 + self.longest_ns >= from).any(|s| s.1 >= from)
    }

    /// The total time stalled [s] and the longest stall [ms].
    pub fn summary(&self) -> (f64, f64) {
        let total: u64 = self.intervals.iter().map(|s| s.1 - s.0).sum();
        (total as f64 / 1e9, self.longest_ns as f64 / 1e6)
    }
}

/// What one probe thread saw: its late wake-ups, whether it ran at SCHED_FIFO, its wake-ups.
type Seen = (Vec<(u64, u64)>, bool, u64);

pub struct StallProbe {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<Seen>>,
}

impl StallProbe {
    /// Starts one probe per online CPU; wake-ups more than `threshold_ns` late are kept.
    pub fn start(threshold_ns: u64) -> StallProbe {
        let stop = Arc::new(AtomicBool::new(false));
        // SAFETY: sysconf has no preconditions.
        let cpus = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) }.max(1) as usize;
        let threads = (0..cpus)
            .map(|cpu| {
                let stop = stop.clone();
                std::thread::spawn(move || probe(cpu, threshold_ns, &stop))
            })
            .collect();
        StallProbe { stop, threads }
    }

    pub fn stop(self) -> Stalls {
        self.stop.store(true, Ordering::Relaxed);
        let (mut intervals, mut all_fifo, mut wakeups) = (vec![], true, 0);
        for t in self.threads {
            if let Ok((iv, fifo, n)) = t.join() {
                intervals.extend(iv);
                all_fifo &= fifo;
                wakeups += n;
            }
        }
        Stalls::new(intervals, all_fifo, wakeups)
    }
}

fn probe(cpu: usize, threshold_ns: u64, stop: &AtomicBool) -> Seen {
    // SAFETY: the cpu_set_t is ours and zeroed; sched_setaffinity and sched_setscheduler act on
    // the calling thread (0) and read only what we pass.
    let fifo = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
        let param = libc::sched_param { sched_priority: 99 };
        libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0
    };
    let mut late = Vec::with_capacity(4096);
    let mut n = 0;
    let mut due = monotonic_ns() + PERIOD_NS;
    while !stop.load(Ordering::Relaxed) {
        sleep_until_ns(due);
        let now = monotonic_ns();
        n += 1;
        if now > due + threshold_ns {
            late.push((due, now));
        }
        // after a stall, the next deadline is a period from now (no burst of catch-up wakes)
        due = (due + PERIOD_NS).max(now + PERIOD_NS / 2);
    }
    (late, fifo, n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sample_is_in_a_stall_when_their_intervals_meet() {
        let s = Stalls::new(vec![(1000, 1500), (100, 200)], true, 10);
        assert!(s.overlaps(150, 160) && s.overlaps(50, 100) && s.overlaps(1400, 3000) && s.overlaps(0, 5000));
        assert!(!s.overlaps(201, 999) && !s.overlaps(0, 99) && !s.overlaps(1501, 2000));
        assert_eq!(s.summary(), (600e-9, 500e-6));
    }

    #[test]
    fn the_probe_wakes_every_millisecond_and_stops() {
        let p = StallProbe::start(500_000);
        std::thread::sleep(std::time::Duration::from_millis(200));
        let s = p.stop();
        // about 200 a CPU; a loaded machine may lose some to stalls, which the test reports
        assert!(s.wakeups >= 100, "{} wake-ups in 200 ms, {:?}", s.wakeups, s.summary());
    }
}
