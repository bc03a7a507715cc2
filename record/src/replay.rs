//! Replay: a recording's frames, with their recorded headers, and its gimbal-state history
//! published in place of the sensor, so the detector and predictor run exactly as on the
//! robot; the armor lists and aim commands they publish are collected and hashed.
//!
//! Deterministic when fast: each frame is published only once the previous one's aim command
//! came back, so no frame is skipped, and a replayed frame carries
//! [`frame_flags::REPLAYED`] with `stamps.predictor_start_ns` set to the instant the robot's
//! predictor took that frame's list (from the recorded aim command), which the predictor then
//! aims from instead of its clock. Two fast replays give the same [`ReplaySummary::digest`].
//! At the recorded pace (not fast) the stages keep up or skip frames as on the robot.

use crate::cdr::Cdr;
use crate::reader::{ReadError, Recording};
use hawkeye_shared::messages::{frame_flags, AimCommand, ArmorList, FrameHeader};
use hawkeye_shared::services::{self, names, Ipc, ServiceError};
use iceoryx2::prelude::*;
use std::collections::HashMap;
use std::time::{Duration, Instant};

/// Error of a replay.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The recording cannot be replayed.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// A service or port of the replay instance could not be opened.
    #[error(transparent)]
    Service(#[from] ServiceError),
    /// A stage did not answer a frame.
    #[error("the {stage} did not answer frame {seq} within {waited_ms} ms")]
    NoAnswer {
        /// detector or predictor.
        stage: &'static str,
        /// Frame.
        seq: u64,
        /// How long it was waited for.
        waited_ms: u64,
    },
    /// The stages never came up.
    #[error("the detector and predictor did not open their ports within {0} ms")]
    StagesNotReady(u64),
    /// Publishing failed.
    #[error("cannot publish frame {seq}: {reason}")]
    Publish {
        /// Frame.
        seq: u64,
        /// Why.
        reason: String,
    },
    /// SIGINT/SIGTERM.
    #[error("interrupted")]
    Interrupted,
}

/// What to replay and how.
#[derive(Debug, Clone, Copy)]
pub struct ReplayOptions {
    /// As fast as the stages go, one frame at a time (deterministic). Default: recorded pace.
    pub fast: bool,
    /// Start at this many seconds after the first recorded frame. Default: the start.
    pub from_s: Option<f64>,
    /// End at this many seconds after the first recorded frame. Default: the end.
    pub to_s: Option<f64>,
    /// How long a stage may take to answer one frame. Default: 10 s.
    pub answer_timeout: Duration,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        ReplayOptions {
            fast: false,
            from_s: None,
            to_s: None,
            answer_timeout: Duration::from_secs(10),
        }
    }
}

/// How the replay's armor lists compare with the recorded ones of the same frames.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct Comparison {
    /// Frames with a recorded and a replayed list.
    pub armor_lists_compared: u64,
    /// Of those, lists with the same detections (everything but the stage clocks).
    pub armor_lists_equal: u64,
    /// Frames with a recorded and a replayed aim command.
    pub aim_commands_compared: u64,
    /// Of those, the same command (everything but the stage clocks). A recording that starts
    /// while the predictor already tracks, or in which the detector skipped frames, differs
    /// until the replay's tracks have caught up.
    pub aim_commands_equal: u64,
}

/// What `hawkeye replay --json` prints.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ReplaySummary {
    /// The recording.
    pub file: String,
    /// Frames published.
    pub frames: u64,
    /// Armor lists received.
    pub armor_lists: u64,
    /// Aim commands received.
    pub aim_commands: u64,
    /// FNV-1a 64 (hex) over every armor list in the order received, then every aim command in
    /// the order received (each stream's order is fixed, their interleaving is not): their
    /// CDR encoding with the stage clocks (detector and predictor start and end) zeroed.
    pub digest: String,
    /// The replay's lists against the recorded ones.
    pub recorded: Comparison,
    /// How the replay's plates and commands differ from the recorded ones (what
    /// `--compare` prints; most telling with `--config`).
    pub changes: crate::compare::Changes,
}

