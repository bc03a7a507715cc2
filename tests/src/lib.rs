//! Test harness for hawkeye's multi-process tests.
//!
//! Each [`Harness`] gets its own iceoryx2 instance name and temporary directory; on drop it kills
//! every process it started, removes dead iceoryx2 nodes and the instance's shared-memory files,
//! so tests can run in parallel and leave nothing in /dev/shm. The binaries must already be built
//! (`cargo build --release --workspace`), which the README's test command does first.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// Directory of the built binaries: the test executable lives in `<target>/<profile>/deps`.
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    exe.parent()
        .and_then(Path::parent)
        .expect("target/<profile>")
        .to_path_buf()
}

/// Path of a built binary; panics with the build command when it is missing.
pub fn binary(name: &str) -> PathBuf {
    let p = bin_dir().join(name);
    assert!(
        p.exists(),
        "{} is missing: build the binaries first with `cargo build --release --workspace`",
        p.display()
    );
    p
}

/// One test's private pipeline instance.
pub struct Harness {
    /// iceoryx2 instance name.
    pub instance: String,
    /// Temporary directory for config files.
    pub dir: tempfile::TempDir,
    children: Vec<Child>,
}

impl Harness {
    /// A harness with a unique instance name derived from `tag`.
    pub fn new(tag: &str) -> Self {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let instance = format!("t{}-{}-{}", tag, std::process::id(), n);
        assert!(instance.len() <= 32, "instance name too long: {instance}");
        Harness {
            instance,
            dir: tempfile::tempdir().expect("tempdir"),
            children: Vec::new(),
        }
    }

    /// Writes a config file with `instance` set and the given extra TOML.
    pub fn config(&self, extra: &str) -> PathBuf {
        let p = self.dir.path().join("config.toml");
        std::fs::write(&p, format!("instance = \"{}\"\n{extra}", self.instance)).unwrap();
        p
    }

    /// `hawkeye ARGS --config CONFIG --instance INSTANCE`.
    pub fn hawkeye(&self, config: &Path, args: &[&str]) -> Command {
        let mut c = Command::new(binary("hawkeye"));
        c.args(args)
            .arg("--config")
            .arg(config)
            .arg("--instance")
            .arg(&self.instance);
        c.env("HAWKEYE_LOG", "info");
        c
    }

    /// Starts `hawkeye run ARGS` in the background (stdout and stderr piped).
    pub fn spawn_run(&mut self, config: &Path, args: &[&str]) -> usize {
        let mut all = vec!["run"];
        all.extend_from_slice(args);
        let child = self
            .hawkeye(config, &all)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawning hawkeye run");
        self.children.push(child);
        self.children.len() - 1
    }

    /// Takes `child` into the harness, which stops it on drop like the pipelines it starts.
    pub fn adopt(&mut self, child: Child) -> usize {
        self.children.push(child);
        self.children.len() - 1
    }

    /// The child started by [`Harness::spawn_run`] or taken by [`Harness::adopt`].
    pub fn child(&mut self, i: usize) -> &mut Child {
        &mut self.children[i]
    }

