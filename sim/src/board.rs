//! Calibration boards in the arena: a chessboard, a symmetric circle grid or OpenCV's
//! asymmetric circle grid placed anywhere (base frame), painted by the renderer like any
//! sprite, so calibration runs through the arena's true camera (intrinsics, lens distortion,
//! exposure, noise) and its true camera mount.
//!
//! Board frame as `hawkeye_calibrate::board`: origin at the first point (inner corner or circle
//! centre), x along a row, y down the rows, z into the board (the camera sees its face from −z),
//! metres. The points' layout is OpenCV's: a chessboard's inner corners and a symmetric grid's
//! centres at `(j s, i s)`; an asymmetric grid's at `((2 j + i mod 2) s, i s)`, `s` being half
//! the distance between two circles of a row.

use crate::render::PlanarSprite;
use nalgebra::{Isometry3, Point3, Rotation3, Vector3};

/// Grey of a black square or circle and of the white board, at the reference exposure.
const DARK: u8 = 30;
const WHITE: u8 = 220;
/// Sub-samples per pixel side the renderer takes on a board.
pub const BOARD_SAMPLES_PER_SIDE: u32 = 4;
/// Circle radius in spacings: symmetric grid, asymmetric grid (whose nearest neighbours are
/// √2 spacings apart).
const CIRCLE_RADIUS: f64 = 0.3;
const ASYMMETRIC_CIRCLE_RADIUS: f64 = 0.35;

/// What is printed on a board.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoardLayout {
    /// Black and white squares; the points are the inner corners.
    Chessboard,
    /// Dark circles in `cols` × `rows`; the points are their centres.
    Circles,
    /// OpenCV's asymmetric circle grid (every other row shifted by one spacing).
    AsymmetricCircles,
}

/// A board of `cols` × `rows` points `spacing_m` apart placed at `board_to_base`: a chessboard
/// (its squares `spacing_m` wide, with a white margin of one square) or a circle grid on a white
/// board reaching one spacing beyond the outer centres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardSprite {
    /// What is printed.
    pub layout: BoardLayout,
    /// Points per row (inner corners or circles).
    pub cols: u32,
    /// Rows of points.
    pub rows: u32,
    /// Side of a square, or the spacing of the circles (asymmetric: OpenCV's convention, half
    /// the distance between two circles of a row), metres.
    pub spacing_m: f64,
    /// Board → base (the board frame's origin is its first point), metres.
    pub board_to_base: Isometry3<f64>,
    /// Sub-samples per pixel side, 2 or 4 ([`BOARD_SAMPLES_PER_SIDE`] where the points'
    /// sub-pixel accuracy is scored; 2 in a running pipeline, where it renders 4× faster).
    pub samples_per_side: u32,
}

impl BoardSprite {
    /// Width and height spanned by the points, metres.
    pub fn span(&self) -> (f64, f64) {
        let cols = match self.layout {
            BoardLayout::AsymmetricCircles => 2 * self.cols - 1,
            BoardLayout::Chessboard | BoardLayout::Circles => self.cols - 1,
        };
        (
            f64::from(cols) * self.spacing_m,
            f64::from(self.rows - 1) * self.spacing_m,
        )
    }

    /// The white margin beyond the outer points, metres: two squares for a chessboard (its
    /// outer squares and a white margin), one spacing for a circle grid.
    pub fn margin(&self) -> f64 {
        match self.layout {
            BoardLayout::Chessboard => 2.0 * self.spacing_m,
            BoardLayout::Circles | BoardLayout::AsymmetricCircles => self.spacing_m,
        }
    }

    /// The points' centre in the board frame, metres.
    fn centre_on_board(&self) -> Vector3<f64> {
        let (w, h) = self.span();
        Vector3::new(w / 2.0, h / 2.0, 0.0)
    }

    /// The board whose centre sits at `centre` (base frame, metres) facing the base origin
    /// squarely, rows level (board x = the base's horizontal to the right as seen from the
    /// robot, y down).
    pub fn facing_origin(
        layout: BoardLayout,
        cols: u32,
        rows: u32,
        spacing_m: f64,
        centre: Point3<f64>,
    ) -> Self {
        let z = centre.coords.normalize();
        let x = z.cross(&Vector3::z()).normalize();
        let y = z.cross(&x);
        let r = Rotation3::from_basis_unchecked(&[x, y, z]);
        let mut b = BoardSprite {
            layout,
            cols,
            rows,
            spacing_m,
            board_to_base: Isometry3::identity(),
            samples_per_side: BOARD_SAMPLES_PER_SIDE,
        };
        let origin = centre.coords - r * b.centre_on_board();
        b.board_to_base = Isometry3::from_parts(origin.into(), r.into());
        b
    }

    /// Distance from board point (bx, by) (in spacings from the first point) to the nearest
    /// circle centre, in spacings.
    fn distance_to_nearest_circle(&self, bx: f64, by: f64) -> f64 {
        let last_row = f64::from(self.rows - 1);
        let last_col = f64::from(self.cols - 1);
        let asym = self.layout == BoardLayout::AsymmetricCircles;
        let row = by.round().clamp(0.0, last_row);
        [row - 1.0, row, row + 1.0]
            .into_iter()
            .filter(|r| (0.0..=last_row).contains(r))
            .map(|r| {
                let (shift, step) = if asym { (r % 2.0, 2.0) } else { (0.0, 1.0) };
                let col = ((bx - shift) / step).round().clamp(0.0, last_col);
                (bx - (col * step + shift)).hypot(by - r)
            })
            .fold(f64::INFINITY, f64::min)
    }
}

