//! The live recorder: one more subscriber of a running instance (any start order: the
//! services are opened or created with the builders every stage uses), writing everything it
//! receives into a [`RecordingWriter`] on its own thread.
//!
//! It never slows the pipeline: every topic is latest-wins (safe overflow) for its publisher,
//! the frame subscriber holds one sample only while it is copied out, and a writer that falls
//! behind (slow or full disk, JPEG encoding) makes the recorder drop recorded frames — at
//! most [`MAX_QUEUED_FRAMES`] wait for it — which are counted in
//! [`RecordSummary::frames_dropped`], as are frames the frame subscriber's one-deep buffer
//! lost. The writer closes a chunk every second, so a recorder killed mid-recording leaves a
//! file readable up to its last second. The recorder lowers its own priority
//! ([`RECORDER_NICE`]) so that on a busy machine the stages get the CPU first.

use crate::foxglove as fox;
use crate::msgs::topic;
use crate::writer::{FrameMode, RecordingWriter, WriteError, WriterOptions};
use hawkeye_shared::clock::monotonic_ns;
use hawkeye_shared::messages::{
    AimCommand, AimScore, ArmorList, FrameHeader, GimbalState, StageStamps, Truth,
};
use hawkeye_shared::services::{self, Ipc, ServiceError, TopicService};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ZeroCopySend;
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Frames waiting for the writer at most; a newer frame is dropped (and counted) meanwhile.
pub const MAX_QUEUED_FRAMES: usize = 4;
/// Small messages waiting for the writer at most.
const QUEUE_LEN: usize = 8192;
/// Niceness the recorder runs at: below the stages, so on a busy machine the scheduler gives
/// the pipeline the CPU and the recorder drops (and counts) frames instead.
pub const RECORDER_NICE: i32 = 10;
/// How often the writer closes its chunk and flushes the file.
pub const FLUSH_PERIOD: Duration = Duration::from_secs(1);

/// Error of a recording.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// An iceoryx2 service or port of the instance could not be opened.
    #[error(transparent)]
    Service(#[from] ServiceError),
    /// The output file cannot be created.
    #[error("cannot create {path}: {source}")]
    Create {
        /// File.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// Writing failed (disk full): the recording stopped; what was flushed before is in the
    /// file, readable with `--partial`.
    #[error(
        "the recording stopped; the file holds what was flushed before (replay it with --partial)"
    )]
    Write(#[from] WriteError),
}

/// What to record and for how long.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// Frames raw, JPEG or none, and the JPEG quality.
    pub writer: WriterOptions,
    /// Record at most this many frames a second (by capture time); others are skipped, not
    /// counted as dropped. Default: every frame.
    pub max_fps: Option<f64>,
    /// Stop after this long. Default: until SIGINT/SIGTERM.
    pub duration: Option<Duration>,
    /// The configuration in effect (TOML) for the `hawkeye.config` record.
    pub config_toml: String,
    /// Where that configuration was read.
    pub config_source: String,
}

/// What `hawkeye record --json` prints.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RecordSummary {
    /// The recording.
    pub file: String,
    /// Seconds recorded.
    pub duration_s: f64,
    /// Images written.
    pub frames_recorded: u64,
    /// Frames published while recording that were not written: lost in the subscriber's
    /// one-deep buffer, or dropped for a writer that fell behind.
    pub frames_dropped: u64,
    /// MCAP messages written (images, headers and every other message).
    pub messages: u64,
    /// Size of the file.
    pub bytes: u64,
}

enum Item {
    Frame(FrameHeader, Vec<u8>, u64),
    Meta(FrameHeader, u64),
    State(GimbalState, u64),
    Armors(Box<ArmorList>, u64),
    Aim(AimCommand, u64),
    Sent(StageStamps, u64),
    Truth(Box<Truth>, u64),
    Score(AimScore, u64),
}

/// What the writer thread did.
struct WriterResult {
    frames: u64,
    messages: u64,
    /// Frames received after a write error (not written).
    lost_frames: u64,
    error: Option<WriteError>,
}

