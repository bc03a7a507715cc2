//! The board's pose in one view (board → camera, metres) from its found points and a solved
//! camera: OpenCV's `solvePnP` (IPPE, the planar solver) refined by Levenberg–Marquardt
//! (`solvePnPRefineLM`), with the RMS reprojection error of the fit in pixels.

use crate::board::Pattern;
use crate::solve::Intrinsics;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use opencv::calib3d;
use opencv::core::{Mat, Point2f, TermCriteria, TermCriteria_Type, Vector, CV_64F};
use opencv::prelude::*;

/// A board pose that could not be solved.
#[derive(Debug, thiserror::Error)]
pub enum PoseError {
    /// The points do not match the board.
    #[error("{got} points, the board has {expected}")]
    PointCount {
        /// Points given.
        got: usize,
        /// Points of the pattern.
        expected: usize,
    },
    /// OpenCV found no pose.
    #[error("solvePnP found no board pose")]
    NoPose,
    /// OpenCV failed.
    #[error("opencv: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// The camera matrix and distortion of `cam` as OpenCV wants them.
pub(crate) fn camera_mats(cam: &Intrinsics) -> opencv::Result<(Mat, Mat)> {
    let mut k = Mat::new_rows_cols_with_default(3, 3, CV_64F, 0.0.into())?;
    *k.at_2d_mut::<f64>(0, 0)? = cam.fx;
    *k.at_2d_mut::<f64>(1, 1)? = cam.fy;
    *k.at_2d_mut::<f64>(0, 2)? = cam.cx;
    *k.at_2d_mut::<f64>(1, 2)? = cam.cy;
    *k.at_2d_mut::<f64>(2, 2)? = 1.0;
    let mut d = Mat::new_rows_cols_with_default(1, 5, CV_64F, 0.0.into())?;
    for (i, c) in cam.dist.iter().enumerate() {
        *d.at_2d_mut::<f64>(0, i as i32)? = *c;
    }
    Ok((k, d))
}

/// Board → camera for the board `pattern` found at `points` (pixels, in the order of
/// [`Pattern::object_points`]) by camera `cam`, and the fit's RMS reprojection error (pixels).
pub fn board_pose(
    points: &[[f32; 2]],
    pattern: &Pattern,
    cam: &Intrinsics,
) -> Result<(Isometry3<f64>, f64), PoseError> {
    if points.len() != pattern.points() {
        return Err(PoseError::PointCount {
            got: points.len(),
            expected: pattern.points(),
        });
    }
    let object = pattern.object_points_cv();
    let image: Vector<Point2f> = points.iter().map(|p| Point2f::new(p[0], p[1])).collect();
    let (k, d) = camera_mats(cam)?;
    let mut rvec = Mat::default();
    let mut tvec = Mat::default();
    let found = calib3d::solve_pnp(
        &object,
        &image,
        &k,
        &d,
        &mut rvec,
        &mut tvec,
        false,
        calib3d::SOLVEPNP_IPPE,
    )?;
    if !found {
        return Err(PoseError::NoPose);
    }
    let criteria = TermCriteria::new(
        TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
        50,
        f64::EPSILON,
    )?;
    calib3d::solve_pnp_refine_lm(&object, &image, &k, &d, &mut rvec, &mut tvec, criteria)?;
    let mut projected = Vector::<Point2f>::new();
    calib3d::project_points_def(&object, &rvec, &tvec, &k, &d, &mut projected)?;
    let sq: f64 = image
        .iter()
        .zip(projected.iter())
        .map(|(a, b)| f64::from(a.x - b.x).powi(2) + f64::from(a.y - b.y).powi(2))
        .sum();
    let rms = (sq / image.len() as f64).sqrt();
    let mut rmat = Mat::default();
    calib3d::rodrigues(&rvec, &mut rmat, &mut opencv::core::no_array())?;
    let mut m = Matrix3::zeros();
    for i in 0..3 {
        for j in 0..3 {
            m[(i, j)] = *rmat.at_2d::<f64>(i as i32, j as i32)?;
        }
    }
    let t = Vector3::new(
        *tvec.at_2d::<f64>(0, 0)?,
        *tvec.at_2d::<f64>(1, 0)?,
        *tvec.at_2d::<f64>(2, 0)?,
    );
    let pose = Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&m)),
    );
    Ok((pose, rms))
}
