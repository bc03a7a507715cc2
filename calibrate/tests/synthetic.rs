//! Calibration against views rendered from a known camera ([`hawkeye_calibrate::synth`]): a
//! chessboard seen from 15 poses through a pinhole camera with distortion. The solve must recover
//! the camera; a view with shifted corners must be named and dropped; bad input must say what
//! is wrong.

use hawkeye_calibrate::board::{BoardKind, GrayImage, Pattern};
use hawkeye_calibrate::solve::{self, Detection, SolveError, SolveOptions};
use hawkeye_calibrate::synth::{self, SynthCamera};
use hawkeye_calibrate::{calibrate, CalibrateError, Calibration, Options, View};
use std::sync::OnceLock;

const CAM: SynthCamera = SynthCamera::TEST;
const W: u32 = CAM.width;
const H: u32 = CAM.height;
const FX: f64 = CAM.fx;
const FY: f64 = CAM.fy;
const CX: f64 = CAM.cx;
const CY: f64 = CAM.cy;
const DIST: [f64; 5] = CAM.dist;

fn pattern() -> Pattern {
    Pattern {
        kind: BoardKind::Chessboard,
        cols: 9,
        rows: 6,
        square_m: 0.03,
    }
}

fn views() -> &'static [View] {
    static VIEWS: OnceLock<Vec<View>> = OnceLock::new();
    VIEWS.get_or_init(|| {
        synth::standard_poses(&pattern())
            .iter()
            .enumerate()
            .map(|(i, (r, t))| View {
                name: format!("view-{i:02}.png"),
                image: synth::render(&CAM, &pattern(), r, *t, i as u64 + 1),
            })
            .collect()
    })
}

fn calibration() -> &'static Calibration {
    static CAL: OnceLock<Calibration> = OnceLock::new();
    CAL.get_or_init(|| calibrate(views(), &Options::new(pattern())).expect("calibrates"))
}

fn assert_recovered(i: &hawkeye_calibrate::solve::Intrinsics) {
    assert!((i.fx / FX - 1.0).abs() < 0.005, "fx {} vs {FX}", i.fx);
    assert!((i.fy / FY - 1.0).abs() < 0.005, "fy {} vs {FY}", i.fy);
    assert!((i.cx - CX).abs() < 2.0, "cx {} vs {CX}", i.cx);
    assert!((i.cy - CY).abs() < 2.0, "cy {} vs {CY}", i.cy);
}

#[test]
fn the_camera_that_rendered_the_views_is_recovered() {
    let cal = calibration();
    eprintln!(
        "{:?} rms {:.4} mean {:.4} coverage {:.2}",
        cal.solution.intrinsics, cal.solution.rms_px, cal.solution.mean_px, cal.coverage.fraction
    );
    assert_eq!(cal.views, 15);
    assert!(cal.not_found.is_empty(), "not found: {:?}", cal.not_found);
    assert_recovered(&cal.solution.intrinsics);
    assert!((cal.solution.intrinsics.dist[0] - DIST[0]).abs() < 0.03);
    assert!(cal.solution.rms_px < 0.3, "rms {}", cal.solution.rms_px);
    assert!(cal.solution.mean_px <= cal.solution.rms_px);
    assert!(
        cal.solution.dropped().is_empty(),
        "{:?}",
        cal.solution.dropped()
    );
    assert_eq!(cal.solution.views.len(), 15);
    assert_eq!(cal.solution.residuals.len(), 15 * 54);
    assert!(cal.coverage.fraction > 0.5 && cal.coverage.fraction <= 1.0);
}

#[test]
fn the_standard_deviations_shrink_with_more_views() {
    let all = &calibration().solution.std_dev;
    for (name, v) in [
        ("fx", all.fx),
        ("fy", all.fy),
        ("cx", all.cx),
        ("cy", all.cy),
    ] {
        assert!(v.is_finite() && v > 0.0, "σ {name} = {v}");
    }
    // The principal point is known to a few pixels at most from 15 views of this camera.
    assert!(all.cx < 3.0 && all.cy < 3.0, "{all:?}");
    let few = calibrate(&views()[..6], &Options::new(pattern())).expect("calibrates");
    let few = &few.solution.std_dev;
    assert!(
        few.cx > all.cx && few.cy > all.cy,
        "6 views {few:?}, 15 views {all:?}"
    );
    assert!(few.fx > all.fx, "6 views {few:?}, 15 views {all:?}");
}

