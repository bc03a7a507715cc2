//! Per-plate tracks in the base frame: greedy inter-frame matching of plates and the Moore-vote
//! number correction with a weight cap ("Inertia"). Each track predicts its plate with a small
//! constant-velocity Kalman filter ([`CvFilter`], also the anti-spin's translation filter) for
//! the matching; the corrected numbers group the plates by robot, and the whole-robot state is
//! [`crate::robot_ekf`]'s. Positions in metres, velocities m/s, times in seconds.

use nalgebra::{Matrix3, Matrix3x6, Matrix6, Point3, Vector3, Vector6};

/// Variance of a new filter's velocity, (m/s)² (a 2 m/s sigma: the plate's motion is unknown).
const INITIAL_VELOCITY_VARIANCE: f64 = 4.0;

/// Constant-velocity Kalman filter on `[x, y, z, vx, vy, vz]` with position measurements.
#[derive(Debug, Clone)]
pub struct CvFilter {
    /// State estimate.
    pub x: Vector6<f64>,
    /// State covariance.
    pub p: Matrix6<f64>,
    /// Time of the estimate, seconds.
    pub t: f64,
    q: f64,
    r: f64,
}

impl CvFilter {
    /// Starts a filter at `position` measured at `t_s` (seconds), velocity unknown;
    /// `process_noise` is the white-acceleration density, (m/s²)², `meas_sigma` the position
    /// sigma, metres.
    pub fn new(position: &Point3<f64>, t_s: f64, process_noise: f64, meas_sigma: f64) -> Self {
        let mut p = Matrix6::zeros();
        for i in 0..3 {
            p[(i, i)] = meas_sigma * meas_sigma;
            p[(i + 3, i + 3)] = INITIAL_VELOCITY_VARIANCE;
        }
        CvFilter {
            x: Vector6::new(position.x, position.y, position.z, 0.0, 0.0, 0.0),
            p,
            t: t_s,
            q: process_noise,
            r: meas_sigma * meas_sigma,
        }
    }

    /// Changes the process noise (white-acceleration density, (m/s²)²) and the position sigma
    /// (metres) for the steps that follow; the estimate stays.
    pub fn set_noise(&mut self, process_noise: f64, meas_sigma: f64) {
        self.q = process_noise;
        self.r = meas_sigma * meas_sigma;
    }

    /// Propagates to time `t_s`, seconds (no-op for earlier times).
    pub fn predict(&mut self, t_s: f64) {
        let dt = t_s - self.t;
        if dt <= 0.0 {
            return;
        }
        let mut f = Matrix6::identity();
        for i in 0..3 {
            f[(i, i + 3)] = dt;
        }
        // White-acceleration process noise.
        let (q11, q12, q22) = (dt.powi(3) / 3.0, dt.powi(2) / 2.0, dt);
        let mut q = Matrix6::zeros();
        for i in 0..3 {
            q[(i, i)] = q11 * self.q;
            q[(i, i + 3)] = q12 * self.q;
            q[(i + 3, i)] = q12 * self.q;
            q[(i + 3, i + 3)] = q22 * self.q;
        }
        self.x = f * self.x;
        self.p = f * self.p * f.transpose() + q;
        self.t = t_s;
    }

    /// Fuses a measured position, metres (Joseph form keeps the covariance symmetric positive).
    pub fn update(&mut self, measured: &Point3<f64>) {
        let mut h = Matrix3x6::zeros();
        for i in 0..3 {
            h[(i, i)] = 1.0;
        }
        let r = Matrix3::identity() * self.r;
        let s = h * self.p * h.transpose() + r;
        let Some(s_inv) = s.try_inverse() else {
            return;
        };
        let k = self.p * h.transpose() * s_inv;
        let innovation = measured.coords - h * self.x;
        self.x += k * innovation;
        let i_kh = Matrix6::identity() - k * h;
        self.p = i_kh * self.p * i_kh.transpose() + k * r * k.transpose();
    }

    /// Estimated position.
    pub fn position(&self) -> Point3<f64> {
        Point3::new(self.x[0], self.x[1], self.x[2])
    }

    /// Estimated velocity.
    pub fn velocity(&self) -> Vector3<f64> {
        Vector3::new(self.x[3], self.x[4], self.x[5])
    }

    /// Position extrapolated `dt` seconds past the estimate.
    pub fn position_after(&self, dt: f64) -> Point3<f64> {
        self.position() + self.velocity() * dt
    }
}

/// Moore majority vote with a weight cap: the number shown is replaced only after the cap's worth
/// of contrary votes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LabelVote {
    /// Current label.
    pub label: u8,
    weight: u32,
    cap: u32,
}

impl LabelVote {
    /// Starts a vote with one observation.
    pub fn new(label: u8, cap: u32) -> Self {
        LabelVote {
            label,
            weight: 1,
            cap: cap.max(1),
        }
    }

