//! Gimbal attitude at the instant each camera frame was exposed.
//!
//! The MCU streams `GimbalState` packets (~1 kHz) stamped with its own microsecond counter; the
//! host stamps each packet on receipt with CLOCK_MONOTONIC nanoseconds. This module turns that
//! stream into "what was the gimbal attitude (gimbal → base, see [`hawkeye_shared::frames`]) at
//! host instant *t*", in three layers:
//!
//! 1. [`McuClock`] unwraps the wrapping `u32` MCU counter, detects MCU resets, and maps MCU time
//!    to host time from the lower envelope of `host_receipt − mcu_time`.
//! 2. [`ImuHistory`] is a bounded ring of validated attitude samples with slerp interpolation and
//!    short, rate-based extrapolation.
//! 3. [`AttitudeEstimator`] owns both and answers queries for camera capture stamps.
//!
//! # Clock model and assumptions
//!
//! A sample taken at MCU time `m` happened at host time `h(m) = m + offset(m)`, where the offset
//! changes slowly and linearly: `offset(m) = offset₀ + drift · m` with `drift` a few tens of ppm
//! (crystal tolerance). The host receipt stamp is `h(m) + delay` with `delay ≥ 0` (serial/USB
//! latency and scheduling jitter; usually ≤ 3 ms, occasionally 10+ ms). Hence every observed
//! `d = receipt − m` lies on or above the line `offset(m) + delay_floor`; the least-delayed
//! packets trace that line, so the clock tracks the *lower envelope* of `d`:
//!
//! - drift is the slope between the lowest de-trended points of the first and the last third of
//!   a long window ([`McuClockConfig::drift_window_ns`]) of per-bucket minima, iterated so the
//!   de-trending uses the slope being estimated; the two points are at least a third of the
//!   window apart, and delay spikes only raise points, so they never move a minimum;
//! - the offset is anchored at the lowest de-trended point of a shorter, recent window
//!   ([`McuClockConfig::offset_window_ns`]), so it follows slow changes the linear model misses.
//!
//! A constant minimum transport latency (`delay_floor`) is indistinguishable from offset without a
//! round trip, so the estimate is late by that floor; it is constant and gets absorbed by the
//! calibrated camera-to-IMU delay passed to [`AttitudeEstimator::attitude_at_capture`].
//!
//! # Time bases
//!
//! - *host ns*: CLOCK_MONOTONIC nanoseconds (`u64`), the time base of every hawkeye stamp.
//! - *MCU µs*: the MCU counter unwrapped into a monotone `u64` by [`McuClock`].
//! - *MCU ns*: MCU µs × 1000. [`AttitudeEstimator`] keys its [`ImuHistory`] by MCU ns (exact, and
//!   strictly ordered as sent) and converts each *query* from host time with the current clock
//!   estimate, so every refinement of the clock mapping applies retroactively to the whole
//!   history and a refinement can never reorder samples. [`ImuHistory`] itself only requires a
//!   monotone nanosecond time base and can be keyed by host time directly.
#![forbid(unsafe_code)]

use std::collections::VecDeque;

use hawkeye_shared::frames::quat_from_wire;
use hawkeye_shared::wire::GimbalReading;
use nalgebra::{UnitQuaternion, Vector3};
use tracing::{debug, info, warn};

/// Period of the raw MCU counter, µs.
const WRAP_US: u64 = 1 << 32;
/// Half the period: forward/backward steps are told apart modulo 2^32 at this distance, µs.
const HALF_WRAP_US: u64 = 1 << 31;

// ---------------------------------------------------------------------------------------------
// McuClock
// ---------------------------------------------------------------------------------------------

/// Tuning of [`McuClock`]. The defaults suit a ~1 kHz stream over USB/serial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct McuClockConfig {
    /// A backwards step of the raw counter larger than this (µs) that is not a wrap is an MCU
    /// reset; smaller backwards steps are treated as duplicated/reordered packets. (An MCU that
    /// resets less than this long after booting is caught later, as a [`ClockEvent::Resync`],
    /// once its counter passes the old value.) Default 1 s.
    pub reset_backstep_us: u64,
    /// A forward step of the MCU counter (µs) that exceeds the host time elapsed since the
    /// previous packet by more than this is impossible for a running clock (it could only happen
    /// if the previous packet was delayed that long), so it is an MCU reset whose new counter
    /// happens to lie "ahead" modulo 2^32. Default 1 s.
    pub max_forward_excess_us: u64,
    /// Width of the MCU-time buckets whose minimum `receipt − mcu` feeds the envelope, ns.
    /// Default 20 ms.
    pub bucket_ns: u64,
    /// The offset is anchored at the lowest de-trended bucket minimum of the last this many MCU
    /// ns. Default 5 s.
    pub offset_window_ns: u64,
    /// Bucket minima are kept for this many MCU ns for the drift (slope) fit. Default 60 s.
    pub drift_window_ns: u64,
    /// The drift is (re-)estimated only once the kept bucket minima span at least this many MCU
    /// ns; before that the previous estimate (zero at start) is used. After a reset the previous
    /// estimate (same crystal) is kept until the new minima span as long as the ones it came from
    /// (at most half the drift window). Default 1 s.
    pub min_drift_span_ns: u64,
    /// Drift estimates are clamped to ± this many ppm. Default 500 ppm.
    pub max_drift_ppm: f64,
    /// A packet whose `receipt − mcu` is more than this below the current envelope (a negative
    /// delay — the model is broken) immediately rebuilds the envelope; one more than this above
    /// the envelope counts towards [`Self::step_persistence_ns`]. ns. Default 100 ms.
    pub step_tolerance_ns: u64,
    /// When every packet for this much host time sits more than
    /// [`Self::step_tolerance_ns`] above the envelope, the MCU/host relation has stepped (for
    /// example a reset the counter could not reveal) and the envelope is rebuilt. ns.
    /// Default 1 s.
    pub step_persistence_ns: u64,
}

impl Default for McuClockConfig {
    fn default() -> Self {
        Self {
            reset_backstep_us: 1_000_000,
            max_forward_excess_us: 1_000_000,
            bucket_ns: 20_000_000,
            offset_window_ns: 5_000_000_000,
            drift_window_ns: 60_000_000_000,
            min_drift_span_ns: 1_000_000_000,
            max_drift_ppm: 500.0,
            step_tolerance_ns: 100_000_000,
            step_persistence_ns: 1_000_000_000,
        }
    }
}

/// What [`McuClock::observe`] concluded about a packet's MCU time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClockEvent {
    /// The first packet the clock has seen.
    First,
    /// The counter advanced normally (including across a u32 wrap).
    Continuous,
    /// The counter stepped back by less than [`McuClockConfig::reset_backstep_us`]: a duplicated
    /// or reordered packet. Its unwrapped time lies before the newest one; the envelope ignores it.
    Reordered,
    /// The MCU reset: the counter restarted. The envelope was rebuilt (the drift estimate, a
    /// property of the crystal, is kept) and the unwrapped time continues from the previous
    /// newest value by the host time elapsed, so it stays monotone; samples from before the
    /// reset can no longer be placed on the host timeline.
    Reset,
    /// No packet for more than half the counter period (~36 min): the counter cannot be unwrapped
    /// unambiguously, so the clock was re-initialised like a reset (not counted as one).
    Gap,
    /// The counter advanced normally but the packet's `receipt − mcu` stepped out of the
    /// envelope (see [`McuClockConfig::step_tolerance_ns`]); the envelope was rebuilt. MCU times
    /// on either side of the step may not be comparable.
    Resync,
}

/// Result of [`McuClock::observe`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClockObservation {
    /// The packet's MCU time unwrapped into a monotone counter, µs.
    pub mcu_us: u64,
    /// What happened to the clock.
    pub event: ClockEvent,
}

