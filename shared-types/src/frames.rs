//! Coordinate frames, physical plate geometry and the camera → gimbal → base chain.
//!
//! - **camera** frame: x right, y down, z forward (OpenCV convention), metres.
//! - **gimbal** frame: x along the barrel, y left, z up; origin at the gimbal's rotation centre.
//! - **base** frame: x forward, y left, z up, fixed to the chassis; the IMU quaternion rotates
//!   gimbal-frame vectors into it. Yaw is counter-clockwise about +z seen from above; pitch is
//!   positive when the barrel rises, i.e. the attitude is `Rz(yaw) · Ry(−pitch)`.

use crate::config::ExtrinsicsConfig;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// Distance between the light-bar centre lines of a small plate, metres.
pub const SMALL_PLATE_WIDTH_M: f64 = 0.135;
/// Distance between the light-bar centre lines of a large plate, metres.
pub const LARGE_PLATE_WIDTH_M: f64 = 0.230;
/// Length of a light bar, metres.
pub const LIGHT_BAR_LENGTH_M: f64 = 0.056;
/// Height of the plate body, metres.
pub const PLATE_HEIGHT_M: f64 = 0.125;
/// Backwards tilt of armor plates, radians (15°).
pub const PLATE_PITCH_RAD: f64 = 15.0 * std::f64::consts::PI / 180.0;

/// Radius of the outpost's armor ring, metres (the rules' 553 mm diameter): the arena builds
/// its outpost with it, the predictor starts an outpost track with it.
pub const OUTPOST_PLATE_RADIUS_M: f64 = 0.2765;
/// Plate radius of a standard robot's plates 0 and 2, metres: the arena's standard robot, and
/// the radius a predictor track of any robot but the outpost starts from (its filter learns the
/// true radii).
pub const STANDARD_PLATE_RADIUS_M: f64 = 0.25;

/// Light-bar centre-line distance of a plate size (see [`crate::messages::plate_size`]).
pub fn plate_width_m(size: u8) -> f64 {
    if size == crate::messages::plate_size::LARGE {
        LARGE_PLATE_WIDTH_M
    } else {
        SMALL_PLATE_WIDTH_M
    }
}

/// Rotation taking camera-frame axes to gimbal-frame axes when the camera looks along the barrel:
/// camera z (forward) → gimbal x, camera x (right) → gimbal −y, camera y (down) → gimbal −z.
pub fn camera_axes_in_gimbal() -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, 1.0, //
        -1.0, 0.0, 0.0, //
        0.0, -1.0, 0.0,
    ))
}

/// Hand-eye extrinsic: the camera's pose in the gimbal frame, so that
/// `p_gimbal = camera_to_gimbal * p_camera`.
pub fn camera_to_gimbal(ext: &ExtrinsicsConfig) -> Isometry3<f64> {
    let [r, p, y] = ext.rotation_rpy_deg.map(f64::to_radians);
    let mount = Rotation3::from_euler_angles(r, p, y);
    let rot = mount * camera_axes_in_gimbal();
    let [tx, ty, tz] = ext.translation_m;
    Isometry3::from_parts(
        Translation3::new(tx, ty, tz),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// Gimbal attitude (gimbal → base) for a yaw and pitch in radians.
pub fn attitude_from_yaw_pitch(yaw: f64, pitch: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -pitch)
}

/// Yaw and pitch (radians) of the barrel (+x of the gimbal) for an attitude.
pub fn yaw_pitch_of(attitude: &UnitQuaternion<f64>) -> (f64, f64) {
    let x = attitude * Vector3::x();
    direction_yaw_pitch(&x)
}

/// Yaw and pitch (radians) of a direction in the base frame.
pub fn direction_yaw_pitch(v: &Vector3<f64>) -> (f64, f64) {
    let yaw = v.y.atan2(v.x);
    let pitch = v.z.atan2((v.x * v.x + v.y * v.y).sqrt());
    (yaw, pitch)
}

/// Converts a wire quaternion `[w, x, y, z]` into a unit quaternion; `None` if any component is
/// not finite or its norm is off unity by more than 1 %.
pub fn quat_from_wire(q: [f32; 4]) -> Option<UnitQuaternion<f64>> {
    let [w, x, y, z] = q.map(f64::from);
    if ![w, x, y, z].iter().all(|v| v.is_finite()) {
        return None;
    }
    let n = (w * w + x * x + y * y + z * z).sqrt();
    if (n - 1.0).abs() > 0.01 {
        return None;
    }
    Some(UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        w, x, y, z,
    )))
}

/// Converts a unit quaternion into the wire layout `[w, x, y, z]`.
pub fn quat_to_wire(q: &UnitQuaternion<f64>) -> [f32; 4] {
    [q.w as f32, q.i as f32, q.j as f32, q.k as f32]
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_4;

    #[test]
    fn positive_yaw_turns_the_barrel_left_and_positive_pitch_raises_it() {
        let q = attitude_from_yaw_pitch(FRAC_PI_4, 0.0);
        let x = q * Vector3::x();
        assert!(x.y > 0.5, "{x}");
        let q = attitude_from_yaw_pitch(0.0, 0.2);
        let x = q * Vector3::x();
        assert!(x.z > 0.19, "{x}");
        let (y, p) = yaw_pitch_of(&attitude_from_yaw_pitch(-0.3, 0.1));
        assert!((y + 0.3).abs() < 1e-12 && (p - 0.1).abs() < 1e-12);
    }

    #[test]
    fn camera_forward_is_the_barrel_and_camera_down_is_gimbal_down() {
        let ext = ExtrinsicsConfig {
            rotation_rpy_deg: [0.0; 3],
            translation_m: [0.0; 3],
        };
        let t = camera_to_gimbal(&ext);
        let fwd = t * nalgebra::Point3::new(0.0, 0.0, 1.0);
        assert!((fwd - nalgebra::Point3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
        let down = t * nalgebra::Point3::new(0.0, 1.0, 0.0);
        assert!((down - nalgebra::Point3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        let right = t * nalgebra::Point3::new(1.0, 0.0, 0.0);
        assert!((right - nalgebra::Point3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn wire_quaternions_reject_nan_and_non_unit() {
        assert!(quat_from_wire([1.0, 0.0, 0.0, 0.0]).is_some());
        assert!(quat_from_wire([f32::NAN, 0.0, 0.0, 0.0]).is_none());
        assert!(quat_from_wire([0.5, 0.0, 0.0, 0.0]).is_none());
        let q = attitude_from_yaw_pitch(0.4, -0.2);
        let back = quat_from_wire(quat_to_wire(&q)).unwrap();
        assert!(q.angle_to(&back) < 1e-6);
    }
}
