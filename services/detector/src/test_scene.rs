//! Test frames rendered like the simulated arena: plates drawn with `fill_convex_poly` from
//! plate-frame quads projected with the pinhole model (no dependency on the sim crate).
//!
//! Like the arena's supersampling ray caster, each plate is drawn without anti-aliasing into a
//! copy of its neighbourhood at [`SUPER`] times the resolution, which is then averaged back
//! down (`INTER_AREA`), so edge pixels get their coverage. (`LINE_AA` fills, and plain fills at
//! full resolution, grow a polygon by about half a pixel per edge.) Coordinates follow OpenCV:
//! pixel centres at integers.

use hawkeye_shared::config::CameraConfig;
use hawkeye_shared::frames::{plate_width_m, LIGHT_BAR_LENGTH_M, PLATE_HEIGHT_M, PLATE_PITCH_RAD};
use hawkeye_shared::glyphs::{self, GLYPH_H, GLYPH_W};
use hawkeye_shared::messages::ArmorColor;
use nalgebra::{Point3, Rotation3, Vector3};
use opencv::core::{Mat, Point, Rect, Scalar, Size, Vector, CV_8UC3};
use opencv::imgproc;
use opencv::prelude::*;

const SHIFT: i32 = 4;
/// Supersampling factor.
const SUPER: i32 = 8;
const BACKGROUND: f64 = 24.0;
const BODY: f64 = 40.0;
const INK: f64 = 200.0;

/// How the light bars of a test plate are drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bars {
    /// In the plate's colour, as in the arena.
    Lit,
    /// White core and grey glow (bright in every channel).
    White,
    /// The left bar lit, the right one's core clipped white in a grey glow (a bar whose colour
    /// no pixel of it or of its rim tells).
    RightClipped,
    /// In the plate's colour at 0.6 of the brightness, as a polished floor mirrors them.
    Dim,
    /// Not at all.
    Off,
}

/// A plate of the test arena.
#[derive(Debug, Clone, Copy)]
pub struct Plate {
    pub size: u8,
    pub label: u8,
    pub color: ArmorColor,
    /// Plate centre in the camera frame, metres.
    pub position: Vector3<f64>,
    /// Yaw about camera +y (down), degrees.
    pub yaw_deg: f64,
    pub bars: Bars,
    /// Colour of the sticker's numeral, BGR: white-grey, or tinted by a hall's light.
    pub ink: [f64; 3],
}

impl Plate {
    pub fn new(size: u8, label: u8, color: ArmorColor, position: [f64; 3], yaw_deg: f64) -> Self {
        Plate {
            size,
            label,
            color,
            position: Vector3::from(position),
            yaw_deg,
            bars: Bars::Lit,
            ink: [INK; 3],
        }
    }

    /// Plate-to-camera rotation: yawed, then pitched 15° backwards (top further away).
    pub fn rotation(&self) -> Rotation3<f64> {
        Rotation3::from_axis_angle(&Vector3::y_axis(), self.yaw_deg.to_radians())
            * Rotation3::from_axis_angle(&Vector3::x_axis(), -PLATE_PITCH_RAD)
    }

    fn in_camera(&self, x: f64, y: f64) -> Point3<f64> {
        self.rotation() * Point3::new(x, y, 0.0) + self.position
    }

    /// Projections of the light-bar end points: left top, left bottom, right bottom, right top.
    pub fn corners(&self, cam: &CameraConfig) -> [[f32; 2]; 4] {
        let hw = plate_width_m(self.size) / 2.0;
        let hl = LIGHT_BAR_LENGTH_M / 2.0;
        [(-hw, -hl), (-hw, hl), (hw, hl), (hw, -hl)].map(|(x, y)| {
            let p = project(cam, &self.in_camera(x, y));
            [p[0] as f32, p[1] as f32]
        })
    }

    /// Fills the plate-frame rectangle `x` × `y` (metres) into the supersampled image `img`
    /// whose top-left full-resolution pixel is `origin`.
    fn quad(
        &self,
        img: &mut Mat,
        origin: [i32; 2],
        cam: &CameraConfig,
        x: [f64; 2],
        y: [f64; 2],
        bgr: [f64; 3],
    ) {
        let pts: Vector<Point> = [(x[0], y[0]), (x[0], y[1]), (x[1], y[1]), (x[1], y[0])]
            .iter()
            .map(|&(px, py)| {
                let p = project(cam, &self.in_camera(px, py));
                // Full pixel k spans sub-pixels S·k … S·k + S − 1, whose centres lie at
                // k − 0.5 + (j + 0.5) / S: full-resolution u is S·u + (S − 1)/2.
                let s = f64::from(1 << SHIFT);
                let n = f64::from(SUPER);
                let sup = |u: f64, o: i32| {
                    ((n * (u - f64::from(o)) + (n - 1.0) / 2.0) * s).round() as i32
                };
                Point::new(sup(p[0], origin[0]), sup(p[1], origin[1]))
            })
            .collect();
        imgproc::fill_convex_poly(
            img,
            &pts,
            Scalar::new(bgr[0], bgr[1], bgr[2], 0.0),
            imgproc::LINE_8,
            SHIFT,
        )
        .unwrap();
    }

