//! The keypoint backend (`detector.backend = "keypoint"`) with the committed model
//! (`models/keypoint.onnx`) on arena renders: plates of both colours and sizes, 1.5–7 m, yaw
//! ±45°, found with their corners refined onto the light bars and their numbers read; the
//! network's own corners are close; a model of the wrong shape or a bad backend name is refused
//! with a message that says what to do.

mod common;

use common::{corners, plate, Scene};
use hawkeye_detector::keypoint::{KeypointModel, KEYPOINT_INPUT_H, KEYPOINT_INPUT_W};
use hawkeye_detector::{Detector, DetectorError};
use hawkeye_shared::config::Config;
use hawkeye_shared::messages::{label, plate_size, ArmorColor, ArmorList};

/// The keypoint backend reading the whole of every frame (the scenes here are unrelated to
/// each other, so the last frame's window means nothing).
fn keypoint_config(refine: bool) -> Config {
    let mut cfg = Config::default();
    cfg.detector.backend = hawkeye_shared::config::DetectorBackend::Keypoint;
    cfg.detector.keypoint_refine = refine;
    cfg.detector.keypoint_full_search_every = 1;
    cfg
}

/// Largest corner distance, pixels.
fn max_corner_err(a: &[[f32; 2]; 4], b: &[[f32; 2]; 4]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
        .fold(0.0, f32::max)
}

#[derive(Debug, Default)]
struct Score {
    plates: u32,
    found: u32,
    labelled: u32,
    /// Largest corner error of each found plate, pixels.
    errs: Vec<f32>,
    extra: u32,
}

/// Every case rendered and detected; a plate counts as found when a detection's corners are
/// all within `tol_px` of the truth.
fn score(refine: bool, tol_px: f32) -> Score {
    let mut scene = Scene::new();
    let cfg = keypoint_config(refine);
    let mut det = Detector::new(&cfg.detector, &cfg.camera).unwrap();
    det.set_gravity(Some([0.0, 1.0, 0.0]));
    let (w, h) = (cfg.camera.width, cfg.camera.height);
    let mut s = Score::default();
    let cases = [
        (3u8, plate_size::SMALL),
        (1, plate_size::LARGE),
        (label::SENTRY, plate_size::SMALL),
        (4, plate_size::LARGE),
    ];
    for (k, (lbl, size)) in cases.into_iter().enumerate() {
        for color in [ArmorColor::Red, ArmorColor::Blue] {
            for (i, z) in [1.5, 3.0, 5.0, 7.0].into_iter().enumerate() {
                for yaw in [-45.0, 0.0, 30.0] {
                    let x = 0.25 * (i as f64 - 1.5) * z / 4.0 + 0.05 * k as f64;
                    let p = plate(size, lbl, color, [x, 0.1, z], yaw);
                    let want = corners(&scene.cam, &p);
                    let frame = scene.render(&[p]);
                    let mut list = ArmorList::default();
                    det.detect(frame, w, h, w * 3, color, &mut list).unwrap();
                    s.plates += 1;
                    let best = list
                        .armors()
                        .iter()
                        .map(|a| (max_corner_err(&a.corners, &want), a))
                        .min_by(|a, b| a.0.total_cmp(&b.0));
                    match best {
                        Some((e, a)) if e < tol_px => {
                            s.found += 1;
                            s.errs.push(e);
                            s.labelled += u32::from(a.label == lbl && a.size == size);
                            s.extra += list.count.saturating_sub(1);
                        }
                        _ => s.extra += list.count,
                    }
                }
            }
        }
    }
    s
}

