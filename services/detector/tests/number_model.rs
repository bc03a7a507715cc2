//! The committed ONNX number model (`models/number.onnx`) on frames of the arena renderer:
//! every label on both plate sizes, both colours, 1.5–7 m, yaw ±50°, read by the whole detector;
//! patches that are no plate are rejected; label/size consistency.
//!
//! Scenes are placed in the camera frame (x right, y down, z forward, metres): the renderer's
//! world-to-camera transform is the identity.

mod common;

use common::{corners, plate, Scene};
use hawkeye_detector::candidates::CandidateStage;
use hawkeye_detector::number::onnx::OnnxClassifier;
use hawkeye_detector::{Detector, NumberClassifier};
use hawkeye_shared::config::Config;
use hawkeye_shared::messages::{label, plate_size, ArmorColor, ArmorList};

fn sizes_of(lbl: u8) -> &'static [u8] {
    match lbl {
        1 | label::BASE => &[plate_size::LARGE],
        2 | label::OUTPOST | label::SENTRY => &[plate_size::SMALL],
        _ => &[plate_size::SMALL, plate_size::LARGE],
    }
}

#[test]
fn the_detector_reads_every_label_on_arena_renders() {
    let mut scene = Scene::new();
    let mut det = Detector::new(&scene.cfg.detector, &scene.cfg.camera).unwrap();
    let (w, h) = (scene.cfg.camera.width, scene.cfg.camera.height);
    let (mut plates, mut found, mut read) = (0, 0, 0);
    let mut misread = Vec::new();
    for lbl in 1..=8u8 {
        for &size in sizes_of(lbl) {
            for color in [ArmorColor::Red, ArmorColor::Blue] {
                for (i, z) in [1.5, 3.0, 5.0, 7.0].into_iter().enumerate() {
                    for yaw in [-50.0, -25.0, 0.0, 25.0, 50.0] {
                        let x = 0.3 * (i as f64 - 1.5) * z / 4.0;
                        let p = plate(size, lbl, color, [x, 0.1, z], yaw);
                        let want = corners(&scene.cam, &p);
                        let frame = scene.render(&[p]);
                        let mut list = ArmorList::default();
                        det.detect(frame, w, h, w * 3, color, &mut list).unwrap();
                        plates += 1;
                        let hit = list.armors().iter().find(|a| {
                            a.corners
                                .iter()
                                .zip(&want)
                                .all(|(g, t)| (g[0] - t[0]).hypot(g[1] - t[1]) < 3.0)
                        });
                        if let Some(a) = hit {
                            found += 1;
                            if a.label == lbl && a.size == size {
                                read += 1;
                            } else {
                                misread.push((lbl, size, z, yaw, a.label, a.size, a.confidence));
                            }
                        }
                        // Nothing else is reported.
                        assert!(list.count <= 1, "{lbl} {z} m {yaw}°: {:?}", list.armors());
                    }
                }
            }
        }
    }
    assert_eq!(plates, 440);
    assert_eq!(found, plates, "every plate is found");
    let accuracy = read as f64 / found as f64;
    assert!(
        accuracy >= 0.99,
        "label accuracy {accuracy:.4}: {misread:?}"
    );
}

