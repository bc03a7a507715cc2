//! `hawkeye calibrate … --live`: views straight from a running pipeline's shared memory, and
//! with `--sweep` the gimbal driven through the motion the verb needs over `calibrate/aim`.
//!
//! - [`Feed`]: the newest `camera/frame` sample (pixels copied only for the views kept) and the
//!   `mcu/state` stream (the gimbal's rates at each frame's exposure, and the IMU track of a
//!   timing sweep);
//! - [`Driver`]: a thread publishing one command every 10 ms (track state tracking, fire 0) so
//!   the sensor hands the gimbal to the verb (the sensor's takeover, `hawkeye_sensor::takeover`)
//!   while the verb's own thread searches frames for the board; dropping it stops the commands
//!   and the predictor aims again within 200 ms;
//! - [`stations`], [`sweep`], [`camera_views`]: the views of each verb, as the files and
//!   recordings give them (`crate::calibrate` solves them the same way).

use crate::cli::LiveViews;
use anyhow::{Context, Result};
use hawkeye_calibrate::board::{self, Pattern};
use hawkeye_calibrate::live::{self, StationPicker, ViewPicker};
use hawkeye_calibrate::recorded::{self, StillOptions};
use hawkeye_calibrate::solve::Intrinsics;
use hawkeye_calibrate::sweep::{self, Room};
use hawkeye_calibrate::{pairs, timing, View};
use hawkeye_shared::clock::monotonic_ns;
use hawkeye_shared::frames::yaw_pitch_of;
use hawkeye_shared::messages::{
    frame_flags, track_state, AimCommand, FrameHeader, GimbalState, StageStamps,
};
use hawkeye_shared::services::{self, Ipc};
use hawkeye_shared::Config;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use serde::Serialize;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Gimbal states kept for the rate at a frame's exposure (when not keeping them all), ns.
const STATE_HISTORY_NS: u64 = 1_000_000_000;

/// The running pipeline's frames and gimbal states.
pub(crate) struct Feed {
    node: Node<Ipc>,
    frames: Subscriber<Ipc, [u8], FrameHeader>,
    states: Subscriber<Ipc, GimbalState, ()>,
    history: VecDeque<GimbalState>,
    /// Keep every state (a timing sweep's IMU track), not only the last second.
    pub keep_all_states: bool,
    /// Frames received so far.
    pub frames_seen: usize,
    instance: String,
    /// `serial.camera_to_imu_delay_ms`, ns: a frame's exposure on the states' clock.
    delay_ns: i64,
}

impl Feed {
    /// Subscribes to `instance`'s frames and gimbal states.
    pub fn open(instance: &str, delay_ns: i64) -> Result<Feed> {
        let node = services::create_node(
            instance,
            &format!("hawkeye-calibrate-{}", std::process::id()),
        )?;
        let service = services::frame_service(&node)?;
        let frames = services::frame_subscriber(&service).with_context(|| {
            format!(
                "subscribing to camera/frame of instance {instance:?} (it serves {} subscribers: the detector, a recorder and a view; stop one)",
                services::FRAME_MAX_SUBSCRIBERS
            )
        })?;
        let states = services::topic_subscriber(
            services::state_service(&node),
            "mcu/state",
            services::STATE_MAX_BUFFER,
        )?;
        Ok(Feed {
            node,
            frames,
            states,
            history: VecDeque::new(),
            keep_all_states: false,
            frames_seen: 0,
            instance: instance.to_string(),
            delay_ns,
        })
    }

    fn drain_states(&mut self) {
        while let Ok(Some(s)) = self.states.receive() {
            self.history.push_back(*s);
        }
        if !self.keep_all_states {
            let newest = self.history.back().map_or(0, |s| s.host_time_ns);
            while self
                .history
                .front()
                .is_some_and(|s| s.host_time_ns + STATE_HISTORY_NS < newest)
            {
                self.history.pop_front();
            }
        }
    }

