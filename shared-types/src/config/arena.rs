//! `[sim]`: the simulated arena's table — its world, gimbal, IMU, MCU and shooter. None of it
//! describes a robot; a robot's config file holds no `sim` key.

use super::{invalid, Ammo, CameraPixelFormat, Invalid};
use crate::messages::ArmorColor;
use crate::sticker::StickerStyle;
use serde::{Deserialize, Serialize};

/// Motion of the simulated target robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scenario {
    /// Robot stands still.
    Static,
    /// Robot strafes sideways (sinusoidal: accelerations and direction changes).
    Translate,
    /// Robot spins in place (optionally with a sinusoidally varying rate).
    Spin,
    /// Robot strafes sideways and spins at the same time.
    TranslateSpin,
    /// Robot drives in the plane with seeded random accelerations and direction changes,
    /// staying inside a square of `sim.maneuver_area_m` around its start.
    Maneuver,
}

/// Kind of a simulated robot: how many plates, which size, on which radii.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RobotKind {
    /// Standard infantry: 4 small plates on two radii (0.25 / 0.21 m) and two heights.
    Standard,
    /// Hero: 4 large plates (label 1) on two radii (0.27 / 0.24 m).
    Hero,
    /// Balance infantry: 2 large plates, 180° apart, radius 0.25 m.
    Balance,
    /// Outpost: 3 small plates (label "outpost"), 120° apart on radius 0.2765 m; it spins at
    /// 0.4 rev/s when `scenario = "spin"` and `spin_rad_s` is left at its default.
    Outpost,
    /// Sentry: 4 small plates (label "sentry") on radius 0.26 m.
    Sentry,
}

/// The power rune in the simulated arena.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RuneMode {
    /// No rune: the arena holds robots.
    None,
    /// Small rune (constant π/3 rad/s) instead of robots; the MCU reports mode 2.
    Small,
    /// Big rune (spd = a·sin(ωt + φ) + 2.090 − a) instead of robots; the MCU reports mode 3.
    Big,
}

/// One more robot in the arena (`[[sim.extra_robots]]`), besides the one the flat `[sim]` keys
/// describe. Base frame (x forward, y left, z up), metres, radians.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotSpec {
    /// Kind. Default: "standard".
    pub kind: RobotKind,
    /// Motion. Default: "static".
    pub scenario: Scenario,
    /// Centre distance along base +x, metres. Default: 5.0.
    pub distance_m: f64,
    /// Centre offset along base +y, metres. Default: 1.0.
    pub lateral_m: f64,
    /// Plate height relative to the gimbal, metres. Default: -0.1.
    pub height_m: f64,
    /// Number on the plates of a standard or balance robot (1–5). Default: 4.
    pub label: u8,
    /// Spin rate, rad/s. Default: 4.0.
    pub spin_rad_s: f64,
    /// Peak strafing speed, m/s. Default: 1.0.
    pub translate_speed_m_s: f64,
    /// Strafing amplitude, metres. Default: 0.5.
    pub translate_amplitude_m: f64,
    /// Whether it carries the enemy colour (false: own team's colour, never a target).
    /// Default: true.
    pub enemy: bool,
}

impl Default for RobotSpec {
    fn default() -> Self {
        RobotSpec {
            kind: RobotKind::Standard,
            scenario: Scenario::Static,
            distance_m: 5.0,
            lateral_m: 1.0,
            height_m: -0.1,
            label: 4,
            spin_rad_s: 4.0,
            translate_speed_m_s: 1.0,
            translate_amplitude_m: 0.5,
            enemy: true,
        }
    }
}

impl RobotSpec {
    /// Checks entry `index` of `[[sim.extra_robots]]`.
    fn validate(&self, index: usize) -> Result<(), Invalid> {
        if !(1..=5).contains(&self.label) {
            return invalid(
                format!("sim.extra_robots[{index}].label"),
                format!("{} must be 1..=5", self.label),
            );
        }
        if !(self.distance_m > 0.5 && self.distance_m < 30.0) {
            return invalid(
                format!("sim.extra_robots[{index}].distance_m"),
                format!("{} must be in (0.5, 30)", self.distance_m),
            );
        }
        Ok(())
    }
}

