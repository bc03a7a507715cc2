//! Rune trackers: the big-rune EKF and the small-rune offset filter.
//!
//! # Big rune
//! The design document's filter keeps `(a, ω, spd, t, re, im)`: the arm on the unit circle as
//! `re + i·im`, advanced by `spd·Δt`, with `spd = a·sin(ωt) + 2.090 − a` and the raw time `t` in
//! the state. This filter keeps the same information in a better-conditioned form:
//!
//! `x = (θ, ψ, a, ω)`: unwrapped angle θ (rad), phase ψ = ωt + φ (rad, wrapped), a (rad/s),
//! ω (rad/s).
//!
//! - `spd` is a function of `a` and `ψ`, not a free state: carrying it adds a state whose
//!   "dynamics" only copy a function of the others.
//! - `t` enters only through `ωt`; keeping the phase ψ instead avoids a covariance that grows
//!   with the absolute time (ω's uncertainty times a large `t`) and the loss of precision of
//!   `ωt` for large clock values.
//! - The unit complex number `(re, im)` is two states for one degree of freedom, its norm is not
//!   preserved by the EKF update and its measurement is nonlinear; the unwrapped angle (the 72°
//!   jumps removed upstream) is one state, measured directly (`H = [1 0 0 0]`), and the
//!   prediction integrates the law exactly (no `spd·Δt` first-order step).
//!
//! Process: θ ← θ + s·[(2.090 − a)·Δt − (a/ω)·(cos(ψ + ωΔt) − cos ψ)], ψ ← ψ + ωΔt, a and ω
//! constant (tiny random walks). Measurement: θ with the fit's residual sigma.
//!
//! # Small rune
//! Constant π/3 rad/s in the detected direction: only the angle offset is unknown, tracked by a
//! scalar Kalman filter with a tiny random walk.

use super::fit::{model, model_grad, BigFit};
use super::{BigRuneParams, SMALL_SPEED_RAD_S};
use crate::wrap;
use nalgebra::{Matrix4, RowVector4, Vector4};

/// Noise settings of the rune filters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfConfig {
    /// Angle random-walk density (model mismatch), rad²/s. Default (0.05°)²/s.
    pub q_theta: f64,
    /// Phase random-walk density, rad²/s. Default 1e-7.
    pub q_psi: f64,
    /// Amplitude random-walk density, (rad/s)²/s. Default 1e-9.
    pub q_a: f64,
    /// Frequency random-walk density, (rad/s)²/s. Default 1e-9.
    pub q_omega: f64,
    /// Floor of the measurement sigma, rad (the big rune uses the fit's residual RMS above it).
    /// Default 0.05°.
    pub meas_sigma_min_rad: f64,
    /// Small rune: measurement sigma, rad. Default 1°.
    pub small_meas_sigma_rad: f64,
    /// Small rune: offset random-walk density, rad²/s. Default (0.02°)²/s.
    pub small_q_offset: f64,
    /// Bounds of `a` kept after each update, rad/s. Default the rules' range.
    pub a_range: (f64, f64),
    /// Bounds of `ω` kept after each update, rad/s. Default the rules' range.
    pub omega_range: (f64, f64),
}

impl Default for EkfConfig {
    fn default() -> Self {
        Self {
            q_theta: 0.05f64.to_radians().powi(2),
            q_psi: 1e-7,
            q_a: 1e-9,
            q_omega: 1e-9,
            meas_sigma_min_rad: 0.05f64.to_radians(),
            small_meas_sigma_rad: 1f64.to_radians(),
            small_q_offset: 0.02f64.to_radians().powi(2),
            a_range: super::BIG_A_RANGE,
            omega_range: super::BIG_OMEGA_RANGE,
        }
    }
}

/// Big-rune EKF, state `(θ, ψ, a, ω)` (see the module doc).
#[derive(Debug, Clone)]
pub struct BigEkf {
    /// State estimate `(θ rad, ψ rad, a rad/s, ω rad/s)` at [`BigEkf::t`].
    pub x: Vector4<f64>,
    /// Covariance.
    pub p: Matrix4<f64>,
    /// Time of the estimate, s (absolute, as given).
    pub t: f64,
    /// Direction ±1.
    pub sign: f64,
    /// Measurement sigma, rad.
    pub r_sigma: f64,
    cfg: EkfConfig,
}

