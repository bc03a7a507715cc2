//! The calibration board: its pattern (chessboard, symmetric or asymmetric circle grid), its
//! model points on the board plane, and finding it in one grey image.
//!
//! Board frame: x along a row of the pattern, y down the rows, z = 0 on the board, metres.
//! A chessboard is found with OpenCV's `findChessboardCornersSB` (the sector-based detector,
//! already sub-pixel; with histogram equalisation, then without it, which finds a board against
//! a wide dark background) and then refined with `cornerSubPix`; a circle grid with
//! `findCirclesGrid`, whose centres are blob centroids (no corner refinement applies).

use opencv::calib3d;
use opencv::core::{
    Mat, Point2f, Point3f, Ptr, Size, TermCriteria, TermCriteria_Type, Vector, CV_8UC1,
};
use opencv::features2d::{Feature2D, SimpleBlobDetector};
use opencv::imgproc;
use opencv::prelude::*;
use serde::Serialize;
use std::fmt;

/// What is printed on the board.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BoardKind {
    /// Black and white squares; `cols` × `rows` inner corners.
    Chessboard,
    /// A symmetric grid of dark circles, `cols` per row, `rows` rows.
    Circles,
    /// An asymmetric circle grid (OpenCV's layout: every other row shifted by half a
    /// spacing), `cols` per row, `rows` rows.
    AsymmetricCircles,
}

/// The board: what is printed and how big.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pattern {
    /// What is printed.
    pub kind: BoardKind,
    /// Inner corners (chessboard) or circles per row.
    pub cols: u32,
    /// Inner corners (chessboard) or circles per column.
    pub rows: u32,
    /// Side of one square, or the spacing of neighbouring circles in a row (asymmetric:
    /// half the distance between circles of one row, OpenCV's convention), metres.
    pub square_m: f64,
}

impl fmt::Display for Pattern {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let kind = match self.kind {
            BoardKind::Chessboard => "chessboard of",
            BoardKind::Circles => "symmetric circle grid of",
            BoardKind::AsymmetricCircles => "asymmetric circle grid of",
        };
        let what = match self.kind {
            BoardKind::Chessboard => "inner corners",
            _ => "circles",
        };
        write!(
            f,
            "{kind} {}x{} {what} ({} m)",
            self.cols, self.rows, self.square_m
        )
    }
}

/// A pattern that cannot be searched for.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("board {pattern}: {why}")]
pub struct PatternError {
    /// The pattern as given.
    pub pattern: String,
    /// What is wrong with it.
    pub why: &'static str,
}

impl Pattern {
    /// Checks the sizes: at least 2 × 2 points (3 × 3 for a chessboard, OpenCV's minimum),
    /// a finite positive square size.
    pub fn validate(&self) -> Result<(), PatternError> {
        let err = |why| {
            Err(PatternError {
                pattern: self.to_string(),
                why,
            })
        };
        let min = if self.kind == BoardKind::Chessboard {
            3
        } else {
            2
        };
        if self.cols < min || self.rows < min {
            return err("needs at least 3x3 inner corners (chessboard) or 2x2 circles");
        }
        if self.cols > 1000 || self.rows > 1000 {
            return err("more than 1000 points per side");
        }
        if !(self.square_m.is_finite() && self.square_m > 0.0) {
            return err("the square size must be a positive number of metres");
        }
        Ok(())
    }

    /// Number of points per view.
    pub fn points(&self) -> usize {
        self.cols as usize * self.rows as usize
    }

    /// The model points on the board plane (z = 0), metres, in the order OpenCV reports them:
    /// row by row, `cols` per row.
    pub fn object_points(&self) -> Vec<[f32; 3]> {
        let s = self.square_m;
        let mut out = Vec::with_capacity(self.points());
        for i in 0..self.rows {
            for j in 0..self.cols {
                let x = match self.kind {
                    BoardKind::AsymmetricCircles => f64::from(2 * j + i % 2) * s,
                    _ => f64::from(j) * s,
                };
                out.push([x as f32, (f64::from(i) * s) as f32, 0.0]);
            }
        }
        out
    }

    /// [`Pattern::object_points`] as OpenCV takes them.
    pub fn object_points_cv(&self) -> Vector<Point3f> {
        self.object_points()
            .iter()
            .map(|p| Point3f::new(p[0], p[1], p[2]))
            .collect()
    }

