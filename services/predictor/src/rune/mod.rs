//! Power-rune (能量机关) prediction: from the angle of the lit target, frame by frame, to the
//! angle it will have at a later time.
//!
//! Frames and units: angles are in the rune plane, radians, in plane coordinates x right / y
//! down as the shooter sees the face, measured from +x towards +y (positive = clockwise as seen
//! by the shooter, the convention of `hawkeye_sim::rune`). Times are seconds on the caller's
//! clock (any origin); the big rune's phase `φ` is relative to that clock.
//!
//! - Small rune (小符): constant π/3 rad/s; the direction is detected from the data and only
//!   the angle offset is filtered ([`ekf::SmallFilter`]).
//! - Big rune (大符): `spd(t) = s·(a·sin(ωt + φ) + 2.090 − a)` rad/s with
//!   `a ∈ [0.780, 1.045]`, `ω ∈ [1.884, 2.000]`. After [`RuneConfig::initial_fit_s`] of data
//!   the integrated law is fitted by Levenberg–Marquardt ([`fit`]), which seeds an EKF
//!   ([`ekf::BigEkf`]) that tracks frame by frame; the fit is redone over the growing window
//!   every [`RuneConfig::refit_interval_s`] and when the innovations grow.
//!
//! The raw angles are unwrapped first ([`angle`]): 2π wraps and the k·72° jumps of a target
//! switch are removed, the direction is detected, gaps keep or restart the state.
//!
//! Aiming ([`aim`]): the detector's rune target (camera frame) becomes an angle in the rune
//! plane (estimated in the base frame), the predicted angle at impact becomes the point to
//! hit, and the fire rule allows one shot per lit target.
//!
//! ```
//! use hawkeye_predictor::rune::{RuneConfig, RuneKind, RunePredictor};
//! let mut p = RunePredictor::new(RuneKind::Small, RuneConfig::default());
//! for i in 0..100 {
//!     let t = 10.0 + i as f64 * 0.01;
//!     p.observe(t, -std::f64::consts::FRAC_PI_3 * t % std::f64::consts::TAU);
//! }
//! assert_eq!(p.direction(), Some(-1.0));
//! let ahead = p.predict_angle(11.99).unwrap();
//! assert!((ahead - (-std::f64::consts::FRAC_PI_3 * 11.99 % std::f64::consts::TAU)).abs() < 1e-3);
//! ```

pub mod aim;
pub mod angle;
pub mod ekf;
pub mod eval;
pub mod fit;

pub use eval::{eval, EvalConfig, EvalStats};

use angle::{AngleConfig, AngleTracker};
use ekf::{BigEkf, EkfConfig, SmallFilter};
use fit::{fit_big, BigFit, FitConfig};
use std::collections::VecDeque;

pub use hawkeye_shared::rune::{BIG_A_RANGE, BIG_OMEGA_RANGE, BIG_SPEED_SUM, SMALL_SPEED_RAD_S};

/// Which rune.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RuneKind {
    /// Small rune: constant π/3 rad/s.
    Small,
    /// Big rune: `a·sin(ωt + φ) + 2.090 − a` rad/s.
    Big,
}

/// Big-rune motion parameters: `spd(t) = s·(a·sin(ω·t + φ) + 2.090 − a)` rad/s with `t` on the
/// caller's clock (seconds) and `s` the direction ([`RunePredictor::direction`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BigRuneParams {
    /// Amplitude, rad/s.
    pub a: f64,
    /// Angular frequency, rad/s.
    pub omega: f64,
    /// Phase at the caller's t = 0, radians in (−π, π].
    pub phi: f64,
}

impl BigRuneParams {
    /// Unsigned speed at time `t_s` (s), rad/s.
    pub fn speed(&self, t_s: f64) -> f64 {
        self.a * (self.omega * t_s + self.phi).sin() + BIG_SPEED_SUM - self.a
    }
}

