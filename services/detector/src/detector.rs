//! The whole per-frame pipeline: light bars → pairs (classical backend) or the keypoint
//! network's plates refined on the light bars (keypoint backend) → numbers → poses →
//! [`ArmorList`].

use crate::armor::{self, PairCandidate};
use crate::candidates::CandidateStage;
use crate::debayer::debayer_refined;
use crate::frame::FrameView;
use crate::keypoint::{refine_on_bars, KeypointDetection, KeypointModel};
use crate::light_bar::LightBar;
use crate::number::{self, Classification, NumberClassifier};
use crate::pnp::PnpSolver;
use crate::search_window::{self, SearchWindow};
use hawkeye_shared::config::{CameraConfig, DetectorBackend, DetectorConfig, KeypointNumber};
use hawkeye_shared::frames::quat_to_wire;
use hawkeye_shared::messages::{
    label, plate_size, Armor, ArmorColor, ArmorList, PixelFormat, MAX_ARMORS,
};
use opencv::core::{Mat, ToInputArray};
use opencv::prelude::*;

// The error types and the debayering lived here before they got their own modules; their
// former paths keep working.
use crate::error::{DetectError, DetectorError};

/// A network plate size this sure (and geometrically plausible) is taken as is; otherwise the
/// plate is read at both sizes and the number classifier decides.
const SURE_SIZE: f32 = 0.9;

/// Added to the ranking cost of a pair whose number was rejected, so that a pair with a number
/// always wins a shared light bar over one without (e.g. the gap between two adjacent plates).
const NO_NUMBER_PENALTY: f32 = 1000.0;

/// The armor detector for one camera; keeps its scratch images between frames.
pub struct Detector {
    cfg: DetectorConfig,
    /// Light bars and the classical backend's pairs (the stage [`CandidateStage::run`] runs
    /// alone), or the keypoint backend's candidates.
    candidates: CandidateStage,
    classifier: Box<dyn NumberClassifier + Send>,
    pnp: PnpSolver,
    used: Vec<bool>,
    /// Debayered copy of the last Bayer frame (reused between frames).
    debayered: Mat,
    /// Corners and size of each candidate, as the number classifier takes them.
    plates: Vec<([[f32; 2]; 4], u8)>,
    classes: Vec<Classification>,
    /// The keypoint backend, when `detector.backend = "keypoint"`.
    keypoint: Option<KeypointBackend>,
}

/// The keypoint backend's network and per-frame detections.
struct KeypointBackend {
    model: KeypointModel,
    detections: Vec<KeypointDetection>,
    /// The network's number is used (`detector.keypoint_number = "network"`).
    network_number: bool,
    /// Where the network looks next (`detector.keypoint_full_search_every`).
    search: SearchWindow,
    /// The window the last frame's plates came from; `None`: the whole frame.
    read: Option<opencv::core::Rect>,
}

impl KeypointBackend {
    /// The network's plates of the frame `image` (`width` × `height`) into `detections`: in
    /// the window the search plan names, or the whole frame (also when the window finds
    /// nothing, or the model reads whole frames only).
    fn detect(
        &mut self,
        image: &(impl ToInputArray + MatTraitConst),
        (width, height): (u32, u32),
        cfg: &DetectorConfig,
    ) -> Result<(), DetectError> {
        let (min_obj, max_iou) = (
            cfg.keypoint_min_objectness as f32,
            cfg.keypoint_nms_iou as f32,
        );
        self.read = None;
        let plan = if self.model.takes_windows() {
            self.search.plan()
        } else {
            None
        };
        if let Some(window) = plan {
            let size = (width, height);
            self.model.detect_window(
                image,
                size,
                window,
                min_obj,
                max_iou,
                &mut self.detections,
            )?;
            // A plate cut by the window's edge has no true corners there: it waits for the
            // next whole-frame search (the window follows the plates, which stay well inside).
            self.detections
                .retain(|d| search_window::clear_of_edges(&d.corners, window, size));
            if !self.detections.is_empty() {
                self.read = Some(window);
                return Ok(());
            }
            self.search.lost();
        }
        self.model
            .detect(image, width, height, min_obj, max_iou, &mut self.detections)
    }
}

