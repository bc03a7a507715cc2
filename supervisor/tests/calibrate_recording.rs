//! The calibrate verbs on recordings, as a team takes them on its robot: `hawkeye record
//! --frames raw` while the board or the gimbal moves, then `--recording`. The recordings here
//! are real MCAP files written by `hawkeye_record`'s writer (the recorder's own) and read back
//! by its reader, with frames rendered from a known camera and mount:
//! - the gimbal moved from station to station before a fixed board and held still at each
//!   (Bayer frames, 1 kHz gimbal states): `hand-eye` takes the middle of each still dwell and
//!   solves the mount, `validate` passes it;
//! - a yaw/pitch sweep exposed 5 ms after its stamps: `timing` finds the delay;
//! - a board moved before a still camera: `camera` solves the intrinsics;
//! - a recording in which the gimbal never stops is refused saying so.

mod common;

use common::{hawkeye, FIXED_BOARD, MOUNT, SWEEP_CAM};
use hawkeye_calibrate::board::{BoardKind, Pattern};
use hawkeye_calibrate::recorded::mosaic;
use hawkeye_calibrate::synth::{self, SynthCamera};
use hawkeye_record::msgs::topic;
use hawkeye_record::writer::{RecordingWriter, WriterOptions};
use hawkeye_shared::config::ExtrinsicsConfig;
use hawkeye_shared::frames::{attitude_from_yaw_pitch, camera_to_gimbal, quat_to_wire};
use hawkeye_shared::messages::{frame_flags, FrameHeader, GimbalState, PixelFormat, StageStamps};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion};
use std::path::Path;

/// The recordings' clock starts here, ns (CLOCK_MONOTONIC of a robot up for 5000 s).
const T0_NS: u64 = 5_000_000_000_000;

/// The fixed board 1.6 m ahead, facing the robot: board x = base −y, y = base −z, z = base +x.
fn fixed_board() -> Isometry3<f64> {
    let r = Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, 1.0, //
        -1.0, 0.0, 0.0, //
        0.0, -1.0, 0.0,
    ));
    Isometry3::from_parts(
        Translation3::new(1.6, 0.2, 0.17),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// The fixed board as `cam` on the gimbal at `att` (through [`MOUNT`]) sees it.
fn view_of_fixed_board(cam: &SynthCamera, att: UnitQuaternion<f64>, seed: u64) -> Vec<u8> {
    let g2b = Isometry3::from_parts(Translation3::identity(), att);
    let b2c = (g2b * camera_to_gimbal(&MOUNT)).inverse() * fixed_board();
    let m = b2c.rotation.to_rotation_matrix();
    let rows = [0, 1, 2].map(|a| [0, 1, 2].map(|b| m[(a, b)]));
    let t = b2c.translation.vector;
    synth::render(cam, &FIXED_BOARD, &rows, [t.x, t.y, t.z], seed).data
}

fn header(seq: u64, t_ns: u64, cam: &SynthCamera, format: PixelFormat) -> FrameHeader {
    FrameHeader {
        seq,
        stamps: StageStamps {
            captured_ns: t_ns,
            ..StageStamps::default()
        },
        width: cam.width,
        height: cam.height,
        stride: cam.width,
        pixel_format: format as u32,
        exposure_us: 2000.0,
        flags: frame_flags::ATTITUDE_VALID,
        ..FrameHeader::default()
    }
}

fn state(t_ns: u64, att: UnitQuaternion<f64>, yaw_rate: f64, pitch_rate: f64) -> GimbalState {
    GimbalState {
        host_time_ns: t_ns,
        attitude: quat_to_wire(&att),
        yaw_rate: yaw_rate as f32,
        pitch_rate: pitch_rate as f32,
        ..GimbalState::default()
    }
}

/// Writes a recording as the recorder does: the configuration, then frames and gimbal states
/// in time order.
fn write_recording(
    path: &Path,
    config: &str,
    frames: Vec<(FrameHeader, Vec<u8>)>,
    states: Vec<GimbalState>,
) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = RecordingWriter::new(file, WriterOptions::default()).unwrap();
    w.write_config(config, "robot.toml").unwrap();
    let mut frames = frames.into_iter().peekable();
    let mut states = states.into_iter().peekable();
    loop {
        let next_frame = frames.peek().map(|(h, _)| h.stamps.captured_ns);
        let next_state = states.peek().map(|s| s.host_time_ns);
        match (next_frame, next_state) {
            (Some(f), s) if s.is_none_or(|s| f <= s) => {
                let (h, px) = frames.next().unwrap();
                w.write_frame(&h, &px, f).unwrap();
            }
            (_, Some(s)) => {
                let st = states.next().unwrap();
                w.write(topic::MCU_STATE, &st, s, s).unwrap();
            }
            (None, None) => break,
            _ => unreachable!(),
        }
    }
    w.finish().unwrap();
}

