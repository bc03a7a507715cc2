//! The hawkeye configuration file: one TOML document shared by the supervisor and every stage.
//!
//! Every table is `deny_unknown_fields`, so a mistyped key is an error that names the key, the
//! file and the line. Every key is optional; the defaults are the embedded
//! `config/default.toml` (the simulated arena), which a unit test keeps equal to
//! [`Config::default`]. `config/README.md` lists every key.

use crate::messages::{ArmorColor, PixelFormat};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The embedded default configuration file.
pub const DEFAULT_TOML: &str = include_str!("../../config/default.toml");

/// Error loading a configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {path}: {source}")]
    Read {
        /// File path.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// The file is not valid TOML or has an unknown or mistyped key.
    #[error("invalid config file {path}: {message}")]
    Parse {
        /// File path (or `<embedded default>`).
        path: String,
        /// The parser's message: line, column, the offending key and what was expected.
        message: String,
    },
    /// A value is out of range.
    #[error("invalid config file {path}: key `{key}`: {message}")]
    Invalid {
        /// File path (or `<embedded default>`).
        path: String,
        /// Dotted key.
        key: String,
        /// What is wrong and what is allowed.
        message: String,
    },
}

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Instance name; becomes the iceoryx2 file prefix. Default: "default".
    pub instance: String,
    /// Camera model and source.
    pub camera: CameraConfig,
    /// Hand-eye extrinsic (camera pose in the gimbal frame).
    pub extrinsics: ExtrinsicsConfig,
    /// The simulated arena (used when `camera.source = "sim"`).
    pub sim: SimConfig,
    /// Armor detector.
    pub detector: DetectorConfig,
    /// Tracking and ballistics.
    pub predictor: PredictorConfig,
    /// The serial link to the gimbal MCU.
    pub serial: SerialConfig,
    /// Process supervision.
    pub supervisor: SupervisorConfig,
    /// Per-stage process settings.
    pub stages: StagesConfig,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            instance: "default".into(),
            camera: CameraConfig::default(),
            extrinsics: ExtrinsicsConfig::default(),
            sim: SimConfig::default(),
            detector: DetectorConfig::default(),
            predictor: PredictorConfig::default(),
            serial: SerialConfig::default(),
            supervisor: SupervisorConfig::default(),
            stages: StagesConfig::default(),
        }
    }
}

/// The accepted values of `camera.source`.
pub const CAMERA_SOURCES: [&str; 3] = ["sim", "v4l2", "video"];

/// Camera intrinsics, resolution and frame rate, and where the frames come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Frame source: "sim" (the simulated arena), "v4l2" (a UVC or other V4L2 camera at
    /// `device`, through OpenCV) or "video" (the file `video_path`). Default: "sim".
    pub source: String,
    /// Width in pixels. Default: 1440.
    pub width: u32,
    /// Height in pixels. Default: 1080.
    pub height: u32,
    /// Frames per second: the simulated arena's pace on absolute deadlines, the rate asked of a
    /// V4L2 camera, a video's rate when the file declares none. Default: 100.
    pub fps: f64,
    /// Focal length x, pixels. Default: 1800.
    pub fx: f64,
    /// Focal length y, pixels. Default: 1800.
    pub fy: f64,
    /// Principal point x, pixels. Default: 720.
    pub cx: f64,
    /// Principal point y, pixels. Default: 540.
    pub cy: f64,
    /// Distortion k1, k2, p1, p2, k3 (OpenCV order). Default: all 0.
    pub distortion: [f64; 5],
    /// Exposure time, microseconds; the simulated image brightness scales with it relative to
    /// 2500 µs. Default: 2500.
    pub exposure_us: f64,
    /// V4L2 camera of `source = "v4l2"`: a device path ("/dev/video0") or an index ("0").
    /// Default: "/dev/video0".
    pub device: String,
    /// Pixel format asked of the V4L2 driver as a FOURCC ("MJPG", "YUYV"), or "" for the
    /// driver's default; OpenCV converts it to BGR8. Default: "".
    pub fourcc: String,
    /// Video file of `source = "video"` (any container and codec OpenCV's FFmpeg backend
    /// reads). Default: "".
    pub video_path: String,
    /// Play the video at its own frame rate (the file's, or `fps` when the file declares none)
    /// on absolute deadlines; false: as fast as the sensor takes frames. Default: true.
    pub video_realtime: bool,
    /// Start the video again at its end; false: the sensor publishes no more frames after the
    /// last one (it says so once) and keeps serving the MCU link. Default: false.
    pub video_loop: bool,
    /// Pixel layout of the frames: "bgr8" (3 bytes per pixel) or "bayer_rg8" (1 byte per pixel,
    /// RGGB mosaic; the detector debayers). Default: "bgr8".
    pub pixel_format: CameraPixelFormat,
}

