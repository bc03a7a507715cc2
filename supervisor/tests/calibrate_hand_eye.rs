//! `hawkeye calibrate hand-eye` and `hawkeye calibrate validate` as a user runs them: PNG views
//! of a board fixed 1.6 m ahead, rendered from a known camera on a gimbal with a known mount, a
//! CSV of the gimbal attitudes; the mount written into `--config` in place, then validated; a
//! sweep in yaw only is refused naming the missing motion.

use hawkeye_calibrate::board::{BoardKind, Pattern};
use hawkeye_calibrate::synth::{self, SynthCamera};
use hawkeye_shared::config::ExtrinsicsConfig;
use hawkeye_shared::frames::{attitude_from_yaw_pitch, camera_to_gimbal};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion};
use std::path::Path;
use std::process::Command;

fn hawkeye() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hawkeye"))
}

const PATTERN: Pattern = Pattern {
    kind: BoardKind::Chessboard,
    cols: 11,
    rows: 8,
    square_m: 0.04,
};

fn true_mount() -> ExtrinsicsConfig {
    ExtrinsicsConfig {
        rotation_rpy_deg: [0.6, -0.4, 0.9],
        translation_m: [0.09, -0.01, 0.045],
    }
}

/// Renders the fixed board seen from each (yaw, pitch) in degrees into `dir` with
/// `attitudes.csv`.
fn render_views(dir: &Path, stations: &[(f64, f64)]) {
    std::fs::create_dir_all(dir).unwrap();
    let x = camera_to_gimbal(&true_mount());
    // Board origin (first inner corner) up and to the left of a centre 1.6 m ahead, facing
    // the robot: board x = base −y, y = base −z, z = base +x.
    let r = Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, 1.0, //
        -1.0, 0.0, 0.0, //
        0.0, -1.0, 0.0,
    ));
    let board_to_base = Isometry3::from_parts(
        Translation3::new(1.6, 0.2, 0.17),
        UnitQuaternion::from_rotation_matrix(&r),
    );
    let mut csv = String::from("name,qw,qx,qy,qz,rate_rad_s\n");
    for (i, &(yaw, pitch)) in stations.iter().enumerate() {
        let att = attitude_from_yaw_pitch(yaw.to_radians(), pitch.to_radians());
        let g2b = Isometry3::from_parts(Translation3::identity(), att);
        let b2c = (g2b * x).inverse() * board_to_base;
        let m = b2c.rotation.to_rotation_matrix();
        let rows = [0, 1, 2].map(|a| [0, 1, 2].map(|b| m[(a, b)]));
        let t = b2c.translation.vector;
        let img = synth::render(
            &SynthCamera::TEST,
            &PATTERN,
            &rows,
            [t.x, t.y, t.z],
            i as u64 + 1,
        );
        let name = format!("v{i:02}.png");
        synth::save_png(&img, &dir.join(&name)).unwrap();
        let q = att.coords;
        csv += &format!("{name},{},{},{},{},0.0\n", q.w, q.x, q.y, q.z);
    }
    std::fs::write(dir.join("attitudes.csv"), csv).unwrap();
}

fn config_text(ext: &ExtrinsicsConfig) -> String {
    let c = SynthCamera::TEST;
    format!(
        "# hero\n[camera]\nwidth = 1024\nheight = 768\nfx = {}\nfy = {}\ncx = {}\ncy = {}\ndistortion = {:?}\n\n[extrinsics]\n# measured with a ruler\nrotation_rpy_deg = {:?}\ntranslation_m = {:?}\n",
        c.fx, c.fy, c.cx, c.cy, c.dist, ext.rotation_rpy_deg, ext.translation_m
    )
}

fn run(verb: &str, views: &Path, config: &Path, json: bool) -> std::process::Output {
    let mut cmd = hawkeye();
    cmd.args(["calibrate", verb, "--images"])
        .arg(views)
        .arg("--attitudes")
        .arg(views.join("attitudes.csv"))
        .arg("--config")
        .arg(config);
    if json {
        cmd.arg("--json");
    }
    cmd.output().unwrap()
}

#[test]
fn the_mount_is_solved_into_the_config_and_then_passes_validation() {
    let dir = tempfile::tempdir().unwrap();
    let views = dir.path().join("views");
    let mut stations = Vec::new();
    for yaw in [-16.0, -8.0, 0.0, 8.0, 16.0] {
        for pitch in [-10.0, 0.0, 10.0] {
            stations.push((yaw, pitch));
        }
    }
    render_views(&views, &stations);
    let config = dir.path().join("robot.toml");
    let wrong = ExtrinsicsConfig::default();
    std::fs::write(&config, config_text(&wrong)).unwrap();

    // The config's mount (1° and 12 mm off) fails the check: exit 1.
    let out = run("validate", &views, &config, true);
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["pass"], false, "{v}");

    let out = run("hand-eye", &views, &config, true);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["kept"], 15, "{j}");
    assert_eq!(j["methods"].as_array().unwrap().len(), 5, "{j}");
    assert!(j["written"].is_string(), "{j}");
    let text = std::fs::read_to_string(&config).unwrap();
    assert!(text.contains("# measured with a ruler"), "{text}");
    let doc: toml::Value = toml::from_str(&text).unwrap();
    let got = |k: &str| -> Vec<f64> {
        doc["extrinsics"][k]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_float().unwrap())
            .collect()
    };
    let truth = true_mount();
    let solved = camera_to_gimbal(&ExtrinsicsConfig {
        rotation_rpy_deg: got("rotation_rpy_deg").try_into().unwrap(),
        translation_m: got("translation_m").try_into().unwrap(),
    });
    let x = camera_to_gimbal(&truth);
    let rot = solved.rotation.angle_to(&x.rotation).to_degrees();
    let trans = (solved.translation.vector - x.translation.vector).norm() * 1e3;
    assert!(
        rot < 0.2 && trans < 5.0,
        "solved {rot}° / {trans} mm off: {text}"
    );

    let out = run("validate", &views, &config, true);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["pass"], true, "{v}");
    assert!(
        (v["board_distance_m"].as_f64().unwrap() - 1.63).abs() < 0.02,
        "{v}"
    );
}

#[test]
fn a_sweep_in_yaw_only_is_refused_asking_for_pitch_and_the_config_is_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let views = dir.path().join("views");
    let stations: Vec<(f64, f64)> = (0..7).map(|i| (-9.0 + 3.0 * f64::from(i), 0.0)).collect();
    render_views(&views, &stations);
    let config = dir.path().join("robot.toml");
    let text = config_text(&ExtrinsicsConfig::default());
    std::fs::write(&config, &text).unwrap();
    let out = run("hand-eye", &views, &config, false);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("all motions turn about one axis (yaw"),
        "{stderr}"
    );
    assert!(
        stderr.contains("pitch the gimbal up and down too"),
        "{stderr}"
    );
    assert_eq!(std::fs::read_to_string(&config).unwrap(), text);
}
