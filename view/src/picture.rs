//! The camera image as the page shows it: shrunk by a whole factor straight out of the shared
//! frame (box-averaged, so one pass reads the frame once and the sample is held briefly), the
//! Bayer mosaics turned to colour on the way (each 2×2 cell gives one BGR pixel, which a
//! downscale needs anyway), then JPEG-encoded.

use hawkeye_shared::messages::{FrameHeader, PixelFormat};

/// A frame the view cannot show.
#[derive(Debug, thiserror::Error)]
pub enum PictureError {
    /// The header names a pixel format this build does not know.
    #[error("frame {seq}: unknown pixel format {format}")]
    Format {
        /// Frame sequence number.
        seq: u64,
        /// The header's value.
        format: u32,
    },
    /// The header and the payload disagree.
    #[error("frame {seq}: {width}x{height} stride {stride} does not fit {len} payload bytes")]
    Layout {
        /// Frame sequence number.
        seq: u64,
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// Row length, bytes.
        stride: u32,
        /// Payload length, bytes.
        len: usize,
    },
    /// The JPEG encoder refused the image.
    #[error("frame {seq}: JPEG encoding failed: {reason}")]
    Jpeg {
        /// Frame sequence number.
        seq: u64,
        /// The encoder's words.
        reason: String,
    },
}

/// A shrunk image: BGR (3 bytes a pixel) or grey (1 byte), rows packed.
#[derive(Debug, Clone, PartialEq)]
pub struct Shrunk {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// 3 for BGR, 1 for grey.
    pub channels: usize,
    /// Full-resolution pixels per shrunk pixel along each axis.
    pub factor: usize,
    /// The pixels.
    pub data: Vec<u8>,
}

/// The smallest whole factor that brings `width` to at most `max_width`, even for a Bayer
/// mosaic (so every output pixel covers whole 2×2 colour cells).
pub fn shrink_factor(width: usize, max_width: usize, bayer: bool) -> usize {
    let k = width.div_ceil(max_width.max(1)).max(1);
    if bayer {
        k.div_ceil(2) * 2
    } else {
        k
    }
}

/// Offsets of red and blue within a 2×2 Bayer cell, `(row, col)`; green fills the other two.
fn bayer_layout(f: PixelFormat) -> Option<((usize, usize), (usize, usize))> {
    match f {
        PixelFormat::BayerRg8 => Some(((0, 0), (1, 1))),
        PixelFormat::BayerBg8 => Some(((1, 1), (0, 0))),
        PixelFormat::BayerGr8 => Some(((0, 1), (1, 0))),
        PixelFormat::BayerGb8 => Some(((1, 0), (0, 1))),
        PixelFormat::Bgr8 | PixelFormat::Mono8 => None,
    }
}

/// Shrinks a frame so it is at most `max_width` pixels wide.
///
/// # Errors
/// An unknown pixel format, or a payload smaller than the header says.
pub fn shrink(h: &FrameHeader, payload: &[u8], max_width: usize) -> Result<Shrunk, PictureError> {
    let format = PixelFormat::from_u32(h.pixel_format).ok_or(PictureError::Format {
        seq: h.seq,
        format: h.pixel_format,
    })?;
    let (w, ht, stride) = (h.width as usize, h.height as usize, h.stride as usize);
    let bpp = format.bytes_per_pixel() as usize;
    if w == 0 || ht == 0 || stride < w * bpp || payload.len() < stride * (ht - 1) + w * bpp {
        return Err(PictureError::Layout {
            seq: h.seq,
            width: h.width,
            height: h.height,
            stride: h.stride,
            len: payload.len(),
        });
    }
    let bayer = bayer_layout(format);
    let k = shrink_factor(w, max_width, bayer.is_some());
    let (ow, oh) = (w / k, ht / k);
    let channels = if format == PixelFormat::Mono8 { 1 } else { 3 };
    let mut data = vec![0u8; ow * oh * channels];
    let px = |y: usize, x: usize, c: usize| u32::from(payload[y * stride + x * bpp + c]);
    for oy in 0..oh {
        for ox in 0..ow {
            let (y0, x0) = (oy * k, ox * k);
            let out = &mut data[(oy * ow + ox) * channels..][..channels];
            match (format, bayer) {
                (PixelFormat::Mono8, _) => {
                    let mut s = 0;
                    for y in y0..y0 + k {
                        for x in x0..x0 + k {
                            s += px(y, x, 0);
                        }
                    }
                    out[0] = (s / (k * k) as u32) as u8;
                }
                (_, Some((r, b))) => {
                    let (mut sr, mut sg, mut sb) = (0, 0, 0);
                    for y in (y0..y0 + k).step_by(2) {
                        for x in (x0..x0 + k).step_by(2) {
                            for (dy, dx) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                                let v = px(y + dy, x + dx, 0);
                                if (dy, dx) == r {
                                    sr += v;
                                } else if (dy, dx) == b {
                                    sb += v;
                                } else {
                                    sg += v;
                                }
                            }
                        }
                    }
                    let cells = (k / 2 * (k / 2)) as u32;
                    out[0] = (sb / cells) as u8;
                    out[1] = (sg / (2 * cells)) as u8;
                    out[2] = (sr / cells) as u8;
                }
                _ => {
                    for (c, o) in out.iter_mut().enumerate() {
                        let mut s = 0;
                        for y in y0..y0 + k {
                            for x in x0..x0 + k {
                                s += px(y, x, c);
                            }
                        }
                        *o = (s / (k * k) as u32) as u8;
                    }
                }
            }
        }
    }
    Ok(Shrunk {
        width: ow,
        height: oh,
        channels,
        factor: k,
        data,
    })
}

