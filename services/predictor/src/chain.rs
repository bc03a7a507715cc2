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

    /// Rotation of camera-frame directions into the gimbal frame.
    pub fn camera_rotation(&self) -> UnitQuaternion<f64> {
        self.camera_to_gimbal.rotation
    }

    /// Base-frame orientation of a camera-frame orientation (e.g. a plate's, plate → camera)
    /// seen with gimbal attitude `attitude`: plate → base.
    pub fn rotation_to_base(
        &self,
        q_camera: &UnitQuaternion<f64>,
        attitude: &UnitQuaternion<f64>,
    ) -> UnitQuaternion<f64> {
        attitude * self.camera_to_gimbal.rotation * q_camera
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

    #[test]
    fn camera_to_base_inverts_the_camera_projection_for_any_extrinsic_and_attitude() {
        let ext = ExtrinsicsConfig {
            rotation_rpy_deg: [1.0, -2.0, 0.5],
            translation_m: [0.1, -0.02, 0.05],
        };
        let chain = Chain::new(&ext);
        // Base → camera as the simulated camera and the tests project.
        let c2g = camera_to_gimbal(&ext);
        for (yaw, pitch) in [(0.0, 0.0), (0.7, -0.2), (-2.5, 0.4)] {
            let att = attitude_from_yaw_pitch(yaw, pitch);
            let p = Point3::new(0.3, -0.1, 4.0);
            let back = c2g.inverse() * (att.inverse() * chain.camera_to_base(&p, &att));
            assert!((back - p).norm() < 1e-9);
        }
    }

    #[test]
    fn a_plate_facing_the_camera_has_its_normal_towards_the_gimbal() {
        let chain = Chain::new(&ExtrinsicsConfig {
            rotation_rpy_deg: [0.0; 3],
            translation_m: [0.0; 3],
        });
        // Plate z (into the plate) along camera +z: the outward normal points back at the
        // camera; with the gimbal yawed 90° that is base −y.
        let att = attitude_from_yaw_pitch(std::f64::consts::FRAC_PI_2, 0.0);
        let q = chain.rotation_to_base(&UnitQuaternion::identity(), &att);
        let normal = -(q * nalgebra::Vector3::z());
        assert!(
            (normal - nalgebra::Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-9,
            "{normal}"
        );
    }
}
