//! `hawkeye bench calibrate`: camera and hand-eye calibration against the arena's truth.
//!
//! The arena gets a *true* camera (intrinsics, lens distortion) and a *true* camera → gimbal
//! mount that differ from what the configuration believes ([`truth_config`]). Everything below
//! goes through the arena as a robot would:
//!
//! 1. **Intrinsics.** A 9 × 6 chessboard (30 mm squares, [`hawkeye_sim::board`]) is placed at
//!    15 poses 0.75–1.1 m in front of the still camera and painted by the arena's renderer
//!    through the true camera (its noise on); `hawkeye_calibrate::calibrate` solves the views.
//! 2. **Hand-eye.** An 11 × 8 chessboard (40 mm squares) stands fixed 1.6 m ahead (the design
//!    document's set-up). The gimbal is commanded over AimCommands through a 5 × 5 grid of
//!    stations (yaw ±12°, pitch ±8°, serpentine) on the simulated MCU, which moves it and
//!    reports its attitude with the arena's IMU noise, bias and drift. At each station, once
//!    settled, the frame is rendered at the true attitude, the board found and its pose solved
//!    (PnP) with the *calibrated* intrinsics, and paired with the MCU's reported attitude.
//!    `hawkeye_calibrate::hand_eye` solves all five methods.
//! 3. **Validation.** The same fixed board, 20 more attitudes drawn at random in the same
//!    range, the best method's mount: the board's spread in the base frame.
//!
//! Errors are against the truth. For the mount, the truth is the true mount with the IMU's
//! constant pitch bias folded in (`Ry(bias) · X`): the reported attitude is `Rz(b_yaw) · R ·
//! Ry(−b_pitch)`, so a yaw bias only turns the base frame, while the pitch bias sits between
//! the gimbal and the camera, and the aim needs it there (the MCU servos on the same biased
//! IMU). The IMU's yaw drift is not folded in: it corrupts the pairs as it would on a robot.
//!
//! Not measured yet (null in the report): the camera-to-IMU time offset (the stations are
//! still, so the offset does not enter; `hawkeye calibrate timing` is still to come) and the
//! translate-4 m hit rates before and after calibrating and with the truth.

use anyhow::{bail, Context, Result};
use hawkeye_calibrate::board::{self, BoardKind, GrayImage, Pattern};
use hawkeye_calibrate::hand_eye::{self, HandEyeOptions, Pair};
use hawkeye_calibrate::solve::Intrinsics;
use hawkeye_calibrate::validate::{self, ValidateOptions};
use hawkeye_calibrate::{calibrate, pose, synth, Options, View};
use hawkeye_shared::frames::{camera_to_gimbal, quat_from_wire};
use hawkeye_shared::protocol::{AimCommandPacket, Frame, FrameParser};
use hawkeye_shared::rng::SplitMix64;
use hawkeye_shared::Config;
use hawkeye_sim::board::ChessboardSprite;
use hawkeye_sim::camera::Pinhole;
use hawkeye_sim::gimbal::SimGimbal;
use hawkeye_sim::mcu::SimMcu;
use hawkeye_sim::render::{PlanarSprite, RenderOptions, Renderer};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;
use std::sync::{Arc, Mutex};

/// How `bench calibrate` runs.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrateBenchOptions {
    /// Seed of the MCU's IMU noise and of the validation attitudes.
    pub seed: u64,
    /// Write every rendered view there as PNG, in `intrinsics/`, `hand-eye/` and `validate/`,
    /// each with `attitudes.csv` (name, the MCU's reported quaternion w x y z, rad/s): the
    /// offline input of `hawkeye calibrate camera / hand-eye / validate`.
    pub dump: Option<std::path::PathBuf>,
}

