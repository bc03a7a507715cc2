//! `camera.source = "video"`: a video file played through the pipeline, decoded by OpenCV on a
//! thread of its own.
//!
//! Real time (`camera.video_realtime = true`): frame `k` of the playback (counted across loops)
//! is due at `start + k · period`, on absolute deadlines, the period from the file's frame rate
//! (`camera.fps` when the file declares none); its capture instant is its deadline. A frame the
//! sensor did not take before the next was decoded is replaced (latest wins, as with a camera),
//! and when decoding falls more than [`LATE_FRAMES`] periods behind, frames are decoded and
//! dropped until playback is on time again: both show as gaps in the frame sequence.
//!
//! As fast as possible (`false`): the decoder waits until the sensor took the previous frame, so
//! the sensor publishes every frame of the file, each stamped when it was handed over.
//!
//! At the end of the file: with `camera.video_loop` playback starts again (the sequence goes on);
//! without, the source reports [`Readiness::Ended`] once the last frame was taken, and the sensor
//! keeps running its MCU link without publishing frames.

use super::capture::{CaptureThread, Handoff};
use super::{Capture, FrameBuffer, FrameFormat, FrameSource, Readiness, SourceError};
use hawkeye_shared::clock::monotonic_ns;
use hawkeye_shared::config::CameraConfig;
use opencv::core::Mat;
use opencv::prelude::*;
use opencv::videoio::{self, VideoCapture};
use std::path::{Path, PathBuf};

/// Frame periods a real-time playback may lag behind its deadlines before frames are dropped.
pub const LATE_FRAMES: u64 = 2;

/// What a real-time playback does with the frame it just decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pace {
    /// Hand it over at this CLOCK_MONOTONIC instant (its deadline, still ahead), ns.
    WaitUntil(u64),
    /// Hand it over now; its deadline (the capture instant) has passed by at most
    /// [`LATE_FRAMES`] periods.
    Late(u64),
    /// Drop it: playback is more than [`LATE_FRAMES`] periods behind.
    Drop,
}

/// Pacing decision for frame `index` of a real-time playback that started at `start_ns` with
/// `period_ns` between frames, at CLOCK_MONOTONIC `now_ns` (all nanoseconds).
pub fn pace(start_ns: u64, period_ns: u64, index: u64, now_ns: u64) -> Pace {
    let due = start_ns + index * period_ns;
    if now_ns < due {
        Pace::WaitUntil(due)
    } else if now_ns - due <= LATE_FRAMES * period_ns {
        Pace::Late(due)
    } else {
        Pace::Drop
    }
}

/// A video file as a camera.
pub struct VideoSource {
    thread: CaptureThread,
    format: FrameFormat,
    describe: String,
}

fn open_capture(path: &Path) -> Result<VideoCapture, SourceError> {
    let unreadable = |reason: String| SourceError::VideoUnreadable {
        path: path.to_path_buf(),
        reason,
    };
    let name = path
        .to_str()
        .ok_or_else(|| unreadable("the path is not UTF-8".into()))?;
    // FFmpeg first (every common container), then OpenCV's own MJPEG-in-AVI reader.
    for api in [videoio::CAP_FFMPEG, videoio::CAP_OPENCV_MJPEG] {
        let cap = VideoCapture::from_file(name, api)?;
        if cap.is_opened()? {
            return Ok(cap);
        }
    }
    Err(unreadable("OpenCV cannot open it".into()))
}

