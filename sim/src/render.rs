//! Paints the arena as the camera sees it, straight into a BGR8 frame buffer (in hawkeye: the
//! loaned shared-memory sample). Only what changed is redrawn: each buffer's previously painted
//! rectangles are cleared back to the background instead of clearing the whole frame.
//!
//! Each plate pixel is shaded by intersecting its camera ray with the plate plane (2×2
//! supersampling for sub-pixel edges): light-bar core and glow, the plate body and the 5×7
//! number sticker of [`hawkeye_shared::glyphs`].

use crate::camera::Pinhole;
use crate::robot::PlatePose;
use hawkeye_shared::frames::{LIGHT_BAR_LENGTH_M, PLATE_HEIGHT_M};
use hawkeye_shared::glyphs;
use hawkeye_shared::messages::ArmorColor;
use nalgebra::{Isometry3, Matrix3, Vector3};

/// Half width of a light-bar core, metres.
const CORE_HALF_W: f64 = 0.006;
/// Half width of a light-bar glow, metres.
const GLOW_HALF_W: f64 = 0.015;
/// Extra half length of the glow beyond the bar, metres.
const GLOW_EXTRA_L: f64 = 0.005;
/// Plate body overhang beyond the light-bar centre lines, metres.
const BODY_OVERHANG: f64 = 0.01;
/// Size of one sticker glyph cell, metres.
const GLYPH_CELL: f64 = 0.01;
/// Plate body colour (BGR).
const BODY: [u8; 3] = [40, 40, 40];
/// Sticker ink colour (BGR).
const INK: [u8; 3] = [200, 200, 200];

/// Light-bar colours (BGR) of a team: (core, glow).
pub fn bar_colors(color: ArmorColor) -> ([u8; 3], [u8; 3]) {
    match color {
        ArmorColor::Red => ([150, 150, 255], [20, 20, 110]),
        ArmorColor::Blue => ([255, 190, 150], [110, 40, 20]),
    }
}

/// Pixel rectangle, `x1`/`y1` exclusive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rect {
    /// Left column.
    pub x0: usize,
    /// Top row.
    pub y0: usize,
    /// Right column, exclusive.
    pub x1: usize,
    /// Bottom row, exclusive.
    pub y1: usize,
}

/// The renderer and its per-buffer record of what it painted.
#[derive(Debug)]
pub struct Renderer {
    cam: Pinhole,
    background: u8,
    painted: Vec<(usize, Vec<Rect>)>,
}

/// How many distinct buffers are remembered (iceoryx2 rotates a handful of chunks).
const MAX_TRACKED_BUFFERS: usize = 16;

impl Renderer {
    /// A renderer for a camera, with a uniform background grey level.
    pub fn new(cam: Pinhole, background: u8) -> Self {
        Renderer {
            cam,
            background,
            painted: Vec::new(),
        }
    }

    /// Bytes per frame row without padding.
    pub fn row_bytes(&self) -> usize {
        self.cam.width as usize * 3
    }

    /// Bytes a frame buffer needs with rows of `stride` bytes.
    pub fn frame_bytes(&self, stride: usize) -> usize {
        stride * self.cam.height as usize
    }

    /// Whether `buf_addr` is a buffer this renderer painted completely before (so its content is
    /// a valid earlier frame and only the changed parts need repainting).
    pub fn knows(&self, buf_addr: usize) -> bool {
        self.painted.iter().any(|(a, _)| *a == buf_addr)
    }

    /// Renders `plates` seen from a camera whose pose is `world_to_camera` (base → camera) into
    /// `buf` (BGR8 rows of `stride` bytes). The buffer must hold at least
    /// [`Renderer::frame_bytes`] bytes.
    ///
    /// # Panics
    /// When `buf` is smaller than one frame or `stride` is shorter than a row: a caller bug.
    pub fn render(
        &mut self,
        buf: &mut [u8],
        stride: usize,
        world_to_camera: &Isometry3<f64>,
        plates: &[PlatePose],
    ) {
        assert!(stride >= self.row_bytes() && buf.len() >= self.frame_bytes(stride));
        let addr = buf.as_ptr() as usize;
        let bg = self.background;
        match self.painted.iter().position(|(a, _)| *a == addr) {
            Some(i) => {
                for r in &self.painted[i].1 {
                    for y in r.y0..r.y1 {
                        buf[y * stride + r.x0 * 3..y * stride + r.x1 * 3].fill(bg);
                    }
                }
                self.painted[i].1.clear();
            }
            None => {
                buf[..self.frame_bytes(stride)].fill(bg);
                if self.painted.len() >= MAX_TRACKED_BUFFERS {
                    self.painted.remove(0);
                }
                self.painted.push((addr, Vec::new()));
            }
        }
        let idx = self
            .painted
            .iter()
            .position(|(a, _)| *a == addr)
            .expect("tracked above");

        // Painter's order: farthest plate first.
        let mut visible: Vec<(f64, PlateInCamera)> = plates
            .iter()
            .filter_map(|p| PlateInCamera::new(p, world_to_camera))
            .map(|p| (p.center.norm(), p))
            .collect();
        visible.sort_by(|a, b| b.0.total_cmp(&a.0));
        let mut rects = Vec::with_capacity(visible.len());
        for (_, p) in &visible {
            if let Some(r) = self.paint_plate(buf, stride, p) {
                rects.push(r);
            }
        }
        self.painted[idx].1 = rects;
    }