/// JPEG of a shrunk image at `quality` (1–100).
///
/// # Errors
/// The encoder refuses the image (it is larger than 65535 pixels on a side).
pub fn jpeg(img: &Shrunk, quality: u8, seq: u64) -> Result<Vec<u8>, PictureError> {
    let err = |reason: String| PictureError::Jpeg { seq, reason };
    let (w, h) = (
        u16::try_from(img.width).map_err(|_| err(format!("{} pixels wide", img.width)))?,
        u16::try_from(img.height).map_err(|_| err(format!("{} pixels high", img.height)))?,
    );
    let color = if img.channels == 3 {
        jpeg_encoder::ColorType::Bgr
    } else {
        jpeg_encoder::ColorType::Luma
    };
    let mut out = Vec::with_capacity(img.data.len() / 8);
    jpeg_encoder::Encoder::new(&mut out, quality.clamp(1, 100))
        .encode(&img.data, w, h, color)
        .map_err(|e| err(e.to_string()))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(w: u32, h: u32, stride: u32, f: PixelFormat) -> FrameHeader {
        FrameHeader {
            seq: 7,
            width: w,
            height: h,
            stride,
            pixel_format: f as u32,
            ..FrameHeader::default()
        }
    }

    #[test]
    fn the_factor_brings_the_width_under_the_cap_and_is_even_for_a_mosaic() {
        assert_eq!(shrink_factor(1440, 720, false), 2);
        assert_eq!(shrink_factor(1440, 700, false), 3);
        assert_eq!(shrink_factor(1440, 700, true), 4);
        assert_eq!(shrink_factor(640, 720, false), 1);
        assert_eq!(shrink_factor(640, 720, true), 2);
    }

    #[test]
    fn each_bayer_layout_gives_its_red_and_blue_in_the_right_channels() {
        // A 4×4 mosaic of a uniform colour B=30, G=120, R=200, in each layout.
        for f in [
            PixelFormat::BayerRg8,
            PixelFormat::BayerBg8,
            PixelFormat::BayerGr8,
            PixelFormat::BayerGb8,
        ] {
            let (r, b) = bayer_layout(f).unwrap();
            let mut px = vec![0u8; 16];
            for y in 0..4 {
                for x in 0..4 {
                    let cell = (y % 2, x % 2);
                    px[y * 4 + x] = if cell == r {
                        200
                    } else if cell == b {
                        30
                    } else {
                        120
                    };
                }
            }
            let s = shrink(&header(4, 4, 4, f), &px, 2).unwrap();
            assert_eq!((s.width, s.height, s.channels, s.factor), (2, 2, 3, 2));
            assert!(
                s.data.chunks(3).all(|p| p == [30, 120, 200]),
                "{f:?}: {:?}",
                s.data
            );
        }
    }

    #[test]
    fn bgr_is_box_averaged_and_the_row_padding_is_skipped() {
        // 4×2 BGR with 2 padding bytes a row: the left 2×2 block averages to (10, 20, 30).
        let mut px = vec![255u8; 14 * 2];
        for y in 0..2 {
            for x in 0..4 {
                let v: [u8; 3] = if x < 2 {
                    [(x * 20) as u8, 20, (y * 60) as u8]
                } else {
                    [100, 100, 100]
                };
                px[y * 14 + x * 3..][..3].copy_from_slice(&v);
            }
        }
        let s = shrink(&header(4, 2, 14, PixelFormat::Bgr8), &px, 2).unwrap();
        assert_eq!((s.width, s.height, s.factor), (2, 1, 2));
        assert_eq!(s.data, [10, 20, 30, 100, 100, 100]);
        let j = jpeg(&s, 80, 7).unwrap();
        assert_eq!(&j[..2], &[0xFF, 0xD8], "a JPEG starts with SOI");
    }

    #[test]
    fn a_short_payload_or_an_unknown_format_is_refused_naming_the_frame() {
        let e = shrink(&header(8, 8, 8, PixelFormat::Mono8), &[0; 40], 4).unwrap_err();
        assert!(
            e.to_string().contains("frame 7") && e.to_string().contains("40"),
            "{e}"
        );
        let mut h = header(8, 8, 8, PixelFormat::Mono8);
        h.pixel_format = 99;
        let e = shrink(&h, &[0; 64], 4).unwrap_err();
        assert!(e.to_string().contains("unknown pixel format 99"), "{e}");
    }
}
