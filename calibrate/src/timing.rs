//! Camera-to-IMU timing: the fixed offset `serial.camera_to_imu_delay_ms` between a frame's
//! capture stamp and the instant on the IMU's timeline that the frame shows, from a gimbal
//! sweep in front of a fixed board.
//!
//! Input: views of a board that stays put while the gimbal sweeps (both axes, continuously),
//! each with its capture stamp `t_k` (seconds, the host clock the sensor stamps frames with),
//! solved into board → camera poses by PnP ([`poses_of`]); and the IMU's attitude stream
//! (gimbal → base) at its own rate with its own stamps on the same clock ([`ImuTrack`]). The
//! unknown is `d`: view `k` shows the gimbal as the IMU had it at `t_k + d`, which is how the
//! sensor uses the key (it looks the attitude up at capture + delay).
//!
//! Frames as in [`crate::hand_eye`]. With the board fixed, the board's orientation in the
//! camera `R_bc(t) = Xᵀ R_gb(t)ᵀ R_Bb` (X the mount's rotation camera → gimbal, `R_Bb` board
//! → base, constant), so between two views
//!
//! ```text
//! R_bc(t₂) R_bc(t₁)ᵀ = Xᵀ R_gb(t₂)ᵀ R_gb(t₁) X = exp(−Xᵀ ω Δt)
//! ω_camera = −X · log(R_bc(t₂) R_bc(t₁)ᵀ) / Δt        (the gimbal's rate, gimbal frame)
//! ω_imu(d) =      log(R_gb(t₁ + d)ᵀ R_gb(t₂ + d)) / Δt
//! ```
//!
//! with `t₁, t₂` the views [`TimingOptions::rate_span`] before and after each view, and the
//! IMU's attitudes slerped at the same instants shifted by `d`, so both rates are smoothed
//! alike and the lag is not biased. The mount only rotates the camera's rate into the gimbal
//! frame; the config's (or the hand-eye's) is close enough.
//!
//! 1. **Cross-correlation** (coarse): the normalised correlation `Σ ω_camera · ω_imu(d) /
//!    √(Σ|ω_camera|² Σ|ω_imu(d)|²)` at lags `d` on a grid of the IMU's sample period over
//!    ±[`TimingOptions::max_delay_ms`]; the peak refined to a fraction of a sample by a
//!    parabola through it and its neighbours.
//! 2. **Refinement** (fine): the board's position in the base frame, `R_gb(t_k + d) · X ·
//!    t_bc(k)`, predicted by every view, should not move; a wrong `d` moves it by `ω · δd`
//!    times its distance. The RMS distance of the views' positions from their mean (the
//!    design document's fixed-board validation spread, [`crate::validate`]) is minimised over
//!    `d` by golden-section search within ±[`TimingOptions::refine_half_width_ms`] of the
//!    correlation's peak. Positions come from the board's bearing and distance, which PnP
//!    solves far more precisely than the board's orientation the rates need.
//!
//! A sweep that is too slow, that moves about one axis only (yaw or pitch; the aim needs the
//! delay of both), too few views, or rates that do not match (correlation below
//! [`TimingOptions::min_correlation`]: a board that moved, stamps from different clocks) are
//! refused with a [`TimingError`] that says what to change.

use crate::board::{self, GrayImage, Pattern};
use crate::hand_eye::percentile;
use crate::pose::{self, PoseError};
use crate::solve::Intrinsics;
use crate::View;
use nalgebra::{Isometry3, Quaternion, UnitQuaternion, Vector3};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// One IMU sample: the gimbal's attitude at a stamp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Stamp, seconds (the clock of the frames' capture stamps).
    pub t_s: f64,
    /// Gimbal → base.
    pub gimbal_to_base: UnitQuaternion<f64>,
}

/// The IMU's attitude stream, in time order, interpolated between samples.
#[derive(Debug, Clone, PartialEq)]
pub struct ImuTrack {
    samples: Vec<ImuSample>,
    max_gap_s: f64,
}

impl ImuTrack {
    /// The track of `samples` (sorted by stamp here); an instant between two samples further
    /// apart than `max_gap_s` seconds has no attitude.
    pub fn new(mut samples: Vec<ImuSample>, max_gap_s: f64) -> Self {
        samples.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
        samples.dedup_by(|b, a| b.t_s == a.t_s);
        ImuTrack { samples, max_gap_s }
    }

    /// The samples, oldest first.
    pub fn samples(&self) -> &[ImuSample] {
        &self.samples
    }

    /// First and last stamp, seconds; `None` when empty.
    pub fn span(&self) -> Option<(f64, f64)> {
        Some((self.samples.first()?.t_s, self.samples.last()?.t_s))
    }

    /// Median time between samples, seconds; `None` with fewer than two.
    pub fn median_period_s(&self) -> Option<f64> {
        let mut d: Vec<f64> = self
            .samples
            .windows(2)
            .map(|w| w[1].t_s - w[0].t_s)
            .collect();
        if d.is_empty() {
            return None;
        }
        d.sort_by(f64::total_cmp);
        Some(d[d.len() / 2])
    }

