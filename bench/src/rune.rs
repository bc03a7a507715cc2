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

use crate::plot::{self, RuneTrace};
use crate::scenario::scenario_path;
use crate::{PipelineRunner, RunRequest};
use anyhow::{Context, Result};
use hawkeye_detector::rune::RuneDetector;
use hawkeye_predictor::rune::aim::RunePlane;
use hawkeye_predictor::rune::{
    eval, EvalConfig, RuneConfig, RunePredictor, BIG_SPEED_SUM, SMALL_SPEED_RAD_S,
};
use hawkeye_shared::config::RuneMode;
use hawkeye_shared::rng::SplitMix64;
use hawkeye_shared::Config;
use hawkeye_sim::Arena;
use nalgebra::{Point3, Vector3};
use std::f64::consts::TAU;
use std::path::{Path, PathBuf};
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

/// The lit target's angle in the rune plane (base frame, radians, the arena truth's convention)
/// as the detector measures it in the frame `buf` (BGR, `w` × `h`) rendered at `t`, given gravity from the
/// camera's attitude as the stage gives it; `None` when the detector finds no rune or no plane.
fn lit_angle(
    arena: &mut Arena,
    det: &mut RuneDetector,
    (buf, w, h): (&[u8], u32, u32),
    t: f64,
    own: hawkeye_shared::messages::ArmorColor,
) -> Result<Option<f64>> {
    let cam_to_base = arena.camera_to_base_at(t);
    // The stage gives the detector gravity from the frame's IMU attitude; so does this.
    let down = cam_to_base.rotation.inverse() * -Vector3::z();
    det.set_gravity(Some([down.x, down.y, down.z]));
    let mut out = Default::default();
    det.detect(buf, w, h, w * 3, own, &mut out)
        .context("rune detection on an arena frame")?;
    if out.valid != 1 {
        return Ok(None);
    }
    let p = |v: [f32; 3]| Point3::new(v[0] as f64, v[1] as f64, v[2] as f64);
    let c = cam_to_base * p(out.center_camera);
    let tg = cam_to_base * p(out.target_camera);
    let n = cam_to_base.rotation * Vector3::from(p(out.normal_camera).coords);
    Ok(RunePlane::new(c, n).map(|plane| plane.angle_of(&tg)))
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
        let Some(measured) = lit_angle(&mut arena, &mut det, (&buf, w, h), t, own)? else {
            continue;
        };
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

/// The rune scenario `args` names (its name as given, its configuration and its rune), checked
/// against `--mode`.
fn rune_scenario(args: &RuneOptions) -> Result<(&str, Config, RuneKind)> {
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
    Ok((name, cfg, kind))
}

/// `hawkeye bench rune`: the three measurements on the rune scenario of `args.kind` (or
/// `args.scenario`); returns the report: {"mode","scenario","trials","fit_ms_p50","a_err_p95",
/// "w_err_p95","converge_s_p95","ahead_1s_err_deg_p95","hit_rate","oracle_hit_rate",
/// "hit_rate_of_oracle","noise_deg","detector":{...},"prediction":{...},"closed_loop":{...}}.
pub fn run(args: &RuneOptions, runner: &mut dyn PipelineRunner) -> Result<serde_json::Value> {
    let (name, cfg, kind) = rune_scenario(args)?;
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

/// The rune predictor's law of motion at the end of a trace.
#[derive(Debug, Clone, Copy)]
enum Law {
    /// The big rune's fitted parameters.
    Big(hawkeye_predictor::rune::BigRuneParams),
    /// The small rune's constant speed.
    Small,
}

impl Law {
    /// Unsigned speed at time `t` (s), rad/s.
    fn speed(&self, t: f64) -> f64 {
        match self {
            Law::Big(p) => p.speed(t),
            Law::Small => SMALL_SPEED_RAD_S,
        }
    }

    /// The unsigned angle turned by time `t` (s), radians, up to a constant.
    fn angle(&self, t: f64) -> f64 {
        match self {
            Law::Big(p) => (BIG_SPEED_SUM - p.a) * t - p.a / p.omega * (p.omega * t + p.phi).cos(),
            Law::Small => SMALL_SPEED_RAD_S * t,
        }
    }
}

/// Seconds of consecutive arena frames `bench rune --plot` traces (a big rune's speed has a
/// period of 3.1–3.3 s).
pub const TRACE_S: f64 = 8.0;

/// Traces the rune of scenario `cfg` (`kind`; named `scenario` in the plot) over `seconds` of
/// consecutive arena frames at the camera's frame rate: each frame rendered, the lit target's
/// angle measured by the detector and given to the rune predictor as the stage gives it (raw,
/// wrapped; the predictor follows target switches itself). The trace has, per frame with a
/// detection, the speed of the measured angles (the lit arm's offset, k·72°, taken out with the
/// arena's truth of which arm is lit, then a central difference over ±2 frames), the speed of
/// the predictor's law at the end of the trace, the arena's true speed, and the measured
/// angles' residual from that law (its constant offset fitted as the mean).
pub fn speed_trace(
    cfg: &Config,
    scenario: &str,
    kind: RuneKind,
    seconds: f64,
) -> Result<RuneTrace> {
    let mut arena = Arena::new(cfg);
    let mut det =
        RuneDetector::new(&cfg.detector, &cfg.camera).context("creating the rune detector")?;
    let (w, h) = (cfg.camera.width, cfg.camera.height);
    let stride = w as usize * 3;
    let mut buf = vec![0u8; stride * h as usize];
    let own = cfg.sim.enemy_color.other();
    let mut predictor = RunePredictor::new(kind, RuneConfig::default());
    let dt = 1.0 / cfg.camera.fps.max(1.0);
    let (mut t_abs, mut rotor, mut true_speed) = (Vec::new(), Vec::new(), Vec::new());
    let mut ready_at = None;
    for i in 1..=(seconds / dt).round() as usize {
        let t = i as f64 * dt;
        arena.render(t, &mut buf, stride);
        let truth = arena.truth(t);
        if truth.rune_active as usize >= 5 {
            continue;
        }
        let Some(measured) = lit_angle(&mut arena, &mut det, (&buf, w, h), t, own)? else {
            continue;
        };
        predictor.observe(t, wrap(measured));
        if ready_at.is_none() && predictor.ready() {
            ready_at = Some(t);
        }
        // Arm 0's angle, continuous from the previous frame's.
        let r = measured - f64::from(truth.rune_active) * TAU / 5.0;
        let r = rotor.last().map_or(r, |&prev: &f64| prev + wrap(r - prev));
        t_abs.push(t);
        rotor.push(r);
        true_speed.push(f64::from(truth.rune_speed_rad_s).abs());
    }
    let n = t_abs.len();
    let measured_speed: Vec<f64> = (0..n)
        .map(|i| {
            if i < 2 || i + 2 >= n || t_abs[i + 2] - t_abs[i - 2] > 5.5 * dt {
                return f64::NAN;
            }
            ((rotor[i + 2] - rotor[i - 2]) / (t_abs[i + 2] - t_abs[i - 2])).abs()
        })
        .collect();
    let params = predictor.params();
    let law = match (kind, params) {
        (RuneKind::Big, Some(p)) => Some(Law::Big(p)),
        (RuneKind::Small, _) if predictor.direction().is_some() => Some(Law::Small),
        _ => None,
    };
    let sign = predictor.direction().unwrap_or(1.0);
    let (fitted_speed, residual_deg) = match law {
        Some(law) if n > 0 => {
            let offset = t_abs
                .iter()
                .zip(&rotor)
                .map(|(&t, &r)| r - sign * law.angle(t))
                .sum::<f64>()
                / n as f64;
            (
                t_abs.iter().map(|&t| law.speed(t)).collect(),
                t_abs
                    .iter()
                    .zip(&rotor)
                    .map(|(&t, &r)| (r - sign * law.angle(t) - offset).to_degrees())
                    .collect(),
            )
        }
        _ => (vec![f64::NAN; n], vec![f64::NAN; n]),
    };
    let t0 = t_abs.first().copied().unwrap_or(0.0);
    let truth = arena
        .world
        .rune()
        .filter(|_| kind == RuneKind::Big)
        .map(|r| (r.motion().a, r.motion().omega));
    Ok(RuneTrace {
        scenario: scenario.to_string(),
        kind: mode_name(kind).to_string(),
        t_s: t_abs.iter().map(|t| t - t0).collect(),
        measured_speed_rad_s: measured_speed,
        fitted_speed_rad_s: fitted_speed,
        true_speed_rad_s: true_speed,
        residual_deg,
        ready_s: ready_at.map(|t| t - t0),
        fit: params
            .filter(|_| kind == RuneKind::Big)
            .map(|p| (p.a, p.omega)),
        truth,
    })
}

/// `bench rune --plot DIR`: traces [`TRACE_S`] seconds of the scenario `args` names
/// ([`speed_trace`]) and draws it into `DIR/rune-SCENARIO.png`; returns that path.
pub fn plot(args: &RuneOptions, dir: &Path) -> Result<PathBuf> {
    let (name, cfg, kind) = rune_scenario(args)?;
    let stem = Path::new(name)
        .file_stem()
        .map_or(name.to_string(), |s| s.to_string_lossy().into_owned());
    let trace = speed_trace(&cfg, &stem, kind, TRACE_S)?;
    let png = dir.join(format!("rune-{stem}.png"));
    plot::rune_speed(&png, &trace)?;
    Ok(png)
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

    #[test]
    fn plot_trace_of_the_small_rune_measures_its_constant_speed() {
        let args = options(None, Some("small-rune"));
        let (name, cfg, kind) = rune_scenario(&args).unwrap();
        let trace = speed_trace(&cfg, name, kind, 1.0).unwrap();
        let n = trace.t_s.len();
        assert!(n > 50, "{n} frames with a detection in 1 s");
        let mut speeds: Vec<f64> = trace
            .measured_speed_rad_s
            .iter()
            .copied()
            .filter(|s| s.is_finite())
            .collect();
        speeds.sort_by(f64::total_cmp);
        let median = speeds[speeds.len() / 2];
        assert!((median - SMALL_SPEED_RAD_S).abs() < 0.05, "{median}");
        assert!(trace
            .true_speed_rad_s
            .iter()
            .all(|s| (s - SMALL_SPEED_RAD_S).abs() < 1e-4));
        assert!(trace
            .fitted_speed_rad_s
            .iter()
            .all(|s| *s == SMALL_SPEED_RAD_S));
        assert!(
            trace.residual_deg.iter().all(|r| r.abs() < 2.0),
            "{:?}",
            trace.residual_deg
        );
        assert_eq!(trace.fit, None);
    }
}
