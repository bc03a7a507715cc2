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
use crate::ring::{request_count, DumpSummary, RestartWatch, Ring, RingOptions};
use crate::writer::{FrameMode, RecordingWriter, WriteError, WriterOptions};
use hawkeye_shared::clock::monotonic_ns;
use hawkeye_shared::messages::{
    AimCommand, AimScore, ArmorList, FrameHeader, GimbalState, StageId, StageStamps, Truth,
};
use hawkeye_shared::services::{self, Ipc, ServiceError, TopicService};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{Node, ZeroCopySend};
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{self, Receiver, TrySendError};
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
    /// Keep the last seconds in memory and write them only on a trigger, instead of writing
    /// everything into `out`.
    pub ring: Option<RingOptions>,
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
    /// Size of the file (in ring mode: of every dump).
    pub bytes: u64,
    /// Ring mode: the dumps written.
    pub dumps: Vec<DumpSummary>,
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
    match services::topic_subscriber(service, name, buffer) {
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

/// The instance's topics, as the recorder subscribes to them.
struct Subscribers {
    frames: Option<Subscriber<Ipc, [u8], FrameHeader>>,
    meta: Option<Subscriber<Ipc, FrameHeader, ()>>,
    state: Option<Subscriber<Ipc, GimbalState, ()>>,
    armors: Option<Subscriber<Ipc, ArmorList, ()>>,
    aim: Option<Subscriber<Ipc, AimCommand, ()>>,
    sent: Option<Subscriber<Ipc, StageStamps, ()>>,
    truth: Option<Subscriber<Ipc, Truth, ()>>,
    score: Option<Subscriber<Ipc, AimScore, ()>>,
}

impl Subscribers {
    fn open(node: &Node<Ipc>, frames: FrameMode) -> Result<Self, RecordError> {
        let frames = if frames == FrameMode::None {
            None
        } else {
            let service = services::frame_service(node)?;
            Some(services::frame_subscriber(&service).map_err(|e| ServiceError::Port {
                what: format!(
                    "the camera/frame subscriber (it serves {} subscribers: the detector, a recorder and a view)",
                    services::FRAME_MAX_SUBSCRIBERS
                ),
                reason: e.to_string(),
            })?)
        };
        Ok(Subscribers {
            frames,
            meta: subscriber(services::meta_service(node), topic::META, 256),
            state: subscriber(services::state_service(node), topic::MCU_STATE, 32),
            armors: subscriber(services::armors_service(node), topic::ARMORS, 64),
            aim: subscriber(services::aim_service(node), topic::AIM, 64),
            sent: subscriber(services::sent_service(node), topic::SENT, 256),
            truth: subscriber(services::truth_service(node), topic::TRUTH, 64),
            score: subscriber(services::score_service(node), topic::SCORE, 256),
        })
    }

    /// Takes every waiting message: frames through `frame` (given the header and the pixels,
    /// while the sample is held), the rest through `item`.
    fn drain(
        &self,
        loss: &mut LossCounter,
        mut frame: impl FnMut(FrameHeader, &[u8], u64),
        mut item: impl FnMut(Item),
    ) {
        if let Some(sub) = &self.frames {
            while let Ok(Some(sample)) = sub.receive() {
                let h = *sample.user_header();
                loss.received(h.seq);
                frame(h, sample.payload(), monotonic_ns());
            }
        }
        let now = monotonic_ns();
        each(&self.meta, |h: FrameHeader| {
            loss.announced(h.seq);
            item(Item::Meta(h, now));
        });
        each(&self.state, |s| item(Item::State(s, now)));
        each(&self.armors, |l| item(Item::Armors(Box::new(l), now)));
        each(&self.aim, |a| item(Item::Aim(a, now)));
        each(&self.sent, |s| item(Item::Sent(s, now)));
        each(&self.truth, |t| item(Item::Truth(Box::new(t), now)));
        each(&self.score, |s| item(Item::Score(s, now)));
    }
}

/// Every waiting message of `s`, to `f`.
fn each<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    s: &Option<Subscriber<Ipc, T, ()>>,
    mut f: impl FnMut(T),
) {
    if let Some(sub) = s {
        while let Ok(Some(m)) = sub.receive() {
            f(*m);
        }
    }
}

/// A writer with the records every file starts with: the configuration in effect, the camera
/// scene, the recording's metadata.
fn open_writer(
    out: &Path,
    opts: &RecordOptions,
    instance: &str,
) -> Result<RecordingWriter<BufWriter<std::fs::File>>, RecordError> {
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
    Ok(w)
}