#[test]
fn a_view_with_shifted_corners_is_named_and_dropped() {
    let cal = calibration();
    let mut detections = cal.detections.clone();
    // A copy of one view with its right half of corners pushed 4 px right: no pose fits it.
    let mut bad = detections[3].clone();
    bad.name = "bad.png".into();
    for (k, p) in bad.points.iter_mut().enumerate() {
        if k % 9 >= 5 {
            p[0] += 4.0;
        }
    }
    detections.insert(7, bad);
    let sol = solve::solve(&detections, &pattern(), (W, H), &SolveOptions::default()).unwrap();
    assert_eq!(sol.dropped(), vec!["bad.png".to_string()]);
    assert!(sol.views[7].dropped);
    assert!(sol.views[7].rms_px > 0.5, "{:?}", sol.views[7]);
    assert_recovered(&sol.intrinsics);
    assert!(sol.rms_px < 0.3, "rms {}", sol.rms_px);
}

#[test]
fn too_few_views_say_how_many_are_needed() {
    let e = calibrate(&views()[..3], &Options::new(pattern())).unwrap_err();
    assert!(matches!(
        e,
        CalibrateError::Solve(SolveError::TooFewViews {
            found: 3,
            needed: 6,
            ..
        })
    ));
    let msg = e.to_string();
    assert!(
        msg.contains("found in 3 views") && msg.contains("at least 6"),
        "{msg}"
    );
}

#[test]
fn no_board_in_any_view_says_what_was_searched_for() {
    let blank = View {
        name: "blank.png".into(),
        image: GrayImage {
            width: 320,
            height: 240,
            data: vec![128; 320 * 240],
        },
    };
    let e = calibrate(&[blank.clone(), blank], &Options::new(pattern())).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("no chessboard of 9x6 inner corners (0.03 m) found in any of the 2 views"),
        "{msg}"
    );
    let circles = Pattern {
        kind: BoardKind::AsymmetricCircles,
        cols: 4,
        rows: 11,
        square_m: 0.02,
    };
    let e = calibrate(&views()[..1], &Options::new(circles)).unwrap_err();
    assert!(
        e.to_string()
            .contains("asymmetric circle grid of 4x11 circles"),
        "{e}"
    );
}

#[test]
fn a_bad_pattern_or_mixed_sizes_are_refused_with_the_reason() {
    let tiny = Pattern {
        cols: 2,
        ..pattern()
    };
    let e = calibrate(views(), &Options::new(tiny)).unwrap_err();
    assert!(e.to_string().contains("at least 3x3 inner corners"), "{e}");
    let neg = Pattern {
        square_m: -1.0,
        ..pattern()
    };
    let e = calibrate(views(), &Options::new(neg)).unwrap_err();
    assert!(e.to_string().contains("positive number of metres"), "{e}");
    let mut mixed = views()[..2].to_vec();
    mixed[1].image = GrayImage {
        width: 10,
        height: 10,
        data: vec![0; 100],
    };
    let e = calibrate(&mixed, &Options::new(pattern())).unwrap_err();
    assert!(e.to_string().contains("view view-01.png is 10x10"), "{e}");
}

#[test]
fn the_plot_is_a_png_of_the_image_s_proportions() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cal.png");
    let plot = hawkeye_calibrate::plot::draw(calibration(), &path).unwrap();
    assert_eq!(plot.size, (W, H));
    assert!(plot.scale >= 20.0);
    let img = image::open(&path).unwrap();
    assert_eq!((img.width(), img.height()), (W, H));
}

#[test]
fn detections_keep_the_pattern_s_point_count() {
    let d = Detection {
        name: "short".into(),
        points: vec![[0.0, 0.0]; 5],
    };
    let e = solve::solve(&vec![d; 6], &pattern(), (W, H), &SolveOptions::default()).unwrap_err();
    assert!(
        e.to_string()
            .contains("view short: 5 points, the board has 54"),
        "{e}"
    );
}

