//! Simulated robots: a chassis centre that stands, strafes, spins or manoeuvres, carrying its
//! armor plates on a ring (the kind decides how many, which size, which radii and heights).
//! Base frame (x forward, y left, z up), metres, radians, seconds since the arena start.

use hawkeye_shared::config::{RobotKind, RobotSpec, Scenario, SimConfig};
use hawkeye_shared::frames::{plate_width_m, PLATE_PITCH_RAD};
use hawkeye_shared::messages::{label, plate_size, ArmorColor};
use hawkeye_shared::rng::SplitMix64;
use nalgebra::{Point3, Rotation3, Vector2, Vector3};
use std::f64::consts::TAU;

/// Pose of one plate at an instant.
#[derive(Debug, Clone, Copy)]
pub struct PlatePose {
    /// Index of the robot in the world (0 = the `[sim]` robot).
    pub robot: usize,
    /// Index on the robot (0..plate count).
    pub index: usize,
    /// Plate centre, base frame, metres.
    pub center: Point3<f64>,
    /// Plate axes in the base frame: columns x (right, seen from the front), y (down along the
    /// plate), z (into the plate, i.e. minus the outward normal).
    pub rotation: Rotation3<f64>,
    /// Light-bar centre-line distance, metres.
    pub width: f64,
    /// Plate label (see `hawkeye_shared::messages::label`).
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

/// Where a plate sits on its robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlateMount {
    /// Azimuth offset from plate 0, radians (counter-clockwise seen from above).
    pub azimuth: f64,
    /// Distance from the rotation axis, metres.
    pub radius: f64,
    /// Height above plate 0, metres.
    pub dz: f64,
}

/// Geometry of a robot kind: plate mounts, size and label.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    /// The plates.
    pub mounts: Vec<PlateMount>,
    /// Plate size (see `plate_size`).
    pub size: u8,
    /// Label on every plate.
    pub label: u8,
}

impl Body {
    /// The body of a kind. `label` applies to standard and balance robots (the others carry
    /// their own); `r1`/`r2`/`dz` override the kind's radii (plates 0/2 and 1/3) and the height
    /// of plates 1/3; `large` forces large plates.
    pub fn of_kind(
        kind: RobotKind,
        label_number: u8,
        large: bool,
        r1: Option<f64>,
        r2: Option<f64>,
        dz: Option<f64>,
    ) -> Self {
        use hawkeye_shared::frames::{
            OUTPOST_PLATE_RADIUS_M as OUTPOST, STANDARD_PLATE_RADIUS_M as STANDARD,
        };
        let (n, size, lbl, d1, d2, ddz) = match kind {
            RobotKind::Standard => (4, plate_size::SMALL, label_number, STANDARD, 0.21, 0.05),
            RobotKind::Hero => (4, plate_size::LARGE, label::HERO, 0.27, 0.24, 0.04),
            RobotKind::Balance => (2, plate_size::LARGE, label_number, 0.25, 0.25, 0.0),
            RobotKind::Outpost => (3, plate_size::SMALL, label::OUTPOST, OUTPOST, OUTPOST, 0.0),
            RobotKind::Sentry => (4, plate_size::SMALL, label::SENTRY, 0.26, 0.26, 0.0),
        };
        let (r1, r2, dz) = (r1.unwrap_or(d1), r2.unwrap_or(d2), dz.unwrap_or(ddz));
        let mounts = (0..n)
            .map(|i| {
                let odd = n == 4 && i % 2 == 1;
                PlateMount {
                    azimuth: i as f64 * TAU / n as f64,
                    radius: if odd { r2 } else { r1 },
                    dz: if odd { dz } else { 0.0 },
                }
            })
            .collect();
        Body {
            mounts,
            size: if large { plate_size::LARGE } else { size },
            label: lbl,
        }
    }
}

/// How the chassis moves.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    /// The scenario.
    pub scenario: Scenario,
    /// Mean spin rate, rad/s (counter-clockwise positive).
    pub spin_rad_s: f64,
    /// Amplitude of the sinusoidal spin-rate variation, rad/s.
    pub spin_variation_rad_s: f64,
    /// Period of the spin-rate variation, seconds.
    pub spin_variation_period_s: f64,
    /// Peak strafing speed, m/s.
    pub translate_speed_m_s: f64,
    /// Strafing amplitude, metres.
    pub translate_amplitude_m: f64,
    /// Precomputed random drive of the "maneuver" scenario.
    pub maneuver: Option<Maneuver>,
}

