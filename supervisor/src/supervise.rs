//! One-for-one supervision of the stage processes: spawn (each in its own process group), reap at
//! once, liveness by heartbeat deadline, per-stage restart policy with exponential backoff, and a
//! restart-intensity limit that stops everything.

use crate::placement::{self, Placement, Probed};
use anyhow::{Context, Result};
use hawkeye_shared::config::{RestartPolicy, SupervisorConfig};
use hawkeye_shared::messages::{counter, Heartbeat, StageId, HEARTBEAT_COUNTERS};
use hawkeye_shared::services::{self, Ipc};
use hawkeye_shared::stage::{EXIT_CONFIG, SUPERVISED_ENV};
use hawkeye_shared::Config;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use nix::sys::signal::{killpg, Signal};
use nix::unistd::Pid;
use std::collections::VecDeque;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Longest the supervisor waits for a SIGKILLed stage to be reaped before it moves on, so that
/// a process stuck in the kernel (uninterruptible sleep in a camera or USB driver) cannot stall
/// the supervisor loop past the systemd watchdog ([`crate::watchdog`]); such a process is
/// reaped on a later tick.
pub const REAP_LIMIT: Duration = Duration::from_millis(50);

/// How long past one of its own deadlines (a due restart, the start-up timeout, the heartbeat
/// deadline) a stage may be left before the supervisor counts itself as not supervising: one
/// tick acts on every deadline, so only a supervisor that is wedged or has a bug gets there.
pub const OVERDUE_SLACK: Duration = Duration::from_millis(1000);

/// Life-cycle state of a stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StageState {
    /// Spawned, no heartbeat yet.
    Starting,
    /// Beating.
    Running,
    /// Dead, waiting for its restart.
    Backoff,
    /// Not running and not coming back (policy or stop).
    Stopped,
}

impl StageState {
    /// Name used in status output.
    pub fn name(self) -> &'static str {
        match self {
            StageState::Starting => "starting",
            StageState::Running => "running",
            StageState::Backoff => "backoff",
            StageState::Stopped => "stopped",
        }
    }
}

/// A supervised stage process.
#[derive(Debug)]
pub struct StageProc {
    /// Which stage.
    pub id: StageId,
    policy: RestartPolicy,
    program: PathBuf,
    args: Vec<String>,
    child: Option<Child>,
    /// Current state.
    pub state: StageState,
    /// Restarts so far.
    pub restarts: u32,
    failures_in_a_row: u32,
    spawned_at: Instant,
    first_beat_at: Option<Instant>,
    last_beat: Option<Instant>,
    died_at: Option<Instant>,
    restart_at: Option<Instant>,
    /// Downtime of the last restart, ms (death seen or kill → first heartbeat of the new process).
    pub last_downtime_ms: Option<f64>,
    /// Counters of the last heartbeat.
    pub counters: [u64; HEARTBEAT_COUNTERS],
    /// When a heartbeat last showed more outputs than the one before (the sensor: a frame
    /// published), or the process's first heartbeat.
    output_rose_at: Option<Instant>,
    /// The CPU placement the configuration asks for.
    pub placement: Placement,
    /// The wrapper that applies it, and what the kernel refused.
    pub probed: Probed,
}

impl StageProc {
    /// Process id while a process exists.
    pub fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(|c| c.id())
    }
}

/// Why supervision ended on its own.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// A stage restarted more than `max_restarts` times within `restart_window_s`.
    IntensityExceeded(String),
    /// A stage refused its configuration (exit code [`EXIT_CONFIG`]): restarting cannot help.
    ConfigError(String),
}