    /// The next frame, waiting up to `timeout` for one, given to `f` while the sample is held
    /// (copy what is kept) with the gimbal's rate at its exposure (rad/s, `None` without states
    /// around it). `Ok(None)` when none came in time.
    ///
    /// # Errors
    /// SIGINT or SIGTERM arrived (the verb stops with what it has not yet solved).
    pub fn next<R>(
        &mut self,
        timeout: Duration,
        f: impl FnOnce(&FrameHeader, &[u8], Option<f64>) -> R,
    ) -> Result<Option<R>> {
        let start = Instant::now();
        loop {
            self.drain_states();
            if let Ok(Some(sample)) = self.frames.receive() {
                self.frames_seen += 1;
                let h = sample.user_header();
                // The frame is newer than the states drained so far: wait (briefly) for the
                // states after its exposure, then take the rate.
                let exposed =
                    u64::try_from(i128::from(h.stamps.captured_ns) + i128::from(self.delay_ns))
                        .unwrap_or(0);
                let waited = Instant::now();
                while self.history.back().is_none_or(|s| s.host_time_ns < exposed)
                    && waited.elapsed() < Duration::from_millis(5)
                {
                    std::thread::sleep(Duration::from_micros(300));
                    self.drain_states();
                }
                // The ring buffer made contiguous in place (rotated, not copied), so the
                // states can be searched as one slice.
                let rate =
                    hawkeye_calibrate::recorded::rate_at(self.history.make_contiguous(), exposed);
                return Ok(Some(f(h, sample.payload(), rate)));
            }
            if start.elapsed() >= timeout {
                return Ok(None);
            }
            if self.node.wait(Duration::from_millis(1)).is_err() {
                anyhow::bail!(
                    "interrupted (SIGINT or SIGTERM) while taking views: nothing solved or written; the gimbal goes back to the predictor"
                );
            }
        }
    }

    /// Like [`Feed::next`], but a silence of `timeout` is an error naming the instance.
    pub fn require<R>(
        &mut self,
        timeout: Duration,
        f: impl FnOnce(&FrameHeader, &[u8], Option<f64>) -> R,
    ) -> Result<R> {
        let instance = self.instance.clone();
        self.next(timeout, f)?.with_context(|| {
            format!(
                "no frame from instance {instance:?} in {:.0} s: is `hawkeye run` running on it (`hawkeye status --instance {instance}`)?",
                timeout.as_secs_f64()
            )
        })
    }

    /// Every state kept, oldest first.
    pub fn states(&self) -> Vec<GimbalState> {
        self.history.iter().copied().collect()
    }
}

/// What the driver commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Motion {
    /// Hold (yaw, pitch), radians, in the MCU's base frame.
    Hold(f64, f64),
    /// The timing swing ([`hawkeye_calibrate::sweep::swing`]) about a centre (yaw, pitch)
    /// within a room, starting at host instant `start_ns`.
    Swing {
        centre: (f64, f64),
        room: hawkeye_calibrate::sweep::Room,
        period_s: f64,
        start_ns: u64,
    },
}

impl Motion {
    /// (yaw, pitch, yaw rate, pitch rate) at host instant `now_ns`.
    fn at(&self, now_ns: u64) -> (f64, f64, f64, f64) {
        match *self {
            Motion::Hold(y, p) => (y, p, 0.0, 0.0),
            Motion::Swing {
                centre,
                room,
                period_s,
                start_ns,
            } => {
                let t = now_ns.saturating_sub(start_ns) as f64 * 1e-9;
                let (y, p, yr, pr) = hawkeye_calibrate::sweep::swing(&room, period_s, t);
                (centre.0 + y, centre.1 + p, yr, pr)
            }
        }
    }
}

/// Period of the driver's commands.
const DRIVE_PERIOD: Duration = Duration::from_millis(10);

/// A thread commanding the gimbal over `calibrate/aim` until dropped.
pub(crate) struct Driver {
    motion: Arc<Mutex<Motion>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<Result<()>>>,
}

