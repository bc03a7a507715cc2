//! `[detector]`: the armor detector.

use super::{invalid, Invalid};
use serde::{Deserialize, Serialize};

string_enum! {
    /// How plates are found (`detector.backend`).
    pub enum DetectorBackend in "detector.backend", a "backend" {
        /// "classical": light bars paired by geometry.
        Classical = "classical",
        /// "keypoint": the keypoint network finds plates and corners, light bars refine them.
        Keypoint = "keypoint",
    }
}

string_enum! {
    /// The number classifier (`detector.classifier`).
    pub enum ClassifierKind in "detector.classifier", a "classifier" {
        /// "onnx": the trained model `detector.number_model`, run by ONNX Runtime.
        Onnx = "onnx",
        /// "template": correlation with the arena's glyphs.
        Template = "template",
    }
}

string_enum! {
    /// Where the keypoint backend's numbers come from (`detector.keypoint_number`).
    pub enum KeypointNumber in "detector.keypoint_number", a "number source" {
        /// "classifier": the number classifier on the refined corners.
        Classifier = "classifier",
        /// "network": the network's own class.
        Network = "network",
    }
}

string_enum! {
    /// Which competition's robots the camera sees (`detector.competition`): it decides which
    /// plate sizes exist and which numbers each size carries.
    pub enum Competition in "detector.competition", a "competition" {
        /// "rmuc": the RoboMaster University Championship and League: large plates carry 1
        /// (hero), 3–5 (balance infantry) and the base; small plates 2–7 (engineer, infantry,
        /// outpost, sentry).
        Rmuc = "rmuc",
        /// "ai_challenge": the RoboMaster AI Challenge, whose robots 1 and 2 carry small plates
        /// only.
        AiChallenge = "ai_challenge",
    }
}

impl Competition {
    /// The plate sizes ([`crate::messages::plate_size`]) robots of this competition carry.
    pub fn plate_sizes(self) -> &'static [u8] {
        use crate::messages::plate_size;
        match self {
            Competition::Rmuc => &[plate_size::SMALL, plate_size::LARGE],
            Competition::AiChallenge => &[plate_size::SMALL],
        }
    }
}

