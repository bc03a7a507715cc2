//! Running figures the page plots: frame rate, per-hop latency histograms over the last
//! [`HOP_WINDOW`] aim commands, shots and hits, and a once-a-second series for the live plots.
//!
//! Latencies come from the stamps every message carries (CLOCK_MONOTONIC ns, one clock for
//! every stage on the machine), so the view measures the pipeline without adding to it.

use hawkeye_shared::messages::StageStamps;
use serde::Serialize;
use std::collections::VecDeque;

/// Aim commands each hop's histogram and percentiles are taken over.
pub const HOP_WINDOW: usize = 1000;
/// Seconds of history the live plots keep.
pub const SERIES_SECONDS: usize = 120;
/// Upper edges of the histogram bins, microseconds; a last bin holds everything above.
pub const BIN_EDGES_US: [u64; 13] = [
    100, 200, 500, 1_000, 2_000, 3_000, 5_000, 7_500, 10_000, 15_000, 20_000, 50_000, 100_000,
];

/// The hops of one aim command's journey, in order, with the stamps that bound each.
pub const HOPS: [&str; 6] = [
    "sensor",
    "to_detector",
    "detector",
    "to_predictor",
    "predictor",
    "to_mcu",
];

/// Hop durations of one command's stamp chain, microseconds, in [`HOPS`] order, and the whole
/// capture → written-to-MCU time last; `None` where a stamp is missing or out of order.
pub fn hop_durations_us(s: &StageStamps) -> [Option<u64>; 7] {
    let d = |a: u64, b: u64| (a > 0 && b >= a).then(|| (b - a) / 1000);
    [
        d(s.captured_ns, s.published_ns),
        d(s.published_ns, s.detector_start_ns),
        d(s.detector_start_ns, s.detector_end_ns),
        d(s.detector_end_ns, s.predictor_start_ns),
        d(s.predictor_start_ns, s.predictor_end_ns),
        d(s.predictor_end_ns, s.sent_ns),
        d(s.captured_ns, s.sent_ns),
    ]
}

/// One hop's figures over the window.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HopStats {
    /// Hop name (see [`HOPS`]), or `capture_to_mcu` for the whole chain.
    pub name: &'static str,
    /// Samples in the window.
    pub samples: usize,
    /// Median, microseconds.
    pub p50_us: u64,
    /// 99th percentile, microseconds.
    pub p99_us: u64,
    /// Largest, microseconds.
    pub max_us: u64,
    /// Samples per bin of [`BIN_EDGES_US`] (one more bin than edges: above the last).
    pub counts: Vec<u64>,
}

/// A window of one hop's latencies.
#[derive(Debug, Default, Clone)]
struct Window(VecDeque<u64>);

impl Window {
    fn push(&mut self, us: u64) {
        if self.0.len() == HOP_WINDOW {
            self.0.pop_front();
        }
        self.0.push_back(us);
    }

    fn stats(&self, name: &'static str) -> HopStats {
        let mut v: Vec<u64> = self.0.iter().copied().collect();
        v.sort_unstable();
        let at = |q: f64| {
            if v.is_empty() {
                0
            } else {
                v[((v.len() - 1) as f64 * q).round() as usize]
            }
        };
        let mut counts = vec![0u64; BIN_EDGES_US.len() + 1];
        for &x in &v {
            counts[BIN_EDGES_US.partition_point(|&e| e < x)] += 1;
        }
        HopStats {
            name,
            samples: v.len(),
            p50_us: at(0.5),
            p99_us: at(0.99),
            max_us: v.last().copied().unwrap_or(0),
            counts,
        }
    }
}

/// One second of the live plots.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SeriesPoint {
    /// Seconds since the view started.
    pub t_s: u64,
    /// Frames the sensor published in that second.
    pub fps: u32,
    /// Median capture → MCU time of the commands written in that second, milliseconds
    /// (0 when none).
    pub p50_ms: f32,
    /// Largest capture → MCU time in that second, milliseconds.
    pub max_ms: f32,
    /// Shots scored in that second (simulated arena only).
    pub shots: u32,
    /// Hits among them.
    pub hits: u32,
}

/// The running figures.
#[derive(Debug, Clone)]
pub struct Stats {
    hops: Vec<Window>,
    total: Window,
    frames: u64,
    armor_lists: u64,
    aim_commands: u64,
    fired: u64,
    shots: u64,
    hits: u64,
    recent_frames: VecDeque<u64>,
    series: VecDeque<SeriesPoint>,
    second: Option<u64>,
    second_lat: Vec<u64>,
    second_point: SeriesPoint,
    started_ns: u64,
    last_captured: Option<u64>,
}

