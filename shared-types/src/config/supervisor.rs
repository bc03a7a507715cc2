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
    /// A stage that has beaten for this long since its start is stable: its earlier failures
    /// are forgotten and its next death is restarted after `backoff_initial_ms` again. The
    /// doubling is for a crash loop (a stage that dies before it is stable), not for a stage
    /// that ran and served frames. Default: 1000.
    pub stable_after_ms: u64,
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
            stable_after_ms: 1000,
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
        if self.stable_after_ms < self.heartbeat_period_ms {
            return invalid(
                "supervisor.stable_after_ms",
                format!(
                    "{} is shorter than one heartbeat (supervisor.heartbeat_period_ms = {}): \
                     every stage would count as stable before it has shown it runs; use at \
                     least a few heartbeats (default 1000)",
                    self.stable_after_ms, self.heartbeat_period_ms
                ),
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
    /// CPUs the stage's process (every thread) may run on, as `sched_setaffinity` takes them,
    /// e.g. `[1]`. Default: [] (any CPU).
    pub cpus: Vec<u32>,
    /// Scheduling policy of the process: "other" (the kernel's time sharing, with `nice`), or
    /// "fifo" / "rr" (real time, with `rt_priority`), which run before every time-shared
    /// process such as a CPU hog. Real time needs CAP_SYS_NICE or an RLIMIT_RTPRIO of at
    /// least `rt_priority`; without it the stage runs time-shared and `status` says why.
    /// Default: "other".
    pub scheduler: SchedPolicy,
    /// Real-time priority 1–99 under "fifo" / "rr" (higher runs first). Default: 0 (the
    /// policy "other").
    pub rt_priority: u8,
    /// Nice value −20 (most CPU) … 19 under "other"; below 0 needs CAP_SYS_NICE or
    /// RLIMIT_NICE. Default: 0.
    pub nice: i8,
}

impl Default for StageConfig {
    fn default() -> Self {
        StageConfig {
            restart: RestartPolicy::Always,
            program: String::new(),
            args: Vec::new(),
            cpus: Vec::new(),
            scheduler: SchedPolicy::Other,
            rt_priority: 0,
            nice: 0,
        }
    }
}

impl StageConfig {
    /// True when the stage asks for any CPU placement (affinity, policy or nice).
    pub fn has_placement(&self) -> bool {
        !self.cpus.is_empty() || self.scheduler != SchedPolicy::Other || self.nice != 0
    }

    fn validate(&self, stage: &str) -> Result<(), Invalid> {
        let key = |k: &str| format!("stages.{stage}.{k}");
        let real_time = self.scheduler != SchedPolicy::Other;
        if real_time && !(1..=99).contains(&self.rt_priority) {
            return invalid(
                key("rt_priority"),
                format!(
                    "{} with scheduler {:?}: give a real-time priority 1-99",
                    self.rt_priority,
                    self.scheduler.name()
                ),
            );
        }
        if !real_time && self.rt_priority != 0 {
            return invalid(
                key("rt_priority"),
                format!(
                    "{} needs scheduler = \"fifo\" or \"rr\"; under \"other\" use nice",
                    self.rt_priority
                ),
            );
        }
        if !(-20..=19).contains(&self.nice) {
            return invalid(key("nice"), format!("{}: use -20..19", self.nice));
        }
        if real_time && self.nice != 0 {
            return invalid(
                key("nice"),
                format!(
                    "{} has no effect under scheduler {:?}: remove it or use \"other\"",
                    self.nice,
                    self.scheduler.name()
                ),
            );
        }
        let mut seen = self.cpus.clone();
        seen.sort_unstable();
        seen.dedup();
        if seen.len() != self.cpus.len() {
            return invalid(key("cpus"), format!("{:?} names a CPU twice", self.cpus));
        }
        if let Some(c) = self.cpus.iter().find(|&&c| c >= 1024) {
            return invalid(key("cpus"), format!("CPU {c}: CPUs are numbered 0-1023"));
        }
        Ok(())
    }
}

/// A process scheduling policy (sched(7)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SchedPolicy {
    /// SCHED_OTHER: time sharing.
    Other,
    /// SCHED_FIFO: real time, runs until it blocks or a higher priority wakes.
    Fifo,
    /// SCHED_RR: real time, round robin among equal priorities.
    Rr,
}

impl SchedPolicy {
    /// The name used in the configuration and in `status`.
    pub fn name(self) -> &'static str {
        match self {
            SchedPolicy::Other => "other",
            SchedPolicy::Fifo => "fifo",
            SchedPolicy::Rr => "rr",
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

impl StagesConfig {
    /// Checks every stage's placement keys.
    pub(super) fn validate(&self) -> Result<(), Invalid> {
        self.sensor.validate("sensor")?;
        self.detector.validate("detector")?;
        self.predictor.validate("predictor")
    }
}