/// One envelope point: MCU time `m` (ns) and `d = host_receipt − m` (ns).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct EnvPoint {
    m: u64,
    d: i64,
}

/// Bucket minima the drift window holds, capped at 2^16 (1 MB) for an odd configuration.
/// The clock's buffers are sized for them and written once at construction, so that filling
/// the window (the sensor's first minute) neither reallocates nor faults in fresh pages while
/// the sensor runs: its resident set is flat from the start.
fn window_points(cfg: &McuClockConfig) -> usize {
    (cfg.drift_window_ns / cfg.bucket_ns.max(1) + 2).min(1 << 16) as usize
}

/// The current mapping `host(m) = m + d_a + slope · (m − m_a)`, all in ns.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Line {
    m_a: u64,
    d_a: i64,
    slope: f64,
}

impl Line {
    /// `host − mcu` (ns) on the envelope at MCU time `m` (ns).
    fn d_at(&self, m: u64) -> i128 {
        let dm = i128::from(m) - i128::from(self.m_a);
        i128::from(self.d_a) + (self.slope * dm as f64).round() as i128
    }
}

/// Maps the MCU's wrapping microsecond counter to host CLOCK_MONOTONIC nanoseconds.
///
/// Feed every packet to [`observe`](Self::observe) in receipt order; convert with
/// [`to_host_ns`](Self::to_host_ns) / [`host_to_mcu_ns`](Self::host_to_mcu_ns). See the module
/// docs for the model: true host time = MCU time + a slowly (linearly) changing offset, receipt
/// delays ≥ 0.
#[derive(Debug, Clone)]
pub struct McuClock {
    cfg: McuClockConfig,
    started: bool,
    last_raw: u32,
    newest_us: u64,
    last_host_ns: u64,
    resets: u64,
    resyncs: u64,
    /// Closed bucket minima, oldest first, within the drift window.
    points: VecDeque<EnvPoint>,
    /// The bucket being filled: index and its minimum so far.
    current: Option<(u64, EnvPoint)>,
    line: Option<Line>,
    /// Drift as a dimensionless slope d(host)/d(mcu) − 1; kept across resets.
    drift: Option<f64>,
    /// MCU-time span (ns) of the minima the drift estimate came from.
    drift_span_ns: u64,
    /// Host time since which every packet sat more than the step tolerance above the envelope.
    above_since_ns: Option<u64>,
    scratch: Vec<EnvPoint>,
}

impl Default for McuClock {
    fn default() -> Self {
        Self::new(McuClockConfig::default())
    }
}

impl McuClock {
    /// A clock that has seen no packet yet.
    pub fn new(cfg: McuClockConfig) -> Self {
        let cfg = McuClockConfig {
            bucket_ns: cfg.bucket_ns.max(1),
            ..cfg
        };
        let n = window_points(&cfg);
        let zero = EnvPoint { m: 0, d: 0 };
        let mut points = VecDeque::with_capacity(n);
        points.resize(n, zero);
        let mut scratch = Vec::with_capacity(n + 1);
        scratch.resize(n + 1, zero);
        // The writes must happen: kept from dead-store elimination.
        std::hint::black_box((&points, &scratch));
        points.clear();
        scratch.clear();
        Self {
            started: false,
            last_raw: 0,
            newest_us: 0,
            last_host_ns: 0,
            resets: 0,
            resyncs: 0,
            points,
            current: None,
            line: None,
            drift: None,
            drift_span_ns: 0,
            above_since_ns: None,
            scratch,
            cfg,
        }
    }

    /// The configuration in use.
    pub fn config(&self) -> &McuClockConfig {
        &self.cfg
    }

    /// Feeds one packet: its raw MCU time (µs, wrapping at 2^32) and its host receipt stamp
    /// (CLOCK_MONOTONIC ns). Packets must be fed in receipt order. Returns the unwrapped MCU time
    /// and what happened (wrap, reset, ...).
    pub fn observe(&mut self, mcu_time_us: u32, host_receipt_ns: u64) -> ClockObservation {
        let (mcu_us, event) = self.advance(mcu_time_us, host_receipt_ns);
        let event = match event {
            ClockEvent::Reordered => event,
            ClockEvent::Reset | ClockEvent::Gap => {
                self.clear_envelope();
                self.add_to_envelope(mcu_us, host_receipt_ns);
                event
            }
            ClockEvent::First | ClockEvent::Continuous | ClockEvent::Resync => {
                if self.add_to_envelope(mcu_us, host_receipt_ns) {
                    ClockEvent::Resync
                } else {
                    event
                }
            }
        };
        ClockObservation { mcu_us, event }
    }

    /// Unwraps a raw MCU stamp (µs) relative to the newest observed one, choosing the nearest
    /// interpretation within ±2^31 µs (±35.8 min); for stamps of other MCU messages. Does not
    /// change the clock. `None` before the first packet or if the result would be negative.
    pub fn unwrap(&self, raw_mcu_time_us: u32) -> Option<u64> {
        if !self.started {
            return None;
        }
        let delta = i64::from(raw_mcu_time_us.wrapping_sub(self.last_raw) as i32);
        let v = i128::from(self.newest_us) + i128::from(delta);
        u64::try_from(v).ok()
    }

    /// Host CLOCK_MONOTONIC time (ns) at which the MCU clock read `mcu_time_us_unwrapped` (µs, as
    /// returned by [`observe`](Self::observe) / [`unwrap`](Self::unwrap)). `None` before the first
    /// packet or if the result would be negative.
    pub fn to_host_ns(&self, mcu_time_us_unwrapped: u64) -> Option<u64> {
        self.mcu_ns_to_host_ns(mcu_time_us_unwrapped.saturating_mul(1000))
    }

    /// Host CLOCK_MONOTONIC time (ns) of an unwrapped MCU time given in ns (µs × 1000). `None`
    /// before the first packet or if the result would be negative.
    pub fn mcu_ns_to_host_ns(&self, mcu_ns: u64) -> Option<u64> {
        let line = self.line?;
        let host = i128::from(mcu_ns) + line.d_at(mcu_ns);
        u64::try_from(host).ok()
    }

    /// Unwrapped MCU time (ns, µs × 1000) at which the host clock read `host_ns`
    /// (CLOCK_MONOTONIC ns): the inverse of [`mcu_ns_to_host_ns`](Self::mcu_ns_to_host_ns).
    /// `None` before the first packet or if the result would be negative.
    pub fn host_to_mcu_ns(&self, host_ns: u64) -> Option<u64> {
        let line = self.line?;
        let host_a = i128::from(line.m_a) + i128::from(line.d_a);
        let dh = i128::from(host_ns) - host_a;
        let dm = (dh as f64 / (1.0 + line.slope)).round() as i128;
        u64::try_from(i128::from(line.m_a) + dm).ok()
    }

    /// Number of MCU resets detected so far.
    pub fn resets(&self) -> u64 {
        self.resets
    }

    /// Number of envelope rebuilds caused by a step of `receipt − mcu` (see
    /// [`ClockEvent::Resync`]); resets and gaps are not counted here.
    pub fn resyncs(&self) -> u64 {
        self.resyncs
    }

    /// Newest unwrapped MCU time observed, µs; `None` before the first packet.
    pub fn newest_mcu_us(&self) -> Option<u64> {
        self.started.then_some(self.newest_us)
    }

    /// Estimated offset `host − mcu` (ns) at the newest observed MCU time: add it to an MCU time in
    /// ns to get CLOCK_MONOTONIC ns. Includes the (constant) minimum transport latency. `None`
    /// before the first packet.
    pub fn offset_ns(&self) -> Option<i64> {
        let line = self.line?;
        i64::try_from(line.d_at(self.newest_us.saturating_mul(1000))).ok()
    }

    /// Estimated drift in ppm: `(d host / d mcu − 1) · 10⁶`, positive when the host clock runs
    /// faster than the MCU clock (the offset grows). `None` until the envelope has spanned
    /// [`McuClockConfig::min_drift_span_ns`]; kept across MCU resets.
    pub fn drift_ppm(&self) -> Option<f64> {
        self.drift.map(|s| s * 1e6)
    }

