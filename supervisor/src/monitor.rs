//! The production monitor: subscribes to the pipeline's topics and keeps histograms of
//! capture→aim latency and of each hop (from the stamps every message carries), counts gaps in
//! the sensor's frame sequence and frames the detector skipped. The arena's ground truth
//! (`sim/truth`) and aim scores (`sim/score`) go to [`ArenaScore`], which scores the detector's
//! lists and the shots against them.

use anyhow::Result;
use hawkeye_bench::hist::{hist, percentiles, Percentiles};
use hawkeye_bench::score::ArenaScore;
use hawkeye_shared::clock::monotonic_ns;
use hawkeye_shared::messages::{AimCommand, AimScore, ArmorList, FrameHeader, StageStamps, Truth};
use hawkeye_shared::services::{self, Ipc};
use hdrhistogram::Histogram;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::collections::VecDeque;

/// Frame-sequence bookkeeping: counts missing numbers, treats a jump back as a restart.
#[derive(Debug, Default, Clone)]
pub struct SeqCounter {
    last: Option<u64>,
    /// Numbers skipped.
    pub gaps: u64,
}

impl SeqCounter {
    /// Records a sequence number.
    pub fn see(&mut self, seq: u64) {
        if let Some(last) = self.last {
            if seq > last + 1 {
                self.gaps += seq - last - 1;
            }
        }
        self.last = Some(seq);
    }
}

/// Latency hop histograms.
pub struct Hops {
    /// Capture → frame published by the sensor (render and send).
    pub capture_to_publish: Histogram<u64>,
    /// Capture → aim published.
    pub e2e: Histogram<u64>,
    /// Capture → aim command written to the MCU.
    pub capture_to_sent: Histogram<u64>,
    /// Capture → detector start.
    pub capture_to_detector: Histogram<u64>,
    /// Detector start → end.
    pub detector: Histogram<u64>,
    /// Detector end → predictor start.
    pub detector_to_predictor: Histogram<u64>,
    /// Predictor start → end.
    pub predictor: Histogram<u64>,
}

/// The monitor.
pub struct Monitor {
    meta: Subscriber<Ipc, FrameHeader, ()>,
    lists: Subscriber<Ipc, ArmorList, ()>,
    aims: Subscriber<Ipc, AimCommand, ()>,
    scores: Subscriber<Ipc, AimScore, ()>,
    sent: Subscriber<Ipc, StageStamps, ()>,
    truths: Subscriber<Ipc, Truth, ()>,
    /// Frames the sensor published.
    pub frames_published: u64,
    /// Capture stamps of the first and the last frame published, ns.
    pub capture_span_ns: Option<(u64, u64)>,
    /// Armor lists the detector published.
    pub frames_detected: u64,
    /// Aim commands the predictor published for its lists (one per list).
    pub aim_commands: u64,
    /// Commands the predictor sent while no list came (coasting, then the stop; they repeat
    /// the last list's frame): counted apart, kept out of the latency figures.
    pub coast_commands: u64,
    /// Frame of the last aim command seen.
    last_aim_frame: Option<u64>,
    last_sent_capture: Option<u64>,
    /// Sensor sequence.
    pub sensor_seq: SeqCounter,
    /// Detector sequence (gaps = frames skipped by the detector).
    pub detector_seq: SeqCounter,
    /// Latency histograms, microseconds.
    pub hops: Hops,
    /// Detections and shots scored against the arena's truth (simulated arena only).
    pub score: ArenaScore,
    started: std::time::Instant,
    recent_frames: VecDeque<u64>,
}

impl Monitor {
    /// Subscribes to the instance's topics through `node`.
    pub fn new(node: &Node<Ipc>) -> Result<Self> {
        Ok(Monitor {
            meta: services::meta_service(node)?
                .subscriber_builder()
                .buffer_size(256)
                .create()?,
            lists: services::armors_service(node)?
                .subscriber_builder()
                .buffer_size(64)
                .create()?,
            aims: services::aim_service(node)?
                .subscriber_builder()
                .buffer_size(64)
                .create()?,
            scores: services::score_service(node)?
                .subscriber_builder()
                .buffer_size(256)
                .create()?,
            sent: services::sent_service(node)?
                .subscriber_builder()
                .buffer_size(256)
                .create()?,
            truths: services::truth_service(node)?
                .subscriber_builder()
                .buffer_size(64)
                .create()?,
            frames_published: 0,
            capture_span_ns: None,
            frames_detected: 0,
            aim_commands: 0,
            coast_commands: 0,
            last_aim_frame: None,
            last_sent_capture: None,
            sensor_seq: SeqCounter::default(),
            detector_seq: SeqCounter::default(),
            hops: Hops {
                capture_to_publish: hist(),
                e2e: hist(),
                capture_to_sent: hist(),
                capture_to_detector: hist(),
                detector: hist(),
                detector_to_predictor: hist(),
                predictor: hist(),
            },
            score: ArenaScore::default(),
            started: std::time::Instant::now(),
            recent_frames: VecDeque::new(),
        })
    }

