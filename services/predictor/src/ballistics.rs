//! Ballistics: gravity plus quadratic drag (`a = −g ẑ − k(|v|) |v| v`, k piecewise by speed as the
//! design document tunes it per speed range), the launch pitch that puts a projectile through a
//! point, its flight time by fixed-point iteration, and the MCU bullet-speed filter.
//!
//! Horizontal distance and height in metres (base frame, measured from the gimbal centre),
//! speeds m/s, gravity m/s², angles radians (pitch positive up), times seconds.

/// Integration step of the in-plane trajectory, seconds.
const STEP_S: f64 = 0.001;
/// Longest flight considered, seconds.
const MAX_FLIGHT_S: f64 = 1.5;
/// Most fixed-point iterations of [`Ballistics::solve`].
pub const MAX_ITERATIONS: usize = 10;
/// Height tolerance of [`Ballistics::solve`], metres.
pub const TOLERANCE_M: f64 = 0.001;
/// Steepest launch pitch [`Ballistics::solve`] considers, ± radians (80°).
const MAX_PITCH_RAD: f64 = 1.4;
/// Height error up to which an unconverged [`Ballistics::solve`] still returns its best shot,
/// metres.
const MAX_RESIDUAL_M: f64 = 0.05;
/// Horizontal speed below which a projectile no longer counts as getting anywhere, m/s.
const MIN_HORIZONTAL_SPEED_M_S: f64 = 1e-3;
/// Bullet speeds the MCU may plausibly report, m/s (exclusive bounds); others are ignored.
const SPEED_REPORT_RANGE_M_S: (f32, f32) = (5.0, 40.0);

/// Pitch (radians, positive up) and flight time (s) to hit a point `distance_m` metres away
/// horizontally and `height_m` metres up in vacuum at muzzle speed `speed` (m/s) under
/// `gravity` (m/s²): the flatter of the two parabola solutions,
/// `tan θ = (v² − √(v⁴ − g(g d² + 2 h v²))) / (g d)`. `None` when the point is out of range.
pub fn solve_pitch(distance_m: f64, height_m: f64, speed: f64, gravity: f64) -> Option<(f64, f64)> {
    let (d, h, g) = (distance_m, height_m, gravity);
    if !(d > 1e-6 && speed > 0.0 && d.is_finite() && h.is_finite()) {
        return None;
    }
    let v2 = speed * speed;
    let disc = v2 * v2 - g * (g * d * d + 2.0 * h * v2);
    if disc < 0.0 {
        return None;
    }
    let pitch = ((v2 - disc.sqrt()) / (g * d)).atan();
    let t = d / (speed * pitch.cos());
    Some((pitch, t))
}

/// A solved shot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shot {
    /// Launch pitch, radians, positive up.
    pub pitch: f64,
    /// Flight time to the target's horizontal distance, seconds.
    pub flight_time: f64,
    /// Fixed-point iterations used (1..=[`MAX_ITERATIONS`]).
    pub iterations: usize,
    /// Height error left at the target, metres (≤ [`TOLERANCE_M`] when converged).
    pub residual_m: f64,
}

/// Projectile model: gravity and quadratic drag piecewise by speed.
#[derive(Debug, Clone, PartialEq)]
pub struct Ballistics {
    /// Gravity, m/s².
    pub g: f64,
    /// `[from_speed_m_s, k]` pieces, ascending speeds; k in 1/m.
    pub drag: Vec<[f64; 2]>,
}

impl Ballistics {
    /// A model with gravity `gravity` (m/s²) and the drag table `drag` (see
    /// `predictor.drag_17mm`).
    pub fn new(gravity: f64, drag: &[[f64; 2]]) -> Self {
        Ballistics {
            g: gravity,
            drag: drag.to_vec(),
        }
    }

    /// The drag coefficient k (1/m) at projectile speed `speed` (m/s): the piece with the
    /// largest speed at or below it (the first piece below all of them).
    pub fn k_at(&self, speed: f64) -> f64 {
        self.drag
            .iter()
            .rev()
            .find(|[v, _]| speed >= *v)
            .or(self.drag.first())
            .map_or(0.0, |[_, k]| *k)
    }

    fn accel(&self, vx: f64, vz: f64) -> (f64, f64) {
        let s = (vx * vx + vz * vz).sqrt();
        let k = self.k_at(s) * s;
        (-k * vx, -self.g - k * vz)
    }

