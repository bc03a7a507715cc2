//! Camera model in the camera frame (x right, y down, z forward): pinhole intrinsics, OpenCV's
//! lens distortion (k1, k2, p1, p2, k3, applied as `cv::projectPoints` does) and a per-pixel
//! table of undistorted normalised coordinates for the renderer.

use hawkeye_shared::config::CameraConfig;
use nalgebra::{Point3, Vector3};

/// Pinhole intrinsics and image size.
#[derive(Debug, Clone, Copy)]
pub struct Pinhole {
    /// Focal length x, pixels.
    pub fx: f64,
    /// Focal length y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

impl Pinhole {
    /// Intrinsics from the camera configuration.
    pub fn from_config(c: &CameraConfig) -> Self {
        Pinhole {
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
            width: c.width,
            height: c.height,
        }
    }

    /// Projects a camera-frame point to pixels; `None` behind or too close to the camera (< 5 cm).
    pub fn project(&self, p: &Point3<f64>) -> Option<[f64; 2]> {
        if p.z < 0.05 {
            return None;
        }
        Some([self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy])
    }

    /// Projects a camera-frame point to pixels through a distorting lens, as `cv::projectPoints`
    /// does; `None` behind or too close to the camera (< 5 cm).
    pub fn project_distorted(&self, lens: &Distortion, p: &Point3<f64>) -> Option<[f64; 2]> {
        if p.z < 0.05 {
            return None;
        }
        let [x, y] = lens.distort(p.x / p.z, p.y / p.z);
        Some([self.fx * x + self.cx, self.fy * y + self.cy])
    }

    /// Direction (not normalised, z = 1) of the ray through pixel (u, v).
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }
}

/// OpenCV's radial-tangential lens distortion on normalised image coordinates (x = X/Z,
/// y = Y/Z of a camera-frame point), dimensionless coefficients.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Distortion {
    /// Radial coefficient of r².
    pub k1: f64,
    /// Radial coefficient of r⁴.
    pub k2: f64,
    /// First tangential coefficient.
    pub p1: f64,
    /// Second tangential coefficient.
    pub p2: f64,
    /// Radial coefficient of r⁶.
    pub k3: f64,
}

/// Newton iterations at most when inverting the distortion.
const UNDISTORT_ITERATIONS: usize = 30;

impl Distortion {
    /// From the configuration's `[k1, k2, p1, p2, k3]` (OpenCV order).
    pub fn from_coefficients(c: [f64; 5]) -> Self {
        Distortion {
            k1: c[0],
            k2: c[1],
            p1: c[2],
            p2: c[3],
            k3: c[4],
        }
    }

    /// Whether every coefficient is zero (an ideal pinhole).
    pub fn is_zero(&self) -> bool {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
            .iter()
            .all(|&k| k == 0.0)
    }

    /// Distorted normalised coordinates of the undistorted normalised point (x, y):
    /// x' = x·(1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2x²),
    /// y' = y·(1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2y²) + 2 p2 x y, with r² = x² + y².
    pub fn distort(&self, x: f64, y: f64) -> [f64; 2] {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        [
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        ]
    }

    /// Jacobian of [`Distortion::distort`] at (x, y): rows (∂x'/∂x, ∂x'/∂y), (∂y'/∂x, ∂y'/∂y).
    pub fn jacobian(&self, x: f64, y: f64) -> [[f64; 2]; 2] {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        // d(radial)/d(r²)
        let s = self.k1 + r2 * (2.0 * self.k2 + 3.0 * self.k3 * r2);
        let xy = 2.0 * s * x * y;
        [
            [
                radial + 2.0 * s * x * x + 2.0 * self.p1 * y + 6.0 * self.p2 * x,
                xy + 2.0 * self.p1 * x + 2.0 * self.p2 * y,
            ],
            [
                xy + 2.0 * self.p1 * x + 2.0 * self.p2 * y,
                radial + 2.0 * s * y * y + 6.0 * self.p1 * y + 2.0 * self.p2 * x,
            ],
        ]
    }

    /// The undistorted normalised point whose distortion is (xd, yd), by Newton iteration
    /// from `guess`; `None` when it does not converge (far outside the lens' monotone range).
    pub fn undistort_from(&self, xd: f64, yd: f64, guess: [f64; 2]) -> Option<[f64; 2]> {
        let [mut x, mut y] = guess;
        for _ in 0..UNDISTORT_ITERATIONS {
            let [fx, fy] = self.distort(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            if ex.abs() < 1e-13 && ey.abs() < 1e-13 {
                return Some([x, y]);
            }
            let [[a, b], [c, d]] = self.jacobian(x, y);
            let det = a * d - b * c;
            if det.abs() < 1e-9 || !det.is_finite() {
                return None;
            }
            x -= (d * ex - b * ey) / det;
            y -= (a * ey - c * ex) / det;
        }
        let [fx, fy] = self.distort(x, y);
        ((fx - xd).abs() < 1e-10 && (fy - yd).abs() < 1e-10).then_some([x, y])
    }

    /// The undistorted normalised point whose distortion is (xd, yd); `None` when the
    /// iteration does not converge.
    pub fn undistort(&self, xd: f64, yd: f64) -> Option<[f64; 2]> {
        self.undistort_from(xd, yd, [xd, yd])
    }
}

/// Undistorted normalised coordinates of every pixel centre (pixel centres at whole
/// coordinates), with a one-pixel border so that neighbour differences exist at the edges.
#[derive(Clone)]
pub struct UndistortTable {
    /// Image width, pixels.
    width: usize,
    /// Image height, pixels.
    height: usize,
    /// (x_n, y_n) of pixel (u, v) at index (v + 1)·(width + 2) + u + 1; NaN where the inverse
    /// does not exist.
    xy: Vec<[f32; 2]>,
    /// Largest r² = x_n² + y_n² over the image proper.
    max_r2: f64,
    /// Largest distance between a pixel and its undistorted (pinhole) position, pixels.
    max_shift_px: f64,
}

impl std::fmt::Debug for UndistortTable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UndistortTable")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("max_r2", &self.max_r2)
            .field("max_shift_px", &self.max_shift_px)
            .finish_non_exhaustive()
    }
}

