//! The whole-robot extended Kalman filter (one per robot, updated by every plate of it that is
//! seen; rm_vision's armor tracker EKF), base frame (x forward, y left, z up; metres, radians,
//! seconds). Which plates belong to which robot is decided upstream, by the plate tracks'
//! number vote ([`crate::plate_tracker`]).
//!
//! State (13): centre `x, vx, y, vy, z, vz` (z at the height of plates 0/2), yaw of plate 0's
//! outward normal and its rate ω, radius `r1` of plates 0/2, radius `r2` of plates 1/3, the
//! height offset `dz` of plates 1/3 (4-plate robots; a 2-plate balance and the 3-plate outpost
//! use `r1` only), the horizontal centre acceleration `ax, ay` and the yaw's angular
//! acceleration `α` (state 14). Plate `i` sits at yaw `yaw + 2πi/n`, `centre + r_i (cos, sin)`.
//!
//! Motion model: the yaw rate carries a Singer angular acceleration (driven by white angular
//! jerk [`EkfParams::yaw_jerk_noise`], decaying with [`EkfParams::yaw_accel_tau`]): a driver who
//! varies the spin (8 ± 4 rad/s over 2 s reaches ±12.6 rad/s²) turns the plates by ½αT² ≈ 0.3
//! rad more or less than a constant rate over a 0.22 s lead, a whole plate's width at 0.25 m;
//! `yaw_jerk_noise = 0` pins α at zero (constant rate). The centre is constant-velocity plus a Singer
//! acceleration (first-order Gauss–Markov with time constant [`EkfParams::accel_tau`], driven by
//! white jerk [`EkfParams::jerk_noise`]). A strafing robot's acceleration is smooth (a
//! sinusoidal dodge reaches ~3 m/s² but its jerk stays ~5 m/s³), so estimating it removes most
//! of the lag a constant-velocity model has at each reversal over a 0.2 s lead, while the decay
//! keeps an old acceleration from being extrapolated for long. `jerk_noise = 0` pins the
//! acceleration at zero: the plain constant-velocity filter.
//! Measurement: one plate's centre (x, y, z) and its yaw; the plate index is the one whose
//! predicted yaw is nearest the measured yaw (so plate switches are explicit).

use crate::wrap;
use nalgebra::{Matrix3, Point3, SMatrix, SVector, Vector3};
use std::f64::consts::TAU;

/// Dimension of the state.
pub const N: usize = 14;
/// State vector.
pub type State = SVector<f64, N>;
/// State covariance.
pub type Cov = SMatrix<f64, N, N>;

/// State indices.
pub mod ix {
    /// Centre x, m.
    pub const X: usize = 0;
    /// Centre x velocity, m/s.
    pub const VX: usize = 1;
    /// Centre y, m.
    pub const Y: usize = 2;
    /// Centre y velocity, m/s.
    pub const VY: usize = 3;
    /// Centre z (plates 0/2), m.
    pub const Z: usize = 4;
    /// Centre z velocity, m/s.
    pub const VZ: usize = 5;
    /// Yaw of plate 0's outward normal, rad.
    pub const YAW: usize = 6;
    /// Yaw rate ω, rad/s.
    pub const W: usize = 7;
    /// Radius of plates 0/2, m.
    pub const R1: usize = 8;
    /// Radius of plates 1/3, m.
    pub const R2: usize = 9;
    /// Height of plates 1/3 above plates 0/2, m.
    pub const DZ: usize = 10;
    /// Centre x acceleration, m/s².
    pub const AX: usize = 11;
    /// Centre y acceleration, m/s².
    pub const AY: usize = 12;
    /// Yaw angular acceleration α, rad/s².
    pub const ALPHA: usize = 13;
}

