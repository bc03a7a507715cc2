//! Power-rune (能量机关) detection: the "R" logo at the rotation centre and the active target
//! (the lit ring whose arm shows flowing chevrons), their pose in the camera frame and the
//! number of arms already hit.
//!
//! The rune is lit in the colour of the team that must hit it (our own). Pipeline per frame
//! ([`RuneDetector::detect`]), first in a window around the last detection, then (when that
//! finds nothing) in the whole frame:
//!
//! 1. **Mask** (`mask.rs`; `detector.binary_threshold`, `detector.color_margin`, as for the
//!    light bars): lit where the own-colour channel reaches the threshold and exceeds the other
//!    team's by the margin, the margin shrinking to nothing towards saturation (an over-exposed
//!    core turns white). Lights of the other team's colour and white ones, and a few pixels
//!    around them (their halo), are marked occluded: they close contours but never count as the
//!    rune's light. Contours are traced on the mask closed over 4-px gaps (a halo in front of a
//!    ring).
//! 2. **Rings** (`rings.rs`): holes of the mask whose inside is dark (a hit target lights its
//!    inner rings and bullseye, or all of it once its glow passes the threshold), ringed by a
//!    thin lit band and dark again beyond 0.174 m. The hole is the ring's inner edge (0.12 m);
//!    its points and those of the outer edge (0.15 m) move to the sub-pixel crossing of the own
//!    channel halfway between the ring's level and the dark beside it, and ellipses are fitted
//!    robustly (an arc bent by something in front of the ring is left out).
//! 3. **Logo** (`logo.rs`): a blob lit in our colour, of the logo's size (0.08 m square, or the
//!    R glyph inside it, scaled by the ring), 0.7 m from the ring (its pixel distance predicted
//!    from the ring's ellipse in that direction), with the active arm's chevrons lit on part,
//!    not all, of the line between them. The best-fitting (ring, logo) pair wins. The logo's
//!    centre is the centre of its box, refined to the sub-pixel crossings of the channel's row
//!    and column maxima (the glyph's box is centred on the logo, so this holds with or without
//!    its glow square lit).
//! 4. **Pose** (`pose.rs`): solvePnP (IPPE) on six coplanar points of the arm frame (x from the
//!    logo towards the target, y 90° clockwise of it as the shooter sees the face, z into the
//!    face): the logo at the origin, the target centre at 0.7 m and four points of the outer
//!    ring, towards the logo and then clockwise; the target centre and ring points are then
//!    corrected for perspective from the pose (see [`RuneDetector::detect`]). With gravity
//!    known ([`RuneDetector::set_gravity`]) IPPE's planar ambiguity is settled and the face is
//!    solved as vertical, as a power rune stands.
//! 5. **Hit arms** (`hits.rs`): the other four arms' targets and strips, projected with that
//!    pose, count as hit when they are lit.
//!
//! Coordinates: image pixels (OpenCV convention); camera frame x right, y down, z forward,
//! metres.
//!
//! Each step is a module of its own (named above), with the ellipse geometry and fits the rings
//! and the pose share in `ellipse.rs`; this module runs them in order ([`RuneDetector`]).

mod ellipse;
mod hits;
mod logo;
mod mask;
mod pose;
mod rings;

use crate::debayer::debayer_refined;
use crate::error::{DetectError, DetectorError};
use crate::frame::FrameView;
use crate::light_bar::channel_of;
use hawkeye_shared::config::{CameraConfig, DetectorConfig};
use hawkeye_shared::messages::{ArmorColor, PixelFormat, RuneTarget};
use logo::{find_logo, refine_logo, Blob};
use mask::{Img, RuneMask};
use nalgebra::{Rotation3, Vector3};
use opencv::core::{self, Mat, Point, Point2f, Vector};
use opencv::imgproc;
use opencv::prelude::*;
use pose::PlanePnp;
use rings::{ring_candidate, Ring, MIN_HOLE_POINTS};

pub use hawkeye_shared::rune::{
    ARM_COUNT, LOGO_SIDE_M, TARGET_OUTER_M as RING_OUTER_M, TARGET_RADIUS_M,
    TARGET_RING_INNER_M as RING_INNER_M,
};
pub use pose::{RunePnpMethod, AMBIGUITY_RMS_PX};

