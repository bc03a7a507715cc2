//! Plate pose from the four light-bar end points (perspective-n-point, IPPE; with gravity known,
//! a yaw search over upright plates that resolves IPPE's planar ambiguity, see [`PnpSolver`]).
//!
//! Plate frame: x right, y down, z into the plate, metres, origin at the plate centre; the
//! light-bar end points are at x = ±w/2, y = ±L/2, z = 0 (w = [`plate_width_m`],
//! L = [`LIGHT_BAR_LENGTH_M`]). Camera frame: x right, y down, z forward, metres. Image points
//! are pixels (OpenCV convention).

use hawkeye_shared::config::CameraConfig;
use hawkeye_shared::frames::{plate_width_m, LIGHT_BAR_LENGTH_M, PLATE_PITCH_RAD};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use opencv::calib3d;
use opencv::core::{self, Mat, Point2d, Point3d, Vector};
use opencv::prelude::*;

/// Pose of a plate in the camera frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlatePose {
    /// Plate centre in the camera frame, metres.
    pub position: Vector3<f64>,
    /// Rotation of plate-frame vectors into the camera frame.
    pub orientation: UnitQuaternion<f64>,
    /// RMS distance between the corners and the reprojected model corners, pixels.
    pub reprojection_error_px: f64,
}

/// The model corners of a plate (plate frame, metres) in the order of `messages::Armor`: left
/// top, left bottom, right bottom, right top.
pub fn plate_object_points(size: u8) -> [[f64; 3]; 4] {
    let hw = plate_width_m(size) / 2.0;
    let hl = LIGHT_BAR_LENGTH_M / 2.0;
    [
        [-hw, -hl, 0.0],
        [-hw, hl, 0.0],
        [hw, hl, 0.0],
        [hw, -hl, 0.0],
    ]
}

/// IPPE solutions whose RMS reprojection errors are within this many pixels of the best one
/// are treated as equally plausible (the planar pose ambiguity: at a distance, a plate tilted
/// by +θ and by −θ about the line of sight project almost identically).
pub const AMBIGUITY_RMS_PX: f64 = 0.5;

/// Elevation of the plate normal the solver prefers between ambiguous solutions: plates lean
/// back by [`PLATE_PITCH_RAD`], so with a level camera the plate's +z axis (into the plate)
/// points that much downwards (+y) in the camera frame.
pub const EXPECTED_NORMAL_ELEVATION_RAD: f64 = PLATE_PITCH_RAD;

/// Half width of the plate-yaw search of the gravity-constrained solve, radians (either side
/// of the IPPE yaw).
pub const YAW_SEARCH_HALF_RAD: f64 = std::f64::consts::FRAC_PI_2;

/// Step of the dense stage of the yaw search, radians (then golden-section within a step of
/// the best sample).
pub const YAW_SEARCH_STEP_RAD: f64 = 4.0 * std::f64::consts::PI / 180.0;

/// The gravity-constrained pose is kept unless its RMS reprojection error exceeds IPPE's by
/// more than this many pixels (then the plate is not pitched as assumed, e.g. a tilted base
/// plate or a wrong gravity, and IPPE's pose is reported).
pub const CONSTRAINED_MAX_EXTRA_RMS_PX: f64 = 1.5;

/// PnP solver for one camera; owns the camera matrix and scratch buffers.
///
/// With gravity known ([`PnpSolver::set_gravity`]) the plate is assumed upright as plates are
/// mounted: pitched back by [`PLATE_PITCH_RAD`] and not rolled with respect to gravity. Its
/// only free angle is then the yaw about gravity, searched for the smallest reprojection error
/// (which resolves IPPE's two-fold planar ambiguity, whose mirror pose has the wrong pitch and
/// a roll).
pub struct PnpSolver {
    camera_matrix: Mat,
    distortion: Mat,
    /// fx, fy, cx, cy, pixels.
    intrinsics: [f64; 4],
    /// Whether any distortion coefficient is non-zero (corners are then undistorted first).
    distorted: bool,
    /// Rotation from the level frame (y along gravity, down) into the camera frame.
    level_to_camera: Option<Rotation3<f64>>,
    normalized: Vector<Point2d>,
    object: Vector<Point3d>,
    image: Vector<Point2d>,
    projected: Vector<Point2d>,
    rvecs: Vector<Mat>,
    tvecs: Vector<Mat>,
}

