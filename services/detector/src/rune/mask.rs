//! Step 1 of the rune pipeline, the mask (`detector.binary_threshold`, `detector.color_margin`,
//! as for the light bars): lit ([`LIT`]) where the own-colour channel reaches the threshold and
//! exceeds the other team's by the margin, the margin shrinking to nothing towards saturation
//! (an over-exposed core turns white). Lights of the other team's colour and white ones, and a
//! few pixels around them (their halo), are marked occluded ([`OCCLUDED`]): they close contours
//! but never count as the rune's light. Contours are traced on the mask closed over 4-px gaps, a
//! halo in front of a ring ([`RuneMask::trace`]). The later steps read the frame and the
//! mask through [`Img`].

use super::ellipse::Ellipse;
use opencv::core::{self, Mat, Point, Vec4i, Vector, CV_8UC1};
use opencv::imgproc;
use opencv::prelude::*;
use std::f64::consts::TAU;

/// Unlit pixels this close (pixels, Chebyshev) to a light of another colour count as occluded
/// too: its halo, below the threshold, would still cut a ring it lies across.
const OCCLUSION_GROWTH_PX: usize = 4;

/// Gaps of the mask up to twice this (pixels) are closed before the contours are traced.
const CLOSING_PX: usize = 2;

/// Mask value of a lit pixel of the rune's colour.
const LIT: u8 = 255;

/// Mask value of a bright pixel of the other team's colour or white (a light in front of the rune):
/// it joins contours (an occluded ring still closes) but is never taken for the rune's light.
const OCCLUDED: u8 = 128;

/// The frame being searched: its bytes, the own-colour channel and the mask.
pub(super) struct Img<'a> {
    /// The BGR8 frame, rows every `stride` bytes.
    pub(super) bgr: &'a [u8],
    pub(super) stride: usize,
    /// Frame width and height, pixels.
    pub(super) w: usize,
    pub(super) h: usize,
    /// BGR byte of the rune's (own) colour.
    pub(super) ch: usize,
    /// The mask of the search window: `mw` × `mh` pixels from frame pixel (`ox`, `oy`).
    pub(super) mask: &'a [u8],
    pub(super) ox: usize,
    pub(super) oy: usize,
    pub(super) mw: usize,
    pub(super) mh: usize,
}

impl Img<'_> {
    /// The own channel at frame pixel (`col`, `row`).
    pub(super) fn own(&self, col: usize, row: usize) -> u8 {
        self.bgr[row * self.stride + col * 3 + self.ch]
    }

    /// The own channel at a sub-pixel position (bilinear), `None` outside the frame.
    fn own_at(&self, x: f64, y: f64) -> Option<f64> {
        if !(x >= 0.0 && y >= 0.0 && x <= (self.w - 1) as f64 && y <= (self.h - 1) as f64) {
            return None;
        }
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.w - 1), (y0 + 1).min(self.h - 1));
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let v = |x, y| f64::from(self.own(x, y));
        let top = v(x0, y0) * (1.0 - fx) + v(x1, y0) * fx;
        let bottom = v(x0, y1) * (1.0 - fx) + v(x1, y1) * fx;
        Some(top * (1.0 - fy) + bottom * fy)
    }

    /// The mask at the pixel nearest `p` (0 outside the search window).
    fn mask_at(&self, p: [f64; 2]) -> u8 {
        let (x, y) = (p[0].round() - self.ox as f64, p[1].round() - self.oy as f64);
        if !(x >= 0.0 && y >= 0.0 && x < self.mw as f64 && y < self.mh as f64) {
            return 0;
        }
        self.mask[y as usize * self.mw + x as usize]
    }

    /// Whether the pixel nearest `point` is lit in the rune's colour (false outside the frame).
    pub(super) fn lit(&self, point: [f64; 2]) -> bool {
        self.mask_at(point) == LIT
    }

    /// Whether frame pixel (`col`, `row`) or one of its 8 neighbours is [`OCCLUDED`] (the
    /// occluded region already reaches [`OCCLUSION_GROWTH_PX`] beyond the light).
    pub(super) fn occluded_near(&self, col: i32, row: i32) -> bool {
        let (x, y) = (col - self.ox as i32, row - self.oy as i32);
        if x < 1 || y < 1 || x + 1 >= self.mw as i32 || y + 1 >= self.mh as i32 {
            return false;
        }
        let (x, y) = (x as usize, y as usize);
        (y - 1..=y + 1)
            .any(|r| self.mask[r * self.mw + x - 1..=r * self.mw + x + 1].contains(&OCCLUDED))
    }

    /// Whether the mask is set anywhere in the 3×3 pixels around `point`.
    pub(super) fn lit_near(&self, point: [f64; 2]) -> bool {
        (-1..=1).any(|dy| (-1..=1).any(|dx| self.lit([point[0] + dx as f64, point[1] + dy as f64])))
    }

    /// Of the points of `ellipse` at `samples` equally spaced parameters: the fraction lit and
    /// the fraction occluded.
    pub(super) fn fractions_on(&self, ellipse: &Ellipse, samples: usize) -> (f64, f64) {
        let (mut lit, mut occluded) = (0, 0);
        for i in 0..samples {
            match self.mask_at(ellipse.point(i as f64 * TAU / samples as f64)) {
                LIT => lit += 1,
                OCCLUDED => occluded += 1,
                _ => {}
            }
        }
        (
            lit as f64 / samples as f64,
            occluded as f64 / samples as f64,
        )
    }

    /// The own channel at `samples` equally spaced parameters of `ellipse` (inside the frame).
    pub(super) fn levels_on(&self, ellipse: &Ellipse, samples: usize) -> Vec<f64> {
        (0..samples)
            .filter_map(|i| {
                let p = ellipse.point(i as f64 * TAU / samples as f64);
                self.own_at(p[0], p[1])
            })
            .collect()
    }

    /// `point` moved along the ray from `center` through it to where the own channel crosses
    /// `thr` (the crossing nearest `point` within ±2 px), `None` when there is none.
    pub(super) fn refine_radial(
        &self,
        point: [f64; 2],
        center: [f64; 2],
        thr: f64,
    ) -> Option<[f64; 2]> {
        let (dx, dy) = (point[0] - center[0], point[1] - center[1]);
        let n = dx.hypot(dy);
        if n < 1.0 {
            return None;
        }
        let u = [dx / n, dy / n];
        const STEP: f64 = 0.25;
        const HALF: i32 = 8;
        let at = |k: i32| {
            let t = f64::from(k) * STEP;
            self.own_at(point[0] + u[0] * t, point[1] + u[1] * t)
        };
        let mut best: Option<f64> = None;
        let mut prev = at(-HALF)?;
        for k in -HALF + 1..=HALF {
            let v = at(k)?;
            if (prev - thr) * (v - thr) <= 0.0 && prev != v {
                let t = (f64::from(k - 1) + (thr - prev) / (v - prev)) * STEP;
                if best.is_none_or(|b| t.abs() < b.abs()) {
                    best = Some(t);
                }
            }
            prev = v;
        }
        best.map(|t| [point[0] + u[0] * t, point[1] + u[1] * t])
    }
}