/// Pixel layout a camera delivers (the config spelling of [`PixelFormat`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraPixelFormat {
    /// 3 bytes per pixel, blue green red.
    Bgr8,
    /// 1 byte per pixel, Bayer mosaic with R G on even rows and G B on odd rows.
    BayerRg8,
}

impl CameraPixelFormat {
    /// The wire value of the frame header's `pixel_format`.
    pub fn wire(self) -> PixelFormat {
        match self {
            CameraPixelFormat::Bgr8 => PixelFormat::Bgr8,
            CameraPixelFormat::BayerRg8 => PixelFormat::BayerRg8,
        }
    }
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            source: "sim".into(),
            width: 1440,
            height: 1080,
            fps: 100.0,
            fx: 1800.0,
            fy: 1800.0,
            cx: 720.0,
            cy: 540.0,
            distortion: [0.0; 5],
            exposure_us: 2500.0,
            device: "/dev/video0".into(),
            fourcc: String::new(),
            video_path: String::new(),
            video_realtime: true,
            video_loop: false,
            pixel_format: CameraPixelFormat::Bgr8,
        }
    }
}

impl CameraConfig {
    /// Bytes of one frame without row padding (3 or 1 per pixel, see `pixel_format`).
    pub fn frame_bytes(&self) -> usize {
        self.row_bytes() * self.height as usize
    }

    /// Bytes of one frame row without padding.
    pub fn row_bytes(&self) -> usize {
        self.width as usize * self.pixel_format.wire().bytes_per_pixel() as usize
    }
}

/// Camera pose in the gimbal frame (the hand-eye result).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExtrinsicsConfig {
    /// Mounting error of the camera as roll, pitch, yaw about the gimbal axes, degrees, applied
    /// after the nominal camera-looks-along-the-barrel axes. Default: [0, 0, 0].
    pub rotation_rpy_deg: [f64; 3],
    /// Camera optical centre in the gimbal frame, metres. Default: [0.08, 0.0, 0.05].
    pub translation_m: [f64; 3],
}

impl Default for ExtrinsicsConfig {
    fn default() -> Self {
        ExtrinsicsConfig {
            rotation_rpy_deg: [0.0; 3],
            translation_m: [0.08, 0.0, 0.05],
        }
    }
}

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

/// Ammunition of the simulated shooter: sets the muzzle speed and drag unless given.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Ammo {
    /// 17 mm ball: 25 m/s, drag k = 0.019 /m.
    #[serde(rename = "17mm")]
    Small,
    /// 42 mm ball: 16 m/s, drag k = 0.009 /m.
    #[serde(rename = "42mm")]
    Large,
}

impl Ammo {
    /// Nominal muzzle speed, m/s.
    pub fn muzzle_speed_m_s(self) -> f64 {
        match self {
            Ammo::Small => 25.0,
            Ammo::Large => 16.0,
        }
    }

    /// Quadratic drag coefficient k (a = −k|v|v), 1/m.
    pub fn drag_k_per_m(self) -> f64 {
        match self {
            Ammo::Small => 0.019,
            Ammo::Large => 0.009,
        }
    }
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

/// The simulated arena.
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
    /// Ammunition: "17mm" or "42mm". Default: "17mm".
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
    /// Power rune instead of robots: "none", "small" or "big". Default: "none".
    pub rune: RuneMode,
    /// Distance of the rune centre along base +x, metres. Default: 7.0.
    pub rune_distance_m: f64,
    /// Height of the rune centre relative to the gimbal, metres. Default: 1.0.
    pub rune_height_m: f64,
    /// Camera realism of the simulated image: noise, motion blur, glow, distractor lights.
    pub optics: OpticsConfig,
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
        }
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
            rune: RuneMode::None,
            rune_distance_m: 7.0,
            rune_height_m: 1.0,
            optics: OpticsConfig::default(),
        }
    }
}

