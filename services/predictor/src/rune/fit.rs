//! Big-rune parameter fit: Levenberg–Marquardt on the integrated motion law.
//!
//! The big rune turns at `spd(t) = s·(a·sin(ωt + φ) + 2.090 − a)` rad/s. Fitting speeds would
//! need differentiated angles (noise amplified by the frame rate); instead the integral is fitted
//! to the unwrapped angles directly. With `τ = t − t_ref` (`t_ref` the first sample's time) and
//! the phase `φr` at `t_ref`:
//!
//! `θ(τ) = θ0 + s·[(2.090 − a)·τ − (a/ω)·(cos(ωτ + φr) − cos φr)]`
//!
//! Four unknowns `θ0, a, ω, φr` (the direction `s` comes from the angle tracker). The bounds
//! `a ∈ [0.780, 1.045]`, `ω ∈ [1.884, 2.000]` are kept by a tanh reparametrisation
//! (`a = a_mid + a_half·tanh(u)`), so LM works unconstrained on `(θ0, u, v, φr)`.
//!
//! Starting points: for a grid of `ω` × `φr` the model is linear in `θ0` and `a`, which are
//! solved in closed form (variable projection); the best few grid points (distinct in phase)
//! start LM runs and the lowest residual wins. This finds the global minimum over the bounded
//! box without relying on one lucky start.

use super::{BigRuneParams, BIG_A_RANGE, BIG_OMEGA_RANGE, BIG_SPEED_SUM};
use crate::wrap;
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{storage::Owned, DVector, Dyn, Matrix4, OMatrix, Vector4, U4};
use std::time::Instant;
use thiserror::Error;

/// Settings of the fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitConfig {
    /// Bounds of the amplitude `a`, rad/s. Default [0.780, 1.045] (the rules).
    pub a_range: (f64, f64),
    /// Bounds of the angular frequency `ω`, rad/s. Default [1.884, 2.000] (the rules).
    pub omega_range: (f64, f64),
    /// Start grid: values of `ω` (centres of equal cells of the range). Default 3.
    pub omega_starts: usize,
    /// Start grid: values of the phase (evenly over 2π). Default 12.
    pub phi_starts: usize,
    /// LM runs from the best grid points (plus the warm start, if any); 0 with a warm start
    /// skips the grid (a refit from a trusted model). Default 2.
    pub lm_starts: usize,
    /// LM tolerance on the relative reduction of the objective and of the step (`ftol`,
    /// `xtol`) and on the gradient's orthogonality (`gtol`). Default 1e-10.
    pub lm_tol: f64,
    /// LM evaluation budget per run, in units of (parameters + 1) = 5 evaluations. Default 6.
    pub lm_patience: usize,
    /// Fewest samples a fit accepts. Default 30.
    pub min_samples: usize,
    /// Shortest time span a fit accepts, seconds. Default 0.5 s.
    pub min_span_s: f64,
}

impl Default for FitConfig {
    fn default() -> Self {
        Self {
            a_range: BIG_A_RANGE,
            omega_range: BIG_OMEGA_RANGE,
            omega_starts: 3,
            phi_starts: 12,
            lm_starts: 2,
            lm_tol: 1e-10,
            lm_patience: 6,
            min_samples: 30,
            min_span_s: 0.5,
        }
    }
}

/// Why a fit failed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum FitError {
    /// Not enough data.
    #[error("{n} samples over {span_s:.3} s: need {min_n} over {min_span_s:.3} s")]
    TooFewSamples {
        /// Samples given.
        n: usize,
        /// Their time span, s.
        span_s: f64,
        /// Samples needed.
        min_n: usize,
        /// Span needed, s.
        min_span_s: f64,
    },
    /// Times and angles differ in length, or the direction is not ±1.
    #[error("bad input: {0}")]
    BadInput(&'static str),
    /// No LM run produced a finite solution.
    #[error("no LM run converged ({0})")]
    NoSolution(String),
}