    /// The track with each sample's attitude replaced by the mean of the `2 half + 1` samples
    /// centred on it (fewer, still centred, at the ends): a symmetric box filter, so no lag.
    /// It makes the noise of neighbouring samples nearly the same, so an attitude slerped
    /// between two samples is as noisy as one at a sample: otherwise the noise power, and with
    /// it the correlation and the spread, ripple with the lag's fraction of a sample period.
    pub fn smoothed(&self, half: usize) -> ImuTrack {
        let s = &self.samples;
        let samples = (0..s.len())
            .map(|i| {
                let h = half.min(i).min(s.len() - 1 - i);
                let q = s[i].gimbal_to_base;
                let mean = (i - h..=i + h)
                    .map(|j| log_rot(&(q.inverse() * s[j].gimbal_to_base)))
                    .sum::<Vector3<f64>>()
                    / (2 * h + 1) as f64;
                ImuSample {
                    t_s: s[i].t_s,
                    gimbal_to_base: q * UnitQuaternion::from_scaled_axis(mean),
                }
            })
            .collect();
        ImuTrack {
            samples,
            max_gap_s: self.max_gap_s,
        }
    }

    /// Gimbal → base at `t_s` seconds: a sample's own at its stamp, else slerp between the
    /// bracketing samples; `None` outside the track or inside a gap longer than the track's
    /// `max_gap_s`.
    pub fn attitude_at(&self, t_s: f64) -> Option<UnitQuaternion<f64>> {
        let s = &self.samples;
        let (first, last) = (s.first()?, s.last()?);
        if !(first.t_s..=last.t_s).contains(&t_s) {
            return None;
        }
        let i = s.partition_point(|x| x.t_s <= t_s);
        if i == s.len() {
            return Some(last.gimbal_to_base);
        }
        let (a, b) = (&s[i - 1], &s[i]);
        if t_s == a.t_s {
            // At a sample's own stamp its attitude is known, even with a gap after it.
            return Some(a.gimbal_to_base);
        }
        if b.t_s - a.t_s > self.max_gap_s {
            return None;
        }
        let u = (t_s - a.t_s) / (b.t_s - a.t_s);
        let delta = log_rot(&(a.gimbal_to_base.inverse() * b.gimbal_to_base));
        Some(a.gimbal_to_base * UnitQuaternion::from_scaled_axis(delta * u))
    }
}

/// Rotation vector (axis × angle, angle in [0, π]) of `q`: the shortest way round.
fn log_rot(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let (w, v) = if q.w < 0.0 {
        (-q.w, -q.imag())
    } else {
        (q.w, q.imag())
    };
    let s = v.norm();
    if s < 1e-15 {
        return v * 2.0;
    }
    v * (2.0 * s.atan2(w) / s)
}

/// One view of the sweep: its capture stamp and the board's pose in it.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedPose {
    /// Its name in reports (image file).
    pub name: String,
    /// Capture stamp, seconds (the clock of the IMU's stamps).
    pub t_s: f64,
    /// Board → camera (PnP), metres.
    pub board_to_camera: Isometry3<f64>,
}

/// How the delay is searched for and what a sweep must show. Each field's default is in its
/// doc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimingOptions {
    /// The delay is searched within ± this, ms. Default: 50.
    pub max_delay_ms: f64,
    /// Fewest views with the board (and the IMU around them). Default: 30.
    pub min_views: usize,
    /// Rates are taken between the views this many before and after each view. Default: 2.
    pub rate_span: usize,
    /// Two views further apart than this are not differenced (a gap in the recording),
    /// seconds. Default: 0.2.
    pub max_rate_gap_s: f64,
    /// The RMS angular rate of the sweep must reach this, rad/s (a slow sweep hides the delay:
    /// the position error it makes is rate × delay). Default: 0.2.
    pub min_rate_rad_s: f64,
    /// The RMS rate about each of yaw and pitch must reach this, rad/s. Default: 0.05.
    pub min_axis_rate_rad_s: f64,
    /// The camera's and the IMU's rates must correlate at least this well at the best lag.
    /// Default: 0.8.
    pub min_correlation: f64,
    /// The refinement searches within ± this of the correlation's peak, ms. Default: 3.
    pub refine_half_width_ms: f64,
    /// The refinement stops when its bracket is this narrow, ms. Default: 0.002.
    pub tolerance_ms: f64,
    /// The IMU's attitudes are averaged over this many samples centred on each first
    /// ([`ImuTrack::smoothed`]; 1: not at all). Default: 9.
    pub imu_smoothing_samples: usize,
}

impl Default for TimingOptions {
    fn default() -> Self {
        TimingOptions {
            max_delay_ms: 50.0,
            min_views: 30,
            rate_span: 2,
            max_rate_gap_s: 0.2,
            min_rate_rad_s: 0.2,
            min_axis_rate_rad_s: 0.05,
            min_correlation: 0.8,
            refine_half_width_ms: 3.0,
            tolerance_ms: 0.002,
            imu_smoothing_samples: 9,
        }
    }
}

/// The fixed board's position spread in the base frame at one delay.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    /// The delay, ms.
    pub delay_ms: f64,
    /// Views used.
    pub views: usize,
    /// RMS distance of a view's board position from the mean, millimetres.
    pub rms_mm: f64,
    /// 95th percentile of that distance, millimetres.
    pub p95_mm: f64,
}

