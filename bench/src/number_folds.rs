//! Held-out number models for the real figures (`bench detect --number-folds DIR`).
//!
//! The shipped number model is trained on every real recording there is, so its reads of those
//! recordings are figures on training frames: no figure. `tools/train_number.py` also trains
//! one model per fold of its grouped k-fold over the real recordings (each without any frame
//! of its held-out recordings) and writes them with a manifest, `folds.json`:
//!
//! ```json
//! {"seed": 1, "folds": [{"model": "fold1.onnx", "recordings": ["armor_boxes/koala_red_1"]}]}
//! ```
//!
//! [`NumberFolds`] holds one detector per fold (the same configuration, that fold's number
//! model), so that each real frame is read by the model that never saw its recording.

use anyhow::{bail, Context, Result};
use hawkeye_detector::Detector;
use hawkeye_shared::config::{CameraConfig, DetectorConfig};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The manifest's name inside a folds directory.
pub const MANIFEST: &str = "folds.json";

#[derive(Debug, Deserialize)]
struct Manifest {
    folds: Vec<FoldEntry>,
}

#[derive(Debug, Deserialize)]
struct FoldEntry {
    /// The fold's ONNX number model, relative to the manifest's directory.
    model: String,
    /// The recordings (`armor_real/…`, `armor_boxes/…`) this model was trained without.
    recordings: Vec<String>,
}

/// One detector per fold of the number model's grouped k-fold.
pub struct NumberFolds {
    dir: PathBuf,
    detectors: Vec<Detector>,
    /// Recording → index into `detectors`.
    by_recording: BTreeMap<String, usize>,
}

impl NumberFolds {
    /// Loads `dir/folds.json` and builds a detector for each fold from `cfg` with its model;
    /// `gravity` as [`Detector::set_gravity`] takes it.
    pub fn load(
        dir: &Path,
        cfg: &DetectorConfig,
        camera: &CameraConfig,
        gravity: Option<[f64; 3]>,
    ) -> Result<Self> {
        let path = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&path).with_context(|| {
            format!(
                "cannot read {}: train the fold models with tools/train_number.py \
                 (it writes them to target/number-folds by default)",
                path.display()
            )
        })?;
        let manifest: Manifest = serde_json::from_str(&text)
            .with_context(|| format!("{} is not a folds manifest", path.display()))?;
        if manifest.folds.is_empty() {
            bail!("{} lists no folds", path.display());
        }
        let mut detectors = Vec::with_capacity(manifest.folds.len());
        let mut by_recording = BTreeMap::new();
        for (i, fold) in manifest.folds.iter().enumerate() {
            let model = dir.join(&fold.model);
            if !model.is_file() {
                bail!(
                    "{}: fold model {} not found",
                    path.display(),
                    model.display()
                );
            }
            let fold_cfg = DetectorConfig {
                number_model: model.to_string_lossy().into_owned(),
                ..cfg.clone()
            };
            let mut det = Detector::new(&fold_cfg, camera)
                .with_context(|| format!("cannot set up the detector of {}", model.display()))?;
            det.set_gravity(gravity);
            detectors.push(det);
            for r in &fold.recordings {
                if by_recording.insert(r.clone(), i).is_some() {
                    bail!("{}: recording {r} is held out by two folds", path.display());
                }
            }
        }
        Ok(NumberFolds {
            dir: dir.to_path_buf(),
            detectors,
            by_recording,
        })
    }

    /// The folds directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Whether a fold held `recording` out.
    pub fn holds(&self, recording: &str) -> bool {
        self.by_recording.contains_key(recording)
    }

    /// The detector whose number model was trained without `recording`, if a fold held it out.
    pub fn detector_for(&mut self, recording: &str) -> Option<&mut Detector> {
        let i = *self.by_recording.get(recording)?;
        self.detectors.get_mut(i)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn manifest_dir(name: &str, text: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("hawkeye-folds-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(MANIFEST), text).unwrap();
        dir
    }

    fn load_err(dir: &Path) -> String {
        let cfg = DetectorConfig::default();
        match NumberFolds::load(dir, &cfg, &CameraConfig::default(), None) {
            Ok(_) => panic!("{} loaded", dir.display()),
            Err(e) => format!("{e:#}"),
        }
    }

    #[test]
    fn a_missing_or_broken_manifest_or_model_is_an_error_naming_it() {
        let missing = std::env::temp_dir().join("hawkeye-folds-none-here");
        let e = load_err(&missing);
        assert!(
            e.contains("folds.json") && e.contains("train_number.py"),
            "{e}"
        );
        let broken = manifest_dir("broken", "{\"folds\": 3}");
        assert!(load_err(&broken).contains("not a folds manifest"));
        let empty = manifest_dir("empty", "{\"folds\": []}");
        assert!(load_err(&empty).contains("no folds"));
        let no_model = manifest_dir(
            "nomodel",
            r#"{"folds": [{"model": "fold1.onnx", "recordings": ["armor_real/x"]}]}"#,
        );
        let e = load_err(&no_model);
        assert!(e.contains("fold1.onnx") && e.contains("not found"), "{e}");
        for d in [broken, empty, no_model] {
            std::fs::remove_dir_all(d).unwrap();
        }
    }

    #[test]
    fn each_recording_is_read_by_the_fold_that_held_it_out() {
        let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/number.onnx");
        let dir = manifest_dir(
            "two",
            &format!(
                r#"{{"folds": [{{"model": "{m}", "recordings": ["armor_real/a", "armor_boxes/b"]}},
                              {{"model": "{m}", "recordings": ["armor_real/c"]}}]}}"#,
                m = model.display()
            ),
        );
        let cfg = DetectorConfig::default();
        let mut folds = NumberFolds::load(&dir, &cfg, &CameraConfig::default(), None).unwrap();
        let index = |f: &mut NumberFolds, r: &str| {
            let p = f.detector_for(r).map(|d| d as *const Detector);
            p.map(|p| f.detectors.iter().position(|d| std::ptr::eq(d, p)).unwrap())
        };
        assert_eq!(index(&mut folds, "armor_real/a"), Some(0));
        assert_eq!(index(&mut folds, "armor_boxes/b"), Some(0));
        assert_eq!(index(&mut folds, "armor_real/c"), Some(1));
        assert_eq!(index(&mut folds, "armor_real/unseen"), None);
        let dup = manifest_dir(
            "dup",
            &format!(
                r#"{{"folds": [{{"model": "{m}", "recordings": ["armor_real/a"]}},
                              {{"model": "{m}", "recordings": ["armor_real/a"]}}]}}"#,
                m = model.display()
            ),
        );
        assert!(load_err(&dup).contains("held out by two folds"));
        std::fs::remove_dir_all(dir).unwrap();
        std::fs::remove_dir_all(dup).unwrap();
    }
}