/// What a calibration board in the arena carries (`[[sim.boards]]` `layout`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoardPrint {
    /// Black and white squares; `cols` × `rows` inner corners.
    Chessboard,
    /// A symmetric grid of dark circles.
    Circles,
    /// OpenCV's asymmetric circle grid (every other row shifted by one spacing).
    Acircles,
}

/// A calibration board standing in the arena (`[[sim.boards]]`), facing the gimbal squarely
/// with its rows level: what `hawkeye calibrate … --live` sees in the simulated pipeline.
/// Base frame (x forward, y left, z up), metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BoardSpec {
    /// What is printed. Default: "acircles".
    pub layout: BoardPrint,
    /// Points per row (inner corners of a chessboard, circles of a grid). Default: 6.
    pub cols: u32,
    /// Rows of points. Default: 9.
    pub rows: u32,
    /// Side of a square or spacing of the circles (asymmetric: half the distance between two
    /// circles of a row, OpenCV's convention), millimetres. Default: 22.
    pub spacing_mm: f64,
    /// Centre of the points, base frame, metres. Default: [1.6, 0.0, 0.0] (the design
    /// document's 1.6 m ahead).
    pub centre_m: [f64; 3],
    /// A board held by hand: it tilts about its vertical axis by up to this and about its
    /// horizontal axis by up to 0.7 times this, each sinusoidally (the horizontal 1.6 times
    /// slower), about its centre, degrees; 0 stands still. Default: 0.
    pub swing_deg: f64,
    /// Period of the swing about the vertical axis, seconds. Default: 6.
    pub swing_period_s: f64,
    /// With the swing, the hand also carries the board: its centre travels sinusoidally up to
    /// this far sideways and 0.6 times this up and down (periods 1.3 and 1.9 times the
    /// swing's), metres. Default: 0.
    pub travel_m: f64,
}

impl Default for BoardSpec {
    fn default() -> Self {
        BoardSpec {
            layout: BoardPrint::Acircles,
            cols: 6,
            rows: 9,
            spacing_mm: 22.0,
            centre_m: [1.6, 0.0, 0.0],
            swing_deg: 0.0,
            swing_period_s: 6.0,
            travel_m: 0.0,
        }
    }
}

impl BoardSpec {
    /// Checks entry `index` of `[[sim.boards]]`.
    fn validate(&self, index: usize) -> Result<(), Invalid> {
        if !(2..=64).contains(&self.cols) || !(2..=64).contains(&self.rows) {
            return invalid(
                format!("sim.boards[{index}].cols"),
                format!("{} × {} points: each must be 2..=64", self.cols, self.rows),
            );
        }
        if !(self.spacing_mm > 1.0 && self.spacing_mm < 500.0) {
            return invalid(
                format!("sim.boards[{index}].spacing_mm"),
                format!("{} must be in (1, 500)", self.spacing_mm),
            );
        }
        let c = self.centre_m;
        if !(c.iter().all(|v| v.is_finite()) && c[0] > 0.3 && c[0] < 30.0) {
            return invalid(
                format!("sim.boards[{index}].centre_m"),
                format!("{c:?}: x (ahead) must be in (0.3, 30) m"),
            );
        }
        if !(0.0..=2.0).contains(&self.travel_m) {
            return invalid(
                format!("sim.boards[{index}].travel_m"),
                format!("{} must be 0–2 m", self.travel_m),
            );
        }
        if !((0.0..=70.0).contains(&self.swing_deg) && self.swing_period_s > 0.1) {
            return invalid(
                format!("sim.boards[{index}].swing_deg"),
                format!(
                    "{}° every {} s: the swing must be 0–70° with a period over 0.1 s",
                    self.swing_deg, self.swing_period_s
                ),
            );
        }
        Ok(())
    }
}

