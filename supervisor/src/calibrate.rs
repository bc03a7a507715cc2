//! `hawkeye calibrate camera`: views from a folder or a video, the `hawkeye-calibrate` solve,
//! a report (table or `--json`), the camera keys into `--config` in place, a `--plot` PNG.
//! `hawkeye calibrate hand-eye` / `validate`: views of a fixed board with a CSV of gimbal
//! attitudes, the mount solved into `extrinsics.*` or checked. `hawkeye calibrate timing`: a
//! sweep's views with their stamps and the IMU stream, `serial.camera_to_imu_delay_ms` solved.
//! Each verb also takes its views from a recording of the robot's own pipeline (`--recording`,
//! `hawkeye_calibrate::recorded`).

use crate::calibrate_live::{self, LiveSummary, SweepInput};
use crate::cli::{
    CalibrateCameraArgs, CalibrateCommand, CalibrateHandEyeArgs, CalibrateTimingArgs,
    CalibrateValidateArgs, CalibrationBoard, FixedBoardViews, RecordedViews,
};
use anyhow::{Context, Result};
use hawkeye_calibrate::board::{BoardKind, Pattern};
use hawkeye_calibrate::hand_eye::{self, HandEyeOptions, Pair};
use hawkeye_calibrate::recorded::{self, Stations, StillOptions};
use hawkeye_calibrate::solve::{Intrinsics, SolveOptions};
use hawkeye_calibrate::timing::{self, TimingOptions};
use hawkeye_calibrate::validate::{self, ValidateOptions};
use hawkeye_calibrate::{calibrate, config_write, input, pairs, plot, Calibration, Options, View};
use hawkeye_record::reader::Recording;
use hawkeye_shared::Config;
use serde::Serialize;
use std::collections::BTreeSet;
use std::path::Path;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Runs one `hawkeye calibrate` subcommand.
pub fn execute(command: CalibrateCommand) -> Result<ExitCode> {
    let live = match &command {
        CalibrateCommand::Camera(a) => &a.live,
        CalibrateCommand::HandEye(a) => &a.views.live,
        CalibrateCommand::Validate(a) => &a.views.live,
        CalibrateCommand::Timing(a) => &a.live,
    };
    if live.sweep && !live.live {
        anyhow::bail!("--sweep drives the gimbal of a running pipeline: add --live");
    }
    match command {
        CalibrateCommand::Camera(a) => camera(a),
        CalibrateCommand::HandEye(a) => hand_eye(a),
        CalibrateCommand::Validate(a) => validate(a),
        CalibrateCommand::Timing(a) => timing(a),
    }
}

/// The board kind `--board` names.
pub(crate) fn board_kind(board: CalibrationBoard) -> BoardKind {
    match board {
        CalibrationBoard::Chessboard => BoardKind::Chessboard,
        CalibrationBoard::Circles => BoardKind::Circles,
        CalibrationBoard::Acircles => BoardKind::AsymmetricCircles,
    }
}

fn pattern_of(board: CalibrationBoard, cols: u32, rows: u32, square_m: f64) -> Pattern {
    Pattern {
        kind: board_kind(board),
        cols,
        rows,
        square_m,
    }
}

/// `--recording` opened and indexed, when given; refused when it holds no raw frames.
fn open_recording(from: &RecordedViews) -> Result<Option<Recording>> {
    let Some(path) = &from.recording else {
        return Ok(None);
    };
    let rec = Recording::open(path, from.partial)
        .with_context(|| format!("reading --recording {}", path.display()))?;
    rec.require_raw_frames()
        .context("calibration needs the frames as captured: record with --frames raw")?;
    if !rec.complete {
        tracing::warn!(
            "{} ends before its footer; using the {} frames up to its last complete chunk",
            path.display(),
            rec.frame_headers.len()
        );
    }
    Ok(Some(rec))
}

/// The configuration believed in: `--config`, else the recording's own, else the embedded
/// default.
fn believed_config(config: Option<&Path>, rec: Option<&Recording>) -> Result<Config> {
    match (config, rec) {
        (None, Some(rec)) => {
            let origin = format!("the configuration recorded in {}", rec.path.display());
            Config::from_toml_str(&rec.config_toml, &origin)
                .with_context(|| format!("loading {origin} (pass --config to use another)"))
        }
        (config, _) => Config::load(config).context("loading --config"),
    }
}

