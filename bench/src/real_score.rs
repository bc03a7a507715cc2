//! The detector scored on the real frames of [`crate::real`] (`bench detect`'s `real` report):
//! recall, colour and number reads, false detections on fully annotated frames, light-bar end
//! errors, and the calibration of the number confidence — per data set, per recording and per
//! label, because frames of one recording are nearly identical and a figure pooled over frames
//! hides which recording a detector fails on.

use crate::detect::{centroid, nearest, percentile, ratio, width_px};
use crate::number_folds::NumberFolds;
use crate::real::{self, RealImage, RealPlate};
use crate::real_annotate::{Frame, MissWriter};
use anyhow::Result;
use hawkeye_detector::Detector;
use hawkeye_detector::LightBar;
use hawkeye_shared::config::DetectorConfig;
use hawkeye_shared::messages::{label, Armor, ArmorColor, ArmorList};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Real-frame figures.
#[derive(Debug, Default, Serialize)]
pub struct RealReport {
    /// Plates of known colour that can be located (light-bar points, a box, or the only plate of
    /// its colour in the image): the recall base.
    pub plates: u32,
    /// Found / plates of known colour.
    pub recall: f64,
    /// Matched plates whose detection has the labelled colour.
    pub color_accuracy: f64,
    /// Matched plates of known label read correctly.
    pub label_accuracy: f64,
    /// Detections on no labelled plate per fully annotated image.
    pub false_positives_per_image: f64,
    /// p95 distance of detected light-bar end points from the labelled ones, pixels.
    pub bar_end_err_px_p95: f64,
    /// Median signed error of the detected end points along the labelled bar, pixels
    /// (positive: beyond the labelled end, negative: inside the bar). A labelling convention
    /// (where on the bloom an end is marked) shows here, not across the bar.
    pub bar_end_along_px_p50: f64,
    /// p95 distance of the detected end points from the labelled bar's axis, pixels.
    pub bar_end_across_px_p95: f64,
    /// The bar-end figures per source of the labels (`purdue`: that team's threshold
    /// detector; `pylrm`: hand-labelled).
    pub bar_ends_by_source: Vec<BarEndsBySource>,
    /// Plates with light-bar points.
    pub plates_with_corners: u32,
    /// Found / plates with light-bar points.
    pub recall_corners: f64,
    /// Plates with a box only (tiny `aichal_*` plates, colour unknown): found / all.
    pub recall_boxes: f64,
    /// Matched plates of known label.
    pub labelled_matched: u32,
    /// Fully annotated images.
    pub fully_annotated_images: u32,
    /// Images.
    pub images: u32,
    /// Expected calibration error of the number reads of matched `armor_real` plates of known
    /// label (15 equal bins of the reported confidence; reads of "no number" left out): how far
    /// the confidence is from the share of reads that are right.
    pub label_ece: f64,
    /// The folds directory whose held-out number models read the real frames
    /// (`bench detect --number-folds`), or null when the shipped model read them all: its
    /// number figures are then on its own training frames.
    pub number_folds: Option<String>,
    /// With `number_folds`: the recordings no fold held out, read by the shipped model.
    pub recordings_not_held_out: Vec<String>,
    /// Every real set scored as a whole (`armor_real`, and `armor_boxes` when it is found).
    pub sets: Vec<RealGroup>,
    /// The same figures per recording (frames of one recording are nearly identical: real
    /// figures are compared by recording, never by frame), both sets.
    pub by_recording: Vec<RealGroup>,
    /// The same figures per labelled plate label (`1`–`5`, `outpost`, `sentry`, `base`,
    /// `unlabelled`), both sets; the false-positive fields are left at zero there.
    pub by_label: Vec<RealGroup>,
}

