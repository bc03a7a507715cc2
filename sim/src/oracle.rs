//! The oracle aimer: the arena's own gimbal, shooter and dispersion driven by an aimer that
//! knows every plate's true future, so that `bench aim` can say how much of what is physically
//! hittable hawkeye hits (`hit_rate / oracle_hit_rate`).
//!
//! The oracle runs on a virtual clock, with no camera and no pipeline, against the same
//! [`World`] the configuration describes (the same seed gives the same robots and motions). It
//! commands the simulated gimbal ([`SimGimbal`], the configured time constant, rate and
//! acceleration limits and command latency) at the camera's frame rate, as hawkeye's commands
//! arrive, and fires through the same shooter the simulated MCU models: the configured fire
//! rate, fire delay, muzzle-speed spread and dispersion, scored by [`score_shot`].
//!
//! Knowing the truth, it aims each command at where the projectile must go for a shot fired
//! once the command has taken effect (latency and fire delay included), with the solution's
//! rate as velocity feed-forward, and fires only when a nominal projectile (no spread) from the
//! barrel's actual direction would hit an enemy plate and would still hit with the barrel one
//! dispersion standard deviation off in each direction. Two strategies are flown and the better
//! one is the oracle: following one plate (switching to the best-facing plate when it turns
//! away), and aiming at the point of the robot's plate ring that faces the gimbal, firing as a
//! plate passes (what beats a fast spinner). Base frame (x forward, y left, z up), metres,
//! radians, arena seconds.

use crate::gimbal::SimGimbal;
use crate::robot::PlatePose;
use crate::score::{score_shot, Ballistics};
use crate::world::World;
use hawkeye_shared::frames::yaw_pitch_of;
use hawkeye_shared::rng::SplitMix64;
use hawkeye_shared::Config;
use nalgebra::{Point3, Vector3};

/// Integration step of the oracle's ballistic solution, seconds (the crossing of the target's
/// range is interpolated within a step).
const SOLVE_STEP_S: f64 = 0.0005;
/// A plate is followed while the cosine between its normal and the line to the gimbal stays
/// above this (about 45°); then the best-facing plate is taken.
const KEEP_FACING_COS: f64 = 0.7;
/// Longest flight the solution considers, seconds.
const MAX_FLIGHT_S: f64 = 1.5;
/// Seed offset of the oracle's shooter noise (so it does not replay the MCU's own draws).
const SEED_SALT: u64 = 0x6f72_6163_6c65;

/// How the oracle picks its aim point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Strategy {
    /// Follow one plate's centre; switch to the best-facing plate when it turns away.
    TrackPlate,
    /// Aim at the point of the robot's plate ring facing the gimbal; fire as plates pass.
    RingCentre,
    /// The power rune: aim at the active target's centre as it will be when the projectile
    /// arrives.
    RuneTarget,
}

impl Strategy {
    /// The name reported by `bench aim` (`oracle_strategy`).
    pub fn name(self) -> &'static str {
        match self {
            Strategy::TrackPlate => "track_plate",
            Strategy::RingCentre => "ring_centre",
            Strategy::RuneTarget => "rune_target",
        }
    }
}

/// One oracle run: shots fired and hit, summed miss distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OracleRun {
    /// The strategy flown.
    pub strategy: Strategy,
    /// Projectiles fired.
    pub shots: u64,
    /// Projectiles that hit an enemy plate.
    pub hits: u64,
    /// Sum of the closest approaches to a plate centre of the shots fired, metres.
    pub miss_sum_m: f64,
    /// Virtual seconds flown.
    pub duration_s: f64,
    /// Times the oracle's own rune was fully activated (0 without a rune).
    pub rune_activations: u32,
}

impl OracleRun {
    /// Hits / shots; 0 without shots.
    pub fn hit_rate(&self) -> f64 {
        if self.shots == 0 {
            0.0
        } else {
            self.hits as f64 / self.shots as f64
        }
    }
}

/// The shooter and world the oracle flies in.
struct Shooter {
    world: World,
    physics: Ballistics,
    speed: f64,
    speed_sd: f64,
    dispersion_rad: f64,
    fire_interval_s: f64,
    fire_delay_s: f64,
    latency_s: f64,
    enemy: u8,
}

