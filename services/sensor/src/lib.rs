//! The sensor stage: owns the camera source and the gimbal link.
//!
//! The camera is a [`source::FrameSource`]: the simulated arena (`camera.source = "sim"`), a
//! V4L2 camera (`"v4l2"`) or a video file (`"video"`). Each frame is delivered straight into the
//! loaned shared-memory sample (the arena renders into it on an absolute CLOCK_MONOTONIC
//! deadline; the OpenCV sources copy their decoded frame in), stamped at capture, and published
//! on `camera/frame` (header copy on `camera/meta`), the gimbal state on `mcu/state`. With
//! `serial.device = "sim"` the arena's MCU answers; aim commands from `predictor/aim` move the
//! simulated gimbal and are scored on `sim/score`.
#![warn(missing_docs)]

pub mod imu;
pub mod link;
pub mod pacing;
pub mod source;
pub mod stage;