fn camera_config(cam: &SynthCamera, ext: &ExtrinsicsConfig) -> String {
    format!(
        "# hero\n[camera]\nwidth = {}\nheight = {}\nfx = {}\nfy = {}\ncx = {}\ncy = {}\ndistortion = {:?}\n\n[extrinsics]\n# measured with a ruler\nrotation_rpy_deg = {:?}\ntranslation_m = {:?}\n\n[serial]\ndevice = \"/dev/ttyACM0\"\ncamera_to_imu_delay_ms = 0.0\n",
        cam.width,
        cam.height,
        cam.fx,
        cam.fy,
        cam.cx,
        cam.cy,
        cam.dist,
        ext.rotation_rpy_deg,
        ext.translation_m
    )
}

/// Frames per still dwell and per move between stations, at 100 fps.
const STILL_FRAMES: u64 = 4;
const MOVE_FRAMES: u64 = 3;

/// The gimbal held at each station (yaw, pitch in degrees) for [`STILL_FRAMES`] frames and
/// turned to the next over [`MOVE_FRAMES`] frames, recorded at 100 fps in BayerRG8 with gimbal
/// states at 1 kHz. Frames while turning are not rendered (grey): a view taken from them
/// would show no board. The second frame of the first move has no attitude (a NaN from the
/// IMU, which the sensor does not pass on).
fn stations_recording(path: &Path, stations: &[(f64, f64)], config: &str) {
    let cam = SynthCamera::TEST;
    let dwell_ns = (STILL_FRAMES + MOVE_FRAMES) * 10_000_000;
    let still_ns = STILL_FRAMES * 10_000_000;
    let at =
        |i: usize| attitude_from_yaw_pitch(stations[i].0.to_radians(), stations[i].1.to_radians());
    // The gimbal at `t` (ns from T0): its attitude and yaw / pitch rates, rad/s.
    let gimbal = |t: u64| {
        let i = ((t / dwell_ns) as usize).min(stations.len() - 1);
        let into = t - i as u64 * dwell_ns;
        if into < still_ns || i + 1 == stations.len() {
            return (at(i), 0.0, 0.0);
        }
        let f = (into - still_ns) as f64 / (dwell_ns - still_ns) as f64;
        let span = (dwell_ns - still_ns) as f64 * 1e-9;
        let (y0, p0) = stations[i];
        let (y1, p1) = stations[i + 1];
        let q = attitude_from_yaw_pitch(
            (y0 + f * (y1 - y0)).to_radians(),
            (p0 + f * (p1 - p0)).to_radians(),
        );
        (
            q,
            (y1 - y0).to_radians() / span,
            (p1 - p0).to_radians() / span,
        )
    };
    let end = stations.len() as u64 * dwell_ns;
    let mut frames = Vec::new();
    let mut rendered = std::collections::HashMap::new();
    for seq in 0..end / 10_000_000 {
        let t = seq * 10_000_000;
        let (att, yr, pr) = gimbal(t);
        let mut h = header(seq, T0_NS + t, &cam, PixelFormat::BayerRg8);
        h.attitude = quat_to_wire(&att);
        if seq == STILL_FRAMES + 1 {
            h.flags = 0;
        }
        let grey = if yr == 0.0 && pr == 0.0 {
            // One rendering per station (they take most of the test's time).
            let station = (t / dwell_ns) as usize;
            rendered
                .entry(station)
                .or_insert_with(|| view_of_fixed_board(&cam, att, station as u64 + 1))
                .clone()
        } else {
            vec![128; (cam.width * cam.height) as usize]
        };
        let bgr: Vec<u8> = grey.iter().flat_map(|&g| [g, g, g]).collect();
        frames.push((
            h,
            mosaic(PixelFormat::BayerRg8, cam.width, cam.height, &bgr),
        ));
    }
    let states = (0..end / 1_000_000)
        .map(|j| {
            let (q, yr, pr) = gimbal(j * 1_000_000);
            state(T0_NS + j * 1_000_000, q, yr, pr)
        })
        .collect();
    write_recording(path, config, frames, states);
}