    /// Waits for child `i` to exit (at most `timeout`) and returns its output.
    pub fn wait_output(&mut self, i: usize, timeout: Duration) -> Output {
        let start = Instant::now();
        loop {
            if let Ok(Some(_)) = self.children[i].try_wait() {
                break;
            }
            if start.elapsed() > timeout {
                let _ = self.children[i].kill();
                let out = collect(&mut self.children[i]);
                panic!(
                    "hawkeye run did not exit within {timeout:?}; stderr:\n{}",
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        collect(&mut self.children[i])
    }

    /// `hawkeye status --json` of this instance, or `None` while it is not reachable.
    pub fn status(&self, config: &Path) -> Option<serde_json::Value> {
        let out = self.hawkeye(config, &["status", "--json"]).output().ok()?;
        if !out.status.success() {
            return None;
        }
        serde_json::from_slice(&out.stdout).ok()
    }

    /// Polls `status` until `pred` holds (true) or `timeout` passes (false).
    pub fn wait_status(
        &self,
        config: &Path,
        timeout: Duration,
        pred: impl Fn(&serde_json::Value) -> bool,
    ) -> Option<serde_json::Value> {
        let start = Instant::now();
        while start.elapsed() < timeout {
            if let Some(s) = self.status(config) {
                if pred(&s) {
                    return Some(s);
                }
            }
            // Each poll starts a process: keep it light for the pipeline under test.
            std::thread::sleep(Duration::from_millis(100));
        }
        None
    }

    /// Files of this instance in /dev/shm.
    pub fn shm_files(&self) -> Vec<String> {
        let prefix = hawkeye_shared::services::instance_prefix(&self.instance);
        std::fs::read_dir("/dev/shm")
            .map(|it| {
                it.flatten()
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .filter(|n| n.starts_with(&prefix))
                    .collect()
            })
            .unwrap_or_default()
    }
}

/// Frames the sensor reported lost to its own missed deadlines in a run's log (its `sensor lost
/// N frame(s) before frame S` warnings): a host stall of this noisy machine, not a transport
/// fault. A test that checks the sequence compares the run's `sensor_seq_gaps` with this.
pub fn frames_the_sensor_lost(stderr: &str) -> u64 {
    stderr
        .lines()
        .filter_map(|l| l.split("sensor lost ").nth(1))
        .filter_map(|rest| rest.split(' ').next()?.parse::<u64>().ok())
        .sum()
}

/// The one JSON object a successful command printed on stdout; panics naming `what` with its
/// stderr when it failed or printed none.
pub fn json_of(out: &Output, what: &str) -> serde_json::Value {
    assert!(
        out.status.success(),
        "{what} failed: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "{what} printed no JSON ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

/// Row of a stage in a status object.
pub fn stage<'a>(status: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    status["stages"]
        .as_array()
        .and_then(|a| a.iter().find(|s| s["name"] == name))
        .unwrap_or_else(|| panic!("no stage {name} in {status}"))
}

/// True when every stage of a status object is running.
pub fn all_running(status: &serde_json::Value) -> bool {
    status["stages"]
        .as_array()
        .is_some_and(|a| a.len() == 3 && a.iter().all(|s| s["state"] == "running"))
}

fn collect(child: &mut Child) -> Output {
    let status = child.wait().expect("wait");
    let mut stdout = Vec::new();
    let mut stderr = Vec::new();
    if let Some(mut o) = child.stdout.take() {
        let _ = o.read_to_end(&mut stdout);
    }
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_end(&mut stderr);
    }
    Output {
        status,
        stdout,
        stderr,
    }
}

impl Drop for Harness {
    fn drop(&mut self) {
        for c in &mut self.children {
            if let Ok(None) = c.try_wait() {
                let _ = nix::sys::signal::kill(
                    nix::unistd::Pid::from_raw(c.id() as i32),
                    nix::sys::signal::Signal::SIGTERM,
                );
                let start = Instant::now();
                while start.elapsed() < Duration::from_secs(5) {
                    if let Ok(Some(_)) = c.try_wait() {
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
                let _ = c.kill();
                let _ = c.wait();
            }
        }
        let _ = hawkeye_shared::services::clean_dead_nodes(&self.instance);
        for f in self.shm_files() {
            let _ = std::fs::remove_file(Path::new("/dev/shm").join(f));
        }
        let _ = std::fs::remove_dir_all(
            std::env::var_os("HAWKEYE_RUNTIME_DIR")
                .map(PathBuf::from)
                .unwrap_or_else(|| PathBuf::from("/tmp/hawkeye"))
                .join(&self.instance),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::frames_the_sensor_lost;

    #[test]
    fn lost_frames_are_summed_from_the_sensors_warnings() {
        let log = "x WARN sensor lost 5 frame(s) before frame 507\n\
                   x WARN no IMU attitude for frame 507\n\
                   x WARN sensor lost 2 frame(s) before frame 513\n";
        assert_eq!(frames_the_sensor_lost(log), 7);
        assert_eq!(frames_the_sensor_lost("all quiet"), 0);
    }
}
