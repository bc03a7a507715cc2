//! `hawkeye bench ...` and the hidden `hawkeye bench-peer`: the flags become the options of
//! `hawkeye_bench`, which measures; this module prints its reports (one JSON object with
//! `--json`, else pretty JSON or a table) and lends it [`run::run_pipeline`] for the benches
//! that run the pipeline.

use crate::cli::{
    BenchAimArgs, BenchCommand, BenchDetectArgs, BenchPeerArgs, BenchPipelineArgs, BenchRuneArgs,
    BenchSerialArgs, BenchTransportArgs, RuneBenchMode,
};
use crate::run::{self, RunOptions};
use anyhow::{Context, Result};
use hawkeye_bench::detect::{DetectOptions, BACKENDS};
use hawkeye_bench::pipeline::PipelineOptions;
use hawkeye_bench::rune::{RuneKind, RuneOptions};
use hawkeye_bench::transport::PeerArgs;
use hawkeye_bench::{aim, detect, pipeline, rune, serial, transport, RunRequest};
use hawkeye_shared::stage::EXIT_CONFIG;
use hawkeye_shared::Config;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Runs one `hawkeye bench` subcommand.
pub fn execute(command: BenchCommand) -> Result<ExitCode> {
    match command {
        BenchCommand::Transport(a) => execute_transport(a),
        BenchCommand::Pipeline(a) => execute_pipeline(a),
        BenchCommand::View(a) => execute_view(a),
        BenchCommand::Record(a) => execute_record(a),
        BenchCommand::Aim(a) => execute_aim(a),
        BenchCommand::Serial(a) => execute_serial(a),
        BenchCommand::Detect(a) => execute_detect(a),
        BenchCommand::Rune(a) => execute_rune(a),
        BenchCommand::Calibrate(a) => execute_calibrate(a),
    }
}

/// `hawkeye bench calibrate`.
fn execute_calibrate(args: crate::cli::BenchCalibrateArgs) -> Result<ExitCode> {
    let cfg = args.instance.load_config()?;
    let opts = hawkeye_bench::calibrate::CalibrateBenchOptions {
        seed: args.seed,
        dump: args.dump,
        aim_shots: args.aim_shots,
        aim_scenario: args.aim_scenario,
        board: crate::calibrate::board_kind(args.board),
        shutter: hawkeye_bench::calibrate::Shutter {
            blur_samples: args.motion_blur_samples,
            readout_ms: args.readout_ms,
            ..Default::default()
        },
    };
    if !(0.0..=100.0).contains(&args.readout_ms) {
        anyhow::bail!(
            "--readout-ms {} is outside 0..=100 (a camera reads its rows out in 5–30 ms)",
            args.readout_ms
        );
    }
    let mut runner = run_pipeline;
    let report = hawkeye_bench::calibrate::run(&cfg, &opts, Some(&mut runner))?;
    print_json(&report, args.json)?;
    Ok(ExitCode::SUCCESS)
}

/// `hawkeye bench record`.
fn execute_record(args: crate::cli::BenchRecordArgs) -> Result<ExitCode> {
    let mut cfg = args.instance.load_config()?;
    if !args.configured_format {
        cfg.camera.pixel_format = hawkeye_shared::config::CameraPixelFormat::BayerRg8;
    }
    let exe = std::env::current_exe().context("locating the hawkeye executable")?;
    let opts = hawkeye_bench::attach::AttachOptions {
        fps: args.fps,
        window_s: args.window,
        rounds: args.rounds.max(1),
    };
    let report = hawkeye_bench::record::run(cfg, &opts, &exe)?;
    print_json(&report, args.json)?;
    Ok(ExitCode::SUCCESS)
}

/// `hawkeye bench view`.
fn execute_view(args: crate::cli::BenchViewArgs) -> Result<ExitCode> {
    let cfg = args.instance.load_config()?;
    let exe = std::env::current_exe().context("locating the hawkeye executable")?;
    let opts = hawkeye_bench::view::ViewBenchOptions {
        fps: args.fps,
        window_s: args.window,
        rounds: args.rounds.max(1),
        view_fps: args.view_fps,
    };
    let report = hawkeye_bench::view::run(cfg, &opts, &exe)?;
    print_json(&report, args.json)?;
    Ok(ExitCode::SUCCESS)
}

/// The supervisor's `run` as the benches' way to run the pipeline.
fn run_pipeline(cfg: Config, req: RunRequest) -> Result<(ExitCode, serde_json::Value)> {
    run_pipeline_plotting(cfg, req, None)
}

/// [`run_pipeline`], writing the run's latency.png into `plot` at its end.
fn run_pipeline_plotting(
    cfg: Config,
    req: RunRequest,
    plot: Option<PathBuf>,
) -> Result<(ExitCode, serde_json::Value)> {
    run::run_pipeline(
        cfg,
        RunOptions {
            duration: Some(req.duration),
            json: req.json,
            max_shots: req.max_shots,
            plot,
        },
    )
}