/// Initial standard deviations of the state in [`ix`] order and units, up to [`ix::DZ`]:
/// centre x, vx, y, vy, z, vz, yaw, ω, r1, r2, dz (the centre acceleration's is
/// [`INITIAL_ACCEL_SIGMA_M_S2`]).
const INITIAL_SIGMA: [f64; 11] = [0.1, 1.5, 0.1, 1.5, 0.05, 0.3, 0.3, 12.0, 0.06, 0.06, 0.04];
/// Initial standard deviation of the centre acceleration, m/s² (0 when the acceleration states
/// are off, `jerk_noise = 0`).
const INITIAL_ACCEL_SIGMA_M_S2: f64 = 2.0;
/// Initial standard deviation of the yaw's angular acceleration, rad/s² (0 when that state is
/// off, `yaw_jerk_noise = 0`).
const INITIAL_ALPHA_SIGMA_RAD_S2: f64 = 6.0;
/// The centre's vertical white-acceleration density as a fraction of the horizontal one
/// ([`EkfParams::accel_noise`]): robots drive, they hardly move up and down.
const VERTICAL_ACCEL_NOISE_RATIO: f64 = 0.05;
/// Random-walk density of the geometry states (r1, r2, dz), m²/s: constant for a robot, slowly
/// learnt.
const GEOMETRY_RANDOM_WALK_M2_S: f64 = 1e-6;
/// Shortest correlation time of the Singer acceleration, s (keeps the decay finite).
const MIN_ACCEL_TAU_S: f64 = 1e-3;
/// Plate radii the filter may estimate, metres (every robot in the rules lies within).
const RADIUS_RANGE_M: (f64, f64) = (0.12, 0.4);
/// Largest height offset of plates 1/3 from plates 0/2 the filter may estimate, ± metres.
const MAX_HEIGHT_OFFSET_M: f64 = 0.15;

/// Noise settings of the filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfParams {
    /// Centre white-acceleration density, (m/s²)²·s (on top of the modelled acceleration).
    pub accel_noise: f64,
    /// White-jerk density driving the centre acceleration states, (m/s³)²·s; 0 disables them.
    pub jerk_noise: f64,
    /// Correlation time of the centre acceleration, s.
    pub accel_tau: f64,
    /// Yaw white angular-acceleration density, (rad/s²)²·s (on top of the modelled α).
    pub yaw_accel_noise: f64,
    /// White angular-jerk density driving the yaw's angular acceleration α, (rad/s³)²·s; 0
    /// disables it (constant yaw rate).
    pub yaw_jerk_noise: f64,
    /// Correlation time of the yaw's angular acceleration, s.
    pub yaw_accel_tau: f64,
    /// Lateral position sigma, m.
    pub lateral_sigma: f64,
    /// Depth (line-of-sight) position sigma, m.
    pub depth_sigma: f64,
    /// Plate yaw sigma, rad.
    pub yaw_sigma: f64,
    /// NIS rejection threshold (4 dof).
    pub nis_gate: f64,
}

/// Outcome of one measurement update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateOutcome {
    /// Plate index the measurement was assigned to.
    pub plate: usize,
    /// Normalised innovation squared.
    pub nis: f64,
    /// Fused (false: rejected by the NIS gate).
    pub accepted: bool,
}

/// A predicted plate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlatePrediction {
    /// Plate index.
    pub index: usize,
    /// Centre, base frame, m.
    pub position: Point3<f64>,
    /// Yaw of the outward normal, rad.
    pub yaw: f64,
}

/// The whole-robot EKF.
#[derive(Debug, Clone)]
pub struct RobotEkf {
    /// State estimate.
    pub x: State,
    /// Covariance.
    pub p: Cov,
    /// Time of the estimate, s.
    pub t: f64,
    /// Plates on the robot (2, 3 or 4).
    pub plates: usize,
    params: EkfParams,
}

impl RobotEkf {
    /// Takes new noises and gates for the steps that follow (the live keys of
    /// `[predictor]`); the state and its covariance stay. The jerk densities, which decide at
    /// the start whether the acceleration states are used, are kept as the filter began.
    pub fn set_params(&mut self, params: EkfParams) {
        self.params = EkfParams {
            jerk_noise: self.params.jerk_noise,
            yaw_jerk_noise: self.params.yaw_jerk_noise,
            ..params
        };
    }

    /// Starts a filter from one plate at `plate_position` (m) with outward-normal yaw
    /// `plate_yaw` (rad; the plate becomes plate 0), radius guess `radius` (m), `plates` plates,
    /// at time `t_s` (s).
    pub fn new(
        plate_position: &Point3<f64>,
        plate_yaw: f64,
        radius: f64,
        plates: usize,
        t_s: f64,
        params: EkfParams,
    ) -> Self {
        let mut x = State::zeros();
        x[ix::X] = plate_position.x - radius * plate_yaw.cos();
        x[ix::Y] = plate_position.y - radius * plate_yaw.sin();
        x[ix::Z] = plate_position.z;
        x[ix::YAW] = plate_yaw;
        x[ix::R1] = radius;
        x[ix::R2] = radius;
        let mut p = Cov::zeros();
        let accel0 = if params.jerk_noise > 0.0 {
            INITIAL_ACCEL_SIGMA_M_S2
        } else {
            0.0
        };
        let alpha0 = if params.yaw_jerk_noise > 0.0 {
            INITIAL_ALPHA_SIGMA_RAD_S2
        } else {
            0.0
        };
        for (i, v) in INITIAL_SIGMA
            .iter()
            .chain(&[accel0, accel0, alpha0])
            .enumerate()
        {
            p[(i, i)] = v * v;
        }
        RobotEkf {
            x,
            p,
            t: t_s,
            plates: plates.clamp(2, 4),
            params,
        }
    }