    fn paint_plate(&self, buf: &mut [u8], stride: usize, p: &PlateInCamera) -> Option<Rect> {
        let ext_x = p.half_width + GLOW_HALF_W.max(BODY_OVERHANG);
        let ext_y = (PLATE_HEIGHT_M / 2.0).max(LIGHT_BAR_LENGTH_M / 2.0 + GLOW_EXTRA_L);
        let mut u0 = f64::INFINITY;
        let mut v0 = f64::INFINITY;
        let mut u1 = f64::NEG_INFINITY;
        let mut v1 = f64::NEG_INFINITY;
        for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            let c = p.center + p.axes * Vector3::new(sx * ext_x, sy * ext_y, 0.0);
            let [u, v] = self.cam.project(&c.into())?;
            u0 = u0.min(u);
            v0 = v0.min(v);
            u1 = u1.max(u);
            v1 = v1.max(v);
        }
        let w = self.cam.width as f64;
        let h = self.cam.height as f64;
        let r = Rect {
            x0: u0.floor().clamp(0.0, w) as usize,
            y0: v0.floor().clamp(0.0, h) as usize,
            x1: (u1.ceil() + 1.0).clamp(0.0, w) as usize,
            y1: (v1.ceil() + 1.0).clamp(0.0, h) as usize,
        };
        if r.x0 >= r.x1 || r.y0 >= r.y1 {
            return None;
        }
        // Plate-plane coordinates are a projective function of the pixel: with d(u, v) the ray,
        // local_x = (n·c)(x_p·d)/(n·d) − x_p·c (same for y), and every dot product with d is
        // linear in (u, v). Three linear forms per sample instead of a ray-plane solve.
        let lin = |axis: Vector3<f64>| {
            [
                axis.x / self.cam.fx,
                axis.y / self.cam.fy,
                axis.z - axis.x * self.cam.cx / self.cam.fx - axis.y * self.cam.cy / self.cam.fy,
            ]
        };
        let xa: Vector3<f64> = p.axes.column(0).into_owned();
        let ya: Vector3<f64> = p.axes.column(1).into_owned();
        let na: Vector3<f64> = p.axes.column(2).into_owned();
        let (lx, ly, ln) = (lin(xa), lin(ya), lin(na));
        let nc = na.dot(&p.center);
        let (xc, yc) = (xa.dot(&p.center), ya.dot(&p.center));
        let eval = |f: &[f64; 3], u: f64, v: f64| f[0] * u + f[1] * v + f[2];
        // Pixel centres sit on whole coordinates (the OpenCV / PnP convention).
        const OFFS: [(f64, f64); 4] = [(-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)];
        for y in r.y0..r.y1 {
            let row = &mut buf[y * stride..y * stride + self.row_bytes()];
            for x in r.x0..r.x1 {
                let mut acc = [0u32; 3];
                let mut hits = 0u32;
                for (ox, oy) in OFFS {
                    let (u, v) = (x as f64 + ox, y as f64 + oy);
                    let denom = eval(&ln, u, v);
                    if denom.abs() < 1e-12 {
                        continue;
                    }
                    let t = nc / denom;
                    let local_x = t * eval(&lx, u, v) - xc;
                    let local_y = t * eval(&ly, u, v) - yc;
                    if let Some(c) = p.shade(local_x, local_y) {
                        for k in 0..3 {
                            acc[k] += c[k] as u32;
                        }
                        hits += 1;
                    }
                }
                if hits == 0 {
                    continue;
                }
                let px = &mut row[x * 3..x * 3 + 3];
                for k in 0..3 {
                    px[k] = ((acc[k] + (4 - hits) * px[k] as u32 + 2) / 4) as u8;
                }
            }
        }
        Some(r)
    }
}

/// A plate transformed into the camera frame.
#[derive(Debug, Clone, Copy)]
struct PlateInCamera {
    center: Vector3<f64>,
    axes: Matrix3<f64>,
    half_width: f64,
    label: u8,
    core: [u8; 3],
    glow: [u8; 3],
}