/// The search window of the next frame spans the rune's extent (0.85 m) this many times
/// either side of the logo ...
const WINDOW_EXTENT: f64 = 1.3;
/// ... plus this many pixels (the gimbal's and the rune's motion between frames).
const WINDOW_MARGIN_PX: i32 = 40;

/// The power-rune detector for one camera; keeps its scratch images between frames.
pub struct RuneDetector {
    /// Step 1: the mask of the search window and its contours.
    mask: RuneMask,
    /// Steps 4 and 5: the rune-plane pose and the hit arms.
    pnp: PlanePnp,
    /// Steps 2 and 3: the ring and logo candidates of the window.
    candidates: Candidates,
    debayered: Mat,
    /// Where to look first in the next frame (around the last detection).
    window: Option<core::Rect>,
}

/// The active-target and logo candidates of a search window, with their fitting scratch.
struct Candidates {
    rings: Vec<Ring>,
    blobs: Vec<Blob>,
    fit_points: Vector<Point2f>,
    refined: Vec<[f64; 2]>,
}

impl Candidates {
    /// Sorts the contours of the mask (`contours`, with their `hierarchy`) into logo
    /// candidates (outer contours) and rings (holes that pass [`ring_candidate`]), read on
    /// `img`.
    fn collect(
        &mut self,
        img: &Img<'_>,
        contours: &Vector<Vector<Point>>,
        hierarchy: &Vector<core::Vec4i>,
    ) -> opencv::Result<()> {
        self.rings.clear();
        self.blobs.clear();
        for i in 0..contours.len() {
            let link = hierarchy.get(i)?;
            let parent = link[3];
            let contour = contours.get(i)?;
            if parent < 0 {
                if contour.len() >= 4 {
                    self.blobs.push(Blob {
                        contour: i,
                        rect: imgproc::bounding_rect(&contour)?,
                    });
                }
                continue;
            }
            if contour.len() < MIN_HOLE_POINTS {
                continue;
            }
            let outer = contours.get(parent as usize)?;
            if let Some(ring) = ring_candidate(
                img,
                &contour,
                &outer,
                parent as usize,
                &mut self.fit_points,
                &mut self.refined,
            )? {
                self.rings.push(ring);
            }
        }
        Ok(())
    }
}

impl RuneDetector {
    /// A detector with the thresholds of `cfg` (`binary_threshold`, `color_margin`, as for the
    /// light bars) and the intrinsics and distortion of `camera`.
    pub fn new(cfg: &DetectorConfig, camera: &CameraConfig) -> Result<Self, DetectorError> {
        if !(cfg.color_margin.is_finite() && (0.0..=255.0).contains(&cfg.color_margin)) {
            return Err(DetectorError::InvalidConfig {
                key: "detector.color_margin",
                message: format!("{} must be in [0, 255]", cfg.color_margin),
            });
        }
        Ok(RuneDetector {
            pnp: PlanePnp::new(camera)?,
            mask: RuneMask::new(cfg.binary_threshold.max(1), cfg.color_margin.round() as u8)?,
            candidates: Candidates {
                rings: Vec::new(),
                blobs: Vec::new(),
                fit_points: Vector::new(),
                refined: Vec::new(),
            },
            debayered: Mat::default(),
            window: None,
        })
    }

    /// Takes the live thresholds of `cfg` (`binary_threshold`, `color_margin`; see
    /// [`hawkeye_shared::config::live`]) for the frames that follow, as [`RuneDetector::new`]
    /// reads them.
    pub fn set_live(&mut self, cfg: &DetectorConfig) {
        self.mask
            .set_thresholds(cfg.binary_threshold.max(1), cfg.color_margin.round() as u8);
    }

