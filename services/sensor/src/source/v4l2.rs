//! `camera.source = "v4l2"`: a UVC or other V4L2 camera through OpenCV's V4L2 backend, grabbed
//! on a thread of its own (latest frame wins).
//!
//! Set-up: pixel format (`camera.fourcc`), `camera.width` × `camera.height`, `camera.fps`,
//! manual exposure (`CAP_PROP_AUTO_EXPOSURE` = 1, V4L2's "manual"; `CAP_PROP_EXPOSURE` =
//! `camera.exposure_us` / 100, V4L2's unit of 100 µs). What the driver accepted is read back: a
//! different resolution is refused (the frame service and the intrinsics are sized to the
//! configured one), a different rate or exposure is logged.
//!
//! Capture instant: CLOCK_MONOTONIC when `grab()` returned (the frame was dequeued; decoding
//! comes after, in `retrieve()`) minus [`capture_delay_ns`]: half the exposure plus one frame
//! period for read-out and USB transfer. The remaining constant error is calibrated with
//! `serial.camera_to_imu_delay_ms`.
//!
//! A camera lost while running (unplugged, USB reset) is logged once and reopened with backoff
//! (100 ms doubling to 2 s); the MCU link keeps running meanwhile.

use super::capture::{CaptureThread, Handoff};
use super::{Capture, FrameBuffer, FrameFormat, FrameSource, Readiness, SourceError};
use crate::access::{check_access, CAMERA_GROUP};
use hawkeye_shared::clock::monotonic_ns;
use hawkeye_shared::config::CameraConfig;
use opencv::core::Mat;
use opencv::prelude::*;
use opencv::videoio::{self, VideoCapture};
use std::path::Path;

/// First reopen delay after the camera is lost, ns; doubles up to [`REOPEN_MAX_NS`].
const REOPEN_INITIAL_NS: u64 = 100_000_000;
/// Reopen delay cap, ns.
const REOPEN_MAX_NS: u64 = 2_000_000_000;
/// `CAP_PROP_AUTO_EXPOSURE` value of V4L2's manual exposure (`V4L2_EXPOSURE_MANUAL`).
const V4L2_EXPOSURE_MANUAL: f64 = 1.0;
/// Microseconds per unit of V4L2's `exposure_time_absolute` (`CAP_PROP_EXPOSURE`).
const V4L2_EXPOSURE_UNIT_US: f64 = 100.0;

/// Estimated time from the middle of a frame's exposure to `grab()` returning it, ns: half the
/// exposure (`exposure_us`, µs) plus one frame period at `fps` (sensor read-out and transfer).
pub fn capture_delay_ns(exposure_us: f64, fps: f64) -> u64 {
    let half_exposure = exposure_us.max(0.0) * 500.0;
    let transfer = if fps > 0.0 { 1e9 / fps } else { 0.0 };
    (half_exposure + transfer).round() as u64
}

/// A V4L2 camera.
pub struct V4l2Source {
    thread: CaptureThread,
    format: FrameFormat,
    exposure_us: f32,
    describe: String,
}

/// What the driver accepted.
#[derive(Debug, Clone, Copy)]
struct Accepted {
    fps: f64,
    exposure_us: f64,
}

