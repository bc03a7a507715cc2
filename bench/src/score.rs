//! The arena's truth against the pipeline's output, for `hawkeye run --json`: the detector's
//! lists scored against the simulator's ground truth (`sim/truth`: recall, false positives,
//! labels, corner, position, yaw and attitude errors), and the simulator's aim scores
//! (`sim/score`: virtual shots of every command, projectiles fired, hits, misses joined with
//! their commands' latency, rune activations). The supervisor's monitor receives the samples
//! and hands them to an [`ArenaScore`]; nothing here touches iceoryx2.

use crate::hist::{hist, percentiles};
use hawkeye_shared::frames::quat_from_wire;
use hawkeye_shared::messages::{rune_event, AimScore, ArmorColor, ArmorList, Truth};
use hawkeye_sim::truth::{match_detections, FrameMatch};
use hdrhistogram::Histogram;
use serde::Serialize;
use std::collections::VecDeque;

/// Truth frames kept while waiting for the detector's list of the same frame.
const TRUTH_BACKLOG: usize = 64;

/// The detector scored against the arena's ground truth, accumulated over frames.
pub struct DetectionStats {
    /// Frames scored (an armor list matched with its truth).
    pub frames: u64,
    /// Visible true plates of the enemy colour.
    pub visible: u64,
    /// Of those, detected.
    pub detected: u64,
    /// Detected with the right label.
    pub label_ok: u64,
    /// Detections matching no visible true plate.
    pub false_positives: u64,
    /// Mean corner error per detected plate, hundredths of a pixel.
    pub corner_err_cpx: Histogram<u64>,
    /// PnP position error, millimetres.
    pub position_err_mm: Histogram<u64>,
    /// |Plate yaw error| of the PnP orientation, hundredths of a degree.
    pub yaw_err_cdeg: Histogram<u64>,
    /// Angle between the attitude a frame's header carried (the IMU's, at the capture stamp)
    /// and the true gimbal attitude the frame was rendered through, millidegrees.
    pub attitude_err_mdeg: Histogram<u64>,
    /// (visible, detected) true plates by view angle, [`ANGLE_BIN_DEG`]-wide bins from head-on.
    pub by_angle: [(u64, u64); ANGLE_BINS],
}

/// Width of the view-angle bins of [`DetectionStats::by_angle`], degrees.
pub const ANGLE_BIN_DEG: f32 = 15.0;
/// Bins of [`DetectionStats::by_angle`] (0–90°; the last takes anything steeper).
pub const ANGLE_BINS: usize = 6;

/// The view-angle bin (0..[`ANGLE_BINS`]) of a plate seen `deg` degrees off head-on: bins are
/// [`ANGLE_BIN_DEG`] wide, the last takes anything steeper, negative angles fall in the first.
pub fn view_angle_bin(deg: f32) -> usize {
    ((deg.max(0.0) / ANGLE_BIN_DEG) as usize).min(ANGLE_BINS - 1)
}

impl Default for DetectionStats {
    fn default() -> Self {
        DetectionStats {
            frames: 0,
            visible: 0,
            detected: 0,
            label_ok: 0,
            false_positives: 0,
            corner_err_cpx: hist(),
            position_err_mm: hist(),
            yaw_err_cdeg: hist(),
            attitude_err_mdeg: hist(),
            by_angle: [(0, 0); ANGLE_BINS],
        }
    }
}

impl DetectionStats {
    /// Adds the attitude a list carried (from its frame's header) against its frame's truth;
    /// nothing when either is not a unit quaternion.
    pub fn add_attitude(&mut self, header: [f32; 4], truth: [f32; 4]) {
        if let (Some(a), Some(b)) = (quat_from_wire(header), quat_from_wire(truth)) {
            let _ = self
                .attitude_err_mdeg
                .record((a.angle_to(&b).to_degrees() * 1000.0).round().max(1.0) as u64);
        }
    }

    /// Adds one scored frame.
    pub fn add(&mut self, m: &FrameMatch) {
        self.frames += 1;
        self.visible += u64::from(m.visible);
        self.detected += m.matched.len() as u64;
        self.false_positives += u64::from(m.false_positives);
        for &(angle, found) in &m.by_angle {
            let bin = view_angle_bin(angle);
            self.by_angle[bin].0 += 1;
            self.by_angle[bin].1 += u64::from(found);
        }
        for p in &m.matched {
            self.label_ok += p.label_ok as u64;
            let _ = self
                .corner_err_cpx
                .record((p.corner_err_px * 100.0).round().max(1.0) as u64);
            let _ = self
                .position_err_mm
                .record((p.position_err_m * 1000.0).round().max(1.0) as u64);
            let _ = self
                .yaw_err_cdeg
                .record((p.yaw_err_deg.abs() * 100.0).round().max(1.0) as u64);
        }
    }

