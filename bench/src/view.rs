//! `hawkeye bench view`: what the live view costs the pipeline, measured by [`crate::attach`]
//! in alternating windows of one run:
//!
//! - `none`: no view process;
//! - `idle`: `hawkeye view` running, nobody watching (it holds no frame subscriber);
//! - `watched`: a client fetching frames the way the page does (long poll for the overlay, then
//!   the JPEG), as fast as the view serves them.
//!
//! The watching client runs in the bench's process, as a browser would on the laptop, so its
//! own CPU is not the view's; on a 2-core machine everything still shares the cores.

use crate::attach::{self, AttachOptions, ModeFigures, Tool};
use anyhow::{bail, Result};
use hawkeye_shared::Config;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// The modes, in the order each round runs them.
pub const MODES: [&str; 3] = ["none", "idle", "watched"];

/// What `bench view` runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewBenchOptions {
    /// Frame rate of the arena.
    pub fps: f64,
    /// Seconds measured per window.
    pub window_s: f64,
    /// Rounds of the three modes.
    pub rounds: usize,
    /// Most frames a second the view serves (`hawkeye view --fps`).
    pub view_fps: f64,
}

/// What `bench view --json` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ViewBenchReport {
    /// Arena frame rate.
    pub fps: f64,
    /// Seconds measured per window.
    pub window_s: f64,
    /// Rounds of the three modes.
    pub rounds: usize,
    /// The view's frame cap.
    pub view_fps: f64,
    /// Figures per mode (`none`, `idle`, `watched`).
    pub modes: BTreeMap<String, ModeFigures>,
    /// p99 with the view idle over p99 without it.
    pub p99_ratio_idle: f64,
    /// p99 with the view watched over p99 without it.
    pub p99_ratio_watched: f64,
    /// Median with the view watched over the median without it.
    pub p50_ratio_watched: f64,
    /// Frames a second the watching client received.
    pub served_fps: f64,
}

/// Runs the bench with the pipeline of `cfg` (its arena), the `hawkeye` executable `exe`.
///
/// # Errors
/// The pipeline or the view does not start, or no command reaches the MCU.
pub fn run(cfg: Config, opts: &ViewBenchOptions, exe: &Path) -> Result<ViewBenchReport> {
    let modes = [
        (MODES[0], Tool::Nothing),
        (
            MODES[1],
            Tool::View {
                fps: opts.view_fps,
                watched: false,
            },
        ),
        (
            MODES[2],
            Tool::View {
                fps: opts.view_fps,
                watched: true,
            },
        ),
    ];
    let a = AttachOptions {
        fps: opts.fps,
        window_s: opts.window_s,
        rounds: opts.rounds,
    };
    let modes = attach::run(cfg, &a, &modes, exe)?;
    let (none, idle, watched) = (&modes["none"], &modes["idle"], &modes["watched"]);
    if none.commands == 0 || watched.commands == 0 {
        bail!(
            "no commands were measured (none: {}, watched: {})",
            none.commands,
            watched.commands
        );
    }
    let measured_s = opts.window_s * opts.rounds as f64;
    Ok(ViewBenchReport {
        fps: opts.fps,
        window_s: opts.window_s,
        rounds: opts.rounds,
        view_fps: opts.view_fps,
        p99_ratio_idle: attach::ratio(idle.p99_us, none.p99_us),
        p99_ratio_watched: attach::ratio(watched.p99_us, none.p99_us),
        p50_ratio_watched: attach::ratio(watched.p50_us, none.p50_us),
        served_fps: (watched.frames_served as f64 / measured_s * 10.0).round() / 10.0,
        modes,
    })
}