impl VideoSource {
    /// Opens `cam.video_path` and starts decoding.
    ///
    /// # Errors
    /// [`SourceError::VideoNotFound`] (no such file), [`SourceError::VideoUnreadable`] (OpenCV
    /// cannot decode it or it has no frame), [`SourceError::VideoSize`] (its size is not
    /// `cam.width` × `cam.height`): all configuration errors.
    pub fn open(cam: &CameraConfig) -> Result<Self, SourceError> {
        let path = PathBuf::from(&cam.video_path);
        if !path.is_file() {
            return Err(SourceError::VideoNotFound { path });
        }
        let mut cap = open_capture(&path)?;
        // Decode the first frame now, so a file without frames or of the wrong size is refused
        // before the sensor starts.
        let mut first = Mat::default();
        if !cap.read(&mut first)? || first.empty() {
            return Err(SourceError::VideoUnreadable {
                path,
                reason: "it has no frame".into(),
            });
        }
        if first.cols() != cam.width as i32 || first.rows() != cam.height as i32 {
            return Err(SourceError::VideoSize {
                path,
                width: cam.width,
                height: cam.height,
                got_width: first.cols() as u32,
                got_height: first.rows() as u32,
            });
        }
        let file_fps = cap.get(videoio::CAP_PROP_FPS)?;
        let fps = if file_fps.is_finite() && file_fps > 0.0 && file_fps <= 1000.0 {
            file_fps
        } else {
            cam.fps
        };
        let format = FrameFormat::bgr8(cam.width, cam.height);
        let describe = format!(
            "video file {}, {}x{}, {}, {}",
            path.display(),
            cam.width,
            cam.height,
            if cam.video_realtime {
                format!("real time at {fps:.3} fps")
            } else {
                "as fast as the sensor takes frames".into()
            },
            if cam.video_loop {
                "looped"
            } else {
                "played once"
            }
        );
        let player = Player {
            cap,
            path: path.clone(),
            first: Some(first),
            realtime: cam.video_realtime,
            looped: cam.video_loop,
            period_ns: (1e9 / fps).round().max(1.0) as u64,
        };
        let thread = CaptureThread::spawn(
            "video-decoder",
            format!("video file {}", path.display()),
            format,
            move |h| player.run(h),
        )?;
        Ok(VideoSource {
            thread,
            format,
            describe,
        })
    }

    /// True once the file has ended (no loop) and its last frame was taken.
    #[cfg(test)]
    fn finished(&self) -> bool {
        self.thread.finished()
    }
}

impl FrameSource for VideoSource {
    fn format(&self) -> FrameFormat {
        self.format
    }

    fn wait_ready(&mut self, until_ns: u64) -> Result<Readiness, SourceError> {
        self.thread.wait_ready(until_ns)
    }

    fn read_into(&mut self, buf: &mut FrameBuffer<'_>) -> Result<Capture, SourceError> {
        self.thread.read_into(buf, 0.0)
    }

    fn describe(&self) -> String {
        self.describe.clone()
    }
}

/// The decoding thread.
struct Player {
    cap: VideoCapture,
    path: PathBuf,
    first: Option<Mat>,
    realtime: bool,
    looped: bool,
    period_ns: u64,
}

