//! The solved camera (and the hand-eye mount: `extrinsics.rotation_rpy_deg`,
//! `extrinsics.translation_m`; the timing: `serial.camera_to_imu_delay_ms`) into the user's config file, in place: `camera.fx`, `camera.fy`,
//! `camera.cx`, `camera.cy` and `camera.distortion` (k1 k2 p1 p2 k3) are set with `toml_edit`,
//! so every comment, every other key and their order stay as they were (a replaced value keeps
//! its trailing comment). The file is replaced whole: the new text goes to a temporary file in
//! the same folder, is synced, and is renamed over the old one, so a failure leaves the old file
//! as it was, never a half-written one.

use crate::solve::Intrinsics;
use hawkeye_shared::config::ExtrinsicsConfig;
use std::io::Write;
use std::path::{Path, PathBuf};
use toml_edit::{Array, DocumentMut, Item, Table, Value};

/// A config file that could not be updated.
#[derive(Debug, thiserror::Error)]
pub enum WriteConfigError {
    /// The file cannot be read.
    #[error("reading {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not TOML.
    #[error("{path} is not valid TOML: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// `camera` is there but not a table.
    #[error("{path}: `camera` is not a table")]
    CameraNotATable {
        /// The file.
        path: PathBuf,
    },
    /// A table this module writes is there but not a table.
    #[error("{path}: `{table}` is not a table")]
    NotATable {
        /// The file.
        path: PathBuf,
        /// The table's name.
        table: String,
    },
    /// The new file cannot be written; the old one is untouched.
    #[error("writing {path} (the file is unchanged): {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// The keys this module writes, under `[camera]`.
pub const KEYS: [&str; 5] = ["fx", "fy", "cx", "cy", "distortion"];

/// `text` (a config file's contents) with the camera keys set to `cam`; everything else as it
/// was. `path` only names the file in errors.
pub fn update_camera_text(
    text: &str,
    cam: &Intrinsics,
    path: &Path,
) -> Result<String, WriteConfigError> {
    let mut doc: DocumentMut =
        text.parse()
            .map_err(|e: toml_edit::TomlError| WriteConfigError::Parse {
                path: path.to_path_buf(),
                message: e.to_string(),
            })?;
    let camera = doc
        .entry("camera")
        .or_insert_with(|| Item::Table(Table::new()));
    let table = camera
        .as_table_like_mut()
        .ok_or_else(|| WriteConfigError::CameraNotATable {
            path: path.to_path_buf(),
        })?;
    let px = |x: f64| Value::from((x * 1000.0).round() / 1000.0);
    let coeff = |x: f64| format!("{x:.8e}").parse::<f64>().unwrap_or(x);
    let dist: Array = cam.dist.iter().map(|&d| coeff(d)).collect();
    let values = [
        px(cam.fx),
        px(cam.fy),
        px(cam.cx),
        px(cam.cy),
        Value::Array(dist),
    ];
    for (key, mut value) in KEYS.into_iter().zip(values) {
        match table.get_mut(key).and_then(Item::as_value_mut) {
            Some(old) => {
                let decor = old.decor().clone();
                *value.decor_mut() = decor;
                *old = value;
            }
            None => {
                table.insert(key, Item::Value(value));
            }
        }
    }
    Ok(doc.to_string())
}

/// Sets the camera keys of the config file at `path` to `cam`, in place (see the module doc);
/// `check` sees the new text first and may refuse it (e.g. the config no longer loads), which
/// leaves the file unchanged.
pub fn write_camera_keys(
    path: &Path,
    cam: &Intrinsics,
    check: impl FnOnce(&str) -> Result<(), String>,
) -> Result<(), WriteConfigError> {
    rewrite(path, |text| update_camera_text(text, cam, path), check)
}

/// Reads the file at `path`, rewrites its text with `update`, lets `check` refuse the result
/// and writes it back atomically ([`write_atomic`]); an error leaves the file unchanged.
fn rewrite(
    path: &Path,
    update: impl FnOnce(&str) -> Result<String, WriteConfigError>,
    check: impl FnOnce(&str) -> Result<(), String>,
) -> Result<(), WriteConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| WriteConfigError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let new = update(&text)?;
    check(&new).map_err(|message| WriteConfigError::Parse {
        path: path.to_path_buf(),
        message: format!("after the update: {message}"),
    })?;
    write_atomic(path, new.as_bytes())
}