/// The simulated arena's table, `[sim]` (with `[sim.optics]` and `[[sim.extra_robots]]`): the
/// world the simulator renders (robots or the power rune, their motion), the simulated gimbal,
/// IMU and MCU, and the simulated shooter. These are the arena's keys, not a robot's: they are
/// read when `camera.source = "sim"` (the arena's camera) or `serial.device = "sim"` (the
/// arena's MCU), so a robot's config file leaves the whole table out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Target motion. Default: "static".
    pub scenario: Scenario,
    /// Distance from the gimbal to the robot centre along base +x, metres. Default: 3.0.
    pub distance_m: f64,
    /// Height of the plate centres relative to the gimbal, metres. Default: -0.1.
    pub height_m: f64,
    /// Lateral offset of the robot centre along base +y, metres. Default: 0.0.
    pub lateral_m: f64,
    /// Number on the plates of a standard or balance robot (1–5; hero, outpost and sentry
    /// carry their own). Default: 3.
    pub label: u8,
    /// Large plates (230 mm) instead of the kind's size. Default: false.
    pub large_plates: bool,
    /// Radius of plates 0 and 2, metres; unset: the kind's (standard 0.25).
    pub armor_radius_m: Option<f64>,
    /// Spin rate in the "spin" scenario, rad/s (positive counter-clockwise). Default: 6.0.
    pub spin_rad_s: f64,
    /// Peak strafing speed in the "translate" scenario, m/s. Default: 1.0.
    pub translate_speed_m_s: f64,
    /// Strafing amplitude in the "translate" scenario, metres. Default: 0.6.
    pub translate_amplitude_m: f64,
    /// Colour of the target robot's light bars. Default: "red".
    pub enemy_color: ArmorColor,
    /// Nominal muzzle speed of the simulated shooter, m/s; unset: from `ammo` (25 / 16).
    pub bullet_speed_m_s: Option<f64>,
    /// Gimbal yaw/pitch rate limit, rad/s. Default: 12.0.
    pub gimbal_max_rate_rad_s: f64,
    /// Gimbal response time constant (1 / natural frequency of the critically damped axes),
    /// seconds. Default: 0.02.
    pub gimbal_time_constant_s: f64,
    /// Gimbal acceleration limit, rad/s². Default: 300.
    pub gimbal_max_accel_rad_s2: f64,
    /// Delay between the MCU receiving a command and the gimbal acting on it, ms. Default: 2.
    pub gimbal_command_latency_ms: f64,
    /// Initial gimbal yaw, degrees (the loop must pull it onto the target). Default: 4.0.
    pub initial_yaw_deg: f64,
    /// Initial gimbal pitch, degrees. Default: 1.0.
    pub initial_pitch_deg: f64,
    /// Background grey level 0–255. Default: 24.
    pub background: u8,
    /// Delay between the MCU receiving a command and the projectile leaving, ms. Default: 5.0.
    pub fire_delay_ms: f64,
    /// Rate of the simulated MCU's GimbalState packets, Hz. Default: 1000.
    pub imu_rate_hz: f64,
    /// Standard deviation of the simulated IMU attitude noise, degrees. Default: 0.02.
    pub imu_noise_deg: f64,
    /// Drift of the simulated MCU clock against the host clock, ppm. Default: 30.
    pub mcu_clock_drift_ppm: f64,
    /// Quadratic drag coefficient k of the projectile (a = −k|v|v), 1/m; unset: from `ammo`
    /// (17 mm 0.019, 42 mm 0.009).
    pub drag_k_per_m: Option<f64>,
    /// Standard deviation of the muzzle speed from shot to shot, m/s. Default: 0.3.
    pub bullet_speed_sd_m_s: f64,
    /// Angular dispersion of the barrel per shot (standard deviation per axis), mrad.
    /// Default: 1.5.
    pub dispersion_mrad: f64,
    /// Highest fire rate of the simulated shooter, shots per second. Default: 10.
    pub fire_rate_hz: f64,
    /// Kind of the target robot. Default: "standard".
    pub kind: RobotKind,
    /// Ammunition of the simulated shooter: "17mm" or "42mm". Default: "17mm".
    pub ammo: Ammo,
    /// Radius of plates 1 and 3 (standard, hero, sentry), metres; unset: the kind's
    /// (standard 0.21).
    pub armor_radius2_m: Option<f64>,
    /// Height of plates 1 and 3 above plates 0 and 2, metres; unset: the kind's (standard 0.05).
    pub armor_height2_m: Option<f64>,
    /// Amplitude of a sinusoidal variation of the spin rate, rad/s (0: constant). Default: 0.
    pub spin_variation_rad_s: f64,
    /// Period of the spin-rate variation, seconds. Default: 2.0.
    pub spin_variation_period_s: f64,
    /// Largest acceleration in the "maneuver" scenario, m/s². Default: 3.0.
    pub maneuver_accel_m_s2: f64,
    /// Half side of the square the "maneuver" robot stays in, metres. Default: 0.8.
    pub maneuver_area_m: f64,
    /// Seed of the world's randomness (maneuvers, rune parameters). Default: 1.
    pub seed: u64,
    /// Constant bias of the simulated IMU, [yaw, pitch] degrees: the MCU reports and servos on
    /// the biased attitude, as a real gimbal does. Default: [0.3, 0.1].
    pub imu_bias_deg: [f64; 2],
    /// Drift of the simulated IMU yaw (integrated gyro bias), degrees per second.
    /// Default: 0.005.
    pub imu_yaw_drift_deg_s: f64,
    /// True mid-exposure instant minus the frame's capture stamp, ms (what
    /// `serial.camera_to_imu_delay_ms` compensates on a robot). Default: 0.
    pub exposure_offset_ms: f64,
    /// More robots in the arena (`[[sim.extra_robots]]`). Default: none.
    pub extra_robots: Vec<RobotSpec>,
    /// Calibration boards standing in the arena (`[[sim.boards]]`). Default: none.
    pub boards: Vec<BoardSpec>,
    /// Power rune instead of robots: "none", "small" or "big". Default: "none".
    pub rune: RuneMode,
    /// Distance of the rune centre along base +x, metres. Default: 7.0.
    pub rune_distance_m: f64,
    /// Height of the rune centre relative to the gimbal, metres. Default: 1.0.
    pub rune_height_m: f64,
    /// Camera realism of the simulated image: noise, motion blur, glow, distractor lights.
    pub optics: OpticsConfig,
    /// The arena's true camera and mount where they differ from what the robot believes
    /// (`[sim.truth]`); unset keys: the config's own `camera.*` / `extrinsics.*`.
    pub truth: SimTruth,
}

