//! Hand-eye calibration, eye-in-hand: the camera's pose on the gimbal from pairs of (gimbal
//! attitude, board pose) taken while the gimbal moves and the board stays put.
//!
//! Frames: **board** (x along a row of the pattern, y down the rows, z into the board, metres;
//! [`crate::board`]), **camera** (x right, y down, z forward, OpenCV), **gimbal** (the
//! "gripper": x along the barrel, y left, z up, origin at the rotation centre) and **base**
//! (fixed to the chassis). Each pair holds `gimbal → base` (the IMU attitude; its translation is
//! zero on a gimbal) and `board → camera` (PnP). The unknown is X = `camera → gimbal`. With the
//! board fixed in the base frame, every pair predicts the same `board → base`:
//!
//! ```text
//! T_gb(i) · X · T_tc(i) = T_gb(j) · X · T_tc(j)   ⇒   A X = X B,
//! A = T_gb(j)⁻¹ T_gb(i) (a gimbal motion), B = T_tc(j) T_tc(i)⁻¹ (the camera's motion)
//! ```
//!
//! solved by OpenCV's `calibrateHandEye` with each of its five methods (Tsai–Lenz, Park–Martin,
//! Horaud–Dornaika, Andreff, Daniilidis), which use every pair of poses as a motion.
//!
//! Before solving, poses are screened: one taken while the gimbal turned faster than
//! [`HandEyeOptions::max_rate_rad_s`] (blur, and an attitude that does not match the exposure
//! instant), one whose PnP fits worse than [`HandEyeOptions::max_reproj_px`], and one within
//! [`HandEyeOptions::min_step_deg`] of a pose already kept (a motion that small is all noise)
//! are rejected and named. The kept poses must then move enough about two axes: the largest
//! rotation between two of them must reach [`HandEyeOptions::min_motion_deg`], and the RMS
//! rotation about the second principal axis of all motions (the rotation vectors' scatter)
//! [`HandEyeOptions::min_second_axis_deg`]; otherwise the error says which motion is missing
//! (a gimbal only yawed needs pitch, and the other way round).
//!
//! The methods are compared on a held-back consistency residual: the poses are split into
//! [`HandEyeOptions::folds`] folds; for each fold X is solved from the other poses, the board's
//! pose in the base frame is averaged over them, and each held-back pose predicts it again. The
//! spread of those predictions (position in mm, orientation in degrees) is what a wrong X shows
//! as on the robot: a target that moves when the gimbal does. The best method has the smallest
//! held-back position RMS; every method's final X is solved from all kept poses.

use nalgebra::{
    Isometry3, Matrix3, Rotation3, SymmetricEigen, Translation3, UnitQuaternion, Vector3,
};
use opencv::calib3d;
use opencv::core::{Mat, Vector, CV_64F};
use opencv::prelude::*;
use serde::Serialize;
use std::fmt;

/// One capture: where the gimbal pointed and where the board was seen.
#[derive(Debug, Clone, PartialEq)]
pub struct Pair {
    /// Its name in reports (image file or frame number).
    pub name: String,
    /// Gimbal → base at the exposure instant (the IMU attitude; translation zero on a
    /// gimbal), metres.
    pub gimbal_to_base: Isometry3<f64>,
    /// Board → camera (PnP), metres.
    pub board_to_camera: Isometry3<f64>,
    /// Gimbal angular rate at the exposure, rad/s, when known.
    pub rate_rad_s: Option<f64>,
    /// RMS reprojection error of the board pose, pixels, when known.
    pub reproj_rms_px: Option<f64>,
}

impl Pair {
    /// The board's pose in the base frame (board → base) this pair predicts with
    /// `camera_to_gimbal`.
    pub fn board_to_base(&self, camera_to_gimbal: &Isometry3<f64>) -> Isometry3<f64> {
        self.gimbal_to_base * camera_to_gimbal * self.board_to_camera
    }
}

/// One of OpenCV's hand-eye methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Tsai and Lenz, 1989 (OpenCV's default; separable, rotation first).
    Tsai,
    /// Park and Martin, 1994 (rotation on the Lie algebra, least squares).
    Park,
    /// Horaud and Dornaika, 1995 (quaternions, rotation first).
    Horaud,
    /// Andreff, Horaud and Espiau, 1999 (linear, rotation and translation together).
    Andreff,
    /// Daniilidis, 1998 (dual quaternions, rotation and translation together).
    Daniilidis,
}