/// The figures of one group of real plates: a data set, a recording or a label.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RealGroup {
    /// The group (`armor_real`, `armor_boxes/koala_blue_1`, `3`, …).
    pub name: String,
    /// Images of the group (0 for label groups).
    pub images: u32,
    /// Plates of known colour that can be located (see [`RealReport::plates`]).
    pub plates: u32,
    /// Found / plates.
    pub recall: f64,
    /// Found plates whose detection has the labelled colour.
    pub color_accuracy: f64,
    /// Found plates of known label.
    pub labelled_matched: u32,
    /// Found plates of known label read right / found plates of known label.
    pub label_accuracy: f64,
    /// Found plates of known label read as "no number" (the classifier not sure) / the same.
    pub label_unsure: f64,
    /// Found plates of known label read as another number / the same: the reads that fuse two
    /// robots in the predictor.
    pub label_wrong: f64,
    /// Expected calibration error of the number reads (see [`RealReport::label_ece`]).
    pub label_ece: f64,
    /// Mean reported confidence of the number reads.
    pub label_confidence_mean: f64,
    /// Fully annotated images of the group.
    pub fully_annotated_images: u32,
    /// Detections on no labelled plate per fully annotated image.
    pub false_positives_per_image: f64,
}

/// Bar-end figures of the plates of one label source.
#[derive(Debug, Serialize)]
pub struct BarEndsBySource {
    /// Source: the image name's prefix (`purdue`, `pylrm`).
    pub source: String,
    /// End points scored.
    pub points: u32,
    /// See [`RealReport::bar_end_err_px_p95`].
    pub err_px_p95: f64,
    /// See [`RealReport::bar_end_along_px_p50`].
    pub along_px_p50: f64,
    /// See [`RealReport::bar_end_across_px_p95`].
    pub across_px_p95: f64,
}

/// The name of the light-bar-ends set in [`RealReport::sets`].
const REAL_SET: &str = "armor_real";

/// Bins of the expected calibration error.
const ECE_BINS: usize = 15;

/// Expected calibration error of (confidence, right) pairs over [`ECE_BINS`] equal bins of
/// confidence in 0..=1: Σ (bin share) × |bin accuracy − bin mean confidence|; NaN when empty.
pub fn expected_calibration_error(reads: &[(f64, bool)]) -> f64 {
    if reads.is_empty() {
        return f64::NAN;
    }
    let mut bins = [(0u32, 0.0f64, 0u32); ECE_BINS];
    for &(conf, right) in reads {
        let k = ((conf.clamp(0.0, 1.0) * ECE_BINS as f64) as usize).min(ECE_BINS - 1);
        bins[k].0 += 1;
        bins[k].1 += conf;
        bins[k].2 += right as u32;
    }
    let n = reads.len() as f64;
    bins.iter()
        .filter(|b| b.0 > 0)
        .map(|&(count, sum, right)| {
            let c = f64::from(count);
            c / n * (f64::from(right) / c - sum / c).abs()
        })
        .sum()
}

/// The name of a label group.
fn label_name(l: Option<u8>) -> String {
    match l {
        None => "unlabelled".into(),
        Some(label::OUTPOST) => "outpost".into(),
        Some(label::SENTRY) => "sentry".into(),
        Some(label::BASE) => "base".into(),
        Some(n) => n.to_string(),
    }
}

/// Counts behind one [`RealGroup`].
#[derive(Debug, Default, Clone)]
struct GroupTally {
    images: u32,
    plates: u32,
    found: u32,
    color_n: u32,
    color_ok: u32,
    labelled: u32,
    label_ok: u32,
    unsure: u32,
    reads: Vec<(f64, bool)>,
    fully_annotated_images: u32,
    false_positives: u32,
}

impl GroupTally {
    /// Adds one plate and what matched it; a plate that cannot be located
    /// ([`locatable`]) is left out.
    fn plate(&mut self, img: &RealImage, p: &RealPlate, hit: Option<&Armor>) {
        if !locatable(img, p) {
            return;
        }
        if let Some(color) = p.color {
            self.plates += 1;
            self.found += hit.is_some() as u32;
            if let Some(d) = hit {
                self.color_n += 1;
                self.color_ok += (d.color == color as u8) as u32;
            }
        }
        if let (Some(d), Some(lbl)) = (hit, p.label) {
            self.labelled += 1;
            self.label_ok += (d.label == lbl) as u32;
            if d.label == label::NONE {
                self.unsure += 1;
            } else {
                self.reads.push((f64::from(d.confidence), d.label == lbl));
            }
        }
    }

