//! The view's subscriber of a running instance: it keeps the figures from the small topics
//! (frame headers, armor lists, aim commands, sent stamps, arena scores and truth) all the
//! time, and subscribes to the frames only while someone watches the page — so with nobody
//! watching the pipeline publishes to no extra frame subscriber at all.
//!
//! While watched, it takes at most [`ViewOptions::fps`] frames a second: each is shrunk straight
//! out of the shared sample (held for that one pass) and kept until the detector's list and the
//! predictor's command for it have arrived (or [`WAIT_FOR_LISTS`] passed), then encoded with
//! what is drawn over it, so the page never shows plates of one frame on another. A Foxglove
//! client connected to the [`FoxgloveLive`] server counts as someone watching.

use crate::foxglove_live::FoxgloveLive;
use crate::overlay::{self, FrameView, Projector};
use crate::picture::{self, Shrunk};
use crate::stats::{Stats, StatsView};
use hawkeye_shared::clock::monotonic_ns;
use hawkeye_shared::messages::{AimCommand, ArmorList, FrameHeader, Truth};
use hawkeye_shared::services::{self, Ipc, ServiceError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Duration;

/// Longest a shrunk frame waits for its armor list and aim command before it is shown with
/// what has arrived.
pub const WAIT_FOR_LISTS: Duration = Duration::from_millis(150);
/// Frames the server keeps for the page to fetch.
pub const KEPT_FRAMES: usize = 4;
/// Messages of each kind kept by frame number, to pair with a frame.
const KEPT_BY_SEQ: usize = 128;

/// How the view shows the camera.
#[derive(Debug, Clone)]
pub struct ViewOptions {
    /// Widest image served, pixels (the frame is shrunk by a whole factor to fit).
    pub max_width: usize,
    /// Most frames a second shown.
    pub fps: f64,
    /// JPEG quality 1–100.
    pub jpeg_quality: u8,
    /// The frame subscriber is dropped this long after the page last asked for a frame.
    pub idle: Duration,
}

impl Default for ViewOptions {
    fn default() -> Self {
        ViewOptions {
            max_width: 720,
            fps: 15.0,
            jpeg_quality: 70,
            idle: Duration::from_secs(3),
        }
    }
}

/// A frame ready to serve: what is drawn over it and its JPEG.
#[derive(Debug, Clone)]
pub struct Served {
    /// The overlay, served as JSON.
    pub view: FrameView,
    /// The image.
    pub jpeg: Arc<Vec<u8>>,
}

/// State shared between the watcher and the HTTP workers.
#[derive(Debug, Default)]
pub struct Board {
    frames: VecDeque<Served>,
    stats: Option<StatsView>,
    stages: Option<serde_json::Value>,
    watching_frames: bool,
}

/// The watcher's and the server's meeting point.
#[derive(Debug, Default)]
pub struct Shared {
    board: Mutex<Board>,
    new_frame: Condvar,
    last_watch_ns: AtomicU64,
    stop: AtomicBool,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Board> {
        self.board.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Notes that the page wants frames now.
    pub fn touch(&self) {
        self.last_watch_ns.store(monotonic_ns(), Ordering::Relaxed);
    }

    /// Asks the watcher and the workers to end.
    pub fn request_stop(&self) {
        self.stop.store(true, Ordering::Relaxed);
        self.new_frame.notify_all();
    }

    /// Whether an end was asked for.
    pub fn stopping(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// The newest frame after `after`, waiting up to `wait` for one.
    pub fn frame_after(&self, after: Option<u64>, wait: Duration) -> Option<Served> {
        let deadline = std::time::Instant::now() + wait;
        let mut b = self.lock();
        loop {
            if let Some(s) = b.frames.back() {
                if after.is_none_or(|a| s.view.seq > a) {
                    return Some(s.clone());
                }
            }
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() || self.stopping() {
                return None;
            }
            b = self
                .new_frame
                .wait_timeout(b, left)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }

    /// The JPEG of frame `seq`, while it is kept.
    pub fn image(&self, seq: u64) -> Option<Arc<Vec<u8>>> {
        self.lock()
            .frames
            .iter()
            .find(|s| s.view.seq == seq)
            .map(|s| s.jpeg.clone())
    }

    /// The figures, the supervisor's stage list and whether frames are subscribed, as JSON.
    pub fn stats_json(&self) -> serde_json::Value {
        let b = self.lock();
        serde_json::json!({
            "stats": b.stats,
            "stages": b.stages,
            "watching_frames": b.watching_frames,
        })
    }

    /// Sets the supervisor's stage list (from `hawkeye status`'s reply).
    pub fn set_stages(&self, stages: Option<serde_json::Value>) {
        self.lock().stages = stages;
    }

    fn publish(&self, s: Served) {
        let mut b = self.lock();
        if b.frames.len() == KEPT_FRAMES {
            b.frames.pop_front();
        }
        b.frames.push_back(s);
        drop(b);
        self.new_frame.notify_all();
    }
}

/// A bounded map from frame number to the message of that frame.
#[derive(Debug)]
struct BySeq<T>(BTreeMap<u64, T>);

impl<T> BySeq<T> {
    fn new() -> Self {
        BySeq(BTreeMap::new())
    }
    fn put(&mut self, seq: u64, v: T) {
        self.0.insert(seq, v);
        while self.0.len() > KEPT_BY_SEQ {
            self.0.pop_first();
        }
    }
    fn get(&self, seq: u64) -> Option<&T> {
        self.0.get(&seq)
    }
}

/// A frame shrunk and waiting for its lists.
struct Pending {
    header: FrameHeader,
    image: Shrunk,
    since_ns: u64,
}

fn sub<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    service: Result<services::TopicService<T>, ServiceError>,
    what: &str,
    buffer: usize,
) -> Option<Subscriber<Ipc, T, ()>> {
    services::topic_subscriber(service, what, buffer)
        .map_err(|e| tracing::warn!("the view goes without {what}: {e}"))
        .ok()
}

fn drain<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    s: &Option<Subscriber<Ipc, T, ()>>,
    mut f: impl FnMut(&T),
) {
    if let Some(s) = s {
        while let Ok(Some(m)) = s.receive() {
            f(&m);
        }
    }
}

/// Runs the watcher on instance `instance` until `shared` is asked to stop or a signal comes.
///
/// # Errors
/// The instance's node or frame service cannot be opened.
pub fn watch(
    instance: &str,
    projector: &Projector,
    opts: &ViewOptions,
    shared: &Shared,
    foxglove: Option<&FoxgloveLive>,
) -> Result<(), ServiceError> {
    let node = services::create_node(instance, &format!("hawkeye-view-{}", std::process::id()))?;
    let meta = sub(services::meta_service(&node), "frame headers", 256);
    let armors = sub(services::armors_service(&node), "armor lists", 64);
    let aims = sub(services::aim_service(&node), "aim commands", 64);
    let sent = sub(services::sent_service(&node), "sent stamps", 256);
    let scores = sub(services::score_service(&node), "arena scores", 256);
    let truths = sub(services::truth_service(&node), "arena truth", 64);
    let frame_service = services::frame_service(&node)?;
    let mut frames = None;

    let mut stats = Stats::new(monotonic_ns());
    let (mut lists, mut cmds, mut truth) = (BySeq::new(), BySeq::new(), BySeq::new());
    let mut pending: Option<Pending> = None;
    let mut last_taken_ns = 0u64;
    let mut last_stats_ns = 0u64;
    let min_period_ns = (1e9 / opts.fps.max(0.1)) as u64;
    while !shared.stopping() {
        if node.wait(Duration::from_millis(2)).is_err() {
            shared.request_stop();
            break;
        }
        let now = monotonic_ns();
        drain(&meta, |h: &FrameHeader| {
            stats.frame(h.stamps.captured_ns, now)
        });
        drain(&armors, |l: &ArmorList| {
            stats.armor_list();
            lists.put(l.frame_seq, Box::new(*l));
        });
        drain(&aims, |a: &AimCommand| {
            stats.aim(a.fire != 0);
            cmds.put(a.frame_seq, *a);
        });
        drain(&sent, |s| stats.sent(s, now));
        drain(&scores, |s| {
            if s.fired != 0 {
                stats.shot(s.on_plate != 0, now);
            }
        });
        drain(&truths, |t: &Truth| truth.put(t.frame_seq, Box::new(*t)));

        let watched = now.saturating_sub(shared.last_watch_ns.load(Ordering::Relaxed))
            < opts.idle.as_nanos() as u64
            || foxglove.is_some_and(FoxgloveLive::watched);
        if watched && frames.is_none() {
            match services::frame_subscriber(&frame_service) {
                Ok(s) => {
                    tracing::info!("someone is watching: subscribing to the frames");
                    frames = Some(s);
                }
                Err(e) => tracing::warn!("the view cannot subscribe to the frames: {e}"),
            }
        } else if !watched && frames.is_some() {
            tracing::info!("nobody watching: the frame subscriber is dropped");
            frames = None;
            pending = None;
        }
        if let Some(f) = &frames {
            while let Ok(Some(sample)) = f.receive() {
                let h = *sample.user_header();
                if pending.is_some() || h.stamps.captured_ns < last_taken_ns + min_period_ns {
                    continue;
                }
                match picture::shrink(&h, sample.payload(), opts.max_width) {
                    Ok(image) => {
                        last_taken_ns = h.stamps.captured_ns;
                        pending = Some(Pending {
                            header: h,
                            image,
                            since_ns: now,
                        });
                    }
                    Err(e) => tracing::warn!("the view skips a frame: {e}"),
                }
            }
        }
        if let Some(p) = pending.take() {
            let seq = p.header.seq;
            let complete = lists.get(seq).is_some() && cmds.get(seq).is_some();
            if complete || now.saturating_sub(p.since_ns) >= WAIT_FOR_LISTS.as_nanos() as u64 {
                match serve_frame(
                    &p,
                    lists.get(seq).map(|l| &**l),
                    cmds.get(seq),
                    truth.get(seq).map(|t| &**t),
                    projector,
                    opts,
                ) {
                    Ok(s) => {
                        if let Some(f) = foxglove {
                            f.frame(&s);
                        }
                        shared.publish(s);
                    }
                    Err(e) => tracing::warn!("the view skips a frame: {e}"),
                }
            } else {
                pending = Some(p);
            }
        }
        if now.saturating_sub(last_stats_ns) >= 250_000_000 {
            last_stats_ns = now;
            let v = stats.view(now);
            {
                let mut b = shared.lock();
                b.stats = Some(v);
                b.watching_frames = frames.is_some();
            }
            if let Some(f) = foxglove.filter(|f| f.watched()) {
                f.stats(&shared.stats_json());
            }
        }
    }
    Ok(())
}

/// The served form of a pending frame with whatever of its lists arrived.
fn serve_frame(
    p: &Pending,
    list: Option<&ArmorList>,
    cmd: Option<&AimCommand>,
    truth: Option<&Truth>,
    projector: &Projector,
    opts: &ViewOptions,
) -> Result<Served, picture::PictureError> {
    let jpeg = picture::jpeg(&p.image, opts.jpeg_quality, p.header.seq)?;
    let (plates, rune) = list.map(overlay::plates).unwrap_or_default();
    let view = FrameView {
        seq: p.header.seq,
        captured_ns: p.header.stamps.captured_ns,
        width: p.header.width,
        height: p.header.height,
        image_width: p.image.width as u32,
        image_height: p.image.height as u32,
        image: format!("/api/image/{}.jpg", p.header.seq),
        detected: list.is_some(),
        plates,
        rune,
        aim: cmd.map(|c| overlay::aim(c, &p.header, projector)),
        truth: truth.map(overlay::truth_plates).unwrap_or_default(),
    };
    Ok(Served {
        view,
        jpeg: Arc::new(jpeg),
    })
}