/// The classical light-bar detector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorConfig {
    /// Threshold on the enemy-colour channel that seeds light-bar blobs, 0–255 (each bar's
    /// shape is then measured on its own core, relative to its peak). Default: 100.
    pub binary_threshold: u8,
    /// Minimum mean (enemy − other) colour difference over a bar, 0–255. Default: 40.
    pub color_margin: f64,
    /// Minimum light-bar contour area, pixels. Default: 12.
    pub min_light_area_px: f64,
    /// Light-bar length/width ratio range. Default: [1.5, 20.0].
    pub light_ratio: [f64; 2],
    /// Maximum tilt of a light bar from vertical, degrees. Default: 40.
    pub max_light_tilt_deg: f64,
    /// Minimum ratio of the shorter to the longer bar of a pair. Default: 0.6 (labelled real
    /// pairs of steep plates reach 0.67; 0.7 lost them, and 0.6 admits no false pair in the
    /// arena bench or on the real frames).
    pub min_bar_length_ratio: f64,
    /// Bar-centre distance over mean bar length for small plates (2.4 head-on, 1.2 at 60° yaw).
    /// Where it overlaps the large range, a pair is tried as both sizes and the number decides.
    /// Default: [1.0, 2.7].
    pub small_center_ratio: [f64; 2],
    /// Bar-centre distance over mean bar length for large plates (4.1 head-on, 2.1 at 60° yaw,
    /// 1.4 at 70°). Default: [1.2, 5.6].
    pub large_center_ratio: [f64; 2],
    /// Maximum angle of the line joining the bar centres from horizontal, degrees. Default: 35.
    pub max_pair_angle_deg: f64,
    /// Minimum number-classifier score to accept a label, 0–1. Default: 0.55.
    pub min_label_confidence: f64,
    /// Reject labels that cannot appear on the plate's size (large: 1, 3–5, base; small: 2–7).
    /// Default: true.
    pub label_size_check: bool,
    /// Armor PnP: with the frame's gravity (from the IMU attitude), search the plate yaw with
    /// the plate's known 15° pitch instead of taking IPPE's pose (IPPE alone when false or when
    /// the frame has no attitude). Default: true.
    pub gravity_yaw_search: bool,
    /// Number classifier: "onnx" (the trained model `number_model`, run by ONNX Runtime) or
    /// "template" (correlation with the arena's glyphs). Default: "onnx".
    pub classifier: String,
    /// The ONNX number model; a relative path is looked up in the working directory, then in
    /// the hawkeye checkout the executable was built in. Default: "models/number.onnx".
    pub number_model: String,
    /// The ONNX Runtime shared library (`libonnxruntime.so.*`); empty: `ORT_DYLIB_PATH`, else
    /// the project's `.venv` (installed by `scripts/setup.sh`). `ORT_DYLIB_PATH` wins over
    /// this key. Default: "".
    pub onnxruntime_path: String,
    /// How plates are found: "classical" (light bars paired by geometry) or "keypoint" (the
    /// keypoint network `keypoint_model` finds plates and their corners, then light bars refine
    /// them). Default: "classical".
    pub backend: String,
    /// The keypoint backend's ONNX model (layout in the README), looked up as `number_model`.
    /// Default: "models/keypoint.onnx".
    pub keypoint_model: String,
    /// Keypoint backend: minimum objectness of a network detection, 0–1. Default: 0.5.
    pub keypoint_min_objectness: f64,
    /// Keypoint backend: detections whose corner boxes overlap a better one by more than this
    /// intersection-over-union are suppressed, 0–1. Default: 0.45.
    pub keypoint_nms_iou: f64,
    /// Keypoint backend: move each network corner pair onto the light bar found under it (the
    /// classical bar finder, sub-pixel ends); a plate without both bars keeps the network's
    /// corners. Default: true.
    pub keypoint_refine: bool,
    /// Keypoint backend: where the number comes from: "classifier" (the number classifier on
    /// the refined corners, as the classical backend) or "network" (the network's own class).
    /// Default: "classifier".
    pub keypoint_number: String,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        DetectorConfig {
            binary_threshold: 100,
            color_margin: 40.0,
            min_light_area_px: 12.0,
            light_ratio: [1.5, 20.0],
            max_light_tilt_deg: 40.0,
            min_bar_length_ratio: 0.6,
            small_center_ratio: [1.0, 2.7],
            large_center_ratio: [1.2, 5.6],
            max_pair_angle_deg: 35.0,
            min_label_confidence: 0.55,
            label_size_check: true,
            gravity_yaw_search: true,
            classifier: "onnx".into(),
            number_model: "models/number.onnx".into(),
            onnxruntime_path: String::new(),
            backend: "classical".into(),
            keypoint_model: "models/keypoint.onnx".into(),
            keypoint_min_objectness: 0.5,
            keypoint_nms_iou: 0.45,
            keypoint_refine: true,
            keypoint_number: "classifier".into(),
        }
    }
}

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
    /// Whole-robot EKF: white angular-acceleration density of the yaw, (rad/s²)²·s.
    /// Default: 20.0.
    pub ekf_yaw_accel_noise: f64,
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
            ekf_yaw_accel_noise: 20.0,
            measurement_depth_noise_m: 0.04,
            measurement_yaw_noise_deg: 8.0,
            nis_gate: 25.0,
            priority: vec![1, 3, 4, 5, 7, 2, 6, 8],
            priority_hysteresis: 1.0,
            dispersion_mrad: 1.5,
            fire_facing_deg: 55.0,
            rune_fire_settle_ms: 120.0,
        }
    }
}

