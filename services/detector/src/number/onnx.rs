//! The learned number classifier, the default: a small network exported to ONNX
//! (`models/number.onnx`, trained by `tools/train_number.py`) and run by ONNX Runtime through
//! `ort` (loaded by [`crate::ort_runtime`]).
//!
//! Every plate candidate's number region is warped into a [`PATCH_W`] × [`PATCH_H`] patch of the
//! enemy-colour channel ([`warp_number_patch`]: perspective from the four light-bar end points,
//! the region x ∈ ±[`REGION_HALF_W_M`], y ∈ ±[`REGION_HALF_H_M`] of the plate frame, x right,
//! y down, metres, origin at the plate centre). The model takes the raw grey values
//! (`float32[N, 1, PATCH_H, PATCH_W]`, 0–255; it normalises each patch itself) and returns
//! class probabilities `float32[N, 9]` in the order of [`CLASS_LABELS`]. All candidates of a
//! frame go through one session run.

use super::classifier::{Classification, NumberClassifier};
use super::patch::warp_plate_region;
use crate::ort_runtime::{load_session, resolve_model_path, OnnxLoadError};
use hawkeye_shared::messages::label;
use opencv::core::{self, Mat};
use opencv::prelude::*;
use ort::session::Session;
use ort::value::{TensorElementType, TensorRef, ValueType};
use std::path::{Path, PathBuf};
use tracing::info;

/// Width of the classifier patch, pixels.
pub const PATCH_W: usize = 32;
/// Height of the classifier patch, pixels.
pub const PATCH_H: usize = 40;
/// Half-width of the number region in the plate frame, metres (the arena's 5×7 cm sticker and
/// some plate around it; the light bars stay outside).
pub const REGION_HALF_W_M: f64 = 0.04;
/// Half-height of the number region in the plate frame, metres.
pub const REGION_HALF_H_M: f64 = 0.05;
/// Plate label of each model output, in output order: 1–5, outpost, sentry, base, negative.
pub const CLASS_LABELS: [u8; 9] = [1, 2, 3, 4, 5, label::OUTPOST, label::SENTRY, label::BASE, 0];

/// Index of the negative ("not a plate") class in [`CLASS_LABELS`].
const NEGATIVE_CLASS: usize = 8;

/// Warps the number region of a plate candidate into `patch` ([`PATCH_W`] × [`PATCH_H`], type of
/// `image`) with the homography fixed by the light-bar end points `corners` (pixels; left top,
/// left bottom, right bottom, right top) of a plate of size `size`.
pub fn warp_number_patch(
    image: &Mat,
    corners: &[[f32; 2]; 4],
    size: u8,
    patch: &mut Mat,
) -> opencv::Result<()> {
    warp_plate_region(
        image,
        corners,
        size,
        (REGION_HALF_W_M, REGION_HALF_H_M),
        (PATCH_W, PATCH_H),
        patch,
    )
}

/// Number classifier running the ONNX model; one session, buffers reused between frames.
pub struct OnnxClassifier {
    session: Session,
    path: PathBuf,
    min_confidence: f32,
    patch: Mat,
    patches: Vec<u8>,
    probs: Vec<[f32; 9]>,
    input: Vec<f32>,
}

impl std::fmt::Debug for OnnxClassifier {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxClassifier")
            .field("path", &self.path)
            .field("min_confidence", &self.min_confidence)
            .finish_non_exhaustive()
    }
}

/// Whether a model dimension is `want` (a dynamic dimension, −1, accepts anything).
fn dim_is(d: i64, want: usize) -> bool {
    d == want as i64
}

