//! The former path of the learned number classifier and the ONNX Runtime loader, re-exported so
//! that `hawkeye_detector::onnx::…` keeps resolving: the classifier now lives in
//! [`crate::number::onnx`] (with [`crate::number::classifier_from_config`]), the loader in
//! [`crate::ort_runtime`]. New code should use those paths.

pub use crate::number::classifier_from_config;
pub use crate::number::onnx::*;
pub use crate::ort_runtime::*;
