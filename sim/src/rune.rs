//! The simulated power rune (能量机关): five arms around a central "R" logo, each carrying a
//! round target 0.7 m from the rotation centre, all in one vertical plane that faces the shooter.
//! The arms rotate inside that plane, the small rune at a constant π/3 rad/s, the big rune at
//! `spd(t) = a·sin(ωt + φ) + 2.090 − a` rad/s with `a`, `ω`, `φ` and the direction drawn from a
//! seed. Hitting the lit (active) target lights it for good and activates another arm; a wrong
//! hit, or no hit within the timeout, resets the rune; five good hits activate it.
//!
//! Frames and units: positions are in the base frame (x forward, y left, z up), metres; times in
//! seconds; angles in radians. Points *in* the rune plane use plane coordinates `(x, y)`: x to the
//! right and y down as the shooter sees the face, origin at the rotation centre, metres. Arm
//! angles are measured in that plane from +x towards +y, so a positive angle (and a positive
//! speed) turns clockwise as seen by the shooter.
//!
//! ```
//! use hawkeye_sim::rune::{Rune, RuneKind, RuneParams};
//! use nalgebra::Point3;
//! let mut rune = Rune::new(RuneParams::facing_origin(RuneKind::Big, Point3::new(7.0, 0.0, 1.5), 42));
//! let active = rune.active().unwrap();
//! let target = rune.targets(0.5)[active];
//! // A projectile path segment through the lit target at t = 0.5 s.
//! let shot = rune.score_segment(Point3::new(6.5, target.y, target.z), 0.5, Point3::new(7.5, target.y, target.z), 0.5);
//! assert!(shot.unwrap().hit_active);
//! ```

use hawkeye_shared::rng::SplitMix64;
use nalgebra::{Matrix3, Point3, Rotation3, Vector3};
use std::f64::consts::{PI, TAU};

pub use hawkeye_shared::rune::{
    ARM_COUNT, BIG_A_RANGE, BIG_OMEGA_RANGE, BIG_SPEED_SUM, LOGO_SIDE_M, SMALL_SPEED_RAD_S,
    TARGET_OUTER_M, TARGET_RADIUS_M, TARGET_RING_INNER_M,
};

/// Inner rings of a target: (inner, outer) radii from the target centre, metres.
const INNER_RINGS: [(f64, f64); 2] = [(0.085, 0.095), (0.050, 0.060)];
/// Radius of a target's bullseye, metres.
const BULLSEYE_M: f64 = 0.02;
/// The arm structure starts this far from the rotation centre, metres.
const ARM_START_M: f64 = 0.10;
/// Half width of the arm structure (dark body), metres.
const ARM_HALF_W: f64 = 0.05;
/// Half width of the arm's light strip, metres.
const STRIP_HALF_W: f64 = 0.035;
/// Period of the flowing chevrons of the active arm, metres along the arm.
const CHEVRON_PERIOD_M: f64 = 0.10;
/// Lit length of one chevron, metres along the arm.
const CHEVRON_LIT_M: f64 = 0.04;
/// Chevron slope: the lit stripe runs along `along + slope·|perp| = const`.
const CHEVRON_SLOPE: f64 = 1.0;
/// Outward flow speed of the chevrons, m/s.
const CHEVRON_FLOW_M_S: f64 = 0.6;
/// "R" glyph, 5 columns × 7 rows, bit 4 = leftmost column.
const R_GLYPH: [u8; 7] = [
    0b11110, 0b10001, 0b10001, 0b11110, 0b10100, 0b10010, 0b10001,
];
/// Smallest accepted timeout, seconds (keeps [`Rune::update`] finite).
const MIN_TIMEOUT_S: f64 = 1e-3;

/// Which rune: it decides the rotation law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RuneKind {
    /// Small rune: constant π/3 rad/s.
    #[default]
    Small,
    /// Big rune: `a·sin(ωt + φ) + 2.090 − a` rad/s.
    Big,
}

/// What the rune looks like and how it behaves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RuneParams {
    /// Small or big rune. Default: `Small`.
    pub kind: RuneKind,
    /// Rotation centre (the "R" logo), base frame, metres. Default: (7.0, 0.0, 1.5).
    pub center: Point3<f64>,
    /// Azimuth of the outward normal of the face (the direction the face looks towards), measured
    /// in the base frame from +x towards +y, radians. Default: π (looking back at the shooter at
    /// the origin from the default centre); see [`RuneParams::facing_origin`].
    pub normal_azimuth: f64,
    /// Colour of lit parts' cores, BGR. Default: red team core `[150, 150, 255]`.
    pub color_core: [u8; 3],
    /// Colour of lit parts' halos, BGR. Default: red team glow `[20, 20, 110]`.
    pub color_glow: [u8; 3],
    /// Colour of the unlit structure (arms, target discs), BGR, or `None` to leave it out (the
    /// background shows through where nothing is lit). Default: `Some([40, 40, 40])`.
    pub color_body: Option<[u8; 3]>,
    /// Seed of the motion draws and of the choice of active arms. Default: 0.
    pub seed: u64,
    /// The active arm must be hit within this many seconds or the rune resets (at least 1 ms).
    /// Default: 2.5.
    pub timeout_s: f64,
    /// After activation the rune stays fully lit this many seconds, then restarts. Default: 1.0.
    pub hold_s: f64,
}

impl Default for RuneParams {
    fn default() -> Self {
        Self {
            kind: RuneKind::Small,
            center: Point3::new(7.0, 0.0, 1.5),
            normal_azimuth: PI,
            color_core: [150, 150, 255],
            color_glow: [20, 20, 110],
            color_body: Some([40, 40, 40]),
            seed: 0,
            timeout_s: 2.5,
            hold_s: 1.0,
        }
    }
}