/// What `/api/stats` serves.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StatsView {
    /// Frames a second over the last two seconds of capture stamps.
    pub fps: f64,
    /// Frame headers seen since the view started.
    pub frames: u64,
    /// Armor lists seen.
    pub armor_lists: u64,
    /// Aim commands seen.
    pub aim_commands: u64,
    /// Aim commands that said fire.
    pub fire_commands: u64,
    /// Shots the arena scored (simulated arena only; 0 on a robot).
    pub shots: u64,
    /// Shots that hit a plate.
    pub hits: u64,
    /// `hits / shots`, absent before the first shot.
    pub hit_rate: Option<f64>,
    /// Upper bin edges of every histogram, microseconds.
    pub bin_edges_us: Vec<u64>,
    /// Each hop of [`HOPS`], then `capture_to_mcu`.
    pub hops: Vec<HopStats>,
    /// The last [`SERIES_SECONDS`] seconds, oldest first.
    pub series: Vec<SeriesPoint>,
}

impl Stats {
    /// Empty figures; `now_ns` (CLOCK_MONOTONIC) is the series' time zero.
    pub fn new(now_ns: u64) -> Self {
        Stats {
            hops: vec![Window::default(); HOPS.len()],
            total: Window::default(),
            frames: 0,
            armor_lists: 0,
            aim_commands: 0,
            fired: 0,
            shots: 0,
            hits: 0,
            recent_frames: VecDeque::new(),
            series: VecDeque::new(),
            second: None,
            second_lat: Vec::new(),
            second_point: SeriesPoint {
                t_s: 0,
                fps: 0,
                p50_ms: 0.0,
                max_ms: 0.0,
                shots: 0,
                hits: 0,
            },
            started_ns: now_ns,
            last_captured: None,
        }
    }

    /// Closes the seconds before the one `now_ns` falls in.
    fn roll(&mut self, now_ns: u64) {
        let sec = now_ns.saturating_sub(self.started_ns) / 1_000_000_000;
        match self.second {
            Some(s) if s == sec => return,
            Some(_) => {
                let mut p = self.second_point;
                self.second_lat.sort_unstable();
                if let (Some(&mid), Some(&max)) = (
                    self.second_lat.get(self.second_lat.len() / 2),
                    self.second_lat.last(),
                ) {
                    p.p50_ms = mid as f32 / 1000.0;
                    p.max_ms = max as f32 / 1000.0;
                }
                if self.series.len() == SERIES_SECONDS {
                    self.series.pop_front();
                }
                self.series.push_back(p);
            }
            None => {}
        }
        self.second = Some(sec);
        self.second_lat.clear();
        self.second_point = SeriesPoint {
            t_s: sec,
            fps: 0,
            p50_ms: 0.0,
            max_ms: 0.0,
            shots: 0,
            hits: 0,
        };
    }

    /// A frame header (`camera/meta`) seen at `now_ns`.
    pub fn frame(&mut self, captured_ns: u64, now_ns: u64) {
        self.roll(now_ns);
        self.frames += 1;
        self.second_point.fps += 1;
        self.recent_frames.push_back(captured_ns);
        while self
            .recent_frames
            .front()
            .is_some_and(|&t| captured_ns.saturating_sub(t) > 2_000_000_000)
        {
            self.recent_frames.pop_front();
        }
    }

    /// An armor list seen.
    pub fn armor_list(&mut self) {
        self.armor_lists += 1;
    }

    /// An aim command seen.
    pub fn aim(&mut self, fire: bool) {
        self.aim_commands += 1;
        self.fired += u64::from(fire);
    }

    /// The full stamp chain of a command written to the MCU (`mcu/sent`), seen at `now_ns`. A
    /// coast command (the predictor's while no list comes) repeats its last list's stamps and
    /// is not counted: it measures no frame's journey.
    pub fn sent(&mut self, stamps: &StageStamps, now_ns: u64) {
        self.roll(now_ns);
        if self.last_captured.replace(stamps.captured_ns) == Some(stamps.captured_ns) {
            return;
        }
        let d = hop_durations_us(stamps);
        for (w, x) in self.hops.iter_mut().zip(d) {
            if let Some(x) = x {
                w.push(x);
            }
        }
        if let Some(total) = d[HOPS.len()] {
            self.total.push(total);
            self.second_lat.push(total);
        }
    }

    /// A shot the arena scored, seen at `now_ns`.
    pub fn shot(&mut self, hit: bool, now_ns: u64) {
        self.roll(now_ns);
        self.shots += 1;
        self.hits += u64::from(hit);
        self.second_point.shots += 1;
        self.second_point.hits += u32::from(hit);
    }

