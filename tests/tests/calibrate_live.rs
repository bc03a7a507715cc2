//! `hawkeye calibrate … --live --sweep` against the real pipeline on the simulated arena: a
//! circle grid stands 1.6 m ahead (`[[sim.boards]]`), the arena renders through a true camera,
//! mount and exposure offset that differ from what the config believes, and each verb drives
//! the gimbal over `calibrate/aim`, takes its views from shared memory and writes what it
//! measured into the config, in the order a team calibrates: camera, mount, check, timing.
//! The instance is private and leaves nothing in /dev/shm.

use hawkeye_e2e::{all_running, json_of, Harness};
use std::path::Path;
use std::process::Output;
use std::time::Duration;

/// The TOML both arenas share: a 30 fps Bayer RG8 camera, the gimbal level, the robot 2.5 m
/// off to the side (`$sim` adds to `[sim]`), a true focal length of 1812 px (`$truth` adds to
/// `[sim.truth]`) and a 6 × 9 circle grid 1.6 m ahead (`$board` adds to it); `$before` comes
/// between `[camera]` and `[sim]`.
macro_rules! arena_toml {
    ($before:literal, $sim:literal, $truth:literal, $board:literal) => {
        concat!(
            r#"
[camera]
pixel_format = "bayer_rg8"
fps = 30.0
"#,
            $before,
            r#"
[sim]
initial_yaw_deg = 0.0
initial_pitch_deg = 0.0
lateral_m = 2.5
"#,
            $sim,
            r#"
[sim.truth]
fx = 1812.0
fy = 1812.0
"#,
            $truth,
            r#"
[[sim.boards]]
layout = "acircles"
cols = 6
rows = 9
spacing_mm = 22.0
centre_m = [1.6, 0.0, 0.0]
"#,
            $board,
        )
    };
}

/// The arena with the board, the robot off to the side; the truth differs from the belief by
/// 12 px of focal length, (6, −4) px of principal point, about 0.5° about each axis and 1 cm of
/// mount, and 4 ms of exposure offset.
const ARENA: &str = arena_toml!(
    r#"
[extrinsics]
rotation_rpy_deg = [0.0, 0.0, 0.0]
translation_m = [0.1, 0.0, 0.05]
"#,
    "exposure_offset_ms = 4.0\n",
    r#"cx = 726.0
cy = 536.0
rotation_rpy_deg = [0.6, -0.5, 0.8]
translation_m = [0.09, -0.01, 0.045]
"#,
    ""
);

/// The board as the verbs are told it.
const BOARD: [&str; 8] = [
    "--board",
    "acircles",
    "--cols",
    "6",
    "--rows",
    "9",
    "--square-m",
    "0.022",
];

fn verb(h: &Harness, cfg: &Path, args: &[&str]) -> Output {
    let mut all = vec!["calibrate"];
    all.extend_from_slice(args);
    all.extend_from_slice(&["--live", "--sweep", "--json"]);
    all.extend_from_slice(&BOARD);
    h.hawkeye(cfg, &all)
        .output()
        .expect("running hawkeye calibrate")
}

/// `hawkeye run` on `arena`, once every stage runs: the harness, its config and the run.
fn start(tag: &str, arena: &str) -> (Harness, std::path::PathBuf, usize) {
    let mut h = Harness::new(tag);
    let cfg = h.config(arena);
    let run = h.spawn_run(&cfg, &[]);
    h.wait_status(&cfg, Duration::from_secs(30), all_running)
        .expect("the pipeline runs");
    (h, cfg, run)
}