    /// Adds one image: its plates' matches (`hits`, in plate order) and, on a fully annotated
    /// image, its false detections.
    fn image(&mut self, img: &RealImage, hits: &[Option<Armor>], fps: Option<u32>) {
        self.images += 1;
        for (p, hit) in img.plates.iter().zip(hits) {
            self.plate(img, p, hit.as_ref());
        }
        if let Some(n) = fps {
            self.fully_annotated_images += 1;
            self.false_positives += n;
        }
    }

    fn report(&self, name: String) -> RealGroup {
        let conf_mean = if self.reads.is_empty() {
            f64::NAN
        } else {
            self.reads.iter().map(|r| r.0).sum::<f64>() / self.reads.len() as f64
        };
        RealGroup {
            name,
            images: self.images,
            plates: self.plates,
            recall: ratio(self.found, self.plates),
            color_accuracy: ratio(self.color_ok, self.color_n),
            labelled_matched: self.labelled,
            label_accuracy: ratio(self.label_ok, self.labelled),
            label_unsure: ratio(self.unsure, self.labelled),
            label_wrong: ratio(self.labelled - self.label_ok - self.unsure, self.labelled),
            label_ece: expected_calibration_error(&self.reads),
            label_confidence_mean: conf_mean,
            fully_annotated_images: self.fully_annotated_images,
            false_positives_per_image: ratio(self.false_positives, self.fully_annotated_images),
        }
    }
}

/// The group tallies of a whole `bench detect` real run: per set, recording and label.
#[derive(Debug, Default)]
pub struct RealGroups {
    sets: BTreeMap<String, GroupTally>,
    recordings: BTreeMap<String, GroupTally>,
    labels: BTreeMap<String, GroupTally>,
}

impl RealGroups {
    /// Adds one scored image of `set`: its plates' matches (`hits`, in plate order) and, on a
    /// fully annotated image, its false detections.
    fn image(&mut self, set: &str, img: &RealImage, hits: &[Option<Armor>], fps: Option<u32>) {
        let by_set = self.sets.entry(set.to_string()).or_default();
        by_set.image(img, hits, fps);
        let by_recording = self.recordings.entry(img.recording.clone()).or_default();
        by_recording.image(img, hits, fps);
        for (p, hit) in img.plates.iter().zip(hits) {
            self.labels
                .entry(label_name(p.label))
                .or_default()
                .plate(img, p, hit.as_ref());
        }
    }

    /// Writes the groups into `r`.
    fn report_into(&self, r: &mut RealReport) {
        let all = |m: &BTreeMap<String, GroupTally>| -> Vec<RealGroup> {
            m.iter().map(|(k, t)| t.report(k.clone())).collect()
        };
        r.sets = all(&self.sets);
        r.by_recording = all(&self.recordings);
        r.by_label = all(&self.labels);
    }
}

/// The detections of both colours in one BGR8 image; where both find the same plate, the
/// better-read detection (a label, then the higher confidence) stays.
fn detect_both_colors(
    det: &mut Detector,
    bgr: &[u8],
    (w, h): (u32, u32),
    list: &mut ArmorList,
) -> Result<Vec<Armor>> {
    let mut dets: Vec<Armor> = Vec::new();
    for color in [ArmorColor::Red, ArmorColor::Blue] {
        det.detect(bgr, w, h, w * 3, color, list)?;
        for a in list.armors() {
            let dup = dets.iter().position(|d| {
                let (p, q) = (centroid(&d.corners), centroid(&a.corners));
                (p[0] - q[0]).hypot(p[1] - q[1]) < width_px(&d.corners).max(8.0) / 2.0
            });
            match dup {
                Some(k)
                    if (a.label != 0, a.confidence) > (dets[k].label != 0, dets[k].confidence) =>
                {
                    dets[k] = *a
                }
                Some(_) => {}
                None => dets.push(*a),
            }
        }
    }
    Ok(dets)
}