impl Shooter {
    /// The arena's shooter as `cfg` describes it (the simulated MCU's values).
    fn new(cfg: &Config) -> Self {
        let sim = &cfg.sim;
        Shooter {
            world: World::new(sim),
            physics: Ballistics {
                g: cfg.predictor.gravity_m_s2,
                drag_k: sim.drag_k(),
            },
            speed: sim.muzzle_speed_m_s(),
            speed_sd: sim.bullet_speed_sd_m_s,
            dispersion_rad: sim.dispersion_mrad * 1e-3,
            fire_interval_s: 1.0 / sim.fire_rate_hz.max(0.1),
            fire_delay_s: sim.fire_delay_ms * 1e-3,
            latency_s: sim.gimbal_command_latency_ms * 1e-3,
            enemy: sim.enemy_color as u8,
        }
    }
}

/// The (yaw, pitch) that sends a projectile of `speed` from the origin through `target`'s
/// position at the instant it arrives, fired at `t_fire`; with the flight time. `None` when out
/// of range.
fn solve_aim(
    s: &Shooter,
    t_fire: f64,
    flight_guess: f64,
    target: &dyn Fn(f64) -> Point3<f64>,
) -> Option<(f64, f64, f64)> {
    let mut tau = flight_guess;
    let mut out = None;
    for _ in 0..8 {
        let p = target(t_fire + tau);
        let d = p.x.hypot(p.y);
        let (pitch, flight) = solve_pitch(&s.physics, s.speed, d, p.z)?;
        out = Some((p.y.atan2(p.x), pitch, flight));
        let done = (flight - tau).abs() < 1e-6;
        tau = flight;
        if done {
            break;
        }
    }
    out
}

/// Height (m) and time (s) at horizontal range `d` of a projectile fired at `pitch` with
/// `speed` under `physics`; `None` if it never gets there.
fn fly_to(physics: &Ballistics, speed: f64, pitch: f64, d: f64) -> Option<(f64, f64)> {
    let mut p = Vector3::zeros();
    let mut v = Vector3::new(pitch.cos(), 0.0, pitch.sin()) * speed;
    let mut t = 0.0;
    while t < MAX_FLIGHT_S {
        let (p1, v1) = physics.step(&p, &v, SOLVE_STEP_S);
        if p1.x >= d {
            let u = (d - p.x) / (p1.x - p.x).max(1e-12);
            return Some((p.z + (p1.z - p.z) * u, t + SOLVE_STEP_S * u));
        }
        if v1.x <= 0.0 {
            return None;
        }
        (p, v, t) = (p1, v1, t + SOLVE_STEP_S);
    }
    None
}

/// The pitch (rad) whose trajectory passes height `h` at horizontal range `d` (the flat
/// solution), with its flight time; secant iteration on [`fly_to`].
fn solve_pitch(physics: &Ballistics, speed: f64, d: f64, h: f64) -> Option<(f64, f64)> {
    let mut a = h.atan2(d);
    let mut fa = fly_to(physics, speed, a, d)?.0 - h;
    let mut b = a + 0.01;
    for _ in 0..20 {
        let (zb, tb) = fly_to(physics, speed, b, d)?;
        let fb = zb - h;
        if fb.abs() < 1e-5 {
            return Some((b, tb));
        }
        let next = b - fb * (b - a) / (fb - fa);
        if !next.is_finite() || next.abs() > 1.2 {
            return None;
        }
        (a, fa, b) = (b, fb, next);
    }
    None
}

/// The plate `index` of robot `robot` at time `t`.
fn plate_at(world: &World, robot: usize, index: usize, t: f64) -> PlatePose {
    world.robots[robot].plates(t)[index]
}

/// Cosine between a plate's outward normal and the line from it to the gimbal.
fn facing(p: &PlatePose) -> f64 {
    p.normal().dot(&(-p.center.coords).normalize())
}