fn open_device(cam: &CameraConfig) -> Result<(VideoCapture, Accepted), SourceError> {
    let device = cam.device.clone();
    let cap = match cam.device.parse::<i32>() {
        Ok(index) => {
            let path = format!("/dev/video{index}");
            if !Path::new(&path).exists() {
                return Err(SourceError::DeviceNotFound { device });
            }
            // OpenCV reports a refused open only as "not opened": ask the kernel first.
            check_access("camera device", Path::new(&path), CAMERA_GROUP)?;
            VideoCapture::new(index, videoio::CAP_V4L2)?
        }
        Err(_) => {
            if !Path::new(&cam.device).exists() {
                return Err(SourceError::DeviceNotFound { device });
            }
            check_access("camera device", Path::new(&cam.device), CAMERA_GROUP)?;
            VideoCapture::from_file(&cam.device, videoio::CAP_V4L2)?
        }
    };
    let mut cap = cap;
    if !cap.is_opened()? {
        return Err(SourceError::DeviceOpen {
            device,
            reason: "OpenCV's V4L2 backend did not open it".into(),
        });
    }
    let set = |cap: &mut VideoCapture, prop: i32, v: f64, what: &str| -> Result<(), SourceError> {
        if !cap.set(prop, v)? {
            tracing::warn!("camera {}: the driver refused {what} = {v}", cam.device);
        }
        Ok(())
    };
    if cam.fourcc.len() == 4 {
        let c: Vec<char> = cam.fourcc.chars().collect();
        let code = videoio::VideoWriter::fourcc(c[0], c[1], c[2], c[3])?;
        set(
            &mut cap,
            videoio::CAP_PROP_FOURCC,
            f64::from(code),
            "pixel format",
        )?;
    }
    set(
        &mut cap,
        videoio::CAP_PROP_FRAME_WIDTH,
        f64::from(cam.width),
        "width",
    )?;
    set(
        &mut cap,
        videoio::CAP_PROP_FRAME_HEIGHT,
        f64::from(cam.height),
        "height",
    )?;
    set(&mut cap, videoio::CAP_PROP_FPS, cam.fps, "fps")?;
    set(
        &mut cap,
        videoio::CAP_PROP_AUTO_EXPOSURE,
        V4L2_EXPOSURE_MANUAL,
        "manual exposure",
    )?;
    set(
        &mut cap,
        videoio::CAP_PROP_EXPOSURE,
        (cam.exposure_us / V4L2_EXPOSURE_UNIT_US).round().max(1.0),
        "exposure",
    )?;
    let got_width = cap.get(videoio::CAP_PROP_FRAME_WIDTH)?.round() as u32;
    let got_height = cap.get(videoio::CAP_PROP_FRAME_HEIGHT)?.round() as u32;
    if (got_width, got_height) != (cam.width, cam.height) {
        return Err(SourceError::ResolutionRefused {
            device,
            width: cam.width,
            height: cam.height,
            got_width,
            got_height,
        });
    }
    let fps = cap.get(videoio::CAP_PROP_FPS)?;
    let exposure_us = cap.get(videoio::CAP_PROP_EXPOSURE)? * V4L2_EXPOSURE_UNIT_US;
    if (fps - cam.fps).abs() > 0.5 {
        tracing::warn!(
            "camera {}: asked for {} fps, the driver set {fps}",
            cam.device,
            cam.fps
        );
    }
    if (exposure_us - cam.exposure_us).abs() > V4L2_EXPOSURE_UNIT_US {
        tracing::warn!(
            "camera {}: asked for {} µs exposure, the driver set {exposure_us} µs",
            cam.device,
            cam.exposure_us
        );
    }
    let fps = if fps > 0.0 { fps } else { cam.fps };
    let exposure_us = if exposure_us > 0.0 {
        exposure_us
    } else {
        cam.exposure_us
    };
    Ok((cap, Accepted { fps, exposure_us }))
}