/// All thresholds of the rune predictor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RuneConfig {
    /// Unwrapping, direction, gaps, outliers.
    pub angle: AngleConfig,
    /// The LM fit (bounds, starts).
    pub fit: FitConfig,
    /// Filter noises.
    pub ekf: EkfConfig,
    /// Big rune: data span before the first fit, seconds. Default 1.5 s.
    pub initial_fit_s: f64,
    /// Big rune: refit this often, seconds. Default 0.5 s.
    pub refit_interval_s: f64,
    /// Big rune: the fit uses at most this much recent data, seconds. Default 20 s.
    pub fit_window_s: f64,
    /// Big rune: the fit uses at most this many samples (evenly decimated). Default 600.
    pub max_fit_samples: usize,
    /// Big rune: a fit whose residual RMS exceeds this is rejected, rad. Default 3°.
    pub max_fit_rms_rad: f64,
    /// Big rune: refit early (at most five times per refit interval) while the running mean of
    /// the EKF's normalised innovation squared exceeds this. Default 4.
    pub nis_refit: f64,
    /// Big rune: samples of that running mean (exponential, 1/n weight). Default 30.
    pub nis_window: usize,
    /// Ready when the predicted angle this far ahead has a sigma below
    /// [`RuneConfig::ready_sigma_rad`], seconds. Default 1 s.
    pub ready_ahead_s: f64,
    /// See [`RuneConfig::ready_ahead_s`], rad. Default 0.4°.
    pub ready_sigma_rad: f64,
    /// Small rune: samples fused before ready. Default 20.
    pub small_min_samples: usize,
    /// The model's prediction steers the unwrapping (72° step choice, outlier gate, the longer
    /// gap) only while its sigma at the sample's time is below this, rad; otherwise the
    /// straight-line extrapolation does. Default 1.5°.
    pub model_trust_sigma_rad: f64,
}

impl Default for RuneConfig {
    fn default() -> Self {
        Self {
            angle: AngleConfig::default(),
            fit: FitConfig::default(),
            ekf: EkfConfig::default(),
            initial_fit_s: 1.5,
            refit_interval_s: 0.5,
            fit_window_s: 20.0,
            max_fit_samples: 600,
            max_fit_rms_rad: 3f64.to_radians(),
            nis_refit: 4.0,
            nis_window: 30,
            ready_ahead_s: 1.0,
            ready_sigma_rad: 0.4f64.to_radians(),
            small_min_samples: 20,
            model_trust_sigma_rad: 1.5f64.to_radians(),
        }
    }
}

/// The rune predictor façade (one per rune being shot at).
#[derive(Debug, Clone)]
pub struct RunePredictor {
    kind: RuneKind,
    cfg: RuneConfig,
    tracker: AngleTracker,
    /// Unwrapped samples `(t s, θ rad)` of the current series, within the fit window.
    samples: VecDeque<(f64, f64)>,
    fit: Option<BigFit>,
    fits: usize,
    ekf: Option<BigEkf>,
    small: Option<SmallFilter>,
    last_fit_t: f64,
    nis_mean: f64,
    ready: bool,
    converged_at: Option<f64>,
}

impl RunePredictor {
    /// A predictor for a rune of `kind` with thresholds `cfg`.
    pub fn new(kind: RuneKind, cfg: RuneConfig) -> Self {
        Self {
            kind,
            cfg,
            tracker: AngleTracker::new(cfg.angle),
            samples: VecDeque::new(),
            fit: None,
            fits: 0,
            ekf: None,
            small: None,
            last_fit_t: f64::NEG_INFINITY,
            nis_mean: 1.0,
            ready: false,
            converged_at: None,
        }
    }

    /// The rune kind.
    pub fn kind(&self) -> RuneKind {
        self.kind
    }

    /// Forgets everything (a new rune, a new activation attempt).
    pub fn reset(&mut self) {
        *self = Self::new(self.kind, self.cfg);
    }

    /// Drops the motion model and the samples, keeps the tracker.
    fn drop_model(&mut self) {
        self.samples.clear();
        self.fit = None;
        self.fits = 0;
        self.ekf = None;
        self.small = None;
        self.last_fit_t = f64::NEG_INFINITY;
        self.nis_mean = 1.0;
        self.ready = false;
        self.converged_at = None;
    }

