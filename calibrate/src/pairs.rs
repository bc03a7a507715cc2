//! The offline input of hand-eye and validation: a folder of views and a CSV of the gimbal
//! attitude of each, paired into [`Pair`]s (board pose by PnP with a solved camera).
//!
//! The CSV has a header line and one line per view: `name,qw,qx,qy,qz[,rate_rad_s]`, where
//! `name` is the image file's name in the folder, `qw..qz` the attitude (gimbal → base, the
//! unit quaternion the MCU reports, interpolated to the exposure instant) and `rate_rad_s` the
//! gimbal's angular rate then, when known. Lines starting with `#` are comments. Views the CSV
//! does not name are not used; a name without a view is an error.

use crate::board::{self, Pattern};
use crate::hand_eye::Pair;
use crate::pose::{self, PoseError};
use crate::solve::Intrinsics;
use crate::View;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use std::path::{Path, PathBuf};

/// One line of the attitude CSV.
#[derive(Debug, Clone, PartialEq)]
pub struct Attitude {
    /// The view's file name.
    pub name: String,
    /// Gimbal → base.
    pub gimbal_to_base: UnitQuaternion<f64>,
    /// Angular rate, rad/s, when given.
    pub rate_rad_s: Option<f64>,
}

/// Input that cannot be paired.
#[derive(Debug, thiserror::Error)]
pub enum PairsError {
    /// The CSV cannot be read.
    #[error("reading {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A CSV line is malformed.
    #[error("{path} line {line}: {why}; expected name,qw,qx,qy,qz[,rate_rad_s] (a unit quaternion, gimbal → base)")]
    Line {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        why: String,
    },
    /// The CSV names a view that is not in the folder.
    #[error("{path} names {name}, which is not among the views")]
    MissingView {
        /// The CSV.
        path: PathBuf,
        /// The name.
        name: String,
    },
    /// The board pose failed in a view.
    #[error("view {name}: {source}")]
    Pose {
        /// The view.
        name: String,
        /// Why.
        source: PoseError,
    },
    /// OpenCV failed while searching.
    #[error("opencv: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// Reads the attitude CSV at `path` (see the module doc).
pub fn read_attitudes(path: &Path) -> Result<Vec<Attitude>, PairsError> {
    let text = std::fs::read_to_string(path).map_err(|source| PairsError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse_attitudes(&text, path)
}

/// Parses attitude CSV `text`; `path` only names it in errors.
pub fn parse_attitudes(text: &str, path: &Path) -> Result<Vec<Attitude>, PairsError> {
    let mut out = Vec::new();
    let err = |line: usize, why: String| PairsError::Line {
        path: path.to_path_buf(),
        line,
        why,
    };
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if i == 0 || line.is_empty() || line.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if !(5..=6).contains(&f.len()) {
            return Err(err(i + 1, format!("{} fields", f.len())));
        }
        let mut v = [0.0; 4];
        for (k, s) in f[1..5].iter().enumerate() {
            v[k] = s
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| err(i + 1, format!("{s:?} is not a number")))?;
        }
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > 0.01 {
            return Err(err(
                i + 1,
                format!("the quaternion's norm is {norm:.4}, not 1"),
            ));
        }
        let rate_rad_s = match f.get(5) {
            Some(s) if !s.is_empty() => Some(
                s.parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| err(i + 1, format!("rate {s:?} is not a number")))?,
            ),
            _ => None,
        };
        out.push(Attitude {
            name: f[0].to_string(),
            gimbal_to_base: UnitQuaternion::from_quaternion(Quaternion::new(
                v[0], v[1], v[2], v[3],
            )),
            rate_rad_s,
        });
    }
    Ok(out)
}

/// Pairs each attitude with its view: the board found in it and its pose solved through
/// `cam`. Returns the pairs and the names of the views in which the board was not found.
pub fn pair_views(
    views: &[View],
    attitudes: &[Attitude],
    pattern: &Pattern,
    cam: &Intrinsics,
    csv: &Path,
) -> Result<(Vec<Pair>, Vec<String>), PairsError> {
    let mut pairs = Vec::new();
    let mut not_found = Vec::new();
    for a in attitudes {
        let view =
            views
                .iter()
                .find(|v| v.name == a.name)
                .ok_or_else(|| PairsError::MissingView {
                    path: csv.to_path_buf(),
                    name: a.name.clone(),
                })?;
        let Some(points) = board::find(&view.image, pattern)? else {
            tracing::info!("view {}: no board", a.name);
            not_found.push(a.name.clone());
            continue;
        };
        let (board_to_camera, rms) =
            pose::board_pose(&points, pattern, cam).map_err(|source| PairsError::Pose {
                name: a.name.clone(),
                source,
            })?;
        pairs.push(Pair {
            name: a.name.clone(),
            gimbal_to_base: Isometry3::from_parts(Translation3::identity(), a.gimbal_to_base),
            board_to_camera,
            rate_rad_s: a.rate_rad_s,
            reproj_rms_px: Some(rms),
        });
    }
    Ok((pairs, not_found))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn attitudes_are_read_with_and_without_a_rate_and_bad_lines_are_named() {
        let text = "name,qw,qx,qy,qz,rate_rad_s\n# a comment\na.png,1,0,0,0,0.01\nb.png, 0.7071068, 0, 0, 0.7071068\n";
        let a = parse_attitudes(text, Path::new("att.csv")).unwrap();
        assert_eq!(a.len(), 2);
        assert_eq!(a[0].rate_rad_s, Some(0.01));
        assert_eq!(a[1].rate_rad_s, None);
        assert!((a[1].gimbal_to_base.angle() - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
        let e = parse_attitudes("h\na.png,2,0,0,0\n", Path::new("att.csv")).unwrap_err();
        assert!(
            e.to_string()
                .contains("att.csv line 2: the quaternion's norm is 2"),
            "{e}"
        );
        let e = parse_attitudes("h\na.png,x,0,0,0\n", Path::new("att.csv")).unwrap_err();
        assert!(e.to_string().contains("\"x\" is not a number"), "{e}");
        let e = parse_attitudes("h\na.png,1,0\n", Path::new("att.csv")).unwrap_err();
        assert!(e.to_string().contains("3 fields"), "{e}");
    }
}