impl PnpSolver {
    /// A solver for the intrinsics (fx, fy, cx, cy in pixels) and distortion
    /// (k1, k2, p1, p2, k3) of `camera`.
    pub fn new(camera: &CameraConfig) -> opencv::Result<Self> {
        let camera_matrix = Mat::from_slice_2d(&[
            [camera.fx, 0.0, camera.cx],
            [0.0, camera.fy, camera.cy],
            [0.0, 0.0, 1.0],
        ])?;
        let distortion = Mat::from_slice_2d(&[camera.distortion])?;
        Ok(PnpSolver {
            camera_matrix,
            distortion,
            intrinsics: [camera.fx, camera.fy, camera.cx, camera.cy],
            distorted: camera.distortion.iter().any(|&k| k != 0.0),
            level_to_camera: None,
            normalized: Vector::with_capacity(4),
            object: Vector::with_capacity(4),
            image: Vector::with_capacity(4),
            projected: Vector::with_capacity(4),
            rvecs: Vector::new(),
            tvecs: Vector::new(),
        })
    }

    /// Sets the direction of gravity in the camera frame (x right, y down, z forward; any
    /// length, it is normalised) for the following solves, or `None` for unconstrained IPPE.
    /// A level camera has gravity `[0, 1, 0]`; on the robot it is the world's down vector
    /// rotated into the camera frame by the gimbal attitude at the frame's exposure
    /// (`R_camera_from_world * [0, 0, -1]` with a z-up world). A zero or non-finite vector
    /// clears it.
    pub fn set_gravity(&mut self, gravity_camera: Option<[f64; 3]>) {
        self.level_to_camera = gravity_camera.and_then(|g| {
            let g = Vector3::from(g);
            let n = g.norm();
            if !(n.is_finite() && n > 1e-9) {
                return None;
            }
            // The smallest rotation taking the level frame's down (+y) onto gravity; the yaw
            // search absorbs the free turn about gravity.
            Some(
                Rotation3::rotation_between(&Vector3::y(), &(g / n)).unwrap_or_else(|| {
                    Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
                }),
            )
        });
    }

    /// The gravity direction of the constrained solve (unit, camera frame), if set.
    pub fn gravity(&self) -> Option<[f64; 3]> {
        self.level_to_camera.map(|r| (r * Vector3::y()).into())
    }

    /// Solves the pose of a plate of `size` whose light-bar end points are `corners` (pixels;
    /// left top, left bottom, right bottom, right top). `None` when the solver finds no
    /// finite solution.
    ///
    /// IPPE yields two candidate poses; the one with the smaller reprojection error wins,
    /// unless both are within [`AMBIGUITY_RMS_PX`], in which case the one whose plate normal is
    /// closer to [`EXPECTED_NORMAL_ELEVATION_RAD`] wins. With gravity set, that pose only
    /// seeds the yaw search of the upright plate (see [`PnpSolver`]): yaw within
    /// ±[`YAW_SEARCH_HALF_RAD`] of IPPE's, dense then golden-section; for each yaw the
    /// translation minimising the reprojection error (linear least squares, then Gauss–Newton
    /// on the pixel residuals). The upright pose is reported unless its error exceeds IPPE's
    /// by [`CONSTRAINED_MAX_EXTRA_RMS_PX`].
    pub fn solve(
        &mut self,
        corners: &[[f32; 2]; 4],
        size: u8,
    ) -> opencv::Result<Option<PlatePose>> {
        let Some(ippe) = self.solve_ippe(corners, size)? else {
            return Ok(None);
        };
        let Some(level) = self.level_to_camera else {
            return Ok(Some(ippe));
        };
        let rays = self.normalized_rays(corners)?;
        let upright = solve_upright(
            &level,
            &plate_object_points(size),
            &rays,
            [self.intrinsics[0], self.intrinsics[1]],
            &ippe,
        );
        Ok(Some(match upright {
            Some(u)
                if u.reprojection_error_px
                    <= ippe.reprojection_error_px + CONSTRAINED_MAX_EXTRA_RMS_PX =>
            {
                u
            }
            _ => ippe,
        }))
    }