/// The supervisor.
pub struct Supervisor {
    cfg: SupervisorConfig,
    instance: String,
    config_path: PathBuf,
    /// The stages, in start order.
    pub stages: Vec<StageProc>,
    failures: VecDeque<Instant>,
    health: Subscriber<Ipc, Heartbeat, ()>,
    serial_device: String,
    /// No frame published for this long is a stalled camera, ms ([`camera_stall_ms`]).
    camera_stall_ms: f64,
    /// When /dev/shm was last searched for files abandoned half-made.
    abandoned_checked: Instant,
    /// SIGKILLed processes that were not reaped within [`REAP_LIMIT`]; reaped on later ticks.
    dying: Vec<Child>,
}

/// How often the supervisor removes empty segments abandoned half-made
/// ([`services::remove_abandoned_files`]).
pub const ABANDONED_CHECK_EVERY: Duration = Duration::from_millis(500);

/// How long without a published frame the status calls the camera stalled, ms: three
/// heartbeats (the frame count reaches the supervisor with them), five frame intervals of a
/// slow camera, and never under 250 ms.
pub fn camera_stall_ms(heartbeat_period_ms: u64, fps: f64) -> f64 {
    let frame_ms = if fps > 0.0 { 1e3 / fps } else { 0.0 };
    (3.0 * heartbeat_period_ms as f64)
        .max(5.0 * frame_ms)
        .max(250.0)
}

/// Directory holding the stage binaries: the one `hawkeye` itself lives in.
pub fn stage_binary(stage: StageId) -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the hawkeye executable")?;
    let dir = exe
        .parent()
        .context("hawkeye executable has no directory")?;
    Ok(dir.join(format!("hawkeye-{}", stage.name())))
}

impl Supervisor {
    /// A supervisor for the configured stages; `config_path` is handed to every stage.
    pub fn new(cfg: &Config, config_path: &Path, node: &Node<Ipc>) -> Result<Self> {
        let mut stages = Vec::new();
        for id in StageId::ALL {
            let sc = cfg.stage(id);
            let program = if sc.program.is_empty() {
                stage_binary(id)?
            } else {
                PathBuf::from(&sc.program)
            };
            let placement = Placement::of(sc);
            let probed = if placement.is_default() {
                Probed::default()
            } else {
                placement.probe(id.name())
            };
            for why in &probed.refused {
                tracing::warn!("{why}");
            }
            stages.push(StageProc {
                placement,
                probed,
                id,
                policy: sc.restart,
                program,
                args: sc.args.clone(),
                child: None,
                state: StageState::Stopped,
                restarts: 0,
                failures_in_a_row: 0,
                spawned_at: Instant::now(),
                first_beat_at: None,
                last_beat: None,
                died_at: None,
                restart_at: None,
                last_downtime_ms: None,
                counters: [0; HEARTBEAT_COUNTERS],
                output_rose_at: None,
            });
        }
        let health = services::health_service(node)?
            .subscriber_builder()
            .buffer_size(64)
            .create()
            .context("creating the heartbeat subscriber")?;
        Ok(Supervisor {
            cfg: cfg.supervisor.clone(),
            instance: cfg.instance.clone(),
            config_path: config_path.to_path_buf(),
            stages,
            failures: VecDeque::new(),
            health,
            serial_device: cfg.serial.device.clone(),
            camera_stall_ms: camera_stall_ms(cfg.supervisor.heartbeat_period_ms, cfg.camera.fps),
            abandoned_checked: Instant::now(),
            dying: Vec::new(),
        })
    }

    /// Spawns every stage.
    pub fn start_all(&mut self) {
        for i in 0..self.stages.len() {
            self.spawn(i);
        }
    }

