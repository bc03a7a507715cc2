//! `hawkeye bench calibrate`: camera and hand-eye calibration against the arena's truth.
//!
//! The arena gets a *true* camera (intrinsics, lens distortion) and a *true* camera → gimbal
//! mount that differ from what the configuration believes ([`truth_config`]). Everything below
//! goes through the arena as a robot would:
//!
//! 1. **Intrinsics.** A 9 × 6 chessboard (30 mm squares, [`hawkeye_sim::board`]) is placed
//!    0.5–1 m in front of the still camera at the 43 poses a calibration guide asks for (a
//!    grid of positions reaching the image's edges at two distances, tilted 30–40°, and a few
//!    square on: [`intrinsics_poses`]) and painted by the arena's renderer through the true camera (its
//!    noise on); `hawkeye_calibrate::calibrate` solves the views.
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
//! 4. **Timing.** The arena's frames are exposed `sim.exposure_offset_ms` after their stamps,
//!    4 ms more than the believed `serial.camera_to_imu_delay_ms`. The gimbal is swept
//!    continuously (yaw 10° at 0.9 Hz, pitch 6° at 1.3 Hz, commanded over AimCommands every
//!    2 ms with their velocity feed-forward) before the same fixed board; frames are rendered
//!    at 50 fps for 3 s at their true exposure instants, the MCU's GimbalState stream is
//!    kept at its rate (stamped with the instant each sample describes: the bench's clock
//!    mapping is exact), and `hawkeye_calibrate::timing` estimates the delay through the
//!    calibrated camera and the best hand-eye mount.
//! 5. **Aim.** The translate-4 m scenario in the closed loop (the real pipeline, through the
//!    [`PipelineRunner`]), the arena rendering through the truth (`sim.truth`,
//!    `sim.exposure_offset_ms`) while the pipeline believes, in turn: the config as given
//!    (`aim_before`), the calibration written into it by `hawkeye_calibrate::config_write`
//!    (`aim_after`), and the truth itself (`aim_true`, the mount with the IMU's pitch bias
//!    folded in as above). The hit rates are fractions of the shots fired. With the aim runs
//!    on, steps 2–4 run with the scenario's IMU (noise, bias, drift, rate), as a robot is
//!    calibrated with the IMU it aims with.

use crate::PipelineRunner;
use anyhow::{bail, Context, Result};
use hawkeye_calibrate::board::{self, BoardKind, GrayImage, Pattern};
use hawkeye_calibrate::hand_eye::{self, HandEyeOptions, Pair};
use hawkeye_calibrate::solve::Intrinsics;
use hawkeye_calibrate::timing::{self, ImuSample, ImuTrack, TimingOptions};
use hawkeye_calibrate::validate::{self, ValidateOptions};
use hawkeye_calibrate::{calibrate, config_write, pose, synth, Options, View};
use hawkeye_shared::config::{ExtrinsicsConfig, PredictorMode, SimTruth};
use hawkeye_shared::frames::{camera_to_gimbal, quat_from_wire};
use hawkeye_shared::protocol::{AimCommandPacket, Frame, FrameParser};
use hawkeye_shared::rng::SplitMix64;
use hawkeye_shared::Config;
use hawkeye_sim::board::{BoardLayout, BoardSprite};
use hawkeye_sim::camera::Pinhole;
use hawkeye_sim::gimbal::SimGimbal;
use hawkeye_sim::mcu::SimMcu;
use hawkeye_sim::render::{
    sub_exposure_times, PlanarSprite, RenderOptions, Renderer, View as RenderView,
};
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
    /// offline input of `hawkeye calibrate camera / hand-eye / validate`; and the timing
    /// sweep in `timing/` with `frames.csv` (name, capture stamp s) and `imu.csv` (stamp s,
    /// the MCU's quaternion w x y z at its rate), the input of `hawkeye calibrate timing`.
    pub dump: Option<std::path::PathBuf>,
    /// Shots in each of the three closed-loop runs (0: no aim runs, their rates null).
    pub aim_shots: u64,
    /// The scenario of the aim runs (a name under `config/scenarios` or a `.toml` path).
    pub aim_scenario: String,
    /// What the boards are ([`boards`] gives their sizes).
    pub board: BoardKind,
    /// How the arena's camera exposes its frames.
    pub shutter: Shutter,
}

/// How the arena's camera exposes a frame in the bench: its rows read out over `readout_ms`
/// (a rolling shutter: row `y` of `h` is exposed `((y + 0.5) / h − 0.5) · readout` after the
/// frame's instant, so the middle row is at it; 0: a global shutter), each row open for
/// `camera.exposure_us` and rendered as `blur_samples` sub-exposures spread over it (motion
/// blur; 1: none). Defaults: a global shutter, no blur (the figures in the docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Shutter {
    /// Sub-exposures per frame (1: none).
    pub blur_samples: u32,
    /// Readout time from the first row to the last, ms (0: global shutter).
    pub readout_ms: f64,
    /// The exposure each row is open for, ms (`camera.exposure_us` of the truth; filled by
    /// [`run`]).
    pub exposure_ms: f64,
}

impl Default for Shutter {
    fn default() -> Self {
        Shutter {
            blur_samples: 1,
            readout_ms: 0.0,
            exposure_ms: 0.0,
        }
    }
}

/// Row bands a rolling shutter is rendered in (each band at its own instant).
const ROLLING_BANDS: u32 = 16;
/// A gimbal turning slower than this, rad/s, is at rest for the shutter: over a 30 ms window it
/// turns 3 µrad, 0.005 px at fx 1800.
const STILL_RAD_S: f64 = 1e-4;

