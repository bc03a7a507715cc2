//! The keypoint backend's network (`detector.backend = "keypoint"`): a YOLO-pose-style model
//! that finds every armor plate of a letterboxed frame and regresses its four light-bar end
//! points, run by ONNX Runtime; [`crate::Detector`] then refines the corners from the light
//! bars, reads the number and solves the pose as the classical backend does.
//!
//! Model contract (README "Keypoint model layout"; `models/keypoint.onnx` is trained by
//! `tools/train_keypoint.py`):
//! - input: one tensor `float32[N, 3, H, W]`, RGB, 0–1, the frame letterboxed to W × H
//!   ([`crate::letterbox`]: aspect kept, centred, grey 114 borders). W and H are read from the
//!   model (the shipped one is 384 × 288), so other input sizes plug in.
//! - output: the first output, `float32[N, R, 21]` (or transposed, `float32[N, 21, R]`, as
//!   Ultralytics exports): R candidate rows of [`ROW_LEN`] values, `x0 y0 x1 y1 x2 y2 x3 y3`
//!   (left bar top, left bar bottom, right bar bottom, right bar top, input pixels, decoded),
//!   `objectness` (0–1), `red blue` (colour probabilities), `small large` (plate size
//!   probabilities), and 8 class probabilities in the order of [`KEYPOINT_CLASS_LABELS`].
//!   Non-maximum suppression is done here ([`suppress`]), not in the graph.

use crate::error::DetectError;
use crate::letterbox::Letterbox;
use crate::light_bar::LightBar;
use crate::ort_runtime::{load_session, resolve_model_path, OnnxLoadError};
use hawkeye_shared::messages::{label, plate_size, ArmorColor};
use opencv::core::{self, Mat};
use opencv::prelude::*;
use ort::session::Session;
use ort::value::{TensorElementType, TensorRef, ValueType};
use std::path::{Path, PathBuf};
use tracing::info;

/// Input width of the shipped model, pixels.
pub const KEYPOINT_INPUT_W: u32 = 384;
/// Input height of the shipped model, pixels.
pub const KEYPOINT_INPUT_H: u32 = 288;
/// Values per output row: 8 corner coordinates, objectness, 2 colours, 2 sizes, 8 classes.
pub const ROW_LEN: usize = 21;
/// Plate label of each class probability, in row order: 1–5, outpost, sentry, base.
pub const KEYPOINT_CLASS_LABELS: [u8; 8] =
    [1, 2, 3, 4, 5, label::OUTPOST, label::SENTRY, label::BASE];

/// One plate the network found, in frame pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeypointDetection {
    /// Light-bar end points (left top, left bottom, right bottom, right top), frame pixels.
    pub corners: [[f32; 2]; 4],
    /// Objectness, 0–1.
    pub objectness: f32,
    /// More probable light colour.
    pub color: ArmorColor,
    /// Its probability, 0–1.
    pub color_prob: f32,
    /// More probable plate size (see [`plate_size`]).
    pub size: u8,
    /// Its probability, 0–1.
    pub size_prob: f32,
    /// Most probable number (see [`label`]).
    pub label: u8,
    /// Its probability, 0–1.
    pub label_prob: f32,
}

/// Decodes one output row (input pixels) into a detection in frame pixels.
pub fn decode_row(row: &[f32; ROW_LEN], lb: &Letterbox) -> KeypointDetection {
    let corner = |k: usize| lb.to_image([row[2 * k], row[2 * k + 1]]);
    let (c, cp) = argmax(&row[9..11]);
    let (s, sp) = argmax(&row[11..13]);
    let (l, lp) = argmax(&row[13..21]);
    KeypointDetection {
        corners: [corner(0), corner(1), corner(2), corner(3)],
        objectness: row[8],
        color: if c == 0 {
            ArmorColor::Red
        } else {
            ArmorColor::Blue
        },
        color_prob: cp,
        size: if s == 0 {
            plate_size::SMALL
        } else {
            plate_size::LARGE
        },
        size_prob: sp,
        label: KEYPOINT_CLASS_LABELS[l],
        label_prob: lp,
    }
}

fn argmax(v: &[f32]) -> (usize, f32) {
    v.iter()
        .copied()
        .enumerate()
        .fold((0, f32::NEG_INFINITY), |best, (i, x)| {
            if x > best.1 {
                (i, x)
            } else {
                best
            }
        })
}

