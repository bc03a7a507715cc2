//! `hawkeye bench detect`: the detector library against rendered arena frames with ground truth
//! over a spread of conditions ([`crate::scene`]: distance 1–8 m, plate yaw ±60°, both colours,
//! every label, low/high exposure, motion blur, noise, distractor lights), and against the real
//! frames of `../shared/data/armor_real` ([`crate::real`]).
//!
//! Sim figures: `recall` over plates within 60° of head-on and up to 6 m; `precision` counts as
//! false a detection that lies on no plate of the target colour; `label_accuracy` over matched
//! plates within 60°; corner RMS, distance and yaw errors over matched plates; time of `Detector::detect`
//! per frame on one OpenCV thread.

use crate::real::{self, RealImage};
use crate::scene::{sample_scene, Scene, SceneRenderer, Spread};
use crate::score::{view_angle_bin, ANGLE_BIN_DEG};
use anyhow::{Context, Result};
use hawkeye_detector::Detector;
use hawkeye_shared::frames::quat_from_wire;
use hawkeye_shared::messages::{Armor, ArmorColor, ArmorList, Truth, TruthPlate};
use hawkeye_shared::rng::SplitMix64;
use hawkeye_shared::Config;
use hawkeye_sim::truth::match_detections;
use nalgebra::Vector3;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

/// Plates within this view angle count for recall, degrees.
const RECALL_MAX_VIEW_DEG: f32 = 60.0;
/// Plates up to this distance count for recall, metres.
const RECALL_MAX_DISTANCE_M: f64 = 6.0;

/// Recall of one distance bucket.
#[derive(Debug, Serialize)]
pub struct DistanceBucket {
    /// Bucket centre, metres (plates within ±0.5 m).
    pub m: u32,
    /// Found / visible plates within 60°.
    pub recall: f64,
    /// Plates counted.
    pub plates: u32,
    /// Distance error p95 of the bucket's matched plates, percent.
    pub distance_err_pct_p95: f64,
    /// Median signed distance error (PnP − true) of the bucket, percent: the bias.
    pub distance_bias_pct_p50: f64,
}

/// Figures of the frames under one condition.
#[derive(Debug, Serialize)]
pub struct ConditionReport {
    /// The condition, e.g. "blur_px=7" or "exposure=low".
    pub condition: String,
    /// Found / visible plates within 60° and 6 m.
    pub recall: f64,
    /// Plates counted.
    pub plates: u32,
    /// Matched plates with the right label / matched plates.
    pub label_accuracy: f64,
    /// Distance error p95, percent.
    pub distance_err_pct_p95: f64,
    /// Median signed distance error (PnP − true), percent: the bias.
    pub distance_bias_pct_p50: f64,
    /// RMS of the light-bar end points, pixels.
    pub corner_rms_px: f64,
    /// Yaw error p95, degrees.
    pub yaw_err_deg_p95: f64,
}

/// Figures of the plates seen within one 15° band of view angles (all distances).
#[derive(Debug, Serialize)]
pub struct ViewAngleBucket {
    /// Lower edge of the band, degrees between the plate normal and the line of sight (the
    /// band is `deg` to `deg + 15`; the last one, 75, holds everything steeper).
    pub deg: u32,
    /// Visible plates in the band.
    pub plates: u32,
    /// Found / visible plates in the band.
    pub recall: f64,
    /// Distance error p95 of the band's matched plates, percent.
    pub distance_err_pct_p95: f64,
    /// Yaw error p95, degrees.
    pub yaw_err_deg_p95: f64,
    /// RMS of the light-bar end points, pixels.
    pub corner_rms_px: f64,
}

/// The 15° view-angle band (lower edge, degrees) of a plate seen at `deg`: the monitor's bins
/// ([`view_angle_bin`]), so `run --json` and this bench band alike.
fn view_band(deg: f32) -> u32 {
    view_angle_bin(deg) as u32 * ANGLE_BIN_DEG as u32
}