/// One constant-acceleration piece of a manoeuvre (plane offsets x, y from the start, metres).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Piece {
    t0: f64,
    p0: Vector2<f64>,
    v0: Vector2<f64>,
    a: Vector2<f64>,
}

/// A seeded random drive: pieces of 0.3–1.2 s of constant acceleration (within the configured
/// limit) towards the velocity that heads for a random point of the square; position and velocity
/// are continuous, the acceleration jumps (direction changes).
#[derive(Debug, Clone, PartialEq)]
pub struct Maneuver {
    pieces: Vec<Piece>,
}

/// Length of a precomputed manoeuvre, seconds (after that it holds still).
const MANEUVER_S: f64 = 3600.0;

impl Maneuver {
    /// A manoeuvre with accelerations up to `accel` m/s², speeds up to `speed` m/s, inside a
    /// square of half side `area` metres.
    pub fn new(seed: u64, accel: f64, speed: f64, area: f64) -> Self {
        let mut rng = SplitMix64(seed ^ 0x6d61_6e65_7576_6572);
        let (mut t, mut p, mut v) = (0.0, Vector2::<f64>::zeros(), Vector2::<f64>::zeros());
        let mut pieces = Vec::new();
        while t < MANEUVER_S {
            let dur = 0.3 + 0.9 * rng.next_f64();
            // Head for a random point of the square (at most `speed`), accelerating towards
            // that velocity within the limit.
            let goal = Vector2::new(rng.next_f64() - 0.5, rng.next_f64() - 0.5) * (1.2 * area);
            let wanted = ((goal - p) / 0.6).cap_magnitude(speed);
            let a = ((wanted - v) / dur).cap_magnitude(accel);
            pieces.push(Piece {
                t0: t,
                p0: p,
                v0: v,
                a,
            });
            p += v * dur + a * (0.5 * dur * dur);
            v += a * dur;
            t += dur;
        }
        Maneuver { pieces }
    }

    fn piece(&self, t: f64) -> (Piece, f64) {
        let i = self.pieces.partition_point(|p| p.t0 <= t).max(1) - 1;
        let pc = self.pieces[i];
        (pc, (t - pc.t0).clamp(0.0, MANEUVER_S))
    }

    /// Offset from the start at `t`, metres (x, y).
    pub fn offset(&self, t: f64) -> Vector2<f64> {
        let (p, dt) = self.piece(t.max(0.0));
        p.p0 + p.v0 * dt + p.a * (0.5 * dt * dt)
    }

    /// Velocity at `t`, m/s.
    pub fn velocity(&self, t: f64) -> Vector2<f64> {
        let (p, dt) = self.piece(t.max(0.0));
        p.v0 + p.a * dt
    }

    /// Acceleration at `t`, m/s².
    pub fn acceleration(&self, t: f64) -> Vector2<f64> {
        self.piece(t.max(0.0)).0.a
    }
}

/// A simulated robot.
#[derive(Debug, Clone)]
pub struct Robot {
    /// Plates, size, label.
    pub body: Body,
    /// Chassis motion.
    pub motion: Motion,
    /// Light-bar colour.
    pub color: ArmorColor,
    /// Chassis centre at t = 0, base frame, at the height of plate 0.
    pub start: Point3<f64>,
    base_azimuth: f64,
}

impl Robot {
    /// The target robot the flat `[sim]` keys describe.
    pub fn new(cfg: &SimConfig) -> Self {
        let body = Body::of_kind(
            cfg.kind,
            cfg.label,
            cfg.large_plates,
            cfg.armor_radius_m,
            cfg.armor_radius2_m,
            cfg.armor_height2_m,
        );
        let motion = Motion {
            scenario: cfg.scenario,
            spin_rad_s: cfg.spin_rad_s,
            spin_variation_rad_s: cfg.spin_variation_rad_s,
            spin_variation_period_s: cfg.spin_variation_period_s,
            translate_speed_m_s: cfg.translate_speed_m_s,
            translate_amplitude_m: cfg.translate_amplitude_m,
            maneuver: (cfg.scenario == Scenario::Maneuver).then(|| {
                Maneuver::new(
                    cfg.seed,
                    cfg.maneuver_accel_m_s2,
                    cfg.translate_speed_m_s,
                    cfg.maneuver_area_m,
                )
            }),
        };
        let start = Point3::new(cfg.distance_m, cfg.lateral_m, cfg.height_m);
        Robot::assemble(body, motion, cfg.enemy_color, start)
    }