    fn radius_index(&self, plate: usize) -> usize {
        if self.plates == 4 && plate % 2 == 1 {
            ix::R2
        } else {
            ix::R1
        }
    }

    /// Plate `index` of state `state`.
    fn plate_of(&self, state: &State, index: usize) -> PlatePrediction {
        let yaw = state[ix::YAW] + TAU * index as f64 / self.plates as f64;
        let r = state[self.radius_index(index)];
        let dz = if self.plates == 4 && index % 2 == 1 {
            state[ix::DZ]
        } else {
            0.0
        };
        PlatePrediction {
            index,
            position: Point3::new(
                state[ix::X] + r * yaw.cos(),
                state[ix::Y] + r * yaw.sin(),
                state[ix::Z] + dz,
            ),
            yaw,
        }
    }

    /// Singer-model coefficients over `dt`: (position gain, velocity gain, decay) of the
    /// acceleration, so `p += v dt + a·g_p`, `v += a·g_v`, `a *= decay`.
    fn singer(&self, dt: f64) -> (f64, f64, f64) {
        singer(self.params.jerk_noise, self.params.accel_tau, dt)
    }

    /// [`Self::singer`] of the yaw's angular acceleration.
    fn yaw_singer(&self, dt: f64) -> (f64, f64, f64) {
        singer(self.params.yaw_jerk_noise, self.params.yaw_accel_tau, dt)
    }

    /// The state extrapolated `dt` seconds ahead (yaw rate and centre velocity plus their
    /// decaying accelerations).
    pub fn state_after(&self, dt: f64) -> State {
        let (gp, gv, decay) = self.singer(dt);
        let (yp, yv, ydecay) = self.yaw_singer(dt);
        let mut x = self.x;
        x[ix::X] += x[ix::VX] * dt + x[ix::AX] * gp;
        x[ix::Y] += x[ix::VY] * dt + x[ix::AY] * gp;
        x[ix::VX] += x[ix::AX] * gv;
        x[ix::VY] += x[ix::AY] * gv;
        x[ix::AX] *= decay;
        x[ix::AY] *= decay;
        x[ix::Z] += x[ix::VZ] * dt;
        x[ix::YAW] += x[ix::W] * dt + x[ix::ALPHA] * yp;
        x[ix::W] += x[ix::ALPHA] * yv;
        x[ix::ALPHA] *= ydecay;
        x
    }

    /// The plates `dt` seconds after the estimate.
    pub fn plates_after(&self, dt: f64) -> Vec<PlatePrediction> {
        let x = self.state_after(dt);
        (0..self.plates).map(|i| self.plate_of(&x, i)).collect()
    }

    /// Centre position, m.
    pub fn center(&self) -> Point3<f64> {
        Point3::new(self.x[ix::X], self.x[ix::Y], self.x[ix::Z])
    }

    /// Centre velocity, m/s.
    pub fn velocity(&self) -> Vector3<f64> {
        Vector3::new(self.x[ix::VX], self.x[ix::VY], self.x[ix::VZ])
    }

    /// Yaw rate, rad/s.
    pub fn omega(&self) -> f64 {
        self.x[ix::W]
    }

