//! Scores an aim command: flies a projectile (gravity only for now; drag comes with the shooting
//! model) from the gimbal centre at the commanded yaw and pitch, and measures its closest
//! approach to the nearest plate centre while the robot keeps moving. Base frame, metres, seconds.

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

/// Scores a projectile fired at time `t_fire` (arena seconds) with the given yaw and pitch
/// (radians, base frame) and muzzle speed (m/s) under gravity `g` (m/s²).
pub fn score_shot(
    robot: &Robot,
    t_fire: f64,
    yaw: f64,
    pitch: f64,
    speed: f64,
    g: f64,
) -> ShotScore {
    let dir = Vector3::new(
        pitch.cos() * yaw.cos(),
        pitch.cos() * yaw.sin(),
        pitch.sin(),
    );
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
        let pos = dir * speed * tau - Vector3::z() * (0.5 * g * tau * tau);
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
        tau += STEP_S;
    }
    if let Some((plate, off)) = best_plate {
        let local = plate.rotation.inverse() * off;
        best.on_plate = local.x.abs() <= plate.width / 2.0 && local.y.abs() <= PLATE_HEIGHT_M / 2.0;
    }
    best
}

/// Yaw and pitch that hit a static point (base frame) under gravity at `speed`, or `None` when out
/// of range: the lower of the two parabola solutions.
pub fn ballistic_aim(target: &Vector3<f64>, speed: f64, g: f64) -> Option<(f64, f64)> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::config::{Scenario, SimConfig};

    #[test]
    fn a_ballistic_shot_at_a_static_plate_hits_it() {
        let robot = Robot::new(&SimConfig::default());
        let target = robot.plates(0.0)[0].center.coords;
        let (yaw, pitch) = ballistic_aim(&target, 25.0, 9.8).unwrap();
        let s = score_shot(&robot, 0.0, yaw, pitch, 25.0, 9.8);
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
        let s = score_shot(&robot, 0.0, yaw, pitch, 12.0, 9.8);
        // Drop over ~0.23 s is ~0.26 m: well off a 0.125 m tall plate.
        assert!(!s.on_plate, "{s:?}");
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
        let s = score_shot(&robot, 0.0, yaw, pitch, 25.0, 9.8);
        assert!(s.miss_m > 0.15 && !s.on_plate, "{s:?}");
    }
}
