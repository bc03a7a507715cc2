//! `[serial]`: the link to the gimbal MCU.

use super::{invalid, Invalid};
use serde::{Deserialize, Serialize};

/// The serial link to the gimbal MCU.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SerialConfig {
    /// Serial device (e.g. "/dev/ttyACM0"), or "sim": the simulated arena's MCU behind a
    /// pseudo-terminal, spoken to by the same serial code. Default: "sim".
    pub device: String,
    /// Baud rate (ignored by USB CDC devices). Default: 115200.
    pub baud: u32,
    /// Fixed delay of the camera exposure relative to the IMU clock, ms (positive: the IMU
    /// sample describing the exposure is stamped later than the exposure). Default: 0.0.
    pub camera_to_imu_delay_ms: f64,
    /// First reconnect delay after the device is lost, ms; doubles up to `reconnect_max_ms`.
    /// Default: 100.
    pub reconnect_initial_ms: u64,
    /// Reconnect delay cap, ms. Default: 2000.
    pub reconnect_max_ms: u64,
    /// Bullet speeds outside (5, this] m/s are rejected as corrupt. Default: 40.0.
    pub max_bullet_speed_m_s: f64,
    /// An aim command computed longer ago than this when the sensor would write it (the
    /// predictor's end stamp to the write) is stale and is dropped, never sent: after a stall of
    /// the sensor or a link that just came back, the gimbal gets only fresh commands, ms.
    /// Default: 100.
    pub max_command_age_ms: f64,
}

impl Default for SerialConfig {
    fn default() -> Self {
        SerialConfig {
            device: "sim".into(),
            baud: 115_200,
            camera_to_imu_delay_ms: 0.0,
            reconnect_initial_ms: 100,
            reconnect_max_ms: 2000,
            max_bullet_speed_m_s: 40.0,
            max_command_age_ms: 100.0,
        }
    }
}

impl SerialConfig {
    /// Checks the `[serial]` values.
    pub(super) fn validate(&self) -> Result<(), Invalid> {
        if self.device.is_empty() {
            return invalid(
                "serial.device",
                "must be \"sim\" or a device path such as /dev/ttyACM0",
            );
        }
        if !self.camera_to_imu_delay_ms.is_finite() || self.camera_to_imu_delay_ms.abs() > 100.0 {
            return invalid(
                "serial.camera_to_imu_delay_ms",
                format!("{} must be within ±100 ms", self.camera_to_imu_delay_ms),
            );
        }
        if !(self.max_command_age_ms.is_finite()
            && self.max_command_age_ms >= 1.0
            && self.max_command_age_ms <= 1000.0)
        {
            return invalid(
                "serial.max_command_age_ms",
                format!("{} must be within 1..=1000 ms", self.max_command_age_ms),
            );
        }
        Ok(())
    }
}