    /// Summary: recall, false positives, label accuracy, corner error (px) and position error
    /// (mm) percentiles.
    pub fn json(&self) -> serde_json::Value {
        let ratio = |a: u64, b: u64| if b == 0 { 0.0 } else { a as f64 / b as f64 };
        let px = |h: &Histogram<u64>, q: f64| h.value_at_quantile(q) as f64 / 100.0;
        serde_json::json!({
            "frames": self.frames,
            "visible_plates": self.visible,
            "detected": self.detected,
            "recall": ratio(self.detected, self.visible),
            "false_positives": self.false_positives,
            "label_accuracy": ratio(self.label_ok, self.detected),
            "corner_err_px": {
                "p50": px(&self.corner_err_cpx, 0.5),
                "p99": px(&self.corner_err_cpx, 0.99),
                "max": self.corner_err_cpx.max() as f64 / 100.0,
            },
            "position_err_mm": percentiles(&self.position_err_mm),
            "recall_by_view_angle": self
                .by_angle
                .iter()
                .enumerate()
                .filter(|(_, (visible, _))| *visible > 0)
                .map(|(i, &(visible, detected))| serde_json::json!({
                    "deg": i as f32 * ANGLE_BIN_DEG,
                    "visible": visible,
                    "recall": ratio(detected, visible),
                }))
                .collect::<Vec<_>>(),
            "attitude_err_deg": {
                "p50": self.attitude_err_mdeg.value_at_quantile(0.5) as f64 / 1000.0,
                "p99": self.attitude_err_mdeg.value_at_quantile(0.99) as f64 / 1000.0,
                "max": self.attitude_err_mdeg.max() as f64 / 1000.0,
            },
            "yaw_err_deg": {
                "p50": px(&self.yaw_err_cdeg, 0.5),
                "p95": px(&self.yaw_err_cdeg, 0.95),
                "p99": px(&self.yaw_err_cdeg, 0.99),
            },
        })
    }
}

/// Recent frames kept to join a fired shot with its command's latency.
const SHOT_JOIN_BACKLOG: usize = 512;
/// Missed shots listed in the summary (the first ones of the run).
const MISSED_SHOTS_LISTED: usize = 50;

/// One fired projectile that missed, with the command it came from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MissedShot {
    /// Frame the command was computed from.
    pub frame_seq: u64,
    /// Seconds from the monitor's start.
    pub t_s: f64,
    /// Closest approach to the nearest plate centre, metres.
    pub miss_m: f32,
    /// Capture → command written to the MCU, microseconds; `None` when not known.
    pub capture_to_sent_us: Option<u64>,
}

/// Fired shots joined with their commands' capture → sent latency (simulated MCU only, which
/// scores each command with its frame): whether misses come from late commands.
pub struct ShotLog {
    captured: VecDeque<(u64, u64)>,
    sent: VecDeque<(u64, u64)>,
    hit_latency_us: Histogram<u64>,
    miss_latency_us: Histogram<u64>,
    misses: Vec<MissedShot>,
    missed: u64,
}

impl Default for ShotLog {
    fn default() -> Self {
        ShotLog {
            captured: VecDeque::new(),
            sent: VecDeque::new(),
            hit_latency_us: hist(),
            miss_latency_us: hist(),
            misses: Vec::new(),
            missed: 0,
        }
    }
}

impl ShotLog {
    /// A detector list: frame `seq` was captured at `captured_ns`.
    pub fn list(&mut self, seq: u64, captured_ns: u64) {
        if self.captured.len() >= SHOT_JOIN_BACKLOG {
            self.captured.pop_front();
        }
        self.captured.push_back((seq, captured_ns));
    }

    /// A command of the frame captured at `captured_ns` was written to the MCU at `sent_ns`.
    pub fn sent(&mut self, captured_ns: u64, sent_ns: u64) {
        if self.sent.len() >= SHOT_JOIN_BACKLOG {
            self.sent.pop_front();
        }
        self.sent.push_back((captured_ns, sent_ns));
    }

    /// A fired shot of the command of frame `frame_seq` (0: unknown), `t_s` into the run.
    pub fn shot(&mut self, frame_seq: u64, on_plate: bool, miss_m: f32, t_s: f64) {
        let latency = (frame_seq != 0)
            .then(|| self.captured.iter().rev().find(|(s, _)| *s == frame_seq))
            .flatten()
            .and_then(|&(_, c)| self.sent.iter().rev().find(|(cap, _)| *cap == c))
            .map(|&(c, s)| s.saturating_sub(c) / 1_000);
        if let Some(us) = latency {
            let h = if on_plate {
                &mut self.hit_latency_us
            } else {
                &mut self.miss_latency_us
            };
            let _ = h.record(us.max(1));
        }
        if !on_plate {
            self.missed += 1;
            if self.misses.len() < MISSED_SHOTS_LISTED {
                self.misses.push(MissedShot {
                    frame_seq,
                    t_s,
                    miss_m,
                    capture_to_sent_us: latency,
                });
            }
        }
    }

