//! Pinhole camera model (no distortion yet) in the camera frame: x right, y down, z forward.

use hawkeye_shared::config::CameraConfig;
use nalgebra::{Point3, Vector3};

/// Pinhole intrinsics and image size.
#[derive(Debug, Clone, Copy)]
pub struct Pinhole {
    /// Focal length x, pixels.
    pub fx: f64,
    /// Focal length y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

impl Pinhole {
    /// Intrinsics from the camera configuration.
    pub fn from_config(c: &CameraConfig) -> Self {
        Pinhole {
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
            width: c.width,
            height: c.height,
        }
    }

    /// Projects a camera-frame point to pixels; `None` behind or too close to the camera (< 5 cm).
    pub fn project(&self, p: &Point3<f64>) -> Option<[f64; 2]> {
        if p.z < 0.05 {
            return None;
        }
        Some([self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy])
    }

    /// Direction (not normalised, z = 1) of the ray through pixel (u, v).
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_and_ray_are_inverse() {
        let cam = Pinhole::from_config(&CameraConfig::default());
        let p = Point3::new(0.3, -0.2, 4.0);
        let [u, v] = cam.project(&p).unwrap();
        let r = cam.ray(u, v) * p.z;
        assert!((r - p.coords).norm() < 1e-9);
        assert!(cam.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
    }
}
