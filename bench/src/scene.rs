//! Controlled arena frames with ground truth for `hawkeye bench detect` and `hawkeye dataset
//! patches`: one target robot's front plate at a chosen distance and yaw (and its neighbour plate
//! when that one faces the camera), either colour, every label, and image conditions the arena
//! renderer does not model — exposure gain, horizontal motion blur, sensor noise and distractor
//! lights (round lamps, lone bars, strip lights, white lights, a plate of the other colour).
//!
//! The scene is built directly in the camera frame (x right, y down, z forward, metres): the
//! renderer's world-to-camera transform is the identity.

use hawkeye_shared::config::Config;
use hawkeye_shared::frames::{plate_width_m, PLATE_PITCH_RAD};
use hawkeye_shared::messages::{label, plate_size, ArmorColor, Truth};
use hawkeye_shared::rng::SplitMix64;
use hawkeye_shared::sticker::{Sticker, StickerStyle};
use hawkeye_sim::bloom::{self, Bloom};
use hawkeye_sim::camera::Distortion;
use hawkeye_sim::camera::Pinhole;
use hawkeye_sim::render::{bar_colors, Renderer};
use hawkeye_sim::robot::PlatePose;
use hawkeye_sim::truth::truth_plate;
use nalgebra::{Isometry3, Point3, Rotation3, Vector3};
use serde::Serialize;

/// Gravity in the camera frame of every scene (the camera is level: down is camera +y), unit.
pub const GRAVITY_CAMERA: [f64; 3] = [0.0, 1.0, 0.0];

/// Distance from the robot's spin axis to its plates, metres.
const ROBOT_RADIUS_M: f64 = 0.25;

/// Exposure of a frame: a gain on every pixel value (saturating).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Exposure {
    /// Gain 0.65: darker sticker, dimmer bars.
    Low,
    /// Gain 1.
    Normal,
    /// Gain 1.6: saturated bars, bright sticker.
    High,
}

impl Exposure {
    /// The gain on pixel values.
    pub fn gain(self) -> f64 {
        match self {
            Exposure::Low => 0.65,
            Exposure::Normal => 1.0,
            Exposure::High => 1.6,
        }
    }
}

/// One frame's scene.
#[derive(Debug, Clone, Serialize)]
pub struct Scene {
    /// Distance from the camera to the front plate's centre, metres.
    pub distance_m: f64,
    /// Yaw of the front plate away from facing the camera, degrees (about the camera's y axis;
    /// the plate is also pitched back 15°).
    pub yaw_deg: f64,
    /// Where the front plate's centre is seen, pixels.
    pub center_px: [f64; 2],
    /// Light-bar colour of the target.
    pub color: ArmorColor,
    /// Number on the target's plates (see `label`).
    pub label: u8,
    /// Size of the target's plates (see `plate_size`).
    pub size: u8,
    /// Exposure.
    pub exposure: Exposure,
    /// Horizontal motion blur length, pixels (1: none).
    pub blur_px: u32,
    /// Standard deviation of additive sensor noise, grey levels.
    pub noise: f64,
    /// Number of distractor lights.
    pub distractors: u32,
    /// A plate of the other colour somewhere in the frame.
    pub other_color_plate: bool,
    /// The frame is made to look like the real ones of `../shared/data/armor_real`: lens bloom
    /// around bright lights (glow a few pixels beyond a bar's ends, a hotter middle) and a
    /// textured background (a smooth gradient and dim panels with edges); see
    /// [`SceneRenderer::render`]. Every fourth scene.
    pub real_look: bool,
    /// Seed of the real look's background (its own stream: the other draws stay as they were).
    pub look_seed: u64,
    /// How the plates' stickers are drawn: the match style in four scenes of five, the 5×7
    /// glyphs in the fifth, with a stroke weight of 0.75–1.3 (its own stream, like
    /// `look_seed`).
    #[serde(skip)]
    pub sticker: Sticker,
}

/// The plate size a label is printed on: 1 and base large, 2 / outpost / sentry small, 3–5
/// either (balance infantry carry large plates).
pub fn size_for_label(lbl: u8, rng: &mut SplitMix64) -> u8 {
    match lbl {
        1 | label::BASE => plate_size::LARGE,
        2 | label::OUTPOST | label::SENTRY => plate_size::SMALL,
        _ if rng.below(3) == 0 => plate_size::LARGE,
        _ => plate_size::SMALL,
    }
}