    /// Propagates to time `t_s`, seconds (earlier times are ignored).
    pub fn predict(&mut self, t_s: f64) {
        let dt = t_s - self.t;
        if dt <= 0.0 {
            return;
        }
        let mut f = Cov::identity();
        for (a, b) in [
            (ix::X, ix::VX),
            (ix::Y, ix::VY),
            (ix::Z, ix::VZ),
            (ix::YAW, ix::W),
        ] {
            f[(a, b)] = dt;
        }
        let (gp, gv, decay) = self.singer(dt);
        for (p_, v_, a_) in [(ix::X, ix::VX, ix::AX), (ix::Y, ix::VY, ix::AY)] {
            f[(p_, a_)] = gp;
            f[(v_, a_)] = gv;
            f[(a_, a_)] = decay;
        }
        let (yp, yv, ydecay) = self.yaw_singer(dt);
        f[(ix::YAW, ix::ALPHA)] = yp;
        f[(ix::W, ix::ALPHA)] = yv;
        f[(ix::ALPHA, ix::ALPHA)] = ydecay;
        let mut q = Cov::zeros();
        let (q11, q12, q22) = (dt.powi(3) / 3.0, dt.powi(2) / 2.0, dt);
        for (a, b, s) in [
            (ix::X, ix::VX, self.params.accel_noise),
            (ix::Y, ix::VY, self.params.accel_noise),
            (
                ix::Z,
                ix::VZ,
                self.params.accel_noise * VERTICAL_ACCEL_NOISE_RATIO,
            ),
            (ix::YAW, ix::W, self.params.yaw_accel_noise),
        ] {
            q[(a, a)] = q11 * s;
            q[(a, b)] = q12 * s;
            q[(b, a)] = q12 * s;
            q[(b, b)] = q22 * s;
        }
        for i in [ix::R1, ix::R2, ix::DZ] {
            q[(i, i)] = GEOMETRY_RANDOM_WALK_M2_S * dt;
        }
        // White jerk into the (position, velocity, acceleration) triples.
        let sj = self.params.jerk_noise;
        if sj > 0.0 {
            let m = jerk_block(dt);
            for ids in [[ix::X, ix::VX, ix::AX], [ix::Y, ix::VY, ix::AY]] {
                for (r, &i) in ids.iter().enumerate() {
                    for (c, &j) in ids.iter().enumerate() {
                        q[(i, j)] += m[r][c] * sj;
                    }
                }
            }
        }
        let sa = self.params.yaw_jerk_noise;
        if sa > 0.0 {
            let ids = [ix::YAW, ix::W, ix::ALPHA];
            let m = jerk_block(dt);
            for (r, &i) in ids.iter().enumerate() {
                for (c, &j) in ids.iter().enumerate() {
                    q[(i, j)] += m[r][c] * sa;
                }
            }
        }
        self.x = self.state_after(dt);
        self.p = f * self.p * f.transpose() + q;
        self.t = t_s;
    }

    /// The plate index whose predicted yaw is nearest `yaw`, skipping `taken`.
    pub fn nearest_plate(&self, yaw: f64, taken: Option<usize>) -> usize {
        (0..self.plates)
            .filter(|i| Some(*i) != taken)
            .min_by(|a, b| {
                let da = wrap(self.plate_of(&self.x, *a).yaw - yaw).abs();
                let db = wrap(self.plate_of(&self.x, *b).yaw - yaw).abs();
                da.total_cmp(&db)
            })
            .unwrap_or(0)
    }

    /// Plate indices for plates seen with outward-normal yaws `yaws` (distinct plates of one
    /// robot): one plate takes its nearest; two take the pair of distinct indices with the
    /// smaller total yaw distance, whatever order they come in (a greedy choice in list order
    /// lets a badly measured, turned plate take the index the other one needs).
    pub fn assign_plates(&self, yaws: &[f64]) -> Vec<usize> {
        let d = |i: usize, y: f64| wrap(self.plate_of(&self.x, i).yaw - y).abs();
        match yaws {
            [a, b] => {
                let (ia, ib) = {
                    let ia = self.nearest_plate(*a, None);
                    (ia, self.nearest_plate(*b, Some(ia)))
                };
                let (ja, jb) = {
                    let jb = self.nearest_plate(*b, None);
                    (self.nearest_plate(*a, Some(jb)), jb)
                };
                if d(ja, *a) + d(jb, *b) < d(ia, *a) + d(ib, *b) {
                    vec![ja, jb]
                } else {
                    vec![ia, ib]
                }
            }
            _ => {
                let mut taken = None;
                yaws.iter()
                    .map(|y| {
                        let i = self.nearest_plate(*y, taken);
                        taken = Some(i);
                        i
                    })
                    .collect()
            }
        }
    }