    fn spawn(&mut self, i: usize) {
        let _ = services::clean_dead_nodes(&self.instance);
        let instance = self.instance.clone();
        let config_path = self.config_path.clone();
        let s = &mut self.stages[i];
        s.spawned_at = Instant::now();
        s.first_beat_at = None;
        s.last_beat = None;
        s.output_rose_at = None;
        s.restart_at = None;
        let mut command = match s.probed.prefix.split_first() {
            Some((wrapper, wrapper_args)) => {
                let mut c = Command::new(wrapper);
                c.args(wrapper_args).arg(&s.program);
                c
            }
            None => Command::new(&s.program),
        };
        let spawned = command
            .arg("--config")
            .arg(&config_path)
            .arg("--instance")
            .arg(&instance)
            .args(&s.args)
            .env(SUPERVISED_ENV, "1")
            .stdin(Stdio::null())
            .process_group(0)
            .spawn();
        match spawned {
            Ok(child) => {
                tracing::info!("started {} (pid {})", s.id.name(), child.id());
                s.child = Some(child);
                s.state = StageState::Starting;
            }
            Err(e) => {
                tracing::error!(
                    "cannot start {} from {}: {e}; build the stages with `cargo build --release --workspace` or fix stages.{}.program",
                    s.id.name(),
                    s.program.display(),
                    s.id.name()
                );
                s.child = None;
                s.died_at = Some(Instant::now());
                s.state = StageState::Backoff;
                self.after_death(i, false);
            }
        }
    }

    /// One supervision step: heartbeats, reaping, deadlines, due restarts.
    pub fn tick(&mut self) -> Option<Outcome> {
        let now = Instant::now();
        self.dying
            .retain_mut(|c| !matches!(c.try_wait(), Ok(Some(_)) | Err(_)));
        // A stage killed while creating a segment leaves it empty, and every process that
        // then opens it (a running stage connecting to that service) waits forever.
        if now.duration_since(self.abandoned_checked) >= ABANDONED_CHECK_EVERY {
            self.abandoned_checked = now;
            services::remove_abandoned_files(&self.instance);
        }
        while let Ok(Some(hb)) = self.health.receive() {
            let hb = *hb.payload();
            let Some(id) = StageId::from_u8(hb.stage) else {
                continue;
            };
            if let Some(s) = self.stages.iter_mut().find(|s| s.id == id) {
                if s.pid() != Some(hb.pid) {
                    continue;
                }
                s.last_beat = Some(now);
                if s.output_rose_at.is_none()
                    || hb.counters[counter::OUTPUTS] > s.counters[counter::OUTPUTS]
                {
                    s.output_rose_at = Some(now);
                }
                s.counters = hb.counters;
                if s.first_beat_at.is_none() {
                    s.first_beat_at = Some(now);
                    s.state = StageState::Running;
                    if let Some(died) = s.died_at.take() {
                        let ms = now.duration_since(died).as_secs_f64() * 1e3;
                        s.last_downtime_ms = Some(ms);
                        tracing::info!("{} is back after {ms:.1} ms", s.id.name());
                    }
                }
            }
        }
        for i in 0..self.stages.len() {
            // Reap.
            let exited = match self.stages[i].child.as_mut().map(|c| c.try_wait()) {
                Some(Ok(Some(status))) => Some(status),
                _ => None,
            };
            if let Some(status) = exited {
                let s = &mut self.stages[i];
                s.child = None;
                s.died_at = Some(now);
                tracing::warn!("{} exited: {}", s.id.name(), describe(status));
                if status.code() == Some(i32::from(EXIT_CONFIG)) {
                    s.state = StageState::Stopped;
                    return Some(Outcome::ConfigError(format!(
                        "{} refused its configuration (see its message above); fix the config and run again",
                        s.id.name()
                    )));
                }
                let failed = !status.success();
                if let Some(o) = self.after_death(i, failed) {
                    return Some(o);
                }
                continue;
            }
            // Liveness.
            let s = &self.stages[i];
            let deadline_missed = match (s.state, s.last_beat) {
                (StageState::Running, Some(last)) => {
                    now.duration_since(last) > Duration::from_millis(self.cfg.heartbeat_deadline_ms)
                }
                (StageState::Starting, _) => {
                    now.duration_since(s.spawned_at)
                        > Duration::from_millis(self.cfg.startup_timeout_ms)
                }
                _ => false,
            };
            if deadline_missed {
                tracing::warn!(
                    "{} missed its heartbeat deadline; killing pid {:?}",
                    s.id.name(),
                    s.pid()
                );
                self.kill(i);
                self.stages[i].died_at = Some(now);
                if let Some(o) = self.after_death(i, true) {
                    return Some(o);
                }
                continue;
            }
            // Stable: forget earlier failures (the doubling is for crash loops).
            let s = &mut self.stages[i];
            if is_stable(s.first_beat_at, &self.cfg, now) {
                s.failures_in_a_row = 0;
            }
            // Due restart.
            if s.state == StageState::Backoff && s.restart_at.is_some_and(|t| now >= t) {
                s.restarts += 1;
                self.spawn(i);
            }
        }
        None
    }

