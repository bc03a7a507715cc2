//! Training labels from a recording: the detector's plates of each recorded frame as draft
//! labels (light-bar ends, colour, number, confidence), their review state, and the two
//! layouts they are written in.
//!
//! A data set directory holds:
//! - `images/NAME.jpg`: the frames;
//! - `drafts.json`: every plate with its review status ([`Status`]) — what `hawkeye dataset
//!   review` edits;
//! - `labels.csv` and `images.csv`: the layout `tools/` and the benches read (that of
//!   `../shared/data/armor_real`: `file,color,label,x1,y1,…,x4,y4`, light-bar ends in the order
//!   left top, left bottom, right bottom, right top), holding the **reviewed** plates only
//!   (accepted or corrected); a frame is `all_plates_annotated = yes` once its reviewer marked
//!   it complete;
//! - `labels/NAME.txt`: the LabelRoboMaster / PyLabelRoboMaster four-point format other teams
//!   use (one line per plate: class id, the normalised bounding box centre x, y, width, height,
//!   then the four light-bar ends normalised, in the same order; class = colour × 8 + number:
//!   blue 0 sentry, 1–5, 6 outpost, 7 base; red 8–15), holding every plate not rejected whose
//!   number is read, so the drafts open in that tool too.

use hawkeye_shared::messages::{label, plate_size, ArmorColor, ArmorList};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The review state's file in a data set directory.
pub const DRAFTS_FILE: &str = "drafts.json";

/// A data set that cannot be read or written.
#[derive(Debug, thiserror::Error)]
pub enum LabelError {
    /// A file cannot be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// `drafts.json` is not a data set's review state.
    #[error("{path} is not a hawkeye data set's drafts.json ({reason}); make one with `hawkeye dataset from-recording`")]
    Format {
        /// The file.
        path: PathBuf,
        /// The parser's words.
        reason: String,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> LabelError + '_ {
    move |source| LabelError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Where a plate is in its review.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// As the detector found it, not looked at yet.
    Draft,
    /// Looked at and right as found.
    Accepted,
    /// Looked at and fixed (corners, number or colour).
    Corrected,
    /// Not a plate, or not usable.
    Rejected,
}

impl Status {
    /// Whether a reviewer vouched for the plate.
    pub fn reviewed(self) -> bool {
        matches!(self, Status::Accepted | Status::Corrected)
    }
}

/// One plate of a frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plate {
    /// Light-bar ends, pixels: left top, left bottom, right bottom, right top.
    pub corners: [[f32; 2]; 4],
    /// `red` or `blue`.
    pub color: String,
    /// `1`…`5`, `sentry`, `outpost`, `base`, or empty when not read.
    pub label: String,
    /// `small` or `large`.
    pub size: String,
    /// The detector's confidence in the number, 0–1 (1 for a plate a reviewer added).
    pub confidence: f32,
    /// Review state.
    pub status: Status,
}

/// One frame of the set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// The image, relative to the set directory (`images/NAME.jpg`).
    pub file: String,
    /// The recorded frame's sequence number.
    pub seq: u64,
    /// Size, pixels.
    pub width: u32,
    /// See `width`.
    pub height: u32,
    /// Its plates.
    pub plates: Vec<Plate>,
    /// The reviewer says every plate in the frame is labelled (so a detection elsewhere in it
    /// is a false positive).
    pub complete: bool,
}

/// A data set's review state (`drafts.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Drafts {
    /// The recording the frames came from.
    pub recording: String,
    /// The frames.
    pub frames: Vec<Frame>,
}

/// The name a label number is written with.
pub fn label_name(l: u8) -> String {
    match l {
        label::SENTRY => "sentry".into(),
        label::OUTPOST => "outpost".into(),
        label::BASE => "base".into(),
        1..=5 => l.to_string(),
        _ => String::new(),
    }
}