fn run_json(args: &[&str], recording: &Path, config: Option<&Path>) -> std::process::Output {
    let mut cmd = hawkeye();
    cmd.args(["calibrate"])
        .args(args)
        .arg("--recording")
        .arg(recording);
    if let Some(c) = config {
        cmd.arg("--config").arg(c);
    }
    cmd.arg("--json").output().unwrap()
}

#[test]
fn the_mount_is_solved_from_the_still_stations_of_a_recording_and_validated() {
    let dir = tempfile::tempdir().unwrap();
    let mut stations = Vec::new();
    for yaw in [-16.0, -8.0, 0.0, 8.0, 16.0] {
        for pitch in [-10.0, 0.0, 10.0] {
            stations.push((yaw, pitch));
        }
    }
    let recording = dir.path().join("hand-eye.mcap");
    let cam = SynthCamera::TEST;
    let wrong = ExtrinsicsConfig::default();
    stations_recording(&recording, &stations, &camera_config(&cam, &wrong));
    let config = dir.path().join("robot.toml");
    std::fs::write(&config, camera_config(&cam, &wrong)).unwrap();

    let out = run_json(&["hand-eye"], &recording, Some(&config));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let r = &j["recording"];
    let frames = stations.len() as u64 * (STILL_FRAMES + MOVE_FRAMES);
    assert_eq!(r["frames"], frames, "{j}");
    assert_eq!(r["stations"], 15, "{j}");
    assert_eq!(r["no_attitude"], 1, "{j}");
    // Every move's frames but the one without an attitude; the last station holds to the end.
    assert_eq!(r["moving"], 14 * MOVE_FRAMES - 1, "{j}");
    assert_eq!(j["not_found"].as_array().unwrap().len(), 0, "{j}");
    assert_eq!(j["kept"], 15, "{j}");
    let text = std::fs::read_to_string(&config).unwrap();
    assert!(text.contains("# measured with a ruler"), "{text}");
    let doc: toml::Value = toml::from_str(&text).unwrap();
    let got = |k: &str| -> [f64; 3] {
        let v: Vec<f64> = doc["extrinsics"][k]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_float().unwrap())
            .collect();
        v.try_into().unwrap()
    };
    let solved = camera_to_gimbal(&ExtrinsicsConfig {
        rotation_rpy_deg: got("rotation_rpy_deg"),
        translation_m: got("translation_m"),
    });
    let x = camera_to_gimbal(&MOUNT);
    let rot = solved.rotation.angle_to(&x.rotation).to_degrees();
    let trans = (solved.translation.vector - x.translation.vector).norm() * 1e3;
    assert!(rot < 0.2 && trans < 5.0, "solved {rot}° / {trans} mm off");

    let out = run_json(&["validate"], &recording, Some(&config));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["pass"], true, "{v}");
    assert_eq!(v["views"], 15, "{v}");
    // Without --config the recording's own configuration (the wrong mount) is checked: it fails.
    let out = run_json(&["validate"], &recording, None);
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["pass"], false, "{v}");
}

#[test]
fn a_recording_in_which_the_gimbal_never_stops_is_refused_saying_so() {
    let dir = tempfile::tempdir().unwrap();
    let recording = dir.path().join("moving.mcap");
    let cam = SynthCamera::TEST;
    let config = camera_config(&cam, &MOUNT);
    // Only moves: a "station" per frame pair, so no dwell is ever still.
    let cam_small = SynthCamera {
        width: 64,
        height: 48,
        ..cam
    };
    let frames = (0..20u64)
        .map(|seq| {
            let mut h = header(
                seq,
                T0_NS + seq * 10_000_000,
                &cam_small,
                PixelFormat::Mono8,
            );
            h.attitude = quat_to_wire(&attitude_from_yaw_pitch((seq as f64).to_radians(), 0.0));
            (h, vec![100; 64 * 48])
        })
        .collect();
    let states = (0..200u64)
        .map(|j| {
            let q = attitude_from_yaw_pitch((j as f64 * 0.1).to_radians(), 0.0);
            state(T0_NS + j * 1_000_000, q, 1.745, 0.0)
        })
        .collect();
    write_recording(&recording, &config, frames, states);
    let out = run_json(&["hand-eye"], &recording, None);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("no still station")
            && stderr.contains("20 were taken while the gimbal turned"),
        "{stderr}"
    );
    assert!(stderr.contains("--still-rad-s"), "{stderr}");
}

