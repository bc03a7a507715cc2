//! The recorder's ring: the last seconds of everything, kept in memory instead of written, so
//! a team leaves a recorder running all match long and keeps only the moments worth keeping —
//! a dump asked for (`hawkeye record --dump`), a stage that restarted, a missed shot.
//!
//! Items are held behind `Arc`s, so a dump takes a snapshot of the ring in O(items) without
//! copying frames, and a writer thread writes it while the ring goes on filling.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// How long and how much the ring keeps, and what dumps it.
#[derive(Debug, Clone, PartialEq)]
pub struct RingOptions {
    /// Seconds of history kept (by receipt time).
    pub seconds: f64,
    /// Bytes of history kept at most (frames dominate); the oldest items go first.
    pub max_bytes: usize,
    /// Dump when a stage's process changes (it crashed or hung and was restarted).
    pub on_restart: bool,
    /// Dump when a fired shot misses (the arena's score only: a robot does not know).
    pub on_miss: bool,
    /// Where dumps go: `DIR/STEM-<unix s>-<reason>.mcap`.
    pub out_dir: PathBuf,
    /// Stem of the dump files.
    pub stem: String,
    /// The file whose contents (a number) a `hawkeye record --dump` raises.
    pub request_file: PathBuf,
}

/// A dump that was written.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DumpSummary {
    /// The file.
    pub file: String,
    /// Why: `request`, `restart-<stage>` or `miss`.
    pub reason: String,
    /// Seconds of history in it.
    pub seconds: f64,
    /// Images written.
    pub frames: u64,
    /// MCAP messages written.
    pub messages: u64,
    /// Size of the file.
    pub bytes: u64,
}

/// A bounded history of items of type `T`, each with its receipt time (ns) and size.
#[derive(Debug)]
pub struct Ring<T> {
    items: VecDeque<(u64, usize, Arc<T>)>,
    bytes: usize,
    max_ns: u64,
    max_bytes: usize,
}

impl<T> Ring<T> {
    /// A ring keeping `seconds` and at most `max_bytes`.
    pub fn new(seconds: f64, max_bytes: usize) -> Self {
        Ring {
            items: VecDeque::new(),
            bytes: 0,
            max_ns: (seconds.max(0.0) * 1e9) as u64,
            max_bytes,
        }
    }

    /// Adds an item received at `t_ns` of `size` bytes, dropping what is now too old or too
    /// much.
    pub fn push(&mut self, t_ns: u64, size: usize, item: T) {
        self.items.push_back((t_ns, size, Arc::new(item)));
        self.bytes += size;
        while let Some(&(t0, s0, _)) = self.items.front() {
            if t_ns.saturating_sub(t0) > self.max_ns || self.bytes > self.max_bytes {
                self.items.pop_front();
                self.bytes -= s0;
            } else {
                break;
            }
        }
    }

    /// The items held, oldest first (shared, not copied).
    pub fn snapshot(&self) -> Vec<Arc<T>> {
        self.items.iter().map(|(_, _, x)| x.clone()).collect()
    }

    /// Seconds between the oldest and the newest item.
    pub fn span_s(&self) -> f64 {
        match (self.items.front(), self.items.back()) {
            (Some(a), Some(b)) => b.0.saturating_sub(a.0) as f64 / 1e9,
            _ => 0.0,
        }
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.bytes
    }

    /// Items held.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether nothing is held.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }
}

/// The number in a dump request file (0 when it is missing or unreadable).
pub fn request_count(path: &Path) -> u64 {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(0)
}

/// Raises the number in a dump request file by one (what `hawkeye record --dump` does);
/// returns the new number.
///
/// # Errors
/// The file cannot be written.
pub fn request_dump(path: &Path) -> std::io::Result<u64> {
    let n = request_count(path) + 1;
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, n.to_string())?;
    std::fs::rename(&tmp, path)?;
    Ok(n)
}

/// Tells when a stage's process changed: the stages' pids as heartbeats report them.
#[derive(Debug, Default)]
pub struct RestartWatch {
    pids: std::collections::BTreeMap<u8, u32>,
}

impl RestartWatch {
    /// A heartbeat of stage `stage` from process `pid`: true when the stage was seen before
    /// from another process.
    pub fn beat(&mut self, stage: u8, pid: u32) -> bool {
        matches!(self.pids.insert(stage, pid), Some(old) if old != pid)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ring_keeps_the_last_seconds_and_at_most_its_bytes() {
        let mut r: Ring<u32> = Ring::new(2.0, 1000);
        for i in 0..50u64 {
            // One item every 100 ms of 10 bytes.
            r.push(i * 100_000_000, 10, i as u32);
        }
        let s = r.snapshot();
        // 4.9 s at the last push: items from 2.9 s on (21 of them).
        assert_eq!(*s[0], 29);
        assert_eq!(*s[s.len() - 1], 49);
        assert_eq!(r.len(), 21);
        assert!((r.span_s() - 2.0).abs() < 1e-9);
        // A big item pushes the old ones out by size.
        r.push(5_000_000_000, 900, 99);
        assert!(r.bytes() <= 1000);
        assert_eq!(**r.snapshot().last().unwrap(), 99);
        assert_eq!(r.len(), 11, "900 + 10 items of 10 bytes");
    }

    #[test]
    fn a_dump_request_raises_the_number_and_a_restart_is_a_new_pid() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("dump.request");
        assert_eq!(request_count(&p), 0);
        assert_eq!(request_dump(&p).unwrap(), 1);
        assert_eq!(request_dump(&p).unwrap(), 2);
        assert_eq!(request_count(&p), 2);
        let mut w = RestartWatch::default();
        assert!(!w.beat(1, 100), "first seen");
        assert!(!w.beat(1, 100));
        assert!(!w.beat(2, 200));
        assert!(w.beat(1, 101), "the detector came back as another process");
        assert!(!w.beat(1, 101));
    }
}
