//! The MCU link: the default pipeline talks to the simulated MCU over a real pseudo-terminal,
//! a missing device does not stop the frames, and `hawkeye sim-mcu` serves the protocol alone.

use hawkeye_e2e::{all_running, binary, frames_the_sensor_lost, stage, Harness};
use hawkeye_shared::protocol::{AimCommandPacket, Frame, FrameParser};
use std::io::{Read, Write};
use std::time::{Duration, Instant};

/// The sensor's serial counters show GimbalState arriving and AimCommands leaving, with no CRC
/// errors, on the pseudo-terminal to the simulated MCU.
#[test]
fn status_reports_the_serial_link_to_the_simulated_mcu() {
    let mut h = Harness::new("ser");
    let cfg = h.config("");
    let _run = h.spawn_run(&cfg, &["--duration", "20"]);
    let s = h
        .wait_status(&cfg, Duration::from_secs(20), |s| {
            all_running(s) && stage(s, "sensor")["serial"]["frames_tx"].as_u64() > Some(50)
        })
        .expect("link carrying commands");
    let serial = &stage(&s, "sensor")["serial"];
    assert_eq!(serial["device"], "sim", "{s}");
    assert_eq!(serial["connected"], true, "{s}");
    assert!(serial["frames_rx"].as_u64().unwrap() > 200, "{s}");
    assert_eq!(serial["crc_errors"], 0, "{s}");
    assert_eq!(serial["rejected_values"], 0, "{s}");
    // In steady state (past the start-up, when a starved 2-core host may delay the MCU thread
    // or the sensor by tens of milliseconds) frames carry an attitude: over 200 frames at most
    // 2 % go without one.
    let counters = |s: &serde_json::Value| {
        let c = &stage(s, "sensor")["counters"];
        (
            c["outputs"].as_u64().unwrap(),
            c["no_attitude"].as_u64().unwrap(),
        )
    };
    let warm = h
        .wait_status(&cfg, Duration::from_secs(20), |s| counters(s).0 > 300)
        .expect("3 s of frames");
    let (frames0, missing0) = counters(&warm);
    let later = h
        .wait_status(&cfg, Duration::from_secs(20), |s| {
            counters(s).0 > frames0 + 200
        })
        .expect("frames keep flowing");
    let (frames1, missing1) = counters(&later);
    let attitude = &stage(&later, "sensor")["attitude"];
    assert_eq!(attitude["lost_frames"].as_u64(), Some(missing1), "{later}");
    assert!(
        attitude["longest_gap_ms"].as_u64().unwrap() < 1_000,
        "no stretch of a second without attitude: {later}"
    );
    assert!(
        (missing1 - missing0) * 50 <= frames1 - frames0,
        "attitude missing on {} of {} frames: {later}",
        missing1 - missing0,
        frames1 - frames0
    );
}

/// With the MCU device missing, frames keep flowing (marked attitude-invalid), the sensor is not
/// restarted, the status says the link is down, and the predictor sends no target.
#[test]
fn missing_mcu_device_keeps_frames_flowing_and_is_reported_down() {
    let mut h = Harness::new("nodev");
    let cfg = h.config("[serial]\ndevice = \"/dev/hawkeye-test-no-such-tty\"\n");
    let run = h.spawn_run(&cfg, &["--duration", "3", "--json"]);
    let s = h
        .wait_status(&cfg, Duration::from_secs(20), |s| {
            all_running(s) && stage(s, "sensor")["counters"]["no_attitude"].as_u64() > Some(20)
        })
        .expect("frames without attitude");
    assert_eq!(stage(&s, "sensor")["serial"]["connected"], false, "{s}");
    let out = h.wait_output(run, Duration::from_secs(30));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        stderr.matches("cannot open MCU serial device").count(),
        1,
        "logged once: {stderr}"
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["frames_published"].as_u64().unwrap() > 150, "{v}");
    assert!(v["frames_detected"].as_u64().unwrap() > 150, "{v}");
    assert_eq!(
        v["sensor_seq_gaps"].as_u64(),
        Some(frames_the_sensor_lost(&stderr)),
        "only deadlines the sensor missed itself: {v}"
    );
    assert_eq!(stage(&v, "sensor")["restarts"], 0, "{v}");
    assert_eq!(v["aim"]["scored"], 0, "nothing reaches a missing MCU: {v}");
    // The lost attitude is visible: every frame, in one stretch as long as the run's frames.
    let attitude = &v["attitude"];
    assert!(attitude["lost_frames"].as_u64().unwrap() > 150, "{v}");
    assert!(
        attitude["longest_gap_ms"].as_u64().unwrap() >= 1_500,
        "one stretch over the whole run: {v}"
    );
    assert_eq!(
        attitude["waited_frames"], 0,
        "no IMU stream to wait for: {v}"
    );
}

/// `hawkeye sim-mcu --link PATH` exposes the simulated MCU on a pseudo-terminal: GimbalState
/// frames arrive, an AimCommand is accepted, SIGTERM removes the link.
#[test]
fn sim_mcu_serves_the_protocol_on_a_pty_link() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("mcu");
    let child = std::process::Command::new(binary("hawkeye"))
        .args(["sim-mcu", "--link"])
        .arg(&link)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut child = KillOnDrop(child);
    let start = Instant::now();
    while link.symlink_metadata().is_err() {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "no link appeared"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut port = serialport::new(link.to_str().unwrap(), 115_200)
        .timeout(Duration::from_millis(200))
        .open_native()
        .unwrap();
    let mut parser = FrameParser::new();
    let mut states = Vec::new();
    let mut buf = [0u8; 512];
    // Drop what queued up (and overflowed) before the port was opened.
    let drain_until = Instant::now() + Duration::from_millis(100);
    while Instant::now() < drain_until {
        let _ = port.read(&mut buf);
    }
    while states.len() < 50 && start.elapsed() < Duration::from_secs(10) {
        if let Ok(n) = port.read(&mut buf) {
            parser.push(&buf[..n]);
            while let Some(f) = parser.next_frame() {
                if let Frame::GimbalState { packet, .. } = f {
                    states.push(packet);
                }
            }
        }
    }
    assert!(states.len() >= 50, "{} GimbalState frames", states.len());
    // Consecutive frames (the parser dropped nothing while we kept reading).
    let dt: Vec<u32> = states[1..]
        .windows(2)
        .map(|w| w[1].mcu_time_us.wrapping_sub(w[0].mcu_time_us))
        .collect();
    let mut sorted = dt.clone();
    sorted.sort_unstable();
    assert!(
        dt.iter().all(|d| *d >= 999) && (999..=1001).contains(&sorted[sorted.len() / 2]),
        "1 kHz MCU clock: {dt:?}"
    );
    port.write_all(
        &AimCommandPacket {
            yaw: 0.2,
            ..Default::default()
        }
        .encode(0),
    )
    .unwrap();
    std::thread::sleep(Duration::from_millis(200));
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(child.0.id() as i32),
        nix::sys::signal::Signal::SIGTERM,
    )
    .unwrap();
    let status = child.0.wait().unwrap();
    let mut err = String::new();
    child
        .0
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert!(status.success(), "{err}");
    assert!(err.contains("1 AimCommands received"), "{err}");
    assert!(link.symlink_metadata().is_err(), "link left behind");
}

/// Kills and reaps a child when a test fails half-way.
struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}
