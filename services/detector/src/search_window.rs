//! Where the keypoint backend looks in the next frame: a window around the plates it found in
//! this one, with a whole-frame search every few frames and whenever the window finds nothing.
//!
//! The network's cost grows with the pixels it reads. A robot's plates stay near where they
//! were a frame ago (at 100 fps a target crossing the image at 5 rad/s moves about 90 px) and a
//! spinning robot shows its next plate beside the current one, within about its radius, so a
//! window a few plate widths around the last plates holds the next frame's plates; the
//! whole-frame searches pick up robots that come into view elsewhere. The window is read at
//! the whole frame's scale ([`crate::letterbox::Letterbox::window`]), as the network's
//! training crops were, so that a window of at least half the frame each way (a 192 × 144
//! input for a 1440 × 1080 frame) is what the network was trained on. Pixels are frame
//! pixels.

use crate::keypoint::corner_box;
use opencv::core::Rect;

/// Margin around the last plates, in the widest plate's widths, each side in x (a spinning
/// robot's next plate lies within its radius, about 2.5 small-plate widths, of its centre).
pub const MARGIN_PLATE_WIDTHS: f32 = 3.0;
/// Margin above and below the last plates, in the tallest plate's heights.
pub const MARGIN_PLATE_HEIGHTS: f32 = 3.0;
/// Margin added on every side for the frame-to-frame motion, pixels.
pub const MARGIN_PX: f32 = 96.0;
/// A window is at least this fraction of the frame's width and height (the training crops'
/// share of a 1440 × 1080 frame letterboxed to 384 × 288).
pub const MIN_FRACTION: f32 = 0.5;
/// A window covering more than this fraction of the frame's area is not worth it: the whole
/// frame is read instead.
pub const MAX_AREA_FRACTION: f32 = 0.6;

/// The window around `plates` (each a plate's four light-bar end points, frame pixels) in a
/// `width` × `height` frame, or `None` for no plate or a window not much smaller than the
/// frame. The window is inside the frame and its sides are even (the letterbox halves it).
pub fn window_around(
    plates: impl IntoIterator<Item = [[f32; 2]; 4]>,
    (width, height): (u32, u32),
) -> Option<Rect> {
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    let (mut plate_w, mut plate_h) = (0f32, 0f32);
    for corners in plates {
        // `min` / `max` pass over NaN, so a plate of NaN corners keeps an empty box.
        let [bx0, by0, bx1, by1] = corner_box(&corners);
        if bx0 > bx1 {
            continue;
        }
        plate_w = plate_w.max(bx1 - bx0);
        plate_h = plate_h.max(by1 - by0);
        (lo, hi) = (
            [lo[0].min(bx0), lo[1].min(by0)],
            [hi[0].max(bx1), hi[1].max(by1)],
        );
    }
    if lo[0] > hi[0] || width < 4 || height < 4 {
        return None;
    }
    let (fw, fh) = (width as f32, height as f32);
    let mx = MARGIN_PLATE_WIDTHS * plate_w + MARGIN_PX;
    let my = MARGIN_PLATE_HEIGHTS * plate_h + MARGIN_PX;
    let span = |lo: f32, hi: f32, margin: f32, full: f32| -> (f32, f32) {
        let (mut a, mut b) = (lo - margin, hi + margin);
        let min = MIN_FRACTION * full;
        if b - a < min {
            let grow = 0.5 * (min - (b - a));
            (a, b) = (a - grow, b + grow);
        }
        // Slide inside the frame, then clip what is still outside.
        if a < 0.0 {
            (a, b) = (0.0, b - a);
        }
        if b > full {
            (a, b) = ((a - (b - full)).max(0.0), full);
        }
        (a, b)
    };
    let (x0, x1) = span(lo[0], hi[0], mx, fw);
    let (y0, y1) = span(lo[1], hi[1], my, fh);
    if (x1 - x0) * (y1 - y0) > MAX_AREA_FRACTION * fw * fh {
        return None;
    }
    let even_down = |v: f32| (v.floor() as i32).max(0) & !1;
    let (x, y) = (even_down(x0), even_down(y0));
    let w = ((x1.ceil() as i32 - x + 1) & !1).min(width as i32 - x) & !1;
    let h = ((y1.ceil() as i32 - y + 1) & !1).min(height as i32 - y) & !1;
    (w >= 2 && h >= 2).then(|| Rect::new(x, y, w, h))
}

/// How far inside a window's edge (one that is not the frame's) a detection must stay, pixels:
/// the network reads a plate cut by the edge as a shorter one.
pub const EDGE_CLEARANCE_PX: f32 = 8.0;

/// Whether the plate `corners` (frame pixels) found in `window` of a `width` × `height` frame
/// keeps [`EDGE_CLEARANCE_PX`] from each window edge that does not lie on the frame's.
pub fn clear_of_edges(corners: &[[f32; 2]; 4], window: Rect, (width, height): (u32, u32)) -> bool {
    let (x0, y0) = (window.x as f32, window.y as f32);
    let (x1, y1) = (x0 + window.width as f32, y0 + window.height as f32);
    let c = EDGE_CLEARANCE_PX;
    corners.iter().all(|p| {
        (window.x == 0 || p[0] >= x0 + c)
            && (window.y == 0 || p[1] >= y0 + c)
            && (window.x + window.width >= width as i32 || p[0] <= x1 - c)
            && (window.y + window.height >= height as i32 || p[1] <= y1 - c)
    })
}

/// The keypoint backend's search plan from frame to frame.
#[derive(Debug, Clone)]
pub struct SearchWindow {
    /// Every this many frames the whole frame is read (1 or 0: always).
    full_every: u32,
    /// The window for the next frame, from the last frame's plates.
    next: Option<Rect>,
    /// Frames read through a window since the last whole-frame search.
    since_full: u32,
}