impl BigEkf {
    /// Starts from a fit, at absolute time `t_s` (usually the last fitted sample): the state is the
    /// fitted law evaluated there, the covariance the fit's, mapped through that evaluation.
    pub fn from_fit(fit: &BigFit, t_s: f64, cfg: EkfConfig) -> Self {
        let (a, w) = (fit.params.a, fit.params.omega);
        let tau = t_s - fit.t_ref;
        let g = model_grad(fit.sign, a, w, fit.phi_ref, tau);
        // d(θ, ψ, a, ω) / d(θ0, a, ω, φ_ref)
        #[rustfmt::skip]
        let jac = Matrix4::new(
            g[0], g[1], g[2], g[3],
            0.0,  0.0,  tau,  1.0,
            0.0,  1.0,  0.0,  0.0,
            0.0,  0.0,  1.0,  0.0,
        );
        let p = jac * fit.cov * jac.transpose();
        Self {
            x: Vector4::new(fit.angle(t_s), wrap(w * tau + fit.phi_ref), a, w),
            p: 0.5 * (p + p.transpose()),
            t: t_s,
            sign: fit.sign,
            r_sigma: fit.rms_rad.max(cfg.meas_sigma_min_rad),
            cfg,
        }
    }

    /// Angle the state predicts at absolute time `t_s`, rad (unwrapped frame).
    pub fn angle_at(&self, t_s: f64) -> f64 {
        model(
            self.x[0],
            self.sign,
            self.x[2],
            self.x[3],
            self.x[1],
            t_s - self.t,
        )
    }

    /// Standard deviation of [`BigEkf::angle_at`], rad (first order, from the covariance).
    pub fn angle_sigma_at(&self, t_s: f64) -> f64 {
        let g = model_grad(self.sign, self.x[2], self.x[3], self.x[1], t_s - self.t);
        // ∂θ(t)/∂(θ, ψ, a, ω): ψ plays φ's role in the law.
        let h = RowVector4::new(g[0], g[3], g[1], g[2]);
        (h * self.p * h.transpose())[(0, 0)].max(0.0).sqrt()
    }

    /// The parameters with the phase relative to absolute time.
    pub fn params(&self) -> BigRuneParams {
        BigRuneParams {
            a: self.x[2],
            omega: self.x[3],
            phi: wrap(self.x[1] - self.x[3] * self.t),
        }
    }

    /// Propagates the estimate to absolute time `t_s` (s); a `t_s` before the estimate is ignored.
    pub fn predict_to(&mut self, t_s: f64) {
        let dt = t_s - self.t;
        if dt <= 0.0 {
            return;
        }
        let g = model_grad(self.sign, self.x[2], self.x[3], self.x[1], dt);
        #[rustfmt::skip]
        let f = Matrix4::new(
            1.0, g[3], g[1], g[2],
            0.0, 1.0,  0.0,  dt,
            0.0, 0.0,  1.0,  0.0,
            0.0, 0.0,  0.0,  1.0,
        );
        let theta = self.angle_at(t_s);
        self.x[0] = theta;
        self.x[1] = wrap(self.x[1] + self.x[3] * dt);
        let q = Matrix4::from_diagonal(&Vector4::new(
            self.cfg.q_theta,
            self.cfg.q_psi,
            self.cfg.q_a,
            self.cfg.q_omega,
        )) * dt;
        self.p = f * self.p * f.transpose() + q;
        self.t = t_s;
    }

    /// Fuses an unwrapped angle measurement (rad) taken at the estimate's time; returns the
    /// normalised innovation squared.
    pub fn update(&mut self, measured_rad: f64) -> f64 {
        let r = self.r_sigma * self.r_sigma;
        let s = self.p[(0, 0)] + r;
        let innov = measured_rad - self.x[0];
        let k = self.p.column(0) / s;
        self.x += k * innov;
        // Joseph form keeps the covariance symmetric positive.
        let mut ikh = Matrix4::<f64>::identity();
        for i in 0..4 {
            ikh[(i, 0)] -= k[i];
        }
        self.p = ikh * self.p * ikh.transpose() + k * k.transpose() * r;
        self.x[1] = wrap(self.x[1]);
        self.x[2] = self.x[2].clamp(self.cfg.a_range.0, self.cfg.a_range.1);
        self.x[3] = self.x[3].clamp(self.cfg.omega_range.0, self.cfg.omega_range.1);
        innov * innov / s
    }
}