impl Method {
    /// All five, in OpenCV's order.
    pub const ALL: [Method; 5] = [
        Method::Tsai,
        Method::Park,
        Method::Horaud,
        Method::Andreff,
        Method::Daniilidis,
    ];

    /// Its name in reports and on the command line (lower case).
    pub fn name(self) -> &'static str {
        match self {
            Method::Tsai => "tsai",
            Method::Park => "park",
            Method::Horaud => "horaud",
            Method::Andreff => "andreff",
            Method::Daniilidis => "daniilidis",
        }
    }

    fn cv(self) -> calib3d::HandEyeCalibrationMethod {
        use calib3d::HandEyeCalibrationMethod as M;
        match self {
            Method::Tsai => M::CALIB_HAND_EYE_TSAI,
            Method::Park => M::CALIB_HAND_EYE_PARK,
            Method::Horaud => M::CALIB_HAND_EYE_HORAUD,
            Method::Andreff => M::CALIB_HAND_EYE_ANDREFF,
            Method::Daniilidis => M::CALIB_HAND_EYE_DANIILIDIS,
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Screening and comparison settings. Each field's default is in its doc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandEyeOptions {
    /// Fewest kept poses to solve from. Default: 6.
    pub min_poses: usize,
    /// A pose whose gimbal turned faster than this is rejected (blur), rad/s. Default: 0.2.
    pub max_rate_rad_s: f64,
    /// A pose whose PnP RMS error exceeds this is rejected, pixels. Default: 1.0.
    pub max_reproj_px: f64,
    /// A pose within this rotation of a pose already kept is rejected, degrees. Default: 1.0.
    pub min_step_deg: f64,
    /// The largest rotation between two kept poses must reach this, degrees. Default: 8.
    pub min_motion_deg: f64,
    /// RMS rotation about the motions' second principal axis must reach this, degrees.
    /// Default: 2.
    pub min_second_axis_deg: f64,
    /// Folds of the held-back residual (at most the number of poses / 3). Default: 5.
    pub folds: usize,
}

impl Default for HandEyeOptions {
    fn default() -> Self {
        HandEyeOptions {
            min_poses: 6,
            max_rate_rad_s: 0.2,
            max_reproj_px: 1.0,
            min_step_deg: 1.0,
            min_motion_deg: 8.0,
            min_second_axis_deg: 2.0,
            folds: 5,
        }
    }
}

/// A pose left out, and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Rejected {
    /// The pose's name.
    pub name: String,
    /// Why, in words.
    pub why: String,
}

/// The spread of held-back predictions of the board's pose in the base frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Residual {
    /// Held-back poses.
    pub poses: usize,
    /// RMS distance of a predicted board position from the other poses' mean, millimetres.
    pub position_rms_mm: f64,
    /// 95th percentile of that distance, millimetres.
    pub position_p95_mm: f64,
    /// RMS angle of a predicted board orientation from the other poses' mean, degrees.
    pub rotation_rms_deg: f64,
}

/// One method's result.
#[derive(Debug, Clone, PartialEq)]
pub struct MethodResult {
    /// The method.
    pub method: Method,
    /// Camera → gimbal solved from all kept poses, metres.
    pub camera_to_gimbal: Isometry3<f64>,
    /// Its held-back residual.
    pub held_back: Residual,
}

/// A hand-eye calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct HandEye {
    /// Names of the kept poses, in input order.
    pub kept: Vec<String>,
    /// Poses left out.
    pub rejected: Vec<Rejected>,
    /// Each method that solved, in OpenCV's order.
    pub methods: Vec<MethodResult>,
    /// Methods that failed, with OpenCV's message.
    pub failed: Vec<(Method, String)>,
    /// The method with the smallest held-back position RMS.
    pub best: Method,
}

impl HandEye {
    /// The best method's result.
    pub fn best(&self) -> &MethodResult {
        self.methods
            .iter()
            .find(|m| m.method == self.best)
            .expect("best is one of the methods")
    }
}

