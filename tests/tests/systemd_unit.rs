//! The service as shipped (issue 18 §2): `hawkeye run` under systemd with the watchdog settings
//! of `deploy/hawkeye.service`, and a device the user may not open.
//!
//! The systemd test runs `hawkeye run` as a transient unit of the user's service manager
//! (`systemd-run --user`). Where there is none (a container without systemd, CI without a
//! login session: `systemctl --user` cannot reach the bus) it says why on stderr and passes.

use hawkeye_e2e::{all_running, binary, stage, Harness};
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use std::process::Command;
use std::time::{Duration, Instant};

/// Why the user's systemd cannot run a transient unit here, if it cannot.
fn systemd_unavailable() -> Option<String> {
    let run = Command::new("systemd-run").arg("--version").output();
    if !run.is_ok_and(|o| o.status.success()) {
        return Some("systemd-run is not installed".into());
    }
    match Command::new("systemctl")
        .args(["--user", "show-environment"])
        .output()
    {
        Ok(o) if o.status.success() => None,
        Ok(o) => Some(format!(
            "no user service manager: `systemctl --user` says {:?}",
            String::from_utf8_lossy(&o.stderr).trim()
        )),
        Err(e) => Some(format!("systemctl cannot run: {e}")),
    }
}

/// A transient user unit, stopped and forgotten on drop.
struct Unit {
    name: String,
}

impl Unit {
    /// `systemctl --user show` of one property.
    fn property(&self, key: &str) -> String {
        let out = Command::new("systemctl")
            .args(["--user", "show", "--value", "-p", key, &self.name])
            .output()
            .expect("systemctl show");
        String::from_utf8_lossy(&out.stdout).trim().to_string()
    }

    fn main_pid(&self) -> i32 {
        self.property("MainPID").parse().unwrap_or(0)
    }

    fn restarts(&self) -> u64 {
        self.property("NRestarts").parse().unwrap_or(0)
    }