fn write_item<W: std::io::Write + std::io::Seek>(
    w: &mut RecordingWriter<W>,
    item: &Item,
) -> Result<(), WriteError> {
    match item {
        Item::Frame(h, px, t) => w.write_frame(h, px, *t),
        Item::Meta(h, t) => {
            w.write(topic::META, h, *t, h.stamps.captured_ns)?;
            match fox::encode_gimbal_transform(h) {
                Some(tf) => w.write_encoded(fox::TF_TOPIC, 0, *t, h.stamps.captured_ns, &tf),
                None => Ok(()),
            }
        }
        Item::State(s, t) => w.write(topic::MCU_STATE, s, *t, s.host_time_ns),
        Item::Armors(l, t) => {
            w.write(topic::ARMORS, l.as_ref(), *t, l.stamps.captured_ns)?;
            let a = fox::encode_annotations(l);
            w.write_encoded(fox::ANNOTATIONS_TOPIC, 0, *t, l.stamps.captured_ns, &a)
        }
        Item::Aim(a, t) => w.write(topic::AIM, a, *t, a.stamps.captured_ns),
        Item::Sent(s, t) => w.write(topic::SENT, s, *t, s.captured_ns),
        Item::Truth(x, t) => w.write(topic::TRUTH, x.as_ref(), *t, x.captured_ns),
        Item::Score(s, t) => w.write(topic::SCORE, s, *t, *t),
    }
}

/// An error with its sources, `a: b: c`.
fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(x) = src {
        s.push_str(&format!(": {x}"));
        src = x.source();
    }
    s
}

fn writer_thread(
    mut w: RecordingWriter<BufWriter<std::fs::File>>,
    rx: Receiver<Item>,
    queued_frames: Arc<AtomicUsize>,
    failed: Arc<AtomicBool>,
) -> WriterResult {
    let mut error = None;
    let mut lost_frames = 0;
    let mut last_flush = Instant::now();
    loop {
        let item = match rx.recv_timeout(FLUSH_PERIOD) {
            Ok(item) => Some(item),
            Err(mpsc::RecvTimeoutError::Timeout) => None,
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        };
        if let Some(item) = item {
            let is_frame = matches!(item, Item::Frame(..));
            if error.is_none() {
                if let Err(e) = write_item(&mut w, &item) {
                    tracing::error!("recording stops writing: {}", chain(&e));
                    error = Some(e);
                    failed.store(true, Ordering::Relaxed);
                }
            } else if is_frame {
                lost_frames += 1;
            }
            if is_frame {
                queued_frames.fetch_sub(1, Ordering::Relaxed);
            }
        }
        if error.is_none() && last_flush.elapsed() >= FLUSH_PERIOD {
            last_flush = Instant::now();
            if let Err(e) = w.flush() {
                tracing::error!("recording stops writing: {}", chain(&e));
                error = Some(e);
                failed.store(true, Ordering::Relaxed);
            }
        }
    }
    let (frames, messages) = (w.frames, w.messages);
    if error.is_none() {
        if let Err(e) = w.finish() {
            error = Some(e);
        }
    }
    WriterResult {
        frames,
        messages,
        lost_frames,
        error,
    }
}

fn subscriber<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    service: Result<TopicService<T>, ServiceError>,
    name: &str,
    buffer: usize,
) -> Option<Subscriber<Ipc, T, ()>> {
    let made = service.and_then(|s| {
        s.subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(|e| ServiceError::Port {
                what: format!("{name} subscriber"),
                reason: e.to_string(),
            })
    });
    match made {
        Ok(s) => Some(s),
        Err(e) => {
            tracing::warn!("not recording {name}: {e}");
            None
        }
    }
}

/// Counts frames the recorder did not get from the frame subscriber: the headers `camera/meta`
/// announced between the first and the last frame it received, less those it received.
#[derive(Debug, Default)]
pub struct LossCounter {
    meta: Vec<u64>,
    received: u64,
    first: Option<u64>,
    last: u64,
}

impl LossCounter {
    /// A header seen on `camera/meta`.
    pub fn announced(&mut self, seq: u64) {
        self.meta.push(seq);
    }