    /// Adds an observation; label 0 (classifier unsure) does not vote.
    pub fn observe(&mut self, label: u8) {
        if label == 0 {
            return;
        }
        if label == self.label {
            self.weight = (self.weight + 1).min(self.cap);
        } else if self.weight <= 1 {
            self.label = label;
            self.weight = 1;
        } else {
            self.weight -= 1;
        }
    }
}

/// A tracked plate.
#[derive(Debug, Clone)]
pub struct PlateTrack {
    /// Track id, unique within a predictor.
    pub id: u32,
    /// The filter.
    pub filter: CvFilter,
    /// Number vote.
    pub vote: LabelVote,
    /// Measurements fused so far.
    pub updates: u32,
    /// Time of the last measurement, seconds.
    pub last_seen: f64,
}

/// One measurement: a plate position in the base frame and its classified number.
#[derive(Debug, Clone, Copy)]
pub struct PlateMeasurement {
    /// Position, base frame, metres.
    pub position: Point3<f64>,
    /// Label (0 = unsure).
    pub label: u8,
}

/// Plate tracker settings.
#[derive(Debug, Clone, Copy)]
pub struct PlateTrackerParams {
    /// Process noise of the filters (white-acceleration density), (m/s²)².
    pub process_noise: f64,
    /// Measurement sigma, metres.
    pub meas_sigma: f64,
    /// Matching gate, metres.
    pub gate: f64,
    /// Drop a track unseen for this long, seconds.
    pub lost_timeout: f64,
    /// Vote weight cap.
    pub inertia: u32,
}

/// All plate tracks.
#[derive(Debug, Clone)]
pub struct PlateTracker {
    params: PlateTrackerParams,
    /// Live tracks.
    pub tracks: Vec<PlateTrack>,
    next_id: u32,
}

impl PlateTracker {
    /// An empty tracker.
    pub fn new(params: PlateTrackerParams) -> Self {
        PlateTracker {
            params,
            tracks: Vec::new(),
            next_id: 1,
        }
    }

    /// Takes new parameters for the frames that follow, the live tracks' filters included.
    pub fn set_params(&mut self, params: PlateTrackerParams) {
        for t in &mut self.tracks {
            t.filter.set_noise(params.process_noise, params.meas_sigma);
        }
        self.params = params;
    }

    /// Drops all tracks.
    pub fn reset(&mut self) {
        self.tracks.clear();
    }

    /// Fuses the measurements of one frame taken at time `t_s` (seconds): drops stale tracks,
    /// predicts the rest to `t_s`, matches greedily by ascending distance within the gate,
    /// updates matched tracks and starts new ones for the unmatched measurements. Returns the
    /// corrected (voted) label of each measurement.
    pub fn step(&mut self, t_s: f64, measurements: &[PlateMeasurement]) -> Vec<u8> {
        let mut labels = vec![0u8; measurements.len()];
        let timeout = self.params.lost_timeout;
        self.tracks.retain(|tr| t_s - tr.last_seen <= timeout);
        for tr in &mut self.tracks {
            tr.filter.predict(t_s);
        }
        let mut edges: Vec<(f64, usize, usize)> = Vec::new();
        for (mi, m) in measurements.iter().enumerate() {
            for (ti, tr) in self.tracks.iter().enumerate() {
                let d = (tr.filter.position() - m.position).norm();
                if d <= self.params.gate {
                    edges.push((d, mi, ti));
                }
            }
        }
        edges.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut m_used = vec![false; measurements.len()];
        let mut t_used = vec![false; self.tracks.len()];
        for (_, mi, ti) in edges {
            if m_used[mi] || t_used[ti] {
                continue;
            }
            m_used[mi] = true;
            t_used[ti] = true;
            let tr = &mut self.tracks[ti];
            tr.filter.update(&measurements[mi].position);
            tr.vote.observe(measurements[mi].label);
            labels[mi] = tr.vote.label;
            tr.updates += 1;
            tr.last_seen = t_s;
        }
        for (mi, m) in measurements.iter().enumerate() {
            if m_used[mi] {
                continue;
            }
            labels[mi] = m.label;
            self.tracks.push(PlateTrack {
                id: self.next_id,
                filter: CvFilter::new(
                    &m.position,
                    t_s,
                    self.params.process_noise,
                    self.params.meas_sigma,
                ),
                vote: LabelVote::new(m.label, self.params.inertia),
                updates: 1,
                last_seen: t_s,
            });
            self.next_id += 1;
        }
        labels
    }
}