/// Result of one fit.
#[derive(Debug, Clone, PartialEq)]
pub struct BigFit {
    /// The motion parameters (phase relative to the caller's absolute time).
    pub params: BigRuneParams,
    /// Direction used, ±1.
    pub sign: f64,
    /// Time of the first sample, s (absolute, as given).
    pub t_ref: f64,
    /// Fitted unwrapped angle at `t_ref`, rad.
    pub theta0: f64,
    /// Phase `ω·t_ref + φ` at `t_ref`, rad.
    pub phi_ref: f64,
    /// Residual RMS, rad.
    pub rms_rad: f64,
    /// Samples fitted.
    pub samples: usize,
    /// Covariance of `(θ0, a, ω, φ_ref)`: `σ̂²·(JᵀJ)⁻¹` at the solution (bounds ignored).
    pub cov: Matrix4<f64>,
    /// Wall time of the whole fit (grid and LM runs), milliseconds.
    pub elapsed_ms: f64,
    /// Residual evaluations over all LM runs.
    pub evaluations: usize,
}

impl BigFit {
    /// Fitted unwrapped angle at absolute time `t_s` (s), rad.
    pub fn angle(&self, t_s: f64) -> f64 {
        let p = &self.params;
        model(
            self.theta0,
            self.sign,
            p.a,
            p.omega,
            self.phi_ref,
            t_s - self.t_ref,
        )
    }
}

/// `θ(τ)` of the integrated law.
pub(crate) fn model(theta0: f64, sign: f64, a: f64, w: f64, phi: f64, tau: f64) -> f64 {
    theta0 + sign * ((BIG_SPEED_SUM - a) * tau - a / w * ((w * tau + phi).cos() - phi.cos()))
}

/// `∂θ/∂(θ0, a, ω, φ)` of the integrated law at `τ`.
pub(crate) fn model_grad(sign: f64, a: f64, w: f64, phi: f64, tau: f64) -> [f64; 4] {
    let (sp, cp) = (w * tau + phi).sin_cos();
    let (s0, c0) = phi.sin_cos();
    [
        1.0,
        sign * (-tau - (cp - c0) / w),
        sign * (a / (w * w) * (cp - c0) + a / w * tau * sp),
        sign * (a / w * (sp - s0)),
    ]
}

#[derive(Debug, Clone, Copy)]
struct Bounds {
    mid: f64,
    half: f64,
}

impl Bounds {
    fn new((lo, hi): (f64, f64)) -> Self {
        Self {
            mid: 0.5 * (lo + hi),
            half: 0.5 * (hi - lo),
        }
    }
    fn value(&self, u: f64) -> f64 {
        self.mid + self.half * u.tanh()
    }
    fn deriv(&self, u: f64) -> f64 {
        let th = u.tanh();
        self.half * (1.0 - th * th)
    }
    fn inverse(&self, x: f64) -> f64 {
        // Not too deep into the flat tails of tanh, where LM would stall.
        (((x - self.mid) / self.half).clamp(-0.95, 0.95)).atanh()
    }
}

/// LM problem in `(θ0, u, v, φ)`.
struct Problem<'a> {
    tau: &'a [f64],
    y: &'a [f64],
    sign: f64,
    a_b: Bounds,
    w_b: Bounds,
    p: Vector4<f64>,
}

impl Problem<'_> {
    fn natural(&self) -> (f64, f64, f64, f64) {
        (
            self.p[0],
            self.a_b.value(self.p[1]),
            self.w_b.value(self.p[2]),
            self.p[3],
        )
    }
    fn sse(&self) -> f64 {
        let (th0, a, w, phi) = self.natural();
        self.tau
            .iter()
            .zip(self.y)
            .map(|(&t, &y)| (model(th0, self.sign, a, w, phi, t) - y).powi(2))
            .sum()
    }
}