    /// A frame taken from the frame subscriber.
    pub fn received(&mut self, seq: u64) {
        self.received += 1;
        self.first.get_or_insert(seq);
        self.last = self.last.max(seq);
    }

    /// Frames announced in the received range that were not received.
    pub fn lost(&self) -> u64 {
        let Some(first) = self.first else { return 0 };
        let announced = self
            .meta
            .iter()
            .filter(|s| (first..=self.last).contains(*s))
            .count() as u64;
        announced.saturating_sub(self.received)
    }
}

/// Records instance `instance` into `out` until the duration passes or SIGINT/SIGTERM.
///
/// # Errors
/// The instance's services cannot be opened, the file cannot be created, or writing failed
/// (the file is then readable up to its last flushed chunk).
pub fn record(
    instance: &str,
    out: &Path,
    opts: &RecordOptions,
) -> Result<RecordSummary, RecordError> {
    // SAFETY: setpriority on this process only; a failure (not permitted) leaves the priority.
    if unsafe { nix::libc::setpriority(nix::libc::PRIO_PROCESS, 0, RECORDER_NICE) } != 0 {
        tracing::warn!("cannot lower the recorder's priority to nice {RECORDER_NICE}");
    }
    let node = services::create_node(instance, &format!("hawkeye-record-{}", std::process::id()))?;
    let frames = if opts.writer.frames == FrameMode::None {
        None
    } else {
        let service = services::frame_service(&node)?;
        Some(services::frame_subscriber(&service).map_err(|e| {
            ServiceError::Port {
                what: format!(
                    "the camera/frame subscriber (it serves {} subscribers: the detector, a recorder and a view)",
                    services::FRAME_MAX_SUBSCRIBERS
                ),
                reason: e.to_string(),
            }
        })?)
    };
    let meta = subscriber(services::meta_service(&node), topic::META, 256);
    let state = subscriber(services::state_service(&node), topic::MCU_STATE, 32);
    let armors = subscriber(services::armors_service(&node), topic::ARMORS, 64);
    let aim = subscriber(services::aim_service(&node), topic::AIM, 64);
    let sent = subscriber(services::sent_service(&node), topic::SENT, 256);
    let truth = subscriber(services::truth_service(&node), topic::TRUTH, 64);
    let score = subscriber(services::score_service(&node), topic::SCORE, 256);

    let file = std::fs::File::create(out).map_err(|source| RecordError::Create {
        path: out.to_path_buf(),
        source,
    })?;
    let mut w = RecordingWriter::new(BufWriter::with_capacity(1 << 20, file), opts.writer)?;
    w.write_config(&opts.config_toml, &opts.config_source)?;
    match hawkeye_shared::Config::from_toml_str(&opts.config_toml, &opts.config_source) {
        Ok(cfg) => w.write_scene(&cfg, monotonic_ns())?,
        Err(e) => tracing::warn!("no camera calibration in the recording: {e}"),
    }
    w.write_metadata(
        crate::msgs::RECORDING_METADATA,
        BTreeMap::from([
            ("instance".to_string(), instance.to_string()),
            ("frames".to_string(), opts.writer.frames.name().to_string()),
            ("version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
        ]),
    )?;
    w.flush()?;

    let (tx, rx) = mpsc::sync_channel::<Item>(QUEUE_LEN);
    let queued = Arc::new(AtomicUsize::new(0));
    let failed = Arc::new(AtomicBool::new(false));
    let writer = {
        let (queued, failed) = (queued.clone(), failed.clone());
        std::thread::Builder::new()
            .name("record-writer".into())
            .spawn(move || writer_thread(w, rx, queued, failed))
            .map_err(|source| RecordError::Create {
                path: out.to_path_buf(),
                source,
            })?
    };

    let mut dropped_queue = 0u64;
    let mut dropped_small = 0u64;
    let mut loss = LossCounter::default();
    let min_period_ns = opts.max_fps.filter(|f| *f > 0.0).map(|f| (1e9 / f) as u64);
    let mut last_kept: Option<u64> = None;
    let started = Instant::now();
    let send = |tx: &SyncSender<Item>, item: Item, dropped: &mut u64| {
        if let Err(TrySendError::Full(_)) = tx.try_send(item) {
            *dropped += 1;
        }
    };
    tracing::info!("recording instance {instance} into {}", out.display());
    loop {
        if node.wait(Duration::from_millis(1)).is_err() {
            tracing::info!("signal received; finishing the recording");
            break;
        }
        if opts.duration.is_some_and(|d| started.elapsed() >= d) {
            break;
        }
        // A full or failing disk: what was flushed stays readable; stop instead of dropping
        // every frame from now on.
        if failed.load(Ordering::Relaxed) {
            break;
        }
        if let Some(sub) = &frames {
            while let Ok(Some(sample)) = sub.receive() {
                let now = monotonic_ns();
                let h = *sample.user_header();
                loss.received(h.seq);
                let t = h.stamps.captured_ns;
                if let (Some(p), Some(last)) = (min_period_ns, last_kept) {
                    if t.saturating_sub(last) < p {
                        continue;
                    }
                }
                if queued.load(Ordering::Relaxed) >= MAX_QUEUED_FRAMES {
                    dropped_queue += 1;
                    continue;
                }
                let pixels = sample.payload().to_vec();
                drop(sample);
                queued.fetch_add(1, Ordering::Relaxed);
                if tx.try_send(Item::Frame(h, pixels, now)).is_err() {
                    queued.fetch_sub(1, Ordering::Relaxed);
                    dropped_queue += 1;
                    continue;
                }
                last_kept = Some(t);
            }
        }
        let now = monotonic_ns();
        if let Some(sub) = &meta {
            while let Ok(Some(s)) = sub.receive() {
                loss.announced(s.seq);
                send(&tx, Item::Meta(*s, now), &mut dropped_small);
            }
        }
        if let Some(sub) = &state {
            while let Ok(Some(s)) = sub.receive() {
                send(&tx, Item::State(*s, now), &mut dropped_small);
            }
        }
        if let Some(sub) = &armors {
            while let Ok(Some(s)) = sub.receive() {
                send(&tx, Item::Armors(Box::new(*s), now), &mut dropped_small);
            }
        }
        if let Some(sub) = &aim {
            while let Ok(Some(s)) = sub.receive() {
                send(&tx, Item::Aim(*s, now), &mut dropped_small);
            }
        }
        if let Some(sub) = &sent {
            while let Ok(Some(s)) = sub.receive() {
                send(&tx, Item::Sent(*s, now), &mut dropped_small);
            }
        }
        if let Some(sub) = &truth {
            while let Ok(Some(s)) = sub.receive() {
                send(&tx, Item::Truth(Box::new(*s), now), &mut dropped_small);
            }
        }
        if let Some(sub) = &score {
            while let Ok(Some(s)) = sub.receive() {
                send(&tx, Item::Score(*s, now), &mut dropped_small);
            }
        }
    }
    let duration = started.elapsed();
    drop(tx);
    let result = writer.join().unwrap_or(WriterResult {
        frames: 0,
        messages: 0,
        lost_frames: 0,
        error: None,
    });
    if dropped_small > 0 {
        tracing::warn!("{dropped_small} small messages dropped: the writer fell behind");
    }
    if let Some(e) = result.error {
        return Err(e.into());
    }
    let bytes = std::fs::metadata(out).map(|m| m.len()).unwrap_or(0);
    Ok(RecordSummary {
        file: out.display().to_string(),
        duration_s: (duration.as_secs_f64() * 1000.0).round() / 1000.0,
        frames_recorded: result.frames,
        frames_dropped: loss.lost() + dropped_queue + result.lost_frames,
        messages: result.messages,
        bytes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_announced_but_not_received_count_as_lost() {
        let mut c = LossCounter::default();
        assert_eq!(c.lost(), 0);
        for s in 0..10 {
            c.announced(s);
        }
        for s in [2, 3, 5, 8] {
            c.received(s);
        }
        // 2..=8 announced: 7 frames, 4 received.
        assert_eq!(c.lost(), 3);
    }
}
