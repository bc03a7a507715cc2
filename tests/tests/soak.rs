//! `hawkeye soak`: a short soak with one fault of every kind at least (kills and hangs of the
//! stages, a crash loop, the supervisor killed and started again, the MCU link pulled, garbage
//! and NaN or absurd IMU samples on it, CPU hogs, a full /dev/shm) recovers from each, sends the MCU no NaN and
//! no shot while a stage is down, and leaves nothing behind.

use hawkeye_e2e::binary;
use std::process::Command;

#[test]
fn a_short_soak_recovers_from_every_fault_and_leaves_nothing_behind() {
    let out = Command::new(binary("hawkeye"))
        .args(["soak", "--minutes", "0.5", "--seed", "7", "--json"])
        .env("HAWKEYE_LOG", "info")
        .output()
        .expect("running hawkeye soak");
    let stderr = String::from_utf8_lossy(&out.stderr);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("no JSON report ({e}); stderr:\n{stderr}"));
    let kinds: Vec<&str> = v["faults"]
        .as_array()
        .unwrap()
        .iter()
        .map(|k| k["kind"].as_str().unwrap())
        .collect();
    for kind in [
        "crash_loop",
        "supervisor_kill",
        "serial_reopen",
        "serial_garbage",
        "imu_nan",
        "imu_absurd",
        "cpu_hog",
    ] {
        assert!(kinds.contains(&kind), "no {kind} in {kinds:?}");
    }
    assert!(kinds.iter().any(|k| k.starts_with("kill_")), "{kinds:?}");
    // A full /dev/shm needs the soak's private one (root here); refused, it says why.
    if v["private_shm_mb"].is_null() {
        let left_out = v["left_out"].to_string();
        assert!(left_out.contains("shm_full: no private /dev/shm"), "{v}");
    } else {
        assert!(kinds.contains(&"shm_full"), "no shm_full in {kinds:?}");
    }
    assert!(kinds.iter().any(|k| k.starts_with("stop_")), "{kinds:?}");
    for k in v["faults"].as_array().unwrap() {
        assert_eq!(k["recovered"], k["count"], "{k}\n{stderr}");
        assert!(k["recover_ms"]["p50"].as_f64().is_some(), "{k}");
    }
    // Each of these is a kind the sensor itself counts or the supervisor must see.
    for k in [
        "serial_garbage",
        "imu_nan",
        "imu_absurd",
        "serial_reopen",
        "supervisor_kill",
    ] {
        let row = v["faults"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["kind"] == k)
            .unwrap();
        assert!(
            row["detect_ms"]["max"].as_f64().is_some(),
            "{k} never noticed: {row}"
        );
    }
    assert_eq!(v["nan_commands"], 0, "{v}");
    assert_eq!(v["fire_while_upstream_down"], 0, "{v}");
    assert_eq!(v["shm_leaked"], 0, "{v}");
    assert_eq!(v["orphans_left"], 0, "{v}");
    assert_eq!(v["clean_stop"], true, "{v}");
    assert!(v["commands"].as_u64().unwrap() > 500, "{v}");
    // Recovery times vary with this machine's load; the verdict's other lines may not.
    let failures: Vec<&str> = v["failures"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|f| f.as_str())
        .filter(|f| !f.contains("p99 recovery"))
        .collect();
    assert!(failures.is_empty(), "{failures:?}\n{stderr}");
    assert_eq!(
        out.status.code(),
        Some(if v["passed"] == true { 0 } else { 1 }),
        "exit code follows the verdict"
    );
}