/// Whether detection `d` lies on the box-labelled plate `b`: its centre inside the box grown by
/// 15 % of the box width.
fn in_box(b: &[f32; 4], d: &Armor) -> bool {
    let c = centroid(&d.corners);
    let g = 0.15 * f64::from(b[2] - b[0]);
    c[0] >= f64::from(b[0]) - g
        && c[0] <= f64::from(b[2]) + g
        && c[1] >= f64::from(b[1]) - g
        && c[1] <= f64::from(b[3]) + g
}

/// Whether a plate can be scored: it has light-bar points or a box, or it is the only plate of
/// its colour in its image (some real frames name their plates without placing them).
fn locatable(img: &RealImage, p: &RealPlate) -> bool {
    p.points.is_some()
        || p.bbox.is_some()
        || (p.color.is_some() && img.plates.iter().filter(|q| q.color == p.color).count() == 1)
}

/// The detection matching each plate of `img` (in plate order: the nearest within half a plate
/// for light-bar points, the first inside the box for a box; a plate without either, the only
/// one of its colour in the image, takes the image's one detection of that colour, if exactly
/// one) and, on a fully annotated image, the detections on no labelled plate.
fn match_image(img: &RealImage, dets: &[Armor]) -> (Vec<Option<Armor>>, Option<Vec<Armor>>) {
    let on = |p: &RealPlate, d: &Armor| match (&p.points, &p.bbox) {
        (Some(pts), _) => nearest(pts, std::slice::from_ref(d)).is_some(),
        (None, Some(b)) => in_box(b, d),
        _ => false,
    };
    let hits = img
        .plates
        .iter()
        .map(|p| match (&p.points, &p.bbox) {
            (Some(pts), _) => nearest(pts, dets).copied(),
            (None, Some(b)) => dets.iter().find(|d| in_box(b, d)).copied(),
            _ => {
                let color = p.color.map(|c| c as u8);
                let mut same = dets.iter().filter(|d| Some(d.color) == color);
                match (locatable(img, p), same.next(), same.next()) {
                    (true, Some(d), None) => Some(*d),
                    _ => None,
                }
            }
        })
        .collect::<Vec<_>>();
    for (p, d) in img.plates.iter().zip(&hits) {
        if let (Some(d), Some(lbl)) = (d, p.label) {
            if d.label != lbl {
                tracing::debug!(
                    file = %img.file,
                    truth = lbl,
                    label = d.label,
                    confidence = d.confidence,
                    size = d.size,
                    corners = ?d.corners,
                    "a real plate's number not read right"
                );
            }
        }
    }
    let fps = img.fully_annotated.then(|| {
        let mut falses = Vec::new();
        for d in dets.iter().filter(|d| !img.plates.iter().any(|p| on(p, d))) {
            tracing::debug!(
                file = %img.file,
                color = d.color,
                label = d.label,
                confidence = d.confidence,
                center = ?centroid(&d.corners),
                "false detection on a real frame"
            );
            falses.push(*d);
        }
        falses
    });
    (hits, fps)
}

/// The detector that reads each real recording: a fold's, whose number model never saw the
/// recording, when there are folds; else the shipped one.
struct Readers<'a> {
    shipped: &'a mut Detector,
    folds: Option<&'a mut NumberFolds>,
    not_held_out: BTreeSet<String>,
    /// The detector settings every reader runs with, but for the competition, which is the
    /// recording's ([`real::competition_of`]).
    cfg: DetectorConfig,
    /// Where pictures of the misses and false detections go, if anywhere.
    misses: Option<&'a mut MissWriter>,
}

impl Readers<'_> {
    fn for_recording(&mut self, recording: &str) -> &mut Detector {
        let det = match self.folds.as_deref_mut() {
            Some(f) if f.holds(recording) => f.detector_for(recording).expect("held out"),
            Some(_) => {
                self.not_held_out.insert(recording.to_string());
                &mut *self.shipped
            }
            None => &mut *self.shipped,
        };
        let competition = real::competition_of(recording);
        if self.cfg.competition != competition {
            det.set_live(&DetectorConfig {
                competition,
                ..self.cfg.clone()
            });
        } else {
            det.set_live(&self.cfg);
        }
        det
    }
}

