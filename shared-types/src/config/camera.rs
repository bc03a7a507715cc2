//! `[camera]`: the camera model and where frames come from; `[extrinsics]`: its pose on the
//! gimbal.

use super::{invalid, Invalid};
use crate::messages::PixelFormat;
use serde::{Deserialize, Serialize};

string_enum! {
    /// Where the frames come from (`camera.source`).
    pub enum CameraSource in "camera.source", a "source" {
        /// "sim": the simulated arena's camera.
        Sim = "sim",
        /// "v4l2": a UVC or other V4L2 camera at `camera.device`, through OpenCV.
        V4l2 = "v4l2",
        /// "video": the video file `camera.video_path`.
        Video = "video",
        /// "genicam": a USB3 Vision or GigE Vision camera through Aravis (`[camera.genicam]`).
        Genicam = "genicam",
    }
}

string_enum! {
    /// How a GenICam camera starts each frame (`camera.genicam.trigger`).
    pub enum GenicamTrigger in "camera.genicam.trigger", a "trigger" {
        /// "free_run": the camera runs at `camera.fps` on its own clock.
        FreeRun = "free_run",
        /// "software": the sensor triggers each frame (TriggerSoftware) at `camera.fps` on
        /// absolute CLOCK_MONOTONIC deadlines.
        Software = "software",
        /// "line": a hardware trigger on the input `camera.genicam.trigger_line`.
        Line = "line",
    }
}

string_enum! {
    /// White balance of a colour GenICam camera (`camera.genicam.white_balance`).
    pub enum GenicamWhiteBalance in "camera.genicam.white_balance", a "white balance" {
        /// "keep": what the camera has (its saved user set).
        Keep = "keep",
        /// "once": the camera balances once at start (BalanceWhiteAuto = Once).
        Once = "once",
        /// "ratios": `camera.genicam.balance_ratios` (BalanceRatio of Red, Green, Blue).
        Ratios = "ratios",
    }
}

/// `[camera.genicam]`: the GenICam camera of `camera.source = "genicam"` (USB3 Vision or
/// GigE Vision through Aravis). Its size, exposure, frame rate and pixel layout are
/// `camera.width`, `camera.height`, `camera.exposure_us`, `camera.fps` and
/// `camera.pixel_format`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GenicamConfig {
    /// Which camera: an Aravis device id (as `arv-tool-0.8` lists it, e.g.
    /// "Hikrobot-MV-CS016-10UC-00E12345678"), a serial number, a user id or a GigE camera's
    /// IP address; "" takes the first camera found. Default: "".
    pub device: String,
    /// Analog gain, dB; absent: what the camera has. Default: absent.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gain_db: Option<f64>,
    /// White balance: "keep", "once" or "ratios". Default: "keep".
    pub white_balance: GenicamWhiteBalance,
    /// Red, green, blue balance ratios for `white_balance = "ratios"`. Default: [1, 1, 1].
    pub balance_ratios: [f64; 3],
    /// Frame start: "free_run", "software" or "line". Default: "free_run".
    pub trigger: GenicamTrigger,
    /// Input line of `trigger = "line"` (the camera's TriggerSource name). Default: "Line0".
    pub trigger_line: String,
    /// GigE Vision packet size, bytes; 0 negotiates the largest the network path carries
    /// (jumbo frames where enabled). Ignored for USB3 Vision. Default: 0.
    pub packet_size: u32,
    /// USB3 Vision: asynchronous streaming (several transfers in flight; Aravis's fast path);
    /// false: Aravis's synchronous default. Ignored for GigE Vision. Default: true.
    pub usb_async: bool,
    /// Frame buffers queued to the stream (more absorb host hiccups, each is one frame of
    /// memory). Default: 8.
    pub buffers: u32,
}

impl Default for GenicamConfig {
    fn default() -> Self {
        GenicamConfig {
            device: String::new(),
            gain_db: None,
            white_balance: GenicamWhiteBalance::Keep,
            balance_ratios: [1.0; 3],
            trigger: GenicamTrigger::FreeRun,
            trigger_line: "Line0".into(),
            packet_size: 0,
            usb_async: true,
            buffers: 8,
        }
    }
}