impl Detector {
    /// A detector with the number classifier `cfg.classifier` names (see
    /// [`number::classifier_from_config`]).
    pub fn new(cfg: &DetectorConfig, camera: &CameraConfig) -> Result<Self, DetectorError> {
        validate(cfg)?;
        let classifier = number::classifier_from_config(cfg)?;
        Self::with_classifier(cfg, camera, classifier)
    }

    /// A detector with another number classifier.
    pub fn with_classifier(
        cfg: &DetectorConfig,
        camera: &CameraConfig,
        classifier: Box<dyn NumberClassifier + Send>,
    ) -> Result<Self, DetectorError> {
        validate(cfg)?;
        let keypoint = match cfg.backend {
            DetectorBackend::Keypoint => Some(KeypointBackend {
                model: KeypointModel::new(&cfg.keypoint_model, &cfg.onnxruntime_path)?,
                detections: Vec::with_capacity(64),
                network_number: cfg.keypoint_number == KeypointNumber::Network,
                search: SearchWindow::new(cfg.keypoint_full_search_every),
                read: None,
            }),
            DetectorBackend::Classical => None,
        };
        Ok(Detector {
            cfg: cfg.clone(),
            candidates: CandidateStage::new(cfg),
            classifier,
            pnp: PnpSolver::new(camera)?,
            used: Vec::with_capacity(64),
            debayered: Mat::default(),
            plates: Vec::with_capacity(64),
            classes: Vec::with_capacity(64),
            keypoint,
        })
    }

    /// Sets the direction of gravity in the camera frame (x right, y down, z forward, any
    /// length) for the following frames, or `None` (the default) for unconstrained IPPE poses.
    /// With gravity, each plate's pose is the upright plate (pitched back by
    /// `PLATE_PITCH_RAD`, no roll) whose yaw best reprojects its corners, which resolves the
    /// planar pose ambiguity; see [`PnpSolver::set_gravity`] and [`PnpSolver::solve`].
    ///
    /// Call it per frame before [`Detector::detect`] with the gimbal attitude at the frame's
    /// exposure: `R_camera_from_world * [0, 0, -1]` for a z-up world (`[0, 1, 0]` for a level
    /// camera).
    pub fn set_gravity(&mut self, gravity_camera: Option<[f64; 3]>) {
        self.pnp.set_gravity(gravity_camera);
    }

    /// Takes the live keys of `cfg` ([`hawkeye_shared::config::live::LIVE`]: thresholds,
    /// pairing geometry, label confidence, keypoint settings) for the frames that follow; the
    /// rest of `cfg` (backend, models, classifier) needs a new detector. Every per-frame
    /// setting is read from the detector's copy, so the whole table is taken over. Call it
    /// between frames, with a `cfg` that passed [`DetectorConfig::check`].
    pub fn set_live(&mut self, cfg: &DetectorConfig) {
        let built = (
            self.cfg.backend,
            self.cfg.classifier,
            self.cfg.keypoint_number,
        );
        self.cfg = cfg.clone();
        // What this detector was built with stays what it is.
        (
            self.cfg.backend,
            self.cfg.classifier,
            self.cfg.keypoint_number,
        ) = built;
        self.candidates.set_config(&self.cfg);
        if let Some(kp) = self.keypoint.as_mut() {
            kp.search
                .set_full_every(self.cfg.keypoint_full_search_every);
        }
    }

    /// Whether the stage should give this detector gravity (`detector.gravity_yaw_search`).
    pub fn gravity_yaw_search(&self) -> bool {
        self.cfg.gravity_yaw_search
    }

    /// The keypoint backend's search window that gave the last frame's plates (frame pixels),
    /// or `None` when the whole frame was read (or the backend is the classical one).
    pub fn keypoint_window(&self) -> Option<opencv::core::Rect> {
        self.keypoint.as_ref().and_then(|kp| kp.read)
    }

    /// The light bars of the enemy colour found in the last frame.
    pub fn light_bars(&self) -> &[LightBar] {
        &self.candidates.found.bars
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
        let frame = FrameView::bgr8(bgr, width, height, stride);
        let image = frame.mat()?;
        self.detect_in(&image, frame, enemy, out)
    }

