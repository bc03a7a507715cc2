//! Debayering: a Bayer RG8 mosaic (R G on even rows, G B on odd rows) into BGR8, OpenCV's
//! bilinear demosaicing ([`debayer_rggb`]) with red and blue then re-estimated from green
//! ([`refine_red_blue`]), so that a light bar's thresholded end does not move with where it
//! falls on the mosaic.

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
    // BGR byte of each channel and the parity of its sites (row and column): R G / G B.
    refine_channel(bgr, width, height, &busy, 2, 0);
    refine_channel(bgr, width, height, &busy, 0, 1);
}

/// [`refine_red_blue`] for one channel (`ch`: BGR byte) sampled where row and column parity
/// are both `site`, on the rows marked `busy`.
fn refine_channel(
    bgr: &mut [u8],
    width: usize,
    height: usize,
    busy: &[bool],
    ch: usize,
    site: usize,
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
        if y & 1 == site {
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

/// The frame's bytes read as a Bayer RG8 mosaic (`frame.width` × `frame.height`, rows every
/// `frame.stride` bytes) debayered into `bgr` ([`debayer_rggb`]) and its red/blue refined near
/// pixels brighter than `floor` ([`refine_red_blue`]); the buffer must match the geometry.
pub(crate) fn debayer_refined(
    frame: FrameView<'_>,
    floor: u8,
    bgr: &mut Mat,
) -> Result<(), DetectError> {
    let raw = FrameView {
        format: PixelFormat::BayerRg8,
        ..frame
    }
    .mat()?;
    debayer_rggb(&raw, bgr)?;
    let bytes = bgr.data_bytes_mut()?;
    refine_red_blue(
        bytes,
        frame.width as usize,
        frame.height as usize,
        frame.data,
        frame.stride as usize,
        floor,
    );
    Ok(())
}