impl RuneParams {
    /// Default parameters for a rune of `kind` centred at `center` (base frame, metres) whose face
    /// looks towards the base-frame origin (in azimuth), drawing from `seed`.
    pub fn facing_origin(kind: RuneKind, center: Point3<f64>, seed: u64) -> Self {
        Self {
            kind,
            center,
            normal_azimuth: (-center.y).atan2(-center.x),
            seed,
            ..Self::default()
        }
    }
}

/// The rotation law of the arms: `θ(t)` in plane coordinates (radians, positive = clockwise as
/// seen by the shooter), with `t` in seconds since the rune was created.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RuneMotion {
    /// Small or big rune.
    pub kind: RuneKind,
    /// Angle of arm 0 at t = 0, radians.
    pub theta0: f64,
    /// Direction, +1.0 (clockwise as seen by the shooter) or −1.0.
    pub sign: f64,
    /// Big rune amplitude `a`, rad/s (0 for the small rune).
    pub a: f64,
    /// Big rune angular frequency `ω`, rad/s (0 for the small rune).
    pub omega: f64,
    /// Big rune phase `φ`, radians (0 for the small rune).
    pub phi: f64,
}

impl RuneMotion {
    /// Draws a motion from `seed`: `θ0` uniform in [0, 2π), a random direction, and for the big
    /// rune `a` uniform in [`BIG_A_RANGE`], `ω` in [`BIG_OMEGA_RANGE`] and `φ` in [0, 2π).
    pub fn draw(kind: RuneKind, seed: u64) -> Self {
        Self::draw_with(kind, &mut SplitMix64(seed))
    }

    fn draw_with(kind: RuneKind, rng: &mut SplitMix64) -> Self {
        let theta0 = rng.range(0.0, TAU);
        let sign = if rng.next_u64() & 1 == 0 { 1.0 } else { -1.0 };
        match kind {
            RuneKind::Small => Self {
                kind,
                theta0,
                sign,
                a: 0.0,
                omega: 0.0,
                phi: 0.0,
            },
            RuneKind::Big => Self {
                kind,
                theta0,
                sign,
                a: rng.range(BIG_A_RANGE.0, BIG_A_RANGE.1),
                omega: rng.range(BIG_OMEGA_RANGE.0, BIG_OMEGA_RANGE.1),
                phi: rng.range(0.0, TAU),
            },
        }
    }

    /// Angle of arm 0 at time `t` (seconds), radians: the closed-form integral of
    /// [`RuneMotion::speed`] from 0 to `t` plus `θ0` (no integration drift).
    pub fn angle(&self, t: f64) -> f64 {
        match self.kind {
            RuneKind::Small => self.theta0 + self.sign * SMALL_SPEED_RAD_S * t,
            RuneKind::Big => {
                let k = self.a / self.omega;
                self.theta0
                    + self.sign
                        * (k * (self.phi.cos() - (self.omega * t + self.phi).cos())
                            + (BIG_SPEED_SUM - self.a) * t)
            }
        }
    }

    /// Signed angular speed at time `t` (seconds), rad/s.
    pub fn speed(&self, t: f64) -> f64 {
        match self.kind {
            RuneKind::Small => self.sign * SMALL_SPEED_RAD_S,
            RuneKind::Big => {
                self.sign * (self.a * (self.omega * t + self.phi).sin() + BIG_SPEED_SUM - self.a)
            }
        }
    }
}

/// State of one arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ArmState {
    /// Dark: not to be hit.
    #[default]
    Inactive,
    /// Its target's outer ring is lit and its strip shows flowing chevrons: the one to hit.
    Active,
    /// Already activated: target rings and strip fully lit.
    Hit,
}

/// Outcome of a projectile path segment that crossed the rune plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RuneShot {
    /// Arm whose target disc (radius [`TARGET_OUTER_M`]) the crossing point lies in, if any.
    pub arm: Option<usize>,
    /// Whether that arm was the active one (and the hit counted).
    pub hit_active: bool,
    /// In-plane distance from the crossing point to the active target's centre, metres (to the
    /// nearest target's centre while no arm is active, during the post-activation hold).
    pub miss_m: f64,
    /// Whether this hit completed the rune (fifth good hit).
    pub activated: bool,
    /// The shot hit a target other than the active one and reset the rune.
    pub reset: bool,
    /// Time of the crossing, seconds (interpolated linearly between the segment's end times).
    pub t_s: f64,
    /// Crossing point in plane coordinates (x right, y down, metres from the rotation centre).
    pub plane_xy: [f64; 2],
}

/// One frame's worth of precomputed rune appearance: arm directions at a fixed time, arm states
/// and colours. Build it once per rendered frame with [`Rune::frame`] and call
/// [`RuneFrame::shade`] per pixel (no allocation, no trigonometry).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RuneFrame {
    /// Unit direction of each arm in plane coordinates, (cos, sin) of its angle.
    dirs: [[f64; 2]; ARM_COUNT],
    states: [ArmState; ARM_COUNT],
    /// Chevron phase offset along the arm, metres in [0, period).
    flow_m: f64,
    core: [u8; 3],
    glow: [u8; 3],
    body: Option<[u8; 3]>,
}

impl RuneFrame {
    /// Colour at plane coordinates `(x, y)` (x right, y down, metres from the rotation centre),
    /// or `None` where the rune has nothing there (or only unlit structure while
    /// [`RuneParams::color_body`] is `None`). Order of precedence: logo, target disc, arm.
    pub fn shade(&self, x: f64, y: f64) -> Option<[u8; 3]> {
        let ext = TARGET_RADIUS_M + TARGET_OUTER_M;
        if x * x + y * y > ext * ext {
            return None;
        }
        let half = 0.5 * LOGO_SIDE_M;
        if x.abs() <= half && y.abs() <= half {
            return Some(self.logo(x, y));
        }
        // Nearest arm by angle = largest projection on its direction.
        let mut best = 0;
        let mut along = f64::NEG_INFINITY;
        for (k, d) in self.dirs.iter().enumerate() {
            let p = d[0] * x + d[1] * y;
            if p > along {
                along = p;
                best = k;
            }
        }
        let d = self.dirs[best];
        let perp = d[0] * y - d[1] * x;
        let state = self.states[best];
        let dt = along - TARGET_RADIUS_M;
        let r2 = dt * dt + perp * perp;
        if r2 <= TARGET_OUTER_M * TARGET_OUTER_M {
            return self.target(state, r2);
        }
        if along >= ARM_START_M && perp.abs() <= ARM_HALF_W {
            return self.arm(state, along, perp.abs());
        }
        None
    }