    /// Fuses one plate seen at `pos` with outward-normal yaw `yaw`, assigned to plate `plate`
    /// (see [`RobotEkf::nearest_plate`]). Position noise is lateral/depth along the line of sight
    /// from the gimbal. Rejected when the NIS exceeds the gate.
    pub fn update(&mut self, pos: &Point3<f64>, yaw: f64, plate: usize) -> UpdateOutcome {
        let pp = self.plate_of(&self.x, plate);
        let ri = self.radius_index(plate);
        let r = self.x[ri];
        let mut h = SMatrix::<f64, 4, N>::zeros();
        h[(0, ix::X)] = 1.0;
        h[(0, ix::YAW)] = -r * pp.yaw.sin();
        h[(0, ri)] = pp.yaw.cos();
        h[(1, ix::Y)] = 1.0;
        h[(1, ix::YAW)] = r * pp.yaw.cos();
        h[(1, ri)] = pp.yaw.sin();
        h[(2, ix::Z)] = 1.0;
        if self.plates == 4 && plate % 2 == 1 {
            h[(2, ix::DZ)] = 1.0;
        }
        h[(3, ix::YAW)] = 1.0;
        let los = pos.coords.try_normalize(1e-9).unwrap_or(Vector3::x());
        let a = los
            .cross(&Vector3::z())
            .try_normalize(1e-9)
            .unwrap_or(Vector3::y());
        let b = los.cross(&a);
        let basis = Matrix3::from_columns(&[a, b, los]);
        let (sl, sd) = (self.params.lateral_sigma, self.params.depth_sigma);
        let r3 = basis
            * Matrix3::from_diagonal(&Vector3::new(sl * sl, sl * sl, sd * sd))
            * basis.transpose();
        let mut rm = SMatrix::<f64, 4, 4>::zeros();
        rm.fixed_view_mut::<3, 3>(0, 0).copy_from(&r3);
        rm[(3, 3)] = self.params.yaw_sigma * self.params.yaw_sigma;
        let innov = SVector::<f64, 4>::new(
            pos.x - pp.position.x,
            pos.y - pp.position.y,
            pos.z - pp.position.z,
            wrap(yaw - pp.yaw),
        );
        let s = h * self.p * h.transpose() + rm;
        let Some(s_inv) = s.try_inverse() else {
            return UpdateOutcome {
                plate,
                nis: f64::INFINITY,
                accepted: false,
            };
        };
        let nis = (innov.transpose() * s_inv * innov)[(0, 0)];
        if nis.is_nan() || nis > self.params.nis_gate {
            return UpdateOutcome {
                plate,
                nis,
                accepted: false,
            };
        }
        let k = self.p * h.transpose() * s_inv;
        self.x += k * innov;
        let i_kh = Cov::identity() - k * h;
        self.p = i_kh * self.p * i_kh.transpose() + k * rm * k.transpose();
        self.x[ix::YAW] = wrap(self.x[ix::YAW]);
        for i in [ix::R1, ix::R2] {
            self.x[i] = self.x[i].clamp(RADIUS_RANGE_M.0, RADIUS_RANGE_M.1);
        }
        self.x[ix::DZ] = self.x[ix::DZ].clamp(-MAX_HEIGHT_OFFSET_M, MAX_HEIGHT_OFFSET_M);
        UpdateOutcome {
            plate,
            nis,
            accepted: true,
        }
    }
}

/// Singer-model coefficients over `dt` of an acceleration with white-jerk density `jerk_noise`
/// and correlation time `tau`: (position gain, velocity gain, decay), all 0 when `jerk_noise`
/// is 0 (the acceleration state is off).
fn singer(jerk_noise: f64, tau: f64, dt: f64) -> (f64, f64, f64) {
    if jerk_noise <= 0.0 {
        return (0.0, 0.0, 0.0);
    }
    let tau = tau.max(MIN_ACCEL_TAU_S);
    let e = (-dt / tau).exp();
    (tau * tau * (e - 1.0 + dt / tau), tau * (1.0 - e), e)
}

