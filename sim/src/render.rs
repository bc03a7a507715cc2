//! Paints the arena as the camera sees it, straight into a frame buffer (in hawkeye: the loaned
//! shared-memory sample), BGR8 or Bayer RG8. Only what changed is redrawn: each buffer's
//! previously painted rectangles are restored to the background instead of clearing the frame.
//!
//! Anything flat with a pose is a [`PlanarSprite`] (armor plates: [`ArmorSprite`]; distractor
//! lights: [`crate::distractors::Distractor`]). Each pixel is shaded by intersecting its camera
//! ray with the sprite's plane, 2×2 supersampled for sub-pixel edges (more where a sprite asks: a
//! calibration board, [`PlanarSprite::samples_per_side`]): plane coordinates are a
//! projective function of the ray's normalised coordinates (x_n, y_n), three linear forms per
//! sample. Without lens distortion (x_n, y_n) is affine in the pixel; with it, a table holds
//! the undistorted (x_n, y_n) of every pixel centre (see [`UndistortTable`]) and the sub-sample
//! offsets follow the table's local Jacobian, so the image is what the distorting lens of
//! `camera.distortion` produces (`cv::projectPoints`' model).
//!
//! Camera realism on top ([`RenderOptions`]): brightness scales with the exposure time relative
//! to [`REFERENCE_EXPOSURE_US`] (saturating at 255) and light-bar halos grow with it ([`Halo`]);
//! Gaussian read and shot noise inside the repainted rectangles (temporal noise where the
//! detector looks) over an optional fixed-pattern background; motion blur by averaging
//! sub-exposures ([`Renderer::render_exposure`]); Bayer RG8 output that shades only the colour
//! of each pixel's site.

use crate::bloom::{self, Bloom};
use crate::camera::{Distortion, Pinhole, UndistortTable};
use crate::robot::PlatePose;
use hawkeye_shared::config::{CameraPixelFormat, Config};
use hawkeye_shared::frames::{LIGHT_BAR_LENGTH_M, PLATE_HEIGHT_M};
use hawkeye_shared::messages::ArmorColor;
use hawkeye_shared::rng::SplitMix64;
use hawkeye_shared::sticker::Sticker;
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Vector3};

/// Exposure time at which colours are painted as the sprites shade them, microseconds.
pub const REFERENCE_EXPOSURE_US: f64 = 2500.0;

/// Half width of a light-bar core, metres.
const CORE_HALF_W: f64 = 0.006;
/// Half width of a light-bar glow at the reference exposure, metres.
const GLOW_HALF_W: f64 = 0.015;
/// Extra half length of the glow beyond the bar at the reference exposure, metres.
const GLOW_EXTRA_L: f64 = 0.005;
/// Largest halo half width however long the exposure, metres.
const MAX_GLOW_HALF_W: f64 = 0.05;
/// Plate body overhang beyond the light-bar centre lines, metres.
const BODY_OVERHANG: f64 = 0.01;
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

/// Something flat with a pose that the renderer can paint: an armor plate, a distractor lamp,
/// a power rune.
///
/// Plane coordinates: x right and y down as seen from the front, metres, origin at
/// [`PlanarSprite::center`]. The front is the side the outward normal (minus the third axis)
/// points to; only the front is drawn unless [`PlanarSprite::two_sided`].
pub trait PlanarSprite {
    /// Centre of the sprite, base frame, metres.
    fn center(&self) -> Point3<f64>;
    /// Sprite axes in the base frame: columns plane x (right), plane y (down) and z into the
    /// sprite (minus the outward normal).
    fn axes(&self) -> Rotation3<f64>;
    /// Half extent along plane x and plane y, metres: [`PlanarSprite::shade`] is `None`
    /// outside `|x| <= e[0]`, `|y| <= e[1]` (it bounds the repainted rectangle).
    fn half_extent(&self) -> [f64; 2];
    /// Colour (BGR, as seen at [`REFERENCE_EXPOSURE_US`]) at plane coordinates (x right,
    /// y down, metres); `None` where the sprite is transparent.
    fn shade(&self, x: f64, y: f64) -> Option<[u8; 3]>;
    /// Whether the back is drawn too. Default: false.
    fn two_sided(&self) -> bool {
        false
    }

    /// Whether [`PlanarSprite::shade`] is `None` everywhere within `r` metres of plane point
    /// `(x, y)`; `false` when unsure. Large sprites with holes (the rune) answer it so the
    /// painter skips empty tiles of their rectangle. Default: false.
    fn empty_within(&self, _x: f64, _y: f64, _r: f64) -> bool {
        false
    }

    /// Whether the painter may sample only pixel centres where a pixel and its four neighbours
    /// agree (and supersample 2×2 only at edges). For large sprites with wide uniform areas (the
    /// rune); plates keep full supersampling. Default: false.
    fn adaptive_sampling(&self) -> bool {
        false
    }
    /// Sub-samples per pixel side, 2 or 4 (more is taken as 4, less as 2): 2 (2 × 2, the
    /// default) places an edge to about a quarter of a pixel, which plates and bars need; a
    /// calibration board asks for 4, as its corners are the ground truth that a calibration is
    /// scored against.
    fn samples_per_side(&self) -> u32 {
        2
    }
}

/// Side of the square pixel tiles the painter tests with [`PlanarSprite::empty_within`].
const TILE: usize = 16;

/// Size of a light's halo (scattered light around a bright bar), metres.
///
/// Model: the scattered light falls off exponentially with the distance from the bar, so the
/// distance at which scatter × exposure still reaches a fixed visible level grows by the same
/// amount (`glow_growth_m`) per doubling of the exposure time, and shrinks for shorter ones.
/// The halo's brightness also scales with the exposure like everything else.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Halo {
    /// Half width of the halo across a bar (from the bar's centre line), metres.
    pub half_width_m: f64,
    /// Extra half length of the halo beyond the bar's ends, metres.
    pub extra_length_m: f64,
}

impl Halo {
    /// The halo at the reference exposure (15 mm half width, 5 mm beyond the ends).
    pub const REFERENCE: Halo = Halo {
        half_width_m: GLOW_HALF_W,
        extra_length_m: GLOW_EXTRA_L,
    };

    /// The halo for an exposure time (µs), growing by `growth_m_per_doubling` metres per
    /// doubling beyond [`REFERENCE_EXPOSURE_US`] (shrinking below), at least as wide as the
    /// 6 mm bar core and at most 50 mm.
    pub fn for_exposure(exposure_us: f64, growth_m_per_doubling: f64) -> Halo {
        let doublings = (exposure_us.max(1e-3) / REFERENCE_EXPOSURE_US).log2();
        let d = growth_m_per_doubling * doublings;
        Halo {
            half_width_m: (GLOW_HALF_W + d).clamp(CORE_HALF_W, MAX_GLOW_HALF_W),
            extra_length_m: (GLOW_EXTRA_L + d).clamp(0.0, MAX_GLOW_HALF_W),
        }
    }

    /// How much wider than at the reference exposure the halo is, metres (negative: narrower).
    pub fn growth_m(&self) -> f64 {
        self.half_width_m - GLOW_HALF_W
    }
}

/// An armor plate as a sprite: light-bar cores and halos, the plate body and its number
/// sticker ([`hawkeye_shared::sticker`]).
#[derive(Debug, Clone, Copy)]
pub struct ArmorSprite {
    center: Point3<f64>,
    rotation: Rotation3<f64>,
    half_width: f64,
    label: u8,
    core: [u8; 3],
    glow: [u8; 3],
    halo: Halo,
    sticker: Sticker,
}

impl ArmorSprite {
    /// The sprite of a plate with the given halo and sticker.
    pub fn new(p: &PlatePose, halo: Halo, sticker: Sticker) -> Self {
        let (core, glow) = bar_colors(p.color);
        ArmorSprite {
            center: p.center,
            rotation: p.rotation,
            half_width: p.width / 2.0,
            label: p.label,
            core,
            glow,
            halo,
            sticker,
        }
    }
}

impl PlanarSprite for ArmorSprite {
    fn center(&self) -> Point3<f64> {
        self.center
    }

    fn axes(&self) -> Rotation3<f64> {
        self.rotation
    }

    fn half_extent(&self) -> [f64; 2] {
        [
            self.half_width + self.halo.half_width_m.max(BODY_OVERHANG),
            (PLATE_HEIGHT_M / 2.0).max(LIGHT_BAR_LENGTH_M / 2.0 + self.halo.extra_length_m),
        ]
    }