    /// Whether nothing is drawn within `r` metres of plane point `(x, y)` (conservative: the
    /// logo square, every arm strip and every target disc count as drawn).
    pub fn empty_within(&self, x: f64, y: f64, r: f64) -> bool {
        let ext = TARGET_RADIUS_M + TARGET_OUTER_M;
        if x.hypot(y) - r > ext {
            return true;
        }
        let half = 0.5 * LOGO_SIDE_M;
        let (dx, dy) = ((x.abs() - half).max(0.0), (y.abs() - half).max(0.0));
        if dx.hypot(dy) <= r {
            return false;
        }
        for d in &self.dirs {
            let along = d[0] * x + d[1] * y;
            let perp = d[0] * y - d[1] * x;
            if (along - TARGET_RADIUS_M).hypot(perp) - TARGET_OUTER_M <= r {
                return false;
            }
            let da = (ARM_START_M - along).max(along - ext).max(0.0);
            let dp = (perp.abs() - ARM_HALF_W).max(0.0);
            if da.hypot(dp) <= r {
                return false;
            }
        }
        true
    }

    fn logo(&self, x: f64, y: f64) -> [u8; 3] {
        let cell = LOGO_SIDE_M / 7.0;
        let col = ((x + 2.5 * cell) / cell).floor();
        let row = ((y + 3.5 * cell) / cell).floor();
        if (0.0..5.0).contains(&col) && (0.0..7.0).contains(&row) {
            let bits = R_GLYPH[row as usize];
            if bits & (0b10000 >> col as u32) != 0 {
                return self.core;
            }
        }
        self.glow
    }

    fn target(&self, state: ArmState, r2: f64) -> Option<[u8; 3]> {
        if state == ArmState::Inactive {
            return self.body;
        }
        if r2 >= TARGET_RING_INNER_M * TARGET_RING_INNER_M {
            return Some(self.core);
        }
        if state == ArmState::Active {
            return self.body;
        }
        let inner = r2 <= BULLSEYE_M * BULLSEYE_M
            || INNER_RINGS
                .iter()
                .any(|&(lo, hi)| r2 >= lo * lo && r2 <= hi * hi);
        Some(if inner { self.core } else { self.glow })
    }

    fn arm(&self, state: ArmState, along: f64, perp_abs: f64) -> Option<[u8; 3]> {
        match state {
            ArmState::Inactive => self.body,
            ArmState::Hit => Some(if perp_abs <= STRIP_HALF_W {
                self.core
            } else {
                self.glow
            }),
            ArmState::Active => {
                if perp_abs > STRIP_HALF_W {
                    return self.body;
                }
                let u =
                    (along + CHEVRON_SLOPE * perp_abs - self.flow_m).rem_euclid(CHEVRON_PERIOD_M);
                if u < CHEVRON_LIT_M {
                    Some(self.core)
                } else {
                    self.body
                }
            }
        }
    }
}

/// The power rune: parameters, rotation law, per-arm states and the activation rules.
///
/// Time `t` is in seconds since creation; the rune starts with one random arm active.
#[derive(Debug, Clone)]
pub struct Rune {
    params: RuneParams,
    motion: RuneMotion,
    rot: Rotation3<f64>,
    states: [ArmState; ARM_COUNT],
    active: Option<usize>,
    /// When the active arm times out, seconds.
    deadline: f64,
    /// End of the post-activation hold, seconds, while holding.
    hold_until: Option<f64>,
    /// Latest time the logic was advanced to, seconds.
    now: f64,
    rng: SplitMix64,
    activations: u32,
    resets: u32,
    good_hits: u32,
}

impl Rune {
    /// A rune with one random arm active at t = 0. `timeout_s` below 1 ms is raised to 1 ms and a
    /// negative `hold_s` counts as 0.
    pub fn new(mut p: RuneParams) -> Self {
        // `max` also replaces a NaN.
        p.timeout_s = p.timeout_s.max(MIN_TIMEOUT_S);
        p.hold_s = p.hold_s.max(0.0);
        let mut rng = SplitMix64(p.seed);
        let motion = RuneMotion::draw_with(p.kind, &mut rng);
        let (s, c) = p.normal_azimuth.sin_cos();
        let z = Vector3::new(-c, -s, 0.0); // into the plane = minus the outward normal
        let y = Vector3::new(0.0, 0.0, -1.0); // down
        let x = y.cross(&z); // right
        let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
        let mut rune = Self {
            params: p,
            motion,
            rot,
            states: [ArmState::Inactive; ARM_COUNT],
            active: None,
            deadline: 0.0,
            hold_until: None,
            now: 0.0,
            rng,
            activations: 0,
            resets: 0,
            good_hits: 0,
        };
        rune.restart(0.0);
        rune
    }

    /// The parameters in effect (after clamping).
    pub fn params(&self) -> &RuneParams {
        &self.params
    }

    /// The rotation law drawn from the seed.
    pub fn motion(&self) -> &RuneMotion {
        &self.motion
    }

    /// Pose of the rune plane (fixed in time): the rotation centre (base frame, metres) and a
    /// rotation whose columns are, in the base frame, plane x (right as the shooter sees it),
    /// y (down) and z (into the plane = minus the outward normal). A base-frame point `p` has
    /// plane coordinates `rot.inverse() * (p − centre)`.
    pub fn plane(&self) -> (Point3<f64>, Rotation3<f64>) {
        (self.params.center, self.rot)
    }

