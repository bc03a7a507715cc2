//! Camera sources: where the sensor's frames come from.
//!
//! A [`FrameSource`] delivers frames of a fixed [`FrameFormat`] straight into the buffer the
//! sensor hands it, which is the loaned shared-memory sample that is then published: a source
//! that can (the simulated arena, a vendor SDK that DMAs into caller memory) writes the pixels
//! there directly; the OpenCV sources copy their decoded frame in once. Waiting is bounded
//! ([`FrameSource::wait_ready`] never blocks past the instant it is given), so the sensor's
//! 1 kHz MCU link cycle keeps running between frames.
//!
//! Implementations: [`SimSource`] (`camera.source = "sim"`), [`V4l2Source`] (`"v4l2"`),
//! [`VideoSource`] (`"video"`), [`GenicamSource`] (`"genicam"`: USB3 Vision and GigE Vision
//! cameras through Aravis). [`open`] picks one from the configuration. A vendor SDK backend
//! (Hikrobot MVS, Daheng Galaxy) is one more type implementing [`FrameSource`] and one more arm
//! in [`open`]; the sensor stage does not change.
//!
//! Times are CLOCK_MONOTONIC nanoseconds ([`hawkeye_shared::clock`]); the capture instant of a
//! frame is the middle of its exposure as well as the source can tell.

mod capture;
mod genicam;
mod sim;
mod v4l2;
mod video;

pub use genicam::{enable_fake_interface, silence_ns, GenicamSource, TimestampMap};
pub use sim::SimSource;
pub use v4l2::{capture_delay_ns, V4l2Source};
pub use video::{pace, Pace, VideoSource};

use hawkeye_shared::config::CameraSource;
use hawkeye_shared::messages::PixelFormat;
use hawkeye_shared::Config;
use std::mem::MaybeUninit;
use std::path::PathBuf;

/// Layout of the frames a source delivers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameFormat {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Pixel layout.
    pub pixel_format: PixelFormat,
    /// Bytes from the start of one row to the next (at least `width` × bytes per pixel).
    pub stride: u32,
}

impl FrameFormat {
    /// Tightly packed BGR8 rows of `width` × `height` pixels.
    pub fn bgr8(width: u32, height: u32) -> Self {
        FrameFormat {
            width,
            height,
            pixel_format: PixelFormat::Bgr8,
            stride: width * PixelFormat::Bgr8.bytes_per_pixel(),
        }
    }

    /// Tight rows in the layout `camera.pixel_format` asks for.
    pub fn of_camera(cam: &hawkeye_shared::config::CameraConfig) -> Self {
        FrameFormat {
            width: cam.width,
            height: cam.height,
            pixel_format: cam.pixel_format.wire(),
            stride: cam.row_bytes() as u32,
        }
    }

    /// Bytes of one frame: `height` × `stride`.
    pub fn frame_bytes(&self) -> usize {
        self.height as usize * self.stride as usize
    }
}

/// What [`FrameSource::wait_ready`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Readiness {
    /// A frame is ready: [`FrameSource::read_into`] delivers it.
    Ready,
    /// No frame yet; ask again (the instant given has passed, or nearly).
    Pending,
    /// The source has ended (a video file without `camera.video_loop`) and delivers no more.
    Ended,
}

/// One delivered frame's metadata.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capture {
    /// Sequence number; consecutive frames differ by 1, so a gap means frames were lost.
    pub seq: u64,
    /// Frames lost just before this one (the source's buffer overflowed, or a video played in
    /// real time fell behind); `seq` skipped as many numbers.
    pub skipped: u64,
    /// Capture instant (middle of the exposure), CLOCK_MONOTONIC nanoseconds.
    pub captured_ns: u64,
    /// Exposure time, microseconds (0 when the source cannot tell, e.g. a video file).
    pub exposure_us: f32,
    /// When the frame's bytes were whole in host memory (the camera's buffer popped, the
    /// grab returned, the arena's render done), CLOCK_MONOTONIC nanoseconds: from here to its
    /// publication is the sensor's own cost.
    pub received_ns: u64,
}

/// How a source's camera is doing, for the sensor's counters (`hawkeye status`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SourceHealth {
    /// The camera is there and streaming (false while a GenICam camera is waited for).
    pub connected: bool,
    /// Frames the camera sent that arrived incomplete (lost packets, timeout) and were dropped,
    /// since the source opened.
    pub incomplete: u64,
    /// GigE Vision packets that never arrived (even after resend requests), since the source
    /// opened.
    pub lost_packets: u64,
}

impl Default for SourceHealth {
    fn default() -> Self {
        SourceHealth {
            connected: true,
            incomplete: 0,
            lost_packets: 0,
        }
    }
}

