//! The template number classifier (`detector.classifier = "template"`): the sticker between the
//! light bars is warped into a small upright patch ([`warp_sticker`]), binarised (Otsu) and
//! compared by normalised cross-correlation against the arena's stickers of both styles
//! ([`hawkeye_shared::sticker`]: the match numerals and icons, and the 5×7 glyphs), each drawn
//! over the same region.
//!
//! Plate frame: x right, y down, metres, origin at the plate centre; the patch covers
//! x ∈ [−0.025, 0.025], y ∈ [−0.035, 0.035] (the glyph sticker's 5×7 cells of 1 cm; the middle
//! of the larger match sticker).

use super::classifier::{Classification, NumberClassifier};
use super::patch::warp_plate_region;
use hawkeye_shared::glyphs::{GLYPH_H, GLYPH_W};
use hawkeye_shared::messages::label;
use hawkeye_shared::sticker::{Sticker, StickerStyle};
use opencv::core::Mat;
use opencv::imgproc;
use opencv::prelude::*;

/// Patch pixels per glyph cell.
pub const CELL_PX: usize = 4;
/// Width of the number patch, pixels.
pub const PATCH_W: usize = GLYPH_W * CELL_PX;
/// Height of the number patch, pixels.
pub const PATCH_H: usize = GLYPH_H * CELL_PX;
/// Half-width of the sticker in the plate frame, metres.
pub const STICKER_HALF_W_M: f64 = 0.025;
/// Half-height of the sticker in the plate frame, metres.
pub const STICKER_HALF_H_M: f64 = 0.035;
/// Labels with a sticker glyph.
pub const GLYPH_LABELS: std::ops::RangeInclusive<u8> = 1..=8;

/// Warps the sticker of a plate candidate into `patch` (PATCH_W × PATCH_H, type of `image`).
pub fn warp_sticker(
    image: &Mat,
    corners: &[[f32; 2]; 4],
    size: u8,
    patch: &mut Mat,
) -> opencv::Result<()> {
    warp_plate_region(
        image,
        corners,
        size,
        (STICKER_HALF_W_M, STICKER_HALF_H_M),
        (PATCH_W, PATCH_H),
        patch,
    )
}

/// Template classifier: Otsu-binarised patch against the rendered stickers, normalised
/// cross-correlation.
pub struct TemplateClassifier {
    /// Zero-mean, unit-norm templates of labels 1..=8, one per sticker style.
    templates: Vec<(u8, [f32; PATCH_W * PATCH_H])>,
    min_confidence: f32,
    patch: Mat,
    binary: Mat,
}

impl TemplateClassifier {
    /// A classifier accepting labels whose score reaches `min_confidence` (0..=1).
    pub fn new(min_confidence: f64) -> Self {
        let templates = [StickerStyle::Match, StickerStyle::Glyph]
            .into_iter()
            .flat_map(|style| {
                let s = Sticker { style, weight: 1.0 };
                GLYPH_LABELS.map(move |l| (l, normalised(&render_sticker(&s, l))))
            })
            .collect();
        TemplateClassifier {
            templates,
            min_confidence: min_confidence as f32,
            patch: Mat::default(),
            binary: Mat::default(),
        }
    }

    /// The binarised patch of the last classification (PATCH_W × PATCH_H, 0/255).
    pub fn last_patch(&self) -> &Mat {
        &self.binary
    }

    /// Best-matching label and its score for a binarised patch (row-major, PATCH_W × PATCH_H).
    pub fn score_patch(&self, patch: &[u8]) -> (u8, f32) {
        let mut p = [0f32; PATCH_W * PATCH_H];
        for (d, s) in p.iter_mut().zip(patch) {
            *d = f32::from(*s);
        }
        let p = normalised(&p);
        let mut best = (label::NONE, 0.0f32);
        for (l, t) in &self.templates {
            let score: f32 = t.iter().zip(p.iter()).map(|(a, b)| a * b).sum();
            if score > best.1 {
                best = (*l, score);
            }
        }
        best
    }
}

impl NumberClassifier for TemplateClassifier {
    fn classify(
        &mut self,
        image: &Mat,
        corners: &[[f32; 2]; 4],
        size: u8,
    ) -> opencv::Result<Classification> {
        warp_sticker(image, corners, size, &mut self.patch)?;
        imgproc::threshold(
            &self.patch,
            &mut self.binary,
            0.0,
            255.0,
            imgproc::THRESH_BINARY | imgproc::THRESH_OTSU,
        )?;
        let (lbl, score) = self.score_patch(self.binary.data_bytes()?);
        let label = if score >= self.min_confidence {
            lbl
        } else {
            label::NONE
        };
        Ok(Classification {
            label,
            confidence: score.clamp(0.0, 1.0),
            negative: 0.0,
        })
    }
}

