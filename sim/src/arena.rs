//! The arena: target robot, simulated gimbal, camera and renderer, advanced in lock-step by the
//! sensor stage. Times are arena seconds since the arena started.

use crate::board::{BoardLayout, BoardSprite};
use crate::camera::{Distortion, Pinhole};
use crate::distractors::{self, Distractor};
use crate::gimbal::SimGimbal;
use crate::render::{sub_exposure_times, ArmorSprite, PlanarSprite, RenderOptions, Renderer, View};
use crate::rune::RuneSprite;
use crate::world::World;

use hawkeye_shared::config::{BoardPrint, BoardSpec};
use hawkeye_shared::frames::{camera_to_gimbal, quat_to_wire};
use hawkeye_shared::Config;
use nalgebra::{Isometry3, Point3, Translation3};
use std::sync::{Arc, Mutex, MutexGuard};

/// The whole simulated world.
#[derive(Debug)]
pub struct Arena {
    /// The robots.
    pub world: World,
    /// The gimbal carrying the camera, shared with the simulated MCU that drives it.
    pub gimbal: Arc<Mutex<SimGimbal>>,
    /// The renderer.
    pub renderer: Renderer,
    /// Static distractor lights (`sim.optics.distractors`).
    pub distractors: Vec<Distractor>,
    /// Calibration boards standing in the arena (`sim.boards`), as placed, with how each is
    /// moved ([`Hand`]).
    pub boards: Vec<(BoardSprite, Hand)>,
    camera_to_gimbal: Isometry3<f64>,
    /// Exposure time, seconds, and sub-exposures per frame (motion blur).
    exposure: (f64, u32),
    exposure_offset_s: f64,
    pinhole: Pinhole,
    lens: Distortion,
}

impl Arena {
    /// An arena as configured, at time 0: rendered through the true camera and mount
    /// (`sim.truth` over `camera.*` and `extrinsics.*`).
    pub fn new(cfg: &Config) -> Self {
        let truth = cfg.sim.truth.applied_to(cfg);
        let cfg = &truth;
        let s = &cfg.sim;
        let renderer = Renderer::with_options(
            Pinhole::from_config(&cfg.camera),
            &RenderOptions::from_config(cfg),
        );
        Arena {
            world: World::new(s),
            exposure_offset_s: s.exposure_offset_ms * 1e-3,
            gimbal: Arc::new(Mutex::new(SimGimbal::from_config(s))),
            distractors: distractors::place(s, renderer.halo()),
            boards: s
                .boards
                .iter()
                .map(|b| {
                    let hand = Hand {
                        swing_rad: b.swing_deg.to_radians(),
                        period_s: b.swing_period_s,
                        travel_m: b.travel_m,
                    };
                    (board_sprite(b), hand)
                })
                .collect(),
            renderer,
            pinhole: Pinhole::from_config(&cfg.camera),
            lens: Distortion::from_coefficients(cfg.camera.distortion),
            camera_to_gimbal: camera_to_gimbal(&cfg.extrinsics),
            exposure: (cfg.camera.exposure_us * 1e-6, s.optics.motion_blur_samples),
        }
    }

    /// The gimbal, locked (a poisoned lock is taken over: the gimbal state stays usable).
    pub fn gimbal(&self) -> MutexGuard<'_, SimGimbal> {
        self.gimbal.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Advances the gimbal to time `t`.
    pub fn advance_to(&mut self, t: f64) {
        self.gimbal().advance_to(t);
    }

    /// Camera pose in the base frame (camera → base) for the current gimbal attitude.
    pub fn camera_to_base(&self) -> Isometry3<f64> {
        let attitude = self.gimbal().attitude();
        Isometry3::from_parts(Translation3::identity(), attitude) * self.camera_to_gimbal
    }

    /// Camera pose in the base frame (camera → base) at time `t` near the gimbal's time.
    pub fn camera_to_base_at(&self, t: f64) -> Isometry3<f64> {
        let attitude = self.gimbal().attitude_at(t);
        Isometry3::from_parts(Translation3::identity(), attitude) * self.camera_to_gimbal
    }

    /// Ground truth of the frame stamped at time `t` (the world and the camera at the true
    /// exposure instant `t + sim.exposure_offset_ms`); `frame_seq`/`captured_ns` left zero.
    pub fn truth(&self, t: f64) -> hawkeye_shared::messages::Truth {
        let t = t + self.exposure_offset_s;
        let world_to_camera = self.camera_to_base_at(t).inverse();
        let mut truth =
            crate::truth::truth_at(&self.world, t, &world_to_camera, &self.pinhole, &self.lens);
        truth.gimbal_attitude = quat_to_wire(&self.gimbal().attitude_at(t));
        truth
    }