    /// Summary: capture → sent latency of hits and of misses, and the first missed shots.
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "hit_capture_to_sent_us": percentiles(&self.hit_latency_us),
            "miss_capture_to_sent_us": percentiles(&self.miss_latency_us),
            "missed": self.missed,
            "missed_shots": self.misses,
        })
    }
}

/// Everything scored against the arena: detections against the truth of their frames, and the
/// simulator's aim scores and fired shots. Times are seconds from the monitor's start, as the
/// caller passes them.
pub struct ArenaScore {
    pending_truth: VecDeque<Truth>,
    /// Detection scored against the arena's ground truth.
    pub detection: DetectionStats,
    /// Projectiles the simulated shooter fired.
    pub shots: u64,
    /// Fired projectiles that hit a plate.
    pub hits: u64,
    /// Aim commands with a target scored as virtual shots.
    pub scored: u64,
    /// Scored commands whose virtual shot passed through the plate.
    pub on_plate: u64,
    /// Miss distance histogram, millimetres.
    pub miss_mm: Histogram<u64>,
    /// Sum of the miss distances of fired projectiles, metres.
    pub shot_miss_sum_m: f64,
    /// Seconds from the monitor's start to the first hit.
    pub first_hit_s: Option<f64>,
    /// Fired shots joined with their commands.
    pub shot_log: ShotLog,
    /// Fired projectiles that activated the power rune (the fifth good hit).
    pub rune_activations: u64,
    /// Fired projectiles that hit a rune target other than the lit one (the rune reset).
    pub rune_resets: u64,
    /// Seconds from the monitor's start to the first detected frame whose ground truth shows
    /// a target (a visible enemy plate, or a lit rune target): when aiming could begin.
    pub first_target_s: Option<f64>,
    /// Fired projectiles beyond this many are not counted (`bench aim --shots N`).
    pub shot_limit: Option<u64>,
}

impl Default for ArenaScore {
    fn default() -> Self {
        ArenaScore {
            pending_truth: VecDeque::new(),
            detection: DetectionStats::default(),
            shots: 0,
            hits: 0,
            scored: 0,
            on_plate: 0,
            miss_mm: hist(),
            shot_miss_sum_m: 0.0,
            first_hit_s: None,
            shot_log: ShotLog::default(),
            rune_activations: 0,
            rune_resets: 0,
            first_target_s: None,
            shot_limit: None,
        }
    }
}

impl ArenaScore {
    /// A frame's ground truth, kept (the last [`TRUTH_BACKLOG`]) until the detector's list of
    /// the same frame arrives.
    pub fn truth(&mut self, t: Truth) {
        self.pending_truth.push_back(t);
        if self.pending_truth.len() > TRUTH_BACKLOG {
            self.pending_truth.pop_front();
        }
    }

    /// A detector list, received `t_s` seconds into the run: scored against its frame's truth
    /// when that is still kept (older truths are dropped), and remembered for the shot log.
    pub fn list(&mut self, l: &ArmorList, t_s: f64) {
        while self
            .pending_truth
            .front()
            .is_some_and(|t| t.frame_seq < l.frame_seq)
        {
            self.pending_truth.pop_front();
        }
        if let Some(t) = self
            .pending_truth
            .front()
            .filter(|t| t.frame_seq == l.frame_seq)
        {
            let enemy = ArmorColor::from_u8(l.enemy_color);
            let m = match_detections(t, l, enemy);
            self.detection.add(&m);
            self.detection.add_attitude(l.attitude, t.gimbal_attitude);
            let target_in_view = t
                .plates()
                .iter()
                .any(|p| p.visible == 1 && p.color == enemy as u8)
                || (t.rune_mode != 0 && t.rune_active != 255);
            if target_in_view && self.first_target_s.is_none() {
                self.first_target_s = Some(t_s);
            }
        }
        self.shot_log.list(l.frame_seq, l.stamps.captured_ns);
    }

    /// A command of the frame captured at `captured_ns` was written to the MCU at `sent_ns`.
    pub fn sent(&mut self, captured_ns: u64, sent_ns: u64) {
        self.shot_log.sent(captured_ns, sent_ns);
    }

