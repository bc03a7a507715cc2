//! The power rune in closed loop: the MCU reports the rune mode, the detector finds the logo
//! and the lit target, the predictor fits the rotation and the simulated shooter's real
//! projectiles light the targets one after the other.

use hawkeye_e2e::Harness;
use std::time::Duration;

fn run_json(h: &mut Harness, extra: &str, seconds: &str) -> serde_json::Value {
    let cfg = h.config(extra);
    let i = h.spawn_run(&cfg, &["--duration", seconds, "--json"]);
    let out = h.wait_output(i, Duration::from_secs(90));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "hawkeye run failed: {stderr}");
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("{e}: {text}"))
}

fn check(v: &serde_json::Value, min_hits: u64) {
    let shots = v["shots"].as_u64().unwrap();
    let hits = v["hits"].as_u64().unwrap();
    assert!(hits >= min_hits, "{hits} hits of {shots} shots: {v}");
    assert!(hits as f64 >= 0.8 * shots as f64, "{hits} of {shots}: {v}");
    // One shot per lit target: never a second one into the target just hit.
    assert_eq!(v["rune_resets"].as_u64(), Some(0), "{v}");
}

/// Small rune (constant π/3 rad/s): within 8 s at least one full activation (five good hits).
#[test]
fn the_small_rune_is_activated() {
    let mut h = Harness::new("srune");
    let v = run_json(&mut h, "[sim]\nrune = \"small\"\nseed = 7\n", "8");
    check(&v, 5);
    assert!(v["rune_activations"].as_u64().unwrap() >= 1, "{v}");
    assert!(
        h.shm_files().is_empty(),
        "left in /dev/shm: {:?}",
        h.shm_files()
    );
}

/// Big rune (a·sin(ωt + φ) + 2.090 − a): the fit needs ~2 s of angles, then the lit targets are
/// hit on the prediction.
#[test]
fn the_big_rune_is_hit_after_the_fit() {
    let mut h = Harness::new("brune");
    let v = run_json(&mut h, "[sim]\nrune = \"big\"\nseed = 11\n", "9");
    check(&v, 4);
}