impl GenicamConfig {
    fn validate(&self) -> Result<(), Invalid> {
        if let Some(g) = self.gain_db {
            if !(g.is_finite() && (-100.0..=100.0).contains(&g)) {
                return invalid(
                    "camera.genicam.gain_db",
                    format!("{g} must be finite, within ±100 dB"),
                );
            }
        }
        if !self
            .balance_ratios
            .iter()
            .all(|r| r.is_finite() && *r > 0.0 && *r <= 64.0)
        {
            return invalid(
                "camera.genicam.balance_ratios",
                format!("{:?} must each be in (0, 64]", self.balance_ratios),
            );
        }
        if self.trigger == GenicamTrigger::Line && self.trigger_line.is_empty() {
            return invalid(
                "camera.genicam.trigger_line",
                "must name the trigger input (e.g. \"Line0\") when trigger = \"line\"",
            );
        }
        if self.packet_size != 0 && !(576..=16384).contains(&self.packet_size) {
            return invalid(
                "camera.genicam.packet_size",
                format!(
                    "{} must be 0 (negotiate) or 576..=16384 bytes",
                    self.packet_size
                ),
            );
        }
        if !(2..=64).contains(&self.buffers) {
            return invalid(
                "camera.genicam.buffers",
                format!("{} must be in 2..=64", self.buffers),
            );
        }
        Ok(())
    }
}

/// Camera intrinsics, resolution and frame rate, and where the frames come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Frame source: "sim" (the simulated arena), "v4l2" (a UVC or other V4L2 camera at
    /// `device`, through OpenCV), "video" (the file `video_path`) or "genicam" (a USB3 Vision
    /// or GigE Vision camera through Aravis, `[camera.genicam]`). Default: "sim".
    pub source: CameraSource,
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
    /// RGGB mosaic; the detector debayers); a GenICam camera also "bayer_bg8", "bayer_gr8",
    /// "bayer_gb8", "mono8" and "rgb8" (sent on as BGR8). Default: "bgr8".
    pub pixel_format: CameraPixelFormat,
    /// The GenICam camera of `source = "genicam"`.
    pub genicam: GenicamConfig,
}

/// Pixel layout a camera delivers (the config spelling of [`PixelFormat`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraPixelFormat {
    /// 3 bytes per pixel, blue green red.
    Bgr8,
    /// 1 byte per pixel, Bayer mosaic with R G on even rows and G B on odd rows.
    BayerRg8,
    /// 1 byte per pixel, Bayer mosaic with B G on even rows and G R on odd rows.
    BayerBg8,
    /// 1 byte per pixel, Bayer mosaic with G R on even rows and B G on odd rows.
    BayerGr8,
    /// 1 byte per pixel, Bayer mosaic with G B on even rows and R G on odd rows.
    BayerGb8,
    /// 1 byte per pixel, grey (the detector cannot tell colours in it).
    Mono8,
    /// 3 bytes per pixel, red green blue as the camera sends it; the source reorders it into
    /// BGR8 as it copies the frame, so the wire layout is BGR8.
    Rgb8,
}

impl CameraPixelFormat {
    /// The wire value of the frame header's `pixel_format`.
    pub fn wire(self) -> PixelFormat {
        match self {
            CameraPixelFormat::Bgr8 => PixelFormat::Bgr8,
            CameraPixelFormat::BayerRg8 => PixelFormat::BayerRg8,
            CameraPixelFormat::BayerBg8 => PixelFormat::BayerBg8,
            CameraPixelFormat::BayerGr8 => PixelFormat::BayerGr8,
            CameraPixelFormat::BayerGb8 => PixelFormat::BayerGb8,
            CameraPixelFormat::Mono8 => PixelFormat::Mono8,
            CameraPixelFormat::Rgb8 => PixelFormat::Bgr8,
        }
    }