/// Ranges the scenes are drawn from.
#[derive(Debug, Clone, Copy)]
pub struct Spread {
    /// Distance range, metres.
    pub distance_m: [f64; 2],
    /// Largest |yaw|, degrees.
    pub max_yaw_deg: f64,
}

/// Scene `i` of a spread: distance and label cycle with `i` (even coverage), the rest is drawn
/// from `rng`.
pub fn sample_scene(i: usize, spread: &Spread, cam: &Pinhole, rng: &mut SplitMix64) -> Scene {
    let [d0, d1] = spread.distance_m;
    let bins = ((d1 - d0).round() as usize).max(1);
    let bin = i % bins;
    let distance_m = d0 + (bin as f64 + rng.next_f64()) * (d1 - d0) / bins as f64;
    let lbl = ((i / bins) % 8) as u8 + 1;
    let size = size_for_label(lbl, rng);
    let margin_x = (cam.width as f64 * 0.12).max(60.0);
    let margin_y = (cam.height as f64 * 0.15).max(60.0);
    let exposure = match rng.below(4) {
        0 => Exposure::Low,
        1 => Exposure::High,
        _ => Exposure::Normal,
    };
    Scene {
        distance_m,
        yaw_deg: rng.range(-spread.max_yaw_deg, spread.max_yaw_deg),
        center_px: [
            rng.range(margin_x, cam.width as f64 - margin_x),
            rng.range(margin_y, cam.height as f64 - margin_y),
        ],
        color: if rng.below(2) == 0 {
            ArmorColor::Red
        } else {
            ArmorColor::Blue
        },
        label: lbl,
        size,
        exposure,
        blur_px: [1, 1, 3, 5, 7][rng.below(5) as usize],
        noise: if rng.below(2) == 0 { 0.0 } else { 3.0 },
        distractors: if rng.below(2) == 0 {
            0
        } else {
            1 + rng.below(4) as u32
        },
        other_color_plate: rng.below(4) == 0,
        real_look: i % 4 == 3,
        look_seed: i as u64,
        sticker: scene_sticker(i),
    }
}

/// The sticker of scene `i`, drawn from its own stream so that the other draws of a scene do not
/// depend on it.
fn scene_sticker(i: usize) -> Sticker {
    let mut rng = SplitMix64(i as u64 ^ 0x571c_6e25_0000_0000);
    let style = if rng.below(5) == 4 {
        StickerStyle::Glyph
    } else {
        StickerStyle::Match
    };
    Sticker {
        style,
        weight: rng.range(0.75, 1.3),
    }
}

/// Plate-to-camera rotation of a plate yawed by `yaw` radians: yawed about camera +y, then
/// pitched back 15° (top further away).
fn plate_rotation(yaw: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::y_axis(), yaw)
        * Rotation3::from_axis_angle(&Vector3::x_axis(), -PLATE_PITCH_RAD)
}

/// The other colour.
pub fn other(c: ArmorColor) -> ArmorColor {
    match c {
        ArmorColor::Red => ArmorColor::Blue,
        ArmorColor::Blue => ArmorColor::Red,
    }
}

/// Renders scenes into a frame buffer and states their truth.
pub struct SceneRenderer {
    renderer: Renderer,
    cam: Pinhole,
    background: u8,
    clean: Vec<u8>,
    blurred: Vec<u8>,
    /// The last rendered frame, BGR8, rows of `width * 3` bytes.
    pub frame: Vec<u8>,
    /// Frame width, pixels.
    pub width: u32,
    /// Frame height, pixels.
    pub height: u32,
    plates: Vec<PlatePose>,
    bloom: Bloom,
}

impl SceneRenderer {
    /// A renderer for the configured camera and arena background.
    pub fn new(cfg: &Config) -> Self {
        let cam = Pinhole::from_config(&cfg.camera);
        let bytes = cfg.camera.frame_bytes();
        SceneRenderer {
            renderer: Renderer::new(cam, cfg.sim.background),
            cam,
            background: cfg.sim.background,
            clean: vec![0; bytes],
            blurred: vec![0; bytes],
            frame: vec![0; bytes],
            width: cfg.camera.width,
            height: cfg.camera.height,
            plates: Vec::new(),
            bloom: Bloom::default(),
        }
    }

