//! `hawkeye calibrate camera` as a user runs it: a folder of PNG views rendered from a known
//! camera, `--json`, `--config` updated in place, `--plot`; bad input exits 1 naming the fault.

use hawkeye_calibrate::board::{BoardKind, Pattern};
use hawkeye_calibrate::synth::{self, SynthCamera};
use std::process::Command;

fn hawkeye() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hawkeye"))
}

#[test]
fn a_folder_of_views_calibrates_the_camera_into_the_config_file_and_a_plot() {
    let cam = SynthCamera::TEST;
    let pattern = Pattern {
        kind: BoardKind::Chessboard,
        cols: 9,
        rows: 6,
        square_m: 0.03,
    };
    let dir = tempfile::tempdir().unwrap();
    let views = dir.path().join("views");
    std::fs::create_dir(&views).unwrap();
    for (i, (r, t)) in synth::standard_poses(&pattern).iter().enumerate() {
        let img = synth::render(&cam, &pattern, r, *t, i as u64 + 1);
        synth::save_png(&img, &views.join(format!("v{i:02}.png"))).unwrap();
    }
    let config = dir.path().join("robot.toml");
    let text = "# hero robot\ninstance = \"hero\"\n\n[camera]\nwidth = 1024\nheight = 768\nfx = 1.0 # to calibrate\n";
    std::fs::write(&config, text).unwrap();
    let plot = dir.path().join("cal.png");
    let out = hawkeye()
        .args(["calibrate", "camera", "--images"])
        .arg(&views)
        .args(["--cols", "9", "--rows", "6", "--square-m", "0.03", "--json"])
        .arg("--config")
        .arg(&config)
        .arg("--plot")
        .arg(&plot)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "views",
        "views_used",
        "dropped",
        "rms_px",
        "mean_px",
        "fx",
        "fy",
        "cx",
        "cy",
        "dist",
        "coverage",
        "std_dev",
    ] {
        assert!(j.get(key).is_some(), "no {key} in {j}");
    }
    assert_eq!(j["views"], 15);
    assert_eq!(j["views_used"], 15);
    assert_eq!(j["dropped"].as_array().unwrap().len(), 0);
    assert_eq!(j["dist"].as_array().unwrap().len(), 5);
    let fx = j["fx"].as_f64().unwrap();
    assert!((fx / cam.fx - 1.0).abs() < 0.005, "fx {fx}");
    assert!((j["cx"].as_f64().unwrap() - cam.cx).abs() < 2.0);
    let sd_cx = j["std_dev"]["cx"].as_f64().unwrap();
    assert!(sd_cx > 0.0 && sd_cx < 3.0, "σ cx {sd_cx}");
    assert_eq!(j["std_dev"]["dist"].as_array().unwrap().len(), 5);
    let written = std::fs::read_to_string(&config).unwrap();
    assert!(
        written.starts_with("# hero robot\ninstance = \"hero\"\n"),
        "{written}"
    );
    assert!(written.contains("# to calibrate"), "{written}");
    let doc: toml::Value = toml::from_str(&written).unwrap();
    let wrote = doc["camera"]["fx"].as_float().unwrap();
    assert!((wrote - fx).abs() < 0.001, "{wrote} vs {fx}");
    assert_eq!(doc["camera"]["width"].as_integer(), Some(1024));
    assert!(std::fs::metadata(&plot).unwrap().len() > 1000);
    assert!(!stderr.contains("warning"), "{stderr}");
}

#[test]
fn bad_input_exits_1_naming_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let out = hawkeye()
        .args(["calibrate", "camera", "--images"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("holds no .png, .jpg"), "{stderr}");

    let blank = hawkeye_calibrate::board::GrayImage {
        width: 64,
        height: 48,
        data: vec![200; 64 * 48],
    };
    synth::save_png(&blank, &dir.path().join("blank.png")).unwrap();
    let out = hawkeye()
        .args([
            "calibrate",
            "camera",
            "--board",
            "circles",
            "--cols",
            "4",
            "--rows",
            "5",
        ])
        .arg("--images")
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("no symmetric circle grid of 4x5 circles")
            && stderr.contains("any of the 1 views"),
        "{stderr}"
    );

    // A config that does not load is refused before anything is searched or written.
    let config = dir.path().join("bad.toml");
    std::fs::write(&config, "[camera]\nfxx = 3\n").unwrap();
    let out = hawkeye()
        .args(["calibrate", "camera", "--images"])
        .arg(dir.path())
        .arg("--config")
        .arg(&config)
        .output()
        .unwrap();
    assert_ne!(out.status.code(), Some(0));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("fxx"), "{stderr}");
    assert_eq!(
        std::fs::read_to_string(&config).unwrap(),
        "[camera]\nfxx = 3\n"
    );
}
