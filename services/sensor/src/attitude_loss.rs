//! Bookkeeping of frames published without a gimbal attitude, for `hawkeye status` and
//! `run --json`: how many, and the longest stretch of capture time they covered. A lost attitude
//! makes the predictor hold (it cannot place plates in the base frame), so a stretch of them is
//! a fire hold that the counters must show.

/// Counts attitude-less frames and measures the stretches they form.
#[derive(Debug, Clone, Default)]
pub struct AttitudeLoss {
    frames: u64,
    /// Capture instant (CLOCK_MONOTONIC ns) of the first frame of the current stretch.
    since_ns: Option<u64>,
    longest_ns: u64,
}

impl AttitudeLoss {
    /// Records a frame captured at `captured_ns` (CLOCK_MONOTONIC ns) that had an attitude
    /// (`valid`) or not. Returns true when it starts a stretch without one (to log it once).
    pub fn record(&mut self, captured_ns: u64, valid: bool) -> bool {
        match (valid, self.since_ns) {
            (true, Some(since)) => {
                self.longest_ns = self.longest_ns.max(captured_ns.saturating_sub(since));
                self.since_ns = None;
                false
            }
            (true, None) => false,
            (false, current) => {
                self.frames += 1;
                let since = current.unwrap_or(captured_ns);
                self.since_ns = Some(since);
                self.longest_ns = self.longest_ns.max(captured_ns.saturating_sub(since));
                current.is_none()
            }
        }
    }

    /// Frames published without an attitude so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// The longest stretch without an attitude so far, milliseconds of capture time: from the
    /// first attitude-less frame to the next frame with one (to the latest frame while it lasts).
    pub fn longest_ms(&self) -> u64 {
        self.longest_ns / 1_000_000
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn stretches_are_counted_and_the_longest_is_measured_to_the_next_good_frame() {
        let mut loss = AttitudeLoss::default();
        assert!(!loss.record(0, true));
        assert!(loss.record(10 * MS, false), "a stretch starts");
        assert!(!loss.record(20 * MS, false), "logged once per stretch");
        assert_eq!(loss.longest_ms(), 10, "measured while it lasts");
        assert!(!loss.record(30 * MS, true));
        assert_eq!((loss.frames(), loss.longest_ms()), (2, 20));
        // A shorter stretch later leaves the longest alone; a longer one replaces it.
        assert!(loss.record(100 * MS, false));
        assert!(!loss.record(110 * MS, true));
        assert_eq!((loss.frames(), loss.longest_ms()), (3, 20));
        assert!(loss.record(200 * MS, false));
        for k in 1..5 {
            assert!(!loss.record((200 + 10 * k) * MS, false));
        }
        assert!(!loss.record(300 * MS, true));
        assert_eq!((loss.frames(), loss.longest_ms()), (8, 100));
    }
}