impl LeastSquaresProblem<f64, Dyn, U4> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, U4>;
    type ParameterStorage = Owned<f64, U4>;

    fn set_params(&mut self, x: &Vector4<f64>) {
        self.p = *x;
    }

    fn params(&self) -> Vector4<f64> {
        self.p
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let (th0, a, w, phi) = self.natural();
        Some(DVector::from_iterator(
            self.tau.len(),
            self.tau
                .iter()
                .zip(self.y)
                .map(|(&t, &y)| model(th0, self.sign, a, w, phi, t) - y),
        ))
    }

    fn jacobian(&self) -> Option<OMatrix<f64, Dyn, U4>> {
        let (_, a, w, phi) = self.natural();
        let (da, dw) = (self.a_b.deriv(self.p[1]), self.w_b.deriv(self.p[2]));
        let mut j = OMatrix::<f64, Dyn, U4>::zeros(self.tau.len());
        for (i, &t) in self.tau.iter().enumerate() {
            let g = model_grad(self.sign, a, w, phi, t);
            j[(i, 0)] = g[0];
            j[(i, 1)] = g[1] * da;
            j[(i, 2)] = g[2] * dw;
            j[(i, 3)] = g[3];
        }
        Some(j)
    }
}

/// Closed-form `θ0, a` for fixed `ω, φ` (variable projection), `a` clamped to its bounds;
/// returns `(θ0, a, sse)`.
fn project(
    tau: &[f64],
    y: &[f64],
    sign: f64,
    w: f64,
    phi: f64,
    a_range: (f64, f64),
) -> (f64, f64, f64) {
    // y − s·2.090·τ = θ0 − s·a·g(τ),  g = τ + (cos(ωτ + φ) − cos φ)/ω
    let c0 = phi.cos();
    let n = tau.len() as f64;
    let (mut sg, mut sz, mut sgg, mut sgz) = (0.0, 0.0, 0.0, 0.0);
    let g_of = |t: f64| t + ((w * t + phi).cos() - c0) / w;
    for (&t, &yy) in tau.iter().zip(y) {
        let g = g_of(t);
        let z = yy - sign * BIG_SPEED_SUM * t;
        sg += g;
        sz += z;
        sgg += g * g;
        sgz += g * z;
    }
    let var = sgg - sg * sg / n;
    let slope = if var > 0.0 {
        (sgz - sg * sz / n) / var
    } else {
        0.0
    };
    let a = (-sign * slope).clamp(a_range.0, a_range.1);
    let th0 = (sz + sign * a * sg) / n;
    let sse = tau
        .iter()
        .zip(y)
        .map(|(&t, &yy)| (model(th0, sign, a, w, phi, t) - yy).powi(2))
        .sum();
    (th0, a, sse)
}

