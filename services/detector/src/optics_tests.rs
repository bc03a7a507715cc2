//! The detector on frames of the simulated arena's camera realism: Bayer RG8 mosaics, strong
//! lens distortion, noise and distractor lights (hawkeye-sim renders them).

use crate::debayer::debayer_rggb;
use crate::detector::Detector;
use crate::frame::FrameView;
use hawkeye_shared::config::{CameraPixelFormat, Config};
use hawkeye_shared::messages::{label, ArmorColor, ArmorList};
use hawkeye_sim::camera::{Distortion, Pinhole};
use hawkeye_sim::Arena;
use nalgebra::{Point3, Vector3};
use opencv::core::{Mat, Point2d, Point3d, Vector};
use opencv::imgproc;
use opencv::prelude::*;

/// Renders the configured arena at `t` and detects in it (the configured pixel layout).
fn render_and_detect(cfg: &Config, t: f64) -> (Arena, ArmorList, Detector) {
    let mut arena = Arena::new(cfg);
    let cam = &cfg.camera;
    let stride = cam.row_bytes();
    let mut frame = vec![0u8; cam.frame_bytes()];
    arena.render(t, &mut frame, stride);
    let mut det = Detector::new(&cfg.detector, cam).unwrap();
    let mut out = ArmorList::default();
    let view = FrameView::new(
        &frame,
        cam.width,
        cam.height,
        stride as u32,
        cam.pixel_format.wire(),
    );
    det.detect_frame(view, cfg.sim.enemy_color, &mut out)
        .unwrap();
    (arena, out, det)
}

/// Projections (with the configured lens) of plate 0's light-bar end points at `t`.
fn true_corners(cfg: &Config, arena: &Arena, t: f64) -> Vec<[f64; 2]> {
    let w2c = arena.camera_to_base_at(t).inverse();
    let p = arena.world.plates(t)[0];
    let cam = Pinhole::from_config(&cfg.camera);
    let lens = Distortion::from_coefficients(cfg.camera.distortion);
    let (hw, hl) = (
        p.width / 2.0,
        hawkeye_shared::frames::LIGHT_BAR_LENGTH_M / 2.0,
    );
    [(-hw, -hl), (-hw, hl), (hw, hl), (hw, -hl)]
        .iter()
        .map(|&(x, y)| {
            cam.project_distorted(&lens, &(w2c * p.point(x, y)))
                .unwrap()
        })
        .collect()
}