    /// The model's unwrapped angle at `t` if its sigma there is below the trust threshold.
    fn trusted_model_angle(&self, t: f64) -> Option<f64> {
        let trust = self.cfg.model_trust_sigma_rad;
        match self.kind {
            RuneKind::Big => self
                .ekf
                .as_ref()
                .filter(|e| e.angle_sigma_at(t) <= trust)
                .map(|e| e.angle_at(t)),
            RuneKind::Small => self
                .small
                .as_ref()
                .filter(|f| f.sigma() <= trust)
                .map(|f| f.angle_at(t)),
        }
    }

    /// The model's unwrapped angle at `t`, if it has one.
    fn model_angle(&self, t: f64) -> Option<f64> {
        match self.kind {
            RuneKind::Big => self.ekf.as_ref().map(|e| e.angle_at(t)),
            RuneKind::Small => self.small.as_ref().map(|f| f.angle_at(t)),
        }
    }

    /// Takes one observation: `t_s` seconds on the caller's clock (increasing), `angle_rad` the
    /// raw (wrapped, any 2π branch) angle of the lit target in the rune plane. Non-finite,
    /// non-increasing and gated samples are dropped (logged at debug level).
    pub fn observe(&mut self, t_s: f64, angle_rad: f64) {
        let model = self.trusted_model_angle(t_s);
        let u = match self.tracker.push(t_s, angle_rad, model) {
            Ok(u) => u,
            Err(e) => {
                tracing::debug!(%e, "rune sample dropped");
                return;
            }
        };
        if u.restarted || u.reversed {
            self.drop_model();
        }
        self.samples.push_back((u.t_s, u.angle_rad));
        while self
            .samples
            .front()
            .is_some_and(|s| s.0 < t_s - self.cfg.fit_window_s)
        {
            self.samples.pop_front();
        }
        let Some(sign) = self.tracker.direction() else {
            return;
        };
        match self.kind {
            RuneKind::Small => self.step_small(sign, u.t_s, u.angle_rad),
            RuneKind::Big => self.step_big(sign, u.t_s, u.angle_rad),
        }
        if self.ready && self.converged_at.is_none() {
            self.converged_at = Some(t_s);
        }
    }

    fn step_small(&mut self, sign: f64, t: f64, z: f64) {
        match &mut self.small {
            Some(f) => f.update(t, z),
            None => {
                let s: Vec<(f64, f64)> = self.samples.iter().copied().collect();
                self.small = SmallFilter::new(&s, sign, self.cfg.ekf);
            }
        }
        self.ready = self.small.as_ref().is_some_and(|f| {
            f.updates >= self.cfg.small_min_samples && f.sigma() <= self.cfg.ready_sigma_rad
        });
    }

    fn step_big(&mut self, sign: f64, t: f64, z: f64) {
        if let Some(e) = &mut self.ekf {
            e.predict_to(t);
            let nis = e.update(z);
            let w = 1.0 / self.cfg.nis_window.max(1) as f64;
            self.nis_mean += w * (nis.min(100.0) - self.nis_mean);
        }
        let span =
            self.samples.back().map_or(0.0, |b| b.0) - self.samples.front().map_or(0.0, |f| f.0);
        let nis_high = self.nis_mean > self.cfg.nis_refit;
        let due = match self.fit {
            // A failed first fit is retried after the refit interval, not every frame.
            None => {
                span >= self.cfg.initial_fit_s && t - self.last_fit_t >= self.cfg.refit_interval_s
            }
            // Growing innovations refit early, at most five times per interval.
            Some(_) => {
                let since = t - self.last_fit_t;
                since >= self.cfg.refit_interval_s
                    || (nis_high && since >= 0.2 * self.cfg.refit_interval_s)
            }
        };
        if due {
            // A trusted, consistent model only needs polishing from where it stands.
            let warm_only = self.ready && !nis_high;
            self.refit(sign, t, warm_only);
        }
        self.ready = self.ekf.as_ref().is_some_and(|e| {
            e.angle_sigma_at(t + self.cfg.ready_ahead_s) <= self.cfg.ready_sigma_rad
        });
    }

