//! Anti-spin, the design document's method: per robot a ring buffer of the instants (and plate
//! positions) where the number of visible plates drops from 2 to 1, a minimum spacing against
//! gimbal shake, spinning declared when enough transitions fall inside the window (or when the
//! operator forces it), the rotation period from adjacent transitions, the fire delay
//! `dt + period·i/n − flight_time(i)` for the first positive `i` (n = 4 on a standard robot), and
//! a translation filter fed with the buffered plate positions. Base frame, metres, seconds.
//!
//! "Then better": the offset from a 2 → 1 transition to the plate facing the gun (`dt`) is
//! measured as half the single-plate interval (2 → 1 until 1 → 2), not assumed; and the
//! translation filter is fed with the lone plate's position at the middle of each single-plate
//! interval — where it faced the gun — rather than at the 2 → 1 instant, when it is still a
//! third of the way round (30° on a 4-plate robot seen within ±60°: 12 cm to the side on a
//! 0.25 m radius, more than half a small plate).

use crate::plate_tracker::CvFilter;
use nalgebra::Point3;
use std::collections::VecDeque;

/// Ring capacity: 2 → 1 transitions kept.
const RING: usize = 16;
/// Single-plate intervals averaged for [`AntiSpin::face_offset`].
const SINGLE_INTERVALS: usize = 8;
/// Plate passes [`AntiSpin::fire_delay`] looks ahead for one it can still reach.
const MAX_PLATE_PASSES: usize = 64;

/// Anti-spin settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AntiSpinParams {
    /// Counting window, s.
    pub window: f64,
    /// Transitions in the window that declare spinning.
    pub min_transitions: u32,
    /// Ignore a transition closer than this to the previous one, s.
    pub min_spacing: f64,
    /// The operator forces spinning.
    pub forced: bool,
    /// Translation filter process noise, (m/s²)².
    pub process_noise: f64,
    /// Translation filter measurement sigma, m.
    pub meas_sigma: f64,
}

/// Per-robot anti-spin state.
#[derive(Debug, Clone)]
pub struct AntiSpin {
    params: AntiSpinParams,
    /// 2 → 1 transitions: time (s) and the remaining plate's position.
    pub transitions: VecDeque<(f64, Point3<f64>)>,
    single_durations: VecDeque<f64>,
    single_since: Option<f64>,
    prev_count: usize,
    /// Lone-plate positions of the current single-plate interval: time s, base position.
    single_track: Vec<(f64, Point3<f64>)>,
    /// Translation filter over the buffered positions.
    pub translation: Option<CvFilter>,
}

impl AntiSpin {
    /// Takes new parameters for the observations that follow (the translation filter's noises
    /// included); what was observed stays.
    pub fn set_params(&mut self, params: AntiSpinParams) {
        if let Some(f) = &mut self.translation {
            f.set_noise(params.process_noise, params.meas_sigma);
        }
        self.params = params;
    }

    /// Empty state.
    pub fn new(params: AntiSpinParams) -> Self {
        AntiSpin {
            params,
            transitions: VecDeque::with_capacity(RING),
            single_durations: VecDeque::with_capacity(SINGLE_INTERVALS),
            single_since: None,
            prev_count: 0,
            single_track: Vec::new(),
            translation: None,
        }
    }

