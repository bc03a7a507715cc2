//! The pipeline under soak and what the soak sees of it: the `hawkeye run` process tree, its
//! supervisor's status (polled every [`POLL`]), and the sensor's frame sequence (as one more
//! subscriber of `camera/meta`), each on its own thread.

use anyhow::{Context, Result};
use hawkeye_shared::clock::monotonic_ns;
use hawkeye_shared::services;
use serde_json::Value;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How often the supervisor's status is asked for.
pub const POLL: Duration = Duration::from_millis(20);

/// Asks the supervisor of an instance for its status (`hawkeye status --json`'s object).
pub type StatusFn = Arc<dyn Fn(&str) -> Option<Value> + Send + Sync>;

/// The latest status and when it was taken (CLOCK_MONOTONIC ns).
pub type Snapshot = Arc<Mutex<Option<(u64, Value)>>>;

/// A gap in the sensor's frame sequence: when it was seen (ns) and how many frames it lost.
pub type Gaps = Arc<Mutex<Vec<(u64, u64)>>>;

/// The `hawkeye run` under soak.
pub struct Tree {
    exe: PathBuf,
    config: PathBuf,
    log: PathBuf,
    /// The running supervisor.
    pub child: Option<Child>,
}

impl Tree {
    /// Starts `exe run --config config`, its log appended to `log`.
    pub fn start(exe: &Path, config: &Path, log: &Path) -> Result<Tree> {
        let mut t = Tree {
            exe: exe.to_path_buf(),
            config: config.to_path_buf(),
            log: log.to_path_buf(),
            child: None,
        };
        t.restart()?;
        Ok(t)
    }

    /// Starts a fresh supervisor (after the last one died).
    pub fn restart(&mut self) -> Result<()> {
        let log = File::options()
            .create(true)
            .append(true)
            .open(&self.log)
            .with_context(|| format!("opening {}", self.log.display()))?;
        let child = Command::new(&self.exe)
            .arg("run")
            .arg("--config")
            .arg(&self.config)
            .env("HAWKEYE_LOG", "info")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .context("starting hawkeye run")?;
        self.child = Some(child);
        Ok(())
    }

    /// The supervisor's pid.
    pub fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(Child::id)
    }

    /// SIGINT, then SIGKILL after `grace`; returns whether it exited on its own.
    pub fn stop(&mut self, grace: Duration) -> bool {
        let Some(mut child) = self.child.take() else {
            return true;
        };
        let pid = nix::unistd::Pid::from_raw(child.id() as i32);
        let _ = nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGINT);
        let start = Instant::now();
        while start.elapsed() < grace {
            if let Ok(Some(_)) = child.try_wait() {
                return true;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = child.kill();
        let _ = child.wait();
        false
    }
}

impl Drop for Tree {
    fn drop(&mut self) {
        self.stop(Duration::from_secs(10));
    }
}

/// Lets the soak take its frame-sequence subscriber (and its iceoryx2 node) away while the
/// supervisor is killed and started afresh: a fresh `hawkeye run` removes what a SIGKILLed tree
/// left in /dev/shm only when no node of the instance is alive, as on a robot, where nothing
/// else is attached across a restart of the service.
#[derive(Debug, Clone, Default)]
pub struct SequenceHandle {
    detach: Arc<AtomicBool>,
    detached: Arc<AtomicBool>,
}

