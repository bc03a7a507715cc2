//! The detector's error types: [`DetectorError`] when a detector is built (settings, models,
//! ONNX Runtime), [`DetectError`] when one frame is detected (its geometry, OpenCV, inference).

use crate::ort_runtime::OnnxLoadError;
use hawkeye_shared::messages::PixelFormat;

/// Error building a [`crate::Detector`] or a [`crate::RuneDetector`].
#[derive(Debug, thiserror::Error)]
pub enum DetectorError {
    /// A detector setting is out of range.
    #[error("invalid detector setting `{key}`: {message}")]
    InvalidConfig {
        /// Dotted configuration key.
        key: &'static str,
        /// What is wrong.
        message: String,
    },
    /// OpenCV refused to build a matrix.
    #[error("OpenCV error while setting up the detector: {0}")]
    OpenCv(#[from] opencv::Error),
    /// The ONNX number classifier cannot start (model or ONNX Runtime); a configuration error.
    #[error(transparent)]
    NumberModel(#[from] OnnxLoadError),
}

/// Error detecting armors (or the rune) in one frame.
#[derive(Debug, thiserror::Error)]
pub enum DetectError {
    /// The frame has no pixels or does not fit OpenCV's `i32` sizes.
    #[error("frame size {width}x{height} is not usable")]
    BadSize {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
    },
    /// The row stride is shorter than a row of pixels.
    #[error("stride {stride} bytes is shorter than a {width}-pixel row ({row} bytes)")]
    BadStride {
        /// Bytes per row given.
        stride: u32,
        /// Width, pixels.
        width: u32,
        /// Bytes one row of pixels needs.
        row: u64,
    },
    /// The buffer length does not equal `height * stride`.
    #[error(
        "frame buffer is {len} bytes but {width}x{height} with stride {stride} is {expected} bytes"
    )]
    BufferSize {
        /// Bytes given.
        len: usize,
        /// Bytes expected (`height * stride`).
        expected: u64,
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// Bytes per row.
        stride: u32,
    },
    /// The detector reads BGR8 and Bayer RG8 frames only.
    #[error("pixel format {0:?} is not supported (use Bgr8 or BayerRg8)")]
    UnsupportedFormat(PixelFormat),
    /// An OpenCV call failed.
    #[error("OpenCV error while detecting: {0}")]
    OpenCv(#[from] opencv::Error),
    /// ONNX Runtime failed to run the keypoint network on the frame.
    #[error("keypoint network inference failed: {0}")]
    Inference(String),
}
