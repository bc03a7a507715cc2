//! The number stickers printed on the simulated arena's armor plates.
//!
//! Two styles, shared by the renderer (which paints them) and the detector's template
//! classifier (which correlates number patches against them):
//! - [`StickerStyle::Match`] (the default): drawn like the stickers of RoboMaster matches, a
//!   bold rounded numeral about 9.4 cm tall and 6.6 cm wide with strokes about 1.4 cm thick
//!   (what the real frames of `../shared/data` measure once warped), and thin-lined icons for
//!   the outpost (a tower), the sentry (a shield) and the base (a house);
//! - [`StickerStyle::Glyph`]: the 5×7 bitmap glyphs of [`crate::glyphs`] on 1 cm cells, the
//!   arena's original look.
//!
//! Plate frame: x right, y down, metres, origin at the plate centre. The match shapes are
//! stroked centre lines (segments and circular arcs); a point is inked when it lies within
//! half a stroke of one of them, so the stroke width scales with [`Sticker::weight`] and the
//! ink stays inside the printed box.

use crate::glyphs;
use serde::{Deserialize, Serialize};

/// How the arena draws the number stickers (`sim.optics.sticker`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StickerStyle {
    /// Bold rounded numerals and line icons, like match stickers.
    #[default]
    Match,
    /// The 5×7 bitmap glyphs of [`crate::glyphs`].
    Glyph,
}

/// One plate's sticker: its style and stroke weight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sticker {
    /// Drawing style.
    pub style: StickerStyle,
    /// Stroke width relative to the nominal one (1.0); match style only.
    pub weight: f64,
}

impl Default for Sticker {
    fn default() -> Self {
        Sticker {
            style: StickerStyle::Match,
            weight: 1.0,
        }
    }
}

/// Half-width of the match sticker's printed box, metres.
pub const MATCH_HALF_W_M: f64 = 0.033;
/// Half-height of the match sticker's printed box, metres.
pub const MATCH_HALF_H_M: f64 = 0.047;
/// Nominal half stroke of the match numerals, metres.
const NUMERAL_HALF_STROKE_M: f64 = 0.007;
/// Nominal half stroke of the match icons, metres.
const ICON_HALF_STROKE_M: f64 = 0.0035;
/// Size of one glyph cell of the glyph style, metres.
pub const GLYPH_CELL_M: f64 = 0.01;

/// A stroked centre-line piece, millimetres in the plate frame.
#[derive(Debug, Clone, Copy)]
enum Stroke {
    /// Segment from `(x0, y0)` to `(x1, y1)`.
    Line(f64, f64, f64, f64),
    /// Arc of the circle at `(cx, cy)` with radius `r`, from angle `a0` to `a1` degrees
    /// (increasing; 0° = +x, 90° = +y, i.e. down).
    Arc(f64, f64, f64, f64, f64),
}

use Stroke::{Arc, Line};

