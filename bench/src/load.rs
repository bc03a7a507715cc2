//! CPU hogs beside the pipeline (`bench pipeline --load N`): what a robot's computer meets when
//! a recorder, a compiler or a second vision program runs beside hawkeye.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

/// N threads that spin on arithmetic, time-shared at the bench's own nice value, until dropped.
pub struct CpuHogs {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<u64>>,
}

impl CpuHogs {
    /// Starts `n` hogs (0: none).
    pub fn start(n: usize) -> CpuHogs {
        let stop = Arc::new(AtomicBool::new(false));
        let threads = (0..n)
            .map(|i| {
                let stop = stop.clone();
                std::thread::Builder::new()
                    .name(format!("cpu-hog-{i}"))
                    .spawn(move || spin(&stop))
                    .expect("spawning a CPU hog thread")
            })
            .collect();
        CpuHogs { stop, threads }
    }

    /// How many hogs run.
    pub fn len(&self) -> usize {
        self.threads.len()
    }

    /// True when none run.
    pub fn is_empty(&self) -> bool {
        self.threads.is_empty()
    }
}

/// Spins until `stop`; returns the rounds done (also keeps the work from being optimised away).
fn spin(stop: &AtomicBool) -> u64 {
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut rounds = 0;
    while !stop.load(Ordering::Relaxed) {
        for _ in 0..10_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
        }
        std::hint::black_box(x);
        rounds += 1;
    }
    rounds
}

impl CpuHogs {
    /// Stops and joins the hogs; returns the rounds of 10 000 xorshift steps each did.
    pub fn stop(mut self) -> Vec<u64> {
        self.halt()
    }

    fn halt(&mut self) -> Vec<u64> {
        self.stop.store(true, Ordering::Relaxed);
        self.threads
            .drain(..)
            .map(|t| t.join().unwrap_or(0))
            .collect()
    }
}

impl Drop for CpuHogs {
    fn drop(&mut self) {
        self.halt();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn every_hog_spins_until_stopped() {
        let hogs = CpuHogs::start(2);
        assert_eq!(hogs.len(), 2);
        std::thread::sleep(Duration::from_millis(200));
        let rounds = hogs.stop();
        assert_eq!(rounds.len(), 2);
        assert!(
            rounds.iter().all(|&r| r > 0),
            "a hog did no work: {rounds:?}"
        );
        assert!(CpuHogs::start(0).is_empty());
    }
}
