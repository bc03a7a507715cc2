//! Plate pose from the four light-bar end points (perspective-n-point, IPPE).
//!
//! Plate frame: x right, y down, z into the plate, metres, origin at the plate centre; the
//! light-bar end points are at x = ±w/2, y = ±L/2, z = 0 (w = [`plate_width_m`],
//! L = [`LIGHT_BAR_LENGTH_M`]). Camera frame: x right, y down, z forward, metres. Image points
//! are pixels (OpenCV convention).

use hawkeye_shared::config::CameraConfig;
use hawkeye_shared::frames::{plate_width_m, LIGHT_BAR_LENGTH_M, PLATE_PITCH_RAD};
use nalgebra::{UnitQuaternion, Vector3};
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

/// PnP solver for one camera; owns the camera matrix and scratch buffers.
pub struct PnpSolver {
    camera_matrix: Mat,
    distortion: Mat,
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
            object: Vector::with_capacity(4),
            image: Vector::with_capacity(4),
            projected: Vector::with_capacity(4),
            rvecs: Vector::new(),
            tvecs: Vector::new(),
        })
    }

    /// Solves the pose of a plate of `size` whose light-bar end points are `corners` (pixels;
    /// left top, left bottom, right bottom, right top). `None` when the solver finds no
    /// finite solution.
    ///
    /// IPPE yields two candidate poses; the one with the smaller reprojection error wins,
    /// unless both are within [`AMBIGUITY_RMS_PX`], in which case the one whose plate normal is
    /// closer to [`EXPECTED_NORMAL_ELEVATION_RAD`] wins.
    pub fn solve(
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
        let n = calib3d::solve_pnp_generic(
            &self.object,
            &self.image,
            &self.camera_matrix,
            &self.distortion,
            &mut self.rvecs,
            &mut self.tvecs,
            false,
            calib3d::SolvePnPMethod::SOLVEPNP_IPPE,
            &core::no_array(),
            &core::no_array(),
            &mut core::no_array(),
        )?;
        let mut poses = [None, None];
        let found = (n.max(0) as usize).min(2);
        for (k, slot) in poses.iter_mut().enumerate().take(found) {
            let rvec = self.rvecs.get(k)?;
            let tvec = self.tvecs.get(k)?;
            let r = vec3(&rvec)?;
            let t = vec3(&tvec)?;
            if !(r.iter().chain(t.iter()).all(|v| v.is_finite())) || t.z <= 0.0 {
                continue;
            }
            calib3d::project_points(
                &self.object,
                &rvec,
                &tvec,
                &self.camera_matrix,
                &self.distortion,
                &mut self.projected,
                &mut core::no_array(),
                0.0,
            )?;
            let sq: f64 = self
                .projected
                .iter()
                .zip(self.image.iter())
                .map(|(a, b)| (a.x - b.x).powi(2) + (a.y - b.y).powi(2))
                .sum();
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

/// Reads a 3×1 (or 1×3) f64 Mat.
pub(crate) fn vec3(m: &Mat) -> opencv::Result<Vector3<f64>> {
    let d = m.data_typed::<f64>()?;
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
