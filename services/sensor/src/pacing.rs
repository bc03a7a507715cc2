//! Frame pacing on absolute deadlines: frame `k` is due at `start + k · period`. Like a camera
//! with a small frame buffer, a sensor that fell behind by at most `buffer` frames still delivers
//! every frame (late, with its true exposure time); beyond that the older frames are lost, skipped
//! and counted, and pacing resumes at the latest deadline.

/// Absolute-deadline frame clock. Times in CLOCK_MONOTONIC nanoseconds.
#[derive(Debug, Clone)]
pub struct FrameClock {
    start_ns: u64,
    period_ns: u64,
    next: u64,
    buffer: u64,
}

/// What to do at a given time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tick {
    /// Wait until this deadline.
    WaitUntil(u64),
    /// Produce frame `seq`, due at `deadline_ns`, after skipping `skipped` missed deadlines.
    Frame {
        /// Sequence number (deadline index).
        seq: u64,
        /// Deadline of the frame.
        deadline_ns: u64,
        /// Deadlines missed before this one.
        skipped: u64,
    },
}

impl FrameClock {
    /// A clock producing `fps` frames per second from `start_ns`, with no frame buffer.
    pub fn new(start_ns: u64, fps: f64) -> Self {
        FrameClock {
            start_ns,
            period_ns: (1e9 / fps).round().max(1.0) as u64,
            next: 0,
            buffer: 0,
        }
    }

    /// Frames that may be delivered late before older ones are dropped.
    pub fn with_buffer(mut self, frames: u64) -> Self {
        self.buffer = frames;
        self
    }

    /// Period in nanoseconds.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Deadline of frame `seq`.
    pub fn deadline(&self, seq: u64) -> u64 {
        self.start_ns + seq * self.period_ns
    }

    /// Decides what to do at time `now_ns`; a returned frame is consumed.
    pub fn poll(&mut self, now_ns: u64) -> Tick {
        let due = self.deadline(self.next);
        if now_ns < due {
            return Tick::WaitUntil(due);
        }
        // Late by more frames than the buffer holds: skip to the latest deadline that passed.
        let latest = (now_ns - self.start_ns) / self.period_ns;
        let behind = latest.saturating_sub(self.next);
        let skipped = if behind > self.buffer { behind } else { 0 };
        let seq = self.next + skipped;
        self.next = seq + 1;
        Tick::Frame {
            seq,
            deadline_ns: self.deadline(seq),
            skipped,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_come_on_absolute_deadlines() {
        let mut c = FrameClock::new(1_000, 100.0);
        assert_eq!(c.poll(500), Tick::WaitUntil(1_000));
        assert_eq!(
            c.poll(1_200),
            Tick::Frame {
                seq: 0,
                deadline_ns: 1_000,
                skipped: 0
            }
        );
        assert_eq!(c.poll(1_300), Tick::WaitUntil(10_001_000));
        // Slightly late: still the next frame, deadline unchanged (no drift).
        assert_eq!(
            c.poll(10_400_000),
            Tick::Frame {
                seq: 1,
                deadline_ns: 10_001_000,
                skipped: 0
            }
        );
    }

    #[test]
    fn a_short_stall_is_absorbed_by_the_buffer_without_losing_frames() {
        let mut c = FrameClock::new(0, 100.0).with_buffer(3);
        assert!(matches!(c.poll(0), Tick::Frame { seq: 0, .. }));
        // 25 ms stall: frames 1 and 2 are overdue, within the buffer: delivered in order.
        for want in 1..=2 {
            assert_eq!(
                c.poll(25_000_000),
                Tick::Frame {
                    seq: want,
                    deadline_ns: want * 10_000_000,
                    skipped: 0
                }
            );
        }
        assert_eq!(c.poll(25_000_001), Tick::WaitUntil(30_000_000));
        // A 60 ms stall overflows the 3-frame buffer: the older frames are lost.
        assert!(matches!(c.poll(30_000_000), Tick::Frame { seq: 3, .. }));
        assert_eq!(
            c.poll(95_000_000),
            Tick::Frame {
                seq: 9,
                deadline_ns: 90_000_000,
                skipped: 5
            }
        );
    }

    #[test]
    fn a_stall_skips_the_missed_deadlines_and_counts_them() {
        let mut c = FrameClock::new(0, 100.0);
        assert!(matches!(c.poll(0), Tick::Frame { seq: 0, .. }));
        // Stalled 35 ms: frames 1, 2 missed, frame 3 is the latest due.
        assert_eq!(
            c.poll(35_000_000),
            Tick::Frame {
                seq: 3,
                deadline_ns: 30_000_000,
                skipped: 2
            }
        );
        assert_eq!(c.poll(35_000_001), Tick::WaitUntil(40_000_000));
    }
}
