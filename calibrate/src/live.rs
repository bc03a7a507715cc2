//! Views picked from the running pipeline as its frames arrive (`hawkeye calibrate … --live`):
//! the same rules as for a recording ([`crate::recorded`]), applied online so that only the
//! views kept are ever held in memory.
//!
//! - [`StationPicker`]: one still view per gimbal station (hand-eye, validate), the gimbal
//!   moved by hand or by the verb's own sweep;
//! - [`ViewPicker`]: board views for the intrinsics, each kept only when the board stands
//!   somewhere new in the image, with the coverage still missing named for the person holding
//!   the board.

use crate::coverage::Coverage;
use crate::recorded::StillOptions;
use nalgebra::UnitQuaternion;

/// Picks one still frame per station as frames arrive: a frame is still when its gimbal
/// turned slower than [`StillOptions::max_rate_rad_s`]; the [`StillOptions::min_frames`]-th
/// consecutive still frame within [`StillOptions::same_station_deg`] of the dwell's first is
/// the station's view (the gimbal has settled), unless a station already taken lies within
/// `min_separation_deg` (the gimbal came back, or never left).
#[derive(Debug, Clone)]
pub struct StationPicker {
    opts: StillOptions,
    /// Stations closer than this to a taken one are not taken again, degrees.
    min_separation_deg: f64,
    /// The dwell being gathered: its first attitude and still frames so far.
    dwell: Option<(UnitQuaternion<f64>, usize)>,
    /// Whether the current dwell already gave its view.
    dwell_taken: bool,
    taken: Vec<UnitQuaternion<f64>>,
}

impl StationPicker {
    /// A picker with `opts`, taking stations at least `min_separation_deg` apart.
    pub fn new(opts: StillOptions, min_separation_deg: f64) -> Self {
        StationPicker {
            opts,
            min_separation_deg,
            dwell: None,
            dwell_taken: false,
            taken: Vec::new(),
        }
    }

    /// The next frame: its gimbal → base attitude (`None`: none valid) and the gimbal's rate
    /// at its exposure, rad/s. True when it is a new station's view.
    pub fn offer(&mut self, attitude: Option<UnitQuaternion<f64>>, rate_rad_s: f64) -> bool {
        let Some(q) = attitude.filter(|_| self.opts.is_still(rate_rad_s)) else {
            self.dwell = None;
            return false;
        };
        match &mut self.dwell {
            Some((first, n)) if self.opts.same_station(first, &q) => {
                *n += 1;
            }
            _ => {
                self.dwell = Some((q, 1));
                self.dwell_taken = false;
            }
        }
        let (_, n) = self.dwell.expect("set above");
        if self.dwell_taken || n < self.opts.min_frames {
            return false;
        }
        self.dwell_taken = true;
        if self
            .taken
            .iter()
            .any(|t| t.angle_to(&q).to_degrees() < self.min_separation_deg)
        {
            return false;
        }
        self.taken.push(q);
        true
    }

    /// Stations taken so far.
    pub fn stations(&self) -> usize {
        self.taken.len()
    }
}

/// Picks board views for the intrinsics as they are found: a view is kept when its points lie,
/// on average, at least `min_move_px` from those of every view kept before (the board moved,
/// turned or came closer), so a board held still gives one view, not a hundred.
#[derive(Debug, Clone)]
pub struct ViewPicker {
    size: (u32, u32),
    min_move_px: f32,
    kept: Vec<Vec<[f32; 2]>>,
}

impl ViewPicker {
    /// A picker for images of `size` (width, height, pixels); `min_move_px` as above.
    pub fn new(size: (u32, u32), min_move_px: f32) -> Self {
        ViewPicker {
            size,
            min_move_px,
            kept: Vec::new(),
        }
    }

    /// The board's points in a new view (pixels, in the pattern's order). True when the view
    /// is kept.
    pub fn offer(&mut self, points: &[[f32; 2]]) -> bool {
        let moved = |k: &Vec<[f32; 2]>| {
            let n = k.len().min(points.len()).max(1);
            let sum: f32 = k
                .iter()
                .zip(points)
                .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
                .sum();
            sum / n as f32
        };
        if self.kept.iter().any(|k| moved(k) < self.min_move_px) {
            return false;
        }
        self.kept.push(points.to_vec());
        true
    }