/// A camera: delivers frames of a fixed format, each stamped at capture.
///
/// The sensor calls [`wait_ready`](FrameSource::wait_ready) with the next instant its MCU link
/// must be served; when it answers [`Readiness::Ready`] the sensor loans a shared-memory sample
/// of [`FrameFormat::frame_bytes`] bytes and calls [`read_into`](FrameSource::read_into) with it.
pub trait FrameSource {
    /// Layout of every frame; constant for the life of the source.
    fn format(&self) -> FrameFormat;

    /// Waits until a frame is ready, the source has ended, or CLOCK_MONOTONIC reaches
    /// `until_ns`, whichever comes first; never blocks past `until_ns` by more than a scheduler
    /// wake-up.
    ///
    /// # Errors
    /// The source failed for good (e.g. a video that cannot be decoded past some frame).
    fn wait_ready(&mut self, until_ns: u64) -> Result<Readiness, SourceError>;

    /// Writes the ready frame into `buf` ([`FrameFormat::frame_bytes`] bytes, normally a loaned
    /// shared-memory sample that may hold an older frame or uninitialised memory) and returns
    /// its metadata. On success every byte of `buf` is initialised (see [`FrameBuffer`]).
    ///
    /// # Errors
    /// [`SourceError::NotReady`] when no frame is ready; a frame of the wrong size or layout;
    /// a source-specific failure.
    fn read_into(&mut self, buf: &mut FrameBuffer<'_>) -> Result<Capture, SourceError>;

    /// One line for the log: what is captured, how.
    fn describe(&self) -> String;

    /// Ground truth of the frame last read (`frame_seq` and `captured_ns` left to the caller);
    /// only the simulated arena knows it.
    fn truth(&self) -> Option<hawkeye_shared::messages::Truth> {
        None
    }

    /// Whether the camera is there, and the incomplete frames it sent; a source that cannot
    /// lose its camera is always connected.
    fn health(&self) -> SourceHealth {
        SourceHealth::default()
    }
}

/// The memory a frame is delivered into (the loaned shared-memory sample), tracking whether the
/// source initialised all of it, so the sensor can publish it without reading uninitialised
/// bytes.
pub struct FrameBuffer<'a> {
    bytes: &'a mut [MaybeUninit<u8>],
    initialised: bool,
}

impl<'a> FrameBuffer<'a> {
    /// Wraps possibly uninitialised memory.
    pub fn new(bytes: &'a mut [MaybeUninit<u8>]) -> Self {
        FrameBuffer {
            bytes,
            initialised: false,
        }
    }

    /// Wraps initialised memory.
    pub fn from_init(bytes: &'a mut [u8]) -> Self {
        let len = bytes.len();
        // SAFETY: u8 and MaybeUninit<u8> have the same layout, and the memory is initialised;
        // the slice is only written through with initialised bytes.
        let bytes = unsafe {
            std::slice::from_raw_parts_mut(bytes.as_mut_ptr().cast::<MaybeUninit<u8>>(), len)
        };
        FrameBuffer {
            bytes,
            initialised: true,
        }
    }

    /// Length in bytes.
    pub fn len(&self) -> usize {
        self.bytes.len()
    }

    /// True for a zero-length buffer.
    pub fn is_empty(&self) -> bool {
        self.bytes.is_empty()
    }

    /// Address of the first byte (identifies a shared-memory chunk across loans).
    pub fn addr(&self) -> usize {
        self.bytes.as_ptr() as usize
    }

    /// True once every byte has been written (or was known to be initialised).
    pub fn is_initialised(&self) -> bool {
        self.initialised
    }

    /// Copies `src`, which must be exactly [`len`](Self::len) bytes, into the buffer.
    ///
    /// # Errors
    /// [`SourceError::BufferSize`] when the lengths differ.
    pub fn copy_from(&mut self, src: &[u8]) -> Result<(), SourceError> {
        if src.len() != self.bytes.len() {
            return Err(SourceError::BufferSize {
                needed: src.len(),
                got: self.bytes.len(),
            });
        }
        // SAFETY: both ranges are `src.len()` bytes, the destination is exclusively borrowed
        // (so they cannot overlap), and MaybeUninit<u8> has the layout of u8.
        unsafe {
            std::ptr::copy_nonoverlapping(
                src.as_ptr(),
                self.bytes.as_mut_ptr().cast::<u8>(),
                src.len(),
            );
        }
        self.initialised = true;
        Ok(())
    }

    /// Sets every byte to `value` and returns the now initialised bytes.
    pub fn fill(&mut self, value: u8) -> &mut [u8] {
        for b in self.bytes.iter_mut() {
            b.write(value);
        }
        self.initialised = true;
        // SAFETY: every byte was written just now.
        unsafe { self.assume_init() }
    }

