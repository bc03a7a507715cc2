//! Power-rune (能量机关) detection: the "R" logo at the rotation centre and the active target
//! (the lit ring whose arm shows flowing chevrons), their pose in the camera frame and the
//! number of arms already hit.
//!
//! The rune is lit in the colour of the team that must hit it (our own). Pipeline per frame
//! ([`RuneDetector::detect`]), first in a window around the last detection, then (when that
//! finds nothing) in the whole frame:
//!
//! 1. **Mask** (`detector.binary_threshold`, `detector.color_margin`, as for the light bars):
//!    lit where the own-colour channel reaches the threshold and exceeds the other team's by
//!    the margin, the margin shrinking to nothing towards saturation (an over-exposed core turns
//!    white). Lights of the other team's colour and white ones, and a few pixels around them
//!    (their halo), are marked occluded: they close contours but never count as the rune's
//!    light. Contours are traced on the mask closed over 4-px gaps (a halo in front of a ring).
//! 2. **Rings**: holes of the mask whose inside is dark (a hit target lights its inner rings
//!    and bullseye, or all of it once its glow passes the threshold), ringed by a thin lit band
//!    and dark again beyond 0.174 m. The hole is the ring's inner edge (0.12 m); its points and
//!    those of the outer edge (0.15 m) move to the sub-pixel crossing of the own channel
//!    halfway between the ring's level and the dark beside it, and ellipses are fitted
//!    robustly (an arc bent by something in front of the ring is left out).
//! 3. **Logo**: a blob lit in our colour, of the logo's size (0.08 m square, or the R glyph
//!    inside it, scaled by the ring), 0.7 m from the ring (its pixel distance predicted from the
//!    ring's ellipse in that direction), with the active arm's chevrons lit on part, not all,
//!    of the line between them. The best-fitting (ring, logo) pair wins. The logo's centre is
//!    the centre of its box, refined to the sub-pixel crossings of the channel's row and column
//!    maxima (the glyph's box is centred on the logo, so this holds with or without its glow
//!    square lit).
//! 4. **Pose**: solvePnP (IPPE) on six coplanar points of the arm frame (x from the logo towards
//!    the target, y 90° clockwise of it as the shooter sees the face, z into the face): the
//!    logo at the origin, the target centre at 0.7 m and four points of the outer ring, towards
//!    the logo and then clockwise; the target centre and ring points are then corrected for
//!    perspective from the pose (see [`RuneDetector::detect`]). With gravity known
//!    ([`RuneDetector::set_gravity`]) IPPE's planar ambiguity is settled and the face is solved
//!    as vertical, as a power rune stands.
//! 5. **Hit arms**: the other four arms' targets and strips, projected with that pose, count as
//!    hit when they are lit.
//!
//! Coordinates: image pixels (OpenCV convention); camera frame x right, y down, z forward,
//! metres.

use crate::debayer::debayer_refined;
use crate::error::{DetectError, DetectorError};
use crate::frame::FrameView;
use crate::light_bar::channel_of;
use hawkeye_shared::config::{CameraConfig, DetectorConfig};
use hawkeye_shared::messages::{ArmorColor, PixelFormat, RuneTarget};
use nalgebra::{Matrix2, Matrix3, Rotation3, Vector2, Vector3};
use opencv::calib3d;
use opencv::core::{self, Mat, Point, Point2d, Point2f, Point3d, Vec4i, Vector, CV_8UC1};
use opencv::imgproc;
use opencv::prelude::*;
use std::f64::consts::{FRAC_PI_2, TAU};

pub use hawkeye_shared::rune::{
    ARM_COUNT, LOGO_SIDE_M, TARGET_OUTER_M as RING_OUTER_M, TARGET_RADIUS_M,
    TARGET_RING_INNER_M as RING_INNER_M,
};

/// Fewest points of a hole contour worth fitting.
const MIN_HOLE_POINTS: usize = 12;
/// Smallest semi-minor axis of a ring's inner ellipse, pixels.
const MIN_HOLE_SEMI_AXIS_PX: f64 = 3.0;
/// Smallest minor/major axis ratio of a ring (a target seen up to ~70° off its normal).
const MIN_AXIS_RATIO: f64 = 0.35;
/// RMS radial residual of a plain ellipse fit (pixel-centre contour points) above which the
/// fit starts over from random 6-point fits.
const RANSAC_TRIGGER_PX: f64 = 0.8;
/// Random 6-point fits tried then.
const RANSAC_TRIALS: usize = 40;
/// Largest RMS distance of a ring edge's sub-pixel points from its ellipse, pixels (plus 1 %
/// of the semi-minor axis).
const MAX_EDGE_RMS_PX: f64 = 0.4;
/// Least own-channel contrast between a ring and its dark surroundings, grey levels.
const MIN_RING_CONTRAST: f64 = 40.0;
/// Largest relative error of the logo's distance from the ring against the prediction.
const LOGO_DISTANCE_TOL: f64 = 0.12;
/// Lit fraction of the active arm's centre strip between logo and target, within which the
/// chevrons are accepted (nominally 0.4 lit; a hit strip is fully lit, an inactive one dark).
const CHEVRON_FILL: [f64; 2] = [0.12, 0.85];
/// Fraction of an arm's samples that must be lit for the arm to count as hit.
const HIT_FILL: f64 = 0.7;
/// Perspective corrections of the target centre and ring points per solution.
const PERSPECTIVE_PASSES: usize = 2;
/// Two pose solutions whose RMS reprojection errors differ by at most this many pixels fit
/// the points equally well (the planar ambiguity of a small, distant face); the gravity
/// direction decides between them when known.
pub const AMBIGUITY_RMS_PX: f64 = 0.3;
/// Unlit pixels this close (pixels, Chebyshev) to a light of another colour count as occluded
/// too: its halo, below the threshold, would still cut a ring it lies across.
const OCCLUSION_GROWTH_PX: usize = 4;
/// The search window of the next frame spans the rune's extent (0.85 m) this many times
/// either side of the logo ...
const WINDOW_EXTENT: f64 = 1.3;
/// ... plus this many pixels (the gimbal's and the rune's motion between frames).
const WINDOW_MARGIN_PX: i32 = 40;
/// Gaps of the mask up to twice this (pixels) are closed before the contours are traced.
const CLOSING_PX: usize = 2;
/// A vertical-face solution is kept unless its RMS reprojection error exceeds the free one's
/// by more than this, pixels (then the face is not vertical, or gravity is off).
const VERTICAL_TOLERANCE_PX: f64 = 0.5;
/// Mask value of a lit pixel of the rune's colour.
const LIT: u8 = 255;
/// Mask value of a bright pixel of the other team's colour or white (a light in front of the rune):
/// it joins contours (an occluded ring still closes) but is never taken for the rune's light.
const OCCLUDED: u8 = 128;

/// Which solvePnP method solves the rune-plane pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RunePnpMethod {
    /// IPPE (both planar solutions; the smaller reprojection error wins), refined with
    /// Levenberg–Marquardt. Default.
    #[default]
    Ippe,
    /// OpenCV's iterative method (homography start, Levenberg–Marquardt).
    Iterative,
}

/// An ellipse: centre, semi-axes `a` (along `(cos, sin)`) and `b` (90° clockwise of it in the
/// image), pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Ellipse {
    c: [f64; 2],
    a: f64,
    b: f64,
    cos: f64,
    sin: f64,
}

impl Ellipse {
    fn from_rotated_rect(r: &core::RotatedRect) -> Option<Self> {
        let (a, b) = (
            f64::from(r.size.width) * 0.5,
            f64::from(r.size.height) * 0.5,
        );
        let (sin, cos) = f64::from(r.angle).to_radians().sin_cos();
        let c = [f64::from(r.center.x), f64::from(r.center.y)];
        let ok = a.is_finite() && b.is_finite() && a > 0.0 && b > 0.0;
        (ok && c.iter().all(|v| v.is_finite())).then_some(Ellipse { c, a, b, cos, sin })
    }

