//! Debayering: a Bayer mosaic into BGR8, OpenCV's bilinear demosaicing ([`debayer_rggb`] for
//! RG8, [`bayer_code`] for every layout) with red and blue then re-estimated from green
//! ([`refine_red_blue`]), so that a light bar's thresholded end does not move with where it
//! falls on the mosaic. The four 8-bit layouts are named by their top-left 2×2 cell, as GenICam
//! names them: RG8 (R G / G B), BG8 (B G / G R), GR8 (G R / B G), GB8 (G B / R G).

use crate::error::DetectError;
use crate::frame::FrameView;
use hawkeye_shared::messages::PixelFormat;
use opencv::core::Mat;
use opencv::imgproc;
use opencv::prelude::*;

/// OpenCV's colour-conversion code for a sensor whose mosaic is R G on even rows and G B on odd
/// rows (RGGB from the top-left pixel). OpenCV names its Bayer codes after the second and third
/// pixels of the second row, so this is `COLOR_BayerBG2BGR` (newer headers alias it
/// `COLOR_BayerRGGB2BGR`), not `COLOR_BayerRG2BGR`, which swaps red and blue.
pub const DEBAYER_RGGB: i32 = imgproc::COLOR_BayerBG2BGR;

/// OpenCV's colour-conversion code into BGR for each Bayer layout (OpenCV names its codes after
/// the second and third pixels of the second row, see [`DEBAYER_RGGB`]); `None` for a layout
/// that is no mosaic.
pub fn bayer_code(format: PixelFormat) -> Option<i32> {
    match format {
        PixelFormat::BayerRg8 => Some(imgproc::COLOR_BayerBG2BGR),
        PixelFormat::BayerBg8 => Some(imgproc::COLOR_BayerRG2BGR),
        PixelFormat::BayerGr8 => Some(imgproc::COLOR_BayerGB2BGR),
        PixelFormat::BayerGb8 => Some(imgproc::COLOR_BayerGR2BGR),
        PixelFormat::Bgr8 | PixelFormat::Mono8 => None,
    }
}

/// Where a Bayer layout samples red and blue: (row parity, column parity) of each; `None` for a
/// layout that is no mosaic.
pub fn red_blue_sites(format: PixelFormat) -> Option<((usize, usize), (usize, usize))> {
    match format {
        PixelFormat::BayerRg8 => Some(((0, 0), (1, 1))),
        PixelFormat::BayerBg8 => Some(((1, 1), (0, 0))),
        PixelFormat::BayerGr8 => Some(((0, 1), (1, 0))),
        PixelFormat::BayerGb8 => Some(((1, 0), (0, 1))),
        PixelFormat::Bgr8 | PixelFormat::Mono8 => None,
    }
}

/// Debayers an 8-bit RGGB mosaic (`CV_8UC1`) into a BGR8 image (OpenCV's bilinear
/// demosaicing), reusing `bgr`'s buffer when it already has the size.
pub fn debayer_rggb(raw: &impl opencv::core::ToInputArray, bgr: &mut Mat) -> opencv::Result<()> {
    imgproc::cvt_color(raw, bgr, DEBAYER_RGGB, 0)
}

/// Re-estimates red and blue of a bilinearly debayered RGGB frame (`bgr`: tight BGR8 rows of
/// `width` pixels) where the sensor did not sample them, assuming constant hue: the channel is
/// the pixel's green plus the mean (channel − green) of the sites bilinear interpolation used
/// ("smooth hue transition" demosaicing on top of OpenCV's green).
///
/// Red and blue are sampled every second row and column only, so bilinear interpolation moves
/// a light bar's thresholded end by up to a pixel depending on where it falls on the mosaic,
/// and gives white strokes (the number sticker) coloured fringes that can pass for a light
/// bar. A bar's core and halo differ in brightness but hardly in hue, and green, sampled
/// twice as densely, puts the end back within a few tenths of a pixel and the fringes out.
///
/// Only rows that can hold a value of at least `floor` afterwards are processed: a row whose
/// mosaic neighbourhood (`raw`, rows of `raw_stride` bytes, two rows either side) stays below
/// `floor / 2` cannot (the new value is at most twice the largest sample), and keeps OpenCV's
/// values, as do sampled sites and the one-pixel border.
pub fn refine_red_blue(
    bgr: &mut [u8],
    width: usize,
    height: usize,
    raw: &[u8],
    raw_stride: usize,
    floor: u8,
) {
    refine_red_blue_at(bgr, width, height, raw, raw_stride, floor, (0, 0), (1, 1));
}