/// A hand-eye calibration that could not be done.
#[derive(Debug, thiserror::Error)]
pub enum HandEyeError {
    /// Too few poses left after screening.
    #[error("{kept} usable poses ({given} given, {rejected} rejected: {reasons}); hand-eye needs at least {needed}: capture more, the gimbal still at each, at attitudes at least {step_deg}° apart in yaw and pitch")]
    TooFewPoses {
        /// Poses given.
        given: usize,
        /// Poses rejected.
        rejected: usize,
        /// Poses kept.
        kept: usize,
        /// Needed ([`HandEyeOptions::min_poses`], at least 3).
        needed: usize,
        /// The rejections' reasons, summarised.
        reasons: String,
        /// [`HandEyeOptions::min_step_deg`].
        step_deg: f64,
    },
    /// The gimbal did not move enough.
    #[error("the largest rotation between two poses is {largest_deg:.2}°, at least {needed_deg}° is needed: sweep the gimbal further in both yaw and pitch")]
    MotionTooSmall {
        /// Largest rotation between two kept poses, degrees.
        largest_deg: f64,
        /// [`HandEyeOptions::min_motion_deg`].
        needed_deg: f64,
    },
    /// All motions turn about (nearly) one axis: X is not determined.
    #[error("all motions turn about one axis ({moved}, base-frame axis [{:.2}, {:.2}, {:.2}]; {second_deg:.2}° RMS about any other, at least {needed_deg}° is needed): {missing}", axis[0], axis[1], axis[2])]
    OneAxis {
        /// The motion there is ("yaw", "pitch", or "one tilted axis").
        moved: &'static str,
        /// What to add, in words.
        missing: &'static str,
        /// The common axis, base frame (unit).
        axis: [f64; 3],
        /// RMS rotation about the second principal axis, degrees.
        second_deg: f64,
        /// [`HandEyeOptions::min_second_axis_deg`].
        needed_deg: f64,
    },
    /// A pose is not finite.
    #[error("pose {name}: not a finite rotation and translation")]
    NotFinite {
        /// The pose.
        name: String,
    },
    /// Every method failed.
    #[error("every hand-eye method failed; the first: {0}")]
    AllFailed(String),
    /// OpenCV failed.
    #[error("opencv: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// Screens `pairs`, solves X with every method and compares them on the held-back residual.
pub fn calibrate(pairs: &[Pair], options: &HandEyeOptions) -> Result<HandEye, HandEyeError> {
    for p in pairs {
        if !finite(&p.gimbal_to_base) || !finite(&p.board_to_camera) {
            return Err(HandEyeError::NotFinite {
                name: p.name.clone(),
            });
        }
    }
    let (kept, rejected) = screen(pairs, options);
    let needed = options.min_poses.max(3);
    if kept.len() < needed {
        return Err(HandEyeError::TooFewPoses {
            given: pairs.len(),
            rejected: rejected.len(),
            kept: kept.len(),
            needed,
            reasons: summarise(&rejected),
            step_deg: options.min_step_deg,
        });
    }
    check_motion(&kept, options)?;
    let mut methods = Vec::new();
    let mut failed = Vec::new();
    for method in Method::ALL {
        match solve_and_score(&kept, method, options.folds) {
            Ok(m) => methods.push(m),
            Err(e) => {
                tracing::warn!("hand-eye {method}: {e}");
                failed.push((method, e.to_string()));
            }
        }
    }
    let best = methods
        .iter()
        .min_by(|a, b| {
            a.held_back
                .position_rms_mm
                .total_cmp(&b.held_back.position_rms_mm)
        })
        .map(|m| m.method)
        .ok_or_else(|| {
            HandEyeError::AllFailed(failed.first().map(|f| f.1.clone()).unwrap_or_default())
        })?;
    Ok(HandEye {
        kept: kept.iter().map(|p| p.name.clone()).collect(),
        rejected,
        methods,
        failed,
        best,
    })
}

fn finite(t: &Isometry3<f64>) -> bool {
    t.translation.vector.iter().all(|v| v.is_finite())
        && t.rotation.coords.iter().all(|v| v.is_finite())
}

fn summarise(rejected: &[Rejected]) -> String {
    if rejected.is_empty() {
        return "none".into();
    }
    let mut counts: Vec<(String, usize)> = Vec::new();
    for r in rejected {
        let kind = r.why.split(':').next().unwrap_or(&r.why).to_string();
        match counts.iter_mut().find(|(k, _)| *k == kind) {
            Some((_, n)) => *n += 1,
            None => counts.push((kind, 1)),
        }
    }
    counts
        .iter()
        .map(|(k, n)| format!("{n} {k}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Keeps the poses that are sharp, well fitted and not near-duplicates (see the module doc).
pub fn screen<'a>(pairs: &'a [Pair], options: &HandEyeOptions) -> (Vec<&'a Pair>, Vec<Rejected>) {
    let mut kept: Vec<&Pair> = Vec::new();
    let mut rejected = Vec::new();
    for p in pairs {
        let why = if let Some(rate) = p.rate_rad_s.filter(|r| *r > options.max_rate_rad_s) {
            Some(format!(
                "moving: the gimbal turned at {rate:.3} rad/s, more than {} (blur; hold it still)",
                options.max_rate_rad_s
            ))
        } else if let Some(rms) = p.reproj_rms_px.filter(|r| *r > options.max_reproj_px) {
            Some(format!(
                "badly fitted: the board pose fits to {rms:.2} px RMS, more than {}",
                options.max_reproj_px
            ))
        } else {
            kept.iter()
                .map(|k| {
                    let d = k
                        .gimbal_to_base
                        .rotation
                        .angle_to(&p.gimbal_to_base.rotation);
                    (k, d.to_degrees())
                })
                .find(|(_, d)| *d < options.min_step_deg)
                .map(|(k, d)| {
                    format!(
                        "near-duplicate: {d:.2}° from {}, less than {}°",
                        k.name, options.min_step_deg
                    )
                })
        };
        match why {
            Some(why) => {
                tracing::info!("pose {} rejected: {why}", p.name);
                rejected.push(Rejected {
                    name: p.name.clone(),
                    why,
                });
            }
            None => kept.push(p),
        }
    }
    (kept, rejected)
}

/// Checks that the kept poses move enough about two axes (see the module doc).
pub fn check_motion(kept: &[&Pair], options: &HandEyeOptions) -> Result<(), HandEyeError> {
    let mut scatter = Matrix3::zeros();
    let mut largest: f64 = 0.0;
    let mut motions = 0usize;
    for (i, a) in kept.iter().enumerate() {
        for b in &kept[i + 1..] {
            // The motion in the base frame: R_b · R_a⁻¹.
            let m = b.gimbal_to_base.rotation * a.gimbal_to_base.rotation.inverse();
            let w = m.scaled_axis();
            largest = largest.max(w.norm());
            scatter += w * w.transpose();
            motions += 1;
        }
    }
    let largest_deg = largest.to_degrees();
    if largest_deg < options.min_motion_deg {
        return Err(HandEyeError::MotionTooSmall {
            largest_deg,
            needed_deg: options.min_motion_deg,
        });
    }
    let eig = SymmetricEigen::new(scatter);
    let mut order: Vec<usize> = (0..3).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
    let second_deg = (eig.eigenvalues[order[1]].max(0.0) / motions.max(1) as f64)
        .sqrt()
        .to_degrees();
    if second_deg < options.min_second_axis_deg {
        let axis: Vector3<f64> = eig.eigenvectors.column(order[0]).into_owned();
        let axis = if axis.z < 0.0 { -axis } else { axis };
        let vertical = axis.z.abs();
        let (moved, missing) = if vertical > 30f64.to_radians().cos() {
            (
                "yaw",
                "pitch the gimbal up and down too, at several yaw angles",
            )
        } else if vertical < 30f64.to_radians().sin() {
            (
                "pitch",
                "yaw the gimbal left and right too, at several pitch angles",
            )
        } else {
            (
                "one tilted axis",
                "move the gimbal in yaw and in pitch independently",
            )
        };
        return Err(HandEyeError::OneAxis {
            moved,
            missing,
            axis: [axis.x, axis.y, axis.z],
            second_deg,
            needed_deg: options.min_second_axis_deg,
        });
    }
    Ok(())
}

/// X (camera → gimbal) from `pairs` by `method`.
pub fn solve(pairs: &[&Pair], method: Method) -> Result<Isometry3<f64>, opencv::Error> {
    let mut r_gb = Vector::<Mat>::new();
    let mut t_gb = Vector::<Mat>::new();
    let mut r_tc = Vector::<Mat>::new();
    let mut t_tc = Vector::<Mat>::new();
    for p in pairs {
        r_gb.push(rot_mat(&p.gimbal_to_base.rotation)?);
        t_gb.push(vec_mat(&p.gimbal_to_base.translation.vector)?);
        r_tc.push(rot_mat(&p.board_to_camera.rotation)?);
        t_tc.push(vec_mat(&p.board_to_camera.translation.vector)?);
    }
    let mut r = Mat::default();
    let mut t = Mat::default();
    let solved =
        calib3d::calibrate_hand_eye(&r_gb, &t_gb, &r_tc, &t_tc, &mut r, &mut t, method.cv());
    if method == Method::Andreff && solved.is_err() && pure_rotation(pairs) {
        // OpenCV solves Andreff's rotation and translation as one linear system whose right
        // side is the gimbal's translations: all zero on a gimbal, so it finds the trivial
        // solution (and refuses it: "determinant(R) is null"). The same equations solved in
        // two steps, rotation from their null space first, are not degenerate.
        tracing::debug!(
            "andreff: OpenCV's one-step solve is degenerate for a pure rotation; two steps"
        );
        return andreff_two_step(pairs);
    }
    solved?;
    let at = |m: &Mat, i: i32, j: i32| m.at_2d::<f64>(i, j).copied();
    let mut m = Matrix3::zeros();
    for i in 0..3 {
        for j in 0..3 {
            m[(i, j)] = at(&r, i as i32, j as i32)?;
        }
    }
    let v = Vector3::new(at(&t, 0, 0)?, at(&t, 1, 0)?, at(&t, 2, 0)?);
    let iso = Isometry3::from_parts(
        Translation3::from(v),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&m)),
    );
    if !finite(&iso) {
        return Err(opencv::Error::new(
            opencv::core::StsError,
            format!("{method} gave a non-finite result"),
        ));
    }
    Ok(iso)
}

/// Whether every gimbal pose has (nearly) no translation: a gimbal, not an arm.
fn pure_rotation(pairs: &[&Pair]) -> bool {
    pairs
        .iter()
        .all(|p| p.gimbal_to_base.translation.vector.norm() < 1e-9)
}

/// Andreff's linear equations solved in two steps: with each motion (Hg = T_gb(j)⁻¹ T_gb(i),
/// Hc = T_tc(j) T_tc(i)⁻¹), vec(R) (row-major) is the null vector of the stacked
/// (I₉ − Rg ⊗ Rc), made a rotation (sign and nearest orthogonal matrix); then t solves the
/// stacked (Rg − I) t = R tc − tg in least squares.
fn andreff_two_step(pairs: &[&Pair]) -> Result<Isometry3<f64>, opencv::Error> {
    use nalgebra::{SMatrix, SVector};
    let mut normal = SMatrix::<f64, 9, 9>::zeros();
    let mut motions = Vec::new();
    for (i, a) in pairs.iter().enumerate() {
        for b in &pairs[i + 1..] {
            let hg = b.gimbal_to_base.inverse() * a.gimbal_to_base;
            let hc = b.board_to_camera * a.board_to_camera.inverse();
            let (rg, rc) = (
                hg.rotation.to_rotation_matrix(),
                hc.rotation.to_rotation_matrix(),
            );
            let mut k = SMatrix::<f64, 9, 9>::identity();
            for r in 0..9 {
                for c in 0..9 {
                    k[(r, c)] -= rg[(r / 3, c / 3)] * rc[(r % 3, c % 3)];
                }
            }
            normal += k.transpose() * k;
            motions.push((hg, hc));
        }
    }
    let eig = SymmetricEigen::new(normal);
    let (min_i, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .expect("nine eigenvalues");
    let v: SVector<f64, 9> = eig.eigenvectors.column(min_i).into_owned();
    let mut m = Matrix3::from_fn(|r, c| v[r * 3 + c]);
    if m.determinant() < 0.0 {
        m = -m;
    }
    let svd = m.svd(true, true);
    let (u, vt) = svd.u.zip(svd.v_t).ok_or_else(|| {
        opencv::Error::new(
            opencv::core::StsNoConv,
            "andreff: SVD of the rotation failed",
        )
    })?;
    let rot = Rotation3::from_matrix_unchecked(u * vt);
    let mut lhs = Matrix3::zeros();
    let mut rhs = Vector3::zeros();
    for (hg, hc) in &motions {
        let a = hg.rotation.to_rotation_matrix().into_inner() - Matrix3::identity();
        let b = rot * hc.translation.vector - hg.translation.vector;
        lhs += a.transpose() * a;
        rhs += a.transpose() * b;
    }
    let t = lhs.try_inverse().ok_or_else(|| {
        opencv::Error::new(
            opencv::core::StsNoConv,
            "andreff: the translation is not determined (motions about one axis)",
        )
    })? * rhs;
    Ok(Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_rotation_matrix(&rot),
    ))
}

fn rot_mat(q: &UnitQuaternion<f64>) -> opencv::Result<Mat> {
    let r = q.to_rotation_matrix();
    let mut m = Mat::new_rows_cols_with_default(3, 3, CV_64F, 0.0.into())?;
    for i in 0..3 {
        for j in 0..3 {
            *m.at_2d_mut::<f64>(i as i32, j as i32)? = r[(i, j)];
        }
    }
    Ok(m)
}

fn vec_mat(v: &Vector3<f64>) -> opencv::Result<Mat> {
    let mut m = Mat::new_rows_cols_with_default(3, 1, CV_64F, 0.0.into())?;
    for i in 0..3 {
        *m.at_2d_mut::<f64>(i as i32, 0)? = v[i];
    }
    Ok(m)
}

/// Solves `method` on all `kept` poses and scores it on held-back folds.
fn solve_and_score(
    kept: &[&Pair],
    method: Method,
    folds: usize,
) -> Result<MethodResult, opencv::Error> {
    let camera_to_gimbal = solve(kept, method)?;
    let k = folds.clamp(2, (kept.len() / 3).max(2));
    let mut dist_mm = Vec::new();
    let mut angles_deg = Vec::new();
    for f in 0..k {
        let train: Vec<&Pair> = (0..kept.len())
            .filter(|i| i % k != f)
            .map(|i| kept[i])
            .collect();
        let held: Vec<&Pair> = (0..kept.len())
            .filter(|i| i % k == f)
            .map(|i| kept[i])
            .collect();
        if train.len() < 3 || held.is_empty() {
            continue;
        }
        let x = solve(&train, method)?;
        let (mean, _) = mean_pose(train.iter().map(|p| p.board_to_base(&x)));
        for p in held {
            let b = p.board_to_base(&x);
            dist_mm.push((b.translation.vector - mean.translation.vector).norm() * 1e3);
            angles_deg.push(b.rotation.angle_to(&mean.rotation).to_degrees());
        }
    }
    let held_back = Residual {
        poses: dist_mm.len(),
        position_rms_mm: rms(&dist_mm),
        position_p95_mm: percentile(&dist_mm, 0.95),
        rotation_rms_deg: rms(&angles_deg),
    };
    tracing::debug!("hand-eye {method}: held back {held_back:?}");
    Ok(MethodResult {
        method,
        camera_to_gimbal,
        held_back,
    })
}

/// The mean of poses: the mean translation and the normalised sum of sign-aligned
/// quaternions (the chordal mean, exact enough for rotations a few degrees apart), and how many.
pub fn mean_pose(poses: impl Iterator<Item = Isometry3<f64>>) -> (Isometry3<f64>, usize) {
    let mut t = Vector3::zeros();
    let mut q = nalgebra::Vector4::zeros();
    let mut first: Option<nalgebra::Vector4<f64>> = None;
    let mut n = 0usize;
    for p in poses {
        t += p.translation.vector;
        let c = p.rotation.coords;
        let r = *first.get_or_insert(c);
        q += if c.dot(&r) < 0.0 { -c } else { c };
        n += 1;
    }
    let n_f = n.max(1) as f64;
    let rotation = if n == 0 {
        UnitQuaternion::identity()
    } else {
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::from(q))
    };
    (
        Isometry3::from_parts(Translation3::from(t / n_f), rotation),
        n,
    )
}

/// Root mean square; 0 for none.
pub(crate) fn rms(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// The `q` quantile (nearest rank); 0 for none.
pub(crate) fn percentile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let rank = ((q * s.len() as f64).ceil() as usize).clamp(1, s.len());
    s[rank - 1]
}