    /// Decides what happens after stage `i` died.
    fn after_death(&mut self, i: usize, failed: bool) -> Option<Outcome> {
        let now = Instant::now();
        let s = &mut self.stages[i];
        let restart = match s.policy {
            RestartPolicy::Always => true,
            RestartPolicy::OnFailure => failed,
            RestartPolicy::Never => false,
        };
        if !restart {
            s.state = StageState::Stopped;
            tracing::warn!(
                "{} will not be restarted (policy {:?})",
                s.id.name(),
                s.policy
            );
            return None;
        }
        let window = Duration::from_secs_f64(self.cfg.restart_window_s.max(0.0));
        self.failures.push_back(now);
        while self
            .failures
            .front()
            .is_some_and(|t| now.duration_since(*t) > window)
        {
            self.failures.pop_front();
        }
        if self.failures.len() as u32 > self.cfg.max_restarts {
            let why = format!(
                "more than {} restarts within {} s (last: {}); stopping the pipeline",
                self.cfg.max_restarts,
                self.cfg.restart_window_s,
                s.id.name()
            );
            s.state = StageState::Stopped;
            return Some(Outcome::IntensityExceeded(why));
        }
        // A death seen before the tick that would have found the stage stable still counts
        // as a fresh failure.
        if is_stable(s.first_beat_at, &self.cfg, now) {
            s.failures_in_a_row = 0;
        }
        let backoff = restart_delay_ms(&self.cfg, s.failures_in_a_row);
        s.failures_in_a_row += 1;
        s.state = StageState::Backoff;
        s.restart_at = Some(now + Duration::from_millis(backoff));
        tracing::info!("restarting {} in {backoff} ms", s.id.name());
        None
    }

    fn kill(&mut self, i: usize) {
        if let Some(child) = self.stages[i].child.take() {
            let _ = killpg(Pid::from_raw(child.id() as i32), Signal::SIGKILL);
            self.reap(child);
        }
    }

    /// Reaps a SIGKILLed `child`, waiting at most [`REAP_LIMIT`]; one still there is reaped on
    /// later ticks.
    fn reap(&mut self, mut child: Child) {
        let start = Instant::now();
        loop {
            match child.try_wait() {
                Ok(Some(_)) | Err(_) => return,
                Ok(None) if start.elapsed() < REAP_LIMIT => {
                    std::thread::sleep(Duration::from_millis(1))
                }
                Ok(None) => {
                    tracing::warn!(
                        "pid {} did not die within {} ms of SIGKILL (stuck in the kernel?); \
                         reaping it later",
                        child.id(),
                        REAP_LIMIT.as_millis()
                    );
                    self.dying.push(child);
                    return;
                }
            }
        }
    }