    /// Full-resolution pixel rectangle the plate covers (with a margin), clipped to the image.
    fn bounds(&self, cam: &CameraConfig) -> Option<Rect> {
        let ex = plate_width_m(self.size) / 2.0 + 0.015;
        let ey = PLATE_HEIGHT_M / 2.0;
        let pts = [(-ex, -ey), (-ex, ey), (ex, ey), (ex, -ey)]
            .map(|(x, y)| project(cam, &self.in_camera(x, y)));
        let x0 = (pts
            .iter()
            .map(|p| p[0])
            .fold(f64::INFINITY, f64::min)
            .floor() as i32
            - 2)
        .max(0);
        let y0 = (pts
            .iter()
            .map(|p| p[1])
            .fold(f64::INFINITY, f64::min)
            .floor() as i32
            - 2)
        .max(0);
        let x1 = (pts
            .iter()
            .map(|p| p[0])
            .fold(f64::NEG_INFINITY, f64::max)
            .ceil() as i32
            + 3)
        .min(cam.width as i32);
        let y1 = (pts
            .iter()
            .map(|p| p[1])
            .fold(f64::NEG_INFINITY, f64::max)
            .ceil() as i32
            + 3)
        .min(cam.height as i32);
        (x1 > x0 && y1 > y0).then(|| Rect::new(x0, y0, x1 - x0, y1 - y0))
    }

    /// Draws the plate as the arena renders it into the full-resolution frame `frame`.
    pub fn draw(&self, frame: &mut Mat, cam: &CameraConfig) {
        let Some(r) = self.bounds(cam) else {
            return;
        };
        let mut sup = Mat::default();
        imgproc::resize(
            &Mat::roi(frame, r).unwrap(),
            &mut sup,
            Size::new(r.width * SUPER, r.height * SUPER),
            0.0,
            0.0,
            imgproc::INTER_NEAREST,
        )
        .unwrap();
        self.draw_supersampled(&mut sup, [r.x, r.y], cam);
        let mut small = Mat::default();
        imgproc::resize(&sup, &mut small, r.size(), 0.0, 0.0, imgproc::INTER_AREA).unwrap();
        small.copy_to(&mut Mat::roi_mut(frame, r).unwrap()).unwrap();
    }

    fn draw_supersampled(&self, img: &mut Mat, o: [i32; 2], cam: &CameraConfig) {
        let hw = plate_width_m(self.size) / 2.0;
        let hh = PLATE_HEIGHT_M / 2.0;
        self.quad(img, o, cam, [-(hw + 0.01), hw + 0.01], [-hh, hh], [BODY; 3]);
        if let Some(g) = glyphs::glyph(self.label) {
            for r in 0..GLYPH_H {
                for c in 0..GLYPH_W {
                    if glyphs::inked(&g, c, r) {
                        let x0 = -0.025 + 0.01 * c as f64;
                        let y0 = -0.035 + 0.01 * r as f64;
                        self.quad(img, o, cam, [x0, x0 + 0.01], [y0, y0 + 0.01], self.ink);
                    }
                }
            }
        }
        let lit = match self.color {
            ArmorColor::Red => ([20.0, 20.0, 110.0], [150.0, 150.0, 255.0]),
            ArmorColor::Blue => ([110.0, 40.0, 20.0], [255.0, 190.0, 150.0]),
        };
        let (left, right) = match self.bars {
            Bars::Off => return,
            Bars::White => (([90.0; 3], [230.0; 3]), ([90.0; 3], [230.0; 3])),
            Bars::Lit => (lit, lit),
            Bars::Dim => {
                let dim = |c: [f64; 3]| c.map(|v| 0.6 * v);
                let d = (dim(lit.0), dim(lit.1));
                (d, d)
            }
            Bars::RightClipped => (lit, ([90.0; 3], [255.0; 3])),
        };
        for (sx, (glow, _)) in [(-hw, left), (hw, right)] {
            self.quad(img, o, cam, [sx - 0.015, sx + 0.015], [-0.033, 0.033], glow);
        }
        for (sx, (_, core)) in [(-hw, left), (hw, right)] {
            let hl = LIGHT_BAR_LENGTH_M / 2.0;
            self.quad(img, o, cam, [sx - 0.006, sx + 0.006], [-hl, hl], core);
        }
    }
}

/// Pinhole projection without distortion, pixels.
pub fn project(cam: &CameraConfig, point: &Point3<f64>) -> [f64; 2] {
    let p = point;
    [cam.fx * p.x / p.z + cam.cx, cam.fy * p.y / p.z + cam.cy]
}

/// An arena frame (camera resolution, BGR8, continuous) with `plates` drawn in order.
pub fn render(cam: &CameraConfig, plates: &[Plate]) -> Mat {
    let mut img = Mat::new_rows_cols_with_default(
        cam.height as i32,
        cam.width as i32,
        CV_8UC3,
        Scalar::all(BACKGROUND),
    )
    .unwrap();
    for p in plates {
        p.draw(&mut img, cam);
    }
    img
}