impl Player {
    fn run(mut self, h: &Handoff) {
        let mut frame = self.first.take().unwrap_or_default();
        let mut have = !frame.empty();
        let mut seq = 0u64;
        let mut in_pass = u64::from(have);
        let mut start_ns = None;
        while !h.stopping() {
            if !have {
                match self.cap.read(&mut frame) {
                    Ok(true) if !frame.empty() => {
                        in_pass += 1;
                    }
                    Ok(_) => {
                        if !self.looped {
                            tracing::debug!(
                                "video {} ended after frame {seq}",
                                self.path.display()
                            );
                            h.end();
                            return;
                        }
                        if in_pass == 0 {
                            h.fail(SourceError::VideoUnreadable {
                                path: self.path.clone(),
                                reason: "no frame could be decoded after rewinding".into(),
                            });
                            return;
                        }
                        match open_capture(&self.path) {
                            Ok(c) => self.cap = c,
                            Err(e) => {
                                h.fail(e);
                                return;
                            }
                        }
                        in_pass = 0;
                        continue;
                    }
                    Err(e) => {
                        h.fail(SourceError::OpenCv(e));
                        return;
                    }
                }
            }
            have = false;
            let index = seq;
            seq += 1;
            let captured_ns = if self.realtime {
                let start = *start_ns.get_or_insert_with(monotonic_ns);
                match pace(start, self.period_ns, index, monotonic_ns()) {
                    Pace::WaitUntil(due) => {
                        if !h.sleep_until(due) {
                            return;
                        }
                        due
                    }
                    Pace::Late(due) => due,
                    Pace::Drop => continue,
                }
            } else {
                monotonic_ns()
            };
            if !h.put(&mut frame, index, captured_ns, !self.realtime) {
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Scalar, Size, CV_8UC3};
    use opencv::videoio::VideoWriter;
    use std::mem::MaybeUninit;

    const W: u32 = 160;
    const H: u32 = 120;

    /// Frame `k` of the test video: a grey level that encodes `k`, and a white square whose
    /// column encodes `k` too.
    fn frame(k: u32) -> Mat {
        let grey = f64::from(20 + 8 * (k % 20));
        let mut m = Mat::new_rows_cols_with_default(H as i32, W as i32, CV_8UC3, Scalar::all(grey))
            .unwrap();
        let x0 = (8 * (k % 16)) as i32;
        let r = opencv::core::Rect::new(x0, 40, 16, 16);
        opencv::imgproc::rectangle(
            &mut m,
            r,
            Scalar::all(255.0),
            -1,
            opencv::imgproc::LINE_8,
            0,
        )
        .unwrap();
        m
    }

    fn write_video(path: &Path, n: u32, fps: f64) {
        let fourcc = VideoWriter::fourcc('M', 'J', 'P', 'G').unwrap();
        let mut w = VideoWriter::new(
            path.to_str().unwrap(),
            fourcc,
            fps,
            Size::new(W as i32, H as i32),
            true,
        )
        .unwrap();
        assert!(w.is_opened().unwrap(), "VideoWriter MJPG/.avi did not open");
        for k in 0..n {
            w.write(&frame(k)).unwrap();
        }
        w.release().unwrap();
    }

    fn camera(path: &Path, realtime: bool, looped: bool) -> CameraConfig {
        CameraConfig {
            source: hawkeye_shared::config::CameraSource::Video,
            width: W,
            height: H,
            video_path: path.display().to_string(),
            video_realtime: realtime,
            video_loop: looped,
            ..CameraConfig::default()
        }
    }

    /// Reads frames until the source ends or `max` frames came; returns (capture, grey level at
    /// (4, 4), column of the white square's first pixel on row 48).
    fn play(src: &mut VideoSource, max: usize) -> (Vec<(Capture, u8, usize)>, bool) {
        let mut out = Vec::new();
        let mut mem = vec![MaybeUninit::<u8>::uninit(); src.format().frame_bytes()];
        let deadline = monotonic_ns() + 20_000_000_000;
        while out.len() < max && monotonic_ns() < deadline {
            match src.wait_ready(monotonic_ns() + 1_000_000).unwrap() {
                Readiness::Pending => continue,
                Readiness::Ended => return (out, true),
                Readiness::Ready => {}
            }
            let mut buf = FrameBuffer::new(&mut mem);
            let cap = src.read_into(&mut buf).unwrap();
            assert!(buf.is_initialised());
            // SAFETY: read_into initialised it (checked above).
            let px = unsafe { buf.assume_init() };
            let stride = W as usize * 3;
            let grey = px[4 * stride + 4 * 3];
            let row = &px[48 * stride..49 * stride];
            let col = (0..W as usize)
                .find(|&x| row[3 * x] > 200)
                .unwrap_or(usize::MAX);
            out.push((cap, grey, col));
        }
        (out, false)
    }

    #[test]
    fn a_written_video_plays_back_every_frame_in_order_then_ends() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("clip.avi");
        write_video(&path, 24, 30.0);
        let mut src = VideoSource::open(&camera(&path, false, false)).unwrap();
        assert_eq!(src.format(), FrameFormat::bgr8(W, H));
        let (frames, ended) = play(&mut src, 100);
        assert!(ended, "the video should end");
        assert_eq!(frames.len(), 24);
        for (k, (cap, grey, col)) in frames.iter().enumerate() {
            assert_eq!(cap.seq, k as u64);
            assert_eq!(cap.skipped, 0);
            // MJPG is lossy: a few grey levels and a pixel or two of the square's edge.
            let want = 20 + 8 * (k as i32 % 20);
            assert!(
                (i32::from(*grey) - want).abs() <= 6,
                "frame {k}: grey {grey} want {want}"
            );
            let want_col = 8 * (k % 16);
            assert!(
                col.abs_diff(want_col) <= 2,
                "frame {k}: square at {col}, want {want_col}"
            );
        }
        // Stamps are CLOCK_MONOTONIC instants of the hand-over, in order.
        assert!(frames
            .windows(2)
            .all(|w| w[0].0.captured_ns <= w[1].0.captured_ns));
        assert!(src.finished());
        // Ended stays ended.
        assert_eq!(src.wait_ready(monotonic_ns()).unwrap(), Readiness::Ended);
        let mut mem = vec![MaybeUninit::<u8>::uninit(); src.format().frame_bytes()];
        assert!(matches!(
            src.read_into(&mut FrameBuffer::new(&mut mem)),
            Err(SourceError::NotReady)
        ));
    }

    #[test]
    fn mjpg_in_avi_from_video_writer_reads_back_with_ffmpeg_and_opencv_mjpeg() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("backends.avi");
        write_video(&path, 5, 30.0);
        for api in [videoio::CAP_FFMPEG, videoio::CAP_OPENCV_MJPEG] {
            let mut cap = VideoCapture::from_file(path.to_str().unwrap(), api).unwrap();
            assert!(cap.is_opened().unwrap(), "backend {api} cannot open it");
            let mut n = 0;
            let mut m = Mat::default();
            while cap.read(&mut m).unwrap() && !m.empty() {
                assert_eq!((m.cols(), m.rows(), m.typ()), (W as i32, H as i32, CV_8UC3));
                n += 1;
            }
            assert_eq!(n, 5, "backend {api}");
            assert!((cap.get(videoio::CAP_PROP_FPS).unwrap() - 30.0).abs() < 0.01);
        }
    }

