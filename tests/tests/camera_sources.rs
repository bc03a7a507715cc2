//! Camera sources other than the simulated arena: a video file played through the real
//! pipeline, and the configuration errors of a missing file or camera device.

use hawkeye_e2e::{all_running, stage, Harness};
use hawkeye_shared::messages::ArmorColor;
use hawkeye_shared::{services, Config};
use hawkeye_sim::Arena;
use opencv::core::{Mat, Size, CV_8UC3};
use opencv::prelude::*;
use opencv::videoio::VideoWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Writes `n` frames of the default arena (a red plate numbered 3, 3 m ahead, the gimbal at its
/// start attitude) as MJPG in an .avi at `fps`; returns the path.
fn arena_video(dir: &Path, n: u32, fps: f64) -> PathBuf {
    let cfg = Config::default();
    assert_eq!(cfg.sim.label, 3);
    assert_eq!(cfg.sim.enemy_color, ArmorColor::Red);
    let (w, h) = (cfg.camera.width as i32, cfg.camera.height as i32);
    let mut arena = Arena::new(&cfg);
    let path = dir.join("arena.avi");
    let fourcc = VideoWriter::fourcc('M', 'J', 'P', 'G').unwrap();
    let mut writer =
        VideoWriter::new(path.to_str().unwrap(), fourcc, fps, Size::new(w, h), true).unwrap();
    assert!(
        writer.is_opened().unwrap(),
        "VideoWriter MJPG/.avi did not open"
    );
    let mut frame = Mat::new_rows_cols_with_default(h, w, CV_8UC3, 0.0.into()).unwrap();
    for k in 0..n {
        let stride = w as usize * 3;
        arena.render(f64::from(k) / fps, frame.data_bytes_mut().unwrap(), stride);
        writer.write(&frame).unwrap();
    }
    writer.release().unwrap();
    path
}

fn run_json(out: &std::process::Output) -> serde_json::Value {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "hawkeye run failed: {stderr}");
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stdout)))
}

