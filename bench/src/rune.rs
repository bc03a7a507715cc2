//! `hawkeye bench rune`: the power-rune predictor measured three ways in one command.
//!
//! 1. Detector angle noise: arena frames of the rune through the detector library, the lit
//!    target's angle in the rune plane against the ground truth (the noise the predictor really
//!    gets, not a guess).
//! 2. Prediction: many synthetic trials (random `a`, `ω`, `φ`, direction, target switches) at
//!    100 Hz with that noise through [`hawkeye_predictor::rune::eval`]: fit time, parameter
//!    errors, convergence time, 1 s-ahead angle error.
//! 3. Closed loop: the real pipeline on the arena's rune (each trial a new seed: new `a`, `ω`,
//!    `φ`, direction), projectiles fired by the simulated shooter: hit rate, activations; and
//!    the oracle ([`hawkeye_sim::oracle`]) on the same trials, the same gimbal, shooter and
//!    dispersion aimed by the rune's truth, so `hit_rate / oracle_hit_rate` says how much of
//!    what is physically hittable hawkeye hits.

use crate::scenario::scenario_path;
use crate::{PipelineRunner, RunRequest};
use anyhow::{Context, Result};
use hawkeye_detector::rune::RuneDetector;
use hawkeye_predictor::rune::aim::RunePlane;
use hawkeye_predictor::rune::{eval, EvalConfig};
use hawkeye_shared::config::RuneMode;
use hawkeye_shared::rng::SplitMix64;
use hawkeye_shared::Config;
use hawkeye_sim::Arena;
use nalgebra::{Point3, Vector3};
use std::f64::consts::TAU;
use std::time::Duration;

/// Small or big rune (the predictor's own name for it).
pub use hawkeye_predictor::rune::RuneKind;

/// What `bench rune` measures.
#[derive(Debug, Clone, PartialEq)]
pub struct RuneOptions {
    /// Small rune (scenario `small-rune`) or big rune (scenario `big-rune`); `None`: the rune
    /// of `scenario`.
    pub kind: Option<RuneKind>,
    /// A rune scenario of `config/scenarios` (or a path) instead of the kind's default one,
    /// e.g. `match-big-rune`.
    pub scenario: Option<String>,
    /// Synthetic prediction trials (10 s each at 100 Hz, random a, ω, φ, direction).
    pub trials: usize,
    /// Closed-loop trials on the arena (each a new rune seed).
    pub closed_loop_trials: usize,
    /// Seconds of each closed-loop trial.
    pub closed_loop_s: f64,
    /// Arena frames rendered to measure the detector's angle noise.
    pub noise_frames: usize,
    /// Angle noise of the synthetic trials, degrees (`None`: the measured detector noise).
    pub noise_deg: Option<f64>,
    /// Seed of the trials.
    pub seed: u64,
}

/// Detector angle noise measured on arena frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AngleNoise {
    /// Frames with a lit target in view.
    pub frames: usize,
    /// Frames where the detector reported the rune.
    pub detected: usize,
    /// Standard deviation of the angle error, degrees.
    pub std_deg: f64,
    /// 95th percentile of the absolute angle error, degrees.
    pub p95_deg: f64,
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(TAU) - std::f64::consts::PI
}