impl Driver {
    /// Starts commanding `motion` on `instance`.
    pub fn start(instance: &str, motion: Motion) -> Result<Driver> {
        let shared = Arc::new(Mutex::new(motion));
        let stop = Arc::new(AtomicBool::new(false));
        let (m, s, instance) = (shared.clone(), stop.clone(), instance.to_string());
        // The node and its publisher live on the thread that uses them.
        let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<()>>();
        let thread = std::thread::Builder::new()
            .name("calibrate-drive".into())
            .spawn(move || -> Result<()> {
                let opened = (|| -> Result<_> {
                    let node = services::create_node(
                        &instance,
                        &format!("hawkeye-calibrate-drive-{}", std::process::id()),
                    )?;
                    let publisher = services::calibrate_aim_service(&node)?
                        .publisher_builder()
                        .create()
                        .context("creating the calibrate/aim publisher")?;
                    Ok((node, publisher))
                })();
                let (_node, publisher) = match opened {
                    Ok(p) => {
                        let _ = ready_tx.send(Ok(()));
                        p
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        return Ok(());
                    }
                };
                while !s.load(Ordering::Relaxed) {
                    let now = monotonic_ns();
                    let motion = *m.lock().unwrap_or_else(|e| e.into_inner());
                    let _ = publisher.send_copy(command(motion.at(now), now));
                    std::thread::sleep(DRIVE_PERIOD);
                }
                Ok(())
            })
            .context("starting the gimbal driver thread")?;
        ready_rx
            .recv()
            .context("the gimbal driver thread ended before it opened calibrate/aim")??;
        Ok(Driver {
            motion: shared,
            stop,
            thread: Some(thread),
        })
    }

    /// Commands `motion` from now on.
    pub fn set(&self, motion: Motion) {
        *self.motion.lock().unwrap_or_else(|e| e.into_inner()) = motion;
    }
}

