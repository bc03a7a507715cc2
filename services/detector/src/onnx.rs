//! The learned number classifier: a small network exported to ONNX (`models/number.onnx`,
//! trained by `tools/train_number.py`) and run by ONNX Runtime through `ort`, loaded at run time
//! from the project's virtual environment (`scripts/setup.sh` installs `onnxruntime==1.31.1`).
//!
//! Every plate candidate's number region is warped into a [`PATCH_W`] × [`PATCH_H`] patch of the
//! enemy-colour channel ([`warp_number_patch`]: perspective from the four light-bar end points,
//! the region x ∈ ±[`REGION_HALF_W_M`], y ∈ ±[`REGION_HALF_H_M`] of the plate frame, x right,
//! y down, metres, origin at the plate centre). The model takes the raw grey values
//! (`float32[N, 1, PATCH_H, PATCH_W]`, 0–255; it normalises each patch itself) and returns
//! class probabilities `float32[N, 9]` in the order of [`CLASS_LABELS`]. All candidates of a
//! frame go through one session run.
//!
//! Library resolution ([`find_onnxruntime`]): `ORT_DYLIB_PATH`, then `detector.onnxruntime_path`,
//! then `.venv/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so*` in the checkout
//! the crate was built in and in every directory above the running executable.

use crate::number::{Classification, NumberClassifier};
use hawkeye_shared::messages::label;
use opencv::core::{self, Mat};
use opencv::prelude::*;
use ort::environment::Environment;
use ort::session::Session;
use ort::value::{TensorElementType, TensorRef, ValueType};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use tracing::{info, warn};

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
/// The command that rebuilds the committed model.
pub const REBUILD_COMMAND: &str = ".venv/bin/python tools/train_number.py";
/// The command that installs ONNX Runtime into the project's virtual environment.
pub const SETUP_COMMAND: &str = "bash scripts/setup.sh";
/// Environment variable naming the ONNX Runtime library; wins over the configuration.
pub const ORT_DYLIB_ENV: &str = "ORT_DYLIB_PATH";

/// Error setting up an ONNX model (the number classifier or the keypoint network).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum OnnxLoadError {
    /// No ONNX Runtime library was found where it is looked for.
    #[error(
        "ONNX Runtime library not found (tried {tried}); run `{SETUP_COMMAND}` to install \
         onnxruntime into .venv, or set {ORT_DYLIB_ENV} or detector.onnxruntime_path"
    )]
    RuntimeNotFound {
        /// Every place looked at, comma-separated.
        tried: String,
    },
    /// The ONNX Runtime library was found but could not be loaded or initialised.
    #[error(
        "cannot load ONNX Runtime from {path}: {reason}; run `{SETUP_COMMAND}` or point \
         {ORT_DYLIB_ENV} / detector.onnxruntime_path at libonnxruntime.so.1.31.1"
    )]
    RuntimeLoad {
        /// The library.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// The number model is missing, unreadable, not ONNX, or of the wrong shape.
    #[error("number model {path}: {reason}; rebuild it with `{REBUILD_COMMAND}`")]
    Model {
        /// The model file (as resolved; every candidate when it was not found).
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// The keypoint model (`detector.keypoint_model`) is missing, unreadable, not ONNX, or of
    /// the wrong shape.
    #[error(
        "keypoint model {path}: {reason}; rebuild it with `{}` or set detector.backend = \"classical\"",
        crate::keypoint::KEYPOINT_REBUILD_COMMAND
    )]
    KeypointModel {
        /// The model file (as resolved; every candidate when it was not found).
        path: String,
        /// What is wrong.
        reason: String,
    },
}

/// Warps the number region of a plate candidate into `patch` ([`PATCH_W`] × [`PATCH_H`], type of
/// `image`) with the homography fixed by the light-bar end points `corners` (pixels; left top,
/// left bottom, right bottom, right top) of a plate of size `size`.
pub fn warp_number_patch(
    image: &Mat,
    corners: &[[f32; 2]; 4],
    size: u8,
    patch: &mut Mat,
) -> opencv::Result<()> {
    crate::number::warp_plate_region(
        image,
        corners,
        size,
        (REGION_HALF_W_M, REGION_HALF_H_M),
        (PATCH_W, PATCH_H),
        patch,
    )
}

/// The checkout this crate was built in (two levels above its manifest).
pub fn build_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Directories a relative project path is looked up in: the checkout the crate was built in,
/// then every directory above the running executable (nearest first).
fn project_roots() -> Vec<PathBuf> {
    let mut roots = vec![build_root()];
    if let Ok(exe) = std::env::current_exe() {
        roots.extend(exe.ancestors().skip(1).map(Path::to_path_buf));
    }
    roots
}