/// `[sim.truth]`: the camera and mount the arena really renders through, where they differ
/// from the `camera.*` and `extrinsics.*` the pipeline believes (what calibration measures:
/// `hawkeye bench calibrate` runs the closed loop with a wrong belief, a calibrated one and
/// the truth). Each key unset (the default): the config's own value. The true exposure offset
/// is `sim.exposure_offset_ms`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimTruth {
    /// True focal length along x, pixels. Default: unset (`camera.fx`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fx: Option<f64>,
    /// True focal length along y, pixels. Default: unset (`camera.fy`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fy: Option<f64>,
    /// True principal point x, pixels. Default: unset (`camera.cx`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cx: Option<f64>,
    /// True principal point y, pixels. Default: unset (`camera.cy`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cy: Option<f64>,
    /// True lens distortion k1 k2 p1 p2 k3. Default: unset (`camera.distortion`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub distortion: Option<[f64; 5]>,
    /// True mount rotation, roll/pitch/yaw degrees. Default: unset
    /// (`extrinsics.rotation_rpy_deg`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotation_rpy_deg: Option<[f64; 3]>,
    /// True optical centre in the gimbal frame, metres. Default: unset
    /// (`extrinsics.translation_m`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub translation_m: Option<[f64; 3]>,
}

impl SimTruth {
    /// `cfg` with its camera intrinsics and mount replaced by the set truth keys: the
    /// configuration the arena renders through.
    pub fn applied_to(&self, cfg: &super::Config) -> super::Config {
        let mut t = cfg.clone();
        let c = &mut t.camera;
        c.fx = self.fx.unwrap_or(c.fx);
        c.fy = self.fy.unwrap_or(c.fy);
        c.cx = self.cx.unwrap_or(c.cx);
        c.cy = self.cy.unwrap_or(c.cy);
        c.distortion = self.distortion.unwrap_or(c.distortion);
        let e = &mut t.extrinsics;
        e.rotation_rpy_deg = self.rotation_rpy_deg.unwrap_or(e.rotation_rpy_deg);
        e.translation_m = self.translation_m.unwrap_or(e.translation_m);
        t
    }

