//! Ellipse geometry for the rune's rings: an ellipse in the image ([`Ellipse`]: its points,
//! radii and parameters), its conic matrix with the pole of a line and the exit point of a
//! ray (which [`super::pose`] uses to correct the rings for perspective), and the robust ellipse
//! fit ([`fit_robust`]) that the ring edges are measured with; with the small helpers the steps
//! share ([`median`], [`unit`]). Pixels throughout.

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use opencv::core::{self, Point2f, Vector};
use opencv::imgproc;
use std::f64::consts::TAU;

/// RMS radial residual of a plain ellipse fit (pixel-centre contour points) above which the
/// fit starts over from random 6-point fits.
const RANSAC_TRIGGER_PX: f64 = 0.8;

/// Random 6-point fits tried then.
const RANSAC_TRIALS: usize = 40;

/// An ellipse: centre, semi-axes `a` (along `(cos, sin)`) and `b` (90° clockwise of it in the
/// image), pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Ellipse {
    pub(super) c: [f64; 2],
    pub(super) a: f64,
    pub(super) b: f64,
    pub(super) cos: f64,
    pub(super) sin: f64,
}

impl Ellipse {
    fn from_rotated_rect(r: &core::RotatedRect) -> Option<Self> {
        let (a, b) = (
            f64::from(r.size.width) * 0.5,
            f64::from(r.size.height) * 0.5,
        );
        let (sin, cos) = f64::from(r.angle).to_radians().sin_cos();
        let c = [f64::from(r.center.x), f64::from(r.center.y)];
        let ok = a.is_finite() && b.is_finite() && a > 0.0 && b > 0.0;
        (ok && c.iter().all(|v| v.is_finite())).then_some(Ellipse { c, a, b, cos, sin })
    }

    pub(super) fn major(&self) -> f64 {
        self.a.max(self.b)
    }

    pub(super) fn minor(&self) -> f64 {
        self.a.min(self.b)
    }

    /// Coordinates of `p` in the ellipse's axis frame.
    fn local(&self, p: [f64; 2]) -> [f64; 2] {
        let (dx, dy) = (p[0] - self.c[0], p[1] - self.c[1]);
        [
            self.cos * dx + self.sin * dy,
            -self.sin * dx + self.cos * dy,
        ]
    }

    /// Normalised radius of `point`: 1 on the ellipse.
    pub(super) fn rho(&self, point: [f64; 2]) -> f64 {
        let [x, y] = self.local(point);
        (x / self.a).hypot(y / self.b)
    }

    /// Distance from the centre to the ellipse along the unit vector `direction`, pixels.
    pub(super) fn radius_towards(&self, direction: [f64; 2]) -> f64 {
        let x = self.cos * direction[0] + self.sin * direction[1];
        let y = -self.sin * direction[0] + self.cos * direction[1];
        1.0 / (x / self.a).hypot(y / self.b)
    }

    /// Point of parameter `phi`: `c + a cos φ · axis + b sin φ · axis⊥` (φ grows clockwise in
    /// the image).
    pub(super) fn point(&self, phi: f64) -> [f64; 2] {
        let (s, c) = phi.sin_cos();
        let (x, y) = (self.a * c, self.b * s);
        [
            self.c[0] + self.cos * x - self.sin * y,
            self.c[1] + self.sin * x + self.cos * y,
        ]
    }

    /// Parameter of the ellipse point along the unit vector `direction` from the centre.
    pub(super) fn param_towards(&self, direction: [f64; 2]) -> f64 {
        let x = self.cos * direction[0] + self.sin * direction[1];
        let y = -self.sin * direction[0] + self.cos * direction[1];
        (y / self.b).atan2(x / self.a)
    }

    /// The ellipse with both semi-axes times `factor` (same centre and axes).
    pub(super) fn scaled(&self, factor: f64) -> Self {
        Ellipse {
            a: self.a * factor,
            b: self.b * factor,
            ..*self
        }
    }
}