/// Largest distance from a detected corner to the nearest true one, pixels.
fn corner_error(got: &[[f32; 2]; 4], want: &[[f64; 2]]) -> f64 {
    got.iter()
        .map(|g| {
            want.iter()
                .map(|w| (f64::from(g[0]) - w[0]).hypot(f64::from(g[1]) - w[1]))
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max)
}

#[test]
fn rggb_debayer_code_restores_the_colours_and_the_obvious_one_swaps_red_and_blue() {
    // Four 32×32 patches of known BGR colours, mosaicked as an RGGB sensor sees them.
    let colours: [[u8; 3]; 4] = [[30, 60, 220], [200, 90, 40], [50, 210, 70], [120, 130, 140]];
    let n = 64usize;
    let patch = |x: usize, y: usize| colours[(y / 32) * 2 + x / 32];
    let mut raw = vec![0u8; n * n];
    for y in 0..n {
        for x in 0..n {
            let site = match (y % 2, x % 2) {
                (0, 0) => 2,
                (1, 1) => 0,
                _ => 1,
            };
            raw[y * n + x] = patch(x, y)[site];
        }
    }
    let raw = Mat::new_rows_cols_with_data(n as i32, n as i32, &raw).unwrap();
    let mut bgr = Mat::default();
    debayer_rggb(&raw, &mut bgr).unwrap();
    let bytes = bgr.data_bytes().unwrap();
    for y in (4..28).chain(36..60) {
        for x in (4..28).chain(36..60) {
            let got = &bytes[(y * n + x) * 3..][..3];
            let want = patch(x, y);
            for k in 0..3 {
                assert!(
                    got[k].abs_diff(want[k]) <= 1,
                    "({x}, {y}): {got:?} vs {want:?}"
                );
            }
        }
    }
    let mut swapped = Mat::default();
    imgproc::cvt_color(&raw, &mut swapped, imgproc::COLOR_BayerRG2BGR, 0).unwrap();
    let px = &swapped.data_bytes().unwrap()[(10 * n + 10) * 3..][..3];
    assert!(
        px[0].abs_diff(220) <= 1 && px[2].abs_diff(30) <= 1,
        "{px:?}"
    );
}

#[test]
fn the_sim_lens_model_is_opencv_project_points() {
    let d = [-0.2, 0.1, 0.001, -0.0008, 0.01];
    let lens = Distortion::from_coefficients(d);
    let cfg = Config::default();
    let cam = Pinhole::from_config(&cfg.camera);
    let pts = [
        Point3::new(0.3, -0.2, 2.0),
        Point3::new(-1.0, 0.7, 2.5),
        Point3::new(1.1, 0.8, 3.0),
    ];
    let object: Vector<Point3d> = pts.iter().map(|p| Point3d::new(p.x, p.y, p.z)).collect();
    let k = Mat::from_slice_2d(&[
        [cam.fx, 0.0, cam.cx],
        [0.0, cam.fy, cam.cy],
        [0.0, 0.0, 1.0],
    ])
    .unwrap();
    let dist = Mat::from_slice_2d(&[d]).unwrap();
    let zero = Mat::from_slice(&[0.0f64; 3]).unwrap();
    let mut image: Vector<Point2d> = Vector::new();
    opencv::calib3d::project_points_def(&object, &zero, &zero, &k, &dist, &mut image).unwrap();
    for (p, cv) in pts.iter().zip(image.iter()) {
        let [u, v] = cam.project_distorted(&lens, p).unwrap();
        assert!(
            (u - cv.x).abs() < 1e-9 && (v - cv.y).abs() < 1e-9,
            "{u},{v} vs {cv:?}"
        );
    }
}

#[test]
fn bayer_frames_give_the_same_plate_and_corners_as_bgr() {
    let bgr_cfg = Config::default();
    let mut bayer_cfg = Config::default();
    bayer_cfg.camera.pixel_format = CameraPixelFormat::BayerRg8;
    let (arena, bgr, _) = render_and_detect(&bgr_cfg, 0.0);
    let (_, bayer, _) = render_and_detect(&bayer_cfg, 0.0);
    assert_eq!(bgr.count, 1, "{:?}", bgr.armors());
    assert_eq!(bayer.count, 1, "{:?}", bayer.armors());
    let (a, b) = (bgr.armors()[0], bayer.armors()[0]);
    assert_eq!((b.label, b.size), (a.label, a.size));
    let worst = a
        .corners
        .iter()
        .zip(&b.corners)
        .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
        .fold(0.0f32, f32::max);
    assert!(
        worst < 0.5,
        "Bayer corners {:?} vs BGR {:?}",
        b.corners,
        a.corners
    );
    let truth = true_corners(&bgr_cfg, &arena, 0.0);
    assert!(corner_error(&b.corners, &truth) < 1.0);
}

#[test]
fn distractor_lights_are_not_armor() {
    let cfg = Config::default();
    assert!(cfg.sim.optics.distractors >= 3 && cfg.sim.optics.noise_sd > 0.0);
    let (arena, out, det) = render_and_detect(&cfg, 0.0);
    // The distractors are in view.
    let w2c = arena.camera_to_base_at(0.0).inverse();
    let cam = Pinhole::from_config(&cfg.camera);
    let in_view = arena
        .distractors
        .iter()
        .filter_map(|d| cam.project(&(w2c * d.center)))
        .filter(|[u, v]| (0.0..1440.0).contains(u) && (0.0..1080.0).contains(v))
        .count();
    assert!(in_view >= 3, "{in_view} distractors in view");
    // The enemy-colour single bar passes as a light bar but pairs with nothing.
    assert!(det.light_bars().len() >= 3, "{:?}", det.light_bars());
    assert_eq!(out.count, 1, "{:?}", out.armors());
    let a = out.armors()[0];
    assert_eq!((a.label, a.color), (cfg.sim.label, ArmorColor::Red as u8));
    let truth = true_corners(&cfg, &arena, 0.0);
    let err = corner_error(&a.corners, &truth);
    assert!(err < 1.0, "corners {:?} vs {truth:?}: {err} px", a.corners);
    // Every distractor colour and shape at once, many of them, over a spinning robot.
    let mut many = cfg.clone();
    many.sim.optics.distractors = 8;
    many.sim.scenario = hawkeye_shared::config::Scenario::Spin;
    for t in [0.0, 0.05, 0.1, 0.2] {
        let (_, out, _) = render_and_detect(&many, t);
        for a in out.armors() {
            assert_ne!(a.label, label::NONE, "t {t}: unlabelled armor {a:?}");
            let d = Vector3::from(a.position.map(f64::from)).norm();
            assert!(
                (2.4..3.4).contains(&d),
                "t {t}: armor at {d} m is not the robot"
            );
        }
    }
}

#[test]
fn strongly_distorted_frames_give_accurate_poses() {
    let mut cfg = Config::default();
    cfg.camera.distortion = [-0.2, 0.1, 0.001, -0.0008, 0.0];
    // The robot off to the side, so that its plate sits where the lens bends it by ~10 px.
    cfg.sim.lateral_m = -0.75;
    cfg.sim.height_m = -0.45;
    cfg.sim.initial_yaw_deg = 0.0;
    cfg.sim.initial_pitch_deg = 0.0;
    cfg.sim.optics.distractors = 0;
    let mut arena = Arena::new(&cfg);
    let mut frame = vec![0u8; cfg.camera.frame_bytes()];
    arena.render(0.0, &mut frame, cfg.camera.row_bytes());
    let w2c = arena.camera_to_base_at(0.0).inverse();
    let want = (w2c * arena.world.plates(0.0)[0].center).coords;
    let cam = Pinhole::from_config(&cfg.camera);
    let lens = Distortion::from_coefficients(cfg.camera.distortion);
    let plain = cam.project(&want.into()).unwrap();
    let bent = cam.project_distorted(&lens, &want.into()).unwrap();
    assert!((plain[0] - bent[0]).hypot(plain[1] - bent[1]) > 8.0);
    // The detector undistorts with camera.distortion; one told of no distortion does not.
    let mut pinhole_cam = cfg.camera.clone();
    pinhole_cam.distortion = [0.0; 5];
    let mut angles = Vec::new();
    for camera in [&cfg.camera, &pinhole_cam] {
        let mut det = Detector::new(&cfg.detector, camera).unwrap();
        let mut out = ArmorList::default();
        det.detect(&frame, 1440, 1080, 4320, ArmorColor::Red, &mut out)
            .unwrap();
        assert_eq!(out.count, 1, "{:?}", out.armors());
        let a = out.armors()[0];
        let got = Vector3::from(a.position.map(f64::from));
        angles.push(got.angle(&want).to_degrees());
        if camera.distortion[0] != 0.0 {
            let truth = true_corners(&cfg, &arena, 0.0);
            let err = corner_error(&a.corners, &truth);
            assert!(err < 1.0, "corners {:?} vs {truth:?}: {err} px", a.corners);
            let range = (got.norm() - want.norm()).abs() / want.norm();
            assert!(range < 0.03, "range {} vs {}", got.norm(), want.norm());
        }
    }
    assert!(angles[0] < 0.05, "bearing error {}°", angles[0]);
    assert!(
        angles[1] > 0.2 && angles[1] > 5.0 * angles[0],
        "bearing errors {angles:?}"
    );
}