/// Scores the detector on every real set found: `armor_real` (the report's own fields, by
/// recording and label too) and `armor_boxes` (in `sets`, `by_recording` and `by_label`).
/// With `folds`, each recording a fold held out is read by that fold's detector (see
/// [`NumberFolds`]). `None` when `armor_real` is not found.
pub fn score(
    det: &mut Detector,
    cfg: &DetectorConfig,
    folds: Option<&mut NumberFolds>,
    misses: Option<&mut MissWriter>,
) -> Result<Option<RealReport>> {
    let Some(dir) = real::data_dir() else {
        eprintln!(
            "hawkeye: ../shared/data/armor_real not found (set {}); no real figures",
            real::ARMOR_REAL_ENV
        );
        return Ok(None);
    };
    let mut groups = RealGroups::default();
    let folds_dir = folds.as_ref().map(|f| f.dir().display().to_string());
    let mut readers = Readers {
        shipped: det,
        folds,
        not_held_out: BTreeSet::new(),
        cfg: cfg.clone(),
        misses,
    };
    let mut r = score_real(&dir, &mut readers, &mut groups)?;
    match real::boxes_dir() {
        Some(dir) => score_boxes(&dir, &mut readers, &mut groups)?,
        None => eprintln!(
            "hawkeye: ../shared/data/armor_boxes not found (set {}); no boxes figures",
            real::ARMOR_BOXES_ENV
        ),
    }
    groups.report_into(&mut r);
    r.number_folds = folds_dir;
    r.recordings_not_held_out = readers.not_held_out.into_iter().collect();
    Ok(Some(r))
}

/// The number of false detections, on a fully annotated image.
fn count(falses: &Option<Vec<Armor>>) -> Option<u32> {
    falses.as_ref().map(|f| f.len() as u32)
}

/// The colour of a detection's lights.
fn color_of(d: &Armor) -> ArmorColor {
    if d.color == ArmorColor::Blue as u8 {
        ArmorColor::Blue
    } else {
        ArmorColor::Red
    }
}

/// Pictures of the plates of `img` that `det` missed or did not read and of its false detections
/// ([`MissWriter`]), each with the light bars `det` finds in its colour.
fn annotate(
    m: &mut MissWriter,
    det: &mut Detector,
    img: &RealImage,
    (bgr, width, height): (&[u8], u32, u32),
    dets: &[Armor],
    (hits, falses): (&[Option<Armor>], Option<&[Armor]>),
) -> Result<()> {
    let mut list = ArmorList::default();
    // The bars of each colour, found once per image however many plates are drawn.
    let mut found: [Option<Vec<LightBar>>; 2] = [None, None];
    let mut bars_of = |det: &mut Detector, color: ArmorColor| -> Result<Vec<LightBar>> {
        let slot = &mut found[usize::from(color == ArmorColor::Blue)];
        if slot.is_none() {
            det.detect(bgr, width, height, width * 3, color, &mut list)?;
            *slot = Some(det.light_bars().to_vec());
        }
        Ok(slot.clone().unwrap_or_default())
    };
    for (p, hit) in img.plates.iter().zip(hits) {
        let (None, Some(color)) = (hit, p.color) else {
            continue;
        };
        let bars = bars_of(det, color)?;
        let frame = Frame::new(bgr, (width, height), &bars, dets);
        m.missed(img, p, &frame)?;
    }
    for (p, hit) in img.plates.iter().zip(hits) {
        let (Some(d), Some(lbl)) = (hit, p.label) else {
            continue;
        };
        if d.label != lbl {
            let bars = bars_of(det, color_of(d))?;
            let frame = Frame::new(bgr, (width, height), &bars, dets);
            m.unread(img, d, &frame)?;
        }
    }
    for d in falses.unwrap_or_default() {
        let bars = bars_of(det, color_of(d))?;
        let frame = Frame::new(bgr, (width, height), &bars, dets);
        m.false_detection(img, d, &frame)?;
    }
    Ok(())
}