/// The grey views of the recorded frames in `wanted` (by sequence number and capture stamp),
/// named by [`recorded::frame_name`], logging progress about once a second.
fn recorded_views(rec: &Recording, wanted: &BTreeSet<(u64, u64)>) -> Result<Vec<View>> {
    let mut views = Vec::with_capacity(wanted.len());
    let mut logged = Instant::now();
    for frame in rec.frames() {
        let f = frame.with_context(|| format!("reading the frames of {}", rec.path.display()))?;
        if !wanted.contains(&(f.header.seq, f.header.stamps.captured_ns)) {
            continue;
        }
        views.push(View {
            name: recorded::frame_name(f.header.seq),
            image: recorded::gray_of(&f.header, &f.pixels)?,
        });
        if logged.elapsed() > Duration::from_secs(1) {
            tracing::info!(
                "{} of {} views read from {}",
                views.len(),
                wanted.len(),
                rec.path.display()
            );
            logged = Instant::now();
        }
    }
    Ok(views)
}

/// The key of a frame header in [`recorded_views`]' `wanted`.
fn key(h: &hawkeye_shared::messages::FrameHeader) -> (u64, u64) {
    (h.seq, h.stamps.captured_ns)
}

/// The checked board pattern and the camera `cfg` believes in (intrinsics and distortion,
/// pixels).
fn board_and_camera(
    cfg: &Config,
    board: CalibrationBoard,
    cols: u32,
    rows: u32,
    square_m: f64,
) -> Result<(Pattern, Intrinsics)> {
    let pattern = pattern_of(board, cols, rows, square_m);
    pattern.validate()?;
    let c = &cfg.camera;
    let cam = Intrinsics {
        fx: c.fx,
        fy: c.fy,
        cx: c.cx,
        cy: c.cy,
        dist: c.distortion,
    };
    Ok((pattern, cam))
}

/// What `--recording` gave a fixed-board verb (the `recording` object of `hand-eye --json`).
#[derive(Debug, Serialize)]
struct RecordingSummary {
    frames: usize,
    stations: usize,
    moving: usize,
    no_attitude: usize,
    short_dwells: usize,
}

impl RecordingSummary {
    fn of(s: &Stations) -> Self {
        RecordingSummary {
            frames: s.frames,
            stations: s.stills.len(),
            moving: s.moving,
            no_attitude: s.no_attitude,
            short_dwells: s.short_dwells,
        }
    }
}

/// The views and attitudes of a fixed-board verb: a folder and its CSV, or the still stations
/// of a recording.
fn fixed_board_views(
    v: &FixedBoardViews,
    cfg: &Config,
    rec: Option<&Recording>,
) -> Result<(Vec<View>, Vec<pairs::Attitude>, Option<RecordingSummary>)> {
    let Some(rec) = rec else {
        let (dir, csv) = (v.images.as_ref(), v.attitudes.as_ref());
        let (Some(dir), Some(csv)) = (dir, csv) else {
            anyhow::bail!("give --images and --attitudes, or --recording");
        };
        let attitudes = pairs::read_attitudes(csv)?;
        if attitudes.is_empty() {
            anyhow::bail!("{} lists no views", csv.display());
        }
        return Ok((input::images_in(dir)?, attitudes, None));
    };
    let opts = StillOptions {
        max_rate_rad_s: v.still_rad_s,
        ..StillOptions::default()
    };
    let delay_ns = (cfg.serial.camera_to_imu_delay_ms * 1e6) as i64;
    let st = recorded::still_stations(&rec.frame_headers, &rec.states, delay_ns, &opts);
    tracing::info!(
        "{}: {} frames, {} still stations ({} frames moving faster than {} rad/s, {} without an attitude, {} dwells shorter than {} frames)",
        rec.path.display(),
        st.frames,
        st.stills.len(),
        st.moving,
        opts.max_rate_rad_s,
        st.no_attitude,
        st.short_dwells,
        opts.min_frames
    );
    if st.stills.is_empty() {
        anyhow::bail!(
            "no still station in {}: of its {} frames {} were taken while the gimbal turned faster than {} rad/s and {} had no attitude (no IMU, or its clock not locked); hold the gimbal still for at least {} frames at each station (or raise --still-rad-s)",
            rec.path.display(),
            st.frames,
            st.moving,
            opts.max_rate_rad_s,
            st.no_attitude,
            opts.min_frames
        );
    }
    let by_seq: std::collections::BTreeMap<u64, (u64, u64)> =
        rec.frame_headers.iter().map(|h| (h.seq, key(h))).collect();
    let wanted: BTreeSet<(u64, u64)> = st.stills.iter().map(|s| by_seq[&s.seq]).collect();
    let views = recorded_views(rec, &wanted)?;
    let attitudes = st
        .stills
        .iter()
        .filter(|s| views.iter().any(|v| v.name == s.name))
        .map(|s| pairs::Attitude {
            name: s.name.clone(),
            gimbal_to_base: s.gimbal_to_base,
            rate_rad_s: Some(s.rate_rad_s),
        })
        .collect();
    Ok((views, attitudes, Some(RecordingSummary::of(&st))))
}