/// Renders `frames` arena frames of the rune scenario `cfg` at random instants (seeded) and
/// measures the angle error of the detected lit target in the rune plane.
pub fn measure_angle_noise(cfg: &Config, frames: usize, seed: u64) -> Result<AngleNoise> {
    let mut arena = Arena::new(cfg);
    let mut det =
        RuneDetector::new(&cfg.detector, &cfg.camera).context("creating the rune detector")?;
    let (w, h) = (cfg.camera.width, cfg.camera.height);
    let stride = w as usize * 3;
    let mut buf = vec![0u8; stride * h as usize];
    let mut rng = SplitMix64(seed);
    let own = cfg.sim.enemy_color.other();
    let mut errs = Vec::new();
    let mut seen = 0;
    let mut t = 0.0;
    for _ in 0..frames {
        t += 0.02 + 0.2 * rng.next_f64();
        arena.render(t, &mut buf, stride);
        let truth = arena.truth(t);
        if truth.rune_active == 255 || truth.rune_active as usize >= 5 {
            continue;
        }
        let px = truth.rune_targets_px[truth.rune_active as usize];
        if !px.iter().all(|v| v.is_finite()) {
            continue;
        }
        seen += 1;
        let cam_to_base = arena.camera_to_base_at(t);
        // The stage gives the detector gravity from the frame's IMU attitude; so does this.
        let down = cam_to_base.rotation.inverse() * -Vector3::z();
        det.set_gravity(Some([down.x, down.y, down.z]));
        let mut out = Default::default();
        det.detect(&buf, w, h, stride as u32, own, &mut out)
            .context("rune detection on an arena frame")?;
        if out.valid != 1 {
            continue;
        }
        let p = |v: [f32; 3]| Point3::new(v[0] as f64, v[1] as f64, v[2] as f64);
        let c = cam_to_base * p(out.center_camera);
        let tg = cam_to_base * p(out.target_camera);
        let n = cam_to_base.rotation * Vector3::from(p(out.normal_camera).coords);
        let Some(plane) = RunePlane::new(c, n) else {
            continue;
        };
        let measured = plane.angle_of(&tg);
        let truth_angle = truth.rune_angle_rad as f64 + truth.rune_active as f64 * TAU / 5.0;
        errs.push(wrap(measured - truth_angle).to_degrees());
    }
    let n = errs.len().max(1) as f64;
    let mean = errs.iter().sum::<f64>() / n;
    let std = (errs.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n).sqrt();
    let mut abs: Vec<f64> = errs.iter().map(|e| e.abs()).collect();
    abs.sort_by(f64::total_cmp);
    let p95 = abs
        .get(((abs.len() as f64 * 0.95) as usize).min(abs.len().saturating_sub(1)))
        .copied()
        .unwrap_or(f64::NAN);
    Ok(AngleNoise {
        frames: seen,
        detected: errs.len(),
        std_deg: std,
        p95_deg: p95,
    })
}

/// One closed-loop trial's outcome, and the oracle's on the same arena.
struct Trial {
    shots: u64,
    hits: u64,
    activations: u64,
    resets: u64,
    first_hit_s: Option<f64>,
    oracle: Option<hawkeye_sim::oracle::OracleRun>,
}

fn closed_loop(
    cfg: &Config,
    seed: u64,
    secs: f64,
    k: usize,
    runner: &mut dyn PipelineRunner,
) -> Result<Trial> {
    let mut cfg = cfg.clone();
    cfg.sim.seed = seed;
    cfg.instance = format!("rune{}t{k}", std::process::id());
    // The oracle flies the same seconds against the same rune (same seed: same law, same arm
    // order), firing at the shooter's rate whenever it is sure of a hit.
    let oracle = hawkeye_sim::oracle::run(&cfg, u64::MAX, secs);
    let (_, s) = runner.run_pipeline(
        cfg,
        RunRequest {
            duration: Duration::from_secs_f64(secs),
            json: true,
            max_shots: None,
        },
    )?;
    Ok(Trial {
        shots: s["shots"].as_u64().unwrap_or(0),
        hits: s["hits"].as_u64().unwrap_or(0),
        activations: s["rune_activations"].as_u64().unwrap_or(0),
        resets: s["rune_resets"].as_u64().unwrap_or(0),
        first_hit_s: s["time_to_first_hit_s"].as_f64(),
        oracle,
    })
}

/// The JSON name of a rune kind.
fn mode_name(k: RuneKind) -> &'static str {
    match k {
        RuneKind::Small => "small",
        RuneKind::Big => "big",
    }
}