    /// Unwrap state machine: returns the unwrapped time (µs) and the event (never `Resync`).
    fn advance(&mut self, raw: u32, host_ns: u64) -> (u64, ClockEvent) {
        if !self.started {
            self.started = true;
            self.last_raw = raw;
            self.newest_us = u64::from(raw);
            self.last_host_ns = host_ns;
            return (self.newest_us, ClockEvent::First);
        }
        let host_elapsed_us = host_ns.saturating_sub(self.last_host_ns) / 1000;
        let fwd = u64::from(raw.wrapping_sub(self.last_raw));
        let event = if host_elapsed_us >= HALF_WRAP_US {
            info!(
                silence_s = host_elapsed_us as f64 * 1e-6,
                "MCU clock: link silent for longer than half the counter period; re-initialising"
            );
            self.newest_us = self.newest_us.saturating_add(host_elapsed_us.max(1));
            ClockEvent::Gap
        } else if fwd < HALF_WRAP_US {
            if fwd > host_elapsed_us.saturating_add(self.cfg.max_forward_excess_us) {
                self.newest_us = self.newest_us.saturating_add(host_elapsed_us.max(1));
                ClockEvent::Reset
            } else {
                self.newest_us = self.newest_us.saturating_add(fwd);
                ClockEvent::Continuous
            }
        } else {
            let back = WRAP_US - fwd;
            if back > self.cfg.reset_backstep_us {
                self.newest_us = self.newest_us.saturating_add(host_elapsed_us.max(1));
                ClockEvent::Reset
            } else {
                debug!(back_us = back, "MCU clock: reordered or duplicated packet");
                return (self.newest_us.saturating_sub(back), ClockEvent::Reordered);
            }
        };
        if event == ClockEvent::Reset {
            self.resets += 1;
            warn!(
                previous_raw_us = self.last_raw,
                raw_us = raw,
                resets = self.resets,
                "MCU clock: MCU reset detected; rebuilding the clock estimate"
            );
        }
        self.last_raw = raw;
        self.last_host_ns = self.last_host_ns.max(host_ns);
        (self.newest_us, event)
    }

    fn clear_envelope(&mut self) {
        self.points.clear();
        self.current = None;
        self.line = None;
        self.above_since_ns = None;
    }

    /// Adds one packet to the envelope; returns `true` when the envelope had to be rebuilt.
    fn add_to_envelope(&mut self, mcu_us: u64, host_ns: u64) -> bool {
        let m = mcu_us.saturating_mul(1000);
        let Ok(d) = i64::try_from(i128::from(host_ns) - i128::from(m)) else {
            return false;
        };
        let p = EnvPoint { m, d };
        let mut rebuilt = false;
        let mut below = false;
        if let Some(line) = self.line {
            let excess = i128::from(d) - line.d_at(m);
            let tol = i128::from(self.cfg.step_tolerance_ns);
            if excess < -tol {
                rebuilt = true;
            } else if excess > tol {
                // Far above the envelope: a huge delay or a step. Keep such points out of the
                // envelope (they would only bend the drift fit) unless the step persists.
                let since = *self.above_since_ns.get_or_insert(host_ns);
                if host_ns.saturating_sub(since) < self.cfg.step_persistence_ns {
                    return false;
                }
                rebuilt = true;
            } else {
                self.above_since_ns = None;
                below = excess < 0;
            }
        }
        if rebuilt {
            self.resyncs += 1;
            info!(
                resyncs = self.resyncs,
                "MCU clock: receipt − mcu stepped out of the envelope; rebuilding it"
            );
            self.clear_envelope();
        }

        let bucket = m / self.cfg.bucket_ns;
        let mut refit = false;
        match self.current {
            None => {
                self.current = Some((bucket, p));
                refit = true;
            }
            Some((b, ref mut cur)) if b == bucket => {
                if p.d < cur.d {
                    *cur = p;
                }
            }
            Some((b, cur)) if bucket > b => {
                self.points.push_back(cur);
                self.current = Some((bucket, p));
                let horizon = m.saturating_sub(self.cfg.drift_window_ns);
                while self.points.front().is_some_and(|q| q.m < horizon) {
                    self.points.pop_front();
                }
                refit = true;
            }
            // An older bucket (cannot happen for non-reordered packets): ignore.
            Some(_) => {}
        }
        if refit || self.line.is_none() {
            self.refit_drift();
            self.reanchor();
        } else if below {
            // A new lowest point: only the anchor can have moved.
            self.reanchor();
        }
        rebuilt
    }

    /// Re-estimates the drift over the drift window (at bucket closes).
    fn refit_drift(&mut self) {
        let mut pts = std::mem::take(&mut self.scratch);
        pts.clear();
        pts.extend(self.points.iter().copied());
        pts.extend(self.current.map(|(_, p)| p));
        if let (Some(first), Some(last)) = (pts.first().copied(), pts.last().copied()) {
            let span = last.m - first.m;
            let needed = self
                .drift_span_ns
                .min(self.cfg.drift_window_ns / 2)
                .max(self.cfg.min_drift_span_ns);
            if span >= needed {
                if let Some(s) = envelope_slope(&pts, self.drift.unwrap_or(0.0)) {
                    let max = self.cfg.max_drift_ppm.abs() * 1e-6;
                    self.drift = Some(s.clamp(-max, max));
                    self.drift_span_ns = span;
                }
            }
        }
        self.scratch = pts;
    }

    /// Re-anchors the line at the lowest de-trended point of the offset window.
    fn reanchor(&mut self) {
        let Some((_, last)) = self.current else {
            self.line = None;
            return;
        };
        let slope = self.drift.unwrap_or(0.0);
        let window_start = last.m.saturating_sub(self.cfg.offset_window_ns);
        // De-trended relative to the newest point's m.
        let detrended = |q: &EnvPoint| {
            let dm = i128::from(q.m) - i128::from(last.m);
            i128::from(q.d) - (slope * dm as f64).round() as i128
        };
        let anchor = self
            .points
            .iter()
            .rev()
            .take_while(|q| q.m >= window_start)
            .chain(std::iter::once(&last))
            .min_by_key(|q| detrended(q))
            .copied()
            .unwrap_or(last);
        self.line = Some(Line {
            m_a: anchor.m,
            d_a: anchor.d,
            slope,
        });
    }
}

/// Slope (dimensionless) of the lower envelope of `pts` (sorted by `m`): the line through the
/// lowest de-trended points of the first and the last third, de-trended with the previous
/// iteration's slope (starting from `slope`). `None` when the points do not span two thirds.
fn envelope_slope(pts: &[EnvPoint], mut slope: f64) -> Option<f64> {
    let (first, last) = (*pts.first()?, *pts.last()?);
    let third = (last.m - first.m) / 3;
    if third == 0 {
        return None;
    }
    let (lo_end, hi_start) = (first.m + third, last.m - third);
    for _ in 0..3 {
        let detrended = |q: &&EnvPoint| {
            (i128::from(q.d) - i128::from(first.d)) as f64 - slope * (q.m - first.m) as f64
        };
        let by = |a: &&EnvPoint, b: &&EnvPoint| detrended(a).total_cmp(&detrended(b));
        let lo = pts.iter().take_while(|q| q.m <= lo_end).min_by(by)?;
        let hi = pts
            .iter()
            .rev()
            .take_while(|q| q.m >= hi_start)
            .min_by(by)?;
        if hi.m <= lo.m {
            return None;
        }
        slope = (i128::from(hi.d) - i128::from(lo.d)) as f64 / (hi.m - lo.m) as f64;
    }
    Some(slope)
}

// ---------------------------------------------------------------------------------------------
// ImuHistory
// ---------------------------------------------------------------------------------------------