    /// Renders the frame stamped at time `t` into a buffer in the configured pixel layout with
    /// rows of `stride` bytes: the world and the gimbal as they are at the true exposure instant
    /// `t + sim.exposure_offset_ms` (the gimbal advanced to it first). With motion blur the frame
    /// averages sub-exposures spread over the exposure time, centred on that instant.
    pub fn render(&mut self, t: f64, buf: &mut [u8], stride: usize) {
        let t = t + self.exposure_offset_s;
        let (exposure_s, samples) = self.exposure;
        let (halo, sticker) = (self.renderer.halo(), self.renderer.sticker());
        if let Some(mut r) = self.world.rune() {
            r.update(t);
        }
        struct Sub {
            world_to_camera: Isometry3<f64>,
            armors: Vec<ArmorSprite>,
            rune: Option<RuneSprite>,
            boards: Vec<BoardSprite>,
        }
        let subs: Vec<Sub> = sub_exposure_times(t, exposure_s, samples)
            .into_iter()
            .map(|ti| {
                self.advance_to(ti);
                Sub {
                    world_to_camera: self.camera_to_base_at(ti).inverse(),
                    armors: self
                        .world
                        .plates(ti)
                        .iter()
                        .map(|p| ArmorSprite::new(p, halo, sticker))
                        .collect(),
                    rune: self.world.rune().map(|r| RuneSprite::new(&r, ti)),
                    boards: self
                        .boards
                        .iter()
                        .map(|&(b, hand)| hand.moved(b, ti))
                        .collect(),
                }
            })
            .collect();
        let lists: Vec<Vec<&dyn PlanarSprite>> = subs
            .iter()
            .map(|s| {
                s.armors
                    .iter()
                    .map(|a| a as &dyn PlanarSprite)
                    .chain(s.rune.iter().map(|r| r as &dyn PlanarSprite))
                    .chain(self.distractors.iter().map(|d| d as &dyn PlanarSprite))
                    .chain(s.boards.iter().map(|b| b as &dyn PlanarSprite))
                    .collect()
            })
            .collect();
        let views: Vec<View<'_>> = subs
            .iter()
            .zip(&lists)
            .map(|(s, sprites)| View {
                world_to_camera: s.world_to_camera,
                sprites,
            })
            .collect();
        self.renderer.render_exposure(buf, stride, &views);
    }
}

/// How a hand moves a board (`[[sim.boards]]` `swing_deg`, `swing_period_s`, `travel_m`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hand {
    /// Largest turn about the board's vertical axis, radians (0.7 times it about the
    /// horizontal one).
    pub swing_rad: f64,
    /// Period of the turn about the vertical axis, seconds.
    pub period_s: f64,
    /// Largest travel of the centre sideways, metres (0.6 times it up and down).
    pub travel_m: f64,
}

impl Hand {
    /// `board` where the hand has it at `t` seconds: turned by [`swung`], its centre carried
    /// sideways (base y) by `travel_m` sin(2π t / 1.3 `period_s`) and up (base z) by 0.6
    /// `travel_m` sin(2π t / 1.9 `period_s`).
    pub fn moved(&self, board: BoardSprite, t: f64) -> BoardSprite {
        let mut b = swung(board, self.swing_rad, self.period_s, t);
        if self.travel_m != 0.0 {
            let w = std::f64::consts::TAU / self.period_s;
            let shift = nalgebra::Vector3::new(
                0.0,
                self.travel_m * (w * t / 1.3).sin(),
                0.6 * self.travel_m * (w * t / 1.9).sin(),
            );
            b.board_to_base.translation.vector += shift;
        }
        b
    }
}

/// `board` as a hand holding it has turned it at `t` seconds: about its vertical axis by
/// `amp` sin(2π t / `period_s`), about its horizontal axis by 0.7 `amp` sin(2π t / 1.6
/// `period_s`), both about its centre (radians; `amp` 0: as placed).
pub fn swung(board: BoardSprite, amp: f64, period_s: f64, t: f64) -> BoardSprite {
    if amp == 0.0 {
        return board;
    }
    let w = std::f64::consts::TAU / period_s;
    let (about_y, about_x) = (amp * (w * t).sin(), 0.7 * amp * (w * t / 1.6).sin());
    let centre = board.center();
    // Board axes: x along a row, y down the rows; turning about them in the board frame.
    let turn = nalgebra::UnitQuaternion::from_euler_angles(about_x, about_y, 0.0);
    let rotation = board.board_to_base.rotation * turn;
    let origin = board.board_to_base.translation.vector;
    let rotated_origin = centre.coords
        + (rotation * board.board_to_base.rotation.inverse()) * (origin - centre.coords);
    BoardSprite {
        board_to_base: Isometry3::from_parts(rotated_origin.into(), rotation),
        ..board
    }
}