    /// The camera.
    pub fn camera(&self) -> &Pinhole {
        &self.cam
    }

    /// Bytes per row.
    pub fn stride(&self) -> usize {
        self.width as usize * 3
    }

    /// Renders `scene` into [`SceneRenderer::frame`] (distractors, noise drawn from `rng`) and
    /// returns its truth: the target robot's plates and the other-colour plate, with `visible`
    /// set for plates inside the image and within 75° of head-on.
    pub fn render(&mut self, scene: &Scene, rng: &mut SplitMix64) -> Truth {
        self.plates.clear();
        let dir = self
            .cam
            .ray(scene.center_px[0], scene.center_px[1])
            .normalize();
        let center = Point3::from(dir * scene.distance_m);
        let yaw = scene.yaw_deg.to_radians();
        let width = plate_width_m(scene.size);
        let front = PlatePose {
            robot: 0,
            index: 0,
            center,
            rotation: plate_rotation(yaw),
            width,
            label: scene.label,
            size: scene.size,
            color: scene.color,
        };
        self.plates.push(front);
        // The robot's axis lies behind the front plate; its neighbour plates sit ±90° around it.
        let inward = |a: f64| Vector3::new(a.sin(), 0.0, a.cos());
        let axis = center + inward(yaw) * ROBOT_RADIUS_M;
        for (index, turn) in [(1, 90f64), (3, -90f64)] {
            let a = yaw + turn.to_radians();
            let c = axis - inward(a) * ROBOT_RADIUS_M + Vector3::new(0.0, -0.05, 0.0);
            let facing = inward(a).dot(&(c.coords.normalize()));
            if facing > 0.05 {
                self.plates.push(PlatePose {
                    index,
                    center: c,
                    rotation: plate_rotation(a),
                    ..front
                });
            }
        }
        if scene.other_color_plate {
            // Another robot of the other team, beside or beyond the target.
            let side = if scene.center_px[0] > self.cam.cx {
                -1.0
            } else {
                1.0
            };
            let d = rng.range(1.5, 7.0);
            let u = self.cam.cx + side * rng.range(150.0, self.cam.cx - 150.0);
            let v = rng.range(200.0, self.cam.height as f64 - 200.0);
            let c = Point3::from(self.cam.ray(u, v).normalize() * d);
            self.plates.push(PlatePose {
                robot: 1,
                index: 0,
                center: c,
                rotation: plate_rotation(rng.range(-0.8, 0.8)),
                width: plate_width_m(plate_size::SMALL),
                label: 1 + rng.below(5) as u8,
                size: plate_size::SMALL,
                color: other(scene.color),
            });
        }
        let stride = self.stride();
        self.renderer.set_sticker(scene.sticker);
        self.renderer.render(
            &mut self.clean,
            stride,
            &Isometry3::identity(),
            &self.plates,
        );
        self.frame.copy_from_slice(&self.clean);
        let truth = self.truth();
        let keep_out = truth
            .plates()
            .iter()
            .map(|p| {
                bbox(
                    &p.corners_px,
                    0.6 * (p.corners_px[3][0] - p.corners_px[0][0]).abs(),
                )
            })
            .collect::<Vec<_>>();
        for _ in 0..scene.distractors {
            self.draw_distractor(scene.color, &keep_out, rng);
        }
        if scene.real_look {
            self.textured_background(scene.look_seed);
            self.bloom();
        }
        self.apply_effects(scene, rng);
        truth
    }