impl PlateInCamera {
    /// `None` when the plate faces away from the camera or lies behind it.
    fn new(p: &PlatePose, world_to_camera: &Isometry3<f64>) -> Option<Self> {
        let center = (world_to_camera * p.center).coords;
        let axes = world_to_camera.rotation.to_rotation_matrix() * p.rotation;
        let axes = *axes.matrix();
        let outward = -axes.column(2).into_owned();
        if center.z < 0.1 || outward.dot(&(-center)) <= 0.0 {
            return None;
        }
        let (core, glow) = bar_colors(p.color);
        Some(PlateInCamera {
            center,
            axes,
            half_width: p.width / 2.0,
            label: p.label,
            core,
            glow,
        })
    }

    /// Colour at plate coordinates (x right, y down, metres); `None` outside the plate.
    fn shade(&self, x: f64, y: f64) -> Option<[u8; 3]> {
        let dx = (x.abs() - self.half_width).abs();
        let half_bar = LIGHT_BAR_LENGTH_M / 2.0;
        if dx <= CORE_HALF_W && y.abs() <= half_bar {
            return Some(self.core);
        }
        if dx <= GLOW_HALF_W && y.abs() <= half_bar + GLOW_EXTRA_L {
            return Some(self.glow);
        }
        if x.abs() <= self.half_width + BODY_OVERHANG && y.abs() <= PLATE_HEIGHT_M / 2.0 {
            if let Some(g) = glyphs::glyph(self.label) {
                let gx = (x + GLYPH_CELL * glyphs::GLYPH_W as f64 / 2.0) / GLYPH_CELL;
                let gy = (y + GLYPH_CELL * glyphs::GLYPH_H as f64 / 2.0) / GLYPH_CELL;
                if gx >= 0.0 && gy >= 0.0 && glyphs::inked(&g, gx as usize, gy as usize) {
                    return Some(INK);
                }
            }
            return Some(BODY);
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::Robot;
    use hawkeye_shared::config::ExtrinsicsConfig;
    use hawkeye_shared::config::{CameraConfig, SimConfig};
    use hawkeye_shared::frames::camera_to_gimbal;

    fn setup() -> (Renderer, Isometry3<f64>, Vec<PlatePose>) {
        let cam = Pinhole::from_config(&CameraConfig::default());
        let r = Renderer::new(cam, 24);
        let ext = ExtrinsicsConfig {
            rotation_rpy_deg: [0.0; 3],
            translation_m: [0.0; 3],
        };
        let world_to_camera = camera_to_gimbal(&ext).inverse();
        let plates = Robot::new(&SimConfig::default()).plates(0.0);
        (r, world_to_camera, plates)
    }

    #[test]
    fn front_plate_light_bars_are_painted_where_they_project() {
        let (mut r, w2c, plates) = setup();
        let stride = 1440 * 3;
        let mut buf = vec![0u8; stride * 1080];
        r.render(&mut buf, stride, &w2c, &plates);
        // Plate 0 is 2.75 m ahead, 0.1 m low: bar centres project at cx ± f·0.0675/2.75.
        let p = plates[0];
        let bar = w2c * p.point(p.width / 2.0, 0.0);
        let u = 1800.0 * bar.x / bar.z + 720.0;
        let v = 1800.0 * bar.y / bar.z + 540.0;
        let px = &buf[v as usize * stride + u as usize * 3..][..3];
        assert_eq!(px, &[150, 150, 255], "bar core at ({u}, {v})");
        // Far from the plate: background.
        assert_eq!(&buf[10 * stride + 30..10 * stride + 33], &[24, 24, 24]);
        // The side plates are seen from behind their edge and the back plate from behind:
        // only plate 0 is drawn.
        assert_eq!(r.painted[0].1.len(), 1);
    }

    #[test]
    fn repainting_a_known_buffer_clears_the_old_plate() {
        let (mut r, w2c, plates) = setup();
        let stride = 1440 * 3;
        let mut buf = vec![0u8; stride * 1080];
        r.render(&mut buf, stride, &w2c, &plates);
        assert!(r.knows(buf.as_ptr() as usize));
        r.render(&mut buf, stride, &w2c, &[]);
        assert!(buf.iter().all(|&b| b == 24));
    }

    #[test]
    fn sticker_carries_ink() {
        let (mut r, w2c, plates) = setup();
        let stride = 1440 * 3;
        let mut buf = vec![0u8; stride * 1080];
        r.render(&mut buf, stride, &w2c, &plates);
        let inked = buf.chunks(3).filter(|p| p == &[200, 200, 200]).count();
        assert!(inked > 50, "{inked} ink pixels");
    }
}