/// The armor detector: light-bar finding, the classical or keypoint backend, the number
/// classifier.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorConfig {
    /// Threshold on the enemy-colour channel that seeds light-bar blobs, 0–255 (each bar's
    /// shape is then measured on its own core, relative to its peak). Default: 100.
    pub binary_threshold: u8,
    /// Minimum mean (enemy − other) colour difference over a bar, 0–255. Default: 40.
    pub color_margin: f64,
    /// For a bar whose mean colour is too pale for `color_margin` (a core the camera clips to
    /// white, as real industrial cameras do at match exposure): the least chroma
    /// (R − B) / (R + B) of its rim, the unclipped falloff just outside the blob, that still
    /// names its colour, 0–1. Above 1 the rim test is off and pale bars are refused.
    /// Default: 0.2.
    pub rim_color_margin: f64,
    /// Minimum light-bar contour area, pixels. Default: 12.
    pub min_light_area_px: f64,
    /// Light-bar length/width ratio range. Default: [1.5, 20.0].
    pub light_ratio: [f64; 2],
    /// Maximum tilt of a light bar from vertical, degrees. Default: 40.
    pub max_light_tilt_deg: f64,
    /// Minimum ratio of the shorter to the longer bar of a pair. Default: 0.6 (labelled real
    /// pairs of steep plates reach 0.67; 0.7 lost them, and 0.6 admits no false pair in the
    /// arena bench or on the real frames).
    pub min_bar_length_ratio: f64,
    /// Bar-centre distance over mean bar length for small plates (2.4 head-on, 1.2 at 60° yaw,
    /// for 55 mm bars; real small plates measure up to 3.6 with the detector's own bar ends,
    /// their lit strips being shorter than the bars' housings). Where it overlaps the large
    /// range, a pair is tried as both sizes and the number decides. Default: [1.0, 3.8].
    pub small_center_ratio: [f64; 2],
    /// Bar-centre distance over mean bar length for large plates (4.1 head-on, 2.1 at 60° yaw,
    /// 1.4 at 70°). Default: [1.2, 5.6].
    pub large_center_ratio: [f64; 2],
    /// Maximum angle of the line joining the bar centres from horizontal, degrees. Default: 35.
    pub max_pair_angle_deg: f64,
    /// Minimum number-classifier score to accept a label, 0–1. Default: 0.55.
    pub min_label_confidence: f64,
    /// A candidate whose number classifier gives the "not a plate" class at least this
    /// probability is dropped, not reported unlabelled: the negative class is the detector's
    /// defence against lights that pair like bars (LED strips, wheel lights, the gap between
    /// two plates). 0–1; above 1 keeps every candidate (the template classifier has no negative
    /// class and never drops). Default: 0.99, which on real recordings the classifier never saw
    /// drops lights and floor reflections without dropping real plates (a lower threshold
    /// does: docs/decisions/real-frames-haze-negatives.md).
    pub negative_reject: f64,
    /// Reject labels that cannot appear on the plate's size (large: 1, 3–5, base; small: 2–7).
    /// Default: true.
    pub label_size_check: bool,
    /// The competition whose plates are seen: "rmuc" (large and small plates, the hero's 1 on
    /// large ones) or "ai_challenge" (small plates only, numbers 1 and 2). It sets which sizes a
    /// pair of bars is tried as and, with `label_size_check`, which numbers fit a size.
    /// Default: "rmuc".
    pub competition: Competition,
    /// Armor PnP: with the frame's gravity (from the IMU attitude), search the plate yaw with
    /// the plate's known 15° pitch instead of taking IPPE's pose (IPPE alone when false or when
    /// the frame has no attitude). Default: true.
    pub gravity_yaw_search: bool,
    /// Number classifier: "onnx" (the trained model `number_model`, run by ONNX Runtime) or
    /// "template" (correlation with the arena's glyphs). Default: "onnx".
    pub classifier: ClassifierKind,
    /// The ONNX number model; a relative path is looked up in the working directory, then in
    /// the hawkeye checkout the executable was built in. Default: "models/number.onnx".
    pub number_model: String,
    /// The ONNX Runtime shared library (`libonnxruntime.so.*`); empty: `ORT_DYLIB_PATH`, else
    /// the project's `.venv` (installed by `scripts/setup.sh`). `ORT_DYLIB_PATH` wins over
    /// this key. Default: "".
    pub onnxruntime_path: String,
    /// How plates are found: "classical" (light bars paired by geometry) or "keypoint" (the
    /// keypoint network `keypoint_model` finds plates and their corners, then light bars refine
    /// them). Default: "classical".
    pub backend: DetectorBackend,
    /// The keypoint backend's ONNX model (layout in the README), looked up as `number_model`.
    /// Default: "models/keypoint.onnx".
    pub keypoint_model: String,
    /// Keypoint backend: minimum objectness of a network detection, 0–1. Default: 0.5.
    pub keypoint_min_objectness: f64,
    /// Keypoint backend: detections whose corner boxes overlap a better one by more than this
    /// intersection-over-union are suppressed, 0–1. Default: 0.45.
    pub keypoint_nms_iou: f64,
    /// Keypoint backend: move each network corner pair onto the light bar found under it (the
    /// classical bar finder, sub-pixel ends); a plate without both bars keeps the network's
    /// corners. Default: true.
    pub keypoint_refine: bool,
    /// Keypoint backend: read the whole frame every this many frames; in between, only a
    /// window around the last frame's plates (and the whole frame when the window finds
    /// nothing or no plate was found). 0 or 1: every frame whole. Default: 10.
    pub keypoint_full_search_every: u32,
    /// Keypoint backend: where the number comes from: "classifier" (the number classifier on
    /// the refined corners, as the classical backend) or "network" (the network's own class).
    /// Default: "classifier".
    pub keypoint_number: KeypointNumber,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        DetectorConfig {
            binary_threshold: 100,
            color_margin: 40.0,
            rim_color_margin: 0.2,
            min_light_area_px: 12.0,
            light_ratio: [1.5, 20.0],
            max_light_tilt_deg: 40.0,
            min_bar_length_ratio: 0.6,
            small_center_ratio: [1.0, 3.8],
            large_center_ratio: [1.2, 5.6],
            max_pair_angle_deg: 35.0,
            min_label_confidence: 0.55,
            negative_reject: 0.99,
            label_size_check: true,
            competition: Competition::Rmuc,
            gravity_yaw_search: true,
            classifier: ClassifierKind::Onnx,
            number_model: "models/number.onnx".into(),
            onnxruntime_path: String::new(),
            backend: DetectorBackend::Classical,
            keypoint_model: "models/keypoint.onnx".into(),
            keypoint_min_objectness: 0.5,
            keypoint_nms_iou: 0.45,
            keypoint_refine: true,
            keypoint_full_search_every: 10,
            keypoint_number: KeypointNumber::Classifier,
        }
    }
}