/// The detector's plates of one list as drafts.
pub fn drafts_of(list: &ArmorList) -> Vec<Plate> {
    let n = (list.count as usize).min(list.armors.len());
    list.armors[..n]
        .iter()
        .map(|a| Plate {
            corners: a.corners,
            color: match ArmorColor::from_u8(a.color) {
                ArmorColor::Red => "red".into(),
                ArmorColor::Blue => "blue".into(),
            },
            label: label_name(a.label),
            size: if a.size == plate_size::LARGE {
                "large".into()
            } else {
                "small".into()
            },
            confidence: a.confidence,
            status: Status::Draft,
        })
        .collect()
}

/// LabelRoboMaster class id of a plate; `None` when its number is not read or its colour is
/// neither red nor blue.
pub fn lrm_class(color: &str, label: &str) -> Option<u8> {
    let number = match label {
        "sentry" => 0,
        "1" | "2" | "3" | "4" | "5" => label.parse().ok()?,
        "outpost" => 6,
        "base" => 7,
        _ => return None,
    };
    match color {
        "blue" => Some(number),
        "red" => Some(8 + number),
        _ => None,
    }
}

/// A plate's LabelRoboMaster line for an image of `w` × `h` pixels.
pub fn lrm_line(p: &Plate, w: u32, h: u32) -> Option<String> {
    let class = lrm_class(&p.color, &p.label)?;
    let (w, h) = (f64::from(w.max(1)), f64::from(h.max(1)));
    let xs = p.corners.map(|c| f64::from(c[0]) / w);
    let ys = p.corners.map(|c| f64::from(c[1]) / h);
    let (x0, x1) = (
        xs.iter().cloned().fold(f64::MAX, f64::min),
        xs.iter().cloned().fold(f64::MIN, f64::max),
    );
    let (y0, y1) = (
        ys.iter().cloned().fold(f64::MAX, f64::min),
        ys.iter().cloned().fold(f64::MIN, f64::max),
    );
    let mut s = format!(
        "{class} {:.6} {:.6} {:.6} {:.6}",
        (x0 + x1) / 2.0,
        (y0 + y1) / 2.0,
        x1 - x0,
        y1 - y0
    );
    for i in 0..4 {
        s.push_str(&format!(" {:.6} {:.6}", xs[i], ys[i]));
    }
    Some(s)
}

/// What an export wrote.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ExportSummary {
    /// Frames in the set.
    pub frames: usize,
    /// Plates in the set.
    pub plates: usize,
    /// Plates not yet reviewed.
    pub draft: usize,
    /// Plates accepted or corrected: the rows of `labels.csv`.
    pub reviewed: usize,
    /// Plates rejected.
    pub rejected: usize,
    /// Frames marked complete.
    pub complete_frames: usize,
    /// Lines written into `labels/*.txt` (plates not rejected whose number is read).
    pub lrm_lines: usize,
}

impl Drafts {
    /// Reads `DIR/drafts.json`.
    ///
    /// # Errors
    /// The file is missing or not a data set's review state.
    pub fn load(dir: &Path) -> Result<Self, LabelError> {
        let path = dir.join(DRAFTS_FILE);
        let text = std::fs::read_to_string(&path).map_err(io(&path))?;
        serde_json::from_str(&text).map_err(|e| LabelError::Format {
            path,
            reason: e.to_string(),
        })
    }