/// Why a gimbal sample was not accepted. The caller counts these.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ImuReject {
    /// A quaternion component or a rate is NaN or infinite.
    #[error("non-finite attitude or rate")]
    NonFinite,
    /// The attitude quaternion's norm is off unity by more than 1 %.
    #[error("attitude quaternion norm {norm} is off unity by more than 1 %")]
    NotUnit {
        /// The quaternion's norm.
        norm: f64,
    },
    /// The sample's time is not strictly after the newest sample's (duplicate, reordered, or a
    /// clock that went backwards).
    #[error("sample at {time_ns} ns is not after the newest sample at {newest_ns} ns")]
    OutOfOrder {
        /// The rejected sample's time, ns (history time base).
        time_ns: u64,
        /// The newest accepted sample's time, ns (history time base).
        newest_ns: u64,
    },
}

/// Gimbal angular rates as the MCU reports them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GimbalRates {
    /// Yaw rate about base +z (counter-clockwise seen from above), rad/s.
    pub yaw_rad_s: f64,
    /// Pitch rate, positive when the barrel rises (a rotation about gimbal −y), rad/s.
    pub pitch_rad_s: f64,
}

/// One accepted gimbal sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Sample time, ns, in the history's time base (MCU ns in [`AttitudeEstimator`], or host
    /// CLOCK_MONOTONIC ns when the history is used on its own).
    pub time_ns: u64,
    /// Attitude: rotates gimbal-frame vectors into the base frame.
    pub attitude: UnitQuaternion<f64>,
    /// Angular rates at the sample time.
    pub rates: GimbalRates,
}

/// Tuning of [`ImuHistory`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImuHistoryConfig {
    /// Number of samples kept (fixed at construction; at least 2). Default 2000 (2 s at 1 kHz).
    pub capacity: usize,
    /// Furthest a query may lie after the newest sample and still be answered (by
    /// extrapolation), ns. Default 20 ms.
    pub max_extrapolation_ns: u64,
    /// Queries between two samples further apart than this (a dropout) get no answer, ns.
    /// Default 50 ms.
    pub max_gap_ns: u64,
}

impl Default for ImuHistoryConfig {
    fn default() -> Self {
        Self {
            capacity: 2000,
            max_extrapolation_ns: 20_000_000,
            max_gap_ns: 50_000_000,
        }
    }
}

/// Checks a wire sample (attitude `[w, x, y, z]`, gimbal → base; rates in rad/s) and converts it
/// (for [`ImuHistory::push`]; the sensor's samples come checked from
/// [`GimbalReading::from_packet`]).
fn validate_wire(
    attitude: [f32; 4],
    yaw_rate: f32,
    pitch_rate: f32,
) -> Result<(UnitQuaternion<f64>, GimbalRates), ImuReject> {
    if !attitude
        .iter()
        .chain([&yaw_rate, &pitch_rate])
        .all(|v| v.is_finite())
    {
        return Err(ImuReject::NonFinite);
    }
    let q = quat_from_wire(attitude).ok_or_else(|| ImuReject::NotUnit {
        norm: attitude
            .iter()
            .map(|&v| f64::from(v) * f64::from(v))
            .sum::<f64>()
            .sqrt(),
    })?;
    let rates = GimbalRates {
        yaw_rad_s: f64::from(yaw_rate),
        pitch_rad_s: f64::from(pitch_rate),
    };
    Ok((q, rates))
}

/// Bounded, time-ordered ring of gimbal samples with interpolation.
///
/// Between two samples the attitude is slerped (constant angular velocity over the ~1 ms
/// interval, shortest path) and the rates are interpolated linearly. After the newest sample (up
/// to [`ImuHistoryConfig::max_extrapolation_ns`]) the attitude is extrapolated with the newest
/// *reported rates*: `Rz(ω_yaw·dt) · q · Ry(−ω_pitch·dt)` (yaw about base +z, pitch about the
/// gimbal's own axis, which is exactly how [`hawkeye_shared::frames::attitude_from_yaw_pitch`]
/// composes them), rates held. The rates come from the MCU's gyro and are smoother than a finite
/// difference of two 1 ms-apart attitudes, which would amplify attitude noise ~1000× into the
/// extrapolated motion.
#[derive(Debug, Clone)]
pub struct ImuHistory {
    cfg: ImuHistoryConfig,
    buf: VecDeque<ImuSample>,
}

impl Default for ImuHistory {
    fn default() -> Self {
        Self::new(ImuHistoryConfig::default())
    }
}

impl ImuHistory {
    /// An empty history; the ring is allocated once here.
    pub fn new(cfg: ImuHistoryConfig) -> Self {
        let cfg = ImuHistoryConfig {
            capacity: cfg.capacity.max(2),
            ..cfg
        };
        Self {
            cfg,
            buf: VecDeque::with_capacity(cfg.capacity),
        }
    }

    /// The configuration in use.
    pub fn config(&self) -> &ImuHistoryConfig {
        &self.cfg
    }

    /// Validates and appends a wire sample: time (ns, this history's time base), attitude
    /// `[w, x, y, z]` (gimbal → base), yaw rate about base +z and pitch rate (barrel rising), rad/s.
    /// The oldest sample is dropped when full. On error the history is unchanged.
    pub fn push(
        &mut self,
        time_ns: u64,
        attitude: [f32; 4],
        yaw_rate: f32,
        pitch_rate: f32,
    ) -> Result<(), ImuReject> {
        let (attitude, rates) = validate_wire(attitude, yaw_rate, pitch_rate)?;
        self.push_sample(ImuSample {
            time_ns,
            attitude,
            rates,
        })
    }

    /// Appends an already converted sample after the same checks as [`push`](Self::push) (finite,
    /// unit within 1 %, strictly after the newest); the attitude is renormalised. On error the
    /// history is unchanged.
    pub fn push_sample(&mut self, sample: ImuSample) -> Result<(), ImuReject> {
        let q = sample.attitude.into_inner();
        let finite = q.coords.iter().all(|v| v.is_finite())
            && sample.rates.yaw_rad_s.is_finite()
            && sample.rates.pitch_rad_s.is_finite();
        if !finite {
            return Err(ImuReject::NonFinite);
        }
        let norm = q.norm();
        if (norm - 1.0).abs() > 0.01 {
            return Err(ImuReject::NotUnit { norm });
        }
        self.append(ImuSample {
            attitude: UnitQuaternion::new_normalize(q),
            ..sample
        })
    }

    /// Appends a sample whose values are known good (finite, unit attitude); only its time is
    /// checked (strictly after the newest). On error the history is unchanged.
    fn append(&mut self, sample: ImuSample) -> Result<(), ImuReject> {
        if let Some(newest) = self.buf.back() {
            if sample.time_ns <= newest.time_ns {
                return Err(ImuReject::OutOfOrder {
                    time_ns: sample.time_ns,
                    newest_ns: newest.time_ns,
                });
            }
        }
        if self.buf.len() >= self.cfg.capacity {
            self.buf.pop_front();
        }
        self.buf.push_back(sample);
        Ok(())
    }

    /// Drops every sample.
    pub fn clear(&mut self) {
        self.buf.clear();
    }

    /// Number of samples held.
    pub fn len(&self) -> usize {
        self.buf.len()
    }