/// [`refine_red_blue`] for a mosaic whose red and blue sites are at the (row parity, column
/// parity) `red` and `blue` (see [`red_blue_sites`]).
#[allow(clippy::too_many_arguments)]
pub fn refine_red_blue_at(
    bgr: &mut [u8],
    width: usize,
    height: usize,
    raw: &[u8],
    raw_stride: usize,
    floor: u8,
    red: (usize, usize),
    blue: (usize, usize),
) {
    if width < 4 || height < 4 || bgr.len() < width * height * 3 {
        return;
    }
    let row_max: Vec<u8> = (0..height)
        .map(|y| {
            raw.get(y * raw_stride..y * raw_stride + width)
                .map_or(u8::MAX, |r| r.iter().copied().max().unwrap_or(0))
        })
        .collect();
    let busy: Vec<bool> = (0..height)
        .map(|y| {
            let lo = y.saturating_sub(2);
            let hi = (y + 3).min(height);
            let m = row_max[lo..hi].iter().copied().max().unwrap_or(0);
            u16::from(m) * 2 >= u16::from(floor)
        })
        .collect();
    // BGR byte of each channel and the parity of its sites (row, column).
    refine_channel(bgr, width, height, &busy, 2, red);
    refine_channel(bgr, width, height, &busy, 0, blue);
}

/// [`refine_red_blue`] for one channel (`ch`: BGR byte) sampled where (row parity, column
/// parity) is `(site_row, site)`, on the rows marked `busy`.
fn refine_channel(
    bgr: &mut [u8],
    width: usize,
    height: usize,
    busy: &[bool],
    ch: usize,
    (site_row, site): (usize, usize),
) {
    const G: usize = 1;
    let row = width * 3;
    // (channel − green) of every pixel of a row; only the sites' values are used.
    let diffs = |line: &[u8], out: &mut Vec<i16>| {
        out.clear();
        out.extend(
            line.chunks_exact(3)
                .map(|p| i16::from(p[ch]) - i16::from(p[G])),
        );
    };
    let (mut up, mut down) = (Vec::with_capacity(width), Vec::with_capacity(width));
    let first = 1 + site; // first non-site column of a site row
    for y in 1..height - 1 {
        if !busy[y] {
            continue;
        }
        if y & 1 == site_row {
            // A site row: the non-site columns between two sites.
            let line = &mut bgr[y * row..(y + 1) * row];
            diffs(line, &mut up);
            for x in (first..width - 1).step_by(2) {
                let d = (i32::from(up[x - 1]) + i32::from(up[x + 1])) / 2;
                let p = &mut line[x * 3..x * 3 + 3];
                p[ch] = (i32::from(p[G]) + d).clamp(0, 255) as u8;
            }
        } else {
            // Rows y ± 1 are site rows; only their (unchanged) sites are read.
            diffs(&bgr[(y - 1) * row..y * row], &mut up);
            diffs(&bgr[(y + 1) * row..(y + 2) * row], &mut down);
            let line = &mut bgr[y * row..(y + 1) * row];
            for x in 1..width - 1 {
                let d = if x & 1 == site {
                    (i32::from(up[x]) + i32::from(down[x])) / 2
                } else {
                    (i32::from(up[x - 1])
                        + i32::from(up[x + 1])
                        + i32::from(down[x - 1])
                        + i32::from(down[x + 1]))
                        / 4
                };
                let p = &mut line[x * 3..x * 3 + 3];
                p[ch] = (i32::from(p[G]) + d).clamp(0, 255) as u8;
            }
        }
    }
}

