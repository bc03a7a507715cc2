//! Image coverage: how much of the image the board's points have reached over all views.
//!
//! The image is cut into a grid of `cols` × `rows` cells (square-ish cells: `rows` follows the
//! aspect ratio); a cell is covered when a found point of a used view lies in it. Distortion is
//! only pinned down where points were seen, so the corners and edges matter most: a fraction
//! below about 0.7 usually means the edges were never reached.

use serde::Serialize;

/// Coverage of the image by the found points.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Coverage {
    /// Grid columns.
    pub cols: u32,
    /// Grid rows.
    pub rows: u32,
    /// Points in each cell, row by row.
    pub counts: Vec<u32>,
    /// Fraction of cells with at least one point, 0 to 1.
    pub fraction: f64,
}

impl Coverage {
    /// Coverage of an image of `size` (width, height) by `points` (pixels), with `cols`
    /// columns of cells (at least 1).
    pub fn of<'a>(
        size: (u32, u32),
        cols: u32,
        points: impl IntoIterator<Item = &'a [f32; 2]>,
    ) -> Coverage {
        let (w, h) = (size.0.max(1), size.1.max(1));
        let cols = cols.max(1);
        let rows = ((f64::from(cols) * f64::from(h) / f64::from(w)).round() as u32).max(1);
        let mut counts = vec![0u32; (cols * rows) as usize];
        for p in points {
            if !(p[0] >= 0.0 && p[1] >= 0.0 && p[0] < w as f32 && p[1] < h as f32) {
                continue;
            }
            let c = ((p[0] / w as f32 * cols as f32) as u32).min(cols - 1);
            let r = ((p[1] / h as f32 * rows as f32) as u32).min(rows - 1);
            counts[(r * cols + c) as usize] += 1;
        }
        let covered = counts.iter().filter(|&&n| n > 0).count();
        Coverage {
            cols,
            rows,
            fraction: covered as f64 / counts.len() as f64,
            counts,
        }
    }

    /// The cells no point reached, as (column, row).
    pub fn missing(&self) -> Vec<(u32, u32)> {
        (0..self.rows)
            .flat_map(|r| (0..self.cols).map(move |c| (c, r)))
            .filter(|(c, r)| self.counts[(r * self.cols + c) as usize] == 0)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_in_one_quarter_cover_a_quarter_of_the_cells() {
        let pts: Vec<[f32; 2]> = (0..50)
            .flat_map(|x| (0..50).map(move |y| [x as f32 * 6.0, y as f32 * 4.5]))
            .collect();
        let c = Coverage::of((600, 450), 4, &pts);
        assert_eq!((c.cols, c.rows), (4, 3));
        // x < 300, y < 225: columns 0–1, rows 0–1 (row 1 spans 150..300).
        assert!((c.fraction - 4.0 / 12.0).abs() < 1e-9, "{}", c.fraction);
        assert_eq!(c.missing().len(), 8);
    }
}
