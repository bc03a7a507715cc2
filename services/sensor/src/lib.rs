//! The sensor stage: owns the camera source and the serial link to the gimbal MCU.
//!
//! - [`source`]: the camera, a [`source::FrameSource`]: the simulated arena (`camera.source =
//!   "sim"`), a V4L2 camera (`"v4l2"`) or a video file (`"video"`), delivering each frame straight
//!   into the loaned shared-memory sample;
//! - [`access`]: permission to open the camera and serial devices (a refused open names the
//!   device and the group to join, and is a configuration error);
//! - [`serial`]: the serial driver for the MCU (GimbalState in, AimCommand out, reconnects);
//! - [`imu`]: the MCU clock mapping and the gimbal attitude at each frame's capture instant;
//! - [`stage`]: the [`stage::Sensor`] that ties them together and publishes `camera/frame`,
//!   `camera/meta`, `mcu/state` and `mcu/sent`;
//! - [`takeover`]: a tool driving the gimbal (`calibrate/aim`) holds the predictor's commands
//!   back while its own keep coming;
//! - [`simulated`]: the arena's MCU (`serial.device = "sim"`) and camera, hosted by the sensor
//!   only when configured, scoring commands on `sim/score` and publishing `sim/truth`.
#![warn(missing_docs)]

pub mod access;
pub mod attitude_loss;
pub mod imu;
pub mod pacing;
pub mod serial;
pub mod simulated;
pub mod source;
pub mod stage;
pub mod takeover;