    /// Seconds since the monitor started.
    fn elapsed_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    /// Drains every subscriber.
    pub fn poll(&mut self) {
        let now = monotonic_ns();
        while let Ok(Some(s)) = self.meta.receive() {
            self.frames_published += 1;
            let h = s.payload();
            self.sensor_seq.see(h.seq);
            let t = h.stamps.captured_ns;
            self.capture_span_ns = Some(self.capture_span_ns.map_or((t, t), |(a, _)| (a, t)));
            record(
                &mut self.hops.capture_to_publish,
                h.stamps.captured_ns,
                h.stamps.published_ns,
            );
            self.recent_frames.push_back(now);
        }
        while self
            .recent_frames
            .front()
            .is_some_and(|t| now - t > 1_000_000_000)
        {
            self.recent_frames.pop_front();
        }
        while let Ok(Some(s)) = self.truths.receive() {
            self.score.truth(*s.payload());
        }
        while let Ok(Some(s)) = self.lists.receive() {
            self.frames_detected += 1;
            let l = s.payload();
            let t_s = self.elapsed_s();
            self.score.list(l, t_s);
            self.detector_seq.see(l.frame_seq);
            let st = l.stamps;
            record(
                &mut self.hops.capture_to_detector,
                st.captured_ns,
                st.detector_start_ns,
            );
            record(
                &mut self.hops.detector,
                st.detector_start_ns,
                st.detector_end_ns,
            );
        }
        while let Ok(Some(s)) = self.aims.receive() {
            let frame = s.payload().frame_seq;
            if self.last_aim_frame.replace(frame) == Some(frame) {
                self.coast_commands += 1;
                continue;
            }
            self.aim_commands += 1;
            let st = s.payload().stamps;
            record(
                &mut self.hops.detector_to_predictor,
                st.detector_end_ns,
                st.predictor_start_ns,
            );
            record(
                &mut self.hops.predictor,
                st.predictor_start_ns,
                st.predictor_end_ns,
            );
            record(&mut self.hops.e2e, st.captured_ns, st.predictor_end_ns);
        }
        while let Ok(Some(s)) = self.sent.receive() {
            let st = s.payload();
            // A coast command repeats its last list's stamps: no frame's journey.
            if self.last_sent_capture.replace(st.captured_ns) != Some(st.captured_ns) {
                record(&mut self.hops.capture_to_sent, st.captured_ns, st.sent_ns);
            }
            self.score.sent(st.captured_ns, st.sent_ns);
        }
        while let Ok(Some(s)) = self.scores.receive() {
            let t_s = self.elapsed_s();
            self.score.score(s.payload(), t_s);
        }
    }

    /// Frames published in the last second.
    pub fn fps(&self) -> usize {
        self.recent_frames.len()
    }

    /// Frames published per second of capture time, first to last (`None` before two).
    pub fn published_fps(&self) -> Option<f64> {
        let (a, b) = self.capture_span_ns?;
        (b > a && self.frames_published > 1)
            .then(|| (self.frames_published - 1) as f64 / ((b - a) as f64 * 1e-9))
    }

    /// Capture→aim percentiles, µs.
    pub fn e2e(&self) -> Percentiles {
        percentiles(&self.hops.e2e)
    }

    /// Every histogram with its name, in the pipeline's order (capture→aim and capture→sent
    /// last), as `--plot`'s latency.png draws them; values in µs.
    pub fn hops_named(&self) -> [(&'static str, &Histogram<u64>); 7] {
        let h = &self.hops;
        [
            ("capture→publish", &h.capture_to_publish),
            ("capture→detector", &h.capture_to_detector),
            ("detector", &h.detector),
            ("detector→predictor", &h.detector_to_predictor),
            ("predictor", &h.predictor),
            ("capture→aim", &h.e2e),
            ("capture→sent", &h.capture_to_sent),
        ]
    }

    /// Summary of the hops, µs.
    pub fn hops_json(&self) -> serde_json::Value {
        serde_json::json!({
            "capture_to_publish": percentiles(&self.hops.capture_to_publish),
            "capture_to_detector": percentiles(&self.hops.capture_to_detector),
            "detector": percentiles(&self.hops.detector),
            "detector_to_predictor": percentiles(&self.hops.detector_to_predictor),
            "predictor": percentiles(&self.hops.predictor),
            "capture_to_sent": percentiles(&self.hops.capture_to_sent),
        })
    }
}

fn record(h: &mut Histogram<u64>, from_ns: u64, to_ns: u64) {
    if from_ns > 0 && to_ns >= from_ns {
        let _ = h.record(((to_ns - from_ns) / 1_000).max(1));
    }
}

/// Bytes of /dev/shm files belonging to an instance (apparent size).
pub fn shm_bytes(instance: &str) -> u64 {
    let prefix = services::instance_prefix(instance);
    std::fs::read_dir("/dev/shm")
        .map(|it| {
            it.filter_map(|e| e.ok())
                .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
                .filter_map(|e| e.metadata().ok())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sequence_gaps_are_counted_and_restarts_are_not() {
        let mut s = SeqCounter::default();
        for q in [0, 1, 2, 5, 6] {
            s.see(q);
        }
        assert_eq!(s.gaps, 2);
        for q in [0, 1, 2] {
            s.see(q);
        }
        assert_eq!(s.gaps, 2);
    }
}