    fn validate(&self) -> Result<(), Invalid> {
        for (key, v) in [("fx", self.fx), ("fy", self.fy)] {
            if let Some(f) = v {
                if !(f.is_finite() && f > 1.0) {
                    return invalid(format!("sim.truth.{key}"), format!("{f} must be > 1 px"));
                }
            }
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let arrays: [(&str, Option<&[f64]>); 5] = [
            ("cx", self.cx.as_ref().map(std::slice::from_ref)),
            ("cy", self.cy.as_ref().map(std::slice::from_ref)),
            ("distortion", self.distortion.as_ref().map(|d| &d[..])),
            (
                "rotation_rpy_deg",
                self.rotation_rpy_deg.as_ref().map(|d| &d[..]),
            ),
            ("translation_m", self.translation_m.as_ref().map(|d| &d[..])),
        ];
        for (key, v) in arrays {
            if v.is_some_and(|v| !finite(v)) {
                return invalid(format!("sim.truth.{key}"), "must be finite");
            }
        }
        Ok(())
    }
}

impl SimConfig {
    /// Muzzle speed of the simulated shooter, m/s.
    pub fn muzzle_speed_m_s(&self) -> f64 {
        self.bullet_speed_m_s
            .unwrap_or_else(|| self.ammo.muzzle_speed_m_s())
    }

    /// Drag coefficient of the simulated projectile, 1/m.
    pub fn drag_k(&self) -> f64 {
        self.drag_k_per_m
            .unwrap_or_else(|| self.ammo.drag_k_per_m())
    }

