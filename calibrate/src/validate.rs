//! The design document's check of a hand-eye extrinsic, measured: the chassis and a board
//! fixed (the document puts it about 1.6 m ahead), the gimbal shaken in yaw and pitch, and the
//! board's pose in the base frame solved from every view through the camera → gimbal extrinsic
//! under test. A right extrinsic keeps the board where it is; a wrong one makes it move with
//! the gimbal. Reported: the spread of the board's position (distance of each view's position
//! from their mean, millimetres: RMS, p95, max, and the standard deviation along base x, y, z,
//! the document's three curves) and of its orientation (angle from the mean orientation,
//! degrees), with a verdict against [`ValidateOptions`]' thresholds.
//!
//! Frames as in [`crate::hand_eye`]; the views are [`Pair`]s whose board did not move.

use crate::hand_eye::{mean_pose, percentile, rms, Pair};
use nalgebra::{Isometry3, Vector3};
use serde::Serialize;

/// Thresholds of the verdict and what the views must show. Each field's default is in its doc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValidateOptions {
    /// The p95 position spread passes at or below this, millimetres. Default: 3 (issue 16's
    /// target for a board at 1.6 m).
    pub max_position_p95_mm: f64,
    /// The p95 orientation spread passes at or below this, degrees. Default: 0.2.
    pub max_rotation_p95_deg: f64,
    /// Fewest views. Default: 5.
    pub min_views: usize,
    /// The gimbal must have turned at least this between two views, degrees (a check with a
    /// still gimbal proves nothing). Default: 5.
    pub min_motion_deg: f64,
}

impl Default for ValidateOptions {
    fn default() -> Self {
        ValidateOptions {
            max_position_p95_mm: 3.0,
            max_rotation_p95_deg: 0.2,
            min_views: 5,
            min_motion_deg: 5.0,
        }
    }
}

/// The check's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Validation {
    /// Views used.
    pub views: usize,
    /// Largest rotation of the gimbal between two views, degrees.
    pub gimbal_motion_deg: f64,
    /// Mean board position in the base frame (its first point), metres.
    pub board_position_m: [f64; 3],
    /// Mean distance of the board from the base origin, metres.
    pub board_distance_m: f64,
    /// RMS distance of a view's board position from the mean, millimetres.
    pub position_rms_mm: f64,
    /// 95th percentile of that distance, millimetres.
    pub position_p95_mm: f64,
    /// Largest such distance, millimetres.
    pub position_max_mm: f64,
    /// Standard deviation of the board position along base x, y, z, millimetres.
    pub position_sd_mm: [f64; 3],
    /// 95th percentile of a view's board orientation's angle from the mean, degrees.
    pub rotation_p95_deg: f64,
    /// Largest such angle, degrees.
    pub rotation_max_deg: f64,
    /// The p95 position threshold, millimetres.
    pub threshold_position_mm: f64,
    /// The p95 orientation threshold, degrees.
    pub threshold_rotation_deg: f64,
    /// Both p95 spreads within their thresholds.
    pub pass: bool,
}

/// A check that could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ValidateError {
    /// Too few views.
    #[error("{got} views with the board; the check needs at least {needed}: keep the board still and capture while moving the gimbal")]
    TooFewViews {
        /// Views given.
        got: usize,
        /// [`ValidateOptions::min_views`].
        needed: usize,
    },
    /// The gimbal hardly moved.
    #[error("the gimbal turned at most {got_deg:.2}° between two views, at least {needed_deg}° is needed: shake it in yaw and pitch while the board stays fixed")]
    NoMotion {
        /// Largest rotation between two views, degrees.
        got_deg: f64,
        /// [`ValidateOptions::min_motion_deg`].
        needed_deg: f64,
    },
}

/// Checks `camera_to_gimbal` (camera → gimbal, metres) on `views` of a board that stayed fixed.
pub fn validate(
    camera_to_gimbal: &Isometry3<f64>,
    views: &[Pair],
    options: &ValidateOptions,
) -> Result<Validation, ValidateError> {
    if views.len() < options.min_views.max(2) {
        return Err(ValidateError::TooFewViews {
            got: views.len(),
            needed: options.min_views.max(2),
        });
    }
    let mut motion: f64 = 0.0;
    for (i, a) in views.iter().enumerate() {
        for b in &views[i + 1..] {
            motion = motion.max(
                a.gimbal_to_base
                    .rotation
                    .angle_to(&b.gimbal_to_base.rotation),
            );
        }
    }
    let gimbal_motion_deg = motion.to_degrees();
    if gimbal_motion_deg < options.min_motion_deg {
        return Err(ValidateError::NoMotion {
            got_deg: gimbal_motion_deg,
            needed_deg: options.min_motion_deg,
        });
    }
    let boards: Vec<Isometry3<f64>> = views
        .iter()
        .map(|v| v.board_to_base(camera_to_gimbal))
        .collect();
    let (mean, n) = mean_pose(boards.iter().copied());
    let offsets: Vec<Vector3<f64>> = boards
        .iter()
        .map(|b| (b.translation.vector - mean.translation.vector) * 1e3)
        .collect();
    let dist: Vec<f64> = offsets.iter().map(|o| o.norm()).collect();
    let angles: Vec<f64> = boards
        .iter()
        .map(|b| b.rotation.angle_to(&mean.rotation).to_degrees())
        .collect();
    let sd = |k: usize| rms(&offsets.iter().map(|o| o[k]).collect::<Vec<_>>());
    let position_p95_mm = percentile(&dist, 0.95);
    let rotation_p95_deg = percentile(&angles, 0.95);
    let board_distance_m = boards
        .iter()
        .map(|b| b.translation.vector.norm())
        .sum::<f64>()
        / n as f64;
    let v = Validation {
        views: n,
        gimbal_motion_deg,
        board_position_m: mean.translation.vector.into(),
        board_distance_m,
        position_rms_mm: rms(&dist),
        position_p95_mm,
        position_max_mm: dist.iter().copied().fold(0.0, f64::max),
        position_sd_mm: [sd(0), sd(1), sd(2)],
        rotation_p95_deg,
        rotation_max_deg: angles.iter().copied().fold(0.0, f64::max),
        threshold_position_mm: options.max_position_p95_mm,
        threshold_rotation_deg: options.max_rotation_p95_deg,
        pass: position_p95_mm <= options.max_position_p95_mm
            && rotation_p95_deg <= options.max_rotation_p95_deg,
    };
    tracing::info!(
        "validation: board {:.3} m away, spread p95 {:.2} mm / {:.3}°, {}",
        v.board_distance_m,
        v.position_p95_mm,
        v.rotation_p95_deg,
        if v.pass { "pass" } else { "fail" }
    );
    Ok(v)
}
