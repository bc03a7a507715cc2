//! The supervised recorder (`[record] enabled = true`): `hawkeye record` run beside the stages
//! with the pipeline's configuration, started again with backoff when it dies, stopped with
//! SIGINT (so it finishes its file) when the pipeline stops. It is no stage: it sends no
//! heartbeat, its restarts do not count towards the restart-intensity limit, and a recorder
//! that keeps dying never stops the pipeline.

use hawkeye_shared::config::RecordConfig;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// First delay before a dead recorder is started again; doubles up to [`BACKOFF_MAX`].
const BACKOFF_INITIAL: Duration = Duration::from_millis(500);
/// Longest delay between restarts.
const BACKOFF_MAX: Duration = Duration::from_secs(30);
/// How long a stopping recorder may take to finish its file before SIGKILL.
const STOP_GRACE: Duration = Duration::from_secs(10);

/// The recorder process and its restarts.
pub struct Recorder {
    program: PathBuf,
    args: Vec<String>,
    child: Option<Child>,
    restart_at: Option<Instant>,
    backoff: Duration,
    /// Times it was started again after dying.
    pub restarts: u32,
}

impl Recorder {
    /// The recorder of `cfg`, run as `program record --config CONFIG --instance INSTANCE …`;
    /// not started yet.
    pub fn new(program: &Path, cfg: &RecordConfig, config: &Path, instance: &str) -> Self {
        let mut args = cfg.args();
        args.extend([
            "--config".into(),
            config.display().to_string(),
            "--instance".into(),
            instance.into(),
        ]);
        Recorder {
            program: program.to_path_buf(),
            args,
            child: None,
            restart_at: Some(Instant::now()),
            backoff: BACKOFF_INITIAL,
            restarts: 0,
        }
    }

    fn spawn(&mut self) {
        match Command::new(&self.program)
            .args(&self.args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .process_group(0)
            .spawn()
        {
            Ok(c) => {
                tracing::info!("started the recorder (pid {})", c.id());
                self.child = Some(c);
                self.restart_at = None;
            }
            Err(e) => {
                tracing::error!(
                    "cannot start the recorder {}: {e}; trying again in {:?}",
                    self.program.display(),
                    self.backoff
                );
                self.restart_at = Some(Instant::now() + self.backoff);
                self.backoff = (self.backoff * 2).min(BACKOFF_MAX);
            }
        }
    }

    /// One supervision step: reaps a dead recorder and starts it (again) when due.
    pub fn tick(&mut self) {
        if let Some(c) = &mut self.child {
            if let Ok(Some(status)) = c.try_wait() {
                tracing::warn!(
                    "the recorder exited ({status}); starting it again in {:?}",
                    self.backoff
                );
                self.child = None;
                self.restart_at = Some(Instant::now() + self.backoff);
                self.backoff = (self.backoff * 2).min(BACKOFF_MAX);
                self.restarts += 1;
            }
        }
        if self.child.is_none() && self.restart_at.is_some_and(|t| Instant::now() >= t) {
            self.spawn();
        }
    }

    /// Its row in `hawkeye status --json`: `{"pid","state","restarts"}`.
    pub fn status(&self) -> serde_json::Value {
        serde_json::json!({
            "pid": self.child.as_ref().map(Child::id),
            "state": if self.child.is_some() { "running" } else { "backoff" },
            "restarts": self.restarts,
        })
    }

    /// Stops it: SIGINT, then SIGKILL after [`STOP_GRACE`].
    pub fn stop(&mut self) {
        let Some(mut c) = self.child.take() else {
            return;
        };
        let pid = nix::unistd::Pid::from_raw(c.id() as i32);
        let _ = nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGINT);
        let start = Instant::now();
        while start.elapsed() < STOP_GRACE {
            if let Ok(Some(_)) = c.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        tracing::warn!("the recorder did not finish within {STOP_GRACE:?}; killing it");
        let _ = c.kill();
        let _ = c.wait();
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.stop();
    }
}