    /// Detects the plates in a frame of any colour layout: BGR8 as [`Detector::detect`], or a
    /// Bayer mosaic of any of the four layouts (1 byte per pixel, rows every `frame.stride`
    /// bytes), which is first debayered into a reused BGR8 image.
    pub fn detect_frame(
        &mut self,
        frame: FrameView<'_>,
        enemy: ArmorColor,
        out: &mut ArmorList,
    ) -> Result<(), DetectError> {
        match frame.format {
            PixelFormat::Bgr8 => self.detect(
                frame.data,
                frame.width,
                frame.height,
                frame.stride,
                enemy,
                out,
            ),
            PixelFormat::BayerRg8
            | PixelFormat::BayerBg8
            | PixelFormat::BayerGr8
            | PixelFormat::BayerGb8 => {
                let mut bgr = std::mem::take(&mut self.debayered);
                let floor = self.cfg.binary_threshold;
                let result = debayer_refined(frame, floor, &mut bgr).and_then(|()| {
                    let bytes = bgr.data_bytes()?;
                    let debayered =
                        FrameView::bgr8(bytes, frame.width, frame.height, frame.width * 3);
                    self.detect_in(&bgr, debayered, enemy, out)
                });
                self.debayered = bgr;
                result
            }
            PixelFormat::Mono8 => {
                out.count = 0;
                Err(DetectError::UnsupportedFormat(frame.format))
            }
        }
    }

    /// The pipeline on a BGR8 frame given as an OpenCV image (`image`) and as its bytes
    /// (`frame`).
    fn detect_in(
        &mut self,
        image: &(impl ToInputArray + MatTraitConst),
        frame: FrameView<'_>,
        enemy: ArmorColor,
        out: &mut ArmorList,
    ) -> Result<(), DetectError> {
        out.count = 0;
        out.armors = [Armor::default(); MAX_ARMORS];
        let network_number = self.find_plate_candidates(image, frame, enemy)?;
        self.read_numbers(network_number)?;
        armor::select_disjoint(&mut self.candidates.pairs, &mut self.used);
        // Keypoint candidates index bars only (or none: their own indices past them).
        let pale = if self.keypoint.is_some() {
            &[][..]
        } else {
            &self.candidates.found.pale[..]
        };
        armor::drop_reflections(
            &mut self.candidates.pairs,
            &self.candidates.found.bars,
            pale,
        );
        self.push_armors(enemy, out)?;
        if let Some(kp) = self.keypoint.as_mut() {
            let size = (frame.width, frame.height);
            kp.search
                .update(out.armors().iter().map(|a| a.corners), size);
        }
        Ok(())
    }

    /// The plate candidates of the frame into `self.candidates.pairs`: the light bars, then
    /// the classical pairs or the keypoint network's plates. Returns whether the candidates
    /// carry the network's number (`detector.keypoint_number = "network"`).
    fn find_plate_candidates(
        &mut self,
        image: &(impl ToInputArray + MatTraitConst),
        frame: FrameView<'_>,
        enemy: ArmorColor,
    ) -> Result<bool, DetectError> {
        let Some(kp) = self.keypoint.as_mut() else {
            self.candidates.find_candidates(image, frame, enemy)?;
            return Ok(false);
        };
        self.candidates.find_light_bars(image, frame, enemy)?;
        let channel = self.candidates.enemy_channel();
        let (width, height) = (channel.cols() as u32, channel.rows() as u32);
        kp.detect(image, (width, height), &self.cfg)?;
        keypoint_pairs(
            &kp.detections,
            &self.candidates.found.bars,
            enemy,
            &self.cfg,
            kp.network_number,
            &mut self.candidates.pairs,
        );
        Ok(kp.network_number)
    }