/// A timing calibration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Timing {
    /// The estimate: the refined delay, ms (what goes into `serial.camera_to_imu_delay_ms`).
    pub delay_ms: f64,
    /// The cross-correlation's peak, ms.
    pub xcorr_delay_ms: f64,
    /// The correlation at that peak (1: the rates match exactly).
    pub correlation: f64,
    /// The refinement's minimum of the spread, ms (equal to `delay_ms`).
    pub refined_delay_ms: f64,
    /// Lag step of the correlation (the IMU's median sample period), ms.
    pub lag_step_ms: f64,
    /// Views used (the board found, the IMU around them).
    pub views: usize,
    /// RMS rate of the sweep about yaw (the gimbal's z axis), rad/s.
    pub yaw_rate_rms_rad_s: f64,
    /// RMS rate of the sweep about pitch (the gimbal's y axis), rad/s.
    pub pitch_rate_rms_rad_s: f64,
    /// The spread at the delay the config had.
    pub before: Spread,
    /// The spread at the estimate.
    pub after: Spread,
}

/// A timing calibration that could not be done.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TimingError {
    /// Too few views.
    #[error("{got} views with the board and the IMU recorded around them; timing needs at least {needed}: record a longer sweep (a few seconds at the camera's frame rate)")]
    TooFewViews {
        /// Usable views.
        got: usize,
        /// [`TimingOptions::min_views`].
        needed: usize,
    },
    /// The IMU stream is empty or too short.
    #[error("the IMU stream has {samples} samples; at least 2, covering the views, are needed")]
    NoImu {
        /// Samples given.
        samples: usize,
    },
    /// The sweep is too slow.
    #[error("the sweep is too slow: the gimbal turned at {got:.3} rad/s RMS, at least {needed} is needed (the delay shows as rate × delay): sweep yaw and pitch back and forth faster")]
    TooSlow {
        /// RMS rate, rad/s.
        got: f64,
        /// [`TimingOptions::min_rate_rad_s`].
        needed: f64,
    },
    /// The sweep moves about one axis only.
    #[error("the sweep moves in {moved} only ({missing} at {got:.3} rad/s RMS, at least {needed} is needed): {advice}")]
    OneAxis {
        /// The axis that moved ("yaw" or "pitch").
        moved: &'static str,
        /// The axis that did not.
        missing: &'static str,
        /// The missing axis' RMS rate, rad/s.
        got: f64,
        /// [`TimingOptions::min_axis_rate_rad_s`].
        needed: f64,
        /// What to do.
        advice: &'static str,
    },
    /// The rates do not match at any lag.
    #[error("the board's rate from the views and the IMU's rate correlate at best {got:.3} (at {at_ms:.2} ms), at least {needed} is needed: was the board fixed, and are the frame and IMU stamps from one clock?")]
    NoMatch {
        /// Best correlation.
        got: f64,
        /// Its lag, ms.
        at_ms: f64,
        /// [`TimingOptions::min_correlation`].
        needed: f64,
    },
    /// The best lag is at the edge of the search.
    #[error("the rates match best at {at_ms:.2} ms, the edge of the ±{max_ms} ms searched: the delay is larger (raise the search range) or the stamps are not from one clock")]
    AtEdge {
        /// The lag, ms.
        at_ms: f64,
        /// [`TimingOptions::max_delay_ms`].
        max_ms: f64,
    },
}

/// Rates of one view: the camera's (gimbal frame) and the instants they span, seconds.
struct RateView {
    omega_camera: Vector3<f64>,
    t1: f64,
    t2: f64,
}

/// Estimates the delay from `poses` (any order) of a fixed board, the IMU's `imu` and the mount
/// `camera_to_gimbal` (metres); `believed_delay_ms` is the config's, for the spread before.
pub fn estimate(
    poses: &[TimedPose],
    imu: &ImuTrack,
    camera_to_gimbal: &Isometry3<f64>,
    believed_delay_ms: f64,
    options: &TimingOptions,
) -> Result<Timing, TimingError> {
    let imu = &imu.smoothed(options.imu_smoothing_samples / 2);
    let (lo, hi) = imu.span().ok_or(TimingError::NoImu { samples: 0 })?;
    let period = imu.median_period_s().ok_or(TimingError::NoImu {
        samples: imu.samples().len(),
    })?;
    let max_d = options.max_delay_ms * 1e-3;
    let margin = max_d + options.refine_half_width_ms * 1e-3;
    let mut poses: Vec<&TimedPose> = poses.iter().collect();
    poses.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    // Views whose every lag searched stays inside the IMU's track.
    let covered: Vec<&TimedPose> = poses
        .into_iter()
        .filter(|p| p.t_s - margin >= lo && p.t_s + margin <= hi)
        .collect();
    if covered.len() < options.min_views.max(3) {
        return Err(TimingError::TooFewViews {
            got: covered.len(),
            needed: options.min_views.max(3),
        });
    }
    let rates = camera_rates(&covered, camera_to_gimbal, options);
    let (yaw_rms, pitch_rms) = imu_axis_rms(imu, &rates);
    check_sweep(yaw_rms, pitch_rms, options)?;
    let step = period.clamp(1e-4, 2e-3);
    let (xcorr_s, correlation) = cross_correlate(imu, &rates, step, max_d, options)?;
    let x = camera_to_gimbal;
    let objective = |d: f64| fitted_spread(&covered, imu, x, d);
    let w = options.refine_half_width_ms * 1e-3;
    let refined_s = golden_min(
        objective,
        xcorr_s - w,
        xcorr_s + w,
        options.tolerance_ms * 1e-3,
    );
    let before = spread(&covered, imu, x, believed_delay_ms * 1e-3);
    let after = spread(&covered, imu, x, refined_s);
    tracing::info!(
        "timing: xcorr {:.3} ms (r {correlation:.4}), refined {:.3} ms; spread p95 {:.2} mm at {believed_delay_ms} ms, {:.2} mm after",
        xcorr_s * 1e3,
        refined_s * 1e3,
        before.p95_mm,
        after.p95_mm
    );
    Ok(Timing {
        delay_ms: refined_s * 1e3,
        xcorr_delay_ms: xcorr_s * 1e3,
        correlation,
        refined_delay_ms: refined_s * 1e3,
        lag_step_ms: step * 1e3,
        views: covered.len(),
        yaw_rate_rms_rad_s: yaw_rms,
        pitch_rate_rms_rad_s: pitch_rms,
        before,
        after,
    })
}

