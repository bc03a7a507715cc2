//! `hawkeye bench ...`: figures, never asserted by tests.

pub mod detect;
pub mod real;
pub mod rune;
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
            max_shots: None,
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
    /// Seconds from the first frame with a target in view to the first hit.
    first_hit_s: Option<f64>,
}

fn aim_run(cfg: &Config, mode: PredictorMode, shots: u64, tag: &str) -> Result<AimRun> {
    let mut cfg = cfg.clone();
    cfg.predictor.mode = mode;
    cfg.instance = format!("aim{}{tag}", std::process::id());
    // Stops at exactly `shots` fired projectiles; the duration only bounds a run whose fire
    // rule (rightly) holds fire most of the time: the shooter fires at most `fire_rate_hz`.
    let secs = 10.0 + shots as f64 / cfg.sim.fire_rate_hz.max(0.1) * 6.0;
    let (_, summary) = run_pipeline(
        cfg,
        RunOptions {
            duration: Some(Duration::from_secs_f64(secs)),
            json: true,
            max_shots: Some(shots),
        },
    )?;
    let fired = summary["shots"].as_u64().unwrap_or(0);
    if fired < shots {
        // A run that runs out of time before its shots: say what the pipeline did, so a rare
        // one (fire held nearly all run) can be told apart from a slow one after the fact.
        let aim = &summary["aim"];
        tracing::warn!(
            "bench aim: the {} run fired {fired} of {shots} shots in {secs:.0} s: {} frames \
             published, {} detected, {} aim commands, virtual on-plate {} of {} (miss p50 {} \
             mm), detection recall {}, stages {}, MCU link {}; whole summary: {summary}",
            if mode == PredictorMode::Baseline {
                "baseline"
            } else {
                "main"
            },
            summary["frames_published"],
            summary["frames_detected"],
            summary["aim_commands"],
            aim["on_plate"],
            aim["scored"],
            aim["miss_mm"]["p50"],
            summary["detection"]["recall"],
            summary["stages"],
            summary["serial"],
        );
    }
    Ok(AimRun {
        shots: fired,
        hits: summary["hits"].as_u64().unwrap_or(0),
        miss_sum_m: summary["shot_miss_sum_m"].as_f64().unwrap_or(0.0),
        first_hit_s: summary["time_to_first_hit_s"].as_f64(),
    })
}

/// The file of a named scenario (`config/scenarios/NAME.toml`, looked up in the working
/// directory, then in the source tree hawkeye was built from, then next to the executable), or
/// `name` itself when it is a `.toml` path.
fn scenario_path(name: &str) -> Result<std::path::PathBuf> {
    use std::path::PathBuf;
    if name.ends_with(".toml") {
        return Ok(PathBuf::from(name));
    }
    let file = format!("{name}.toml");
    let mut dirs = vec![
        PathBuf::from("config/scenarios"),
        PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/scenarios")),
    ];
    if let Ok(exe) = std::env::current_exe() {
        if let Some(root) = exe
            .parent()
            .and_then(|d| d.parent())
            .and_then(|d| d.parent())
        {
            dirs.push(root.join("config/scenarios"));
        }
    }
    if let Some(found) = dirs.iter().map(|d| d.join(&file)).find(|p| p.is_file()) {
        return Ok(found);
    }
    let known: Vec<String> = dirs
        .iter()
        .filter_map(|d| std::fs::read_dir(d).ok())
        .next()
        .map(|entries| {
            let mut v: Vec<String> = entries
                .flatten()
                .filter_map(|e| {
                    let n = e.file_name().to_string_lossy().into_owned();
                    n.strip_suffix(".toml").map(str::to_string)
                })
                .collect();
            v.sort();
            v
        })
        .unwrap_or_default();
    anyhow::bail!(
        "no scenario {name:?} (looked for {file} in {}); known scenarios: {}; or pass a path to a .toml file",
        dirs.iter()
            .map(|d| d.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        known.join(", ")
    )
}

/// `hawkeye bench aim`: the pipeline as configured (predict mode) and then the baseline
/// (`predictor.mode = "baseline"`) on the same scenario.
pub fn execute_aim(args: BenchAimArgs) -> Result<ExitCode> {
    let path = scenario_path(&args.scenario)?;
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

#[cfg(test)]
mod scenario_tests {
    use super::scenario_path;

    #[test]
    fn named_scenarios_resolve_from_any_directory_and_unknown_ones_list_the_known() {
        // Tests run in the crate directory, where config/scenarios is not: the source tree
        // fallback finds it.
        let p = scenario_path("spin-7").unwrap();
        assert!(
            p.is_file() && p.ends_with("config/scenarios/spin-7.toml"),
            "{p:?}"
        );
        let err = scenario_path("no-such-scenario").unwrap_err().to_string();
        assert!(
            err.contains("no-such-scenario") && err.contains("spin-14"),
            "{err}"
        );
        assert_eq!(
            scenario_path("/tmp/x.toml").unwrap(),
            std::path::PathBuf::from("/tmp/x.toml")
        );
    }
}