    fn refit(&mut self, sign: f64, t: f64, warm_only: bool) {
        let n = self.samples.len();
        let stride = n.div_ceil(self.cfg.max_fit_samples.max(10));
        // Decimate from the newest sample backwards so the latest is always fitted.
        let mut ts = Vec::with_capacity(n / stride + 1);
        let mut th = Vec::with_capacity(n / stride + 1);
        for &(ti, yi) in self.samples.iter().rev().step_by(stride) {
            ts.push(ti);
            th.push(yi);
        }
        ts.reverse();
        th.reverse();
        let warm = self.ekf.as_ref().map(|e| e.params());
        self.last_fit_t = t;
        let mut cfg = self.cfg.fit;
        if warm_only {
            cfg.lm_starts = 0;
        }
        match fit_big(&ts, &th, sign, &cfg, warm.as_ref()) {
            Ok(f) if f.rms_rad <= self.cfg.max_fit_rms_rad => {
                self.ekf = Some(BigEkf::from_fit(&f, ts[ts.len() - 1], self.cfg.ekf));
                self.nis_mean = 1.0;
                self.fit = Some(f);
                self.fits += 1;
            }
            Ok(f) => tracing::debug!(rms = f.rms_rad, "rune fit rejected: residual too large"),
            Err(e) => tracing::debug!(%e, "rune fit failed"),
        }
    }

    /// Detected direction: +1 (angle increasing: clockwise as seen by the shooter) or −1.
    pub fn direction(&self) -> Option<f64> {
        self.tracker.direction()
    }

    /// Big rune parameters as the filter stands (after the first fit); `None` for the small rune.
    pub fn params(&self) -> Option<BigRuneParams> {
        self.ekf.as_ref().map(|e| e.params())
    }

    /// Angle of the currently lit target at absolute time `t_s` (s), radians, in the frame of
    /// the latest raw observation: congruent to it modulo 2π and continuous from it (the latest
    /// raw angle plus the predicted rotation, not re-wrapped). `None` before a model exists.
    pub fn predict_angle(&self, t_s: f64) -> Option<f64> {
        Some(self.model_angle(t_s)? - self.tracker.offset())
    }

    /// Whether the prediction is steady enough to fire: the model's sigma
    /// [`RuneConfig::ready_ahead_s`] ahead is below [`RuneConfig::ready_sigma_rad`] (small rune:
    /// also [`RuneConfig::small_min_samples`] fused).
    pub fn ready(&self) -> bool {
        self.ready
    }

    /// Time (caller's clock, s) at which [`RunePredictor::ready`] first held since the last
    /// reset or restart.
    pub fn converged_at(&self) -> Option<f64> {
        self.converged_at
    }

    /// The latest accepted big-rune fit (its wall time, residual, samples).
    pub fn last_fit(&self) -> Option<&BigFit> {
        self.fit.as_ref()
    }

    /// Big-rune fits accepted since the last reset or restart.
    pub fn fits(&self) -> usize {
        self.fits
    }

    /// Target switches (k·72° jumps) removed since the last restart.
    pub fn switches(&self) -> u64 {
        self.tracker.switches()
    }

    /// Unwrapped samples held for the fit.
    pub fn samples(&self) -> usize {
        self.samples.len()
    }
}

/// Percentile `p` (0–100, linear interpolation) of `v` (sorted in place); NaN when empty.
pub(crate) fn percentile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let x = (p / 100.0).clamp(0.0, 1.0) * (v.len() - 1) as f64;
    let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
    v[lo] + (v[hi] - v[lo]) * (x - lo as f64)
}

#[cfg(test)]
mod tests {
    use super::angle::ARM_STEP_RAD;
    use super::*;
    use crate::wrap;
    use hawkeye_shared::rng::SplitMix64;
    use hawkeye_sim::rune::{RuneKind as SimKind, RuneMotion};