    /// Views kept so far.
    pub fn views(&self) -> usize {
        self.kept.len()
    }

    /// Coverage of the image by the kept views' points, in `cols` columns of cells.
    pub fn coverage(&self, cols: u32) -> Coverage {
        Coverage::of(self.size, cols, self.kept.iter().flatten())
    }
}

/// Where the board has not been yet, in words for the person holding it: those of the image's
/// nine regions (corners, edges, centre) that no point of `coverage` reached.
pub fn missing_regions(coverage: &Coverage) -> Vec<&'static str> {
    const NAMES: [[&str; 3]; 3] = [
        ["top-left", "top", "top-right"],
        ["left", "centre", "right"],
        ["bottom-left", "bottom", "bottom-right"],
    ];
    let third = |i: u32, n: u32| ((i * 3) / n.max(1)).min(2) as usize;
    let mut reached = [[false; 3]; 3];
    for r in 0..coverage.rows {
        for c in 0..coverage.cols {
            if coverage.counts[(r * coverage.cols + c) as usize] > 0 {
                reached[third(r, coverage.rows)][third(c, coverage.cols)] = true;
            }
        }
    }
    let mut out = Vec::new();
    for (r, row) in NAMES.iter().enumerate() {
        for (c, name) in row.iter().enumerate() {
            if !reached[r][c] {
                out.push(*name);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn yaw(deg: f64) -> Option<UnitQuaternion<f64>> {
        Some(UnitQuaternion::from_euler_angles(
            0.0,
            0.0,
            deg.to_radians(),
        ))
    }

    #[test]
    fn a_station_is_its_third_settled_frame_and_is_taken_once() {
        let mut p = StationPicker::new(StillOptions::default(), 1.0);
        // Moving, then settling at 0°: the third still frame is the view.
        assert!(!p.offer(yaw(-3.0), 0.5));
        assert!(!p.offer(yaw(0.0), 0.01));
        assert!(!p.offer(yaw(0.05), 0.01));
        assert!(p.offer(yaw(0.02), 0.01), "third still frame within 0.2°");
        assert!(!p.offer(yaw(0.03), 0.01), "one view per dwell");
        // A frame without attitude or a fast one breaks the dwell; settling again at the same
        // station gives nothing new.
        assert!(!p.offer(None, 0.0));
        for _ in 0..5 {
            assert!(!p.offer(yaw(0.3), 0.01), "within 1° of a taken station");
        }
        // A drift of more than 0.2° starts another dwell.
        assert!(!p.offer(yaw(4.0), 0.01));
        assert!(!p.offer(yaw(4.3), 0.01));
        assert!(!p.offer(yaw(4.35), 0.01));
        assert!(p.offer(yaw(4.4), 0.01));
        assert!(!p.offer(yaw(8.0), 0.03), "faster than 0.02 rad/s");
        assert_eq!(p.stations(), 2);
    }

    #[test]
    fn a_board_held_still_is_one_view_and_the_uncovered_regions_are_named() {
        let board = |dx: f32, dy: f32| -> Vec<[f32; 2]> {
            (0..20)
                .map(|i| [dx + (i % 5) as f32 * 20.0, dy + (i / 5) as f32 * 20.0])
                .collect()
        };
        let mut p = ViewPicker::new((640, 480), 30.0);
        assert!(p.offer(&board(10.0, 10.0)));
        assert!(!p.offer(&board(12.0, 11.0)), "held still");
        assert!(p.offer(&board(500.0, 10.0)), "moved to the top-right");
        assert_eq!(p.views(), 2);
        let missing = missing_regions(&p.coverage(8));
        assert!(!missing.contains(&"top-left") && !missing.contains(&"top-right"));
        assert!(
            missing.contains(&"top"),
            "between the two views: {missing:?}"
        );
        for region in ["bottom-left", "bottom", "bottom-right", "centre"] {
            assert!(
                missing.contains(&region),
                "{region} not reached: {missing:?}"
            );
        }
    }
}