impl Drop for Driver {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The takeover command for (yaw, pitch, yaw rate, pitch rate) at host instant `now_ns`:
/// stamped as computed now (the sensor refuses stale commands), tracking (firmware that follows
/// vision only while it tracks follows the sweep), never fire.
fn command((yaw, pitch, yaw_rate, pitch_rate): (f64, f64, f64, f64), now_ns: u64) -> AimCommand {
    AimCommand {
        stamps: StageStamps {
            predictor_start_ns: now_ns,
            predictor_end_ns: now_ns,
            ..StageStamps::default()
        },
        yaw: yaw as f32,
        pitch: pitch as f32,
        yaw_velocity: yaw_rate as f32,
        pitch_velocity: pitch_rate as f32,
        fire: 0,
        track_state: track_state::TRACKING,
        ..AimCommand::default()
    }
}

/// What `--live` gave a fixed-board verb (the `live` object of `hand-eye --json`).
#[derive(Debug, Default, Serialize)]
pub(crate) struct LiveSummary {
    /// Frames received.
    pub frames: usize,
    /// Stations taken.
    pub stations: usize,
    /// Stations the sweep planned (0 without --sweep).
    pub planned: usize,
    /// Frames taken while the gimbal turned faster than --still-rad-s.
    pub moving: usize,
    /// Frames without a valid attitude.
    pub no_attitude: usize,
}

/// The instance `--live` attaches to and the configuration believed in: --config (its
/// instance unless --instance), else the running supervisor's own configuration, of which
/// nothing is written.
pub(crate) fn believed(
    live: &LiveViews,
    config: Option<&std::path::Path>,
) -> Result<(String, Config)> {
    if let Some(path) = config {
        let cfg = Config::load(Some(path)).context("loading --config")?;
        let instance = live
            .instance
            .clone()
            .unwrap_or_else(|| cfg.instance.clone());
        return Ok((instance, cfg));
    }
    let instance = live
        .instance
        .clone()
        .unwrap_or_else(|| Config::default().instance);
    services::validate_instance(&instance)?;
    let file = crate::paths::instance_dir(&instance).join("config.toml");
    let text = crate::record::running_config(&file).with_context(|| {
        format!("no running pipeline on instance {instance:?} ({} is missing): start `hawkeye run`, or name it with --instance", file.display())
    })?;
    let cfg = Config::from_toml_str(&text, &file.display().to_string())
        .with_context(|| format!("loading the running configuration {}", file.display()))?;
    Ok((instance, cfg))
}

/// One frame as the verbs use it: header, grey image, rate at its exposure.
struct Grabbed {
    header: FrameHeader,
    image: board::GrayImage,
    rate: Option<f64>,
}

/// The next frame with an attitude, turned grey, within `timeout`.
fn grab_with_attitude(feed: &mut Feed, timeout: Duration) -> Result<Grabbed> {
    let start = Instant::now();
    loop {
        let left = timeout.saturating_sub(start.elapsed());
        let got = feed.require(left.max(Duration::from_millis(1)), |h, px, rate| {
            (h.flags & frame_flags::ATTITUDE_VALID != 0).then(|| {
                recorded::gray_of(h, px).map(|image| Grabbed {
                    header: *h,
                    image,
                    rate,
                })
            })
        })?;
        if let Some(g) = got {
            return Ok(g?);
        }
        if start.elapsed() >= timeout {
            anyhow::bail!(
                "no frame with a gimbal attitude in {:.0} s: is the MCU connected (`hawkeye status`)?",
                timeout.as_secs_f64()
            );
        }
    }
}

/// The sweep's centre (the gimbal's yaw and pitch now, radians) and the room the board
/// leaves in the image, from the first frame with an attitude; refused when the board is not
/// in view or fills it.
fn plan_room(feed: &mut Feed, pattern: &Pattern, cam: &Intrinsics) -> Result<((f64, f64), Room)> {
    const MAX_OFFSET_DEG: f64 = 15.0;
    const MIN_OFFSET_DEG: f64 = 1.0;
    let g = grab_with_attitude(feed, Duration::from_secs(5))?;
    let q = recorded::attitude_of(&g.header).context("the frame's attitude is not a rotation")?;
    let points = board::find(&g.image, pattern)?.with_context(|| {
        format!("no {pattern} in view: point the gimbal at the board before the sweep (check --board, --cols and --rows)")
    })?;
    let size = (g.image.width, g.image.height);
    let margin = 0.06 * f64::from(size.0);
    let room = Room::for_board(&points, size, cam, margin, MAX_OFFSET_DEG.to_radians());
    if !room.allows(MIN_OFFSET_DEG.to_radians()) {
        anyhow::bail!(
            "the board leaves too little room in the image to sweep ({room:?} rad each way; at least {MIN_OFFSET_DEG}° is needed about both axes): centre it, or move it further away"
        );
    }
    Ok((yaw_pitch_of(&q), room))
}

/// Takes one still view per station: with `--sweep` driving the gimbal through a grid over the
/// board's room, else while the gimbal is moved by hand, until `wanted` stations or
/// `--live-s`. Views are named by frame, attitudes as the sensor stamped them.
pub(crate) fn stations(
    live: &LiveViews,
    instance: &str,
    cfg: &Config,
    pattern: &Pattern,
    cam: &Intrinsics,
    still: StillOptions,
    wanted: usize,
) -> Result<(Vec<View>, Vec<pairs::Attitude>, LiveSummary)> {
    let delay_ns = (cfg.serial.camera_to_imu_delay_ms * 1e6) as i64;
    let mut feed = Feed::open(instance, delay_ns)?;
    let mut taker = StationTaker {
        picker: StationPicker::new(still, 1.0),
        still,
        views: Vec::new(),
        attitudes: Vec::new(),
        summary: LiveSummary::default(),
    };
    let deadline = Instant::now() + Duration::from_secs_f64(live.live_s.max(1.0));
    if live.sweep {
        let (centre, room) = plan_room(&mut feed, pattern, cam)?;
        let (n_yaw, n_pitch) = grid_for(wanted);
        let plan = sweep::stations(&room, n_yaw, n_pitch);
        taker.summary.planned = plan.len();
        tracing::info!(
            "sweeping {} stations: yaw {:+.1}° to {:+.1}°, pitch {:+.1}° to {:+.1}° about ({:+.2}°, {:+.2}°)",
            plan.len(),
            room.yaw.0.to_degrees(),
            room.yaw.1.to_degrees(),
            room.pitch.0.to_degrees(),
            room.pitch.1.to_degrees(),
            centre.0.to_degrees(),
            centre.1.to_degrees()
        );
        let taken = drive_through(instance, centre, &plan, deadline, || taker.offer(&mut feed))?;
        for k in taken
            .iter()
            .enumerate()
            .filter(|(_, &t)| !t)
            .map(|(k, _)| k)
        {
            tracing::warn!(
                "station {} of {}: the gimbal did not settle below {} rad/s within {:.0} s; went on",
                k + 1,
                plan.len(),
                still.max_rate_rad_s,
                STATION_TIMEOUT.as_secs_f64()
            );
        }
    } else {
        tracing::info!(
            "taking {wanted} stations from instance {instance:?}: move the gimbal to a new attitude and hold it still for a moment, {wanted} times (both axes)"
        );
        while taker.attitudes.len() < wanted && Instant::now() < deadline {
            taker.offer(&mut feed)?;
        }
    }
    let StationTaker {
        views,
        attitudes,
        mut summary,
        ..
    } = taker;
    summary.frames = feed.frames_seen;
    summary.stations = attitudes.len();
    if attitudes.is_empty() {
        anyhow::bail!(
            "no still station in {} frames of instance {instance:?}: {} were taken while the gimbal turned faster than {} rad/s and {} had no attitude; hold the gimbal still for at least {} frames at each station",
            summary.frames,
            summary.moving,
            still.max_rate_rad_s,
            summary.no_attitude,
            still.min_frames
        );
    }
    Ok((views, attitudes, summary))
}

/// The stations taken so far and the counts of the frames passed over.
struct StationTaker {
    picker: StationPicker,
    still: StillOptions,
    views: Vec<View>,
    attitudes: Vec<pairs::Attitude>,
    summary: LiveSummary,
}

impl StationTaker {
    /// One frame through the picker; true when it became a station.
    fn offer(&mut self, feed: &mut Feed) -> Result<bool> {
        let (picker, summary, max_rate) = (
            &mut self.picker,
            &mut self.summary,
            self.still.max_rate_rad_s,
        );
        let taken = feed.require(Duration::from_secs(5), |h, px, rate| {
            let Some(q) = recorded::attitude_of(h) else {
                summary.no_attitude += 1;
                picker.offer(None, 0.0);
                return Ok(None);
            };
            let rate = rate.unwrap_or(f64::INFINITY);
            if rate > max_rate {
                summary.moving += 1;
            }
            if !picker.offer(Some(q), rate) {
                return Ok(None);
            }
            recorded::gray_of(h, px).map(|image| Some((h.seq, q, rate, image)))
        })??;
        let Some((seq, q, rate, image)) = taken else {
            return Ok(false);
        };
        let name = recorded::frame_name(seq);
        let (yaw, pitch) = yaw_pitch_of(&q);
        tracing::info!(
            "station {} taken: {name}, yaw {:+.2}°, pitch {:+.2}°",
            self.attitudes.len() + 1,
            yaw.to_degrees(),
            pitch.to_degrees()
        );
        self.views.push(View {
            name: name.clone(),
            image,
        });
        self.attitudes.push(pairs::Attitude {
            name,
            gimbal_to_base: q,
            rate_rad_s: Some(rate),
        });
        Ok(true)
    }
}

/// Drives the gimbal (the verb's own [`Driver`]) to each station of `plan` (yaw, pitch
/// offsets from `centre`, radians, the MCU's base frame) in turn and calls `at_station` until it
/// says the station is done, for at most [`STATION_TIMEOUT`] a station and not past
/// `deadline`; then holds the centre again for a moment before the gimbal goes back to the
/// predictor. Whether each station was done, in plan order.
fn drive_through(
    instance: &str,
    centre: (f64, f64),
    plan: &[(f64, f64)],
    deadline: Instant,
    mut at_station: impl FnMut() -> Result<bool>,
) -> Result<Vec<bool>> {
    let driver = Driver::start(instance, Motion::Hold(centre.0, centre.1))?;
    let mut done = Vec::with_capacity(plan.len());
    for (dy, dp) in plan {
        driver.set(Motion::Hold(centre.0 + dy, centre.1 + dp));
        let until = Instant::now() + STATION_TIMEOUT;
        let mut took = false;
        while !took && Instant::now() < until.min(deadline) {
            took = at_station()?;
        }
        done.push(took);
    }
    driver.set(Motion::Hold(centre.0, centre.1));
    std::thread::sleep(Duration::from_millis(300));
    Ok(done)
}

/// Longest the sweep waits at one station for the gimbal to settle.
const STATION_TIMEOUT: Duration = Duration::from_secs(4);

/// The sweep's grid for about `wanted` stations: 4 × 3 for 12, wider in yaw, at least 3 × 2.
fn grid_for(wanted: usize) -> (usize, usize) {
    let pitch = ((wanted as f64 / 1.33).sqrt().round() as usize).max(2);
    let yaw = wanted.div_ceil(pitch).max(3);
    (yaw, pitch)
}

/// What `calibrate timing` works on.
pub(crate) struct SweepInput {
    /// The views of the board.
    pub views: Vec<View>,
    /// Each view's name and capture stamp, seconds.
    pub frames: Vec<(String, f64)>,
    /// The IMU's attitude stream, on the frames' clock.
    pub imu: timing::ImuTrack,
    /// The file that names the views, in errors.
    pub source: std::path::PathBuf,
}

/// A timing sweep's frames (grey, named, stamped in seconds after the first) and the IMU
/// track over it: `--sweep` swings the gimbal over the board's room, else it is swung by hand;
/// frames are taken for `sweep_s` seconds, thinned evenly to at most `max_views`.
pub(crate) fn sweep(
    live: &LiveViews,
    instance: &str,
    cfg: &Config,
    pattern: &Pattern,
    cam: &Intrinsics,
    sweep_s: f64,
    max_views: usize,
) -> Result<SweepInput> {
    // An IMU gap longer than 20 ms is a dropout, as for a recording.
    const MAX_GAP_S: f64 = 0.02;
    const SWING_PERIOD_S: f64 = 1.5;
    let delay_ns = (cfg.serial.camera_to_imu_delay_ms * 1e6) as i64;
    let mut feed = Feed::open(instance, delay_ns)?;
    let driver = if live.sweep {
        let (centre, room) = plan_room(&mut feed, pattern, cam)?;
        tracing::info!(
            "swinging the gimbal for {sweep_s:.1} s over yaw ±{:.1}°, pitch ±{:.1}°",
            0.8 * (-room.yaw.0).min(room.yaw.1).to_degrees(),
            0.8 * (-room.pitch.0).min(room.pitch.1).to_degrees()
        );
        let d = Driver::start(
            instance,
            Motion::Swing {
                centre,
                room,
                period_s: SWING_PERIOD_S,
                start_ns: monotonic_ns(),
            },
        )?;
        // The first swing's start (a step in rate) is left out.
        std::thread::sleep(Duration::from_millis(300));
        Some((d, centre))
    } else {
        tracing::info!("swing the gimbal about both axes before the board for {sweep_s:.1} s");
        None
    };
    feed.keep_all_states = true;
    let mut all: Vec<(FrameHeader, board::GrayImage)> = Vec::new();
    let start = Instant::now();
    while start.elapsed().as_secs_f64() < sweep_s {
        let g = feed.require(Duration::from_secs(5), |h, px, _| {
            recorded::gray_of(h, px).map(|image| (*h, image))
        })??;
        all.push(g);
    }
    if let Some((d, centre)) = driver {
        d.set(Motion::Hold(centre.0, centre.1));
        std::thread::sleep(Duration::from_millis(300));
    }
    let step = all.len().div_ceil(max_views.max(1)).max(1);
    let origin = all.first().map_or(0, |(h, _)| h.stamps.captured_ns);
    let states = on_mcu_clock(feed.states());
    let (imu, dropped) = recorded::imu_track(&states, origin, MAX_GAP_S);
    tracing::info!(
        "sweep: {} frames ({} searched), {} gimbal states over {:.2} s",
        all.len(),
        all.len().div_ceil(step),
        states.len(),
        states
            .last()
            .zip(states.first())
            .map_or(0.0, |(b, a)| (b.host_time_ns - a.host_time_ns) as f64
                * 1e-9)
    );
    if imu.samples().len() < 2 {
        anyhow::bail!(
            "instance {instance:?} published {} usable gimbal states during the sweep ({dropped} with a non-finite attitude): the timing needs the IMU's stream (is the MCU connected?)",
            imu.samples().len()
        );
    }
    let taken: Vec<_> = all.into_iter().step_by(step).collect();
    let headers: Vec<FrameHeader> = taken.iter().map(|(h, _)| *h).collect();
    let frames = recorded::sweep_frames(&headers, origin);
    let views = taken
        .into_iter()
        .map(|(h, image)| View {
            name: recorded::frame_name(h.seq),
            image,
        })
        .collect();
    Ok(SweepInput {
        views,
        frames,
        imu,
        source: format!("the sweep on instance {instance}").into(),
    })
}

/// Board views for the intrinsics: each frame searched for the board, kept when it stands
/// somewhere new ([`ViewPicker`]), with progress and the regions never reached logged; with
/// `--sweep` the gimbal is driven through a grid over the board's room and one settled view
/// taken at each station. Until `wanted` views or `--live-s`.
pub(crate) fn camera_views(
    live: &LiveViews,
    instance: &str,
    cfg: &Config,
    pattern: &Pattern,
    cam: &Intrinsics,
    wanted: usize,
) -> Result<Vec<View>> {
    let delay_ns = (cfg.serial.camera_to_imu_delay_ms * 1e6) as i64;
    let mut feed = Feed::open(instance, delay_ns)?;
    let size = (cfg.camera.width, cfg.camera.height);
    let mut picker = ViewPicker::new(size, 0.03 * size.0 as f32);
    let mut views = Vec::new();
    let deadline = Instant::now() + Duration::from_secs_f64(live.live_s.max(1.0));
    let mut wanted = wanted;
    let plan = if live.sweep {
        let (centre, room) = plan_room(&mut feed, pattern, cam)?;
        let (n_yaw, n_pitch) = grid_for(wanted);
        let plan = sweep::stations(&room, n_yaw, n_pitch);
        wanted = plan.len();
        Some((centre, plan))
    } else {
        None
    };
    let mut keep = |g: Grabbed, views: &mut Vec<View>| -> Result<()> {
        let Some(points) = board::find(&g.image, pattern)? else {
            return Ok(());
        };
        if !picker.offer(&points) {
            return Ok(());
        }
        let coverage = picker.coverage(8);
        let missing = live::missing_regions(&coverage);
        tracing::info!(
            "view {}/{wanted} taken ({}): coverage {:.0} %{}",
            picker.views(),
            recorded::frame_name(g.header.seq),
            100.0 * coverage.fraction,
            if missing.is_empty() {
                String::new()
            } else {
                format!("; never reached: {}", missing.join(", "))
            }
        );
        views.push(View {
            name: recorded::frame_name(g.header.seq),
            image: g.image,
        });
        Ok(())
    };
    if let Some((centre, plan)) = plan {
        tracing::info!("sweeping {} stations over the board's room", plan.len());
        let mut settle = StationPicker::new(StillOptions::default(), 0.0);
        drive_through(instance, centre, &plan, deadline, || {
            let g = grab_with_attitude(&mut feed, Duration::from_secs(5))?;
            let q = recorded::attitude_of(&g.header);
            if !settle.offer(q, g.rate.unwrap_or(f64::INFINITY)) {
                return Ok(false);
            }
            keep(g, &mut views)?;
            Ok(true)
        })?;
    } else {
        tracing::info!(
            "taking {wanted} views from instance {instance:?}: move the board through the whole image, near and far, tilted each way"
        );
        while views.len() < wanted && Instant::now() < deadline {
            let g = feed.require(Duration::from_secs(5), |h, px, rate| {
                recorded::gray_of(h, px).map(|image| Grabbed {
                    header: *h,
                    image,
                    rate,
                })
            })??;
            keep(g, &mut views)?;
        }
    }
    Ok(views)
}

/// `states` on the MCU's clock mapped as the sensor maps it ([`recorded::mcu_clock_states`]),
/// or as received when the MCU stamps do not increase (logged).
pub(crate) fn on_mcu_clock(states: Vec<GimbalState>) -> Vec<GimbalState> {
    match recorded::mcu_clock_states(&states) {
        Some(mapped) => mapped,
        None => {
            tracing::warn!(
                "the gimbal states' MCU stamps do not increase (no MCU clock, or it reset): using their receipt stamps, late by the link's jitter"
            );
            states
        }
    }
}
