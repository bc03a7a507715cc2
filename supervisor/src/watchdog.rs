//! The systemd watchdog contract of `hawkeye run`.
//!
//! `WATCHDOG=1` says "the supervisor is alive and supervising", not "every stage runs": a stage
//! in backoff or start-up (which may take `supervisor.backoff_max_ms` or
//! `supervisor.startup_timeout_ms`, 5 s by default) is the supervisor doing its job, and a
//! watchdog that waited for it would have systemd kill the whole service in the middle of the
//! one-stage restart the supervisor exists for. So the loop sends `WATCHDOG=1` on every turn
//! once half the interval has passed since the last one ([`ping_due`]), and withholds it only
//! when the loop is stuck (then nothing is sent at all) or when a stage's deadline passed without
//! the supervisor acting on it ([`crate::supervise::Supervisor::overdue_stage`]).
//!
//! For that to hold, no turn of the loop may block for longer than half the interval: the
//! blocking steps are bounded ([`longest_turn`]) and [`check`] compares them with `WatchdogSec`
//! when the configuration loads under systemd.

use crate::control::CONTROL_IO_LIMIT;
use crate::supervise::REAP_LIMIT;
use hawkeye_shared::config::{ConfigError, SupervisorConfig};
use hawkeye_shared::messages::StageId;
use std::time::Duration;

/// How long one turn of the supervisor loop waits for a signal before it supervises again.
pub const LOOP_WAIT: Duration = Duration::from_millis(5);

/// True when `WATCHDOG=1` should be sent now: never sent yet, or at least half of `interval`
/// has passed since the last one (`since_last`), as systemd asks. The caller sends it from the
/// supervisor loop, so a loop that is stuck sends nothing and systemd's watchdog fires.
pub fn ping_due(since_last: Option<Duration>, interval: Duration) -> bool {
    since_last.is_none_or(|d| d >= interval / 2)
}

/// The longest one turn of the supervisor loop can block with `cfg`, worst case: the wait for a
/// signal, every stage killed and reaped in one tick ([`REAP_LIMIT`] each; a process that does
/// not die in that time, e.g. stuck in a driver, is reaped on later turns), one control request
/// ([`CONTROL_IO_LIMIT`]) and a requested restart of one stage (SIGTERM, up to
/// `supervisor.stop_grace_ms`, then SIGKILL and [`REAP_LIMIT`]).
pub fn longest_turn(cfg: &SupervisorConfig) -> Duration {
    let stages = StageId::ALL.len() as u32;
    LOOP_WAIT
        + REAP_LIMIT * stages
        + CONTROL_IO_LIMIT
        + Duration::from_millis(cfg.stop_grace_ms)
        + REAP_LIMIT
}