    /// One of the simulator's aim scores, received `t_s` seconds into the run: a fired
    /// projectile (counted up to [`ArenaScore::shot_limit`]) or a command's virtual shot.
    pub fn score(&mut self, sc: &AimScore, t_s: f64) {
        if sc.fired == 1 {
            if self.shot_limit.is_some_and(|n| self.shots >= n) {
                return;
            }
            self.shots += 1;
            tracing::debug!(
                "shot {} at {t_s:.3} s: miss {:.3} m, on plate {}, rune event {}",
                self.shots,
                sc.miss_m,
                sc.on_plate,
                sc.rune_event
            );
            self.hits += sc.on_plate as u64;
            self.shot_log
                .shot(sc.frame_seq, sc.on_plate == 1, sc.miss_m, t_s);
            self.rune_activations += (sc.rune_event & rune_event::ACTIVATED != 0) as u64;
            self.rune_resets += (sc.rune_event & rune_event::RESET != 0) as u64;
            self.shot_miss_sum_m += sc.miss_m as f64;
            if sc.on_plate == 1 && self.first_hit_s.is_none() {
                self.first_hit_s = Some(t_s);
            }
        } else if sc.had_target == 1 {
            self.scored += 1;
            self.on_plate += sc.on_plate as u64;
            let _ = self
                .miss_mm
                .record(((sc.miss_m as f64 * 1000.0).max(1.0)) as u64);
        }
    }

    /// Seconds from the first frame with a target in view to the first hit.
    pub fn time_to_first_hit_s(&self) -> Option<f64> {
        Some((self.first_hit_s? - self.first_target_s?).max(0.0))
    }

    /// Summary of the arena's scores.
    pub fn aim_json(&self) -> serde_json::Value {
        serde_json::json!({
            "scored": self.scored,
            "on_plate": self.on_plate,
            "miss_mm": percentiles(&self.miss_mm),
            "shots": self.shot_log.json(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missed_shots_carry_their_commands_latency() {
        let mut log = ShotLog::default();
        for seq in 1..=3u64 {
            let cap = seq * 10_000_000;
            log.list(seq, cap);
            log.sent(cap, cap + seq * 4_000_000);
        }
        log.shot(1, true, 0.01, 0.1);
        log.shot(3, false, 0.09, 0.3);
        log.shot(0, false, 0.2, 0.4); // an unknown frame still counts as a miss
        let j = log.json();
        assert_eq!(j["missed"], 2);
        let first = &j["missed_shots"][0];
        assert_eq!(
            (
                first["frame_seq"].as_u64(),
                first["capture_to_sent_us"].as_u64()
            ),
            (Some(3), Some(12_000))
        );
        assert!(j["missed_shots"][1]["capture_to_sent_us"].is_null());
        // Histogram buckets: within 0.1 %.
        let p50 = j["hit_capture_to_sent_us"]["p50"].as_f64().unwrap();
        assert!((p50 - 4000.0).abs() <= 4.0, "{p50}");
    }

    #[test]
    fn attitude_errors_are_angles_and_invalid_attitudes_are_skipped() {
        use hawkeye_shared::frames::quat_to_wire;
        use nalgebra::UnitQuaternion;
        let mut s = DetectionStats::default();
        let truth = UnitQuaternion::from_euler_angles(0.0, 0.1, 0.4);
        let header = truth * UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5f64.to_radians());
        s.add_attitude(quat_to_wire(&header), quat_to_wire(&truth));
        // A frame without a valid attitude (all zero) is not scored.
        s.add_attitude([0.0; 4], quat_to_wire(&truth));
        assert_eq!(s.attitude_err_mdeg.len(), 1);
        let v = s.json()["attitude_err_deg"]["p50"].as_f64().unwrap();
        assert!((v - 0.5).abs() < 0.002, "{v}");
    }

    #[test]
    fn shots_beyond_the_limit_are_not_counted_and_lists_meet_their_truth() {
        let mut s = ArenaScore {
            shot_limit: Some(2),
            ..ArenaScore::default()
        };
        let fired = |on_plate| AimScore {
            fired: 1,
            on_plate,
            miss_m: 0.05,
            ..AimScore::default()
        };
        s.score(&fired(0), 1.0);
        s.score(&fired(1), 2.0);
        s.score(&fired(1), 3.0);
        assert_eq!((s.shots, s.hits, s.first_hit_s), (2, 1, Some(2.0)));
        // A virtual shot of a command with a target.
        s.score(
            &AimScore {
                had_target: 1,
                on_plate: 1,
                ..AimScore::default()
            },
            3.5,
        );
        assert_eq!((s.scored, s.on_plate), (1, 1));
        // Truths wait for their lists; older ones are dropped once a later list arrives.
        for seq in [1, 2, 3] {
            s.truth(Truth {
                frame_seq: seq,
                ..Truth::default()
            });
        }
        s.list(
            &ArmorList {
                frame_seq: 2,
                ..ArmorList::default()
            },
            4.0,
        );
        assert_eq!(s.detection.frames, 1);
        assert_eq!(s.pending_truth.front().map(|t| t.frame_seq), Some(2));
        assert_eq!(s.time_to_first_hit_s(), None, "no target was ever in view");
    }
}
