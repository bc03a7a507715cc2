//! `hawkeye bench aim`: closed-loop hit rate on one arena scenario, the pipeline as configured
//! (predict mode) against the aim-where-it-is-now baseline (`predictor.mode = "baseline"`) and
//! against the limit: the oracle ([`hawkeye_sim::oracle`]), the same arena's gimbal, shooter and
//! dispersion aimed by the truth, so `hit_rate / oracle_hit_rate` says how much of what is
//! physically hittable hawkeye hits.

use crate::plot::{self, AimRates};
use crate::scenario::scenario_path;
use crate::{PipelineRunner, RunRequest};
use anyhow::{Context, Result};
use hawkeye_shared::config::PredictorMode;
use hawkeye_shared::Config;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// One closed-loop run of `bench aim`: shots, hits, summed miss, first hit.
pub(crate) struct AimRun {
    /// Projectiles fired.
    pub(crate) shots: u64,
    /// Of them, hits.
    pub(crate) hits: u64,
    miss_sum_m: f64,
    /// Seconds from the first frame with a target in view to the first hit.
    first_hit_s: Option<f64>,
}

/// Runs the pipeline on `cfg` in `mode` until `shots` are fired (or the time bound); `tag`
/// makes the instance name unique.
pub(crate) fn aim_run(
    cfg: &Config,
    mode: PredictorMode,
    shots: u64,
    tag: &str,
    runner: &mut dyn PipelineRunner,
) -> Result<AimRun> {
    let mut cfg = cfg.clone();
    cfg.predictor.mode = mode;
    cfg.instance = format!("aim{}{tag}", std::process::id());
    let secs = run_seconds(&cfg, shots);
    let (_, summary) = runner.run_pipeline(
        cfg,
        RunRequest {
            duration: Duration::from_secs_f64(secs),
            json: true,
            max_shots: Some(shots),
        },
    )?;
    let fired = summary["shots"].as_u64().unwrap_or(0);
    let which = if mode == PredictorMode::Baseline {
        "baseline"
    } else {
        "main"
    };
    if fired == 0 {
        // No shot, no hit rate: reporting 0 would read as an aim that misses everything.
        anyhow::bail!(
            "bench aim: the {which} run fired no shot in {secs:.0} s ({} frames published, {} \
             aim commands, stages {}): there is no hit rate to report. A run whose stages did \
             not start in time (a machine too busy) shows it in the stages; rerun it",
            summary["frames_published"],
            summary["aim_commands"],
            summary["stages"],
        );
    }
    if fired < shots {
        // A run that runs out of time before its shots: say what the pipeline did, so a rare
        // one (fire held nearly all run) can be told apart from a slow one after the fact.
        let aim = &summary["aim"];
        tracing::warn!(
            "bench aim: the {which} run fired {fired} of {shots} shots in {secs:.0} s: {} frames \
             published, {} detected, {} aim commands, virtual on-plate {} of {} (miss p50 {} \
             mm), detection recall {}, stages {}, MCU link {}; whole summary: {summary}",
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

/// The longest a run may take, seconds: it stops at exactly `shots` fired projectiles; the
/// duration only bounds a run whose fire rule (rightly) holds fire most of the time (the
/// shooter fires at most `fire_rate_hz`).
fn run_seconds(cfg: &Config, shots: u64) -> f64 {
    10.0 + shots as f64 / cfg.sim.fire_rate_hz.max(0.1) * 6.0
}

/// Runs `bench aim` on `scenario` (a name under `config/scenarios` or a `.toml` path), `shots`
/// shots in each run; returns the report: {"scenario","shots","hits","hit_rate",
/// "baseline_hit_rate","mean_miss_m","time_to_first_hit_s","oracle_hit_rate","oracle_shots",
/// "oracle_strategy","oracle_mean_miss_m","hit_rate_of_oracle"} (the oracle aims at the enemy
/// robots, or at the rune's lit target; its fields are null when it fires no shot).
pub fn run(
    scenario: &str,
    shots: u64,
    runner: &mut dyn PipelineRunner,
) -> Result<serde_json::Value> {
    let path = scenario_path(scenario)?;
    let cfg = Config::load(Some(&path))
        .with_context(|| format!("loading scenario {}", path.display()))?;
    let name = path
        .file_stem()
        .map_or(scenario.to_string(), |s| s.to_string_lossy().into_owned());
    let main = aim_run(&cfg, PredictorMode::Predict, shots, "p", runner)?;
    let base = aim_run(&cfg, PredictorMode::Baseline, shots, "b", runner)?;
    let oracle = hawkeye_sim::oracle::run(&cfg, shots, run_seconds(&cfg, shots));
    let round4 = |v: f64| (v * 1e4).round() / 1e4;
    let rate = |r: &AimRun| {
        if r.shots == 0 {
            0.0
        } else {
            r.hits as f64 / r.shots as f64
        }
    };
    Ok(serde_json::json!({
        "scenario": name,
        "shots": main.shots,
        "hits": main.hits,
        "hit_rate": round4(rate(&main)),
        "baseline_hit_rate": round4(rate(&base)),
        "mean_miss_m": if main.shots > 0 { round4(main.miss_sum_m / main.shots as f64) } else { 0.0 },
        "time_to_first_hit_s": main.first_hit_s.map(|t| (t * 1e3).round() / 1e3),
        "oracle_hit_rate": oracle.map(|o| round4(o.hit_rate())),
        "oracle_shots": oracle.map(|o| o.shots),
        "oracle_strategy": oracle.map(|o| o.strategy.name()),
        "oracle_mean_miss_m": oracle.filter(|o| o.shots > 0).map(|o| round4(o.miss_sum_m / o.shots as f64)),
        "hit_rate_of_oracle": oracle.filter(|o| o.hits > 0).map(|o| round4(rate(&main) / o.hit_rate())),
    }))
}

/// `bench aim --plot DIR`: keeps `report` (the object [`run`] returns) as
/// `DIR/aim-SCENARIO.json` and draws every report kept in `DIR` into `DIR/aim.png`, one group
/// of bars per scenario in name order, so `bench aim` run on several scenarios into one folder
/// collects them in one picture. Returns the PNG's path.
pub fn plot(dir: &Path, report: &serde_json::Value) -> Result<PathBuf> {
    let name = report["scenario"].as_str().unwrap_or("scenario");
    let kept = dir.join(format!("aim-{name}.json"));
    std::fs::write(&kept, format!("{report}\n"))
        .with_context(|| format!("writing {}", kept.display()))?;
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("aim-") && n.ends_with(".json"))
        })
        .collect();
    files.sort();
    let mut rows = Vec::new();
    for f in &files {
        let parsed = std::fs::read_to_string(f)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
        let row = parsed.as_ref().and_then(|r| {
            Some(AimRates {
                scenario: r["scenario"].as_str()?.to_string(),
                hit_rate: r["hit_rate"].as_f64()?,
                baseline_hit_rate: r["baseline_hit_rate"].as_f64()?,
                oracle_hit_rate: r["oracle_hit_rate"].as_f64(),
            })
        });
        match row {
            Some(row) => rows.push(row),
            None => tracing::warn!(
                "{} is no bench aim report; left out of the plot",
                f.display()
            ),
        }
    }
    let png = dir.join("aim.png");
    plot::aim_hit_rates(&png, &rows)?;
    Ok(png)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::process::ExitCode;

    /// A runner that answers every run with the summary `summary`.
    fn answering(
        summary: serde_json::Value,
    ) -> impl FnMut(Config, RunRequest) -> Result<(ExitCode, serde_json::Value)> {
        move |_cfg, _req| Ok((ExitCode::SUCCESS, summary.clone()))
    }

    #[test]
    fn a_run_that_fired_no_shot_is_an_error_not_a_hit_rate_of_zero() {
        let cfg = Config::default();
        let mut none = answering(serde_json::json!({
            "shots": 0, "hits": 0, "frames_published": 0, "aim_commands": 0,
            "stages": "detector starting",
        }));
        let err = aim_run(&cfg, PredictorMode::Predict, 10, "t", &mut none)
            .err()
            .expect("no shot is an error");
        let msg = format!("{err:#}");
        assert!(
            msg.contains("fired no shot") && msg.contains("detector starting"),
            "{msg}"
        );
        let mut some =
            answering(serde_json::json!({"shots": 4, "hits": 3, "shot_miss_sum_m": 0.2}));
        let run = aim_run(&cfg, PredictorMode::Baseline, 10, "t", &mut some).unwrap();
        assert_eq!((run.shots, run.hits), (4, 3));
    }

    #[test]
    fn plot_collects_every_scenario_kept_in_the_folder() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("aim-broken.json"), "{").unwrap();
        let report = |name: &str, rate: f64| {
            serde_json::json!({"scenario": name, "hit_rate": rate, "baseline_hit_rate": 0.2,
                               "oracle_hit_rate": null})
        };
        plot(dir.path(), &report("spin-7", 0.9)).unwrap();
        let png = plot(dir.path(), &report("static-3m", 1.0)).unwrap();
        assert!(dir.path().join("aim-spin-7.json").exists());
        let img = image::open(&png).unwrap();
        let two = vec![
            AimRates {
                scenario: "spin-7".into(),
                hit_rate: 0.9,
                baseline_hit_rate: 0.2,
                oracle_hit_rate: None,
            };
            2
        ];
        assert_eq!((img.width(), img.height()), plot::aim_size(&two));
    }
}