/// The intrinsics against the truth.
#[derive(Debug, Clone, Serialize)]
pub struct IntrinsicsReport {
    /// Views used (board found, not dropped).
    pub views: usize,
    /// RMS reprojection error, pixels.
    pub rms_px: f64,
    /// Mean reprojection error per point, pixels.
    pub mean_px: f64,
    /// (fx − true fx) / true fx, percent.
    pub fx_err_pct: f64,
    /// (fy − true fy) / true fy, percent.
    pub fy_err_pct: f64,
    /// cx − true cx, pixels.
    pub cx_err_px: f64,
    /// cy − true cy, pixels.
    pub cy_err_px: f64,
}

/// One hand-eye method against the truth.
#[derive(Debug, Clone, Serialize)]
pub struct MethodError {
    /// The method (`tsai`, `park`, `horaud`, `andreff`, `daniilidis`).
    pub method: String,
    /// Angle between the solved and the true mount rotation, degrees.
    pub rot_err_deg: f64,
    /// Distance between the solved and the true camera position in the gimbal frame, mm.
    pub trans_err_mm: f64,
}

/// The `bench calibrate --json` object.
#[derive(Debug, Clone, Serialize)]
pub struct CalibrateBenchReport {
    /// Intrinsics.
    pub intrinsics: IntrinsicsReport,
    /// Each method that solved.
    pub hand_eye: Vec<MethodError>,
    /// The method with the smallest held-back residual (what `calibrate hand-eye` writes).
    pub best_method: String,
    /// p95 spread of the fixed board's position in the base frame with the best mount, mm.
    pub validate_spread_mm_p95: f64,
    /// Camera-to-IMU time offset error, ms: not measured yet (null).
    pub time_offset_err_ms: Option<f64>,
    /// Translate-4 m hit rate with the believed config: not measured yet (null).
    pub aim_before: Option<f64>,
    /// ... after calibrating: not measured yet (null).
    pub aim_after: Option<f64>,
    /// ... with the true values: not measured yet (null).
    pub aim_true: Option<f64>,
}

/// The arena's truth for `believed`: the camera 0.6–0.7 % longer in focal length, its
/// principal point 7 px right and 6 px up, a barrel lens (k1 −0.11, k2 0.08) and a mount 1°
/// (0.3°, 0.8°, −0.5°) and 10 mm (+7, −6, +4 mm) off what `believed` says.
pub fn truth_config(believed: &Config) -> Config {
    let mut t = believed.clone();
    let c = &mut t.camera;
    c.fx = believed.camera.fx * 1.0068;
    c.fy = believed.camera.fy * 1.0061;
    c.cx = believed.camera.cx + 7.3;
    c.cy = believed.camera.cy - 6.2;
    c.distortion = [-0.11, 0.08, 0.0005, -0.0003, 0.0];
    let e = &mut t.extrinsics;
    let [r, p, y] = believed.extrinsics.rotation_rpy_deg;
    e.rotation_rpy_deg = [r + 0.3, p + 0.8, y - 0.5];
    let [x, yy, z] = believed.extrinsics.translation_m;
    e.translation_m = [x + 0.007, yy - 0.006, z + 0.004];
    t
}

/// The arena's camera on its gimbal, driven through the simulated MCU.
struct Rig {
    renderer: Renderer,
    mcu: SimMcu,
    gimbal: Arc<Mutex<SimGimbal>>,
    camera_to_gimbal: Isometry3<f64>,
    exposure_offset_s: f64,
    parser: FrameParser,
    t: f64,
    size: (u32, u32),
    dump_root: Option<std::path::PathBuf>,
    dump: Option<std::path::PathBuf>,
    /// The frame buffer, kept: the renderer repaints only what changed in a buffer it knows.
    buf: Vec<u8>,
    /// Lines of `attitudes.csv`.
    csv: String,
}

/// One capture: the image and what the MCU reported at its stamp.
struct Capture {
    name: String,
    image: GrayImage,
    /// Reported attitude (gimbal → base).
    attitude: UnitQuaternion<f64>,
    /// Reported angular rate, rad/s.
    rate: f64,
}