/// The camera's rate (gimbal frame) at each view from the views `rate_span` before and after.
fn camera_rates(
    poses: &[&TimedPose],
    camera_to_gimbal: &Isometry3<f64>,
    options: &TimingOptions,
) -> Vec<RateView> {
    let k = options.rate_span.max(1);
    let x = camera_to_gimbal.rotation;
    (k..poses.len().saturating_sub(k))
        .filter_map(|i| {
            let (a, b) = (poses[i - k], poses[i + k]);
            let dt = b.t_s - a.t_s;
            if !(dt > 0.0 && dt <= options.max_rate_gap_s) {
                return None;
            }
            let rel = b.board_to_camera.rotation * a.board_to_camera.rotation.inverse();
            Some(RateView {
                omega_camera: -(x * log_rot(&rel)) / dt,
                t1: a.t_s,
                t2: b.t_s,
            })
        })
        .collect()
}

/// The IMU's rate (gimbal frame, rad/s) over `[t1 + d, t2 + d]`.
fn imu_rate(imu: &ImuTrack, r: &RateView, d: f64) -> Option<Vector3<f64>> {
    let a = imu.attitude_at(r.t1 + d)?;
    let b = imu.attitude_at(r.t2 + d)?;
    Some(log_rot(&(a.inverse() * b)) / (r.t2 - r.t1))
}

/// RMS of the IMU's rate about the gimbal's z (yaw) and y (pitch) axes at the views, rad/s.
fn imu_axis_rms(imu: &ImuTrack, rates: &[RateView]) -> (f64, f64) {
    let w: Vec<Vector3<f64>> = rates.iter().filter_map(|r| imu_rate(imu, r, 0.0)).collect();
    let n = w.len().max(1) as f64;
    let rms = |k: usize| (w.iter().map(|v| v[k] * v[k]).sum::<f64>() / n).sqrt();
    (rms(2), rms(1))
}

/// Refuses a sweep too slow or about one axis (see [`TimingError`]).
fn check_sweep(yaw: f64, pitch: f64, options: &TimingOptions) -> Result<(), TimingError> {
    let total = yaw.hypot(pitch);
    if total < options.min_rate_rad_s {
        return Err(TimingError::TooSlow {
            got: total,
            needed: options.min_rate_rad_s,
        });
    }
    let needed = options.min_axis_rate_rad_s;
    if pitch < needed {
        return Err(TimingError::OneAxis {
            moved: "yaw",
            missing: "pitch",
            got: pitch,
            needed,
            advice: "pitch the gimbal up and down while it yaws",
        });
    }
    if yaw < needed {
        return Err(TimingError::OneAxis {
            moved: "pitch",
            missing: "yaw",
            got: yaw,
            needed,
            advice: "yaw the gimbal left and right while it pitches",
        });
    }
    Ok(())
}

/// The normalised correlation of the camera's and the IMU's rates at lag `d` seconds.
fn correlation_at(imu: &ImuTrack, rates: &[RateView], d: f64) -> f64 {
    let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
    for r in rates {
        if let Some(w) = imu_rate(imu, r, d) {
            ab += r.omega_camera.dot(&w);
            aa += r.omega_camera.norm_squared();
            bb += w.norm_squared();
        }
    }
    if aa <= 0.0 || bb <= 0.0 {
        return 0.0;
    }
    ab / (aa * bb).sqrt()
}

/// The lag (seconds) where the rates correlate best, to a fraction of `step`, and the
/// correlation there.
fn cross_correlate(
    imu: &ImuTrack,
    rates: &[RateView],
    step: f64,
    max_d: f64,
    options: &TimingOptions,
) -> Result<(f64, f64), TimingError> {
    let n = (max_d / step).floor() as i64;
    let lags: Vec<f64> = (-n..=n).map(|j| j as f64 * step).collect();
    let c: Vec<f64> = lags
        .iter()
        .map(|&d| correlation_at(imu, rates, d))
        .collect();
    let (best, &peak) = c
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .expect("at least one lag");
    if peak < options.min_correlation {
        return Err(TimingError::NoMatch {
            got: peak,
            at_ms: lags[best] * 1e3,
            needed: options.min_correlation,
        });
    }
    if best == 0 || best == c.len() - 1 {
        return Err(TimingError::AtEdge {
            at_ms: lags[best] * 1e3,
            max_ms: options.max_delay_ms,
        });
    }
    let (l, m, r) = (c[best - 1], c[best], c[best + 1]);
    let den = l - 2.0 * m + r;
    let frac = if den < 0.0 {
        (0.5 * (l - r) / den).clamp(-0.5, 0.5)
    } else {
        0.0
    };
    Ok((lags[best] + frac * step, peak))
}

