//! `camera.source = "genicam"` against Aravis's own GigE Vision camera simulator,
//! `arv-fake-gv-camera-0.8` (Debian's aravis-tools, installed by scripts/setup.sh), on
//! 127.0.0.1: a real GigE Vision device over the wire (GVCP control, GVSP stream), started,
//! killed and restarted by the tests. The simulator binds the GigE Vision control port on
//! loopback, so the tests of this file take turns.

use hawkeye_e2e::{all_running, stage, Harness};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::Duration;

/// One simulator on 127.0.0.1 at a time.
static LOOPBACK: Mutex<()> = Mutex::new(());

/// A running `arv-fake-gv-camera-0.8 -i 127.0.0.1`, killed on drop.
struct FakeGigeCamera(Child);

impl FakeGigeCamera {
    /// Starts the simulator with serial number `serial` and `lost_per_thousand` GVSP packets
    /// dropped on purpose.
    fn start(serial: &str, lost_per_thousand: u32) -> Self {
        let child = Command::new("arv-fake-gv-camera-0.8")
            .args(["-i", "127.0.0.1", "-s", serial])
            .args(["-r", &lost_per_thousand.to_string()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| {
                panic!("arv-fake-gv-camera-0.8 did not start ({e}): run scripts/setup.sh")
            });
        FakeGigeCamera(child)
    }

    /// Kills it (SIGKILL: a camera that vanishes, as when its cable is pulled).
    fn kill(mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Drop for FakeGigeCamera {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The config of a 640×480 BayerRG8 camera at 50 fps, the simulator on 127.0.0.1, with the
/// simulated MCU. (The camera is named by its address: found by its id through discovery, Aravis
/// would stream it to the host's other interface, which a loopback sender cannot reach.)
fn genicam_config(h: &Harness) -> std::path::PathBuf {
    h.config(
        "[camera]\nsource = \"genicam\"\nwidth = 640\nheight = 480\nfps = 50.0\n\
         exposure_us = 2000.0\npixel_format = \"bayer_rg8\"\ncx = 320.0\ncy = 240.0\n\
         [camera.genicam]\ndevice = \"127.0.0.1\"\n\
         [serial]\ndevice = \"sim\"\n",
    )
}

fn published(s: &serde_json::Value) -> u64 {
    s["frames_published"].as_u64().unwrap_or(0)
}

fn camera_connected(s: &serde_json::Value) -> bool {
    stage(s, "sensor")["camera"]["connected"] == true
}

fn mcu_frames(s: &serde_json::Value) -> u64 {
    stage(s, "sensor")["serial"]["frames_rx"]
        .as_u64()
        .unwrap_or(0)
}

/// The camera is absent when the pipeline starts: the sensor runs, serves the MCU and says
/// "waiting for camera" once; the camera appears and frames flow; frozen for a moment it shows
/// as stalled and resumes; it is killed mid-run and the
/// sensor waits again (no restart, the MCU link still served); it comes back and frames flow
/// again, their sequence going on.
#[test]
fn a_gige_camera_absent_at_start_then_killed_and_restarted_is_waited_for_and_resumed() {
    let _turn = LOOPBACK.lock().unwrap_or_else(|e| e.into_inner());
    let mut h = Harness::new("gige");
    let serial = format!("HK{}", std::process::id());
    let cfg = genicam_config(&h);
    let run = h.spawn_run(&cfg, &["--duration", "120", "--json"]);
    let long = Duration::from_secs(60);

    // Absent: the sensor is up, no frames, the MCU link is served.
    let s = h
        .wait_status(&cfg, long, |s| all_running(s) && mcu_frames(s) > 100)
        .expect("the pipeline runs and the MCU link is served without a camera");
    assert!(!camera_connected(&s), "{s}");
    assert_eq!(published(&s), 0, "{s}");

    // The camera appears.
    let camera = FakeGigeCamera::start(&serial, 0);
    let s = h
        .wait_status(&cfg, long, |s| camera_connected(s) && published(s) >= 20)
        .expect("frames from the camera once it is there");
    assert_eq!(stage(&s, "sensor")["camera"]["stalled"], false, "{s}");

    // Frozen for a moment (SIGSTOP): still connected, but the status shows its frames stop,
    // then go on once it is thawed, with no restart.
    let pid = nix::unistd::Pid::from_raw(camera.0.id() as i32);
    let stalled = |s: &serde_json::Value| stage(s, "sensor")["camera"]["stalled"] == true;
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGSTOP).unwrap();
    let s = h.wait_status(&cfg, long, stalled);
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGCONT).unwrap();
    let s = s.expect("a frozen camera shows as stalled");
    let age = stage(&s, "sensor")["camera"]["last_frame_ms_ago"].as_f64();
    assert!(age.is_some_and(|a| a >= 250.0), "{s}");
    let frozen_at = published(&s);
    let s = h
        .wait_status(&cfg, long, |s| {
            !stalled(s) && camera_connected(s) && published(s) >= frozen_at + 20
        })
        .expect("frames again once the camera is thawed");
    assert_eq!(stage(&s, "sensor")["restarts"], 0, "{s}");
    let before_loss = published(&s);

    // Unplugged mid-run.
    camera.kill();
    let s = h
        .wait_status(&cfg, long, |s| !camera_connected(s))
        .expect("the sensor notices the camera is gone");
    let rx = mcu_frames(&s);
    let s = h
        .wait_status(&cfg, long, |s| mcu_frames(s) > rx + 100)
        .expect("the MCU link is served while the camera is away");
    assert_eq!(stage(&s, "sensor")["restarts"], 0, "{s}");
    assert_eq!(stage(&s, "sensor")["state"], "running", "{s}");
    let while_away = published(&s);
    assert!(while_away >= before_loss, "{s}");

    // Plugged back in.
    let _camera = FakeGigeCamera::start(&serial, 0);
    let s = h
        .wait_status(&cfg, long, |s| {
            camera_connected(s) && published(s) >= while_away + 20
        })
        .expect("frames again once the camera is back");
    assert_eq!(stage(&s, "sensor")["restarts"], 0, "{s}");

    let out = h.hawkeye(&cfg, &["stop"]).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = h.wait_output(run, long);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let v: serde_json::Value =
        serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {stderr}"));
    assert_eq!(stage(&v, "sensor")["restarts"], 0, "{v}");
    // Said once after the loss, and once at start when the first attempt found no camera (an
    // attempt can outlast the test's wait and find the camera it then started); never
    // repeated while waiting, never a crash.
    let said = stderr.matches("waiting for camera").count();
    assert!((1..=2).contains(&said), "{said} times: {stderr}");
    assert!(stderr.contains("lost ("), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// The simulator drops 1 in 1000 stream packets (this version of it does not resend them, so
/// about one frame in five is incomplete): complete frames keep arriving, and the incomplete
/// ones are counted as rejected by the sensor and never published (the detector, which would
/// see a malformed frame, rejects none).
#[test]
fn a_gige_camera_losing_packets_publishes_only_its_whole_frames() {
    let _turn = LOOPBACK.lock().unwrap_or_else(|e| e.into_inner());
    let mut h = Harness::new("gigeloss");
    let serial = format!("HL{}", std::process::id());
    let _camera = FakeGigeCamera::start(&serial, 1);
    let cfg = genicam_config(&h);
    let run = h.spawn_run(&cfg, &["--duration", "120", "--json"]);
    let rejected = |s: &serde_json::Value| {
        stage(s, "sensor")["counters"]["rejected"]
            .as_u64()
            .unwrap_or(0)
    };
    let s = h
        .wait_status(&cfg, Duration::from_secs(60), |s| {
            all_running(s) && published(s) >= 30 && rejected(s) >= 1
        })
        .expect("whole frames published and incomplete ones counted");
    assert_eq!(stage(&s, "sensor")["restarts"], 0, "{s}");
    assert_eq!(stage(&s, "detector")["counters"]["rejected"], 0, "{s}");
    let out = h.hawkeye(&cfg, &["stop"]).output().unwrap();
    assert!(out.status.success());
    let out = h.wait_output(run, Duration::from_secs(60));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("incomplete (MissingPackets)"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// A value the camera refuses (an exposure beyond its range) stops the sensor with exit 2,
/// naming the key and the range the camera allows, without a restart loop.
#[test]
fn an_exposure_the_gige_camera_refuses_stops_the_pipeline_naming_its_range() {
    let _turn = LOOPBACK.lock().unwrap_or_else(|e| e.into_inner());
    let mut h = Harness::new("gigebad");
    let serial = format!("HB{}", std::process::id());
    let _camera = FakeGigeCamera::start(&serial, 0);
    let cfg = h.config(
        "[camera]\nsource = \"genicam\"\nwidth = 640\nheight = 480\nexposure_us = 5.0\n\
         pixel_format = \"mono8\"\n[camera.genicam]\ndevice = \"127.0.0.1\"\n\
         [serial]\ndevice = \"sim\"\n",
    );
    let run = h.spawn_run(&cfg, &["--duration", "60"]);
    let out = h.wait_output(run, Duration::from_secs(60));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("camera.exposure_us") && stderr.contains("..="),
        "{stderr}"
    );
    assert!(!stderr.contains("restarting"), "{stderr}");
}