    /// Angle of arm `k` at time `t` in plane coordinates, radians.
    pub fn arm_angle(&self, k: usize, t: f64) -> f64 {
        self.motion.angle(t) + k as f64 * (TAU / ARM_COUNT as f64)
    }

    /// Target centres of the 5 arms at time `t` (seconds), base frame, metres. Arm `k` sits at
    /// plane angle `θ(t) + k·72°`, [`TARGET_RADIUS_M`] from the centre.
    pub fn targets(&self, t: f64) -> [Point3<f64>; ARM_COUNT] {
        let theta = self.motion.angle(t);
        std::array::from_fn(|k| {
            let (s, c) = (theta + k as f64 * (TAU / ARM_COUNT as f64)).sin_cos();
            self.params.center
                + self.rot * Vector3::new(TARGET_RADIUS_M * c, TARGET_RADIUS_M * s, 0.0)
        })
    }

    /// The arm to hit now, `None` during the post-activation hold.
    pub fn active(&self) -> Option<usize> {
        self.active
    }

    /// Current state of each arm (all `Hit` during the post-activation hold).
    pub fn states(&self) -> [ArmState; ARM_COUNT] {
        self.states
    }

    /// How many times the rune was fully activated.
    pub fn activations(&self) -> u32 {
        self.activations
    }

    /// How many times it reset (wrong hit or timeout).
    pub fn resets(&self) -> u32 {
        self.resets
    }

    /// How many good hits (on the active target) were scored.
    pub fn good_hits(&self) -> u32 {
        self.good_hits
    }

    /// Latest time the activation logic was advanced to, seconds.
    pub fn now(&self) -> f64 {
        self.now
    }

    /// Advances the activation logic to `t` (seconds): applies every timeout and the end of the
    /// hold that fell due by then, each at the time it fell due (so the result does not depend
    /// on how often this is called). A `t` earlier than [`Rune::now`], or not finite, changes nothing.
    pub fn update(&mut self, t: f64) {
        if !t.is_finite() || t < self.now {
            return;
        }
        loop {
            match self.hold_until {
                Some(end) if t >= end => self.restart(end),
                Some(_) => break,
                None if t >= self.deadline => {
                    let due = self.deadline;
                    self.resets += 1;
                    self.restart(due);
                }
                None => break,
            }
        }
        self.now = t;
    }

    /// All arms inactive, one random arm active from `t`.
    fn restart(&mut self, t: f64) {
        self.states = [ArmState::Inactive; ARM_COUNT];
        let k = self.rng.below(ARM_COUNT as u64) as usize;
        self.states[k] = ArmState::Active;
        self.active = Some(k);
        self.deadline = t + self.params.timeout_s;
        self.hold_until = None;
    }

    /// Scores a projectile path segment from `p0` at `t0` to `p1` at `t1` (base frame, metres,
    /// seconds). Returns `None` unless it crosses the rune plane; a crossing is counted on the
    /// half-open rule "signed distance changes from `< 0` to `≥ 0` or back", so chained segments
    /// count a crossing once and a segment lying in (or parallel to) the plane never counts.
    /// The crossing time is interpolated linearly, the logic is first advanced to it
    /// ([`Rune::update`]), and the crossing point is tested against the target discs where they
    /// are at that time. Hitting the active target marks it `Hit` and activates a random arm not
    /// yet hit (the fifth hit activates the rune: all lit for `hold_s`, then a restart); hitting
    /// any other target (inactive or already hit) resets the rune; missing every disc changes
    /// nothing. Hits during the hold are reported but change nothing.
    pub fn score_segment(
        &mut self,
        p0: Point3<f64>,
        t0: f64,
        p1: Point3<f64>,
        t1: f64,
    ) -> Option<RuneShot> {
        let c = self.params.center;
        let n = self.rot.matrix().column(2).into_owned();
        let d0 = n.dot(&(p0 - c));
        let d1 = n.dot(&(p1 - c));
        if !(d0.is_finite() && d1.is_finite()) || (d0 < 0.0) == (d1 < 0.0) {
            return None;
        }
        let s = d0 / (d0 - d1);
        let q = p0 + (p1 - p0) * s;
        let tc = t0 + (t1 - t0) * s;
        self.update(tc);
        let local = self.rot.inverse() * (q - c);
        let (x, y) = (local.x, local.y);
        let theta = self.motion.angle(tc);
        let dist: [f64; ARM_COUNT] = std::array::from_fn(|k| {
            let (sa, ca) = (theta + k as f64 * (TAU / ARM_COUNT as f64)).sin_cos();
            (x - TARGET_RADIUS_M * ca).hypot(y - TARGET_RADIUS_M * sa)
        });
        let (nearest, nearest_d) =
            dist.iter()
                .copied()
                .enumerate()
                .fold(
                    (0, f64::INFINITY),
                    |b, (k, d)| if d < b.1 { (k, d) } else { b },
                );
        let arm = (nearest_d <= TARGET_OUTER_M).then_some(nearest);
        let mut shot = RuneShot {
            arm,
            hit_active: false,
            miss_m: self.active.map_or(nearest_d, |a| dist[a]),
            activated: false,
            reset: false,
            t_s: tc,
            plane_xy: [x, y],
        };
        if self.hold_until.is_some() {
            return Some(shot);
        }
        match arm {
            None => {}
            Some(k) if Some(k) == self.active => {
                shot.hit_active = true;
                self.good_hits += 1;
                self.states[k] = ArmState::Hit;
                let left = self
                    .states
                    .iter()
                    .filter(|&&s| s == ArmState::Inactive)
                    .count();
                if left == 0 {
                    self.activations += 1;
                    self.active = None;
                    self.hold_until = Some(tc + self.params.hold_s);
                    shot.activated = true;
                } else {
                    let pick = self.rng.below(left as u64) as usize;
                    let next = (0..ARM_COUNT)
                        .filter(|&j| self.states[j] == ArmState::Inactive)
                        .nth(pick)
                        .unwrap_or(k);
                    self.states[next] = ArmState::Active;
                    self.active = Some(next);
                    self.deadline = tc + self.params.timeout_s;
                }
            }
            Some(_) => {
                self.resets += 1;
                shot.reset = true;
                self.restart(tc);
            }
        }
        Some(shot)
    }