    /// The raw memory, for a source that writes it by other means (a vendor SDK's DMA); call
    /// [`assume_init`](Self::assume_init) once every byte is written.
    pub fn uninit_mut(&mut self) -> &mut [MaybeUninit<u8>] {
        self.bytes
    }

    /// The bytes, declared initialised.
    ///
    /// # Safety
    /// Every byte must be initialised: written through this buffer, by a device into this
    /// memory, or earlier into the same shared-memory chunk (iceoryx2 hands a chunk back with
    /// the bytes it held).
    pub unsafe fn assume_init(&mut self) -> &mut [u8] {
        self.initialised = true;
        // SAFETY: the caller guarantees every byte is initialised; the layouts are equal.
        unsafe {
            std::slice::from_raw_parts_mut(self.bytes.as_mut_ptr().cast::<u8>(), self.bytes.len())
        }
    }
}

/// Why a camera source cannot open or deliver. [`SourceError::is_config`] tells a configuration
/// problem (restarting cannot help: fix the config or plug the camera in) from a run-time one.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// `camera.device` names no device.
    #[error(
        "camera device {device} does not exist: check the camera is plugged in (ls /dev/video*) \
         or set camera.device"
    )]
    DeviceNotFound {
        /// The configured device.
        device: String,
    },
    /// The stage's user may not open the device (not in its group).
    #[error(transparent)]
    Access(#[from] crate::access::DeviceAccessError),
    /// The device exists but OpenCV's V4L2 backend cannot open it.
    #[error(
        "cannot open camera device {device} with V4L2: {reason}; check that no other program \
         uses it and that you may read it (group video)"
    )]
    DeviceOpen {
        /// The configured device.
        device: String,
        /// What failed.
        reason: String,
    },
    /// The camera does not deliver the configured resolution.
    #[error(
        "camera {device} delivers {got_width}x{got_height}, not camera.width x camera.height = \
         {width}x{height}: set them (and the intrinsics) to a mode the camera supports \
         (v4l2-ctl -d {device} --list-formats-ext)"
    )]
    ResolutionRefused {
        /// The configured device.
        device: String,
        /// Configured width, pixels.
        width: u32,
        /// Configured height, pixels.
        height: u32,
        /// Width the driver accepted, pixels.
        got_width: u32,
        /// Height the driver accepted, pixels.
        got_height: u32,
    },
    /// `camera.video_path` names no file.
    #[error("video file {path} does not exist: set camera.video_path to an existing file")]
    VideoNotFound {
        /// The configured path.
        path: PathBuf,
    },
    /// The file exists but cannot be decoded.
    #[error(
        "cannot play video file {path}: {reason}; use a file OpenCV's FFmpeg backend reads \
         (e.g. MJPG or H.264 in .avi/.mp4/.mkv)"
    )]
    VideoUnreadable {
        /// The configured path.
        path: PathBuf,
        /// What failed.
        reason: String,
    },
    /// The video's frames are not `camera.width` × `camera.height`.
    #[error(
        "video file {path} is {got_width}x{got_height}, not camera.width x camera.height = \
         {width}x{height}: set them (and the intrinsics) to the video's size"
    )]
    VideoSize {
        /// The configured path.
        path: PathBuf,
        /// Configured width, pixels.
        width: u32,
        /// Configured height, pixels.
        height: u32,
        /// Width of the video, pixels.
        got_width: u32,
        /// Height of the video, pixels.
        got_height: u32,
    },
    /// `camera.source = "sim"` but no arena camera was built (a bug in the sensor's set-up).
    #[error("camera.source = \"sim\" needs the simulated arena, which was not built")]
    ArenaMissing,
    /// A delivered frame does not have the source's format (size changed, not 8-bit BGR).
    #[error("{what} delivered a {got} frame, expected {expected}")]
    FrameLayout {
        /// The source.
        what: String,
        /// What arrived (size, OpenCV type).
        got: String,
        /// What the format says.
        expected: String,
    },
    /// The buffer handed to the source is not one frame long (a caller bug).
    #[error("frame buffer is {got} bytes, a frame needs {needed}")]
    BufferSize {
        /// Bytes of one frame.
        needed: usize,
        /// Bytes of the buffer.
        got: usize,
    },
    /// `read_into` was called with no frame ready (a caller bug).
    #[error("no frame is ready")]
    NotReady,
    /// The source's capture thread is gone.
    #[error("the capture thread of {0} has stopped")]
    ThreadGone(String),
    /// An OpenCV call failed.
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
    /// No GenICam camera answers to `camera.genicam.device` (yet): the sensor waits for it.
    #[error(
        "no GenICam camera {device} found ({reason}): check it is plugged in and powered \
         (arv-tool-0.8 lists the cameras Aravis sees), or set camera.genicam.device"
    )]
    GenicamNotFound {
        /// The configured device ("(first camera)" when empty).
        device: String,
        /// What Aravis said.
        reason: String,
    },
    /// The GenICam camera refuses a configured value.
    #[error("camera {device} refuses {key} = {value}; it accepts {allowed}")]
    Rejected {
        /// The camera.
        device: String,
        /// The configuration key.
        key: String,
        /// The configured value.
        value: String,
        /// What the camera allows (its range, its list, or why nothing).
        allowed: String,
    },
    /// An Aravis call on an open GenICam camera failed.
    #[error("camera {device}: {what} failed: {reason}")]
    Genicam {
        /// The camera.
        device: String,
        /// The step.
        what: String,
        /// What Aravis said.
        reason: String,
    },
}