    /// Stops stage `i`: SIGTERM to its group, the grace period, then SIGKILL; reaped (within
    /// `stop_grace_ms` + [`REAP_LIMIT`], or on a later tick).
    fn terminate(&mut self, i: usize) {
        let grace = Duration::from_millis(self.cfg.stop_grace_ms);
        if let Some(mut child) = self.stages[i].child.take() {
            let pgid = Pid::from_raw(child.id() as i32);
            let _ = killpg(pgid, Signal::SIGCONT);
            let _ = killpg(pgid, Signal::SIGTERM);
            let start = Instant::now();
            loop {
                match child.try_wait() {
                    Ok(Some(_)) => break,
                    Ok(None) if start.elapsed() < grace => {
                        std::thread::sleep(Duration::from_millis(5))
                    }
                    _ => {
                        tracing::warn!("{} ignored SIGTERM; killing", self.stages[i].id.name());
                        let _ = killpg(pgid, Signal::SIGKILL);
                        self.reap(child);
                        break;
                    }
                }
            }
            // Anything else left in the group.
            let _ = killpg(pgid, Signal::SIGKILL);
        }
    }

    /// Restarts one stage on request: stops it and starts it again at once.
    pub fn restart(&mut self, id: StageId) {
        if let Some(i) = self.stages.iter().position(|s| s.id == id) {
            self.terminate(i);
            self.stages[i].died_at = Some(Instant::now());
            self.stages[i].restarts += 1;
            self.spawn(i);
        }
    }

    /// Stops every stage in reverse start order.
    pub fn stop_all(&mut self) {
        for i in (0..self.stages.len()).rev() {
            self.terminate(i);
            self.stages[i].state = StageState::Stopped;
        }
        let _ = services::clean_dead_nodes(&self.instance);
    }

    /// A stage one of whose deadlines passed more than [`OVERDUE_SLACK`] ago without the
    /// supervisor acting on it, if any (see [`overdue`]). After a [`Supervisor::tick`] there is
    /// none unless the supervisor is broken; `hawkeye run` then withholds `WATCHDOG=1`.
    pub fn overdue_stage(&self) -> Option<StageId> {
        let now = Instant::now();
        self.stages
            .iter()
            .find(|s| {
                overdue(
                    s.state,
                    Deadlines {
                        spawned_at: s.spawned_at,
                        last_beat: s.last_beat,
                        restart_at: s.restart_at,
                    },
                    &self.cfg,
                    now,
                )
            })
            .map(|s| s.id)
    }

    /// True once every stage that should run has beaten at least once.
    pub fn all_running(&self) -> bool {
        self.stages.iter().all(|s| s.state == StageState::Running)
    }

