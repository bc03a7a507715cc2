//! `hawkeye bench ...`: figures, never asserted by tests.

pub mod detect;
pub mod real;
pub mod scene;
pub mod transport;

use crate::cli::{BenchPipelineArgs, BenchSerialArgs, BenchTransportArgs};
use crate::run::{load_config, run_pipeline, RunOptions};
use anyhow::{Context, Result};
use hawkeye_shared::Config;
use std::process::ExitCode;
use std::time::Duration;

/// `hawkeye bench transport`.
pub fn execute_transport(args: BenchTransportArgs) -> Result<ExitCode> {
    let exe = std::env::current_exe().context("locating the hawkeye executable")?;
    let report = transport::run(args.samples, &exe)?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!("{}", report.to_table());
    }
    Ok(ExitCode::SUCCESS)
}

/// `hawkeye bench pipeline`.
pub fn execute_pipeline(args: BenchPipelineArgs) -> Result<ExitCode> {
    let mut cfg = load_config(&args.instance)?;
    if args.instance.instance.is_none() {
        cfg.instance = format!("bench{}", std::process::id());
    }
    cfg.camera.fps = args.fps;
    let cfg = Config::from_toml_str(&cfg.to_toml(), "--fps")?;
    let (code, summary) = run_pipeline(
        cfg,
        RunOptions {
            duration: Some(Duration::from_secs_f64(args.duration)),
            json: args.json,
        },
    )?;
    if args.json {
        println!("{summary}");
    } else {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    }
    Ok(code)
}

/// `hawkeye bench serial`.
pub fn execute_serial(args: BenchSerialArgs) -> Result<ExitCode> {
    if !(0.0..=1.0).contains(&args.corruption) {
        anyhow::bail!("--corruption {} must be within 0..=1", args.corruption);
    }
    let report = hawkeye_shared::protocol::bench_parser(args.bytes, args.corruption, args.seed);
    if args.json {
        println!("{}", report.to_json());
    } else {
        println!("{}", report.to_table());
    }
    Ok(ExitCode::SUCCESS)
}