    /// Whether no sample is held.
    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }

    /// Maximum number of samples held.
    pub fn capacity(&self) -> usize {
        self.cfg.capacity
    }

    /// The oldest sample held.
    pub fn oldest(&self) -> Option<&ImuSample> {
        self.buf.front()
    }

    /// The newest sample held.
    pub fn newest(&self) -> Option<&ImuSample> {
        self.buf.back()
    }

    /// The samples held, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &ImuSample> {
        self.buf.iter()
    }

    /// Attitude (gimbal → base) at `t_ns` (this history's time base). Exactly the stored sample
    /// at a sample time; slerp between the bracketing samples; rate extrapolation up to
    /// [`ImuHistoryConfig::max_extrapolation_ns`] after the newest. `None` before the oldest
    /// sample, too far after the newest, inside a dropout longer than
    /// [`ImuHistoryConfig::max_gap_ns`], or when empty.
    pub fn attitude_at(&self, t_ns: u64) -> Option<UnitQuaternion<f64>> {
        self.sample_at(t_ns).map(|s| s.attitude)
    }

    /// Gimbal rates (rad/s) at `t_ns`: linear interpolation between the bracketing samples, the
    /// newest rates held during extrapolation; `None` where [`attitude_at`](Self::attitude_at)
    /// is.
    pub fn rates_at(&self, t_ns: u64) -> Option<GimbalRates> {
        self.sample_at(t_ns).map(|s| s.rates)
    }

    /// The interpolated (or extrapolated) sample at `t_ns`; see
    /// [`attitude_at`](Self::attitude_at).
    pub fn sample_at(&self, t_ns: u64) -> Option<ImuSample> {
        let oldest = self.buf.front()?;
        let newest = self.buf.back()?;
        if t_ns < oldest.time_ns {
            return None;
        }
        if t_ns >= newest.time_ns {
            let dt_ns = t_ns - newest.time_ns;
            if dt_ns == 0 {
                return Some(*newest);
            }
            if dt_ns > self.cfg.max_extrapolation_ns {
                return None;
            }
            let dt = dt_ns as f64 * 1e-9;
            let yaw =
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), newest.rates.yaw_rad_s * dt);
            let pitch =
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -newest.rates.pitch_rad_s * dt);
            return Some(ImuSample {
                time_ns: t_ns,
                attitude: yaw * newest.attitude * pitch,
                rates: newest.rates,
            });
        }
        // oldest.time_ns <= t_ns < newest.time_ns, so 1 <= i <= len − 1.
        let i = self.buf.partition_point(|s| s.time_ns <= t_ns);
        let (a, b) = (&self.buf[i - 1], &self.buf[i]);
        if t_ns == a.time_ns {
            return Some(*a);
        }
        let span = b.time_ns - a.time_ns;
        if span > self.cfg.max_gap_ns {
            return None;
        }
        let u = (t_ns - a.time_ns) as f64 / span as f64;
        let delta = rotation_log(&(a.attitude.inverse() * b.attitude));
        let attitude = a.attitude * UnitQuaternion::from_scaled_axis(delta * u);
        let lerp = |x: f64, y: f64| x + (y - x) * u;
        Some(ImuSample {
            time_ns: t_ns,
            attitude,
            rates: GimbalRates {
                yaw_rad_s: lerp(a.rates.yaw_rad_s, b.rates.yaw_rad_s),
                pitch_rad_s: lerp(a.rates.pitch_rad_s, b.rates.pitch_rad_s),
            },
        })
    }
}

/// Rotation vector (axis × angle, angle in [0, π]) of a unit quaternion: the shortest path,
/// well-conditioned for small angles.
fn rotation_log(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let (w, v) = if q.w < 0.0 {
        (-q.w, -q.imag())
    } else {
        (q.w, q.imag())
    };
    let s = v.norm();
    if s == 0.0 {
        return Vector3::zeros();
    }
    v * (2.0 * s.atan2(w) / s)
}

// ---------------------------------------------------------------------------------------------
// AttitudeEstimator
// ---------------------------------------------------------------------------------------------

/// Tuning of [`AttitudeEstimator`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AttitudeEstimatorConfig {
    /// MCU clock tracking.
    pub clock: McuClockConfig,
    /// Sample ring (its times are MCU ns).
    pub history: ImuHistoryConfig,
}

/// Gimbal attitude at host instants, from the MCU's packet stream: an [`McuClock`] plus an
/// [`ImuHistory`] keyed by unwrapped MCU time (ns). Queries are converted from host time with the
/// current clock estimate (see the module docs).
#[derive(Debug, Clone, Default)]
pub struct AttitudeEstimator {
    clock: McuClock,
    history: ImuHistory,
}

impl AttitudeEstimator {
    /// An estimator that has seen no packet yet.
    pub fn new(cfg: AttitudeEstimatorConfig) -> Self {
        Self {
            clock: McuClock::new(cfg.clock),
            history: ImuHistory::new(cfg.history),
        }
    }

    /// Feeds one GimbalState, in receipt order, with its host receipt stamp (CLOCK_MONOTONIC
    /// ns). Its values were checked once, where the packet was read
    /// ([`GimbalReading::from_packet`]); here only its time is judged.
    ///
    /// A detected MCU reset, long gap or clock step ([`ClockEvent::Reset`], [`ClockEvent::Gap`],
    /// [`ClockEvent::Resync`]) clears the history, since older samples can no longer be placed on
    /// the host timeline reliably. Returns the clock's verdict on the packet's time; a duplicated
    /// or reordered packet is refused as [`ImuReject::OutOfOrder`].
    pub fn on_reading(
        &mut self,
        reading: &GimbalReading,
        host_receipt_ns: u64,
    ) -> Result<ClockEvent, ImuReject> {
        let obs = self.clock.observe(reading.mcu_time_us, host_receipt_ns);
        if matches!(
            obs.event,
            ClockEvent::Reset | ClockEvent::Gap | ClockEvent::Resync
        ) {
            self.history.clear();
        }
        self.history.append(ImuSample {
            time_ns: obs.mcu_us.saturating_mul(1000),
            attitude: reading.attitude,
            rates: GimbalRates {
                yaw_rad_s: reading.yaw_rate,
                pitch_rad_s: reading.pitch_rate,
            },
        })?;
        Ok(obs.event)
    }

    /// Host time (CLOCK_MONOTONIC ns) of the newest sample on the current clock estimate;
    /// `None` before the first packet.
    pub fn newest_host_ns(&self) -> Option<u64> {
        self.clock.mcu_ns_to_host_ns(self.history.newest()?.time_ns)
    }

    /// Attitude (gimbal → base) at host instant `host_ns` (CLOCK_MONOTONIC ns); `None` where the
    /// history has no answer (see [`ImuHistory::attitude_at`]) or before the first packet.
    pub fn attitude_at_host(&self, host_ns: u64) -> Option<UnitQuaternion<f64>> {
        let m = self.clock.host_to_mcu_ns(host_ns)?;
        self.history.attitude_at(m)
    }

    /// Attitude (gimbal → base) when a frame stamped `capture_ns` (CLOCK_MONOTONIC ns) was
    /// exposed: looked up at `capture_ns + camera_to_imu_delay_ns`. The delay is the fixed,
    /// calibrated shift (ns, either sign) from the camera's stamp to the matching instant on the
    /// IMU timeline, e.g. negative when the camera stamps at the end of readout rather than at
    /// mid-exposure. It also absorbs the link's minimum latency: the clock places samples that
    /// much late (see the module docs), which a delay of `+floor` compensates.
    pub fn attitude_at_capture(
        &self,
        capture_ns: u64,
        camera_to_imu_delay_ns: i64,
    ) -> Option<UnitQuaternion<f64>> {
        self.attitude_at_host(shifted(capture_ns, camera_to_imu_delay_ns)?)
    }

    /// Gimbal rates (rad/s) at the same instant as
    /// [`attitude_at_capture`](Self::attitude_at_capture).
    pub fn rates_at_capture(
        &self,
        capture_ns: u64,
        camera_to_imu_delay_ns: i64,
    ) -> Option<GimbalRates> {
        let host_ns = shifted(capture_ns, camera_to_imu_delay_ns)?;
        let m = self.clock.host_to_mcu_ns(host_ns)?;
        self.history.rates_at(m)
    }

    /// The MCU clock (offset, drift, resets).
    pub fn clock(&self) -> &McuClock {
        &self.clock
    }