    /// Sets the direction of gravity ("down", any length) in the camera frame for the frames
    /// that follow (the stage takes it from each frame's attitude), or `None` when it is unknown
    /// (the default). With it, of two pose solutions that fit equally well (within
    /// [`AMBIGUITY_RMS_PX`]: a small, distant face seen nearly head-on) the one whose face is
    /// closer to vertical wins, and the pose is then re-solved with the face vertical (normal
    /// perpendicular to gravity), as a power rune stands, unless that fits clearly worse. Both
    /// matter for the angle of the target in the face: a normal tilted by δ turns it by about
    /// δ · tan(elevation of the view).
    pub fn set_gravity(&mut self, down_camera: Option<[f64; 3]>) {
        self.pnp.down = down_camera
            .map(Vector3::from)
            .and_then(|v| v.try_normalize(1e-9));
    }

    /// Chooses the solvePnP method (for comparisons; the default is [`RunePnpMethod::Ippe`]).
    pub fn set_pnp_method(&mut self, method: RunePnpMethod) {
        self.pnp.method = method;
    }

    /// Finds the rune lit in `rune_color` (our own colour) in a BGR8 frame of `width` ×
    /// `height` pixels whose rows start every `stride` bytes (`bgr.len()` must be
    /// `height * stride`), read in place.
    ///
    /// Replaces all of `out`: `valid = 1` with every field filled when the logo and the active
    /// target were found and the pose solved, else `RuneTarget::default()` (`valid = 0`). A
    /// buffer that does not match the geometry is an error (and `out` is cleared).
    ///
    /// `target_px` is the image of the target's centre (not the ring ellipse's centre, which
    /// perspective shifts by up to ~0.3 px at 5 m), and `target_ring_px` the images of its
    /// outer ring's points at 0.15 m towards the logo and then clockwise, as the final pose
    /// puts them on the ring's measured ellipses (from the middle of the ring, which a blurred
    /// or blooming edge does not move). `reprojection_error_px` is the RMS over the six points
    /// (logo, target, four ring points).
    ///
    /// The detector remembers where it found the rune and looks there first in the next frame
    /// (the whole frame when that fails).
    pub fn detect(
        &mut self,
        bgr: &[u8],
        width: u32,
        height: u32,
        stride: u32,
        rune_color: ArmorColor,
        out: &mut RuneTarget,
    ) -> Result<(), DetectError> {
        *out = RuneTarget::default();
        let frame = FrameView::bgr8(bgr, width, height, stride);
        let image = frame.mat()?;
        self.detect_in(&image, frame, rune_color, out)
    }

    /// [`RuneDetector::detect`] on a frame of either layout: BGR8, or a Bayer RG8 mosaic
    /// (debayered first into a reused image, as [`crate::Detector::detect_frame`] does).
    pub fn detect_frame(
        &mut self,
        frame: FrameView<'_>,
        rune_color: ArmorColor,
        out: &mut RuneTarget,
    ) -> Result<(), DetectError> {
        match frame.format {
            PixelFormat::Bgr8 => self.detect(
                frame.data,
                frame.width,
                frame.height,
                frame.stride,
                rune_color,
                out,
            ),
            PixelFormat::BayerRg8
            | PixelFormat::BayerBg8
            | PixelFormat::BayerGr8
            | PixelFormat::BayerGb8 => {
                *out = RuneTarget::default();
                let mut bgr = std::mem::take(&mut self.debayered);
                let floor = self.mask.threshold;
                let result = debayer_refined(frame, floor, &mut bgr).and_then(|()| {
                    let bytes = bgr.data_bytes()?;
                    let (width, height) = (frame.width, frame.height);
                    let debayered = FrameView::bgr8(bytes, width, height, width * 3);
                    self.detect_in(&bgr, debayered, rune_color, out)
                });
                self.debayered = bgr;
                result
            }
            PixelFormat::Mono8 => {
                *out = RuneTarget::default();
                Err(DetectError::UnsupportedFormat(frame.format))
            }
        }
    }