    fn major(&self) -> f64 {
        self.a.max(self.b)
    }

    fn minor(&self) -> f64 {
        self.a.min(self.b)
    }

    /// Coordinates of `p` in the ellipse's axis frame.
    fn local(&self, p: [f64; 2]) -> [f64; 2] {
        let (dx, dy) = (p[0] - self.c[0], p[1] - self.c[1]);
        [
            self.cos * dx + self.sin * dy,
            -self.sin * dx + self.cos * dy,
        ]
    }

    /// Normalised radius of `p`: 1 on the ellipse.
    fn rho(&self, p: [f64; 2]) -> f64 {
        let [x, y] = self.local(p);
        (x / self.a).hypot(y / self.b)
    }

    /// Distance from the centre to the ellipse along the unit vector `u`, pixels.
    fn radius_towards(&self, u: [f64; 2]) -> f64 {
        let x = self.cos * u[0] + self.sin * u[1];
        let y = -self.sin * u[0] + self.cos * u[1];
        1.0 / (x / self.a).hypot(y / self.b)
    }

    /// Point of parameter `phi`: `c + a cos φ · axis + b sin φ · axis⊥` (φ grows clockwise in
    /// the image).
    fn point(&self, phi: f64) -> [f64; 2] {
        let (s, c) = phi.sin_cos();
        let (x, y) = (self.a * c, self.b * s);
        [
            self.c[0] + self.cos * x - self.sin * y,
            self.c[1] + self.sin * x + self.cos * y,
        ]
    }

    /// Parameter of the ellipse point in direction `u` from the centre.
    fn param_towards(&self, u: [f64; 2]) -> f64 {
        let x = self.cos * u[0] + self.sin * u[1];
        let y = -self.sin * u[0] + self.cos * u[1];
        (y / self.b).atan2(x / self.a)
    }

    fn scaled(&self, k: f64) -> Self {
        Ellipse {
            a: self.a * k,
            b: self.b * k,
            ..*self
        }
    }
}

/// The frame being searched: its bytes, the own-colour channel and the mask.
struct Img<'a> {
    bgr: &'a [u8],
    stride: usize,
    w: usize,
    h: usize,
    ch: usize,
    /// The mask of the search window: `mw` × `mh` pixels from frame pixel (`ox`, `oy`).
    mask: &'a [u8],
    ox: usize,
    oy: usize,
    mw: usize,
    mh: usize,
}

impl Img<'_> {
    fn own(&self, x: usize, y: usize) -> u8 {
        self.bgr[y * self.stride + x * 3 + self.ch]
    }

    /// The own channel at a sub-pixel position (bilinear), `None` outside the frame.
    fn own_at(&self, x: f64, y: f64) -> Option<f64> {
        if !(x >= 0.0 && y >= 0.0 && x <= (self.w - 1) as f64 && y <= (self.h - 1) as f64) {
            return None;
        }
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.w - 1), (y0 + 1).min(self.h - 1));
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let v = |x, y| f64::from(self.own(x, y));
        let top = v(x0, y0) * (1.0 - fx) + v(x1, y0) * fx;
        let bottom = v(x0, y1) * (1.0 - fx) + v(x1, y1) * fx;
        Some(top * (1.0 - fy) + bottom * fy)
    }

    /// The mask at the pixel nearest `p` (0 outside the search window).
    fn mask_at(&self, p: [f64; 2]) -> u8 {
        let (x, y) = (p[0].round() - self.ox as f64, p[1].round() - self.oy as f64);
        if !(x >= 0.0 && y >= 0.0 && x < self.mw as f64 && y < self.mh as f64) {
            return 0;
        }
        self.mask[y as usize * self.mw + x as usize]
    }

    /// Whether the pixel nearest `p` is lit in the rune's colour (false outside the frame).
    fn lit(&self, p: [f64; 2]) -> bool {
        self.mask_at(p) == LIT
    }

    /// Whether pixel `(x, y)` or one of its 8 neighbours is [`OCCLUDED`] (the occluded region
    /// already reaches [`OCCLUSION_GROWTH_PX`] beyond the light).
    fn occluded_near(&self, x: i32, y: i32) -> bool {
        let (x, y) = (x - self.ox as i32, y - self.oy as i32);
        if x < 1 || y < 1 || x + 1 >= self.mw as i32 || y + 1 >= self.mh as i32 {
            return false;
        }
        let (x, y) = (x as usize, y as usize);
        (y - 1..=y + 1)
            .any(|r| self.mask[r * self.mw + x - 1..=r * self.mw + x + 1].contains(&OCCLUDED))
    }

    /// Whether the mask is set anywhere in the 3×3 pixels around `p`.
    fn lit_near(&self, p: [f64; 2]) -> bool {
        (-1..=1).any(|dy| (-1..=1).any(|dx| self.lit([p[0] + dx as f64, p[1] + dy as f64])))
    }

    /// Of the points of `ellipse` at `n` equally spaced parameters: the fraction lit and the
    /// fraction occluded.
    fn fractions_on(&self, e: &Ellipse, n: usize) -> (f64, f64) {
        let (mut lit, mut occluded) = (0, 0);
        for i in 0..n {
            match self.mask_at(e.point(i as f64 * TAU / n as f64)) {
                LIT => lit += 1,
                OCCLUDED => occluded += 1,
                _ => {}
            }
        }
        (lit as f64 / n as f64, occluded as f64 / n as f64)
    }

    /// The own channel at `n` equally spaced parameters of `e` (inside the frame).
    fn levels_on(&self, e: &Ellipse, n: usize) -> Vec<f64> {
        (0..n)
            .filter_map(|i| {
                let p = e.point(i as f64 * TAU / n as f64);
                self.own_at(p[0], p[1])
            })
            .collect()
    }

    /// `p` moved along the ray from `c` through it to where the own channel crosses `thr`
    /// (the crossing nearest `p` within ±2 px), `None` when there is none.
    fn refine_radial(&self, p: [f64; 2], c: [f64; 2], thr: f64) -> Option<[f64; 2]> {
        let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
        let n = dx.hypot(dy);
        if n < 1.0 {
            return None;
        }
        let u = [dx / n, dy / n];
        const STEP: f64 = 0.25;
        const HALF: i32 = 8;
        let at = |k: i32| {
            let t = f64::from(k) * STEP;
            self.own_at(p[0] + u[0] * t, p[1] + u[1] * t)
        };
        let mut best: Option<f64> = None;
        let mut prev = at(-HALF)?;
        for k in -HALF + 1..=HALF {
            let v = at(k)?;
            if (prev - thr) * (v - thr) <= 0.0 && prev != v {
                let t = (f64::from(k - 1) + (thr - prev) / (v - prev)) * STEP;
                if best.is_none_or(|b| t.abs() < b.abs()) {
                    best = Some(t);
                }
            }
            prev = v;
        }
        best.map(|t| [p[0] + u[0] * t, p[1] + u[1] * t])
    }
}

/// A target candidate: a lit ring with a dark interior.
#[derive(Debug, Clone, Copy)]
struct Ring {
    /// Inner edge (0.12 m).
    inner: Ellipse,
    /// Outer edge (0.15 m).
    outer: Ellipse,
    /// Image of the target centre.
    center: [f64; 2],
    /// Index of the ring's outer contour.
    contour: usize,
}

impl Ring {
    /// Pixels per metre in the rune plane along the image direction `u` (unit), from the ring.
    fn scale_towards(&self, u: [f64; 2]) -> f64 {
        self.inner.radius_towards(u) / RING_INNER_M
    }
}

/// A top-level blob of the mask (logo candidate): contour index and bounding box.
#[derive(Debug, Clone, Copy)]
struct Blob {
    contour: usize,
    rect: core::Rect,
}

impl Blob {
    fn center(&self) -> [f64; 2] {
        [
            f64::from(self.rect.x) + f64::from(self.rect.width - 1) * 0.5,
            f64::from(self.rect.y) + f64::from(self.rect.height - 1) * 0.5,
        ]
    }
}