impl SearchWindow {
    /// A plan that reads the whole frame every `full_every` frames (`detector.
    /// keypoint_full_search_every`; 0 or 1: every frame, no windows).
    pub fn new(full_every: u32) -> Self {
        SearchWindow {
            full_every,
            next: None,
            since_full: 0,
        }
    }

    /// Takes a new `full_every` for the frames that follow.
    pub fn set_full_every(&mut self, full_every: u32) {
        self.full_every = full_every;
    }

    /// The window to read this frame, or `None` for the whole frame.
    pub fn plan(&mut self) -> Option<Rect> {
        match self.next {
            Some(r) if self.since_full + 1 < self.full_every => {
                self.since_full += 1;
                Some(r)
            }
            _ => {
                self.since_full = 0;
                None
            }
        }
    }

    /// The window this frame read found nothing: the whole frame is read now, and counts as
    /// this frame's whole-frame search.
    pub fn lost(&mut self) {
        self.next = None;
        self.since_full = 0;
    }

    /// After a frame: the plates it gave (corners, frame pixels) place the next window.
    pub fn update(&mut self, plates: impl IntoIterator<Item = [[f32; 2]; 4]>, frame: (u32, u32)) {
        self.next = window_around(plates, frame);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plate(x: f32, y: f32, w: f32, h: f32) -> [[f32; 2]; 4] {
        [[x, y], [x, y + h], [x + w, y + h], [x + w, y]]
    }

    const FRAME: (u32, u32) = (1440, 1080);

    #[test]
    fn a_far_plate_gets_half_the_frame_around_it_inside_the_frame() {
        let r = window_around([plate(700.0, 500.0, 40.0, 16.0)], FRAME).unwrap();
        assert_eq!((r.width, r.height), (720, 540), "{r:?}");
        assert!(r.x <= 700 && r.x + r.width >= 740 && r.y <= 500 && r.y + r.height >= 516);
        assert_eq!((r.x % 2, r.y % 2, r.width % 2, r.height % 2), (0, 0, 0, 0));
        // Centred on the plate.
        assert!((r.x + r.width / 2 - 720).abs() <= 2 && (r.y + r.height / 2 - 508).abs() <= 2);
        // At the frame's corner it slides inside.
        let r = window_around([plate(10.0, 1050.0, 40.0, 16.0)], FRAME).unwrap();
        assert_eq!((r.x, r.y + r.height), (0, 1080), "{r:?}");
        assert_eq!((r.width, r.height), (720, 540));
    }

    #[test]
    fn the_window_holds_a_spinning_robot_s_next_plate_and_all_plates_seen() {
        // A 100 px plate: 3 widths and 96 px each side.
        let r = window_around([plate(600.0, 500.0, 100.0, 40.0)], FRAME).unwrap();
        assert!(r.x <= 600 - 396 && r.x + r.width >= 700 + 396, "{r:?}");
        // Two plates far apart: one window over both, or the whole frame if that is most of it.
        let two = [
            plate(100.0, 500.0, 40.0, 16.0),
            plate(900.0, 520.0, 40.0, 16.0),
        ];
        let r = window_around(two, FRAME).unwrap();
        assert!(r.x <= 100 && r.x + r.width >= 940, "{r:?}");
        let apart = [
            plate(50.0, 100.0, 40.0, 16.0),
            plate(1300.0, 900.0, 40.0, 16.0),
        ];
        assert_eq!(window_around(apart, FRAME), None);
        assert_eq!(
            window_around([plate(500.0, 400.0, 400.0, 160.0)], FRAME),
            None,
            "near"
        );
        assert_eq!(window_around([], FRAME), None);
        let nan = [[f32::NAN; 2]; 4];
        assert_eq!(window_around([nan], FRAME), None);
    }

    #[test]
    fn plates_cut_by_an_inner_window_edge_are_not_kept() {
        let w = Rect::new(200, 100, 720, 540);
        assert!(clear_of_edges(&plate(400.0, 300.0, 40.0, 16.0), w, FRAME));
        assert!(
            !clear_of_edges(&plate(202.0, 300.0, 40.0, 16.0), w, FRAME),
            "left"
        );
        assert!(
            !clear_of_edges(&plate(400.0, 630.0, 40.0, 16.0), w, FRAME),
            "bottom"
        );
        // An edge on the frame's edge cuts nothing the frame does not.
        let corner = Rect::new(0, 0, 720, 540);
        assert!(clear_of_edges(&plate(1.0, 1.0, 40.0, 16.0), corner, FRAME));
    }

    #[test]
    fn the_whole_frame_is_read_every_n_frames_and_when_the_window_finds_nothing() {
        let mut s = SearchWindow::new(4);
        assert_eq!(s.plan(), None, "no plate seen yet");
        s.update([plate(700.0, 500.0, 40.0, 16.0)], FRAME);
        let plans: Vec<bool> = (0..8)
            .map(|_| {
                let p = s.plan().is_some();
                s.update([plate(700.0, 500.0, 40.0, 16.0)], FRAME);
                p
            })
            .collect();
        assert_eq!(plans, [true, true, true, false, true, true, true, false]);
        assert!(s.plan().is_some());
        s.lost();
        assert_eq!(s.plan(), None, "lost: the whole frame");
        s.update([], FRAME);
        assert_eq!(s.plan(), None, "nothing found: the whole frame again");
        // Windows off.
        for n in [0, 1] {
            let mut s = SearchWindow::new(n);
            s.update([plate(700.0, 500.0, 40.0, 16.0)], FRAME);
            assert_eq!(s.plan(), None);
        }
    }
}