/// Axis-aligned box `[x0, y0, x1, y1]` around four corners, pixels.
pub fn corner_box(corners: &[[f32; 2]; 4]) -> [f32; 4] {
    let mut b = [
        f32::INFINITY,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::NEG_INFINITY,
    ];
    for p in corners {
        b[0] = b[0].min(p[0]);
        b[1] = b[1].min(p[1]);
        b[2] = b[2].max(p[0]);
        b[3] = b[3].max(p[1]);
    }
    b
}

/// Intersection over union of two boxes `[x0, y0, x1, y1]`.
pub fn iou(first: &[f32; 4], second: &[f32; 4]) -> f32 {
    let (a, b) = (first, second);
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = w * h;
    let area = |r: &[f32; 4]| (r[2] - r[0]).max(0.0) * (r[3] - r[1]).max(0.0);
    let union = area(a) + area(b) - inter;
    if union > 0.0 {
        inter / union
    } else {
        0.0
    }
}

/// Greedy non-maximum suppression: sorts by objectness (highest first) and drops every
/// detection whose corner box overlaps a kept one by more than `max_iou`.
pub fn suppress(dets: &mut Vec<KeypointDetection>, max_iou: f32) {
    dets.sort_by(|a, b| b.objectness.total_cmp(&a.objectness));
    let mut kept: Vec<KeypointDetection> = Vec::with_capacity(dets.len());
    for d in dets.iter() {
        let bd = corner_box(&d.corners);
        if kept
            .iter()
            .all(|k| iou(&corner_box(&k.corners), &bd) <= max_iou)
        {
            kept.push(*d);
        }
    }
    *dets = kept;
}

/// The light bar under a network bar estimate from `top` to `bottom` (pixels): of the bars of
/// `bars` whose centre lies within max(0.5 × the estimate's length, [`BAR_GATE_PX`]) of the
/// estimate's and whose length is within a factor 2.5 of it, the one closest in centre and
/// length; its index. (The network's corners are a few pixels off at any distance: its
/// error is about a pixel of its 384-wide input.)
pub fn bar_under(bars: &[LightBar], top: [f32; 2], bottom: [f32; 2]) -> Option<usize> {
    let dist = |a: [f32; 2], b: [f32; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
    let center = [(top[0] + bottom[0]) * 0.5, (top[1] + bottom[1]) * 0.5];
    let len = dist(top, bottom).max(1.0);
    let gate = (0.5 * len).max(BAR_GATE_PX);
    bars.iter()
        .enumerate()
        .filter(|(_, b)| b.length < 2.5 * len && b.length * 2.5 > len)
        .map(|(i, b)| (i, dist(b.center, center), (b.length - len).abs()))
        .filter(|&(_, d, _)| d < gate)
        .min_by(|a, b| (a.1 + 0.5 * a.2).total_cmp(&(b.1 + 0.5 * b.2)))
        .map(|(i, _, _)| i)
}

/// Smallest distance between a network bar estimate's centre and a light bar's that still
/// counts as the same bar, pixels.
pub const BAR_GATE_PX: f32 = 12.0;

/// A detection's corners after [`refine_on_bars`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refined {
    /// Index of the light bar found under the left bar, if any.
    pub left: Option<usize>,
    /// Index of the light bar found under the right bar, if any.
    pub right: Option<usize>,
    /// Corners (left top, left bottom, right bottom, right top), pixels: a found bar's
    /// sub-pixel ends; a side without a bar keeps the network's ends, moved by the correction
    /// the other side got (the network's errors of one plate are alike).
    pub corners: [[f32; 2]; 4],
}

/// Moves a detection's corners onto the light bars under its left and right bar
/// ([`bar_under`]); one bar cannot serve both sides, and the left one must lie left of the
/// right one.
pub fn refine_on_bars(det: &KeypointDetection, bars: &[LightBar]) -> Refined {
    let c = det.corners;
    let mut left = bar_under(bars, c[0], c[1]);
    let mut right = bar_under(bars, c[3], c[2]);
    if let (Some(l), Some(r)) = (left, right) {
        if l == r || bars[l].center[0] >= bars[r].center[0] {
            (left, right) = (None, None);
        }
    }
    let mut corners = c;
    let mut shift = None;
    if let Some(l) = left {
        corners[0] = bars[l].top;
        corners[1] = bars[l].bottom;
        shift = Some(mean_shift(&c[..2], &corners[..2]));
    }
    if let Some(r) = right {
        corners[3] = bars[r].top;
        corners[2] = bars[r].bottom;
        shift = Some(mean_shift(&c[2..], &corners[2..]));
    }
    if let (Some(s), true) = (shift, left.is_none() != right.is_none()) {
        let keep = if left.is_none() { 0..2 } else { 2..4 };
        for k in keep {
            corners[k] = [c[k][0] + s[0], c[k][1] + s[1]];
        }
    }
    Refined {
        left,
        right,
        corners,
    }
}