/// Seconds the gimbal is given to settle at a station.
const SETTLE_S: f64 = 0.5;

impl Rig {
    fn new(truth: &Config, seed: u64, dump: Option<std::path::PathBuf>) -> Self {
        let cam = Pinhole::from_config(&truth.camera);
        let gimbal = Arc::new(Mutex::new(SimGimbal::from_config(&truth.sim)));
        Rig {
            renderer: Renderer::with_options(cam, &RenderOptions::from_config(truth)),
            mcu: SimMcu::new(truth, gimbal.clone(), seed),
            gimbal,
            camera_to_gimbal: camera_to_gimbal(&truth.extrinsics),
            exposure_offset_s: truth.sim.exposure_offset_ms * 1e-3,
            parser: FrameParser::new(),
            t: 0.0,
            size: (truth.camera.width, truth.camera.height),
            dump_root: dump,
            dump: None,
            buf: Vec::new(),
            csv: "name,qw,qx,qy,qz,rate_rad_s\n".into(),
        }
    }

    /// Commands the gimbal to (yaw, pitch) in degrees over an AimCommand, lets it settle, and
    /// captures `board`.
    fn capture(
        &mut self,
        name: String,
        yaw_deg: f64,
        pitch_deg: f64,
        board: &ChessboardSprite,
    ) -> Result<Capture> {
        let cmd = AimCommandPacket {
            yaw: yaw_deg.to_radians() as f32,
            pitch: pitch_deg.to_radians() as f32,
            ..AimCommandPacket::default()
        };
        let mut bytes = Vec::new();
        cmd.encode_into(0, &mut bytes);
        self.mcu.receive(&bytes, self.t);
        self.t += SETTLE_S;
        let mut state = Vec::new();
        self.mcu.state_frame(self.t, &mut state);
        self.parser.push(&state);
        let Some(Frame::GimbalState { packet, .. }) = self.parser.next_frame() else {
            bail!("the simulated MCU sent no GimbalState");
        };
        let attitude = quat_from_wire([packet.q_w, packet.q_x, packet.q_y, packet.q_z])
            .context("the simulated MCU sent a bad quaternion")?;
        let rate = f64::from(packet.yaw_rate).hypot(f64::from(packet.pitch_rate));
        let exposed = self.t + self.exposure_offset_s;
        let true_att = {
            let mut g = self.gimbal.lock().unwrap_or_else(|e| e.into_inner());
            g.advance_to(exposed);
            g.attitude_at(exposed)
        };
        let world_to_camera = (Isometry3::from_parts(Translation3::identity(), true_att)
            * self.camera_to_gimbal)
            .inverse();
        let (w, h) = self.size;
        let stride = w as usize * 3;
        self.buf.resize(stride * h as usize, 0);
        let sprites: [&dyn PlanarSprite; 1] = [board];
        self.renderer
            .render_sprites(&mut self.buf, stride, &world_to_camera, &sprites);
        let image = GrayImage::from_bgr(w, h, &self.buf);
        if let Some(dir) = &self.dump {
            let path = dir.join(format!("{name}.png"));
            synth::save_png(&image, &path)
                .with_context(|| format!("writing {}", path.display()))?;
            let q = attitude.coords;
            self.csv += &format!("{name}.png,{},{},{},{},{rate}\n", q.w, q.x, q.y, q.z);
            let csv = dir.join("attitudes.csv");
            std::fs::write(&csv, &self.csv)
                .with_context(|| format!("writing {}", csv.display()))?;
        }
        Ok(Capture {
            name,
            image,
            attitude,
            rate,
        })
    }

    /// Dumps the views that follow into `sub` of the dump folder, with their own
    /// `attitudes.csv`.
    fn dump_into(&mut self, sub: &str) -> Result<()> {
        self.dump = self.dump_root.as_ref().map(|d| d.join(sub));
        self.csv = "name,qw,qx,qy,qz,rate_rad_s\n".into();
        if let Some(d) = &self.dump {
            std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
        }
        Ok(())
    }