    fn shade(&self, x: f64, y: f64) -> Option<[u8; 3]> {
        let dx = (x.abs() - self.half_width).abs();
        let half_bar = LIGHT_BAR_LENGTH_M / 2.0;
        if dx <= CORE_HALF_W && y.abs() <= half_bar {
            return Some(self.core);
        }
        if dx <= self.halo.half_width_m && y.abs() <= half_bar + self.halo.extra_length_m {
            return Some(self.glow);
        }
        if x.abs() <= self.half_width + BODY_OVERHANG && y.abs() <= PLATE_HEIGHT_M / 2.0 {
            if self.sticker.inked(self.label, x, y) {
                return Some(INK);
            }
            return Some(BODY);
        }
        None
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

/// Camera and sensor settings of a [`Renderer`].
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    /// Background grey level at the reference exposure, 0–255.
    pub background: u8,
    /// Lens distortion k1, k2, p1, p2, k3 (OpenCV order); all zero for an ideal pinhole.
    pub distortion: [f64; 5],
    /// Exposure time, microseconds (brightness is × exposure / [`REFERENCE_EXPOSURE_US`]).
    pub exposure_us: f64,
    /// Halo growth per doubling of the exposure, metres (see [`Halo`]).
    pub glow_growth_m: f64,
    /// Read noise standard deviation, grey levels; 0 for none.
    pub noise_sd: f64,
    /// Shot noise: variance per grey level of signal, grey levels; 0 for none.
    pub shot_noise: f64,
    /// Fixed-pattern standard deviation of the background, grey levels; 0 for a uniform one.
    pub fixed_pattern_sd: f64,
    /// Output pixel layout.
    pub pixel_format: CameraPixelFormat,
    /// Seed of the fixed pattern and the temporal noise.
    pub seed: u64,
    /// Lens bloom strength ([`crate::bloom`]; 1 = the real frames' look), 0 for none. BGR8
    /// only: a Bayer frame is rendered without it.
    pub bloom: f64,
    /// How the plates' number stickers are drawn.
    pub sticker: Sticker,
}

impl RenderOptions {
    /// An ideal camera: no distortion, reference exposure, no noise, BGR8.
    pub fn plain(background: u8) -> Self {
        RenderOptions {
            background,
            distortion: [0.0; 5],
            exposure_us: REFERENCE_EXPOSURE_US,
            glow_growth_m: 0.0,
            noise_sd: 0.0,
            shot_noise: 0.0,
            fixed_pattern_sd: 0.0,
            pixel_format: CameraPixelFormat::Bgr8,
            seed: 0,
            bloom: 0.0,
            sticker: Sticker::default(),
        }
    }

    /// The camera of a configuration (`camera.*`, `sim.background`, `sim.optics.*`).
    pub fn from_config(cfg: &Config) -> Self {
        let o = &cfg.sim.optics;
        RenderOptions {
            background: cfg.sim.background,
            distortion: cfg.camera.distortion,
            exposure_us: cfg.camera.exposure_us,
            glow_growth_m: o.glow_growth_m,
            noise_sd: o.noise_sd,
            shot_noise: o.shot_noise,
            fixed_pattern_sd: o.fixed_pattern_sd,
            pixel_format: cfg.camera.pixel_format,
            seed: o.seed,
            bloom: o.bloom,
            sticker: Sticker {
                style: o.sticker,
                weight: o.sticker_weight,
            },
        }
    }
}

/// The sprites seen from one camera pose: one sub-exposure of a frame.
pub struct View<'a> {
    /// Camera pose: base → camera.
    pub world_to_camera: Isometry3<f64>,
    /// What is in the world at that instant.
    pub sprites: &'a [&'a dyn PlanarSprite],
}

/// Exposure instants of `samples` sub-exposures spread evenly over an exposure of
/// `exposure_s` seconds centred on `t` (seconds); `[t]` for one sample.
pub fn sub_exposure_times(t: f64, exposure_s: f64, samples: u32) -> Vec<f64> {
    let n = samples.max(1);
    if n == 1 {
        return vec![t];
    }
    (0..n)
        .map(|i| t + ((f64::from(i) + 0.5) / f64::from(n) - 0.5) * exposure_s)
        .collect()
}

/// One row interval of pixels, `x1` exclusive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Span {
    y: usize,
    x0: usize,
    x1: usize,
}

/// A sprite transformed into the camera frame, with the pixels it may cover.
struct Placed<'a> {
    sprite: &'a dyn PlanarSprite,
    center: Vector3<f64>,
    axes: Matrix3<f64>,
    rect: Rect,
}

/// The lens: distortion coefficients and the per-pixel undistortion table.
struct Lens {
    distortion: Distortion,
    table: UndistortTable,
}

/// Temporal noise: standard deviation per grey level and a table of unit Gaussian samples.
struct Noise {
    /// Noise standard deviation at each grey level, 1/256 grey levels.
    sd_q8: [u16; 256],
    /// Unit Gaussian samples, 1/256.
    gauss: Vec<i16>,
    rng: SplitMix64,
}

/// Size of the Gaussian sample table (12-bit indices).
const GAUSS_TABLE: usize = 4096;

/// How many distinct buffers are remembered (iceoryx2 rotates a handful of chunks).
const MAX_TRACKED_BUFFERS: usize = 16;

/// Most sub-samples per pixel side ([`PlanarSprite::samples_per_side`]).
const MAX_SAMPLES_PER_SIDE: usize = 4;

/// Sample offsets of `n` × `n` supersampling in `out`; how many. Pixel centres sit on whole
/// coordinates (the OpenCV / PnP convention), so the offsets are centred on 0. Up to 2 × 2 a
/// regular grid (±0.25, what the arena's plates are drawn with); from 3 × 3 a sheared grid
/// in which every sample has a column and a row of its own, so that an edge along the pixel
/// grid is placed to 1/n² of a pixel instead of 1/n.
fn sample_offsets(
    n: u32,
    out: &mut [(f64, f64); MAX_SAMPLES_PER_SIDE * MAX_SAMPLES_PER_SIDE],
) -> usize {
    let n = (n as usize).clamp(1, MAX_SAMPLES_PER_SIDE);
    let nf = n as f64;
    for j in 0..n {
        for i in 0..n {
            let (fi, fj) = (i as f64, j as f64);
            out[j * n + i] = if n <= 2 {
                ((fi + 0.5) / nf - 0.5, (fj + 0.5) / nf - 0.5)
            } else {
                (
                    (fi + (fj + 0.5) / nf) / nf - 0.5,
                    (fj + (fi + 0.5) / nf) / nf - 0.5,
                )
            };
        }
    }
    n * n
}

/// The renderer and its per-buffer record of what it painted.
pub struct Renderer {
    cam: Pinhole,
    lens: Option<Lens>,
    bayer: bool,
    /// Exposure gain, 1/256.
    gain_q8: u32,
    halo: Halo,
    sticker: Sticker,
    /// Background grey level after the exposure gain.
    bg_level: u8,
    /// Fixed-pattern background (rows of `row_bytes`), when there is one.
    bg_image: Option<Vec<u8>>,
    noise: Option<Noise>,
    painted: Vec<(usize, Vec<Rect>)>,
    spans: Vec<Span>,
    acc: Vec<u16>,
    /// Bloom strength (0: none) and its scratch.
    bloom_gain: f32,
    bloom: Bloom,
    bloom_boxes: Vec<[usize; 4]>,
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer")
            .field("cam", &self.cam)
            .field("distortion", &self.lens.as_ref().map(|l| l.distortion))
            .field("bayer", &self.bayer)
            .field("gain", &(f64::from(self.gain_q8) / 256.0))
            .field("halo", &self.halo)
            .field("background", &self.bg_level)
            .field("fixed_pattern", &self.bg_image.is_some())
            .field("noise", &self.noise.is_some())
            .field("bloom", &self.bloom_gain)
            .field("buffers", &self.painted.len())
            .finish()
    }
}

impl Renderer {
    /// A renderer for an ideal camera (BGR8, no distortion, no noise, reference exposure),
    /// with a uniform background grey level.
    pub fn new(cam: Pinhole, background: u8) -> Self {
        Self::with_options(cam, &RenderOptions::plain(background))
    }