    /// Checks the `[sim]` values; `pixel_format` is the camera's (`camera.pixel_format`), which
    /// the arena's bloom depends on.
    pub(super) fn validate(&self, pixel_format: CameraPixelFormat) -> Result<(), Invalid> {
        if !(1..=5).contains(&self.label) {
            return invalid("sim.label", format!("{} must be 1..=5", self.label));
        }
        if !(self.distance_m > 0.5 && self.distance_m < 30.0) {
            return invalid(
                "sim.distance_m",
                format!("{} must be in (0.5, 30)", self.distance_m),
            );
        }
        if let Some(v) = self.bullet_speed_m_s {
            if !(v > 5.0 && v < 40.0) {
                return invalid("sim.bullet_speed_m_s", format!("{v} must be in (5, 40)"));
            }
        }
        if let Some(k) = self.drag_k_per_m {
            if !(0.0..1.0).contains(&k) {
                return invalid("sim.drag_k_per_m", format!("{k} must be in [0, 1)"));
            }
        }
        for (key, v) in [
            ("sim.armor_radius_m", self.armor_radius_m),
            ("sim.armor_radius2_m", self.armor_radius2_m),
        ] {
            if let Some(r) = v {
                if !(r > 0.05 && r < 1.0) {
                    return invalid(key, format!("{r} must be in (0.05, 1) metres"));
                }
            }
        }
        if self.spin_variation_period_s.is_nan() || self.spin_variation_period_s <= 0.05 {
            return invalid(
                "sim.spin_variation_period_s",
                format!("{} must be > 0.05 s", self.spin_variation_period_s),
            );
        }
        if !(self.maneuver_area_m > 0.0 && self.maneuver_accel_m_s2 > 0.0) {
            return invalid(
                "sim.maneuver_area_m",
                "maneuver_area_m and maneuver_accel_m_s2 must be > 0",
            );
        }
        if !self.exposure_offset_ms.is_finite() || self.exposure_offset_ms.abs() > 50.0 {
            return invalid(
                "sim.exposure_offset_ms",
                format!("{} must be within ±50 ms", self.exposure_offset_ms),
            );
        }
        for (i, robot) in self.extra_robots.iter().enumerate() {
            robot.validate(i)?;
        }
        for (i, board) in self.boards.iter().enumerate() {
            board.validate(i)?;
        }
        if !(self.rune_distance_m > 2.0 && self.rune_distance_m < 30.0) {
            return invalid(
                "sim.rune_distance_m",
                format!("{} must be in (2, 30)", self.rune_distance_m),
            );
        }
        if !(self.imu_rate_hz >= 50.0 && self.imu_rate_hz <= 5000.0) {
            return invalid(
                "sim.imu_rate_hz",
                format!("{} must be in [50, 5000]", self.imu_rate_hz),
            );
        }
        self.truth.validate()?;
        self.optics.validate(pixel_format)
    }
}

/// Camera realism of the simulated arena's renderer (`[sim.optics]`). Lens distortion, exposure
/// and pixel format are the camera's own keys (`camera.distortion`, `camera.exposure_us`,
/// `camera.pixel_format`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OpticsConfig {
    /// Read noise (Gaussian, standard deviation), grey levels; applied inside the repainted
    /// rectangles around the objects. Default: 2.0.
    pub noise_sd: f64,
    /// Shot noise: its variance is this times the signal, grey levels² per grey level (the
    /// grey levels one photo-electron makes); 0 turns it off. Default: 0.02.
    pub shot_noise: f64,
    /// Fixed-pattern noise of the background (a static per-pixel offset, standard
    /// deviation), grey levels; 0 gives a uniform background. Default: 0.0.
    pub fixed_pattern_sd: f64,
    /// Sub-exposures averaged per frame across the exposure time (`camera.exposure_us`,
    /// centred on the frame time) for motion blur; 1 renders the frame instant only.
    /// Default: 1.
    pub motion_blur_samples: u32,
    /// Number of static distractor lights (lamps, single light bars, LED strips, in the enemy
    /// colour and white) placed in the arena; 0 for none. Default: 4.
    pub distractors: u32,
    /// Growth of the light-bar halo per doubling of the exposure time beyond 2500 µs (it
    /// shrinks for shorter exposures), metres. Default: 0.004.
    pub glow_growth_m: f64,
    /// Seed of the distractor placement, the fixed pattern and the temporal noise.
    /// Default: 1.
    pub seed: u64,
    /// Lens bloom like the real armor frames' (light above grey 120 spills a few pixels past
    /// a bar's ends; `hawkeye bench detect`'s real-look scenes use 1), as a strength: 0 for
    /// none, 1 for the real frames' look, at most 4. BGR8 frames only. Default: 0.0.
    pub bloom: f64,
    /// How the number stickers are drawn: "match" (bold rounded numerals and line icons,
    /// like match stickers) or "glyph" (the 5×7 bitmap glyphs the template classifier was
    /// made for). Default: "match".
    pub sticker: StickerStyle,
    /// Stroke width of the match-style stickers relative to the nominal 1.4 cm, 0.5–1.6.
    /// Default: 1.0.
    pub sticker_weight: f64,
}