/// The covariance a unit white jerk adds over `dt` to (position, velocity, acceleration).
fn jerk_block(dt: f64) -> [[f64; 3]; 3] {
    [
        [dt.powi(5) / 20.0, dt.powi(4) / 8.0, dt.powi(3) / 6.0],
        [dt.powi(4) / 8.0, dt.powi(3) / 3.0, dt.powi(2) / 2.0],
        [dt.powi(3) / 6.0, dt.powi(2) / 2.0, dt],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chain::Chain;
    use hawkeye_shared::config::{ExtrinsicsConfig, Scenario, SimConfig};
    use hawkeye_shared::frames::{attitude_from_yaw_pitch, camera_to_gimbal};
    use hawkeye_shared::rng::SplitMix64;
    use hawkeye_sim::robot::Robot;

    fn params() -> EkfParams {
        EkfParams {
            accel_noise: 4.0,
            jerk_noise: 0.0,
            accel_tau: 0.5,
            yaw_accel_noise: 20.0,
            yaw_jerk_noise: 0.0,
            yaw_accel_tau: 0.5,
            lateral_sigma: 0.01,
            depth_sigma: 0.04,
            yaw_sigma: 8f64.to_radians(),
            nis_gate: 25.0,
        }
    }

    /// Replays `robot` at 100 Hz for `secs`: visible plates (facing the gun within 60°) go
    /// through the real chain (base → camera with the gimbal on the robot, noise added in the
    /// camera frame, back to base). Returns the filter and the worst centre/ω errors over the
    /// last second.
    fn replay(robot: &Robot, secs: f64, plates: usize, seed: u64) -> (RobotEkf, f64, f64, f64) {
        let out = replay_with(robot, secs, plates, seed, params());
        (out.ekf, out.centre, out.omega, out.radius)
    }

    /// What [`replay_with`] found over the last second of a replay.
    struct Replay {
        ekf: RobotEkf,
        /// Worst centre error, m.
        centre: f64,
        /// Worst ω error, rad/s.
        omega: f64,
        /// Worst r1 error, m.
        radius: f64,
        /// Worst error of the centre predicted 0.2 s ahead (the lead of a 4 m shot) across the
        /// line of sight, m.
        ahead: f64,
        /// RMS error of the plates' yaw predicted 0.2 s ahead (modulo the plate spacing), rad.
        yaw_ahead_rms: f64,
    }

    /// [`replay`] with given noise settings.
    fn replay_with(
        robot: &Robot,
        secs: f64,
        plates: usize,
        seed: u64,
        params: EkfParams,
    ) -> Replay {
        let ext = ExtrinsicsConfig {
            rotation_rpy_deg: [0.0; 3],
            translation_m: [0.08, 0.0, 0.04],
        };
        let chain = Chain::new(&ext);
        let c2g = camera_to_gimbal(&ext);
        let mut rng = SplitMix64(seed);
        let mut ekf: Option<RobotEkf> = None;
        let (mut worst_c, mut worst_w, mut worst_r) = (0.0f64, 0.0f64, 0.0f64);
        let mut worst_ahead = 0.0f64;
        let (mut yaw_sq, mut yaw_n) = (0.0f64, 0u32);
        let n = (secs * 100.0) as usize;
        for k in 0..n {
            let t = k as f64 * 0.01;
            let c = robot.center(t);
            let att = attitude_from_yaw_pitch(c.y.atan2(c.x), 0.0);
            let mut seen = Vec::new();
            for pl in robot.plates(t) {
                let facing = pl.normal().xy().dot(&(-pl.center.coords.xy()).normalize());
                if facing < 0.5 {
                    continue;
                }
                let cam = c2g.inverse() * (att.inverse() * pl.center);
                let noisy = cam
                    + Vector3::new(
                        0.004 * rng.gaussian(),
                        0.004 * rng.gaussian(),
                        0.03 * rng.gaussian(),
                    );
                let base = chain.camera_to_base(&noisy, &att);
                let n = pl.normal();
                let yaw = n.y.atan2(n.x) + 5f64.to_radians() * rng.gaussian();
                seen.push((base, yaw));
            }
            match &mut ekf {
                None => {
                    if let Some((p, y)) = seen.first() {
                        ekf = Some(RobotEkf::new(p, *y, 0.25, plates, t, params));
                    }
                }
                Some(f) => {
                    f.predict(t);
                    let mut taken = None;
                    for (p, y) in &seen {
                        let i = f.nearest_plate(*y, taken);
                        taken = Some(i);
                        f.update(p, *y, i);
                    }
                    if t > secs - 1.0 {
                        worst_c = worst_c.max((f.center().xy() - c.xy()).norm());
                        worst_w = worst_w.max((f.omega() - robot.spin_rate(t)).abs());
                        worst_r = worst_r.max((f.x[ix::R1] - 0.25).abs());
                        let ahead = f.state_after(0.2);
                        let truth = robot.center(t + 0.2);
                        // Lateral (across the line of sight, base y here): what decides a hit.
                        worst_ahead = worst_ahead.max((ahead[ix::Y] - truth.y).abs());
                        let spacing = TAU / plates as f64;
                        let e = wrap(ahead[ix::YAW] - robot.azimuth(t + 0.2));
                        let e = e - spacing * (e / spacing).round();
                        yaw_sq += e * e;
                        yaw_n += 1;
                    }
                }
            }
        }
        Replay {
            ekf: ekf.unwrap(),
            centre: worst_c,
            omega: worst_w,
            radius: worst_r,
            ahead: worst_ahead,
            yaw_ahead_rms: (yaw_sq / f64::from(yaw_n.max(1))).sqrt(),
        }
    }

    fn spin(w: f64, variation: f64) -> Robot {
        Robot::new(&SimConfig {
            scenario: Scenario::Spin,
            distance_m: 4.0,
            spin_rad_s: w,
            spin_variation_rad_s: variation,
            spin_variation_period_s: 4.0,
            ..SimConfig::default()
        })
    }

    #[test]
    fn converges_on_a_robot_spinning_at_7_rad_s() {
        let (f, c, w, r) = replay(&spin(7.0, 0.0), 4.0, 4, 1);
        assert!(c < 0.05, "centre error {c}");
        assert!(w < 1.0, "ω error {w} (ω {})", f.omega());
        assert!(r < 0.05, "r1 error {r}");
        assert!((f.x[ix::R2] - 0.21).abs() < 0.06, "r2 {}", f.x[ix::R2]);
    }

    #[test]
    fn converges_on_a_robot_spinning_at_14_rad_s() {
        let (f, c, w, _) = replay(&spin(-14.0, 0.0), 4.0, 4, 2);
        assert!(c < 0.06, "centre error {c}");
        assert!(w < 1.5, "ω error {w} (ω {})", f.omega());
    }

    #[test]
    fn follows_a_spin_reversal_without_diverging() {
        // ω = 5 sin-varying by ±9 rad/s: it reverses twice per 4 s period.
        let (f, c, w, _) = replay(&spin(0.0, 9.0), 6.0, 4, 3);
        assert!(c < 0.08, "centre error {c}");
        assert!(w < 3.0, "ω error {w} (ω {})", f.omega());
        assert!(f.x.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn tracks_a_strafing_robot_centre_and_velocity() {
        let robot = Robot::new(&SimConfig {
            scenario: Scenario::Translate,
            distance_m: 4.0,
            ..SimConfig::default()
        });
        let (f, c, w, _) = replay(&robot, 4.0, 4, 4);
        assert!(c < 0.06, "centre error {c}");
        assert!(w < 1.2, "ω error {w}");
        let v = robot.velocity(3.99);
        assert!((f.velocity() - v).norm() < 0.35, "{} vs {v}", f.velocity());
    }

    #[test]
    fn the_acceleration_states_cut_the_lead_error_on_a_strafing_robot() {
        // ±0.8 m at 1.5 m/s: up to 2.8 m/s² at the reversals.
        let robot = Robot::new(&SimConfig {
            scenario: Scenario::Translate,
            distance_m: 4.0,
            ..SimConfig::default()
        });
        let cv = EkfParams {
            accel_noise: 150.0,
            ..params()
        };
        let singer = EkfParams {
            accel_noise: 1.0,
            jerk_noise: 100.0,
            ..params()
        };
        let mut worst = [0.0f64; 2];
        for seed in 10..14 {
            for (k, p) in [cv, singer].into_iter().enumerate() {
                let out = replay_with(&robot, 6.0, 4, seed, p);
                assert!(out.ekf.x.iter().all(|v| v.is_finite()));
                worst[k] = worst[k].max(out.ahead);
            }
        }
        let [cv_err, singer_err] = worst;
        assert!(
            singer_err < 0.12 && singer_err < 0.6 * cv_err,
            "0.2 s-ahead centre error: Singer {singer_err:.3} m, constant velocity {cv_err:.3} m"
        );
    }

    #[test]
    fn the_angular_acceleration_state_cuts_the_yaw_lead_error_of_a_varying_spin() {
        // 8 ± 4 rad/s over a 2 s period (spin-varying-4m): up to ±12.6 rad/s².
        let robot = Robot::new(&SimConfig {
            scenario: Scenario::Spin,
            distance_m: 4.0,
            spin_rad_s: 8.0,
            spin_variation_rad_s: 4.0,
            spin_variation_period_s: 2.0,
            ..SimConfig::default()
        });
        let constant = params();
        let alpha = EkfParams {
            yaw_accel_noise: 5.0,
            yaw_jerk_noise: 2000.0,
            ..params()
        };
        let steady = spin(7.0, 0.0);
        let (mut varying, mut still) = ([0.0f64; 2], [0.0f64; 2]);
        for seed in 20..23 {
            for (k, p) in [constant, alpha].into_iter().enumerate() {
                let out = replay_with(&robot, 6.0, 4, seed, p);
                assert!(out.ekf.x.iter().all(|v| v.is_finite()));
                varying[k] += out.yaw_ahead_rms / 3.0;
                still[k] += replay_with(&steady, 6.0, 4, seed, p).yaw_ahead_rms / 3.0;
            }
        }
        assert!(
            varying[1] < 0.85 * varying[0],
            "0.2 s-ahead yaw RMS on a varying spin: with α {:.3} rad, constant rate {:.3} rad",
            varying[1],
            varying[0]
        );
        // On a steady spin the extra state costs some yaw noise, bounded (the closed loop on
        // spin-7 and spin-14 keeps its hit rate).
        assert!(
            still[1] < 2.0 * still[0],
            "steady spin: with α {:.3} rad, constant rate {:.3} rad",
            still[1],
            still[0]
        );
    }

    #[test]
    fn two_plates_get_the_same_indices_in_either_order() {
        use std::f64::consts::{FRAC_PI_2, PI};
        // A new 4-plate track whose plate 0 faces the gun (yaw π). Seen: the plate facing the
        // gun at +10° and a turned one at +40° that the PnP measured badly (it is the +90°
        // plate). Greedy in the order (turned, facing) gives the turned plate index 0 and
        // pushes the facing one to a neighbour 80° off; the joint choice does not.
        let f = RobotEkf::new(&Point3::new(3.0, 0.0, 0.0), PI, 0.25, 4, 0.0, params());
        let (facing, turned) = (PI + 10f64.to_radians(), PI + 40f64.to_radians());
        let a = f.assign_plates(&[turned, facing]);
        let b = f.assign_plates(&[facing, turned]);
        assert_eq!(a, vec![b[1], b[0]], "{a:?} vs {b:?}");
        assert_eq!(b[0], 0, "the facing plate keeps plate 0: {b:?}");
        let turned_plate_yaw = f.plate_of(&f.x, b[1]).yaw;
        assert!(
            wrap(turned_plate_yaw - (PI + FRAC_PI_2)).abs() < 1e-9,
            "the turned plate is the +90° neighbour: {turned_plate_yaw}"
        );
    }

    #[test]
    fn a_far_off_measurement_is_rejected_by_the_nis_gate() {
        let mut f = RobotEkf::new(
            &Point3::new(3.0, 0.0, 0.0),
            std::f64::consts::PI,
            0.25,
            4,
            0.0,
            params(),
        );
        for k in 1..50 {
            f.predict(k as f64 * 0.01);
            f.update(&Point3::new(3.0, 0.0, 0.0), std::f64::consts::PI, 0);
        }
        f.predict(0.5);
        let out = f.update(&Point3::new(3.0, 1.0, 0.0), std::f64::consts::PI, 0);
        assert!(!out.accepted && out.nis > 25.0, "{out:?}");
        assert!((f.center().y).abs() < 0.01);
    }

    #[test]
    fn plate_positions_follow_the_geometry() {
        let mut f = RobotEkf::new(
            &Point3::new(3.0, 0.0, 0.0),
            std::f64::consts::PI,
            0.25,
            4,
            0.0,
            params(),
        );
        f.x[ix::R2] = 0.2;
        f.x[ix::DZ] = 0.05;
        let p = f.plates_after(0.0);
        assert!((p[0].position - Point3::new(3.0, 0.0, 0.0)).norm() < 1e-9);
        assert!((p[2].position - Point3::new(3.5, 0.0, 0.0)).norm() < 1e-9);
        assert!(
            (p[1].position - Point3::new(3.25, -0.2, 0.05)).norm() < 1e-9,
            "{}",
            p[1].position
        );
        assert_eq!(f.nearest_plate(-std::f64::consts::FRAC_PI_2, None), 1);
    }
}
