//! The ONNX Runtime loader shared by the detector's networks (the number classifier of
//! [`crate::number::onnx`] and the keypoint network of [`crate::keypoint`]): ONNX Runtime is
//! loaded through `ort` at run time, once per process ([`environment`]), from the project's
//! virtual environment (`scripts/setup.sh` installs `onnxruntime==1.31.1`), and model files are
//! looked up in the working directory and the checkout ([`resolve_model_path`]).
//!
//! Library resolution ([`find_onnxruntime`]): `ORT_DYLIB_PATH`, then `detector.onnxruntime_path`,
//! then `.venv/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so*` in the checkout
//! the crate was built in and in every directory above the running executable.

use ort::environment::Environment;
use ort::session::Session;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use tracing::{info, warn};

/// The command that installs ONNX Runtime into the project's virtual environment.
pub const SETUP_COMMAND: &str = "bash scripts/setup.sh";
/// Environment variable naming the ONNX Runtime library; wins over the configuration.
pub const ORT_DYLIB_ENV: &str = "ORT_DYLIB_PATH";
/// The command that rebuilds the committed number model (`models/number.onnx`).
pub const NUMBER_REBUILD_COMMAND: &str =
    "scripts/setup-train.sh && .venv-train/bin/python tools/train_number.py";
/// The command that rebuilds the committed keypoint model (`models/keypoint.onnx`).
pub const KEYPOINT_REBUILD_COMMAND: &str =
    "scripts/setup-train.sh && .venv-train/bin/python tools/train_keypoint.py";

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
    #[error("number model {path}: {reason}; rebuild it with `{NUMBER_REBUILD_COMMAND}`")]
    Model {
        /// The model file (as resolved; every candidate when it was not found).
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// The keypoint model (`detector.keypoint_model`) is missing, unreadable, not ONNX, or of
    /// the wrong shape.
    #[error(
        "keypoint model {path}: {reason}; rebuild it with `{KEYPOINT_REBUILD_COMMAND}` or set \
         detector.backend = \"classical\""
    )]
    KeypointModel {
        /// The model file (as resolved; every candidate when it was not found).
        path: String,
        /// What is wrong.
        reason: String,
    },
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
}