impl Default for OpticsConfig {
    fn default() -> Self {
        OpticsConfig {
            noise_sd: 2.0,
            shot_noise: 0.02,
            fixed_pattern_sd: 0.0,
            motion_blur_samples: 1,
            distractors: 4,
            glow_growth_m: 0.004,
            seed: 1,
            bloom: 0.0,
            sticker: StickerStyle::Match,
            sticker_weight: 1.0,
        }
    }
}

impl OpticsConfig {
    /// Checks the `[sim.optics]` values; bloom needs `pixel_format` (`camera.pixel_format`)
    /// BGR8.
    fn validate(&self, pixel_format: CameraPixelFormat) -> Result<(), Invalid> {
        for (key, v, hi) in [
            ("sim.optics.noise_sd", self.noise_sd, 50.0),
            ("sim.optics.shot_noise", self.shot_noise, 10.0),
            ("sim.optics.fixed_pattern_sd", self.fixed_pattern_sd, 50.0),
            ("sim.optics.glow_growth_m", self.glow_growth_m, 0.05),
            ("sim.optics.bloom", self.bloom, 4.0),
        ] {
            if !(v.is_finite() && (0.0..=hi).contains(&v)) {
                return invalid(key, format!("{v} must be in [0, {hi}]"));
            }
        }
        if self.bloom > 0.0 && pixel_format == CameraPixelFormat::BayerRg8 {
            return invalid(
                "sim.optics.bloom",
                format!(
                    "{} needs camera.pixel_format = \"bgr8\" (the arena blooms BGR8 frames \
                     only); set bloom = 0.0 for Bayer frames",
                    self.bloom
                ),
            );
        }
        if !(self.sticker_weight.is_finite() && (0.5..=1.6).contains(&self.sticker_weight)) {
            return invalid(
                "sim.optics.sticker_weight",
                format!("{} must be in [0.5, 1.6]", self.sticker_weight),
            );
        }
        if !(1..=64).contains(&self.motion_blur_samples) {
            return invalid(
                "sim.optics.motion_blur_samples",
                format!("{} must be 1..=64", self.motion_blur_samples),
            );
        }
        if self.distractors > 64 {
            return invalid(
                "sim.optics.distractors",
                format!("{} must be at most 64", self.distractors),
            );
        }
        Ok(())
    }
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            scenario: Scenario::Static,
            distance_m: 3.0,
            height_m: -0.1,
            lateral_m: 0.0,
            label: 3,
            large_plates: false,
            armor_radius_m: None,
            spin_rad_s: 6.0,
            translate_speed_m_s: 1.0,
            translate_amplitude_m: 0.6,
            enemy_color: ArmorColor::Red,
            bullet_speed_m_s: None,
            gimbal_max_rate_rad_s: 12.0,
            gimbal_time_constant_s: 0.02,
            gimbal_max_accel_rad_s2: 300.0,
            gimbal_command_latency_ms: 2.0,
            initial_yaw_deg: 4.0,
            initial_pitch_deg: 1.0,
            background: 24,
            fire_delay_ms: 5.0,
            imu_rate_hz: 1000.0,
            imu_noise_deg: 0.02,
            mcu_clock_drift_ppm: 30.0,
            drag_k_per_m: None,
            bullet_speed_sd_m_s: 0.3,
            dispersion_mrad: 1.5,
            fire_rate_hz: 10.0,
            kind: RobotKind::Standard,
            ammo: Ammo::Small,
            armor_radius2_m: None,
            armor_height2_m: None,
            spin_variation_rad_s: 0.0,
            spin_variation_period_s: 2.0,
            maneuver_accel_m_s2: 3.0,
            maneuver_area_m: 0.8,
            seed: 1,
            imu_bias_deg: [0.3, 0.1],
            imu_yaw_drift_deg_s: 0.005,
            exposure_offset_ms: 0.0,
            extra_robots: Vec::new(),
            boards: Vec::new(),
            rune: RuneMode::None,
            rune_distance_m: 7.0,
            rune_height_m: 1.0,
            optics: OpticsConfig::default(),
            truth: SimTruth::default(),
        }
    }
}