    /// The value as the config file spells it ("bgr8", "bayer_rg8", ...).
    pub fn as_str(self) -> &'static str {
        match self {
            CameraPixelFormat::Bgr8 => "bgr8",
            CameraPixelFormat::BayerRg8 => "bayer_rg8",
            CameraPixelFormat::BayerBg8 => "bayer_bg8",
            CameraPixelFormat::BayerGr8 => "bayer_gr8",
            CameraPixelFormat::BayerGb8 => "bayer_gb8",
            CameraPixelFormat::Mono8 => "mono8",
            CameraPixelFormat::Rgb8 => "rgb8",
        }
    }

    /// The GenICam PixelFormat names of this layout, preferred first (the SFNC name, then the
    /// older "…Packed" one).
    pub fn genicam_names(self) -> &'static [&'static str] {
        match self {
            CameraPixelFormat::Bgr8 => &["BGR8", "BGR8Packed"],
            CameraPixelFormat::Rgb8 => &["RGB8", "RGB8Packed"],
            CameraPixelFormat::BayerRg8 => &["BayerRG8"],
            CameraPixelFormat::BayerBg8 => &["BayerBG8"],
            CameraPixelFormat::BayerGr8 => &["BayerGR8"],
            CameraPixelFormat::BayerGb8 => &["BayerGB8"],
            CameraPixelFormat::Mono8 => &["Mono8"],
        }
    }
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            source: CameraSource::Sim,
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
            genicam: GenicamConfig::default(),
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

impl CameraConfig {
    /// Checks the `[camera]` values.
    pub(super) fn validate(&self) -> Result<(), Invalid> {
        if self.source == CameraSource::V4l2 && self.device.is_empty() {
            return invalid(
                "camera.device",
                "must name the camera, e.g. \"/dev/video0\" or \"0\"",
            );
        }
        if !(self.fourcc.is_empty() || (self.fourcc.len() == 4 && self.fourcc.is_ascii())) {
            return invalid(
                "camera.fourcc",
                format!(
                    "{:?} must be 4 ASCII characters (\"MJPG\", \"YUYV\") or \"\"",
                    self.fourcc
                ),
            );
        }
        let sim_formats = [CameraPixelFormat::Bgr8, CameraPixelFormat::BayerRg8];
        match self.source {
            CameraSource::Genicam => {}
            CameraSource::Sim if !sim_formats.contains(&self.pixel_format) => {
                return invalid(
                    "camera.pixel_format",
                    format!(
                        "{:?} is not rendered by the simulated camera: use \"bgr8\" or \"bayer_rg8\"",
                        self.pixel_format
                    ),
                );
            }
            CameraSource::Sim => {}
            _ if self.pixel_format != CameraPixelFormat::Bgr8 => {
                return invalid(
                    "camera.pixel_format",
                    format!(
                        "{:?} is only produced by the simulated or a GenICam camera; the {} \
                         source delivers \"bgr8\"",
                        self.pixel_format, self.source
                    ),
                );
            }
            _ => {}
        }
        self.genicam.validate()?;
        if self.source == CameraSource::Video && self.video_path.is_empty() {
            return invalid(
                "camera.video_path",
                "must name a video file when camera.source = \"video\"",
            );
        }
        if !(self.exposure_us.is_finite() && self.exposure_us > 0.0) {
            return invalid(
                "camera.exposure_us",
                format!("{} must be positive", self.exposure_us),
            );
        }
        if !(16..=8192).contains(&self.width) || !(16..=8192).contains(&self.height) {
            return invalid(
                "camera.width",
                format!("{}x{} is outside 16..=8192 pixels", self.width, self.height),
            );
        }
        if !(self.fps.is_finite() && self.fps > 0.0 && self.fps <= 1000.0) {
            return invalid("camera.fps", format!("{} must be in (0, 1000]", self.fps));
        }
        if !(self.fx > 0.0 && self.fy > 0.0 && self.fx.is_finite() && self.fy.is_finite()) {
            return invalid("camera.fx", "focal lengths must be positive");
        }
        if self.exposure_us > 1e6 {
            return invalid(
                "camera.exposure_us",
                format!("{} must be in (0, 1000000]", self.exposure_us),
            );
        }
        if !self
            .distortion
            .iter()
            .all(|k| k.is_finite() && k.abs() < 10.0)
        {
            return invalid(
                "camera.distortion",
                format!("{:?} must be finite and within ±10", self.distortion),
            );
        }
        Ok(())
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