impl SourceError {
    /// True for errors of the configuration or the setup (a missing device or file, a device
    /// the user may not open, a refused resolution, an undecodable file): restarting the sensor
    /// cannot help, so the sensor exits with code 2 and the supervisor stops.
    pub fn is_config(&self) -> bool {
        matches!(
            self,
            SourceError::DeviceNotFound { .. }
                | SourceError::Access(_)
                | SourceError::ResolutionRefused { .. }
                | SourceError::VideoNotFound { .. }
                | SourceError::VideoUnreadable { .. }
                | SourceError::VideoSize { .. }
                | SourceError::Rejected { .. }
        )
    }
}

/// Opens the source `cfg.camera.source` names. The simulated arena's camera is built with the
/// rest of the simulation ([`crate::simulated::Simulated`]) and handed in as `arena`; the other
/// sources ignore it.
///
/// # Errors
/// What [`V4l2Source::open`], [`VideoSource::open`] or [`GenicamSource::open`] return;
/// [`SourceError::ArenaMissing`] for `"sim"` without the arena's camera.
pub fn open(cfg: &Config, arena: Option<SimSource>) -> Result<Box<dyn FrameSource>, SourceError> {
    match cfg.camera.source {
        CameraSource::Sim => Ok(Box::new(arena.ok_or(SourceError::ArenaMissing)?)),
        CameraSource::V4l2 => Ok(Box::new(V4l2Source::open(&cfg.camera)?)),
        CameraSource::Video => Ok(Box::new(VideoSource::open(&cfg.camera)?)),
        CameraSource::Genicam => Ok(Box::new(GenicamSource::open(&cfg.camera)?)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_buffer_knows_when_every_byte_is_written() {
        let mut mem = vec![MaybeUninit::<u8>::uninit(); 12];
        let mut b = FrameBuffer::new(&mut mem);
        assert!(!b.is_initialised());
        assert!(matches!(
            b.copy_from(&[1; 11]),
            Err(SourceError::BufferSize {
                needed: 11,
                got: 12
            })
        ));
        assert!(!b.is_initialised());
        b.copy_from(&[7; 12]).unwrap();
        assert!(b.is_initialised());
        // SAFETY: copied above.
        assert_eq!(unsafe { b.assume_init() }, &[7; 12]);
        let mut mem = vec![MaybeUninit::<u8>::uninit(); 4];
        let mut b = FrameBuffer::new(&mut mem);
        assert_eq!(b.fill(24), &[24; 4]);
        assert!(b.is_initialised());
    }

    #[test]
    fn missing_devices_and_files_are_configuration_errors() {
        assert!(SourceError::DeviceNotFound {
            device: "/dev/video9".into()
        }
        .is_config());
        assert!(SourceError::VideoNotFound { path: "a".into() }.is_config());
        let denied = crate::access::access_error(
            std::io::ErrorKind::PermissionDenied,
            "camera device",
            std::path::Path::new("/dev/video0"),
            crate::access::CAMERA_GROUP,
        )
        .unwrap();
        assert!(SourceError::Access(denied).is_config());
        assert!(!SourceError::NotReady.is_config());
        assert!(!SourceError::ThreadGone("x".into()).is_config());
        let msg = SourceError::VideoNotFound {
            path: "/tmp/none.avi".into(),
        }
        .to_string();
        assert!(
            msg.contains("/tmp/none.avi") && msg.contains("camera.video_path"),
            "{msg}"
        );
    }

    #[test]
    fn bgr8_format_is_packed() {
        let f = FrameFormat::bgr8(1440, 1080);
        assert_eq!(f.stride, 4320);
        assert_eq!(f.frame_bytes(), 4_665_600);
    }
}