/// Makes the `--plot` folder (before the bench runs, so a bad one fails at once).
fn plot_dir(dir: Option<&Path>) -> Result<()> {
    if let Some(d) = dir {
        std::fs::create_dir_all(d)
            .with_context(|| format!("creating the plot folder {}", d.display()))?;
    }
    Ok(())
}

/// Prints `report`: one line of JSON with `--json`, else pretty-printed.
fn print_json(report: &impl Serialize, json: bool) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string(report)?);
    } else {
        println!("{}", serde_json::to_string_pretty(report)?);
    }
    Ok(())
}

/// `hawkeye bench transport`.
fn execute_transport(args: BenchTransportArgs) -> Result<ExitCode> {
    let exe = std::env::current_exe().context("locating the hawkeye executable")?;
    let report = transport::run(args.samples, &exe)?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!("{}", report.to_table());
    }
    Ok(ExitCode::SUCCESS)
}

/// `hawkeye bench-peer`: the receiving side of `bench transport`.
pub fn execute_peer(a: BenchPeerArgs) -> Result<ExitCode> {
    transport::run_peer(&PeerArgs {
        transport: a.transport,
        bytes: a.bytes,
        samples: a.samples,
        instance: a.instance,
        socket: a.socket,
    })?;
    Ok(ExitCode::SUCCESS)
}

/// `hawkeye bench pipeline`: prints the run's summary (the `run --json` object).
fn execute_pipeline(args: BenchPipelineArgs) -> Result<ExitCode> {
    let cfg = args.instance.load_config()?;
    let opts = PipelineOptions {
        instance_named: args.instance.instance.is_some(),
        fps: args.fps,
        duration_s: args.duration,
        json: args.json,
        load: args.load,
        compare_placement: args.compare_placement,
    };
    let plot = args.plot;
    let mut runner = |cfg, req| run_pipeline_plotting(cfg, req, plot.clone());
    let (code, summary) = pipeline::run(cfg, opts, &mut runner)?;
    print_json(&summary, args.json)?;
    Ok(code)
}

/// `hawkeye bench aim`.
fn execute_aim(args: BenchAimArgs) -> Result<ExitCode> {
    plot_dir(args.plot.as_deref())?;
    let report = aim::run(&args.scenario, args.shots, &mut run_pipeline)?;
    print_json(&report, args.json)?;
    if let Some(dir) = &args.plot {
        let png = aim::plot(dir, &report)?;
        tracing::info!("wrote {}", png.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// `hawkeye bench serial`.
fn execute_serial(args: BenchSerialArgs) -> Result<ExitCode> {
    let report = serial::run(args.bytes, args.corruption, args.seed)?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!("{}", report.to_table());
    }
    Ok(ExitCode::SUCCESS)
}

/// `hawkeye bench detect`; an unknown `--backend` is a usage error (exit 2).
fn execute_detect(args: BenchDetectArgs) -> Result<ExitCode> {
    if !BACKENDS.contains(&args.backend.as_str()) {
        eprintln!(
            "hawkeye: --backend {:?} is not a detector backend; use classical or keypoint",
            args.backend
        );
        return Ok(ExitCode::from(EXIT_CONFIG));
    }
    let cfg = args.instance.load_config()?;
    let opts = DetectOptions {
        backend: args.backend,
        frames: args.frames,
        seed: args.seed,
        number_folds: args.number_folds,
        real_misses: args.real_misses,
    };
    plot_dir(args.plot.as_deref())?;
    let report = detect::run(cfg, &opts)?;
    print_json(&report, args.json)?;
    if let Some(dir) = &args.plot {
        let png = dir.join("detect.png");
        hawkeye_bench::plot::detection(&png, &report.by_distance, &report.by_view_angle)?;
        tracing::info!("wrote {}", png.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// `hawkeye bench rune`.
fn execute_rune(args: BenchRuneArgs) -> Result<ExitCode> {
    let opts = RuneOptions {
        kind: args.mode.map(|m| match m {
            RuneBenchMode::Small => RuneKind::Small,
            RuneBenchMode::Big => RuneKind::Big,
        }),
        scenario: args.scenario.clone(),
        trials: args.trials,
        closed_loop_trials: args.closed_loop_trials,
        noise_frames: args.noise_frames,
        closed_loop_s: args.closed_loop_s,
        noise_deg: args.noise_deg,
        seed: args.seed,
    };
    plot_dir(args.plot.as_deref())?;
    let report = rune::run(&opts, &mut run_pipeline)?;
    print_json(&report, args.json)?;
    if let Some(dir) = &args.plot {
        let png = rune::plot(&opts, dir)?;
        tracing::info!("wrote {}", png.display());
    }
    Ok(ExitCode::SUCCESS)
}
