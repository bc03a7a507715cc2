//! Calibration against views rendered from a known camera: a chessboard seen from 15 poses
//! through a pinhole camera with distortion, each pixel supersampled (3 × 3) by tracing it back
//! through the distortion onto the board plane, plus a little noise. The solve must recover
//! the camera; a view with shifted corners must be named and dropped; bad input must say what
//! is wrong.

// 3 × 3 matrix arithmetic reads best with index loops.
#![allow(clippy::needless_range_loop)]

use hawkeye_calibrate::board::{BoardKind, GrayImage, Pattern};
use hawkeye_calibrate::solve::{self, Detection, SolveError, SolveOptions};
use hawkeye_calibrate::{calibrate, CalibrateError, Calibration, Options, View};
use std::sync::OnceLock;

const W: u32 = 1024;
const H: u32 = 768;
const FX: f64 = 1000.0;
const FY: f64 = 1004.0;
const CX: f64 = 515.0;
const CY: f64 = 380.0;
const DIST: [f64; 5] = [-0.12, 0.09, 0.0006, -0.0004, 0.0];

fn pattern() -> Pattern {
    Pattern {
        kind: BoardKind::Chessboard,
        cols: 9,
        rows: 6,
        square_m: 0.03,
    }
}

/// Rotation about x by `a`, then y by `b`, then z by `c` (R = Rz Ry Rx), rows.
fn rotation(a: f64, b: f64, c: f64) -> [[f64; 3]; 3] {
    let (sa, ca) = a.sin_cos();
    let (sb, cb) = b.sin_cos();
    let (sc, cc) = c.sin_cos();
    let rx = [[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]];
    let ry = [[cb, 0.0, sb], [0.0, 1.0, 0.0], [-sb, 0.0, cb]];
    let rz = [[cc, -sc, 0.0], [sc, cc, 0.0], [0.0, 0.0, 1.0]];
    mul(&rz, &mul(&ry, &rx))
}

fn mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut m = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            m[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    m
}

fn inverse(m: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    let mut inv = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let (r0, r1) = ((j + 1) % 3, (j + 2) % 3);
            let (c0, c1) = ((i + 1) % 3, (i + 2) % 3);
            inv[i][j] = (m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0]) / det;
        }
    }
    inv
}

/// The undistorted normalised ray of a distorted normalised image point (fixed-point inversion
/// of OpenCV's model).
fn undistort(xd: f64, yd: f64) -> (f64, f64) {
    let [k1, k2, p1, p2, k3] = DIST;
    let (mut x, mut y) = (xd, yd);
    for _ in 0..12 {
        let r2 = x * x + y * y;
        let radial = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
        let dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        x = (xd - dx) / radial;
        y = (yd - dy) / radial;
    }
    (x, y)
}

/// The board (origin at its first inner corner, as `Pattern::object_points`) seen from pose
/// (r, t): board x, y = H⁻¹ · ray, with H = [r1 r2 t].
fn render(r: &[[f64; 3]; 3], t: [f64; 3], seed: u64) -> GrayImage {
    let h = [
        [r[0][0], r[0][1], t[0]],
        [r[1][0], r[1][1], t[1]],
        [r[2][0], r[2][1], t[2]],
    ];
    let hi = inverse(&h);
    let s = pattern().square_m;
    // Squares from -1 to cols (inclusive) across: cols + 1 squares, a white margin of one more.
    let (nx, ny) = (pattern().cols as f64, pattern().rows as f64);
    let mut rng = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut noise = || {
        rng = rng
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((rng >> 33) as f64 / (1u64 << 31) as f64) - 0.5
    };
    const SS: usize = 3;
    let mut data = Vec::with_capacity((W * H) as usize);
    for v in 0..H {
        for u in 0..W {
            let mut sum = 0.0;
            for sy in 0..SS {
                for sx in 0..SS {
                    let pu = f64::from(u) + (sx as f64 + 0.5) / SS as f64 - 0.5;
                    let pv = f64::from(v) + (sy as f64 + 0.5) / SS as f64 - 0.5;
                    let (x, y) = undistort((pu - CX) / FX, (pv - CY) / FY);
                    let q = [
                        hi[0][0] * x + hi[0][1] * y + hi[0][2],
                        hi[1][0] * x + hi[1][1] * y + hi[1][2],
                        hi[2][0] * x + hi[2][1] * y + hi[2][2],
                    ];
                    let (bx, by) = (q[0] / q[2] / s, q[1] / q[2] / s);
                    let level = if q[2] <= 0.0 {
                        90.0
                    } else if bx >= -1.0 && bx < nx && by >= -1.0 && by < ny {
                        if (bx.floor() as i64 + by.floor() as i64) % 2 == 0 {
                            30.0
                        } else {
                            220.0
                        }
                    } else if bx >= -2.0 && bx < nx + 1.0 && by >= -2.0 && by < ny + 1.0 {
                        220.0
                    } else {
                        90.0
                    };
                    sum += level;
                }
            }
            let g = sum / (SS * SS) as f64 + 6.0 * noise();
            data.push(g.round().clamp(0.0, 255.0) as u8);
        }
    }
    GrayImage {
        width: W,
        height: H,
        data,
    }
}

/// 15 poses: the board 0.45–0.75 m away, tilted up to about 35°, spread over the image.
fn poses() -> Vec<([[f64; 3]; 3], [f64; 3])> {
    let d = std::f64::consts::PI / 180.0;
    let (bw, bh) = (8.0 * 0.03, 5.0 * 0.03);
    let spec: [(f64, f64, f64, f64, f64, f64); 15] = [
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.55),
        (25.0, 0.0, 0.0, -0.12, -0.08, 0.6),
        (-25.0, 0.0, 5.0, 0.12, 0.08, 0.6),
        (0.0, 30.0, 0.0, -0.15, 0.08, 0.65),
        (0.0, -30.0, -5.0, 0.15, -0.08, 0.65),
        (20.0, 20.0, 10.0, -0.18, -0.12, 0.7),
        (-20.0, -20.0, -10.0, 0.18, 0.12, 0.7),
        (20.0, -25.0, 0.0, 0.16, -0.13, 0.62),
        (-20.0, 25.0, 0.0, -0.16, 0.13, 0.62),
        (35.0, 10.0, 15.0, 0.0, -0.14, 0.72),
        (-35.0, -10.0, -15.0, 0.0, 0.14, 0.72),
        (10.0, 35.0, 20.0, -0.2, 0.0, 0.75),
        (-10.0, -35.0, -20.0, 0.2, 0.0, 0.75),
        (15.0, 15.0, 30.0, 0.03, 0.02, 0.55),
        (-15.0, -15.0, -30.0, -0.08, -0.08, 0.5),
    ];
    spec.iter()
        .map(|&(a, b, c, x, y, z)| {
            let r = rotation(a * d, b * d, c * d);
            // Place the board's centre at (x, y, z): t = centre − R · (bw/2, bh/2, 0).
            let cb = [bw / 2.0, bh / 2.0];
            let t = [
                x - (r[0][0] * cb[0] + r[0][1] * cb[1]),
                y - (r[1][0] * cb[0] + r[1][1] * cb[1]),
                z - (r[2][0] * cb[0] + r[2][1] * cb[1]),
            ];
            (r, t)
        })
        .collect()
}

fn views() -> &'static [View] {
    static VIEWS: OnceLock<Vec<View>> = OnceLock::new();
    VIEWS.get_or_init(|| {
        poses()
            .iter()
            .enumerate()
            .map(|(i, (r, t))| View {
                name: format!("view-{i:02}.png"),
                image: render(r, *t, i as u64 + 1),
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
