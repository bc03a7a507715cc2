//! `[predictor]`: tracking, ballistics and fire control.

use super::{invalid, Ammo, Invalid};
use serde::{Deserialize, Serialize};

/// Tracking, ballistics and fire control.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PredictorConfig {
    /// Bullet speed used when the MCU reports none, m/s. Default: 25.0.
    pub bullet_speed_m_s: f64,
    /// Gravity, m/s². Default: 9.8.
    pub gravity_m_s2: f64,
    /// Fixed delay from sending a command to the projectile leaving (MCU, actuation), ms.
    /// Default: 5.0.
    pub system_delay_ms: f64,
    /// White-acceleration spectral density of the constant-velocity filter, (m/s²)². Default: 4.0.
    pub process_noise: f64,
    /// Position measurement noise (standard deviation), metres. Default: 0.02.
    pub measurement_noise_m: f64,
    /// A track not seen for this long is dropped, ms. Default: 300.
    pub lost_timeout_ms: f64,
    /// How long the predictor keeps aiming (and may fire) at its tracks' prediction when no
    /// armor list arrives (the detector restarting, the camera gone), counted from the capture
    /// of the last usable list, ms; past it (or once the target's track is older than
    /// `lost_timeout_ms`) it sends one command with fire 0 and track state lost, then nothing
    /// until lists come back. 0 stops at once. Default: 200.
    pub coast_ms: f64,
    /// Maximum distance between a measurement and a track's prediction to match, metres.
    /// Default: 0.35.
    pub match_distance_m: f64,
    /// Updates a track needs before the predictor fires at it. Default: 8.
    pub fire_min_updates: u32,
    /// Maximum weight of the Moore vote on a track's number ("Inertia"): a new number must be
    /// seen this many frames in a row to replace an established one. Default: 10.
    pub label_inertia: u32,
    /// Ammunition the predictor solves for: "17mm" or "42mm" (picks `drag_17mm` or
    /// `drag_42mm`). Default: "17mm".
    pub ammo: Ammo,
    /// Quadratic drag of the 17 mm ball, piecewise by projectile speed: `[[from_speed_m_s, k],
    /// ...]` ascending; the piece whose speed is the largest at or below the current speed
    /// applies (a = −k|v|v, k in 1/m). Default: [[0.0, 0.019]].
    pub drag_17mm: Vec<[f64; 2]>,
    /// Quadratic drag of the 42 mm ball, as `drag_17mm`. Default: [[0.0, 0.009]].
    pub drag_42mm: Vec<[f64; 2]>,
    /// Weight of a new MCU bullet-speed report in the speed filter (exponential average),
    /// 0..=1. Default: 0.3.
    pub bullet_speed_filter: f64,
    /// "predict" (whole-robot EKF, anti-spin, lead) or "baseline" (aim at where the plate is
    /// now: ballistics only, no lead, no fire gate). Default: "predict".
    pub mode: PredictorMode,
    /// Aim on a spinning robot: "ekf" (the predicted plate positions of the whole-robot EKF) or
    /// "seed" (the design document's armor-count timing: hold on the robot, fire on the
    /// computed delay). Default: "ekf".
    pub spin_aim: SpinAim,
    /// Treat every robot as spinning (the operator's anti-spin switch). Default: false.
    pub force_spin: bool,
    /// Anti-spin: window over which 2 → 1 visible-plate transitions are counted, seconds.
    /// Default: 1.0.
    pub spin_window_s: f64,
    /// Anti-spin: transitions within the window that declare spinning. Default: 3.
    pub spin_min_transitions: u32,
    /// Anti-spin: transitions closer than this to the previous one are ignored (gimbal shake),
    /// ms. Default: 40.
    pub spin_min_spacing_ms: f64,
    /// Whole-robot EKF: white-acceleration density of the centre on top of the modelled
    /// acceleration, (m/s²)²·s (150 was needed before the acceleration states existed; with them
    /// a small value keeps the centre steady on spinning robots). Default: 1.0.
    pub ekf_accel_noise: f64,
    /// Whole-robot EKF: white-jerk density driving the centre's acceleration states (Singer
    /// model), (m/s³)²·s; 0 turns them off (constant velocity; then raise `ekf_accel_noise` to ~150). Default: 100.
    pub ekf_jerk_noise: f64,
    /// Whole-robot EKF: correlation time of the centre acceleration, seconds. Default: 0.5.
    pub ekf_accel_tau_s: f64,
    /// Whole-robot EKF: white angular-acceleration density of the yaw on top of the modelled
    /// angular acceleration, (rad/s²)²·s (20 without the angular-acceleration state).
    /// Default: 5.0.
    pub ekf_yaw_accel_noise: f64,
    /// Whole-robot EKF: white angular-jerk density driving the yaw's angular-acceleration
    /// state (a driver varying the spin rate), (rad/s³)²·s; 0 turns it off (constant yaw rate;
    /// then raise `ekf_yaw_accel_noise` to ~20). Default: 2000.
    pub ekf_yaw_jerk_noise: f64,
    /// Whole-robot EKF: correlation time of the yaw's angular acceleration, seconds.
    /// Default: 0.5.
    pub ekf_yaw_accel_tau_s: f64,
    /// Whole-robot EKF: PnP depth (along the line of sight) sigma, metres; the lateral sigma is
    /// `measurement_noise_m`. Default: 0.04.
    pub measurement_depth_noise_m: f64,
    /// Whole-robot EKF: sigma of the measured plate yaw, degrees. Default: 8.0.
    pub measurement_yaw_noise_deg: f64,
    /// Whole-robot EKF: a measurement whose normalised innovation squared exceeds this (4
    /// degrees of freedom) is rejected; enough rejections in a row restart the track.
    /// Default: 25.0.
    pub nis_gate: f64,
    /// Target priority: labels best first; unlisted labels come last. Default:
    /// [1, 3, 4, 5, 7, 2, 6, 8].
    pub priority: Vec<u8>,
    /// Target choice hysteresis: another robot must score this much better than the current
    /// target to take over (score: priority rank + distance in metres + angle off the
    /// crosshair in radians × 4). Default: 1.0.
    pub priority_hysteresis: f64,
    /// Angular dispersion of the shooter allowed for in the fire rule (standard deviation),
    /// mrad. Default: 1.5.
    pub dispersion_mrad: f64,
    /// Fire only when the predicted plate at impact faces the gun within this angle, degrees.
    /// Default: 55.
    pub fire_facing_deg: f64,
    /// Power rune: after a shot, hold fire for its flight time plus `system_delay_ms` plus
    /// this, ms — the next target lights when the shot lands and must be seen first (a second
    /// shot into the target just hit resets the rune). Default: 120.
    pub rune_fire_settle_ms: f64,
    /// Ballistic offset added to every commanded yaw, for a shooter whose shots land to one
    /// side of the aim point, mrad; positive turns the barrel left. Default: 0.
    pub aim_yaw_offset_mrad: f64,
    /// Ballistic offset added to every commanded pitch, for shots that land high or low,
    /// mrad; positive raises the barrel. Default: 0.
    pub aim_pitch_offset_mrad: f64,
}

