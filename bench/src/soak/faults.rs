//! Injecting one fault and timing what follows: when the supervisor (or the sensor) noticed
//! it, and when the pipeline was whole again — the stage running as a new process (or the
//! link open again) and a fresh AimCommand arriving at the MCU.

use super::mcu_tap::{Corruption, McuLink};
use super::plan::{Fault, CRASH_LOOP_KILLS};
use super::shm::ShmFill;
use super::tree::{
    alive, all_running, running_pid, stage_row, FakeCamera, SequenceHandle, Snapshot, Tree,
};
use crate::load::CpuHogs;
use hawkeye_shared::clock::monotonic_ns;
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use serde_json::Value;
use std::time::Duration;

/// Longest a fault may take to be noticed and to be recovered from.
pub const RECOVERY_LIMIT: Duration = Duration::from_secs(20);

/// IMU samples corrupted by one NaN or absurd burst (50 ms at 1 kHz).
pub const IMU_BURST: u32 = 50;
/// Garbage bytes of one burst.
pub const GARBAGE_BYTES: u32 = 4096;
/// How long the link stays closed.
pub const LINK_DOWN: Duration = Duration::from_millis(300);
/// How long a camera fault lasts.
pub const CAMERA_DOWN: Duration = Duration::from_secs(1);
/// Hogs of one CPU-hog fault, and how long they run.
pub const HOGS: usize = 2;
/// How long the hogs run.
pub const HOG_TIME: Duration = Duration::from_secs(4);
/// How long /dev/shm stays full.
pub const SHM_FULL_TIME: Duration = Duration::from_secs(2);

/// What one fault did.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// The fault.
    pub fault: Fault,
    /// Injection → noticed, ms (None: nothing to notice, or never noticed).
    pub detect_ms: Option<f64>,
    /// Injection → whole again, ms (None: not recovered within [`RECOVERY_LIMIT`]).
    pub recover_ms: Option<f64>,
    /// Injection and end (recovered, or given up), CLOCK_MONOTONIC ns.
    pub window_ns: (u64, u64),
    /// Shots the MCU was told to fire while a stage upstream was down for longer than the
    /// predictor may coast.
    pub fire_while_down: u64,
    /// Stage processes of a killed supervisor still alive after it was started again.
    pub orphans: u64,
}

/// What a fault needs: the tree, the MCU, the status and the coasting bound.
pub struct Injector<'a> {
    /// The pipeline.
    pub tree: &'a mut Tree,
    /// The MCU and its wire.
    pub mcu: &'a mut McuLink,
    /// The supervisor's latest status.
    pub snapshot: Snapshot,
    /// The soak's own subscriber, detached across a supervisor's restart.
    pub sequence: SequenceHandle,
    /// `predictor.coast_ms` plus a command's way to the MCU, ns.
    pub coast_ns: u64,
    /// The GenICam camera, when the soak runs one.
    pub camera: Option<FakeCamera>,
}

