//! `hawkeye bench record`: what recording costs the pipeline, measured by [`crate::attach`] in
//! alternating windows of one run: `none` (no recorder) and `recording` (`hawkeye record
//! --frames raw`, every frame as it was captured, Bayer at one byte a pixel by default). The
//! recorder must never cost the sensor a frame; a recorder that falls behind drops (and
//! counts) recorded frames instead.

use crate::attach::{self, AttachOptions, ModeFigures, Tool};
use anyhow::{bail, Result};
use hawkeye_shared::Config;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// What `bench record --json` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecordBenchReport {
    /// Arena frame rate.
    pub fps: f64,
    /// Seconds measured per window.
    pub window_s: f64,
    /// Rounds of the two modes.
    pub rounds: usize,
    /// The frames' pixel format (`camera.pixel_format`).
    pub pixel_format: String,
    /// Figures per mode (`none`, `recording`).
    pub modes: BTreeMap<String, ModeFigures>,
    /// p99 while recording over p99 without.
    pub p99_ratio: f64,
    /// Median while recording over the median without.
    pub p50_ratio: f64,
    /// Frames the sensor lost while recording, less those it lost without: what recording
    /// cost the sensor (0 is the target).
    pub sensor_frames_lost_to_recording: i64,
    /// Share of the frames published while recording that the recorder dropped.
    pub recorder_drop_share: f64,
}

/// Runs the bench with the pipeline of `cfg` (its arena) at `fps`.
///
/// # Errors
/// The pipeline or the recorder does not start, or no command reaches the MCU.
pub fn run(cfg: Config, opts: &AttachOptions, exe: &Path) -> Result<RecordBenchReport> {
    let pixel_format = format!("{:?}", cfg.camera.pixel_format);
    let modes = [
        ("none", Tool::Nothing),
        ("recording", Tool::Recorder { frames: "raw" }),
    ];
    let modes = attach::run(cfg, opts, &modes, exe)?;
    let (none, rec) = (&modes["none"], &modes["recording"]);
    if none.commands == 0 || rec.commands == 0 {
        bail!(
            "no commands were measured (none: {}, recording: {})",
            none.commands,
            rec.commands
        );
    }
    let seen = rec.frames_recorded + rec.frames_dropped;
    Ok(RecordBenchReport {
        fps: opts.fps,
        window_s: opts.window_s,
        rounds: opts.rounds,
        pixel_format,
        p99_ratio: attach::ratio(rec.p99_us, none.p99_us),
        p50_ratio: attach::ratio(rec.p50_us, none.p50_us),
        sensor_frames_lost_to_recording: rec.sensor_frames_lost as i64
            - none.sensor_frames_lost as i64,
        recorder_drop_share: if seen == 0 {
            0.0
        } else {
            (rec.frames_dropped as f64 / seen as f64 * 1000.0).round() / 1000.0
        },
        modes,
    })
}