/// Scores the detector on the boxes set into `groups`.
fn score_boxes(dir: &Path, readers: &mut Readers, groups: &mut RealGroups) -> Result<()> {
    let mut list = ArmorList::default();
    for img in &real::load_boxes(dir)? {
        let (bgr, w, h) = real::decode_bgr(&dir.join(&img.file))?;
        let det = readers.for_recording(&img.recording);
        let dets = detect_both_colors(det, &bgr, (w, h), &mut list)?;
        let (hits, falses) = match_image(img, &dets);
        groups.image("armor_boxes", img, &hits, count(&falses));
        if let Some(m) = readers.misses.take() {
            let det = readers.for_recording(&img.recording);
            annotate(m, det, img, (&bgr, w, h), &dets, (&hits, falses.as_deref()))?;
            readers.misses = Some(m);
        }
    }
    Ok(())
}

/// Scores the detector on the `armor_real` frames (both colours searched in every image; where
/// both find the same plate, the better-read detection stays), adding them to `groups` too.
fn score_real(dir: &Path, readers: &mut Readers, groups: &mut RealGroups) -> Result<RealReport> {
    let images: Vec<RealImage> = real::load(dir)?;
    let mut r = RealReport {
        images: images.len() as u32,
        ..RealReport::default()
    };
    let (mut plates_with_corners, mut found_corners) = (0u32, 0u32);
    let (mut boxes, mut found_boxes) = (0u32, 0u32);
    let mut bar_err = Vec::new();
    let (mut bar_along, mut bar_across) = (Vec::new(), Vec::new());
    // Source → (errors, along, |across|).
    type Errors = (Vec<f64>, Vec<f64>, Vec<f64>);
    let mut by_source: BTreeMap<String, Errors> = Default::default();
    let mut list = ArmorList::default();
    for img in &images {
        let (bgr, w, h) = real::decode_bgr(&dir.join(&img.file))?;
        let det = readers.for_recording(&img.recording);
        let dets = detect_both_colors(det, &bgr, (w, h), &mut list)?;
        let (hits, falses) = match_image(img, &dets);
        groups.image(REAL_SET, img, &hits, count(&falses));
        if let Some(m) = readers.misses.take() {
            let det = readers.for_recording(&img.recording);
            annotate(m, det, img, (&bgr, w, h), &dets, (&hits, falses.as_deref()))?;
            readers.misses = Some(m);
        }
        for (p, hit) in img.plates.iter().zip(&hits) {
            if p.points.is_some() {
                plates_with_corners += 1;
                found_corners += hit.is_some() as u32;
            } else if p.bbox.is_some() {
                boxes += 1;
                found_boxes += hit.is_some() as u32;
            }
            let (Some(d), Some(pts)) = (hit, &p.points) else {
                continue;
            };
            let s = by_source.entry(label_source(&img.file)).or_default();
            for (k, (a, b)) in d.corners.iter().zip(pts).enumerate() {
                let err = f64::from(a[0] - b[0]).hypot(f64::from(a[1] - b[1]));
                // The other end of the same bar (points run left top, left bottom,
                // right bottom, right top).
                let (along, across) = along_across(*a, *b, pts[[1, 0, 3, 2][k]]);
                bar_err.push(err);
                bar_along.push(along);
                bar_across.push(across.abs());
                s.0.push(err);
                s.1.push(along);
                s.2.push(across.abs());
            }
        }
    }
    // The set's own tally is the whole of these frames.
    let g = match groups.sets.get(REAL_SET) {
        Some(t) => t.report(String::new()),
        None => GroupTally::default().report(String::new()),
    };
    r.plates = g.plates;
    r.recall = g.recall;
    r.color_accuracy = g.color_accuracy;
    r.label_accuracy = g.label_accuracy;
    r.labelled_matched = g.labelled_matched;
    r.label_ece = g.label_ece;
    r.fully_annotated_images = g.fully_annotated_images;
    r.false_positives_per_image = g.false_positives_per_image;
    r.bar_end_err_px_p95 = percentile(&mut bar_err, 0.95);
    r.bar_end_along_px_p50 = percentile(&mut bar_along, 0.5);
    r.bar_end_across_px_p95 = percentile(&mut bar_across, 0.95);
    r.bar_ends_by_source = by_source
        .into_iter()
        .map(
            |(source, (mut err, mut along, mut across))| BarEndsBySource {
                source,
                points: err.len() as u32,
                err_px_p95: percentile(&mut err, 0.95),
                along_px_p50: percentile(&mut along, 0.5),
                across_px_p95: percentile(&mut across, 0.95),
            },
        )
        .collect();
    r.plates_with_corners = plates_with_corners;
    r.recall_corners = ratio(found_corners, plates_with_corners);
    r.recall_boxes = ratio(found_boxes, boxes);
    Ok(r)
}