/// The enemy robot nearest to the gimbal at `t`, if any.
fn nearest_enemy(s: &Shooter, t: f64) -> Option<usize> {
    s.world
        .robots
        .iter()
        .enumerate()
        .filter(|(_, r)| r.color as u8 == s.enemy && r.plate_count() > 0)
        .min_by(|a, b| {
            let da = a.1.center(t).coords.norm();
            let db = b.1.center(t).coords.norm();
            da.total_cmp(&db)
        })
        .map(|(i, _)| i)
}

/// Where strategy `strategy` aims at time `t` on robot `robot`: a function of time giving the
/// aim point, and (for [`Strategy::TrackPlate`]) the plate followed, kept in `plate`.
fn aim_point<'a>(
    s: &'a Shooter,
    strategy: Strategy,
    robot: usize,
    plate: &mut Option<usize>,
    t: f64,
) -> Box<dyn Fn(f64) -> Point3<f64> + 'a> {
    let r = &s.world.robots[robot];
    match strategy {
        Strategy::RuneTarget => unreachable!("the rune is aimed at by rune_aim_point"),
        Strategy::TrackPlate => {
            let plates = r.plates(t);
            let keep = plate.filter(|&i| i < plates.len() && facing(&plates[i]) >= KEEP_FACING_COS);
            let i = keep.unwrap_or_else(|| {
                (0..plates.len())
                    .max_by(|&a, &b| facing(&plates[a]).total_cmp(&facing(&plates[b])))
                    .unwrap_or(0)
            });
            *plate = Some(i);
            Box::new(move |tt| plate_at(&s.world, robot, i, tt).center)
        }
        Strategy::RingCentre => {
            let mounts = &r.body.mounts;
            let radius = mounts.iter().map(|m| m.radius).sum::<f64>() / mounts.len() as f64;
            let dz = mounts.first().map_or(0.0, |m| m.dz);
            Box::new(move |tt| {
                let c = r.center(tt);
                let toward = Vector3::new(-c.x, -c.y, 0.0).normalize();
                c + toward * radius + Vector3::z() * dz
            })
        }
    }
}

/// The rune's active target as a function of time (base frame, metres), `None` while no target
/// is lit (the hold after an activation) or without a rune. The arm is the one active now. A real
/// shot moves the rune's state to its crossing instant at once, so while one is in flight this
/// already names the arm lit after it lands; the oracle holds fire until then (see [`fly`]), as
/// any aimer must that cannot know which arm lights next before it lights.
fn rune_aim_point(s: &Shooter, t: f64) -> Option<Box<dyn Fn(f64) -> Point3<f64> + '_>> {
    let k = {
        let mut rune = s.world.rune()?;
        rune.update(t);
        rune.active()?
    };
    Some(Box::new(move |tt| {
        s.world
            .rune()
            .map_or(Point3::origin(), |r| r.targets(tt)[k])
    }))
}

/// Whether a shot scored `v` is a hit on what the oracle aims at: an enemy plate, or the rune's
/// active target.
fn is_hit(s: &Shooter, v: &crate::score::ShotScore) -> bool {
    v.on_plate && (v.rune || s.world.robots.get(v.robot).map(|r| r.color as u8) == Some(s.enemy))
}