    fn size(&self) -> Size {
        Size::new(self.cols as i32, self.rows as i32)
    }
}

/// One grey image (8 bits per pixel, rows packed).
#[derive(Debug, Clone, PartialEq)]
pub struct GrayImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `width * height` bytes, row by row.
    pub data: Vec<u8>,
}

impl GrayImage {
    /// A grey image from packed BGR8 pixels (ITU-R BT.601 weights, as OpenCV's BGR2GRAY).
    pub fn from_bgr(width: u32, height: u32, bgr: &[u8]) -> Self {
        let data = bgr
            .chunks_exact(3)
            .map(|p| {
                let y = 0.114 * f32::from(p[0]) + 0.587 * f32::from(p[1]) + 0.299 * f32::from(p[2]);
                y.round().clamp(0.0, 255.0) as u8
            })
            .collect();
        GrayImage {
            width,
            height,
            data,
        }
    }

    /// The image as an owned CV_8UC1 Mat (a copy; no pointer into `data` is kept).
    pub(crate) fn to_mat(&self) -> opencv::Result<Mat> {
        let mut m = Mat::new_rows_cols_with_default(
            self.height as i32,
            self.width as i32,
            CV_8UC1,
            opencv::core::Scalar::all(0.0),
        )?;
        m.data_bytes_mut()?.copy_from_slice(&self.data);
        Ok(m)
    }
}

/// Finds the board in `image`: its points in the order of [`Pattern::object_points`], pixels;
/// `None` when the whole pattern is not seen.
pub fn find(image: &GrayImage, pattern: &Pattern) -> opencv::Result<Option<Vec<[f32; 2]>>> {
    let mat = image.to_mat()?;
    let mut pts = Vector::<Point2f>::new();
    let found = match pattern.kind {
        BoardKind::Chessboard => {
            // Histogram equalisation (NORMALIZE_IMAGE) helps a dim board but loses one seen
            // against a wide dark background (the equalised board saturates): try both.
            let flags = calib3d::CALIB_CB_NORMALIZE_IMAGE | calib3d::CALIB_CB_ACCURACY;
            calib3d::find_chessboard_corners_sb(&mat, pattern.size(), &mut pts, flags)?
                || calib3d::find_chessboard_corners_sb(
                    &mat,
                    pattern.size(),
                    &mut pts,
                    calib3d::CALIB_CB_ACCURACY,
                )?
        }
        BoardKind::Circles | BoardKind::AsymmetricCircles => {
            let flags = if pattern.kind == BoardKind::Circles {
                calib3d::CALIB_CB_SYMMETRIC_GRID
            } else {
                calib3d::CALIB_CB_ASYMMETRIC_GRID
            };
            // OpenCV's default blob detector (dark circles on a light board).
            let blobs: Ptr<Feature2D> = SimpleBlobDetector::create_def()?.into();
            calib3d::find_circles_grid(&mat, pattern.size(), &mut pts, flags, Some(&blobs))?
        }
    };
    if !found || pts.len() != pattern.points() {
        return Ok(None);
    }
    if pattern.kind == BoardKind::Chessboard {
        refine_corners(&mat, &mut pts, pattern)?;
    }
    Ok(Some(pts.iter().map(|p| [p.x, p.y]).collect()))
}

/// `cornerSubPix` with a window of a quarter of the smallest spacing between neighbouring
/// corners (2 to 11 pixels half-width), so the window never reaches the next corner.
fn refine_corners(mat: &Mat, pts: &mut Vector<Point2f>, pattern: &Pattern) -> opencv::Result<()> {
    let cols = pattern.cols as usize;
    let v: Vec<Point2f> = pts.to_vec();
    let mut spacing = f32::INFINITY;
    for (k, p) in v.iter().enumerate() {
        if (k + 1) % cols != 0 {
            let q = v[k + 1];
            spacing = spacing.min(((p.x - q.x).powi(2) + (p.y - q.y).powi(2)).sqrt());
        }
        if k + cols < v.len() {
            let q = v[k + cols];
            spacing = spacing.min(((p.x - q.x).powi(2) + (p.y - q.y).powi(2)).sqrt());
        }
    }
    let half = ((spacing / 4.0).floor() as i32).clamp(2, 11);
    let criteria = TermCriteria::new(
        TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
        40,
        0.001,
    )?;
    imgproc::corner_sub_pix(mat, pts, Size::new(half, half), Size::new(-1, -1), criteria)
}