    /// Polls until `pred` holds; false after `timeout`.
    fn wait(&self, timeout: Duration, pred: impl Fn(&Unit) -> bool) -> bool {
        let start = Instant::now();
        while start.elapsed() < timeout {
            if pred(self) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        false
    }

    fn journal(&self) -> String {
        Command::new("journalctl")
            .args(["--user", "-u", &self.name, "--no-pager", "-n", "80"])
            .output()
            .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
            .unwrap_or_default()
    }
}

impl Drop for Unit {
    fn drop(&mut self) {
        let _ = Command::new("systemctl")
            .args(["--user", "stop", &self.name])
            .status();
        let _ = Command::new("systemctl")
            .args(["--user", "reset-failed", &self.name])
            .status();
    }
}

/// Under systemd with the shipped unit's settings: `systemd-run` returns once the unit is
/// started, which for `Type=notify` is READY=1; a stage killed and held in backoff longer than
/// `WatchdogSec` comes back without systemd restarting the service (the supervisor keeps
/// pinging); a SIGSTOPped supervisor stops pinging, so the watchdog kills it and
/// `Restart=on-failure` starts a fresh one that becomes ready again.
#[test]
fn under_systemd_a_stage_restart_keeps_the_service_and_a_hung_supervisor_is_restarted() {
    if let Some(why) = systemd_unavailable() {
        eprintln!("skipped: {why}; the unit is exercised only where systemd runs");
        return;
    }
    let h = Harness::new("sd");
    // A detector in backoff for 4 s, longer than WatchdogSec = 3: before the watchdog reflected
    // the supervisor's own health, systemd killed the service here.
    let cfg = h.config("[supervisor]\nbackoff_initial_ms = 4000\nbackoff_max_ms = 5000\n");
    let unit = Unit {
        name: format!("hawkeye-{}", h.instance),
    };
    let started = Command::new("systemd-run")
        .args(["--user", "--quiet", "--collect", "--unit", &unit.name])
        .args([
            "-p",
            "Type=notify",
            "-p",
            "NotifyAccess=main",
            "-p",
            "KillMode=mixed",
            "-p",
            "TimeoutStopSec=10",
            "-p",
            "Restart=on-failure",
            "-p",
            "RestartSec=1",
            "-p",
            "RestartPreventExitStatus=2",
            "-p",
            "WatchdogSec=3",
            "-p",
            "Environment=HAWKEYE_LOG=info",
        ])
        .arg(binary("hawkeye"))
        .arg("run")
        .arg("--config")
        .arg(&cfg)
        .arg("--instance")
        .arg(&h.instance)
        .output()
        .expect("systemd-run");
    assert!(
        started.status.success(),
        "systemd-run failed: {}",
        String::from_utf8_lossy(&started.stderr)
    );
    // Type=notify: started means READY=1 was received.
    assert_eq!(unit.property("ActiveState"), "active", "{}", unit.journal());
    let s = h
        .wait_status(&cfg, Duration::from_secs(20), all_running)
        .expect("pipeline came up");
    let supervisor = unit.main_pid();
    assert_eq!(s["supervisor_pid"].as_i64(), Some(i64::from(supervisor)));

    let detector = stage(&s, "detector")["pid"].as_i64().expect("pid") as i32;
    kill(Pid::from_raw(detector), Signal::SIGKILL).unwrap();
    let s = h
        .wait_status(&cfg, Duration::from_secs(20), |s| {
            stage(s, "detector")["restarts"] == 1 && all_running(s)
        })
        .unwrap_or_else(|| panic!("detector restarted\n{}", unit.journal()));
    assert_eq!(
        s["supervisor_pid"].as_i64(),
        Some(i64::from(supervisor)),
        "{}",
        unit.journal()
    );
    assert_eq!(unit.restarts(), 0, "{}", unit.journal());
    assert_eq!(unit.main_pid(), supervisor);

    kill(Pid::from_raw(supervisor), Signal::SIGSTOP).unwrap();
    let restarted = unit.wait(Duration::from_secs(40), |u| {
        u.restarts() >= 1
            && u.main_pid() != 0
            && u.main_pid() != supervisor
            && u.property("ActiveState") == "active"
    });
    assert!(
        restarted,
        "watchdog did not restart the service\n{}",
        unit.journal()
    );
    let result = unit.property("Result");
    assert!(
        result == "success" || result == "watchdog",
        "{result}\n{}",
        unit.journal()
    );
    h.wait_status(&cfg, Duration::from_secs(20), all_running)
        .unwrap_or_else(|| panic!("the new supervisor's pipeline came up\n{}", unit.journal()));
    drop(unit);
    assert!(h.shm_files().is_empty(), "{:?}", h.shm_files());
}

/// A camera device the user may not open stops `hawkeye run` at once with exit code 2 and a
/// message naming the device and the group, instead of restart-looping the sensor to exit 3.
/// Root passes every permission check, so as root the test says so and passes (the mapping is
/// unit-tested in `hawkeye-sensor`'s `access` module).
#[test]
fn a_camera_the_user_may_not_open_is_a_configuration_error_naming_the_group() {
    if nix::unistd::geteuid().is_root() {
        eprintln!("skipped: running as root, which mode 0000 does not keep out");
        return;
    }
    use std::os::unix::fs::PermissionsExt;
    let mut h = Harness::new("eacces");
    let device = h.dir.path().join("video-locked");
    std::fs::write(&device, b"").unwrap();
    std::fs::set_permissions(&device, std::fs::Permissions::from_mode(0o000)).unwrap();
    let cfg = h.config(&format!(
        "[camera]\nsource = \"v4l2\"\ndevice = \"{}\"\n",
        device.display()
    ));
    let run = h.spawn_run(&cfg, &["--duration", "30"]);
    let out = h.wait_output(run, Duration::from_secs(30));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("permission denied opening camera device")
            && stderr.contains(&device.display().to_string())
            && stderr.contains("group"),
        "{stderr}"
    );
    assert!(stderr.contains("refused its configuration"), "{stderr}");
    assert!(h.shm_files().is_empty(), "{:?}", h.shm_files());
}
