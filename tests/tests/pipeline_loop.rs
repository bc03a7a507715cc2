//! The closed loop on the simulated arena: the aim ends up on the plate.

use hawkeye_e2e::Harness;
use std::time::Duration;

fn run_json(h: &mut Harness, extra: &str, seconds: &str) -> serde_json::Value {
    let cfg = h.config(extra);
    let i = h.spawn_run(&cfg, &["--duration", seconds, "--json"]);
    let out = h.wait_output(i, Duration::from_secs(60));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "hawkeye run failed: {stderr}");
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        text.lines().count(),
        1,
        "exactly one JSON object on stdout: {text}"
    );
    serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("{e}: {text}"))
}

fn on_plate_ratio(v: &serde_json::Value) -> f64 {
    let scored = v["aim"]["scored"].as_f64().unwrap();
    assert!(scored > 50.0, "too few scored commands: {v}");
    v["aim"]["on_plate"].as_f64().unwrap() / scored
}

/// Static target 3 m away: after the gimbal swings over from its 4° offset, every command puts
/// the projectile on the plate, and the summary has the contract's fields.
#[test]
fn static_target_is_hit_and_the_summary_has_every_field() {
    let mut h = Harness::new("static");
    let v = run_json(&mut h, "", "4");
    for key in [
        "instance",
        "duration_s",
        "fps_target",
        "frames_published",
        "frames_detected",
        "aim_commands",
        "sensor_seq_gaps",
        "e2e_us",
        "hops_us",
        "stages",
        "shm_bytes",
    ] {
        assert!(v.get(key).is_some(), "missing {key} in {v}");
    }
    for hop in [
        "capture_to_detector",
        "detector",
        "detector_to_predictor",
        "predictor",
    ] {
        assert!(
            v["hops_us"][hop]["p50"].as_f64().unwrap() > 0.0,
            "{hop}: {v}"
        );
    }
    // The sensor's own hop starts when the frame is whole in memory, after its capture: never
    // longer than capture→publish (50 µs for the stamps taken on either side of the send).
    let us = |hop: &str, q: &str| v["hops_us"][hop][q].as_f64().unwrap();
    assert!(us("sensor", "p50") > 0.0, "{v}");
    assert!(
        us("sensor", "p50") <= us("capture_to_publish", "p50") + 50.0,
        "{v}"
    );
    let fps = v["fps_published"].as_f64().unwrap();
    assert!(fps > 0.8 * v["fps_target"].as_f64().unwrap(), "{v}");
    assert_eq!(v["instance"], h.instance.as_str());
    assert!(v["frames_published"].as_u64().unwrap() > 200, "{v}");
    assert!(v["frames_detected"].as_u64().unwrap() > 150, "{v}");
    let ratio = on_plate_ratio(&v);
    assert!(ratio > 0.9, "on-plate ratio {ratio}: {v}");
    assert!(v["aim"]["miss_mm"]["p50"].as_f64().unwrap() < 30.0, "{v}");
    // The simulated shooter fires (10 Hz cap) when the predictor says so, through the real
    // barrel direction with speed spread and dispersion: nearly every shot hits.
    let shots = v["shots"].as_u64().unwrap();
    assert!((15..=45).contains(&shots), "shots {shots}: {v}");
    assert!(
        v["hits"].as_u64().unwrap() as f64 >= 0.8 * shots as f64,
        "{v}"
    );
    // Frame memory is sized to a few frames, not iceoryx2's 147 MiB default.
    let shm = v["shm_bytes"].as_u64().unwrap();
    assert!(shm > 4_665_600 && shm < 40_000_000, "shm {shm}");
    assert!(
        h.shm_files().is_empty(),
        "left in /dev/shm: {:?}",
        h.shm_files()
    );
}

/// A robot strafing at 1 m/s: the predictor leads it by latency plus flight time.
#[test]
fn strafing_target_is_led_onto_the_plate() {
    let mut h = Harness::new("strafe");
    let v = run_json(&mut h, "[sim]\nscenario = \"translate\"\n", "4");
    let ratio = on_plate_ratio(&v);
    assert!(ratio > 0.8, "on-plate ratio {ratio}: {v}");
}

/// A Bayer RG8 camera: the sensor publishes one byte per pixel (smaller frames), the detector
/// debayers, and the loop still puts the aim on the plate.
#[test]
fn bayer_camera_closes_the_loop_with_third_size_frames() {
    let mut h = Harness::new("bayer");
    let v = run_json(&mut h, "[camera]\npixel_format = \"bayer_rg8\"\n", "4");
    assert!(v["frames_detected"].as_u64().unwrap() > 150, "{v}");
    let ratio = on_plate_ratio(&v);
    assert!(ratio > 0.9, "on-plate ratio {ratio}: {v}");
    assert!(v["aim"]["miss_mm"]["p50"].as_f64().unwrap() < 30.0, "{v}");
    let shm = v["shm_bytes"].as_u64().unwrap();
    assert!(shm > 1_555_200 && shm < 4_665_600 * 4, "shm {shm}");
}