    /// Replaces the plain background (pixels the clean render left at the background level)
    /// with a texture like the real frames': a smooth gradient and a slow ripple (±10 grey
    /// levels) and a few dim panels with sharp edges (up to +30), never near the light bars'
    /// brightness.
    fn textured_background(&mut self, seed: u64) {
        let mut rng = SplitMix64(seed ^ 0x5eed_1007);
        let (w, h) = (self.width as usize, self.height as usize);
        let (gx, gy) = (rng.range(-10.0, 10.0), rng.range(-10.0, 10.0));
        let (fx, fy) = (rng.range(0.004, 0.02), rng.range(0.004, 0.02));
        let (px, py) = (rng.range(0.0, 6.3), rng.range(0.0, 6.3));
        let panels: Vec<([f64; 4], f64)> = (0..3)
            .map(|_| {
                let (x0, y0) = (rng.range(0.0, w as f64), rng.range(0.0, h as f64));
                let (pw, ph) = (rng.range(80.0, 500.0), rng.range(40.0, 300.0));
                ([x0, y0, x0 + pw, y0 + ph], rng.range(8.0, 30.0))
            })
            .collect();
        let bg = self.background;
        let stride = self.stride();
        for y in 0..h {
            let v = y as f64 / h as f64 - 0.5;
            let ripple_y = (fy * y as f64 + py).sin();
            for x in 0..w {
                let i = y * stride + x * 3;
                if self.clean[i..i + 3] != [bg; 3] || self.frame[i..i + 3] != [bg; 3] {
                    continue;
                }
                let u = x as f64 / w as f64 - 0.5;
                let mut t = gx * u + gy * v + 6.0 * (fx * x as f64 + px).sin() * ripple_y;
                for (b, lift) in &panels {
                    if (x as f64) >= b[0]
                        && (x as f64) < b[2]
                        && (y as f64) >= b[1]
                        && (y as f64) < b[3]
                    {
                        t += lift;
                    }
                }
                let g = (f64::from(bg) + t).round().clamp(0.0, 255.0) as u8;
                // A slightly warm tint, as the real frames' dim surroundings have.
                self.frame[i] = g;
                self.frame[i + 1] = g;
                self.frame[i + 2] = g.saturating_add(2);
            }
        }
    }