/// Checks a model's single input `float32[N, 1, PATCH_H, PATCH_W]` and its first output
/// `float32[N, 9]`; describes the mismatch otherwise.
fn check_io(session: &Session) -> Result<(), String> {
    let [input] = session.inputs() else {
        return Err(format!(
            "the model has {} inputs, expected 1",
            session.inputs().len()
        ));
    };
    let want_in = format!("float32[N, 1, {PATCH_H}, {PATCH_W}]");
    match input.dtype() {
        ValueType::Tensor { ty, shape, .. }
            if *ty == TensorElementType::Float32
                && shape.len() == 4
                && dim_is(shape[1], 1)
                && dim_is(shape[2], PATCH_H)
                && dim_is(shape[3], PATCH_W) => {}
        other => {
            return Err(format!(
                "input `{}` is {other}, expected {want_in}",
                input.name()
            ))
        }
    }
    let Some(output) = session.outputs().first() else {
        return Err("the model has no output".into());
    };
    match output.dtype() {
        ValueType::Tensor { ty, shape, .. }
            if *ty == TensorElementType::Float32
                && shape.len() == 2
                && dim_is(shape[1], CLASS_LABELS.len()) => {}
        other => {
            return Err(format!(
                "output `{}` is {other}, expected float32[N, {}]",
                output.name(),
                CLASS_LABELS.len()
            ))
        }
    }
    Ok(())
}

impl OnnxClassifier {
    /// Loads the model at `model` (see [`resolve_model_path`]) with the ONNX Runtime library
    /// found by [`find_onnxruntime`]`(onnxruntime_path)`; labels scoring below `min_confidence`
    /// (0..=1) are rejected. One intra-op thread: the stages share the cores.
    pub fn new(
        model: &str,
        onnxruntime_path: &str,
        min_confidence: f64,
    ) -> Result<Self, OnnxLoadError> {
        let path = resolve_model_path(model)?;
        let bad = |reason: String| OnnxLoadError::Model {
            path: path.display().to_string(),
            reason,
        };
        let session = load_session(&path, onnxruntime_path, bad)?;
        check_io(&session).map_err(bad)?;
        info!("number model {} loaded", path.display());
        Ok(OnnxClassifier {
            session,
            path,
            min_confidence: min_confidence as f32,
            patch: Mat::default(),
            patches: Vec::new(),
            probs: Vec::new(),
            input: Vec::new(),
        })
    }

    /// The model file in use.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Class probabilities (order of [`CLASS_LABELS`]) of `n` patches laid out row-major in
    /// `patches` (`n * PATCH_W * PATCH_H` grey values), appended to `probs`.
    pub fn probabilities(
        &mut self,
        patches: &[u8],
        probs: &mut Vec<[f32; 9]>,
    ) -> Result<(), ort::Error> {
        let n = patches.len() / (PATCH_W * PATCH_H);
        if n == 0 {
            return Ok(());
        }
        self.input.clear();
        self.input.extend(
            patches[..n * PATCH_W * PATCH_H]
                .iter()
                .map(|&v| f32::from(v)),
        );
        let tensor = TensorRef::from_array_view(([n, 1, PATCH_H, PATCH_W], &self.input[..]))?;
        let outputs = self.session.run(ort::inputs![tensor])?;
        let (shape, data) = outputs[0].try_extract_tensor::<f32>()?;
        if shape.len() != 2 || shape[0] as usize != n || shape[1] as usize != CLASS_LABELS.len() {
            return Err(ort::Error::new(format!(
                "model output shape {shape:?}, expected [{n}, {}]",
                CLASS_LABELS.len()
            )));
        }
        for row in data.chunks_exact(CLASS_LABELS.len()) {
            let mut p = [0f32; 9];
            p.copy_from_slice(row);
            probs.push(p);
        }
        Ok(())
    }

    /// The classification of one probability row: the most probable class; a number below the
    /// confidence threshold, or the negative class, is [`label::NONE`] with the best number's
    /// probability as its confidence.
    pub fn decide(&self, probs: &[f32; 9]) -> Classification {
        let p = probs;
        let (best, &pb) = p
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .expect("nine classes");
        let best_number = p[..8].iter().copied().fold(0.0f32, f32::max);
        let lbl = CLASS_LABELS[best];
        let negative = p[NEGATIVE_CLASS].clamp(0.0, 1.0);
        if lbl == label::NONE || pb < self.min_confidence {
            Classification {
                label: label::NONE,
                confidence: best_number.clamp(0.0, 1.0),
                negative,
            }
        } else {
            Classification {
                label: lbl,
                confidence: pb.clamp(0.0, 1.0),
                negative,
            }
        }
    }
}

fn ort_to_cv(e: ort::Error) -> opencv::Error {
    opencv::Error::new(
        core::StsError,
        format!("number model inference failed: {e}"),
    )
}

