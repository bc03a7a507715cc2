//! From per-frame raw rune observations to one continuous (unwrapped) angle series.
//!
//! Input: time (seconds, any origin, strictly increasing) and the wrapped angle of the lit
//! target in the rune plane (radians; plane coordinates x right / y down as the shooter sees
//! the face, angle from +x towards +y, so a positive angle turns clockwise as seen by the
//! shooter — the convention of `hawkeye_sim::rune`).
//!
//! Output: the same angle plus a multiple of 72° (2π/5) chosen so that the series continues the
//! recent motion. One rule removes both the 2π wrap of the raw angle and the jump of k·72° when
//! the lit arm changes: the raw angle is shifted by the multiple of 72° that lands nearest the
//! predicted angle (the caller's model when it has one, otherwise a straight line through the
//! last [`AngleConfig::slope_window_s`] of samples). A jump is therefore never taken for motion,
//! as long as the prediction is within 36° of the truth.
//!
//! The direction of rotation comes from a least-squares slope over the last
//! [`AngleConfig::dir_window_s`]; it is declared (or flipped) only when the slope is
//! significant (t statistic), the travel large enough and the window long enough.
//!
//! Gaps: a gap up to [`AngleConfig::max_gap_s`] (or [`AngleConfig::max_gap_model_s`] while the
//! caller supplies a model prediction) keeps the state; a longer one restarts the series.

use std::collections::VecDeque;
use std::f64::consts::TAU;
use thiserror::Error;

/// Angle between neighbouring arms, radians (2π/5 = 72°).
pub const ARM_STEP_RAD: f64 = TAU / 5.0;
/// The straight-line extrapolation needs samples spanning more than this, s (two frame
/// intervals at 100 Hz); with less it holds the last angle.
const MIN_LINE_SPAN_S: f64 = 0.02;

/// Thresholds of the unwrapper and the direction detector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AngleConfig {
    /// Longest gap between two observations that keeps the state when the caller has no model
    /// prediction, seconds (a straight-line extrapolation bridges it). Default 0.3 s.
    pub max_gap_s: f64,
    /// Longest gap that keeps the state while the caller supplies a model prediction, seconds.
    /// Default 1.5 s.
    pub max_gap_model_s: f64,
    /// Window of the straight-line extrapolation used without a model, seconds. Default 0.15 s.
    pub slope_window_s: f64,
    /// Window of the direction slope, seconds. Default 0.6 s.
    pub dir_window_s: f64,
    /// The direction window must span at least this long, seconds. Default 0.15 s.
    pub dir_min_span_s: f64,
    /// The fitted travel over the window must be at least this large, radians. Default 4°.
    pub dir_min_travel_rad: f64,
    /// The slope's t statistic (slope / its standard error) must reach this. Default 8.
    pub dir_min_t: f64,
    /// Floor of the residual sigma used for the slope's standard error, radians. Default 0.2°.
    pub dir_sigma_floor_rad: f64,
    /// While the caller supplies a model prediction, a sample whose angle (after the 72° step
    /// removal) is further than this from it is rejected, radians. Default 8°.
    pub outlier_gate_rad: f64,
    /// This many rejected samples in a row restart the series (the model is wrong, e.g. the
    /// rune reversed). Default 10.
    pub max_outliers: usize,
}

impl Default for AngleConfig {
    fn default() -> Self {
        Self {
            max_gap_s: 0.3,
            max_gap_model_s: 1.5,
            slope_window_s: 0.15,
            dir_window_s: 0.6,
            dir_min_span_s: 0.15,
            dir_min_travel_rad: 4f64.to_radians(),
            dir_min_t: 8.0,
            dir_sigma_floor_rad: 0.2f64.to_radians(),
            outlier_gate_rad: 8f64.to_radians(),
            max_outliers: 10,
        }
    }
}

/// One accepted sample of the unwrapped series.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unwrapped {
    /// Time, seconds (as given).
    pub t_s: f64,
    /// Unwrapped angle, radians (raw angle + [`AngleTracker::offset`]).
    pub angle_rad: f64,
    /// Multiples of 72° removed at this sample (2π wraps count 5).
    pub steps: i64,
    /// The lit arm changed at this sample (`steps` is not a multiple of 5).
    pub switched: bool,
    /// First sample of a new series: the very first, after a long gap, or after too many
    /// outliers. The caller drops whatever it built on the old series.
    pub restarted: bool,
    /// The detected direction flipped at this sample; the caller drops its motion model.
    pub reversed: bool,
}