/// A looped video of arena frames replaces the arena as camera: the detector finds plate 3 in
/// (nearly) every frame it processes, the frames carry the video's geometry and their sequence
/// goes on across the loops.
#[test]
fn a_video_of_the_arena_played_through_the_pipeline_is_detected_as_plate_3() {
    let mut h = Harness::new("video");
    let video = arena_video(h.dir.path(), 30, 30.0);
    let cfg = h.config(&format!(
        "[camera]\nsource = \"video\"\nvideo_path = \"{}\"\nvideo_loop = true\n\
         [serial]\ndevice = \"sim\"\n",
        video.display()
    ));
    let run = h.spawn_run(&cfg, &["--duration", "5", "--json"]);
    h.wait_status(&cfg, Duration::from_secs(20), all_running)
        .expect("pipeline came up");
    // Listen to what the detector and the sensor publish, for 2.5 s.
    let node = services::create_node(&h.instance, "camera-test-probe").unwrap();
    let lists = services::armors_service(&node)
        .unwrap()
        .subscriber_builder()
        .buffer_size(64)
        .create()
        .unwrap();
    let meta = services::meta_service(&node)
        .unwrap()
        .subscriber_builder()
        .buffer_size(256)
        .create()
        .unwrap();
    let (mut processed, mut with_plate_3) = (0u32, 0u32);
    let mut seqs = Vec::new();
    let start = Instant::now();
    while start.elapsed() < Duration::from_millis(2500) {
        while let Ok(Some(s)) = lists.receive() {
            processed += 1;
            if s.payload().armors().iter().any(|a| a.label == 3) {
                with_plate_3 += 1;
            }
        }
        while let Ok(Some(s)) = meta.receive() {
            let hd = s.payload();
            assert_eq!((hd.width, hd.height, hd.stride), (1440, 1080, 4320));
            seqs.push(hd.seq);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    drop((lists, meta, node));
    let out = h.wait_output(run, Duration::from_secs(30));
    let v = run_json(&out);
    // 30 fps for 2.5 s: ~75 frames, so the 30-frame video looped at least once.
    assert!(seqs.len() >= 45, "{} frames seen", seqs.len());
    assert!(
        seqs.windows(2).all(|w| w[1] > w[0]),
        "sequence not increasing"
    );
    assert!(
        *seqs.last().unwrap() >= 45,
        "the sequence goes on across loops"
    );
    assert!(processed >= 40, "the detector processed {processed} frames");
    let ratio = f64::from(with_plate_3) / f64::from(processed);
    assert!(
        ratio >= 0.9,
        "plate 3 in {with_plate_3} of {processed} frames"
    );
    assert!(v["frames_published"].as_u64().unwrap() >= 90, "{v}");
    assert_eq!(stage(&v, "sensor")["restarts"], 0, "{v}");
    eprintln!(
        "video: plate 3 in {with_plate_3}/{processed} processed frames; {}",
        v["frames_published"]
    );
}

/// A video played once, as fast as the sensor takes frames: every one of its frames is
/// published exactly once, the sensor says once that it has ended and keeps serving the MCU.
#[test]
fn a_video_played_once_ends_and_the_sensor_keeps_serving_the_mcu() {
    let mut h = Harness::new("vidend");
    let video = arena_video(h.dir.path(), 20, 30.0);
    let cfg = h.config(&format!(
        "[camera]\nsource = \"video\"\nvideo_path = \"{}\"\nvideo_realtime = false\n",
        video.display()
    ));
    let run = h.spawn_run(&cfg, &["--duration", "4", "--json"]);
    let s = h
        .wait_status(&cfg, Duration::from_secs(20), |s| {
            all_running(s) && s["frames_published"] == 20
        })
        .expect("all 20 frames published");
    let rx = |s: &serde_json::Value| stage(s, "sensor")["serial"]["frames_rx"].as_u64().unwrap();
    let before = rx(&s);
    std::thread::sleep(Duration::from_millis(500));
    let s = h
        .wait_status(&cfg, Duration::from_secs(5), |_| true)
        .unwrap();
    assert!(
        rx(&s) > before + 100,
        "MCU link stalled: {before} -> {}",
        rx(&s)
    );
    assert_eq!(s["frames_published"], 20, "{s}");
    assert_eq!(stage(&s, "sensor")["state"], "running", "{s}");
    let out = h.wait_output(run, Duration::from_secs(30));
    let v = run_json(&out);
    assert_eq!(v["frames_published"], 20, "{v}");
    assert_eq!(v["sensor_seq_gaps"], 0, "{v}");
    assert_eq!(stage(&v, "sensor")["restarts"], 0, "{v}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        stderr.matches("has ended; no more frames").count(),
        1,
        "{stderr}"
    );
}

/// Exit code, duration and stderr of a `hawkeye run` that should refuse its camera.
fn refused_run(h: &mut Harness, camera: &str) -> (Option<i32>, Duration, String) {
    let cfg = h.config(camera);
    let started = Instant::now();
    let run = h.spawn_run(&cfg, &["--duration", "30"]);
    let out = h.wait_output(run, Duration::from_secs(20));
    (
        out.status.code(),
        started.elapsed(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A video file that does not exist is a configuration error: the sensor exits 2 naming the
/// file and what to do, and the supervisor stops with exit 2 instead of restarting it.
#[test]
fn a_missing_video_file_stops_the_pipeline_with_exit_2_naming_the_file() {
    let mut h = Harness::new("novideo");
    let (code, took, stderr) = refused_run(
        &mut h,
        "[camera]\nsource = \"video\"\nvideo_path = \"/nonexistent/hawkeye-match.avi\"\n",
    );
    assert_eq!(code, Some(2), "{stderr}");
    assert!(took < Duration::from_secs(20));
    assert!(
        stderr.contains("/nonexistent/hawkeye-match.avi"),
        "{stderr}"
    );
    assert!(
        stderr.contains("set camera.video_path to an existing file"),
        "{stderr}"
    );
    // Once: no restart loop.
    assert_eq!(stderr.matches("hawkeye-sensor: ").count(), 1, "{stderr}");
    assert!(!stderr.contains("restarting"), "{stderr}");
}

/// A V4L2 camera that is not plugged in: exit 2, the device named, no restart loop.
#[test]
fn a_missing_camera_device_stops_the_pipeline_with_exit_2_naming_the_device() {
    let mut h = Harness::new("nocam");
    let (code, _, stderr) = refused_run(
        &mut h,
        "[camera]\nsource = \"v4l2\"\ndevice = \"/dev/video-hawkeye-missing\"\n",
    );
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("/dev/video-hawkeye-missing"), "{stderr}");
    assert!(stderr.contains("ls /dev/video*"), "{stderr}");
    assert_eq!(stderr.matches("hawkeye-sensor: ").count(), 1, "{stderr}");
}
