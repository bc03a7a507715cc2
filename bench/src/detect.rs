//! `hawkeye bench detect`: the detector library against rendered arena frames with ground truth
//! over a spread of conditions ([`crate::scene`]: distance 1–8 m, plate yaw ±60°, both colours,
//! every label, low/high exposure, motion blur, noise, distractor lights), and against the real
//! frames of `../shared/data/armor_real` ([`crate::real`]).
//!
//! Sim figures: `recall` over plates within 60° of head-on and up to 6 m; `precision` counts as
//! false a detection that lies on no plate of the target colour; `label_accuracy` over matched
//! plates within 60°; corner RMS, distance and yaw errors over matched plates; time of `Detector::detect`
//! per frame on one OpenCV thread.

use crate::number_folds::NumberFolds;
pub use crate::real_score::{BarEndsBySource, RealGroup, RealReport};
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

pub(crate) fn percentile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let i = ((v.len() as f64 - 1.0) * q).round() as usize;
    v[i]
}

pub(crate) fn ratio(a: u32, b: u32) -> f64 {
    if b == 0 {
        f64::NAN
    } else {
        f64::from(a) / f64::from(b)
    }
}

pub(crate) fn centroid(c: &[[f32; 2]; 4]) -> [f64; 2] {
    let mut m = [0.0; 2];
    for p in c {
        m[0] += f64::from(p[0]) / 4.0;
        m[1] += f64::from(p[1]) / 4.0;
    }
    m
}

pub(crate) fn width_px(c: &[[f32; 2]; 4]) -> f64 {
    f64::from(c[3][0] - c[0][0]).hypot(f64::from(c[3][1] - c[0][1]))
}

/// The detection nearest to a plate's centre within the gate of `match_detections` (half the
/// plate's pixel width, at least 8 px).
pub(crate) fn nearest<'a>(corners: &[[f32; 2]; 4], dets: &'a [Armor]) -> Option<&'a Armor> {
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
    /// A folds directory of held-out number models (see [`NumberFolds`]): each real recording
    /// is then read by the model trained without it.
    pub number_folds: Option<std::path::PathBuf>,
    /// Where to write pictures of every real plate missed and every false detection on a real
    /// frame ([`crate::real_annotate`]); none when `None`.
    pub real_misses: Option<std::path::PathBuf>,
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
/// scenes and on the real frames (when the data set is found). The scenes and frames are
/// unrelated to each other, so the keypoint backend reads each whole
/// (`detector.keypoint_full_search_every` = 1): a window around the last scene's plates would
/// be a window onto nothing in particular.
pub fn run(mut cfg: Config, opts: &DetectOptions) -> Result<DetectReport> {
    opencv::core::set_num_threads(1)?;
    cfg.detector.backend = opts.backend.parse()?;
    cfg.detector.keypoint_full_search_every = 1;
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
    let mut folds = match &opts.number_folds {
        Some(dir) => Some(NumberFolds::load(
            dir,
            &cfg.detector,
            &cfg.camera,
            Some(crate::scene::GRAVITY_CAMERA),
        )?),
        None => None,
    };
    let mut misses = match &opts.real_misses {
        Some(dir) => Some(crate::real_annotate::MissWriter::new(dir)?),
        None => None,
    };
    let real = crate::real_score::score(&mut det, &cfg.detector, folds.as_mut(), misses.as_mut())?;
    if let (Some(m), Some(dir)) = (&misses, &opts.real_misses) {
        tracing::info!(
            "{} pictures of real misses and false detections in {}",
            m.written,
            dir.display()
        );
    }
    Ok(tally.report(opts, cfg.detector.classifier.as_str(), real))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn view_angles_fall_in_15_degree_bands_up_to_75() {
        assert_eq!(view_band(0.0), 0);
        assert_eq!(view_band(14.9), 0);
        assert_eq!(view_band(15.0), 15);
        assert_eq!(view_band(59.0), 45);
        assert_eq!(view_band(88.0), 75);
        assert_eq!(view_band(-1.0), 0);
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