    /// Lens bloom ([`hawkeye_sim::bloom`]) over the frame's bright region: a bar's glow
    /// reaches a few pixels beyond its ends and its middle (lit from both sides) ends up
    /// hotter than its ends, as on the real frames.
    fn bloom(&mut self) {
        let (w, h) = (self.width as usize, self.height as usize);
        let stride = self.stride();
        // The bright region, grown by the spread's reach.
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        for y in 0..h {
            for x in 0..w {
                let i = y * stride + x * 3;
                if self.frame[i..i + 3].iter().any(|&v| v > bloom::FLOOR) {
                    (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
                }
            }
        }
        if x0 > x1 {
            return;
        }
        let (x0, y0) = (
            x0.saturating_sub(bloom::REACH),
            y0.saturating_sub(bloom::REACH),
        );
        let (x1, y1) = (
            (x1 + bloom::REACH + 1).min(w),
            (y1 + bloom::REACH + 1).min(h),
        );
        self.bloom
            .apply_bgr8(&mut self.frame, w, h, stride, [x0, y0, x1, y1], 1.0);
    }

    fn truth(&self) -> Truth {
        // Scenes live in the camera frame (an ideal lens).
        let mut truth = Truth::default();
        for p in self.plates.iter().take(truth.plates.len()) {
            truth.plates[truth.count as usize] =
                truth_plate(p, &Isometry3::identity(), &self.cam, &Distortion::default());
            truth.count += 1;
        }
        truth
    }

    /// Draws one light that is not a plate, away from the plates' boxes.
    fn draw_distractor(&mut self, target: ArmorColor, keep_out: &[[f32; 4]], rng: &mut SplitMix64) {
        let (w, h) = (self.width as f64, self.height as f64);
        let (cx, cy) = (0..20)
            .map(|_| (rng.range(20.0, w - 20.0), rng.range(20.0, h - 20.0)))
            .find(|&(x, y)| {
                keep_out.iter().all(|b| {
                    (x as f32) < b[0] - 40.0
                        || (x as f32) > b[2] + 40.0
                        || (y as f32) < b[1] - 40.0
                        || (y as f32) > b[3] + 40.0
                })
            })
            .unwrap_or((30.0, 30.0));
        let (core, glow) = bar_colors(if rng.below(3) == 0 {
            other(target)
        } else {
            target
        });
        let white = ([255, 255, 255], [120, 120, 120]);
        let scale = rng.range(0.3, 1.5);
        match rng.below(4) {
            // A round lamp.
            0 => {
                let r = rng.range(3.0, 14.0) * scale;
                self.ellipse(cx, cy, r, r, 0.0, core, glow);
            }
            // A lone bar (no partner).
            1 => {
                let l = rng.range(12.0, 60.0) * scale;
                let t = rng.range(-0.4, 0.4);
                self.ellipse(cx, cy, l * 0.12, l / 2.0, t, core, glow);
            }
            // A horizontal strip light.
            2 => {
                let l = rng.range(40.0, 200.0) * scale;
                self.ellipse(cx, cy, l / 2.0, rng.range(2.0, 5.0), 0.0, core, glow);
            }
            // A white light.
            _ => {
                let r = rng.range(3.0, 20.0) * scale;
                self.ellipse(cx, cy, r, r * rng.range(0.5, 2.0), 0.0, white.0, white.1);
            }
        }
    }

    /// A filled ellipse (half axes `a` across, `b` along the direction tilted `tilt` radians
    /// from vertical) with a glow ring of the same shape 1.6 times larger.
    #[allow(clippy::too_many_arguments)]
    fn ellipse(
        &mut self,
        cx: f64,
        cy: f64,
        a: f64,
        b: f64,
        tilt: f64,
        core: [u8; 3],
        glow: [u8; 3],
    ) {
        let (a, b) = (a.max(1.0), b.max(1.0));
        let reach = 1.6 * a.max(b) + 2.0;
        let (s, c) = tilt.sin_cos();
        let stride = self.stride();
        let x0 = (cx - reach).max(0.0) as usize;
        let x1 = ((cx + reach) as usize).min(self.width as usize - 1);
        let y0 = (cy - reach).max(0.0) as usize;
        let y1 = ((cy + reach) as usize).min(self.height as usize - 1);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (dx, dy) = (x as f64 - cx, y as f64 - cy);
                let (u, v) = (dx * c - dy * s, dx * s + dy * c);
                let r = (u / a).powi(2) + (v / b).powi(2);
                let px = &mut self.frame[y * stride + x * 3..y * stride + x * 3 + 3];
                if r <= 1.0 {
                    px.copy_from_slice(&core);
                } else if r <= 1.6 * 1.6 {
                    for k in 0..3 {
                        px[k] = px[k].max(glow[k]);
                    }
                }
            }
        }
    }

    /// Motion blur, exposure gain, noise.
    fn apply_effects(&mut self, scene: &Scene, rng: &mut SplitMix64) {
        let stride = self.stride();
        let w = self.width as usize;
        if scene.blur_px > 1 {
            let k = scene.blur_px as usize;
            let half = k / 2;
            self.blurred.copy_from_slice(&self.frame);
            for row in 0..self.height as usize {
                let src = &self.frame[row * stride..(row + 1) * stride];
                let dst = &mut self.blurred[row * stride..(row + 1) * stride];
                // Skip rows that are plain background (most of the frame).
                if src.iter().all(|&v| v == self.background) {
                    continue;
                }
                for ch in 0..3 {
                    let mut acc: u32 = 0;
                    let at = |x: isize| -> u32 {
                        let x = x.clamp(0, w as isize - 1) as usize;
                        u32::from(src[x * 3 + ch])
                    };
                    for x in -(half as isize)..=(half as isize) {
                        acc += at(x);
                    }
                    for x in 0..w {
                        dst[x * 3 + ch] = (acc / k as u32) as u8;
                        acc += at(x as isize + half as isize + 1);
                        acc -= at(x as isize - half as isize);
                    }
                }
            }
            std::mem::swap(&mut self.frame, &mut self.blurred);
        }
        let gain = scene.exposure.gain();
        if gain != 1.0 || scene.noise > 0.0 {
            let mut lut = [0u8; 256];
            for (i, l) in lut.iter_mut().enumerate() {
                *l = (i as f64 * gain).round().min(255.0) as u8;
            }
            let noise = scene.noise;
            for v in self.frame.iter_mut() {
                let g = f64::from(lut[*v as usize]);
                *v = if noise > 0.0 {
                    // A cheap approximately normal draw: the sum of two uniforms, scaled.
                    let n = (rng.next_f64() + rng.next_f64() - 1.0) * noise * 2.45;
                    (g + n).round().clamp(0.0, 255.0) as u8
                } else {
                    g as u8
                };
            }
        }
    }
}

