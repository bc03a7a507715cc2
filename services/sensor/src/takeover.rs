//! A tool taking the gimbal over: `hawkeye calibrate … --sweep` drives the gimbal through its
//! stations by publishing on `calibrate/aim`. While its commands keep coming (the last one at
//! most [`TAKEOVER_HOLD_NS`] ago) the predictor's commands are not written to the MCU, so the
//! two never fight over the gimbal; when the tool stops (finished, killed or crashed) the
//! predictor has the gimbal back within that hold, with nothing to undo.

/// How long the last takeover command holds the predictor's commands back, ns: twenty
/// commands at the tool's 100 Hz, short enough that a killed tool hands the gimbal back at once.
pub const TAKEOVER_HOLD_NS: u64 = 200_000_000;

/// Whether a tool holds the gimbal (host times, CLOCK_MONOTONIC ns).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Takeover {
    last_ns: Option<u64>,
    /// Whether the takeover was active at the last [`Takeover::changed`] call.
    was_active: bool,
}

impl Takeover {
    /// A takeover command was written to the MCU at `now_ns`.
    pub fn commanded(&mut self, now_ns: u64) {
        self.last_ns = Some(now_ns);
    }

    /// Whether the predictor's commands are held back at `now_ns`.
    pub fn active(&self, now_ns: u64) -> bool {
        self.last_ns
            .is_some_and(|t| now_ns.saturating_sub(t) <= TAKEOVER_HOLD_NS)
    }

    /// `Some(active)` when the takeover began or ended since the last call (to log once each
    /// way), else `None`.
    pub fn changed(&mut self, now_ns: u64) -> Option<bool> {
        let active = self.active(now_ns);
        if active == self.was_active {
            return None;
        }
        self.was_active = active;
        Some(active)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_predictor_is_held_back_only_while_takeover_commands_keep_coming() {
        let mut t = Takeover::default();
        assert!(!t.active(5_000_000_000), "no tool ever took over");
        assert_eq!(t.changed(5_000_000_000), None);
        t.commanded(5_000_000_000);
        assert_eq!(t.changed(5_000_000_000), Some(true));
        assert!(t.active(5_000_000_000 + TAKEOVER_HOLD_NS));
        assert_eq!(t.changed(5_100_000_000), None, "said once");
        assert!(!t.active(5_000_000_000 + TAKEOVER_HOLD_NS + 1));
        assert_eq!(
            t.changed(5_000_000_000 + TAKEOVER_HOLD_NS + 1),
            Some(false),
            "the tool stopped: the predictor has the gimbal back"
        );
    }
}
