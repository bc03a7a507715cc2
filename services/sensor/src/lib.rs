//! The sensor stage: owns the camera source and the gimbal link.
//!
//! With `camera.source = "sim"` the simulated arena is the camera and the MCU: each frame is
//! rendered straight into the loaned shared-memory sample on an absolute CLOCK_MONOTONIC
//! deadline, stamped, and published on `camera/frame` (header copy on `camera/meta`), the gimbal
//! state on `mcu/state`; aim commands from `predictor/aim` move the simulated gimbal and are
//! scored on `sim/score`.
#![warn(missing_docs)]

pub mod imu;
pub mod link;
pub mod pacing;
pub mod stage;