/// The power-rune detector for one camera; keeps its scratch images between frames.
pub struct RuneDetector {
    threshold: u8,
    color_margin: u8,
    pnp: PlanePnp,
    mask: Mat,
    debayered: Mat,
    contours: Vector<Vector<Point>>,
    hierarchy: Vector<Vec4i>,
    fit_points: Vector<Point2f>,
    refined: Vec<[f64; 2]>,
    rings: Vec<Ring>,
    blobs: Vec<Blob>,
    planes: Vector<Mat>,
    scratch: Mat,
    closed: Mat,
    kernel: Mat,
    growth_kernel: Mat,
    /// Where to look first in the next frame (around the last detection).
    window: Option<core::Rect>,
}

/// solvePnP for the rune plane: camera and scratch buffers.
struct PlanePnp {
    method: RunePnpMethod,
    /// fx, fy, cx, cy, pixels.
    intrinsics: [f64; 4],
    /// Distortion k1, k2, p1, p2, k3.
    lens: [f64; 5],
    /// Gravity (down) in the camera frame, when known.
    down: Option<Vector3<f64>>,
    camera_matrix: Mat,
    distortion: Mat,
    object: Vector<Point3d>,
    image: Vector<Point2d>,
    projected: Vector<Point2d>,
    rvecs: Vector<Mat>,
    tvecs: Vector<Mat>,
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
        let camera_matrix = Mat::from_slice_2d(&[
            [camera.fx, 0.0, camera.cx],
            [0.0, camera.fy, camera.cy],
            [0.0, 0.0, 1.0],
        ])?;
        let distortion = Mat::from_slice_2d(&[camera.distortion])?;
        Ok(RuneDetector {
            threshold: cfg.binary_threshold.max(1),
            color_margin: cfg.color_margin.round() as u8,
            pnp: PlanePnp {
                method: RunePnpMethod::default(),
                intrinsics: [camera.fx, camera.fy, camera.cx, camera.cy],
                lens: camera.distortion,
                down: None,
                camera_matrix,
                distortion,
                object: Vector::with_capacity(96),
                image: Vector::with_capacity(8),
                projected: Vector::with_capacity(96),
                rvecs: Vector::new(),
                tvecs: Vector::new(),
            },
            mask: Mat::default(),
            debayered: Mat::default(),
            contours: Vector::new(),
            hierarchy: Vector::new(),
            fit_points: Vector::new(),
            refined: Vec::new(),
            rings: Vec::new(),
            blobs: Vec::new(),
            planes: Vector::new(),
            scratch: Mat::default(),
            closed: Mat::default(),
            window: None,
            growth_kernel: imgproc::get_structuring_element(
                imgproc::MORPH_RECT,
                core::Size::new(
                    2 * OCCLUSION_GROWTH_PX as i32 + 1,
                    2 * OCCLUSION_GROWTH_PX as i32 + 1,
                ),
                Point::new(-1, -1),
            )?,
            kernel: imgproc::get_structuring_element(
                imgproc::MORPH_RECT,
                core::Size::new(2 * CLOSING_PX as i32 + 1, 2 * CLOSING_PX as i32 + 1),
                Point::new(-1, -1),
            )?,
        })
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
            PixelFormat::BayerRg8 => {
                *out = RuneTarget::default();
                let mut bgr = std::mem::take(&mut self.debayered);
                let floor = self.threshold;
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
        core::split(sub, &mut self.planes)?;
        if self.mask.rows() != roi.height || self.mask.cols() != roi.width {
            self.mask = Mat::new_rows_cols_with_default(
                roi.height,
                roi.width,
                CV_8UC1,
                core::Scalar::all(0.0),
            )?;
        }
        {
            let (own, oth, green) = (
                self.planes.get(ch)?,
                self.planes.get(other)?,
                self.planes.get(1)?,
            );
            build_mask(
                own.data_bytes()?,
                oth.data_bytes()?,
                green.data_bytes()?,
                self.mask.data_bytes_mut()?,
                self.threshold,
                self.color_margin,
            );
        }
        // Unlit pixels near a light of another colour count as occluded too: its halo, below
        // the threshold, would still cut a ring it lies across.
        core::in_range(
            &self.mask,
            &core::Scalar::all(f64::from(OCCLUDED)),
            &core::Scalar::all(f64::from(OCCLUDED)),
            &mut self.scratch,
        )?;
        imgproc::dilate(
            &self.scratch,
            &mut self.closed,
            &self.growth_kernel,
            Point::new(-1, -1),
            1,
            core::BORDER_CONSTANT,
            core::Scalar::all(0.0),
        )?;
        imgproc::threshold(
            &self.closed,
            &mut self.scratch,
            0.0,
            f64::from(OCCLUDED),
            imgproc::THRESH_BINARY,
        )?;
        core::max(&self.mask, &self.scratch, &mut self.closed)?;
        std::mem::swap(&mut self.mask, &mut self.closed);
        // Contours on the mask closed over small gaps: the dark halo of a light in front of a
        // ring still cuts it (the lit pixels themselves are read from the mask).
        imgproc::morphology_ex(
            &self.mask,
            &mut self.closed,
            imgproc::MORPH_CLOSE,
            &self.kernel,
            Point::new(-1, -1),
            1,
            core::BORDER_CONSTANT,
            imgproc::morphology_default_border_value()?,
        )?;
        imgproc::find_contours_with_hierarchy(
            &self.closed,
            &mut self.contours,
            &mut self.hierarchy,
            imgproc::RETR_CCOMP,
            imgproc::CHAIN_APPROX_NONE,
            Point::new(roi.x, roi.y),
        )?;
        let img = Img {
            bgr: frame.data,
            stride: frame.stride as usize,
            w: frame.width as usize,
            h: frame.height as usize,
            ch,
            mask: self.mask.data_bytes()?,
            ox: roi.x as usize,
            oy: roi.y as usize,
            mw: roi.width as usize,
            mh: roi.height as usize,
        };
        self.rings.clear();
        self.blobs.clear();
        for i in 0..self.contours.len() {
            let link = self.hierarchy.get(i)?;
            let parent = link[3];
            let contour = self.contours.get(i)?;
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
            let outer = self.contours.get(parent as usize)?;
            if let Some(ring) = ring_candidate(
                &img,
                &contour,
                &outer,
                parent as usize,
                &mut self.fit_points,
                &mut self.refined,
            )? {
                self.rings.push(ring);
            }
        }
        // The best (ring, logo) pair: the logo distance closest to the ring's prediction.
        let mut best: Option<(f64, usize, [f64; 2], f64)> = None;
        for (ri, ring) in self.rings.iter().enumerate() {
            if let Some((score, logo, side)) = find_logo(&img, ring, &self.blobs) {
                if best.is_none_or(|b| score < b.0) {
                    best = Some((score, ri, logo, side));
                }
            }
        }
        let Some((_, ri, coarse_logo, side_px)) = best else {
            return Ok(());
        };
        let ring = self.rings[ri];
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

impl PlanePnp {
    /// The arm-frame pose from the logo and the ring, or `None`.
    ///
    /// The first solve takes the ring's ellipse centre for the target and the ends of two
    /// conjugate diameters of the outer ellipse for the ring points (exact for an affine
    /// camera). Each solution then corrects them for perspective, re-solving each time
    /// ([`PERSPECTIVE_PASSES`]): the target becomes the pole of the face's vanishing line with
    /// respect to the ring's ellipses (the image of the circle's centre, which the ellipse's
    /// centre is not), and each ring point lies on the line from there towards the projected
    /// ring point, 0.15 m out as measured from the middle of the ring (which no symmetric
    /// displacement of its two edges moves). Of two solutions (IPPE's planar ambiguity), the
    /// one with the smaller reprojection error wins, unless both are within
    /// [`AMBIGUITY_RMS_PX`] and gravity is known: then the one whose face is closer to vertical
    /// wins, and is re-solved with the face vertical ([`PlanePnp::solve_vertical`], with the
    /// same perspective passes), which is kept unless it fits worse by more than
    /// [`VERTICAL_TOLERANCE_PX`].
    fn solve(&mut self, logo: [f64; 2], ring: &Ring) -> opencv::Result<Option<Pose>> {
        let (r, o) = (TARGET_RADIUS_M, RING_OUTER_M);
        self.object.clear();
        for p in [
            [0.0, 0.0],
            [r, 0.0],
            [r - o, 0.0],
            [r, -o],
            [r + o, 0.0],
            [r, o],
        ] {
            self.object.push(Point3d::new(p[0], p[1], 0.0));
        }
        let t = ring.center;
        let toward_logo = unit(logo[0] - t[0], logo[1] - t[1]);
        let phi0 = ring.outer.param_towards(toward_logo);
        let ring_px: [[f64; 2]; 4] =
            std::array::from_fn(|k| ring.outer.point(phi0 + k as f64 * FRAC_PI_2));
        self.set_image(logo, t, &ring_px);
        let mut starts: Vec<(Mat, Mat)> = Vec::with_capacity(2);
        match self.method {
            RunePnpMethod::Ippe => {
                let n = crate::pnp::ippe(
                    &self.object,
                    &self.image,
                    (&self.camera_matrix, &self.distortion),
                    &mut self.rvecs,
                    &mut self.tvecs,
                )?;
                for k in 0..n {
                    starts.push((self.rvecs.get(k)?, self.tvecs.get(k)?));
                }
            }
            RunePnpMethod::Iterative => {
                let (mut rvec, mut tvec) = (Mat::default(), Mat::default());
                if calib3d::solve_pnp(
                    &self.object,
                    &self.image,
                    &self.camera_matrix,
                    &self.distortion,
                    &mut rvec,
                    &mut tvec,
                    false,
                    calib3d::SOLVEPNP_ITERATIVE,
                )? {
                    starts.push((rvec, tvec));
                }
            }
        }
        let mut poses: Vec<Pose> = Vec::with_capacity(2);
        for (mut rvec, mut tvec) in starts {
            let mut points = (t, ring_px);
            let mut ok = true;
            for _ in 0..PERSPECTIVE_PASSES {
                self.set_image(logo, points.0, &points.1);
                self.refine(&mut rvec, &mut tvec)?;
                match self.perspective_points(&rvec, &tvec, ring)? {
                    Some(p) => points = p,
                    None => {
                        ok = false;
                        break;
                    }
                }
            }
            if !ok {
                continue;
            }
            self.set_image(logo, points.0, &points.1);
            self.refine(&mut rvec, &mut tvec)?;
            if let Some(mut p) = self.pose_of(&rvec, &tvec)? {
                (p.target_px, p.ring_px) = points;
                poses.push(p);
            }
        }
        poses.sort_by(|a, b| a.rms.total_cmp(&b.rms));
        let best = match (poses.first(), poses.get(1), self.down) {
            (Some(a), Some(b), Some(down)) if b.rms - a.rms <= AMBIGUITY_RMS_PX => {
                let tilt = |p: &Pose| {
                    (Rotation3::from_scaled_axis(p.rvec) * Vector3::z())
                        .dot(&down)
                        .abs()
                };
                Some(if tilt(b) < tilt(a) { *b } else { *a })
            }
            (a, _, _) => a.copied(),
        };
        let (Some(free), Some(down)) = (best, self.down) else {
            return Ok(best);
        };
        // The face stands vertical: re-solve with its normal perpendicular to gravity.
        let mut cur = free;
        for pass in 0..=PERSPECTIVE_PASSES {
            self.set_image(logo, cur.target_px, &cur.ring_px);
            let Some(mut v) = self.solve_vertical(&cur, &down) else {
                return Ok(best);
            };
            (v.target_px, v.ring_px) = (cur.target_px, cur.ring_px);
            if pass == PERSPECTIVE_PASSES {
                cur = v;
                break;
            }
            let rvec = Mat::from_slice(v.rvec.as_slice())?.try_clone()?;
            let tvec = Mat::from_slice(v.tvec.as_slice())?.try_clone()?;
            let Some(points) = self.perspective_points(&rvec, &tvec, ring)? else {
                return Ok(best);
            };
            (v.target_px, v.ring_px) = points;
            cur = v;
        }
        Ok(Some(if cur.rms <= free.rms + VERTICAL_TOLERANCE_PX {
            cur
        } else {
            free
        }))
    }

    /// Projects a camera-frame point to pixels with the camera's distortion (the model of
    /// `cv::projectPoints`); `None` behind the camera.
    fn project(&self, p: &Vector3<f64>) -> Option<[f64; 2]> {
        if p.z <= 1e-9 {
            return None;
        }
        let (x, y) = (p.x / p.z, p.y / p.z);
        let [k1, k2, p1, p2, k3] = self.lens;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        let [fx, fy, cx, cy] = self.intrinsics;
        Some([fx * xd + cx, fy * yd + cy])
    }

    /// Re-solves `start` on the current image points with the face vertical: its normal
    /// perpendicular to `down` (unit, camera frame). Five parameters (the normal's azimuth about
    /// gravity, the arm's angle in the face, the logo position), Levenberg–Marquardt with
    /// numeric derivatives. `None` when it degenerates or the face would look away.
    fn solve_vertical(&self, start: &Pose, down: &Vector3<f64>) -> Option<Pose> {
        let rot0 = Rotation3::from_scaled_axis(start.rvec);
        let n0 = -(rot0 * Vector3::z());
        let h1 = (n0 - down * n0.dot(down)).try_normalize(1e-6)?;
        let h2 = down.cross(&h1);
        // Arm-frame axes (x along the arm, y 90° clockwise, z into the face) for (ψ, θ).
        let axes = |psi: f64, theta: f64| {
            let into = -(h1 * psi.cos() + h2 * psi.sin());
            let xp = down.cross(&into);
            let (s, c) = theta.sin_cos();
            (xp * c + down * s, down * c - xp * s, into)
        };
        let u0 = rot0 * Vector3::x();
        let theta0 = u0.dot(down).atan2(u0.dot(&down.cross(&-h1)));
        let image: Vec<[f64; 2]> = self.image.iter().map(|p| [p.x, p.y]).collect();
        let object: Vec<[f64; 2]> = self.object.iter().map(|p| [p.x, p.y]).collect();
        let residuals = |p: &[f64; 5]| -> Option<[f64; 12]> {
            let (u, w, _) = axes(p[0], p[1]);
            let t = Vector3::new(p[2], p[3], p[4]);
            let mut r = [0.0; 12];
            for (k, (o, m)) in object.iter().zip(&image).enumerate() {
                let q = self.project(&(t + u * o[0] + w * o[1]))?;
                r[2 * k] = q[0] - m[0];
                r[2 * k + 1] = q[1] - m[1];
            }
            Some(r)
        };
        let cost = |r: &[f64; 12]| r.iter().map(|v| v * v).sum::<f64>();
        let mut p = [0.0, theta0, start.tvec.x, start.tvec.y, start.tvec.z];
        let mut r = residuals(&p)?;
        let mut c = cost(&r);
        let mut lambda = 1e-3;
        for _ in 0..30 {
            let mut jac = nalgebra::SMatrix::<f64, 12, 5>::zeros();
            for j in 0..5 {
                let h = if j < 2 {
                    1e-7
                } else {
                    1e-7 * p[4].abs().max(1.0)
                };
                let (mut hi, mut lo) = (p, p);
                hi[j] += h;
                lo[j] -= h;
                let (rh, rl) = (residuals(&hi)?, residuals(&lo)?);
                for i in 0..12 {
                    jac[(i, j)] = (rh[i] - rl[i]) / (2.0 * h);
                }
            }
            let rv = nalgebra::SVector::<f64, 12>::from_column_slice(&r);
            let a = jac.transpose() * jac;
            let g = jac.transpose() * rv;
            let mut damped = a;
            for j in 0..5 {
                damped[(j, j)] += lambda * a[(j, j)].max(1e-12);
            }
            let step = damped.lu().solve(&(-g))?;
            let mut q = p;
            for j in 0..5 {
                q[j] += step[j];
            }
            match residuals(&q) {
                Some(rq) if cost(&rq) < c => {
                    let gain = c - cost(&rq);
                    (p, r, c) = (q, rq, cost(&rq));
                    lambda = (lambda * 0.1).max(1e-9);
                    if gain < 1e-12 * c.max(1e-12) || step.norm() < 1e-10 {
                        break;
                    }
                }
                _ => {
                    lambda *= 10.0;
                    if lambda > 1e6 {
                        break;
                    }
                }
            }
        }
        let (u, w, into) = axes(p[0], p[1]);
        let t = Vector3::new(p[2], p[3], p[4]);
        if !(t.iter().all(|v| v.is_finite()) && t.z > 0.0 && into.dot(&t) > 0.0) {
            return None;
        }
        let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[u, w, into]));
        Some(Pose {
            rvec: rot.scaled_axis(),
            tvec: t,
            rms: (c / image.len() as f64).sqrt(),
            target_px: start.target_px,
            ring_px: start.ring_px,
        })
    }