    /// Status rows.
    pub fn status_rows(&self) -> Vec<serde_json::Value> {
        let now = Instant::now();
        self.stages
            .iter()
            .map(|s| {
                let mut row = serde_json::json!({
                    "name": s.id.name(),
                    "pid": s.pid(),
                    "state": s.state.name(),
                    "restarts": s.restarts,
                    "last_downtime_ms": s.last_downtime_ms,
                    "uptime_s": s.first_beat_at.filter(|_| s.child.is_some())
                        .map(|t| now.duration_since(s.spawned_at.min(t)).as_secs_f64()),
                    "heartbeat_age_ms": s.last_beat.filter(|_| s.child.is_some())
                        .map(|t| now.duration_since(t).as_secs_f64() * 1e3),
                    "placement": {
                        "requested": s.placement.json(),
                        "applied": s.pid().and_then(placement::read_back),
                        "refused": s.probed.refused,
                    },
                    "counters": {
                        "inputs": s.counters[0], "outputs": s.counters[1],
                        "rejected": s.counters[2], "errors": s.counters[3],
                        "missed_deadlines": s.counters[counter::MISSED_DEADLINES],
                        "no_attitude": s.counters[counter::NO_ATTITUDE],
                    },
                });
                if s.id == StageId::Sensor {
                    let c = &s.counters;
                    row["serial"] = serde_json::json!({
                        "device": self.serial_device,
                        "connected": c[counter::SERIAL_CONNECTED] == 1 && s.child.is_some(),
                        "frames_rx": c[counter::SERIAL_FRAMES_RX],
                        "frames_tx": c[counter::SERIAL_FRAMES_TX],
                        "crc_errors": c[counter::SERIAL_CRC_ERRORS],
                        "bytes_discarded": c[counter::SERIAL_BYTES_DISCARDED],
                        "rejected_values": c[counter::SERIAL_REJECTED_VALUES],
                        "reconnects": c[counter::SERIAL_RECONNECTS],
                    });
                    // A GenICam camera that is absent or unplugged reads 0 while it is waited for;
                    // one that is there but sends nothing (a stalled camera, a trigger that
                    // never comes) shows as the age of the last frame published.
                    let age_ms = s
                        .output_rose_at
                        .filter(|_| s.child.is_some())
                        .map(|t| now.duration_since(t).as_secs_f64() * 1e3);
                    // The sensor's own cost per frame, receipt to publication, since it started.
                    let us = |k: usize| c[k] as f64 * 1e-3;
                    let cost = (c[counter::SENSOR_COST_MAX_NS] > 0).then(|| {
                        serde_json::json!({
                            "p50": us(counter::SENSOR_COST_P50_NS),
                            "p99": us(counter::SENSOR_COST_P99_NS),
                            "max": us(counter::SENSOR_COST_MAX_NS),
                        })
                    });
                    row["camera"] = serde_json::json!({
                        "connected": c[counter::CAMERA_CONNECTED] == 1 && s.child.is_some(),
                        "last_frame_ms_ago": age_ms,
                        "stalled": age_ms.is_some_and(|a| a > self.camera_stall_ms),
                        "receipt_to_publish_us": cost,
                    });
                    // Frames without a gimbal attitude make the predictor hold fire.
                    row["attitude"] = serde_json::json!({
                        "lost_frames": c[counter::NO_ATTITUDE],
                        "longest_gap_ms": c[counter::NO_ATTITUDE_LONGEST_MS],
                        "waited_frames": c[counter::ATTITUDE_WAITED],
                    });
                }
                row
            })
            .collect()
    }
}

/// The instants a stage's deadlines are counted from.
#[derive(Debug, Clone, Copy)]
pub struct Deadlines {
    /// When the current process was spawned.
    pub spawned_at: Instant,
    /// Its last heartbeat.
    pub last_beat: Option<Instant>,
    /// When its restart is due (in backoff).
    pub restart_at: Option<Instant>,
}

/// Delay before restarting a stage that died after `failures_in_a_row` earlier failures
/// without becoming stable in between, ms: `backoff_initial_ms` doubled per failure, capped
/// at `backoff_max_ms`.
pub fn restart_delay_ms(cfg: &SupervisorConfig, failures_in_a_row: u32) -> u64 {
    cfg.backoff_initial_ms
        .saturating_mul(1u64 << failures_in_a_row.min(20))
        .min(cfg.backoff_max_ms)
}

/// True when a stage whose first heartbeat came at `first_beat_at` has run for
/// `stable_after_ms` by `now`.
pub fn is_stable(first_beat_at: Option<Instant>, cfg: &SupervisorConfig, now: Instant) -> bool {
    first_beat_at
        .is_some_and(|t| now.duration_since(t) >= Duration::from_millis(cfg.stable_after_ms))
}

/// True when a stage in `state` has been left more than [`OVERDUE_SLACK`] past a deadline the
/// supervisor must act on at `now`: a running stage past `heartbeat_deadline_ms` without a beat,
/// a starting one past `startup_timeout_ms`, one in backoff past its restart instant or with
/// none set (it would never come back). A stopped stage has no deadline.
pub fn overdue(state: StageState, d: Deadlines, cfg: &SupervisorConfig, now: Instant) -> bool {
    let past = |deadline: Instant| now.saturating_duration_since(deadline) > OVERDUE_SLACK;
    match state {
        StageState::Running => d
            .last_beat
            .is_some_and(|t| past(t + Duration::from_millis(cfg.heartbeat_deadline_ms))),
        StageState::Starting => past(d.spawned_at + Duration::from_millis(cfg.startup_timeout_ms)),
        StageState::Backoff => d.restart_at.is_none_or(past),
        StageState::Stopped => false,
    }
}