    /// The true camera → base at the current attitude.
    fn camera_to_base(&self) -> Isometry3<f64> {
        let g = self.gimbal.lock().unwrap_or_else(|e| e.into_inner());
        Isometry3::from_parts(Translation3::identity(), g.attitude_at(self.t))
            * self.camera_to_gimbal
    }
}

/// Runs the bench with `believed` as the robot's configuration.
pub fn run(believed: &Config, options: &CalibrateBenchOptions) -> Result<CalibrateBenchReport> {
    let truth = truth_config(believed);
    let mut rig = Rig::new(&truth, options.seed, options.dump.clone());
    let (intrinsics, cam) = intrinsics(&mut rig, &truth)?;
    let pattern = Pattern {
        kind: BoardKind::Chessboard,
        cols: 11,
        rows: 8,
        square_m: 0.04,
    };
    let board = ChessboardSprite::facing_origin(11, 8, 0.04, Point3::new(1.6, 0.0, 0.03));
    let mut stations = Vec::new();
    for (i, yaw) in [-12.0, -6.0, 0.0, 6.0, 12.0].into_iter().enumerate() {
        let mut pitches = vec![-8.0, -4.0, 0.0, 4.0, 8.0];
        if i % 2 == 1 {
            pitches.reverse();
        }
        stations.extend(pitches.into_iter().map(|p| (yaw, p)));
    }
    rig.dump_into("hand-eye")?;
    let sweep = pairs(&mut rig, "sweep", &stations, &board, &pattern, &cam)?;
    let he = hand_eye::calibrate(&sweep, &HandEyeOptions::default())?;
    let (b_yaw, b_pitch) = rig.mcu.imu_bias(0.0);
    tracing::info!(
        "IMU bias yaw {:.3}° pitch {:.3}° (pitch folded into the true mount)",
        b_yaw.to_degrees(),
        b_pitch.to_degrees()
    );
    let true_mount = Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), b_pitch),
    ) * camera_to_gimbal(&truth.extrinsics);
    let hand_eye: Vec<MethodError> = he
        .methods
        .iter()
        .map(|m| MethodError {
            method: m.method.name().to_string(),
            rot_err_deg: m
                .camera_to_gimbal
                .rotation
                .angle_to(&true_mount.rotation)
                .to_degrees(),
            trans_err_mm: (m.camera_to_gimbal.translation.vector - true_mount.translation.vector)
                .norm()
                * 1e3,
        })
        .collect();
    let mut rng = SplitMix64(options.seed ^ 0x5A11_DA7E);
    let shaken: Vec<(f64, f64)> = (0..20)
        .map(|_| (rng.range(-12.0, 12.0), rng.range(-8.0, 8.0)))
        .collect();
    rig.dump_into("validate")?;
    let views = pairs(&mut rig, "shake", &shaken, &board, &pattern, &cam)?;
    let v = validate::validate(
        &he.best().camera_to_gimbal,
        &views,
        &ValidateOptions::default(),
    )?;
    tracing::info!("validation: {v:?}");
    Ok(CalibrateBenchReport {
        intrinsics,
        hand_eye,
        best_method: he.best.name().to_string(),
        validate_spread_mm_p95: v.position_p95_mm,
        time_offset_err_ms: None,
        aim_before: None,
        aim_after: None,
        aim_true: None,
    })
}

