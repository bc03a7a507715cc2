//! Number classification: which robot a plate candidate belongs to, or none.
//!
//! The sticker between the light bars is read from a patch of the enemy-colour channel warped
//! upright with the homography fixed by the four light-bar end points (`number/patch.rs`).
//! [`NumberClassifier`] ([`classifier`]) is the seam between the detector and the classifiers:
//! the learned model of [`onnx`] ([`OnnxClassifier`], the default) and the glyph templates of
//! [`template`] ([`TemplateClassifier`]); [`classifier_from_config`] builds the one
//! `detector.classifier` names.

pub mod classifier;
pub mod onnx;
mod patch;
pub mod template;

pub use classifier::{label_fits_size, Classification, NumberClassifier};
pub use template::{
    warp_sticker, TemplateClassifier, CELL_PX, GLYPH_LABELS, PATCH_H, PATCH_W, STICKER_HALF_H_M,
    STICKER_HALF_W_M,
};

use crate::error::DetectorError;
use hawkeye_shared::config::{ClassifierKind, DetectorConfig};
use onnx::OnnxClassifier;

/// The number classifier `cfg.classifier` names: "onnx" ([`OnnxClassifier`] with
/// `cfg.number_model` and `cfg.onnxruntime_path`) or "template"
/// ([`TemplateClassifier`]), accepting labels from `cfg.min_label_confidence`.
pub fn classifier_from_config(
    cfg: &DetectorConfig,
) -> Result<Box<dyn NumberClassifier + Send>, DetectorError> {
    match cfg.classifier {
        ClassifierKind::Onnx => Ok(Box::new(OnnxClassifier::new(
            &cfg.number_model,
            &cfg.onnxruntime_path,
            cfg.min_label_confidence,
        )?)),
        ClassifierKind::Template => Ok(Box::new(TemplateClassifier::new(cfg.min_label_confidence))),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_classifier_name_other_than_onnx_or_template_is_refused() {
        // An enum: the config file itself refuses an unknown name, naming the key.
        let msg =
            hawkeye_shared::Config::from_toml_str("[detector]\nclassifier = \"cnn\"\n", "n.toml")
                .unwrap_err()
                .to_string();
        assert!(msg.contains("detector.classifier"), "{msg}");
    }
}