    /// Feeds a simulated motion (hawkeye-sim's law as ground truth) at 100 Hz on an absolute
    /// clock `t0 + τ`, with Gaussian angle noise and optional random arm switches.
    struct Feed {
        m: RuneMotion,
        t0: f64,
        sigma: f64,
        noise: SplitMix64,
        switch_rng: SplitMix64,
        switches: bool,
        arm: i64,
        next_switch: f64,
        jumps: u64,
        /// 1 s-ahead errors (degrees) at the observations where the predictor was ready.
        errs: Vec<f64>,
    }

    impl Feed {
        fn new(m: RuneMotion, t0: f64, sigma_deg: f64, seed: u64, switches: bool) -> Self {
            let mut switch_rng = SplitMix64(seed ^ 0x5eed);
            let next_switch = switch_rng.range(0.3, 1.2);
            Self {
                m,
                t0,
                sigma: sigma_deg.to_radians(),
                noise: SplitMix64(seed),
                switch_rng,
                switches,
                arm: 0,
                next_switch,
                jumps: 0,
                errs: Vec::new(),
            }
        }

        /// Angle of the lit target at τ (s since t0), unwrapped.
        fn lit(&self, tau: f64) -> f64 {
            self.m.angle(tau) + self.arm as f64 * ARM_STEP_RAD
        }

        /// Observations at τ = from, from + 0.01, … < to.
        fn run(&mut self, p: &mut RunePredictor, from: f64, to: f64) {
            let n = ((to - from) * 100.0).round() as usize;
            for i in 0..n {
                let tau = from + i as f64 * 0.01;
                if self.switches && tau >= self.next_switch {
                    self.arm += 1 + self.switch_rng.below(4) as i64;
                    self.jumps += 1;
                    self.next_switch += self.switch_rng.range(1.0, 2.5);
                }
                let raw = wrap(self.lit(tau) + self.sigma * self.noise.gaussian());
                p.observe(self.t0 + tau, raw);
                if p.ready() {
                    let pred = p.predict_angle(self.t0 + tau + 1.0).unwrap();
                    self.errs
                        .push(wrap(pred - self.lit(tau + 1.0)).abs().to_degrees());
                }
            }
        }
    }

    fn big() -> RunePredictor {
        RunePredictor::new(RuneKind::Big, RuneConfig::default())
    }

    #[test]
    fn small_rune_direction_and_one_second_ahead() {
        let mut signs = Vec::new();
        let mut errs = Vec::new();
        for seed in 0..16 {
            let m = RuneMotion::draw(SimKind::Small, seed);
            let mut p = RunePredictor::new(RuneKind::Small, RuneConfig::default());
            let mut f = Feed::new(m, 40.0, [0.3, 1.0][seed as usize % 2], seed, true);
            f.run(&mut p, 0.0, 4.0);
            assert_eq!(p.direction(), Some(m.sign), "seed {seed}");
            assert!(p.converged_at().unwrap() - 40.0 < 0.5, "seed {seed}");
            assert!(p.params().is_none());
            assert_eq!(p.switches(), f.jumps);
            signs.push(m.sign);
            errs.extend(f.errs);
        }
        assert!(signs.contains(&1.0) && signs.contains(&-1.0));
        let p95 = percentile(&mut errs, 95.0);
        assert!(p95 < 0.3, "1 s-ahead p95 {p95}°");
    }