impl NumberClassifier for OnnxClassifier {
    fn classify(
        &mut self,
        image: &Mat,
        corners: &[[f32; 2]; 4],
        size: u8,
    ) -> opencv::Result<Classification> {
        let mut out = Vec::with_capacity(1);
        self.classify_batch(image, &[(*corners, size)], &mut out)?;
        Ok(out[0])
    }

    fn classify_batch(
        &mut self,
        image: &Mat,
        candidates: &[([[f32; 2]; 4], u8)],
        out: &mut Vec<Classification>,
    ) -> opencv::Result<()> {
        out.clear();
        if candidates.is_empty() {
            return Ok(());
        }
        let mut patches = std::mem::take(&mut self.patches);
        let mut probs = std::mem::take(&mut self.probs);
        patches.clear();
        probs.clear();
        let mut result = Ok(());
        for (corners, size) in candidates {
            result = warp_number_patch(image, corners, *size, &mut self.patch).and_then(|()| {
                patches.extend_from_slice(self.patch.data_bytes()?);
                Ok(())
            });
            if result.is_err() {
                break;
            }
        }
        if result.is_ok() {
            result = self.probabilities(&patches, &mut probs).map_err(ort_to_cv);
        }
        out.extend(probs.iter().map(|p| self.decide(p)));
        self.patches = patches;
        self.probs = probs;
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_model_is_refused_with_its_path_and_the_rebuild_command() {
        let err = OnnxClassifier::new("/nonexistent/number.onnx", "", 0.55).unwrap_err();
        assert!(matches!(err, OnnxLoadError::Model { .. }), "{err}");
        let msg = err.to_string();
        assert!(msg.contains("/nonexistent/number.onnx"), "{msg}");
        assert!(
            msg.contains("scripts/setup-train.sh && .venv-train/bin/python tools/train_number.py"),
            "{msg}"
        );
        // A relative name lists every place it was looked for.
        let msg = OnnxClassifier::new("models/no-such.onnx", "", 0.55)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("models/no-such.onnx, "), "{msg}");
        assert!(msg.contains("file not found"), "{msg}");
    }

    #[test]
    fn unreadable_and_non_onnx_models_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let msg = OnnxClassifier::new(dir.path().to_str().unwrap(), "", 0.55)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("cannot read it"), "{msg}");
        let junk = dir.path().join("junk.onnx");
        std::fs::write(&junk, b"not a model at all").unwrap();
        let msg = OnnxClassifier::new(junk.to_str().unwrap(), "", 0.55)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("junk.onnx") && msg.contains("not a usable ONNX model"),
            "{msg}"
        );
        assert!(msg.contains("tools/train_number.py"), "{msg}");
    }

    #[test]
    fn a_model_of_the_wrong_input_shape_is_refused() {
        let p = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/fixtures/wrong_shape.onnx"
        );
        let err = OnnxClassifier::new(p, "", 0.55).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("wrong_shape.onnx"), "{msg}");
        assert!(msg.contains("expected float32[N, 1, 40, 32]"), "{msg}");
        assert!(msg.contains("tools/train_number.py"), "{msg}");
    }

    #[test]
    fn the_default_config_finds_the_committed_model() {
        let c = OnnxClassifier::new("models/number.onnx", "", 0.55).unwrap();
        assert!(c.path().ends_with("models/number.onnx"));
        let size = std::fs::metadata(c.path()).unwrap().len();
        assert!(size < 2 << 20, "the committed model is {size} bytes");
    }

    #[test]
    fn decisions_follow_the_threshold_and_the_negative_class() {
        let c = OnnxClassifier::new("models/number.onnx", "", 0.55).unwrap();
        let mut p = [0.0f32; 9];
        p[2] = 0.9;
        p[8] = 0.1;
        assert_eq!(c.decide(&p).label, 3);
        p = [0.0; 9];
        p[6] = 0.5;
        p[0] = 0.3;
        p[8] = 0.2;
        // Below 0.55: rejected, with the best number's score.
        let d = c.decide(&p);
        assert_eq!((d.label, d.confidence), (label::NONE, 0.5));
        p = [0.0; 9];
        p[8] = 0.8;
        p[4] = 0.2;
        let d = c.decide(&p);
        assert_eq!((d.label, d.confidence), (label::NONE, 0.2));
    }
}
