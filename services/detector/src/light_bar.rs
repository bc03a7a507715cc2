//! Light bars: the two glowing strips at the left and right edge of an armor plate.
//!
//! All coordinates are image pixels (x right, y down, origin at the centre of the top-left
//! pixel, i.e. OpenCV's convention). A bar is found as a bright blob of the enemy colour channel
//! whose shape is a long, near-vertical strip and whose pixels are clearly more of the enemy
//! colour than of the other team's colour (which rejects the white number sticker).

use hawkeye_shared::config::DetectorConfig;
use hawkeye_shared::messages::ArmorColor;
use opencv::core::{self, Mat, Point, Vector};
use opencv::imgproc;
use opencv::prelude::*;

/// Byte offset of the blue, red channel in a BGR8 pixel.
const BLUE: usize = 0;
const RED: usize = 2;

/// One light bar in the image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightBar {
    /// Upper end point of the bar's centre line (smaller y), pixels.
    pub top: [f32; 2],
    /// Lower end point of the bar's centre line (larger y), pixels.
    pub bottom: [f32; 2],
    /// Centre of the bar, pixels.
    pub center: [f32; 2],
    /// Distance from `top` to `bottom`, pixels (the blob's extent along its axis, whole
    /// pixels included).
    pub length: f32,
    /// Extent across the bar, pixels.
    pub width: f32,
    /// Signed angle of the bar's axis from vertical, degrees; positive when the top leans to the
    /// right (towards +x).
    pub tilt_deg: f32,
    /// Colour of the bar's light.
    pub color: ArmorColor,
}

impl LightBar {
    /// Builds a bar from its two end points (in any order) and its width, pixels.
    pub fn from_end_points(a: [f32; 2], b: [f32; 2], width: f32, color: ArmorColor) -> Self {
        let (top, bottom) = if a[1] <= b[1] { (a, b) } else { (b, a) };
        let dx = top[0] - bottom[0];
        let dy = bottom[1] - top[1];
        LightBar {
            top,
            bottom,
            center: [(top[0] + bottom[0]) * 0.5, (top[1] + bottom[1]) * 0.5],
            length: (dx * dx + dy * dy).sqrt(),
            width,
            tilt_deg: dx.atan2(dy).to_degrees(),
            color,
        }
    }
}

/// The image channel that carries a team's light (BGR8 byte offset).
pub fn channel_of(color: ArmorColor) -> usize {
    match color {
        ArmorColor::Red => RED,
        ArmorColor::Blue => BLUE,
    }
}

/// Finds light bars; owns the scratch images so that no frame-sized buffer is allocated per
/// frame once the first frame of a size has been seen.
pub struct LightBarFinder {
    channel: Mat,
    binary: Mat,
    contours: Vector<Vector<Point>>,
    spans: Vec<(i32, i32)>,
}

impl Default for LightBarFinder {
    fn default() -> Self {
        Self::new()
    }
}

impl LightBarFinder {
    /// A finder with empty scratch images.
    pub fn new() -> Self {
        LightBarFinder {
            channel: Mat::default(),
            binary: Mat::default(),
            contours: Vector::new(),
            spans: Vec::new(),
        }
    }

    /// The enemy colour channel of the last frame (8-bit, one channel, frame size); the number
    /// classifier reads the sticker from it.
    pub fn enemy_channel(&self) -> &Mat {
        &self.channel
    }

    /// Finds the light bars of colour `enemy` in a BGR8 frame.
    ///
    /// `frame` is the frame as a Mat and `bytes`/`stride` the same pixels as bytes (row `y`
    /// starts at `y * stride`); the shape and colour tests read the bytes directly. Bars are
    /// appended to `out` after clearing it.
    ///
    /// Shape: the blob's pixels (set pixels of the thresholded channel inside the contour's
    /// row spans) are reduced to their centroid and covariance; the major axis is the bar's
    /// axis, and length and width are `sqrt(12 λ + 1)` of the two eigenvalues λ (the extent
    /// of a uniform strip of whole pixels with that variance). Unlike a bounding rectangle,
    /// this is not lengthened by the slanted ends of a bar seen at an angle.
    pub fn find(
        &mut self,
        frame: &impl core::ToInputArray,
        bytes: &[u8],
        stride: usize,
        enemy: ArmorColor,
        cfg: &DetectorConfig,
        out: &mut Vec<LightBar>,
    ) -> opencv::Result<()> {
        out.clear();
        core::extract_channel(frame, &mut self.channel, channel_of(enemy) as i32)?;
        imgproc::threshold(
            &self.channel,
            &mut self.binary,
            f64::from(cfg.binary_threshold),
            255.0,
            imgproc::THRESH_BINARY,
        )?;
        imgproc::find_contours(
            &self.binary,
            &mut self.contours,
            imgproc::RETR_EXTERNAL,
            imgproc::CHAIN_APPROX_NONE,
            Point::new(0, 0),
        )?;
        let binary = self.binary.data_bytes()?;
        let cols = self.binary.cols() as usize;
        for contour in self.contours.iter() {
            // A contour of fewer points cannot enclose min_light_area_px of a plausible bar.
            if contour.len() < 4 {
                continue;
            }
            if imgproc::contour_area(&contour, false)? < cfg.min_light_area_px {
                continue;
            }
            row_spans(&contour, &mut self.spans);
            let Some(stats) = BlobStats::measure(bytes, stride, binary, cols, &self.spans) else {
                continue;
            };
            let color = if stats.color_difference >= cfg.color_margin {
                ArmorColor::Red
            } else if -stats.color_difference >= cfg.color_margin {
                ArmorColor::Blue
            } else {
                continue; // white or grey: number sticker, reflections
            };
            if color != enemy {
                continue;
            }
            if let Some(bar) = stats.bar(color, cfg) {
                out.push(bar);
            }
        }
        Ok(())
    }
}