    #[test]
    fn big_rune_parameters_and_one_second_ahead_after_convergence() {
        let (mut ea, mut ew, mut errs, mut signs) = (vec![], vec![], vec![], vec![]);
        for seed in 0..24 {
            let m = RuneMotion::draw(SimKind::Big, seed);
            let mut p = big();
            let sigma = [0.3, 0.6, 1.0][seed as usize % 3];
            let mut f = Feed::new(m, 250.0 + seed as f64, sigma, seed, true);
            f.run(&mut p, 0.0, 8.0);
            assert_eq!(p.direction(), Some(m.sign), "seed {seed}");
            let conv = p.converged_at().expect("converged") - f.t0;
            assert!(conv < 5.0, "seed {seed}: converged after {conv} s");
            let q = p.params().unwrap();
            ea.push((q.a - m.a).abs());
            ew.push((q.omega - m.omega).abs());
            // The phase is relative to the caller's clock: sim phase at τ = 0 is φ, at t0 ours.
            let phase_err = wrap(q.phi + q.omega * f.t0 - m.phi);
            assert!(
                phase_err.abs() < 0.05,
                "seed {seed}: phase error {phase_err}"
            );
            signs.push(m.sign);
            errs.extend(f.errs);
        }
        assert!(signs.contains(&1.0) && signs.contains(&-1.0));
        let (pa, pw, pe) = (
            percentile(&mut ea, 95.0),
            percentile(&mut ew, 95.0),
            percentile(&mut errs, 95.0),
        );
        assert!(pa <= 0.01, "a error p95 {pa}");
        assert!(pw <= 0.003, "ω error p95 {pw}");
        assert!(pe <= 1.0, "1 s-ahead error p95 {pe}°");
    }

    /// The design document's example: a = 1.045, ω = 1.884 (both on a bound), estimated there
    /// as 1.059 / 1.886 (errors 0.014 / 0.0025). Over many phases, both directions and
    /// σ = 0.5°, the 95th percentile errors after 5 s of data are below those.
    #[test]
    fn seed_example_is_beaten() {
        let (mut ea, mut ew) = (vec![], vec![]);
        for seed in 0..24u64 {
            let m = RuneMotion {
                kind: SimKind::Big,
                theta0: 0.1 * seed as f64,
                sign: if seed % 2 == 0 { 1.0 } else { -1.0 },
                a: 1.045,
                omega: 1.884,
                phi: 0.26 * seed as f64,
            };
            let mut p = big();
            Feed::new(m, 0.0, 0.5, seed, false).run(&mut p, 0.0, 5.0);
            let q = p.params().unwrap();
            ea.push((q.a - 1.045).abs());
            ew.push((q.omega - 1.884).abs());
        }
        let (pa, pw) = (percentile(&mut ea, 95.0), percentile(&mut ew, 95.0));
        assert!(pa < 0.014 && pw < 0.0025, "a p95 {pa}, ω p95 {pw}");
    }

    #[test]
    fn target_switches_mid_fit_do_not_disturb_the_fit() {
        for seed in 0..6 {
            let m = RuneMotion::draw(SimKind::Big, seed + 50);
            let mut clean = big();
            let mut jumpy = big();
            let mut fc = Feed::new(m, 10.0, 0.7, seed, false);
            let mut fj = Feed::new(m, 10.0, 0.7, seed, true);
            fj.next_switch = 0.6; // inside the first 1.5 s window
            fc.run(&mut clean, 0.0, 4.0);
            fj.run(&mut jumpy, 0.0, 4.0);
            assert!(fj.jumps >= 2);
            assert_eq!(jumpy.switches(), fj.jumps);
            assert_eq!(clean.fits(), jumpy.fits());
            let (qc, qj) = (clean.params().unwrap(), jumpy.params().unwrap());
            assert!((qc.a - qj.a).abs() < 1e-9 && (qc.omega - qj.omega).abs() < 1e-9);
            assert!(wrap(qc.phi - qj.phi).abs() < 1e-9);
            // Each predicts its own lit target: the same motion, shifted by whole arms.
            let t = 14.5;
            let d = clean.predict_angle(t).unwrap() - jumpy.predict_angle(t).unwrap();
            let k = d / ARM_STEP_RAD;
            assert!((k - k.round()).abs() < 1e-6, "{k}");
            assert!(wrap(jumpy.predict_angle(t).unwrap() - fj.lit(4.5)).abs() < 0.02);
        }
    }