/// Centre lines of a match-style sticker (millimetres, within ±26 × ±40 so that a nominal
/// stroke stays inside the ±33 × ±47 box) and whether it is an icon (thin strokes).
fn match_strokes(label: u8) -> Option<(&'static [Stroke], bool)> {
    const ONE: &[Stroke] = &[
        Line(4.0, -40.0, 4.0, 40.0),
        Line(4.0, -40.0, -12.0, -27.0),
        Line(-14.0, 40.0, 22.0, 40.0),
    ];
    const TWO: &[Stroke] = &[
        Arc(0.0, -18.0, 22.0, -180.0, 35.0),
        Line(18.0, -5.4, -24.0, 40.0),
        Line(-24.0, 40.0, 26.0, 40.0),
    ];
    const THREE: &[Stroke] = &[
        Arc(0.0, -20.0, 20.0, -160.0, 90.0),
        Arc(0.0, 18.0, 22.0, -90.0, 160.0),
        Line(-6.0, -1.0, 0.0, -1.0),
    ];
    const FOUR: &[Stroke] = &[
        Line(10.0, -40.0, -26.0, 18.0),
        Line(-26.0, 18.0, 26.0, 18.0),
        Line(12.0, -40.0, 12.0, 40.0),
    ];
    const FIVE: &[Stroke] = &[
        Line(-20.0, -40.0, 24.0, -40.0),
        Line(-20.0, -40.0, -20.0, -6.0),
        Line(-20.0, -6.0, -13.8, -3.7),
        Arc(0.0, 16.0, 24.0, -125.0, 150.0),
    ];
    // A tower: a lookout box on a tapering body with two cross beams.
    const OUTPOST: &[Stroke] = &[
        Line(-10.0, -40.0, 10.0, -40.0),
        Line(-10.0, -40.0, -10.0, -26.0),
        Line(10.0, -40.0, 10.0, -26.0),
        Line(-12.0, -26.0, 12.0, -26.0),
        Line(-10.0, -26.0, -24.0, 40.0),
        Line(10.0, -26.0, 24.0, 40.0),
        Line(-16.0, 2.0, 16.0, 2.0),
        Line(-20.0, 22.0, 20.0, 22.0),
        Line(0.0, -20.0, 0.0, -6.0),
        Line(-26.0, 40.0, 26.0, 40.0),
    ];
    // A shield with a chevron.
    const SENTRY: &[Stroke] = &[
        Line(-24.0, -36.0, 24.0, -36.0),
        Line(-24.0, -36.0, -24.0, 4.0),
        Line(24.0, -36.0, 24.0, 4.0),
        Line(-24.0, 4.0, 0.0, 40.0),
        Line(24.0, 4.0, 0.0, 40.0),
        Line(-14.0, -14.0, 0.0, 2.0),
        Line(14.0, -14.0, 0.0, 2.0),
    ];
    // A house: a roof over a square body with a door.
    const BASE: &[Stroke] = &[
        Line(-26.0, -8.0, 0.0, -40.0),
        Line(26.0, -8.0, 0.0, -40.0),
        Line(-20.0, -14.0, -20.0, 40.0),
        Line(20.0, -14.0, 20.0, 40.0),
        Line(-20.0, 40.0, 20.0, 40.0),
        Line(-7.0, 40.0, -7.0, 16.0),
        Line(7.0, 40.0, 7.0, 16.0),
        Line(-7.0, 16.0, 7.0, 16.0),
    ];
    Some(match label {
        1 => (ONE, false),
        2 => (TWO, false),
        3 => (THREE, false),
        4 => (FOUR, false),
        5 => (FIVE, false),
        6 => (OUTPOST, true),
        7 => (SENTRY, true),
        8 => (BASE, true),
        _ => return None,
    })
}