/// Mean displacement from `a` to `b`, pixels.
fn mean_shift(a: &[[f32; 2]], b: &[[f32; 2]]) -> [f32; 2] {
    let n = a.len() as f32;
    let mut s = [0.0; 2];
    for (p, q) in a.iter().zip(b) {
        s[0] += (q[0] - p[0]) / n;
        s[1] += (q[1] - p[1]) / n;
    }
    s
}

/// How the model lays out its output.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Layout {
    /// `[N, R, ROW_LEN]`.
    Rows,
    /// `[N, ROW_LEN, R]`.
    Columns,
}

/// The cell size of the shipped network, input pixels: a window's input is padded to a
/// multiple of it.
pub const KEYPOINT_STRIDE: u32 = 16;

/// Checks a model's input `float32[N, 3, H, W]` (H and W fixed, or both dynamic: the input
/// may then be any multiple of [`KEYPOINT_STRIDE`], the whole frame at
/// [`KEYPOINT_INPUT_W`] × [`KEYPOINT_INPUT_H`] or a window of it) and first output
/// `float32[N, R, 21]` or `float32[N, 21, R]`; returns (W, H, layout, dynamic) or what is
/// wrong.
fn check_io(session: &Session) -> Result<(u32, u32, Layout, bool), String> {
    let [input] = session.inputs() else {
        return Err(format!(
            "the model has {} inputs, expected 1",
            session.inputs().len()
        ));
    };
    let (w, h, dynamic) = match input.dtype() {
        ValueType::Tensor { ty, shape, .. }
            if *ty == TensorElementType::Float32 && shape.len() == 4 && shape[1] == 3 =>
        {
            match (shape[2], shape[3]) {
                (h, w) if h > 0 && w > 0 => (w as u32, h as u32, false),
                (h, w) if h <= 0 && w <= 0 => (KEYPOINT_INPUT_W, KEYPOINT_INPUT_H, true),
                _ => {
                    return Err(format!(
                        "input `{}` has H and W {:?}: both fixed or both dynamic",
                        input.name(),
                        (shape[2], shape[3])
                    ))
                }
            }
        }
        other => {
            return Err(format!(
                "input `{}` is {other}, expected float32[N, 3, H, W]",
                input.name()
            ))
        }
    };
    let Some(output) = session.outputs().first() else {
        return Err("the model has no output".into());
    };
    let layout = match output.dtype() {
        ValueType::Tensor { ty, shape, .. }
            if *ty == TensorElementType::Float32 && shape.len() == 3 =>
        {
            if shape[2] == ROW_LEN as i64 {
                Layout::Rows
            } else if shape[1] == ROW_LEN as i64 {
                Layout::Columns
            } else {
                return Err(format!(
                    "output `{}` has shape {shape:?}, expected [N, R, {ROW_LEN}] or [N, {ROW_LEN}, R]",
                    output.name()
                ));
            }
        }
        other => {
            return Err(format!(
                "output `{}` is {other}, expected float32[N, R, {ROW_LEN}]",
                output.name()
            ))
        }
    };
    Ok((w, h, layout, dynamic))
}

/// The keypoint network with its session and scratch buffers (reused between frames).
pub struct KeypointModel {
    session: Session,
    path: PathBuf,
    input_w: u32,
    input_h: u32,
    layout: Layout,
    /// The model takes inputs of any size (a window of the frame).
    windows: bool,
    half: Mat,
    resized: Mat,
    padded: Mat,
    rgb: Mat,
    input: Vec<f32>,
}

impl std::fmt::Debug for KeypointModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KeypointModel")
            .field("path", &self.path)
            .field("input", &(self.input_w, self.input_h))
            .field("layout", &self.layout)
            .finish_non_exhaustive()
    }
}