/// Step 1: the board at 15 poses before the still camera, calibrated, compared with the truth.
fn intrinsics(rig: &mut Rig, truth: &Config) -> Result<(IntrinsicsReport, Intrinsics)> {
    let pattern = Pattern {
        kind: BoardKind::Chessboard,
        cols: 9,
        rows: 6,
        square_m: 0.03,
    };
    rig.dump_into("intrinsics")?;
    let mut views = Vec::new();
    for (i, (r, t)) in synth::standard_poses(&pattern).into_iter().enumerate() {
        // The synthetic poses suit fx ≈ 1000 px at 1024 × 768: for this narrower field the
        // board's centre goes 1.5 × further away and 1.2 × further off the axis.
        let rot =
            nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_fn(|a, b| r[a][b]));
        let half = Vector3::new(
            f64::from(pattern.cols - 1) * pattern.square_m / 2.0,
            f64::from(pattern.rows - 1) * pattern.square_m / 2.0,
            0.0,
        );
        let centre = Vector3::new(t[0], t[1], t[2]) + rot * half;
        let centre = Vector3::new(centre.x * 1.2, centre.y * 1.2, centre.z * 1.5);
        let board_to_camera = Isometry3::from_parts(
            Translation3::from(centre - rot * half),
            UnitQuaternion::from_rotation_matrix(&rot),
        );
        let board_to_base = rig.camera_to_base() * board_to_camera;
        let sprite = ChessboardSprite {
            cols: pattern.cols,
            rows: pattern.rows,
            square_m: pattern.square_m,
            board_to_base,
        };
        let (yaw, pitch) = (truth.sim.initial_yaw_deg, truth.sim.initial_pitch_deg);
        let c = rig.capture(format!("intrinsics-{i:02}"), yaw, pitch, &sprite)?;
        views.push(View {
            name: c.name,
            image: c.image,
        });
    }
    let cal = calibrate(&views, &Options::new(pattern))?;
    let s = &cal.solution;
    let k = &s.intrinsics;
    let c = &truth.camera;
    tracing::info!(
        "intrinsics: {k:?}, true fx {} fy {} cx {} cy {} dist {:?}",
        c.fx,
        c.fy,
        c.cx,
        c.cy,
        c.distortion
    );
    Ok((
        IntrinsicsReport {
            views: s.views.iter().filter(|v| !v.dropped).count(),
            rms_px: s.rms_px,
            mean_px: s.mean_px,
            fx_err_pct: 100.0 * (k.fx - c.fx) / c.fx,
            fy_err_pct: 100.0 * (k.fy - c.fy) / c.fy,
            cx_err_px: k.cx - c.cx,
            cy_err_px: k.cy - c.cy,
        },
        k.clone(),
    ))
}

