//! `hawkeye calibrate timing` as a user runs it: PNG views of a board fixed 1.6 m ahead while
//! the gimbal sweeps in yaw and pitch, rendered from a known camera and mount each 5 ms after
//! its stamp, a frames CSV of the stamps and an IMU CSV at 1 kHz; the delay written into
//! `--config` in place; a sweep in yaw only refused naming pitch, the config untouched.

mod common;

use common::{FIXED_BOARD as PATTERN, MOUNT, SWEEP_CAM as CAM};
use hawkeye_calibrate::synth;
use hawkeye_shared::frames::{attitude_from_yaw_pitch, camera_to_gimbal};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion};
use std::path::Path;

/// Frames exposed this long after their stamps, ms.
const TRUE_DELAY_MS: f64 = 5.0;

/// The gimbal at time `t`: yaw `yaw_deg` at 1.1 Hz, pitch `pitch_deg` at 1.6 Hz.
fn attitude(t: f64, yaw_deg: f64, pitch_deg: f64) -> UnitQuaternion<f64> {
    let w = std::f64::consts::TAU;
    attitude_from_yaw_pitch(
        (yaw_deg * (w * 1.1 * t).sin()).to_radians(),
        (pitch_deg * (w * 1.6 * t + 0.5).sin()).to_radians(),
    )
}

/// Renders `views` views at 60 fps into `dir` with frames.csv and imu.csv.
fn record(dir: &Path, views: usize, yaw_deg: f64, pitch_deg: f64) {
    std::fs::create_dir_all(dir).unwrap();
    let x = camera_to_gimbal(&MOUNT);
    // Board x = base −y, y = base −z, z = base +x, its centre about 1.6 m ahead.
    let r = Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, 1.0, //
        -1.0, 0.0, 0.0, //
        0.0, -1.0, 0.0,
    ));
    let board_to_base = Isometry3::from_parts(
        Translation3::new(1.6, 0.2, 0.14),
        UnitQuaternion::from_rotation_matrix(&r),
    );
    let mut frames = String::from("name,t_s\n");
    for k in 0..views {
        let t = 0.1 + k as f64 / 60.0;
        let att = attitude(t + TRUE_DELAY_MS * 1e-3, yaw_deg, pitch_deg);
        let g2b = Isometry3::from_parts(Translation3::identity(), att);
        let b2c = (g2b * x).inverse() * board_to_base;
        let m = b2c.rotation.to_rotation_matrix();
        let rows = [0, 1, 2].map(|a| [0, 1, 2].map(|b| m[(a, b)]));
        let tr = b2c.translation.vector;
        let img = synth::render(&CAM, &PATTERN, &rows, [tr.x, tr.y, tr.z], k as u64 + 1);
        let name = format!("f{k:03}.png");
        synth::save_png(&img, &dir.join(&name)).unwrap();
        frames += &format!("{name},{t:.9}\n");
    }
    std::fs::write(dir.join("frames.csv"), frames).unwrap();
    let mut imu = String::from("t_s,qw,qx,qy,qz\n");
    let end = 0.2 + views as f64 / 60.0;
    for j in 0..(end * 1000.0) as usize {
        let t = j as f64 * 1e-3;
        let q = attitude(t, yaw_deg, pitch_deg).coords;
        imu += &format!("{t:.6},{},{},{},{}\n", q.w, q.x, q.y, q.z);
    }
    std::fs::write(dir.join("imu.csv"), imu).unwrap();
}

fn config_text() -> String {
    let c = CAM;
    format!(
        "# hero\n[camera]\nwidth = 640\nheight = 480\nfx = {}\nfy = {}\ncx = {}\ncy = {}\ndistortion = {:?}\n\n[extrinsics]\nrotation_rpy_deg = {:?}\ntranslation_m = {:?}\n\n[serial]\ndevice = \"/dev/ttyACM0\"\ncamera_to_imu_delay_ms = 0.0 # by hand\n",
        c.fx, c.fy, c.cx, c.cy, c.dist, MOUNT.rotation_rpy_deg, MOUNT.translation_m
    )
}

fn run(dir: &Path, config: &Path, json: bool) -> std::process::Output {
    let mut cmd = common::hawkeye();
    cmd.args(["calibrate", "timing", "--images"])
        .arg(dir)
        .arg("--frames")
        .arg(dir.join("frames.csv"))
        .arg("--imu")
        .arg(dir.join("imu.csv"))
        .arg("--max-delay-ms")
        .arg("30")
        .arg("--config")
        .arg(config);
    if json {
        cmd.arg("--json");
    }
    cmd.output().unwrap()
}

#[test]
fn the_delay_of_a_sweep_is_found_and_written_into_the_config() {
    let dir = tempfile::tempdir().unwrap();
    let views = dir.path().join("sweep");
    record(&views, 50, 10.0, 6.0);
    let config = dir.path().join("robot.toml");
    std::fs::write(&config, config_text()).unwrap();
    let out = run(&views, &config, true);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let delay = j["delay_ms"].as_f64().unwrap();
    assert!((delay - TRUE_DELAY_MS).abs() < 0.3, "{j}");
    assert!(
        (j["xcorr_delay_ms"].as_f64().unwrap() - TRUE_DELAY_MS).abs() < 1.5,
        "{j}"
    );
    assert_eq!(j["refined_delay_ms"], j["delay_ms"], "{j}");
    assert!(j["views"].as_u64().unwrap() >= 30, "{j}");
    assert!(
        j["spread_mm_p95_after"].as_f64().unwrap() < j["spread_mm_p95_before"].as_f64().unwrap(),
        "{j}"
    );
    assert!(j["written"].is_string(), "{j}");
    let text = std::fs::read_to_string(&config).unwrap();
    assert!(text.contains("# hero"), "{text}");
    assert!(text.contains("device = \"/dev/ttyACM0\""), "{text}");
    let doc: toml::Value = toml::from_str(&text).unwrap();
    let written = doc["serial"]["camera_to_imu_delay_ms"].as_float().unwrap();
    assert!((written - delay).abs() < 1e-3, "{text}");
    assert!(text.contains("# by hand"), "{text}");
}

#[test]
fn a_sweep_in_yaw_only_is_refused_asking_for_pitch_and_the_config_is_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let views = dir.path().join("sweep");
    record(&views, 32, 10.0, 0.0);
    let config = dir.path().join("robot.toml");
    let text = config_text();
    std::fs::write(&config, &text).unwrap();
    let out = run(&views, &config, false);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("the sweep moves in yaw only"), "{stderr}");
    assert!(stderr.contains("pitch the gimbal up and down"), "{stderr}");
    assert_eq!(std::fs::read_to_string(&config).unwrap(), text);
}