impl KeypointModel {
    /// Loads the model at `model` (resolved as the number model is, see
    /// [`resolve_model_path`]) with the ONNX Runtime library found from `onnxruntime_path`;
    /// one intra-op thread (the stages share the cores).
    pub fn new(model: &str, onnxruntime_path: &str) -> Result<Self, OnnxLoadError> {
        let as_keypoint = |e: OnnxLoadError| match e {
            OnnxLoadError::Model { path, reason } => OnnxLoadError::KeypointModel { path, reason },
            other => other,
        };
        let path = resolve_model_path(model).map_err(as_keypoint)?;
        let bad = |reason: String| OnnxLoadError::KeypointModel {
            path: path.display().to_string(),
            reason,
        };
        let session = load_session(&path, onnxruntime_path, bad)?;
        let (input_w, input_h, layout, windows) = check_io(&session).map_err(bad)?;
        info!(
            "keypoint model {} loaded ({input_w}x{input_h} input{})",
            path.display(),
            if windows { ", windows of any size" } else { "" }
        );
        Ok(KeypointModel {
            session,
            path,
            input_w,
            input_h,
            layout,
            windows,
            half: Mat::default(),
            resized: Mat::default(),
            padded: Mat::default(),
            rgb: Mat::default(),
            input: Vec::new(),
        })
    }

    /// The model file in use.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Network input width and height, pixels.
    pub fn input_size(&self) -> (u32, u32) {
        (self.input_w, self.input_h)
    }

    /// Whether the model reads windows of a frame ([`KeypointModel::detect_window`]): its
    /// input's H and W are dynamic.
    pub fn takes_windows(&self) -> bool {
        self.windows
    }

    /// Runs the network on a BGR8 frame of `width` × `height` pixels and replaces `out` with
    /// the plates of objectness at least `min_objectness`, suppressed at `max_iou`
    /// ([`suppress`]), in frame pixels, best first.
    pub fn detect(
        &mut self,
        frame: &impl core::ToInputArray,
        width: u32,
        height: u32,
        min_objectness: f32,
        max_iou: f32,
        out: &mut Vec<KeypointDetection>,
    ) -> Result<(), DetectError> {
        let lb = Letterbox::new(width, height, self.input_w, self.input_h);
        self.infer(frame, &lb, [0.0; 2], (min_objectness, max_iou), out)
    }

    /// Like [`KeypointModel::detect`], on the window `window` (frame pixels, inside the frame)
    /// of a BGR8 frame of `width` × `height` pixels only, read at the scale of the whole frame
    /// ([`Letterbox::window`]): a plate is as many input pixels across as in a whole-frame
    /// search, as in the network's training crops, and the network's cost falls with the
    /// window's area. Detections are in frame pixels. An error for a model with a fixed input
    /// size ([`KeypointModel::takes_windows`]).
    pub fn detect_window(
        &mut self,
        frame: &impl MatTraitConst,
        (width, height): (u32, u32),
        window: core::Rect,
        min_objectness: f32,
        max_iou: f32,
        out: &mut Vec<KeypointDetection>,
    ) -> Result<(), DetectError> {
        if !self.windows {
            return Err(DetectError::Inference(format!(
                "keypoint model {} has a fixed input size and cannot read a window",
                self.path.display()
            )));
        }
        let full = Letterbox::new(width, height, self.input_w, self.input_h);
        let lb = full.window(
            window.width.max(1) as u32,
            window.height.max(1) as u32,
            KEYPOINT_STRIDE,
        );
        let roi = Mat::roi(frame, window)?;
        let origin = [window.x as f32, window.y as f32];
        self.infer(&roi, &lb, origin, (min_objectness, max_iou), out)
    }