    /// Sets the image points: logo, target centre, ring points.
    fn set_image(&mut self, logo: [f64; 2], target: [f64; 2], ring: &[[f64; 2]; 4]) {
        self.image.clear();
        for p in [logo, target].iter().chain(ring) {
            self.image.push(Point2d::new(p[0], p[1]));
        }
    }

    /// Levenberg–Marquardt refinement of a pose on the current points.
    fn refine(&mut self, rvec: &mut Mat, tvec: &mut Mat) -> opencv::Result<()> {
        calib3d::solve_pnp_refine_lm_def(
            &self.object,
            &self.image,
            &self.camera_matrix,
            &self.distortion,
            rvec,
            tvec,
        )
    }

    /// The target centre and ring points the ring's ellipses give under the pose (see
    /// [`PlanePnp::solve`]); `None` when the geometry degenerates.
    #[allow(clippy::type_complexity)]
    fn perspective_points(
        &mut self,
        rvec: &Mat,
        tvec: &Mat,
        ring: &Ring,
    ) -> opencv::Result<Option<([f64; 2], [[f64; 2]; 4])>> {
        let r = crate::pnp::vec3(rvec)?;
        let n = Rotation3::from_scaled_axis(r) * Vector3::z();
        let [fx, fy, cx, cy] = self.intrinsics;
        // The plane's vanishing line K^-T n.
        let line = Vector3::new(n.x / fx, n.y / fy, n.z - cx * n.x / fx - cy * n.y / fy);
        let (Some(ci), Some(co)) = (pole(&ring.inner, &line), pole(&ring.outer, &line)) else {
            return Ok(None);
        };
        let c = [(ci[0] + co[0]) * 0.5, (ci[1] + co[1]) * 0.5];
        // Ring points 2..=5 of the object, projected; the lines from the centre through them.
        calib3d::project_points(
            &self.object,
            rvec,
            tvec,
            &self.camera_matrix,
            &self.distortion,
            &mut self.projected,
            &mut core::no_array(),
            0.0,
        )?;
        let mut ring_px = [[0.0; 2]; 4];
        for (k, out) in ring_px.iter_mut().enumerate() {
            let q = self.projected.get(k + 2)?;
            let d = unit(q.x - c[0], q.y - c[1]);
            let (Some(po), Some(pi)) = (ray_hit(&ring.outer, c, d), ray_hit(&ring.inner, c, d))
            else {
                return Ok(None);
            };
            // From the ring's middle (0.135 m): an edge displaced by blur, bloom or the
            // threshold moves the inner and the outer edge apart or together alike.
            let dist = |p: [f64; 2]| (p[0] - c[0]).hypot(p[1] - c[1]);
            let r =
                0.5 * (dist(po) + dist(pi)) * 2.0 * RING_OUTER_M / (RING_OUTER_M + RING_INNER_M);
            *out = [c[0] + d[0] * r, c[1] + d[1] * r];
        }
        Ok(Some((c, ring_px)))
    }