impl SequenceHandle {
    /// Drops the node; returns once it is gone (at most a second).
    pub fn detach(&self) {
        self.detach.store(true, Ordering::Relaxed);
        let start = Instant::now();
        while !self.detached.load(Ordering::Relaxed) && start.elapsed() < Duration::from_secs(1) {
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Subscribes again.
    pub fn attach(&self) {
        self.detach.store(false, Ordering::Relaxed);
    }
}

/// Aravis's GigE Vision simulator (`arv-fake-gv-camera-0.8`, aravis-tools) on 127.0.0.1: the
/// soak's camera when it soaks the GenICam path. Killed on drop.
pub struct FakeCamera {
    child: Option<Child>,
    serial: String,
}

impl FakeCamera {
    /// Starts the simulator with serial number `serial`.
    pub fn start(serial: &str) -> Result<FakeCamera> {
        let mut c = FakeCamera {
            child: None,
            serial: serial.to_string(),
        };
        c.restart()?;
        Ok(c)
    }

    /// Starts it again after [`FakeCamera::kill`].
    pub fn restart(&mut self) -> Result<()> {
        self.kill();
        let child = Command::new("arv-fake-gv-camera-0.8")
            .args(["-i", "127.0.0.1", "-s", &self.serial])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .context(
                "starting arv-fake-gv-camera-0.8 (aravis-tools; scripts/setup.sh installs it)",
            )?;
        self.child = Some(child);
        Ok(())
    }

    /// SIGKILL: the camera vanishes.
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// SIGSTOP (`true`) or SIGCONT (`false`): the camera freezes or goes on.
    pub fn freeze(&self, stop: bool) {
        if let Some(c) = &self.child {
            let sig = if stop {
                nix::sys::signal::Signal::SIGSTOP
            } else {
                nix::sys::signal::Signal::SIGCONT
            };
            let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(c.id() as i32), sig);
        }
    }
}

impl Drop for FakeCamera {
    fn drop(&mut self) {
        self.freeze(false);
        self.kill();
    }
}

/// Threads that watch the pipeline until dropped.
pub struct Watchers {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    /// The supervisor's latest status.
    pub snapshot: Snapshot,
    /// Gaps in the sensor's sequence.
    pub gaps: Gaps,
    /// The sequence subscriber's detach switch.
    pub sequence: SequenceHandle,
}

impl Watchers {
    /// Starts the status poller and the frame-sequence subscriber of `instance`.
    pub fn start(instance: &str, status: StatusFn) -> Watchers {
        let stop = Arc::new(AtomicBool::new(false));
        let snapshot: Snapshot = Arc::default();
        let gaps: Gaps = Arc::default();
        let poller = {
            let (stop, snapshot, instance) = (stop.clone(), snapshot.clone(), instance.to_string());
            std::thread::spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    if let Some(v) = status(&instance) {
                        *snapshot.lock().unwrap_or_else(|p| p.into_inner()) =
                            Some((monotonic_ns(), v));
                    }
                    std::thread::sleep(POLL);
                }
            })
        };
        let handle = SequenceHandle::default();
        let sequence = {
            let (stop, gaps, instance) = (stop.clone(), gaps.clone(), instance.to_string());
            let h = handle.clone();
            std::thread::spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    if h.detach.load(Ordering::Relaxed) {
                        h.detached.store(true, Ordering::Relaxed);
                        std::thread::sleep(Duration::from_millis(5));
                        continue;
                    }
                    h.detached.store(false, Ordering::Relaxed);
                    watch_sequence(&instance, &stop, &h.detach, &gaps);
                }
            })
        };
        Watchers {
            stop,
            threads: vec![poller, sequence],
            snapshot,
            gaps,
            sequence: handle,
        }
    }
}

impl Drop for Watchers {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// Follows `camera/meta` until `stop` or `detach`: a sequence number more than one past the
/// last is a gap; one at or below it is a new sensor process starting over.
fn watch_sequence(
    instance: &str,
    stop: &AtomicBool,
    detach: &AtomicBool,
    gaps: &Mutex<Vec<(u64, u64)>>,
) {
    let Ok(node) = services::create_node(instance, "hawkeye-soak") else {
        tracing::warn!("soak: no iceoryx2 node; the sensor's frame sequence is not watched");
        std::thread::sleep(Duration::from_millis(500));
        return;
    };
    let mut sub = None;
    let mut last: Option<u64> = None;
    while !stop.load(Ordering::Relaxed) && !detach.load(Ordering::Relaxed) {
        if sub.is_none() {
            sub =
                services::topic_subscriber(services::meta_service(&node), "camera/meta", 256).ok();
        }
        if let Some(s) = &sub {
            while let Ok(Some(h)) = s.receive() {
                let seq = h.payload().seq;
                if let Some(l) = last {
                    if seq > l + 1 {
                        gaps.lock()
                            .unwrap_or_else(|p| p.into_inner())
                            .push((monotonic_ns(), seq - l - 1));
                    }
                }
                last = Some(seq);
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The row of stage `name` in a status object.
pub fn stage_row<'a>(status: &'a Value, name: &str) -> Option<&'a Value> {
    status["stages"]
        .as_array()?
        .iter()
        .find(|s| s["name"] == name)
}

/// The pid of a running stage.
pub fn running_pid(status: &Value, name: &str) -> Option<u32> {
    let row = stage_row(status, name)?;
    (row["state"] == "running")
        .then(|| row["pid"].as_u64())
        .flatten()
        .map(|p| p as u32)
}

/// True when every stage runs.
pub fn all_running(status: &Value) -> bool {
    ["sensor", "detector", "predictor"]
        .iter()
        .all(|s| running_pid(status, s).is_some())
}

/// True while process `pid` exists and is not a zombie.
pub fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| s.rfind(')').map(|i| s[i + 1..].trim_start().chars().next()))
        .flatten()
        .is_some_and(|state| state != 'Z' && state != 'X')
}
