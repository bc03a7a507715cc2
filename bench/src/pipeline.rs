//! `hawkeye bench pipeline`: the real pipeline for a while at a chosen frame rate; its summary
//! is the one `hawkeye run --json` prints. With `--load N` it runs N CPU hogs beside the
//! pipeline; with `--compare-placement` it runs twice under the same load, first with every
//! stage time-shared and then with the CPU placement of `stages.*` (or, where the
//! configuration has none, every stage real time), and reports what placement bought.

use crate::load::CpuHogs;
use crate::{PipelineRunner, RunRequest};
use anyhow::Result;
use hawkeye_shared::config::{SchedPolicy, StageConfig};
use hawkeye_shared::messages::StageId;
use hawkeye_shared::Config;
use serde_json::{json, Value};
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
    /// Seconds to run (each run, when comparing).
    pub duration_s: f64,
    /// The summary is printed as JSON (no live status line).
    pub json: bool,
    /// CPU hogs run beside the pipeline.
    pub load: usize,
    /// Run without and then with CPU placement, same load, and compare.
    pub compare_placement: bool,
}

/// Real-time priorities used when comparing placement and the configuration sets none: the
/// sensor first (it stamps frames and talks to the MCU), then the predictor (short), then the
/// detector (long).
pub const SUGGESTED_RT_PRIORITY: [(StageId, u8); 3] = [
    (StageId::Sensor, 60),
    (StageId::Predictor, 55),
    (StageId::Detector, 50),
];

/// Runs the pipeline of `cfg` as `opts` say; returns the run's exit code and summary.
pub fn run(
    mut cfg: Config,
    opts: PipelineOptions,
    runner: &mut dyn PipelineRunner,
) -> Result<(ExitCode, Value)> {
    if !opts.instance_named {
        cfg.instance = format!("bench{}", std::process::id());
    }
    cfg.camera.fps = opts.fps;
    // Through the TOML again: the configuration's checks see the new frame rate.
    let cfg = Config::from_toml_str(&cfg.to_toml(), "--fps")?;
    let req = RunRequest {
        duration: Duration::from_secs_f64(opts.duration_s),
        json: opts.json,
        max_shots: None,
    };
    let hogs = CpuHogs::start(opts.load);
    let result = if opts.compare_placement {
        compare(cfg, req, runner, opts.load)
    } else {
        runner.run_pipeline(cfg, req).map(|(code, mut summary)| {
            summary["load"] = json!(opts.load);
            (code, summary)
        })
    };
    drop(hogs);
    result
}

/// The two runs of `--compare-placement`; the summary is the placed run's, with
/// `placement_compare` added.
fn compare(
    cfg: Config,
    req: RunRequest,
    runner: &mut dyn PipelineRunner,
    load: usize,
) -> Result<(ExitCode, Value)> {
    let mut unplaced = cfg.clone();
    for id in StageId::ALL {
        clear_placement(stage_mut(&mut unplaced, id));
    }
    let mut placed = cfg;
    let suggested = StageId::ALL
        .iter()
        .all(|&id| !placed.stage(id).has_placement());
    if suggested {
        for (id, prio) in SUGGESTED_RT_PRIORITY {
            let sc = stage_mut(&mut placed, id);
            sc.scheduler = SchedPolicy::Fifo;
            sc.rt_priority = prio;
        }
    }
    tracing::info!("placement comparison: first every stage time-shared, then placed");
    let (code_without, without) = runner.run_pipeline(unplaced, req)?;
    let (code, mut summary) = runner.run_pipeline(placed, req)?;
    let ratio = |key: &str| {
        let a = without["e2e_us"][key].as_f64()?;
        let b = summary["e2e_us"][key].as_f64()?;
        (a > 0.0).then(|| (b / a * 1000.0).round() / 1000.0)
    };
    let report = json!({
        "load": load,
        "suggested": suggested,
        "without": figures(&without),
        "with": figures(&summary),
        "e2e_p99_ratio": ratio("p99"),
        "e2e_p50_ratio": ratio("p50"),
    });
    summary["load"] = json!(load);
    summary["placement_compare"] = report;
    let code = if code_without != ExitCode::SUCCESS {
        code_without
    } else {
        code
    };
    Ok((code, summary))
}