/// Small-rune filter: `θ(t) = offset + s·π/3·(t − t_ref)`, scalar Kalman filter on `offset`.
#[derive(Debug, Clone)]
pub struct SmallFilter {
    /// Direction ±1.
    pub sign: f64,
    /// Reference time, s (absolute).
    pub t_ref: f64,
    /// Estimated angle at `t_ref`, rad (unwrapped frame).
    pub offset: f64,
    /// Its variance, rad².
    pub var: f64,
    /// Time of the last update, s.
    pub t: f64,
    /// Updates fused.
    pub updates: usize,
    cfg: EkfConfig,
}

impl SmallFilter {
    /// Starts from samples `(t s, unwrapped θ rad)` (at least one) turning in direction `sign`.
    pub fn new(samples: &[(f64, f64)], sign: f64, cfg: EkfConfig) -> Option<Self> {
        let &(t_ref, _) = samples.first()?;
        let mut f = Self {
            sign,
            t_ref,
            offset: 0.0,
            var: f64::INFINITY,
            t: t_ref,
            updates: 0,
            cfg,
        };
        for &(t, z) in samples {
            f.update(t, z);
        }
        Some(f)
    }

    /// Angle at absolute time `t_s`, rad (unwrapped frame).
    pub fn angle_at(&self, t_s: f64) -> f64 {
        self.offset + self.sign * SMALL_SPEED_RAD_S * (t_s - self.t_ref)
    }

    /// Standard deviation of the angle, rad.
    pub fn sigma(&self) -> f64 {
        self.var.sqrt()
    }

    /// Fuses an unwrapped angle `measured_rad` (rad) observed at absolute time `t_s` (s).
    pub fn update(&mut self, t_s: f64, measured_rad: f64) {
        let r = self.cfg.small_meas_sigma_rad.powi(2);
        let innov = measured_rad - self.angle_at(t_s);
        if self.var.is_infinite() {
            self.offset += innov;
            self.var = r;
        } else {
            self.var += self.cfg.small_q_offset * (t_s - self.t).max(0.0);
            let k = self.var / (self.var + r);
            self.offset += k * innov;
            self.var *= 1.0 - k;
        }
        self.t = self.t.max(t_s);
        self.updates += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rune::fit::{fit_big, FitConfig};
    use hawkeye_shared::rng::SplitMix64;

    #[test]
    fn ekf_tracks_and_predicts_consistently_with_its_covariance() {
        // Fit 3 s, then track 6 s: the 1 s-ahead error stays within a few sigma.
        let (a, w, phi, sign) = (0.95, 1.9, 1.0, -1.0);
        let truth = |t: f64| model(0.2, sign, a, w, phi, t);
        let sigma = 0.7f64.to_radians();
        let mut rng = SplitMix64(9);
        let t: Vec<f64> = (0..300).map(|i| i as f64 * 0.01).collect();
        let z: Vec<f64> = t
            .iter()
            .map(|&t| truth(t) + sigma * rng.gaussian())
            .collect();
        let fit = fit_big(&t, &z, sign, &FitConfig::default(), None).unwrap();
        let mut ekf = BigEkf::from_fit(&fit, 2.99, EkfConfig::default());
        let mut worst_norm: f64 = 0.0;
        for i in 300..900 {
            let t = i as f64 * 0.01;
            ekf.predict_to(t);
            ekf.update(truth(t) + sigma * rng.gaussian());
            let err = ekf.angle_at(t + 1.0) - truth(t + 1.0);
            worst_norm = worst_norm.max(err.abs() / ekf.angle_sigma_at(t + 1.0));
        }
        assert!(worst_norm < 5.0, "{worst_norm}");
        let p = ekf.params();
        assert!(
            (p.a - a).abs() < 0.01 && (p.omega - w).abs() < 0.003,
            "{p:?}"
        );
        assert!(wrap(p.phi - phi).abs() < 0.05, "{p:?}");
    }

    #[test]
    fn small_filter_averages_the_offset() {
        let mut rng = SplitMix64(1);
        let sigma = 1f64.to_radians();
        let s: Vec<(f64, f64)> = (0..100)
            .map(|i| {
                let t = 5.0 + i as f64 * 0.01;
                (
                    t,
                    0.7 - SMALL_SPEED_RAD_S * (t - 5.0) + sigma * rng.gaussian(),
                )
            })
            .collect();
        let f = SmallFilter::new(&s, -1.0, EkfConfig::default()).unwrap();
        assert!((f.angle_at(6.0) - (0.7 - SMALL_SPEED_RAD_S)).abs() < 0.4 * sigma);
        assert!(f.sigma() < 0.15 * sigma);
    }
}