impl PlanarSprite for BoardSprite {
    fn center(&self) -> Point3<f64> {
        self.board_to_base * Point3::from(self.centre_on_board())
    }

    fn axes(&self) -> Rotation3<f64> {
        self.board_to_base.rotation.to_rotation_matrix()
    }

    fn half_extent(&self) -> [f64; 2] {
        let (w, h) = self.span();
        let m = self.margin();
        [w / 2.0 + m, h / 2.0 + m]
    }

    fn shade(&self, x: f64, y: f64) -> Option<[u8; 3]> {
        let c = self.centre_on_board();
        let [ex, ey] = self.half_extent();
        if x.abs() >= ex || y.abs() >= ey {
            return None;
        }
        let s = self.spacing_m;
        let (bx, by) = ((x + c.x) / s, (y + c.y) / s);
        let dark = match self.layout {
            BoardLayout::Chessboard => {
                let (nx, ny) = (f64::from(self.cols), f64::from(self.rows));
                let inside = (-1.0..nx).contains(&bx) && (-1.0..ny).contains(&by);
                inside && (bx.floor() as i64 + by.floor() as i64) % 2 == 0
            }
            BoardLayout::Circles => self.distance_to_nearest_circle(bx, by) < CIRCLE_RADIUS,
            BoardLayout::AsymmetricCircles => {
                self.distance_to_nearest_circle(bx, by) < ASYMMETRIC_CIRCLE_RADIUS
            }
        };
        let g = if dark { DARK } else { WHITE };
        Some([g, g, g])
    }

    /// 4 × 4 by default: the corners are what a calibration is scored against, and 2 × 2
    /// leaves them ±0.2 px from where the true camera projects them.
    fn samples_per_side(&self) -> u32 {
        self.samples_per_side
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn board(layout: BoardLayout, cols: u32, rows: u32) -> BoardSprite {
        BoardSprite::facing_origin(layout, cols, rows, 0.04, Point3::new(1.6, 0.0, 0.1))
    }

    /// The board's grey at board point (bx, by), in spacings from its first point.
    fn at(b: &BoardSprite, bx: f64, by: f64) -> Option<u8> {
        let c = b.centre_on_board();
        let s = b.spacing_m;
        b.shade(bx * s - c.x, by * s - c.y).map(|g| g[0])
    }

    #[test]
    fn a_board_facing_the_origin_has_its_centre_where_asked_and_its_face_towards_the_robot() {
        let b = board(BoardLayout::Chessboard, 9, 6);
        assert!((b.center() - Point3::new(1.6, 0.0, 0.1)).norm() < 1e-12);
        // z into the board points away from the robot; y down the rows points down.
        let z = b.axes() * Vector3::z();
        assert!(z.x > 0.99, "{z}");
        assert!((b.axes() * Vector3::y()).z < -0.99);
        // The first inner corner is at the board origin: squares meet there.
        assert_eq!(at(&b, -0.5, -0.5), Some(DARK));
        assert_eq!(at(&b, 0.5, -0.5), Some(WHITE));
        assert_eq!(at(&b, 0.5, 0.5), Some(DARK));
        assert_eq!(at(&b, -1.5, 0.5), Some(WHITE), "margin");
        assert_eq!(at(&b, -2.5, 0.5), None);
        assert_eq!(b.shade(10.0, 0.0), None);
    }

    #[test]
    fn circle_grids_put_their_circles_on_opencvs_points_and_nothing_else_dark() {
        let b = board(BoardLayout::Circles, 4, 3);
        assert_eq!(b.span(), (3.0 * 0.04, 2.0 * 0.04));
        for (j, i) in [(0, 0), (3, 0), (1, 2), (3, 2)] {
            let (x, y) = (f64::from(j), f64::from(i));
            assert_eq!(at(&b, x, y), Some(DARK), "centre {j},{i}");
            assert_eq!(at(&b, x + 0.25, y), Some(DARK), "inside {j},{i}");
            assert_eq!(at(&b, x + 0.35, y), Some(WHITE), "outside {j},{i}");
        }
        assert_eq!(at(&b, 0.5, 0.5), Some(WHITE), "between circles");
        assert_eq!(at(&b, -0.9, 0.0), Some(WHITE), "margin");
        assert_eq!(at(&b, -1.1, 0.0), None);
        // Asymmetric: row i holds centres at x = 2 j + i mod 2.
        let a = board(BoardLayout::AsymmetricCircles, 4, 5);
        assert_eq!(a.span(), (7.0 * 0.04, 4.0 * 0.04));
        for (x, y) in [(0.0, 0.0), (6.0, 0.0), (1.0, 1.0), (7.0, 1.0), (4.0, 4.0)] {
            assert_eq!(at(&a, x, y), Some(DARK), "centre {x},{y}");
            assert_eq!(at(&a, x, y + 0.3), Some(DARK), "inside {x},{y}");
        }
        for (x, y) in [(1.0, 0.0), (0.0, 1.0), (6.0, 1.0), (0.5, 0.5)] {
            assert_eq!(at(&a, x, y), Some(WHITE), "no circle at {x},{y}");
        }
        assert_eq!(at(&a, 7.9, 4.0), Some(WHITE), "margin");
        assert_eq!(at(&a, 8.1, 4.0), None);
    }
}