/// The spread of the board's position in the base frame predicted by `poses` with the IMU's
/// attitude at capture + `d` seconds and the mount `x`.
pub fn spread(poses: &[&TimedPose], imu: &ImuTrack, x: &Isometry3<f64>, d: f64) -> Spread {
    let points: Vec<Vector3<f64>> = poses
        .iter()
        .filter_map(|p| {
            let q = imu.attitude_at(p.t_s + d)?;
            Some(q * (x * p.board_to_camera).translation.vector)
        })
        .collect();
    let n = points.len().max(1) as f64;
    let mean = points.iter().sum::<Vector3<f64>>() / n;
    let dist: Vec<f64> = points.iter().map(|p| (p - mean).norm() * 1e3).collect();
    Spread {
        delay_ms: d * 1e3,
        views: points.len(),
        rms_mm: crate::hand_eye::rms(&dist),
        p95_mm: percentile(&dist, 0.95),
    }
}

/// The RMS distance (mm) of the board's positions in the base frame from a fit that lets the
/// mount `x` be slightly off: a fixed board at `P` seen through a mount rotated by a small `δ`
/// and shifted by `e` predicts `p_k = P + R_k X [t_k]ₓ δ − R_k e` (linearised, `R_k` the IMU's
/// attitude at capture + `d`, `t_k` the board's position in the camera). A mount error moves
/// the positions with the gimbal's attitude, a delay with its rate: fitting the first keeps it
/// from pulling the second.
fn fitted_spread(poses: &[&TimedPose], imu: &ImuTrack, x: &Isometry3<f64>, d: f64) -> f64 {
    use nalgebra::{Matrix3, SMatrix, SVector};
    let mut rows: Vec<(SMatrix<f64, 3, 9>, Vector3<f64>)> = Vec::new();
    let mut normal = SMatrix::<f64, 9, 9>::zeros();
    let mut rhs = SVector::<f64, 9>::zeros();
    for p in poses {
        let Some(q) = imu.attitude_at(p.t_s + d) else {
            continue;
        };
        let r = q.to_rotation_matrix().into_inner();
        let t = p.board_to_camera.translation.vector;
        let pos = q * (x * p.board_to_camera).translation.vector;
        let mut a = SMatrix::<f64, 3, 9>::zeros();
        a.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&Matrix3::identity());
        let xr = x.rotation.to_rotation_matrix().into_inner();
        a.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(r * xr * t.cross_matrix()));
        a.fixed_view_mut::<3, 3>(0, 6).copy_from(&(-r));
        normal += a.transpose() * a;
        rhs += a.transpose() * pos;
        rows.push((a, pos));
    }
    if rows.is_empty() {
        return f64::INFINITY;
    }
    // A board at one distance barely tells a small rotation from a shift across the line of
    // sight: a little damping keeps the solve determined without moving the fit.
    let ridge = 1e-9 * normal.trace();
    normal += SMatrix::<f64, 9, 9>::identity() * ridge;
    let Some(sol) = normal.cholesky().map(|c| c.solve(&rhs)) else {
        return f64::INFINITY;
    };
    let sq: f64 = rows
        .iter()
        .map(|(a, pos)| (pos - a * sol).norm_squared())
        .sum();
    (sq / rows.len() as f64).sqrt() * 1e3
}

/// The minimum of `f` on `[a, b]` by golden-section search, to within `tol`.
fn golden_min(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64, tol: f64) -> f64 {
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let mut c = b - g * (b - a);
    let mut d = a + g * (b - a);
    let (mut fc, mut fd) = (f(c), f(d));
    while (b - a).abs() > tol {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = f(d);
        }
    }
    (a + b) / 2.0
}

/// A recording that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum TimingInputError {
    /// A file cannot be read.
    #[error("reading {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A line is malformed.
    #[error("{path} line {line}: {why}; expected {expected}")]
    Line {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        why: String,
        /// The line's layout.
        expected: &'static str,
    },
    /// The frames CSV names a view that is not in the folder.
    #[error("{path} names {name}, which is not among the views")]
    MissingView {
        /// The CSV.
        path: PathBuf,
        /// The name.
        name: String,
    },
    /// The board pose failed in a view.
    #[error("view {name}: {source}")]
    Pose {
        /// The view.
        name: String,
        /// Why.
        source: PoseError,
    },
    /// OpenCV failed while searching.
    #[error("opencv: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// The layout of the frames CSV.
pub const FRAMES_LAYOUT: &str = "name,t_s (the view's file and its capture stamp, seconds)";
/// The layout of the IMU CSV.
pub const IMU_LAYOUT: &str =
    "t_s,qw,qx,qy,qz (the sample's stamp, seconds, and the gimbal → base unit quaternion)";

/// The data lines of CSV `text` split into fields (header, blank and `#` lines skipped), each
/// with its 1-based line number.
fn csv_rows(text: &str) -> impl Iterator<Item = (usize, Vec<&str>)> {
    text.lines().enumerate().filter_map(|(i, raw)| {
        let line = raw.trim();
        (i > 0 && !line.is_empty() && !line.starts_with('#'))
            .then(|| (i + 1, line.split(',').map(str::trim).collect()))
    })
}

fn number(s: &str) -> Option<f64> {
    s.parse::<f64>().ok().filter(|x| x.is_finite())
}