fn describe(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(sig)) => format!("killed by signal {sig}"),
        _ => "unknown status".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(base: Instant, ms: u64) -> Instant {
        base + Duration::from_millis(ms)
    }

    #[test]
    fn a_stage_waiting_out_its_backoff_or_start_up_is_not_overdue() {
        let cfg = SupervisorConfig::default();
        let t0 = Instant::now();
        let backoff = Deadlines {
            spawned_at: t0,
            last_beat: None,
            restart_at: Some(at(t0, cfg.backoff_max_ms)),
        };
        // The whole 5 s of the longest backoff: the supervisor is doing its job.
        assert!(!overdue(StageState::Backoff, backoff, &cfg, at(t0, 4999)));
        assert!(!overdue(
            StageState::Backoff,
            backoff,
            &cfg,
            at(t0, cfg.backoff_max_ms)
        ));
        let starting = Deadlines {
            restart_at: None,
            ..backoff
        };
        assert!(!overdue(
            StageState::Starting,
            starting,
            &cfg,
            at(t0, cfg.startup_timeout_ms)
        ));
    }

    #[test]
    fn a_deadline_left_unacted_on_makes_the_supervisor_overdue() {
        let cfg = SupervisorConfig::default();
        let t0 = Instant::now();
        let slack = OVERDUE_SLACK.as_millis() as u64;
        let d = Deadlines {
            spawned_at: t0,
            last_beat: Some(t0),
            restart_at: Some(t0),
        };
        let late = |ms| at(t0, ms + slack + 1);
        assert!(overdue(
            StageState::Running,
            d,
            &cfg,
            late(cfg.heartbeat_deadline_ms)
        ));
        assert!(!overdue(
            StageState::Running,
            d,
            &cfg,
            at(t0, cfg.heartbeat_deadline_ms)
        ));
        assert!(overdue(
            StageState::Starting,
            d,
            &cfg,
            late(cfg.startup_timeout_ms)
        ));
        assert!(overdue(StageState::Backoff, d, &cfg, late(0)));
        assert!(!overdue(StageState::Stopped, d, &cfg, late(1_000_000)));
    }

    #[test]
    fn a_stage_in_backoff_with_no_restart_set_is_overdue_at_once() {
        let cfg = SupervisorConfig::default();
        let t0 = Instant::now();
        let d = Deadlines {
            spawned_at: t0,
            last_beat: None,
            restart_at: None,
        };
        assert!(overdue(StageState::Backoff, d, &cfg, t0));
    }

    #[test]
    fn the_restart_delay_doubles_per_failure_in_a_row_up_to_the_cap() {
        let cfg = SupervisorConfig::default();
        let delays: Vec<u64> = (0..8).map(|n| restart_delay_ms(&cfg, n)).collect();
        assert_eq!(delays, [100, 200, 400, 800, 1600, 3200, 5000, 5000]);
        // Never overflows, however long the streak.
        assert_eq!(restart_delay_ms(&cfg, u32::MAX), cfg.backoff_max_ms);
    }

    #[test]
    fn a_stage_that_ran_past_stable_after_ms_is_stable_and_one_that_never_beat_is_not() {
        let cfg = SupervisorConfig::default();
        let t0 = Instant::now();
        assert!(!is_stable(None, &cfg, at(t0, 60_000)));
        assert!(!is_stable(Some(t0), &cfg, at(t0, cfg.stable_after_ms - 1)));
        assert!(is_stable(Some(t0), &cfg, at(t0, cfg.stable_after_ms)));
        // Stable long before the restart cap runs out: a stage killed after a second of
        // serving frames is restarted after the first delay, not a doubled one.
        assert!(cfg.stable_after_ms < cfg.backoff_max_ms);
    }
}