fn median(v: &[f32]) -> f32 {
    let mut v = v.to_vec();
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

#[test]
fn the_keypoint_backend_finds_plates_and_refines_their_corners_onto_the_light_bars() {
    let refined = score(true, 8.0);
    assert_eq!(refined.plates, 96);
    assert!(
        refined.found >= 94,
        "{} of {} plates found: {refined:?}",
        refined.found,
        refined.plates
    );
    assert!(refined.extra <= 1, "spurious detections: {refined:?}");
    assert!(
        refined.labelled + 2 >= refined.found,
        "{} of {} found plates read right",
        refined.labelled,
        refined.found
    );
    // Refined on the light bars, corners are as good as the classical backend's (the arena's
    // corner RMS is ~0.3 px); the network alone is a few pixels off (one to three pixels of
    // its 384-wide input, 3.75 frame pixels each; worst on the nearest plates).
    let network = score(false, 16.0);
    assert!(network.found >= 80, "network alone: {network:?}");
    let (m_ref, m_net) = (median(&refined.errs), median(&network.errs));
    assert!(m_ref < 1.0, "refined corner error median {m_ref} px");
    assert!(m_net < 8.0, "network corner error median {m_net} px");
    assert!(m_ref < 0.5 * m_net, "refining helps: {m_ref} vs {m_net} px");
}

#[test]
fn frames_read_through_the_search_window_find_what_whole_frames_find() {
    // A plate crossing the image at 3 m and 4.5 m, turning as a spinning robot's does, frame
    // after frame; then a second robot's plate comes into view far from the window.
    let mut scene = Scene::new();
    let whole_cfg = keypoint_config(true);
    let mut windowed_cfg = whole_cfg.clone();
    windowed_cfg.detector.keypoint_full_search_every = 10;
    let mut whole = Detector::new(&whole_cfg.detector, &whole_cfg.camera).unwrap();
    let mut windowed = Detector::new(&windowed_cfg.detector, &windowed_cfg.camera).unwrap();
    let (w, h) = (whole_cfg.camera.width, whole_cfg.camera.height);
    let (mut found_whole, mut found_windowed, mut frames, mut windows) = (0, 0, 0, 0);
    let detect = |det: &mut Detector, frame: &[u8], want: &[[f32; 2]; 4]| {
        let mut list = ArmorList::default();
        det.detect(frame, w, h, w * 3, ArmorColor::Red, &mut list)
            .unwrap();
        list.armors()
            .iter()
            .any(|a| max_corner_err(&a.corners, want) < 3.0 && a.label == 3)
    };
    for z in [3.0, 4.5] {
        for k in 0..30 {
            let t = f64::from(k) / 30.0;
            let p = plate(
                plate_size::SMALL,
                3,
                ArmorColor::Red,
                [-0.4 + 0.8 * t, 0.05, z],
                -40.0 + 80.0 * t,
            );
            let want = corners(&scene.cam, &p);
            let frame = scene.render(&[p]).to_vec();
            frames += 1;
            found_whole += u32::from(detect(&mut whole, &frame, &want));
            found_windowed += u32::from(detect(&mut windowed, &frame, &want));
            windows += u32::from(windowed.keypoint_window().is_some());
            assert_eq!(whole.keypoint_window(), None);
        }
    }
    // Every frame but the first of each pass and one in ten read a window.
    assert!(
        windows + 8 >= frames,
        "{windows} of {frames} frames read a window"
    );
    assert!(found_whole + 2 >= frames, "{found_whole} of {frames}");
    assert!(
        found_windowed + 1 >= found_whole,
        "windowed {found_windowed}, whole {found_whole} of {frames}"
    );
    // Tracking a plate on the left, a plate comes into view on the far right: found at the
    // latest by the next whole-frame search, within 10 frames.
    let left = plate(
        plate_size::SMALL,
        3,
        ArmorColor::Red,
        [-0.9, 0.05, 3.0],
        0.0,
    );
    let right = plate(plate_size::SMALL, 4, ArmorColor::Red, [1.0, 0.05, 3.0], 0.0);
    let want_right = corners(&scene.cam, &right);
    let only_left = scene.render(&[left]).to_vec();
    for _ in 0..3 {
        windowed
            .detect(
                &only_left,
                w,
                h,
                w * 3,
                ArmorColor::Red,
                &mut ArmorList::default(),
            )
            .unwrap();
    }
    let both = scene.render(&[left, right]).to_vec();
    let first = (1..=10).find(|_| {
        let mut list = ArmorList::default();
        windowed
            .detect(&both, w, h, w * 3, ArmorColor::Red, &mut list)
            .unwrap();
        list.armors()
            .iter()
            .any(|a| max_corner_err(&a.corners, &want_right) < 3.0)
    });
    assert!(first.is_some(), "the right plate was never found");
}

#[test]
fn the_committed_model_has_the_documented_input() {
    let cfg = Config::default();
    let m =
        KeypointModel::new(&cfg.detector.keypoint_model, &cfg.detector.onnxruntime_path).unwrap();
    assert_eq!(m.input_size(), (KEYPOINT_INPUT_W, KEYPOINT_INPUT_H));
    assert!(m.takes_windows(), "its input's H and W are dynamic");
}

#[test]
fn a_model_of_the_wrong_shape_is_refused_naming_it_and_the_rebuild_command() {
    let mut cfg = keypoint_config(true);
    // The number classifier is an ONNX model, but not a keypoint one.
    cfg.detector.keypoint_model = cfg.detector.number_model.clone();
    let err = Detector::new(&cfg.detector, &cfg.camera).err().unwrap();
    assert!(matches!(err, DetectorError::NumberModel(_)), "{err}");
    let msg = err.to_string();
    assert!(msg.contains("number.onnx"), "{msg}");
    assert!(msg.contains("float32[N, 3, H, W]"), "{msg}");
    assert!(msg.contains("tools/train_keypoint.py"), "{msg}");
    cfg.detector.keypoint_model = "/nonexistent/keypoint.onnx".into();
    let msg = Detector::new(&cfg.detector, &cfg.camera)
        .err()
        .unwrap()
        .to_string();
    assert!(msg.contains("/nonexistent/keypoint.onnx"), "{msg}");
    assert!(msg.contains("detector.backend = \"classical\""), "{msg}");
}

#[test]
fn an_unknown_backend_or_number_source_is_a_configuration_error() {
    // Both keys are enums: the config file itself refuses an unknown value, naming the key.
    for (text, key, allowed) in [
        (
            "[detector]\nbackend = \"yolo\"\n",
            "detector.backend",
            "classical",
        ),
        (
            "[detector]\nkeypoint_number = \"both\"\n",
            "detector.keypoint_number",
            "network",
        ),
    ] {
        let message = Config::from_toml_str(text, "k.toml")
            .unwrap_err()
            .to_string();
        assert!(
            message.contains(key) && message.contains(allowed),
            "{message}"
        );
    }
}