/// Counts and errors of one group of plates (all of them, one condition, one view-angle band,
/// one distance bucket).
#[derive(Debug, Default)]
struct Tally {
    plates: u32,
    found: u32,
    matched: u32,
    label_ok: u32,
    dist_err: Vec<f64>,
    dist_signed: Vec<f64>,
    yaw_err: Vec<f64>,
    sq_corner: f64,
    n_corner: u32,
}

/// Real-frame figures.
#[derive(Debug, Serialize)]
pub struct RealReport {
    /// Plates of known colour (with light-bar points or a box): the recall base.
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

/// The whole report (`--json` prints it as one object).
#[derive(Debug, Serialize)]
pub struct DetectReport {
    /// Detector backend.
    pub backend: String,
    /// Frames rendered.
    pub frames: usize,
    /// Found / visible plates within 60° and 6 m.
    pub recall: f64,
    /// Detections on a target plate / all detections.
    pub precision: f64,
    /// Matched plates within 60° with the right label / matched plates within 60°.
    pub label_accuracy: f64,
    /// RMS of the light-bar end points of matched plates, pixels.
    pub corner_rms_px: f64,
    /// p95 of |PnP distance − true distance| / true distance, percent.
    pub distance_err_pct_p95: f64,
    /// p95 of the plate-yaw error (normal direction about the camera's y axis), degrees.
    pub yaw_err_deg_p95: f64,
    /// Median `Detector::detect` time, ms (one OpenCV thread, one ONNX Runtime thread).
    pub ms_per_frame_p50: f64,
    /// 99th percentile of the same, ms.
    pub ms_per_frame_p99: f64,
    /// Recall (within 60°) per distance bucket 1–8 m.
    pub by_distance: Vec<DistanceBucket>,
    /// The real frames; absent when the data set is not found.
    pub real: Option<RealReport>,
    /// Number classifier in use.
    pub classifier: String,
    /// Visible plates within 60° and 6 m.
    pub plates: u32,
    /// Matched plates within 60°.
    pub matched: u32,
    /// Label accuracy over every matched visible plate (up to 75°).
    pub label_accuracy_all_angles: f64,
    /// Detections on no target plate.
    pub false_positives: u32,
    /// Labelled detections (label ≠ 0) on no target plate.
    pub false_positives_labelled: u32,
    /// Recall within 60° over every distance (1–8 m).
    pub recall_all_distances: f64,
    /// Distance error p95 of plates at 4.5–5.5 m, percent.
    pub distance_err_pct_p95_at_5m: f64,
    /// Median signed distance error (PnP − true), percent: the bias.
    pub distance_bias_pct_p50: f64,
    /// The same figures per image condition (exposure, blur, noise, distractors).
    pub by_condition: Vec<ConditionReport>,
    /// Distance error p95 of plates at 4.5–5.5 m seen within 60° (the recall spread), percent.
    pub distance_err_pct_p95_at_5m_within_60deg: f64,
    /// Recall and geometry per 15° band of view angle (all distances).
    pub by_view_angle: Vec<ViewAngleBucket>,
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let i = ((v.len() as f64 - 1.0) * q).round() as usize;
    v[i]
}

fn ratio(a: u32, b: u32) -> f64 {
    if b == 0 {
        f64::NAN
    } else {
        f64::from(a) / f64::from(b)
    }
}

fn centroid(c: &[[f32; 2]; 4]) -> [f64; 2] {
    let mut m = [0.0; 2];
    for p in c {
        m[0] += f64::from(p[0]) / 4.0;
        m[1] += f64::from(p[1]) / 4.0;
    }
    m
}

fn width_px(c: &[[f32; 2]; 4]) -> f64 {
    f64::from(c[3][0] - c[0][0]).hypot(f64::from(c[3][1] - c[0][1]))
}

/// The detection nearest to a plate's centre within the gate of `match_detections` (half the
/// plate's pixel width, at least 8 px).
fn nearest<'a>(corners: &[[f32; 2]; 4], dets: &'a [Armor]) -> Option<&'a Armor> {
    let t = centroid(corners);
    let gate = (width_px(corners) / 2.0).max(8.0);
    dets.iter()
        .map(|d| {
            let c = centroid(&d.corners);
            ((c[0] - t[0]).hypot(c[1] - t[1]), d)
        })
        .filter(|(e, _)| *e < gate)
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, d)| d)
}

