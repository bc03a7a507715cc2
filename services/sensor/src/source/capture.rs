//! The hand-over between an OpenCV capture thread and the sensor loop: the thread grabs or
//! decodes into its own `Mat` and swaps it into a one-frame slot; the sensor copies the slot's
//! frame into the shared-memory sample. Either the latest frame wins (a camera: a frame the
//! sensor did not take in time is replaced and counted as lost) or the thread waits until the
//! sensor took the previous one (a video played as fast as the sensor takes frames).

use super::{Capture, FrameBuffer, FrameFormat, Readiness, SourceError};
use hawkeye_shared::clock::monotonic_ns;
use opencv::core::{Mat, CV_8UC3};
use opencv::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

/// Longest a capture thread blocks on the slot before it looks at its stop flag again.
const STOP_POLL: Duration = Duration::from_millis(20);

struct Slot {
    frame: Mat,
    seq: u64,
    captured_ns: u64,
    /// When the thread put it, CLOCK_MONOTONIC ns.
    received_ns: u64,
    fresh: bool,
    ended: bool,
    failure: Option<SourceError>,
}

/// The slot, its condition variables and the stop flag, shared by the thread and the sensor.
pub(crate) struct Handoff {
    slot: Mutex<Slot>,
    /// Signalled when a frame was put, the source ended or failed.
    put: Condvar,
    /// Signalled when the sensor took a frame.
    taken: Condvar,
    stop: AtomicBool,
}

impl Handoff {
    fn new() -> Self {
        Handoff {
            slot: Mutex::new(Slot {
                frame: Mat::default(),
                seq: 0,
                captured_ns: 0,
                received_ns: 0,
                fresh: false,
                ended: false,
                failure: None,
            }),
            put: Condvar::new(),
            taken: Condvar::new(),
            stop: AtomicBool::new(false),
        }
    }