/// The figures of one run that placement can move.
fn figures(summary: &Value) -> Value {
    json!({
        "e2e_us": summary["e2e_us"],
        "capture_to_sent_us": summary["hops_us"]["capture_to_sent"],
        "aim_commands": summary["aim_commands"],
        "sensor_seq_gaps": summary["sensor_seq_gaps"],
        "frames_skipped": summary["frames_skipped"],
        "stages": summary["stages"],
    })
}

fn stage_mut(cfg: &mut Config, id: StageId) -> &mut StageConfig {
    match id {
        StageId::Sensor => &mut cfg.stages.sensor,
        StageId::Detector => &mut cfg.stages.detector,
        StageId::Predictor => &mut cfg.stages.predictor,
    }
}

fn clear_placement(sc: &mut StageConfig) {
    let keep = StageConfig {
        restart: sc.restart,
        program: std::mem::take(&mut sc.program),
        args: std::mem::take(&mut sc.args),
        ..StageConfig::default()
    };
    *sc = keep;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fake_summary(p99: f64) -> Value {
        json!({"e2e_us": {"p50": p99 / 2.0, "p99": p99, "max": p99 * 2.0},
               "hops_us": {"capture_to_sent": {"p99": p99}}, "aim_commands": 10,
               "sensor_seq_gaps": 0, "frames_skipped": 0, "stages": []})
    }

    #[test]
    fn comparing_runs_unplaced_then_placed_and_reports_the_ratio() {
        let mut seen: Vec<Config> = Vec::new();
        let mut runner = |cfg: Config, _req: RunRequest| {
            let p99 = if cfg.stages.detector.has_placement() {
                5000.0
            } else {
                14000.0
            };
            seen.push(cfg);
            Ok((ExitCode::SUCCESS, fake_summary(p99)))
        };
        let mut cfg = Config::default();
        cfg.stages.detector.args = vec!["--x".into()];
        let opts = PipelineOptions {
            instance_named: true,
            fps: 100.0,
            duration_s: 0.1,
            json: true,
            load: 1,
            compare_placement: true,
        };
        let (_, summary) = run(cfg, opts, &mut runner).unwrap();
        assert_eq!(seen.len(), 2);
        assert!(StageId::ALL
            .iter()
            .all(|&id| !seen[0].stage(id).has_placement()));
        assert_eq!(seen[1].stages.sensor.scheduler, SchedPolicy::Fifo);
        assert_eq!(seen[1].stages.sensor.rt_priority, 60);
        assert_eq!(
            seen[0].stages.detector.args,
            ["--x"],
            "other stage keys are kept"
        );
        let pc = &summary["placement_compare"];
        assert_eq!(pc["suggested"], true);
        assert_eq!(pc["load"], 1);
        assert_eq!(pc["e2e_p99_ratio"].as_f64(), Some(0.357));
        assert_eq!(summary["e2e_us"]["p99"].as_f64(), Some(5000.0));
    }

    #[test]
    fn a_configured_placement_is_the_one_compared() {
        let mut seen: Vec<Config> = Vec::new();
        let mut runner = |cfg: Config, _req: RunRequest| {
            seen.push(cfg);
            Ok((ExitCode::SUCCESS, fake_summary(1000.0)))
        };
        let mut cfg = Config::default();
        cfg.stages.sensor.nice = -5;
        let opts = PipelineOptions {
            instance_named: true,
            fps: 100.0,
            duration_s: 0.1,
            json: true,
            load: 0,
            compare_placement: true,
        };
        let (_, summary) = run(cfg, opts, &mut runner).unwrap();
        assert_eq!(seen[0].stages.sensor.nice, 0);
        assert_eq!(seen[1].stages.sensor.nice, -5);
        assert_eq!(seen[1].stages.detector.scheduler, SchedPolicy::Other);
        assert_eq!(summary["placement_compare"]["suggested"], false);
    }
}