/// Yaw of a plate normal about the camera's y axis, degrees.
fn yaw_deg(n: &Vector3<f64>) -> f64 {
    n.x.atan2(n.z).to_degrees()
}

/// The backends `bench detect --backend` takes.
pub const BACKENDS: [&str; 2] = ["classical", "keypoint"];

/// What `bench detect` measures.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DetectOptions {
    /// Detector backend, one of [`BACKENDS`] (overrides `detector.backend`).
    pub backend: String,
    /// Arena frames to render.
    pub frames: usize,
    /// Seed of the scene generator.
    pub seed: u64,
}

impl Tally {
    /// Found / visible plates.
    fn recall(&self) -> f64 {
        ratio(self.found, self.plates)
    }

    /// Matched plates with the right label / matched plates.
    fn label_accuracy(&self) -> f64 {
        ratio(self.label_ok, self.matched)
    }

    /// RMS of the light-bar end points, pixels.
    fn corner_rms_px(&self) -> f64 {
        (self.sq_corner / f64::from(self.n_corner.max(1))).sqrt()
    }
}

/// Everything `bench detect` counts over the rendered frames.
#[derive(Debug, Default)]
struct SimTally {
    /// `Detector::detect` time per frame, ms.
    times_ms: Vec<f64>,
    /// Every plate: recall and label accuracy within 60° (recall up to 6 m), geometry of all.
    all: Tally,
    /// The same per image condition.
    conditions: BTreeMap<String, Tally>,
    /// Recall and geometry per 15° band of view angle.
    views: BTreeMap<u32, Tally>,
    /// Per distance bucket 1–8 m (index = metres): recall within 60°, distance errors of all.
    by_distance: [Tally; 9],
    /// Distance errors of plates at 4.5–5.5 m within 60°.
    dist_5m_within: Vec<f64>,
    /// Visible plates within 60° at any distance, and those found.
    all60: u32,
    found60: u32,
    /// Matched visible plates at any angle, and those with the right label.
    matched_all: u32,
    label_ok_all: u32,
    /// Detections, those on no target plate, and those of them with a label.
    dets_total: u32,
    fp: u32,
    fp_labelled: u32,
}

impl SimTally {
    /// `f` applied to the overall tally and to that of each of the frame's conditions `keys`.
    fn each(&mut self, keys: &[String], f: impl Fn(&mut Tally)) {
        f(&mut self.all);
        for k in keys {
            f(self.conditions.entry(k.clone()).or_default());
        }
    }

    /// Scores one frame's detections `list` against its truth.
    fn add_frame(&mut self, keys: &[String], truth: &Truth, list: &ArmorList, color: ArmorColor) {
        let m = match_detections(truth, list, color);
        let targets: Vec<&TruthPlate> = truth
            .plates()
            .iter()
            .filter(|p| p.color == color as u8)
            .collect();
        let visible: Vec<&TruthPlate> =
            targets.iter().copied().filter(|p| p.visible == 1).collect();
        self.add_recall(keys, &visible, &m.by_angle);
        self.matched_all += m.matched.len() as u32;
        self.label_ok_all += m.matched.iter().filter(|x| x.label_ok).count() as u32;
        // Geometry of each visible plate's nearest detection.
        for p in &visible {
            if let Some(d) = nearest(&p.corners_px, list.armors()) {
                self.add_geometry(keys, p, d);
            }
        }
        // False positives: detections on no plate of the target colour (any view angle).
        for d in list.armors() {
            self.dets_total += 1;
            if targets
                .iter()
                .all(|p| nearest(&p.corners_px, std::slice::from_ref(d)).is_none())
            {
                self.fp += 1;
                self.fp_labelled += (d.label != 0) as u32;
            }
        }
    }