/// The frame's bytes read as the Bayer mosaic `frame.format` names (`frame.width` ×
/// `frame.height`, rows every `frame.stride` bytes) debayered into `bgr` ([`bayer_code`]) and
/// its red/blue refined near pixels brighter than `floor` ([`refine_red_blue_at`]); the buffer
/// must match the geometry.
pub(crate) fn debayer_refined(
    frame: FrameView<'_>,
    floor: u8,
    bgr: &mut Mat,
) -> Result<(), DetectError> {
    let (Some(code), Some((red, blue))) = (bayer_code(frame.format), red_blue_sites(frame.format))
    else {
        return Err(DetectError::UnsupportedFormat(frame.format));
    };
    // One byte per pixel: the mosaic as a CV_8UC1 Mat over the caller's bytes.
    let raw = FrameView {
        format: PixelFormat::BayerRg8,
        ..frame
    }
    .mat()?;
    imgproc::cvt_color(&raw, bgr, code, 0)?;
    let bytes = bgr.data_bytes_mut()?;
    refine_red_blue_at(
        bytes,
        frame.width as usize,
        frame.height as usize,
        frame.data,
        frame.stride as usize,
        floor,
        red,
        blue,
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth colour scene (BGR8, `w` × `h`): a hue that changes slowly across the frame,
    /// so bilinear demosaicing recovers it to within a few levels.
    fn scene(w: usize, h: usize) -> Vec<u8> {
        let mut bgr = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                let p = &mut bgr[(y * w + x) * 3..][..3];
                p[0] = (40 + x / 4) as u8; // blue
                p[1] = (110 + y / 4) as u8; // green
                p[2] = (220 - x / 8) as u8; // red
            }
        }
        bgr
    }

    /// The mosaic a sensor with red at `red` and blue at `blue` (row, column parities) records
    /// of `bgr`.
    fn mosaic(
        bgr: &[u8],
        w: usize,
        h: usize,
        red: (usize, usize),
        blue: (usize, usize),
    ) -> Vec<u8> {
        let mut raw = vec![0u8; w * h];
        for y in 0..h {
            for x in 0..w {
                let ch = match (y & 1, x & 1) {
                    s if s == red => 2,
                    s if s == blue => 0,
                    _ => 1,
                };
                raw[y * w + x] = bgr[(y * w + x) * 3 + ch];
            }
        }
        raw
    }

    /// Debayers `layout`'s mosaic of the scene and returns the largest channel error inside a
    /// 2-pixel border.
    fn round_trip_error(layout: PixelFormat) -> u8 {
        let (w, h) = (64, 48);
        let truth = scene(w, h);
        let (red, blue) = red_blue_sites(layout).unwrap();
        let raw = mosaic(&truth, w, h, red, blue);
        let frame = FrameView::new(&raw, w as u32, h as u32, w as u32, layout);
        let mut bgr = Mat::default();
        debayer_refined(frame, 0, &mut bgr).unwrap();
        let got = bgr.data_bytes().unwrap();
        let mut worst = 0u8;
        for y in 2..h - 2 {
            for x in 2..w - 2 {
                for c in 0..3 {
                    let i = (y * w + x) * 3 + c;
                    worst = worst.max(got[i].abs_diff(truth[i]));
                }
            }
        }
        worst
    }

    #[test]
    fn a_bayer_rg8_mosaic_is_debayered_into_its_own_colours() {
        assert!(round_trip_error(PixelFormat::BayerRg8) <= 3);
    }

    #[test]
    fn a_bayer_bg8_mosaic_is_debayered_into_its_own_colours() {
        assert!(round_trip_error(PixelFormat::BayerBg8) <= 3);
    }

    #[test]
    fn a_bayer_gr8_mosaic_is_debayered_into_its_own_colours() {
        assert!(round_trip_error(PixelFormat::BayerGr8) <= 3);
    }

    #[test]
    fn a_bayer_gb8_mosaic_is_debayered_into_its_own_colours() {
        assert!(round_trip_error(PixelFormat::BayerGb8) <= 3);
    }

    #[test]
    fn a_mosaic_read_as_the_wrong_layout_swaps_its_colours() {
        // The check above is sharp: reading a BG8 mosaic as RG8 puts red where blue was.
        let (w, h) = (64, 48);
        let truth = scene(w, h);
        let raw = mosaic(&truth, w, h, (1, 1), (0, 0));
        let frame = FrameView::new(&raw, w as u32, h as u32, w as u32, PixelFormat::BayerRg8);
        let mut bgr = Mat::default();
        debayer_refined(frame, 0, &mut bgr).unwrap();
        let got = bgr.data_bytes().unwrap();
        let i = ((h / 2) * w + w / 2) * 3;
        assert!(
            got[i].abs_diff(truth[i]) > 100,
            "{} vs {}",
            got[i],
            truth[i]
        );
    }

    #[test]
    fn only_mosaics_have_a_debayer_code() {
        assert_eq!(bayer_code(PixelFormat::BayerRg8), Some(DEBAYER_RGGB));
        assert_eq!(bayer_code(PixelFormat::Bgr8), None);
        assert_eq!(bayer_code(PixelFormat::Mono8), None);
    }
}