/// Captures `board` at each station (yaw, pitch in degrees) and pairs the MCU's attitude with
/// the board's PnP pose through `cam`; a station where the board is not found is skipped.
fn pairs(
    rig: &mut Rig,
    tag: &str,
    stations: &[(f64, f64)],
    board: &ChessboardSprite,
    pattern: &Pattern,
    cam: &Intrinsics,
) -> Result<Vec<Pair>> {
    let mut out = Vec::new();
    for (i, &(yaw, pitch)) in stations.iter().enumerate() {
        let c = rig.capture(format!("{tag}-{i:02}"), yaw, pitch, board)?;
        let Some(points) = board::find(&c.image, pattern)? else {
            tracing::warn!(
                "{}: board not found at yaw {yaw:.1}° pitch {pitch:.1}°",
                c.name
            );
            continue;
        };
        let (board_to_camera, rms) = pose::board_pose(&points, pattern, cam)?;
        out.push(Pair {
            name: c.name,
            gimbal_to_base: Isometry3::from_parts(Translation3::identity(), c.attitude),
            board_to_camera,
            rate_rad_s: Some(c.rate),
            reproj_rms_px: Some(rms),
        });
    }
    if out.len() < stations.len() / 2 {
        bail!(
            "bench calibrate: the board was found at only {} of {} {tag} stations",
            out.len(),
            stations.len()
        );
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_sim::camera::Distortion;

    /// The board corners the arena paints are where the true camera projects them (the
    /// ground truth of the whole bench): found corners against the true projection, pixels.
    /// Noise off. What is left, about ±0.2 px varying from corner to corner, is the renderer's
    /// 2 × 2 supersampling of the square edges (and the detector): it bounds how well the bench
    /// can measure a calibration.
    fn corner_errors(centre_n: (f64, f64), tilt_deg: (f64, f64)) -> Vec<f64> {
        let mut truth = truth_config(&Config::default());
        truth.sim.optics.noise_sd = 0.0;
        truth.sim.optics.shot_noise = 0.0;
        let mut rig = Rig::new(&truth, 1, None);
        let pattern = Pattern {
            kind: BoardKind::Chessboard,
            cols: 9,
            rows: 6,
            square_m: 0.03,
        };
        let half = Vector3::new(0.12, 0.075, 0.0);
        let r = synth::rotation(tilt_deg.0.to_radians(), tilt_deg.1.to_radians(), 0.0);
        let rot =
            nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_fn(|a, b| r[a][b]));
        let z = 0.9;
        let centre = Vector3::new(centre_n.0 * z, centre_n.1 * z, z);
        let (yaw, pitch) = (truth.sim.initial_yaw_deg, truth.sim.initial_pitch_deg);
        // Settle at the station first, so the board is placed from where the camera is.
        let probe = ChessboardSprite::facing_origin(9, 6, 0.03, Point3::new(5.0, 0.0, 0.0));
        rig.capture("settle".into(), yaw, pitch, &probe).unwrap();
        let b2c = Isometry3::from_parts(
            Translation3::from(centre - rot * half),
            UnitQuaternion::from_rotation_matrix(&rot),
        );
        let sprite = ChessboardSprite {
            cols: 9,
            rows: 6,
            square_m: 0.03,
            board_to_base: rig.camera_to_base() * b2c,
        };
        let c = rig.capture("view".into(), yaw, pitch, &sprite).unwrap();
        // The camera as it was at the exposure.
        let cam_to_base = rig.camera_to_base();
        let found = board::find(&c.image, &pattern)
            .unwrap()
            .expect("board found");
        let pinhole = Pinhole::from_config(&truth.camera);
        let lens = Distortion::from_coefficients(truth.camera.distortion);
        // The board's 180° symmetry: the detector may number the corners from either end.
        let errors = |found: &[[f32; 2]]| -> Vec<f64> {
            pattern
                .object_points()
                .iter()
                .zip(found)
                .map(|(o, f)| {
                    let p_base = sprite.board_to_base
                        * Point3::new(f64::from(o[0]), f64::from(o[1]), f64::from(o[2]));
                    let p_cam = cam_to_base.inverse() * p_base;
                    let [u, v] = pinhole.project_distorted(&lens, &p_cam).unwrap();
                    (f64::from(f[0]) - u).hypot(f64::from(f[1]) - v)
                })
                .collect()
        };
        let reversed: Vec<[f32; 2]> = found.iter().rev().copied().collect();
        let (a, b) = (errors(&found), errors(&reversed));
        if a.iter().sum::<f64>() <= b.iter().sum::<f64>() {
            a
        } else {
            b
        }
    }

    #[test]
    fn the_arena_paints_board_corners_where_the_true_camera_projects_them() {
        for (centre, tilt) in [((0.0, 0.0), (0.0, 0.0)), ((0.25, 0.16), (16.0, -25.0))] {
            let e = corner_errors(centre, tilt);
            let max = e.iter().copied().fold(0.0, f64::max);
            let mean = e.iter().sum::<f64>() / e.len() as f64;
            eprintln!(
                "centre {centre:?} tilt {tilt:?}: corner error mean {mean:.3} px, max {max:.3} px"
            );
            assert!(
                mean < 0.25,
                "centre {centre:?}: corners off by {mean} px on average"
            );
            assert!(
                max < 0.5,
                "centre {centre:?}: corners off by up to {max} px"
            );
        }
    }
}