impl V4l2Source {
    /// Opens `cam.device` and starts grabbing.
    ///
    /// # Errors
    /// [`SourceError::DeviceNotFound`] (no such device), [`SourceError::Access`] (the user is
    /// not in the device's group) and [`SourceError::ResolutionRefused`] (configuration
    /// errors); [`SourceError::DeviceOpen`] (busy, or refused for another reason) and OpenCV
    /// failures.
    pub fn open(cam: &CameraConfig) -> Result<Self, SourceError> {
        let (cap, accepted) = open_device(cam)?;
        let format = FrameFormat::bgr8(cam.width, cam.height);
        let describe = format!(
            "V4L2 camera {}, {}x{} at {} fps, exposure {} µs",
            cam.device, cam.width, cam.height, accepted.fps, accepted.exposure_us
        );
        let grabber = Grabber {
            cap: Some(cap),
            cam: cam.clone(),
            delay_ns: capture_delay_ns(accepted.exposure_us, accepted.fps),
        };
        let thread = CaptureThread::spawn(
            "v4l2-grabber",
            format!("camera {}", cam.device),
            format,
            move |h| grabber.run(h),
        )?;
        Ok(V4l2Source {
            thread,
            format,
            exposure_us: accepted.exposure_us as f32,
            describe,
        })
    }
}

impl FrameSource for V4l2Source {
    fn format(&self) -> FrameFormat {
        self.format
    }

    fn wait_ready(&mut self, until_ns: u64) -> Result<Readiness, SourceError> {
        self.thread.wait_ready(until_ns)
    }

    fn read_into(&mut self, buf: &mut FrameBuffer<'_>) -> Result<Capture, SourceError> {
        self.thread.read_into(buf, self.exposure_us)
    }

    fn describe(&self) -> String {
        self.describe.clone()
    }
}

/// The grabbing thread.
struct Grabber {
    cap: Option<VideoCapture>,
    cam: CameraConfig,
    delay_ns: u64,
}

impl Grabber {
    fn run(mut self, h: &Handoff) {
        let mut frame = Mat::default();
        let mut seq = 0u64;
        let mut backoff = REOPEN_INITIAL_NS;
        while !h.stopping() {
            let Some(cap) = self.cap.as_mut() else {
                if !h.sleep_until(monotonic_ns() + backoff) {
                    return;
                }
                match open_device(&self.cam) {
                    Ok((c, a)) => {
                        tracing::info!("camera {} is back", self.cam.device);
                        self.delay_ns = capture_delay_ns(a.exposure_us, a.fps);
                        self.cap = Some(c);
                        backoff = REOPEN_INITIAL_NS;
                    }
                    Err(e) => {
                        tracing::debug!("camera {} not reopened: {e}", self.cam.device);
                        backoff = (backoff * 2).min(REOPEN_MAX_NS);
                    }
                }
                continue;
            };
            let grabbed = cap.grab();
            let returned_ns = monotonic_ns();
            let ok = matches!(grabbed, Ok(true))
                && matches!(cap.retrieve(&mut frame, 0), Ok(true))
                && !frame.empty();
            if !ok {
                tracing::warn!(
                    "camera {} delivered no frame ({}); reopening it with backoff",
                    self.cam.device,
                    grabbed
                        .err()
                        .map_or("grab failed".into(), |e| e.to_string())
                );
                self.cap = None;
                continue;
            }
            // Lost frames while the camera was away are not counted: the sequence goes on.
            let captured_ns = returned_ns.saturating_sub(self.delay_ns);
            if !h.put(&mut frame, seq, captured_ns, false) {
                return;
            }
            seq += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_device_is_a_configuration_error_naming_it() {
        for device in ["/dev/video-hawkeye-missing", "97"] {
            let cam = CameraConfig {
                source: hawkeye_shared::config::CameraSource::V4l2,
                device: device.into(),
                ..CameraConfig::default()
            };
            let err = V4l2Source::open(&cam).err().expect("must fail");
            assert!(matches!(err, SourceError::DeviceNotFound { .. }), "{err}");
            assert!(err.is_config());
            let msg = err.to_string();
            assert!(
                msg.contains(device) && msg.contains("ls /dev/video*"),
                "{msg}"
            );
        }
    }

    #[test]
    fn capture_delay_is_half_the_exposure_plus_a_frame_period() {
        assert_eq!(capture_delay_ns(2500.0, 100.0), 1_250_000 + 10_000_000);
        assert_eq!(capture_delay_ns(0.0, 0.0), 0);
    }
}