/// Writes the rune mask of a frame, given as its planes (the own colour's channel, the other
/// team's, green), into `mask`: [`LIT`] where the own channel is at least `thr` and exceeds the
/// other team's by `margin`, scaled down linearly to 0 as the own channel goes from `thr` to 255
/// (an over-exposed core turns white); [`OCCLUDED`] where the other team's colour is lit the
/// same way, or white (every channel halfway from `thr` to 255); 0 elsewhere. (Not merely a
/// bright channel: the colour fringes of a debayered edge of the rune's own light must not
/// count.) Branch-free over contiguous planes, so that it vectorises.
fn build_mask(own: &[u8], other: &[u8], green: &[u8], mask: &mut [u8], thr: u8, margin: u8) {
    // u16 lanes: each product is of two bytes.
    let (t, k) = (u16::from(thr), u16::from(margin));
    // White: every channel halfway from the threshold to saturation (a core of the rune's
    // colour has its other channels near the threshold).
    let white = (u16::from(thr) + 255) / 2;
    for (((m, &a), &b), &g) in mask.iter_mut().zip(own).zip(other).zip(green) {
        let (a, b, g) = (u16::from(a), u16::from(b), u16::from(g));
        let lit = (a >= t) & (a >= b) & (a.saturating_sub(b) * (255 - t) >= k * (255 - a));
        let foreign = ((b >= t) & (b >= a + k)) | (a.min(b).min(g) >= white);
        *m = (u8::from(lit) * LIT) | (u8::from(!lit & foreign) * OCCLUDED);
    }
}

/// The mask of a search window and the contours traced on it, with their scratch images (kept
/// between frames).
pub(super) struct RuneMask {
    /// Least own-channel level of a lit pixel (`detector.binary_threshold`, at least 1).
    pub(super) threshold: u8,
    /// Least excess of the own channel over the other team's (`detector.color_margin`).
    color_margin: u8,
    /// The window's mask: [`LIT`], [`OCCLUDED`] or 0 per pixel.
    mask: Mat,
    /// Contours of the closed mask, frame pixels, and their two-level hierarchy (outer
    /// contours and their holes).
    pub(super) contours: Vector<Vector<Point>>,
    pub(super) hierarchy: Vector<Vec4i>,
    planes: Vector<Mat>,
    scratch: Mat,
    closed: Mat,
    kernel: Mat,
    growth_kernel: Mat,
}

impl RuneMask {
    /// Changes the thresholds (grey levels) for the frames that follow.
    pub(super) fn set_thresholds(&mut self, threshold: u8, color_margin: u8) {
        self.threshold = threshold;
        self.color_margin = color_margin;
    }