/// Checks `cfg`, loaded from `origin` (the file, for the error), against the systemd watchdog
/// `interval` (`WatchdogSec`, as systemd hands it over in `WATCHDOG_USEC`).
///
/// Returns the warnings to log: a turn that may take more than a quarter of the interval
/// leaves a loaded host little margin. A turn that may take half the interval or more is
/// refused: `WATCHDOG=1` could then be late and systemd would kill a healthy service.
///
/// # Errors
/// [`ConfigError::Invalid`] naming `supervisor.stop_grace_ms` (the one configured blocking step)
/// and `WatchdogSec`.
pub fn check(
    interval: Duration,
    cfg: &SupervisorConfig,
    origin: &str,
) -> Result<Vec<String>, ConfigError> {
    let turn = longest_turn(cfg);
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    let fixed = turn.saturating_sub(Duration::from_millis(cfg.stop_grace_ms));
    if turn >= interval / 2 {
        let max_grace = (interval / 2).saturating_sub(fixed);
        return Err(ConfigError::Invalid {
            path: origin.into(),
            key: "supervisor.stop_grace_ms".into(),
            message: format!(
                "WatchdogSec = {:.0} ms, but one turn of the supervisor loop may block for {:.0} ms \
                 (supervisor.stop_grace_ms = {} plus {:.0} ms of reaping and control I/O) and must \
                 stay under half of WatchdogSec ({:.0} ms): set supervisor.stop_grace_ms below \
                 {:.0} or WatchdogSec above {:.0} ms",
                ms(interval),
                ms(turn),
                cfg.stop_grace_ms,
                ms(fixed),
                ms(interval / 2),
                ms(max_grace),
                ms(turn * 2)
            ),
        });
    }
    let mut warnings = Vec::new();
    if turn > interval / 4 {
        warnings.push(format!(
            "WatchdogSec = {:.0} ms leaves little margin: one turn of the supervisor loop may \
             block for {:.0} ms (supervisor.stop_grace_ms = {} plus {:.0} ms), more than a \
             quarter of it; a loaded host may make WATCHDOG=1 late. Lower \
             supervisor.stop_grace_ms or raise WatchdogSec",
            ms(interval),
            ms(turn),
            cfg.stop_grace_ms,
            ms(fixed)
        ));
    }
    Ok(warnings)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(n: u64) -> Duration {
        Duration::from_millis(n)
    }

    #[test]
    fn the_first_ping_is_due_at_once_and_later_ones_every_half_interval() {
        let interval = ms(3000);
        assert!(ping_due(None, interval));
        assert!(!ping_due(Some(ms(0)), interval));
        assert!(!ping_due(Some(ms(1499)), interval));
        assert!(ping_due(Some(ms(1500)), interval));
        assert!(ping_due(Some(ms(10_000)), interval));
    }

    #[test]
    fn restart_settings_do_not_enter_the_watchdog_budget() {
        // Backoff and start-up are waited out by deadlines, not by blocking the loop: however
        // long they are, the longest turn and so the verdict stay the same.
        let base = SupervisorConfig::default();
        let slow = SupervisorConfig {
            backoff_max_ms: 60_000,
            startup_timeout_ms: 60_000,
            heartbeat_deadline_ms: 10_000,
            ..base.clone()
        };
        assert_eq!(longest_turn(&base), longest_turn(&slow));
        let verdict = |c| check(ms(3000), c, "t.toml").map_err(|e| e.to_string());
        assert_eq!(verdict(&base), verdict(&slow));
    }

    #[test]
    fn the_shipped_unit_accepts_the_default_configuration() {
        // deploy/hawkeye.service: WatchdogSec=3.
        let cfg = SupervisorConfig::default();
        assert!(longest_turn(&cfg) < ms(1500));
        let warnings = check(ms(3000), &cfg, "t.toml").expect("defaults fit WatchdogSec=3");
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        assert!(warnings[0].contains("little margin"), "{warnings:?}");
        assert!(check(ms(10_000), &cfg, "t.toml").unwrap().is_empty());
    }

    #[test]
    fn a_grace_period_near_half_the_watchdog_is_refused_naming_both_settings() {
        let cfg = SupervisorConfig {
            stop_grace_ms: 1400,
            ..SupervisorConfig::default()
        };
        let err = check(ms(3000), &cfg, "t.toml").expect_err("1400 ms grace cannot fit 1500 ms");
        let ConfigError::Invalid { key, message, path } = &err else {
            panic!("{err:?}");
        };
        assert_eq!(key, "supervisor.stop_grace_ms");
        assert_eq!(path, "t.toml");
        // The grace it suggests fits.
        let suggested = (ms(1500) - (longest_turn(&cfg) - ms(1400))).as_millis() as u64;
        assert!(
            message.contains("WatchdogSec = 3000 ms")
                && message.contains("stop_grace_ms = 1400")
                && message.contains(&format!("below {suggested}")),
            "{message}"
        );
        let fits = SupervisorConfig {
            stop_grace_ms: suggested - 1,
            ..cfg
        };
        assert!(check(ms(3000), &fits, "t.toml").is_ok());
    }

    #[test]
    fn a_watchdog_shorter_than_the_fixed_bounds_is_refused_whatever_the_grace() {
        let cfg = SupervisorConfig {
            stop_grace_ms: 0,
            ..SupervisorConfig::default()
        };
        assert!(check(ms(200), &cfg, "t.toml").is_err());
    }
}
