//! The whole per-frame pipeline: light bars → pairs → numbers → poses → [`ArmorList`].

use crate::armor::{self, PairCandidate};
use crate::light_bar::{LightBar, LightBarFinder};
use crate::number::{self, Classification, NumberClassifier};
use crate::pnp::PnpSolver;
use hawkeye_shared::config::{CameraConfig, DetectorConfig};
use hawkeye_shared::frames::quat_to_wire;
use hawkeye_shared::messages::{label, Armor, ArmorColor, ArmorList, MAX_ARMORS};
use opencv::boxed_ref::BoxedRef;
use opencv::core::{Mat, CV_8UC3};
use std::ffi::c_void;

/// Added to the ranking cost of a pair whose number was rejected, so that a pair with a number
/// always wins a shared light bar over one without (e.g. the gap between two adjacent plates).
const NO_NUMBER_PENALTY: f32 = 1000.0;

/// Error building a [`Detector`].
#[derive(Debug, thiserror::Error)]
pub enum DetectorError {
    /// A detector setting is out of range.
    #[error("invalid detector setting `{key}`: {message}")]
    InvalidConfig {
        /// Dotted configuration key.
        key: &'static str,
        /// What is wrong.
        message: String,
    },
    /// OpenCV refused to build a matrix.
    #[error("OpenCV error while setting up the detector: {0}")]
    OpenCv(#[from] opencv::Error),
    /// The ONNX number classifier cannot start (model or ONNX Runtime); a configuration error.
    #[error(transparent)]
    NumberModel(#[from] crate::onnx::OnnxLoadError),
}

/// Error detecting armors in one frame.
#[derive(Debug, thiserror::Error)]
pub enum DetectError {
    /// The frame has no pixels or does not fit OpenCV's `i32` sizes.
    #[error("frame size {width}x{height} is not usable")]
    BadSize {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
    },
    /// The row stride is shorter than a row of BGR8 pixels.
    #[error("stride {stride} bytes is shorter than a {width}-pixel BGR8 row ({row} bytes)")]
    BadStride {
        /// Bytes per row given.
        stride: u32,
        /// Width, pixels.
        width: u32,
        /// Bytes one row of pixels needs.
        row: u64,
    },
    /// The buffer length does not equal `height * stride`.
    #[error("frame buffer is {len} bytes but {width}x{height} BGR8 with stride {stride} is {expected} bytes")]
    BufferSize {
        /// Bytes given.
        len: usize,
        /// Bytes expected (`height * stride`).
        expected: u64,
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// Bytes per row.
        stride: u32,
    },
    /// An OpenCV call failed.
    #[error("OpenCV error while detecting: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// The armor detector for one camera; keeps its scratch images between frames.
pub struct Detector {
    cfg: DetectorConfig,
    finder: LightBarFinder,
    classifier: Box<dyn NumberClassifier + Send>,
    pnp: PnpSolver,
    bars: Vec<LightBar>,
    pairs: Vec<PairCandidate>,
    used: Vec<bool>,
    candidates: Vec<([[f32; 2]; 4], u8)>,
    classes: Vec<Classification>,
}

impl Detector {
    /// A detector with the number classifier `cfg.classifier` names (see
    /// [`crate::onnx::classifier_from_config`]).
    pub fn new(cfg: &DetectorConfig, camera: &CameraConfig) -> Result<Self, DetectorError> {
        validate(cfg)?;
        let classifier = crate::onnx::classifier_from_config(cfg)?;
        Self::with_classifier(cfg, camera, classifier)
    }

    /// A detector with another number classifier.
    pub fn with_classifier(
        cfg: &DetectorConfig,
        camera: &CameraConfig,
        classifier: Box<dyn NumberClassifier + Send>,
    ) -> Result<Self, DetectorError> {
        validate(cfg)?;
        Ok(Detector {
            cfg: cfg.clone(),
            finder: LightBarFinder::new(),
            classifier,
            pnp: PnpSolver::new(camera)?,
            bars: Vec::with_capacity(64),
            pairs: Vec::with_capacity(64),
            used: Vec::with_capacity(64),
            candidates: Vec::with_capacity(64),
            classes: Vec::with_capacity(64),
        })
    }

    /// The light bars of the enemy colour found in the last frame.
    pub fn light_bars(&self) -> &[LightBar] {
        &self.bars
    }

    /// Detects the plates with light bars of colour `enemy` in a BGR8 frame of `width` ×
    /// `height` pixels whose rows start every `stride` bytes (`bgr.len()` must be
    /// `height * stride`). The frame is read in place, not copied.
    ///
    /// Replaces `out.armors` and `out.count` (at most [`MAX_ARMORS`], best first); the other
    /// fields of `out` are the caller's.
    pub fn detect(
        &mut self,
        bgr: &[u8],
        width: u32,
        height: u32,
        stride: u32,
        enemy: ArmorColor,
        out: &mut ArmorList,
    ) -> Result<(), DetectError> {
        out.count = 0;
        out.armors = [Armor::default(); MAX_ARMORS];
        let frame = wrap_bgr(bgr, width, height, stride)?;
        self.finder.find(
            &frame,
            bgr,
            stride as usize,
            enemy,
            &self.cfg,
            &mut self.bars,
        )?;
        armor::find_pairs(&self.bars, enemy, &self.cfg, &mut self.pairs);
        self.candidates.clear();
        self.candidates
            .extend(self.pairs.iter().map(|p| (p.corners, p.size)));
        self.classifier.classify_batch(
            self.finder.enemy_channel(),
            &self.candidates,
            &mut self.classes,
        )?;
        for (p, c) in self.pairs.iter_mut().zip(&self.classes) {
            p.label = if !self.cfg.label_size_check || number::label_fits_size(c.label, p.size) {
                c.label
            } else {
                label::NONE
            };
            p.confidence = c.confidence;
            // The better-read number wins between readings of the same bars (sizes).
            p.cost += 1.0 - c.confidence.clamp(0.0, 1.0);
            if p.label == label::NONE {
                p.cost += NO_NUMBER_PENALTY;
            }
        }
        armor::select_disjoint(&mut self.pairs, &mut self.used);
        for p in &self.pairs {
            let Some(pose) = self.pnp.solve(&p.corners, p.size)? else {
                continue;
            };
            let armor = Armor {
                corners: p.corners,
                label: p.label,
                color: enemy as u8,
                size: p.size,
                reserved: 0,
                confidence: p.confidence,
                position: [
                    pose.position.x as f32,
                    pose.position.y as f32,
                    pose.position.z as f32,
                ],
                orientation: quat_to_wire(&pose.orientation),
                reprojection_error_px: pose.reprojection_error_px as f32,
            };
            if !out.push(armor) {
                break;
            }
        }
        Ok(())
    }
}

/// Wraps the caller's bytes as a BGR8 Mat without copying.
pub(crate) fn wrap_bgr(
    bgr: &[u8],
    width: u32,
    height: u32,
    stride: u32,
) -> Result<BoxedRef<'_, Mat>, DetectError> {
    let bad_size = DetectError::BadSize { width, height };
    if width == 0 || height == 0 || width > i32::MAX as u32 / 3 || height > i32::MAX as u32 {
        return Err(bad_size);
    }
    let row = u64::from(width) * 3;
    if u64::from(stride) < row {
        return Err(DetectError::BadStride { stride, width, row });
    }
    let expected = u64::from(stride) * u64::from(height);
    if bgr.len() as u64 != expected {
        return Err(DetectError::BufferSize {
            len: bgr.len(),
            expected,
            width,
            height,
            stride,
        });
    }
    // SAFETY: the Mat header points into `bgr`, which holds exactly `height` rows of `stride`
    // bytes (checked above), each with at least `width * 3` bytes of pixels, so every pixel
    // OpenCV can address through it lies inside the slice. The Mat does not own or free the
    // memory, and the returned BoxedRef borrows `bgr` for its whole life, so the data outlives
    // the Mat. OpenCV only reads through it (it is passed only as an input array); the `*mut`
    // is what the C++ constructor's signature demands.
    let m = unsafe {
        Mat::new_rows_cols_with_data_unsafe(
            height as i32,
            width as i32,
            CV_8UC3,
            bgr.as_ptr().cast::<c_void>().cast_mut(),
            stride as usize,
        )
    }?;
    Ok(BoxedRef::from(m))
}

fn validate(cfg: &DetectorConfig) -> Result<(), DetectorError> {
    let bad =
        |key: &'static str, message: String| Err(DetectorError::InvalidConfig { key, message });
    let range_ok = |r: [f64; 2]| r[0].is_finite() && r[1].is_finite() && r[0] <= r[1];
    if !range_ok(cfg.light_ratio) || cfg.light_ratio[0] <= 0.0 {
        return bad(
            "detector.light_ratio",
            format!(
                "{:?} must be [min, max] with 0 < min <= max",
                cfg.light_ratio
            ),
        );
    }
    for (key, r) in [
        ("detector.small_center_ratio", cfg.small_center_ratio),
        ("detector.large_center_ratio", cfg.large_center_ratio),
    ] {
        if !range_ok(r) || r[0] < 0.0 {
            return bad(
                key,
                format!("{r:?} must be [min, max] with 0 <= min <= max"),
            );
        }
    }
    for (key, v, lo, hi) in [
        ("detector.color_margin", cfg.color_margin, 0.0, 255.0),
        (
            "detector.min_light_area_px",
            cfg.min_light_area_px,
            0.0,
            f64::MAX,
        ),
        (
            "detector.max_light_tilt_deg",
            cfg.max_light_tilt_deg,
            0.0,
            90.0,
        ),
        (
            "detector.min_bar_length_ratio",
            cfg.min_bar_length_ratio,
            0.0,
            1.0,
        ),
        (
            "detector.max_pair_angle_deg",
            cfg.max_pair_angle_deg,
            0.0,
            90.0,
        ),
        (
            "detector.min_label_confidence",
            cfg.min_label_confidence,
            0.0,
            1.0,
        ),
    ] {
        if !(v.is_finite() && v >= lo && v <= hi) {
            return bad(key, format!("{v} must be in [{lo}, {hi}]"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_scene::{render, Bars, Plate};
    use hawkeye_shared::messages::plate_size::{LARGE, SMALL};
    use hawkeye_shared::messages::ArmorColor::{Blue, Red};
    use opencv::prelude::*;

    fn detect_in(plates: &[Plate], enemy: ArmorColor) -> ArmorList {
        let cam = CameraConfig::default();
        let img = render(&cam, plates);
        let mut det = Detector::new(&DetectorConfig::default(), &cam).unwrap();
        let mut out = ArmorList::default();
        det.detect(
            img.data_bytes().unwrap(),
            cam.width,
            cam.height,
            cam.width * 3,
            enemy,
            &mut out,
        )
        .unwrap();
        out
    }

    /// Checks one detected armor against its plate: size, label, corners, distance.
    fn check(a: &Armor, p: &Plate, max_corner_px: f32) {
        let cam = CameraConfig::default();
        assert_eq!(a.size, p.size, "{a:?}");
        assert_eq!(a.label, p.label, "{a:?}");
        assert_eq!(a.color, p.color as u8);
        for (got, want) in a.corners.iter().zip(p.corners(&cam)) {
            let d = (got[0] - want[0]).hypot(got[1] - want[1]);
            assert!(d < max_corner_px, "corner {got:?} vs {want:?}: {d} px");
        }
        let pos = nalgebra::Vector3::from(a.position.map(f64::from));
        let rel = (pos.norm() - p.position.norm()).abs() / p.position.norm();
        assert!(
            rel < 0.02,
            "distance {} vs {}: {rel}",
            pos.norm(),
            p.position.norm()
        );
        assert!(a.confidence >= 0.55 && a.confidence <= 1.0, "{a:?}");
        assert!(a.reprojection_error_px < 2.0, "{a:?}");
    }

    #[test]
    fn small_plate_at_3m_straight_ahead_is_one_accurate_armor() {
        let p = Plate::new(SMALL, 3, Red, [0.0, 0.1, 3.0], 0.0);
        let out = detect_in(&[p], Red);
        assert_eq!(out.count, 1, "{:?}", out.armors());
        let a = &out.armors()[0];
        check(a, &p, 1.0);
        let pos = nalgebra::Vector3::from(a.position.map(f64::from));
        assert!((pos - p.position).norm() < 0.06, "{pos} vs {}", p.position);
        // Orientation: pitched back 15°, not yawed.
        let q = hawkeye_shared::frames::quat_from_wire(a.orientation).unwrap();
        let want = nalgebra::UnitQuaternion::from_rotation_matrix(&p.rotation());
        assert!(q.angle_to(&want).to_degrees() < 10.0, "{q:?}");
    }

    #[test]
    fn large_plate_is_found_as_large() {
        let p = Plate::new(LARGE, 1, Red, [0.2, 0.1, 4.0], 0.0);
        let out = detect_in(&[p], Red);
        assert_eq!(out.count, 1, "{:?}", out.armors());
        check(&out.armors()[0], &p, 1.0);
    }

    #[test]
    fn plate_yawed_40_degrees_is_found_with_its_yaw_sign() {
        for yaw in [40.0, -40.0] {
            let p = Plate::new(SMALL, 4, Red, [-0.3, 0.1, 3.0], yaw);
            let out = detect_in(&[p], Red);
            assert_eq!(out.count, 1, "yaw {yaw}: {:?}", out.armors());
            let a = &out.armors()[0];
            check(a, &p, 1.0);
            // The plate normal (+z of the plate) seen from the camera turns with the yaw.
            let q = hawkeye_shared::frames::quat_from_wire(a.orientation).unwrap();
            let normal = q * nalgebra::Vector3::z();
            assert!(normal.x * yaw > 0.0, "yaw {yaw}: normal {normal}");
        }
    }

    #[test]
    fn enemy_colour_selects_the_plates() {
        let red = Plate::new(SMALL, 3, Red, [-0.5, 0.1, 3.0], 0.0);
        let blue = Plate::new(SMALL, 5, Blue, [0.5, 0.1, 3.0], 0.0);
        let out = detect_in(&[red], Blue);
        assert_eq!(out.count, 0, "{:?}", out.armors());
        let out = detect_in(&[red, blue], Blue);
        assert_eq!(out.count, 1, "{:?}", out.armors());
        check(&out.armors()[0], &blue, 1.0);
        let out = detect_in(&[red, blue], Red);
        assert_eq!(out.count, 1, "{:?}", out.armors());
        check(&out.armors()[0], &red, 1.0);
    }

    #[test]
    fn white_strokes_and_stickers_without_light_bars_are_no_armor() {
        let mut white = Plate::new(SMALL, 1, Red, [0.0, 0.1, 2.0], 0.0);
        white.bars = Bars::White;
        let mut dark = Plate::new(LARGE, 4, Red, [0.4, 0.0, 1.5], 0.0);
        dark.bars = Bars::Off;
        assert_eq!(detect_in(&[white, dark], Red).count, 0);
        assert_eq!(detect_in(&[white, dark], Blue).count, 0);
    }

    #[test]
    fn every_label_is_read_and_labels_must_fit_the_plate_size() {
        for label in 1..=8u8 {
            let size = if label == 1 || label == 8 {
                LARGE
            } else {
                SMALL
            };
            let p = Plate::new(size, label, Blue, [0.2, 0.05, 2.5], -25.0);
            let out = detect_in(&[p], Blue);
            assert_eq!(out.count, 1, "label {label}: {:?}", out.armors());
            check(&out.armors()[0], &p, 1.0);
        }
        // A "2" on a large plate seen head-on (unambiguously large): found, but not labelled.
        let p = Plate::new(LARGE, 2, Red, [0.0, 0.1, 3.0], 0.0);
        let out = detect_in(&[p], Red);
        assert_eq!(out.count, 1, "{:?}", out.armors());
        assert_eq!(
            (out.armors()[0].size, out.armors()[0].label),
            (LARGE, label::NONE)
        );
        // A "1" on a small plate seen head-on has the bar geometry of a large plate at ~55°
        // yaw; only large plates carry a 1, so it is read as that large plate.
        let p = Plate::new(SMALL, 1, Red, [0.0, 0.1, 3.0], 0.0);
        let out = detect_in(&[p], Red);
        assert_eq!(out.count, 1, "{:?}", out.armors());
        assert_eq!((out.armors()[0].size, out.armors()[0].label), (LARGE, 1));
        // A "4" on a small plate at 50° yaw (where a large plate at ~70° would look alike) is
        // small: the sticker reads only with the small plate's warp.
        let p = Plate::new(SMALL, 4, Red, [0.0, 0.1, 3.0], 50.0);
        let out = detect_in(&[p], Red);
        assert_eq!(out.count, 1, "{:?}", out.armors());
        check(&out.armors()[0], &p, 1.0);
    }

    #[test]
    fn empty_frame_gives_an_empty_list() {
        let mut out = detect_in(&[], Red);
        assert_eq!(out.count, 0);
        assert!(out.armors().is_empty());
        // A previous list's contents are replaced.
        out.count = 3;
        let cam = CameraConfig::default();
        let img = render(&cam, &[]);
        let mut det = Detector::new(&DetectorConfig::default(), &cam).unwrap();
        det.detect(img.data_bytes().unwrap(), 1440, 1080, 4320, Red, &mut out)
            .unwrap();
        assert_eq!(out.count, 0);
    }

    #[test]
    fn two_plates_side_by_side_are_two_armors() {
        // Two small plates 0.20 m apart centre to centre: the gap between them is
        // narrower than a plate, so pairing must not take the inner bars together.
        let a = Plate::new(SMALL, 3, Red, [-0.1, 0.1, 3.0], 0.0);
        let b = Plate::new(SMALL, 4, Red, [0.1, 0.1, 3.0], 0.0);
        let out = detect_in(&[a, b], Red);
        assert_eq!(out.count, 2, "{:?}", out.armors());
        let mut armors = out.armors().to_vec();
        armors.sort_by(|x, y| x.position[0].total_cmp(&y.position[0]));
        check(&armors[0], &a, 1.0);
        check(&armors[1], &b, 1.0);
    }

    #[test]
    fn far_and_near_plates_are_found() {
        for z in [1.0, 6.0, 8.0] {
            let p = Plate::new(SMALL, 2, Red, [0.1, 0.1, z], 20.0);
            let out = detect_in(&[p], Red);
            assert_eq!(out.count, 1, "at {z} m: {:?}", out.armors());
            let a = &out.armors()[0];
            assert_eq!(a.size, SMALL);
            let pos = nalgebra::Vector3::from(a.position.map(f64::from));
            let rel = (pos.norm() - p.position.norm()).abs() / p.position.norm();
            assert!(rel < 0.05, "at {z} m: {pos}");
        }
    }

    #[test]
    fn padded_rows_give_the_same_armors() {
        let cam = CameraConfig::default();
        let p = Plate::new(SMALL, 3, Red, [0.0, 0.1, 3.0], 10.0);
        let img = render(&cam, &[p]);
        let tight = img.data_bytes().unwrap();
        let stride = 1440 * 3 + 64;
        let mut padded = vec![0xAB_u8; stride * 1080];
        for (dst, src) in padded
            .chunks_exact_mut(stride)
            .zip(tight.chunks_exact(4320))
        {
            dst[..4320].copy_from_slice(src);
        }
        let mut det = Detector::new(&DetectorConfig::default(), &cam).unwrap();
        let (mut a, mut b) = (ArmorList::default(), ArmorList::default());
        det.detect(tight, 1440, 1080, 4320, Red, &mut a).unwrap();
        det.detect(&padded, 1440, 1080, stride as u32, Red, &mut b)
            .unwrap();
        assert_eq!(a.count, 1);
        assert_eq!(a, b);
    }

    #[test]
    fn wrong_buffer_size_is_an_error_naming_the_sizes() {
        let cam = CameraConfig::default();
        let mut det = Detector::new(&DetectorConfig::default(), &cam).unwrap();
        let mut out = ArmorList::default();
        let buf = vec![0u8; 1000];
        let err = det
            .detect(&buf, 1440, 1080, 4320, Red, &mut out)
            .unwrap_err();
        let msg = err.to_string();
        assert!(
            matches!(err, DetectError::BufferSize { len: 1000, .. }),
            "{msg}"
        );
        assert!(
            msg.contains("1000") && msg.contains("4665600") && msg.contains("1440x1080"),
            "{msg}"
        );
        let err = det.detect(&buf, 100, 10, 200, Red, &mut out).unwrap_err();
        assert!(matches!(err, DetectError::BadStride { .. }), "{err}");
        let err = det.detect(&[], 0, 10, 0, Red, &mut out).unwrap_err();
        assert!(matches!(err, DetectError::BadSize { .. }), "{err}");
    }

    #[test]
    fn bad_settings_are_refused_with_their_key() {
        let cfg = DetectorConfig {
            light_ratio: [5.0, 2.0],
            ..DetectorConfig::default()
        };
        let err = Detector::new(&cfg, &CameraConfig::default())
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("detector.light_ratio"), "{err}");
    }
}