#[test]
fn a_folder_of_images_is_read_grey_in_name_order_and_bad_files_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let v = &views()[0].image;
    let grey = image::GrayImage::from_raw(v.width, v.height, v.data.clone()).unwrap();
    grey.save(dir.path().join("b.png")).unwrap();
    image::DynamicImage::ImageLuma8(grey)
        .to_rgb8()
        .save(dir.path().join("a.JPG"))
        .unwrap();
    std::fs::write(dir.path().join("notes.txt"), "not an image").unwrap();
    let read = hawkeye_calibrate::input::images_in(dir.path()).unwrap();
    let names: Vec<&str> = read.iter().map(|v| v.name.as_str()).collect();
    assert_eq!(names, ["a.JPG", "b.png"]);
    assert_eq!(read[1].image, *v, "PNG is lossless");
    assert_eq!((read[0].image.width, read[0].image.height), (W, H));

    std::fs::write(dir.path().join("c.png"), "truncated").unwrap();
    let e = hawkeye_calibrate::input::images_in(dir.path()).unwrap_err();
    assert!(e.to_string().contains("c.png"), "{e}");
    let empty = tempfile::tempdir().unwrap();
    let e = hawkeye_calibrate::input::images_in(empty.path()).unwrap_err();
    assert!(e.to_string().contains("holds no .png, .jpg"), "{e}");
    let e = hawkeye_calibrate::input::video_frames(&dir.path().join("none.mp4"), 5).unwrap_err();
    assert!(e.to_string().contains("cannot open the video"), "{e}");
}

#[test]
fn every_step_th_frame_of_a_video_is_a_view_and_calibrates_the_camera() {
    use opencv::core::{Mat, Size, CV_8UC3};
    use opencv::prelude::*;
    use opencv::videoio::VideoWriter;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("board.avi");
    let fourcc = VideoWriter::fourcc('M', 'J', 'P', 'G').unwrap();
    let size = Size::new(W as i32, H as i32);
    let mut writer = VideoWriter::new(path.to_str().unwrap(), fourcc, 10.0, size, true).unwrap();
    assert!(
        writer.is_opened().unwrap(),
        "VideoWriter MJPG/.avi did not open"
    );
    let mut frame =
        Mat::new_rows_cols_with_default(H as i32, W as i32, CV_8UC3, 0.0.into()).unwrap();
    // Each view twice: frames 0, 2, 4, … are the 15 views.
    for v in views() {
        let bytes = frame.data_bytes_mut().unwrap();
        for (px, g) in bytes.chunks_exact_mut(3).zip(&v.image.data) {
            px.fill(*g);
        }
        writer.write(&frame).unwrap();
        writer.write(&frame).unwrap();
    }
    writer.release().unwrap();
    let read = hawkeye_calibrate::input::video_frames(&path, 2).unwrap();
    assert_eq!(read.len(), 15);
    assert_eq!(read[1].name, "frame-000002");
    assert_eq!((read[0].image.width, read[0].image.height), (W, H));
    let cal = calibrate(&read, &Options::new(pattern())).unwrap();
    eprintln!(
        "video: {:?} rms {:.3}",
        cal.solution.intrinsics, cal.solution.rms_px
    );
    assert_recovered(&cal.solution.intrinsics);
}

#[test]
fn symmetric_and_asymmetric_circle_grids_calibrate_the_camera() {
    for pattern in [
        Pattern {
            kind: BoardKind::Circles,
            cols: 9,
            rows: 6,
            square_m: 0.03,
        },
        Pattern {
            // OpenCV's own 4 x 11 (an odd number of rows: with an even one the grid turned
            // by 180° is another layout, and the found order matches no rigid pose).
            kind: BoardKind::AsymmetricCircles,
            cols: 4,
            rows: 11,
            square_m: 0.02,
        },
    ] {
        let views: Vec<View> = synth::standard_poses(&pattern)
            .iter()
            .enumerate()
            .map(|(i, (r, t))| View {
                name: format!("c{i:02}.png"),
                image: synth::render(&CAM, &pattern, r, *t, i as u64 + 100),
            })
            .collect();
        let cal = calibrate(&views, &Options::new(pattern)).unwrap();
        eprintln!(
            "{pattern}: {:?} rms {:.3}, not found {:?}, dropped {:?}",
            cal.solution.intrinsics,
            cal.solution.rms_px,
            cal.not_found,
            cal.solution.dropped()
        );
        assert!(cal.not_found.len() <= 2, "{pattern}: {:?}", cal.not_found);
        assert_recovered(&cal.solution.intrinsics);
    }
}