/// Fits the big-rune law to unwrapped angle samples.
///
/// `t_s`: sample times, seconds (absolute, increasing); `theta_rad`: unwrapped angles, radians;
/// `sign`: direction ±1 (angle increasing = +1). `warm`: a previous fit whose parameters join
/// the starting points (its phase is carried to this data's `t_ref`).
pub fn fit_big(
    t_s: &[f64],
    theta_rad: &[f64],
    sign: f64,
    cfg: &FitConfig,
    warm: Option<&BigRuneParams>,
) -> Result<BigFit, FitError> {
    let started = Instant::now();
    if t_s.len() != theta_rad.len() {
        return Err(FitError::BadInput("times and angles differ in length"));
    }
    if sign != 1.0 && sign != -1.0 {
        return Err(FitError::BadInput("direction must be +1 or -1"));
    }
    let n = t_s.len();
    let span = if n > 0 { t_s[n - 1] - t_s[0] } else { 0.0 };
    if n < cfg.min_samples.max(5) || span < cfg.min_span_s || !span.is_finite() {
        return Err(FitError::TooFewSamples {
            n,
            span_s: span,
            min_n: cfg.min_samples.max(5),
            min_span_s: cfg.min_span_s,
        });
    }
    let t_ref = t_s[0];
    let tau: Vec<f64> = t_s.iter().map(|t| t - t_ref).collect();
    let (a_b, w_b) = (Bounds::new(cfg.a_range), Bounds::new(cfg.omega_range));

    // Grid of (ω, φ) with θ0, a in closed form.
    let mut grid = Vec::with_capacity(cfg.omega_starts * cfg.phi_starts);
    let n_w = cfg.omega_starts.max(1);
    let n_p = cfg.phi_starts.max(1);
    let skip_grid = cfg.lm_starts == 0 && warm.is_some();
    for iw in (0..n_w).filter(|_| !skip_grid) {
        // Cell centres: a start on a bound sits where tanh is flat.
        let w = cfg.omega_range.0
            + (cfg.omega_range.1 - cfg.omega_range.0) * (iw as f64 + 0.5) / n_w as f64;
        for ip in 0..n_p {
            let phi = std::f64::consts::TAU * ip as f64 / n_p as f64;
            let (th0, a, sse) = project(&tau, theta_rad, sign, w, phi, cfg.a_range);
            grid.push((sse, ip, [th0, a, w, phi]));
        }
    }
    grid.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut starts: Vec<[f64; 4]> = Vec::new();
    let mut used_phase: Vec<usize> = Vec::new();
    for &(_, ip, p) in &grid {
        if starts.len() >= cfg.lm_starts.max(usize::from(warm.is_none())) {
            break;
        }
        // Skip grid points next to an already chosen phase: they fall into the same basin.
        let near = used_phase.iter().any(|&q| {
            let d = (ip as i64 - q as i64).rem_euclid(n_p as i64);
            d <= 1 || d >= n_p as i64 - 1
        });
        if !near {
            used_phase.push(ip);
            starts.push(p);
        }
    }
    if let Some(w) = warm {
        let phi = wrap(w.omega * t_ref + w.phi);
        let (th0, _, _) = project(&tau, theta_rad, sign, w.omega, phi, (w.a, w.a));
        starts.push([th0, w.a, w.omega, phi]);
    }

    let lm = LevenbergMarquardt::new()
        .with_ftol(cfg.lm_tol)
        .with_xtol(cfg.lm_tol)
        .with_gtol(cfg.lm_tol)
        .with_patience(cfg.lm_patience.max(1));
    let mut best: Option<(f64, Vector4<f64>)> = None;
    let mut evaluations = 0;
    let mut last_reason = String::from("no start");
    for s in starts {
        let problem = Problem {
            tau: &tau,
            y: theta_rad,
            sign,
            a_b,
            w_b,
            p: Vector4::new(s[0], a_b.inverse(s[1]), w_b.inverse(s[2]), s[3]),
        };
        let (solved, report) = lm.minimize(problem);
        evaluations += report.number_of_evaluations;
        let sse = solved.sse();
        if !sse.is_finite() || solved.p.iter().any(|v| !v.is_finite()) {
            last_reason = format!("{:?}", report.termination);
            continue;
        }
        if best.as_ref().is_none_or(|b| sse < b.0) {
            best = Some((sse, solved.p));
        }
    }
    let (sse, p) = best.ok_or(FitError::NoSolution(last_reason))?;
    let (th0, a, w, phi_ref) = (p[0], a_b.value(p[1]), w_b.value(p[2]), wrap(p[3]));

    // Covariance in the natural parameters.
    let mut jtj = Matrix4::<f64>::zeros();
    for &t in &tau {
        let g = Vector4::from(model_grad(sign, a, w, phi_ref, t));
        jtj += g * g.transpose();
    }
    let dof = (n as f64 - 4.0).max(1.0);
    let sigma2 = sse / dof;
    let cov = jtj
        .try_inverse()
        .map(|m| m * sigma2)
        .unwrap_or_else(|| Matrix4::from_diagonal_element(1e6));
    Ok(BigFit {
        params: BigRuneParams {
            a,
            omega: w,
            phi: wrap(phi_ref - w * t_ref),
        },
        sign,
        t_ref,
        theta0: th0,
        phi_ref,
        rms_rad: (sse / n as f64).sqrt(),
        samples: n,
        cov,
        elapsed_ms: started.elapsed().as_secs_f64() * 1e3,
        evaluations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::rng::SplitMix64;

    /// `secs` of 100 Hz samples of the law `(a, ω, φ)` (φ at absolute t = 0) in direction
    /// `sign`, starting at absolute `t0`, with noise `sigma` rad.
    fn series(
        (a, w, phi): (f64, f64, f64),
        sign: f64,
        (secs, t0): (f64, f64),
        sigma: f64,
        seed: u64,
    ) -> (Vec<f64>, Vec<f64>) {
        let mut rng = SplitMix64(seed);
        let n = (secs * 100.0).round() as usize;
        let t: Vec<f64> = (0..n).map(|i| t0 + i as f64 * 0.01).collect();
        let th = t
            .iter()
            .map(|&t| model(0.4, sign, a, w, phi + w * t0, t - t0) + sigma * rng.gaussian())
            .collect();
        (t, th)
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let (a, w, phi, tau) = (0.9, 1.95, 0.7, 1.3);
        let g = model_grad(-1.0, a, w, phi, tau);
        let h = 1e-6;
        let f = |th0: f64, a: f64, w: f64, p: f64| model(th0, -1.0, a, w, p, tau);
        let num = [
            (f(h, a, w, phi) - f(-h, a, w, phi)) / (2.0 * h),
            (f(0.0, a + h, w, phi) - f(0.0, a - h, w, phi)) / (2.0 * h),
            (f(0.0, a, w + h, phi) - f(0.0, a, w - h, phi)) / (2.0 * h),
            (f(0.0, a, w, phi + h) - f(0.0, a, w, phi - h)) / (2.0 * h),
        ];
        for k in 0..4 {
            assert!((g[k] - num[k]).abs() < 1e-6, "{k}: {} vs {}", g[k], num[k]);
        }
    }

    #[test]
    fn noiseless_fit_recovers_the_parameters_with_absolute_phase() {
        let (a, w, phi) = (0.85, 1.93, 2.5);
        // Absolute time far from zero: the phase is reported relative to it.
        let (t, th) = series((a, w, phi), 1.0, (1.5, 1234.5), 0.0, 0);
        let f = fit_big(&t, &th, 1.0, &FitConfig::default(), None).unwrap();
        assert!((f.params.a - a).abs() < 1e-6, "{:?}", f.params);
        assert!((f.params.omega - w).abs() < 1e-6, "{:?}", f.params);
        assert!(wrap(f.params.phi - phi).abs() < 1e-5, "{:?}", f.params);
        assert!((f.angle(1236.0) - model(0.4, 1.0, a, w, phi + w * 1234.5, 1.5)).abs() < 1e-6);
        assert_eq!(f.samples, 150);
    }

    #[test]
    fn errors_are_typed() {
        let cfg = FitConfig::default();
        assert!(matches!(
            fit_big(&[0.0, 0.01], &[0.0, 0.01], 1.0, &cfg, None),
            Err(FitError::TooFewSamples { n: 2, .. })
        ));
        assert!(matches!(
            fit_big(&[0.0], &[], 1.0, &cfg, None),
            Err(FitError::BadInput(_))
        ));
        let (t, th) = series((0.9, 1.9, 0.0), 1.0, (1.0, 0.0), 0.0, 0);
        assert!(matches!(
            fit_big(&t, &th, 0.5, &cfg, None),
            Err(FitError::BadInput(_))
        ));
    }

    /// Over 3 s at σ = 1° (many phases, both directions) the errors of a and ω agree with the
    /// fit's own covariance (which the predictor's ready rule relies on).
    #[test]
    fn covariance_is_consistent_with_the_errors() {
        let mut inside = 0;
        let mut total = 0;
        for seed in 0..30u64 {
            let mut rng = SplitMix64(seed + 100);
            let (a, w, phi) = (
                rng.range(BIG_A_RANGE.0, BIG_A_RANGE.1),
                rng.range(BIG_OMEGA_RANGE.0, BIG_OMEGA_RANGE.1),
                rng.range(0.0, std::f64::consts::TAU),
            );
            let sign = if seed % 2 == 0 { 1.0 } else { -1.0 };
            let (t, th) = series((a, w, phi), sign, (3.0, 7.0), 1f64.to_radians(), seed);
            let f = fit_big(&t, &th, sign, &FitConfig::default(), None).unwrap();
            let rms = f.rms_rad.to_degrees();
            assert!((rms - 1.0).abs() < 0.15, "seed {seed}: rms {rms}°");
            for (err, var) in [
                (f.params.a - a, f.cov[(1, 1)]),
                (f.params.omega - w, f.cov[(2, 2)]),
            ] {
                total += 1;
                if err.abs() <= 2.5 * var.sqrt() {
                    inside += 1;
                }
            }
        }
        assert!(
            inside * 10 >= total * 9,
            "{inside} of {total} within 2.5 sigma"
        );
    }
}
