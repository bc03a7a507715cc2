//! Scores a shot: flies a projectile from the gimbal centre at the given yaw and pitch under
//! gravity and quadratic drag (RK4, 0.2 ms steps) and measures its closest approach to the
//! nearest plate centre while the robot keeps moving. Base frame, metres, seconds.

use crate::robot::{PlatePose, Robot};
use hawkeye_shared::frames::PLATE_HEIGHT_M;
use nalgebra::Vector3;

/// Integration step of the scorer, seconds.
const STEP_S: f64 = 0.0002;
/// Plates seen closer than this to edge-on (cos of the angle between normal and line of sight)
/// cannot be hit.
const MIN_FACING_COS: f64 = 0.26;
/// Longest flight considered, seconds.
const MAX_FLIGHT_S: f64 = 1.5;

/// Result of scoring one shot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShotScore {
    /// Closest approach to the nearest plate centre, metres.
    pub miss_m: f64,
    /// Whether the projectile passes inside the plate (half-width × half-height of the body).
    pub on_plate: bool,
    /// Flight time to the closest approach, seconds.
    pub flight_s: f64,
    /// Index of the plate the shot came closest to.
    pub plate: usize,
}

/// Projectile physics: gravity `g` (m/s²) and quadratic drag, `a = −g ẑ − k |v| v` with
/// `k = ½ ρ C_d A / m` in 1/m (17 mm ball ≈ 0.019, 42 mm ≈ 0.009).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ballistics {
    /// Gravity, m/s².
    pub g: f64,
    /// Drag coefficient k, 1/m.
    pub drag_k: f64,
}

impl Ballistics {
    fn accel(&self, v: &Vector3<f64>) -> Vector3<f64> {
        -Vector3::z() * self.g - v * (self.drag_k * v.norm())
    }