impl DetectorConfig {
    /// Checks the `[detector]` values; the error is the dotted key and what is wrong and
    /// allowed. The file's check ([`super::Config::from_toml_str`]), `hawkeye set` and the
    /// detector's own constructor all use this one.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        let range_ok = |r: [f64; 2]| r[0].is_finite() && r[1].is_finite() && r[0] <= r[1];
        if !range_ok(self.light_ratio) || self.light_ratio[0] <= 0.0 {
            return Err((
                "detector.light_ratio",
                format!(
                    "{:?} must be [min, max] with 0 < min <= max",
                    self.light_ratio
                ),
            ));
        }
        for (key, r) in [
            ("detector.small_center_ratio", self.small_center_ratio),
            ("detector.large_center_ratio", self.large_center_ratio),
        ] {
            if !range_ok(r) || r[0] < 0.0 {
                return Err((
                    key,
                    format!("{r:?} must be [min, max] with 0 <= min <= max"),
                ));
            }
        }
        let unbounded = f64::MAX;
        for (key, v, lo, hi) in [
            ("detector.color_margin", self.color_margin, 0.0, 255.0),
            (
                "detector.rim_color_margin",
                self.rim_color_margin,
                0.0,
                unbounded,
            ),
            (
                "detector.negative_reject",
                self.negative_reject,
                0.0,
                unbounded,
            ),
            (
                "detector.min_light_area_px",
                self.min_light_area_px,
                0.0,
                unbounded,
            ),
            (
                "detector.max_light_tilt_deg",
                self.max_light_tilt_deg,
                0.0,
                90.0,
            ),
            (
                "detector.min_bar_length_ratio",
                self.min_bar_length_ratio,
                0.0,
                1.0,
            ),
            (
                "detector.max_pair_angle_deg",
                self.max_pair_angle_deg,
                0.0,
                90.0,
            ),
            (
                "detector.min_label_confidence",
                self.min_label_confidence,
                0.0,
                1.0,
            ),
            (
                "detector.keypoint_min_objectness",
                self.keypoint_min_objectness,
                0.0,
                1.0,
            ),
            ("detector.keypoint_nms_iou", self.keypoint_nms_iou, 0.0, 1.0),
        ] {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err((key, format!("{v} must be in [{lo}, {hi}]")));
            }
        }
        Ok(())
    }

    /// Checks the `[detector]` values ([`DetectorConfig::check`]).
    pub(super) fn validate(&self) -> Result<(), Invalid> {
        match self.check() {
            Ok(()) => Ok(()),
            Err((key, message)) => invalid(key, message),
        }
    }
}