/// Same-number duplicates (the design document's rule): of more than two plates carrying one
/// number, keeps the closest pair (most likely two plates of one robot). Returns the indices
/// kept, ascending.
pub fn closest_pair(positions: &[Point3<f64>]) -> Vec<usize> {
    if positions.len() <= 2 {
        return (0..positions.len()).collect();
    }
    let mut best = (f64::INFINITY, 0, 1);
    for i in 0..positions.len() {
        for j in i + 1..positions.len() {
            let d = (positions[i] - positions[j]).norm();
            if d < best.0 {
                best = (d, i, j);
            }
        }
    }
    vec![best.1, best.2]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> PlateTrackerParams {
        PlateTrackerParams {
            process_noise: 4.0,
            meas_sigma: 0.02,
            gate: 0.35,
            lost_timeout: 0.3,
            inertia: 5,
        }
    }

    #[test]
    fn filter_learns_a_constant_velocity() {
        let mut f = CvFilter::new(&Point3::new(3.0, 0.0, 0.0), 0.0, 4.0, 0.01);
        for k in 1..=100 {
            let t = k as f64 * 0.01;
            f.predict(t);
            f.update(&Point3::new(3.0, 1.5 * t, 0.0));
        }
        assert!((f.velocity().y - 1.5).abs() < 0.05, "{}", f.velocity());
        assert!((f.position_after(0.1).y - 1.65).abs() < 0.01);
    }

    #[test]
    fn vote_needs_inertia_contrary_frames_to_change() {
        let mut v = LabelVote::new(3, 5);
        for _ in 0..10 {
            v.observe(3);
        }
        for _ in 0..4 {
            v.observe(5);
        }
        assert_eq!(
            v.label, 3,
            "four flickers must not flip an established number"
        );
        for _ in 0..2 {
            v.observe(5);
        }
        assert_eq!(v.label, 5);
        v.observe(0);
        assert_eq!(v.label, 5);
    }

    #[test]
    fn greedy_matching_keeps_two_plates_apart() {
        let mut tr = PlateTracker::new(params());
        let a = |y: f64| PlateMeasurement {
            position: Point3::new(3.0, y, 0.0),
            label: 3,
        };
        tr.step(0.0, &[a(0.0), a(0.5)]);
        let ids: Vec<u32> = tr.tracks.iter().map(|t| t.id).collect();
        for k in 1..20 {
            let dy = k as f64 * 0.01;
            tr.step(k as f64 * 0.01, &[a(0.5 + dy), a(dy)]);
        }
        assert_eq!(tr.tracks.len(), 2);
        assert_eq!(tr.tracks.iter().map(|t| t.id).collect::<Vec<_>>(), ids);
        assert!(tr.tracks.iter().all(|t| t.updates == 20));
        assert!(tr.tracks[0].filter.position().y < 0.3);
    }

    #[test]
    fn a_flickering_misread_is_corrected_by_the_track_vote() {
        let mut tr = PlateTracker::new(params());
        let m = |y: f64, label: u8| PlateMeasurement {
            position: Point3::new(3.0, y, 0.0),
            label,
        };
        let mut out = Vec::new();
        for k in 0..30 {
            // Every fourth frame the classifier reads 5 instead of 3.
            let label = if k % 4 == 3 { 5 } else { 3 };
            out = tr.step(k as f64 * 0.01, &[m(k as f64 * 0.005, label)]);
            if k > 3 {
                assert_eq!(out, vec![3], "frame {k}");
            }
        }
        assert_eq!(out, vec![3]);
    }

    #[test]
    fn a_genuine_label_change_is_recovered_within_the_inertia_bound() {
        let mut tr = PlateTracker::new(params());
        let m = |label: u8| PlateMeasurement {
            position: Point3::new(3.0, 0.0, 0.0),
            label,
        };
        for k in 0..40 {
            tr.step(k as f64 * 0.01, &[m(4)]);
        }
        // Weight is capped at 5 (inertia): the new reading wins on the 5th contrary frame.
        let mut switched_at = None;
        for k in 0..10 {
            let out = tr.step(0.4 + k as f64 * 0.01, &[m(2)]);
            if out == vec![2] && switched_at.is_none() {
                switched_at = Some(k + 1);
            }
        }
        assert_eq!(switched_at, Some(5));
    }

    #[test]
    fn of_three_plates_read_as_one_number_the_closest_pair_is_kept() {
        let p = [
            Point3::new(3.0, 0.0, 0.0),
            Point3::new(5.0, 2.0, 0.0),
            Point3::new(3.2, 0.2, 0.0),
        ];
        assert_eq!(closest_pair(&p), vec![0, 2]);
        assert_eq!(closest_pair(&p[..2]), vec![0, 1]);
    }

    #[test]
    fn unseen_tracks_expire() {
        let mut tr = PlateTracker::new(params());
        tr.step(
            0.0,
            &[PlateMeasurement {
                position: Point3::new(3.0, 0.0, 0.0),
                label: 1,
            }],
        );
        tr.step(0.2, &[]);
        assert_eq!(tr.tracks.len(), 1);
        tr.step(0.5, &[]);
        assert!(tr.tracks.is_empty());
    }
}