/// Replaces the file at `path` with `bytes` through a temporary file in the same folder and a
/// rename (a symlink is followed: its target is replaced). The old file's permissions are kept.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteConfigError> {
    let err = |source| WriteConfigError::Write {
        path: path.to_path_buf(),
        source,
    };
    let target = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let mut tmp = tempfile::Builder::new()
        .prefix(".hawkeye-config-")
        .suffix(".tmp")
        .tempfile_in(&dir)
        .map_err(err)?;
    tmp.write_all(bytes).map_err(err)?;
    if let Ok(meta) = std::fs::metadata(&target) {
        tmp.as_file()
            .set_permissions(meta.permissions())
            .map_err(err)?;
    }
    tmp.as_file().sync_all().map_err(err)?;
    tmp.persist(&target).map_err(|e| err(e.error))?;
    if let Ok(d) = std::fs::File::open(&dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// The `[extrinsics]` keys of a camera → gimbal mount (metres): `rotation_rpy_deg` is the
/// mount rotation on top of "the camera looks along the barrel"
/// (`hawkeye_shared::frames::camera_to_gimbal`, inverted), `translation_m` the optical centre
/// in the gimbal frame.
pub fn extrinsics_of(camera_to_gimbal: &nalgebra::Isometry3<f64>) -> ExtrinsicsConfig {
    let axes = hawkeye_shared::frames::camera_axes_in_gimbal();
    let mount = camera_to_gimbal.rotation.to_rotation_matrix() * axes.inverse();
    let (r, p, y) = mount.euler_angles();
    let t = camera_to_gimbal.translation.vector;
    ExtrinsicsConfig {
        rotation_rpy_deg: [r.to_degrees(), p.to_degrees(), y.to_degrees()],
        translation_m: [t.x, t.y, t.z],
    }
}

/// `text` with `extrinsics.rotation_rpy_deg` and `extrinsics.translation_m` set to `ext`
/// (degrees to 4 decimals, metres to 0.1 mm); everything else as it was.
pub fn update_extrinsics_text(
    text: &str,
    ext: &ExtrinsicsConfig,
    path: &Path,
) -> Result<String, WriteConfigError> {
    let round = |x: f64, k: f64| (x * k).round() / k;
    let rot: Array = ext
        .rotation_rpy_deg
        .iter()
        .map(|&d| round(d, 1e4))
        .collect();
    let tr: Array = ext.translation_m.iter().map(|&m| round(m, 1e4)).collect();
    set_keys(
        text,
        "extrinsics",
        &[
            ("rotation_rpy_deg", Value::Array(rot)),
            ("translation_m", Value::Array(tr)),
        ],
        path,
    )
}

/// Sets the `[extrinsics]` keys of the config file at `path` to `ext`, in place, as
/// [`write_camera_keys`] does the camera's.
pub fn write_extrinsics_keys(
    path: &Path,
    ext: &ExtrinsicsConfig,
    check: impl FnOnce(&str) -> Result<(), String>,
) -> Result<(), WriteConfigError> {
    rewrite(path, |text| update_extrinsics_text(text, ext, path), check)
}

/// The key the timing calibration writes: `serial.camera_to_imu_delay_ms`.
pub const DELAY_KEY: &str = "camera_to_imu_delay_ms";

/// `text` with `serial.camera_to_imu_delay_ms` set to `delay_ms` (to 1 µs); everything else
/// as it was.
pub fn update_delay_text(
    text: &str,
    delay_ms: f64,
    path: &Path,
) -> Result<String, WriteConfigError> {
    let v = (delay_ms * 1e3).round() / 1e3;
    set_keys(text, "serial", &[(DELAY_KEY, Value::from(v))], path)
}

/// Sets `serial.camera_to_imu_delay_ms` of the config file at `path` to `delay_ms`, in place,
/// as [`write_camera_keys`] does the camera's.
pub fn write_delay_key(
    path: &Path,
    delay_ms: f64,
    check: impl FnOnce(&str) -> Result<(), String>,
) -> Result<(), WriteConfigError> {
    rewrite(path, |text| update_delay_text(text, delay_ms, path), check)
}

/// `text` with `table.key = value` for each of `keys` (a replaced value keeps its decor).
fn set_keys(
    text: &str,
    table_name: &str,
    keys: &[(&str, Value)],
    path: &Path,
) -> Result<String, WriteConfigError> {
    let mut doc: DocumentMut =
        text.parse()
            .map_err(|e: toml_edit::TomlError| WriteConfigError::Parse {
                path: path.to_path_buf(),
                message: e.to_string(),
            })?;
    let item = doc
        .entry(table_name)
        .or_insert_with(|| Item::Table(Table::new()));
    let table = item
        .as_table_like_mut()
        .ok_or_else(|| WriteConfigError::NotATable {
            path: path.to_path_buf(),
            table: table_name.to_string(),
        })?;
    for (key, value) in keys {
        let mut value = value.clone();
        match table.get_mut(key).and_then(Item::as_value_mut) {
            Some(old) => {
                *value.decor_mut() = old.decor().clone();
                *old = value;
            }
            None => {
                table.insert(key, Item::Value(value));
            }
        }
    }
    Ok(doc.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Intrinsics {
        Intrinsics {
            fx: 1234.56789,
            fy: 1235.4321,
            cx: 719.5,
            cy: 541.25,
            dist: [-0.1234567891, 0.05, 0.001, -0.0005, 0.0],
        }
    }

    #[test]
    fn the_camera_keys_are_replaced_and_comments_and_other_keys_are_kept() {
        let text = "# my robot\ninstance = \"hero\"\n\n[camera]\n# lens: 6 mm\nsource = \"v4l2\"\nfx = 1800.0 # by hand\nwidth = 1440\n\n[detector]\nthreshold = 120 # tuned\n";
        let out = update_camera_text(text, &cam(), Path::new("c.toml")).unwrap();
        for kept in [
            "# my robot",
            "instance = \"hero\"",
            "# lens: 6 mm",
            "source = \"v4l2\"",
            "width = 1440",
            "threshold = 120 # tuned",
        ] {
            assert!(out.contains(kept), "lost {kept:?} in\n{out}");
        }
        assert!(out.contains("fx = 1234.568 # by hand"), "{out}");
        let doc: toml_edit::DocumentMut = out.parse().unwrap();
        assert_eq!(doc["camera"]["fy"].as_float(), Some(1235.432));
        assert_eq!(doc["camera"]["cy"].as_float(), Some(541.25));
        let d = doc["camera"]["distortion"].as_array().unwrap();
        assert_eq!(d.len(), 5);
        assert!((d.get(0).unwrap().as_float().unwrap() + 0.123456789).abs() < 1e-12);
        // The [detector] table is still after [camera].
        assert!(out.find("[camera]").unwrap() < out.find("[detector]").unwrap());
    }

    #[test]
    fn a_solved_mount_goes_into_the_extrinsics_keys_and_loads_back_as_the_same_mount() {
        let ext = ExtrinsicsConfig {
            rotation_rpy_deg: [0.3, 0.8, -0.5],
            translation_m: [0.087, -0.006, 0.054],
        };
        let x = hawkeye_shared::frames::camera_to_gimbal(&ext);
        let back = extrinsics_of(&x);
        for k in 0..3 {
            assert!((back.rotation_rpy_deg[k] - ext.rotation_rpy_deg[k]).abs() < 1e-9);
            assert!((back.translation_m[k] - ext.translation_m[k]).abs() < 1e-12);
        }
        let text = "[camera]\nfx = 1.0\n\n[extrinsics]\n# by hand\nrotation_rpy_deg = [0.0, 0.0, 0.0] # old\ntranslation_m = [0.08, 0.0, 0.05]\n";
        let out = update_extrinsics_text(text, &back, Path::new("c.toml")).unwrap();
        assert!(out.contains("# by hand"), "{out}");
        assert!(
            out.contains("rotation_rpy_deg = [0.3, 0.8, -0.5] # old"),
            "{out}"
        );
        assert!(
            out.contains("translation_m = [0.087, -0.006, 0.054]"),
            "{out}"
        );
        let e = update_extrinsics_text("extrinsics = 1\n", &back, Path::new("c.toml")).unwrap_err();
        assert!(e.to_string().contains("`extrinsics` is not a table"), "{e}");
    }

    #[test]
    fn the_delay_goes_into_the_serial_table_keeping_its_comment_and_the_other_keys() {
        let text = "[serial]\ndevice = \"/dev/ttyACM0\"\ncamera_to_imu_delay_ms = 0.0 # by hand\n";
        let out = update_delay_text(text, 4.03456, Path::new("c.toml")).unwrap();
        assert!(out.contains("device = \"/dev/ttyACM0\""), "{out}");
        assert!(
            out.contains("camera_to_imu_delay_ms = 4.035 # by hand"),
            "{out}"
        );
        let out = update_delay_text("instance = \"a\"\n", -1.5, Path::new("c.toml")).unwrap();
        let doc: toml_edit::DocumentMut = out.parse().unwrap();
        assert_eq!(
            doc["serial"]["camera_to_imu_delay_ms"].as_float(),
            Some(-1.5)
        );
    }

    #[test]
    fn a_file_without_a_camera_table_gets_one() {
        let out = update_camera_text("instance = \"a\"\n", &cam(), Path::new("c.toml")).unwrap();
        let doc: toml_edit::DocumentMut = out.parse().unwrap();
        assert_eq!(doc["instance"].as_str(), Some("a"));
        assert_eq!(doc["camera"]["cx"].as_float(), Some(719.5));
    }

    #[test]
    fn a_file_that_is_not_toml_is_refused_and_named() {
        let e = update_camera_text("[camera\nfx = ", &cam(), Path::new("robot.toml")).unwrap_err();
        assert!(
            e.to_string().contains("robot.toml is not valid TOML"),
            "{e}"
        );
        let e = update_camera_text("camera = 3\n", &cam(), Path::new("robot.toml")).unwrap_err();
        assert!(e.to_string().contains("`camera` is not a table"), "{e}");
    }

    #[test]
    fn the_file_is_replaced_whole_and_a_refused_update_leaves_it_unchanged() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("robot.toml");
        let text = "# keep me\n[camera]\nfx = 1.0\n";
        std::fs::write(&path, text).unwrap();
        let e = write_camera_keys(&path, &cam(), |_| Err("no".into())).unwrap_err();
        assert!(e.to_string().contains("after the update: no"), "{e}");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), text);
        write_camera_keys(&path, &cam(), |_| Ok(())).unwrap();
        let out = std::fs::read_to_string(&path).unwrap();
        assert!(
            out.starts_with("# keep me\n[camera]\nfx = 1234.568\n"),
            "{out}"
        );
        // No temporary file is left behind.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn an_unwritable_folder_leaves_the_file_unchanged_and_says_so() {
        let e = write_atomic(Path::new("/nonexistent-dir/robot.toml"), b"x").unwrap_err();
        assert!(e.to_string().contains("the file is unchanged"), "{e}");
    }
}