/// The ONNX Runtime shared libraries of a virtual environment
/// (`venv/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so*`), best first.
fn venv_libraries(venv: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let Ok(libs) = std::fs::read_dir(venv.join("lib")) else {
        return found;
    };
    for py in libs.flatten() {
        if !py.file_name().to_string_lossy().starts_with("python3") {
            continue;
        }
        let capi = py.path().join("site-packages/onnxruntime/capi");
        let Ok(files) = std::fs::read_dir(&capi) else {
            continue;
        };
        for f in files.flatten() {
            if f.file_name()
                .to_string_lossy()
                .starts_with("libonnxruntime.so")
            {
                found.push(f.path());
            }
        }
    }
    // The versioned name (libonnxruntime.so.1.31.1) sorts after the bare one.
    found.sort();
    found.reverse();
    found
}

/// Finds the ONNX Runtime library: `ORT_DYLIB_PATH`, else `config_path` (the
/// `detector.onnxruntime_path` key; empty: unset), else the project's `.venv` (see the module
/// docs). An explicitly named file that does not exist is an error, not a reason to look
/// further.
pub fn find_onnxruntime(config_path: &str) -> Result<PathBuf, OnnxLoadError> {
    let env = std::env::var(ORT_DYLIB_ENV).ok();
    find_onnxruntime_from(env.as_deref(), config_path, &project_roots())
}

/// [`find_onnxruntime`] with the value of `ORT_DYLIB_PATH` (`env`) and the directories whose
/// `.venv` is searched (`roots`, in order) given.
pub fn find_onnxruntime_from(
    env: Option<&str>,
    config_path: &str,
    roots: &[PathBuf],
) -> Result<PathBuf, OnnxLoadError> {
    let explicit = env
        .filter(|p| !p.is_empty())
        .map(|p| (ORT_DYLIB_ENV, p))
        .or_else(|| {
            (!config_path.is_empty()).then_some(("detector.onnxruntime_path", config_path))
        });
    if let Some((source, p)) = explicit {
        let path = PathBuf::from(p);
        return if path.is_file() {
            Ok(path)
        } else {
            Err(OnnxLoadError::RuntimeNotFound {
                tried: format!("{p} (from {source})"),
            })
        };
    }
    let mut tried = Vec::new();
    for root in roots {
        let venv = root.join(".venv");
        if let Some(lib) = venv_libraries(&venv).into_iter().next() {
            return Ok(lib);
        }
        tried.push(venv.display().to_string());
    }
    tried.dedup();
    Err(OnnxLoadError::RuntimeNotFound {
        tried: format!(
            "{ORT_DYLIB_ENV} (unset), detector.onnxruntime_path (empty), \
             .venv/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so* under {}",
            tried.join(", ")
        ),
    })
}

/// Resolves the model path: an absolute path as is; a relative one in the working directory,
/// then under the project roots (see [`find_onnxruntime`]). Not found: every candidate.
pub fn resolve_model_path(model: &str) -> Result<PathBuf, OnnxLoadError> {
    let p = Path::new(model);
    if p.is_absolute() {
        return Ok(p.to_path_buf());
    }
    let mut candidates = vec![p.to_path_buf()];
    candidates.extend(project_roots().into_iter().map(|r| r.join(p)));
    if let Some(found) = candidates.iter().find(|c| c.is_file()) {
        return Ok(found.clone());
    }
    let mut names: Vec<String> = candidates.iter().map(|c| c.display().to_string()).collect();
    names.dedup();
    Err(OnnxLoadError::Model {
        path: names.join(", "),
        reason: "file not found".into(),
    })
}

/// The process's ONNX Runtime environment (ONNX Runtime allows one per process) and the library
/// it was loaded from. Failures are not remembered, so a later call with a better path works.
static ENVIRONMENT: Mutex<Option<(PathBuf, Environment)>> = Mutex::new(None);

/// Loads ONNX Runtime (once per process) and returns its environment.
pub fn environment(config_path: &str) -> Result<Environment, OnnxLoadError> {
    let lib = find_onnxruntime(config_path)?;
    let mut env = ENVIRONMENT.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((loaded, e)) = env.as_ref() {
        if *loaded != lib {
            warn!(
                "ONNX Runtime is already loaded from {}; {} is not loaded as well",
                loaded.display(),
                lib.display()
            );
        }
        return Ok(e.clone());
    }
    let load = |reason: String| OnnxLoadError::RuntimeLoad {
        path: lib.clone(),
        reason,
    };
    let built = ort::init_from(&lib)
        .map_err(|e| load(e.to_string()))?
        .with_name("hawkeye")
        .build()
        .map_err(|e| load(e.to_string()))?;
    info!("ONNX Runtime loaded from {}", lib.display());
    *env = Some((lib, built.clone()));
    Ok(built)
}