/// Axis-aligned box [x0, y0, x1, y1] of four points, grown by `grow` pixels.
fn bbox(c: &[[f32; 2]; 4], grow: f32) -> [f32; 4] {
    let b = hawkeye_detector::keypoint::corner_box(c);
    [b[0] - grow, b[1] - grow, b[2] + grow, b[3] + grow]
}

/// Light-bar length of a truth plate in pixels (mean of the two bars).
pub fn bar_length_px(c: &[[f32; 2]; 4]) -> f32 {
    let l = |a: [f32; 2], b: [f32; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
    (l(c[0], c[1]) + l(c[2], c[3])) / 2.0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A head-on red plate 3 m ahead at the image centre, nothing else.
    fn plain_scene(real_look: bool) -> Scene {
        Scene {
            distance_m: 3.0,
            yaw_deg: 0.0,
            center_px: [720.0, 540.0],
            color: ArmorColor::Red,
            label: 3,
            size: plate_size::SMALL,
            exposure: Exposure::Normal,
            blur_px: 1,
            noise: 0.0,
            distractors: 0,
            other_color_plate: false,
            real_look,
            look_seed: 3,
            sticker: Sticker::default(),
        }
    }

    #[test]
    fn the_real_look_blooms_past_the_bar_ends_and_textures_the_background() {
        let cfg = Config::default();
        let mut r = SceneRenderer::new(&cfg);
        let mut rng = SplitMix64(1);
        let truth = r.render(&plain_scene(false), &mut rng);
        let plain = r.frame.clone();
        r.render(&plain_scene(true), &mut rng);
        let look = r.frame.clone();
        let stride = r.stride();
        let red =
            |f: &[u8], x: f32, y: f32| f[y.round() as usize * stride + x.round() as usize * 3 + 2];
        // 3 px beyond the left bar's top end (light-bar end points: left top first).
        let c = truth.plates[0].corners_px;
        let (top, bottom) = (c[0], c[1]);
        let len = (bottom[1] - top[1]).hypot(bottom[0] - top[0]);
        let (ux, uy) = ((top[0] - bottom[0]) / len, (top[1] - bottom[1]) / len);
        let beyond = (top[0] + 3.0 * ux, top[1] + 3.0 * uy);
        assert!(
            red(&look, beyond.0, beyond.1) > red(&plain, beyond.0, beyond.1) + 20,
            "glow beyond the end: {} vs {}",
            red(&look, beyond.0, beyond.1),
            red(&plain, beyond.0, beyond.1)
        );
        // The bar's middle is lit from both sides: hotter (green, unclipped) than near its end.
        let green =
            |f: &[u8], x: f32, y: f32| f[y.round() as usize * stride + x.round() as usize * 3 + 1];
        let mid = (0.5 * (top[0] + bottom[0]), 0.5 * (top[1] + bottom[1]));
        let near_end = (top[0] - 1.5 * ux, top[1] - 1.5 * uy);
        assert!(green(&look, mid.0, mid.1) > green(&look, near_end.0, near_end.1));
        // The background (the top 300 rows, far from the plate) is no longer flat, and stays
        // far below the light bars' threshold.
        let bg: Vec<u8> = (0..300)
            .step_by(20)
            .flat_map(|y| (0..r.width as usize).step_by(40).map(move |x| (x, y)))
            .map(|(x, y)| look[y * stride + x * 3])
            .collect();
        let (lo, hi) = (bg.iter().min().unwrap(), bg.iter().max().unwrap());
        assert!(hi - lo >= 10, "texture spans {lo}..{hi}");
        assert!(*hi < cfg.detector.binary_threshold, "{hi}");
        // Scenes are drawn as before: only every fourth one has the look.
        let spread = Spread {
            distance_m: [1.0, 8.0],
            max_yaw_deg: 60.0,
        };
        let looks: Vec<bool> = (0..8)
            .map(|i| sample_scene(i, &spread, r.camera(), &mut SplitMix64(1)).real_look)
            .collect();
        assert_eq!(
            looks,
            [false, false, false, true, false, false, false, true]
        );
    }
}