    /// Flies a projectile launched at `pitch` with `speed` in its vertical plane (RK4, 1 ms
    /// steps) until it has covered `distance_m` metres horizontally: its height there (m) and
    /// the time (s). `None` when it never gets there within 1.5 s.
    pub fn fly_to(&self, distance_m: f64, pitch: f64, speed: f64) -> Option<(f64, f64)> {
        let (mut x, mut z) = (0.0, 0.0);
        let (mut vx, mut vz) = (speed * pitch.cos(), speed * pitch.sin());
        let mut t = 0.0;
        while t < MAX_FLIGHT_S {
            let dt = STEP_S;
            let (a1x, a1z) = self.accel(vx, vz);
            let (v2x, v2z) = (vx + a1x * dt / 2.0, vz + a1z * dt / 2.0);
            let (a2x, a2z) = self.accel(v2x, v2z);
            let (v3x, v3z) = (vx + a2x * dt / 2.0, vz + a2z * dt / 2.0);
            let (a3x, a3z) = self.accel(v3x, v3z);
            let (v4x, v4z) = (vx + a3x * dt, vz + a3z * dt);
            let (a4x, a4z) = self.accel(v4x, v4z);
            let nx = x + (vx + 2.0 * v2x + 2.0 * v3x + v4x) * dt / 6.0;
            let nz = z + (vz + 2.0 * v2z + 2.0 * v3z + v4z) * dt / 6.0;
            let nvx = vx + (a1x + 2.0 * a2x + 2.0 * a3x + a4x) * dt / 6.0;
            let nvz = vz + (a1z + 2.0 * a2z + 2.0 * a3z + a4z) * dt / 6.0;
            if nx >= distance_m {
                // Cubic Hermite interpolation inside the step for the crossing.
                let f = ((distance_m - x) / (nx - x)).clamp(0.0, 1.0);
                let (h00, h10, h01, h11) = (
                    2.0 * f * f * f - 3.0 * f * f + 1.0,
                    f * f * f - 2.0 * f * f + f,
                    -2.0 * f * f * f + 3.0 * f * f,
                    f * f * f - f * f,
                );
                // Height as a function of x: dz/dx = vz/vx at both ends.
                let dx = nx - x;
                let zc = h00 * z + h10 * dx * (vz / vx) + h01 * nz + h11 * dx * (nvz / nvx);
                let tc = t + f * dt;
                return Some((zc, tc));
            }
            (x, z, vx, vz) = (nx, nz, nvx, nvz);
            t += dt;
            if vx <= MIN_HORIZONTAL_SPEED_M_S {
                return None;
            }
        }
        None
    }

    /// Launch pitch and flight time to pass through the point `distance_m` metres away
    /// horizontally and `height_m` metres up at muzzle speed `speed` (m/s): fixed-point
    /// iteration on the aim height (aim at `height_m + Σ drop`, fly, correct by the height
    /// error), at most [`MAX_ITERATIONS`] iterations, stopping within [`TOLERANCE_M`]. `None`
    /// when out of range or not converging.
    pub fn solve(&self, distance_m: f64, height_m: f64, speed: f64) -> Option<Shot> {
        if !(distance_m > 1e-3
            && distance_m.is_finite()
            && height_m.is_finite()
            && speed > 1.0
            && speed.is_finite())
        {
            return None;
        }
        let mut aim = solve_pitch(distance_m, height_m, speed, self.g)
            .map_or(height_m, |(p, _)| distance_m * p.tan());
        let mut best = None;
        for i in 1..=MAX_ITERATIONS {
            let pitch = aim.atan2(distance_m);
            if pitch.abs() > MAX_PITCH_RAD {
                return None;
            }
            let (z, t) = self.fly_to(distance_m, pitch, speed)?;
            let err = height_m - z;
            best = Some(Shot {
                pitch,
                flight_time: t,
                iterations: i,
                residual_m: err.abs(),
            });
            if err.abs() <= TOLERANCE_M {
                return best;
            }
            aim += err;
        }
        best.filter(|s| s.residual_m < MAX_RESIDUAL_M)
    }
}

/// Filter of the bullet speed the MCU reports (the speed of its last shot; 0 until the first):
/// an exponential average over new reports, starting from the configured speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedFilter {
    /// Current estimate, m/s.
    pub speed: f64,
    alpha: f64,
    last_report: f32,
    seen: bool,
}

impl SpeedFilter {
    /// Starts at `initial` m/s; `alpha` (0..=1) is the weight of each new report.
    pub fn new(initial: f64, alpha: f64) -> Self {
        SpeedFilter {
            speed: initial,
            alpha: alpha.clamp(0.0, 1.0),
            last_report: 0.0,
            seen: false,
        }
    }