/// The label source of a real image: its name's prefix (`images/purdue_easy_0001.jpg` →
/// `purdue`).
fn label_source(file: &str) -> String {
    let name = file.rsplit('/').next().unwrap_or(file);
    name.split(['_', '.']).next().unwrap_or(name).to_string()
}

/// The error of the detected end point `found` from the labelled end `end` of a bar whose
/// other labelled end is `other`, split into (along the bar, outwards positive; across it),
/// pixels.
fn along_across(found: [f32; 2], end: [f32; 2], other: [f32; 2]) -> (f64, f64) {
    let u = [f64::from(end[0] - other[0]), f64::from(end[1] - other[1])];
    let len = u[0].hypot(u[1]).max(1e-9);
    let u = [u[0] / len, u[1] / len];
    let e = [f64::from(found[0] - end[0]), f64::from(found[1] - end[1])];
    (e[0] * u[0] + e[1] * u[1], e[1] * u[0] - e[0] * u[1])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn end_errors_split_along_and_across_the_bar() {
        // A vertical bar from (10, 0) (top) to (10, 30); the found top end is 2 px above the
        // labelled one (outwards) and 1 px to the right.
        let (along, across) = along_across([11.0, -2.0], [10.0, 0.0], [10.0, 30.0]);
        assert!((along - 2.0).abs() < 1e-9, "{along}");
        assert!((across.abs() - 1.0).abs() < 1e-9, "{across}");
        // The bottom end found 3 px inside the bar.
        let (along, across) = along_across([10.0, 27.0], [10.0, 30.0], [10.0, 0.0]);
        assert!((along + 3.0).abs() < 1e-9, "{along}");
        assert!(across.abs() < 1e-9);
    }

    #[test]
    fn label_sources_are_name_prefixes() {
        assert_eq!(label_source("images/purdue_easy_0001.jpg"), "purdue");
        assert_eq!(label_source("images/pylrm_03.jpg"), "pylrm");
        assert_eq!(label_source("aichal.jpg"), "aichal");
    }

    #[test]
    fn calibration_error_is_the_gap_between_confidence_and_accuracy() {
        // Always 0.95 sure, right half the time: 0.45 off.
        let reads: Vec<(f64, bool)> = (0..100).map(|i| (0.95, i % 2 == 0)).collect();
        assert!((expected_calibration_error(&reads) - 0.45).abs() < 1e-9);
        // 0.7 sure and right 7 times in 10, 1.0 sure and always right: calibrated.
        let mut reads: Vec<(f64, bool)> = (0..10).map(|i| (0.7, i < 7)).collect();
        reads.extend((0..10).map(|_| (1.0, true)));
        assert!(expected_calibration_error(&reads).abs() < 1e-9);
        assert!(expected_calibration_error(&[]).is_nan());
    }

    fn armor_at(c: [f32; 2], label: u8, color: ArmorColor, confidence: f32) -> Armor {
        Armor {
            corners: [[-10.0, -5.0], [-10.0, 5.0], [10.0, 5.0], [10.0, -5.0]]
                .map(|p| [p[0] + c[0], p[1] + c[1]]),
            label,
            color: color as u8,
            confidence,
            ..Armor::default()
        }
    }

    #[test]
    fn a_plate_without_a_place_matches_only_as_its_colour_s_one_plate_and_detection() {
        let named = |c: ArmorColor| RealPlate {
            color: Some(c),
            label: Some(1),
            points: None,
            bbox: None,
        };
        let img = RealImage {
            file: "x.jpg".into(),
            recording: "r".into(),
            fully_annotated: false,
            plate_size: None,
            plates: vec![
                named(ArmorColor::Blue),
                named(ArmorColor::Red),
                named(ArmorColor::Red),
            ],
        };
        let dets = [
            armor_at([10.0, 5.0], 1, ArmorColor::Blue, 0.9),
            armor_at([50.0, 5.0], 3, ArmorColor::Red, 0.9),
        ];
        let (hits, fps) = match_image(&img, &dets);
        // The lone blue plate takes the lone blue detection; two red plates cannot be told
        // apart and are left out of the figures.
        assert_eq!(hits[0].map(|d| d.label), Some(1));
        assert!(hits[1].is_none() && hits[2].is_none());
        assert!(!locatable(&img, &img.plates[1]));
        assert_eq!(fps, None);
        let mut t = GroupTally::default();
        for (p, h) in img.plates.iter().zip(&hits) {
            t.plate(&img, p, h.as_ref());
        }
        assert_eq!((t.plates, t.found, t.labelled, t.label_ok), (1, 1, 1, 1));
    }

    #[test]
    fn groups_split_by_set_recording_and_label_and_count_false_detections() {
        let plate = |b: [f32; 4], l: Option<u8>| RealPlate {
            color: Some(ArmorColor::Red),
            label: l,
            points: None,
            bbox: Some(b),
        };
        let img = |rec: &str, plates: Vec<RealPlate>| RealImage {
            file: "x.jpg".into(),
            recording: rec.into(),
            fully_annotated: true,
            plate_size: None,
            plates,
        };
        let a = img(
            "armor_boxes/a",
            vec![
                plate([0.0, 0.0, 20.0, 10.0], Some(1)),
                plate([100.0, 0.0, 120.0, 10.0], Some(2)),
            ],
        );
        let b = img(
            "armor_boxes/b",
            vec![plate([0.0, 0.0, 20.0, 10.0], Some(1))],
        );
        let mut groups = RealGroups::default();
        // Recording a: plate 1 read right, plate 2 missed, one light far away taken for a plate.
        let dets = [
            armor_at([10.0, 5.0], 1, ArmorColor::Red, 0.9),
            armor_at([300.0, 5.0], 3, ArmorColor::Red, 0.8),
        ];
        let (hits, falses) = match_image(&a, &dets);
        assert!(hits[0].is_some() && hits[1].is_none());
        assert_eq!(falses, Some(vec![dets[1]]), "the far light");
        groups.image("armor_boxes", &a, &hits, count(&falses));
        // Recording b: plate 1 read as "no number".
        let dets = [armor_at([10.0, 5.0], label::NONE, ArmorColor::Red, 0.3)];
        let (hits, falses) = match_image(&b, &dets);
        groups.image("armor_boxes", &b, &hits, count(&falses));
        let mut r = RealReport::default();
        groups.report_into(&mut r);
        assert_eq!(r.sets.len(), 1);
        let set = &r.sets[0];
        assert_eq!((set.images, set.plates), (2, 3));
        assert!((set.recall - 2.0 / 3.0).abs() < 1e-9);
        assert!((set.false_positives_per_image - 0.5).abs() < 1e-9);
        assert!((set.label_accuracy - 0.5).abs() < 1e-9);
        assert!((set.label_unsure - 0.5).abs() < 1e-9);
        assert_eq!(set.label_wrong, 0.0);
        let names: Vec<&str> = r.by_recording.iter().map(|g| g.name.as_str()).collect();
        assert_eq!(names, ["armor_boxes/a", "armor_boxes/b"]);
        assert!((r.by_recording[0].recall - 0.5).abs() < 1e-9);
        assert_eq!(r.by_recording[1].recall, 1.0);
        let labels: Vec<(&str, u32)> = r
            .by_label
            .iter()
            .map(|g| (g.name.as_str(), g.plates))
            .collect();
        assert_eq!(labels, [("1", 2), ("2", 1)]);
        assert_eq!(r.by_label[1].recall, 0.0);
    }
}