impl Shutter {
    /// How far beyond the frame's instant its last sub-exposure reaches, seconds.
    fn half_window_s(&self) -> f64 {
        let blur = if self.blur_samples > 1 {
            self.exposure_ms
        } else {
            0.0
        };
        0.5e-3 * (blur + self.readout_ms)
    }
}

/// The two boards of a kind, as a team would print them: the intrinsics board held before the
/// camera (about 24 × 15 cm of points) and the fixed hand-eye board at 1.6 m (about 40 × 28 cm).
/// Asymmetric grids have an odd number of rows, so that the grid turned by 180° is no other
/// layout of the same points.
pub fn boards(kind: BoardKind) -> (Pattern, Pattern) {
    let p = |cols, rows, square_m| Pattern {
        kind,
        cols,
        rows,
        square_m,
    };
    match kind {
        BoardKind::Chessboard | BoardKind::Circles => (p(9, 6, 0.03), p(11, 8, 0.04)),
        BoardKind::AsymmetricCircles => (p(6, 9, 0.022), p(7, 11, 0.03)),
    }
}

/// `pattern` printed and placed at `board_to_base`.
fn sprite(pattern: &Pattern, board_to_base: Isometry3<f64>) -> BoardSprite {
    BoardSprite {
        layout: layout_of(pattern.kind),
        cols: pattern.cols,
        rows: pattern.rows,
        spacing_m: pattern.square_m,
        board_to_base,
        samples_per_side: hawkeye_sim::board::BOARD_SAMPLES_PER_SIDE,
    }
}

/// `pattern` printed, its centre at `centre` (base frame, metres), facing the robot squarely.
fn facing_origin(pattern: &Pattern, centre: Point3<f64>) -> BoardSprite {
    BoardSprite::facing_origin(
        layout_of(pattern.kind),
        pattern.cols,
        pattern.rows,
        pattern.square_m,
        centre,
    )
}

fn layout_of(kind: BoardKind) -> BoardLayout {
    match kind {
        BoardKind::Chessboard => BoardLayout::Chessboard,
        BoardKind::Circles => BoardLayout::Circles,
        BoardKind::AsymmetricCircles => BoardLayout::AsymmetricCircles,
    }
}

/// The timing against the truth.
#[derive(Debug, Clone, Serialize)]
pub struct TimingReport {
    /// The estimate written, ms.
    pub delay_ms: f64,
    /// The cross-correlation's estimate, ms.
    pub xcorr_delay_ms: f64,
    /// The truth (`sim.exposure_offset_ms`), ms.
    pub true_delay_ms: f64,
    /// What the config believed, ms.
    pub believed_delay_ms: f64,
    /// Views used.
    pub views: usize,
    /// Fixed-board spread p95 at the believed delay, mm.
    pub spread_mm_p95_before: f64,
    /// ... at the estimate, mm.
    pub spread_mm_p95_after: f64,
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
    /// One standard deviation of cx and cy as the solve estimates it, pixels.
    pub cx_std_px: f64,
    /// One standard deviation of cy, pixels.
    pub cy_std_px: f64,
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
    /// The boards' kind: "chessboard", "circles" or "acircles" (`--board`).
    pub board: &'static str,
    /// How the arena's camera exposed the views.
    pub shutter: Shutter,
    /// Intrinsics.
    pub intrinsics: IntrinsicsReport,
    /// Each method that solved.
    pub hand_eye: Vec<MethodError>,
    /// The method with the smallest held-back residual (what `calibrate hand-eye` writes).
    pub best_method: String,
    /// p95 spread of the fixed board's position in the base frame with the best mount, mm.
    pub validate_spread_mm_p95: f64,
    /// Camera-to-IMU time offset error (estimated − true), ms.
    pub time_offset_err_ms: Option<f64>,
    /// Translate-4 m hit rate with the believed config (null: no aim runs).
    pub aim_before: Option<f64>,
    /// ... with the calibration written into it.
    pub aim_after: Option<f64>,
    /// ... with the true values.
    pub aim_true: Option<f64>,
    /// The timing step in full.
    pub timing: TimingReport,
    /// Shots fired in the aim runs (before, after, true).
    pub aim_shots: Option<[u64; 3]>,
}

