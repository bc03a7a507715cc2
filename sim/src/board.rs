//! Calibration boards in the arena: a chessboard placed anywhere (base frame), painted by the
//! renderer like any sprite, so calibration runs through the arena's true camera (intrinsics,
//! lens distortion, exposure, noise) and its true camera mount.
//!
//! Board frame as `hawkeye_calibrate::board`: origin at the first inner corner, x along a row,
//! y down the rows, z into the board (the camera sees its face from −z), metres.

use crate::render::PlanarSprite;
use nalgebra::{Isometry3, Point3, Rotation3, Vector3};

/// Grey of a black square and of a white one, at the reference exposure.
const DARK: u8 = 30;
const WHITE: u8 = 220;
/// Sub-samples per pixel side the renderer takes on a board.
const BOARD_SAMPLES_PER_SIDE: u32 = 4;

/// A chessboard of `cols` × `rows` inner corners and `square_m` squares, with a white margin
/// of one square, placed at `board_to_base`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChessboardSprite {
    /// Inner corners per row.
    pub cols: u32,
    /// Inner corners per column.
    pub rows: u32,
    /// Side of a square, metres.
    pub square_m: f64,
    /// Board → base (the board frame's origin is its first inner corner), metres.
    pub board_to_base: Isometry3<f64>,
}

impl ChessboardSprite {
    /// The board's centre in its own frame, metres.
    fn centre_on_board(&self) -> Vector3<f64> {
        Vector3::new(
            f64::from(self.cols - 1) * self.square_m / 2.0,
            f64::from(self.rows - 1) * self.square_m / 2.0,
            0.0,
        )
    }

    /// The board whose centre sits at `centre` (base frame, metres) facing the base origin
    /// squarely, rows level (board x = the base's horizontal to the right as seen from the
    /// robot, y down).
    pub fn facing_origin(cols: u32, rows: u32, square_m: f64, centre: Point3<f64>) -> Self {
        let z = centre.coords.normalize();
        let x = z.cross(&Vector3::z()).normalize();
        let y = z.cross(&x);
        let r = Rotation3::from_basis_unchecked(&[x, y, z]);
        let mut b = ChessboardSprite {
            cols,
            rows,
            square_m,
            board_to_base: Isometry3::identity(),
        };
        let origin = centre.coords - r * b.centre_on_board();
        b.board_to_base = Isometry3::from_parts(origin.into(), r.into());
        b
    }
}

impl PlanarSprite for ChessboardSprite {
    fn center(&self) -> Point3<f64> {
        self.board_to_base * Point3::from(self.centre_on_board())
    }

    fn axes(&self) -> Rotation3<f64> {
        self.board_to_base.rotation.to_rotation_matrix()
    }

    fn half_extent(&self) -> [f64; 2] {
        let s = self.square_m;
        [
            f64::from(self.cols + 3) * s / 2.0,
            f64::from(self.rows + 3) * s / 2.0,
        ]
    }

    fn shade(&self, x: f64, y: f64) -> Option<[u8; 3]> {
        let c = self.centre_on_board();
        let (bx, by) = ((x + c.x) / self.square_m, (y + c.y) / self.square_m);
        let (nx, ny) = (f64::from(self.cols), f64::from(self.rows));
        if bx < -2.0 || bx >= nx + 1.0 || by < -2.0 || by >= ny + 1.0 {
            return None;
        }
        let inside = (-1.0..nx).contains(&bx) && (-1.0..ny).contains(&by);
        let dark = inside && (bx.floor() as i64 + by.floor() as i64) % 2 == 0;
        let g = if dark { DARK } else { WHITE };
        Some([g, g, g])
    }

    /// 4 × 4: the corners are what a calibration is scored against, and 2 × 2 leaves them
    /// ±0.2 px from where the true camera projects them.
    fn samples_per_side(&self) -> u32 {
        BOARD_SAMPLES_PER_SIDE
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_board_facing_the_origin_has_its_centre_where_asked_and_its_face_towards_the_robot() {
        let b = ChessboardSprite::facing_origin(9, 6, 0.04, Point3::new(1.6, 0.0, 0.1));
        assert!((b.center() - Point3::new(1.6, 0.0, 0.1)).norm() < 1e-12);
        // z into the board points away from the robot; y down the rows points down.
        let z = b.axes() * Vector3::z();
        assert!(z.x > 0.99, "{z}");
        assert!((b.axes() * Vector3::y()).z < -0.99);
        // The first inner corner is at the board origin: squares meet there.
        let s = b.square_m;
        let c = b.centre_on_board();
        let at = |bx: f64, by: f64| b.shade(bx * s - c.x, by * s - c.y).unwrap()[0];
        assert_eq!(at(-0.5, -0.5), DARK);
        assert_eq!(at(0.5, -0.5), WHITE);
        assert_eq!(at(0.5, 0.5), DARK);
        assert_eq!(at(-1.5, 0.5), WHITE, "margin");
        assert_eq!(b.shade(10.0, 0.0), None);
    }
}