/// The serial link to the gimbal MCU.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SerialConfig {
    /// Serial device (e.g. "/dev/ttyACM0"), or "sim": the simulated arena's MCU behind a
    /// pseudo-terminal, spoken to by the same serial code. Default: "sim".
    pub device: String,
    /// Baud rate (ignored by USB CDC devices). Default: 115200.
    pub baud: u32,
    /// Fixed delay of the camera exposure relative to the IMU clock, ms (positive: the IMU
    /// sample describing the exposure is stamped later than the exposure). Default: 0.0.
    pub camera_to_imu_delay_ms: f64,
    /// First reconnect delay after the device is lost, ms; doubles up to `reconnect_max_ms`.
    /// Default: 100.
    pub reconnect_initial_ms: u64,
    /// Reconnect delay cap, ms. Default: 2000.
    pub reconnect_max_ms: u64,
    /// Bullet speeds outside (5, this] m/s are rejected as corrupt. Default: 40.0.
    pub max_bullet_speed_m_s: f64,
}

impl Default for SerialConfig {
    fn default() -> Self {
        SerialConfig {
            device: "sim".into(),
            baud: 115_200,
            camera_to_imu_delay_ms: 0.0,
            reconnect_initial_ms: 100,
            reconnect_max_ms: 2000,
            max_bullet_speed_m_s: 40.0,
        }
    }
}

/// Process supervision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SupervisorConfig {
    /// A running stage that has not beaten for this long is killed and restarted, ms.
    /// Default: 500.
    pub heartbeat_deadline_ms: u64,
    /// How often stages beat, ms. Default: 100.
    pub heartbeat_period_ms: u64,
    /// Time a freshly started stage has for its first beat, ms. Default: 5000.
    pub startup_timeout_ms: u64,
    /// Grace between SIGTERM and SIGKILL when stopping a stage, ms. Default: 1000.
    pub stop_grace_ms: u64,
    /// First restart delay, ms; doubles per consecutive failure. Default: 100.
    pub backoff_initial_ms: u64,
    /// Restart delay cap, ms. Default: 5000.
    pub backoff_max_ms: u64,
    /// More than this many restarts within `restart_window_s` stops the pipeline with a
    /// non-zero exit. Default: 5.
    pub max_restarts: u32,
    /// Window of the restart-intensity limit, seconds. Default: 30.
    pub restart_window_s: f64,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        SupervisorConfig {
            heartbeat_deadline_ms: 500,
            heartbeat_period_ms: 100,
            startup_timeout_ms: 5000,
            stop_grace_ms: 1000,
            backoff_initial_ms: 100,
            backoff_max_ms: 5000,
            max_restarts: 5,
            restart_window_s: 30.0,
        }
    }
}

/// When a stage that exited is restarted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    /// Restart after any exit (and after a missed heartbeat).
    Always,
    /// Restart after a non-zero exit, a signal or a missed heartbeat.
    OnFailure,
    /// Never restart; the pipeline keeps running without the stage.
    Never,
}

/// Process settings of one stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StageConfig {
    /// Restart policy. Default: "always".
    pub restart: RestartPolicy,
    /// Program to run instead of the `hawkeye-<stage>` binary beside `hawkeye`. Default: "".
    pub program: String,
    /// Extra arguments. Default: [].
    pub args: Vec<String>,
}

impl Default for StageConfig {
    fn default() -> Self {
        StageConfig {
            restart: RestartPolicy::Always,
            program: String::new(),
            args: Vec::new(),
        }
    }
}

/// Process settings of the three stages.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StagesConfig {
    /// Sensor stage.
    pub sensor: StageConfig,
    /// Detector stage.
    pub detector: StageConfig,
    /// Predictor stage.
    pub predictor: StageConfig,
}

