//! Offline evaluation of the rune predictor on synthetic angle series (the offline half of
//! `hawkeye bench rune`).
//!
//! Each trial draws a motion as the rules allow (direction ±1, and for the big rune `a`, `ω`
//! uniform in their ranges and `φ` uniform in [0, 2π)), a start angle and an absolute clock
//! origin (100–1100 s, so the phase handling on a large clock is exercised), then feeds
//! `duration_s` of observations at `rate_hz`: the lit target's angle plus Gaussian noise of
//! `noise_deg`, wrapped to (−π, π]; with `switches` the lit arm changes by 1–4 arms (k·72°) at
//! intervals drawn uniformly in [1, 2.5] s. After each observation, while the predictor is
//! ready, it predicts the lit target 1 s ahead and the error against the truth is recorded.

use super::{
    percentile, RuneConfig, RuneKind, RunePredictor, BIG_A_RANGE, BIG_OMEGA_RANGE, BIG_SPEED_SUM,
    SMALL_SPEED_RAD_S,
};
use crate::wrap;
use hawkeye_shared::rng::SplitMix64;
use std::f64::consts::TAU;

/// How far ahead the prediction is scored, s.
const AHEAD_S: f64 = 1.0;
/// A prediction within this of the truth counts towards convergence, degrees.
const CONVERGED_ERR_DEG: f64 = 1.0;
/// Range of the intervals between arm switches (with `switches`), s.
const SWITCH_INTERVAL_S: (f64, f64) = (1.0, 2.5);
/// Range of a trial's absolute clock origin, s (so phase handling on a large clock is exercised).
const CLOCK_ORIGIN_S: (f64, f64) = (100.0, 1100.0);

/// What to evaluate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalConfig {
    /// Rune kind.
    pub kind: RuneKind,
    /// Number of trials. Default 200.
    pub trials: usize,
    /// Length of each trial, seconds. Default 10 s.
    pub duration_s: f64,
    /// Observation rate, Hz. Default 100.
    pub rate_hz: f64,
    /// Angle noise sigma, degrees. Default 0.5°.
    pub noise_deg: f64,
    /// Random target switches every 1–2.5 s. Default true.
    pub switches: bool,
    /// Seed of the draws. Default 1.
    pub seed: u64,
    /// Predictor thresholds.
    pub rune: RuneConfig,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            kind: RuneKind::Big,
            trials: 200,
            duration_s: 10.0,
            rate_hz: 100.0,
            noise_deg: 0.5,
            switches: true,
            seed: 1,
            rune: RuneConfig::default(),
        }
    }
}

/// Statistics over the trials. Percentiles interpolate linearly; parameter fields are NaN for
/// the small rune; times are seconds from each trial's first sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalStats {
    /// Trials run.
    pub trials: usize,
    /// Wall time of the first big-rune fit (≈ [`RuneConfig::initial_fit_s`] of samples), median, ms.
    pub fit_ms_p50: f64,
    /// Same, 95th percentile, ms.
    pub fit_ms_p95: f64,
    /// Samples in the first fit, median.
    pub fit_samples_p50: f64,
    /// Wall time of the later refits (up to [`RuneConfig::max_fit_samples`]), median, ms.
    pub refit_ms_p50: f64,
    /// |a − a_true| after the first fit, 95th percentile, rad/s.
    pub a_err_first_p95: f64,
    /// |ω − ω_true| after the first fit, 95th percentile, rad/s.
    pub w_err_first_p95: f64,
    /// |a − a_true| at the end of the trial, 95th percentile, rad/s.
    pub a_err_p95: f64,
    /// |ω − ω_true| at the end of the trial, 95th percentile, rad/s.
    pub w_err_p95: f64,
    /// Time until [`RunePredictor::ready`] first held, median, s.
    pub ready_s_p50: f64,
    /// Convergence time: the earliest time from which, at every later observation of the trial,
    /// the predictor is ready and its 1 s-ahead angle error is below 1°. Median, s; a trial that
    /// never converges counts as its full duration.
    pub converge_s_p50: f64,
    /// Same, 95th percentile, s.
    pub converge_s_p95: f64,
    /// Trials whose last observation still failed that rule.
    pub not_converged: usize,
    /// Trials that ended with a wrong or unknown direction.
    pub wrong_direction: usize,
    /// 1 s-ahead angle error of the lit target, pooled over all observations at which the
    /// predictor was ready, median, degrees.
    pub ahead_1s_err_deg_p50: f64,
    /// Same, 95th percentile, degrees.
    pub ahead_1s_err_deg_p95: f64,
    /// Same, 99th percentile, degrees.
    pub ahead_1s_err_deg_p99: f64,
}