/// The arena's truth for `believed`: the camera 0.6–0.7 % longer in focal length, its
/// principal point 7 px right and 6 px up, a barrel lens (k1 −0.11, k2 0.08), a mount 1°
/// (0.3°, 0.8°, −0.5°) and 10 mm (+7, −6, +4 mm) off what `believed` says, and frames exposed
/// 4 ms later than `believed`'s `serial.camera_to_imu_delay_ms` (its delay set to match).
pub fn truth_config(believed: &Config) -> Config {
    let mut t = believed.clone();
    t.sim.exposure_offset_ms = believed.serial.camera_to_imu_delay_ms + TRUE_DELAY_ERROR_MS;
    t.serial.camera_to_imu_delay_ms = t.sim.exposure_offset_ms;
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

/// How much later than the believed delay the arena's frames are exposed, ms.
pub const TRUE_DELAY_ERROR_MS: f64 = 4.0;

/// The arena's camera on its gimbal, driven through the simulated MCU.
struct Rig {
    renderer: Renderer,
    mcu: SimMcu,
    gimbal: Arc<Mutex<SimGimbal>>,
    camera_to_gimbal: Isometry3<f64>,
    exposure_offset_s: f64,
    imu_rate_hz: f64,
    parser: FrameParser,
    t: f64,
    size: (u32, u32),
    dump_root: Option<std::path::PathBuf>,
    dump: Option<std::path::PathBuf>,
    /// The frame buffer, kept: the renderer repaints only what changed in a buffer it knows.
    buf: Vec<u8>,
    /// Lines of `attitudes.csv`.
    csv: String,
    shutter: Shutter,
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
/// Frame rate of the timing sweep, per second.
const SWEEP_FPS: f64 = 50.0;
/// Length of the timing sweep, seconds.
const SWEEP_S: f64 = 3.0;

/// The timing sweep's recording.
#[derive(Default)]
struct Sweep {
    views: Vec<View>,
    /// (view name, capture stamp s).
    stamps: Vec<(String, f64)>,
    imu: Vec<ImuSample>,
}

/// Writes the sweep's views (already PNG by name), `frames.csv` and `imu.csv` into `dir`.
fn dump_sweep(dir: &std::path::Path, sweep: &Sweep) -> Result<()> {
    for v in &sweep.views {
        let path = dir.join(&v.name);
        synth::save_png(&v.image, &path).with_context(|| format!("writing {}", path.display()))?;
    }
    let mut frames = String::from("name,t_s\n");
    for (name, t) in &sweep.stamps {
        frames += &format!("{name},{t:.9}\n");
    }
    let mut imu = String::from("t_s,qw,qx,qy,qz\n");
    for s in &sweep.imu {
        let q = s.gimbal_to_base.coords;
        imu += &format!("{:.9},{},{},{},{}\n", s.t_s, q.w, q.x, q.y, q.z);
    }
    for (file, text) in [("frames.csv", frames), ("imu.csv", imu)] {
        let path = dir.join(file);
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

impl Rig {
    fn new(truth: &Config, seed: u64, dump: Option<std::path::PathBuf>, shutter: Shutter) -> Self {
        let cam = Pinhole::from_config(&truth.camera);
        let gimbal = Arc::new(Mutex::new(SimGimbal::from_config(&truth.sim)));
        Rig {
            renderer: Renderer::with_options(cam, &RenderOptions::from_config(truth)),
            mcu: SimMcu::new(truth, gimbal.clone(), seed),
            gimbal,
            camera_to_gimbal: camera_to_gimbal(&truth.extrinsics),
            exposure_offset_s: truth.sim.exposure_offset_ms * 1e-3,
            imu_rate_hz: truth.sim.imu_rate_hz,
            parser: FrameParser::new(),
            t: 0.0,
            size: (truth.camera.width, truth.camera.height),
            dump_root: dump,
            dump: None,
            buf: Vec::new(),
            csv: "name,qw,qx,qy,qz,rate_rad_s\n".into(),
            shutter,
        }
    }

    /// Commands the gimbal to (yaw, pitch) in degrees over an AimCommand, lets it settle, and
    /// captures `board`.
    fn capture(
        &mut self,
        name: String,
        yaw_deg: f64,
        pitch_deg: f64,
        board: &BoardSprite,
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
        let image = self.render(self.t + self.exposure_offset_s, board);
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

    /// Renders `board` as the true camera sees it at arena time `exposed` (the gimbal advanced
    /// to the end of the exposure first), through the rig's [`Shutter`]: each band of rows at
    /// its own instant, each as sub-exposures spread over the exposure time.
    fn render(&mut self, exposed: f64, board: &BoardSprite) -> GrayImage {
        let sh = self.shutter;
        let (w, h) = self.size;
        let stride = w as usize * 3;
        self.buf.resize(stride * h as usize, 0);
        // A gimbal at rest sees the same at every instant of the window: one rendering.
        let still = {
            let mut g = self.gimbal.lock().unwrap_or_else(|e| e.into_inner());
            g.advance_to(exposed + sh.half_window_s());
            let (_, _, yaw_rate, pitch_rate) = g.state_at(exposed);
            yaw_rate.hypot(pitch_rate) < STILL_RAD_S
        };
        let sh = if still { Shutter::default() } else { sh };
        let bands = if sh.readout_ms > 0.0 {
            ROLLING_BANDS
        } else {
            1
        };
        let mut grey = vec![0u8; w as usize * h as usize];
        let sprites: [&dyn PlanarSprite; 1] = [board];
        for k in 0..bands {
            let at =
                exposed + ((f64::from(k) + 0.5) / f64::from(bands) - 0.5) * sh.readout_ms * 1e-3;
            let times = sub_exposure_times(at, sh.exposure_ms * 1e-3, sh.blur_samples);
            let world_to_camera: Vec<Isometry3<f64>> = {
                let mut g = self.gimbal.lock().unwrap_or_else(|e| e.into_inner());
                g.advance_to(exposed + sh.half_window_s());
                times
                    .iter()
                    .map(|&ti| {
                        (Isometry3::from_parts(Translation3::identity(), g.attitude_at(ti))
                            * self.camera_to_gimbal)
                            .inverse()
                    })
                    .collect()
            };
            let views: Vec<RenderView<'_>> = world_to_camera
                .iter()
                .map(|&world_to_camera| RenderView {
                    world_to_camera,
                    sprites: &sprites,
                })
                .collect();
            self.renderer.render_exposure(&mut self.buf, stride, &views);
            let rows = (k * h / bands) as usize..((k + 1) * h / bands) as usize;
            let band = GrayImage::from_bgr(
                w,
                rows.len() as u32,
                &self.buf[rows.start * stride..rows.end * stride],
            );
            grey[rows.start * w as usize..rows.end * w as usize].copy_from_slice(&band.data);
        }
        GrayImage {
            width: w,
            height: h,
            data: grey,
        }
    }

    /// Sends the AimCommand for (yaw, pitch) in radians with velocity feed-forward (rad/s) at
    /// arena time `t`.
    fn command(&mut self, t: f64, yaw: f64, pitch: f64, yaw_rate: f64, pitch_rate: f64) {
        let cmd = AimCommandPacket {
            yaw: yaw as f32,
            pitch: pitch as f32,
            yaw_velocity: yaw_rate as f32,
            pitch_velocity: pitch_rate as f32,
            ..AimCommandPacket::default()
        };
        let mut bytes = Vec::new();
        cmd.encode_into(0, &mut bytes);
        self.mcu.receive(&bytes, t);
    }

    /// The MCU's GimbalState for arena time `t`: its reported attitude (gimbal → base).
    fn imu_sample(&mut self, t: f64) -> Result<UnitQuaternion<f64>> {
        let mut state = Vec::new();
        self.mcu.state_frame(t, &mut state);
        self.parser.push(&state);
        let Some(Frame::GimbalState { packet, .. }) = self.parser.next_frame() else {
            bail!("the simulated MCU sent no GimbalState");
        };
        quat_from_wire([packet.q_w, packet.q_x, packet.q_y, packet.q_z])
            .context("the simulated MCU sent a bad quaternion")
    }

    /// The timing sweep (module doc, step 4): views of `board` stamped at `SWEEP_FPS` for
    /// `SWEEP_S` seconds, rendered at their true exposure instants, and the MCU's attitude
    /// stream at its rate around them. Dumped into `timing/` with `frames.csv` and `imu.csv`.
    fn sweep(&mut self, board: &BoardSprite) -> Result<Sweep> {
        let (ay, ap) = (10f64.to_radians(), 6f64.to_radians());
        let (wy, wp) = (std::f64::consts::TAU * 0.9, std::f64::consts::TAU * 1.3);
        let phase: f64 = 0.7;
        // Settle where the sweep starts, then sweep from t0.
        self.command(self.t, 0.0, ap * phase.sin(), 0.0, 0.0);
        self.t += SETTLE_S;
        let t0 = self.t;
        let lead = 0.15;
        let stamps: Vec<f64> = (0..(SWEEP_S * SWEEP_FPS) as usize)
            .map(|k| t0 + lead + k as f64 / SWEEP_FPS)
            .collect();
        let end = stamps.last().copied().unwrap_or(t0) + lead;
        let imu_dt = 1.0 / self.imu_rate_hz;
        let mut out = Sweep::default();
        let mut next = 0usize;
        let mut next_cmd = t0;
        let mut j = 0u64;
        loop {
            let t = t0 + j as f64 * imu_dt;
            if t > end {
                break;
            }
            while next_cmd <= t {
                let u = next_cmd - t0;
                self.command(
                    next_cmd,
                    ay * (wy * u).sin(),
                    ap * (wp * u + phase).sin(),
                    ay * wy * (wy * u).cos(),
                    ap * wp * (wp * u + phase).cos(),
                );
                next_cmd += 0.002;
            }
            out.imu.push(ImuSample {
                t_s: t,
                gimbal_to_base: self.imu_sample(t)?,
            });
            // Every frame whose exposure the gimbal has now passed.
            while next < stamps.len()
                && stamps[next] + self.exposure_offset_s + self.shutter.half_window_s() <= t
            {
                let stamp = stamps[next];
                let image = self.render(stamp + self.exposure_offset_s, board);
                out.views.push(View {
                    name: format!("sweep-{next:03}.png"),
                    image,
                });
                out.stamps.push((format!("sweep-{next:03}.png"), stamp));
                next += 1;
            }
            j += 1;
        }
        self.t = end;
        if let Some(dir) = &self.dump {
            dump_sweep(dir, &out)?;
        }
        Ok(out)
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

/// Runs the bench with `believed` as the robot's configuration; `runner` runs the closed-loop
/// aim runs (none, or `options.aim_shots` 0: the aim rates are null).
pub fn run(
    believed: &Config,
    options: &CalibrateBenchOptions,
    runner: Option<&mut dyn PipelineRunner>,
) -> Result<CalibrateBenchReport> {
    let mut truth = truth_config(believed);
    let aiming = runner.is_some() && options.aim_shots > 0;
    if aiming {
        // The robot is calibrated with the IMU it aims with: the scenario's (its pitch bias
        // goes into the mount the hand-eye solves).
        let scenario = crate::scenario::scenario_path(&options.aim_scenario)?;
        let s = Config::load(Some(&scenario))
            .with_context(|| format!("loading scenario {}", scenario.display()))?
            .sim;
        let t = &mut truth.sim;
        t.imu_bias_deg = s.imu_bias_deg;
        t.imu_noise_deg = s.imu_noise_deg;
        t.imu_yaw_drift_deg_s = s.imu_yaw_drift_deg_s;
        t.mcu_clock_drift_ppm = s.mcu_clock_drift_ppm;
        t.imu_rate_hz = s.imu_rate_hz;
    }
    let shutter = Shutter {
        exposure_ms: truth.camera.exposure_us * 1e-3,
        ..options.shutter
    };
    let mut rig = Rig::new(&truth, options.seed, options.dump.clone(), shutter);
    let (small, pattern) = boards(options.board);
    let (intrinsics, cam) = intrinsics(&mut rig, &truth, &small)?;
    let board = facing_origin(&pattern, Point3::new(1.6, 0.0, 0.03));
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
    let true_mount = folded_mount(&truth.extrinsics, b_pitch);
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
    let mount = he.best().camera_to_gimbal;
    let v = validate::validate(&mount, &views, &ValidateOptions::default())?;
    tracing::info!("validation: {v:?}");
    rig.dump_into("timing")?;
    let timing = timing_step(&mut rig, &board, &pattern, &cam, &mount, believed, &truth)?;
    let calibrated = Belief {
        camera: cam,
        extrinsics: config_write::extrinsics_of(&mount),
        delay_ms: timing.delay_ms,
    };
    let aim = match runner {
        Some(runner) if aiming => Some(aim_rates(believed, &truth, &calibrated, options, runner)?),
        _ => None,
    };
    Ok(CalibrateBenchReport {
        shutter,
        board: match options.board {
            BoardKind::Chessboard => "chessboard",
            BoardKind::Circles => "circles",
            BoardKind::AsymmetricCircles => "acircles",
        },
        intrinsics,
        hand_eye,
        best_method: he.best.name().to_string(),
        validate_spread_mm_p95: v.position_p95_mm,
        time_offset_err_ms: Some(timing.delay_ms - timing.true_delay_ms),
        aim_before: aim.map(|a| a[0].0),
        aim_after: aim.map(|a| a[1].0),
        aim_true: aim.map(|a| a[2].0),
        timing,
        aim_shots: aim.map(|a| a.map(|r| r.1)),
    })
}

/// The true mount with the IMU's constant pitch bias (radians) folded in, `Ry(bias) · X`
/// (module doc): what the hand-eye solves for and what the aim needs.
fn folded_mount(truth: &ExtrinsicsConfig, pitch_bias_rad: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), pitch_bias_rad),
    ) * camera_to_gimbal(truth)
}

/// Step 4: the sweep, the board's poses through the calibrated camera `cam`, the delay
/// estimated through the calibrated `mount`, against the truth.
fn timing_step(
    rig: &mut Rig,
    board: &BoardSprite,
    pattern: &Pattern,
    cam: &Intrinsics,
    mount: &Isometry3<f64>,
    believed: &Config,
    truth: &Config,
) -> Result<TimingReport> {
    let sweep = rig.sweep(board)?;
    let here = std::path::Path::new("timing sweep");
    let (poses, not_found) = timing::poses_of(&sweep.views, &sweep.stamps, pattern, cam, here)?;
    if !not_found.is_empty() {
        tracing::warn!(
            "timing sweep: no board in {} of {} views",
            not_found.len(),
            sweep.views.len()
        );
    }
    let imu = ImuTrack::new(sweep.imu, 0.02);
    let believed_ms = believed.serial.camera_to_imu_delay_ms;
    let t = timing::estimate(&poses, &imu, mount, believed_ms, &TimingOptions::default())?;
    tracing::info!("timing: {t:?}");
    Ok(TimingReport {
        delay_ms: t.delay_ms,
        xcorr_delay_ms: t.xcorr_delay_ms,
        true_delay_ms: truth.sim.exposure_offset_ms,
        believed_delay_ms: believed_ms,
        views: t.views,
        spread_mm_p95_before: t.before.p95_mm,
        spread_mm_p95_after: t.after.p95_mm,
    })
}

/// What the pipeline believes about its camera: intrinsics, mount, delay.
#[derive(Debug, Clone)]
struct Belief {
    camera: Intrinsics,
    extrinsics: ExtrinsicsConfig,
    delay_ms: f64,
}

impl Belief {
    /// `cfg`'s own belief.
    fn of(cfg: &Config) -> Belief {
        let c = &cfg.camera;
        Belief {
            camera: Intrinsics {
                fx: c.fx,
                fy: c.fy,
                cx: c.cx,
                cy: c.cy,
                dist: c.distortion,
            },
            extrinsics: cfg.extrinsics.clone(),
            delay_ms: cfg.serial.camera_to_imu_delay_ms,
        }
    }
}

/// The aim scenario believing `belief`, written into a copy of its file the way `hawkeye
/// calibrate camera / hand-eye / timing --config` write a robot's (`config_write`), loaded
/// back, and its arena rendering through `truth` (`sim.truth`, `sim.exposure_offset_ms`).
fn aim_config(scenario: &std::path::Path, belief: &Belief, truth: &Config) -> Result<Config> {
    let text = std::fs::read_to_string(scenario)
        .with_context(|| format!("reading scenario {}", scenario.display()))?;
    let dir = tempfile::tempdir().context("a temporary folder for the aim config")?;
    let path = dir.path().join("robot.toml");
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    let ok = |_: &str| Ok(());
    config_write::write_camera_keys(&path, &belief.camera, ok)?;
    config_write::write_extrinsics_keys(&path, &belief.extrinsics, ok)?;
    config_write::write_delay_key(&path, belief.delay_ms, ok)?;
    let mut cfg = Config::load(Some(&path)).context("loading the written aim config")?;
    let (c, e) = (&truth.camera, &truth.extrinsics);
    cfg.sim.truth = SimTruth {
        fx: Some(c.fx),
        fy: Some(c.fy),
        cx: Some(c.cx),
        cy: Some(c.cy),
        distortion: Some(c.distortion),
        rotation_rpy_deg: Some(e.rotation_rpy_deg),
        translation_m: Some(e.translation_m),
    };
    cfg.sim.exposure_offset_ms = truth.sim.exposure_offset_ms;
    Ok(cfg)
}

/// Step 5: the aim scenario's hit rate and shots believing the config as given, the
/// calibration, and the truth.
fn aim_rates(
    believed: &Config,
    truth: &Config,
    calibrated: &Belief,
    options: &CalibrateBenchOptions,
    runner: &mut dyn PipelineRunner,
) -> Result<[(f64, u64); 3]> {
    let scenario = crate::scenario::scenario_path(&options.aim_scenario)?;
    let pitch_bias = Config::load(Some(&scenario))
        .with_context(|| format!("loading scenario {}", scenario.display()))?
        .sim
        .imu_bias_deg[1]
        .to_radians();
    let right = Belief {
        extrinsics: config_write::extrinsics_of(&folded_mount(&truth.extrinsics, pitch_bias)),
        ..Belief::of(truth)
    };
    let mut out = [(0.0, 0); 3];
    for (i, (tag, belief)) in [
        ("before", Belief::of(believed)),
        ("after", calibrated.clone()),
        ("true", right),
    ]
    .into_iter()
    .enumerate()
    {
        let cfg = aim_config(&scenario, &belief, truth)?;
        let run = crate::aim::aim_run(
            &cfg,
            PredictorMode::Predict,
            options.aim_shots,
            &format!("cal{i}"),
            runner,
        )?;
        let rate = run.hits as f64 / run.shots.max(1) as f64;
        tracing::info!("aim {tag}: {} of {} hits ({belief:?})", run.hits, run.shots);
        out[i] = ((rate * 1e4).round() / 1e4, run.shots);
    }
    Ok(out)
}

/// Step 1: `pattern` at about 40 poses before the still camera ([`intrinsics_poses`]),
/// calibrated, compared with the truth.
fn intrinsics(
    rig: &mut Rig,
    truth: &Config,
    pattern: &Pattern,
) -> Result<(IntrinsicsReport, Intrinsics)> {
    let pattern = *pattern;
    rig.dump_into("intrinsics")?;
    let mut views = Vec::new();
    for (i, board_to_camera) in intrinsics_poses(&truth.camera, &pattern)
        .into_iter()
        .enumerate()
    {
        let sprite = sprite(&pattern, rig.camera_to_base() * board_to_camera);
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
            cx_std_px: s.std_dev.cx,
            cy_std_px: s.std_dev.cy,
        },
        k.clone(),
    ))
}

/// Board poses (board → camera) for the intrinsics, taken as a calibration guide tells a team
/// to: the board's centre seen at every point of a 5 × 4 grid reaching the image's edges
/// (where the lens distortion is), each tilted 30–40° about an axis that turns from view to
/// view (tilt is what separates the focal length from the distance, and the principal point
/// from a turned board), at two distances (the board half the image's width across, then a
/// third), plus three square-on views. A tilted board that would leave the image (with its
/// one-square margin, through the pinhole `camera`) is moved towards the centre and tilted
/// less until it fits. About 40 views: the principal point is the least determined value, and
/// with 23 views of this board it moved by ±2 px with the choice of views.
fn intrinsics_poses(
    camera: &hawkeye_shared::config::CameraConfig,
    pattern: &Pattern,
) -> Vec<Isometry3<f64>> {
    let (w, h) = (f64::from(camera.width), f64::from(camera.height));
    let s = pattern.square_m;
    let (bw, bh) = sprite(pattern, Isometry3::identity()).span();
    let half = Vector3::new(bw / 2.0, bh / 2.0, 0.0);
    let inside = |pose: &Isometry3<f64>| {
        [(-s, -s), (bw + s, -s), (-s, bh + s), (bw + s, bh + s)]
            .iter()
            .all(|&(x, y)| {
                let p = pose * Point3::new(x, y, 0.0);
                let (u, v) = (
                    camera.fx * p.x / p.z + camera.cx,
                    camera.fy * p.y / p.z + camera.cy,
                );
                p.z > 0.1 && (8.0..w - 8.0).contains(&u) && (8.0..h - 8.0).contains(&v)
            })
    };
    let pose = |u: f64, v: f64, dist: f64, rot: nalgebra::Rotation3<f64>| {
        let ray = Vector3::new(
            (u - camera.cx) / camera.fx,
            (v - camera.cy) / camera.fy,
            1.0,
        );
        let centre = ray * dist;
        Isometry3::from_parts(
            Translation3::from(centre - rot * half),
            UnitQuaternion::from_rotation_matrix(&rot),
        )
    };
    let mut out = Vec::new();
    let mut k = 0usize;
    // The board about half the image's width across, then a third.
    let z_of = |frac: f64| camera.fx * (bw + 2.0 * s) / (frac * w);
    for frac in [0.5, 0.33] {
        let z = z_of(frac);
        // Centres from where the square-on board touches one edge to where it touches the other.
        let (hu, hv) = (
            camera.fx * (bw / 2.0 + s) / z + 12.0,
            camera.fy * (bh / 2.0 + s) / z + 12.0,
        );
        let at = |lo: f64, hi: f64, f: f64| lo + (hi - lo) * f;
        for (j, fv) in [0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0].into_iter().enumerate() {
            for (i, fu) in [0.0, 0.25, 0.5, 0.75, 1.0].into_iter().enumerate() {
                let (u, v) = (at(hu, w - hu, fu), at(hv, h - hv, fv));
                // Tilt about an axis that turns 45° per view, 30° or 40°, and a roll of −8…8°.
                let turn = k as f64 * std::f64::consts::FRAC_PI_4;
                let axis = nalgebra::Unit::new_normalize(Vector3::new(turn.cos(), turn.sin(), 0.0));
                let tilt = if (i + j) % 2 == 0 { 30.0f64 } else { 40.0 }.to_radians();
                let roll = nalgebra::Rotation3::from_axis_angle(
                    &Vector3::z_axis(),
                    ((k % 5) as f64 - 2.0) * 4f64.to_radians(),
                );
                k += 1;
                // Where the tilted board would leave the image, it is moved towards the centre a
                // little, and then tilted less, until it fits.
                let (cu, cv) = (w / 2.0, h / 2.0);
                let tries = [0.0, 0.08, 0.16, 0.24, 0.32]
                    .into_iter()
                    .flat_map(|pull| [1.0, 0.75, 0.5].into_iter().map(move |scale| (pull, scale)));
                let fitted = tries.into_iter().find_map(|(pull, scale)| {
                    let r = nalgebra::Rotation3::from_axis_angle(&axis, tilt * scale) * roll;
                    let (pu, pv) = (u + (cu - u) * pull, v + (cv - v) * pull);
                    Some(pose(pu, pv, z, r)).filter(|p| inside(p))
                });
                out.extend(fitted);
            }
        }
    }
    let z = z_of(0.36);
    for (fu, fv, dist) in [(0.5, 0.5, z), (0.5, 0.5, 1.4 * z), (0.3, 0.7, 1.4 * z)] {
        let p = pose(w * fu, h * fv, dist, nalgebra::Rotation3::identity());
        if inside(&p) {
            out.push(p);
        }
    }
    out
}

/// Captures `board` at each station (yaw, pitch in degrees) and pairs the MCU's attitude with
/// the board's PnP pose through `cam`; a station where the board is not found is skipped.
fn pairs(
    rig: &mut Rig,
    tag: &str,
    stations: &[(f64, f64)],
    board: &BoardSprite,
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
    fn corner_errors(pattern: &Pattern, centre_n: (f64, f64), tilt_deg: (f64, f64)) -> Vec<f64> {
        let mut truth = truth_config(&Config::default());
        truth.sim.optics.noise_sd = 0.0;
        truth.sim.optics.shot_noise = 0.0;
        let mut rig = Rig::new(&truth, 1, None, Shutter::default());
        let pattern = *pattern;
        let (w, h) = sprite(&pattern, Isometry3::identity()).span();
        let half = Vector3::new(w / 2.0, h / 2.0, 0.0);
        let r = synth::rotation(tilt_deg.0.to_radians(), tilt_deg.1.to_radians(), 0.0);
        let rot =
            nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_fn(|a, b| r[a][b]));
        let z = 0.9;
        let centre = Vector3::new(centre_n.0 * z, centre_n.1 * z, z);
        let (yaw, pitch) = (truth.sim.initial_yaw_deg, truth.sim.initial_pitch_deg);
        // Settle at the station first, so the board is placed from where the camera is.
        let probe = facing_origin(&pattern, Point3::new(5.0, 0.0, 0.0));
        rig.capture("settle".into(), yaw, pitch, &probe).unwrap();
        let b2c = Isometry3::from_parts(
            Translation3::from(centre - rot * half),
            UnitQuaternion::from_rotation_matrix(&rot),
        );
        let sprite = sprite(&pattern, rig.camera_to_base() * b2c);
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
    fn the_intrinsics_views_reach_the_image_edges_tilted_and_square_on() {
        let cam = truth_config(&Config::default()).camera;
        let (pattern, _) = boards(BoardKind::Chessboard);
        let poses = intrinsics_poses(&cam, &pattern);
        assert!(poses.len() >= 40, "{} poses", poses.len());
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        let mut tilts = Vec::new();
        for p in &poses {
            for (x, y) in [(0.0, 0.0), (0.24, 0.0), (0.0, 0.15), (0.24, 0.15)] {
                let q = p * Point3::new(x, y, 0.0);
                let uv = [cam.fx * q.x / q.z + cam.cx, cam.fy * q.y / q.z + cam.cy];
                for a in 0..2 {
                    lo[a] = lo[a].min(uv[a]);
                    hi[a] = hi[a].max(uv[a]);
                }
            }
            let normal = p.rotation * Vector3::z();
            tilts.push(normal.angle(&Vector3::z()).to_degrees());
        }
        let (w, h) = (f64::from(cam.width), f64::from(cam.height));
        assert!(lo[0] < 0.08 * w && hi[0] > 0.92 * w, "u {lo:?} {hi:?}");
        assert!(lo[1] < 0.08 * h && hi[1] > 0.92 * h, "v {lo:?} {hi:?}");
        let tilted = tilts.iter().filter(|&&t| t >= 25.0).count();
        assert!(tilted >= poses.len() / 2, "tilts {tilts:?}");
        assert!(tilts.iter().any(|&t| t < 1.0), "a square-on view");
    }

    #[test]
    fn an_aim_run_believes_what_was_written_while_the_arena_renders_the_truth() {
        let believed = Config::default();
        let truth = truth_config(&believed);
        let belief = Belief {
            camera: Intrinsics {
                fx: 1811.5,
                fy: 1810.25,
                cx: 727.0,
                cy: 534.5,
                dist: [-0.1, 0.05, 0.0, 0.0, 0.01],
            },
            extrinsics: ExtrinsicsConfig {
                rotation_rpy_deg: [0.3, 0.9, -0.5],
                translation_m: [0.087, -0.006, 0.054],
            },
            delay_ms: 3.998,
        };
        let scenario = crate::scenario::scenario_path("translate-4m").unwrap();
        let cfg = aim_config(&scenario, &belief, &truth).unwrap();
        assert_eq!(cfg.sim.distance_m, 4.0, "the scenario's arena");
        assert_eq!(
            (cfg.camera.fx, cfg.camera.cy, cfg.camera.distortion[4]),
            (1811.5, 534.5, 0.01)
        );
        assert_eq!(cfg.extrinsics.rotation_rpy_deg, [0.3, 0.9, -0.5]);
        assert_eq!(cfg.serial.camera_to_imu_delay_ms, 3.998);
        assert_eq!(cfg.sim.truth.fx, Some(truth.camera.fx));
        assert_eq!(
            cfg.sim.truth.translation_m,
            Some(truth.extrinsics.translation_m)
        );
        assert_eq!(cfg.sim.exposure_offset_ms, TRUE_DELAY_ERROR_MS);
        assert_eq!(truth.serial.camera_to_imu_delay_ms, TRUE_DELAY_ERROR_MS);
    }

    #[test]
    fn the_arena_paints_board_corners_where_the_true_camera_projects_them() {
        let (chessboard, _) = boards(BoardKind::Chessboard);
        for (centre, tilt) in [((0.0, 0.0), (0.0, 0.0)), ((0.25, 0.16), (16.0, -25.0))] {
            let e = corner_errors(&chessboard, centre, tilt);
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

    /// A rolling shutter shears a board that the turning gimbal sweeps across the image: with
    /// the rows read out over `R` while the view turns at `ω`, the board's bottom row of points
    /// is displaced against its top row by `fx ω R Δy / h` (Δy the rows between them), which
    /// the global shutter's view of the same instant does not show.
    #[test]
    fn a_rolling_shutter_shears_a_board_the_turning_gimbal_sweeps_across() {
        let mut truth = truth_config(&Config::default());
        truth.sim.optics.noise_sd = 0.0;
        truth.sim.optics.shot_noise = 0.0;
        let readout_ms = 20.0;
        let rolling = Shutter {
            readout_ms,
            ..Shutter::default()
        };
        let mut rig = Rig::new(&truth, 1, None, rolling);
        let (pattern, _) = boards(BoardKind::AsymmetricCircles);
        let (w, h) = sprite(&pattern, Isometry3::identity()).span();
        let board = facing_origin(&pattern, Point3::new(0.9, 0.0, 0.0));
        assert!(w < 0.4 && h < 0.3);
        // Turn at ω in yaw (commanded every 2 ms with its feed-forward) until the rate holds.
        let omega = 0.3;
        let t0 = rig.t;
        for i in 0..400 {
            let t = t0 + f64::from(i) * 0.002;
            rig.command(t, omega * (t - t0 - 0.4), 0.0, omega, 0.0);
        }
        let at = t0 + 0.79;
        let shear = |rig: &mut Rig| {
            let image = rig.render(at, &board);
            let points = board::find(&image, &pattern).unwrap().expect("board found");
            let row = |i: usize| {
                let r = &points[i * pattern.cols as usize..(i + 1) * pattern.cols as usize];
                let n = r.len() as f64;
                (
                    r.iter().map(|p| f64::from(p[0])).sum::<f64>() / n,
                    r.iter().map(|p| f64::from(p[1])).sum::<f64>() / n,
                )
            };
            let (top, bottom) = (row(0), row(pattern.rows as usize - 1));
            (bottom.0 - top.0, (bottom.1 - top.1).abs())
        };
        let (rolled, dy) = shear(&mut rig);
        rig.shutter = Shutter::default();
        let (global, _) = shear(&mut rig);
        let rate = {
            let g = rig.gimbal.lock().unwrap();
            let (_, _, yaw_rate, _) = g.state_at(at);
            yaw_rate
        };
        assert!((rate - omega).abs() < 0.02, "yaw rate {rate}");
        let expected =
            truth.camera.fx * omega * readout_ms * 1e-3 * dy / f64::from(truth.camera.height);
        let got = (rolled - global).abs();
        eprintln!("shear {got:.2} px, expected {expected:.2} px (rows {dy:.0} px apart)");
        assert!(expected > 2.0, "{expected}");
        assert!(
            (got - expected).abs() < 0.25 * expected,
            "shear {got} px, expected {expected}"
        );
    }

    /// The same for circle grids: the centres OpenCV finds are blob centroids, which a tilted
    /// board moves off the projected centre (a circle's image is an ellipse whose centre is not
    /// the centre's image), so tilted the bound is looser; square-on they must sit on it.
    #[test]
    fn the_arena_paints_circle_grids_whose_centres_are_found_where_the_camera_projects_them() {
        for kind in [BoardKind::Circles, BoardKind::AsymmetricCircles] {
            let (small, _) = boards(kind);
            for (centre, tilt, bound) in [
                ((0.0, 0.0), (0.0, 0.0), 0.05),
                ((0.25, 0.16), (16.0, -25.0), 0.2),
            ] {
                let e = corner_errors(&small, centre, tilt);
                let max = e.iter().copied().fold(0.0, f64::max);
                let mean = e.iter().sum::<f64>() / e.len() as f64;
                eprintln!(
                    "{kind:?} centre {centre:?} tilt {tilt:?}: mean {mean:.3} px, max {max:.3} px"
                );
                assert_eq!(e.len(), (small.cols * small.rows) as usize);
                assert!(
                    mean < bound,
                    "{kind:?} {centre:?}: centres off by {mean} px on average"
                );
                assert!(
                    max < 2.0 * bound,
                    "{kind:?} {centre:?}: centres off by up to {max} px"
                );
            }
        }
    }
}
