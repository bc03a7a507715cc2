//! Step 4 of the rune pipeline, the pose: solvePnP (IPPE) on six coplanar points of the arm
//! frame (x from the logo towards the target, y 90° clockwise of it as the shooter sees the
//! face, z into the face, metres): the logo at the origin, the target centre at 0.7 m and four
//! points of the outer ring, towards the logo and then clockwise; the target centre and ring
//! points are then corrected for perspective from the pose ([`PlanePnp::solve`]). With gravity
//! known IPPE's planar ambiguity is settled and the face is solved as vertical, as a power rune
//! stands. The result ([`Pose`]) is the arm frame in the camera frame (x right, y down,
//! z forward).

use super::ellipse::{pole, ray_hit, unit};
use super::rings::Ring;
use crate::pnp::{ippe, reprojection_sq, vec3};
use hawkeye_shared::config::CameraConfig;
use hawkeye_shared::rune::{
    TARGET_OUTER_M as RING_OUTER_M, TARGET_RADIUS_M, TARGET_RING_INNER_M as RING_INNER_M,
};
use nalgebra::{Matrix3, Rotation3, Vector3};
use opencv::calib3d;
use opencv::core::{self, Mat, Point2d, Point3d, Vector};
use opencv::prelude::*;
use std::f64::consts::FRAC_PI_2;

/// Perspective corrections of the target centre and ring points per solution.
const PERSPECTIVE_PASSES: usize = 2;

/// Two pose solutions whose RMS reprojection errors differ by at most this many pixels fit
/// the points equally well (the planar ambiguity of a small, distant face); the gravity
/// direction decides between them when known.
pub const AMBIGUITY_RMS_PX: f64 = 0.3;

/// A vertical-face solution is kept unless its RMS reprojection error exceeds the free one's
/// by more than this, pixels (then the face is not vertical, or gravity is off).
const VERTICAL_TOLERANCE_PX: f64 = 0.5;

/// Which solvePnP method solves the rune-plane pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RunePnpMethod {
    /// IPPE (both planar solutions; the smaller reprojection error wins), refined with
    /// Levenberg–Marquardt. Default.
    #[default]
    Ippe,
    /// OpenCV's iterative method (homography start, Levenberg–Marquardt).
    Iterative,
}

/// solvePnP for the rune plane: camera and scratch buffers.
pub(super) struct PlanePnp {
    pub(super) method: RunePnpMethod,
    /// fx, fy, cx, cy, pixels.
    intrinsics: [f64; 4],
    /// Distortion k1, k2, p1, p2, k3.
    lens: [f64; 5],
    /// Gravity (down) in the camera frame, when known.
    pub(super) down: Option<Vector3<f64>>,
    pub(super) camera_matrix: Mat,
    pub(super) distortion: Mat,
    pub(super) object: Vector<Point3d>,
    image: Vector<Point2d>,
    pub(super) projected: Vector<Point2d>,
    rvecs: Vector<Mat>,
    tvecs: Vector<Mat>,
}

/// The image of the target centre and of the four outer-ring points (towards the logo, then
/// clockwise) that the ring's ellipses give under a pose, pixels.
type PerspectivePoints = ([f64; 2], [[f64; 2]; 4]);

/// A solved arm-frame pose.
#[derive(Debug, Clone, Copy)]
pub(super) struct Pose {
    pub(super) rvec: Vector3<f64>,
    pub(super) tvec: Vector3<f64>,
    pub(super) rms: f64,
    /// Image points of the target centre and the ring points the pose was solved on.
    pub(super) target_px: [f64; 2],
    pub(super) ring_px: [[f64; 2]; 4],
}

impl PlanePnp {
    /// A solver with the intrinsics and distortion of `camera`, the default method and no
    /// gravity.
    pub(super) fn new(camera: &CameraConfig) -> opencv::Result<Self> {
        let camera_matrix = Mat::from_slice_2d(&[
            [camera.fx, 0.0, camera.cx],
            [0.0, camera.fy, camera.cy],
            [0.0, 0.0, 1.0],
        ])?;
        let distortion = Mat::from_slice_2d(&[camera.distortion])?;
        Ok(PlanePnp {
            method: RunePnpMethod::default(),
            intrinsics: [camera.fx, camera.fy, camera.cx, camera.cy],
            lens: camera.distortion,
            down: None,
            camera_matrix,
            distortion,
            object: Vector::with_capacity(96),
            image: Vector::with_capacity(8),
            projected: Vector::with_capacity(96),
            rvecs: Vector::new(),
            tvecs: Vector::new(),
        })
    }