    /// The figures as served, at `now_ns`.
    pub fn view(&mut self, now_ns: u64) -> StatsView {
        self.roll(now_ns);
        let fps = match (self.recent_frames.front(), self.recent_frames.back()) {
            (Some(&a), Some(&b)) if b > a => {
                (self.recent_frames.len() - 1) as f64 * 1e9 / (b - a) as f64
            }
            _ => 0.0,
        };
        let mut hops: Vec<HopStats> = self
            .hops
            .iter()
            .zip(HOPS)
            .map(|(w, name)| w.stats(name))
            .collect();
        hops.push(self.total.stats("capture_to_mcu"));
        StatsView {
            fps: (fps * 10.0).round() / 10.0,
            frames: self.frames,
            armor_lists: self.armor_lists,
            aim_commands: self.aim_commands,
            fire_commands: self.fired,
            shots: self.shots,
            hits: self.hits,
            hit_rate: (self.shots > 0).then(|| self.hits as f64 / self.shots as f64),
            bin_edges_us: BIN_EDGES_US.to_vec(),
            hops,
            series: self.series.iter().copied().collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn chain(t0: u64, hop_us: [u64; 6]) -> StageStamps {
        let mut t = t0;
        let mut next = |us: u64| {
            t += us * 1000;
            t
        };
        StageStamps {
            captured_ns: t0,
            published_ns: next(hop_us[0]),
            detector_start_ns: next(hop_us[1]),
            detector_end_ns: next(hop_us[2]),
            predictor_start_ns: next(hop_us[3]),
            predictor_end_ns: next(hop_us[4]),
            sent_ns: next(hop_us[5]),
        }
    }

    #[test]
    fn each_hop_is_the_time_between_its_two_stamps() {
        let s = chain(5 * MS, [300, 40, 2500, 30, 150, 80]);
        let d = hop_durations_us(&s);
        assert_eq!(
            d,
            [
                Some(300),
                Some(40),
                Some(2500),
                Some(30),
                Some(150),
                Some(80),
                Some(3100)
            ]
        );
        // A command the predictor sent without a frame (no capture stamp) has no hops before it.
        let mut s = s;
        s.captured_ns = 0;
        s.published_ns = 0;
        let d = hop_durations_us(&s);
        assert_eq!(d[0], None);
        assert_eq!(d[1], None);
        assert_eq!(d[6], None);
        assert_eq!(d[2], Some(2500));
    }

    #[test]
    fn histograms_percentiles_and_hit_rate_follow_what_was_seen() {
        let mut st = Stats::new(0);
        // 100 frames at 100 fps, 99 commands with a 2.5 ms detector and one with 40 ms.
        for i in 0..100u64 {
            let t = i * 10 * MS;
            st.frame(t, t);
            let det = if i == 50 { 40_000 } else { 2_500 };
            st.sent(&chain(t, [300, 40, det, 30, 150, 80]), t + 5 * MS);
        }
        st.shot(true, 990 * MS);
        st.shot(false, 990 * MS);
        st.shot(true, 990 * MS);
        let v = st.view(1_500 * MS);
        assert!((v.fps - 100.0).abs() < 0.01, "{}", v.fps);
        let det = &v.hops[2];
        assert_eq!(det.name, "detector");
        assert_eq!((det.samples, det.p50_us, det.max_us), (100, 2_500, 40_000));
        // 2.5 ms falls in the (2, 3] ms bin, 40 ms in (20, 50] ms.
        let bin = |us: u64| BIN_EDGES_US.partition_point(|&e| e < us);
        assert_eq!(det.counts[bin(2_500)], 99);
        assert_eq!(det.counts[bin(40_000)], 1);
        assert_eq!(det.counts.iter().sum::<u64>(), 100);
        assert_eq!(v.hops.last().unwrap().name, "capture_to_mcu");
        assert_eq!(v.hops.last().unwrap().p50_us, 3_100);
        assert_eq!((v.shots, v.hits), (3, 2));
        assert!((v.hit_rate.unwrap() - 2.0 / 3.0).abs() < 1e-9);
        // The first second is closed: 100 frames, its median latency 3.1 ms, three shots.
        assert_eq!(v.series.len(), 1);
        let p = v.series[0];
        assert_eq!((p.t_s, p.fps, p.shots, p.hits), (0, 100, 3, 2));
        assert!((p.p50_ms - 3.1).abs() < 1e-3 && (p.max_ms - 40.6).abs() < 1e-3);
    }

    #[test]
    fn the_window_keeps_only_the_latest_commands() {
        let mut st = Stats::new(0);
        for i in 0..(HOP_WINDOW as u64 + 500) {
            let det = if i < 500 { 90_000 } else { 1_000 };
            st.sent(&chain(MS + i, [1, 1, det, 1, 1, 1]), MS);
        }
        let v = st.view(MS);
        assert_eq!(v.hops[2].samples, HOP_WINDOW);
        // A coast command repeats the last stamps: not a new sample.
        let mut st = Stats::new(0);
        let a = chain(MS, [1, 1, 1_000, 1, 1, 1]);
        st.sent(&a, MS);
        st.sent(&a, 2 * MS);
        assert_eq!(st.view(2 * MS).hops[6].samples, 1);
        st.sent(&chain(2 * MS, [1, 1, 1_000, 1, 1, 1]), 3 * MS);
        assert_eq!(st.view(3 * MS).hops[6].samples, 2);
        assert_eq!(v.hops[2].max_us, 1_000, "the slow commands left the window");
        assert!(v.hit_rate.is_none());
    }
}
