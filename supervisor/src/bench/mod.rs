//! `hawkeye bench ...`: figures, never asserted by tests.

pub mod detect;
pub mod real;
pub mod scene;
pub mod transport;

use crate::cli::{BenchAimArgs, BenchPipelineArgs, BenchSerialArgs, BenchTransportArgs};
use crate::run::{load_config, run_pipeline, RunOptions};
use anyhow::{Context, Result};
use hawkeye_shared::config::PredictorMode;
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

/// One closed-loop run of `bench aim`: shots, hits, summed miss, first hit.
struct AimRun {
    shots: u64,
    hits: u64,
    miss_sum_m: f64,
    first_hit_s: Option<f64>,
}

fn aim_run(cfg: &Config, mode: PredictorMode, shots: u64, tag: &str) -> Result<AimRun> {
    let mut cfg = cfg.clone();
    cfg.predictor.mode = mode;
    cfg.instance = format!("aim{}{tag}", std::process::id());
    // The shooter fires at most `fire_rate_hz`; the fire rule passes up some chances.
    let secs = 3.0 + shots as f64 / cfg.sim.fire_rate_hz.max(0.1) * 1.6;
    let (_, summary) = run_pipeline(
        cfg,
        RunOptions {
            duration: Some(Duration::from_secs_f64(secs)),
            json: true,
        },
    )?;
    Ok(AimRun {
        shots: summary["shots"].as_u64().unwrap_or(0),
        hits: summary["hits"].as_u64().unwrap_or(0),
        miss_sum_m: summary["shot_miss_sum_m"].as_f64().unwrap_or(0.0),
        first_hit_s: summary["first_hit_s"].as_f64(),
    })
}

/// `hawkeye bench aim`: the pipeline as configured (predict mode) and then the baseline
/// (`predictor.mode = "baseline"`) on the same scenario.
pub fn execute_aim(args: BenchAimArgs) -> Result<ExitCode> {
    let path = if args.scenario.ends_with(".toml") {
        std::path::PathBuf::from(&args.scenario)
    } else {
        std::path::PathBuf::from(format!("config/scenarios/{}.toml", args.scenario))
    };
    let cfg = Config::load(Some(&path))
        .with_context(|| format!("loading scenario {}", path.display()))?;
    let name = path
        .file_stem()
        .map_or(args.scenario.clone(), |s| s.to_string_lossy().into_owned());
    let main = aim_run(&cfg, PredictorMode::Predict, args.shots, "p")?;
    let base = aim_run(&cfg, PredictorMode::Baseline, args.shots, "b")?;
    let rate = |r: &AimRun| {
        if r.shots == 0 {
            0.0
        } else {
            r.hits as f64 / r.shots as f64
        }
    };
    let v = serde_json::json!({
        "scenario": name,
        "shots": main.shots,
        "hits": main.hits,
        "hit_rate": (rate(&main) * 1e4).round() / 1e4,
        "baseline_hit_rate": (rate(&base) * 1e4).round() / 1e4,
        "mean_miss_m": if main.shots > 0 { ((main.miss_sum_m / main.shots as f64) * 1e4).round() / 1e4 } else { 0.0 },
        "time_to_first_hit_s": main.first_hit_s.map(|t| (t * 1e3).round() / 1e3),
    });
    if args.json {
        println!("{v}");
    } else {
        println!("{}", serde_json::to_string_pretty(&v)?);
    }
    Ok(ExitCode::SUCCESS)
}