fn round(v: f64, digits: i32) -> f64 {
    let f = 10f64.powi(digits);
    (v * f).round() / f
}

/// `hawkeye bench rune`: the three measurements on the rune scenario of `args.kind` (or
/// `args.scenario`); returns the report: {"mode","scenario","trials","fit_ms_p50","a_err_p95",
/// "w_err_p95","converge_s_p95","ahead_1s_err_deg_p95","hit_rate","oracle_hit_rate",
/// "hit_rate_of_oracle","noise_deg","detector":{...},"prediction":{...},"closed_loop":{...}}.
pub fn run(args: &RuneOptions, runner: &mut dyn PipelineRunner) -> Result<serde_json::Value> {
    let name = match (&args.scenario, args.kind) {
        (Some(s), _) => s.as_str(),
        (None, Some(RuneKind::Small)) => "small-rune",
        (None, Some(RuneKind::Big)) => "big-rune",
        (None, None) => anyhow::bail!("bench rune needs --mode small|big or --scenario NAME"),
    };
    let path = scenario_path(name)?;
    let cfg = Config::load(Some(&path))
        .with_context(|| format!("loading scenario {}", path.display()))?;
    let kind = match cfg.sim.rune {
        RuneMode::None => anyhow::bail!(
            "scenario {} has no rune (sim.rune = \"none\"); pick a rune scenario such as \
             small-rune, big-rune, match-small-rune or match-big-rune",
            path.display()
        ),
        RuneMode::Small => RuneKind::Small,
        RuneMode::Big => RuneKind::Big,
    };
    if let Some(k) = args.kind.filter(|&k| k != kind) {
        anyhow::bail!(
            "--mode {} does not match scenario {} (sim.rune = {:?}); drop --mode or pick the \
             other rune",
            mode_name(k),
            path.display(),
            cfg.sim.rune
        );
    }
    let noise = measure_angle_noise(&cfg, args.noise_frames, args.seed)?;
    tracing::info!(
        "detector angle noise: std {:.3}°, p95 {:.3}° ({} of {} frames detected)",
        noise.std_deg,
        noise.p95_deg,
        noise.detected,
        noise.frames
    );
    let noise_deg = args.noise_deg.unwrap_or(noise.std_deg);
    let stats = eval(&EvalConfig {
        kind,
        trials: args.trials,
        noise_deg,
        switches: true,
        seed: args.seed,
        ..EvalConfig::default()
    });
    let mut trials = Vec::new();
    for k in 0..args.closed_loop_trials {
        trials.push(closed_loop(
            &cfg,
            args.seed.wrapping_mul(1000) + k as u64,
            args.closed_loop_s,
            k,
            runner,
        )?);
    }
    let shots: u64 = trials.iter().map(|t| t.shots).sum();
    let hits: u64 = trials.iter().map(|t| t.hits).sum();
    let oracle_shots: u64 = trials
        .iter()
        .filter_map(|t| t.oracle)
        .map(|o| o.shots)
        .sum();
    let oracle_hits: u64 = trials.iter().filter_map(|t| t.oracle).map(|o| o.hits).sum();
    let oracle_rate = (oracle_shots > 0).then(|| oracle_hits as f64 / oracle_shots as f64);
    let hit_rate = (shots > 0).then(|| hits as f64 / shots as f64);
    let mut first: Vec<f64> = trials.iter().filter_map(|t| t.first_hit_s).collect();
    first.sort_by(f64::total_cmp);
    let detection_rate = noise.detected as f64 / noise.frames.max(1) as f64;
    Ok(serde_json::json!({
        "mode": mode_name(kind),
        "scenario": name,
        "trials": stats.trials,
        "fit_ms_p50": round(stats.fit_ms_p50, 4),
        "a_err_p95": round(stats.a_err_p95, 5),
        "w_err_p95": round(stats.w_err_p95, 5),
        "converge_s_p95": round(stats.converge_s_p95, 3),
        "ahead_1s_err_deg_p95": round(stats.ahead_1s_err_deg_p95, 3),
        // null when nothing was fired (e.g. `--closed-loop-trials 0`), not a 0 % that never was.
        "hit_rate": hit_rate.map(|r| round(r, 4)),
        // The same trials flown by the oracle (null without closed-loop trials).
        "oracle_hit_rate": oracle_rate.map(|r| round(r, 4)),
        "hit_rate_of_oracle": hit_rate
            .zip(oracle_rate.filter(|&o| o > 0.0))
            .map(|(h, o)| round(h / o, 4)),
        "noise_deg": round(noise_deg, 4),
        "detector": {
            "frames": noise.frames,
            "detection_rate": round(detection_rate, 4),
            "angle_err_std_deg": round(noise.std_deg, 4),
            "angle_err_p95_deg": round(noise.p95_deg, 4),
        },
        "prediction": {
            "fit_ms_p95": round(stats.fit_ms_p95, 4),
            "a_err_first_fit_p95": round(stats.a_err_first_p95, 5),
            "w_err_first_fit_p95": round(stats.w_err_first_p95, 5),
            "ready_s_p50": round(stats.ready_s_p50, 3),
            "converge_s_p50": round(stats.converge_s_p50, 3),
            "not_converged": stats.not_converged,
            "wrong_direction": stats.wrong_direction,
            "ahead_1s_err_deg_p50": round(stats.ahead_1s_err_deg_p50, 3),
            "ahead_1s_err_deg_p99": round(stats.ahead_1s_err_deg_p99, 3),
        },
        "closed_loop": {
            "trials": trials.len(),
            "seconds_each": args.closed_loop_s,
            "shots": shots,
            "hits": hits,
            "activations": trials.iter().map(|t| t.activations).sum::<u64>(),
            "resets_by_wrong_hit": trials.iter().map(|t| t.resets).sum::<u64>(),
            "time_to_first_hit_s_p50": first.get(first.len() / 2).map(|v| round(*v, 3)),
            "oracle_shots": oracle_shots,
            "oracle_hits": oracle_hits,
            "oracle_activations": trials
                .iter()
                .filter_map(|t| t.oracle)
                .map(|o| u64::from(o.rune_activations))
                .sum::<u64>(),
        },
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::process::ExitCode;

    fn options(kind: Option<RuneKind>, scenario: Option<&str>) -> RuneOptions {
        RuneOptions {
            kind,
            scenario: scenario.map(str::to_owned),
            trials: 1,
            closed_loop_trials: 0,
            closed_loop_s: 1.0,
            noise_frames: 1,
            noise_deg: Some(0.1),
            seed: 1,
        }
    }

    fn no_pipeline(_: Config, _: RunRequest) -> Result<(ExitCode, serde_json::Value)> {
        anyhow::bail!("no pipeline in this test")
    }

    #[test]
    fn a_scenario_must_hold_the_rune_asked_for() {
        let err = |o: RuneOptions| run(&o, &mut no_pipeline).unwrap_err().to_string();
        let e = err(options(Some(RuneKind::Big), Some("small-rune")));
        assert!(e.contains("--mode big does not match"), "{e}");
        let e = err(options(None, Some("spin-7")));
        assert!(
            e.contains("has no rune") && e.contains("match-big-rune"),
            "{e}"
        );
        let e = err(options(None, None));
        assert!(e.contains("--scenario"), "{e}");
    }

    #[test]
    fn the_match_rune_scenario_is_measured_with_its_own_rune() {
        let r = run(&options(None, Some("match-small-rune")), &mut no_pipeline).unwrap();
        assert_eq!(r["mode"], "small");
        assert_eq!(r["scenario"], "match-small-rune");
        // No closed-loop trial: no hit rate and no oracle, rather than zeros that never were.
        assert!(r["hit_rate"].is_null() && r["oracle_hit_rate"].is_null());
    }
}