/// Why a sample was not taken.
#[derive(Debug, Error, Clone, Copy, PartialEq)]
pub enum AngleError {
    /// The time or the angle is NaN or infinite.
    #[error("non-finite observation (t = {t_s} s, angle = {angle_rad} rad)")]
    NonFinite {
        /// Time given, s.
        t_s: f64,
        /// Angle given, rad.
        angle_rad: f64,
    },
    /// The time does not advance.
    #[error("time {t_s} s does not advance past the last sample at {last_s} s")]
    NotIncreasing {
        /// Time given, s.
        t_s: f64,
        /// Time of the last accepted sample, s.
        last_s: f64,
    },
    /// The sample is too far from the model prediction.
    #[error("angle {residual_rad} rad away from the model prediction (gate {gate_rad} rad)")]
    Outlier {
        /// Unwrapped angle minus prediction, rad.
        residual_rad: f64,
        /// The gate, rad.
        gate_rad: f64,
    },
}

/// Least-squares line through `(t, θ)` samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineFit {
    /// Number of samples.
    pub n: usize,
    /// Mean time, s.
    pub t_mean: f64,
    /// Fitted angle at `t_mean`, rad.
    pub value: f64,
    /// Slope, rad/s.
    pub slope: f64,
    /// Residual sigma (n − 2 degrees of freedom), rad.
    pub sigma: f64,
    /// Σ (t − t_mean)², s².
    pub sxx: f64,
    /// Time span of the samples, s.
    pub span: f64,
}

impl LineFit {
    /// Fits a line to `samples` (t s, θ rad); `None` with fewer than 3 samples or no time span.
    pub fn of<'a>(samples: impl Iterator<Item = &'a (f64, f64)> + Clone) -> Option<Self> {
        let (mut n, mut st, mut sy) = (0usize, 0.0, 0.0);
        let (mut t_lo, mut t_hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for &(t, y) in samples.clone() {
            n += 1;
            st += t;
            sy += y;
            t_lo = t_lo.min(t);
            t_hi = t_hi.max(t);
        }
        if n < 3 || t_hi <= t_lo {
            return None;
        }
        let (tm, ym) = (st / n as f64, sy / n as f64);
        let (mut sxx, mut sxy) = (0.0, 0.0);
        for &(t, y) in samples.clone() {
            sxx += (t - tm) * (t - tm);
            sxy += (t - tm) * (y - ym);
        }
        let slope = sxy / sxx;
        let sse: f64 = samples
            .map(|&(t, y)| (y - ym - slope * (t - tm)).powi(2))
            .sum();
        Some(Self {
            n,
            t_mean: tm,
            value: ym,
            slope,
            sigma: (sse / (n - 2).max(1) as f64).sqrt(),
            sxx,
            span: t_hi - t_lo,
        })
    }

    /// Line value at `t_s`, rad.
    pub fn at(&self, t_s: f64) -> f64 {
        self.value + self.slope * (t_s - self.t_mean)
    }
}

/// The unwrapper and direction detector.
#[derive(Debug, Clone)]
pub struct AngleTracker {
    cfg: AngleConfig,
    offset: f64,
    last: Option<(f64, f64)>,
    recent: VecDeque<(f64, f64)>,
    direction: Option<f64>,
    outliers: usize,
    switches: u64,
}

impl AngleTracker {
    /// An empty tracker.
    pub fn new(cfg: AngleConfig) -> Self {
        Self {
            cfg,
            offset: 0.0,
            last: None,
            recent: VecDeque::new(),
            direction: None,
            outliers: 0,
            switches: 0,
        }
    }

    /// Forgets everything (direction included).
    pub fn reset(&mut self) {
        *self = Self::new(self.cfg);
    }

    /// Current offset, radians: unwrapped angle = raw angle + offset (a multiple of 72°).
    pub fn offset(&self) -> f64 {
        self.offset
    }

    /// Last accepted sample `(t s, unwrapped angle rad)`.
    pub fn last(&self) -> Option<(f64, f64)> {
        self.last
    }

    /// Detected direction: +1 (angle increasing, clockwise as seen by the shooter) or −1.
    pub fn direction(&self) -> Option<f64> {
        self.direction
    }

    /// Arm changes seen since the last restart.
    pub fn switches(&self) -> u64 {
        self.switches
    }

    /// Angle the straight-line extrapolation expects at `t_s`, unwrapped frame, radians.
    pub fn extrapolate(&self, t_s: f64) -> Option<f64> {
        let (t_last, th_last) = self.last?;
        let w = self.cfg.slope_window_s;
        let fit = LineFit::of(self.recent.iter().filter(|s| s.0 >= t_last - w));
        Some(match fit {
            Some(f) if f.span > MIN_LINE_SPAN_S => f.at(t_s),
            _ => th_last,
        })
    }