    /// The arm-frame pose from the logo and the ring, or `None`.
    ///
    /// The first solve takes the ring's ellipse centre for the target and the ends of two
    /// conjugate diameters of the outer ellipse for the ring points (exact for an affine
    /// camera). Each solution then corrects them for perspective, re-solving each time
    /// ([`PERSPECTIVE_PASSES`]): the target becomes the pole of the face's vanishing line with
    /// respect to the ring's ellipses (the image of the circle's centre, which the ellipse's
    /// centre is not), and each ring point lies on the line from there towards the projected
    /// ring point, 0.15 m out as measured from the middle of the ring (which no symmetric
    /// displacement of its two edges moves). Of two solutions (IPPE's planar ambiguity), the
    /// one with the smaller reprojection error wins, unless both are within
    /// [`AMBIGUITY_RMS_PX`] and gravity is known: then the one whose face is closer to vertical
    /// wins, and is re-solved with the face vertical ([`PlanePnp::solve_vertical`], with the
    /// same perspective passes), which is kept unless it fits worse by more than
    /// [`VERTICAL_TOLERANCE_PX`].
    pub(super) fn solve(&mut self, logo: [f64; 2], ring: &Ring) -> opencv::Result<Option<Pose>> {
        let (r, o) = (TARGET_RADIUS_M, RING_OUTER_M);
        self.object.clear();
        for p in [
            [0.0, 0.0],
            [r, 0.0],
            [r - o, 0.0],
            [r, -o],
            [r + o, 0.0],
            [r, o],
        ] {
            self.object.push(Point3d::new(p[0], p[1], 0.0));
        }
        let t = ring.center;
        let toward_logo = unit(logo[0] - t[0], logo[1] - t[1]);
        let phi0 = ring.outer.param_towards(toward_logo);
        let ring_px: [[f64; 2]; 4] =
            std::array::from_fn(|k| ring.outer.point(phi0 + k as f64 * FRAC_PI_2));
        self.set_image(logo, t, &ring_px);
        let mut starts: Vec<(Mat, Mat)> = Vec::with_capacity(2);
        match self.method {
            RunePnpMethod::Ippe => {
                let n = ippe(
                    &self.object,
                    &self.image,
                    (&self.camera_matrix, &self.distortion),
                    &mut self.rvecs,
                    &mut self.tvecs,
                )?;
                for k in 0..n {
                    starts.push((self.rvecs.get(k)?, self.tvecs.get(k)?));
                }
            }
            RunePnpMethod::Iterative => {
                let (mut rvec, mut tvec) = (Mat::default(), Mat::default());
                if calib3d::solve_pnp(
                    &self.object,
                    &self.image,
                    &self.camera_matrix,
                    &self.distortion,
                    &mut rvec,
                    &mut tvec,
                    false,
                    calib3d::SOLVEPNP_ITERATIVE,
                )? {
                    starts.push((rvec, tvec));
                }
            }
        }
        let mut poses: Vec<Pose> = Vec::with_capacity(2);
        for (mut rvec, mut tvec) in starts {
            let mut points = (t, ring_px);
            let mut ok = true;
            for _ in 0..PERSPECTIVE_PASSES {
                self.set_image(logo, points.0, &points.1);
                self.refine(&mut rvec, &mut tvec)?;
                match self.perspective_points(&rvec, &tvec, ring)? {
                    Some(p) => points = p,
                    None => {
                        ok = false;
                        break;
                    }
                }
            }
            if !ok {
                continue;
            }
            self.set_image(logo, points.0, &points.1);
            self.refine(&mut rvec, &mut tvec)?;
            if let Some(mut p) = self.pose_of(&rvec, &tvec)? {
                (p.target_px, p.ring_px) = points;
                poses.push(p);
            }
        }
        poses.sort_by(|a, b| a.rms.total_cmp(&b.rms));
        let best = match (poses.first(), poses.get(1), self.down) {
            (Some(a), Some(b), Some(down)) if b.rms - a.rms <= AMBIGUITY_RMS_PX => {
                let tilt = |p: &Pose| {
                    (Rotation3::from_scaled_axis(p.rvec) * Vector3::z())
                        .dot(&down)
                        .abs()
                };
                Some(if tilt(b) < tilt(a) { *b } else { *a })
            }
            (a, _, _) => a.copied(),
        };
        let (Some(free), Some(down)) = (best, self.down) else {
            return Ok(best);
        };
        // The face stands vertical: re-solve with its normal perpendicular to gravity.
        let mut cur = free;
        for pass in 0..=PERSPECTIVE_PASSES {
            self.set_image(logo, cur.target_px, &cur.ring_px);
            let Some(mut v) = self.solve_vertical(&cur, &down) else {
                return Ok(best);
            };
            (v.target_px, v.ring_px) = (cur.target_px, cur.ring_px);
            if pass == PERSPECTIVE_PASSES {
                cur = v;
                break;
            }
            let rvec = Mat::from_slice(v.rvec.as_slice())?.try_clone()?;
            let tvec = Mat::from_slice(v.tvec.as_slice())?.try_clone()?;
            let Some(points) = self.perspective_points(&rvec, &tvec, ring)? else {
                return Ok(best);
            };
            (v.target_px, v.ring_px) = points;
            cur = v;
        }
        Ok(Some(if cur.rms <= free.rms + VERTICAL_TOLERANCE_PX {
            cur
        } else {
            free
        }))
    }

