//! A camera frame as the detector reads it: the caller's bytes (e.g. iceoryx2 shared memory)
//! with their geometry and pixel layout ([`FrameView`]), wrapped as an OpenCV `Mat` without
//! copying ([`FrameView::mat`]).

use crate::error::DetectError;
use hawkeye_shared::messages::PixelFormat;
use opencv::boxed_ref::BoxedRef;
use opencv::core::{Mat, CV_8UC1, CV_8UC3};
use std::ffi::c_void;

/// One frame in the caller's memory: `height` rows of `width` pixels, each row starting
/// `stride` bytes after the previous one (rows may be padded), laid out as `format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameView<'a> {
    /// The frame's bytes; [`FrameView::mat`] requires exactly `height * stride` of them.
    pub data: &'a [u8],
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Bytes from the start of one row to the start of the next.
    pub stride: u32,
    /// Pixel layout.
    pub format: PixelFormat,
}

impl<'a> FrameView<'a> {
    /// A frame of `format` pixels, `width` × `height`, rows every `stride` bytes of `data`.
    pub fn new(data: &'a [u8], width: u32, height: u32, stride: u32, format: PixelFormat) -> Self {
        FrameView {
            data,
            width,
            height,
            stride,
            format,
        }
    }

    /// A BGR8 frame (3 bytes per pixel, blue green red), `width` × `height`, rows every
    /// `stride` bytes of `data`.
    pub fn bgr8(data: &'a [u8], width: u32, height: u32, stride: u32) -> Self {
        Self::new(data, width, height, stride, PixelFormat::Bgr8)
    }

    /// The frame as a BGR8 (`CV_8UC3`) or Bayer (`CV_8UC1`) Mat that reads the caller's bytes
    /// in place; an error unless the geometry is usable and `data` holds exactly
    /// `height * stride` bytes.
    pub fn mat(&self) -> Result<BoxedRef<'a, Mat>, DetectError> {
        let FrameView {
            data,
            width,
            height,
            stride,
            format,
        } = *self;
        let bad_size = DetectError::BadSize { width, height };
        if width == 0 || height == 0 || width > i32::MAX as u32 / 3 || height > i32::MAX as u32 {
            return Err(bad_size);
        }
        let (bpp, typ) = match format {
            PixelFormat::Bgr8 => (3, CV_8UC3),
            PixelFormat::BayerRg8
            | PixelFormat::BayerBg8
            | PixelFormat::BayerGr8
            | PixelFormat::BayerGb8 => (1, CV_8UC1),
            PixelFormat::Mono8 => return Err(DetectError::UnsupportedFormat(format)),
        };
        let row = u64::from(width) * bpp;
        if u64::from(stride) < row {
            return Err(DetectError::BadStride { stride, width, row });
        }
        let expected = u64::from(stride) * u64::from(height);
        if data.len() as u64 != expected {
            return Err(DetectError::BufferSize {
                len: data.len(),
                expected,
                width,
                height,
                stride,
            });
        }
        // SAFETY: the Mat header points into `data`, which holds exactly `height` rows of
        // `stride` bytes (checked above), each with at least `width * bpp` bytes of pixels, so
        // every pixel OpenCV can address through it lies inside the slice. The Mat does not own
        // or free the memory, and the returned BoxedRef borrows `data` (lifetime `'a`) for its
        // whole life, so the data outlives the Mat. OpenCV only reads through it (it is passed
        // only as an input array); the `*mut` is what the C++ constructor's signature demands.
        let m = unsafe {
            Mat::new_rows_cols_with_data_unsafe(
                height as i32,
                width as i32,
                typ,
                data.as_ptr().cast::<c_void>().cast_mut(),
                stride as usize,
            )
        }?;
        Ok(BoxedRef::from(m))
    }
}