/// Lowers this process's priority to [`RECORDER_NICE`].
fn lower_priority() {
    // SAFETY: setpriority on this process only; a failure (not permitted) leaves the priority.
    if unsafe { nix::libc::setpriority(nix::libc::PRIO_PROCESS, 0, RECORDER_NICE) } != 0 {
        tracing::warn!("cannot lower the recorder's priority to nice {RECORDER_NICE}");
    }
}

/// Records instance `instance` into `out` until the duration passes or SIGINT/SIGTERM; with
/// [`RecordOptions::ring`], keeps the last seconds in memory and writes them only when a dump
/// is triggered ([`crate::ring`]).
///
/// # Errors
/// The instance's services cannot be opened, the file cannot be created, or writing failed
/// (the file is then readable up to its last flushed chunk).
pub fn record(
    instance: &str,
    out: &Path,
    opts: &RecordOptions,
) -> Result<RecordSummary, RecordError> {
    lower_priority();
    let node = services::create_node(instance, &format!("hawkeye-record-{}", std::process::id()))?;
    let subs = Subscribers::open(&node, opts.writer.frames)?;
    if let Some(ring) = &opts.ring {
        return record_ring(instance, &node, &subs, opts, ring);
    }
    let w = open_writer(out, opts, instance)?;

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
    let mut pace = Pace::new(opts.max_fps);
    let started = Instant::now();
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
        subs.drain(
            &mut loss,
            |h, px, now| {
                if !pace.keep(h.stamps.captured_ns) {
                    return;
                }
                if queued.load(Ordering::Relaxed) >= MAX_QUEUED_FRAMES {
                    dropped_queue += 1;
                    return;
                }
                queued.fetch_add(1, Ordering::Relaxed);
                if tx.try_send(Item::Frame(h, px.to_vec(), now)).is_err() {
                    queued.fetch_sub(1, Ordering::Relaxed);
                    dropped_queue += 1;
                    return;
                }
                pace.kept(h.stamps.captured_ns);
            },
            |item| {
                if let Err(TrySendError::Full(_)) = tx.try_send(item) {
                    dropped_small += 1;
                }
            },
        );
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
        dumps: Vec::new(),
    })
}

/// The frame-rate cap: which frames (by capture time) are kept.
struct Pace {
    min_period_ns: Option<u64>,
    last_kept: Option<u64>,
}

impl Pace {
    fn new(max_fps: Option<f64>) -> Self {
        Pace {
            min_period_ns: max_fps.filter(|f| *f > 0.0).map(|f| (1e9 / f) as u64),
            last_kept: None,
        }
    }
    fn keep(&self, t: u64) -> bool {
        match (self.min_period_ns, self.last_kept) {
            (Some(p), Some(last)) => t.saturating_sub(last) >= p,
            _ => true,
        }
    }
    fn kept(&mut self, t: u64) {
        self.last_kept = Some(t);
    }
}

/// Bytes an item holds, for the ring's budget.
fn item_bytes(item: &Item) -> usize {
    std::mem::size_of::<Item>()
        + match item {
            Item::Frame(_, px, _) => px.len(),
            Item::Armors(..) => std::mem::size_of::<ArmorList>(),
            Item::Truth(..) => std::mem::size_of::<Truth>(),
            _ => 0,
        }
}

/// Writes a ring's snapshot into `path`.
fn write_dump(
    path: &Path,
    items: &[Arc<Item>],
    opts: &RecordOptions,
    instance: &str,
    reason: &str,
    seconds: f64,
) -> Result<DumpSummary, RecordError> {
    let mut w = open_writer(path, opts, instance)?;
    for item in items {
        write_item(&mut w, item)?;
    }
    let (frames, messages) = (w.frames, w.messages);
    w.finish()?;
    Ok(DumpSummary {
        file: path.display().to_string(),
        reason: reason.to_string(),
        seconds: (seconds * 1000.0).round() / 1000.0,
        frames,
        messages,
        bytes: std::fs::metadata(path).map(|m| m.len()).unwrap_or(0),
    })
}

