//! The target robot: a chassis centre that stands, strafes or spins, carrying four armor plates on
//! a ring. Base frame (x forward, y left, z up), metres, radians, seconds since the arena start.

use hawkeye_shared::config::{Scenario, SimConfig};
use hawkeye_shared::frames::{plate_width_m, PLATE_PITCH_RAD};
use hawkeye_shared::messages::{plate_size, ArmorColor};
use nalgebra::{Point3, Rotation3, Vector3};

/// Pose of one plate at an instant.
#[derive(Debug, Clone, Copy)]
pub struct PlatePose {
    /// Index on the robot (0–3).
    pub index: usize,
    /// Plate centre, base frame, metres.
    pub center: Point3<f64>,
    /// Plate axes in the base frame: columns x (right, seen from the front), y (down along the
    /// plate), z (into the plate, i.e. minus the outward normal).
    pub rotation: Rotation3<f64>,
    /// Light-bar centre-line distance, metres.
    pub width: f64,
    /// Plate label (1–5).
    pub label: u8,
    /// Plate size (see `plate_size`).
    pub size: u8,
    /// Light-bar colour.
    pub color: ArmorColor,
}

impl PlatePose {
    /// Outward normal (towards a viewer who sees the front of the plate).
    pub fn normal(&self) -> Vector3<f64> {
        -(self.rotation * Vector3::z())
    }

    /// Base-frame position of a point given in plate coordinates (x right, y down), metres.
    pub fn point(&self, x: f64, y: f64) -> Point3<f64> {
        self.center + self.rotation * Vector3::new(x, y, 0.0)
    }
}

/// The simulated target robot.
#[derive(Debug, Clone)]
pub struct Robot {
    cfg: SimConfig,
    base_azimuth: f64,
}

impl Robot {
    /// A robot as the simulation configuration describes it.
    pub fn new(cfg: &SimConfig) -> Self {
        // Plate 0 faces the gimbal at the start.
        let base_azimuth = (-cfg.lateral_m).atan2(-cfg.distance_m);
        Robot {
            cfg: cfg.clone(),
            base_azimuth,
        }
    }

    /// Chassis centre at time `t` (seconds), base frame, at plate height.
    pub fn center(&self, t: f64) -> Point3<f64> {
        let c = &self.cfg;
        let offset = match c.scenario {
            Scenario::Translate => {
                let a = c.translate_amplitude_m.max(1e-3);
                a * (c.translate_speed_m_s / a * t).sin()
            }
            Scenario::Static | Scenario::Spin => 0.0,
        };
        Point3::new(c.distance_m, c.lateral_m + offset, c.height_m)
    }

    /// Chassis velocity at time `t`, m/s.
    pub fn velocity(&self, t: f64) -> Vector3<f64> {
        let c = &self.cfg;
        match c.scenario {
            Scenario::Translate => {
                let a = c.translate_amplitude_m.max(1e-3);
                let w = c.translate_speed_m_s / a;
                Vector3::new(0.0, a * w * (w * t).cos(), 0.0)
            }
            Scenario::Static | Scenario::Spin => Vector3::zeros(),
        }
    }

    /// Azimuth of plate 0's outward normal at time `t`, radians.
    pub fn azimuth(&self, t: f64) -> f64 {
        match self.cfg.scenario {
            Scenario::Spin => self.base_azimuth + self.cfg.spin_rad_s * t,
            Scenario::Static | Scenario::Translate => self.base_azimuth,
        }
    }

    /// The four plates at time `t`.
    pub fn plates(&self, t: f64) -> Vec<PlatePose> {
        let c = &self.cfg;
        let size = if c.large_plates {
            plate_size::LARGE
        } else {
            plate_size::SMALL
        };
        let center = self.center(t);
        let az0 = self.azimuth(t);
        (0..4)
            .map(|i| {
                let az = az0 + i as f64 * std::f64::consts::FRAC_PI_2;
                let n = Vector3::new(az.cos(), az.sin(), 0.0);
                let (s, co) = PLATE_PITCH_RAD.sin_cos();
                let normal = n * co + Vector3::z() * s;
                let z = -normal;
                let y = n * s - Vector3::z() * co;
                let x = y.cross(&z);
                PlatePose {
                    index: i,
                    center: center + n * c.armor_radius_m,
                    rotation: Rotation3::from_basis_unchecked(&[x, y, z]),
                    width: plate_width_m(size),
                    label: c.label,
                    size,
                    color: c.enemy_color,
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plate_zero_faces_the_gimbal_and_leans_back() {
        let r = Robot::new(&SimConfig::default());
        let p = r.plates(0.0)[0];
        let n = p.normal();
        assert!(n.x < -0.9, "normal {n}");
        assert!(n.z > 0.2, "plate leans back so its normal points up: {n}");
        // Plate x (right as seen from the front) points to base -y... seen from the gimbal at
        // the origin looking along +x, right is -y.
        let x = p.rotation * Vector3::x();
        assert!(x.y < -0.9, "{x}");
        assert!((p.rotation.matrix().determinant() - 1.0).abs() < 1e-12);
        assert!((p.center.x - (3.0 - 0.25)).abs() < 1e-9);
    }

    #[test]
    fn spinning_robot_turns_its_plates_at_the_configured_rate() {
        let cfg = SimConfig {
            scenario: Scenario::Spin,
            spin_rad_s: 2.0,
            ..SimConfig::default()
        };
        let r = Robot::new(&cfg);
        assert!((r.azimuth(0.5) - r.azimuth(0.0) - 1.0).abs() < 1e-12);
        assert!((r.center(1.0) - r.center(0.0)).norm() < 1e-12);
    }

    #[test]
    fn strafing_velocity_is_the_derivative_of_position() {
        let cfg = SimConfig {
            scenario: Scenario::Translate,
            ..SimConfig::default()
        };
        let r = Robot::new(&cfg);
        for t in [0.0, 0.4, 1.3] {
            let h = 1e-5;
            let num = (r.center(t + h) - r.center(t - h)) / (2.0 * h);
            assert!((num - r.velocity(t)).norm() < 1e-6);
        }
        let peak = (0..1000)
            .map(|i| r.velocity(i as f64 * 0.01).norm())
            .fold(0.0, f64::max);
        assert!((peak - 1.0).abs() < 0.01);
    }
}