/// The conic matrix `C` of an ellipse (`xᵀ C x = 0` for homogeneous pixels `x` on it; negative
/// inside).
fn conic(e: &Ellipse) -> Matrix3<f64> {
    let (c, s) = (e.cos, e.sin);
    let (ia, ib) = (1.0 / (e.a * e.a), 1.0 / (e.b * e.b));
    let m = Matrix2::new(
        c * c * ia + s * s * ib,
        c * s * (ia - ib),
        c * s * (ia - ib),
        s * s * ia + c * c * ib,
    );
    let c0 = Vector2::new(e.c[0], e.c[1]);
    let q = -(m * c0);
    let k = c0.dot(&(m * c0)) - 1.0;
    Matrix3::new(
        m[(0, 0)],
        m[(0, 1)],
        q.x,
        m[(1, 0)],
        m[(1, 1)],
        q.y,
        q.x,
        q.y,
        k,
    )
}

/// The pole of the homogeneous image line `line` with respect to the ellipse, pixels: for the
/// vanishing line of the ellipse's plane, the image of the circle's centre.
pub(super) fn pole(ellipse: &Ellipse, line: &Vector3<f64>) -> Option<[f64; 2]> {
    let p = conic(ellipse).try_inverse()? * line;
    let (x, y) = (p.x / p.z, p.y / p.z);
    (x.is_finite() && y.is_finite()).then_some([x, y])
}

/// Where the ray from `from` (inside the ellipse) along the unit vector `direction` leaves
/// the ellipse.
pub(super) fn ray_hit(ellipse: &Ellipse, from: [f64; 2], direction: [f64; 2]) -> Option<[f64; 2]> {
    let m = conic(ellipse);
    let x0 = Vector3::new(from[0], from[1], 1.0);
    let dd = Vector3::new(direction[0], direction[1], 0.0);
    let (a, b, k) = (dd.dot(&(m * dd)), x0.dot(&(m * dd)), x0.dot(&(m * x0)));
    let disc = b * b - a * k;
    if !(a > 0.0 && disc >= 0.0) {
        return None;
    }
    let s = (-b + disc.sqrt()) / a;
    (s > 0.0).then_some([from[0] + s * direction[0], from[1] + s * direction[1]])
}

/// The median of `values` (NaN when empty).
pub(super) fn median(values: &[f64]) -> f64 {
    let mut s = values.to_vec();
    s.sort_by(f64::total_cmp);
    match s.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => s[n / 2],
        n => 0.5 * (s[n / 2 - 1] + s[n / 2]),
    }
}

/// The unit vector along (dx, dy) ((1, 0) for a zero vector).
pub(super) fn unit(dx: f64, dy: f64) -> [f64; 2] {
    let n = dx.hypot(dy);
    if n > 0.0 {
        [dx / n, dy / n]
    } else {
        [1.0, 0.0]
    }
}

