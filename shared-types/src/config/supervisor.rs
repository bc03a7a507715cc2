//! `[supervisor]`: process supervision; `[stages.*]`: how each stage process is run.

use super::{invalid, Invalid};
use serde::{Deserialize, Serialize};

/// Process supervision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SupervisorConfig {
    /// A running stage that has not beaten for this long is killed and restarted, ms.
    /// Default: 500.
    pub heartbeat_deadline_ms: u64,
    /// How often stages beat, ms. Default: 100.
    pub heartbeat_period_ms: u64,
    /// Time a freshly started stage has for its first beat, ms. Default: 5000.
    pub startup_timeout_ms: u64,
    /// Grace between SIGTERM and SIGKILL when stopping a stage, ms. Default: 1000.
    pub stop_grace_ms: u64,
    /// First restart delay, ms; doubles per consecutive failure. Default: 100.
    pub backoff_initial_ms: u64,
    /// Restart delay cap, ms. Default: 5000.
    pub backoff_max_ms: u64,
    /// More than this many restarts within `restart_window_s` stops the pipeline with a
    /// non-zero exit. Default: 5.
    pub max_restarts: u32,
    /// Window of the restart-intensity limit, seconds. Default: 30.
    pub restart_window_s: f64,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        SupervisorConfig {
            heartbeat_deadline_ms: 500,
            heartbeat_period_ms: 100,
            startup_timeout_ms: 5000,
            stop_grace_ms: 1000,
            backoff_initial_ms: 100,
            backoff_max_ms: 5000,
            max_restarts: 5,
            restart_window_s: 30.0,
        }
    }
}

impl SupervisorConfig {
    /// Checks the `[supervisor]` values.
    pub(super) fn validate(&self) -> Result<(), Invalid> {
        if self.heartbeat_period_ms == 0 || self.heartbeat_deadline_ms <= self.heartbeat_period_ms {
            return invalid(
                "supervisor.heartbeat_deadline_ms",
                format!(
                    "{} must be larger than supervisor.heartbeat_period_ms ({})",
                    self.heartbeat_deadline_ms, self.heartbeat_period_ms
                ),
            );
        }
        if self.backoff_initial_ms == 0 || self.backoff_max_ms < self.backoff_initial_ms {
            return invalid(
                "supervisor.backoff_max_ms",
                "backoff_initial_ms must be > 0 and <= backoff_max_ms",
            );
        }
        Ok(())
    }
}

/// When a stage that exited is restarted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    /// Restart after any exit (and after a missed heartbeat).
    Always,
    /// Restart after a non-zero exit, a signal or a missed heartbeat.
    OnFailure,
    /// Never restart; the pipeline keeps running without the stage.
    Never,
}

/// Process settings of one stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StageConfig {
    /// Restart policy. Default: "always".
    pub restart: RestartPolicy,
    /// Program to run instead of the `hawkeye-<stage>` binary beside `hawkeye`. Default: "".
    pub program: String,
    /// Extra arguments. Default: [].
    pub args: Vec<String>,
}

impl Default for StageConfig {
    fn default() -> Self {
        StageConfig {
            restart: RestartPolicy::Always,
            program: String::new(),
            args: Vec::new(),
        }
    }
}

/// Process settings of the three stages.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StagesConfig {
    /// Sensor stage.
    pub sensor: StageConfig,
    /// Detector stage.
    pub detector: StageConfig,
    /// Predictor stage.
    pub predictor: StageConfig,
}