impl UndistortTable {
    /// Builds the table for a camera (about 1.5 million Newton solves for 1440×1080, each
    /// started from its left neighbour's solution).
    pub fn new(cam: &Pinhole, lens: &Distortion) -> Self {
        let (w, h) = (cam.width as usize, cam.height as usize);
        let cols = w + 2;
        let mut xy = vec![[f32::NAN; 2]; cols * (h + 2)];
        let mut max_r2 = 0.0f64;
        let mut max_shift_px = 0.0f64;
        for row in 0..h + 2 {
            let v = row as f64 - 1.0;
            let yd = (v - cam.cy) / cam.fy;
            let mut guess: Option<[f64; 2]> = None;
            for col in 0..cols {
                let u = col as f64 - 1.0;
                let xd = (u - cam.cx) / cam.fx;
                let solved = guess
                    .and_then(|g| lens.undistort_from(xd, yd, g))
                    .or_else(|| lens.undistort(xd, yd));
                guess = solved;
                let Some([x, y]) = solved else { continue };
                xy[row * cols + col] = [x as f32, y as f32];
                if (1..=h).contains(&row) && (1..=w).contains(&col) {
                    max_r2 = max_r2.max(x * x + y * y);
                    let du = (x * cam.fx + cam.cx - u).abs();
                    let dv = (y * cam.fy + cam.cy - v).abs();
                    max_shift_px = max_shift_px.max(du.hypot(dv));
                }
            }
        }
        UndistortTable {
            width: w,
            height: h,
            xy,
            max_r2,
            max_shift_px,
        }
    }

    /// (x_n, y_n) of pixel (u, v); `u` in −1..=width, `v` in −1..=height (the border).
    ///
    /// # Panics
    /// Outside that range.
    #[inline]
    pub fn at(&self, u: isize, v: isize) -> [f32; 2] {
        assert!(u >= -1 && v >= -1 && u <= self.width as isize && v <= self.height as isize);
        self.xy[(v + 1) as usize * (self.width + 2) + (u + 1) as usize]
    }

    /// Row `v` (−1..=height) of the table: entry `u + 1` is pixel `u`.
    #[inline]
    pub(crate) fn row(&self, v: isize) -> &[[f32; 2]] {
        let cols = self.width + 2;
        let start = (v + 1) as usize * cols;
        &self.xy[start..start + cols]
    }

    /// Largest r² of an undistorted pixel over the image (beyond it the distortion polynomial
    /// is not trusted).
    pub fn max_r2(&self) -> f64 {
        self.max_r2
    }

    /// Largest shift between a pixel and where an ideal pinhole would put the same ray, pixels.
    pub fn max_shift_px(&self) -> f64 {
        self.max_shift_px
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn strong() -> Distortion {
        Distortion::from_coefficients([-0.2, 0.1, 0.001, -0.0008, 0.01])
    }

    #[test]
    fn distortion_jacobian_matches_finite_differences() {
        let d = strong();
        for (x, y) in [(0.3, -0.2), (-0.45, 0.3), (0.01, 0.02)] {
            let j = d.jacobian(x, y);
            let h = 1e-6;
            for (k, (dx, dy)) in [(h, 0.0), (0.0, h)].into_iter().enumerate() {
                let p = d.distort(x + dx, y + dy);
                let m = d.distort(x - dx, y - dy);
                for r in 0..2 {
                    let num = (p[r] - m[r]) / (2.0 * h);
                    assert!((num - j[r][k]).abs() < 1e-7, "{x} {y} {r} {k}");
                }
            }
        }
    }

    #[test]
    fn undistortion_table_round_trips_through_the_distortion() {
        let cam = Pinhole::from_config(&CameraConfig::default());
        let d = strong();
        let t = UndistortTable::new(&cam, &d);
        let mut worst = 0.0f64;
        for v in (-1..=1080).step_by(7) {
            for u in (-1..=1440).step_by(5) {
                let [x, y] = t.at(u, v);
                let [xd, yd] = d.distort(f64::from(x), f64::from(y));
                let want = [(u as f64 - cam.cx) / cam.fx, (v as f64 - cam.cy) / cam.fy];
                worst = worst.max((xd - want[0]).abs()).max((yd - want[1]).abs());
            }
        }
        assert!(worst < 1e-6, "worst normalised round-trip error {worst}");
        // Barrel distortion: the image corners see rays further out than a pinhole would.
        assert!(t.max_shift_px() > 30.0, "{}", t.max_shift_px());
        let corner = t.at(0, 0);
        assert!(f64::from(corner[0]) < (0.0 - cam.cx) / cam.fx);
        // The exact solver inverts to far better than the f32 table.
        let [x, y] = d.undistort(0.4, -0.3).unwrap();
        let back = d.distort(x, y);
        assert!((back[0] - 0.4).abs() < 1e-12 && (back[1] + 0.3).abs() < 1e-12);
    }

    #[test]
    fn projection_and_ray_are_inverse() {
        let cam = Pinhole::from_config(&CameraConfig::default());
        let p = Point3::new(0.3, -0.2, 4.0);
        let [u, v] = cam.project(&p).unwrap();
        let r = cam.ray(u, v) * p.z;
        assert!((r - p.coords).norm() < 1e-9);
        assert!(cam.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
    }
}