    /// Takes one MCU report (m/s); a repeat of the previous report (the same shot) or a value
    /// outside 5..40 m/s ([`SPEED_REPORT_RANGE_M_S`]) is ignored. The first valid report replaces the initial value.
    /// Returns the estimate.
    pub fn observe(&mut self, report: f32) -> f64 {
        if report.is_finite()
            && report > SPEED_REPORT_RANGE_M_S.0
            && report < SPEED_REPORT_RANGE_M_S.1
            && report != self.last_report
        {
            self.last_report = report;
            let r = report as f64;
            self.speed = if self.seen {
                self.speed + self.alpha * (r - self.speed)
            } else {
                r
            };
            self.seen = true;
        }
        self.speed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_sim::score::Ballistics as Rk4;
    use nalgebra::Vector3;

    #[test]
    fn the_vacuum_solution_lands_on_the_point() {
        for (d, h) in [(3.0, 0.0), (6.0, -0.4), (2.0, 0.5), (8.0, 1.0)] {
            let (pitch, t) = solve_pitch(d, h, 25.0, 9.8).unwrap();
            let x = 25.0 * pitch.cos() * t;
            let z = 25.0 * pitch.sin() * t - 0.5 * 9.8 * t * t;
            assert!((x - d).abs() < 1e-9 && (z - h).abs() < 1e-9, "d={d} h={h}");
        }
    }

    #[test]
    fn out_of_range_and_bad_input_give_none() {
        assert!(solve_pitch(100.0, 0.0, 10.0, 9.8).is_none());
        assert!(solve_pitch(f64::NAN, 0.0, 25.0, 9.8).is_none());
        let b = Ballistics::new(9.8, &[[0.0, 0.019]]);
        assert!(b.solve(60.0, 0.0, 10.0).is_none());
        assert!(b.solve(f64::NAN, 0.0, 25.0).is_none());
        assert!(b.solve(0.0, 1.0, 25.0).is_none());
    }

    /// Flies the solution with the arena's 3-D RK4 (0.1 ms steps) and returns the height and
    /// time where it crosses the target distance.
    fn reference(d: f64, pitch: f64, speed: f64, g: f64, k: f64) -> (f64, f64) {
        let rk = Rk4 { g, drag_k: k };
        let mut p = Vector3::zeros();
        let mut v = Vector3::new(pitch.cos(), 0.0, pitch.sin()) * speed;
        let dt = 1e-4;
        let mut t = 0.0;
        loop {
            let (p1, v1) = rk.step(&p, &v, dt);
            if p1.x >= d {
                let f = (d - p.x) / (p1.x - p.x);
                return (p.z + (p1.z - p.z) * f, t + f * dt);
            }
            (p, v, t) = (p1, v1, t + dt);
        }
    }

    #[test]
    fn drag_solutions_hit_within_a_millimetre_of_the_rk4_reference() {
        for (k, speed) in [(0.019, 25.0), (0.019, 15.0), (0.009, 16.0)] {
            let b = Ballistics::new(9.8, &[[0.0, k]]);
            for (d, h) in [(3.0, -0.1), (5.0, 0.9), (7.0, -0.3), (8.0, 1.2)] {
                let s = b.solve(d, h, speed).unwrap();
                assert!(s.iterations <= MAX_ITERATIONS);
                let (z, t) = reference(d, s.pitch, speed, 9.8, k);
                assert!(
                    (z - h).abs() < 1e-3,
                    "k={k} v={speed} d={d} h={h}: lands at {z}"
                );
                assert!(
                    (t - s.flight_time).abs() < 1e-4,
                    "flight {t} vs {}",
                    s.flight_time
                );
            }
        }
    }

    #[test]
    fn drag_needs_more_elevation_and_time_than_vacuum() {
        let b = Ballistics::new(9.8, &[[0.0, 0.019]]);
        let s = b.solve(6.0, 0.0, 25.0).unwrap();
        let (p0, t0) = solve_pitch(6.0, 0.0, 25.0, 9.8).unwrap();
        assert!(s.pitch > p0 + 1e-3, "{} vs {p0}", s.pitch);
        // Horizontal speed decays as e^{−k x}: t ≈ (e^{kd} − 1)/(k v).
        let t_expected = ((0.019f64 * 6.0).exp() - 1.0) / (0.019 * 25.0);
        assert!(s.flight_time > t0 && (s.flight_time - t_expected).abs() < 0.003);
    }

    #[test]
    fn drag_is_piecewise_by_speed() {
        let b = Ballistics::new(9.8, &[[0.0, 0.01], [20.0, 0.03]]);
        assert_eq!(b.k_at(25.0), 0.03);
        assert_eq!(b.k_at(20.0), 0.03);
        assert_eq!(b.k_at(12.0), 0.01);
        // A faster launch spends longer in the high-drag piece: more time than with 0.01 alone.
        let lo = Ballistics::new(9.8, &[[0.0, 0.01]])
            .solve(6.0, 0.0, 25.0)
            .unwrap();
        let pw = b.solve(6.0, 0.0, 25.0).unwrap();
        assert!(pw.flight_time > lo.flight_time + 0.005);
    }

    #[test]
    fn speed_filter_averages_new_reports_and_ignores_repeats_and_junk() {
        let mut f = SpeedFilter::new(25.0, 0.5);
        assert_eq!(f.observe(0.0), 25.0, "0 = no shot yet");
        assert_eq!(f.observe(24.0), 24.0, "the first report replaces the guess");
        assert_eq!(f.observe(24.0), 24.0);
        assert_eq!(f.observe(26.0), 25.0);
        assert_eq!(f.observe(f32::NAN), 25.0);
        assert_eq!(f.observe(100.0), 25.0);
    }
}