    /// Takes one raw observation: `t_s` seconds, `raw_rad` the wrapped angle of the lit target.
    /// `model` is the caller's prediction of the unwrapped angle at `t_s` (radians), if it has a
    /// trusted one: it then chooses the 72° step, gates outliers and allows the longer gap.
    pub fn push(
        &mut self,
        t_s: f64,
        raw_rad: f64,
        model: Option<f64>,
    ) -> Result<Unwrapped, AngleError> {
        if !t_s.is_finite() || !raw_rad.is_finite() || model.is_some_and(|m| !m.is_finite()) {
            return Err(AngleError::NonFinite {
                t_s,
                angle_rad: raw_rad,
            });
        }
        let mut restarted = false;
        if let Some((t_last, _)) = self.last {
            if t_s <= t_last {
                return Err(AngleError::NotIncreasing {
                    t_s,
                    last_s: t_last,
                });
            }
            let limit = if model.is_some() {
                self.cfg.max_gap_model_s
            } else {
                self.cfg.max_gap_s
            };
            if t_s - t_last > limit {
                tracing::debug!(gap_s = t_s - t_last, "rune angle: gap, restarting");
                self.reset();
            }
        }
        let (angle, steps) = match self.last {
            None => {
                restarted = true;
                (raw_rad, 0)
            }
            Some(_) => {
                let pred = model
                    .or_else(|| self.extrapolate(t_s))
                    .unwrap_or(raw_rad + self.offset);
                let k = ((raw_rad + self.offset - pred) / ARM_STEP_RAD).round();
                let angle = raw_rad + self.offset - k * ARM_STEP_RAD;
                if model.is_some() && (angle - pred).abs() > self.cfg.outlier_gate_rad {
                    self.outliers += 1;
                    if self.outliers < self.cfg.max_outliers {
                        return Err(AngleError::Outlier {
                            residual_rad: angle - pred,
                            gate_rad: self.cfg.outlier_gate_rad,
                        });
                    }
                    tracing::debug!(
                        "rune angle: {} outliers in a row, restarting",
                        self.outliers
                    );
                    self.reset();
                    restarted = true;
                    (raw_rad, 0)
                } else {
                    self.offset -= k * ARM_STEP_RAD;
                    (angle, -(k as i64))
                }
            }
        };
        self.outliers = 0;
        let switched = steps.rem_euclid(5) != 0;
        if switched {
            self.switches += 1;
        }
        self.last = Some((t_s, angle));
        self.recent.push_back((t_s, angle));
        let keep = self.cfg.dir_window_s.max(self.cfg.slope_window_s);
        while self.recent.front().is_some_and(|s| s.0 < t_s - keep) {
            self.recent.pop_front();
        }
        let reversed = self.update_direction();
        Ok(Unwrapped {
            t_s,
            angle_rad: angle,
            steps,
            switched,
            restarted,
            reversed,
        })
    }