    /// The corners as normalised image coordinates (undistorted when the camera has
    /// distortion).
    fn normalized_rays(&mut self, corners: &[[f32; 2]; 4]) -> opencv::Result<[[f64; 2]; 4]> {
        let [fx, fy, cx, cy] = self.intrinsics;
        let mut out = [[0.0; 2]; 4];
        if self.distorted {
            calib3d::undistort_points_def(
                &self.image,
                &mut self.normalized,
                &self.camera_matrix,
                &self.distortion,
            )?;
            for (o, p) in out.iter_mut().zip(self.normalized.iter()) {
                *o = [p.x, p.y];
            }
        } else {
            for (o, c) in out.iter_mut().zip(corners) {
                *o = [(f64::from(c[0]) - cx) / fx, (f64::from(c[1]) - cy) / fy];
            }
        }
        Ok(out)
    }

    /// The IPPE pose (see [`PnpSolver::solve`]); fills `self.image` with the corners.
    fn solve_ippe(
        &mut self,
        corners: &[[f32; 2]; 4],
        size: u8,
    ) -> opencv::Result<Option<PlatePose>> {
        self.object.clear();
        for p in plate_object_points(size) {
            self.object.push(Point3d::new(p[0], p[1], p[2]));
        }
        self.image.clear();
        for c in corners {
            self.image
                .push(Point2d::new(f64::from(c[0]), f64::from(c[1])));
        }
        let found = ippe(
            &self.object,
            &self.image,
            (&self.camera_matrix, &self.distortion),
            &mut self.rvecs,
            &mut self.tvecs,
        )?
        .min(2);
        let mut poses = [None, None];
        for (k, slot) in poses.iter_mut().enumerate().take(found) {
            let rvec = self.rvecs.get(k)?;
            let tvec = self.tvecs.get(k)?;
            let r = vec3(&rvec)?;
            let t = vec3(&tvec)?;
            if !(r.iter().chain(t.iter()).all(|v| v.is_finite())) || t.z <= 0.0 {
                continue;
            }
            let sq = reprojection_sq(
                (&self.object, &self.image),
                (&rvec, &tvec),
                (&self.camera_matrix, &self.distortion),
                &mut self.projected,
            )?;
            *slot = Some(PlatePose {
                position: t,
                orientation: UnitQuaternion::from_scaled_axis(r),
                reprojection_error_px: (sq / 4.0).sqrt(),
            });
        }
        Ok(match poses {
            [Some(a), Some(b)] => Some(choose(a, b)),
            [a, b] => a.or(b),
        })
    }
}

/// The upright plate (see [`PnpSolver`]) of model points `object` seen along the normalised
/// rays `rays`, searched around the yaw of `seed`; `None` when no yaw gives a plate in front of
/// the camera. `focal` (fx, fy) turns normalised residuals into pixels.
fn solve_upright(
    level: &Rotation3<f64>,
    object: &[[f64; 3]; 4],
    rays: &[[f64; 2]; 4],
    focal: [f64; 2],
    seed: &PlatePose,
) -> Option<PlatePose> {
    let pitch = Rotation3::from_axis_angle(&Vector3::x_axis(), -PLATE_PITCH_RAD);
    let rotation = |yaw: f64| level * Rotation3::from_axis_angle(&Vector3::y_axis(), yaw) * pitch;
    // The seed's yaw: its plate normal (+z) in the level frame, about the level y axis.
    let n = level.inverse() * (seed.orientation * Vector3::z());
    let yaw0 = n.x.atan2(n.z);
    let cost = |yaw: f64| -> f64 {
        fit_translation(&rotation(yaw), object, rays, focal).map_or(f64::INFINITY, |(_, e)| e)
    };
    let steps = (YAW_SEARCH_HALF_RAD / YAW_SEARCH_STEP_RAD).ceil() as i32;
    let (mut best_yaw, mut best) = (yaw0, cost(yaw0));
    for k in -steps..=steps {
        let yaw = yaw0 + f64::from(k) * YAW_SEARCH_STEP_RAD;
        let c = cost(yaw);
        if c < best {
            (best_yaw, best) = (yaw, c);
        }
    }
    if !best.is_finite() {
        return None;
    }
    // Golden-section search within one step either side of the best sample.
    let inv_phi = (5f64.sqrt() - 1.0) / 2.0;
    let (mut a, mut b) = (
        best_yaw - YAW_SEARCH_STEP_RAD,
        best_yaw + YAW_SEARCH_STEP_RAD,
    );
    let mut x1 = b - inv_phi * (b - a);
    let mut x2 = a + inv_phi * (b - a);
    let (mut f1, mut f2) = (cost(x1), cost(x2));
    while b - a > 1e-4 {
        if f1 <= f2 {
            (b, x2, f2) = (x2, x1, f1);
            x1 = b - inv_phi * (b - a);
            f1 = cost(x1);
        } else {
            (a, x1, f1) = (x1, x2, f2);
            x2 = a + inv_phi * (b - a);
            f2 = cost(x2);
        }
    }
    let yaw = if f1.min(f2) < best {
        0.5 * (a + b)
    } else {
        best_yaw
    };
    let r = rotation(yaw);
    let (t, sq) = fit_translation(&r, object, rays, focal)?;
    Some(PlatePose {
        position: t,
        orientation: UnitQuaternion::from_rotation_matrix(&r),
        reprojection_error_px: (sq / 4.0).sqrt(),
    })
}