    /// Searches the window around the last detection first, then (if nothing is found
    /// there) the whole frame (`image`: the BGR8 frame as an OpenCV image, `frame`: its bytes).
    fn detect_in(
        &mut self,
        image: &impl MatTraitConst,
        frame: FrameView<'_>,
        color: ArmorColor,
        out: &mut RuneTarget,
    ) -> Result<(), DetectError> {
        let full = core::Rect::new(0, 0, frame.width as i32, frame.height as i32);
        let window = self.window.take().and_then(|r| intersect(r, full));
        for roi in window
            .into_iter()
            .chain((window != Some(full)).then_some(full))
        {
            let sub = Mat::roi(image, roi)?;
            self.search(&sub, roi, frame, color, out)?;
            if out.valid == 1 {
                break;
            }
        }
        Ok(())
    }

    /// The pipeline on the window `roi` (`sub`: those pixels of the frame, whose bytes are
    /// `frame`); on a find, `out` and the next window are set.
    fn search(
        &mut self,
        sub: &impl core::ToInputArray,
        roi: core::Rect,
        frame: FrameView<'_>,
        color: ArmorColor,
        out: &mut RuneTarget,
    ) -> Result<(), DetectError> {
        let ch = channel_of(color);
        let other = channel_of(color.other());
        self.mask.trace(sub, roi, ch, other)?;
        let img = Img {
            bgr: frame.data,
            stride: frame.stride as usize,
            w: frame.width as usize,
            h: frame.height as usize,
            ch,
            mask: self.mask.bytes()?,
            ox: roi.x as usize,
            oy: roi.y as usize,
            mw: roi.width as usize,
            mh: roi.height as usize,
        };
        self.candidates
            .collect(&img, &self.mask.contours, &self.mask.hierarchy)?;
        // The best (ring, logo) pair: the logo distance closest to the ring's prediction.
        let mut best: Option<(f64, usize, [f64; 2], f64)> = None;
        for (ri, ring) in self.candidates.rings.iter().enumerate() {
            if let Some((score, logo, side)) = find_logo(&img, ring, &self.candidates.blobs) {
                if best.is_none_or(|b| score < b.0) {
                    best = Some((score, ri, logo, side));
                }
            }
        }
        let Some((_, ri, coarse_logo, side_px)) = best else {
            return Ok(());
        };
        let ring = self.candidates.rings[ri];
        let logo = refine_logo(&img, coarse_logo, 0.75 * side_px).unwrap_or(coarse_logo);
        let Some(pose) = self.pnp.solve(logo, &ring)? else {
            return Ok(());
        };
        let hit = self.pnp.count_hit_arms(&img, &pose)?;
        let f2 = |p: [f64; 2]| [p[0] as f32, p[1] as f32];
        let f3 = |v: Vector3<f64>| [v.x as f32, v.y as f32, v.z as f32];
        let rot = Rotation3::from_scaled_axis(pose.rvec);
        *out = RuneTarget {
            valid: 1,
            hit_arms: hit.min(ARM_COUNT - 1) as u8,
            reserved: [0; 2],
            center_px: f2(logo),
            target_px: f2(pose.target_px),
            target_ring_px: pose.ring_px.map(f2),
            center_camera: f3(pose.tvec),
            target_camera: f3(rot * Vector3::new(TARGET_RADIUS_M, 0.0, 0.0) + pose.tvec),
            normal_camera: f3(-(rot * Vector3::z())),
            reprojection_error_px: pose.rms as f32,
        };
        // Next frame, look around here first: the whole rune and a margin for its motion.
        let scale = ring.outer.major() / RING_OUTER_M;
        let half =
            (WINDOW_EXTENT * (TARGET_RADIUS_M + RING_OUTER_M) * scale) as i32 + WINDOW_MARGIN_PX;
        let (cx, cy) = (logo[0].round() as i32, logo[1].round() as i32);
        self.window = Some(core::Rect::new(
            cx - half,
            cy - half,
            2 * half + 1,
            2 * half + 1,
        ));
        Ok(())
    }
}

/// The intersection of two rectangles, `None` when empty.
fn intersect(a: core::Rect, b: core::Rect) -> Option<core::Rect> {
    let (x0, y0) = (a.x.max(b.x), a.y.max(b.y));
    let x1 = (a.x + a.width).min(b.x + b.width);
    let y1 = (a.y + a.height).min(b.y + b.height);
    (x1 > x0 && y1 > y0).then(|| core::Rect::new(x0, y0, x1 - x0, y1 - y0))
}