/// Fits an ellipse to `points` robustly; `points` keeps the inliers. Something in front of a
/// ring bends its contour along an arc. When the plain fit is poor (RMS radial residual over
/// [`RANSAC_TRIGGER_PX`]), the 6-point fit most points agree with over [`RANSAC_TRIALS`]
/// random draws replaces it (its points within 1 px kept). Then, while the worst of 12 sectors around the centre fits
/// clearly worse than the others (RMS radial residual over 0.6 px and 3 times the median
/// sector's), its points are dropped and the ellipse refitted; then single points beyond 4
/// robust standard deviations (at least 0.6 px) go, twice at most. Returns the ellipse and
/// the RMS radial residual of the inliers, pixels; `None` when fewer than `min_keep` points
/// (or 5) remain.
pub(super) fn fit_robust(
    points: &mut Vec<[f64; 2]>,
    fit: &mut Vector<Point2f>,
    min_keep: usize,
) -> opencv::Result<Option<(Ellipse, f64)>> {
    const SECTORS: usize = 12;
    let min_keep = min_keep.max(5);
    if points.len() < min_keep {
        return Ok(None);
    }
    let Some(mut e) = fit_ellipse(points, fit)? else {
        return Ok(None);
    };
    let residual = |e: &Ellipse, p: &[f64; 2]| (e.rho(*p) - 1.0) * (e.a * e.b).sqrt();
    let rms = |e: &Ellipse, points: &[[f64; 2]]| {
        (points.iter().map(|p| residual(e, p).powi(2)).sum::<f64>() / points.len() as f64).sqrt()
    };
    if rms(&e, points) > RANSAC_TRIGGER_PX {
        // A large intrusion bends the first fit everywhere: start over from the 6-point fit
        // that most points agree with (within 1 px).
        let mut state = 0x9E37_79B9_7F4A_7C15_u64 ^ points.len() as u64;
        let mut next = |n: usize| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % n as u64) as usize
        };
        let mut best: Option<(usize, Ellipse)> = None;
        let mut sample = Vec::with_capacity(6);
        for _ in 0..RANSAC_TRIALS {
            sample.clear();
            while sample.len() < 6 {
                let p = points[next(points.len())];
                if !sample.contains(&p) {
                    sample.push(p);
                }
            }
            let Some(h) = fit_ellipse(&sample, fit)? else {
                continue;
            };
            if !(h.minor() > 0.0 && h.major().is_finite()) {
                continue;
            }
            let agree = points
                .iter()
                .filter(|p| residual(&h, p).abs() <= 1.0)
                .count();
            if best.is_none_or(|b| agree > b.0) {
                best = Some((agree, h));
            }
        }
        let Some((agree, h)) = best else {
            return Ok(None);
        };
        if agree < min_keep {
            return Ok(None);
        }
        points.retain(|p| residual(&h, p).abs() <= 1.0);
        match fit_ellipse(points, fit)? {
            Some(f) => e = f,
            None => return Ok(None),
        }
    }
    let sector = |e: &Ellipse, p: &[f64; 2]| {
        let a = (p[1] - e.c[1]).atan2(p[0] - e.c[0]).rem_euclid(TAU);
        ((a / TAU * SECTORS as f64) as usize).min(SECTORS - 1)
    };
    for pass in 0..SECTORS + 2 {
        let before = points.len();
        if pass < SECTORS {
            let mut sums = [(0.0f64, 0usize); SECTORS];
            for p in points.iter() {
                let s = &mut sums[sector(&e, p)];
                s.0 += residual(&e, p).powi(2);
                s.1 += 1;
            }
            let rms: Vec<(usize, f64)> = sums
                .iter()
                .enumerate()
                .filter(|(_, s)| s.1 >= 3)
                .map(|(k, s)| (k, (s.0 / s.1 as f64).sqrt()))
                .collect();
            let med = median(&rms.iter().map(|r| r.1).collect::<Vec<_>>());
            let Some(&(worst, worst_rms)) = rms.iter().max_by(|a, b| a.1.total_cmp(&b.1)) else {
                return Ok(None);
            };
            if worst_rms > 0.6f64.max(3.0 * med) {
                let e0 = e;
                points.retain(|p| sector(&e0, p) != worst);
            }
        }
        if points.len() == before {
            // Single outliers.
            let abs: Vec<f64> = points.iter().map(|p| residual(&e, p).abs()).collect();
            let limit = (4.0 * 1.4826 * median(&abs)).max(0.6);
            points.retain(|p| residual(&e, p).abs() <= limit);
            if points.len() == before {
                break;
            }
        }
        if points.len() < min_keep {
            return Ok(None);
        }
        match fit_ellipse(points, fit)? {
            Some(f) => e = f,
            None => return Ok(None),
        }
    }
    Ok(Some((e, rms(&e, points))))
}

/// Fits an ellipse to `points` (at least 5).
pub(super) fn fit_ellipse(
    points: &[[f64; 2]],
    fit: &mut Vector<Point2f>,
) -> opencv::Result<Option<Ellipse>> {
    if points.len() < 5 {
        return Ok(None);
    }
    fit.clear();
    for p in points {
        fit.push(Point2f::new(p[0] as f32, p[1] as f32));
    }
    Ok(Ellipse::from_rotated_rect(&imgproc::fit_ellipse(fit)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ellipse_points_radii_and_parameters_agree() {
        let e = Ellipse {
            c: [10.0, 20.0],
            a: 5.0,
            b: 3.0,
            cos: 30f64.to_radians().cos(),
            sin: 30f64.to_radians().sin(),
        };
        for i in 0..16 {
            let phi = i as f64 * TAU / 16.0;
            let p = e.point(phi);
            assert!((e.rho(p) - 1.0).abs() < 1e-12);
            let u = unit(p[0] - e.c[0], p[1] - e.c[1]);
            let r = (p[0] - e.c[0]).hypot(p[1] - e.c[1]);
            assert!((e.radius_towards(u) - r).abs() < 1e-9);
            let back = e.param_towards(u);
            assert!((back - phi).sin().abs() < 1e-9 && (back - phi).cos() > 0.0);
        }
        // The parameter grows clockwise in the image (towards +y from +x).
        let round = Ellipse {
            cos: 1.0,
            sin: 0.0,
            ..e
        };
        assert!(round.point(0.1)[1] > round.c[1]);
    }
}