/// Stops the run; its log. Nothing is left in /dev/shm.
fn stop(mut h: Harness, cfg: &Path, run: usize) -> String {
    h.hawkeye(cfg, &["stop"]).output().unwrap();
    let out = h.wait_output(run, Duration::from_secs(20));
    assert!(h.shm_files().is_empty(), "left {:?}", h.shm_files());
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

#[test]
fn the_live_verbs_drive_the_gimbal_and_calibrate_the_running_arena_end_to_end() {
    let (h, cfg, run) = start("callive", ARENA);

    // Nothing is swept before the board is found: a wrong pattern is named.
    let mut wrong = vec![
        "calibrate",
        "hand-eye",
        "--live",
        "--sweep",
        "--board",
        "circles",
    ];
    wrong.extend_from_slice(&["--cols", "4", "--rows", "11"]);
    let out = h.hawkeye(&cfg, &wrong).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("in view"), "{err}");

    // Intrinsics from a 28-station sweep over the board's room.
    let cam = json_of(&verb(&h, &cfg, &["camera"]), "camera");
    assert!((f(&cam["fx"]) / 1812.0 - 1.0).abs() < 0.005, "{cam}");
    assert!((f(&cam["cx"]) - 726.0).abs() < 5.0, "{cam}");
    assert!((f(&cam["cy"]) - 536.0).abs() < 5.0, "{cam}");
    assert!(f(&cam["coverage"]) > 0.6, "{cam}");

    // The mount: the stations' still views and the attitudes the sensor stamped on them.
    let he = json_of(&verb(&h, &cfg, &["hand-eye"]), "hand-eye");
    assert!(he["live"]["stations"].as_u64().unwrap() >= 10, "{he}");
    let written = hawkeye_shared::Config::load(Some(&cfg)).unwrap();
    let ext = &written.extrinsics;
    // The IMU's 0.1° pitch bias folds into the mount's pitch, and the principal point's error
    // (2 px is 0.06°) into its yaw and pitch: far inside the belief's 0.5–0.8°.
    for (got, want) in ext.rotation_rpy_deg.iter().zip([0.6, -0.4, 0.8]) {
        assert!((got - want).abs() < 0.25, "{:?}", ext.rotation_rpy_deg);
    }
    for (got, want) in ext.translation_m.iter().zip([0.09, -0.01, 0.045]) {
        assert!((got - want).abs() < 0.008, "{:?}", ext.translation_m);
    }

    // The design document's check passes with what was written.
    let v = json_of(&verb(&h, &cfg, &["validate"]), "validate");
    assert_eq!(v["pass"], true, "{v}");

    // The exposure offset from a two-axis swing.
    let t = json_of(&verb(&h, &cfg, &["timing"]), "timing");
    // (4.10 ms on a quiet machine; 3.2 ms once with another build starving the arena to 22 fps.)
    assert!((f(&t["delay_ms"]) - 4.0).abs() < 1.2, "{t}");
    let written = hawkeye_shared::Config::load(Some(&cfg)).unwrap();
    assert!((written.serial.camera_to_imu_delay_ms - f(&t["delay_ms"])).abs() < 1e-3);

    let log = stop(h, &cfg, run);
    // Each sweep took the gimbal and gave it back to the predictor.
    assert!(
        log.matches("calibrate/aim stopped: the predictor aims again")
            .count()
            >= 4,
        "{log}"
    );
}

/// A board held by hand in front of the camera: turned ±25° and carried ±0.25 m about 1.6 m
/// ahead; the true camera differs from the belief.
const HAND_HELD: &str = arena_toml!(
    "",
    "",
    "",
    r#"swing_deg = 25.0
swing_period_s = 8.0
travel_m = 0.25
"#
);

#[test]
fn the_live_camera_verb_takes_a_new_view_whenever_the_hand_held_board_moves() {
    let (h, cfg, run) = start("calhand", HAND_HELD);
    let mut args = vec!["calibrate", "camera", "--live", "--views", "15", "--json"];
    args.extend_from_slice(&BOARD);
    let out = h.hawkeye(&cfg, &args).output().unwrap();
    let cam = json_of(&out, "camera --live");
    assert_eq!(cam["views"], 15, "{cam}");
    assert!((f(&cam["fx"]) / 1812.0 - 1.0).abs() < 0.005, "{cam}");
    // Progress as the views come: the count, the coverage and where the board has not been.
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(log.contains("view 15/15 taken"), "{log}");
    assert!(
        log.contains("coverage") && log.contains("never reached"),
        "{log}"
    );
    let written = hawkeye_shared::Config::load(Some(&cfg)).unwrap();
    assert!((written.camera.fx - f(&cam["fx"])).abs() < 1e-2);
    stop(h, &cfg, run);
}

#[test]
fn live_on_an_instance_with_no_pipeline_says_so() {
    let h = Harness::new("calnone");
    let out = std::process::Command::new(hawkeye_e2e::binary("hawkeye"))
        .args(["calibrate", "hand-eye", "--live", "--instance", &h.instance])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("no running pipeline"),
        "{err}"
    );
}