/// The translation that best places the model points `object` rotated by `r` on the
/// normalised rays, and the sum of squared pixel residuals there: the linear least-squares
/// solution of the projection equations, then Gauss–Newton on the pixel residuals. `None`
/// when the solution is degenerate or puts a point behind the camera.
fn fit_translation(
    r: &Rotation3<f64>,
    object: &[[f64; 3]; 4],
    rays: &[[f64; 2]; 4],
    focal: [f64; 2],
) -> Option<(Vector3<f64>, f64)> {
    let pts: [Vector3<f64>; 4] = object.map(|o| r * Vector3::from(o));
    // x (Z + tz) = X + tx  →  tx − x tz = x Z − X (and the same for y).
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for (p, m) in pts.iter().zip(rays) {
        for (axis, (coord, obs)) in [(p.x, m[0]), (p.y, m[1])].into_iter().enumerate() {
            let mut row = Vector3::zeros();
            row[axis] = 1.0;
            row.z = -obs;
            let rhs = obs * p.z - coord;
            ata += row * row.transpose();
            atb += row * rhs;
        }
    }
    let mut t = ata.lu().solve(&atb)?;
    let residuals = |t: &Vector3<f64>| -> Option<[f64; 8]> {
        let mut out = [0.0; 8];
        for (k, (p, m)) in pts.iter().zip(rays).enumerate() {
            let q = p + t;
            if q.z.is_nan() || q.z <= 1e-6 {
                return None;
            }
            out[2 * k] = focal[0] * (q.x / q.z - m[0]);
            out[2 * k + 1] = focal[1] * (q.y / q.z - m[1]);
        }
        Some(out)
    };
    for _ in 0..2 {
        let mut jtj = Matrix3::zeros();
        let mut jtr = Vector3::zeros();
        let res = residuals(&t)?;
        for (k, p) in pts.iter().enumerate() {
            let q = p + t;
            let iz = 1.0 / q.z;
            let jx = Vector3::new(focal[0] * iz, 0.0, -focal[0] * q.x * iz * iz);
            let jy = Vector3::new(0.0, focal[1] * iz, -focal[1] * q.y * iz * iz);
            jtj += jx * jx.transpose() + jy * jy.transpose();
            jtr += jx * res[2 * k] + jy * res[2 * k + 1];
        }
        let step = jtj.lu().solve(&jtr)?;
        t -= step;
    }
    let sq = residuals(&t)?.iter().map(|e| e * e).sum();
    t.iter().all(|v| v.is_finite()).then_some((t, sq))
}

/// Picks between the two IPPE solutions (see [`PnpSolver::solve`]).
fn choose(a: PlatePose, b: PlatePose) -> PlatePose {
    let (best, other) = if a.reprojection_error_px <= b.reprojection_error_px {
        (a, b)
    } else {
        (b, a)
    };
    if other.reprojection_error_px - best.reprojection_error_px > AMBIGUITY_RMS_PX {
        return best;
    }
    let tilt_error = |p: &PlatePose| {
        let n = p.orientation * Vector3::z();
        (n.y.clamp(-1.0, 1.0).asin() - EXPECTED_NORMAL_ELEVATION_RAD).abs()
    };
    if tilt_error(&other) < tilt_error(&best) {
        other
    } else {
        best
    }
}