/// The sprite of a `[[sim.boards]]` entry: facing the base origin, rows level, rendered with
/// 2 × 2 sub-samples per pixel (a 4 × 4 board would hold the arena's camera below its rate).
pub fn board_sprite(spec: &BoardSpec) -> BoardSprite {
    let layout = match spec.layout {
        BoardPrint::Chessboard => BoardLayout::Chessboard,
        BoardPrint::Circles => BoardLayout::Circles,
        BoardPrint::Acircles => BoardLayout::AsymmetricCircles,
    };
    let [x, y, z] = spec.centre_m;
    BoardSprite {
        samples_per_side: 2,
        ..BoardSprite::facing_origin(
            layout,
            spec.cols,
            spec.rows,
            spec.spacing_mm * 1e-3,
            Point3::new(x, y, z),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::config::Scenario;

    fn frame(cfg: &Config, t: f64) -> (Vec<u8>, hawkeye_shared::messages::Truth) {
        let mut a = Arena::new(cfg);
        let stride = cfg.camera.width as usize * 3;
        let mut buf = vec![0u8; stride * cfg.camera.height as usize];
        a.render(t, &mut buf, stride);
        (buf, a.truth(t))
    }

    #[test]
    fn frames_are_exposed_at_the_configured_offset_from_their_stamp() {
        let mut cfg = Config::default();
        cfg.sim.scenario = Scenario::Translate;
        cfg.sim.translate_speed_m_s = 2.0;
        let (late, late_truth) = {
            let mut c = cfg.clone();
            c.sim.exposure_offset_ms = 8.0;
            frame(&c, 0.5)
        };
        let (same, same_truth) = frame(&cfg, 0.508);
        let (stamp, _) = frame(&cfg, 0.5);
        assert!(
            late == same,
            "offset frame equals the frame at stamp + offset"
        );
        assert!(late != stamp, "the robot moved in 8 ms");
        assert_eq!(
            late_truth.plates[0].corners_px,
            same_truth.plates[0].corners_px
        );
        assert!((late_truth.exposure_time_s - 0.508).abs() < 1e-12);
    }

    #[test]
    fn the_arena_renders_through_sim_truth_not_the_believed_camera_and_mount() {
        let cfg: Config = Config::from_toml_str(
            "[sim]\nscenario = \"static\"\n[sim.truth]\nfx = 1812.0\ncy = 533.0\nrotation_rpy_deg = [0.0, 1.0, 0.0]\n",
            "truth.toml",
        )
        .unwrap();
        let believed = Config::default();
        let (truth, _) = frame(&cfg, 0.2);
        let (belief, _) = frame(&believed, 0.2);
        assert!(
            truth != belief,
            "a pitched mount and another camera see another image"
        );
        let mut by_hand = believed.clone();
        by_hand.camera.fx = 1812.0;
        by_hand.camera.cy = 533.0;
        by_hand.extrinsics.rotation_rpy_deg = [0.0, 1.0, 0.0];
        let (same, _) = frame(&by_hand, 0.2);
        assert!(
            truth == same,
            "sim.truth renders as that camera and mount would"
        );
        let arena = Arena::new(&cfg);
        assert_eq!(arena.pinhole.fx, 1812.0);
        assert_eq!(arena.pinhole.fy, believed.camera.fy);
        let e = Config::from_toml_str("[sim.truth]\nfocal = 1.0\n", "bad.toml").unwrap_err();
        assert!(format!("{e:#}").contains("focal"), "{e:#}");
        let e = Config::from_toml_str("[sim.truth]\nfx = -3.0\n", "bad.toml").unwrap_err();
        assert!(format!("{e:#}").contains("sim.truth.fx"), "{e:#}");
    }

    #[test]
    fn a_board_of_sim_boards_stands_where_it_is_placed() {
        let toml = "[sim]\ninitial_yaw_deg = 0.0\ninitial_pitch_deg = 0.0\nlateral_m = 2.0\n\
                    [sim.optics]\nnoise_sd = 0.0\nshot_noise = 0.0\ndistractors = 0\n\
                    [[sim.boards]]\nlayout = \"chessboard\"\ncols = 9\nrows = 6\n\
                    spacing_mm = 30.0\ncentre_m = [1.6, 0.0, 0.0]\n";
        let cfg = Config::from_toml_str(toml, "board.toml").unwrap();
        let (buf, _) = frame(&cfg, 0.1);
        let (cx, cy) = (cfg.camera.cx as usize, cfg.camera.cy as usize);
        // Grey levels in a window around a pixel, stepping 3 px (BGR8, the green channel).
        let levels = |u: usize, v: usize, r: usize| -> Vec<u8> {
            let mut out = Vec::new();
            for y in (v - r..v + r).step_by(3) {
                for x in (u - r..u + r).step_by(3) {
                    out.push(buf[y * 1440 * 3 + x * 3 + 1]);
                }
            }
            out
        };
        // The board's 8 × 5 squares of 30 mm at 1.6 m span about ±200 px × ±120 px around the
        // principal point; its centre is a corner between black and white squares.
        let centre = levels(cx, cy, 40);
        assert!(centre.iter().any(|&g| g > 180) && centre.iter().any(|&g| g < 60));
        let beyond = levels(cx + 400, cy, 40);
        assert!(
            beyond.iter().all(|&g| g < 60),
            "the background beyond the board"
        );
        let e = Config::from_toml_str("[[sim.boards]]\ncols = 1\n", "bad.toml").unwrap_err();
        assert!(format!("{e:#}").contains("sim.boards[0].cols"), "{e:#}");
        let e =
            Config::from_toml_str("[[sim.boards]]\nlayout = \"hex\"\n", "bad.toml").unwrap_err();
        assert!(format!("{e:#}").contains("layout"), "{e:#}");
    }

    #[test]
    fn a_swinging_board_turns_about_its_centre_by_its_amplitude() {
        let spec = BoardSpec {
            swing_deg: 30.0,
            swing_period_s: 4.0,
            ..BoardSpec::default()
        };
        let b = board_sprite(&spec);
        let amp = spec.swing_deg.to_radians();
        assert_eq!(swung(b, 0.0, 4.0, 1.0), b, "no swing: as placed");
        for t in [0.0, 0.7, 1.0, 2.9] {
            let s = swung(b, amp, 4.0, t);
            assert!((s.center() - b.center()).norm() < 1e-12, "t {t}");
        }
        // A quarter period: 30° about the vertical axis (and 0.7 × 30° × sin(π/3.2) about the
        // horizontal one).
        let s = swung(b, amp, 4.0, 1.0);
        let tilt = b.board_to_base.rotation.angle_to(&s.board_to_base.rotation);
        let about_x = 0.7 * amp * (std::f64::consts::FRAC_PI_2 / 1.6).sin();
        // The angle of Ry(a) Rx(b): its trace is cos a + cos b + cos a cos b.
        let (ca, cb) = (amp.cos(), about_x.cos());
        let expected = ((ca + cb + ca * cb - 1.0) / 2.0).acos();
        assert!((tilt - expected).abs() < 1e-9, "{tilt} vs {expected}");
    }

    #[test]
    fn the_rune_is_drawn_with_its_active_target_lit() {
        let mut cfg = Config::default();
        cfg.sim.rune = hawkeye_shared::config::RuneMode::Big;
        cfg.sim.optics.noise_sd = 0.0;
        cfg.sim.optics.shot_noise = 0.0;
        cfg.sim.optics.distractors = 0;
        // Look up at the rune centre (7 m ahead, 1 m up).
        cfg.sim.initial_yaw_deg = 0.0;
        cfg.sim.initial_pitch_deg = (1.0f64 / 7.0).atan().to_degrees();
        let (buf, truth) = frame(&cfg, 0.3);
        let stride = 1440 * 3;
        let active = truth.rune_active as usize;
        assert!(active < 5);
        // The lit ring lies 0.12–0.15 m from the target centre: ~31–39 px at 7 m. Sample a
        // circle of 35 px around each target: the active one is lit in our own colour (blue
        // when the enemy is red), the others are dark.
        let lit_fraction = |k: usize| {
            let [u, v] = truth.rune_targets_px[k];
            let mut lit = 0;
            for i in 0..72 {
                let a = i as f64 * 5f64.to_radians();
                let x = (u as f64 + 35.0 * a.cos()).round() as usize;
                let y = (v as f64 + 35.0 * a.sin()).round() as usize;
                let px = &buf[y * stride + x * 3..][..3];
                lit += (px[0] > 150 && px[0] > px[2] + 40) as usize;
            }
            lit as f64 / 72.0
        };
        assert!(lit_fraction(active) > 0.8, "{}", lit_fraction(active));
        for k in (0..5).filter(|k| *k != active) {
            assert!(lit_fraction(k) < 0.1, "arm {k}: {}", lit_fraction(k));
        }
    }
}