/// What a fixed-board verb works on: the config, the views paired with their attitudes, the
/// views without a board and, from a recording or the live pipeline, what became of its frames.
struct FixedBoard {
    cfg: Config,
    pairs: Vec<Pair>,
    not_found: Vec<String>,
    recording: Option<RecordingSummary>,
    live: Option<LiveSummary>,
}

fn fixed_board_pairs(v: &FixedBoardViews) -> Result<FixedBoard> {
    let (cfg, views, attitudes, recording, live) = if v.live.live {
        let (instance, cfg) = calibrate_live::believed(&v.live, v.config.as_deref())?;
        let (pattern, cam) = board_and_camera(&cfg, v.board, v.cols, v.rows, v.square_m)?;
        let still = StillOptions {
            max_rate_rad_s: v.still_rad_s,
            ..StillOptions::default()
        };
        let (views, attitudes, summary) = calibrate_live::stations(
            &v.live,
            &instance,
            &cfg,
            &pattern,
            &cam,
            still,
            v.stations.max(6),
        )?;
        (cfg, views, attitudes, None, Some(summary))
    } else {
        let rec = open_recording(&v.from)?;
        let cfg = believed_config(v.config.as_deref(), rec.as_ref())?;
        let (views, attitudes, recording) = fixed_board_views(v, &cfg, rec.as_ref())?;
        (cfg, views, attitudes, recording, None)
    };
    let (pattern, cam) = board_and_camera(&cfg, v.board, v.cols, v.rows, v.square_m)?;
    let source = if v.live.live {
        Path::new("the live pipeline")
    } else {
        v.from
            .recording
            .as_deref()
            .or(v.attitudes.as_deref())
            .unwrap_or(Path::new("--attitudes"))
    };
    let (pairs, not_found) = pairs::pair_views(&views, &attitudes, &pattern, &cam, source)?;
    if pairs.is_empty() {
        anyhow::bail!(
            "no {pattern} found in any of the {} views of {}: check --board, --cols and --rows (inner corners for a chessboard)",
            attitudes.len(),
            source.display()
        );
    }
    Ok(FixedBoard {
        cfg,
        pairs,
        not_found,
        recording,
        live,
    })
}

/// One method in the `hand-eye --json` object.
#[derive(Debug, Serialize)]
struct MethodRow {
    method: &'static str,
    rotation_rpy_deg: [f64; 3],
    translation_m: [f64; 3],
    held_back_rms_mm: f64,
    held_back_p95_mm: f64,
    held_back_rot_deg: f64,
}

/// The `hand-eye --json` object.
#[derive(Debug, Serialize)]
struct HandEyeReport {
    views: usize,
    kept: usize,
    rejected: Vec<hand_eye::Rejected>,
    not_found: Vec<String>,
    methods: Vec<MethodRow>,
    best_method: &'static str,
    written: Option<String>,
    /// With `--recording`: its frames and still stations.
    recording: Option<RecordingSummary>,
    /// With `--live`: the frames received, the stations taken and planned.
    live: Option<LiveSummary>,
}