/// Flies `strategy` for at most `shots` shots or `duration_s` virtual seconds.
fn fly(cfg: &Config, strategy: Strategy, shots: u64, duration_s: f64) -> OracleRun {
    let sim = &cfg.sim;
    let s = Shooter::new(cfg);
    let mut gimbal = SimGimbal::from_config(sim);
    let mut rng = SplitMix64(sim.seed ^ SEED_SALT);
    let period = 1.0 / cfg.camera.fps.max(1.0);
    let mut run = OracleRun {
        strategy,
        shots: 0,
        hits: 0,
        miss_sum_m: 0.0,
        duration_s: 0.0,
        rune_activations: 0,
    };
    let (mut plate, mut flight) = (None, 0.1);
    let mut next_fire_t = 0.0;
    // When the last shot at the rune crosses its plane: the next arm is unknown until then.
    let mut rune_shot_lands = f64::NEG_INFINITY;
    let mut t = 0.0;
    while t < duration_s && run.shots < shots {
        gimbal.advance_to(t);
        let target = match strategy {
            Strategy::RuneTarget => rune_aim_point(&s, t),
            _ => nearest_enemy(&s, t).map(|robot| aim_point(&s, strategy, robot, &mut plate, t)),
        };
        if let Some(target) = target {
            // The command acts after the latency; a shot fired then leaves after the fire delay.
            let t_fire = t + s.latency_s + s.fire_delay_s;
            let dt = 0.005;
            if let (Some((y0, p0, f0)), Some((y1, p1, _))) = (
                solve_aim(&s, t_fire, flight, &*target),
                solve_aim(&s, t_fire + dt, flight, &*target),
            ) {
                flight = f0;
                let yaw_rate = crate::gimbal::wrap_angle(y1 - y0) / dt;
                gimbal.command(y0, p0, yaw_rate, (p1 - p0) / dt);
            }
        }
        // Nothing lit (the rune's hold after an activation): nothing to fire at.
        let lit = strategy != Strategy::RuneTarget
            || (t >= rune_shot_lands && s.world.rune().is_some_and(|r| r.active().is_some()));
        if t >= next_fire_t && lit {
            let (yaw, pitch) = yaw_pitch_of(&gimbal.attitude());
            let leaves = t + s.fire_delay_s;
            let sd = s.dispersion_rad;
            let sure = [(0.0, 0.0), (sd, 0.0), (-sd, 0.0), (0.0, sd), (0.0, -sd)]
                .iter()
                .all(|(dy, dp)| {
                    let v = score_shot(
                        &s.world,
                        leaves,
                        yaw + dy,
                        pitch + dp,
                        s.speed,
                        &s.physics,
                        false,
                    );
                    is_hit(&s, &v)
                });
            if sure {
                next_fire_t = t + s.fire_interval_s;
                let speed = s.speed + s.speed_sd * rng.gaussian();
                let shot = score_shot(
                    &s.world,
                    leaves,
                    yaw + sd * rng.gaussian(),
                    pitch + sd * rng.gaussian(),
                    speed,
                    &s.physics,
                    // A shot at the rune changes its state (the next arm lights up).
                    strategy == Strategy::RuneTarget,
                );
                run.shots += 1;
                run.hits += is_hit(&s, &shot) as u64;
                if shot.rune {
                    rune_shot_lands = leaves + shot.flight_s;
                }
                run.miss_sum_m += shot.miss_m;
            }
        }
        t += period;
    }
    run.duration_s = t;
    run.rune_activations = s.world.rune().map_or(0, |r| r.activations());
    run
}