    fn lock(&self) -> MutexGuard<'_, Slot> {
        // A panicking capture thread cannot leave the slot half-written (it only swaps Mats).
        self.slot.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// True once the source is being dropped: the thread should return.
    pub(crate) fn stopping(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// Puts `frame` (swapped with the slot's previous Mat, so no allocation) as frame `seq`
    /// captured at `captured_ns`. With `wait_taken`, first waits until the sensor took the
    /// previous frame. Returns false when the source is stopping (nothing was put).
    pub(crate) fn put(
        &self,
        frame: &mut Mat,
        seq: u64,
        captured_ns: u64,
        wait_taken: bool,
    ) -> bool {
        let mut s = self.lock();
        while wait_taken && s.fresh {
            if self.stopping() {
                return false;
            }
            s = self
                .taken
                .wait_timeout(s, STOP_POLL)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
        if self.stopping() {
            return false;
        }
        std::mem::swap(&mut s.frame, frame);
        s.seq = seq;
        s.captured_ns = captured_ns;
        s.received_ns = hawkeye_shared::clock::monotonic_ns();
        s.fresh = true;
        self.put.notify_all();
        true
    }

    /// The source has no more frames (after the one in the slot, if any).
    pub(crate) fn end(&self) {
        self.lock().ended = true;
        self.put.notify_all();
    }

    /// The source failed for good; the sensor's next wait returns `err`.
    pub(crate) fn fail(&self, err: SourceError) {
        let mut s = self.lock();
        s.failure = Some(err);
        s.ended = true;
        self.put.notify_all();
    }

    /// Sleeps until CLOCK_MONOTONIC `deadline_ns` or until the source is stopping; returns false
    /// when stopping.
    pub(crate) fn sleep_until(&self, deadline_ns: u64) -> bool {
        loop {
            if self.stopping() {
                return false;
            }
            let now = monotonic_ns();
            if now >= deadline_ns {
                return true;
            }
            let step = (deadline_ns - now).min(STOP_POLL.as_nanos() as u64);
            hawkeye_shared::clock::sleep_until_ns(now + step);
        }
    }
}

/// The sensor's side: a capture thread and its hand-over slot.
pub(crate) struct CaptureThread {
    handoff: Arc<Handoff>,
    handle: Option<JoinHandle<()>>,
    what: String,
    format: FrameFormat,
    last_seq: Option<u64>,
    finished: bool,
}

impl CaptureThread {
    /// Starts `body` on a thread named `name`; `what` names the source in errors.
    pub(crate) fn spawn(
        name: &str,
        what: String,
        format: FrameFormat,
        body: impl FnOnce(&Handoff) + Send + 'static,
    ) -> Result<Self, SourceError> {
        let handoff = Arc::new(Handoff::new());
        let h = handoff.clone();
        let handle = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || body(&h))
            .map_err(|e| SourceError::ThreadGone(format!("{what}: {e}")))?;
        Ok(CaptureThread {
            handoff,
            handle: Some(handle),
            what,
            format,
            last_seq: None,
            finished: false,
        })
    }

    /// See [`super::FrameSource::wait_ready`].
    pub(crate) fn wait_ready(&mut self, until_ns: u64) -> Result<Readiness, SourceError> {
        let mut s = self.handoff.lock();
        loop {
            if s.fresh {
                return Ok(Readiness::Ready);
            }
            if let Some(err) = s.failure.take() {
                return Err(err);
            }
            if s.ended {
                self.finished = true;
                return Ok(Readiness::Ended);
            }
            let now = monotonic_ns();
            if now >= until_ns {
                return Ok(Readiness::Pending);
            }
            s = self
                .handoff
                .put
                .wait_timeout(s, Duration::from_nanos(until_ns - now))
                .unwrap_or_else(|e| e.into_inner())
                .0;
            if self.handle.as_ref().is_some_and(|h| h.is_finished()) && !s.fresh && !s.ended {
                return Err(SourceError::ThreadGone(self.what.clone()));
            }
        }
    }

    /// Copies the ready frame into `buf`; see [`super::FrameSource::read_into`].
    pub(crate) fn read_into(
        &mut self,
        buf: &mut FrameBuffer<'_>,
        exposure_us: f32,
    ) -> Result<Capture, SourceError> {
        let mut s = self.handoff.lock();
        if !s.fresh {
            return Err(SourceError::NotReady);
        }
        s.fresh = false;
        self.handoff.taken.notify_all();
        let f = self.format;
        let m = &s.frame;
        if m.cols() != f.width as i32 || m.rows() != f.height as i32 || m.typ() != CV_8UC3 {
            return Err(SourceError::FrameLayout {
                what: self.what.clone(),
                got: format!("{}x{} (OpenCV type {})", m.cols(), m.rows(), m.typ()),
                expected: format!("{}x{} BGR8", f.width, f.height),
            });
        }
        let row = f.width as usize * 3;
        if m.is_continuous() && f.stride as usize == row {
            buf.copy_from(m.data_bytes()?)?;
        } else {
            let mut packed = Vec::with_capacity(f.frame_bytes());
            for y in 0..f.height as i32 {
                let r = m.row(y)?;
                let bytes = r.data_bytes()?;
                packed.extend_from_slice(&bytes[..row]);
                packed.resize(packed.len() + f.stride as usize - row, 0);
            }
            buf.copy_from(&packed)?;
        }
        let skipped = self
            .last_seq
            .map_or(0, |last| s.seq.saturating_sub(last + 1));
        self.last_seq = Some(s.seq);
        Ok(Capture {
            seq: s.seq,
            skipped,
            captured_ns: s.captured_ns,
            exposure_us,
            received_ns: s.received_ns,
        })
    }

    /// True once the source said it has ended and every frame was taken.
    #[cfg(test)]
    pub(crate) fn finished(&self) -> bool {
        self.finished
    }
}

impl Drop for CaptureThread {
    fn drop(&mut self) {
        self.handoff.stop.store(true, Ordering::Relaxed);
        self.handoff.taken.notify_all();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
