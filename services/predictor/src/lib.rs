//! The predictor stage: from timestamped armor lists (camera frame) to aim commands (base frame).
//!
//! Camera → gimbal through the hand-eye extrinsic, gimbal → base through the attitude at capture
//! ([`chain`]); greedy inter-frame matching and Moore-vote number correction with a weight cap
//! ("Inertia") feeding one constant-velocity Kalman filter per plate ([`tracker`]); gravity
//! ballistics with flight-time and latency compensation ([`ballistics`]); target choice and fire
//! control ([`predictor`]). Power-rune (能量机关) angle prediction, small and big rune, with
//! the LM fit of the big rune's law and its EKF ([`rune`]).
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
pub mod ekf;
pub mod predictor;
pub mod rune;
pub mod rune_aim;
pub mod stage;
pub mod tracker;