/// Patches that are not a plate's number: the gap between two neighbouring plates, a quad on
/// the empty background, and a plate warped as the other size.
#[test]
fn patches_that_are_no_plate_are_rejected() {
    let mut scene = Scene::new();
    let cfg = scene.cfg.clone();
    let mut stage = CandidateStage::new(&cfg.detector);
    let mut clf = OnnxClassifier::new(
        &cfg.detector.number_model,
        &cfg.detector.onnxruntime_path,
        cfg.detector.min_label_confidence,
    )
    .unwrap();
    let (w, h) = (cfg.camera.width, cfg.camera.height);
    let mut rejected = 0;
    let mut total = 0;
    let mut wrong = Vec::new();
    for (k, lbl) in [3u8, 4, 5, 2, label::SENTRY].into_iter().enumerate() {
        let z = 2.0 + k as f64;
        let color = if k % 2 == 0 {
            ArmorColor::Red
        } else {
            ArmorColor::Blue
        };
        let s = plate_size::SMALL;
        let a = plate(s, lbl, color, [-0.1, 0.1, z], 0.0);
        let b = plate(s, lbl, color, [0.1, 0.1, z], 0.0);
        let (ca, cb) = (corners(&scene.cam, &a), corners(&scene.cam, &b));
        let frame = scene.render(&[a, b]).to_vec();
        stage.run(&frame, w, h, w * 3, color).unwrap();
        let img = stage.enemy_channel();
        // The right bar of `a` with the left bar of `b`.
        let gap = [ca[3], ca[2], cb[1], cb[0]];
        // An empty quad of the same shape far from the plates.
        let empty = ca.map(|p| [p[0] + 400.0, p[1] - 300.0]);
        let mut cands = vec![(gap, s), (empty, s), (gap, plate_size::LARGE)];
        // Head-on plates warped as large (a small plate is never a large one head-on).
        cands.push((ca, plate_size::LARGE));
        cands.push((cb, plate_size::LARGE));
        let mut out = Vec::new();
        clf.classify_batch(img, &cands, &mut out).unwrap();
        for (c, o) in cands.iter().zip(&out) {
            total += 1;
            if o.label == label::NONE {
                rejected += 1;
            } else {
                wrong.push((lbl, c.1, *o));
            }
        }
        // The true reading of the same frame is still right, in the same batch as the others.
        let mut out = Vec::new();
        clf.classify_batch(img, &[(ca, s), (gap, s), (cb, s)], &mut out)
            .unwrap();
        assert_eq!(out[0].label, lbl, "{out:?}");
        assert_eq!(out[1].label, label::NONE, "{out:?}");
        assert_eq!(out[2].label, lbl, "{out:?}");
        assert!(out[0].confidence >= 0.9, "{out:?}");
    }
    // All but at most one of the 25 non-plates are rejected.
    assert!(
        rejected + 1 >= total,
        "{rejected}/{total} rejected: {wrong:?}"
    );
}

#[test]
fn labels_that_the_plate_size_cannot_carry_are_dropped_unless_configured_otherwise() {
    let mut scene = Scene::new();
    let (w, h) = (scene.cfg.camera.width, scene.cfg.camera.height);
    // A "2" (small plates only) on a large plate seen head-on: found, not labelled.
    let p = plate(plate_size::LARGE, 2, ArmorColor::Red, [0.0, 0.1, 3.0], 0.0);
    let frame = scene.render(&[p]).to_vec();
    let mut det = Detector::new(&scene.cfg.detector, &scene.cfg.camera).unwrap();
    let mut list = ArmorList::default();
    det.detect(&frame, w, h, w * 3, ArmorColor::Red, &mut list)
        .unwrap();
    assert_eq!(list.count, 1, "{:?}", list.armors());
    let a = list.armors()[0];
    assert_eq!((a.size, a.label), (plate_size::LARGE, label::NONE));
    // With the check off, the number is reported as read.
    let mut cfg = scene.cfg.detector.clone();
    cfg.label_size_check = false;
    let mut det = Detector::new(&cfg, &scene.cfg.camera).unwrap();
    det.detect(&frame, w, h, w * 3, ArmorColor::Red, &mut list)
        .unwrap();
    assert_eq!(list.count, 1, "{:?}", list.armors());
    assert_eq!(list.armors()[0].label, 2);
}

#[test]
fn the_template_classifier_is_still_selectable() {
    let mut scene = Scene::new();
    let (w, h) = (scene.cfg.camera.width, scene.cfg.camera.height);
    let mut cfg = scene.cfg.detector.clone();
    cfg.classifier = hawkeye_shared::config::ClassifierKind::Template;
    // The template classifier needs no model: a missing one does not matter.
    cfg.number_model = "/nonexistent/number.onnx".into();
    let mut det = Detector::new(&cfg, &scene.cfg.camera).unwrap();
    let p = plate(
        plate_size::SMALL,
        4,
        ArmorColor::Blue,
        [0.2, 0.1, 3.0],
        20.0,
    );
    let frame = scene.render(&[p]).to_vec();
    let mut list = ArmorList::default();
    det.detect(&frame, w, h, w * 3, ArmorColor::Blue, &mut list)
        .unwrap();
    assert_eq!(list.count, 1);
    assert_eq!(list.armors()[0].label, 4);
}

#[test]
fn a_missing_model_stops_the_detector_from_being_built() {
    let cfg = Config::default();
    let mut d = cfg.detector.clone();
    d.number_model = "/nonexistent/number.onnx".into();
    let err = Detector::new(&d, &cfg.camera).err().unwrap().to_string();
    assert!(err.contains("/nonexistent/number.onnx"), "{err}");
    assert!(err.contains("tools/train_number.py"), "{err}");
}