    /// Re-evaluates the direction; true when a known direction flipped.
    fn update_direction(&mut self) -> bool {
        let Some(f) = LineFit::of(self.recent.iter()) else {
            return false;
        };
        let sigma = f.sigma.max(self.cfg.dir_sigma_floor_rad);
        let t_stat = f.slope.abs() * f.sxx.sqrt() / sigma;
        let confident = f.span >= self.cfg.dir_min_span_s
            && (f.slope * f.span).abs() >= self.cfg.dir_min_travel_rad
            && t_stat >= self.cfg.dir_min_t;
        if !confident {
            return false;
        }
        let sign = f.slope.signum();
        match self.direction {
            None => {
                tracing::debug!(sign, t_stat, "rune direction detected");
                self.direction = Some(sign);
                false
            }
            Some(d) if d != sign => {
                tracing::debug!(sign, t_stat, "rune direction reversed");
                self.direction = Some(sign);
                true
            }
            Some(_) => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wrap;
    use hawkeye_shared::rng::SplitMix64;

    fn feed(tr: &mut AngleTracker, truth: impl Fn(f64) -> f64, secs: f64, noise: f64, seed: u64) {
        let mut rng = SplitMix64(seed);
        let n = (secs * 100.0) as usize;
        for i in 0..n {
            let t = i as f64 * 0.01;
            let raw = wrap(truth(t) + noise * rng.gaussian());
            tr.push(t, raw, None).unwrap();
        }
    }

    #[test]
    fn wraps_and_arm_switches_are_removed_not_taken_for_motion() {
        for sign in [1.0, -1.0] {
            let mut rng = SplitMix64(3);
            let mut tr = AngleTracker::new(AngleConfig::default());
            let speed = sign * std::f64::consts::FRAC_PI_3;
            let mut arm = 0i64;
            let mut jumps = 0;
            for i in 0..1000 {
                let t = i as f64 * 0.01;
                if i % 137 == 100 {
                    arm += 1 + rng.below(4) as i64;
                    jumps += 1;
                }
                let truth = 0.3 + speed * t + arm as f64 * ARM_STEP_RAD;
                let raw = wrap(truth + 0.5f64.to_radians() * rng.gaussian());
                let u = tr.push(t, raw, None).unwrap();
                // The unwrapped series follows the arm-0 motion, whatever arm is lit.
                assert!(
                    (u.angle_rad - (0.3 + speed * t)).abs() < 3f64.to_radians(),
                    "t {t}: {} vs {}",
                    u.angle_rad,
                    0.3 + speed * t
                );
            }
            assert_eq!(tr.switches(), jumps);
            assert_eq!(tr.direction(), Some(sign));
        }
    }

    #[test]
    fn direction_needs_evidence_and_reversal_is_detected() {
        let mut tr = AngleTracker::new(AngleConfig::default());
        // Standing still: no direction.
        feed(&mut tr, |_| 1.0, 1.0, 1f64.to_radians(), 1);
        assert_eq!(tr.direction(), None);
        // Turning negatively, then positively.
        let mut tr = AngleTracker::new(AngleConfig::default());
        let mut rng = SplitMix64(2);
        let mut flips = 0;
        let mut t_flip = None;
        for i in 0..300 {
            let t = i as f64 * 0.01;
            let truth = if t < 1.5 { -t } else { -1.5 + (t - 1.5) };
            let u = tr
                .push(t, wrap(truth + 0.01 * rng.gaussian()), None)
                .unwrap();
            if i == 50 {
                assert_eq!(tr.direction(), Some(-1.0));
            }
            if u.reversed {
                flips += 1;
                t_flip = Some(t);
            }
        }
        assert_eq!(flips, 1);
        assert!(t_flip.unwrap() > 1.5 && t_flip.unwrap() < 2.2, "{t_flip:?}");
        assert_eq!(tr.direction(), Some(1.0));
    }

    #[test]
    fn gaps_keep_or_restart_as_configured() {
        let cfg = AngleConfig::default();
        let mut tr = AngleTracker::new(cfg);
        feed(&mut tr, |t| 1.2 * t, 1.0, 0.005, 4);
        let before = tr.last().unwrap();
        // A short gap with 72°·2 of arm change and 2π wrap: continued.
        let t = before.0 + 0.25;
        let u = tr
            .push(t, wrap(1.2 * t + 2.0 * ARM_STEP_RAD), None)
            .unwrap();
        assert!(!u.restarted && u.switched);
        assert!((u.angle_rad - 1.2 * t).abs() < 0.02);
        // A longer gap without a model restarts; with a model it is kept.
        let t2 = t + cfg.max_gap_s + 0.05;
        assert!(tr.push(t2, wrap(1.2 * t2), None).unwrap().restarted);
        assert_eq!(tr.direction(), None);
        let mut tr = AngleTracker::new(cfg);
        feed(&mut tr, |t| 1.2 * t, 1.0, 0.005, 4);
        let t3 = 0.99 + cfg.max_gap_model_s - 0.1;
        let u = tr.push(t3, wrap(1.2 * t3), Some(1.2 * t3)).unwrap();
        assert!(!u.restarted);
        assert!((u.angle_rad - 1.2 * t3).abs() < 1e-9);
        let t4 = t3 + cfg.max_gap_model_s + 0.01;
        assert!(tr.push(t4, 0.0, Some(1.2 * t4)).unwrap().restarted);
    }

    #[test]
    fn model_gate_rejects_outliers_then_restarts() {
        let cfg = AngleConfig::default();
        let mut tr = AngleTracker::new(cfg);
        feed(&mut tr, |t| t, 0.5, 0.002, 5);
        let mut t = 0.5;
        for i in 0..cfg.max_outliers {
            let r = tr.push(t, wrap(t + 0.3), Some(t));
            if i + 1 < cfg.max_outliers {
                assert!(matches!(r, Err(AngleError::Outlier { .. })), "{r:?}");
            } else {
                assert!(r.unwrap().restarted);
            }
            t += 0.01;
        }
        assert!(matches!(
            tr.push(t - 0.01, 0.0, None),
            Err(AngleError::NotIncreasing { .. })
        ));
        assert!(matches!(
            tr.push(f64::NAN, 0.0, None),
            Err(AngleError::NonFinite { .. })
        ));
    }
}