    /// Recall of the visible target plates (`by_angle`: their view angles and whether each was
    /// matched, in the same order).
    fn add_recall(&mut self, keys: &[String], visible: &[&TruthPlate], by_angle: &[(f32, bool)]) {
        for (p, &(angle, hit)) in visible.iter().zip(by_angle) {
            let c = p.center_camera;
            let d = f64::from(c[0].hypot(c[1]).hypot(c[2]));
            let v = self.views.entry(view_band(angle)).or_default();
            v.plates += 1;
            v.found += hit as u32;
            if angle > RECALL_MAX_VIEW_DEG {
                continue;
            }
            self.all60 += 1;
            self.found60 += hit as u32;
            let b = &mut self.by_distance[(d.round() as usize).clamp(1, 8)];
            b.plates += 1;
            b.found += hit as u32;
            if d <= RECALL_MAX_DISTANCE_M {
                self.each(keys, |t| {
                    t.plates += 1;
                    t.found += hit as u32;
                });
            }
        }
    }

    /// Label, corners, distance and yaw of the detection `d` nearest to the visible plate `p`.
    fn add_geometry(&mut self, keys: &[String], p: &TruthPlate, d: &Armor) {
        let within = p.view_angle_deg <= RECALL_MAX_VIEW_DEG;
        let label_ok = (d.label == p.label) as u32;
        let mut sq = 0.0;
        for (a, b) in d.corners.iter().zip(&p.corners_px) {
            sq += f64::from(a[0] - b[0]).powi(2) + f64::from(a[1] - b[1]).powi(2);
        }
        let band = view_band(p.view_angle_deg);
        let view = self.views.entry(band).or_default();
        view.sq_corner += sq;
        view.n_corner += 4;
        self.each(keys, |t| {
            t.sq_corner += sq;
            t.n_corner += 4;
            if within {
                t.matched += 1;
                t.label_ok += label_ok;
            }
        });
        let c = p.center_camera;
        let true_d = f64::from(c[0].hypot(c[1]).hypot(c[2]));
        let est_d = f64::from(d.position[0].hypot(d.position[1]).hypot(d.position[2]));
        let signed = (est_d - true_d) / true_d * 100.0;
        let e = signed.abs();
        self.each(keys, |t| {
            t.dist_err.push(e);
            t.dist_signed.push(signed);
        });
        let m = (true_d.round() as usize).clamp(1, 8);
        self.by_distance[m].dist_err.push(e);
        self.by_distance[m].dist_signed.push(signed);
        if m == 5 && within {
            self.dist_5m_within.push(e);
        }
        let view = self.views.entry(band).or_default();
        view.dist_err.push(e);
        if let Some(q) = quat_from_wire(d.orientation) {
            let n_est = q * Vector3::z();
            let tn = p.normal_base;
            // Truth normal is outward; the detector's plate +z points into the plate.
            let n_true = -Vector3::new(f64::from(tn[0]), f64::from(tn[1]), f64::from(tn[2]));
            let mut e = (yaw_deg(&n_est) - yaw_deg(&n_true)).abs();
            if e > 180.0 {
                e = 360.0 - e;
            }
            view.yaw_err.push(e);
            self.each(keys, |t| t.yaw_err.push(e));
        }
    }