/// A drawn motion on an absolute clock.
#[derive(Debug, Clone, Copy)]
struct Truth {
    t0: f64,
    theta0: f64,
    sign: f64,
    a: f64,
    omega: f64,
    phi: f64,
    big: bool,
}

impl Truth {
    fn angle(&self, t: f64) -> f64 {
        let tau = t - self.t0;
        if !self.big {
            return self.theta0 + self.sign * SMALL_SPEED_RAD_S * tau;
        }
        let k = self.a / self.omega;
        self.theta0
            + self.sign
                * ((BIG_SPEED_SUM - self.a) * tau
                    - k * ((self.omega * t + self.phi).cos()
                        - (self.omega * self.t0 + self.phi).cos()))
    }
}

/// Runs the trials of `cfg` and returns their statistics.
pub fn eval(cfg: &EvalConfig) -> EvalStats {
    let mut rng = SplitMix64(cfg.seed);
    let big = cfg.kind == RuneKind::Big;
    let noise = cfg.noise_deg.to_radians();
    let dt = 1.0 / cfg.rate_hz;
    let frames = (cfg.duration_s * cfg.rate_hz).round() as usize;
    let (mut fit_ms, mut fit_n, mut refit_ms) = (Vec::new(), Vec::new(), Vec::new());
    let (mut ea1, mut ew1, mut ea, mut ew) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut ready_s, mut conv_s, mut errs) = (Vec::new(), Vec::new(), Vec::new());
    let (mut not_converged, mut wrong_direction) = (0, 0);
    for _ in 0..cfg.trials {
        let truth = Truth {
            t0: rng.range(CLOCK_ORIGIN_S.0, CLOCK_ORIGIN_S.1),
            theta0: rng.range(0.0, TAU),
            sign: if rng.next_u64() & 1 == 0 { 1.0 } else { -1.0 },
            a: rng.range(BIG_A_RANGE.0, BIG_A_RANGE.1),
            omega: rng.range(BIG_OMEGA_RANGE.0, BIG_OMEGA_RANGE.1),
            phi: rng.range(0.0, TAU),
            big,
        };
        let mut p = RunePredictor::new(cfg.kind, cfg.rune);
        let mut arm = 0i64;
        let mut next_switch = rng.range(SWITCH_INTERVAL_S.0, SWITCH_INTERVAL_S.1);
        let mut fits = 0;
        let mut last_bad: Option<usize> = None;
        let mut ready_at = None;
        for i in 0..frames {
            let tau = i as f64 * dt;
            let t = truth.t0 + tau;
            if cfg.switches && tau >= next_switch {
                arm += 1 + rng.below(4) as i64;
                next_switch += rng.range(SWITCH_INTERVAL_S.0, SWITCH_INTERVAL_S.1);
            }
            let lit = |t: f64| truth.angle(t) + arm as f64 * super::angle::ARM_STEP_RAD;
            p.observe(t, wrap(lit(t) + noise * rng.gaussian()));
            if p.fits() != fits {
                if let Some(f) = p.last_fit() {
                    if fits == 0 && p.fits() == 1 {
                        fit_ms.push(f.elapsed_ms);
                        fit_n.push(f.samples as f64);
                        ea1.push((f.params.a - truth.a).abs());
                        ew1.push((f.params.omega - truth.omega).abs());
                    } else {
                        refit_ms.push(f.elapsed_ms);
                    }
                }
                fits = p.fits();
            }
            let mut ok = false;
            if p.ready() {
                ready_at.get_or_insert(tau);
                if let Some(pred) = p.predict_angle(t + AHEAD_S) {
                    let e = wrap(pred - lit(t + AHEAD_S)).abs().to_degrees();
                    errs.push(e);
                    ok = e < CONVERGED_ERR_DEG;
                }
            }
            if !ok {
                last_bad = Some(i);
            }
        }
        if let Some(r) = ready_at {
            ready_s.push(r);
        }
        match last_bad {
            None => conv_s.push(0.0),
            Some(i) if i + 1 < frames => conv_s.push((i + 1) as f64 * dt),
            Some(_) => {
                not_converged += 1;
                conv_s.push(cfg.duration_s);
            }
        }
        if p.direction() != Some(truth.sign) {
            wrong_direction += 1;
        }
        if big {
            if let Some(q) = p.params() {
                ea.push((q.a - truth.a).abs());
                ew.push((q.omega - truth.omega).abs());
            } else {
                ea.push(f64::INFINITY);
                ew.push(f64::INFINITY);
            }
        }
    }
    EvalStats {
        trials: cfg.trials,
        fit_ms_p50: percentile(&mut fit_ms, 50.0),
        fit_ms_p95: percentile(&mut fit_ms, 95.0),
        fit_samples_p50: percentile(&mut fit_n, 50.0),
        refit_ms_p50: percentile(&mut refit_ms, 50.0),
        a_err_first_p95: percentile(&mut ea1, 95.0),
        w_err_first_p95: percentile(&mut ew1, 95.0),
        a_err_p95: percentile(&mut ea, 95.0),
        w_err_p95: percentile(&mut ew, 95.0),
        ready_s_p50: percentile(&mut ready_s, 50.0),
        converge_s_p50: percentile(&mut conv_s, 50.0),
        converge_s_p95: percentile(&mut conv_s, 95.0),
        not_converged,
        wrong_direction,
        ahead_1s_err_deg_p50: percentile(&mut errs, 50.0),
        ahead_1s_err_deg_p95: percentile(&mut errs, 95.0),
        ahead_1s_err_deg_p99: percentile(&mut errs, 99.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eval_big_with_switches_meets_the_targets() {
        let s = eval(&EvalConfig {
            trials: 24,
            duration_s: 8.0,
            noise_deg: 1.0,
            ..EvalConfig::default()
        });
        assert_eq!((s.trials, s.wrong_direction, s.not_converged), (24, 0, 0));
        assert!(s.fit_samples_p50 >= 150.0 && s.fit_ms_p50 > 0.0);
        assert!(
            s.ready_s_p50 <= s.converge_s_p95 && s.converge_s_p95 < 6.0,
            "{s:?}"
        );
        assert!(s.a_err_p95 <= 0.01 && s.w_err_p95 <= 0.003, "{s:?}");
        assert!(s.ahead_1s_err_deg_p95 <= 1.0, "{s:?}");
    }

    #[test]
    fn eval_small_has_no_parameters_and_converges_fast() {
        let s = eval(&EvalConfig {
            kind: RuneKind::Small,
            trials: 20,
            duration_s: 3.0,
            noise_deg: 1.0,
            ..EvalConfig::default()
        });
        assert!(s.a_err_p95.is_nan() && s.fit_ms_p50.is_nan());
        assert_eq!((s.wrong_direction, s.not_converged), (0, 0));
        assert!(
            s.converge_s_p95 < 0.5 && s.ahead_1s_err_deg_p95 < 0.3,
            "{s:?}"
        );
    }
}