    /// One frame at time `t_s` (s) with the robot's visible plates `visible` (base frame, m).
    pub fn observe(&mut self, t_s: f64, visible: &[Point3<f64>]) {
        let n = visible.len();
        if self.prev_count == 2 && n == 1 {
            let spaced = self
                .transitions
                .back()
                .is_none_or(|(t0, _)| t_s - t0 >= self.params.min_spacing);
            if spaced {
                if self.transitions.len() == RING {
                    self.transitions.pop_front();
                }
                self.transitions.push_back((t_s, visible[0]));
                self.single_since = Some(t_s);
                self.single_track.clear();
            }
        }
        if n == 1 && self.single_since.is_some() {
            self.single_track.push((t_s, visible[0]));
        }
        if self.prev_count == 1 && n == 2 {
            if let Some(t0) = self.single_since.take() {
                if self.single_durations.len() == SINGLE_INTERVALS {
                    self.single_durations.pop_front();
                }
                self.single_durations.push_back(t_s - t0);
                // The lone plate faced the gun half-way through the interval.
                let mid = 0.5 * (t0 + t_s);
                if let Some(&(tm, pm)) = self
                    .single_track
                    .iter()
                    .min_by(|a, b| (a.0 - mid).abs().total_cmp(&(b.0 - mid).abs()))
                {
                    self.feed_translation(tm, &pm);
                }
            }
            self.single_track.clear();
        }
        if n != 1 && n != 2 {
            self.single_since = None;
            self.single_track.clear();
        }
        self.prev_count = n;
    }

    fn feed_translation(&mut self, t_s: f64, position: &Point3<f64>) {
        let params = &self.params;
        match &mut self.translation {
            None => {
                self.translation = Some(CvFilter::new(
                    position,
                    t_s,
                    params.process_noise,
                    params.meas_sigma,
                ))
            }
            Some(f) => {
                f.predict(t_s);
                f.update(position);
            }
        }
    }

    fn recent(&self, t_s: f64) -> impl Iterator<Item = &(f64, Point3<f64>)> {
        let window = self.params.window;
        self.transitions
            .iter()
            .filter(move |(ti, _)| t_s - ti <= window)
    }

    /// Spinning at time `t_s` (s): enough transitions in the window, or forced.
    pub fn spinning(&self, t_s: f64) -> bool {
        self.params.forced || self.recent(t_s).count() as u32 >= self.params.min_transitions
    }

    /// Rotation period (s) at time `t_s` (s) of a robot with `plates` plates from the adjacent
    /// transitions in the window: mean spacing × plates. `None` with fewer than two.
    pub fn period(&self, t_s: f64, plates: usize) -> Option<f64> {
        let ts: Vec<f64> = self.recent(t_s).map(|(ti, _)| *ti).collect();
        if ts.len() < 2 {
            return None;
        }
        let mean = (ts[ts.len() - 1] - ts[0]) / (ts.len() - 1) as f64;
        Some(mean * plates as f64)
    }

    /// Time from a 2 → 1 transition to the plate facing the gun: half the mean single-plate
    /// interval (0 until one was measured).
    pub fn face_offset(&self) -> f64 {
        if self.single_durations.is_empty() {
            return 0.0;
        }
        self.single_durations.iter().sum::<f64>() / self.single_durations.len() as f64 / 2.0
    }

    /// The seed's fire delay at time `now` (s): with `dt = t_last + offset − now − latency`,
    /// the first `i ≥ 0` for which `dt + period·i/plates − flight(t_face_i)` is positive;
    /// `flight` gives the flight time of a shot meeting the plate at instant `t_face_i`.
    /// Returns (delay s, facing instant s).
    pub fn fire_delay(
        &self,
        now: f64,
        latency: f64,
        plates: usize,
        flight: impl Fn(f64) -> f64,
    ) -> Option<(f64, f64)> {
        let period = self.period(now, plates)?;
        let (t_last, _) = *self.transitions.back()?;
        let dt = t_last + self.face_offset() - now - latency;
        (0..MAX_PLATE_PASSES).find_map(|i| {
            let t_face = t_last + self.face_offset() + period * i as f64 / plates as f64;
            let delay = dt + period * i as f64 / plates as f64 - flight(t_face);
            (delay > 0.0).then_some((delay, t_face))
        })
    }