    /// Reads each candidate's number (the network's when `network_number`, else the number
    /// classifier's on the enemy-colour channel) and ranks the candidates by it: a better-read
    /// number costs less, no number (or one that does not fit the plate size, with
    /// `detector.label_size_check`) costs [`NO_NUMBER_PENALTY`] more.
    fn read_numbers(&mut self, network_number: bool) -> Result<(), DetectError> {
        self.classes.clear();
        if network_number {
            self.classes.extend(self.candidates.pairs.iter().map(|p| {
                let sure = f64::from(p.confidence) >= self.cfg.min_label_confidence;
                Classification {
                    label: if sure { p.label } else { label::NONE },
                    confidence: p.confidence,
                    negative: 0.0,
                }
            }));
        } else {
            self.plates.clear();
            let pairs = &self.candidates.pairs;
            self.plates
                .extend(pairs.iter().map(|p| (p.corners, p.size)));
            self.classifier.classify_batch(
                self.candidates.enemy_channel(),
                &self.plates,
                &mut self.classes,
            )?;
        }
        for (p, c) in self.candidates.pairs.iter_mut().zip(&self.classes) {
            p.label = if !self.cfg.label_size_check
                || number::label_fits_size(c.label, p.size, self.cfg.competition)
            {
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
            // Of two readings without a number that share a bar, the one less likely to be
            // no plate at all keeps it (a light paired with a plate's bar loses to the plate).
            p.cost += NO_NUMBER_PENALTY * c.negative.clamp(0.0, 1.0);
        }
        // What the classifier is sure is no plate is dropped before the pairs compete for
        // bars, so that it can neither be reported nor take a bar from a real plate; so is a
        // pair with a pale bar whose number is not read (a white light beside a bar).
        let reject = self.cfg.negative_reject as f32;
        let mut negatives = self.classes.iter().map(|c| c.negative >= reject);
        self.candidates.pairs.retain(|p| {
            let negative = negatives.next().unwrap_or(false);
            let pale_unread = p.pale && p.label == label::NONE;
            !(negative || pale_unread)
        });
        Ok(())
    }

    /// Solves the pose of each selected candidate and appends the plates to `out` (at most
    /// [`MAX_ARMORS`]); a candidate without a pose is left out.
    fn push_armors(&mut self, enemy: ArmorColor, out: &mut ArmorList) -> Result<(), DetectError> {
        for p in &self.candidates.pairs {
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

/// Plate candidates from the keypoint network's detections of colour `enemy` (into `out`,
/// cleared first), ranked by their shape (as classical pairs) and objectness. With
/// `cfg.keypoint_refine`, corners move onto the light bars under them ([`refine_on_bars`]) and
/// a detection with no light bar of the enemy colour under either side is dropped (the
/// light-bar finder's colour test confirms the network's); without, the network's corners
/// stand. A detection uses the indices of its bars (so two detections of one bar pair compete
/// in [`armor::select_disjoint`]) or indices of its own past the bars. Every candidate must
/// pass the classical pairing tests of `cfg` ([`armor::plausible_plate`]) for its size. With
/// `network_number` the network's number, size and their probabilities are taken; otherwise a
/// sure size ([`SURE_SIZE`]) whose pairing test passes stands, and any other plate is tried at
/// both sizes for the number classifier to decide, as for the classical backend's ambiguous
/// pairs (the network's size, learnt on the arena's plates, is confidently wrong on some real
/// ones; the pairing test catches that), the network's size ranked first.
pub fn keypoint_pairs(
    detections: &[KeypointDetection],
    bars: &[LightBar],
    enemy: ArmorColor,
    cfg: &DetectorConfig,
    network_number: bool,
    out: &mut Vec<PairCandidate>,
) {
    out.clear();
    for (k, d) in detections.iter().filter(|d| d.color == enemy).enumerate() {
        let own = (bars.len() + 2 * k, bars.len() + 2 * k + 1);
        let (left, right, corners) = if cfg.keypoint_refine {
            let r = refine_on_bars(d, bars);
            if r.left.is_none() && r.right.is_none() {
                continue;
            }
            (r.left.unwrap_or(own.0), r.right.unwrap_or(own.1), r.corners)
        } else {
            (own.0, own.1, d.corners)
        };
        let other = if d.size == plate_size::LARGE {
            plate_size::SMALL
        } else {
            plate_size::LARGE
        };
        // The classical pairing tests bound how far a plate may be turned (and how crooked
        // its bars): the network, trained on plates up to 70°, also fires on nearly edge-on
        // ones whose poses are poor. A sure size that passes them stands; otherwise both
        // sizes are read.
        let own_shape = armor::plausible_plate(&corners, d.size, cfg);
        let sure = d.size_prob >= SURE_SIZE && own_shape.is_some();
        let sizes = if network_number || sure {
            &[d.size][..]
        } else {
            &[d.size, other][..]
        };
        for &size in sizes {
            let shape = if size == d.size {
                own_shape
            } else {
                armor::plausible_plate(&corners, size, cfg)
            };
            let Some(shape) = shape.map(|s| s.cost()) else {
                continue;
            };
            let size_prob = if size == d.size {
                d.size_prob
            } else {
                1.0 - d.size_prob
            };
            out.push(PairCandidate {
                left,
                right,
                size,
                corners,
                center_ratio: 0.0,
                cost: shape + (1.0 - d.objectness) + 0.5 * (1.0 - size_prob),
                pale: false,
                label: if network_number { d.label } else { label::NONE },
                confidence: if network_number { d.label_prob } else { 0.0 },
            });
        }
    }
}

/// The file's checks of `[detector]` ([`DetectorConfig::check`]).
fn validate(cfg: &DetectorConfig) -> Result<(), DetectorError> {
    cfg.check()
        .map_err(|(key, message)| DetectorError::InvalidConfig { key, message })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_scene::{render, Bars, Plate};
    use hawkeye_shared::messages::plate_size::{LARGE, SMALL};
    use hawkeye_shared::messages::ArmorColor::{Blue, Red};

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

    /// A classifier that calls every candidate "not a plate" with probability `negative`.
    struct SaysNegative(f32);

    impl NumberClassifier for SaysNegative {
        fn classify(
            &mut self,
            _image: &Mat,
            _corners: &[[f32; 2]; 4],
            _size: u8,
        ) -> opencv::Result<number::Classification> {
            Ok(number::Classification {
                label: label::NONE,
                confidence: 1.0 - self.0,
                negative: self.0,
            })
        }
    }

    #[test]
    fn a_candidate_the_classifier_is_sure_is_no_plate_is_dropped_not_reported_unlabelled() {
        let cam = CameraConfig::default();
        let p = Plate::new(SMALL, 3, Red, [0.0, 0.1, 3.0], 0.0);
        let img = render(&cam, &[p]);
        let count = |negative: f32, reject: f64| {
            let cfg = DetectorConfig {
                negative_reject: reject,
                ..DetectorConfig::default()
            };
            let classifier = Box::new(SaysNegative(negative));
            let mut det = Detector::with_classifier(&cfg, &cam, classifier).unwrap();
            let mut out = ArmorList::default();
            let bytes = img.data_bytes().unwrap();
            det.detect(bytes, cam.width, cam.height, cam.width * 3, Red, &mut out)
                .unwrap();
            out.armors().iter().map(|a| a.label).collect::<Vec<_>>()
        };
        assert_eq!(
            count(0.99, 0.97),
            Vec::<u8>::new(),
            "sure negative: dropped"
        );
        assert_eq!(
            count(0.9, 0.97),
            vec![label::NONE],
            "unsure: kept, unlabelled"
        );
        assert_eq!(count(0.99, 1.5), vec![label::NONE], "rejection off: kept");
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
    fn a_bar_clipped_white_partners_its_plate_only_when_the_number_is_read() {
        // The right bar's core clipped white in a grey glow: found, with its number, through
        // the pale partner.
        for color in [Red, Blue] {
            let mut p = Plate::new(SMALL, 3, color, [0.1, 0.05, 2.5], 15.0);
            p.bars = Bars::RightClipped;
            let out = detect_in(&[p], color);
            assert_eq!(out.count, 1, "{color:?}: {:?}", out.armors());
            check(&out.armors()[0], &p, 1.0);
            // No sticker between: a white light beside a bar makes no plate.
            p.label = label::NONE;
            assert_eq!(detect_in(&[p], color).count, 0, "{color:?}");
        }
    }

    #[test]
    fn a_sticker_lit_in_the_enemy_colour_does_not_block_its_own_plate() {
        // A hall lit blue tints the white "1" as the real koala frames show it (blue 140,
        // green 60, red 45): its stroke passes as a blue light bar between the plate's bars,
        // at about half their brightness.
        let cam = CameraConfig::default();
        let mut p = Plate::new(LARGE, 1, Blue, [0.0, 0.05, 3.0], 0.0);
        p.ink = [140.0, 60.0, 45.0];
        let img = render(&cam, &[p]);
        let mut det = Detector::new(&DetectorConfig::default(), &cam).unwrap();
        let mut out = ArmorList::default();
        let bytes = img.data_bytes().unwrap();
        det.detect(bytes, cam.width, cam.height, cam.width * 3, Blue, &mut out)
            .unwrap();
        let bars = det.light_bars();
        assert_eq!(bars.len(), 3, "the bars and the numeral's stroke: {bars:?}");
        let stroke = bars.iter().map(|b| b.peak).min().unwrap();
        let bar = bars.iter().map(|b| b.peak).max().unwrap();
        assert!(f32::from(stroke) < 0.7 * f32::from(bar), "{bars:?}");
        assert_eq!(out.count, 1, "{:?}", out.armors());
        check(&out.armors()[0], &p, 1.0);
        // As bright as the bars, the stroke is another plate's bar: no cross pair over it.
        p.ink = [255.0, 190.0, 150.0];
        let out = detect_in(&[p], Blue);
        let want = p.corners(&cam);
        let near = |a: [f32; 2], b: [f32; 2]| (a[0] - b[0]).hypot(a[1] - b[1]) < 3.0;
        assert!(
            !out.armors()
                .iter()
                .any(|a| near(a.corners[0], want[0]) && near(a.corners[3], want[3])),
            "{:?}",
            out.armors()
        );
    }

    #[test]
    fn the_floor_reflection_of_a_plate_is_not_a_plate() {
        // The plate 0.15 m above a polished floor: its mirror image 0.3 m lower, dimmer, and
        // with no sticker (a reflection of the sticker is too faint to show).
        for color in [Red, Blue] {
            let plate = Plate::new(SMALL, 3, color, [0.1, 0.0, 3.0], 10.0);
            let mut mirror = Plate::new(SMALL, label::NONE, color, [0.1, 0.3, 3.0], 10.0);
            mirror.bars = Bars::Dim;
            let out = detect_in(&[plate, mirror], color);
            assert_eq!(out.count, 1, "{color:?}: {:?}", out.armors());
            check(&out.armors()[0], &plate, 1.0);
            // The same dim pair beside the plate instead is reported (unread).
            mirror.position.x = -0.4;
            let out = detect_in(&[plate, mirror], color);
            assert_eq!(out.count, 2, "{color:?}: {:?}", out.armors());
        }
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
    fn with_gravity_poses_are_upright_plates_with_their_yaw() {
        let cam = CameraConfig::default();
        let mut det = Detector::new(&DetectorConfig::default(), &cam).unwrap();
        det.set_gravity(Some([0.0, 1.0, 0.0]));
        for yaw in [-50.0, -15.0, 0.0, 30.0] {
            let p = Plate::new(SMALL, 3, Red, [0.2, 0.1, 4.0], yaw);
            let img = render(&cam, &[p]);
            let mut out = ArmorList::default();
            det.detect(img.data_bytes().unwrap(), 1440, 1080, 4320, Red, &mut out)
                .unwrap();
            assert_eq!(out.count, 1, "yaw {yaw}: {:?}", out.armors());
            let a = &out.armors()[0];
            check(a, &p, 1.0);
            let q = hawkeye_shared::frames::quat_from_wire(a.orientation).unwrap();
            let want = nalgebra::UnitQuaternion::from_rotation_matrix(&p.rotation());
            assert!(q.angle_to(&want).to_degrees() < 5.0, "yaw {yaw}: {q:?}");
            assert!(a.reprojection_error_px < 1.0, "{a:?}");
        }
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
