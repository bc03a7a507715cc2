//! hawkeye's classical armor detector: finds the light bars of the enemy colour in a BGR8 frame
//! (or a Bayer RG8 mosaic, debayered first: [`Detector::detect_frame`]),
//! pairs them into plates, reads the number sticker and solves each plate's pose.
//!
//! Pipeline per frame ([`Detector::detect`]): [`light_bar`] (threshold the enemy colour channel,
//! contours, shape and colour tests) → [`armor`] (pairing; the two together are
//! [`candidates`]) → [`number`] (sticker classification: the ONNX model of [`number::onnx`] by
//! default, ONNX Runtime loaded by [`ort_runtime`]) → [`pnp`] (pose in the camera frame). The
//! frame is read in place from the caller's bytes ([`frame::FrameView`], e.g. iceoryx2 shared
//! memory; Bayer frames through [`debayer`]); scratch images are kept between frames. The
//! keypoint backend ([`keypoint`], on a [`letterbox`]ed frame) replaces the pairing by a network's
//! plates. [`stage`] is the process around it: frames in on `camera/frame`, lists out on
//! `detector/armors`; in the rune modes it runs [`rune::RuneDetector`] instead (the power rune
//! lit in our own colour, into `ArmorList::rune`). Errors: [`error`].
//!
//! ```
//! use hawkeye_detector::Detector;
//! use hawkeye_shared::config::Config;
//! use hawkeye_shared::messages::{ArmorColor, ArmorList};
//!
//! let cfg = Config::default();
//! let mut detector = Detector::new(&cfg.detector, &cfg.camera)?;
//! let (width, height) = (320u32, 240u32);
//! let frame = vec![24u8; (width * height * 3) as usize]; // an empty grey arena
//! let mut list = ArmorList::default();
//! detector.detect(&frame, width, height, width * 3, ArmorColor::Red, &mut list)?;
//! assert!(list.armors().is_empty());
//! // A buffer that does not match the geometry is an error, not a panic.
//! assert!(detector.detect(&frame[1..], width, height, width * 3, ArmorColor::Red, &mut list).is_err());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![warn(missing_docs)]

pub mod armor;
pub mod candidates;
pub mod debayer;
pub mod detector;
pub mod error;
pub mod frame;
pub mod keypoint;
pub mod letterbox;
pub mod light_bar;
pub mod number;
pub mod ort_runtime;
pub mod pnp;
pub mod rune;
pub mod search_window;
pub mod stage;

#[cfg(test)]
mod optics_tests;
#[cfg(test)]
mod test_scene;

pub use debayer::debayer_rggb;
pub use detector::Detector;
pub use error::{DetectError, DetectorError};
pub use frame::FrameView;
pub use light_bar::{LightBar, LightBars};
pub use number::onnx::OnnxClassifier;
pub use number::{Classification, NumberClassifier, TemplateClassifier};
pub use ort_runtime::OnnxLoadError;
pub use pnp::{PlatePose, PnpSolver};
pub use rune::{RuneDetector, RunePnpMethod};
