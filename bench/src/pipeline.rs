//! `hawkeye bench pipeline`: the real pipeline for a while at a chosen frame rate; its summary
//! is the one `hawkeye run --json` prints.

use crate::{PipelineRunner, RunRequest};
use anyhow::Result;
use hawkeye_shared::Config;
use std::process::ExitCode;
use std::time::Duration;

/// What `bench pipeline` runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipelineOptions {
    /// The instance was named on the command line (else the bench runs as `bench<pid>`, beside
    /// any pipeline already running under the configured name).
    pub instance_named: bool,
    /// Frame rate (`camera.fps`).
    pub fps: f64,
    /// Seconds to run.
    pub duration_s: f64,
    /// The summary is printed as JSON (no live status line).
    pub json: bool,
}

/// Runs the pipeline of `cfg` as `opts` say; returns the run's exit code and summary.
pub fn run(
    mut cfg: Config,
    opts: PipelineOptions,
    runner: &mut dyn PipelineRunner,
) -> Result<(ExitCode, serde_json::Value)> {
    if !opts.instance_named {
        cfg.instance = format!("bench{}", std::process::id());
    }
    cfg.camera.fps = opts.fps;
    // Through the TOML again: the configuration's checks see the new frame rate.
    let cfg = Config::from_toml_str(&cfg.to_toml(), "--fps")?;
    runner.run_pipeline(
        cfg,
        RunRequest {
            duration: Duration::from_secs_f64(opts.duration_s),
            json: opts.json,
            max_shots: None,
        },
    )
}