    /// One of the `[[sim.extra_robots]]` (number `index`), in the world of `cfg`.
    pub fn from_spec(spec: &RobotSpec, index: usize, cfg: &SimConfig) -> Self {
        let body = Body::of_kind(spec.kind, spec.label, false, None, None, None);
        let motion = Motion {
            scenario: spec.scenario,
            spin_rad_s: spec.spin_rad_s,
            spin_variation_rad_s: 0.0,
            spin_variation_period_s: 1.0,
            translate_speed_m_s: spec.translate_speed_m_s,
            translate_amplitude_m: spec.translate_amplitude_m,
            maneuver: (spec.scenario == Scenario::Maneuver).then(|| {
                Maneuver::new(
                    cfg.seed.wrapping_add(index as u64 + 1),
                    cfg.maneuver_accel_m_s2,
                    spec.translate_speed_m_s,
                    cfg.maneuver_area_m,
                )
            }),
        };
        let color = if spec.enemy {
            cfg.enemy_color
        } else {
            cfg.enemy_color.other()
        };
        let start = Point3::new(spec.distance_m, spec.lateral_m, spec.height_m);
        Robot::assemble(body, motion, color, start)
    }

    fn assemble(body: Body, motion: Motion, color: ArmorColor, start: Point3<f64>) -> Self {
        // Plate 0 faces the gimbal (at the origin) at the start.
        let base_azimuth = (-start.y).atan2(-start.x);
        Robot {
            body,
            motion,
            color,
            start,
            base_azimuth,
        }
    }

    /// Chassis centre at time `t` (seconds), base frame, at the height of plate 0.
    pub fn center(&self, t: f64) -> Point3<f64> {
        let m = &self.motion;
        let off = match m.scenario {
            Scenario::Translate | Scenario::TranslateSpin => {
                let a = m.translate_amplitude_m.max(1e-3);
                Vector3::new(0.0, a * (m.translate_speed_m_s / a * t).sin(), 0.0)
            }
            Scenario::Maneuver => match &m.maneuver {
                Some(mv) => {
                    let o = mv.offset(t);
                    Vector3::new(o.x, o.y, 0.0)
                }
                None => Vector3::zeros(),
            },
            Scenario::Static | Scenario::Spin => Vector3::zeros(),
        };
        self.start + off
    }

    /// Chassis velocity at time `t`, m/s.
    pub fn velocity(&self, t: f64) -> Vector3<f64> {
        let m = &self.motion;
        match m.scenario {
            Scenario::Translate | Scenario::TranslateSpin => {
                let a = m.translate_amplitude_m.max(1e-3);
                let w = m.translate_speed_m_s / a;
                Vector3::new(0.0, a * w * (w * t).cos(), 0.0)
            }
            Scenario::Maneuver => match &m.maneuver {
                Some(mv) => {
                    let v = mv.velocity(t);
                    Vector3::new(v.x, v.y, 0.0)
                }
                None => Vector3::zeros(),
            },
            Scenario::Static | Scenario::Spin => Vector3::zeros(),
        }
    }

    /// Spin rate at time `t`, rad/s.
    pub fn spin_rate(&self, t: f64) -> f64 {
        let m = &self.motion;
        match m.scenario {
            Scenario::Spin | Scenario::TranslateSpin => {
                m.spin_rad_s + m.spin_variation_rad_s * (TAU * t / m.spin_variation_period_s).sin()
            }
            _ => 0.0,
        }
    }

    /// Azimuth of plate 0's outward normal at time `t`, radians (the closed-form integral of
    /// [`Robot::spin_rate`]).
    pub fn azimuth(&self, t: f64) -> f64 {
        let m = &self.motion;
        match m.scenario {
            Scenario::Spin | Scenario::TranslateSpin => {
                let w = TAU / m.spin_variation_period_s;
                self.base_azimuth
                    + m.spin_rad_s * t
                    + m.spin_variation_rad_s / w * (1.0 - (w * t).cos())
            }
            _ => self.base_azimuth,
        }
    }