    /// The sample ring (times in unwrapped MCU ns).
    pub fn history(&self) -> &ImuHistory {
        &self.history
    }
}

/// `t + delta`, `None` outside `u64`.
fn shifted(t_ns: u64, delta_ns: i64) -> Option<u64> {
    u64::try_from(i128::from(t_ns) + i128::from(delta_ns)).ok()
}

// ---------------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::frames::{attitude_from_yaw_pitch, quat_to_wire, yaw_pitch_of};
    use std::f64::consts::TAU;

    /// splitmix64: a seeded, dependency-free PRNG.
    struct Rng(u64);

    impl Rng {
        fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        /// Uniform in [0, 1).
        fn uniform(&mut self) -> f64 {
            (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    impl AttitudeEstimator {
        /// Test shorthand: a packet's values through the link's one check, then `on_reading`.
        fn on_packet(
            &mut self,
            raw_mcu_time_us: u32,
            attitude: [f32; 4],
            yaw_rate: f32,
            pitch_rate: f32,
            host_receipt_ns: u64,
        ) -> Result<ClockEvent, ImuReject> {
            let [q_w, q_x, q_y, q_z] = attitude;
            let packet = hawkeye_shared::protocol::GimbalStatePacket {
                mcu_time_us: raw_mcu_time_us,
                q_w,
                q_x,
                q_y,
                q_z,
                yaw_rate,
                pitch_rate,
                bullet_speed: 0.0,
                mode: 0,
                enemy_color: 0,
                flags: 0,
                reserved: 0,
            };
            let reading = GimbalReading::from_packet(&packet, 100.0).expect("a valid test packet");
            self.on_reading(&reading, host_receipt_ns)
        }
    }

    const YAW_RATE: f64 = 3.0;
    const PITCH_AMP: f64 = 0.3;
    const PITCH_HZ: f64 = 1.3;
    const DRIFT: f64 = 50e-6;
    /// Start of the trajectory on the host clock, ns.
    const T0_NS: f64 = 100e9;

    fn truth(host_ns: f64) -> (f64, f64, f64, f64) {
        let t = (host_ns - T0_NS) * 1e-9;
        let w = TAU * PITCH_HZ;
        (
            YAW_RATE * t,
            PITCH_AMP * (w * t).sin(),
            YAW_RATE,
            PITCH_AMP * w * (w * t).cos(),
        )
    }

    fn truth_attitude(host_ns: f64) -> UnitQuaternion<f64> {
        let (y, p, _, _) = truth(host_ns);
        attitude_from_yaw_pitch(y, p)
    }

    /// An MCU whose (unwrapped) clock reads `base_mcu_us` at true host time `base_host_ns` and
    /// runs `DRIFT` slow against the host; sends one packet per ms through a FIFO link (a delayed
    /// packet holds back the ones behind it, so receipt stamps never go backwards).
    struct Sim {
        rng: Rng,
        /// Uniform delay body instead of the exponential one (a harsher case: with FIFO queueing
        /// few packets reach the latency floor).
        uniform_body: bool,
        base_mcu_us: u64,
        base_host_ns: f64,
        next_mcu_us: u64,
        last_receipt_ns: u64,
    }

    impl Sim {
        fn new(seed: u64, base_mcu_us: u64, base_host_ns: f64) -> Self {
            Self {
                rng: Rng(seed),
                uniform_body: false,
                base_mcu_us,
                base_host_ns,
                next_mcu_us: base_mcu_us,
                last_receipt_ns: 0,
            }
        }

        fn true_host_ns(&self, mcu_us: u64) -> f64 {
            self.base_host_ns + (mcu_us - self.base_mcu_us) as f64 * 1000.0 * (1.0 + DRIFT)
        }

        /// Receipt delay before FIFO queueing, ns: a 50 µs floor plus an exponential body of
        /// mean 0.4 ms (98 % below 2 ms), or a uniform body up to 1.95 ms; 2 % spikes of
        /// 15–17 ms.
        fn delay_ns(&mut self) -> f64 {
            let u = self.rng.uniform();
            if self.rng.uniform() < 0.02 {
                15e6 + 2e6 * u
            } else if self.uniform_body {
                50e3 + 1.95e6 * u
            } else {
                50e3 - 0.4e6 * (1.0 - u).ln()
            }
        }

        /// Sends `n` packets (1 kHz); returns the events.
        fn run(&mut self, est: &mut AttitudeEstimator, n: usize) -> Vec<ClockEvent> {
            (0..n)
                .map(|_| {
                    let mcu_us = self.next_mcu_us;
                    self.next_mcu_us += 1000;
                    let h = self.true_host_ns(mcu_us);
                    // FIFO link: a delayed packet holds back the ones behind it.
                    let receipt = ((h + self.delay_ns()) as u64).max(self.last_receipt_ns);
                    self.last_receipt_ns = receipt;
                    let (y, p, yr, pr) = truth(h);
                    est.on_packet(
                        (mcu_us % WRAP_US) as u32,
                        quat_to_wire(&attitude_from_yaw_pitch(y, p)),
                        yr as f32,
                        pr as f32,
                        receipt,
                    )
                    .expect("valid packet")
                })
                .collect()
        }

        /// Max attitude error (degrees) over `n` captures at random instants between samples in
        /// the last `span_ms` ms of sent data.
        fn max_capture_error_deg(
            &mut self,
            est: &AttitudeEstimator,
            n: usize,
            span_ms: u64,
        ) -> f64 {
            let newest = self.next_mcu_us - 1000;
            let mut worst = 0.0f64;
            for _ in 0..n {
                let k = newest - 1000 * (1 + self.rng.next_u64() % span_ms);
                let h = self.true_host_ns(k) + 1e6 * self.rng.uniform();
                let q = est
                    .attitude_at_capture(h.round() as u64, 0)
                    .expect("capture inside the history");
                worst = worst.max(q.angle_to(&truth_attitude(h)).to_degrees());
            }
            worst
        }

        fn offset_error_ns(&self, est: &AttitudeEstimator) -> f64 {
            // The clock's unwrapped time continues across resets, so compare against it.
            let newest = self.next_mcu_us - 1000;
            let unwrapped_ns = est.clock().newest_mcu_us().unwrap() as f64 * 1000.0;
            let truth = self.true_host_ns(newest) - unwrapped_ns;
            est.clock().offset_ns().unwrap() as f64 - truth
        }
    }

    /// Checks attitude (< 0.05°), offset (< 0.2 ms) and, with `drift_tol_ppm`, drift.
    fn check_accuracy(
        label: &str,
        sim: &mut Sim,
        est: &AttitudeEstimator,
        drift_tol_ppm: Option<f64>,
    ) {
        let err_deg = sim.max_capture_error_deg(est, 2000, 1500);
        let off_err_us = sim.offset_error_ns(est) * 1e-3;
        let drift = est.clock().drift_ppm().expect("drift estimated");
        eprintln!(
            "{label}: max attitude error {err_deg:.5}°, offset error {off_err_us:.1} µs, \
             drift {drift:.2} ppm (true 50)"
        );
        assert!(err_deg < 0.05, "{label}: attitude error {err_deg}°");
        assert!(
            off_err_us.abs() < 200.0,
            "{label}: offset error {off_err_us} µs"
        );
        if let Some(tol) = drift_tol_ppm {
            assert!((drift - 50.0).abs() < tol, "{label}: drift {drift} ppm");
        }
    }

    #[test]
    fn trajectory_with_jitter_offset_and_drift_is_tracked() {
        let mut est = AttitudeEstimator::default();
        // MCU at 1 s uptime; host = mcu + 123.456 s (+50 ppm).
        let mut sim = Sim::new(0x5EED_0001, 1_000_000, 124.456e9);
        let events = sim.run(&mut est, 2000);
        assert_eq!(events[0], ClockEvent::First);
        assert!(events[1..].iter().all(|&e| e == ClockEvent::Continuous));
        assert_eq!(est.clock().resets(), 0);
        assert_eq!(est.clock().resyncs(), 0);
        assert_eq!(est.history().len(), 2000);
        check_accuracy("trajectory", &mut sim, &est, Some(10.0));
        // Rates come back too, and the configured delay shifts the lookup.
        let h = sim.true_host_ns(2_500_000) + 0.4e6;
        let r = est.rates_at_capture(h as u64, 0).unwrap();
        assert!((r.yaw_rad_s - YAW_RATE).abs() < 1e-3, "{r:?}");
        assert!((r.pitch_rad_s - truth(h).3).abs() < 0.05, "{r:?}");
        let shifted = est
            .attitude_at_capture(h as u64 - 3_000_000, 3_000_000)
            .unwrap();
        assert_eq!(shifted, est.attitude_at_capture(h as u64, 0).unwrap());
        // The remaining error is the link's 50 µs latency floor; calibrating it into the
        // camera-to-IMU delay removes it.
        let mut worst = 0.0f64;
        for k in 0..1500u64 {
            let h = sim.true_host_ns(1_400_000 + k * 1000) + 0.37e6;
            let q = est.attitude_at_capture(h.round() as u64, 50_000).unwrap();
            worst = worst.max(q.angle_to(&truth_attitude(h)).to_degrees());
        }
        eprintln!("trajectory, 50 µs floor calibrated out: max attitude error {worst:.5}°");
        assert!(worst < 0.005, "{worst}");
    }

    #[test]
    fn heavy_fifo_queueing_still_gives_attitude_and_offset_and_drift_converges() {
        let mut est = AttitudeEstimator::default();
        let mut sim = Sim::new(0x5EED_0007, 1_000_000, 124.456e9);
        sim.uniform_body = true;
        sim.run(&mut est, 2000);
        check_accuracy("uniform body, 2 s", &mut sim, &est, None);
        sim.run(&mut est, 3000);
        check_accuracy("uniform body, 5 s", &mut sim, &est, Some(10.0));
    }

    #[test]
    fn u32_wrap_mid_trajectory_is_continuous() {
        let mut est = AttitudeEstimator::default();
        // Wrap after 1 s of the 2 s run.
        let start = WRAP_US - 1_000_000;
        let mut sim = Sim::new(0x5EED_0002, start, 50e9 + start as f64 * 1000.0);
        let mut prev: Option<u64> = None;
        for i in 0..2000u64 {
            let ev = sim.run(&mut est, 1)[0];
            assert!(
                ev == ClockEvent::First || ev == ClockEvent::Continuous,
                "{ev:?}"
            );
            let newest = est.clock().newest_mcu_us().unwrap();
            assert_eq!(newest, start + i * 1000);
            if let Some(p) = prev {
                assert_eq!(newest - p, 1000);
            }
            prev = Some(newest);
        }
        assert_eq!(est.clock().resets(), 0);
        assert_eq!(est.clock().unwrap(0), Some(WRAP_US));
        // Captures straddling the wrap are as accurate as anywhere else.
        let around_wrap = sim.true_host_ns(WRAP_US);
        for k in -20..20 {
            let h = around_wrap + f64::from(k) * 0.37e6;
            let q = est.attitude_at_capture(h as u64, 0).unwrap();
            assert!(q.angle_to(&truth_attitude(h)).to_degrees() < 0.05);
        }
        check_accuracy("wrap", &mut sim, &est, Some(10.0));
    }

    #[test]
    fn mcu_reset_is_counted_clears_history_and_recovers() {
        let mut est = AttitudeEstimator::default();
        let mut sim = Sim::new(0x5EED_0003, 10_000_000, 130e9);
        sim.run(&mut est, 2000);
        let before_reset = sim.true_host_ns(sim.next_mcu_us - 500_000);
        assert!(est.attitude_at_capture(before_reset as u64, 0).is_some());
        // The MCU reboots: 80 ms of silence, then its counter restarts at 0.
        let reboot_host = sim.true_host_ns(sim.next_mcu_us) + 80e6;
        let mut after = Sim::new(0x5EED_0004, 0, reboot_host);
        after.last_receipt_ns = sim.last_receipt_ns;
        let events = after.run(&mut est, 1);
        assert_eq!(events, vec![ClockEvent::Reset]);
        assert_eq!(est.clock().resets(), 1);
        assert_eq!(est.history().len(), 1, "history cleared at the reset");
        assert!(est.attitude_at_capture(before_reset as u64, 0).is_none());
        // Unwrapped time stays monotone across the reset.
        let events = after.run(&mut est, 1500);
        assert!(events.iter().all(|&e| e == ClockEvent::Continuous));
        assert_eq!(est.clock().resets(), 1);
        check_accuracy("after reset", &mut after, &est, Some(10.0));
    }

    #[test]
    fn reset_from_upper_half_of_counter_is_not_mistaken_for_a_wrap() {
        let mut est = AttitudeEstimator::default();
        // Counter at ~3.9e9 µs: a restart at 0 looks like a +395 s forward step modulo 2^32.
        let start = 3_900_000_000;
        let mut sim = Sim::new(0x5EED_0005, start, 5000e9);
        sim.run(&mut est, 2000);
        let reboot_host = sim.true_host_ns(sim.next_mcu_us) + 50e6;
        let mut after = Sim::new(0x5EED_0006, 0, reboot_host);
        after.last_receipt_ns = sim.last_receipt_ns;
        assert_eq!(after.run(&mut est, 1), vec![ClockEvent::Reset]);
        assert_eq!(est.clock().resets(), 1);
        after.run(&mut est, 1500);
        check_accuracy("after upper-half reset", &mut after, &est, Some(10.0));
    }

    #[test]
    fn persistent_step_of_the_receipt_offset_resyncs_the_envelope() {
        let mut clock = McuClock::default();
        let base = 200e9;
        for i in 0..1000u64 {
            clock.observe((i * 1000) as u32, (base + i as f64 * 1e6) as u64 + 100_000);
        }
        // From now on every packet arrives 300 ms later than before (and the link never
        // recovers): after the persistence time the envelope follows.
        let mut resynced = false;
        for i in 1000..3500u64 {
            let ev = clock.observe(
                (i * 1000) as u32,
                (base + i as f64 * 1e6) as u64 + 300_100_000,
            );
            resynced |= ev.event == ClockEvent::Resync;
        }
        assert!(resynced);
        assert_eq!(clock.resyncs(), 1);
        assert_eq!(clock.resets(), 0);
        let off = clock.offset_ns().unwrap() as f64;
        assert!((off - (base + 300_100_000.0)).abs() < 1e3, "{off}");
    }

    #[test]
    fn clock_maps_both_ways_and_reports_nothing_before_the_first_packet() {
        let mut clock = McuClock::default();
        assert_eq!(clock.to_host_ns(0), None);
        assert_eq!(clock.host_to_mcu_ns(0), None);
        assert_eq!(clock.unwrap(5), None);
        assert_eq!(clock.offset_ns(), None);
        assert_eq!(clock.drift_ppm(), None);
        let obs = clock.observe(1_000, 7_000_000);
        assert_eq!(
            obs,
            ClockObservation {
                mcu_us: 1_000,
                event: ClockEvent::First
            }
        );
        assert_eq!(clock.offset_ns(), Some(6_000_000));
        assert_eq!(clock.to_host_ns(2_000), Some(8_000_000));
        assert_eq!(clock.host_to_mcu_ns(8_000_000), Some(2_000_000));
        // A small backwards step is a reordered packet, not a reset.
        let obs = clock.observe(500, 7_100_000);
        assert_eq!(
            obs,
            ClockObservation {
                mcu_us: 500,
                event: ClockEvent::Reordered
            }
        );
        assert_eq!(clock.resets(), 0);
        // A large one is a reset.
        clock.observe(3_000_000, 9_000_000_000);
        assert_eq!(clock.observe(10, 9_001_000_000).event, ClockEvent::Reset);
        assert_eq!(clock.resets(), 1);
    }

    fn filled_history(n: u64, step_ns: u64) -> ImuHistory {
        let mut h = ImuHistory::new(ImuHistoryConfig {
            capacity: 100,
            ..ImuHistoryConfig::default()
        });
        for i in 0..n {
            let q = attitude_from_yaw_pitch(0.01 * i as f64, 0.002 * i as f64);
            h.push(1_000_000 + i * step_ns, quat_to_wire(&q), 10.0, 2.0)
                .unwrap();
        }
        h
    }

    #[test]
    fn bad_samples_are_rejected_with_the_right_variant_and_leave_history_unchanged() {
        let mut h = filled_history(10, 1_000_000);
        let before: Vec<ImuSample> = h.iter().copied().collect();
        let next = h.newest().unwrap().time_ns + 1_000_000;
        let ok = [1.0, 0.0, 0.0, 0.0];
        assert_eq!(
            h.push(next, [f32::NAN, 0.0, 0.0, 0.0], 0.0, 0.0),
            Err(ImuReject::NonFinite)
        );
        assert_eq!(
            h.push(next, [1.0, f32::INFINITY, 0.0, 0.0], 0.0, 0.0),
            Err(ImuReject::NonFinite)
        );
        assert_eq!(h.push(next, ok, f32::NAN, 0.0), Err(ImuReject::NonFinite));
        assert_eq!(
            h.push(next, ok, 0.0, f32::NEG_INFINITY),
            Err(ImuReject::NonFinite)
        );
        assert!(matches!(
            h.push(next, [0.98, 0.0, 0.0, 0.0], 0.0, 0.0),
            Err(ImuReject::NotUnit { norm }) if (norm - 0.98).abs() < 1e-6
        ));
        assert!(matches!(
            h.push(next, [0.0; 4], 0.0, 0.0),
            Err(ImuReject::NotUnit { .. })
        ));
        let newest = h.newest().unwrap().time_ns;
        assert_eq!(
            h.push(newest - 1, ok, 0.0, 0.0),
            Err(ImuReject::OutOfOrder {
                time_ns: newest - 1,
                newest_ns: newest
            })
        );
        assert_eq!(
            h.push(newest, ok, 0.0, 0.0),
            Err(ImuReject::OutOfOrder {
                time_ns: newest,
                newest_ns: newest
            })
        );
        let after: Vec<ImuSample> = h.iter().copied().collect();
        assert_eq!(before, after);
        // A slightly-off-unit quaternion (within 1 %) is accepted and renormalised.
        h.push(next, [1.005, 0.0, 0.0, 0.0], 0.0, 0.0).unwrap();
        assert!((h.newest().unwrap().attitude.into_inner().norm() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn estimator_refuses_duplicated_and_reordered_packets_without_touching_the_history() {
        let mut est = AttitudeEstimator::default();
        let ok = [1.0, 0.0, 0.0, 0.0];
        assert_eq!(
            est.on_packet(1000, ok, 0.0, 0.0, 5_000_000),
            Ok(ClockEvent::First)
        );
        assert_eq!(
            est.on_packet(2000, ok, 0.0, 0.0, 6_000_000),
            Ok(ClockEvent::Continuous)
        );
        // Duplicate and reordered packets (bad values never get here: the link refuses them,
        // see `hawkeye_shared::wire`).
        assert_eq!(
            est.on_packet(2000, ok, 0.0, 0.0, 7_000_000),
            Err(ImuReject::OutOfOrder {
                time_ns: 2_000_000,
                newest_ns: 2_000_000
            })
        );
        assert_eq!(
            est.on_packet(1500, ok, 0.0, 0.0, 7_000_000),
            Err(ImuReject::OutOfOrder {
                time_ns: 1_500_000,
                newest_ns: 2_000_000
            })
        );
        assert_eq!(est.history().len(), 2);
        assert_eq!(est.clock().resets(), 0);
    }

    #[test]
    fn queries_outside_the_ring_or_too_far_ahead_get_none() {
        let h = filled_history(250, 1_000_000);
        assert_eq!(h.len(), 100, "ring bounded by its capacity");
        let oldest = h.oldest().unwrap().time_ns;
        let newest = h.newest().unwrap().time_ns;
        assert_eq!(oldest, 1_000_000 + 150 * 1_000_000);
        assert!(h.attitude_at(oldest - 1).is_none());
        assert!(h.attitude_at(0).is_none());
        assert!(h.attitude_at(oldest).is_some());
        let max = h.config().max_extrapolation_ns;
        assert!(h.attitude_at(newest + max).is_some());
        assert!(h.attitude_at(newest + max + 1).is_none());
        assert!(h.rates_at(newest + max + 1).is_none());
        assert!(ImuHistory::default().attitude_at(0).is_none());
    }

    #[test]
    fn lookup_at_a_sample_time_returns_that_sample_and_between_samples_slerps() {
        let h = filled_history(20, 1_000_000);
        for s in h.iter() {
            assert_eq!(h.attitude_at(s.time_ns), Some(s.attitude));
            assert_eq!(h.rates_at(s.time_ns), Some(s.rates));
        }
        let a = h.iter().nth(5).unwrap();
        let b = h.iter().nth(6).unwrap();
        let mid = h.attitude_at((a.time_ns + b.time_ns) / 2).unwrap();
        let expected = a.attitude.slerp(&b.attitude, 0.5);
        assert!(mid.angle_to(&expected) < 1e-12);
        assert!((mid.angle_to(&a.attitude) - mid.angle_to(&b.attitude)).abs() < 1e-9);
    }

    #[test]
    fn slerp_takes_the_short_way_when_consecutive_quaternions_flip_sign() {
        let mut h = ImuHistory::default();
        let qa = attitude_from_yaw_pitch(0.1, 0.0);
        let qb = attitude_from_yaw_pitch(0.12, 0.0);
        h.push(0, quat_to_wire(&qa), 0.0, 0.0).unwrap();
        let neg = quat_to_wire(&qb).map(|v| -v);
        h.push(1_000_000, neg, 0.0, 0.0).unwrap();
        let (yaw, _) = yaw_pitch_of(&h.attitude_at(500_000).unwrap());
        assert!((yaw - 0.11).abs() < 1e-6, "{yaw}");
    }

    #[test]
    fn extrapolation_follows_the_newest_rates() {
        let mut h = ImuHistory::default();
        let (wy, wp) = (3.0, -1.5);
        for i in 0..10u64 {
            let t = i as f64 * 1e-3;
            let q = attitude_from_yaw_pitch(0.2 + wy * t, 0.1 + wp * t);
            h.push(i * 1_000_000, quat_to_wire(&q), wy as f32, wp as f32)
                .unwrap();
        }
        let t_ns = 9_000_000 + 15_000_000;
        let t = t_ns as f64 * 1e-9;
        let q = h.attitude_at(t_ns).unwrap();
        let truth = attitude_from_yaw_pitch(0.2 + wy * t, 0.1 + wp * t);
        assert!(q.angle_to(&truth) < 1e-6, "{}", q.angle_to(&truth));
        let r = h.rates_at(t_ns).unwrap();
        assert_eq!((r.yaw_rad_s, r.pitch_rad_s), (wy, wp));
    }

    #[test]
    fn no_interpolation_across_a_dropout() {
        let mut h = ImuHistory::default();
        let q = quat_to_wire(&UnitQuaternion::identity());
        h.push(0, q, 0.0, 0.0).unwrap();
        h.push(1_000_000, q, 0.0, 0.0).unwrap();
        h.push(101_000_000, q, 0.0, 0.0).unwrap();
        assert!(h.attitude_at(500_000).is_some());
        assert!(h.attitude_at(50_000_000).is_none());
        assert!(h.attitude_at(101_000_000).is_some());
    }
}