    /// A solution as a [`Pose`] with its RMS reprojection error; `None` unless finite, in front
    /// of the camera and facing it.
    fn pose_of(&mut self, rvec: &Mat, tvec: &Mat) -> opencv::Result<Option<Pose>> {
        let r = crate::pnp::vec3(rvec)?;
        let t = crate::pnp::vec3(tvec)?;
        if !(r.iter().chain(t.iter()).all(|v| v.is_finite())) || t.z <= 0.0 {
            return Ok(None);
        }
        let into = Rotation3::from_scaled_axis(r) * Vector3::z();
        if into.dot(&t) <= 0.0 {
            return Ok(None); // the face would look away from the camera
        }
        let sq = crate::pnp::reprojection_sq(
            (&self.object, &self.image),
            (rvec, tvec),
            (&self.camera_matrix, &self.distortion),
            &mut self.projected,
        )?;
        let rms = (sq / self.image.len().max(1) as f64).sqrt();
        Ok(rms.is_finite().then_some(Pose {
            rvec: r,
            tvec: t,
            rms,
            target_px: [0.0; 2],
            ring_px: [[0.0; 2]; 4],
        }))
    }

    /// How many of the other four arms are lit like a hit arm (target rings, bullseye and
    /// strip), sampled where `pose` puts them.
    fn count_hit_arms(&mut self, img: &Img<'_>, pose: &Pose) -> opencv::Result<usize> {
        const PER_ARM: usize = 20;
        self.object.clear();
        for j in 1..ARM_COUNT {
            let (s, c) = (j as f64 * TAU / ARM_COUNT as f64).sin_cos();
            let at = |along: f64, across: f64| {
                Point3d::new(along * c - across * s, along * s + across * c, 0.0)
            };
            self.object.push(at(TARGET_RADIUS_M, 0.0));
            for k in 0..8 {
                let (ks, kc) = (k as f64 * TAU / 8.0).sin_cos();
                for r in [0.09, 0.135] {
                    self.object.push(at(TARGET_RADIUS_M + r * kc, r * ks));
                }
            }
            for along in [0.25, 0.35, 0.45] {
                self.object.push(at(along, 0.0));
            }
        }
        let rvec = Mat::from_slice(pose.rvec.as_slice())?;
        let tvec = Mat::from_slice(pose.tvec.as_slice())?;
        calib3d::project_points(
            &self.object,
            &rvec,
            &tvec,
            &self.camera_matrix,
            &self.distortion,
            &mut self.projected,
            &mut core::no_array(),
            0.0,
        )?;
        let pts: Vec<Point2d> = self.projected.to_vec();
        Ok(pts
            .chunks_exact(PER_ARM)
            .filter(|arm| {
                let lit = arm.iter().filter(|p| img.lit_near([p.x, p.y])).count();
                lit as f64 >= HIT_FILL * PER_ARM as f64
            })
            .count())
    }
}

/// A solved arm-frame pose.
#[derive(Debug, Clone, Copy)]
struct Pose {
    rvec: Vector3<f64>,
    tvec: Vector3<f64>,
    rms: f64,
    /// Image points of the target centre and the ring points the pose was solved on.
    target_px: [f64; 2],
    ring_px: [[f64; 2]; 4],
}

/// The conic matrix `C` of an ellipse (`xᵀ C x = 0` for homogeneous pixels `x` on it; negative
/// inside).
fn conic(e: &Ellipse) -> Matrix3<f64> {
    let (c, s) = (e.cos, e.sin);
    let (ia, ib) = (1.0 / (e.a * e.a), 1.0 / (e.b * e.b));
    let m = Matrix2::new(
        c * c * ia + s * s * ib,
        c * s * (ia - ib),
        c * s * (ia - ib),
        s * s * ia + c * c * ib,
    );
    let c0 = Vector2::new(e.c[0], e.c[1]);
    let q = -(m * c0);
    let k = c0.dot(&(m * c0)) - 1.0;
    Matrix3::new(
        m[(0, 0)],
        m[(0, 1)],
        q.x,
        m[(1, 0)],
        m[(1, 1)],
        q.y,
        q.x,
        q.y,
        k,
    )
}

