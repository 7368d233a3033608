//! The janitor: dead peers' resources removed in a thread of its own, never in a loop.

use std::time::Duration;

use super::{Bus, BusError};

/// Removes the robot's dead nodes' resources every `every`, in a thread with a node of its own;
/// the loop asks [`Janitor::take_dead`] how many died since it last asked.
pub struct Janitor {
    dead: std::sync::Arc<std::sync::atomic::AtomicU64>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Janitor {
    /// Starts the janitor of process `role` of `robot`.
    pub fn start(robot: &str, role: &str, every: Duration) -> Result<Janitor, BusError> {
        use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
        use std::sync::Arc;
        let (dead, stop) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicBool::new(false)));
        let (d, st) = (dead.clone(), stop.clone());
        let (robot, role) = (robot.to_string(), format!("{role}-janitor"));
        // the node is created in the thread: iceoryx2 nodes stay on the thread that made them
        let thread = std::thread::Builder::new()
            .name(role.clone())
            .spawn(move || {
                // not at the loop's priority, not on its core
                crate::realtime::off_the_loop();
                let Ok(bus) = Bus::open(&robot, &role) else { return };
                // asleep between scans (parked: Drop wakes it at once), not polling its stop
                // flag: a fleet's hundreds of janitors woke their cores 10 times a second each
                let mut next = std::time::Instant::now() + every;
                while !st.load(Ordering::Relaxed) {
                    std::thread::park_timeout(next.saturating_duration_since(std::time::Instant::now()));
                    if !st.load(Ordering::Relaxed) && std::time::Instant::now() >= next {
                        d.fetch_add(bus.cleanup_dead_nodes(), Ordering::Relaxed);
                        next += every;
                    }
                }
            })
            .map_err(|e| BusError::Iceoryx { context: "start the janitor thread".into(), message: e.to_string() })?;
        Ok(Janitor { dead, stop, thread: Some(thread) })
    }

    /// How many of the robot's processes died (their resources removed) since the last call.
    pub fn take_dead(&self) -> u64 {
        self.dead.swap(0, std::sync::atomic::Ordering::Relaxed)
    }

    /// Says (a warning) that processes of this robot died since the last call, if any did.
    pub fn report(&self) {
        let dead = self.take_dead();
        if dead > 0 {
            tracing::warn!(dead, "a process of this robot died: removed its stale iceoryx2 resources");
        }
    }
}

impl Drop for Janitor {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        // its node is removed when it ends; a cleanup stuck on a dead peer is left behind
        // after 1 s rather than holding up the exit
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let until = std::time::Instant::now() + Duration::from_secs(1);
            while !t.is_finished() && std::time::Instant::now() < until {
                std::thread::sleep(Duration::from_millis(10));
            }
            if t.is_finished() {
                let _ = t.join();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A janitor sleeps from one scan to the next (it woke every 100 ms to look at its stop
    /// flag: 10 times a second in each of a fleet's hundreds of processes).
    #[test]
    fn a_janitor_sleeps_between_its_scans() {
        let robot = format!("janitor-sleeps-{}", std::process::id());
        let j = Janitor::start(&robot, "jsleep", Duration::from_secs(5)).unwrap();
        // its node made (the thread's first work)
        std::thread::sleep(Duration::from_millis(500));
        let wakeups = || crate::test_threads::wakeups("jsleep-janitor").expect("the janitor thread");
        let before = wakeups();
        std::thread::sleep(Duration::from_secs(2));
        let n = wakeups() - before;
        assert!(n <= 2, "the janitor woke {n} times in 2 s between its scans");
        drop(j);
    }
}
