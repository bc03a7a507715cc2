//! Scores a shot: flies a projectile from the gimbal centre at the given yaw and pitch under
//! gravity and quadratic drag (RK4, 0.2 ms steps) through the moving plates of the world: a hit
//! is a crossing of a plate's plane inside the plate; the miss distance is the closest approach
//! to a plate centre. Base frame, metres, seconds.

use crate::robot::PlatePose;
use crate::world::World;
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
    /// Whether the projectile crossed a plate inside its light-bar width × body height.
    pub on_plate: bool,
    /// Flight time to the closest approach, seconds.
    pub flight_s: f64,
    /// Index of the plate hit, or the one the shot came closest to.
    pub plate: usize,
    /// Index of that plate's robot in the world.
    pub robot: usize,
    /// The shot was scored against the power rune: `plate` is the arm, `on_plate` a hit on the
    /// active target, `miss_m` the distance from the active target's centre in the rune plane.
    pub rune: bool,
    /// Rune only: this hit was the fifth good one and activated the rune.
    pub rune_activated: bool,
    /// Rune only: the shot hit a target other than the active one and reset the rune.
    pub rune_reset: bool,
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
/// (radians, base frame) and muzzle speed (m/s) against every plate of `world`.
///
/// A hit is the projectile crossing a plate's plane from the front, inside the plate, with the
/// plate moving (each step intersects the segment the projectile flew with the plate planes at
/// both ends of the step); plates seen closer than 15° to edge-on deflect it. The projectile stops
/// at the first plate it hits. The miss distance is the closest approach to a plate centre.
///
/// Against the rune, a `real` shot changes its activation state (a hit on the active target
/// lights it, a wrong hit resets it); a virtual one (`real = false`, an aim command scored as if
/// fired) is scored on a copy.
pub fn score_shot(
    world: &World,
    t_fire: f64,
    yaw: f64,
    pitch: f64,
    speed: f64,
    physics: &Ballistics,
    real: bool,
) -> ShotScore {
    let dir = Vector3::new(
        pitch.cos() * yaw.cos(),
        pitch.cos() * yaw.sin(),
        pitch.sin(),
    );
    let mut pos = Vector3::zeros();
    let mut vel = dir * speed;
    let reach = world.reach(t_fire) + 1.0;
    let mut best = ShotScore {
        miss_m: f64::INFINITY,
        on_plate: false,
        flight_s: 0.0,
        plate: 0,
        robot: 0,
        rune: false,
        rune_activated: false,
        rune_reset: false,
    };
    let mut rune_copy = if real {
        None
    } else {
        world.rune().map(|r| r.clone())
    };
    let mut now: Vec<PlatePose> = Vec::new();
    let mut next: Vec<PlatePose> = Vec::new();
    world.plates_into(t_fire, &mut now);
    let mut tau = 0.0;
    while tau <= MAX_FLIGHT_S && pos.norm() <= reach {
        let (pos1, vel1) = physics.step(&pos, &vel, STEP_S);
        next.clear();
        world.plates_into(t_fire + tau + STEP_S, &mut next);
        let t0 = t_fire + tau;
        let rune_shot = match (&mut rune_copy, real) {
            (Some(r), _) => r.score_segment(pos.into(), t0, pos1.into(), t0 + STEP_S),
            (None, true) => world
                .rune()
                .and_then(|mut r| r.score_segment(pos.into(), t0, pos1.into(), t0 + STEP_S)),
            (None, false) => None,
        };
        if let Some(r) = rune_shot {
            return ShotScore {
                miss_m: r.miss_m,
                on_plate: r.hit_active,
                flight_s: r.t_s - t_fire,
                plate: r.arm.unwrap_or(0),
                robot: 0,
                rune: true,
                rune_activated: r.activated,
                rune_reset: r.reset,
            };
        }
        let travel = (pos1 - pos).normalize();
        for (p0, p1) in now.iter().zip(&next) {
            if p0.normal().dot(&-travel) < MIN_FACING_COS {
                continue;
            }
            let off = pos - p0.center.coords;
            if off.norm() < best.miss_m {
                best.miss_m = off.norm();
                best.flight_s = tau;
                best.plate = p0.index;
                best.robot = p0.robot;
            }
            let s0 = p0.normal().dot(&off);
            let s1 = p1.normal().dot(&(pos1 - p1.center.coords));
            if s0 > 0.0 && s1 <= 0.0 {
                let f = s0 / (s0 - s1);
                let x = pos + (pos1 - pos) * f;
                let c = p0.center.coords + (p1.center.coords - p0.center.coords) * f;
                let local = p0.rotation.inverse() * (x - c);
                if local.x.abs() <= p0.width / 2.0 && local.y.abs() <= PLATE_HEIGHT_M / 2.0 {
                    return ShotScore {
                        miss_m: best.miss_m.min(local.xy().norm()),
                        on_plate: true,
                        flight_s: tau + f * STEP_S,
                        plate: p0.index,
                        robot: p0.robot,
                        rune: false,
                        rune_activated: false,
                        rune_reset: false,
                    };
                }
            }
        }
        (pos, vel) = (pos1, vel1);
        std::mem::swap(&mut now, &mut next);
        tau += STEP_S;
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::Robot;
    use hawkeye_shared::config::{Scenario, SimConfig};

    fn world(cfg: &SimConfig) -> World {
        World::new(cfg)
    }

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
        let w = world(&SimConfig::default());
        let target = w.robots[0].plates(0.0)[0].center.coords;
        let (yaw, pitch) = ballistic_aim(&target, 25.0, 9.8).unwrap();
        let s = score_shot(&w, 0.0, yaw, pitch, 25.0, &VACUUM, true);
        assert!(s.miss_m < 0.01, "{s:?}");
        assert!(s.on_plate && s.plate == 0);
        assert!((s.flight_s - 0.11).abs() < 0.01, "{s:?}");
    }

    #[test]
    fn aiming_straight_without_gravity_compensation_drops_below_the_plate() {
        let w = world(&SimConfig::default());
        let target = w.robots[0].plates(0.0)[0].center.coords;
        let yaw = target.y.atan2(target.x);
        let pitch = target.z.atan2(target.x);
        let s = score_shot(&w, 0.0, yaw, pitch, 12.0, &VACUUM, true);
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
        let w = world(&cfg);
        // At t = 0 the robot moves at full speed; aiming at its current position lags by
        // v · flight ≈ 0.22 m.
        let target = w.robots[0].plates(0.0)[0].center.coords;
        let (yaw, pitch) = ballistic_aim(&target, 25.0, 9.8).unwrap();
        let s = score_shot(&w, 0.0, yaw, pitch, 25.0, &VACUUM, true);
        assert!(s.miss_m > 0.15 && !s.on_plate, "{s:?}");
        // Leading by the flight time hits.
        let lead = Robot::new(&cfg).plates(0.11)[0].center.coords;
        let (yaw, pitch) = ballistic_aim(&lead, 25.0, 9.8).unwrap();
        let s = score_shot(&w, 0.0, yaw, pitch, 25.0, &VACUUM, true);
        assert!(s.on_plate, "{s:?}");
    }

    #[test]
    fn the_swept_test_catches_a_plate_edge_and_the_first_plate_stops_the_ball() {
        let w = world(&SimConfig::default());
        let p = w.robots[0].plates(0.0)[0];
        // Aim at a point just inside the plate's right edge, then just outside.
        for (x, hit) in [(p.width / 2.0 - 0.004, true), (p.width / 2.0 + 0.01, false)] {
            let target = p.point(x, 0.0).coords;
            let (yaw, pitch) = ballistic_aim(&target, 25.0, 9.8).unwrap();
            let s = score_shot(&w, 0.0, yaw, pitch, 25.0, &VACUUM, true);
            assert_eq!(s.on_plate, hit, "x {x}: {s:?}");
        }
        // A robot straight behind another: the front one takes the hit.
        let cfg = SimConfig {
            extra_robots: vec![hawkeye_shared::config::RobotSpec {
                distance_m: 5.0,
                lateral_m: 0.0,
                height_m: -0.1,
                ..Default::default()
            }],
            ..SimConfig::default()
        };
        let w = world(&cfg);
        let target = w.robots[0].plates(0.0)[0].center.coords;
        let (yaw, pitch) = ballistic_aim(&target, 25.0, 9.8).unwrap();
        let s = score_shot(&w, 0.0, yaw, pitch, 25.0, &VACUUM, true);
        assert!(s.on_plate && s.robot == 0, "{s:?}");
    }

    #[test]
    fn a_fast_spinning_plate_is_hit_where_it_will_be() {
        let cfg = SimConfig {
            scenario: Scenario::Spin,
            spin_rad_s: 10.0,
            ..SimConfig::default()
        };
        let w = world(&cfg);
        // Aim at where plate 0's centre is at the arrival time (~0.11 s); aiming at where it
        // is at the shot misses (it turns ~63° meanwhile).
        let now = w.robots[0].plates(0.0)[0].center.coords;
        let (yaw, pitch) = ballistic_aim(&now, 25.0, 9.8).unwrap();
        let s = score_shot(&w, 0.0, yaw, pitch, 25.0, &VACUUM, true);
        assert!(!(s.on_plate && s.plate == 0), "{s:?}");
        let mut t = 0.11;
        for _ in 0..5 {
            let c = w.robots[0].plates(t)[0].center.coords;
            t = c.norm() / 25.0;
        }
        let later = w.robots[0].plates(t)[0].center.coords;
        let (yaw, pitch) = ballistic_aim(&later, 25.0, 9.8).unwrap();
        let s = score_shot(&w, 0.0, yaw, pitch, 25.0, &VACUUM, true);
        assert!(s.on_plate && s.plate == 0, "{s:?}");
    }

    #[test]
    fn rune_shots_score_the_active_target_and_only_real_ones_count() {
        let cfg = SimConfig {
            rune: hawkeye_shared::config::RuneMode::Small,
            ..SimConfig::default()
        };
        let w = world(&cfg);
        let active = w.rune().unwrap().active().unwrap();
        // Lead the rotating target by the flight time (~0.3 s at 7 m).
        let mut t = 0.3;
        for _ in 0..5 {
            t = w.rune().unwrap().targets(t)[active].coords.norm() / 25.0;
        }
        let aim = w.rune().unwrap().targets(t)[active].coords;
        let (yaw, pitch) = ballistic_aim(&aim, 25.0, 9.8).unwrap();
        let virt = score_shot(&w, 0.0, yaw, pitch, 25.0, &VACUUM, false);
        assert!(
            virt.rune && virt.on_plate && virt.plate == active,
            "{virt:?}"
        );
        assert!(virt.miss_m < 0.03, "{virt:?}");
        assert_eq!(
            w.rune().unwrap().good_hits(),
            0,
            "a virtual shot changes nothing"
        );
        let real = score_shot(&w, 0.0, yaw, pitch, 25.0, &VACUUM, true);
        assert!(real.on_plate, "{real:?}");
        assert_eq!(w.rune().unwrap().good_hits(), 1);
        assert_ne!(
            w.rune().unwrap().active(),
            Some(active),
            "another arm lights up"
        );
        // Aiming at the rune centre hits no target.
        let centre = w.rune().unwrap().plane().0.coords;
        let (yaw, pitch) = ballistic_aim(&centre, 25.0, 9.8).unwrap();
        let s = score_shot(&w, 0.0, yaw, pitch, 25.0, &VACUUM, false);
        assert!(
            s.rune && !s.on_plate && (s.miss_m - 0.7).abs() < 0.05,
            "{s:?}"
        );
    }
}