/// The pole of the homogeneous image line `line` with respect to the ellipse, pixels: for the
/// vanishing line of the ellipse's plane, the image of the circle's centre.
fn pole(e: &Ellipse, line: &Vector3<f64>) -> Option<[f64; 2]> {
    let p = conic(e).try_inverse()? * line;
    let (x, y) = (p.x / p.z, p.y / p.z);
    (x.is_finite() && y.is_finite()).then_some([x, y])
}

/// Where the ray from `c` (inside the ellipse) along the unit vector `d` leaves the ellipse.
fn ray_hit(e: &Ellipse, c: [f64; 2], d: [f64; 2]) -> Option<[f64; 2]> {
    let m = conic(e);
    let x0 = Vector3::new(c[0], c[1], 1.0);
    let dd = Vector3::new(d[0], d[1], 0.0);
    let (a, b, k) = (dd.dot(&(m * dd)), x0.dot(&(m * dd)), x0.dot(&(m * x0)));
    let disc = b * b - a * k;
    if !(a > 0.0 && disc >= 0.0) {
        return None;
    }
    let s = (-b + disc.sqrt()) / a;
    (s > 0.0).then_some([c[0] + s * d[0], c[1] + s * d[1]])
}

/// Writes the rune mask of a frame, given as its planes (the own colour's channel, the other
/// team's, green), into `mask`: [`LIT`] where the own channel is at least `thr` and exceeds the
/// other team's by `margin`, scaled down linearly to 0 as the own channel goes from `thr` to 255
/// (an over-exposed core turns white); [`OCCLUDED`] where the other team's colour is lit the
/// same way, or white (every channel halfway from `thr` to 255); 0 elsewhere. (Not merely a
/// bright channel: the colour fringes of a debayered edge of the rune's own light must not
/// count.) Branch-free over contiguous planes, so that it vectorises.
fn build_mask(own: &[u8], other: &[u8], green: &[u8], mask: &mut [u8], thr: u8, margin: u8) {
    // u16 lanes: each product is of two bytes.
    let (t, k) = (u16::from(thr), u16::from(margin));
    // White: every channel halfway from the threshold to saturation (a core of the rune's
    // colour has its other channels near the threshold).
    let white = (u16::from(thr) + 255) / 2;
    for (((m, &a), &b), &g) in mask.iter_mut().zip(own).zip(other).zip(green) {
        let (a, b, g) = (u16::from(a), u16::from(b), u16::from(g));
        let lit = (a >= t) & (a >= b) & (a.saturating_sub(b) * (255 - t) >= k * (255 - a));
        let foreign = ((b >= t) & (b >= a + k)) | (a.min(b).min(g) >= white);
        *m = (u8::from(lit) * LIT) | (u8::from(!lit & foreign) * OCCLUDED);
    }
}

/// The ring whose inner edge is the hole contour `hole` and whose outer edge is on the outer
/// contour `outer` (index `outer_idx`), if it is an active-target candidate: an ellipse ringed
/// by a thin lit band around a dark interior.
fn ring_candidate(
    img: &Img<'_>,
    hole: &Vector<Point>,
    outer: &Vector<Point>,
    outer_idx: usize,
    fit: &mut Vector<Point2f>,
    refined: &mut Vec<[f64; 2]>,
) -> opencv::Result<Option<Ring>> {
    // Points next to an occluding light are left out (its own channel may cross too).
    let clear: Vec<[f64; 2]> = hole
        .iter()
        .filter(|p| !img.occluded_near(p.x, p.y))
        .map(|p| [f64::from(p.x), f64::from(p.y)])
        .collect();
    let n = clear.len();
    if n < MIN_HOLE_POINTS || (n as f64) < 0.4 * hole.len() as f64 {
        return Ok(None);
    }
    refined.clear();
    refined.extend_from_slice(&clear);
    let Some(plain) = fit_ellipse(refined, fit)? else {
        return Ok(None);
    };
    // A dark interior (of 25 samples, a hit target lights ~all: its inner rings and bullseye),
    // the centre dark too (not one of a hit target's inner rings, around its bullseye). Cheap,
    // and it rejects most holes, so it comes before the robust fit.
    let dark_inside = |e: &Ellipse| {
        let interior = std::iter::once(e.c)
            .chain((0..12).map(|i| e.scaled(0.46).point(i as f64 * TAU / 12.0)))
            .chain((0..12).map(|i| e.scaled(0.75).point(i as f64 * TAU / 12.0)))
            .filter(|p| img.lit(*p))
            .count();
        interior <= 8 && !img.lit_near(e.c)
    };
    if plain.minor() < MIN_HOLE_SEMI_AXIS_PX || !dark_inside(&plain) {
        return Ok(None);
    }
    let Some((coarse, _)) = fit_robust(refined, fit, (0.6 * n as f64).ceil() as usize)? else {
        return Ok(None);
    };
    refined.clear();
    refined.extend_from_slice(&clear);
    if coarse.minor() < MIN_HOLE_SEMI_AXIS_PX
        || coarse.minor() < MIN_AXIS_RATIO * coarse.major()
        || !dark_inside(&coarse)
    {
        return Ok(None);
    }
    // A thin lit ring around it (0.12–0.15 m; where not occluded), dark beyond (0.174 m) but
    // for the arm. (The hole contour runs on the ring's innermost pixels, a little outside
    // its inner edge.)
    let (lit, occluded) = img.fractions_on(&coarse.scaled(1.1), 36);
    if occluded > 0.5
        || lit < 0.85 * (1.0 - occluded)
        || img.fractions_on(&coarse.scaled(1.45), 36).0 > 0.4
    {
        return Ok(None);
    }
    // Edges to sub-pixel precision, where the own channel crosses halfway between the ring's
    // level and the dark inside (inner edge) or outside (outer edge) of it.
    let level = |k: f64, n: usize| median(&img.levels_on(&coarse.scaled(k), n));
    let (ring_level, inside, outside) = (level(1.1, 36), level(0.6, 24), level(1.45, 36));
    let contrast = ring_level - inside.max(outside);
    if contrast.is_nan() || contrast < MIN_RING_CONTRAST {
        return Ok(None);
    }
    let (thr_in, thr_out) = (0.5 * (ring_level + inside), 0.5 * (ring_level + outside));
    let n = refined.len();
    let mut kept = 0;
    for k in 0..n {
        if let Some(p) = img.refine_radial(refined[k], coarse.c, thr_in) {
            refined[kept] = p;
            kept += 1;
        }
    }
    refined.truncate(kept);
    if (kept as f64) < 0.8 * n as f64 {
        return Ok(None);
    }
    // The hole must be an ellipse (the R glyph's bowl, for one, is a rectangle) but for what
    // intrudes into it (a light of our colour in front of the ring).
    let Some((inner, rms)) = fit_robust(refined, fit, (0.6 * n as f64).ceil() as usize)? else {
        return Ok(None);
    };
    if inner.minor() < MIN_HOLE_SEMI_AXIS_PX
        || inner.minor() < MIN_AXIS_RATIO * inner.major()
        || rms > MAX_EDGE_RMS_PX + 0.01 * inner.minor()
    {
        return Ok(None);
    }
    // The outer edge: outer-contour points near the inner ellipse scaled to 0.15 m (leaving out
    // a chevron or anything else touching the ring).
    let expect = inner.scaled(RING_OUTER_M / RING_INNER_M);
    let tol = 1.5f64.max(0.06 * expect.minor());
    refined.clear();
    refined.extend(
        outer
            .iter()
            .filter(|p| !img.occluded_near(p.x, p.y))
            .filter_map(|p| img.refine_radial([f64::from(p.x), f64::from(p.y)], inner.c, thr_out))
            .filter(|p| {
                let r = expect.radius_towards(unit(p[0] - inner.c[0], p[1] - inner.c[1]));
                (expect.rho(*p) - 1.0).abs() * r <= tol
            }),
    );
    let fitted = if refined.len() as f64 >= 0.4 * outer.len() as f64 {
        fit_robust(refined, fit, MIN_HOLE_POINTS)?.and_then(|(o, rms)| {
            let off = (o.c[0] - inner.c[0]).hypot(o.c[1] - inner.c[1]);
            let ratio = (o.a * o.b / (inner.a * inner.b)).sqrt();
            let ok = rms <= MAX_EDGE_RMS_PX + 0.01 * o.minor()
                && off <= 1.0 + 0.05 * inner.minor()
                && (1.1..=1.45).contains(&ratio);
            ok.then_some(o)
        })
    } else {
        None
    };
    let (outer_e, center) = match fitted {
        Some(o) => (
            o,
            [(o.c[0] + inner.c[0]) * 0.5, (o.c[1] + inner.c[1]) * 0.5],
        ),
        None => (expect, inner.c),
    };
    Ok(Some(Ring {
        inner,
        outer: outer_e,
        center,
        contour: outer_idx,
    }))
}