    /// One RK4 step of `dt` seconds of position `p` and velocity `v`.
    pub fn step(
        &self,
        p: &Vector3<f64>,
        v: &Vector3<f64>,
        dt: f64,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let k1v = self.accel(v);
        let k1p = *v;
        let v2 = v + k1v * (dt / 2.0);
        let k2v = self.accel(&v2);
        let k2p = v2;
        let v3 = v + k2v * (dt / 2.0);
        let k3v = self.accel(&v3);
        let k3p = v3;
        let v4 = v + k3v * dt;
        let k4v = self.accel(&v4);
        let k4p = v4;
        (
            p + (k1p + k2p * 2.0 + k3p * 2.0 + k4p) * (dt / 6.0),
            v + (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (dt / 6.0),
        )
    }
}

/// Scores a projectile fired at time `t_fire` (arena seconds) with the given yaw and pitch
/// (radians, base frame) and muzzle speed (m/s).
pub fn score_shot(
    robot: &Robot,
    t_fire: f64,
    yaw: f64,
    pitch: f64,
    speed: f64,
    physics: &Ballistics,
) -> ShotScore {
    let dir = Vector3::new(
        pitch.cos() * yaw.cos(),
        pitch.cos() * yaw.sin(),
        pitch.sin(),
    );
    let mut pos = Vector3::zeros();
    let mut vel = dir * speed;
    let reach = robot.center(t_fire).coords.norm() + 1.0;
    let mut best = ShotScore {
        miss_m: f64::INFINITY,
        on_plate: false,
        flight_s: 0.0,
        plate: 0,
    };
    let mut best_plate: Option<(PlatePose, Vector3<f64>)> = None;
    let mut tau = 0.0;
    while tau <= MAX_FLIGHT_S {
        if pos.norm() > reach + 1.0 {
            break;
        }
        for plate in robot.plates(t_fire + tau) {
            // Only plates that face the shooter can be hit: a plate seen within 15° of edge-on
            // deflects the projectile.
            let to_shooter = -plate.center.coords.normalize();
            if plate.normal().dot(&to_shooter) < MIN_FACING_COS {
                continue;
            }
            let off = pos - plate.center.coords;
            let d = off.norm();
            if d < best.miss_m {
                best.miss_m = d;
                best.flight_s = tau;
                best.plate = plate.index;
                best_plate = Some((plate, off));
            }
        }
        (pos, vel) = physics.step(&pos, &vel, STEP_S);
        tau += STEP_S;
    }
    if let Some((plate, off)) = best_plate {
        let local = plate.rotation.inverse() * off;
        best.on_plate = local.x.abs() <= plate.width / 2.0 && local.y.abs() <= PLATE_HEIGHT_M / 2.0;
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::config::{Scenario, SimConfig};

    /// Test reference: yaw and pitch that hit a static point (base frame) in vacuum, the flatter
    /// parabola solution (the predictor has its own solver; this one checks the scorer).
    fn ballistic_aim(target: &Vector3<f64>, speed: f64, g: f64) -> Option<(f64, f64)> {
        let d = (target.x * target.x + target.y * target.y).sqrt();
        let h = target.z;
        let v2 = speed * speed;
        let disc = v2 * v2 - g * (g * d * d + 2.0 * h * v2);
        if disc < 0.0 || d < 1e-6 {
            return None;
        }
        let pitch = ((v2 - disc.sqrt()) / (g * d)).atan();
        Some((target.y.atan2(target.x), pitch))
    }

    const VACUUM: Ballistics = Ballistics {
        g: 9.8,
        drag_k: 0.0,
    };

    #[test]
    fn a_ballistic_shot_at_a_static_plate_hits_it() {
        let robot = Robot::new(&SimConfig::default());
        let target = robot.plates(0.0)[0].center.coords;
        let (yaw, pitch) = ballistic_aim(&target, 25.0, 9.8).unwrap();
        let s = score_shot(&robot, 0.0, yaw, pitch, 25.0, &VACUUM);
        assert!(s.miss_m < 0.01, "{s:?}");
        assert!(s.on_plate && s.plate == 0);
        assert!((s.flight_s - 0.11).abs() < 0.01, "{s:?}");
    }

    #[test]
    fn aiming_straight_without_gravity_compensation_drops_below_the_plate() {
        let robot = Robot::new(&SimConfig::default());
        let target = robot.plates(0.0)[0].center.coords;
        let yaw = target.y.atan2(target.x);
        let pitch = target.z.atan2(target.x);
        let s = score_shot(&robot, 0.0, yaw, pitch, 12.0, &VACUUM);
        // Drop over ~0.23 s is ~0.26 m: well off a 0.125 m tall plate.
        assert!(!s.on_plate, "{s:?}");
    }

    #[test]
    fn rk4_matches_the_vacuum_parabola_and_drag_slows_the_ball() {
        let (mut p, mut v) = (Vector3::zeros(), Vector3::new(25.0, 0.0, 5.0));
        for _ in 0..1000 {
            (p, v) = VACUUM.step(&p, &v, 0.0005);
        }
        // t = 0.5 s: x = 12.5, z = 5·0.5 − 4.9·0.25.
        assert!(
            (p - Vector3::new(12.5, 0.0, 2.5 - 1.225)).norm() < 1e-9,
            "{p}"
        );
        let drag = Ballistics {
            g: 9.8,
            drag_k: 0.019,
        };
        let (mut p, mut v) = (Vector3::zeros(), Vector3::new(25.0, 0.0, 0.0));
        for _ in 0..1000 {
            (p, v) = drag.step(&p, &v, 0.0005);
        }
        // dv/dt = −k v² (horizontal only): v(t) = v0 / (1 + k v0 t) = 25 / 1.2375.
        assert!((v.x - 25.0 / 1.2375).abs() < 0.05, "{v}");
        assert!(p.x < 12.5 && p.x > 11.0, "{p}");
    }

    #[test]
    fn a_shot_at_where_a_strafing_robot_was_misses() {
        let cfg = SimConfig {
            scenario: Scenario::Translate,
            translate_speed_m_s: 2.0,
            ..SimConfig::default()
        };
        let robot = Robot::new(&cfg);
        // At t = 0 the robot moves at full speed; aiming at its current position lags by
        // v · flight ≈ 0.22 m.
        let target = robot.plates(0.0)[0].center.coords;
        let (yaw, pitch) = ballistic_aim(&target, 25.0, 9.8).unwrap();
        let s = score_shot(&robot, 0.0, yaw, pitch, 25.0, &VACUUM);
        assert!(s.miss_m > 0.15 && !s.on_plate, "{s:?}");
    }
}