impl Injector<'_> {
    /// The latest status taken after `after_ns`.
    fn status_after(&self, after_ns: u64) -> Option<Value> {
        let s = self.snapshot.lock().unwrap_or_else(|p| p.into_inner());
        s.as_ref()
            .filter(|(t, _)| *t > after_ns)
            .map(|(_, v)| v.clone())
    }

    /// Waits for a status taken after `after_ns` for which `pred` holds; when it was taken.
    pub fn wait_status(&self, after_ns: u64, pred: impl Fn(&Value) -> bool) -> Option<u64> {
        let limit = monotonic_ns() + RECOVERY_LIMIT.as_nanos() as u64;
        while monotonic_ns() < limit {
            {
                let s = self.snapshot.lock().unwrap_or_else(|p| p.into_inner());
                if let Some((t, v)) = s.as_ref() {
                    if *t > after_ns && pred(v) {
                        return Some(*t);
                    }
                }
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        None
    }

    /// Waits for an AimCommand to reach the MCU after `after_ns`; when it did.
    pub fn wait_command(&self, after_ns: u64) -> Option<u64> {
        let limit = monotonic_ns() + RECOVERY_LIMIT.as_nanos() as u64;
        while monotonic_ns() < limit {
            let last = self.log().last_command_ns;
            if last > after_ns {
                return Some(last);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        None
    }

    fn log(&self) -> std::sync::MutexGuard<'_, super::mcu_tap::WireLog> {
        self.mcu.log.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Fire commands that reached the MCU in [from, to).
    fn fires_between(&self, from: u64, to: u64) -> u64 {
        self.log()
            .fires_ns
            .iter()
            .filter(|&&t| t >= from && t < to)
            .count() as u64
    }

    /// Injects `fault` and times it.
    pub fn inject(&mut self, fault: Fault) -> Outcome {
        let t0 = monotonic_ns();
        let mut out = Outcome {
            fault,
            detect_ms: None,
            recover_ms: None,
            window_ns: (t0, t0),
            fire_while_down: 0,
            orphans: 0,
        };
        let ms = |t: u64| (t.saturating_sub(t0)) as f64 / 1e6;
        let (detected, recovered) = match fault {
            Fault::Kill(s) => self.signal_stage(s.name(), Signal::SIGKILL, t0),
            Fault::Stop(s) => self.signal_stage(s.name(), Signal::SIGSTOP, t0),
            Fault::CrashLoop(s) => self.crash_loop(s.name(), t0),
            Fault::SupervisorKill => {
                let (d, r, orphans) = self.supervisor_kill(t0);
                out.orphans = orphans;
                (d, r)
            }
            Fault::SerialReopen => self.serial_reopen(t0),
            Fault::SerialGarbage => self.corrupt(Corruption::Garbage(GARBAGE_BYTES), t0),
            Fault::ImuNan => self.corrupt(Corruption::Nan(IMU_BURST), t0),
            Fault::ImuAbsurd => self.corrupt(Corruption::Absurd(IMU_BURST), t0),
            Fault::CameraStall | Fault::CameraGone => {
                self.camera_fault(fault == Fault::CameraGone, t0)
            }
            Fault::ShmFull(s) => {
                // Recovery is timed from the space's return: what is left once it is back.
                let (detected, r) = self.shm_full(s.name(), t0);
                let end = r.map_or_else(monotonic_ns, |(_, cmd)| cmd);
                out.detect_ms = detected.map(ms);
                out.recover_ms = r.map(|(freed, cmd)| cmd.saturating_sub(freed) as f64 / 1e6);
                out.window_ns = (t0, end);
                out.fire_while_down = self.fires_between(t0 + self.coast_ns, end);
                return out;
            }
            Fault::CpuHog => {
                // Timed from the hogs' end: what is left to recover once the load is gone.
                let r = self.cpu_hog();
                out.recover_ms = r.map(|(end, cmd)| cmd.saturating_sub(end) as f64 / 1e6);
                out.window_ns = (t0, r.map_or_else(monotonic_ns, |(_, cmd)| cmd));
                return out;
            }
        };
        let end = recovered.unwrap_or_else(monotonic_ns);
        out.detect_ms = detected.map(ms);
        out.recover_ms = recovered.map(ms);
        out.window_ns = (t0, end);
        if fault.stage_down().is_some() {
            out.fire_while_down = self.fires_between(t0 + self.coast_ns, end);
        }
        out
    }

    /// SIGKILL or SIGSTOP of a running stage: noticed when the supervisor no longer shows
    /// that process running; whole when a new process runs and a command arrives.
    fn signal_stage(&mut self, name: &str, sig: Signal, t0: u64) -> (Option<u64>, Option<u64>) {
        let Some(old) = self.status_after(0).and_then(|s| running_pid(&s, name)) else {
            return (None, None);
        };
        let _ = kill(Pid::from_raw(old as i32), sig);
        let detected = self.wait_status(t0, |s| running_pid(s, name) != Some(old));
        let back = detected
            .and_then(|d| self.wait_status(d, |s| running_pid(s, name).is_some_and(|p| p != old)));
        (detected, back.and_then(|b| self.wait_command(b)))
    }

    /// /dev/shm filled to the last page, then SIGKILL of a running stage: noticed when the
    /// supervisor no longer shows that process running; the stage cannot create its segments
    /// again until the fill is removed, [`SHM_FULL_TIME`] after the injection; whole when a new
    /// process runs after that and a command arrives. Returns (detected, (freed, command)).
    fn shm_full(&mut self, name: &str, t0: u64) -> (Option<u64>, Option<(u64, u64)>) {
        let Some(old) = self.status_after(0).and_then(|s| running_pid(&s, name)) else {
            return (None, None);
        };
        let fill = match ShmFill::all() {
            Ok(f) => f,
            Err(e) => {
                tracing::warn!("soak: cannot fill /dev/shm: {e}");
                return (None, None);
            }
        };
        let _ = kill(Pid::from_raw(old as i32), Signal::SIGKILL);
        let detected = self.wait_status(t0, |s| running_pid(s, name) != Some(old));
        let until = t0 + SHM_FULL_TIME.as_nanos() as u64;
        std::thread::sleep(Duration::from_nanos(until.saturating_sub(monotonic_ns())));
        drop(fill);
        let freed = monotonic_ns();
        let back = self.wait_status(freed, |s| running_pid(s, name).is_some_and(|p| p != old));
        (
            detected,
            back.and_then(|b| self.wait_command(b)).map(|c| (freed, c)),
        )
    }

    /// A stage killed again each time it is back, [`CRASH_LOOP_KILLS`] times.
    fn crash_loop(&mut self, name: &str, t0: u64) -> (Option<u64>, Option<u64>) {
        let mut detected = None;
        let mut since = t0;
        for _ in 0..CRASH_LOOP_KILLS {
            let Some(up) = self.wait_status(since, |s| running_pid(s, name).is_some()) else {
                return (detected, None);
            };
            let Some(pid) = self
                .status_after(up - 1)
                .and_then(|s| running_pid(&s, name))
            else {
                return (detected, None);
            };
            let _ = kill(Pid::from_raw(pid as i32), Signal::SIGKILL);
            let Some(d) = self.wait_status(up, |s| running_pid(s, name) != Some(pid)) else {
                return (detected, None);
            };
            detected.get_or_insert(d);
            since = d;
        }
        let back = self.wait_status(since, |s| running_pid(s, name).is_some());
        (detected, back.and_then(|b| self.wait_command(b)))
    }

    /// SIGKILL of the supervisor: noticed when its stages are gone (they exit once orphaned);
    /// whole when a fresh `hawkeye run` has every stage running and a command arrives.
    fn supervisor_kill(&mut self, t0: u64) -> (Option<u64>, Option<u64>, u64) {
        let stages: Vec<u32> = self
            .status_after(0)
            .map(|s| {
                ["sensor", "detector", "predictor"]
                    .iter()
                    .filter_map(|n| stage_row(&s, n)?["pid"].as_u64())
                    .map(|p| p as u32)
                    .collect()
            })
            .unwrap_or_default();
        if let Some(child) = self.tree.child.as_mut() {
            let _ = child.kill();
            let _ = child.wait();
        }
        let limit = t0 + RECOVERY_LIMIT.as_nanos() as u64;
        while stages.iter().any(|&p| alive(p)) && monotonic_ns() < limit {
            std::thread::sleep(Duration::from_millis(2));
        }
        let detected = stages.iter().all(|&p| !alive(p)).then(monotonic_ns);
        let orphans = stages.iter().filter(|&&p| alive(p)).count() as u64;
        self.sequence.detach();
        if self.tree.restart().is_err() {
            self.sequence.attach();
            return (detected, None, orphans);
        }
        let started = monotonic_ns();
        let back = self.wait_status(started, all_running);
        self.sequence.attach();
        (detected, back.and_then(|b| self.wait_command(b)), orphans)
    }

    /// The MCU's pty closed, opened again after [`LINK_DOWN`]: noticed when the sensor reports
    /// the link down; whole when a command arrives on the new link.
    fn serial_reopen(&mut self, t0: u64) -> (Option<u64>, Option<u64>) {
        self.mcu.close();
        let detected = self.wait_status(t0, |s| {
            stage_row(s, "sensor").is_some_and(|r| r["serial"]["connected"] == false)
        });
        let wait = LINK_DOWN.saturating_sub(Duration::from_nanos(monotonic_ns() - t0));
        std::thread::sleep(wait);
        if self.mcu.reopen().is_err() {
            return (detected, None);
        }
        let reopened = monotonic_ns();
        (detected, self.wait_command(reopened))
    }

    /// A corrupted stretch of the MCU → host line: noticed when the sensor counts it (CRC
    /// errors and discarded bytes, or rejected values); whole when the corruption is over, the
    /// sensor takes good samples again and a command arrives.
    fn corrupt(&mut self, c: Corruption, t0: u64) -> (Option<u64>, Option<u64>) {
        let counter = |s: &Value| {
            let serial = &stage_row(s, "sensor")
                .map(|r| r["serial"].clone())
                .unwrap_or_default();
            let n = |k: &str| serial[k].as_u64().unwrap_or(0);
            match c {
                Corruption::Garbage(_) => n("crc_errors") + n("bytes_discarded"),
                _ => n("rejected_values"),
            }
        };
        let frames_rx = |s: &Value| {
            stage_row(s, "sensor").map_or(0, |r| r["serial"]["frames_rx"].as_u64().unwrap_or(0))
        };
        let Some(before) = self.status_after(0).map(|s| counter(&s)) else {
            return (None, None);
        };
        *self
            .mcu
            .corruption
            .lock()
            .unwrap_or_else(|p| p.into_inner()) = c;
        let detected = self.wait_status(t0, |s| counter(s) > before);
        let limit = t0 + RECOVERY_LIMIT.as_nanos() as u64;
        while *self
            .mcu
            .corruption
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            != Corruption::None
            && monotonic_ns() < limit
        {
            std::thread::sleep(Duration::from_millis(1));
        }
        let over = monotonic_ns();
        let back = self.wait_status(over, |_| true).and_then(|t| {
            let rx = self.status_after(t - 1).map_or(0, |s| frames_rx(&s));
            self.wait_status(t, |s| frames_rx(s) > rx)
        });
        (detected, back.and_then(|b| self.wait_command(b)))
    }

    /// The camera frozen, or killed, for [`CAMERA_DOWN`]: noticed when the status shows it
    /// disconnected or stalled (no frame published for `camera_stall_ms`); whole when it
    /// delivers again and a command from a new frame arrives.
    fn camera_fault(&mut self, gone: bool, t0: u64) -> (Option<u64>, Option<u64>) {
        let Some(camera) = self.camera.as_mut() else {
            return (None, None);
        };
        if gone {
            camera.kill();
        } else {
            camera.freeze(true);
        }
        // Delivering: connected and not stalled (a frozen camera stays connected, but the
        // status shows its frames stop).
        let connected = |s: &Value| {
            stage_row(s, "sensor")
                .is_some_and(|r| r["camera"]["connected"] == true && r["camera"]["stalled"] != true)
        };
        let limit = t0 + CAMERA_DOWN.as_nanos() as u64;
        let mut detected = None;
        while monotonic_ns() < limit {
            if detected.is_none() {
                detected = self
                    .status_after(t0)
                    .filter(|s| !connected(s))
                    .map(|_| monotonic_ns());
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let camera = self.camera.as_mut().expect("checked above");
        if gone {
            if camera.restart().is_err() {
                return (detected, None);
            }
        } else {
            camera.freeze(false);
        }
        let back_at = monotonic_ns();
        if gone && detected.is_none() {
            detected = self.wait_status(t0, |s| !connected(s));
        }
        let up = self.wait_status(back_at, connected);
        (detected, up.and_then(|u| self.wait_command(u)))
    }

    /// [`HOGS`] CPU hogs for [`HOG_TIME`]: whole when no stage was restarted meanwhile and a
    /// command arrives after the hogs stop; returns (hogs' end, that command), ns.
    fn cpu_hog(&mut self) -> Option<(u64, u64)> {
        let restarts = |s: &Value| {
            s["stages"].as_array().map_or(0, |a| {
                a.iter()
                    .map(|r| r["restarts"].as_u64().unwrap_or(0))
                    .sum::<u64>()
            })
        };
        let before = self.status_after(0).map(|s| restarts(&s))?;
        let hogs = CpuHogs::start(HOGS);
        std::thread::sleep(HOG_TIME);
        drop(hogs);
        let end = monotonic_ns();
        let after = self
            .wait_status(end, |_| true)
            .and_then(|t| self.status_after(t - 1))
            .map(|s| restarts(&s))?;
        if after != before {
            tracing::warn!("soak: a stage was restarted while CPU hogs ran");
            return None;
        }
        self.wait_command(end).map(|cmd| (end, cmd))
    }
}
