//! The coordinate chain: camera frame → gimbal frame (hand-eye extrinsic) → base frame (gimbal
//! attitude at the frame's capture instant). Metres.

use hawkeye_shared::config::ExtrinsicsConfig;
use hawkeye_shared::frames::camera_to_gimbal;
use nalgebra::{Isometry3, Point3, UnitQuaternion};

/// The fixed part of the chain.
#[derive(Debug, Clone)]
pub struct Chain {
    camera_to_gimbal: Isometry3<f64>,
}

impl Chain {
    /// Chain with the configured hand-eye extrinsic.
    pub fn new(ext: &ExtrinsicsConfig) -> Self {
        Chain {
            camera_to_gimbal: camera_to_gimbal(ext),
        }
    }

    /// Base-frame position of a camera-frame point seen with gimbal attitude `attitude`.
    pub fn camera_to_base(
        &self,
        p_camera: &Point3<f64>,
        attitude: &UnitQuaternion<f64>,
    ) -> Point3<f64> {
        attitude * (self.camera_to_gimbal * p_camera)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::frames::attitude_from_yaw_pitch;

    #[test]
    fn a_point_straight_ahead_of_a_yawed_camera_lies_in_that_direction() {
        let chain = Chain::new(&ExtrinsicsConfig {
            rotation_rpy_deg: [0.0; 3],
            translation_m: [0.1, 0.0, 0.05],
        });
        let att = attitude_from_yaw_pitch(std::f64::consts::FRAC_PI_2, 0.0);
        let p = chain.camera_to_base(&Point3::new(0.0, 0.0, 3.0), &att);
        // Gimbal +x points along base +y; camera 0.1 m forward and 0.05 m up of the centre.
        assert!((p - Point3::new(0.0, 3.1, 0.05)).norm() < 1e-9, "{p}");
    }
}