/// The intersection of two rectangles, `None` when empty.
fn intersect(a: core::Rect, b: core::Rect) -> Option<core::Rect> {
    let (x0, y0) = (a.x.max(b.x), a.y.max(b.y));
    let x1 = (a.x + a.width).min(b.x + b.width);
    let y1 = (a.y + a.height).min(b.y + b.height);
    (x1 > x0 && y1 > y0).then(|| core::Rect::new(x0, y0, x1 - x0, y1 - y0))
}

/// The median of `v` (NaN when empty).
fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    match s.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => s[n / 2],
        n => 0.5 * (s[n / 2 - 1] + s[n / 2]),
    }
}

/// The unit vector along (x, y) ((1, 0) for a zero vector).
fn unit(x: f64, y: f64) -> [f64; 2] {
    let n = x.hypot(y);
    if n > 0.0 {
        [x / n, y / n]
    } else {
        [1.0, 0.0]
    }
}

/// Fits an ellipse to `points` robustly; `points` keeps the inliers. Something in front of a
/// ring bends its contour along an arc. When the plain fit is poor (RMS radial residual over
/// [`RANSAC_TRIGGER_PX`]), the 6-point fit most points agree with over [`RANSAC_TRIALS`]
/// random draws replaces it (its points within 1 px kept). Then, while the worst of 12 sectors around the centre fits
/// clearly worse than the others (RMS radial residual over 0.6 px and 3 times the median
/// sector's), its points are dropped and the ellipse refitted; then single points beyond 4
/// robust standard deviations (at least 0.6 px) go, twice at most. Returns the ellipse and
/// the RMS radial residual of the inliers, pixels; `None` when fewer than `min_keep` points
/// (or 5) remain.
fn fit_robust(
    points: &mut Vec<[f64; 2]>,
    fit: &mut Vector<Point2f>,
    min_keep: usize,
) -> opencv::Result<Option<(Ellipse, f64)>> {
    const SECTORS: usize = 12;
    let min_keep = min_keep.max(5);
    if points.len() < min_keep {
        return Ok(None);
    }
    let Some(mut e) = fit_ellipse(points, fit)? else {
        return Ok(None);
    };
    let residual = |e: &Ellipse, p: &[f64; 2]| (e.rho(*p) - 1.0) * (e.a * e.b).sqrt();
    let rms = |e: &Ellipse, points: &[[f64; 2]]| {
        (points.iter().map(|p| residual(e, p).powi(2)).sum::<f64>() / points.len() as f64).sqrt()
    };
    if rms(&e, points) > RANSAC_TRIGGER_PX {
        // A large intrusion bends the first fit everywhere: start over from the 6-point fit
        // that most points agree with (within 1 px).
        let mut state = 0x9E37_79B9_7F4A_7C15_u64 ^ points.len() as u64;
        let mut next = |n: usize| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % n as u64) as usize
        };
        let mut best: Option<(usize, Ellipse)> = None;
        let mut sample = Vec::with_capacity(6);
        for _ in 0..RANSAC_TRIALS {
            sample.clear();
            while sample.len() < 6 {
                let p = points[next(points.len())];
                if !sample.contains(&p) {
                    sample.push(p);
                }
            }
            let Some(h) = fit_ellipse(&sample, fit)? else {
                continue;
            };
            if !(h.minor() > 0.0 && h.major().is_finite()) {
                continue;
            }
            let agree = points
                .iter()
                .filter(|p| residual(&h, p).abs() <= 1.0)
                .count();
            if best.is_none_or(|b| agree > b.0) {
                best = Some((agree, h));
            }
        }
        let Some((agree, h)) = best else {
            return Ok(None);
        };
        if agree < min_keep {
            return Ok(None);
        }
        points.retain(|p| residual(&h, p).abs() <= 1.0);
        match fit_ellipse(points, fit)? {
            Some(f) => e = f,
            None => return Ok(None),
        }
    }
    let sector = |e: &Ellipse, p: &[f64; 2]| {
        let a = (p[1] - e.c[1]).atan2(p[0] - e.c[0]).rem_euclid(TAU);
        ((a / TAU * SECTORS as f64) as usize).min(SECTORS - 1)
    };
    for pass in 0..SECTORS + 2 {
        let before = points.len();
        if pass < SECTORS {
            let mut sums = [(0.0f64, 0usize); SECTORS];
            for p in points.iter() {
                let s = &mut sums[sector(&e, p)];
                s.0 += residual(&e, p).powi(2);
                s.1 += 1;
            }
            let rms: Vec<(usize, f64)> = sums
                .iter()
                .enumerate()
                .filter(|(_, s)| s.1 >= 3)
                .map(|(k, s)| (k, (s.0 / s.1 as f64).sqrt()))
                .collect();
            let med = median(&rms.iter().map(|r| r.1).collect::<Vec<_>>());
            let Some(&(worst, worst_rms)) = rms.iter().max_by(|a, b| a.1.total_cmp(&b.1)) else {
                return Ok(None);
            };
            if worst_rms > 0.6f64.max(3.0 * med) {
                let e0 = e;
                points.retain(|p| sector(&e0, p) != worst);
            }
        }
        if points.len() == before {
            // Single outliers.
            let abs: Vec<f64> = points.iter().map(|p| residual(&e, p).abs()).collect();
            let limit = (4.0 * 1.4826 * median(&abs)).max(0.6);
            points.retain(|p| residual(&e, p).abs() <= limit);
            if points.len() == before {
                break;
            }
        }
        if points.len() < min_keep {
            return Ok(None);
        }
        match fit_ellipse(points, fit)? {
            Some(f) => e = f,
            None => return Ok(None),
        }
    }
    Ok(Some((e, rms(&e, points))))
}

/// Fits an ellipse to `points` (at least 5).
fn fit_ellipse(points: &[[f64; 2]], fit: &mut Vector<Point2f>) -> opencv::Result<Option<Ellipse>> {
    if points.len() < 5 {
        return Ok(None);
    }
    fit.clear();
    for p in points {
        fit.push(Point2f::new(p[0] as f32, p[1] as f32));
    }
    Ok(Ellipse::from_rotated_rect(&imgproc::fit_ellipse(fit)?))
}