    #[test]
    fn a_looped_video_starts_again_and_its_sequence_goes_on() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("loop.avi");
        write_video(&path, 10, 30.0);
        let mut src = VideoSource::open(&camera(&path, false, true)).unwrap();
        let (frames, ended) = play(&mut src, 25);
        assert!(!ended);
        assert_eq!(frames.len(), 25);
        for (i, (cap, grey, _)) in frames.iter().enumerate() {
            assert_eq!(cap.seq, i as u64, "the sequence continues across the loop");
            let k = i % 10;
            let want = 20 + 8 * k as i32;
            assert!(
                (i32::from(*grey) - want).abs() <= 6,
                "frame {i} (file frame {k}): {grey}"
            );
        }
    }

    #[test]
    fn a_real_time_video_is_stamped_on_its_deadlines() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rt.avi");
        write_video(&path, 12, 200.0);
        let mut src = VideoSource::open(&camera(&path, true, false)).unwrap();
        let (frames, ended) = play(&mut src, 100);
        assert!(ended);
        // Frames may be replaced (latest wins) on a busy machine, but each frame's stamp is its
        // own deadline: start + seq · 5 ms exactly, whatever the scheduling.
        assert!(!frames.is_empty());
        let (first, _, _) = frames[0];
        for (cap, _, _) in &frames {
            let dt = cap.captured_ns - first.captured_ns;
            assert_eq!(dt, (cap.seq - first.seq) * 5_000_000, "{cap:?}");
        }
        let last = frames.last().unwrap().0;
        let lost: u64 = frames.iter().map(|f| f.0.skipped).sum();
        assert_eq!(frames.len() as u64 + lost + first.seq, last.seq + 1);
    }

    #[test]
    fn real_time_pacing_waits_shows_late_frames_and_drops_hopeless_ones() {
        let period = 10_000_000;
        assert_eq!(pace(1_000, period, 0, 0), Pace::WaitUntil(1_000));
        assert_eq!(
            pace(1_000, period, 3, 5_000_000),
            Pace::WaitUntil(30_001_000)
        );
        assert_eq!(pace(1_000, period, 0, 1_000), Pace::Late(1_000));
        // Up to LATE_FRAMES periods late: shown, stamped with its deadline.
        assert_eq!(
            pace(0, period, 1, 10_000_000 + LATE_FRAMES * period),
            Pace::Late(10_000_000)
        );
        assert_eq!(
            pace(0, period, 1, 10_000_001 + LATE_FRAMES * period),
            Pace::Drop
        );
    }

    #[test]
    fn a_missing_file_is_a_configuration_error_naming_it() {
        let cam = camera(Path::new("/nonexistent/hawkeye-clip.avi"), true, false);
        let err = VideoSource::open(&cam).err().expect("must fail");
        assert!(matches!(err, SourceError::VideoNotFound { .. }));
        assert!(err.is_config());
        let msg = err.to_string();
        assert!(msg.contains("/nonexistent/hawkeye-clip.avi"), "{msg}");
        assert!(
            msg.contains("set camera.video_path to an existing file"),
            "{msg}"
        );
    }

    #[test]
    fn a_video_of_another_size_or_not_a_video_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("small.avi");
        write_video(&path, 3, 30.0);
        let mut cam = camera(&path, true, false);
        cam.width = 320;
        cam.height = 240;
        let err = VideoSource::open(&cam).err().expect("must fail");
        assert!(
            matches!(
                err,
                SourceError::VideoSize {
                    got_width: W,
                    got_height: H,
                    width: 320,
                    height: 240,
                    ..
                }
            ),
            "{err}"
        );
        assert!(err.is_config());
        let junk = dir.path().join("junk.avi");
        std::fs::write(&junk, b"not a video at all").unwrap();
        let err = VideoSource::open(&camera(&junk, true, false))
            .err()
            .expect("must fail");
        assert!(matches!(err, SourceError::VideoUnreadable { .. }), "{err}");
        assert!(err.is_config());
    }
}