    /// A mask with the thresholds `threshold` and `color_margin` (grey levels).
    pub(super) fn new(threshold: u8, color_margin: u8) -> opencv::Result<Self> {
        Ok(RuneMask {
            threshold,
            color_margin,
            mask: Mat::default(),
            contours: Vector::new(),
            hierarchy: Vector::new(),
            planes: Vector::new(),
            scratch: Mat::default(),
            closed: Mat::default(),
            growth_kernel: imgproc::get_structuring_element(
                imgproc::MORPH_RECT,
                core::Size::new(
                    2 * OCCLUSION_GROWTH_PX as i32 + 1,
                    2 * OCCLUSION_GROWTH_PX as i32 + 1,
                ),
                Point::new(-1, -1),
            )?,
            kernel: imgproc::get_structuring_element(
                imgproc::MORPH_RECT,
                core::Size::new(2 * CLOSING_PX as i32 + 1, 2 * CLOSING_PX as i32 + 1),
                Point::new(-1, -1),
            )?,
        })
    }

    /// The mask's bytes, row-major, the window's width per row.
    pub(super) fn bytes(&self) -> opencv::Result<&[u8]> {
        self.mask.data_bytes()
    }

    /// Builds the mask of the window `roi` (`sub`: those pixels of the BGR8 frame; `own_channel` and
    /// `other_channel`: the BGR channels of the rune's colour and the other team's), grows its occluded
    /// region by [`OCCLUSION_GROWTH_PX`] and traces the contours of the mask closed over
    /// gaps up to twice [`CLOSING_PX`], in frame pixels.
    pub(super) fn trace(
        &mut self,
        sub: &impl core::ToInputArray,
        roi: core::Rect,
        own_channel: usize,
        other_channel: usize,
    ) -> opencv::Result<()> {
        core::split(sub, &mut self.planes)?;
        if self.mask.rows() != roi.height || self.mask.cols() != roi.width {
            self.mask = Mat::new_rows_cols_with_default(
                roi.height,
                roi.width,
                CV_8UC1,
                core::Scalar::all(0.0),
            )?;
        }
        {
            let (own, oth, green) = (
                self.planes.get(own_channel)?,
                self.planes.get(other_channel)?,
                self.planes.get(1)?,
            );
            build_mask(
                own.data_bytes()?,
                oth.data_bytes()?,
                green.data_bytes()?,
                self.mask.data_bytes_mut()?,
                self.threshold,
                self.color_margin,
            );
        }
        // Unlit pixels near a light of another colour count as occluded too: its halo, below
        // the threshold, would still cut a ring it lies across.
        core::in_range(
            &self.mask,
            &core::Scalar::all(f64::from(OCCLUDED)),
            &core::Scalar::all(f64::from(OCCLUDED)),
            &mut self.scratch,
        )?;
        imgproc::dilate(
            &self.scratch,
            &mut self.closed,
            &self.growth_kernel,
            Point::new(-1, -1),
            1,
            core::BORDER_CONSTANT,
            core::Scalar::all(0.0),
        )?;
        imgproc::threshold(
            &self.closed,
            &mut self.scratch,
            0.0,
            f64::from(OCCLUDED),
            imgproc::THRESH_BINARY,
        )?;
        core::max(&self.mask, &self.scratch, &mut self.closed)?;
        std::mem::swap(&mut self.mask, &mut self.closed);
        // Contours on the mask closed over small gaps: the dark halo of a light in front of a
        // ring still cuts it (the lit pixels themselves are read from the mask).
        imgproc::morphology_ex(
            &self.mask,
            &mut self.closed,
            imgproc::MORPH_CLOSE,
            &self.kernel,
            Point::new(-1, -1),
            1,
            core::BORDER_CONSTANT,
            imgproc::morphology_default_border_value()?,
        )?;
        imgproc::find_contours_with_hierarchy(
            &self.closed,
            &mut self.contours,
            &mut self.hierarchy,
            imgproc::RETR_CCOMP,
            imgproc::CHAIN_APPROX_NONE,
            Point::new(roi.x, roi.y),
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mask_takes_own_colour_and_saturation_and_marks_other_lights() {
        let px: [[u8; 3]; 7] = [
            [255, 190, 150], // blue core
            [110, 40, 20],   // blue glow (below the threshold)
            [235, 235, 235], // white lamp
            [150, 150, 255], // red core
            [255, 255, 255], // over-exposed core
            [40, 40, 40],    // unlit structure
            [120, 190, 150], // a debayering fringe of a blue core: nothing
        ];
        let plane = |c: usize| px.iter().map(|p| p[c]).collect::<Vec<u8>>();
        let (b, g, r) = (plane(0), plane(1), plane(2));
        let mut mask = [0u8; 7];
        build_mask(&b, &r, &g, &mut mask, 150, 40);
        assert_eq!(mask, [LIT, 0, OCCLUDED, OCCLUDED, LIT, 0, 0]);
        build_mask(&r, &b, &g, &mut mask, 150, 40);
        assert_eq!(mask, [OCCLUDED, 0, OCCLUDED, LIT, LIT, 0, 0]);
    }
}