    /// A renderer for a camera with the given optics. With distortion this builds the
    /// undistortion table (about 12 MB for 1440×1080; tens of milliseconds).
    pub fn with_options(cam: Pinhole, o: &RenderOptions) -> Self {
        let distortion = Distortion::from_coefficients(o.distortion);
        let lens = (!distortion.is_zero()).then(|| Lens {
            distortion,
            table: UndistortTable::new(&cam, &distortion),
        });
        let gain = o.exposure_us.max(0.0) / REFERENCE_EXPOSURE_US;
        let gain_q8 = (gain * 256.0).round().clamp(0.0, 65_535.0) as u32;
        let bg_level = ((f64::from(o.background) * gain).round()).min(255.0) as u8;
        let bayer = o.pixel_format == CameraPixelFormat::BayerRg8;
        let bpp = if bayer { 1 } else { 3 };
        let mut rng = SplitMix64(o.seed ^ 0x0B71_C5EE_D000_0000);
        let bg_image = (o.fixed_pattern_sd > 0.0).then(|| {
            let n = cam.width as usize * bpp * cam.height as usize;
            (0..n)
                .map(|_| {
                    let v = f64::from(bg_level) + o.fixed_pattern_sd * rng.gaussian();
                    v.round().clamp(0.0, 255.0) as u8
                })
                .collect()
        });
        let noise = (o.noise_sd > 0.0 || o.shot_noise > 0.0).then(|| {
            let mut sd_q8 = [0u16; 256];
            for (v, sd) in sd_q8.iter_mut().enumerate() {
                let var = o.noise_sd * o.noise_sd + o.shot_noise.max(0.0) * v as f64;
                *sd = (var.sqrt() * 256.0).round().min(f64::from(u16::MAX)) as u16;
            }
            let mut g: Vec<f64> = (0..GAUSS_TABLE).map(|_| rng.gaussian()).collect();
            // Exactly zero mean and unit spread, so the configured sd is the one delivered.
            let mean = g.iter().sum::<f64>() / g.len() as f64;
            let sd = (g.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / g.len() as f64).sqrt();
            for x in &mut g {
                *x = (*x - mean) / sd;
            }
            Noise {
                sd_q8,
                gauss: g
                    .iter()
                    .map(|x| (x * 256.0).round().clamp(-32_000.0, 32_000.0) as i16)
                    .collect(),
                rng: SplitMix64(rng.next_u64()),
            }
        });
        Renderer {
            cam,
            lens,
            bayer,
            gain_q8,
            halo: Halo::for_exposure(o.exposure_us, o.glow_growth_m),
            sticker: o.sticker,
            bg_level,
            bg_image,
            noise,
            painted: Vec::new(),
            spans: Vec::new(),
            acc: Vec::new(),
            bloom_gain: if bayer { 0.0 } else { o.bloom.max(0.0) as f32 },
            bloom: Bloom::default(),
            bloom_boxes: Vec::new(),
        }
    }

    /// The camera intrinsics.
    pub fn camera(&self) -> &Pinhole {
        &self.cam
    }

    /// The light-bar halo at the configured exposure.
    pub fn halo(&self) -> Halo {
        self.halo
    }

    /// How the plates' number stickers are drawn.
    pub fn sticker(&self) -> Sticker {
        self.sticker
    }

    /// Draws the plates' number stickers as `sticker` from the next frame on.
    pub fn set_sticker(&mut self, sticker: Sticker) {
        self.sticker = sticker;
    }

    /// Brightness factor of the exposure (1 at [`REFERENCE_EXPOSURE_US`]).
    pub fn exposure_gain(&self) -> f64 {
        f64::from(self.gain_q8) / 256.0
    }

    /// The output pixel layout.
    pub fn pixel_format(&self) -> CameraPixelFormat {
        if self.bayer {
            CameraPixelFormat::BayerRg8
        } else {
            CameraPixelFormat::Bgr8
        }
    }

    /// The background grey level after the exposure gain.
    pub fn background_level(&self) -> u8 {
        self.bg_level
    }

    fn bpp(&self) -> usize {
        if self.bayer {
            1
        } else {
            3
        }
    }

    /// Bytes per frame row without padding.
    pub fn row_bytes(&self) -> usize {
        self.cam.width as usize * self.bpp()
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

    /// The rectangles painted into the buffer at `buf_addr` by its last render (empty for an
    /// unknown buffer).
    pub fn painted_rects(&self, buf_addr: usize) -> &[Rect] {
        self.painted
            .iter()
            .find(|(a, _)| *a == buf_addr)
            .map_or(&[], |(_, r)| r.as_slice())
    }

    /// Renders armor `plates` seen from a camera whose pose is `world_to_camera` (base →
    /// camera) into `buf` (rows of `stride` bytes in the configured pixel layout). The buffer
    /// must hold at least [`Renderer::frame_bytes`] bytes.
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
        self.render_plates_exposure(buf, stride, &[(*world_to_camera, plates.to_vec())], &[]);
    }

    /// Renders sprites seen from `world_to_camera` (base → camera); see [`Renderer::render`].
    pub fn render_sprites(
        &mut self,
        buf: &mut [u8],
        stride: usize,
        world_to_camera: &Isometry3<f64>,
        sprites: &[&dyn PlanarSprite],
    ) {
        let view = View {
            world_to_camera: *world_to_camera,
            sprites,
        };
        self.render_exposure(buf, stride, &[view]);
    }

    /// Renders one frame from sub-exposures, each a camera pose (base → camera) with the plates
    /// at that instant, plus `statics` seen in every sub-exposure. One sub-exposure is a sharp
    /// frame; several are averaged (motion blur).
    pub fn render_plates_exposure(
        &mut self,
        buf: &mut [u8],
        stride: usize,
        subs: &[(Isometry3<f64>, Vec<PlatePose>)],
        statics: &[&dyn PlanarSprite],
    ) {
        let (halo, sticker) = (self.halo, self.sticker);
        let armors: Vec<Vec<ArmorSprite>> = subs
            .iter()
            .map(|(_, plates)| {
                plates
                    .iter()
                    .map(|p| ArmorSprite::new(p, halo, sticker))
                    .collect()
            })
            .collect();
        let lists: Vec<Vec<&dyn PlanarSprite>> = armors
            .iter()
            .map(|a| {
                a.iter()
                    .map(|s| s as &dyn PlanarSprite)
                    .chain(statics.iter().copied())
                    .collect()
            })
            .collect();
        let views: Vec<View<'_>> = subs
            .iter()
            .zip(&lists)
            .map(|((w2c, _), sprites)| View {
                world_to_camera: *w2c,
                sprites,
            })
            .collect();
        self.render_exposure(buf, stride, &views);
    }