/// The logo for the active-target candidate `ring`: among `blobs`, one of the logo's size at the
/// predicted 0.7 m from the ring with the active arm's chevrons between them. Returns (score,
/// logo centre, logo side in pixels); the smaller the score, the better the distance fits.
fn find_logo(img: &Img<'_>, ring: &Ring, blobs: &[Blob]) -> Option<(f64, [f64; 2], f64)> {
    let t = ring.center;
    let sx = ring.scale_towards([1.0, 0.0]);
    let sy = ring.scale_towards([0.0, 1.0]);
    let mut best: Option<(f64, [f64; 2], f64)> = None;
    for b in blobs.iter().filter(|b| b.contour != ring.contour) {
        let q = b.center();
        let (dx, dy) = (q[0] - t[0], q[1] - t[1]);
        let dist = dx.hypot(dy);
        if dist < 1.0 {
            continue;
        }
        let u = [dx / dist, dy / dist];
        let expected = TARGET_RADIUS_M * ring.scale_towards(u);
        let ratio = dist / expected;
        if (ratio - 1.0).abs() > LOGO_DISTANCE_TOL {
            continue;
        }
        // The R glyph is 5/7 of the logo wide and as high; the glow square is the logo.
        let wr = f64::from(b.rect.width) / (LOGO_SIDE_M * sx);
        let hr = f64::from(b.rect.height) / (LOGO_SIDE_M * sy);
        if !(0.55..=1.45).contains(&hr) || !(0.45..=1.45).contains(&wr) {
            continue;
        }
        if own_fill(img, &b.rect) < 0.3 {
            continue; // not lit in the rune's colour (a light of another colour)
        }
        let fill = arm_fill(img, q, t, ring);
        if !(CHEVRON_FILL[0]..=CHEVRON_FILL[1]).contains(&fill) {
            continue;
        }
        let score = (ratio - 1.0).abs() + 0.05 * (hr - 1.0).abs();
        if best.is_none_or(|bb| score < bb.0) {
            best = Some((score, q, LOGO_SIDE_M * sx.max(sy)));
        }
    }
    best
}

/// Fraction of the pixels of `rect` lit in the rune's colour.
fn own_fill(img: &Img<'_>, rect: &core::Rect) -> f64 {
    let lit: usize = (rect.y..rect.y + rect.height)
        .map(|y| {
            (rect.x..rect.x + rect.width)
                .filter(|&x| img.lit([f64::from(x), f64::from(y)]))
                .count()
        })
        .sum();
    lit as f64 / f64::from((rect.width * rect.height).max(1))
}

/// Lit fraction of the strip between the logo `l` and the target `t` (0.14–0.52 m from the
/// logo, on the centre line and 2 cm either side).
fn arm_fill(img: &Img<'_>, l: [f64; 2], t: [f64; 2], ring: &Ring) -> f64 {
    let (dx, dy) = (t[0] - l[0], t[1] - l[1]);
    let len = dx.hypot(dy);
    let u = [dx / len, dy / len];
    let n = [-u[1], u[0]];
    let k = len / TARGET_RADIUS_M;
    let kp = ring.scale_towards(n);
    let (mut lit, mut total) = (0usize, 0usize);
    for i in 0..20 {
        let a = 0.14 + 0.02 * i as f64;
        for o in [-0.02, 0.0, 0.02] {
            let p = [
                l[0] + u[0] * a * k + n[0] * o * kp,
                l[1] + u[1] * a * k + n[1] * o * kp,
            ];
            total += 1;
            lit += img.lit(p) as usize;
        }
    }
    lit as f64 / total as f64
}

/// The logo centre near `q`: the centre of the box where the maxima of the own channel over
/// the columns and rows of a window of half side `half` (pixels) cross halfway between their
/// extremes, to sub-pixel precision. `None` when the window leaves the frame or is lit at its
/// edge.
fn refine_logo(img: &Img<'_>, q: [f64; 2], half: f64) -> Option<[f64; 2]> {
    let x0 = (q[0] - half).floor();
    let x1 = (q[0] + half).ceil();
    let y0 = (q[1] - half).floor();
    let y1 = (q[1] + half).ceil();
    if x0 < 0.0 || y0 < 0.0 || x1 >= img.w as f64 || y1 >= img.h as f64 {
        return None;
    }
    let (x0, x1, y0, y1) = (x0 as usize, x1 as usize, y0 as usize, y1 as usize);
    let cols: Vec<f64> = (x0..=x1)
        .map(|x| f64::from((y0..=y1).map(|y| img.own(x, y)).max().unwrap_or(0)))
        .collect();
    let rows: Vec<f64> = (y0..=y1)
        .map(|y| f64::from((x0..=x1).map(|x| img.own(x, y)).max().unwrap_or(0)))
        .collect();
    let mid = |p: &[f64]| {
        let (lo, hi) = p
            .iter()
            .fold((f64::MAX, f64::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
        0.5 * (lo + hi)
    };
    let cx = profile_center(&cols, mid(&cols))?;
    let cy = profile_center(&rows, mid(&rows))?;
    Some([x0 as f64 + cx, y0 as f64 + cy])
}

/// Midpoint of the first rising and last falling crossing of `thr` in `p` (index units,
/// linear interpolation); `None` when `p` starts or ends at or above `thr` or never reaches it.
fn profile_center(p: &[f64], thr: f64) -> Option<f64> {
    let first = p.iter().position(|&v| v >= thr)?;
    let last = p.iter().rposition(|&v| v >= thr)?;
    if first == 0 || last + 1 >= p.len() {
        return None;
    }
    let lo = (first - 1) as f64 + (thr - p[first - 1]) / (p[first] - p[first - 1]);
    let hi = last as f64 + (p[last] - thr) / (p[last] - p[last + 1]);
    Some(0.5 * (lo + hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ellipse_points_radii_and_parameters_agree() {
        let e = Ellipse {
            c: [10.0, 20.0],
            a: 5.0,
            b: 3.0,
            cos: 30f64.to_radians().cos(),
            sin: 30f64.to_radians().sin(),
        };
        for i in 0..16 {
            let phi = i as f64 * TAU / 16.0;
            let p = e.point(phi);
            assert!((e.rho(p) - 1.0).abs() < 1e-12);
            let u = unit(p[0] - e.c[0], p[1] - e.c[1]);
            let r = (p[0] - e.c[0]).hypot(p[1] - e.c[1]);
            assert!((e.radius_towards(u) - r).abs() < 1e-9);
            let back = e.param_towards(u);
            assert!((back - phi).sin().abs() < 1e-9 && (back - phi).cos() > 0.0);
        }
        // The parameter grows clockwise in the image (towards +y from +x).
        let round = Ellipse {
            cos: 1.0,
            sin: 0.0,
            ..e
        };
        assert!(round.point(0.1)[1] > round.c[1]);
    }

    #[test]
    fn profile_centre_interpolates_both_edges() {
        // Rising from 0 to 200 between 1 and 2 (crossing 100 at 1.5), falling between 5 and 6
        // (crossing at 5.25): centre 3.375.
        let p = [0.0, 0.0, 200.0, 200.0, 200.0, 200.0, 50.0, 0.0];
        let c = profile_center(&p, 100.0).unwrap();
        assert!((c - 0.5 * (1.5 + 5.0 + 100.0 / 150.0)).abs() < 1e-12, "{c}");
        assert_eq!(profile_center(&[200.0, 0.0], 100.0), None);
        assert_eq!(profile_center(&[0.0, 0.0], 100.0), None);
    }

    #[test]
    fn the_mask_takes_own_colour_and_saturation_and_marks_other_lights() {
        let px: [[u8; 3]; 7] = [
            [255, 190, 150], // blue core
            [110, 40, 20],   // blue glow (below the threshold)
            [235, 235, 235], // white lamp
            [150, 150, 255], // red core
            [255, 255, 255], // over-exposed core
            [40, 40, 40],    // unlit structure
            [120, 190, 150], // a debayering fringe of a blue core: nothing
        ];
        let plane = |c: usize| px.iter().map(|p| p[c]).collect::<Vec<u8>>();
        let (b, g, r) = (plane(0), plane(1), plane(2));
        let mut mask = [0u8; 7];
        build_mask(&b, &r, &g, &mut mask, 150, 40);
        assert_eq!(mask, [LIT, 0, OCCLUDED, OCCLUDED, LIT, 0, 0]);
        build_mask(&r, &b, &g, &mut mask, 150, 40);
        assert_eq!(mask, [OCCLUDED, 0, OCCLUDED, LIT, LIT, 0, 0]);
    }
}