/// Distance from `(x, y)` to a stroke's centre line, millimetres.
fn distance_mm(s: &Stroke, x: f64, y: f64) -> f64 {
    match *s {
        Line(x0, y0, x1, y1) => {
            let (dx, dy) = (x1 - x0, y1 - y0);
            let len2 = dx * dx + dy * dy;
            let t = if len2 > 0.0 {
                (((x - x0) * dx + (y - y0) * dy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (x - x0 - t * dx).hypot(y - y0 - t * dy)
        }
        Arc(cx, cy, r, a0, a1) => {
            let a = (y - cy).atan2(x - cx).to_degrees();
            // The angle of the point, moved into [a0, a0 + 360).
            let rel = (a - a0).rem_euclid(360.0);
            if rel <= a1 - a0 {
                ((x - cx).hypot(y - cy) - r).abs()
            } else {
                let end = |deg: f64| {
                    let t = deg.to_radians();
                    (x - cx - r * t.cos()).hypot(y - cy - r * t.sin())
                };
                end(a0).min(end(a1))
            }
        }
    }
}

impl Sticker {
    /// Whether the sticker of plate label `label` (1–5, 6 outpost, 7 sentry, 8 base) is inked
    /// at `(x, y)` of the plate frame (metres); `false` for labels without a sticker.
    pub fn inked(&self, label: u8, x: f64, y: f64) -> bool {
        match self.style {
            StickerStyle::Glyph => {
                let Some(g) = glyphs::glyph(label) else {
                    return false;
                };
                let gx = (x + GLYPH_CELL_M * glyphs::GLYPH_W as f64 / 2.0) / GLYPH_CELL_M;
                let gy = (y + GLYPH_CELL_M * glyphs::GLYPH_H as f64 / 2.0) / GLYPH_CELL_M;
                gx >= 0.0 && gy >= 0.0 && glyphs::inked(&g, gx as usize, gy as usize)
            }
            StickerStyle::Match => {
                if x.abs() > MATCH_HALF_W_M || y.abs() > MATCH_HALF_H_M {
                    return false;
                }
                let Some((strokes, icon)) = match_strokes(label) else {
                    return false;
                };
                let half = if icon {
                    ICON_HALF_STROKE_M
                } else {
                    NUMERAL_HALF_STROKE_M
                } * self.weight
                    * 1000.0;
                let (xm, ym) = (x * 1000.0, y * 1000.0);
                strokes.iter().any(|s| distance_mm(s, xm, ym) <= half)
            }
        }
    }

    /// Half extent of the inked box, metres (x, y).
    pub fn half_extent_m(&self) -> (f64, f64) {
        match self.style {
            StickerStyle::Glyph => (
                GLYPH_CELL_M * glyphs::GLYPH_W as f64 / 2.0,
                GLYPH_CELL_M * glyphs::GLYPH_H as f64 / 2.0,
            ),
            StickerStyle::Match => (MATCH_HALF_W_M, MATCH_HALF_H_M),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sticker rasterised on a 2 mm grid over its box, row-major.
    fn raster(s: &Sticker, label: u8) -> Vec<bool> {
        let mut v = Vec::new();
        for j in -24..=24 {
            for i in -17..=17 {
                v.push(s.inked(label, f64::from(i) * 0.002, f64::from(j) * 0.002));
            }
        }
        v
    }

    #[test]
    fn every_match_sticker_is_inked_and_distinct_from_the_others() {
        let s = Sticker::default();
        let all: Vec<_> = (1..=8).map(|l| raster(&s, l)).collect();
        for (i, a) in all.iter().enumerate() {
            let ink = a.iter().filter(|&&b| b).count() as f64 / a.len() as f64;
            assert!((0.08..0.55).contains(&ink), "label {}: ink {ink}", i + 1);
            for (j, b) in all.iter().enumerate().skip(i + 1) {
                let differ = a.iter().zip(b).filter(|(x, y)| x != y).count();
                assert!(differ > a.len() / 10, "labels {} and {}", i + 1, j + 1);
            }
        }
        assert!(!s.inked(0, 0.0, 0.0) && !s.inked(9, 0.0, 0.0));
    }

    #[test]
    fn the_match_numeral_fills_its_box_and_stays_inside_it() {
        let s = Sticker::default();
        // The 1's stem runs from the top to the bottom of the box.
        assert!(s.inked(1, 0.004, -0.044) && s.inked(1, 0.004, 0.044));
        // Nothing beyond the printed box, however heavy the stroke.
        let heavy = Sticker { weight: 1.5, ..s };
        for l in 1..=8 {
            assert!(!heavy.inked(l, 0.034, 0.0) && !heavy.inked(l, 0.0, 0.048));
        }
        // A heavier stroke inks more.
        let ink = |s: &Sticker| raster(s, 3).iter().filter(|&&b| b).count();
        assert!(ink(&heavy) > ink(&s) + ink(&s) / 5);
    }

    #[test]
    fn the_glyph_style_paints_the_bitmap_glyphs() {
        let s = Sticker {
            style: StickerStyle::Glyph,
            weight: 1.0,
        };
        // Glyph "1": the middle column's top cell is inked, the left column's is not.
        assert!(s.inked(1, 0.0, -0.03));
        assert!(!s.inked(1, -0.02, -0.03));
        assert!(!s.inked(1, 0.03, 0.0));
    }

    #[test]
    fn an_arc_is_measured_from_its_circle_within_its_angles_and_from_its_ends_outside() {
        let top = Arc(0.0, 0.0, 10.0, -180.0, 0.0);
        assert!((distance_mm(&top, 0.0, -10.0)).abs() < 1e-9);
        assert!((distance_mm(&top, 0.0, -12.0) - 2.0).abs() < 1e-9);
        // Below the centre is outside the upper half arc: the nearest end is 10 mm away.
        assert!((distance_mm(&top, 0.0, 0.0) - 10.0).abs() < 1e-9);
        assert!((distance_mm(&top, 0.0, 10.0) - 200f64.sqrt()).abs() < 1e-9);
    }
}