/// FNV-1a, 64 bits.
#[derive(Debug, Clone, Copy)]
pub struct Digest(u64);

impl Default for Digest {
    fn default() -> Self {
        Digest(0xcbf2_9ce4_8422_2325)
    }
}

impl Digest {
    /// Adds bytes.
    pub fn update(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 ^= u64::from(*b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    /// Hex value.
    pub fn hex(&self) -> String {
        format!("{:016x}", self.0)
    }

    /// Adds an armor list, its stage clocks zeroed.
    pub fn list(&mut self, list: &ArmorList) {
        self.update(&crate::cdr::encode(&without_clocks_list(list)));
    }

    /// Adds an aim command, its stage clocks zeroed.
    pub fn aim(&mut self, aim: &AimCommand) {
        self.update(&aim_bytes(aim));
    }
}

/// An aim command's CDR encoding with its stage clocks zeroed.
fn aim_bytes(aim: &AimCommand) -> Vec<u8> {
    let mut a = *aim;
    zero_clocks(&mut a.stamps);
    crate::cdr::encode(&a)
}

fn zero_clocks(s: &mut hawkeye_shared::messages::StageStamps) {
    s.detector_start_ns = 0;
    s.detector_end_ns = 0;
    s.predictor_start_ns = 0;
    s.predictor_end_ns = 0;
    s.sent_ns = 0;
}

fn without_clocks_list(list: &ArmorList) -> ArmorList {
    let mut l = *list;
    zero_clocks(&mut l.stamps);
    l
}

/// True when two lists hold the same detections of the same frame: every field compared by
/// its bits, except the stage clocks and the replay's frame flag.
pub fn same_detections(a: &ArmorList, b: &ArmorList) -> bool {
    let mut a = without_clocks_list(a);
    let mut b = without_clocks_list(b);
    a.frame_flags &= !frame_flags::REPLAYED;
    b.frame_flags &= !frame_flags::REPLAYED;
    let mut wa = crate::cdr::CdrWriter::new();
    a.put(&mut wa);
    let mut wb = crate::cdr::CdrWriter::new();
    b.put(&mut wb);
    wa.finish() == wb.finish()
}

/// True when two aim commands are the same but for the stage clocks.
pub fn same_command(a: &AimCommand, b: &AimCommand) -> bool {
    let (mut a, mut b) = (*a, *b);
    zero_clocks(&mut a.stamps);
    zero_clocks(&mut b.stamps);
    crate::cdr::encode(&a) == crate::cdr::encode(&b)
}

/// The instant the robot's predictor took each frame's list: from the recorded aim command of
/// that frame, else the frame's capture plus the median recorded capture → predictor delay
/// (2 ms when no command was recorded).
pub fn predictor_instants(rec: &Recording) -> impl Fn(&FrameHeader) -> u64 {
    // The first command of a frame is its list's; any later one with the same frame is the
    // predictor coasting while no list came (`Predictor::coast`), taken later.
    let mut first: HashMap<u64, &AimCommand> = HashMap::new();
    for a in rec
        .aim_commands
        .iter()
        .filter(|a| a.stamps.predictor_start_ns != 0)
    {
        first.entry(a.frame_seq).or_insert(a);
    }
    let mut delays: Vec<u64> = first
        .values()
        .filter(|a| a.stamps.predictor_start_ns >= a.stamps.captured_ns)
        .map(|a| a.stamps.predictor_start_ns - a.stamps.captured_ns)
        .collect();
    let by_seq: HashMap<u64, u64> = first
        .into_iter()
        .map(|(seq, a)| (seq, a.stamps.predictor_start_ns))
        .collect();
    delays.sort_unstable();
    let median = delays.get(delays.len() / 2).copied().unwrap_or(2_000_000);
    move |h: &FrameHeader| {
        by_seq
            .get(&h.seq)
            .copied()
            .unwrap_or(h.stamps.captured_ns + median)
    }
}

/// The header a replayed frame is published with: the recorded one, flagged
/// [`frame_flags::REPLAYED`], with the robot's predictor instant.
pub fn replayed_header(recorded: &FrameHeader, predictor_start_ns: u64) -> FrameHeader {
    let mut h = *recorded;
    h.flags |= frame_flags::REPLAYED;
    h.stamps.predictor_start_ns = predictor_start_ns;
    h
}

/// Waits until a detector and a predictor have opened their ports on the replay's instance
/// (frame subscriber, list publisher and subscriber, aim publisher).
///
/// # Errors
/// [`ReplayError::StagesNotReady`] after `timeout`; [`ReplayError::Interrupted`] on a signal.
pub fn wait_for_stages(node: &Node<Ipc>, timeout: Duration) -> Result<(), ReplayError> {
    let frames = services::frame_service(node)?;
    let armors = services::armors_service(node)?;
    let aims = services::aim_service(node)?;
    let aim_event = services::wakeup_event(node, names::PREDICTOR_AIM)?;
    let start = Instant::now();
    loop {
        let ready = frames.dynamic_config().number_of_subscribers() >= 1
            && armors.dynamic_config().number_of_publishers() >= 1
            && armors.dynamic_config().number_of_subscribers() >= 1
            && aims.dynamic_config().number_of_publishers() >= 1
            && aim_event.dynamic_config().number_of_notifiers() >= 1;
        if ready {
            return Ok(());
        }
        if start.elapsed() > timeout {
            return Err(ReplayError::StagesNotReady(timeout.as_millis() as u64));
        }
        if node.wait(Duration::from_millis(20)).is_err() {
            return Err(ReplayError::Interrupted);
        }
    }
}

fn port_err(what: &str, e: impl std::fmt::Display) -> ServiceError {
    ServiceError::Port {
        what: what.to_string(),
        reason: e.to_string(),
    }
}

/// Replays `rec` on the instance of `node`, whose detector and predictor are running
/// ([`wait_for_stages`]); subscribe before calling so no output is missed.
///
/// # Errors
/// See [`ReplayError`].
pub fn replay(
    rec: &Recording,
    node: &Node<Ipc>,
    opts: &ReplayOptions,
) -> Result<ReplaySummary, ReplayError> {
    rec.require_raw_frames()?;
    let frame_bytes = rec
        .frame_headers
        .iter()
        .map(|h| h.height as usize * h.stride as usize)
        .max()
        .unwrap_or(0)
        .max(1);
    let frame_service = services::frame_service(node)?;
    let publisher = services::frame_publisher(&frame_service, frame_bytes)?;
    let frame_event = services::wakeup_event(node, names::CAMERA_FRAME)?
        .notifier_builder()
        .create()
        .map_err(|e| port_err("camera/frame notifier", e))?;
    let meta = services::meta_service(node)?
        .publisher_builder()
        .create()
        .map_err(|e| port_err("camera/meta publisher", e))?;
    let states = services::state_service(node)?
        .publisher_builder()
        .create()
        .map_err(|e| port_err("mcu/state publisher", e))?;
    let lists = services::armors_service(node)?
        .subscriber_builder()
        .buffer_size(64)
        .create()
        .map_err(|e| port_err("detector/armors subscriber", e))?;
    let aims = services::aim_service(node)?
        .subscriber_builder()
        .buffer_size(64)
        .create()
        .map_err(|e| port_err("predictor/aim subscriber", e))?;

    let first_t = rec
        .frame_headers
        .first()
        .map_or(0, |h| h.stamps.captured_ns);
    let in_range = |h: &FrameHeader| {
        let s = h.stamps.captured_ns.saturating_sub(first_t) as f64 * 1e-9;
        opts.from_s.is_none_or(|f| s >= f) && opts.to_s.is_none_or(|t| s <= t)
    };
    let recorded: HashMap<u64, ArmorList> =
        rec.armor_lists.iter().map(|l| (l.frame_seq, *l)).collect();
    // The list's own command of each frame: the first (later ones are coast commands).
    let mut recorded_aims: HashMap<u64, AimCommand> = HashMap::new();
    for a in &rec.aim_commands {
        recorded_aims.entry(a.frame_seq).or_insert(*a);
    }
    let instant = predictor_instants(rec);
    let mut gimbal = rec.states.clone();
    gimbal.sort_by_key(|s| s.host_time_ns);
    let mut next_state = 0;

    let mut digest = Digest::default();
    // Aim commands are hashed after the lists: a command may be received before the list it
    // was computed from when the predictor is quicker than this loop's two receives.
    let mut aim_stream: Vec<u8> = Vec::new();
    let mut summary = ReplaySummary {
        file: rec.path.display().to_string(),
        frames: 0,
        armor_lists: 0,
        aim_commands: 0,
        digest: String::new(),
        recorded: Comparison::default(),
        changes: crate::compare::Changes::default(),
    };
    let mut comparer = crate::compare::Comparer::default();
    let take = |summary: &mut ReplaySummary,
                digest: &mut Digest,
                aim_stream: &mut Vec<u8>,
                comparer: &mut crate::compare::Comparer|
     -> (Option<u64>, Option<u64>) {
        let (mut last_list, mut last_aim) = (None, None);
        while let Ok(Some(s)) = lists.receive() {
            let l = *s.payload();
            digest.list(&l);
            summary.armor_lists += 1;
            if let Some(r) = recorded.get(&l.frame_seq) {
                summary.recorded.armor_lists_compared += 1;
                comparer.lists(r, &l);
                if same_detections(r, &l) {
                    summary.recorded.armor_lists_equal += 1;
                }
            }
            last_list = Some(l.frame_seq);
        }
        while let Ok(Some(s)) = aims.receive() {
            let a = *s.payload();
            aim_stream.extend_from_slice(&aim_bytes(&a));
            summary.aim_commands += 1;
            if let Some(r) = recorded_aims.get(&a.frame_seq) {
                summary.recorded.aim_commands_compared += 1;
                comparer.commands(r, &a);
                if same_command(r, &a) {
                    summary.recorded.aim_commands_equal += 1;
                }
            }
            last_aim = Some(a.frame_seq);
        }
        (last_list, last_aim)
    };

    let started = Instant::now();
    let mut pace_origin: Option<u64> = None;
    for frame in rec.frames() {
        let frame = frame?;
        if !in_range(&frame.header) {
            continue;
        }
        let t = frame.header.stamps.captured_ns;
        if !opts.fast {
            let origin = *pace_origin.get_or_insert(t);
            let due = started + Duration::from_nanos(t.saturating_sub(origin));
            while Instant::now() < due {
                if node.wait(Duration::from_micros(500)).is_err() {
                    return Err(ReplayError::Interrupted);
                }
                take(&mut summary, &mut digest, &mut aim_stream, &mut comparer);
            }
        }
        while next_state < gimbal.len() && gimbal[next_state].host_time_ns <= t {
            let _ = states.send_copy(gimbal[next_state]);
            next_state += 1;
        }
        let header = replayed_header(&frame.header, instant(&frame.header));
        let seq = header.seq;
        let sample = publisher
            .loan_slice_uninit(frame.pixels.len())
            .map_err(|e| ReplayError::Publish {
                seq,
                reason: e.to_string(),
            })?;
        let mut sample = sample.write_from_slice(&frame.pixels);
        *sample.user_header_mut() = header;
        sample.send().map_err(|e| ReplayError::Publish {
            seq,
            reason: e.to_string(),
        })?;
        let _ = frame_event.notify();
        let _ = meta.send_copy(header);
        summary.frames += 1;
        if opts.fast {
            let asked = Instant::now();
            let (mut got_list, mut got_aim) = (false, false);
            while !(got_list && got_aim) {
                let (l, a) = take(&mut summary, &mut digest, &mut aim_stream, &mut comparer);
                got_list |= l == Some(seq);
                got_aim |= a == Some(seq);
                if asked.elapsed() > opts.answer_timeout {
                    return Err(ReplayError::NoAnswer {
                        stage: if got_list { "predictor" } else { "detector" },
                        seq,
                        waited_ms: opts.answer_timeout.as_millis() as u64,
                    });
                }
                if !(got_list && got_aim) {
                    std::thread::sleep(Duration::from_micros(100));
                }
            }
            if node.wait(Duration::ZERO).is_err() {
                return Err(ReplayError::Interrupted);
            }
        }
    }
    // At the recorded pace the last outputs may still be on their way.
    let quiet_since = Instant::now();
    while !opts.fast && quiet_since.elapsed() < Duration::from_millis(500) {
        take(&mut summary, &mut digest, &mut aim_stream, &mut comparer);
        std::thread::sleep(Duration::from_millis(5));
    }
    digest.update(&aim_stream);
    summary.digest = digest.hex();
    summary.changes = comparer.changes();
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::messages::StageStamps;

    #[test]
    fn the_digest_ignores_stage_clocks_but_not_detections() {
        let mut a = ArmorList {
            frame_seq: 3,
            count: 1,
            ..Default::default()
        };
        a.armors[0].position = [0.1, 0.2, 3.0];
        let mut b = a;
        b.stamps.detector_start_ns = 123;
        b.stamps.detector_end_ns = 456;
        let (mut da, mut db) = (Digest::default(), Digest::default());
        da.list(&a);
        db.list(&b);
        assert_eq!(da.hex(), db.hex());
        assert!(same_detections(&a, &b));
        b.armors[0].position[2] = 3.0001;
        let mut dc = Digest::default();
        dc.list(&b);
        assert_ne!(da.hex(), dc.hex());
        assert!(!same_detections(&a, &b));
        let mut d = Digest::default();
        d.update(b"a");
        assert_eq!(d.hex(), "af63dc4c8601ec8c", "FNV-1a 64 of \"a\"");
    }

    #[test]
    fn each_frame_is_aimed_from_its_recorded_instant_or_the_median_delay() {
        let aim = |seq: u64, captured: u64, start: u64| AimCommand {
            frame_seq: seq,
            stamps: StageStamps {
                captured_ns: captured,
                predictor_start_ns: start,
                ..Default::default()
            },
            ..Default::default()
        };
        let rec = Recording {
            path: "x.mcap".into(),
            // Frame 2's list, then a coast command for it (no list came for a while).
            aim_commands: vec![
                aim(1, 100, 130),
                aim(2, 200, 250),
                aim(2, 200, 290),
                aim(3, 300, 340),
            ],
            complete: true,
            ..Recording::default()
        };
        let at = predictor_instants(&rec);
        let frame = |seq: u64, captured: u64| FrameHeader {
            seq,
            stamps: StageStamps {
                captured_ns: captured,
                ..Default::default()
            },
            ..Default::default()
        };
        assert_eq!(
            at(&frame(2, 200)),
            250,
            "the recorded instant of the list's own command"
        );
        assert_eq!(at(&frame(9, 900)), 940, "capture + the median delay (40)");
    }

    #[test]
    fn a_replayed_frame_carries_the_robots_predictor_instant() {
        let h = FrameHeader {
            seq: 9,
            flags: frame_flags::ATTITUDE_VALID,
            stamps: StageStamps {
                captured_ns: 1_000,
                published_ns: 1_100,
                ..Default::default()
            },
            ..Default::default()
        };
        let r = replayed_header(&h, 5_000);
        assert_eq!(r.flags, frame_flags::ATTITUDE_VALID | frame_flags::REPLAYED);
        assert_eq!(r.stamps.predictor_start_ns, 5_000);
        assert_eq!((r.seq, r.stamps.captured_ns), (9, 1_000));
    }
}