fn read(path: &Path) -> Result<String, TimingInputError> {
    std::fs::read_to_string(path).map_err(|source| TimingInputError::Read {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads the frames CSV at `path`: a header, then `name,t_s` per view.
pub fn read_frames(path: &Path) -> Result<Vec<(String, f64)>, TimingInputError> {
    parse_frames(&read(path)?, path)
}

/// Parses frames CSV `text`; `path` only names it in errors.
pub fn parse_frames(text: &str, path: &Path) -> Result<Vec<(String, f64)>, TimingInputError> {
    let err = |line, why| TimingInputError::Line {
        path: path.to_path_buf(),
        line,
        why,
        expected: FRAMES_LAYOUT,
    };
    csv_rows(text)
        .map(|(line, f)| {
            if f.len() != 2 {
                return Err(err(line, format!("{} fields", f.len())));
            }
            let t = number(f[1]).ok_or_else(|| err(line, format!("{:?} is not a time", f[1])))?;
            Ok((f[0].to_string(), t))
        })
        .collect()
}

/// Reads the IMU CSV at `path` into a track whose gaps longer than `max_gap_s` seconds have no
/// attitude.
pub fn read_imu(path: &Path, max_gap_s: f64) -> Result<ImuTrack, TimingInputError> {
    parse_imu(&read(path)?, path, max_gap_s)
}

/// Parses IMU CSV `text` (a header, then `t_s,qw,qx,qy,qz` per sample); `path` only names it
/// in errors.
pub fn parse_imu(text: &str, path: &Path, max_gap_s: f64) -> Result<ImuTrack, TimingInputError> {
    let err = |line, why| TimingInputError::Line {
        path: path.to_path_buf(),
        line,
        why,
        expected: IMU_LAYOUT,
    };
    let samples = csv_rows(text)
        .map(|(line, f)| {
            if f.len() != 5 {
                return Err(err(line, format!("{} fields", f.len())));
            }
            let mut v = [0.0; 5];
            for (k, s) in f.iter().enumerate() {
                v[k] = number(s).ok_or_else(|| err(line, format!("{s:?} is not a number")))?;
            }
            let norm = v[1..].iter().map(|x| x * x).sum::<f64>().sqrt();
            if (norm - 1.0).abs() > 0.01 {
                return Err(err(
                    line,
                    format!("the quaternion's norm is {norm:.4}, not 1"),
                ));
            }
            Ok(ImuSample {
                t_s: v[0],
                gimbal_to_base: UnitQuaternion::from_quaternion(Quaternion::new(
                    v[1], v[2], v[3], v[4],
                )),
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(ImuTrack::new(samples, max_gap_s))
}

/// The board in `image` ([`board::find`]), searched first in a crop around `near` (its
/// points in the previous view of the sweep: the board moves little from one view to the
/// next), then in the whole image. The search's cost grows with the pixels searched.
fn find_near(
    image: &GrayImage,
    pattern: &Pattern,
    near: Option<&[[f32; 2]]>,
) -> opencv::Result<Option<Vec<[f32; 2]>>> {
    if let Some(crop) = near.and_then(|n| crop_around(image, n)) {
        if let Some(mut points) = board::find(&crop.image, pattern)? {
            for p in &mut points {
                p[0] += crop.x0 as f32;
                p[1] += crop.y0 as f32;
            }
            return Ok(Some(points));
        }
    }
    board::find(image, pattern)
}

/// A part of an image and where its top-left pixel was.
struct Crop {
    image: GrayImage,
    x0: u32,
    y0: u32,
}

/// The part of `image` around `points` (their bounding box grown by 35 % of its larger side and
/// 48 px, which holds the board's outer squares and a view's motion); `None` when that is most
/// of the image anyway.
fn crop_around(image: &GrayImage, points: &[[f32; 2]]) -> Option<Crop> {
    let (mut lo, mut hi) = ([f32::MAX; 2], [f32::MIN; 2]);
    for p in points {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let grow = 0.35 * (hi[0] - lo[0]).max(hi[1] - lo[1]) + 48.0;
    let (w, h) = (image.width as f32, image.height as f32);
    let x0 = (lo[0] - grow).clamp(0.0, w) as u32;
    let y0 = (lo[1] - grow).clamp(0.0, h) as u32;
    let x1 = (hi[0] + grow).clamp(0.0, w) as u32;
    let y1 = (hi[1] + grow).clamp(0.0, h) as u32;
    let (cw, ch) = (x1.saturating_sub(x0), y1.saturating_sub(y0));
    if u64::from(cw) * u64::from(ch) * 10 > u64::from(image.width) * u64::from(image.height) * 7
        || cw < 16
        || ch < 16
    {
        return None;
    }
    let mut data = Vec::with_capacity((cw * ch) as usize);
    for y in y0..y1 {
        let row = (y * image.width) as usize;
        data.extend_from_slice(&image.data[row + x0 as usize..row + x1 as usize]);
    }
    Some(Crop {
        image: GrayImage {
            width: cw,
            height: ch,
            data,
        },
        x0,
        y0,
    })
}

/// The board's pose in each view `frames` names (found and solved through `cam`; the views in
/// the order given, each searched first near the board of the one before), with its stamp;
/// and the names of the views without the board. `csv` only names the frames file in
/// errors.
pub fn poses_of(
    views: &[View],
    frames: &[(String, f64)],
    pattern: &Pattern,
    cam: &Intrinsics,
    csv: &Path,
) -> Result<(Vec<TimedPose>, Vec<String>), TimingInputError> {
    let mut poses = Vec::new();
    let mut not_found = Vec::new();
    let mut last: Option<Vec<[f32; 2]>> = None;
    for (name, t_s) in frames {
        let view = views.iter().find(|v| &v.name == name).ok_or_else(|| {
            TimingInputError::MissingView {
                path: csv.to_path_buf(),
                name: name.clone(),
            }
        })?;
        let Some(points) = find_near(&view.image, pattern, last.as_deref())? else {
            tracing::info!("view {name}: no board");
            not_found.push(name.clone());
            last = None;
            continue;
        };
        last = Some(points.clone());
        let (board_to_camera, _) =
            pose::board_pose(&points, pattern, cam).map_err(|source| TimingInputError::Pose {
                name: name.clone(),
                source,
            })?;
        poses.push(TimedPose {
            name: name.clone(),
            t_s: *t_s,
            board_to_camera,
        });
    }
    Ok((poses, not_found))
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::config::ExtrinsicsConfig;
    use hawkeye_shared::frames::{attitude_from_yaw_pitch, camera_to_gimbal};
    use hawkeye_shared::rng::SplitMix64;
    use nalgebra::Translation3;

    /// A synthetic sweep: the gimbal's yaw and pitch as sines (amplitudes in degrees, the
    /// frequencies 0.9 and 1.3 Hz), the IMU at 1 kHz with 0.02° of noise, views at 100 fps for
    /// 3 s exposed `true_delay_ms` after their stamps, PnP noise 0.03° in orientation and
    /// 0.05 / 0.5 mm across / along the line of sight.
    fn sweep(
        true_delay_ms: f64,
        yaw_deg: f64,
        pitch_deg: f64,
        seed: u64,
    ) -> (Vec<TimedPose>, ImuTrack, Isometry3<f64>) {
        let mut rng = SplitMix64(seed);
        let attitude = |t: f64| {
            let w = std::f64::consts::TAU;
            attitude_from_yaw_pitch(
                (yaw_deg * (w * 0.9 * t).sin()).to_radians(),
                (pitch_deg * (w * 1.3 * t + 0.7).sin()).to_radians(),
            )
        };
        let x = camera_to_gimbal(&ExtrinsicsConfig {
            rotation_rpy_deg: [0.3, 0.8, -0.5],
            translation_m: [0.087, -0.006, 0.054],
        });
        // Board x = base −y, y = base −z, z = base +x: facing the robot 1.6 m ahead.
        let facing = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
            0.0, 0.0, 1.0, //
            -1.0, 0.0, 0.0, //
            0.0, -1.0, 0.0,
        ));
        let board_to_base = Isometry3::from_parts(
            Translation3::new(1.6, 0.2, 0.17),
            UnitQuaternion::from_rotation_matrix(&facing),
        );
        let noise = 0.02f64.to_radians();
        let samples: Vec<ImuSample> = (0..3600)
            .map(|j| {
                let t = -0.3 + j as f64 * 1e-3;
                let n = Vector3::new(rng.gaussian(), rng.gaussian(), rng.gaussian()) * noise;
                ImuSample {
                    t_s: t,
                    gimbal_to_base: attitude(t) * UnitQuaternion::from_scaled_axis(n),
                }
            })
            .collect();
        let poses = (0..300)
            .map(|k| {
                let t = k as f64 * 0.01;
                let g2b = Isometry3::from_parts(
                    Translation3::identity(),
                    attitude(t + true_delay_ms * 1e-3),
                );
                let b2c = (g2b * x).inverse() * board_to_base;
                let rn = Vector3::new(rng.gaussian(), rng.gaussian(), rng.gaussian())
                    * 0.03f64.to_radians();
                let tn = Vector3::new(
                    rng.gaussian() * 5e-5,
                    rng.gaussian() * 5e-5,
                    rng.gaussian() * 5e-4,
                );
                TimedPose {
                    name: format!("v{k:03}.png"),
                    t_s: t,
                    board_to_camera: Isometry3::from_parts(
                        Translation3::from(b2c.translation.vector + tn),
                        UnitQuaternion::from_scaled_axis(rn) * b2c.rotation,
                    ),
                }
            })
            .collect();
        (poses, ImuTrack::new(samples, 0.02), x)
    }

    #[test]
    fn a_known_offset_is_recovered_by_the_correlation_and_refined_by_the_spread() {
        for (delay, seed) in [(4.3, 1), (-2.7, 2), (11.0, 3)] {
            let (poses, imu, x) = sweep(delay, 10.0, 6.0, seed);
            // The believed mount is 0.5° off in yaw: the rates are rotated by it, and the
            // spread gets a part that follows the attitude, not the rate.
            let wrong = x * UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5f64.to_radians());
            let t = estimate(&poses, &imu, &wrong, 0.0, &TimingOptions::default()).unwrap();
            eprintln!("{delay} ms: {t:?}");
            assert!(
                (t.xcorr_delay_ms - delay).abs() < 0.6,
                "xcorr {} for {delay}",
                t.xcorr_delay_ms
            );
            assert!(
                (t.delay_ms - delay).abs() < 0.05,
                "refined {} for {delay}",
                t.delay_ms
            );
            assert!(t.correlation > 0.95, "{}", t.correlation);
            assert!(t.after.p95_mm < t.before.p95_mm, "{t:?}");
            assert_eq!(t.views, poses.len());
        }
    }

    #[test]
    fn a_sweep_in_yaw_only_is_refused_naming_pitch() {
        let (poses, imu, x) = sweep(4.0, 10.0, 0.0, 4);
        let e = estimate(&poses, &imu, &x, 0.0, &TimingOptions::default()).unwrap_err();
        assert!(
            matches!(
                e,
                TimingError::OneAxis {
                    missing: "pitch",
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("moves in yaw only"), "{e}");
        let (poses, imu, x) = sweep(4.0, 0.0, 6.0, 4);
        let e = estimate(&poses, &imu, &x, 0.0, &TimingOptions::default()).unwrap_err();
        assert!(
            matches!(e, TimingError::OneAxis { missing: "yaw", .. }),
            "{e}"
        );
    }

    #[test]
    fn a_slow_sweep_is_refused_as_too_slow() {
        let (poses, imu, x) = sweep(4.0, 1.0, 0.7, 5);
        let e = estimate(&poses, &imu, &x, 0.0, &TimingOptions::default()).unwrap_err();
        assert!(matches!(e, TimingError::TooSlow { .. }), "{e}");
        assert!(e.to_string().contains("too slow"), "{e}");
    }

    #[test]
    fn too_few_views_are_refused_and_a_delay_beyond_the_search_is_at_its_edge() {
        let (poses, imu, x) = sweep(4.0, 10.0, 6.0, 6);
        let e = estimate(&poses[..20], &imu, &x, 0.0, &TimingOptions::default()).unwrap_err();
        assert_eq!(
            e,
            TimingError::TooFewViews {
                got: 20,
                needed: 30
            }
        );
        let narrow = TimingOptions {
            max_delay_ms: 2.0,
            ..TimingOptions::default()
        };
        let e = estimate(&poses, &imu, &x, 0.0, &narrow).unwrap_err();
        assert!(matches!(e, TimingError::AtEdge { .. }), "{e}");
    }

    #[test]
    fn a_board_that_moved_does_not_match_the_imu() {
        let (mut poses, imu, x) = sweep(4.0, 10.0, 6.0, 7);
        // The board turned on its own, faster than the gimbal.
        for (k, p) in poses.iter_mut().enumerate() {
            let spin = UnitQuaternion::from_euler_angles(0.0, 0.0, (k as f64 * 0.05).sin() * 0.6);
            p.board_to_camera.rotation = spin * p.board_to_camera.rotation;
        }
        let e = estimate(&poses, &imu, &x, 0.0, &TimingOptions::default()).unwrap_err();
        assert!(matches!(e, TimingError::NoMatch { .. }), "{e}");
    }

    #[test]
    fn a_board_searched_near_the_previous_view_is_found_at_the_same_points() {
        let pattern = Pattern {
            kind: crate::board::BoardKind::Chessboard,
            cols: 9,
            rows: 6,
            square_m: 0.025,
        };
        let r = crate::synth::rotation(0.2, -0.15, 0.05);
        let img = crate::synth::render(
            &crate::synth::SynthCamera::TEST,
            &pattern,
            &r,
            [-0.05, -0.04, 0.9],
            3,
        );
        let full = board::find(&img, &pattern).unwrap().expect("board");
        // The previous view's board 25 px to the left and up.
        let before: Vec<[f32; 2]> = full.iter().map(|p| [p[0] - 25.0, p[1] - 25.0]).collect();
        let crop = crop_around(&img, &before).expect("a crop smaller than the image");
        assert!(crop.image.width < img.width && crop.image.height < img.height);
        let near = find_near(&img, &pattern, Some(&before))
            .unwrap()
            .expect("board");
        for (a, b) in full.iter().zip(&near) {
            assert!(
                (a[0] - b[0]).abs() < 0.01 && (a[1] - b[1]).abs() < 0.01,
                "{a:?} {b:?}"
            );
        }
        // Nothing near the previous place: the whole image is searched.
        let far = vec![[10.0, 10.0], [30.0, 30.0]];
        assert!(find_near(&img, &pattern, Some(&far)).unwrap().is_some());
    }

    #[test]
    fn frames_and_imu_csvs_are_read_and_bad_lines_are_named() {
        let f = parse_frames(
            "name,t_s\n# c\na.png,0.01\nb.png, 0.02\n",
            Path::new("f.csv"),
        )
        .unwrap();
        assert_eq!(f, vec![("a.png".into(), 0.01), ("b.png".into(), 0.02)]);
        let e = parse_frames("h\na.png\n", Path::new("f.csv")).unwrap_err();
        assert!(e.to_string().contains("f.csv line 2: 1 fields"), "{e}");
        let imu = parse_imu(
            "t_s,qw,qx,qy,qz\n0.002,1,0,0,0\n0.001,0.7071068,0,0,0.7071068\n",
            Path::new("i.csv"),
            0.02,
        )
        .unwrap();
        assert_eq!(imu.samples()[0].t_s, 0.001);
        let mid = imu.attitude_at(0.0015).unwrap();
        assert!((mid.angle() - std::f64::consts::FRAC_PI_4).abs() < 1e-6);
        assert!(imu.attitude_at(0.003).is_none());
        let e = parse_imu("h\n0,2,0,0,0\n", Path::new("i.csv"), 0.02).unwrap_err();
        assert!(e.to_string().contains("norm is 2"), "{e}");
        let e = parse_imu("h\n0,x,0,0,0\n", Path::new("i.csv"), 0.02).unwrap_err();
        assert!(e.to_string().contains("\"x\" is not a number"), "{e}");
    }
}