/// Both IPPE poses (`rvecs`, `tvecs`, camera from object) of coplanar `object` points (z = 0,
/// metres) seen at `image` pixels through `(camera_matrix, distortion)`; how many were found.
pub(crate) fn ippe(
    object: &Vector<Point3d>,
    image: &Vector<Point2d>,
    (camera_matrix, distortion): (&Mat, &Mat),
    rvecs: &mut Vector<Mat>,
    tvecs: &mut Vector<Mat>,
) -> opencv::Result<usize> {
    let n = calib3d::solve_pnp_generic(
        object,
        image,
        camera_matrix,
        distortion,
        rvecs,
        tvecs,
        false,
        calib3d::SolvePnPMethod::SOLVEPNP_IPPE,
        &core::no_array(),
        &core::no_array(),
        &mut core::no_array(),
    )?;
    Ok((n.max(0) as usize).min(rvecs.len()))
}

/// Sum of squared pixel distances between `image` and the `object` points projected with the
/// pose (`rvec`, `tvec`) through `(camera_matrix, distortion)`; `projected` is scratch.
pub(crate) fn reprojection_sq(
    (object, image): (&Vector<Point3d>, &Vector<Point2d>),
    (rvec, tvec): (&Mat, &Mat),
    (camera_matrix, distortion): (&Mat, &Mat),
    projected: &mut Vector<Point2d>,
) -> opencv::Result<f64> {
    calib3d::project_points(
        object,
        rvec,
        tvec,
        camera_matrix,
        distortion,
        projected,
        &mut core::no_array(),
        0.0,
    )?;
    Ok(projected
        .iter()
        .zip(image.iter())
        .map(|(a, b)| (a.x - b.x).powi(2) + (a.y - b.y).powi(2))
        .sum())
}