/// Fills `spans` with the row extents of a contour: `spans[0]` is (top row, row count), then
/// one (min x, max x) of the contour's points per row from the top. For the convex blobs a bar
/// makes, the blob is exactly the set pixels within these spans (neighbouring blobs that share
/// the bounding box are left out).
fn row_spans(contour: &Vector<Point>, spans: &mut Vec<(i32, i32)>) {
    spans.clear();
    let (mut top, mut bottom) = (i32::MAX, i32::MIN);
    for p in contour.iter() {
        top = top.min(p.y);
        bottom = bottom.max(p.y);
    }
    if top > bottom {
        return;
    }
    let rows = (bottom - top + 1) as usize;
    spans.push((top, rows as i32));
    spans.resize(rows + 1, (i32::MAX, i32::MIN));
    for p in contour.iter() {
        let s = &mut spans[(p.y - top) as usize + 1];
        s.0 = s.0.min(p.x);
        s.1 = s.1.max(p.x);
    }
}

/// Pixel statistics of one blob.
struct BlobStats {
    n: f64,
    mean: [f64; 2],
    /// Covariance xx, yy, xy, pixels².
    cov: [f64; 3],
    /// Mean (red − blue) over the blob, 0–255 units: positive for red light, negative for
    /// blue, near 0 for white.
    color_difference: f64,
}

impl BlobStats {
    /// Statistics of the set pixels of `binary` (row length `cols`) within `spans` (see
    /// [`row_spans`]), reading colours from the BGR8 `bgr` (row `stride` bytes).
    fn measure(
        bgr: &[u8],
        stride: usize,
        binary: &[u8],
        cols: usize,
        spans: &[(i32, i32)],
    ) -> Option<Self> {
        let (&(top, _), rows) = spans.split_first()?;
        let (mut n, mut sx, mut sy, mut sxx, mut syy, mut sxy, mut sd) =
            (0i64, 0i64, 0i64, 0i64, 0i64, 0i64, 0i64);
        for (i, &(x0, x1)) in rows.iter().enumerate() {
            let y = top as i64 + i as i64;
            if x0 > x1 || x0 < 0 || y < 0 {
                continue;
            }
            let (x0u, x1u, yu) = (x0 as usize, x1 as usize + 1, y as usize);
            let (Some(mask), Some(row)) = (
                binary.get(yu * cols + x0u..yu * cols + x1u),
                bgr.get(yu * stride + x0u * 3..yu * stride + x1u * 3),
            ) else {
                continue;
            };
            for (k, (m, px)) in mask.iter().zip(row.chunks_exact(3)).enumerate() {
                if *m != 0 {
                    let x = x0 as i64 + k as i64;
                    n += 1;
                    sx += x;
                    sy += y;
                    sxx += x * x;
                    syy += y * y;
                    sxy += x * y;
                    sd += i64::from(px[RED]) - i64::from(px[BLUE]);
                }
            }
        }
        if n < 2 {
            return None;
        }
        let nf = n as f64;
        let mean = [sx as f64 / nf, sy as f64 / nf];
        let cov = [
            sxx as f64 / nf - mean[0] * mean[0],
            syy as f64 / nf - mean[1] * mean[1],
            sxy as f64 / nf - mean[0] * mean[1],
        ];
        Some(BlobStats {
            n: nf,
            mean,
            cov,
            color_difference: sd as f64 / nf,
        })
    }