    /// Renders one frame as the average of sub-exposure `views` (motion blur: the sprites and
    /// the camera may move between them); one view is a sharp frame, none an empty one.
    ///
    /// Only the union of the sprites' rectangles is repainted (and, with noise, noised); the
    /// rest of a known buffer keeps its background. With bloom the rectangles reach
    /// [`bloom::REACH`] further, which holds the glow.
    ///
    /// # Panics
    /// When `buf` is smaller than one frame or `stride` is shorter than a row: a caller bug.
    pub fn render_exposure(&mut self, buf: &mut [u8], stride: usize, views: &[View<'_>]) {
        assert!(stride >= self.row_bytes() && buf.len() >= self.frame_bytes(stride));
        let idx = self.restore(buf, stride);
        let placed: Vec<Vec<Placed<'_>>> = views.iter().map(|v| self.place_all(v)).collect();
        let mut rects: Vec<Rect> = placed.iter().flatten().map(|p| p.rect).collect();
        if self.bloom_gain > 0.0 {
            let (w, h) = (self.cam.width as usize, self.cam.height as usize);
            for r in &mut rects {
                *r = Rect {
                    x0: r.x0.saturating_sub(bloom::REACH),
                    y0: r.y0.saturating_sub(bloom::REACH),
                    x1: (r.x1 + bloom::REACH).min(w),
                    y1: (r.y1 + bloom::REACH).min(h),
                };
            }
        }
        let blur = placed.len() > 1;
        if blur || self.noise.is_some() {
            merge_spans(&rects, &mut self.spans);
        }
        if blur {
            self.average_views(buf, stride, &placed);
        } else {
            for p in placed.iter().flatten() {
                self.paint(buf, stride, p);
            }
        }
        drop(placed);
        if self.bloom_gain > 0.0 {
            self.bloom_boxes.clear();
            self.bloom_boxes
                .extend(rects.iter().map(|r| [r.x0, r.y0, r.x1, r.y1]));
            bloom::disjoint_boxes(&mut self.bloom_boxes);
            let (w, h) = (self.cam.width as usize, self.cam.height as usize);
            for b in &self.bloom_boxes {
                self.bloom
                    .apply_bgr8(buf, w, h, stride, *b, self.bloom_gain);
            }
        }
        self.apply_noise(buf, stride);
        self.painted[idx].1 = rects;
    }

    /// Restores the buffer's painted rectangles to the background (or the whole buffer when it
    /// is new) and returns its index in `painted`.
    fn restore(&mut self, buf: &mut [u8], stride: usize) -> usize {
        let addr = buf.as_ptr() as usize;
        match self.painted.iter().position(|(a, _)| *a == addr) {
            Some(i) => {
                let rects = std::mem::take(&mut self.painted[i].1);
                for r in &rects {
                    for y in r.y0..r.y1 {
                        self.clear_span(buf, stride, y, r.x0, r.x1);
                    }
                }
                i
            }
            None => {
                buf[..self.frame_bytes(stride)].fill(self.bg_level);
                if self.bg_image.is_some() {
                    for y in 0..self.cam.height as usize {
                        self.clear_span(buf, stride, y, 0, self.cam.width as usize);
                    }
                }
                if self.painted.len() >= MAX_TRACKED_BUFFERS {
                    self.painted.remove(0);
                }
                self.painted.push((addr, Vec::new()));
                self.painted.len() - 1
            }
        }
    }

    /// Sets pixels `x0..x1` of row `y` to the background.
    #[inline]
    fn clear_span(&self, buf: &mut [u8], stride: usize, y: usize, x0: usize, x1: usize) {
        let bpp = self.bpp();
        let dst = &mut buf[y * stride + x0 * bpp..y * stride + x1 * bpp];
        match &self.bg_image {
            None => dst.fill(self.bg_level),
            Some(img) => {
                let rb = self.row_bytes();
                dst.copy_from_slice(&img[y * rb + x0 * bpp..y * rb + x1 * bpp]);
            }
        }
    }

    /// The visible sprites of a view in painter's order (farthest first).
    fn place_all<'a>(&self, v: &View<'a>) -> Vec<Placed<'a>> {
        let mut out: Vec<Placed<'a>> = v
            .sprites
            .iter()
            .filter_map(|s| self.place(*s, &v.world_to_camera))
            .collect();
        out.sort_by(|a, b| b.center.norm().total_cmp(&a.center.norm()));
        out
    }

    /// `None` when the sprite faces away, lies behind the camera or covers no pixel.
    fn place<'a>(&self, s: &'a dyn PlanarSprite, w2c: &Isometry3<f64>) -> Option<Placed<'a>> {
        let center = (w2c * s.center()).coords;
        let axes = *(w2c.rotation.to_rotation_matrix() * s.axes()).matrix();
        let outward = -axes.column(2).into_owned();
        if center.z < 0.1 || (!s.two_sided() && outward.dot(&(-center)) <= 0.0) {
            return None;
        }
        let rect = self.bounds(&center, &axes, s.half_extent())?;
        Some(Placed {
            sprite: s,
            center,
            axes,
            rect,
        })
    }

    /// Pixel rectangle that holds the sprite's projected outline; `None` when part of the
    /// outline is behind the camera or the rectangle is empty.
    fn bounds(&self, center: &Vector3<f64>, axes: &Matrix3<f64>, ext: [f64; 2]) -> Option<Rect> {
        let point = |sx: f64, sy: f64| -> Point3<f64> {
            (center + axes * Vector3::new(sx * ext[0], sy * ext[1], 0.0)).into()
        };
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        let mut grow = |p: [f64; 2]| {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        };
        let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
        let pad = match &self.lens {
            None => {
                // A pinhole maps the outline's straight edges to straight lines: the corners
                // bound it.
                for (sx, sy) in corners {
                    grow(self.cam.project(&point(sx, sy))?);
                }
                0.0
            }
            Some(lens) => {
                // Distortion bends the edges: sample them. Far outside the image the
                // polynomial is not trusted; then bound by the pinhole outline widened by
                // the lens' largest shift (a pixel and its ray's pinhole position are never
                // further apart than that).
                const PER_EDGE: usize = 16;
                let limit = lens.table.max_r2() * 1.2;
                let mut outside = false;
                let mut pts = Vec::with_capacity(4 * PER_EDGE);
                for (i, &(sx, sy)) in corners.iter().enumerate() {
                    let (ex, ey) = corners[(i + 1) % 4];
                    for j in 0..PER_EDGE {
                        let f = j as f64 / PER_EDGE as f64;
                        let p = point(sx + (ex - sx) * f, sy + (ey - sy) * f);
                        if p.z < 0.05 {
                            return None;
                        }
                        let (xn, yn) = (p.x / p.z, p.y / p.z);
                        outside |= xn * xn + yn * yn > limit;
                        pts.push(p);
                    }
                }
                if outside {
                    for (sx, sy) in corners {
                        grow(self.cam.project(&point(sx, sy))?);
                    }
                    lens.table.max_shift_px() + 1.0
                } else {
                    for p in &pts {
                        grow(self.cam.project_distorted(&lens.distortion, p)?);
                    }
                    1.0
                }
            }
        };
        let w = self.cam.width as f64;
        let h = self.cam.height as f64;
        let r = Rect {
            x0: (lo[0] - pad).floor().clamp(0.0, w) as usize,
            y0: (lo[1] - pad).floor().clamp(0.0, h) as usize,
            x1: (hi[0] + pad + 1.0).ceil().clamp(0.0, w) as usize,
            y1: (hi[1] + pad + 1.0).ceil().clamp(0.0, h) as usize,
        };
        (r.x0 < r.x1 && r.y0 < r.y1).then_some(r)
    }

    fn paint(&self, buf: &mut [u8], stride: usize, p: &Placed<'_>) {
        match (self.lens.is_some(), self.bayer) {
            (false, false) => self.paint_as::<false, false>(buf, stride, p),
            (false, true) => self.paint_as::<false, true>(buf, stride, p),
            (true, false) => self.paint_as::<true, false>(buf, stride, p),
            (true, true) => self.paint_as::<true, true>(buf, stride, p),
        }
    }

    /// Paints one sprite into its rectangle, through the lens table when `LENS`, one byte per
    /// pixel (the Bayer site's colour) when `BAYER`.
    fn paint_as<const LENS: bool, const BAYER: bool>(
        &self,
        buf: &mut [u8],
        stride: usize,
        p: &Placed<'_>,
    ) {
        // Plane coordinates are a projective function of the ray d = (x_n, y_n, 1): with
        // c the centre and x_p, y_p, n the axes, local_x = (n·c)(x_p·d)/(n·d) − x_p·c (same
        // for y), and every dot product with d is linear in (x_n, y_n).
        let xa: Vector3<f64> = p.axes.column(0).into_owned();
        let ya: Vector3<f64> = p.axes.column(1).into_owned();
        let na: Vector3<f64> = p.axes.column(2).into_owned();
        let nc = na.dot(&p.center);
        let (xc, yc) = (xa.dot(&p.center), ya.dot(&p.center));
        let mut all_offs = [(0.0, 0.0); MAX_SAMPLES_PER_SIDE * MAX_SAMPLES_PER_SIDE];
        let per_side = if p.sprite.samples_per_side() > 2 {
            4
        } else {
            2
        };
        let n_offs = sample_offsets(per_side, &mut all_offs);
        let offs = &all_offs[..n_offs];
        let forms = [xa, ya, na];
        // Pinhole: the same forms in pixel coordinates (x_n = (u − cx)/fx).
        let cam = &self.cam;
        let pix = forms.map(|a| {
            [
                a.x / cam.fx,
                a.y / cam.fy,
                a.z - a.x * cam.cx / cam.fx - a.y * cam.cy / cam.fy,
            ]
        });
        let gain = self.gain_q8;
        let row_bytes = self.row_bytes();
        let r = p.rect;
        // Plane coordinates of the pixel-grid point (u, v) (pixel centres on whole numbers).
        let plane_at = |u: f64, v: f64| -> Option<(f64, f64)> {
            let b: [f64; 3] = if LENS {
                let t = &self.lens.as_ref().expect("LENS paints have a lens").table;
                let c = t.row(v.round() as isize)[(u.round() as isize + 1).max(0) as usize];
                let (xn, yn) = (f64::from(c[0]), f64::from(c[1]));
                forms.map(|a| a.x * xn + a.y * yn + a.z)
            } else {
                [0, 1, 2].map(|k| pix[k][0] * u + pix[k][1] * v + pix[k][2])
            };
            let t = nc / b[2];
            (b[2].abs() > 1e-12 && t > 0.0 && t.is_finite()).then(|| (t * b[0] - xc, t * b[1] - yc))
        };
        let test_tiles = (r.x1 - r.x0) * (r.y1 - r.y0) > 4 * TILE * TILE;
        for ty0 in (r.y0..r.y1).step_by(TILE) {
            let ty1 = (ty0 + TILE).min(r.y1);
            for tx0 in (r.x0..r.x1).step_by(TILE) {
                let tx1 = (tx0 + TILE).min(r.x1);
                if test_tiles {
                    let (cu, cv) = (
                        (tx0 + tx1) as f64 / 2.0 - 0.5,
                        (ty0 + ty1) as f64 / 2.0 - 0.5,
                    );
                    let corners = [
                        (tx0 as f64 - 0.5, ty0 as f64 - 0.5),
                        (tx1 as f64 - 0.5, ty0 as f64 - 0.5),
                        (tx0 as f64 - 0.5, ty1 as f64 - 0.5),
                        (tx1 as f64 - 0.5, ty1 as f64 - 0.5),
                    ];
                    if let Some((px, py)) = plane_at(cu, cv) {
                        let mut radius = 0.0f64;
                        let mut ok = true;
                        for (u, v) in corners {
                            match plane_at(u, v) {
                                Some((qx, qy)) => radius = radius.max((qx - px).hypot(qy - py)),
                                None => ok = false,
                            }
                        }
                        if ok && p.sprite.empty_within(px, py, radius * 1.05) {
                            continue;
                        }
                    }
                }
                let geometry = (&forms, &pix, (nc, xc, yc));
                let tile = (tx0..tx1, ty0..ty1);
                // The sample count is a constant of the painter: its loop unrolls.
                match offs.len() {
                    4 => self.paint_tile::<LENS, BAYER, 4>(
                        buf,
                        stride,
                        p,
                        row_bytes,
                        gain,
                        geometry,
                        tile,
                        offs.first_chunk().expect("4 offsets"),
                    ),
                    _ => self.paint_tile::<LENS, BAYER, 16>(
                        buf,
                        stride,
                        p,
                        row_bytes,
                        gain,
                        geometry,
                        tile,
                        offs.first_chunk().expect("16 offsets"),
                    ),
                }
            }
        }
    }

    /// Paints the pixels `xs` × `ys` of one sprite (see [`Renderer::paint_as`]) with the `S`
    /// sub-sample offsets `offs`.
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    fn paint_tile<const LENS: bool, const BAYER: bool, const S: usize>(
        &self,
        buf: &mut [u8],
        stride: usize,
        p: &Placed<'_>,
        row_bytes: usize,
        gain: u32,
        (forms, pix, (nc, xc, yc)): (&[Vector3<f64>; 3], &[[f64; 3]; 3], (f64, f64, f64)),
        (xs, ys): (std::ops::Range<usize>, std::ops::Range<usize>),
        offs: &[(f64, f64); S],
    ) {
        let samples = S as u32;
        // Centre colours of the tile and a one-pixel border, for adaptive sampling.
        let adaptive = p.sprite.adaptive_sampling();
        let gw = xs.len() + 2;
        let mut grid = [None::<[u8; 3]>; (TILE + 2) * (TILE + 2)];
        if adaptive {
            for (gy, y) in (ys.start as isize - 1..ys.end as isize + 1).enumerate() {
                for (gx, x) in (xs.start as isize - 1..xs.end as isize + 1).enumerate() {
                    let b: [f64; 3] = if LENS {
                        let t = &self.lens.as_ref().expect("LENS paints have a lens").table;
                        let c = t.row(y)[(x + 1) as usize];
                        let (xn, yn) = (f64::from(c[0]), f64::from(c[1]));
                        forms.map(|a| a.x * xn + a.y * yn + a.z)
                    } else {
                        let (u, v) = (x as f64, y as f64);
                        [0, 1, 2].map(|k| pix[k][0] * u + pix[k][1] * v + pix[k][2])
                    };
                    let t = nc / b[2];
                    if b[2].abs() > 1e-12 && t > 0.0 && t.is_finite() {
                        grid[gy * gw + gx] = p.sprite.shade(t * b[0] - xc, t * b[1] - yc);
                    }
                }
            }
        }
        for y in ys.clone() {
            let row = &mut buf[y * stride..y * stride + row_bytes];
            let rows = if LENS {
                let t = &self.lens.as_ref().expect("LENS paints have a lens").table;
                let yi = y as isize;
                Some((t.row(yi - 1), t.row(yi), t.row(yi + 1)))
            } else {
                None
            };
            for x in xs.clone() {
                let uniform = if adaptive {
                    let i = (y - ys.start + 1) * gw + (x - xs.start + 1);
                    let c = grid[i];
                    if c == grid[i - 1]
                        && c == grid[i + 1]
                        && c == grid[i - gw]
                        && c == grid[i + gw]
                    {
                        match c {
                            None => continue,
                            Some(col) => Some(col),
                        }
                    } else {
                        None
                    }
                } else {
                    None
                };
                let mut base = [0.0f64; 3];
                let mut du = [0.0f64; 3];
                let mut dv = [0.0f64; 3];
                if let Some((up, mid, down)) = rows {
                    let c = mid[x + 1];
                    let (l, rt, u, d) = (mid[x], mid[x + 2], up[x + 1], down[x + 1]);
                    let (xn, yn) = (f64::from(c[0]), f64::from(c[1]));
                    // Central differences: the Jacobian of (x_n, y_n) over the pixel grid.
                    let jxu = f64::from(rt[0] - l[0]) * 0.5;
                    let jyu = f64::from(rt[1] - l[1]) * 0.5;
                    let jxv = f64::from(d[0] - u[0]) * 0.5;
                    let jyv = f64::from(d[1] - u[1]) * 0.5;
                    if !(xn + yn + jxu + jyu + jxv + jyv).is_finite() {
                        continue;
                    }
                    for k in 0..3 {
                        let a = forms[k];
                        base[k] = a.x * xn + a.y * yn + a.z;
                        du[k] = a.x * jxu + a.y * jyu;
                        dv[k] = a.x * jxv + a.y * jyv;
                    }
                } else {
                    let (u, v) = (x as f64, y as f64);
                    for k in 0..3 {
                        base[k] = pix[k][0] * u + pix[k][1] * v + pix[k][2];
                        du[k] = pix[k][0];
                        dv[k] = pix[k][1];
                    }
                }
                // Bayer RG8: R G on even rows, G B on odd rows (BGR channel indices 2, 1, 0).
                let site = if BAYER {
                    match (y & 1, x & 1) {
                        (0, 0) => 2,
                        (1, 1) => 0,
                        _ => 1,
                    }
                } else {
                    0
                };
                let mut acc = [0u32; 3];
                let mut hits = 0u32;
                if let Some(col) = uniform {
                    if BAYER {
                        acc[0] = samples * u32::from(col[site]);
                    } else {
                        for k in 0..3 {
                            acc[k] = samples * u32::from(col[k]);
                        }
                    }
                    hits = samples;
                }
                for (ox, oy) in offs.iter().copied().filter(|_| uniform.is_none()) {
                    let den = base[2] + ox * du[2] + oy * dv[2];
                    if den.abs() < 1e-12 {
                        continue;
                    }
                    let t = nc / den;
                    if t <= 0.0 {
                        continue;
                    }
                    let lx = t * (base[0] + ox * du[0] + oy * dv[0]) - xc;
                    let ly = t * (base[1] + ox * du[1] + oy * dv[1]) - yc;
                    if let Some(c) = p.sprite.shade(lx, ly) {
                        if BAYER {
                            acc[0] += u32::from(c[site]);
                        } else {
                            for k in 0..3 {
                                acc[k] += u32::from(c[k]);
                            }
                        }
                        hits += 1;
                    }
                }
                if hits == 0 {
                    continue;
                }
                // Mean over the samples, the uncovered ones keeping what lies below; the
                // exposure scales the sprite's light, the sensor saturates at 255.
                let blend = |acc: u32, below: u8| -> u8 {
                    let sum = acc * gain + (samples - hits) * u32::from(below) * 256;
                    ((sum + samples * 128) / (samples * 256)).min(255) as u8
                };
                if BAYER {
                    row[x] = blend(acc[0], row[x]);
                } else {
                    let px = &mut row[x * 3..x * 3 + 3];
                    for k in 0..3 {
                        px[k] = blend(acc[k], px[k]);
                    }
                }
            }
        }
    }

    /// Paints every view into the merged spans and leaves their average there.
    fn average_views(&mut self, buf: &mut [u8], stride: usize, placed: &[Vec<Placed<'_>>]) {
        let bpp = self.bpp();
        let total: usize = self.spans.iter().map(|s| (s.x1 - s.x0) * bpp).sum();
        let mut acc = std::mem::take(&mut self.acc);
        acc.clear();
        acc.resize(total, 0);
        for view in placed {
            for s in &self.spans {
                self.clear_span(buf, stride, s.y, s.x0, s.x1);
            }
            for p in view {
                self.paint(buf, stride, p);
            }
            let mut k = 0;
            for s in &self.spans {
                let src = &buf[s.y * stride + s.x0 * bpp..s.y * stride + s.x1 * bpp];
                for (a, &b) in acc[k..k + src.len()].iter_mut().zip(src) {
                    *a += u16::from(b);
                }
                k += src.len();
            }
        }
        let n = placed.len() as u32;
        let mut k = 0;
        for s in &self.spans {
            let dst = &mut buf[s.y * stride + s.x0 * bpp..s.y * stride + s.x1 * bpp];
            for (d, &a) in dst.iter_mut().zip(&acc[k..]) {
                *d = ((u32::from(a) + n / 2) / n) as u8;
            }
            k += dst.len();
        }
        self.acc = acc;
    }

    /// Adds read and shot noise to every byte of the merged spans.
    fn apply_noise(&mut self, buf: &mut [u8], stride: usize) {
        let bpp = self.bpp();
        let Some(noise) = self.noise.as_mut() else {
            return;
        };
        let mut bits = 0u64;
        let mut left = 0u32;
        for s in &self.spans {
            let row = &mut buf[s.y * stride + s.x0 * bpp..s.y * stride + s.x1 * bpp];
            for b in row.iter_mut() {
                if left == 0 {
                    bits = noise.rng.next_u64();
                    left = 5;
                }
                let g = i32::from(noise.gauss[(bits & (GAUSS_TABLE as u64 - 1)) as usize]);
                bits >>= 12;
                left -= 1;
                let v = i32::from(*b);
                let dv = (i32::from(noise.sd_q8[*b as usize]) * g + 32_768) >> 16;
                *b = (v + dv).clamp(0, 255) as u8;
            }
        }
    }
}

