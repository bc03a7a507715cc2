//! The predictor stage: from timestamped armor lists (camera frame) to aim commands (base frame).
//!
//! - [`chain`]: camera → gimbal through the hand-eye extrinsic, gimbal → base through the
//!   attitude at capture.
//! - [`plate_tracker`]: per-plate tracks — greedy inter-frame matching of plates and the
//!   Moore-vote number correction with a weight cap ("Inertia"); a small constant-velocity
//!   filter per plate serves the matching only. Its corrected numbers group the plates by robot.
//! - [`robot_ekf`]: the whole-robot EKF (centre, yaw and spin rate, two radii, plate height
//!   offset, Singer acceleration) that every plate of one robot updates; what the aim predicts
//!   from.
//! - [`antispin`]: the design document's armor-count anti-spin (spin detection, period, fire
//!   delay).
//! - [`ballistics`]: gravity and drag, with flight-time and latency compensation.
//! - [`predictor`]: one robot track per number, target choice and fire control.
//! - [`rune`]: power-rune (能量机关) angle prediction, small and big rune, with the LM fit of
//!   the big rune's law and its EKF; [`rune::aim`] turns the detections into aim points and
//!   the one-shot-per-target fire rule.
//!
//! ```
//! use hawkeye_predictor::ballistics::solve_pitch;
//! let (pitch, t) = solve_pitch(3.0, 0.0, 25.0, 9.8).unwrap();
//! assert!(pitch > 0.0 && t > 0.12 && t < 0.13);
//! ```
#![warn(missing_docs)]

pub mod antispin;
pub mod ballistics;
pub mod chain;
pub mod plate_tracker;
pub mod predictor;
pub mod robot_ekf;
pub mod rune;
pub mod stage;

/// Dispersion sigmas of margin the fire rules (armor and rune) keep inside the plate or target:
/// a shot fires when the predicted miss plus this many standard deviations of the shooter's
/// angular dispersion fits.
pub(crate) const DISPERSION_MARGIN_SIGMAS: f64 = 2.0;

/// Wraps an angle (radians) to (−π, π].
pub fn wrap(angle: f64) -> f64 {
    let mut wrapped = angle % std::f64::consts::TAU;
    if wrapped > std::f64::consts::PI {
        wrapped -= std::f64::consts::TAU;
    } else if wrapped <= -std::f64::consts::PI {
        wrapped += std::f64::consts::TAU;
    }
    wrapped
}