#[test]
fn the_delay_is_found_from_a_recorded_sweep() {
    const TRUE_DELAY_MS: f64 = 5.0;
    let w = std::f64::consts::TAU;
    let gimbal = |t: f64| {
        attitude_from_yaw_pitch(
            (10.0 * (w * 1.1 * t).sin()).to_radians(),
            (6.0 * (w * 1.6 * t + 0.5).sin()).to_radians(),
        )
    };
    let ns = |t: f64| T0_NS + (t * 1e9).round() as u64;
    let frames = (0..50u64)
        .map(|k| {
            let t = 0.1 + k as f64 / 60.0;
            let mut h = header(k, ns(t), &SWEEP_CAM, PixelFormat::Mono8);
            h.attitude = quat_to_wire(&gimbal(t));
            let px = view_of_fixed_board(&SWEEP_CAM, gimbal(t + TRUE_DELAY_MS * 1e-3), k + 1);
            (h, px)
        })
        .collect();
    let states = (0..1100u64)
        .map(|j| {
            let t = j as f64 * 1e-3;
            state(ns(t), gimbal(t), 0.0, 0.0)
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let recording = dir.path().join("sweep.mcap");
    let config = dir.path().join("robot.toml");
    std::fs::write(&config, camera_config(&SWEEP_CAM, &MOUNT)).unwrap();
    write_recording(
        &recording,
        &camera_config(&SWEEP_CAM, &MOUNT),
        frames,
        states,
    );
    let out = run_json(
        &["timing", "--max-delay-ms", "30"],
        &recording,
        Some(&config),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let delay = j["delay_ms"].as_f64().unwrap();
    assert!((delay - TRUE_DELAY_MS).abs() < 0.3, "{j}");
    assert!(j["views"].as_u64().unwrap() >= 30, "{j}");
    let doc: toml::Value = toml::from_str(&std::fs::read_to_string(&config).unwrap()).unwrap();
    let written = doc["serial"]["camera_to_imu_delay_ms"].as_float().unwrap();
    assert!((written - delay).abs() < 1e-3);
}

#[test]
fn the_intrinsics_are_solved_from_a_recorded_board_moved_before_the_camera() {
    let cam = SynthCamera::TEST;
    let pattern = Pattern {
        kind: BoardKind::Chessboard,
        cols: 9,
        rows: 6,
        square_m: 0.03,
    };
    // Each pose held for two frames; every second frame is taken.
    let mut frames = Vec::new();
    for (i, (r, t)) in synth::standard_poses(&pattern).iter().enumerate() {
        for k in 0..2u64 {
            let seq = 2 * i as u64 + k;
            let mut h = header(seq, T0_NS + seq * 10_000_000, &cam, PixelFormat::Mono8);
            h.flags = 0;
            frames.push((h, synth::render(&cam, &pattern, r, *t, seq + 1).data));
        }
    }
    let n = frames.len() as u64 / 2;
    let dir = tempfile::tempdir().unwrap();
    let recording = dir.path().join("camera.mcap");
    write_recording(&recording, &camera_config(&cam, &MOUNT), frames, Vec::new());
    let out = hawkeye()
        .args(["calibrate", "camera", "--recording"])
        .arg(&recording)
        .args([
            "--video-step",
            "2",
            "--cols",
            "9",
            "--rows",
            "6",
            "--square-m",
            "0.03",
        ])
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["views"], n, "{j}");
    let fx = j["fx"].as_f64().unwrap();
    assert!((fx / cam.fx - 1.0).abs() < 0.005, "{j}");
    assert!((j["cx"].as_f64().unwrap() - cam.cx).abs() < 2.0, "{j}");
}