    /// The report of the rendered frames (with `real` and the run's description).
    fn report(
        mut self,
        opts: &DetectOptions,
        classifier: &str,
        real: Option<RealReport>,
    ) -> DetectReport {
        let all = &mut self.all;
        DetectReport {
            backend: opts.backend.clone(),
            frames: opts.frames,
            recall: all.recall(),
            precision: ratio(self.dets_total - self.fp, self.dets_total),
            label_accuracy: all.label_accuracy(),
            corner_rms_px: all.corner_rms_px(),
            distance_err_pct_p95: percentile(&mut all.dist_err, 0.95),
            yaw_err_deg_p95: percentile(&mut all.yaw_err, 0.95),
            ms_per_frame_p50: percentile(&mut self.times_ms, 0.5),
            ms_per_frame_p99: percentile(&mut self.times_ms, 0.99),
            by_distance: (1..=8)
                .map(|m| {
                    let b = &mut self.by_distance[m];
                    DistanceBucket {
                        m: m as u32,
                        recall: b.recall(),
                        plates: b.plates,
                        distance_err_pct_p95: percentile(&mut b.dist_err, 0.95),
                        distance_bias_pct_p50: percentile(&mut b.dist_signed, 0.5),
                    }
                })
                .collect(),
            real,
            classifier: classifier.to_string(),
            plates: all.plates,
            matched: all.matched,
            label_accuracy_all_angles: ratio(self.label_ok_all, self.matched_all),
            false_positives: self.fp,
            false_positives_labelled: self.fp_labelled,
            recall_all_distances: ratio(self.found60, self.all60),
            distance_err_pct_p95_at_5m: percentile(&mut self.by_distance[5].dist_err, 0.95),
            distance_bias_pct_p50: percentile(&mut all.dist_signed, 0.5),
            by_condition: self
                .conditions
                .into_iter()
                .map(|(condition, mut t)| ConditionReport {
                    condition,
                    recall: t.recall(),
                    plates: t.plates,
                    label_accuracy: t.label_accuracy(),
                    distance_err_pct_p95: percentile(&mut t.dist_err, 0.95),
                    distance_bias_pct_p50: percentile(&mut t.dist_signed, 0.5),
                    corner_rms_px: t.corner_rms_px(),
                    yaw_err_deg_p95: percentile(&mut t.yaw_err, 0.95),
                })
                .collect(),
            distance_err_pct_p95_at_5m_within_60deg: percentile(&mut self.dist_5m_within, 0.95),
            by_view_angle: self
                .views
                .into_iter()
                .map(|(deg, mut t)| ViewAngleBucket {
                    deg,
                    plates: t.plates,
                    recall: t.recall(),
                    distance_err_pct_p95: percentile(&mut t.dist_err, 0.95),
                    yaw_err_deg_p95: percentile(&mut t.yaw_err, 0.95),
                    corner_rms_px: t.corner_rms_px(),
                })
                .collect(),
        }
    }
}

/// The image conditions of a scene, as `by_condition` names them.
fn condition_keys(scene: &Scene) -> [String; 6] {
    [
        format!("exposure={:?}", scene.exposure).to_lowercase(),
        format!("blur_px={}", scene.blur_px),
        format!("noise={}", scene.noise),
        format!("distractors={}", scene.distractors.min(1)),
        format!("other_color_plate={}", scene.other_color_plate),
        format!("real_look={}", scene.real_look),
    ]
}