    /// Number of plates.
    pub fn plate_count(&self) -> usize {
        self.body.mounts.len()
    }

    /// Appends the plates at time `t` to `out`, tagged with robot index `robot`.
    pub fn plates_into(&self, t: f64, robot: usize, out: &mut Vec<PlatePose>) {
        let center = self.center(t);
        let az0 = self.azimuth(t);
        let (s, co) = PLATE_PITCH_RAD.sin_cos();
        for (i, m) in self.body.mounts.iter().enumerate() {
            let az = az0 + m.azimuth;
            let n = Vector3::new(az.cos(), az.sin(), 0.0);
            let normal = n * co + Vector3::z() * s;
            let z = -normal;
            let y = n * s - Vector3::z() * co;
            let x = y.cross(&z);
            out.push(PlatePose {
                robot,
                index: i,
                center: center + n * m.radius + Vector3::z() * m.dz,
                rotation: Rotation3::from_basis_unchecked(&[x, y, z]),
                width: plate_width_m(self.body.size),
                label: self.body.label,
                size: self.body.size,
                color: self.color,
            });
        }
    }

    /// The plates at time `t` (robot index 0).
    pub fn plates(&self, t: f64) -> Vec<PlatePose> {
        let mut v = Vec::with_capacity(self.plate_count());
        self.plates_into(t, 0, &mut v);
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    #[test]
    fn plate_zero_faces_the_gimbal_and_leans_back() {
        let r = Robot::new(&SimConfig::default());
        let p = r.plates(0.0)[0];
        let n = p.normal();
        assert!(n.x < -0.9, "normal {n}");
        assert!(n.z > 0.2, "plate leans back so its normal points up: {n}");
        // Seen from the gimbal at the origin looking along +x, plate right is base -y.
        let x = p.rotation * Vector3::x();
        assert!(x.y < -0.9, "{x}");
        assert!((p.rotation.matrix().determinant() - 1.0).abs() < 1e-12);
        assert!((p.center.x - (3.0 - 0.25)).abs() < 1e-9);
    }

    #[test]
    fn standard_robot_has_two_radii_and_two_heights() {
        let r = Robot::new(&SimConfig::default());
        let p = r.plates(0.0);
        assert_eq!(p.len(), 4);
        let c = r.center(0.0);
        let radius = |q: &PlatePose| ((q.center - c).xy()).norm();
        assert!((radius(&p[0]) - 0.25).abs() < 1e-9 && (radius(&p[2]) - 0.25).abs() < 1e-9);
        assert!((radius(&p[1]) - 0.21).abs() < 1e-9 && (radius(&p[3]) - 0.21).abs() < 1e-9);
        assert!((p[1].center.z - p[0].center.z - 0.05).abs() < 1e-9);
        assert!((p[2].center.z - p[0].center.z).abs() < 1e-9);
        // Plates 90° apart.
        let az = |q: &PlatePose| (q.center.y - c.y).atan2(q.center.x - c.x);
        let d = (az(&p[1]) - az(&p[0])).rem_euclid(TAU);
        assert!((d - FRAC_PI_2).abs() < 1e-9, "{d}");
    }

    #[test]
    fn kinds_have_their_plates() {
        let count = |kind| {
            let cfg = SimConfig {
                kind,
                ..SimConfig::default()
            };
            let r = Robot::new(&cfg);
            let p = r.plates(0.0);
            (p.len(), p[0].size, p[0].label)
        };
        assert_eq!(count(RobotKind::Hero), (4, plate_size::LARGE, label::HERO));
        assert_eq!(count(RobotKind::Balance), (2, plate_size::LARGE, 3));
        assert_eq!(
            count(RobotKind::Outpost),
            (3, plate_size::SMALL, label::OUTPOST)
        );
        assert_eq!(
            count(RobotKind::Sentry),
            (4, plate_size::SMALL, label::SENTRY)
        );
        // Balance plates are opposite each other; outpost plates 120° apart.
        let cfg = SimConfig {
            kind: RobotKind::Outpost,
            ..SimConfig::default()
        };
        let r = Robot::new(&cfg);
        let c = r.center(0.0);
        let p = r.plates(0.0);
        let az = |q: &PlatePose| (q.center.y - c.y).atan2(q.center.x - c.x);
        let d = (az(&p[1]) - az(&p[0])).rem_euclid(TAU);
        assert!((d - 2.0 * PI / 3.0).abs() < 1e-9);
        assert!(((p[0].center - c).xy().norm() - 0.2765).abs() < 1e-9);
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
    fn varying_spin_azimuth_integrates_the_rate() {
        let cfg = SimConfig {
            scenario: Scenario::Spin,
            spin_rad_s: 6.0,
            spin_variation_rad_s: 3.0,
            spin_variation_period_s: 1.5,
            ..SimConfig::default()
        };
        let r = Robot::new(&cfg);
        for t in [0.0, 0.3, 0.77, 2.9] {
            let h = 1e-5;
            let num = (r.azimuth(t + h) - r.azimuth(t - h)) / (2.0 * h);
            assert!((num - r.spin_rate(t)).abs() < 1e-6, "t {t}: {num}");
        }
        let rates: Vec<f64> = (0..150).map(|i| r.spin_rate(i as f64 * 0.01)).collect();
        let max = rates.iter().cloned().fold(f64::MIN, f64::max);
        let min = rates.iter().cloned().fold(f64::MAX, f64::min);
        assert!(
            (max - 9.0).abs() < 0.01 && (min - 3.0).abs() < 0.01,
            "{min}..{max}"
        );
    }

    #[test]
    fn strafing_velocity_is_the_derivative_of_position() {
        for scenario in [
            Scenario::Translate,
            Scenario::TranslateSpin,
            Scenario::Maneuver,
        ] {
            let cfg = SimConfig {
                scenario,
                ..SimConfig::default()
            };
            let r = Robot::new(&cfg);
            for t in [0.05, 0.4, 1.3, 7.7, 33.1] {
                let h = 1e-5;
                let num = (r.center(t + h) - r.center(t - h)) / (2.0 * h);
                assert!((num - r.velocity(t)).norm() < 1e-5, "{scenario:?} t {t}");
            }
        }
        let r = Robot::new(&SimConfig {
            scenario: Scenario::Translate,
            ..SimConfig::default()
        });
        let peak = (0..1000)
            .map(|i| r.velocity(i as f64 * 0.01).norm())
            .fold(0.0, f64::max);
        assert!((peak - 1.0).abs() < 0.01);
    }

    #[test]
    fn maneuver_changes_direction_and_stays_in_its_square() {
        let area = 0.8;
        let m = Maneuver::new(7, 3.0, 1.5, area);
        let mut sign_changes = 0;
        let mut last = 0.0f64;
        let mut max_off = 0.0f64;
        let mut max_speed = 0.0f64;
        for i in 0..60_000 {
            let t = i as f64 * 0.01;
            let v = m.velocity(t);
            if v.y * last < 0.0 {
                sign_changes += 1;
            }
            if v.y != 0.0 {
                last = v.y;
            }
            max_off = max_off.max(m.offset(t).amax());
            max_speed = max_speed.max(v.amax());
            assert!(m.acceleration(t).norm() <= 3.0 + 1e-9);
        }
        assert!(
            sign_changes > 100,
            "{sign_changes} lateral direction changes in 600 s"
        );
        assert!(max_off < 2.0 * area, "strayed {max_off} m");
        assert!(max_off > 0.3 * area, "barely moved: {max_off} m");
        assert!(max_speed < 2.5, "speed {max_speed}");
        // Deterministic in the seed.
        assert_eq!(m, Maneuver::new(7, 3.0, 1.5, area));
        assert_ne!(m, Maneuver::new(8, 3.0, 1.5, area));
    }

    #[test]
    fn friendly_extra_robot_carries_the_other_colour() {
        let cfg = SimConfig::default();
        let spec = RobotSpec {
            enemy: false,
            ..RobotSpec::default()
        };
        let r = Robot::from_spec(&spec, 0, &cfg);
        assert_eq!(r.color, cfg.enemy_color.other());
        assert_eq!(r.plates(0.0)[0].label, 4);
    }
}