    /// Precomputes the appearance at time `t` (seconds) for [`RuneFrame::shade`]: arm directions,
    /// the current states (advance them first with [`Rune::update`]) and the chevron phase.
    pub fn frame(&self, t: f64) -> RuneFrame {
        let theta = self.motion.angle(t);
        RuneFrame {
            dirs: std::array::from_fn(|k| {
                let (s, c) = (theta + k as f64 * (TAU / ARM_COUNT as f64)).sin_cos();
                [c, s]
            }),
            states: self.states,
            flow_m: (CHEVRON_FLOW_M_S * t).rem_euclid(CHEVRON_PERIOD_M),
            core: self.params.color_core,
            glow: self.params.color_glow,
            body: self.params.color_body,
        }
    }

    /// Colour at plane coordinates `(x, y)` (x right, y down, metres from the rotation centre) at
    /// time `t`, or `None` where the rune has nothing. Convenience for one-off queries: per
    /// pixel, build [`Rune::frame`] once and call [`RuneFrame::shade`].
    pub fn shade(&self, x: f64, y: f64, t: f64) -> Option<[u8; 3]> {
        self.frame(t).shade(x, y)
    }

    /// Half extent of the drawn rune in the plane, metres: everything drawn lies within this
    /// radius of the rotation centre (so also in the square ±extent).
    pub fn extent(&self) -> f64 {
        TARGET_RADIUS_M + TARGET_OUTER_M
    }
}

/// The rune at one instant as a sprite for [`crate::render`]: one planar object (logo, arms,
/// targets) in the rune plane.
#[derive(Debug, Clone, Copy)]
pub struct RuneSprite {
    frame: RuneFrame,
    center: Point3<f64>,
    axes: Rotation3<f64>,
    extent: f64,
}

impl RuneSprite {
    /// The rune as it looks at time `t`, seconds (its arm states as they are now).
    pub fn new(rune: &Rune, t: f64) -> Self {
        let (center, axes) = rune.plane();
        RuneSprite {
            frame: rune.frame(t),
            center,
            axes,
            extent: rune.extent(),
        }
    }
}

impl crate::render::PlanarSprite for RuneSprite {
    fn center(&self) -> Point3<f64> {
        self.center
    }

    fn axes(&self) -> Rotation3<f64> {
        self.axes
    }

    fn half_extent(&self) -> [f64; 2] {
        [self.extent; 2]
    }

    fn shade(&self, x: f64, y: f64) -> Option<[u8; 3]> {
        self.frame.shade(x, y)
    }

    fn empty_within(&self, x: f64, y: f64, r: f64) -> bool {
        self.frame.empty_within(x, y, r)
    }