/// `hawkeye bench detect`: the detector of `cfg` with `opts.backend` on `opts.frames` rendered
/// scenes and on the real frames (when the data set is found).
pub fn run(mut cfg: Config, opts: &DetectOptions) -> Result<DetectReport> {
    opencv::core::set_num_threads(1)?;
    cfg.detector.backend = opts.backend.parse()?;
    let mut det =
        Detector::new(&cfg.detector, &cfg.camera).context("cannot set up the detector")?;
    // The scenes are built in the frame of a level camera: gravity is camera +y.
    det.set_gravity(Some(crate::scene::GRAVITY_CAMERA));
    let mut scenes = SceneRenderer::new(&cfg);
    let mut rng = SplitMix64(opts.seed);
    let spread = Spread {
        distance_m: [1.0, 8.0],
        max_yaw_deg: 60.0,
    };
    let (w, h, stride) = (scenes.width, scenes.height, scenes.stride() as u32);
    let mut tally = SimTally {
        times_ms: Vec::with_capacity(opts.frames),
        ..SimTally::default()
    };
    let mut list = ArmorList::default();
    for i in 0..opts.frames {
        let scene = sample_scene(i, &spread, scenes.camera(), &mut rng);
        let truth = scenes.render(&scene, &mut rng);
        let keys = condition_keys(&scene);
        let t0 = Instant::now();
        det.detect(&scenes.frame, w, h, stride, scene.color, &mut list)?;
        tally.times_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        tally.add_frame(&keys, &truth, &list, scene.color);
    }
    let real = match real::data_dir() {
        Some(dir) => Some(score_real(&dir, &mut det)?),
        None => {
            eprintln!(
                "hawkeye: ../shared/data/armor_real not found (set {}); no real figures",
                real::ARMOR_REAL_ENV
            );
            None
        }
    };
    Ok(tally.report(opts, cfg.detector.classifier.as_str(), real))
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

/// Scores the detector on the real frames (both colours searched in every image; where both
/// find the same plate, the better-read detection stays).
fn score_real(dir: &Path, det: &mut Detector) -> Result<RealReport> {
    let images: Vec<RealImage> = real::load(dir)?;
    let mut r = RealReport {
        plates: 0,
        recall: 0.0,
        color_accuracy: 0.0,
        label_accuracy: 0.0,
        false_positives_per_image: 0.0,
        bar_end_err_px_p95: 0.0,
        bar_end_along_px_p50: 0.0,
        bar_end_across_px_p95: 0.0,
        bar_ends_by_source: Vec::new(),
        plates_with_corners: 0,
        recall_corners: 0.0,
        recall_boxes: 0.0,
        labelled_matched: 0,
        fully_annotated_images: 0,
        images: images.len() as u32,
    };
    let (mut found, mut color_ok, mut color_n) = (0u32, 0u32, 0u32);
    let (mut found_corners, mut label_ok) = (0u32, 0u32);
    let (mut boxes, mut found_boxes) = (0u32, 0u32);
    let mut fps = 0u32;
    let mut bar_err = Vec::new();
    let (mut bar_along, mut bar_across) = (Vec::new(), Vec::new());
    // Source → (errors, along, |across|).
    type Errors = (Vec<f64>, Vec<f64>, Vec<f64>);
    let mut by_source: std::collections::BTreeMap<String, Errors> = Default::default();
    let mut list = ArmorList::default();
    for img in &images {
        let (bgr, w, h) = real::decode_bgr(&dir.join(&img.file))?;
        let dets = detect_both_colors(det, &bgr, (w, h), &mut list)?;
        let in_box = |b: &[f32; 4], d: &Armor| {
            let c = centroid(&d.corners);
            let g = 0.15 * f64::from(b[2] - b[0]);
            c[0] >= f64::from(b[0]) - g
                && c[0] <= f64::from(b[2]) + g
                && c[1] >= f64::from(b[1]) - g
                && c[1] <= f64::from(b[3]) + g
        };
        for p in &img.plates {
            let hit = if let Some(pts) = &p.points {
                r.plates_with_corners += 1;
                nearest(pts, &dets).copied()
            } else if let Some(b) = &p.bbox {
                boxes += 1;
                let hit = dets.iter().find(|d| in_box(b, d)).copied();
                found_boxes += hit.is_some() as u32;
                hit
            } else {
                None
            };
            if p.points.is_some() {
                found_corners += hit.is_some() as u32;
            }
            if let Some(color) = p.color {
                r.plates += 1;
                found += hit.is_some() as u32;
                if let Some(d) = hit {
                    color_n += 1;
                    color_ok += (d.color == color as u8) as u32;
                }
            }
            if let (Some(d), Some(lbl)) = (hit, p.label) {
                r.labelled_matched += 1;
                label_ok += (d.label == lbl) as u32;
            }
            if let (Some(d), Some(pts)) = (hit, &p.points) {
                for (k, (a, b)) in d.corners.iter().zip(pts).enumerate() {
                    bar_err.push(f64::from(a[0] - b[0]).hypot(f64::from(a[1] - b[1])));
                    // The other end of the same bar (points run left top, left bottom,
                    // right bottom, right top).
                    let (along, across) = along_across(*a, *b, pts[[1, 0, 3, 2][k]]);
                    bar_along.push(along);
                    bar_across.push(across.abs());
                    let s = by_source.entry(label_source(&img.file)).or_default();
                    s.0.push(*bar_err.last().unwrap_or(&0.0));
                    s.1.push(along);
                    s.2.push(across.abs());
                }
            }
        }
        if img.fully_annotated {
            r.fully_annotated_images += 1;
            for d in &dets {
                let on_plate = img.plates.iter().any(|p| match (&p.points, &p.bbox) {
                    (Some(pts), _) => nearest(pts, std::slice::from_ref(d)).is_some(),
                    (None, Some(b)) => in_box(b, d),
                    _ => false,
                });
                fps += (!on_plate) as u32;
            }
        }
    }
    r.recall = ratio(found, r.plates);
    r.color_accuracy = ratio(color_ok, color_n);
    r.label_accuracy = ratio(label_ok, r.labelled_matched);
    r.false_positives_per_image = ratio(fps, r.fully_annotated_images);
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
    r.recall_corners = ratio(found_corners, r.plates_with_corners);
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
    fn view_angles_fall_in_15_degree_bands_up_to_75() {
        assert_eq!(view_band(0.0), 0);
        assert_eq!(view_band(14.9), 0);
        assert_eq!(view_band(15.0), 15);
        assert_eq!(view_band(59.0), 45);
        assert_eq!(view_band(88.0), 75);
        assert_eq!(view_band(-1.0), 0);
    }

    #[test]
    fn label_sources_are_name_prefixes() {
        assert_eq!(label_source("images/purdue_easy_0001.jpg"), "purdue");
        assert_eq!(label_source("images/pylrm_03.jpg"), "pylrm");
        assert_eq!(label_source("aichal.jpg"), "aichal");
    }
    use nalgebra::{Rotation3, UnitQuaternion};

    fn rotation_yaw_deg(r: &Rotation3<f64>) -> f64 {
        yaw_deg(&(r * Vector3::z()))
    }

    #[test]
    fn percentiles_pick_the_ranked_value() {
        let mut v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&mut v, 0.5), 51.0);
        assert_eq!(percentile(&mut v, 0.95), 95.0);
        assert!(percentile(&mut [], 0.5).is_nan());
    }

    #[test]
    fn plate_yaw_is_measured_about_the_camera_y_axis() {
        let r = Rotation3::from_axis_angle(&Vector3::y_axis(), 30f64.to_radians());
        assert!((rotation_yaw_deg(&r) - 30.0).abs() < 1e-9);
        let q = UnitQuaternion::from_rotation_matrix(&r);
        assert!((yaw_deg(&(q * Vector3::z())) - 30.0).abs() < 1e-9);
    }

    #[test]
    fn the_nearest_detection_must_lie_within_half_a_plate() {
        let plate = [[100.0, 90.0], [100.0, 110.0], [160.0, 110.0], [160.0, 90.0]];
        let a = Armor {
            corners: plate.map(|p| [p[0] + 5.0, p[1]]),
            ..Armor::default()
        };
        let b = Armor {
            corners: plate.map(|p| [p[0] + 40.0, p[1]]),
            ..Armor::default()
        };
        let dets = [b, a];
        let n = nearest(&plate, &dets).unwrap();
        assert_eq!(n.corners, a.corners);
        assert!(nearest(&plate, &[b]).is_none());
    }
}