/// An ONNX Runtime session of the model file `path` with one intra-op and one inter-op thread
/// (the stages share the cores); `bad` words a model that cannot be read or is not ONNX.
pub(crate) fn load_session(
    path: &Path,
    onnxruntime_path: &str,
    bad: impl Fn(String) -> OnnxLoadError,
) -> Result<Session, OnnxLoadError> {
    let bytes = std::fs::read(path).map_err(|e| bad(format!("cannot read it: {e}")))?;
    let env = environment(onnxruntime_path)?;
    Session::builder(&env)
        .and_then(|b| b.with_intra_threads(1).map_err(Into::into))
        .and_then(|b| b.with_inter_threads(1).map_err(Into::into))
        .and_then(|mut b| b.commit_from_memory(&bytes))
        .map_err(|e| bad(format!("not a usable ONNX model: {e}")))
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
    pub fn decide(&self, p: &[f32; 9]) -> Classification {
        let (best, &pb) = p
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .expect("nine classes");
        let best_number = p[..8].iter().copied().fold(0.0f32, f32::max);
        let lbl = CLASS_LABELS[best];
        if lbl == label::NONE || pb < self.min_confidence {
            Classification {
                label: label::NONE,
                confidence: best_number.clamp(0.0, 1.0),
            }
        } else {
            Classification {
                label: lbl,
                confidence: pb.clamp(0.0, 1.0),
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

/// The number classifier `cfg.classifier` names: "onnx" ([`OnnxClassifier`] with
/// `cfg.number_model` and `cfg.onnxruntime_path`) or "template"
/// ([`crate::number::TemplateClassifier`]), accepting labels from `cfg.min_label_confidence`.
pub fn classifier_from_config(
    cfg: &hawkeye_shared::config::DetectorConfig,
) -> Result<Box<dyn NumberClassifier + Send>, crate::DetectorError> {
    match cfg.classifier.as_str() {
        "onnx" => Ok(Box::new(OnnxClassifier::new(
            &cfg.number_model,
            &cfg.onnxruntime_path,
            cfg.min_label_confidence,
        )?)),
        "template" => Ok(Box::new(crate::number::TemplateClassifier::new(
            cfg.min_label_confidence,
        ))),
        other => Err(crate::DetectorError::InvalidConfig {
            key: "detector.classifier",
            message: format!("{other:?} must be \"onnx\" or \"template\""),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn touch(p: &Path) {
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, b"").unwrap();
    }

    #[test]
    fn ort_dylib_path_wins_over_the_config_key_which_wins_over_the_venv() {
        let dir = tempfile::tempdir().unwrap();
        let (env, cfg) = (dir.path().join("env.so"), dir.path().join("cfg.so"));
        touch(&env);
        touch(&cfg);
        let venv_lib = dir
            .path()
            .join(".venv/lib/python3.11/site-packages/onnxruntime/capi/libonnxruntime.so.1.31.1");
        touch(&venv_lib);
        let roots = [dir.path().to_path_buf()];
        let (e, c) = (env.to_str().unwrap(), cfg.to_str().unwrap());
        assert_eq!(find_onnxruntime_from(Some(e), c, &roots).unwrap(), env);
        assert_eq!(find_onnxruntime_from(None, c, &roots).unwrap(), cfg);
        assert_eq!(
            find_onnxruntime_from(Some(""), "", &roots).unwrap(),
            venv_lib
        );
    }

    #[test]
    fn a_missing_explicit_library_is_named_with_the_setup_command() {
        let roots = [PathBuf::from("/nonexistent-root")];
        let err = find_onnxruntime_from(Some("/nowhere/libort.so"), "", &roots).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("/nowhere/libort.so (from ORT_DYLIB_PATH)"),
            "{msg}"
        );
        assert!(msg.contains("bash scripts/setup.sh"), "{msg}");
        let msg = find_onnxruntime_from(None, "/cfg/libort.so", &roots)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("/cfg/libort.so (from detector.onnxruntime_path)"),
            "{msg}"
        );
    }

    #[test]
    fn without_a_venv_every_place_looked_at_is_listed() {
        let dir = tempfile::tempdir().unwrap();
        // A venv without onnxruntime does not count.
        std::fs::create_dir_all(dir.path().join(".venv/lib/python3.11/site-packages")).unwrap();
        let roots = [dir.path().to_path_buf(), PathBuf::from("/other")];
        let msg = find_onnxruntime_from(None, "", &roots)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains(&dir.path().join(".venv").display().to_string()),
            "{msg}"
        );
        assert!(msg.contains("/other/.venv"), "{msg}");
        assert!(msg.contains("bash scripts/setup.sh"), "{msg}");
    }

    #[test]
    fn the_project_venv_provides_onnx_runtime() {
        // scripts/setup.sh installs it; the test suite runs after setup.
        let lib = find_onnxruntime("").unwrap();
        assert!(
            lib.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("libonnxruntime.so"),
            "{}",
            lib.display()
        );
    }

    #[test]
    fn a_missing_model_is_refused_with_its_path_and_the_rebuild_command() {
        let err = OnnxClassifier::new("/nonexistent/number.onnx", "", 0.55).unwrap_err();
        assert!(matches!(err, OnnxLoadError::Model { .. }), "{err}");
        let msg = err.to_string();
        assert!(msg.contains("/nonexistent/number.onnx"), "{msg}");
        assert!(
            msg.contains(".venv/bin/python tools/train_number.py"),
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

    #[test]
    fn a_classifier_name_other_than_onnx_or_template_is_refused() {
        let cfg = hawkeye_shared::config::DetectorConfig {
            classifier: "cnn".into(),
            ..Default::default()
        };
        let msg = classifier_from_config(&cfg).err().unwrap().to_string();
        assert!(msg.contains("detector.classifier"), "{msg}");
    }
}