    /// The translation filter's position at time `t_s` (s).
    pub fn aim_point(&self, t_s: f64) -> Option<Point3<f64>> {
        self.translation
            .as_ref()
            .map(|f| f.position_after(t_s - f.t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn params() -> AntiSpinParams {
        AntiSpinParams {
            window: 1.0,
            min_transitions: 3,
            min_spacing: 0.04,
            forced: false,
            process_noise: 1.0,
            meas_sigma: 0.02,
        }
    }

    /// A 4-plate robot at 2π/0.8 rad/s (period 0.8 s): two plates visible for 0.12 s, one for
    /// 0.08 s, repeating every 0.2 s; 100 Hz frames.
    fn feed(a: &mut AntiSpin, secs: f64) {
        for k in 0..(secs * 100.0) as usize {
            let t = k as f64 * 0.01;
            let phase = (t + 1e-9) % 0.2;
            let p = Point3::new(3.0, 0.0, 0.0);
            if phase < 0.12 {
                a.observe(t, &[p, p]);
            } else {
                a.observe(t, &[p]);
            }
        }
    }

    #[test]
    fn spinning_is_declared_and_the_period_measured() {
        let mut a = AntiSpin::new(params());
        feed(&mut a, 0.3);
        assert!(!a.spinning(0.3), "one transition is not spinning");
        feed(&mut a, 1.0);
        assert!(a.spinning(0.99));
        let period = a.period(0.99, 4).unwrap();
        assert!((period - 0.8).abs() < 0.01, "{period}");
        assert!(
            (a.face_offset() - 0.04).abs() < 0.011,
            "{}",
            a.face_offset()
        );
        // Stops counting once transitions leave the window.
        assert!(!a.spinning(3.0));
        assert!(AntiSpin::new(AntiSpinParams {
            forced: true,
            ..params()
        })
        .spinning(0.0));
    }

    #[test]
    fn transitions_closer_than_the_minimum_spacing_are_ignored() {
        let mut a = AntiSpin::new(params());
        let p = Point3::new(3.0, 0.0, 0.0);
        for (t, n) in [
            (0.0, 2),
            (0.01, 1),
            (0.02, 2),
            (0.03, 1),
            (0.2, 2),
            (0.21, 1),
        ] {
            a.observe(t, &vec![p; n]);
        }
        let ts: Vec<f64> = a.transitions.iter().map(|(t, _)| *t).collect();
        assert_eq!(ts, vec![0.01, 0.21]);
    }

    #[test]
    fn the_translation_filter_holds_where_the_plates_face_the_gun() {
        // A 4-plate robot (r 0.25 m) 4 m ahead spinning at 7 rad/s; plates are seen while
        // they face the gun within 60°. The facing point is 3.75 m ahead, on the axis.
        let mut a = AntiSpin::new(params());
        let (r, w, c) = (0.25, 7.0, Point3::new(4.0, 0.0, 0.0));
        for k in 0..300 {
            let t = k as f64 * 0.01;
            let visible: Vec<Point3<f64>> = (0..4)
                .filter_map(|i| {
                    let yaw = w * t + std::f64::consts::FRAC_PI_2 * i as f64;
                    let facing = -(yaw.cos());
                    (facing > 60f64.to_radians().cos())
                        .then(|| c + Vector3::new(r * yaw.cos(), r * yaw.sin(), 0.0))
                })
                .collect();
            a.observe(t, &visible);
        }
        let p = a.aim_point(3.0).unwrap();
        assert!(
            (p - Point3::new(3.75, 0.0, 0.0)).norm() < 0.03,
            "aim point {p} (the 2 → 1 positions are 12 cm to the side)"
        );
        let (_, at_transition) = *a.transitions.back().unwrap();
        assert!(at_transition.y.abs() > 0.1, "{at_transition}");
    }

    #[test]
    fn fire_delay_takes_the_first_positive_i() {
        let mut a = AntiSpin::new(params());
        feed(&mut a, 1.0);
        // Last transition at 0.92 s, face offset 0.04 s: plates face at 0.96, 1.16, 1.36 ...
        let now = 1.0;
        let (delay, t_face) = a.fire_delay(now, 0.005, 4, |_| 0.13).unwrap();
        assert!((t_face - 1.16).abs() < 0.012, "{t_face}");
        assert!((delay - (t_face - now - 0.005 - 0.13)).abs() < 1e-9 && delay > 0.0);
    }
}