    /// Letterboxes `image` by `lb`, runs the network and decodes its rows into `out` (plus
    /// `origin`: where the image's top-left pixel lies in the frame).
    fn infer(
        &mut self,
        image: &impl core::ToInputArray,
        lb: &Letterbox,
        origin: [f32; 2],
        (min_objectness, max_iou): (f32, f32),
        out: &mut Vec<KeypointDetection>,
    ) -> Result<(), DetectError> {
        out.clear();
        lb.apply(
            image,
            (&mut self.half, &mut self.resized),
            &mut self.padded,
            &mut self.rgb,
        )?;
        let bytes = self.rgb.data_bytes()?;
        let plane = (lb.in_w * lb.in_h) as usize;
        self.input.resize(3 * plane, 0.0);
        // HWC RGB bytes → CHW floats in 0..1, one pass writing the three planes side by side
        // (no index arithmetic or bounds checks in the loop).
        let (r, gb) = self.input.split_at_mut(plane);
        let (g, b) = gb.split_at_mut(plane);
        for (((px, r), g), b) in bytes.chunks_exact(3).zip(r).zip(g).zip(b) {
            *r = f32::from(px[0]) * (1.0 / 255.0);
            *g = f32::from(px[1]) * (1.0 / 255.0);
            *b = f32::from(px[2]) * (1.0 / 255.0);
        }
        let shape = [1, 3, lb.in_h as usize, lb.in_w as usize];
        let infer = |e: ort::Error| DetectError::Inference(e.to_string());
        let tensor = TensorRef::from_array_view((shape, &self.input[..])).map_err(infer)?;
        let outputs = self.session.run(ort::inputs![tensor]).map_err(infer)?;
        let (shape, data) = outputs[0].try_extract_tensor::<f32>().map_err(infer)?;
        let rows = match (self.layout, &shape[..]) {
            (Layout::Rows, [1, r, k]) if *k == ROW_LEN as i64 => *r as usize,
            (Layout::Columns, [1, k, r]) if *k == ROW_LEN as i64 => *r as usize,
            _ => {
                return Err(DetectError::Inference(format!(
                    "keypoint model output shape {shape:?} does not match its declared layout"
                )))
            }
        };
        let mut row = [0f32; ROW_LEN];
        for r in 0..rows {
            match self.layout {
                Layout::Rows => row.copy_from_slice(&data[r * ROW_LEN..(r + 1) * ROW_LEN]),
                Layout::Columns => {
                    for (k, v) in row.iter_mut().enumerate() {
                        *v = data[k * rows + r];
                    }
                }
            }
            if row[8] >= min_objectness && row.iter().all(|v| v.is_finite()) {
                let mut d = decode_row(&row, lb);
                for c in &mut d.corners {
                    c[0] += origin[0];
                    c[1] += origin[1];
                }
                out.push(d);
            }
        }
        suppress(out, max_iou);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ort_runtime::KEYPOINT_REBUILD_COMMAND;

    fn row(
        corners: [[f32; 2]; 4],
        obj: f32,
        blue: bool,
        large: bool,
        class: usize,
    ) -> [f32; ROW_LEN] {
        let mut r = [0f32; ROW_LEN];
        for (k, c) in corners.iter().enumerate() {
            r[2 * k] = c[0];
            r[2 * k + 1] = c[1];
        }
        r[8] = obj;
        r[9 + usize::from(blue)] = 0.9;
        r[10 - usize::from(blue)] = 0.1;
        r[11 + usize::from(large)] = 0.8;
        r[12 - usize::from(large)] = 0.2;
        r[13 + class] = 0.7;
        r
    }

    fn plate(x: f32, y: f32, w: f32, h: f32) -> [[f32; 2]; 4] {
        [[x, y], [x, y + h], [x + w, y + h], [x + w, y]]
    }

    #[test]
    fn rows_decode_to_frame_pixels_with_their_most_probable_colour_size_and_number() {
        let lb = Letterbox::new(1440, 1080, 384, 288);
        let d = decode_row(&row(plate(96.0, 72.0, 20.0, 8.0), 0.9, true, true, 5), &lb);
        assert_eq!(d.color, ArmorColor::Blue);
        assert_eq!(d.size, plate_size::LARGE);
        assert_eq!(d.label, label::OUTPOST);
        assert!((d.label_prob - 0.7).abs() < 1e-6 && (d.objectness - 0.9).abs() < 1e-6);
        // Input (96, 72) is frame ((96.5 / 0.2667) − 0.5, …) = (361.375, 271.375).
        assert!((d.corners[0][0] - 361.375).abs() < 1e-3, "{:?}", d.corners);
        assert!((d.corners[0][1] - 271.375).abs() < 1e-3, "{:?}", d.corners);
        assert!((d.corners[2][0] - d.corners[0][0] - 75.0).abs() < 1e-3);
    }

    #[test]
    fn suppression_keeps_the_best_of_overlapping_plates_and_every_separate_plate() {
        let lb = Letterbox::new(384, 288, 384, 288);
        let mut dets: Vec<KeypointDetection> = [
            row(plate(100.0, 100.0, 40.0, 15.0), 0.6, false, false, 0),
            row(plate(102.0, 101.0, 40.0, 15.0), 0.9, false, false, 0),
            row(plate(101.0, 99.0, 39.0, 16.0), 0.7, false, false, 0),
            row(plate(200.0, 100.0, 40.0, 15.0), 0.5, false, false, 0),
        ]
        .iter()
        .map(|r| decode_row(r, &lb))
        .collect();
        suppress(&mut dets, 0.45);
        assert_eq!(dets.len(), 2);
        assert!((dets[0].objectness - 0.9).abs() < 1e-6);
        assert!((dets[1].corners[0][0] - 200.0).abs() < 1e-3);
    }

    #[test]
    fn box_overlap_is_one_for_equal_boxes_and_zero_for_disjoint_ones() {
        let a = [0.0, 0.0, 10.0, 10.0];
        assert!((iou(&a, &a) - 1.0).abs() < 1e-6);
        assert_eq!(iou(&a, &[20.0, 0.0, 30.0, 10.0]), 0.0);
        assert!((iou(&a, &[5.0, 0.0, 15.0, 10.0]) - 1.0 / 3.0).abs() < 1e-6);
    }

    #[test]
    fn network_corners_move_onto_the_light_bars_under_them() {
        let bar = |x: f32, y0: f32, y1: f32| {
            LightBar::from_end_points([x, y0], [x, y1], 3.0, ArmorColor::Red)
        };
        // Bars of a plate at x 100 and 160 (y 50..70), a distractor bar at x 130.
        let bars = [
            bar(160.2, 50.3, 70.1),
            bar(130.0, 40.0, 80.0),
            bar(100.4, 49.8, 69.9),
        ];
        let lb = Letterbox::new(384, 288, 384, 288);
        let det = |c: [[f32; 2]; 4]| decode_row(&row(c, 0.9, false, false, 0), &lb);
        // The network's estimate is ~2 px off: both sides land on their bars.
        let r = refine_on_bars(
            &det([[102.0, 48.0], [99.0, 72.0], [158.0, 71.0], [161.0, 52.0]]),
            &bars,
        );
        assert_eq!((r.left, r.right), (Some(2), Some(0)));
        let want = [bars[2].top, bars[2].bottom, bars[0].bottom, bars[0].top];
        assert_eq!(r.corners, want);
        // Far from every bar (a plate whose bars the finder did not confirm): nothing found.
        let r = refine_on_bars(
            &det([[40.0, 48.0], [40.0, 72.0], [70.0, 71.0], [70.0, 52.0]]),
            &bars,
        );
        assert_eq!((r.left, r.right), (None, None));
        // Only the left bar is under the estimate (the right one is 20 px off): the right side
        // moves by the left side's correction.
        let r = refine_on_bars(
            &det([[102.0, 48.0], [99.0, 72.0], [178.0, 71.0], [181.0, 52.0]]),
            &bars,
        );
        assert_eq!((r.left, r.right), (Some(2), None));
        let shift = [
            ((bars[2].top[0] - 102.0) + (bars[2].bottom[0] - 99.0)) / 2.0,
            ((bars[2].top[1] - 48.0) + (bars[2].bottom[1] - 72.0)) / 2.0,
        ];
        assert_eq!(r.corners[..2], want[..2]);
        assert!((r.corners[3][0] - (181.0 + shift[0])).abs() < 1e-4, "{r:?}");
        assert!((r.corners[2][1] - (71.0 + shift[1])).abs() < 1e-4, "{r:?}");
        // One bar under both estimates (a degenerate detection): not refined.
        let r = refine_on_bars(
            &det([[100.0, 50.0], [100.0, 70.0], [101.0, 70.0], [101.0, 50.0]]),
            &bars,
        );
        assert_eq!((r.left, r.right), (None, None));
    }

    #[test]
    fn a_missing_model_names_the_path_and_the_rebuild_command() {
        let e = KeypointModel::new("/nonexistent/keypoint.onnx", "").unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("/nonexistent/keypoint.onnx"), "{msg}");
        assert!(msg.contains(KEYPOINT_REBUILD_COMMAND), "{msg}");
    }
}