    fn adaptive_sampling(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CORE: [u8; 3] = [150, 150, 255];
    const GLOW: [u8; 3] = [20, 20, 110];
    const BODY: [u8; 3] = [40, 40, 40];

    fn rune(kind: RuneKind, seed: u64) -> Rune {
        Rune::new(RuneParams::facing_origin(
            kind,
            Point3::new(6.0, 2.0, 1.6),
            seed,
        ))
    }

    /// A short segment through plane point (x, y) perpendicular to the plane, crossing at `t`.
    fn through(r: &Rune, x: f64, y: f64) -> (Point3<f64>, Point3<f64>) {
        let (c, rot) = r.plane();
        let q = c + rot * Vector3::new(x, y, 0.0);
        let n = rot * Vector3::z();
        (q - n * 0.3, q + n * 0.3)
    }

    fn shoot_arm(r: &mut Rune, k: usize, t: f64, offset: f64) -> Option<RuneShot> {
        let a = r.arm_angle(k, t);
        // Offset tangentially (perpendicular to the arm), so no other target gets closer.
        let x = TARGET_RADIUS_M * a.cos() - offset * a.sin();
        let y = TARGET_RADIUS_M * a.sin() + offset * a.cos();
        let (p0, p1) = through(r, x, y);
        r.score_segment(p0, t, p1, t)
    }

    fn count(r: &Rune, s: ArmState) -> usize {
        r.states().iter().filter(|&&x| x == s).count()
    }

    #[test]
    fn big_rune_draws_stay_in_rule_ranges_and_mean_speed_is_2090_minus_a() {
        let mut signs = [0; 2];
        for seed in 0..300 {
            let m = RuneMotion::draw(RuneKind::Big, seed);
            assert!((0.780..=1.045).contains(&m.a), "a = {}", m.a);
            assert!((1.884..=2.000).contains(&m.omega), "ω = {}", m.omega);
            assert!((0.0..TAU).contains(&m.phi));
            assert!(m.sign == 1.0 || m.sign == -1.0);
            signs[(m.sign > 0.0) as usize] += 1;
            // Mean over 3 whole periods, from the closed form and from sampled speeds.
            let t_end = 3.0 * TAU / m.omega;
            let mean_angle = (m.angle(t_end) - m.angle(0.0)) / t_end;
            assert!(
                (mean_angle.abs() - (2.090 - m.a)).abs() < 1e-9,
                "{mean_angle}"
            );
            let n = 6000;
            let h = t_end / n as f64;
            let sampled: f64 =
                (0..n).map(|i| m.speed((i as f64 + 0.5) * h)).sum::<f64>() / n as f64;
            assert!((sampled.abs() - (2.090 - m.a)).abs() < 1e-6, "{sampled}");
            assert!((sampled - mean_angle).abs() < 1e-6);
            // The speed swings between 2.090 − 2a and 2.090, never reversing.
            let (lo, hi) = (0..n)
                .map(|i| m.speed(i as f64 * h).abs())
                .fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
                    (lo.min(v), hi.max(v))
                });
            assert!((hi - 2.090).abs() < 1e-4 && (lo - (2.090 - 2.0 * m.a)).abs() < 1e-4);
        }
        assert!(signs[0] > 100 && signs[1] > 100, "directions {signs:?}");
    }

    #[test]
    fn angle_derivative_equals_speed_for_both_kinds() {
        for seed in 0..50 {
            for kind in [RuneKind::Small, RuneKind::Big] {
                let m = RuneMotion::draw(kind, seed);
                let h = 1e-5;
                for i in 0..200 {
                    let t = i as f64 * 0.137;
                    let d = (m.angle(t + h) - m.angle(t - h)) / (2.0 * h);
                    assert!((d - m.speed(t)).abs() < 1e-6, "{kind:?} seed {seed} t {t}");
                }
                assert!((m.angle(0.0) - m.theta0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn small_rune_turns_pi_over_3_per_second_in_the_drawn_direction() {
        for seed in 0..20 {
            let m = RuneMotion::draw(RuneKind::Small, seed);
            for i in 0..10 {
                let t = i as f64 * 0.7;
                let step = m.angle(t + 1.0) - m.angle(t);
                assert!((step - m.sign * PI / 3.0).abs() < 1e-12);
                assert_eq!(m.speed(t), m.sign * PI / 3.0);
            }
        }
    }

    #[test]
    fn plane_faces_the_shooter_and_is_upright() {
        let r = rune(RuneKind::Small, 1);
        let (c, rot) = r.plane();
        let m = rot.matrix();
        assert!((m.determinant() - 1.0).abs() < 1e-12);
        assert!((m.transpose() * m - Matrix3::identity()).norm() < 1e-12);
        let into = m.column(2).into_owned();
        let to_plane = (c - Point3::origin()).normalize();
        // Into the plane points away from the origin (horizontally).
        let horiz = Vector3::new(to_plane.x, to_plane.y, 0.0).normalize();
        assert!((into - horiz).norm() < 1e-12);
        assert_eq!(m.column(1).into_owned(), Vector3::new(0.0, 0.0, -1.0));
        // Right as seen from the shooter: for a rune straight ahead, right is −y (base).
        let ahead = Rune::new(RuneParams::default());
        let x = ahead.plane().1.matrix().column(0).into_owned();
        assert!((x - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn targets_are_07_m_out_72_deg_apart_in_the_plane_and_turn_by_theta() {
        for kind in [RuneKind::Small, RuneKind::Big] {
            let r = rune(kind, 7);
            let (c, rot) = r.plane();
            let n = rot * Vector3::z();
            for i in 0..40 {
                let t = i as f64 * 0.31;
                let ts = r.targets(t);
                let theta = r.motion().angle(t);
                for k in 0..ARM_COUNT {
                    let v = ts[k] - c;
                    assert!((v.norm() - 0.7).abs() < 1e-12);
                    assert!(n.dot(&v).abs() < 1e-12);
                    let local = rot.inverse() * v;
                    let a = theta + k as f64 * TAU / 5.0;
                    assert!((local.x - 0.7 * a.cos()).abs() < 1e-12);
                    assert!((local.y - 0.7 * a.sin()).abs() < 1e-12);
                    let w = ts[(k + 1) % ARM_COUNT] - c;
                    let ang = (v.dot(&w) / (v.norm() * w.norm())).acos();
                    assert!((ang - 72f64.to_radians()).abs() < 1e-9);
                }
            }
        }
    }

    #[test]
    fn shade_lights_active_ring_darkens_inactive_and_fully_lights_hit() {
        let mut r = rune(RuneKind::Big, 3);
        let t = 0.4;
        let act = r.active().unwrap();
        let at = |r: &Rune, k: usize, rad: f64, t: f64| {
            let a = r.arm_angle(k, t);
            let (x, y) = (
                (TARGET_RADIUS_M + rad) * a.cos(),
                (TARGET_RADIUS_M + rad) * a.sin(),
            );
            r.shade(x, y, t)
        };
        let other = (act + 2) % ARM_COUNT;
        assert_eq!(at(&r, act, 0.135, t), Some(CORE));
        assert_eq!(at(&r, act, -0.135, t), Some(CORE));
        assert_eq!(at(&r, act, 0.0, t), Some(BODY)); // active: only the outer ring is lit
        assert_eq!(at(&r, other, 0.135, t), Some(BODY));
        assert_eq!(at(&r, other, 0.0, t), Some(BODY));
        assert_eq!(at(&r, act, 0.16, t), None); // just outside the disc
                                                // Without a body colour, unlit structure is transparent.
        let mut p = *r.params();
        p.color_body = None;
        let bare = Rune::new(p);
        assert_eq!(at(&bare, (bare.active().unwrap() + 1) % 5, 0.135, t), None);
        // Hit the active target: its inner rings and bullseye light up too.
        assert!(shoot_arm(&mut r, act, t, 0.0).unwrap().hit_active);
        assert_eq!(at(&r, act, 0.0, t), Some(CORE));
        assert_eq!(at(&r, act, 0.09, t), Some(CORE));
        assert_eq!(at(&r, act, 0.07, t), Some(GLOW));
        assert_eq!(at(&r, act, 0.135, t), Some(CORE));
        // Hit arm strip is lit; an inactive arm strip is body.
        let a = r.arm_angle(act, t);
        assert_eq!(r.shade(0.3 * a.cos(), 0.3 * a.sin(), t), Some(CORE));
        let inact = (0..5)
            .find(|&k| r.states()[k] == ArmState::Inactive)
            .unwrap();
        let a = r.arm_angle(inact, t);
        assert_eq!(r.shade(0.3 * a.cos(), 0.3 * a.sin(), t), Some(BODY));
    }

    #[test]
    fn active_strip_shows_chevrons_that_flow_outward() {
        let r = rune(RuneKind::Small, 5);
        let k = r.active().unwrap();
        let t = 1.0;
        let a = r.arm_angle(k, t);
        let lit_at = |along: f64, tt: f64| {
            let a = a + r.motion().angle(tt) - r.motion().angle(t);
            r.shade(along * a.cos(), along * a.sin(), tt) == Some(CORE)
        };
        let samples: Vec<bool> = (0..300)
            .map(|i| lit_at(0.12 + i as f64 * 0.0013, t))
            .collect();
        let lit = samples.iter().filter(|&&b| b).count() as f64 / samples.len() as f64;
        assert!(
            (lit - CHEVRON_LIT_M / CHEVRON_PERIOD_M).abs() < 0.05,
            "lit fraction {lit}"
        );
        // After dt, the pattern seen along the arm moved out by flow·dt.
        let dt = 0.05;
        for i in 0..200 {
            let along = 0.15 + i as f64 * 0.0015 + 0.00037; // off the stripe edges
            assert_eq!(
                lit_at(along, t),
                lit_at(along + CHEVRON_FLOW_M_S * dt, t + dt),
                "along {along}"
            );
        }
    }

    #[test]
    fn shade_draws_the_logo_and_nothing_outside_the_extent() {
        let r = rune(RuneKind::Big, 9);
        let t = 2.0;
        assert_eq!(r.shade(0.0, 0.0, t), Some(CORE)); // the R's bowl crossbar
        assert_eq!(r.shade(-0.02, 0.0, t), Some(CORE)); // its stem
        assert_eq!(r.shade(0.039, -0.039, t), Some(GLOW)); // logo corner
        assert_eq!(r.shade(2.0, 0.0, t), None);
        assert_eq!(r.shade(0.0, -0.86, t), None);
        let f = r.frame(t);
        let e = r.extent();
        let mut drawn = 0;
        for i in 0..200 {
            for j in 0..200 {
                let (x, y) = (-1.0 + i as f64 * 0.01, -1.0 + j as f64 * 0.01);
                let s = f.shade(x, y);
                assert_eq!(s, r.shade(x, y, t));
                if s.is_some() {
                    drawn += 1;
                    assert!(x.hypot(y) <= e + 1e-12);
                }
            }
        }
        // Five discs of r = 0.15 alone cover ~0.35 m² = ~3500 cells of 1 cm².
        assert!(drawn > 3500, "{drawn}");
    }

    #[test]
    fn hitting_the_active_target_marks_it_hit_and_activates_another() {
        let mut r = rune(RuneKind::Big, 11);
        let k = r.active().unwrap();
        assert_eq!(count(&r, ArmState::Active), 1);
        let shot = shoot_arm(&mut r, k, 1.3, 0.0).unwrap();
        assert_eq!(shot.arm, Some(k));
        assert!(shot.hit_active && !shot.activated);
        assert!(shot.miss_m < 1e-9);
        assert!((shot.t_s - 1.3).abs() < 1e-12);
        assert_eq!(r.states()[k], ArmState::Hit);
        let next = r.active().unwrap();
        assert_ne!(next, k);
        assert_eq!(r.states()[next], ArmState::Active);
        assert_eq!(count(&r, ArmState::Inactive), 3);
        assert_eq!(r.good_hits(), 1);
    }

    #[test]
    fn hitting_a_non_active_arm_resets_the_rune() {
        for seed in 0..20 {
            let mut r = rune(RuneKind::Small, seed);
            let k = r.active().unwrap();
            shoot_arm(&mut r, k, 0.5, 0.0).unwrap();
            let wrong = (0..5)
                .find(|&j| r.states()[j] == ArmState::Inactive)
                .unwrap();
            let shot = shoot_arm(&mut r, wrong, 0.8, 0.0).unwrap();
            assert_eq!(shot.arm, Some(wrong));
            assert!(!shot.hit_active);
            assert!(shot.miss_m > 0.5); // far from the active target
            assert_eq!(count(&r, ArmState::Hit), 0);
            assert_eq!(count(&r, ArmState::Active), 1);
            assert_eq!(count(&r, ArmState::Inactive), 4);
            assert_eq!(r.resets(), 1);
            // Hitting an already hit arm also resets.
            let k = r.active().unwrap();
            shoot_arm(&mut r, k, 1.0, 0.0).unwrap();
            shoot_arm(&mut r, k, 1.1, 0.0).unwrap();
            assert_eq!(count(&r, ArmState::Hit), 0);
            assert_eq!(r.resets(), 2);
        }
    }

    #[test]
    fn five_good_hits_activate_hold_then_restart() {
        let mut r = rune(RuneKind::Big, 21);
        let mut seen = Vec::new();
        for i in 0..5 {
            let t = 0.5 + i as f64 * 0.6; // each hit inside the 2.5 s timeout
            r.update(t);
            let k = r.active().unwrap();
            assert!(!seen.contains(&k));
            seen.push(k);
            let shot = shoot_arm(&mut r, k, t, 0.05).unwrap();
            assert!(shot.hit_active);
            assert_eq!(shot.activated, i == 4);
        }
        assert_eq!(r.activations(), 1);
        assert_eq!(r.active(), None);
        assert_eq!(count(&r, ArmState::Hit), 5);
        let t_done = 0.5 + 4.0 * 0.6;
        // Hits during the hold change nothing.
        let shot = shoot_arm(&mut r, 0, t_done + 0.5, 0.0).unwrap();
        assert!(!shot.hit_active && shot.arm == Some(0));
        assert_eq!(count(&r, ArmState::Hit), 5);
        r.update(t_done + 0.99);
        assert_eq!(count(&r, ArmState::Hit), 5);
        r.update(t_done + 1.01);
        assert_eq!(count(&r, ArmState::Active), 1);
        assert_eq!(count(&r, ArmState::Inactive), 4);
        assert_eq!(r.resets(), 0);
        // The restarted arm times out 2.5 s after the hold ended, not after the update.
        r.update(t_done + 1.0 + 2.49);
        assert_eq!(r.resets(), 0);
        r.update(t_done + 1.0 + 2.51);
        assert_eq!(r.resets(), 1);
    }

    #[test]
    fn no_hit_within_25_s_resets() {
        let mut r = rune(RuneKind::Small, 4);
        let k = r.active().unwrap();
        shoot_arm(&mut r, k, 1.0, 0.0).unwrap();
        let next = r.active().unwrap();
        r.update(3.49);
        assert_eq!(r.states()[k], ArmState::Hit);
        assert_eq!(r.active(), Some(next));
        r.update(3.51);
        assert_eq!(r.resets(), 1);
        assert_eq!(count(&r, ArmState::Hit), 0);
        assert_eq!(count(&r, ArmState::Active), 1);
        // A long gap applies each 2.5 s timeout in turn, whatever the update cadence.
        let mut a = rune(RuneKind::Small, 4);
        let mut b = a.clone();
        a.update(10.1);
        for i in 0..=101 {
            b.update(i as f64 * 0.1);
        }
        assert_eq!(a.resets(), 4);
        assert_eq!((a.resets(), a.active()), (b.resets(), b.active()));
    }

    #[test]
    fn segments_parallel_to_or_short_of_the_plane_score_nothing() {
        let mut r = rune(RuneKind::Big, 2);
        let (c, rot) = r.plane();
        let n = rot * Vector3::z();
        let x = rot * Vector3::x();
        let before = r.states();
        // Parallel, in front of the plane.
        let p = c - n * 0.2;
        assert_eq!(r.score_segment(p, 0.0, p + x, 0.1), None);
        // Lying in the plane.
        assert_eq!(r.score_segment(c, 0.0, c + x, 0.1), None);
        // Heading for the plane but stopping 1 cm short.
        assert_eq!(r.score_segment(c - n * 0.5, 0.0, c - n * 0.01, 0.1), None);
        assert_eq!(r.states(), before);
        // Chained segments through the plane count the crossing once.
        let hits = [c - n * 0.2, c, c + n * 0.2]
            .windows(2)
            .filter_map(|w| r.score_segment(w[0], 0.0, w[1], 0.0))
            .count();
        assert_eq!(hits, 1);
    }

    #[test]
    fn hit_radius_is_the_015_m_disc() {
        for seed in 0..10 {
            let mut r = rune(RuneKind::Big, seed);
            let k = r.active().unwrap();
            let far = shoot_arm(&mut r, k, 0.7, 0.2).unwrap();
            assert_eq!(far.arm, None);
            assert!(!far.hit_active);
            assert!((far.miss_m - 0.2).abs() < 1e-9);
            assert_eq!(r.active(), Some(k)); // a clean miss changes nothing
            assert_eq!(r.resets(), 0);
            let near = shoot_arm(&mut r, k, 0.7, 0.1).unwrap();
            assert_eq!(near.arm, Some(k));
            assert!(near.hit_active);
            assert!((near.miss_m - 0.1).abs() < 1e-9);
        }
    }

    #[test]
    fn crossing_time_is_interpolated_and_targets_are_taken_there() {
        let mut r = rune(RuneKind::Big, 8);
        let k = r.active().unwrap();
        let tc = 0.5;
        let a = r.arm_angle(k, tc);
        let (q0, q1) = through(&r, TARGET_RADIUS_M * a.cos(), TARGET_RADIUS_M * a.sin());
        // Crossing happens halfway through the segment, at tc.
        let shot = r.score_segment(q0, tc - 0.001, q1, tc + 0.001).unwrap();
        assert!((shot.t_s - tc).abs() < 1e-12);
        assert!(shot.miss_m < 1e-9 && shot.hit_active);
        // The same point, once the arms have turned half the arm spacing further, lies between
        // two targets.
        let m = *r.motion();
        let late_t = (1..100_000)
            .map(|i| tc + i as f64 * 1e-4)
            .find(|&tt| (m.angle(tt) - m.angle(tc)).abs() >= PI / 5.0)
            .unwrap();
        let mut r2 = rune(RuneKind::Big, 8);
        let late = r2.score_segment(q0, late_t, q1, late_t).unwrap();
        assert_eq!((late.arm, r2.resets()), (None, 0));
        assert!((late.miss_m - 2.0 * 0.7 * (PI / 10.0).sin()).abs() < 1e-3);
    }

    #[test]
    fn same_seed_same_rune_different_seed_different_rune() {
        let play = |seed| {
            let mut r = rune(RuneKind::Big, seed);
            let mut seq = vec![r.active().unwrap()];
            for i in 0..4 {
                let k = r.active().unwrap();
                shoot_arm(&mut r, k, 0.3 * i as f64, 0.0).unwrap();
                seq.push(r.active().unwrap_or(9));
            }
            (*r.motion(), seq)
        };
        assert_eq!(play(5), play(5));
        assert_ne!(play(5).0, play(6).0);
    }

    #[test]
    fn empty_within_never_hides_a_drawn_point() {
        let mut rune = Rune::new(RuneParams::facing_origin(
            RuneKind::Big,
            Point3::new(7.0, 0.0, 1.0),
            3,
        ));
        rune.update(0.4);
        let f = rune.frame(0.4);
        let (mut empty, mut total) = (0, 0);
        for i in 0..60 {
            for j in 0..60 {
                let (x, y) = (-0.9 + 0.03 * i as f64, -0.9 + 0.03 * j as f64);
                let r = 0.02;
                total += 1;
                if f.empty_within(x, y, r) {
                    empty += 1;
                    for k in 0..16 {
                        let a = k as f64 * std::f64::consts::TAU / 16.0;
                        for rr in [0.0, r / 2.0, r] {
                            let (px, py) = (x + rr * a.cos(), y + rr * a.sin());
                            assert!(f.shade(px, py).is_none(), "({px}, {py}) drawn");
                        }
                    }
                }
            }
        }
        // Most of the rune's square is empty between the arms.
        assert!(empty * 2 > total, "{empty} of {total} empty");
    }
}