fn hand_eye(a: CalibrateHandEyeArgs) -> Result<ExitCode> {
    let FixedBoard {
        pairs,
        not_found,
        recording,
        live,
        ..
    } = fixed_board_pairs(&a.views)?;
    let he = hand_eye::calibrate(&pairs, &HandEyeOptions::default())?;
    let methods: Vec<MethodRow> = he
        .methods
        .iter()
        .map(|m| {
            let e = config_write::extrinsics_of(&m.camera_to_gimbal);
            MethodRow {
                method: m.method.name(),
                rotation_rpy_deg: e.rotation_rpy_deg,
                translation_m: e.translation_m,
                held_back_rms_mm: m.held_back.position_rms_mm,
                held_back_p95_mm: m.held_back.position_p95_mm,
                held_back_rot_deg: m.held_back.rotation_rms_deg,
            }
        })
        .collect();
    let mut written = None;
    if let (Some(path), false) = (&a.views.config, a.dry_run) {
        let ext = config_write::extrinsics_of(&he.best().camera_to_gimbal);
        let origin = path.display().to_string();
        config_write::write_extrinsics_keys(path, &ext, |text| {
            Config::from_toml_str(text, &origin)
                .map(drop)
                .map_err(|e| e.to_string())
        })?;
        written = Some(origin);
    }
    let report = HandEyeReport {
        views: pairs.len() + not_found.len(),
        kept: he.kept.len(),
        rejected: he.rejected.clone(),
        not_found,
        methods,
        best_method: he.best.name(),
        written,
        recording,
        live,
    };
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
        return Ok(ExitCode::SUCCESS);
    }
    for r in &report.rejected {
        println!("{:<32} rejected: {}", r.name, r.why);
    }
    for n in &report.not_found {
        println!("{n:<32} no board");
    }
    println!(
        "{:<11} {:>26} {:>24} {:>12} {:>12} {:>11}",
        "method", "rotation_rpy_deg", "translation_mm", "held_rms_mm", "held_p95_mm", "held_deg"
    );
    for m in &report.methods {
        let [r, p, y] = m.rotation_rpy_deg;
        let [x, yy, z] = m.translation_m.map(|v| v * 1e3);
        println!(
            "{:<11} {r:>8.3} {p:>8.3} {y:>8.3} {x:>7.2} {yy:>7.2} {z:>7.2}  {:>12.3} {:>12.3} {:>11.4}{}",
            m.method,
            m.held_back_rms_mm,
            m.held_back_p95_mm,
            m.held_back_rot_deg,
            if m.method == report.best_method { "  best" } else { "" }
        );
    }
    println!(
        "views {} (board in {}, kept {}), best {}",
        report.views,
        pairs.len(),
        report.kept,
        report.best_method
    );
    if let Some(path) = &report.written {
        println!(
            "wrote extrinsics.rotation_rpy_deg, translation_m ({}) into {path}",
            report.best_method
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn validate(a: CalibrateValidateArgs) -> Result<ExitCode> {
    let FixedBoard {
        cfg,
        pairs,
        not_found,
        ..
    } = fixed_board_pairs(&a.views)?;
    let x = hawkeye_shared::frames::camera_to_gimbal(&cfg.extrinsics);
    let opts = ValidateOptions {
        max_position_p95_mm: a.max_mm,
        max_rotation_p95_deg: a.max_deg,
        ..ValidateOptions::default()
    };
    let v = validate::validate(&x, &pairs, &opts)?;
    if a.json {
        println!("{}", serde_json::to_string(&v)?);
    } else {
        for n in &not_found {
            println!("{n:<32} no board");
        }
        println!(
            "board {:.3} m away, seen in {} views, gimbal moved {:.1}°",
            v.board_distance_m, v.views, v.gimbal_motion_deg
        );
        println!(
            "position spread: rms {:.2} mm, p95 {:.2} mm, max {:.2} mm (sd x {:.2} y {:.2} z {:.2} mm, base frame)",
            v.position_rms_mm,
            v.position_p95_mm,
            v.position_max_mm,
            v.position_sd_mm[0],
            v.position_sd_mm[1],
            v.position_sd_mm[2]
        );
        println!(
            "orientation spread: p95 {:.3}°, max {:.3}°",
            v.rotation_p95_deg, v.rotation_max_deg
        );
        println!(
            "{}: p95 {:.2} mm (≤ {} mm) and {:.3}° (≤ {}°)",
            if v.pass { "PASS" } else { "FAIL" },
            v.position_p95_mm,
            v.threshold_position_mm,
            v.rotation_p95_deg,
            v.threshold_rotation_deg
        );
    }
    Ok(if v.pass {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// The `timing --json` object.
#[derive(Debug, Serialize)]
struct TimingReport {
    delay_ms: f64,
    xcorr_delay_ms: f64,
    refined_delay_ms: f64,
    correlation: f64,
    believed_delay_ms: f64,
    views: usize,
    not_found: Vec<String>,
    yaw_rate_rms_rad_s: f64,
    pitch_rate_rms_rad_s: f64,
    spread_mm_p95_before: f64,
    spread_mm_p95_after: f64,
    written: Option<String>,
}

/// The most views of a recorded sweep that are searched for the board; a longer recording is
/// thinned evenly to this (about 6 s at 100 fps, and 1.5 GB of grey 1440 × 1080 views).
const MAX_SWEEP_VIEWS: usize = 600;

/// The timing sweep's views, their stamps and the IMU stream: from the folder and the two CSVs,
/// or from a recording (every frame, thinned to [`MAX_SWEEP_VIEWS`]; the recorded gimbal
/// states).
fn sweep_input(a: &CalibrateTimingArgs, rec: Option<&Recording>) -> Result<SweepInput> {
    // An IMU sample gap longer than 20 ms is a dropout: no attitude is made up across it.
    const MAX_GAP_S: f64 = 0.02;
    let Some(rec) = rec else {
        let (Some(dir), Some(frames_csv), Some(imu_csv)) = (&a.images, &a.frames, &a.imu) else {
            anyhow::bail!("give --images, --frames and --imu, or --recording");
        };
        let frames = timing::read_frames(frames_csv)?;
        if frames.is_empty() {
            anyhow::bail!("{} lists no views", frames_csv.display());
        }
        let imu = timing::read_imu(imu_csv, MAX_GAP_S)?;
        return Ok(SweepInput {
            views: input::images_in(dir)?,
            frames,
            imu,
            source: frames_csv.clone(),
        });
    };
    let headers = &rec.frame_headers;
    let origin = headers.first().map_or(0, |h| h.stamps.captured_ns);
    let states = calibrate_live::on_mcu_clock(rec.states.clone());
    let (imu, dropped) = recorded::imu_track(&states, origin, MAX_GAP_S);
    if imu.samples().len() < 2 {
        anyhow::bail!(
            "{} holds {} usable gimbal states ({dropped} with a non-finite attitude): the timing needs the IMU's stream, recorded while the MCU was connected",
            rec.path.display(),
            imu.samples().len()
        );
    }
    let step = headers.len().div_ceil(MAX_SWEEP_VIEWS).max(1);
    if step > 1 {
        tracing::info!(
            "{} has {} frames: every {step}th is searched for the board",
            rec.path.display(),
            headers.len()
        );
    }
    let taken: Vec<_> = headers.iter().step_by(step).copied().collect();
    let wanted: BTreeSet<(u64, u64)> = taken.iter().map(key).collect();
    let views = recorded_views(rec, &wanted)?;
    let frames = recorded::sweep_frames(&taken, origin)
        .into_iter()
        .filter(|(name, _)| views.iter().any(|v| &v.name == name))
        .collect();
    Ok(SweepInput {
        views,
        frames,
        imu,
        source: rec.path.clone(),
    })
}

fn timing(a: CalibrateTimingArgs) -> Result<ExitCode> {
    let (cfg, pattern, cam, input) = if a.live.live {
        let (instance, cfg) = calibrate_live::believed(&a.live, a.config.as_deref())?;
        let (pattern, cam) = board_and_camera(&cfg, a.board, a.cols, a.rows, a.square_m)?;
        let input = calibrate_live::sweep(
            &a.live,
            &instance,
            &cfg,
            &pattern,
            &cam,
            a.sweep_s,
            MAX_SWEEP_VIEWS,
        )?;
        (cfg, pattern, cam, input)
    } else {
        let rec = open_recording(&a.from)?;
        let cfg = believed_config(a.config.as_deref(), rec.as_ref())?;
        let (pattern, cam) = board_and_camera(&cfg, a.board, a.cols, a.rows, a.square_m)?;
        let input = sweep_input(&a, rec.as_ref())?;
        (cfg, pattern, cam, input)
    };
    let SweepInput {
        views,
        frames,
        imu,
        source,
    } = input;
    let (poses, not_found) = timing::poses_of(&views, &frames, &pattern, &cam, &source)?;
    if poses.is_empty() {
        anyhow::bail!(
            "no {pattern} found in any of the {} views of {}: check --board, --cols and --rows (inner corners for a chessboard)",
            frames.len(),
            source.display()
        );
    }
    let mount = hawkeye_shared::frames::camera_to_gimbal(&cfg.extrinsics);
    let options = TimingOptions {
        max_delay_ms: a.max_delay_ms,
        ..TimingOptions::default()
    };
    let believed = cfg.serial.camera_to_imu_delay_ms;
    let t = timing::estimate(&poses, &imu, &mount, believed, &options)?;
    let mut written = None;
    if let (Some(path), false) = (&a.config, a.dry_run) {
        let origin = path.display().to_string();
        config_write::write_delay_key(path, t.delay_ms, |text| {
            Config::from_toml_str(text, &origin)
                .map(drop)
                .map_err(|e| e.to_string())
        })?;
        written = Some(origin);
    }
    let report = TimingReport {
        delay_ms: t.delay_ms,
        xcorr_delay_ms: t.xcorr_delay_ms,
        refined_delay_ms: t.refined_delay_ms,
        correlation: t.correlation,
        believed_delay_ms: believed,
        views: t.views,
        not_found,
        yaw_rate_rms_rad_s: t.yaw_rate_rms_rad_s,
        pitch_rate_rms_rad_s: t.pitch_rate_rms_rad_s,
        spread_mm_p95_before: t.before.p95_mm,
        spread_mm_p95_after: t.after.p95_mm,
        written,
    };
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
        return Ok(ExitCode::SUCCESS);
    }
    for n in &report.not_found {
        println!("{n:<32} no board");
    }
    println!(
        "views {} (board in {}), sweep {:.2} rad/s RMS in yaw, {:.2} in pitch",
        report.views + report.not_found.len(),
        report.views,
        report.yaw_rate_rms_rad_s,
        report.pitch_rate_rms_rad_s
    );
    println!(
        "cross-correlation: {:.3} ms (r {:.4}); refined on the fixed-board spread: {:.3} ms",
        report.xcorr_delay_ms, report.correlation, report.refined_delay_ms
    );
    println!(
        "spread p95: {:.2} mm at the config's {} ms, {:.2} mm at {:.3} ms",
        report.spread_mm_p95_before, believed, report.spread_mm_p95_after, report.delay_ms
    );
    if let Some(path) = &report.written {
        println!(
            "wrote serial.camera_to_imu_delay_ms = {:.3} into {path}",
            report.delay_ms
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// A principal point less well determined than this (one standard deviation, pixels) gets a
/// hint to take more views.
const PRINCIPAL_POINT_WARN_PX: f64 = 1.0;

/// The `--json` object.
#[derive(Debug, Serialize)]
struct Report {
    views: usize,
    views_used: usize,
    dropped: Vec<String>,
    rms_px: f64,
    mean_px: f64,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    dist: [f64; 5],
    coverage: f64,
    /// One standard deviation of fx, fy, cx, cy (pixels) and of each distortion coefficient.
    std_dev: Intrinsics,
}

fn camera(a: CalibrateCameraArgs) -> Result<ExitCode> {
    let pattern = pattern_of(a.board, a.cols, a.rows, a.square_m);
    // Refuse a bad --config before the (slow) search, not after it.
    let before = match &a.config {
        Some(path) => Some(Config::load(Some(path)).with_context(|| {
            format!("--config {} must load before it is updated", path.display())
        })?),
        None => None,
    };
    let live = if a.live.live {
        Some(calibrate_live::believed(&a.live, a.config.as_deref())?)
    } else {
        None
    };
    let views = match (&a.images, &a.video, open_recording(&a.from)?) {
        _ if live.is_some() => {
            let (instance, cfg) = live.as_ref().expect("checked");
            let (_, cam) = board_and_camera(cfg, a.board, a.cols, a.rows, a.square_m)?;
            calibrate_live::camera_views(&a.live, instance, cfg, &pattern, &cam, a.views.max(1))?
        }
        (Some(dir), _, _) => input::images_in(dir)?,
        (None, Some(video), _) => input::video_frames(video, a.video_step as usize)?,
        (None, None, Some(rec)) => {
            let wanted = rec
                .frame_headers
                .iter()
                .step_by(a.video_step as usize)
                .map(key)
                .collect();
            recorded_views(&rec, &wanted)?
        }
        (None, None, None) => unreachable!("clap requires --images, --video or --recording"),
    };
    let options = Options {
        solve: SolveOptions {
            min_views: a.min_views,
            ..SolveOptions::default()
        },
        ..Options::new(pattern)
    };
    let cal = calibrate(&views, &options)?;
    let sol = &cal.solution;
    let report = Report {
        views: cal.views,
        views_used: sol.views.iter().filter(|v| !v.dropped).count(),
        dropped: sol.dropped(),
        rms_px: sol.rms_px,
        mean_px: sol.mean_px,
        fx: sol.intrinsics.fx,
        fy: sol.intrinsics.fy,
        cx: sol.intrinsics.cx,
        cy: sol.intrinsics.cy,
        dist: sol.intrinsics.dist,
        coverage: cal.coverage.fraction,
        std_dev: sol.std_dev.clone(),
    };
    if let Some(path) = &a.plot {
        let p = plot::draw(&cal, path)?;
        if !a.json {
            println!(
                "plot: {} ({}x{}, residuals drawn x{:.0}; the blue bar is 1 px)",
                path.display(),
                p.size.0,
                p.size.1,
                p.scale
            );
        }
    }
    if let (Some(path), Some(before)) = (&a.config, &before) {
        let (w, h) = cal.image_size;
        if (before.camera.width, before.camera.height) != (w, h) {
            eprintln!(
                "hawkeye: warning: the views are {w}x{h} but {} says camera.width x height = {}x{}; the intrinsics hold for {w}x{h}",
                path.display(),
                before.camera.width,
                before.camera.height
            );
        }
        let origin = path.display().to_string();
        config_write::write_camera_keys(path, &sol.intrinsics, |text| {
            Config::from_toml_str(text, &origin)
                .map(drop)
                .map_err(|e| e.to_string())
        })?;
        if !a.json {
            println!("wrote camera.fx, fy, cx, cy, distortion into {origin}");
        }
    }
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_table(&cal, &report);
    }
    Ok(ExitCode::SUCCESS)
}

fn print_table(cal: &Calibration, r: &Report) {
    println!("{:<32} {:>9} {:>9}", "view", "rms_px", "mean_px");
    for v in &cal.solution.views {
        let line = format!("{:<32} {:>9.3} {:>9.3}", v.name, v.rms_px, v.mean_px);
        if v.dropped {
            println!("{line}  dropped (outlier)");
        } else {
            println!("{line}");
        }
    }
    for name in &cal.not_found {
        println!("{name:<32} {:>9} {:>9}  no board", "-", "-");
    }
    println!(
        "views {} (board in {}, used {}), RMS {:.3} px, mean {:.3} px per point",
        r.views,
        cal.solution.views.len(),
        r.views_used,
        r.rms_px,
        r.mean_px
    );
    println!(
        "fx {:.3}  fy {:.3}  cx {:.3}  cy {:.3}  distortion [{}]",
        r.fx,
        r.fy,
        r.cx,
        r.cy,
        r.dist
            .iter()
            .map(|d| format!("{d:.6}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let sd = &r.std_dev;
    println!(
        "one standard deviation: fx {:.3}  fy {:.3}  cx {:.3}  cy {:.3} px",
        sd.fx, sd.fy, sd.cx, sd.cy
    );
    if sd.cx.max(sd.cy) > PRINCIPAL_POINT_WARN_PX {
        println!(
            "the principal point is known to ±{:.1} px only (more than {PRINCIPAL_POINT_WARN_PX} px): \
             take more views, the board tilted 30–40° and near the image's edges and corners",
            sd.cx.max(sd.cy)
        );
    }
    let cov = &cal.coverage;
    let missing = cov.missing();
    println!(
        "coverage {:.0} % of a {}x{} grid{}",
        100.0 * cov.fraction,
        cov.cols,
        cov.rows,
        if missing.is_empty() {
            String::new()
        } else {
            format!(
                "; never reached (column,row from the top left): {}",
                missing
                    .iter()
                    .map(|(c, r)| format!("{c},{r}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            )
        }
    );
}
