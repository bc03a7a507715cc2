//! Views of a board rendered from a known camera, for tests and benches: a chessboard seen
//! through a pinhole camera with OpenCV's distortion model, each pixel traced back through the
//! distortion (fixed-point inversion) onto the board plane and supersampled 3 × 3, plus a
//! little deterministic noise.

// 3 × 3 matrix arithmetic reads best with index loops.
#![allow(clippy::needless_range_loop)]

use crate::board::{BoardKind, GrayImage, Pattern};

/// A camera to render through.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SynthCamera {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Focal length x, pixels.
    pub fx: f64,
    /// Focal length y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Distortion k1, k2, p1, p2, k3.
    pub dist: [f64; 5],
}

impl SynthCamera {
    /// 1024 × 768, fx 1000, fy 1004, (515, 380), k1 −0.12, k2 0.09, p1 0.0006, p2 −0.0004.
    pub const TEST: SynthCamera = SynthCamera {
        width: 1024,
        height: 768,
        fx: 1000.0,
        fy: 1004.0,
        cx: 515.0,
        cy: 380.0,
        dist: [-0.12, 0.09, 0.0006, -0.0004, 0.0],
    };
}

/// Rotation about x by `a`, then y by `b`, then z by `c` (R = Rz Ry Rx), radians, as rows.
pub fn rotation(a: f64, b: f64, c: f64) -> [[f64; 3]; 3] {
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
fn undistort(cam: &SynthCamera, xd: f64, yd: f64) -> (f64, f64) {
    let [k1, k2, p1, p2, k3] = cam.dist;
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

/// The board `pattern` (origin at its first point, as `Pattern::object_points`)
/// seen through `cam` from pose (r, t): board x, y = H⁻¹ · ray, with H = [r1 r2 t]. `seed`
/// picks the noise (±3 grey levels).
pub fn render(
    cam: &SynthCamera,
    pattern: &Pattern,
    r: &[[f64; 3]; 3],
    t: [f64; 3],
    seed: u64,
) -> GrayImage {
    let (w, h, fx, fy, cx, cy) = (cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy);
    let hom = [
        [r[0][0], r[0][1], t[0]],
        [r[1][0], r[1][1], t[1]],
        [r[2][0], r[2][1], t[2]],
    ];
    let hi = inverse(&hom);
    let s = pattern.square_m;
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
    let mut data = Vec::with_capacity((w * h) as usize);
    for v in 0..h {
        for u in 0..w {
            let mut sum = 0.0;
            for sy in 0..SS {
                for sx in 0..SS {
                    let pu = f64::from(u) + (sx as f64 + 0.5) / SS as f64 - 0.5;
                    let pv = f64::from(v) + (sy as f64 + 0.5) / SS as f64 - 0.5;
                    let (x, y) = undistort(cam, (pu - cx) / fx, (pv - cy) / fy);
                    let q = [
                        hi[0][0] * x + hi[0][1] * y + hi[0][2],
                        hi[1][0] * x + hi[1][1] * y + hi[1][2],
                        hi[2][0] * x + hi[2][1] * y + hi[2][2],
                    ];
                    let (bx, by) = (q[0] / q[2] / s, q[1] / q[2] / s);
                    let level = if q[2] <= 0.0 {
                        90.0
                    } else {
                        board_level(pattern, bx, by)
                    };
                    sum += level;
                }
            }
            let g = sum / (SS * SS) as f64 + 6.0 * noise();
            data.push(g.round().clamp(0.0, 255.0) as u8);
        }
    }
    GrayImage {
        width: w,
        height: h,
        data,
    }
}

/// 15 poses (rotation, translation of the board frame in the camera frame): the board's
/// centre 0.55–0.75 m away, tilted up to 35°, spread over the field of a camera with fx ≈
/// 1000 px at 1024 × 768 for a 9 × 6 board of 3 cm squares.
pub fn standard_poses(pattern: &Pattern) -> Vec<([[f64; 3]; 3], [f64; 3])> {
    let d = std::f64::consts::PI / 180.0;
    let (bw, bh) = (
        f64::from(pattern.cols - 1) * pattern.square_m,
        f64::from(pattern.rows - 1) * pattern.square_m,
    );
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

/// Writes `image` as an 8-bit grey PNG at `path`.
pub fn save_png(image: &GrayImage, path: &std::path::Path) -> std::io::Result<()> {
    let buf = image::GrayImage::from_raw(image.width, image.height, image.data.clone())
        .ok_or_else(|| std::io::Error::other("image data does not match its size"))?;
    buf.save_with_format(path, image::ImageFormat::Png)
        .map_err(std::io::Error::other)
}

/// Grey level of the board at (bx, by), in units of `square_m` from its first point; 90 off
/// the board. A chessboard has cols + 1 × rows + 1 squares (from −1 to cols) inside a white
/// margin of one square; circles (radius 0.3 spacings, 0.35 for the asymmetric grid) sit on a
/// white board reaching one spacing beyond the outer centres.
fn board_level(pattern: &Pattern, bx: f64, by: f64) -> f64 {
    let (nx, ny) = (f64::from(pattern.cols), f64::from(pattern.rows));
    let (dark, white, off) = (30.0, 220.0, 90.0);
    match pattern.kind {
        BoardKind::Chessboard => {
            if bx >= -1.0 && bx < nx && by >= -1.0 && by < ny {
                if (bx.floor() as i64 + by.floor() as i64) % 2 == 0 {
                    dark
                } else {
                    white
                }
            } else if bx >= -2.0 && bx < nx + 1.0 && by >= -2.0 && by < ny + 1.0 {
                white
            } else {
                off
            }
        }
        BoardKind::Circles | BoardKind::AsymmetricCircles => {
            let asym = pattern.kind == BoardKind::AsymmetricCircles;
            let width = if asym { 2.0 * nx - 1.0 } else { nx - 1.0 };
            if bx < -1.0 || bx > width + 1.0 || by < -1.0 || by > ny {
                return off;
            }
            let i = by.round().clamp(0.0, ny - 1.0);
            let mut best = f64::INFINITY;
            for row in [i - 1.0, i, i + 1.0] {
                if row < 0.0 || row > ny - 1.0 {
                    continue;
                }
                let shift = if asym { row.rem_euclid(2.0) } else { 0.0 };
                let step = if asym { 2.0 } else { 1.0 };
                let j = ((bx - shift) / step).round().clamp(0.0, nx - 1.0);
                let (ccx, ccy) = (j * step + shift, row);
                best = best.min((bx - ccx).hypot(by - ccy));
            }
            let radius = if asym { 0.35 } else { 0.3 };
            if best < radius {
                dark
            } else {
                white
            }
        }
    }
}