/// The oracle of `cfg`'s arena: every strategy flown for at most `shots` shots or `duration_s`
/// virtual seconds, the one with the best hit rate returned. In rune mode the rune's active
/// target is aimed at ([`Strategy::RuneTarget`]; the oracle's own rune, drawn from the same seed,
/// advances with its hits). `None` when there is nothing to aim at (no enemy robot, no rune).
pub fn run(cfg: &Config, shots: u64, duration_s: f64) -> Option<OracleRun> {
    let world = World::new(&cfg.sim);
    if world.rune.is_some() {
        let r = fly(cfg, Strategy::RuneTarget, shots, duration_s);
        return (r.shots > 0).then_some(r);
    }
    if !world.robots.iter().any(|r| r.color == cfg.sim.enemy_color) {
        return None;
    }
    [Strategy::TrackPlate, Strategy::RingCentre]
        .into_iter()
        .map(|st| fly(cfg, st, shots, duration_s))
        .filter(|r| r.shots > 0)
        .max_by(|a, b| a.hit_rate().total_cmp(&b.hit_rate()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::config::{RuneMode, Scenario};

    #[test]
    fn the_ballistic_solution_hits_its_point() {
        let cfg = Config::default();
        let s = Shooter::new(&cfg);
        let target = |_t: f64| Point3::new(5.0, 1.0, 0.3);
        let (yaw, pitch, flight) = solve_aim(&s, 0.0, 0.2, &target).unwrap();
        assert!((yaw - 1.0f64.atan2(5.0)).abs() < 1e-9);
        // Gravity and drag: the barrel points above the line of sight.
        assert!(pitch > 0.3f64.atan2(26f64.sqrt()), "{pitch}");
        // Flown by the scorer's own integration, the projectile passes within a millimetre.
        let d = 26f64.sqrt();
        let (z, t) = fly_to(&s.physics, s.speed, pitch, d).unwrap();
        assert!((z - 0.3).abs() < 1e-3, "{z}");
        assert!((t - flight).abs() < 1e-6);
        // Out of range: no solution.
        assert!(solve_pitch(&s.physics, s.speed, 400.0, 0.0).is_none());
    }

    #[test]
    fn a_moving_target_is_led_by_its_flight_time() {
        let cfg = Config::default();
        let s = Shooter::new(&cfg);
        // 2 m/s to the left: the aim leads by about 2 m/s times the flight time.
        let target = |t: f64| Point3::new(4.0, 2.0 * t, 0.0);
        let (yaw, _, flight) = solve_aim(&s, 0.0, 0.1, &target).unwrap();
        let lead = 4.0 * yaw.tan();
        assert!(
            (lead - 2.0 * flight).abs() < 2e-3,
            "{lead} vs {}",
            2.0 * flight
        );
    }

    #[test]
    fn a_still_robot_is_hit_nearly_every_shot_and_dispersion_costs_hits() {
        let mut cfg = Config::default();
        cfg.sim.scenario = Scenario::Static;
        cfg.sim.distance_m = 3.0;
        cfg.sim.dispersion_mrad = 0.0;
        cfg.sim.bullet_speed_sd_m_s = 0.0;
        let r = run(&cfg, 40, 30.0).unwrap();
        assert_eq!((r.shots, r.hits), (40, 40), "{r:?}");
        // Far away with a wide dispersion, even the oracle misses.
        cfg.sim.distance_m = 8.0;
        cfg.sim.dispersion_mrad = 5.0;
        let r = run(&cfg, 60, 60.0).unwrap();
        assert!(r.shots == 60 && r.hit_rate() < 0.95, "{r:?}");
    }

    #[test]
    fn a_fast_spinner_is_best_hit_at_the_ring() {
        let mut cfg = Config::default();
        cfg.sim.scenario = Scenario::Spin;
        cfg.sim.distance_m = 4.0;
        cfg.sim.spin_rad_s = 14.0;
        let track = fly(&cfg, Strategy::TrackPlate, 60, 60.0);
        let ring = fly(&cfg, Strategy::RingCentre, 60, 60.0);
        assert!(ring.shots == 60 && ring.hit_rate() > 0.8, "{ring:?}");
        let best = run(&cfg, 60, 60.0).unwrap();
        assert!(best.hit_rate() >= track.hit_rate().max(ring.hit_rate()) - 1e-12);
    }

    #[test]
    fn the_rune_oracle_hits_the_lit_targets_of_either_rune() {
        let mut cfg = Config::default();
        cfg.sim.rune = RuneMode::Small;
        let r = run(&cfg, 40, 60.0).unwrap();
        assert_eq!(r.strategy, Strategy::RuneTarget);
        assert!(r.shots == 40 && r.hit_rate() > 0.9, "{r:?}");
        let mut big = cfg.clone();
        big.sim.rune = RuneMode::Big;
        let b = run(&big, 40, 60.0).unwrap();
        assert!(b.shots == 40 && b.hit_rate() > 0.8, "{b:?}");
        // A rune out of range (300 m) is never fired at.
        cfg.sim.rune_distance_m = 300.0;
        assert!(run(&cfg, 10, 5.0).is_none());
    }

    #[test]
    fn the_rune_oracle_activates_its_own_rune() {
        let mut cfg = Config::default();
        cfg.sim.rune = RuneMode::Small;
        cfg.sim.dispersion_mrad = 0.0;
        cfg.sim.bullet_speed_sd_m_s = 0.0;
        let r = fly(&cfg, Strategy::RuneTarget, 10, 60.0);
        assert_eq!((r.shots, r.hits), (10, 10), "{r:?}");
        // Five good hits in a row light the whole rune; ten make two activations.
        assert_eq!(r.rune_activations, 2, "{r:?}");
    }
}