    /// Projects a camera-frame point to pixels with the camera's distortion (the model of
    /// `cv::projectPoints`); `None` behind the camera.
    fn project(&self, p: &Vector3<f64>) -> Option<[f64; 2]> {
        if p.z <= 1e-9 {
            return None;
        }
        let (x, y) = (p.x / p.z, p.y / p.z);
        let [k1, k2, p1, p2, k3] = self.lens;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        let [fx, fy, cx, cy] = self.intrinsics;
        Some([fx * xd + cx, fy * yd + cy])
    }

    /// Re-solves `start` on the current image points with the face vertical: its normal
    /// perpendicular to `down` (unit, camera frame). Five parameters (the normal's azimuth about
    /// gravity, the arm's angle in the face, the logo position), Levenberg–Marquardt with
    /// numeric derivatives. `None` when it degenerates or the face would look away.
    fn solve_vertical(&self, start: &Pose, down: &Vector3<f64>) -> Option<Pose> {
        let rot0 = Rotation3::from_scaled_axis(start.rvec);
        let n0 = -(rot0 * Vector3::z());
        let h1 = (n0 - down * n0.dot(down)).try_normalize(1e-6)?;
        let h2 = down.cross(&h1);
        // Arm-frame axes (x along the arm, y 90° clockwise, z into the face) for (ψ, θ).
        let axes = |psi: f64, theta: f64| {
            let into = -(h1 * psi.cos() + h2 * psi.sin());
            let xp = down.cross(&into);
            let (s, c) = theta.sin_cos();
            (xp * c + down * s, down * c - xp * s, into)
        };
        let u0 = rot0 * Vector3::x();
        let theta0 = u0.dot(down).atan2(u0.dot(&down.cross(&-h1)));
        let image: Vec<[f64; 2]> = self.image.iter().map(|p| [p.x, p.y]).collect();
        let object: Vec<[f64; 2]> = self.object.iter().map(|p| [p.x, p.y]).collect();
        let residuals = |p: &[f64; 5]| -> Option<[f64; 12]> {
            let (u, w, _) = axes(p[0], p[1]);
            let t = Vector3::new(p[2], p[3], p[4]);
            let mut r = [0.0; 12];
            for (k, (o, m)) in object.iter().zip(&image).enumerate() {
                let q = self.project(&(t + u * o[0] + w * o[1]))?;
                r[2 * k] = q[0] - m[0];
                r[2 * k + 1] = q[1] - m[1];
            }
            Some(r)
        };
        let cost = |r: &[f64; 12]| r.iter().map(|v| v * v).sum::<f64>();
        let mut p = [0.0, theta0, start.tvec.x, start.tvec.y, start.tvec.z];
        let mut r = residuals(&p)?;
        let mut c = cost(&r);
        let mut lambda = 1e-3;
        for _ in 0..30 {
            let mut jac = nalgebra::SMatrix::<f64, 12, 5>::zeros();
            for j in 0..5 {
                let h = if j < 2 {
                    1e-7
                } else {
                    1e-7 * p[4].abs().max(1.0)
                };
                let (mut hi, mut lo) = (p, p);
                hi[j] += h;
                lo[j] -= h;
                let (rh, rl) = (residuals(&hi)?, residuals(&lo)?);
                for i in 0..12 {
                    jac[(i, j)] = (rh[i] - rl[i]) / (2.0 * h);
                }
            }
            let rv = nalgebra::SVector::<f64, 12>::from_column_slice(&r);
            let a = jac.transpose() * jac;
            let g = jac.transpose() * rv;
            let mut damped = a;
            for j in 0..5 {
                damped[(j, j)] += lambda * a[(j, j)].max(1e-12);
            }
            let step = damped.lu().solve(&(-g))?;
            let mut q = p;
            for j in 0..5 {
                q[j] += step[j];
            }
            match residuals(&q) {
                Some(rq) if cost(&rq) < c => {
                    let gain = c - cost(&rq);
                    (p, r, c) = (q, rq, cost(&rq));
                    lambda = (lambda * 0.1).max(1e-9);
                    if gain < 1e-12 * c.max(1e-12) || step.norm() < 1e-10 {
                        break;
                    }
                }
                _ => {
                    lambda *= 10.0;
                    if lambda > 1e6 {
                        break;
                    }
                }
            }
        }
        let (u, w, into) = axes(p[0], p[1]);
        let t = Vector3::new(p[2], p[3], p[4]);
        if !(t.iter().all(|v| v.is_finite()) && t.z > 0.0 && into.dot(&t) > 0.0) {
            return None;
        }
        let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[u, w, into]));
        Some(Pose {
            rvec: rot.scaled_axis(),
            tvec: t,
            rms: (c / image.len() as f64).sqrt(),
            target_px: start.target_px,
            ring_px: start.ring_px,
        })
    }

    /// Sets the image points: logo, target centre, ring points.
    fn set_image(&mut self, logo: [f64; 2], target: [f64; 2], ring: &[[f64; 2]; 4]) {
        self.image.clear();
        for p in [logo, target].iter().chain(ring) {
            self.image.push(Point2d::new(p[0], p[1]));
        }
    }

    /// Levenberg–Marquardt refinement of a pose on the current points.
    fn refine(&mut self, rvec: &mut Mat, tvec: &mut Mat) -> opencv::Result<()> {
        calib3d::solve_pnp_refine_lm_def(
            &self.object,
            &self.image,
            &self.camera_matrix,
            &self.distortion,
            rvec,
            tvec,
        )
    }

    /// The target centre and ring points the ring's ellipses give under the pose (see
    /// [`PlanePnp::solve`]); `None` when the geometry degenerates.
    fn perspective_points(
        &mut self,
        rvec: &Mat,
        tvec: &Mat,
        ring: &Ring,
    ) -> opencv::Result<Option<PerspectivePoints>> {
        let r = vec3(rvec)?;
        let n = Rotation3::from_scaled_axis(r) * Vector3::z();
        let [fx, fy, cx, cy] = self.intrinsics;
        // The plane's vanishing line K^-T n.
        let line = Vector3::new(n.x / fx, n.y / fy, n.z - cx * n.x / fx - cy * n.y / fy);
        let (Some(ci), Some(co)) = (pole(&ring.inner, &line), pole(&ring.outer, &line)) else {
            return Ok(None);
        };
        let c = [(ci[0] + co[0]) * 0.5, (ci[1] + co[1]) * 0.5];
        // Ring points 2..=5 of the object, projected; the lines from the centre through them.
        calib3d::project_points(
            &self.object,
            rvec,
            tvec,
            &self.camera_matrix,
            &self.distortion,
            &mut self.projected,
            &mut core::no_array(),
            0.0,
        )?;
        let mut ring_px = [[0.0; 2]; 4];
        for (k, out) in ring_px.iter_mut().enumerate() {
            let q = self.projected.get(k + 2)?;
            let d = unit(q.x - c[0], q.y - c[1]);
            let (Some(po), Some(pi)) = (ray_hit(&ring.outer, c, d), ray_hit(&ring.inner, c, d))
            else {
                return Ok(None);
            };
            // From the ring's middle (0.135 m): an edge displaced by blur, bloom or the
            // threshold moves the inner and the outer edge apart or together alike.
            let dist = |p: [f64; 2]| (p[0] - c[0]).hypot(p[1] - c[1]);
            let r =
                0.5 * (dist(po) + dist(pi)) * 2.0 * RING_OUTER_M / (RING_OUTER_M + RING_INNER_M);
            *out = [c[0] + d[0] * r, c[1] + d[1] * r];
        }
        Ok(Some((c, ring_px)))
    }

    /// A solution as a [`Pose`] with its RMS reprojection error; `None` unless finite, in front
    /// of the camera and facing it.
    fn pose_of(&mut self, rvec: &Mat, tvec: &Mat) -> opencv::Result<Option<Pose>> {
        let r = vec3(rvec)?;
        let t = vec3(tvec)?;
        if !(r.iter().chain(t.iter()).all(|v| v.is_finite())) || t.z <= 0.0 {
            return Ok(None);
        }
        let into = Rotation3::from_scaled_axis(r) * Vector3::z();
        if into.dot(&t) <= 0.0 {
            return Ok(None); // the face would look away from the camera
        }
        let sq = reprojection_sq(
            (&self.object, &self.image),
            (rvec, tvec),
            (&self.camera_matrix, &self.distortion),
            &mut self.projected,
        )?;
        let rms = (sq / self.image.len().max(1) as f64).sqrt();
        Ok(rms.is_finite().then_some(Pose {
            rvec: r,
            tvec: t,
            rms,
            target_px: [0.0; 2],
            ring_px: [[0.0; 2]; 4],
        }))
    }
}