/// Ring mode of [`record`]: the last seconds in memory, a file per trigger.
fn record_ring(
    instance: &str,
    node: &Node<Ipc>,
    subs: &Subscribers,
    opts: &RecordOptions,
    ring_opts: &RingOptions,
) -> Result<RecordSummary, RecordError> {
    let mut ring: Ring<Item> = Ring::new(ring_opts.seconds, ring_opts.max_bytes);
    let health = if ring_opts.on_restart {
        subscriber(services::health_service(node), "hawkeye/health", 64)
    } else {
        None
    };
    let mut restarts = RestartWatch::default();
    let mut requests = request_count(&ring_opts.request_file);
    let mut last_check = Instant::now();
    let mut loss = LossCounter::default();
    let mut pace = Pace::new(opts.max_fps);
    let mut dumps: Vec<DumpSummary> = Vec::new();
    let mut writing: Option<std::thread::JoinHandle<Result<DumpSummary, RecordError>>> = None;
    let mut pending: Option<String> = None;
    let started = Instant::now();
    tracing::info!(
        "recording instance {instance} into a ring of {} s (at most {} MB); dumps go to {}",
        ring_opts.seconds,
        ring_opts.max_bytes >> 20,
        ring_opts.out_dir.display()
    );
    let collect = |h: std::thread::JoinHandle<Result<DumpSummary, RecordError>>,
                   dumps: &mut Vec<DumpSummary>| match h.join() {
        Ok(Ok(d)) => {
            tracing::info!(
                "dump ({}): {} s, {} frames into {}",
                d.reason,
                d.seconds,
                d.frames,
                d.file
            );
            dumps.push(d);
        }
        Ok(Err(e)) => tracing::error!("a dump failed: {}", chain(&e)),
        Err(_) => tracing::error!("a dump's writer panicked"),
    };
    loop {
        if node.wait(Duration::from_millis(1)).is_err() {
            tracing::info!("signal received; the ring is not written (ask for a dump first)");
            break;
        }
        if opts.duration.is_some_and(|d| started.elapsed() >= d) {
            break;
        }
        let mut frames = Vec::new();
        let mut items = Vec::new();
        subs.drain(
            &mut loss,
            |h, px, now| {
                if pace.keep(h.stamps.captured_ns) {
                    pace.kept(h.stamps.captured_ns);
                    frames.push((now, Item::Frame(h, px.to_vec(), now)));
                }
            },
            |item| items.push(item),
        );
        let now = monotonic_ns();
        for (t, f) in frames {
            ring.push(t, item_bytes(&f), f);
        }
        for item in items {
            if ring_opts.on_miss {
                if let Item::Score(s, _) = &item {
                    if s.fired != 0 && s.on_plate == 0 && s.rune_event == 0 {
                        pending.get_or_insert_with(|| "miss".into());
                    }
                }
            }
            ring.push(now, item_bytes(&item), item);
        }
        if let Some(h) = &health {
            while let Ok(Some(b)) = h.receive() {
                if restarts.beat(b.stage, b.pid) {
                    let name = StageId::from_u8(b.stage).map_or("stage", |s| s.name());
                    pending.get_or_insert_with(|| format!("restart-{name}"));
                }
            }
        }
        if last_check.elapsed() >= Duration::from_millis(100) {
            last_check = Instant::now();
            // Any new number is a request (the supervisor may have removed the file since).
            let n = request_count(&ring_opts.request_file);
            if n != requests {
                requests = n;
                if n > 0 {
                    pending.get_or_insert_with(|| "request".into());
                }
            }
        }
        if writing.as_ref().is_some_and(|h| h.is_finished()) {
            if let Some(h) = writing.take() {
                collect(h, &mut dumps);
            }
        }
        if writing.is_none() {
            if let Some(reason) = pending.take() {
                let unix_s = std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_secs());
                let path = ring_opts
                    .out_dir
                    .join(format!("{}-{unix_s}-{reason}.mcap", ring_opts.stem));
                let items = ring.snapshot();
                let seconds = ring.span_s();
                let (opts, instance) = (opts.clone(), instance.to_string());
                tracing::info!(
                    "dumping the last {seconds:.1} s ({reason}) into {}",
                    path.display()
                );
                writing = Some(std::thread::spawn(move || {
                    write_dump(&path, &items, &opts, &instance, &reason, seconds)
                }));
            }
        }
    }
    if let Some(h) = writing.take() {
        collect(h, &mut dumps);
    }
    Ok(RecordSummary {
        file: ring_opts
            .out_dir
            .join(&ring_opts.stem)
            .display()
            .to_string(),
        duration_s: (started.elapsed().as_secs_f64() * 1000.0).round() / 1000.0,
        frames_recorded: dumps.iter().map(|d| d.frames).sum(),
        frames_dropped: loss.lost(),
        messages: dumps.iter().map(|d| d.messages).sum(),
        bytes: dumps.iter().map(|d| d.bytes).sum(),
        dumps,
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