    /// The bar this blob is, if its shape passes the ratio and tilt tests.
    fn bar(&self, color: ArmorColor, cfg: &DetectorConfig) -> Option<LightBar> {
        let [a, b, c] = self.cov;
        let half_trace = 0.5 * (a + b);
        let disc = (0.25 * (a - b) * (a - b) + c * c).sqrt();
        let major = half_trace + disc;
        let minor = (half_trace - disc).max(0.0);
        // Major-axis direction: eigenvector of [[a, c], [c, b]] for `major`.
        let (dx, dy) = if c.abs() > 1e-12 {
            (major - b, c)
        } else if a >= b {
            (1.0, 0.0)
        } else {
            (0.0, 1.0)
        };
        let norm = dx.hypot(dy);
        if norm <= 0.0 || self.n < 2.0 {
            return None;
        }
        let length = (12.0 * major + 1.0).sqrt();
        let width = (12.0 * minor + 1.0).sqrt();
        let ratio = length / width;
        if ratio < cfg.light_ratio[0] || ratio > cfg.light_ratio[1] {
            return None;
        }
        let (mut ux, mut uy) = (dx / norm, dy / norm);
        if uy > 0.0 {
            (ux, uy) = (-ux, -uy); // point upwards (towards smaller y)
        }
        let h = 0.5 * length;
        let [mx, my] = self.mean;
        let bar = LightBar::from_end_points(
            [(mx + ux * h) as f32, (my + uy * h) as f32],
            [(mx - ux * h) as f32, (my - uy * h) as f32],
            width as f32,
            color,
        );
        if f64::from(bar.tilt_deg.abs()) > cfg.max_light_tilt_deg {
            return None;
        }
        Some(bar)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Scalar, CV_8UC3};

    fn frame_with(rects: &[(core::Rect, Scalar)]) -> Mat {
        let mut m = Mat::new_rows_cols_with_default(200, 300, CV_8UC3, Scalar::all(24.0)).unwrap();
        for (r, c) in rects {
            imgproc::rectangle(&mut m, *r, *c, -1, imgproc::LINE_8, 0).unwrap();
        }
        m
    }

    fn find(m: &Mat, enemy: ArmorColor) -> Vec<LightBar> {
        let mut f = LightBarFinder::new();
        let mut out = Vec::new();
        let bytes = m.data_bytes().unwrap();
        f.find(m, bytes, 900, enemy, &DetectorConfig::default(), &mut out)
            .unwrap();
        out
    }

    const RED_CORE: Scalar = Scalar::new(150.0, 150.0, 255.0, 0.0);
    const WHITE: Scalar = Scalar::new(200.0, 200.0, 200.0, 0.0);

    #[test]
    fn a_red_strip_is_one_vertical_bar_with_its_end_points() {
        // Pixels x 100..=105, y 50..=79: 6 wide, 30 long.
        let m = frame_with(&[(core::Rect::new(100, 50, 6, 30), RED_CORE)]);
        let bars = find(&m, ArmorColor::Red);
        assert_eq!(bars.len(), 1, "{bars:?}");
        let b = bars[0];
        assert!((b.length - 30.0).abs() < 0.6, "{b:?}");
        assert!((b.width - 6.0).abs() < 0.6, "{b:?}");
        assert!(b.tilt_deg.abs() < 1.0, "{b:?}");
        assert!((b.top[1] - 49.5).abs() < 0.6 && (b.bottom[1] - 79.5).abs() < 0.6);
        assert!((b.center[0] - 102.5).abs() < 0.6);
        assert_eq!(b.color, ArmorColor::Red);
    }

    #[test]
    fn white_strips_and_wrong_colour_are_not_bars() {
        let m = frame_with(&[
            (core::Rect::new(100, 50, 6, 30), WHITE),
            (core::Rect::new(200, 50, 6, 30), RED_CORE),
        ]);
        assert!(find(&m, ArmorColor::Blue).is_empty());
        let bars = find(&m, ArmorColor::Red);
        assert_eq!(bars.len(), 1);
        assert!((bars[0].center[0] - 202.5).abs() < 0.6);
    }

    #[test]
    fn squares_lying_strips_and_specks_are_rejected() {
        let m = frame_with(&[
            (core::Rect::new(20, 20, 20, 20), RED_CORE),  // ratio 1
            (core::Rect::new(100, 100, 40, 6), RED_CORE), // horizontal
            (core::Rect::new(200, 150, 2, 3), RED_CORE),  // too small
        ]);
        assert!(find(&m, ArmorColor::Red).is_empty());
    }

    #[test]
    fn tilt_sign_follows_the_top_end() {
        let b = LightBar::from_end_points([10.0, 0.0], [0.0, 10.0], 2.0, ArmorColor::Red);
        assert!((b.tilt_deg - 45.0).abs() < 1e-4, "{b:?}");
        assert_eq!(b.top, [10.0, 0.0]);
        let b = LightBar::from_end_points([0.0, 10.0], [10.0, 20.0], 2.0, ArmorColor::Red);
        assert!((b.tilt_deg + 45.0).abs() < 1e-4, "{b:?}");
    }
}