/// Predictor mode (`predictor.mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PredictorMode {
    /// Whole-robot prediction with lead and fire gating.
    Predict,
    /// Aim at where the plate is now (ballistics only); the benchmark's baseline.
    Baseline,
}

/// How to aim at a spinning robot (`predictor.spin_aim`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SpinAim {
    /// Aim at the EKF's predicted plate position at impact.
    Ekf,
    /// The design document's method: armor-count transitions give the period, the gun holds
    /// on the robot and fires on the computed delay.
    Seed,
}

impl Default for PredictorConfig {
    fn default() -> Self {
        PredictorConfig {
            bullet_speed_m_s: 25.0,
            gravity_m_s2: 9.8,
            system_delay_ms: 5.0,
            process_noise: 4.0,
            measurement_noise_m: 0.02,
            lost_timeout_ms: 300.0,
            coast_ms: 200.0,
            match_distance_m: 0.35,
            fire_min_updates: 8,
            label_inertia: 10,
            ammo: Ammo::Small,
            drag_17mm: vec![[0.0, 0.019]],
            drag_42mm: vec![[0.0, 0.009]],
            bullet_speed_filter: 0.3,
            mode: PredictorMode::Predict,
            spin_aim: SpinAim::Ekf,
            force_spin: false,
            spin_window_s: 1.0,
            spin_min_transitions: 3,
            spin_min_spacing_ms: 40.0,
            ekf_accel_noise: 1.0,
            ekf_jerk_noise: 100.0,
            ekf_accel_tau_s: 0.5,
            ekf_yaw_accel_noise: 5.0,
            ekf_yaw_jerk_noise: 2000.0,
            ekf_yaw_accel_tau_s: 0.5,
            measurement_depth_noise_m: 0.04,
            measurement_yaw_noise_deg: 8.0,
            nis_gate: 25.0,
            priority: vec![1, 3, 4, 5, 7, 2, 6, 8],
            priority_hysteresis: 1.0,
            dispersion_mrad: 1.5,
            fire_facing_deg: 55.0,
            rune_fire_settle_ms: 120.0,
            aim_yaw_offset_mrad: 0.0,
            aim_pitch_offset_mrad: 0.0,
        }
    }
}