/// A sticker drawn at the patch scale (inked where the pixel's centre is): 1 for ink, 0
/// elsewhere, row-major.
fn render_sticker(s: &Sticker, label: u8) -> [f32; PATCH_W * PATCH_H] {
    let mut t = [0f32; PATCH_W * PATCH_H];
    let px = 2.0 * STICKER_HALF_W_M / PATCH_W as f64;
    for v in 0..PATCH_H {
        for u in 0..PATCH_W {
            let x = -STICKER_HALF_W_M + (u as f64 + 0.5) * px;
            let y = -STICKER_HALF_H_M + (v as f64 + 0.5) * px;
            if s.inked(label, x, y) {
                t[v * PATCH_W + u] = 1.0;
            }
        }
    }
    t
}

/// Subtracts the mean and scales to unit norm; all zeros for a constant input.
fn normalised(x: &[f32; PATCH_W * PATCH_H]) -> [f32; PATCH_W * PATCH_H] {
    let mean = x.iter().sum::<f32>() / x.len() as f32;
    let mut out = [0f32; PATCH_W * PATCH_H];
    let mut norm = 0.0f32;
    for (o, v) in out.iter_mut().zip(x) {
        *o = v - mean;
        norm += *o * *o;
    }
    let norm = norm.sqrt();
    if norm > 1e-6 {
        out.iter_mut().for_each(|o| *o /= norm);
    } else {
        out = [0.0; PATCH_W * PATCH_H];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::messages::plate_size;
    use opencv::core::{self, Scalar};

    use hawkeye_shared::glyphs;

    fn sticker_patch(style: StickerStyle, l: u8) -> Vec<u8> {
        render_sticker(&Sticker { style, weight: 1.0 }, l)
            .iter()
            .map(|v| if *v > 0.5 { 255 } else { 0 })
            .collect()
    }

    #[test]
    fn every_sticker_of_either_style_matches_itself_best() {
        let c = TemplateClassifier::new(0.55);
        for style in [StickerStyle::Glyph, StickerStyle::Match] {
            for l in GLYPH_LABELS {
                let (got, score) = c.score_patch(&sticker_patch(style, l));
                assert_eq!(got, l, "{style:?}");
                assert!((score - 1.0).abs() < 1e-4, "{style:?} {l}: {score}");
            }
        }
    }

    #[test]
    fn the_glyph_template_is_the_glyph_bitmap_at_four_pixels_a_cell() {
        let t = render_sticker(
            &Sticker {
                style: StickerStyle::Glyph,
                weight: 1.0,
            },
            4,
        );
        let g = glyphs::glyph(4).unwrap();
        for v in 0..PATCH_H {
            for u in 0..PATCH_W {
                let want = glyphs::inked(&g, u / CELL_PX, v / CELL_PX);
                assert_eq!(t[v * PATCH_W + u] > 0.5, want, "({u}, {v})");
            }
        }
    }

    #[test]
    fn a_blank_patch_scores_zero() {
        let c = TemplateClassifier::new(0.55);
        assert_eq!(c.score_patch(&[255; PATCH_W * PATCH_H]), (label::NONE, 0.0));
    }

    #[test]
    fn an_upright_sticker_is_warped_onto_the_whole_patch() {
        // A fronto-parallel plate at 1000 px per metre: bar ends at x ±67.5 px, y ±28 px
        // around (200, 100).
        let s = 1000.0f32;
        let (cx, cy) = (200.0f32, 100.0f32);
        let hw = 0.0675 * s;
        let hl = 0.028 * s;
        let corners = [
            [cx - hw, cy - hl],
            [cx - hw, cy + hl],
            [cx + hw, cy + hl],
            [cx + hw, cy - hl],
        ];
        // Paint the "4" glyph with 10 px cells centred at (cx, cy).
        let mut img =
            Mat::new_rows_cols_with_default(200, 400, core::CV_8UC1, Scalar::all(40.0)).unwrap();
        let g = glyphs::glyph(4).unwrap();
        for r in 0..GLYPH_H {
            for c in 0..GLYPH_W {
                if glyphs::inked(&g, c, r) {
                    let x = (cx - 25.0) as i32 + 10 * c as i32;
                    let y = (cy - 35.0) as i32 + 10 * r as i32;
                    imgproc::rectangle(
                        &mut img,
                        core::Rect::new(x, y, 10, 10),
                        Scalar::all(200.0),
                        -1,
                        imgproc::LINE_8,
                        0,
                    )
                    .unwrap();
                }
            }
        }
        let mut c = TemplateClassifier::new(0.55);
        let r = c.classify(&img, &corners, plate_size::SMALL).unwrap();
        assert_eq!(r.label, 4, "{r:?}");
        assert!(r.confidence > 0.9, "{r:?}");
    }
}