    #[test]
    fn gaps_keep_or_reset_as_configured() {
        let m = RuneMotion::draw(SimKind::Big, 7);
        // A 1 s gap while converged (with an arm switch during it) keeps the model.
        let mut p = big();
        let mut f = Feed::new(m, 3.0, 0.5, 1, false);
        f.run(&mut p, 0.0, 5.0);
        assert!(p.ready());
        let fits = p.fits();
        f.arm += 2;
        f.run(&mut p, 6.0, 6.01);
        assert!(p.ready() && p.fits() >= fits && p.direction() == Some(m.sign));
        let e = wrap(p.predict_angle(3.0 + 7.0).unwrap() - f.lit(7.0)).abs();
        assert!(e < 1f64.to_radians(), "{e}");
        // A 2 s gap resets.
        f.run(&mut p, 8.01, 8.02);
        assert!(p.params().is_none() && p.direction().is_none() && !p.ready());
        assert_eq!(p.converged_at(), None);
        // With a shorter configured gap, 1 s resets too.
        let mut cfg = RuneConfig::default();
        cfg.angle.max_gap_model_s = 0.5;
        let mut p = RunePredictor::new(RuneKind::Big, cfg);
        let mut f = Feed::new(m, 3.0, 0.5, 1, false);
        f.run(&mut p, 0.0, 5.0);
        assert!(p.ready());
        f.run(&mut p, 6.0, 6.01);
        assert!(p.params().is_none() && !p.ready());
        // Before any model, the short gap limit applies.
        let mut p = big();
        let mut f = Feed::new(m, 3.0, 0.5, 1, false);
        f.run(&mut p, 0.0, 0.5);
        assert!(p.direction().is_some());
        f.run(&mut p, 0.5 + cfg.angle.max_gap_s - 0.05, 0.9);
        assert!(p.direction().is_some());
        let t = 0.9 + cfg.angle.max_gap_s + 0.05;
        f.run(&mut p, t, t + 0.05);
        assert!(p.direction().is_none());
    }

    #[test]
    fn reversed_direction_is_detected_and_the_model_rebuilt() {
        for (kind, sim) in [
            (RuneKind::Big, SimKind::Big),
            (RuneKind::Small, SimKind::Small),
        ] {
            let m1 = RuneMotion::draw(sim, 11);
            let mut m2 = RuneMotion::draw(sim, 12);
            m2.sign = -m1.sign;
            m2.theta0 = m1.angle(4.0) - (m2.angle(4.0) - m2.theta0); // continuous at τ = 4 s
            let mut p = RunePredictor::new(kind, RuneConfig::default());
            let mut f = Feed::new(m1, 0.0, 0.5, 3, false);
            f.run(&mut p, 0.0, 4.0);
            assert_eq!(p.direction(), Some(m1.sign));
            assert!(p.ready());
            f.m = m2;
            f.run(&mut p, 4.0, 5.0);
            assert_eq!(p.direction(), Some(m2.sign), "{kind:?}");
            f.errs.clear();
            f.run(&mut p, 5.0, 10.0);
            assert!(p.ready(), "{kind:?}");
            let after = p.converged_at().unwrap();
            assert!(after > 4.0 && after < 9.0, "{kind:?}: {after}");
            if kind == RuneKind::Big {
                let q = p.params().unwrap();
                assert!(
                    (q.a - m2.a).abs() < 0.01 && (q.omega - m2.omega).abs() < 0.01,
                    "{q:?}"
                );
            }
            let e = percentile(&mut f.errs, 95.0);
            assert!(e < 1.0, "{kind:?}: {e}°");
        }
    }

    #[test]
    fn bad_samples_are_dropped_and_reset_clears() {
        let m = RuneMotion::draw(SimKind::Small, 2);
        let mut p = RunePredictor::new(RuneKind::Small, RuneConfig::default());
        Feed::new(m, 0.0, 0.5, 1, false).run(&mut p, 0.0, 1.0);
        let before = p.predict_angle(2.0).unwrap();
        p.observe(f64::NAN, 0.0);
        p.observe(0.5, 0.0); // back in time
        p.observe(1.0, f64::INFINITY);
        assert_eq!(p.predict_angle(2.0), Some(before));
        assert!(p.ready());
        p.reset();
        assert!(p.direction().is_none() && p.predict_angle(2.0).is_none() && !p.ready());
        assert_eq!((p.samples(), p.fits()), (0, 0));
    }
}
