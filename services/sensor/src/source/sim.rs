//! The simulated arena as a camera: frames paced on absolute deadlines by a [`FrameClock`] and
//! rendered straight into the caller's buffer (no intermediate copy; the renderer repaints only
//! what changed since it last painted the same shared-memory chunk).

use super::{Capture, FrameBuffer, FrameFormat, FrameSource, Readiness, SourceError};
use crate::pacing::{FrameClock, Tick};
use hawkeye_shared::clock::{monotonic_ns, sleep_until_ns};
use hawkeye_shared::Config;
use hawkeye_sim::Arena;

/// Frames the simulated camera buffers when the sensor falls behind (industrial camera SDKs
/// keep a small ring of frames); a longer stall loses frames.
pub const CAMERA_BUFFER_FRAMES: u64 = 3;

/// `camera.source = "sim"`: the arena rendered through the true gimbal at each frame's
/// deadline, which is its capture instant.
pub struct SimSource {
    arena: Arena,
    clock: FrameClock,
    origin_ns: u64,
    format: FrameFormat,
    background: u8,
    exposure_us: f32,
    due: Option<(u64, u64, u64)>,
    fps: f64,
    /// Arena time of the frame last read, seconds.
    last_t: Option<f64>,
}

impl SimSource {
    /// The arena `arena` (time 0 at CLOCK_MONOTONIC `origin_ns`) as a camera of `cfg.camera`'s
    /// size and rate, first frame due at `first_frame_ns`.
    pub fn new(cfg: &Config, arena: Arena, origin_ns: u64, first_frame_ns: u64) -> Self {
        let cam = &cfg.camera;
        SimSource {
            arena,
            clock: FrameClock::new(first_frame_ns, cam.fps).with_buffer(CAMERA_BUFFER_FRAMES),
            origin_ns,
            format: FrameFormat::of_camera(cam),
            background: cfg.sim.background,
            exposure_us: cam.exposure_us as f32,
            due: None,
            fps: cam.fps,
            last_t: None,
        }
    }
}

impl FrameSource for SimSource {
    fn format(&self) -> FrameFormat {
        self.format
    }

    fn wait_ready(&mut self, until_ns: u64) -> Result<Readiness, SourceError> {
        if self.due.is_some() {
            return Ok(Readiness::Ready);
        }
        let tick = match self.clock.poll(monotonic_ns()) {
            Tick::WaitUntil(due) => {
                // Absolute sleeps: a timeout's jiffy granularity would make frames late.
                sleep_until_ns(due.min(until_ns));
                self.clock.poll(monotonic_ns())
            }
            frame => frame,
        };
        match tick {
            Tick::Frame {
                seq,
                deadline_ns,
                skipped,
            } => {
                self.due = Some((seq, deadline_ns, skipped));
                Ok(Readiness::Ready)
            }
            Tick::WaitUntil(_) => Ok(Readiness::Pending),
        }
    }

    fn read_into(&mut self, buf: &mut FrameBuffer<'_>) -> Result<Capture, SourceError> {
        let needed = self.format.frame_bytes();
        if buf.len() != needed {
            return Err(SourceError::BufferSize {
                needed,
                got: buf.len(),
            });
        }
        let (seq, deadline_ns, skipped) = self.due.take().ok_or(SourceError::NotReady)?;
        let bytes = if buf.is_initialised() || self.arena.renderer.knows(buf.addr()) {
            // SAFETY: the renderer painted this shared-memory chunk completely before, and
            // iceoryx2 hands a chunk back with the bytes it held (or the buffer was initialised
            // to begin with).
            unsafe { buf.assume_init() }
        } else {
            buf.fill(self.background)
        };
        let t = deadline_ns.saturating_sub(self.origin_ns) as f64 * 1e-9;
        self.last_t = Some(t);
        // The camera sees through the true gimbal; the header carries what the IMU reported.
        self.arena.render(t, bytes, self.format.stride as usize);
        Ok(Capture {
            seq,
            skipped,
            captured_ns: deadline_ns,
            exposure_us: self.exposure_us,
            received_ns: monotonic_ns(),
        })
    }

    fn truth(&self) -> Option<hawkeye_shared::messages::Truth> {
        self.last_t.map(|t| self.arena.truth(t))
    }

    fn describe(&self) -> String {
        format!(
            "simulated arena, {}x{} at {} fps",
            self.format.width, self.format.height, self.fps
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::MaybeUninit;

    #[test]
    fn the_arena_renders_into_the_buffer_stamped_on_its_deadlines() {
        let cfg = Config::default();
        let t0 = monotonic_ns();
        let mut src = SimSource::new(&cfg, Arena::new(&cfg), t0, t0);
        assert_eq!(src.format(), FrameFormat::bgr8(1440, 1080));
        let mut mem = vec![MaybeUninit::<u8>::uninit(); src.format().frame_bytes()];
        let mut buf = FrameBuffer::new(&mut mem);
        assert!(matches!(
            src.read_into(&mut buf),
            Err(SourceError::NotReady)
        ));
        let mut stamps = Vec::new();
        for _ in 0..2 {
            while src.wait_ready(monotonic_ns() + 1_000_000).unwrap() != Readiness::Ready {}
            let mut buf = FrameBuffer::new(&mut mem);
            let cap = src.read_into(&mut buf).unwrap();
            assert!(buf.is_initialised());
            stamps.push((cap.seq, cap.captured_ns, cap.skipped));
        }
        // 100 fps on absolute deadlines from t0: every frame is stamped with its own deadline,
        // and a deadline the test thread slept through (a loaded machine) is counted as
        // skipped, never stamped late.
        let (seq0, ns0, skipped0) = stamps[0];
        let (seq1, ns1, skipped1) = stamps[1];
        assert_eq!(
            (seq0, ns0),
            (skipped0, t0 + seq0 * 10_000_000),
            "{stamps:?}"
        );
        assert_eq!(
            (seq1, ns1),
            (seq0 + 1 + skipped1, t0 + seq1 * 10_000_000),
            "{stamps:?}"
        );
        // SAFETY: read_into initialised every byte (checked above).
        let px: Vec<u8> = mem.iter().map(|b| unsafe { b.assume_init() }).collect();
        // The red light bars of the plate 3 m ahead, on the grey background.
        let red = px
            .chunks_exact(3)
            .filter(|p| p[2] > 200 && p[2] > p[0] + 50)
            .count();
        assert!(red > 150, "{red} red pixels");
        let background = px.chunks_exact(3).filter(|p| p[0] == 24).count();
        assert!(background > 1_400_000, "{background}");
    }
}