impl Config {
    /// Parses a TOML document; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Config, ConfigError> {
        let cfg: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: origin.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        cfg.validate(origin)?;
        Ok(cfg)
    }

    /// Loads `path`, or the embedded default when `None`.
    pub fn load(path: Option<&Path>) -> Result<Config, ConfigError> {
        match path {
            None => Config::from_toml_str(DEFAULT_TOML, "<embedded default>"),
            Some(p) => {
                let text = std::fs::read_to_string(p).map_err(|source| ConfigError::Read {
                    path: p.to_path_buf(),
                    source,
                })?;
                Config::from_toml_str(&text, &p.display().to_string())
            }
        }
    }

    /// The configuration as a TOML document (what the supervisor hands its stages).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let bad = |key: &str, message: String| {
            Err(ConfigError::Invalid {
                path: origin.to_string(),
                key: key.to_string(),
                message,
            })
        };
        if crate::services::validate_instance(&self.instance).is_err() {
            return bad(
                "instance",
                format!(
                    "{:?}: use 1-32 characters from [A-Za-z0-9_-]",
                    self.instance
                ),
            );
        }
        let c = &self.camera;
        if !CAMERA_SOURCES.contains(&c.source.as_str()) {
            return bad(
                "camera.source",
                format!(
                    "{:?} is not a known source; use \"sim\", \"v4l2\" or \"video\"",
                    c.source
                ),
            );
        }
        if c.source == "v4l2" && c.device.is_empty() {
            return bad(
                "camera.device",
                "must name the camera, e.g. \"/dev/video0\" or \"0\"".into(),
            );
        }
        if !(c.fourcc.is_empty() || (c.fourcc.len() == 4 && c.fourcc.is_ascii())) {
            return bad(
                "camera.fourcc",
                format!(
                    "{:?} must be 4 ASCII characters (\"MJPG\", \"YUYV\") or \"\"",
                    c.fourcc
                ),
            );
        }
        if c.source != "sim" && c.pixel_format != CameraPixelFormat::Bgr8 {
            return bad(
                "camera.pixel_format",
                format!(
                    "{:?} is only produced by the simulated camera; the {} source delivers \"bgr8\"",
                    c.pixel_format, c.source
                ),
            );
        }
        if c.source == "video" && c.video_path.is_empty() {
            return bad(
                "camera.video_path",
                "must name a video file when camera.source = \"video\"".into(),
            );
        }
        if !(c.exposure_us.is_finite() && c.exposure_us > 0.0) {
            return bad(
                "camera.exposure_us",
                format!("{} must be positive", c.exposure_us),
            );
        }
        if !(16..=8192).contains(&c.width) || !(16..=8192).contains(&c.height) {
            return bad(
                "camera.width",
                format!("{}x{} is outside 16..=8192 pixels", c.width, c.height),
            );
        }
        if !(c.fps.is_finite() && c.fps > 0.0 && c.fps <= 1000.0) {
            return bad("camera.fps", format!("{} must be in (0, 1000]", c.fps));
        }
        if !(c.fx > 0.0 && c.fy > 0.0 && c.fx.is_finite() && c.fy.is_finite()) {
            return bad("camera.fx", "focal lengths must be positive".into());
        }
        let s = &self.sim;
        if !(1..=5).contains(&s.label) {
            return bad("sim.label", format!("{} must be 1..=5", s.label));
        }
        if !(s.distance_m > 0.5 && s.distance_m < 30.0) {
            return bad(
                "sim.distance_m",
                format!("{} must be in (0.5, 30)", s.distance_m),
            );
        }
        if let Some(v) = s.bullet_speed_m_s {
            if !(v > 5.0 && v < 40.0) {
                return bad("sim.bullet_speed_m_s", format!("{v} must be in (5, 40)"));
            }
        }
        if let Some(k) = s.drag_k_per_m {
            if !(0.0..1.0).contains(&k) {
                return bad("sim.drag_k_per_m", format!("{k} must be in [0, 1)"));
            }
        }
        for (key, v) in [
            ("sim.armor_radius_m", s.armor_radius_m),
            ("sim.armor_radius2_m", s.armor_radius2_m),
        ] {
            if let Some(r) = v {
                if !(r > 0.05 && r < 1.0) {
                    return bad(key, format!("{r} must be in (0.05, 1) metres"));
                }
            }
        }
        if s.spin_variation_period_s.is_nan() || s.spin_variation_period_s <= 0.05 {
            return bad(
                "sim.spin_variation_period_s",
                format!("{} must be > 0.05 s", s.spin_variation_period_s),
            );
        }
        if !(s.maneuver_area_m > 0.0 && s.maneuver_accel_m_s2 > 0.0) {
            return bad(
                "sim.maneuver_area_m",
                "maneuver_area_m and maneuver_accel_m_s2 must be > 0".into(),
            );
        }
        if !s.exposure_offset_ms.is_finite() || s.exposure_offset_ms.abs() > 50.0 {
            return bad(
                "sim.exposure_offset_ms",
                format!("{} must be within ±50 ms", s.exposure_offset_ms),
            );
        }
        for (i, r) in s.extra_robots.iter().enumerate() {
            if !(1..=5).contains(&r.label) {
                return bad(
                    &format!("sim.extra_robots[{i}].label"),
                    format!("{} must be 1..=5", r.label),
                );
            }
            if !(r.distance_m > 0.5 && r.distance_m < 30.0) {
                return bad(
                    &format!("sim.extra_robots[{i}].distance_m"),
                    format!("{} must be in (0.5, 30)", r.distance_m),
                );
            }
        }
        if !(s.rune_distance_m > 2.0 && s.rune_distance_m < 30.0) {
            return bad(
                "sim.rune_distance_m",
                format!("{} must be in (2, 30)", s.rune_distance_m),
            );
        }
        if !(s.imu_rate_hz >= 50.0 && s.imu_rate_hz <= 5000.0) {
            return bad(
                "sim.imu_rate_hz",
                format!("{} must be in [50, 5000]", s.imu_rate_hz),
            );
        }
        if !(c.exposure_us.is_finite() && c.exposure_us > 0.0 && c.exposure_us <= 1e6) {
            return bad(
                "camera.exposure_us",
                format!("{} must be in (0, 1000000]", c.exposure_us),
            );
        }
        if !c.distortion.iter().all(|k| k.is_finite() && k.abs() < 10.0) {
            return bad(
                "camera.distortion",
                format!("{:?} must be finite and within ±10", c.distortion),
            );
        }
        let o = &s.optics;
        for (key, v, hi) in [
            ("sim.optics.noise_sd", o.noise_sd, 50.0),
            ("sim.optics.shot_noise", o.shot_noise, 10.0),
            ("sim.optics.fixed_pattern_sd", o.fixed_pattern_sd, 50.0),
            ("sim.optics.glow_growth_m", o.glow_growth_m, 0.05),
            ("sim.optics.bloom", o.bloom, 4.0),
        ] {
            if !(v.is_finite() && (0.0..=hi).contains(&v)) {
                return bad(key, format!("{v} must be in [0, {hi}]"));
            }
        }
        if o.bloom > 0.0 && c.pixel_format == CameraPixelFormat::BayerRg8 {
            return bad(
                "sim.optics.bloom",
                format!(
                    "{} needs camera.pixel_format = \"bgr8\" (the arena blooms BGR8 frames \
                     only); set bloom = 0.0 for Bayer frames",
                    o.bloom
                ),
            );
        }
        if !(1..=64).contains(&o.motion_blur_samples) {
            return bad(
                "sim.optics.motion_blur_samples",
                format!("{} must be 1..=64", o.motion_blur_samples),
            );
        }
        if o.distractors > 64 {
            return bad(
                "sim.optics.distractors",
                format!("{} must be at most 64", o.distractors),
            );
        }
        let sr = &self.serial;
        if sr.device.is_empty() {
            return bad(
                "serial.device",
                "must be \"sim\" or a device path such as /dev/ttyACM0".into(),
            );
        }
        if !sr.camera_to_imu_delay_ms.is_finite() || sr.camera_to_imu_delay_ms.abs() > 100.0 {
            return bad(
                "serial.camera_to_imu_delay_ms",
                format!("{} must be within ±100 ms", sr.camera_to_imu_delay_ms),
            );
        }
        let p = &self.predictor;
        if !(p.bullet_speed_m_s > 5.0 && p.bullet_speed_m_s < 40.0) {
            return bad(
                "predictor.bullet_speed_m_s",
                format!("{} must be in (5, 40)", p.bullet_speed_m_s),
            );
        }
        for (name, table) in [
            ("predictor.drag_17mm", &p.drag_17mm),
            ("predictor.drag_42mm", &p.drag_42mm),
        ] {
            let ok = !table.is_empty()
                && table
                    .iter()
                    .all(|[v, k]| v.is_finite() && *v >= 0.0 && k.is_finite() && *k >= 0.0)
                && table.windows(2).all(|w| w[0][0] < w[1][0]);
            if !ok {
                return bad(
                    name,
                    "must be a non-empty list of [from_speed_m_s, k] with ascending speeds and k >= 0"
                        .into(),
                );
            }
        }
        if !(0.0..=1.0).contains(&p.bullet_speed_filter) {
            return bad(
                "predictor.bullet_speed_filter",
                format!("{} must be within 0..=1", p.bullet_speed_filter),
            );
        }
        if !(p.nis_gate > 0.0 && p.spin_window_s > 0.0 && p.measurement_depth_noise_m > 0.0) {
            return bad(
                "predictor.nis_gate",
                "nis_gate, spin_window_s and measurement_depth_noise_m must be > 0".into(),
            );
        }
        if !(p.rune_fire_settle_ms >= 0.0 && p.rune_fire_settle_ms <= 5000.0) {
            return bad(
                "predictor.rune_fire_settle_ms",
                format!("{} must be within 0..=5000 ms", p.rune_fire_settle_ms),
            );
        }
        if !(p.ekf_jerk_noise >= 0.0 && p.ekf_jerk_noise.is_finite()) {
            return bad(
                "predictor.ekf_jerk_noise",
                format!(
                    "{} must be >= 0 (0 turns the acceleration states off)",
                    p.ekf_jerk_noise
                ),
            );
        }
        if !(p.ekf_accel_tau_s > 0.0 && p.ekf_accel_tau_s <= 10.0) {
            return bad(
                "predictor.ekf_accel_tau_s",
                format!("{} must be in (0, 10] seconds", p.ekf_accel_tau_s),
            );
        }
        let sv = &self.supervisor;
        if sv.heartbeat_period_ms == 0 || sv.heartbeat_deadline_ms <= sv.heartbeat_period_ms {
            return bad(
                "supervisor.heartbeat_deadline_ms",
                format!(
                    "{} must be larger than supervisor.heartbeat_period_ms ({})",
                    sv.heartbeat_deadline_ms, sv.heartbeat_period_ms
                ),
            );
        }
        if sv.backoff_initial_ms == 0 || sv.backoff_max_ms < sv.backoff_initial_ms {
            return bad(
                "supervisor.backoff_max_ms",
                "backoff_initial_ms must be > 0 and <= backoff_max_ms".into(),
            );
        }
        Ok(())
    }

    /// Process settings of a stage.
    pub fn stage(&self, stage: crate::messages::StageId) -> &StageConfig {
        use crate::messages::StageId;
        match stage {
            StageId::Sensor => &self.stages.sensor,
            StageId::Detector => &self.stages.detector,
            StageId::Predictor => &self.stages.predictor,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_default_file_equals_the_rust_defaults() {
        let parsed = Config::load(None).unwrap();
        assert_eq!(parsed, Config::default());
    }

    #[test]
    fn unknown_key_error_names_the_key_the_file_and_the_line() {
        let text = "instance = \"x\"\n[camera]\nfps = 100.0\nfsp = 3\n";
        let err = Config::from_toml_str(text, "/etc/hawkeye/robot.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("/etc/hawkeye/robot.toml"), "{err}");
        assert!(err.contains("fsp"), "{err}");
        assert!(err.contains("line 4"), "{err}");
    }

    #[test]
    fn mistyped_value_is_rejected_with_its_location() {
        let err = Config::from_toml_str("[sim]\ndistance_m = \"far\"\n", "a.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("line 2") && err.contains("a.toml"), "{err}");
    }

    #[test]
    fn out_of_range_values_name_the_key() {
        let err = Config::from_toml_str("[camera]\nfps = 0.0\n", "b.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("camera.fps"), "{err}");
        let err = Config::from_toml_str("instance = \"a b\"\n", "b.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("`instance`"), "{err}");
    }

    #[test]
    fn unknown_camera_source_names_the_key_and_the_accepted_values() {
        let err = Config::from_toml_str("[camera]\nsource = \"usb\"\n", "c.toml")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("camera.source") && err.contains("\"usb\""),
            "{err}"
        );
        for v in CAMERA_SOURCES {
            assert!(err.contains(&format!("\"{v}\"")), "{err}");
        }
        for v in CAMERA_SOURCES {
            let extra = if v == "video" {
                "video_path = \"a.avi\"\n"
            } else {
                ""
            };
            let text = format!("[camera]\nsource = \"{v}\"\n{extra}");
            assert_eq!(
                Config::from_toml_str(&text, "c.toml")
                    .unwrap()
                    .camera
                    .source,
                v
            );
        }
    }

    #[test]
    fn video_source_without_a_path_is_refused() {
        let err = Config::from_toml_str("[camera]\nsource = \"video\"\n", "d.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("camera.video_path"), "{err}");
        let err = Config::from_toml_str("[camera]\nfourcc = \"MJPEG\"\n", "d.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("camera.fourcc"), "{err}");
    }

    #[test]
    fn every_named_scenario_file_loads() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios");
        let mut names = Vec::new();
        for e in std::fs::read_dir(&dir).unwrap().flatten() {
            let cfg = Config::load(Some(&e.path())).unwrap_or_else(|err| panic!("{err}"));
            let name = e.file_name().to_string_lossy().into_owned();
            names.push((name, cfg.sim));
        }
        let get = |want: &str| {
            names
                .iter()
                .find(|(n, _)| n == want)
                .map(|(_, s)| s.clone())
                .unwrap_or_else(|| panic!("missing {want}"))
        };
        // The names later benches use, and that each describes what it says.
        assert_eq!(get("static-3m.toml").scenario, Scenario::Static);
        assert_eq!(get("translate-4m.toml").scenario, Scenario::Translate);
        let s = get("spin-7.toml");
        assert_eq!((s.scenario, s.spin_rad_s), (Scenario::Spin, 7.0));
        let s = get("spin-14.toml");
        assert_eq!((s.scenario, s.spin_rad_s), (Scenario::Spin, 14.0));
        let s = get("outpost.toml");
        assert_eq!((s.kind, s.scenario), (RobotKind::Outpost, Scenario::Spin));
        assert!((s.spin_rad_s - 0.8 * std::f64::consts::PI).abs() < 1e-5);
        assert_eq!(get("small-rune.toml").rune, RuneMode::Small);
        assert_eq!(get("big-rune.toml").rune, RuneMode::Big);
        assert_eq!(get("hero-42mm-5m.toml").muzzle_speed_m_s(), 16.0);
        assert_eq!(get("several-robots.toml").extra_robots.len(), 3);
    }

    #[test]
    fn pixel_format_and_optics_keys_parse_and_bad_values_name_their_key() {
        let cfg = Config::from_toml_str(
            "[camera]\npixel_format = \"bayer_rg8\"\n[sim.optics]\nmotion_blur_samples = 4\n",
            "c.toml",
        )
        .unwrap();
        assert_eq!(cfg.camera.pixel_format, CameraPixelFormat::BayerRg8);
        assert_eq!(cfg.camera.pixel_format.wire(), PixelFormat::BayerRg8);
        assert_eq!(cfg.camera.frame_bytes(), 1440 * 1080);
        assert_eq!(Config::default().camera.frame_bytes(), 1440 * 1080 * 3);
        assert_eq!(cfg.sim.optics.motion_blur_samples, 4);
        assert_eq!(cfg.sim.optics.noise_sd, OpticsConfig::default().noise_sd);
        let err = Config::from_toml_str("[camera]\npixel_format = \"rgb8\"\n", "c.toml")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("pixel_format") || err.contains("rgb8"),
            "{err}"
        );
        for (text, key) in [
            ("[sim.optics]\nnoise_sd = -1.0\n", "sim.optics.noise_sd"),
            (
                "[sim.optics]\nmotion_blur_samples = 0\n",
                "sim.optics.motion_blur_samples",
            ),
            (
                "[sim.optics]\ndistractors = 1000\n",
                "sim.optics.distractors",
            ),
            ("[camera]\nexposure_us = 0.0\n", "camera.exposure_us"),
            ("[sim.optics]\nbloom = 5.0\n", "sim.optics.bloom"),
            (
                "[camera]\npixel_format = \"bayer_rg8\"\n[sim.optics]\nbloom = 1.0\n",
                "sim.optics.bloom",
            ),
        ] {
            let err = Config::from_toml_str(text, "c.toml")
                .unwrap_err()
                .to_string();
            assert!(err.contains(key), "{text}: {err}");
        }
        let err = Config::from_toml_str("[sim.optics]\nnoise = 1.0\n", "c.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("noise"), "{err}");
    }

    #[test]
    fn serialised_config_parses_back_to_itself() {
        let mut c = Config::default();
        c.sim.scenario = Scenario::Spin;
        c.stages.detector.restart = RestartPolicy::Never;
        let back = Config::from_toml_str(&c.to_toml(), "roundtrip").unwrap();
        assert_eq!(back, c);
    }
}
