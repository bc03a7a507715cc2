//! CLOCK_MONOTONIC in nanoseconds: the one time base every stamp in hawkeye uses, so stamps taken
//! in different processes can be subtracted.

use nix::time::{clock_gettime, ClockId};

/// Current CLOCK_MONOTONIC time in nanoseconds.
pub fn monotonic_ns() -> u64 {
    // clock_gettime on CLOCK_MONOTONIC cannot fail on Linux; fall back to 0 rather than panic.
    match clock_gettime(ClockId::CLOCK_MONOTONIC) {
        Ok(ts) => ts.tv_sec() as u64 * 1_000_000_000 + ts.tv_nsec() as u64,
        Err(_) => 0,
    }
}

/// Sleeps until the absolute CLOCK_MONOTONIC instant `deadline_ns` (nanoseconds). Returns early
/// only when a signal interrupts the sleep.
pub fn sleep_until_ns(deadline_ns: u64) {
    use nix::sys::time::TimeSpec;
    use nix::time::{clock_nanosleep, ClockNanosleepFlags};
    let ts = TimeSpec::new(
        (deadline_ns / 1_000_000_000) as i64,
        (deadline_ns % 1_000_000_000) as i64,
    );
    let _ = clock_nanosleep(
        ClockId::CLOCK_MONOTONIC,
        ClockNanosleepFlags::TIMER_ABSTIME,
        &ts,
    );
}

/// Microseconds between two nanosecond stamps, saturating at 0 when `later < earlier`.
pub fn elapsed_us(earlier_ns: u64, later_ns: u64) -> u64 {
    later_ns.saturating_sub(earlier_ns) / 1_000
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_clock_never_goes_backwards() {
        let a = monotonic_ns();
        let b = monotonic_ns();
        assert!(a > 0);
        assert!(b >= a);
    }

    #[test]
    fn sleeping_until_a_deadline_does_not_return_before_it() {
        let deadline = monotonic_ns() + 2_000_000;
        sleep_until_ns(deadline);
        assert!(monotonic_ns() >= deadline);
    }

    #[test]
    fn elapsed_saturates_instead_of_wrapping() {
        assert_eq!(elapsed_us(5_000, 2_000), 0);
        assert_eq!(elapsed_us(2_000, 5_000_000), 4_998);
    }
}