/// Reads a 3×1 (or 1×3) f64 Mat.
pub(crate) fn vec3(mat: &Mat) -> opencv::Result<Vector3<f64>> {
    let d = mat.data_typed::<f64>()?;
    if d.len() < 3 {
        return Err(opencv::Error::new(
            core::StsBadSize,
            format!("expected a 3-vector, got {} values", d.len()),
        ));
    }
    Ok(Vector3::new(d[0], d[1], d[2]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::messages::plate_size;
    use nalgebra::{Point3, Rotation3};

    fn project(cam: &CameraConfig, p: &Point3<f64>) -> [f32; 2] {
        [
            (cam.fx * p.x / p.z + cam.cx) as f32,
            (cam.fy * p.y / p.z + cam.cy) as f32,
        ]
    }

    #[test]
    fn exact_projections_give_the_pose_within_a_millimetre() {
        let cam = CameraConfig::default();
        let mut solver = PnpSolver::new(&cam).unwrap();
        for (size, yaw_deg, t) in [
            (plate_size::SMALL, 0.0, [0.0, 0.1, 3.0]),
            (plate_size::SMALL, 35.0, [-0.4, 0.05, 2.0]),
            (plate_size::LARGE, -20.0, [0.3, -0.1, 5.0]),
        ] {
            let rot = Rotation3::from_axis_angle(&Vector3::y_axis(), f64::to_radians(yaw_deg))
                * Rotation3::from_axis_angle(&Vector3::x_axis(), -15f64.to_radians());
            let t = Vector3::from(t);
            let mut corners = [[0f32; 2]; 4];
            for (c, o) in corners.iter_mut().zip(plate_object_points(size)) {
                *c = project(&cam, &(rot * Point3::from(o) + t));
            }
            let pose = solver.solve(&corners, size).unwrap().unwrap();
            assert!(
                (pose.position - t).norm() < 1e-3,
                "{size} {yaw_deg}: {} vs {t}",
                pose.position
            );
            let angle = pose
                .orientation
                .angle_to(&UnitQuaternion::from_rotation_matrix(&rot));
            assert!(angle < 0.02, "{size} {yaw_deg}: {angle} rad");
            assert!(pose.reprojection_error_px < 0.01, "{pose:?}");
        }
    }

    /// Plate-to-camera rotation of an upright plate yawed by `yaw_deg` in the level frame
    /// `level` (level frame → camera).
    fn upright(level: &Rotation3<f64>, yaw_deg: f64) -> Rotation3<f64> {
        level
            * Rotation3::from_axis_angle(&Vector3::y_axis(), yaw_deg.to_radians())
            * Rotation3::from_axis_angle(&Vector3::x_axis(), -PLATE_PITCH_RAD)
    }

    /// Yaw of a plate normal about the level frame's y axis, degrees.
    fn level_yaw_deg(level: &Rotation3<f64>, q: &UnitQuaternion<f64>) -> f64 {
        let n = level.inverse() * (q * Vector3::z());
        n.x.atan2(n.z).to_degrees()
    }

    fn p95(v: &mut [f64]) -> f64 {
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * 0.95).round() as usize]
    }

    /// Yaw and relative distance errors (degrees, fraction) of the constrained and of the plain
    /// IPPE solve over random upright plates: yaw −70…70°, 1–8 m, Gaussian pixel noise of
    /// 0.2–0.5 px per coordinate, seen by a camera whose gravity is `gravity`.
    fn error_spread(gravity: [f64; 3], n: usize) -> [Vec<f64>; 4] {
        let cam = CameraConfig::default();
        let mut constrained = PnpSolver::new(&cam).unwrap();
        constrained.set_gravity(Some(gravity));
        let mut plain = PnpSolver::new(&cam).unwrap();
        let level = constrained.level_to_camera.unwrap();
        let mut rng = hawkeye_shared::rng::SplitMix64(7);
        let mut out: [Vec<f64>; 4] = Default::default();
        for i in 0..n {
            let size = if i % 3 == 0 {
                plate_size::LARGE
            } else {
                plate_size::SMALL
            };
            let yaw = rng.range(-70.0, 70.0);
            let distance = rng.range(1.0, 8.0);
            let noise = rng.range(0.2, 0.5);
            // Somewhere in the middle two thirds of the image.
            let u = rng.range(cam.width as f64 / 6.0, cam.width as f64 * 5.0 / 6.0);
            let v = rng.range(cam.height as f64 / 6.0, cam.height as f64 * 5.0 / 6.0);
            let ray = Vector3::new((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 1.0).normalize();
            let t = ray * distance;
            let rot = upright(&level, yaw);
            let mut corners = [[0f32; 2]; 4];
            for (c, o) in corners.iter_mut().zip(plate_object_points(size)) {
                let px = project(&cam, &(rot * Point3::from(o) + t));
                *c = [
                    px[0] + (rng.gaussian() * noise) as f32,
                    px[1] + (rng.gaussian() * noise) as f32,
                ];
            }
            let truth_yaw = level_yaw_deg(&level, &UnitQuaternion::from_rotation_matrix(&rot));
            for (k, solver) in [&mut constrained, &mut plain].into_iter().enumerate() {
                let pose = solver.solve(&corners, size).unwrap().unwrap();
                let mut e = (level_yaw_deg(&level, &pose.orientation) - truth_yaw).abs();
                if e > 180.0 {
                    e = 360.0 - e;
                }
                out[2 * k].push(e);
                out[2 * k + 1].push((pose.position.norm() - distance).abs() / distance);
            }
        }
        out
    }

    #[test]
    fn with_gravity_the_yaw_ambiguity_is_resolved_on_noisy_projections() {
        let [mut yaw, mut dist, mut ippe_yaw, mut ippe_dist] = error_spread([0.0, 1.0, 0.0], 600);
        let (y, d, iy, id) = (
            p95(&mut yaw),
            p95(&mut dist),
            p95(&mut ippe_yaw),
            p95(&mut ippe_dist),
        );
        assert!(y < 8.0, "constrained yaw p95 {y}° (IPPE {iy}°)");
        // IPPE here already prefers the backward-leaning of its two solutions.
        assert!(y < 0.75 * iy, "constrained yaw p95 {y}° vs IPPE {iy}°");
        assert!(d < 0.04, "constrained distance p95 {d} (IPPE {id})");
        assert!(d <= id * 1.05, "constrained distance p95 {d} vs IPPE {id}");
        // No flipped solution: the worst constrained yaw error stays far from a mirror pose.
        let worst = yaw.last().copied().unwrap_or_default();
        assert!(worst < 25.0, "worst constrained yaw error {worst}°");
    }

    #[test]
    fn gravity_of_a_tilted_camera_is_followed() {
        // Camera pitched down 20° and rolled 10°: gravity is no longer camera +y.
        let cam_from_level = Rotation3::from_axis_angle(&Vector3::z_axis(), 10f64.to_radians())
            * Rotation3::from_axis_angle(&Vector3::x_axis(), -20f64.to_radians());
        let g: [f64; 3] = (cam_from_level * Vector3::y()).into();
        let [mut yaw, mut dist, mut ippe_yaw, _] = error_spread(g, 300);
        let (y, d, iy) = (p95(&mut yaw), p95(&mut dist), p95(&mut ippe_yaw));
        assert!(y < 8.0 && y < 0.75 * iy, "yaw p95 {y}° vs IPPE {iy}°");
        assert!(d < 0.04, "distance p95 {d}");
    }

    #[test]
    fn exact_upright_projections_give_the_pose_and_gravity_can_be_cleared() {
        let cam = CameraConfig::default();
        let mut solver = PnpSolver::new(&cam).unwrap();
        solver.set_gravity(Some([0.0, 2.0, 0.0]));
        let g = solver.gravity().unwrap();
        assert!((g[1] - 1.0).abs() < 1e-12 && g[0].abs() < 1e-12, "{g:?}");
        let level = solver.level_to_camera.unwrap();
        for (yaw, t) in [
            (0.0, [0.0, 0.1, 6.0]),
            (-65.0, [0.5, -0.2, 2.0]),
            (40.0, [-1.0, 0.3, 7.5]),
        ] {
            let rot = upright(&level, yaw);
            let t = Vector3::from(t);
            let mut corners = [[0f32; 2]; 4];
            for (c, o) in corners
                .iter_mut()
                .zip(plate_object_points(plate_size::SMALL))
            {
                *c = project(&cam, &(rot * Point3::from(o) + t));
            }
            let pose = solver.solve(&corners, plate_size::SMALL).unwrap().unwrap();
            assert!(
                (pose.position - t).norm() < 2e-3 * t.norm(),
                "{yaw}: {}",
                pose.position
            );
            let angle = pose
                .orientation
                .angle_to(&UnitQuaternion::from_rotation_matrix(&rot));
            assert!(
                angle.to_degrees() < 0.5,
                "{yaw}: {} deg",
                angle.to_degrees()
            );
            assert!(pose.reprojection_error_px < 0.05, "{pose:?}");
        }
        solver.set_gravity(Some([0.0, 0.0, 0.0]));
        assert!(solver.gravity().is_none());
        solver.set_gravity(Some([f64::NAN, 1.0, 0.0]));
        assert!(solver.gravity().is_none());
    }

    #[test]
    fn a_plate_that_is_not_upright_keeps_the_ippe_pose() {
        // Rolled 30° against gravity: no upright plate fits, so IPPE's pose is reported.
        let cam = CameraConfig::default();
        let mut solver = PnpSolver::new(&cam).unwrap();
        solver.set_gravity(Some([0.0, 1.0, 0.0]));
        let rot = Rotation3::from_axis_angle(&Vector3::z_axis(), 30f64.to_radians())
            * Rotation3::from_axis_angle(&Vector3::x_axis(), -PLATE_PITCH_RAD);
        let t = Vector3::new(0.1, 0.0, 2.0);
        let mut corners = [[0f32; 2]; 4];
        for (c, o) in corners
            .iter_mut()
            .zip(plate_object_points(plate_size::SMALL))
        {
            *c = project(&cam, &(rot * Point3::from(o) + t));
        }
        let pose = solver.solve(&corners, plate_size::SMALL).unwrap().unwrap();
        let angle = pose
            .orientation
            .angle_to(&UnitQuaternion::from_rotation_matrix(&rot));
        assert!(angle < 0.02, "{angle} rad");
        assert!(pose.reprojection_error_px < 0.05, "{pose:?}");
    }

    #[test]
    fn ambiguous_solutions_prefer_the_backward_lean_and_clear_ones_the_smaller_error() {
        let pose = |pitch_deg: f64, err: f64| PlatePose {
            position: Vector3::new(0.0, 0.0, 5.0),
            orientation: UnitQuaternion::from_axis_angle(
                &Vector3::x_axis(),
                -f64::to_radians(pitch_deg),
            ),
            reprojection_error_px: err,
        };
        let lean_back = pose(15.0, 0.3);
        let lean_forward = pose(-12.0, 0.1);
        // Within the ambiguity margin: the nominal lean wins despite its larger error.
        assert_eq!(choose(lean_forward, lean_back), lean_back);
        assert_eq!(choose(lean_back, lean_forward), lean_back);
        // A clearly better fit wins regardless of the prior.
        let clear = pose(-12.0, 0.01);
        let poor = pose(15.0, 0.01 + AMBIGUITY_RMS_PX + 0.1);
        assert_eq!(choose(poor, clear), clear);
    }
}