    /// Writes `DIR/drafts.json` (through a temporary file, so a crash never leaves half of
    /// it), then the exports ([`Drafts::export`]).
    ///
    /// # Errors
    /// A file cannot be written.
    pub fn save(&self, dir: &Path) -> Result<ExportSummary, LabelError> {
        let path = dir.join(DRAFTS_FILE);
        let tmp = dir.join(format!("{DRAFTS_FILE}.tmp"));
        let text = serde_json::to_vec_pretty(self).map_err(|e| LabelError::Format {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        std::fs::write(&tmp, text).map_err(io(&tmp))?;
        std::fs::rename(&tmp, &path).map_err(io(&path))?;
        self.export(dir)
    }

    /// Writes `labels.csv`, `images.csv` and `labels/*.txt` from the review state.
    ///
    /// # Errors
    /// A file cannot be written.
    pub fn export(&self, dir: &Path) -> Result<ExportSummary, LabelError> {
        let mut sum = ExportSummary {
            frames: self.frames.len(),
            ..ExportSummary::default()
        };
        let lrm_dir = dir.join("labels");
        std::fs::create_dir_all(&lrm_dir).map_err(io(&lrm_dir))?;
        let mut labels = String::from("file,color,label,x1,y1,x2,y2,x3,y3,x4,y4\n");
        let mut images = String::from(
            "file,source,orig_path,width,height,conversion,plate_size,all_plates_annotated,\
             corner_source,label_source,notes\n",
        );
        for f in &self.frames {
            let mut lrm = String::new();
            for p in &f.plates {
                sum.plates += 1;
                match p.status {
                    Status::Draft => sum.draft += 1,
                    Status::Rejected => sum.rejected += 1,
                    _ => sum.reviewed += 1,
                }
                if p.status.reviewed() {
                    labels.push_str(&format!("{},{},{}", f.file, p.color, p.label));
                    for c in &p.corners {
                        labels.push_str(&format!(",{:.2},{:.2}", c[0], c[1]));
                    }
                    labels.push('\n');
                }
                if p.status != Status::Rejected {
                    if let Some(line) = lrm_line(p, f.width, f.height) {
                        lrm.push_str(&line);
                        lrm.push('\n');
                        sum.lrm_lines += 1;
                    }
                }
            }
            sum.complete_frames += usize::from(f.complete);
            let size = f
                .plates
                .iter()
                .find(|p| p.status.reviewed())
                .map_or("", |p| p.size.as_str());
            images.push_str(&format!(
                "{},recording,{}#{},{},{},JPEG from the recorded frame,{},{},hawkeye detector \
                 reviewed by hand,hawkeye detector reviewed by hand,\n",
                f.file,
                self.recording.replace(',', ";"),
                f.seq,
                f.width,
                f.height,
                size,
                if f.complete { "yes" } else { "no" }
            ));
            let stem = Path::new(&f.file)
                .file_stem()
                .map_or_else(|| f.seq.to_string(), |s| s.to_string_lossy().into_owned());
            let p = lrm_dir.join(format!("{stem}.txt"));
            std::fs::write(&p, lrm).map_err(io(&p))?;
        }
        for (name, text) in [("labels.csv", labels), ("images.csv", images)] {
            let p = dir.join(name);
            let mut f = std::fs::File::create(&p).map_err(io(&p))?;
            f.write_all(text.as_bytes()).map_err(io(&p))?;
        }
        Ok(sum)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::messages::Armor;

    fn plate(color: &str, label: &str, status: Status) -> Plate {
        Plate {
            corners: [[100.0, 50.0], [100.0, 80.0], [200.0, 82.0], [200.0, 48.0]],
            color: color.into(),
            label: label.into(),
            size: "small".into(),
            confidence: 0.8,
            status,
        }
    }

    #[test]
    fn classes_follow_labelrobomaster_blue_then_red() {
        assert_eq!(lrm_class("blue", "sentry"), Some(0));
        assert_eq!(lrm_class("blue", "3"), Some(3));
        assert_eq!(lrm_class("blue", "base"), Some(7));
        assert_eq!(lrm_class("red", "sentry"), Some(8));
        assert_eq!(lrm_class("red", "1"), Some(9));
        assert_eq!(lrm_class("red", "outpost"), Some(14));
        assert_eq!(lrm_class("red", ""), None, "an unread number has no class");
        assert_eq!(lrm_class("purple", "3"), None);
        let line = lrm_line(&plate("red", "3", Status::Draft), 400, 200).unwrap();
        let v: Vec<f64> = line.split(' ').map(|x| x.parse().unwrap()).collect();
        assert_eq!(v.len(), 13);
        assert_eq!(v[0], 11.0);
        // Box: x 100..200 of 400, y 48..82 of 200.
        let close = |a: f64, b: f64| (a - b).abs() < 1e-6;
        assert!(close(v[1], 0.375) && close(v[2], 0.325) && close(v[3], 0.25) && close(v[4], 0.17));
        // Left top, left bottom, right bottom, right top.
        assert!(close(v[5], 0.25) && close(v[6], 0.25) && close(v[11], 0.5) && close(v[12], 0.24));
    }

    #[test]
    fn a_list_becomes_drafts_with_names_and_colours() {
        let mut list = ArmorList::default();
        list.armors[0] = Armor {
            label: label::OUTPOST,
            color: 1,
            confidence: 0.7,
            ..Armor::default()
        };
        list.armors[1] = Armor {
            label: 0,
            size: plate_size::LARGE,
            ..Armor::default()
        };
        list.count = 2;
        let d = drafts_of(&list);
        assert_eq!(d.len(), 2);
        assert_eq!(
            (d[0].label.as_str(), d[0].color.as_str()),
            ("outpost", "blue")
        );
        assert_eq!((d[1].label.as_str(), d[1].size.as_str()), ("", "large"));
        assert!(d.iter().all(|p| p.status == Status::Draft));
    }

    #[test]
    fn only_reviewed_plates_reach_labels_csv_and_rejected_ones_leave_the_lrm_labels() {
        let dir = tempfile::tempdir().unwrap();
        let drafts = Drafts {
            recording: "match.mcap".into(),
            frames: vec![
                Frame {
                    file: "images/match_000010.jpg".into(),
                    seq: 10,
                    width: 400,
                    height: 200,
                    plates: vec![
                        plate("red", "3", Status::Accepted),
                        plate("red", "4", Status::Rejected),
                        plate("blue", "", Status::Draft),
                        plate("blue", "2", Status::Draft),
                    ],
                    complete: true,
                },
                Frame {
                    file: "images/match_000011.jpg".into(),
                    seq: 11,
                    width: 400,
                    height: 200,
                    plates: vec![plate("red", "sentry", Status::Corrected)],
                    complete: false,
                },
            ],
        };
        let sum = drafts.save(dir.path()).unwrap();
        assert_eq!(
            (
                sum.plates,
                sum.draft,
                sum.reviewed,
                sum.rejected,
                sum.complete_frames,
                sum.lrm_lines
            ),
            (5, 2, 2, 1, 1, 3)
        );
        let csv = std::fs::read_to_string(dir.path().join("labels.csv")).unwrap();
        let rows: Vec<&str> = csv.lines().skip(1).collect();
        assert_eq!(rows.len(), 2);
        assert!(rows[0].starts_with("images/match_000010.jpg,red,3,100.00,50.00"));
        assert!(rows[1].starts_with("images/match_000011.jpg,red,sentry,"));
        let images = std::fs::read_to_string(dir.path().join("images.csv")).unwrap();
        assert!(
            images.lines().nth(1).unwrap().contains(",small,yes,"),
            "{images}"
        );
        assert!(images.lines().nth(2).unwrap().contains(",no,"), "{images}");
        let lrm = std::fs::read_to_string(dir.path().join("labels/match_000010.txt")).unwrap();
        let classes: Vec<&str> = lrm.lines().map(|l| l.split(' ').next().unwrap()).collect();
        assert_eq!(
            classes,
            ["11", "2"],
            "the rejected 4 and the unread plate are left out"
        );
        // The state reads back as saved.
        assert_eq!(Drafts::load(dir.path()).unwrap(), drafts);
        std::fs::write(dir.path().join(DRAFTS_FILE), "{}").unwrap();
        let e = Drafts::load(dir.path()).unwrap_err();
        assert!(e.to_string().contains("from-recording"), "{e}");
    }
}