impl PredictorConfig {
    /// Checks the `[predictor]` values.
    pub(super) fn validate(&self) -> Result<(), Invalid> {
        if !(self.bullet_speed_m_s > 5.0 && self.bullet_speed_m_s < 40.0) {
            return invalid(
                "predictor.bullet_speed_m_s",
                format!("{} must be in (5, 40)", self.bullet_speed_m_s),
            );
        }
        for (name, table) in [
            ("predictor.drag_17mm", &self.drag_17mm),
            ("predictor.drag_42mm", &self.drag_42mm),
        ] {
            let ok = !table.is_empty()
                && table
                    .iter()
                    .all(|[v, k]| v.is_finite() && *v >= 0.0 && k.is_finite() && *k >= 0.0)
                && table.windows(2).all(|w| w[0][0] < w[1][0]);
            if !ok {
                return invalid(
                    name,
                    "must be a non-empty list of [from_speed_m_s, k] with ascending speeds and k >= 0",
                );
            }
        }
        // The keys `hawkeye set` changes live (and any other number a NaN or a negative would
        // break): finite, within these bounds.
        let unbounded = f64::MAX;
        for (key, v, lo, hi) in [
            (
                "predictor.system_delay_ms",
                self.system_delay_ms,
                0.0,
                1000.0,
            ),
            (
                "predictor.process_noise",
                self.process_noise,
                0.0,
                unbounded,
            ),
            (
                "predictor.measurement_noise_m",
                self.measurement_noise_m,
                1e-6,
                unbounded,
            ),
            (
                "predictor.lost_timeout_ms",
                self.lost_timeout_ms,
                0.0,
                unbounded,
            ),
            ("predictor.coast_ms", self.coast_ms, 0.0, 5000.0),
            (
                "predictor.match_distance_m",
                self.match_distance_m,
                0.0,
                unbounded,
            ),
            (
                "predictor.spin_min_spacing_ms",
                self.spin_min_spacing_ms,
                0.0,
                unbounded,
            ),
            (
                "predictor.ekf_accel_noise",
                self.ekf_accel_noise,
                0.0,
                unbounded,
            ),
            (
                "predictor.ekf_yaw_accel_noise",
                self.ekf_yaw_accel_noise,
                0.0,
                unbounded,
            ),
            (
                "predictor.measurement_yaw_noise_deg",
                self.measurement_yaw_noise_deg,
                1e-6,
                180.0,
            ),
            (
                "predictor.priority_hysteresis",
                self.priority_hysteresis,
                0.0,
                unbounded,
            ),
            (
                "predictor.dispersion_mrad",
                self.dispersion_mrad,
                0.0,
                1000.0,
            ),
            (
                "predictor.fire_facing_deg",
                self.fire_facing_deg,
                0.0,
                180.0,
            ),
            (
                "predictor.aim_yaw_offset_mrad",
                self.aim_yaw_offset_mrad,
                -100.0,
                100.0,
            ),
            (
                "predictor.aim_pitch_offset_mrad",
                self.aim_pitch_offset_mrad,
                -100.0,
                100.0,
            ),
        ] {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return invalid(key, format!("{v} must be in [{lo}, {hi}]"));
            }
        }
        if !(0.0..=1.0).contains(&self.bullet_speed_filter) {
            return invalid(
                "predictor.bullet_speed_filter",
                format!("{} must be within 0..=1", self.bullet_speed_filter),
            );
        }
        for (key, v) in [
            ("predictor.nis_gate", self.nis_gate),
            ("predictor.spin_window_s", self.spin_window_s),
            (
                "predictor.measurement_depth_noise_m",
                self.measurement_depth_noise_m,
            ),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return invalid(key, format!("{v} must be > 0"));
            }
        }
        if !(self.rune_fire_settle_ms >= 0.0 && self.rune_fire_settle_ms <= 5000.0) {
            return invalid(
                "predictor.rune_fire_settle_ms",
                format!("{} must be within 0..=5000 ms", self.rune_fire_settle_ms),
            );
        }
        if !(self.ekf_jerk_noise >= 0.0 && self.ekf_jerk_noise.is_finite()) {
            return invalid(
                "predictor.ekf_jerk_noise",
                format!(
                    "{} must be >= 0 (0 turns the acceleration states off)",
                    self.ekf_jerk_noise
                ),
            );
        }
        if !(self.ekf_accel_tau_s > 0.0 && self.ekf_accel_tau_s <= 10.0) {
            return invalid(
                "predictor.ekf_accel_tau_s",
                format!("{} must be in (0, 10] seconds", self.ekf_accel_tau_s),
            );
        }
        if !(self.ekf_yaw_jerk_noise >= 0.0 && self.ekf_yaw_jerk_noise.is_finite()) {
            return invalid(
                "predictor.ekf_yaw_jerk_noise",
                format!(
                    "{} must be >= 0 (0 turns the angular-acceleration state off)",
                    self.ekf_yaw_jerk_noise
                ),
            );
        }
        if !(self.ekf_yaw_accel_tau_s > 0.0 && self.ekf_yaw_accel_tau_s <= 10.0) {
            return invalid(
                "predictor.ekf_yaw_accel_tau_s",
                format!("{} must be in (0, 10] seconds", self.ekf_yaw_accel_tau_s),
            );
        }
        Ok(())
    }
}