/// The union of `rects` as disjoint row intervals, top to bottom, left to right.
fn merge_spans(rects: &[Rect], out: &mut Vec<Span>) {
    out.clear();
    let (Some(y0), Some(y1)) = (
        rects.iter().map(|r| r.y0).min(),
        rects.iter().map(|r| r.y1).max(),
    ) else {
        return;
    };
    let mut row: Vec<(usize, usize)> = Vec::with_capacity(rects.len());
    for y in y0..y1 {
        row.clear();
        row.extend(
            rects
                .iter()
                .filter(|r| r.y0 <= y && y < r.y1)
                .map(|r| (r.x0, r.x1)),
        );
        row.sort_unstable();
        let mut cur: Option<(usize, usize)> = None;
        for &(a, b) in &row {
            cur = match cur {
                Some((c0, c1)) if a <= c1 => Some((c0, c1.max(b))),
                Some((c0, c1)) => {
                    out.push(Span { y, x0: c0, x1: c1 });
                    Some((a, b))
                }
                None => Some((a, b)),
            };
        }
        if let Some((c0, c1)) = cur {
            out.push(Span { y, x0: c0, x1: c1 });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::Robot;

    #[test]
    fn sample_offsets_are_centred_and_from_3x3_each_has_a_column_of_its_own() {
        let mut o = [(0.0, 0.0); MAX_SAMPLES_PER_SIDE * MAX_SAMPLES_PER_SIDE];
        assert_eq!(sample_offsets(2, &mut o), 4);
        assert_eq!(
            o[..4],
            [(-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)]
        );
        for n in 3..=MAX_SAMPLES_PER_SIDE as u32 {
            let k = sample_offsets(n, &mut o);
            assert_eq!(k, (n * n) as usize);
            let (mx, my) = o[..k]
                .iter()
                .fold((0.0, 0.0), |(a, b), &(x, y)| (a + x, b + y));
            assert!(
                mx.abs() < 1e-9 && my.abs() < 1e-9,
                "n {n}: mean ({mx}, {my})"
            );
            let mut xs: Vec<f64> = o[..k].iter().map(|p| p.0).collect();
            xs.sort_by(f64::total_cmp);
            xs.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
            assert_eq!(xs.len(), k, "n {n}: every sample in a column of its own");
            assert!(o[..k].iter().all(|p| p.0.abs() < 0.5 && p.1.abs() < 0.5));
        }
    }
    use hawkeye_shared::config::ExtrinsicsConfig;
    use hawkeye_shared::config::{CameraConfig, SimConfig};
    use hawkeye_shared::frames::camera_to_gimbal;

    const W: usize = 1440;
    const H: usize = 1080;

    fn cam() -> Pinhole {
        Pinhole::from_config(&CameraConfig::default())
    }

    fn w2c() -> Isometry3<f64> {
        let ext = ExtrinsicsConfig {
            rotation_rpy_deg: [0.0; 3],
            translation_m: [0.0; 3],
        };
        camera_to_gimbal(&ext).inverse()
    }

    fn setup() -> (Renderer, Isometry3<f64>, Vec<PlatePose>) {
        let r = Renderer::new(cam(), 24);
        let plates = Robot::new(&SimConfig::default()).plates(0.0);
        (r, w2c(), plates)
    }

    fn frame(bpp: usize) -> Vec<u8> {
        vec![0u8; W * bpp * H]
    }

    /// A small white square facing the camera; poses are in the camera frame (use an identity
    /// world → camera).
    struct Dot {
        center: Point3<f64>,
        half: f64,
    }

    impl PlanarSprite for Dot {
        fn center(&self) -> Point3<f64> {
            self.center
        }
        fn axes(&self) -> Rotation3<f64> {
            Rotation3::identity()
        }
        fn half_extent(&self) -> [f64; 2] {
            [self.half; 2]
        }
        fn shade(&self, x: f64, y: f64) -> Option<[u8; 3]> {
            (x.abs() <= self.half && y.abs() <= self.half).then_some([255; 3])
        }
    }

    /// Intensity-weighted centroid of channel `ch` above `floor` in a window of half size
    /// `r` = (columns, rows) around `c`, pixels.
    fn centroid(
        buf: &[u8],
        bpp: usize,
        ch: usize,
        floor: u8,
        c: [f64; 2],
        r: (usize, usize),
    ) -> [f64; 2] {
        let (mut s, mut sx, mut sy) = (0.0, 0.0, 0.0);
        let (cx, cy) = (c[0].round() as usize, c[1].round() as usize);
        for y in cy - r.1..=cy + r.1 {
            for x in cx - r.0..=cx + r.0 {
                let v = f64::from(buf[(y * W + x) * bpp + ch].saturating_sub(floor));
                s += v;
                sx += v * x as f64;
                sy += v * y as f64;
            }
        }
        assert!(s > 0.0, "nothing painted near {c:?}");
        [sx / s, sy / s]
    }

    #[test]
    fn front_plate_light_bars_are_painted_where_they_project() {
        let (mut r, w2c, plates) = setup();
        let stride = W * 3;
        let mut buf = frame(3);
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
        assert_eq!(r.painted_rects(buf.as_ptr() as usize).len(), 1);
    }

    #[test]
    fn repainting_a_known_buffer_clears_the_old_plate() {
        let (mut r, w2c, plates) = setup();
        let stride = W * 3;
        let mut buf = frame(3);
        r.render(&mut buf, stride, &w2c, &plates);
        assert!(r.knows(buf.as_ptr() as usize));
        r.render(&mut buf, stride, &w2c, &[]);
        assert!(buf.iter().all(|&b| b == 24));
    }

    #[test]
    fn sticker_carries_ink() {
        let (mut r, w2c, plates) = setup();
        let stride = W * 3;
        let mut buf = frame(3);
        r.render(&mut buf, stride, &w2c, &plates);
        let inked = buf.chunks(3).filter(|p| p == &[200, 200, 200]).count();
        assert!(inked > 50, "{inked} ink pixels");
    }

    fn spinning_plates(t: f64) -> Vec<PlatePose> {
        let cfg = SimConfig {
            scenario: hawkeye_shared::config::Scenario::Spin,
            ..SimConfig::default()
        };
        Robot::new(&cfg).plates(t)
    }

    #[test]
    fn a_repainted_buffer_equals_a_fresh_paint() {
        // Fixed-pattern background, lens distortion and Bayer output: the restore must bring
        // back exactly the background the fresh paint starts from.
        for format in [CameraPixelFormat::Bgr8, CameraPixelFormat::BayerRg8] {
            let opts = RenderOptions {
                fixed_pattern_sd: 3.0,
                distortion: [-0.1, 0.02, 0.0005, 0.0, 0.0],
                pixel_format: format,
                seed: 9,
                ..RenderOptions::plain(30)
            };
            let bpp = if format == CameraPixelFormat::Bgr8 {
                3
            } else {
                1
            };
            let stride = W * bpp + 8;
            let mut r = Renderer::with_options(cam(), &opts);
            let mut reused = vec![0u8; stride * H];
            let mut fresh = vec![0u8; stride * H];
            r.render(&mut reused, stride, &w2c(), &spinning_plates(0.0));
            r.render(&mut reused, stride, &w2c(), &spinning_plates(0.13));
            r.render(&mut fresh, stride, &w2c(), &spinning_plates(0.13));
            assert!(
                reused == fresh,
                "{format:?}: repaint differs from a fresh paint"
            );
            // The fixed pattern is there and static.
            let bg = &fresh[..W * bpp];
            assert!(bg.iter().any(|&b| b != 30) && bg.iter().all(|&b| b.abs_diff(30) < 20));
        }
    }

    #[test]
    fn bloom_glows_past_the_sprites_and_a_repaint_leaves_none_behind() {
        let bloomed = RenderOptions {
            bloom: 1.0,
            ..RenderOptions::plain(24)
        };
        let stride = W * 3;
        let mut r = Renderer::with_options(cam(), &bloomed);
        let mut reused = frame(3);
        let mut fresh = frame(3);
        r.render(&mut reused, stride, &w2c(), &spinning_plates(0.0));
        r.render(&mut reused, stride, &w2c(), &spinning_plates(0.13));
        r.render(&mut fresh, stride, &w2c(), &spinning_plates(0.13));
        assert!(reused == fresh, "the old frame's glow was left behind");
        let mut plain = Renderer::with_options(cam(), &RenderOptions::plain(24));
        let mut sharp = frame(3);
        plain.render(&mut sharp, stride, &w2c(), &spinning_plates(0.13));
        let rects = plain.painted_rects(sharp.as_ptr() as usize).to_vec();
        let within = |x: usize, y: usize, m: usize| {
            rects.iter().any(|q| {
                (q.x0.saturating_sub(m)..q.x1 + m).contains(&x)
                    && (q.y0.saturating_sub(m)..q.y1 + m).contains(&y)
            })
        };
        let (mut outside, mut brighter) = (0, 0);
        for y in 0..H {
            for x in 0..W {
                for k in 0..3 {
                    let (a, b) = (fresh[y * stride + x * 3 + k], sharp[y * stride + x * 3 + k]);
                    assert!(a >= b, "bloom only adds light ({x}, {y})");
                    if a != b {
                        brighter += 1;
                        assert!(within(x, y, bloom::REACH), "glow too far out at ({x}, {y})");
                        outside += usize::from(!within(x, y, 0));
                    }
                }
            }
        }
        assert!(
            brighter > 100 && outside > 0,
            "{brighter} brighter, {outside} outside"
        );
    }

    #[test]
    fn with_noise_a_repaint_differs_from_a_fresh_paint_only_inside_its_rectangles() {
        let opts = RenderOptions {
            noise_sd: 2.0,
            shot_noise: 0.02,
            ..RenderOptions::plain(24)
        };
        let stride = W * 3;
        let mut r = Renderer::with_options(cam(), &opts);
        let mut reused = frame(3);
        let mut fresh = frame(3);
        r.render(&mut reused, stride, &w2c(), &spinning_plates(0.0));
        r.render(&mut reused, stride, &w2c(), &spinning_plates(0.13));
        r.render(&mut fresh, stride, &w2c(), &spinning_plates(0.13));
        let rects = r.painted_rects(fresh.as_ptr() as usize).to_vec();
        assert_eq!(rects, r.painted_rects(reused.as_ptr() as usize));
        let inside = |x: usize, y: usize| {
            rects
                .iter()
                .any(|q| (q.x0..q.x1).contains(&x) && (q.y0..q.y1).contains(&y))
        };
        let mut differing = 0;
        for y in 0..H {
            for x in 0..W {
                for k in 0..3 {
                    let (a, b) = (
                        reused[y * stride + x * 3 + k],
                        fresh[y * stride + x * 3 + k],
                    );
                    if inside(x, y) {
                        assert!(a.abs_diff(b) <= 24, "noise too large at ({x}, {y})");
                        differing += usize::from(a != b);
                    } else {
                        assert_eq!((a, b), (24, 24), "outside the rectangles at ({x}, {y})");
                    }
                }
            }
        }
        assert!(differing > 1000, "temporal noise: {differing} bytes differ");
    }

    #[test]
    fn noise_has_the_configured_spread_where_it_is_applied() {
        let opts = RenderOptions {
            noise_sd: 2.0,
            shot_noise: 0.05,
            ..RenderOptions::plain(24)
        };
        let mut r = Renderer::with_options(cam(), &opts);
        let stride = W * 3;
        let mut buf = frame(3);
        // A wall of uniform grey-100 plate body: a big dot would be white, so use a plate-free
        // sprite of constant colour.
        struct Wall;
        impl PlanarSprite for Wall {
            fn center(&self) -> Point3<f64> {
                Point3::new(0.0, 0.0, 2.0)
            }
            fn axes(&self) -> Rotation3<f64> {
                Rotation3::identity()
            }
            fn half_extent(&self) -> [f64; 2] {
                [0.1, 0.1]
            }
            fn shade(&self, _: f64, _: f64) -> Option<[u8; 3]> {
                Some([100, 100, 100])
            }
        }
        r.render_sprites(&mut buf, stride, &Isometry3::identity(), &[&Wall]);
        // The wall covers pixels 630..810 × 450..630; sample its inside.
        let vals: Vec<f64> = (470..610)
            .flat_map(|y| (650..790).flat_map(move |x| (0..3).map(move |k| (y, x, k))))
            .map(|(y, x, k)| f64::from(buf[y * stride + x * 3 + k]))
            .collect();
        let n = vals.len() as f64;
        let mean = vals.iter().sum::<f64>() / n;
        let sd = (vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
        let want = (4.0f64 + 0.05 * 100.0).sqrt();
        assert!((mean - 100.0).abs() < 0.1, "mean {mean}");
        assert!((sd - want).abs() < 0.1 * want, "sd {sd}, want {want}");
        // Background far away is untouched.
        assert!(buf[..100 * stride].iter().all(|&b| b == 24));
    }

    #[test]
    fn zero_distortion_takes_the_pinhole_path() {
        let r = Renderer::with_options(cam(), &RenderOptions::plain(24));
        assert!(r.lens.is_none());
        let opts = RenderOptions {
            distortion: [0.0, 0.0, 0.001, 0.0, 0.0],
            ..RenderOptions::plain(24)
        };
        assert!(Renderer::with_options(cam(), &opts).lens.is_some());
    }

    #[test]
    fn distorted_image_puts_points_where_project_points_does() {
        let d = [-0.2, 0.1, 0.001, -0.0008, 0.01];
        let lens = Distortion::from_coefficients(d);
        let opts = RenderOptions {
            distortion: d,
            ..RenderOptions::plain(24)
        };
        let mut r = Renderer::with_options(cam(), &opts);
        let c = cam();
        let stride = W * 3;
        let mut buf = frame(3);
        // Tiny squares from the centre out to the image corners (r_n up to 0.48, where the
        // lens moves points by ~40 px).
        for p in [
            [0.0, 0.0, 3.0],
            [0.8, 0.5, 3.0],
            [-1.05, 0.75, 2.8],
            [1.1, -0.8, 2.9],
            [-0.3, -0.85, 3.1],
        ] {
            let center = Point3::from(p);
            let dot = Dot {
                center,
                half: 0.004,
            };
            r.render_sprites(&mut buf, stride, &Isometry3::identity(), &[&dot]);
            let want = c.project_distorted(&lens, &center).unwrap();
            let pinhole = c.project(&center).unwrap();
            let got = centroid(&buf, 3, 1, 24, want, (6, 6));
            let err = (got[0] - want[0]).hypot(got[1] - want[1]);
            assert!(
                err < 0.5,
                "{p:?}: centroid {got:?}, distorted projection {want:?}"
            );
            let shift = (pinhole[0] - want[0]).hypot(pinhole[1] - want[1]);
            if p[0] != 0.0 {
                assert!(
                    shift > 5.0,
                    "{p:?}: the lens moved the point by only {shift} px"
                );
            }
        }
        // A plate near the image corner: the light-bar core's centroid is the distorted
        // projection of the bar's centre, its top end lies where projectPoints puts it.
        let mut plate = Robot::new(&SimConfig::default()).plates(0.0)[0];
        plate.center = Point3::new(1.0, 0.62, 2.9);
        plate.rotation = Rotation3::from_axis_angle(&Vector3::x_axis(), -0.26);
        r.render(&mut buf, stride, &Isometry3::identity(), &[plate]);
        for sx in [-1.0, 1.0] {
            let bar = plate.point(sx * plate.width / 2.0, 0.0);
            let want = c.project_distorted(&lens, &bar).unwrap();
            // Core pixels: blue channel well above the glow's 20 (the window leaves out the
            // sticker's ink).
            let got = centroid(&buf, 3, 0, 60, want, (12, 26));
            let err = (got[0] - want[0]).hypot(got[1] - want[1]);
            assert!(err < 0.5, "bar {sx}: centroid {got:?} vs {want:?}");
        }
    }

    #[test]
    fn brightness_and_halo_grow_with_exposure() {
        let plates = Robot::new(&SimConfig::default()).plates(0.0);
        let p = plates[0];
        let bar = w2c() * p.point(p.width / 2.0, 0.0);
        let (u, v) = (
            (1800.0 * bar.x / bar.z + 720.0) as usize,
            (1800.0 * bar.y / bar.z + 540.0) as usize,
        );
        let mut lit = Vec::new();
        let mut core_blue = Vec::new();
        let mut widths = Vec::new();
        for exposure_us in [1250.0, 2500.0, 5000.0, 10_000.0, 20_000.0] {
            let opts = RenderOptions {
                exposure_us,
                glow_growth_m: 0.004,
                ..RenderOptions::plain(24)
            };
            let mut r = Renderer::with_options(cam(), &opts);
            let mut buf = frame(3);
            r.render(&mut buf, W * 3, &w2c(), &plates);
            // Pixels lit at least like the halo (red ≥ 50 × gain; the body is 40 × gain).
            let floor = (50.0 * exposure_us / 2500.0).min(250.0) as u8;
            lit.push(buf.chunks(3).filter(|px| px[2] >= floor).count());
            core_blue.push(buf[(v * W + u) * 3]);
            widths.push(r.halo().half_width_m);
            assert_eq!(
                buf[0],
                (24.0 * exposure_us / 2500.0).round().min(255.0) as u8
            );
            assert_eq!(
                buf[(v * W + u) * 3 + 2],
                (255.0 * exposure_us / 2500.0).round().min(255.0) as u8
            );
        }
        assert!(lit.windows(2).all(|w| w[0] < w[1]), "lit pixels {lit:?}");
        assert!(widths.windows(2).all(|w| w[0] < w[1]), "halo {widths:?}");
        assert!((widths[1] - Halo::REFERENCE.half_width_m).abs() < 1e-12);
        assert!((widths[2] - widths[1] - 0.004).abs() < 1e-12);
        assert_eq!(core_blue, [75, 150, 255, 255, 255], "the core saturates");
    }

    #[test]
    fn bayer_output_is_the_site_colour_of_the_bgr_image() {
        let plates = Robot::new(&SimConfig::default()).plates(0.0);
        let bayer_opts = RenderOptions {
            pixel_format: CameraPixelFormat::BayerRg8,
            ..RenderOptions::plain(24)
        };
        let mut bgr_r = Renderer::new(cam(), 24);
        let mut bay_r = Renderer::with_options(cam(), &bayer_opts);
        assert_eq!(bay_r.row_bytes(), W);
        let mut bgr = frame(3);
        let mut bay = frame(1);
        bgr_r.render(&mut bgr, W * 3, &w2c(), &plates);
        bay_r.render(&mut bay, W, &w2c(), &plates);
        for y in 0..H {
            for x in 0..W {
                let ch = match (y % 2, x % 2) {
                    (0, 0) => 2,
                    (1, 1) => 0,
                    _ => 1,
                };
                assert_eq!(bay[y * W + x], bgr[(y * W + x) * 3 + ch], "({x}, {y})");
            }
        }
        // Red bars light the R sites (even row, even column) only.
        assert!(bay.iter().filter(|&&b| b == 255).count() > 100);
    }

    #[test]
    fn motion_blur_averages_sub_exposures_centred_on_the_frame_time() {
        let (_, w2c, plates) = setup();
        let stride = W * 3;
        // One sub-exposure is the sharp frame.
        let mut sharp_r = Renderer::new(cam(), 24);
        let mut one_r = Renderer::new(cam(), 24);
        let (mut sharp, mut one) = (frame(3), frame(3));
        sharp_r.render(&mut sharp, stride, &w2c, &plates);
        one_r.render_plates_exposure(&mut one, stride, &[(w2c, plates.clone())], &[]);
        assert!(sharp == one);
        // The plate strafes at 4 m/s (base −y: image +x) during a 5 ms exposure: 20 mm, ~13 px.
        let speed = 4.0;
        let times = sub_exposure_times(0.0, 0.005, 8);
        assert_eq!(times.len(), 8);
        assert!((times.iter().sum::<f64>() / 8.0).abs() < 1e-12);
        let moved = |t: f64| -> Vec<PlatePose> {
            plates
                .iter()
                .map(|p| PlatePose {
                    center: p.center - Vector3::y() * speed * t,
                    ..*p
                })
                .collect()
        };
        let subs: Vec<_> = times.iter().map(|&t| (w2c, moved(t))).collect();
        let mut blur_r = Renderer::new(cam(), 24);
        let mut blurred = frame(3);
        blur_r.render_plates_exposure(&mut blurred, stride, &subs, &[]);
        let p = plates[0];
        let bar = w2c * p.point(p.width / 2.0, 0.0);
        let at = [
            1800.0 * bar.x / bar.z + 720.0,
            1800.0 * bar.y / bar.z + 540.0,
        ];
        let c_sharp = centroid(&sharp, 3, 0, 60, at, (16, 25));
        let c_blur = centroid(&blurred, 3, 0, 60, at, (16, 25));
        assert!(
            (c_sharp[0] - c_blur[0]).abs() < 0.5 && (c_sharp[1] - c_blur[1]).abs() < 0.5,
            "blur centroid {c_blur:?} vs sharp {c_sharp:?}"
        );
        // Horizontal extent of the core (blue channel > 60) across the bar's centre row.
        let row = at[1].round() as usize;
        let x0 = at[0].round() as usize;
        let extent = |b: &[u8]| {
            (x0 - 16..x0 + 16)
                .filter(|&x| b[(row * W + x) * 3] > 60)
                .count()
        };
        let (e_sharp, e_blur) = (extent(&sharp), extent(&blurred));
        assert!(e_blur >= e_sharp + 4, "smear {e_sharp} -> {e_blur} px");
        let peak = |b: &[u8]| (x0 - 16..x0 + 16).map(|x| b[(row * W + x) * 3]).max();
        assert!(peak(&blurred) < peak(&sharp), "the smeared core is dimmer");
        // The camera turning instead of the plate moving smears the same way.
        let turning: Vec<_> = times
            .iter()
            .map(|&t| {
                let yaw = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.5 * t);
                (
                    w2c * Isometry3::from_parts(nalgebra::Translation3::identity(), yaw),
                    plates.clone(),
                )
            })
            .collect();
        let mut turn_r = Renderer::new(cam(), 24);
        let mut turned = frame(3);
        turn_r.render_plates_exposure(&mut turned, stride, &turning, &[]);
        assert!(
            extent(&turned) >= e_sharp + 4,
            "turning smear {}",
            extent(&turned)
        );
    }

    #[test]
    fn sprites_across_the_image_border_stay_inside_their_rectangles() {
        // A wall much wider than the view (its outline far outside the lens' trusted range:
        // the padded pinhole bound) and a dot cut by the image corner, through a strong lens.
        struct Wall;
        impl PlanarSprite for Wall {
            fn center(&self) -> Point3<f64> {
                Point3::new(0.0, 0.0, 2.0)
            }
            fn axes(&self) -> Rotation3<f64> {
                Rotation3::identity()
            }
            fn half_extent(&self) -> [f64; 2] {
                [3.0, 0.05]
            }
            fn shade(&self, x: f64, _: f64) -> Option<[u8; 3]> {
                Some([if x > 0.0 { 200 } else { 100 }; 3])
            }
        }
        let opts = RenderOptions {
            distortion: [-0.2, 0.1, 0.001, -0.0008, 0.0],
            ..RenderOptions::plain(24)
        };
        let mut r = Renderer::with_options(cam(), &opts);
        let mut buf = frame(3);
        // The ray the top-left pixel sees, 2 m out.
        let [x, y] = r.lens.as_ref().unwrap().table.at(0, 0);
        let corner = Dot {
            center: Point3::new(2.0 * f64::from(x), 2.0 * f64::from(y), 2.0),
            half: 0.02,
        };
        r.render_sprites(&mut buf, W * 3, &Isometry3::identity(), &[&Wall, &corner]);
        let rects = r.painted_rects(buf.as_ptr() as usize).to_vec();
        assert_eq!(rects.len(), 2, "{rects:?}");
        let mut painted = 0;
        for y in 0..H {
            for x in 0..W {
                if buf[(y * W + x) * 3] != 24 {
                    painted += 1;
                    assert!(
                        rects
                            .iter()
                            .any(|q| (q.x0..q.x1).contains(&x) && (q.y0..q.y1).contains(&y)),
                        "({x}, {y}) painted outside {rects:?}"
                    );
                }
            }
        }
        // The wall spans the whole width; the dot shows in the top-left corner.
        assert!(buf[(540 * W + 2) * 3] == 100 && buf[(540 * W + 1437) * 3] == 200);
        assert_ne!(buf[(W + 1) * 3], 24);
        assert!(painted > 1440 * 40);
    }

    #[test]
    fn merged_spans_cover_the_union_once() {
        let rects = [
            Rect {
                x0: 0,
                y0: 0,
                x1: 10,
                y1: 4,
            },
            Rect {
                x0: 5,
                y0: 2,
                x1: 20,
                y1: 6,
            },
            Rect {
                x0: 30,
                y0: 3,
                x1: 35,
                y1: 4,
            },
        ];
        let mut spans = Vec::new();
        merge_spans(&rects, &mut spans);
        let area: usize = spans.iter().map(|s| s.x1 - s.x0).sum();
        assert_eq!(area, 40 + 60 - 10 + 5);
        assert!(spans.contains(&Span {
            y: 3,
            x0: 0,
            x1: 20
        }));
        assert!(spans.contains(&Span {
            y: 3,
            x0: 30,
            x1: 35
        }));
        assert!(spans.contains(&Span {
            y: 5,
            x0: 5,
            x1: 20
        }));
    }

    #[test]
    fn halo_is_monotone_in_exposure_and_bounded() {
        let mut last = 0.0;
        for e in [100.0, 600.0, 1250.0, 2500.0, 5000.0, 40_000.0] {
            let h = Halo::for_exposure(e, 0.004);
            assert!(h.half_width_m >= last && h.half_width_m >= CORE_HALF_W);
            last = h.half_width_m;
        }
        assert_eq!(Halo::for_exposure(2500.0, 0.004), Halo::REFERENCE);
        assert!(Halo::for_exposure(1e9, 0.004).half_width_m <= MAX_GLOW_HALF_W);
    }
}
