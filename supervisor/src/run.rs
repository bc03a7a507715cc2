//! `hawkeye run`: starts the stages, supervises them, serves the control socket and the
//! monitor until a signal, `hawkeye stop`, the duration or the restart-intensity limit, then
//! prints the summary of `run --json`. The benches run the pipeline through [`run_pipeline`].

use crate::cli::RunArgs;
use crate::control::{self, ControlServer, Request};
use crate::monitor::{self, Monitor};
use crate::params::{ConfigSource, LiveParams};
use crate::paths;
use crate::supervise::{Outcome, Supervisor};
use crate::watchdog::{self, LOOP_WAIT};
use anyhow::{bail, Context, Result};
use hawkeye_shared::messages::StageId;
use hawkeye_shared::services;
use hawkeye_shared::stage::EXIT_CONFIG;
use hawkeye_shared::Config;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Exit code when the restart-intensity limit stopped the pipeline.
pub const EXIT_INTENSITY: u8 = 3;

/// Options of one supervised run.
pub struct RunOptions {
    /// Stop after this long.
    pub duration: Option<Duration>,
    /// Print the JSON summary.
    pub json: bool,
    /// Stop once the simulated shooter has fired this many projectiles (later ones are not
    /// counted); `duration` still bounds the run.
    pub max_shots: Option<u64>,
    /// Write `latency.png` (the monitor's histogram of each hop) into this folder at the end;
    /// it is made before the pipeline starts, so a folder that cannot be is an error up front.
    pub plot: Option<PathBuf>,
}

/// `hawkeye run`.
pub fn execute_run(args: RunArgs) -> Result<ExitCode> {
    let mut cfg = args.instance.load_config()?;
    if let Some(fps) = args.fps {
        cfg.camera.fps = fps;
        cfg = Config::from_toml_str(&cfg.to_toml(), "--fps")?;
    }
    if let Some(interval) = systemd_watchdog() {
        let origin = args.instance.config.as_ref().map_or_else(
            || "<embedded default>".to_string(),
            |p| p.display().to_string(),
        );
        for warning in watchdog::check(interval, &cfg.supervisor, &origin)? {
            tracing::warn!("{warning}");
        }
    }
    // `hawkeye restart` reads this file again, with the same overrides.
    let source = ConfigSource {
        path: args
            .instance
            .config
            .as_ref()
            .map(|p| std::fs::canonicalize(p).unwrap_or_else(|_| p.clone())),
        instance: cfg.instance.clone(),
        fps: args.fps,
    };
    let (code, summary) = run_pipeline_from(
        cfg,
        RunOptions {
            duration: args.duration.map(Duration::from_secs_f64),
            json: args.json,
            max_shots: None,
            plot: args.plot.clone(),
        },
        Some(source),
    )?;
    if args.json {
        println!("{summary}");
    }
    Ok(code)
}

/// The systemd watchdog interval (`WatchdogSec`) when this process runs under one, from
/// `WATCHDOG_USEC` (and `WATCHDOG_PID`, which must be this process).
fn systemd_watchdog() -> Option<Duration> {
    let mut usec = 0u64;
    (sd_notify::watchdog_enabled(false, &mut usec) && usec > 0).then(|| Duration::from_micros(usec))
}

/// Runs and supervises the pipeline until a signal, `hawkeye stop`, the duration, or the
/// restart-intensity limit.
/// Returns the exit code and the summary object of `run --json`.
pub fn run_pipeline(cfg: Config, opts: RunOptions) -> Result<(ExitCode, serde_json::Value)> {
    run_pipeline_from(cfg, opts, None)
}

/// [`run_pipeline`] of a configuration read from `source` (`hawkeye restart STAGE` reads it
/// again); `None`: not from a file, and a restarted stage gets `cfg` again.
pub fn run_pipeline_from(
    cfg: Config,
    opts: RunOptions,
    source: Option<ConfigSource>,
) -> Result<(ExitCode, serde_json::Value)> {
    let instance = cfg.instance.clone();
    if let Some(dir) = &opts.plot {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating the plot folder {}", dir.display()))?;
    }
    if control::request(&instance, &Request::Status).is_ok() {
        bail!(
            "instance {instance:?} is already running; stop it with `hawkeye stop --instance {instance}` or use another --instance"
        );
    }
    let dir = paths::create_instance_dir(&instance)?;
    // A previous supervisor may have been SIGKILLed: remove what its processes left behind.
    let cleaned = services::clean_dead_nodes(&instance)?;
    let stale = services::remove_shm_if_unused(&instance);
    if cleaned + stale > 0 {
        tracing::info!("cleaned {cleaned} dead node(s) and {stale} stale shared-memory file(s) of instance {instance}");
    }
    let config_path = paths::write_instance_config(&dir, &cfg)?;
    let node = services::create_node(&instance, "hawkeye-supervisor")?;
    // Every service outlives every stage: a stage dying never removes one, so none is ever
    // created by a process that may be killed half-way (services::HeldServices).
    let held = services::hold_services(&node).context("opening the pipeline's services")?;
    let mut monitor = Monitor::new(&node)?;
    monitor.score.shot_limit = opts.max_shots;
    let control = ControlServer::bind(&paths::control_socket(&instance))?;
    let mut sup = Supervisor::new(&cfg, &config_path, &node)?;
    let source = source.unwrap_or_else(|| ConfigSource {
        path: None,
        instance: instance.clone(),
        fps: None,
    });
    let mut live = LiveParams::new(&node, &cfg, &config_path, source)?;
    let started = Instant::now();
    sup.start_all();
    let mut recorder = match cfg.record.enabled {
        true => Some(crate::sidecar::Recorder::new(
            &std::env::current_exe().context("locating the hawkeye executable for the recorder")?,
            &cfg.record,
            &config_path,
            &instance,
        )),
        false => None,
    };

    let tty = std::io::stderr().is_terminal() && !opts.json;
    let mut ready_sent = false;
    // WATCHDOG=1 means "this loop turns and supervises" (see crate::watchdog), so it is sent
    // from the loop whatever the stages are doing; a stage in backoff is the supervisor's job.
    let watchdog_interval = systemd_watchdog();
    let mut last_watchdog: Option<Instant> = None;
    let mut overdue_logged = false;
    let mut last_status = Instant::now();
    let mut shm_peak = 0u64;
    let mut stop_requested = false;
    let mut outcome = None;
    let mut pending_restarts = Vec::new();

    loop {
        if node.wait(LOOP_WAIT).is_err() {
            tracing::info!("signal received; stopping");
            break;
        }
        if let Some(o) = sup.tick() {
            outcome = Some(o);
            break;
        }
        live.tick(&sup);
        if let Some(r) = &mut recorder {
            r.tick();
        }
        monitor.poll();
        control.poll(|req| {
            let (mut reply, then) = answer(req, &instance, &sup, &monitor, &mut live);
            if let (Some(r), Some(obj)) = (&recorder, reply.as_object_mut()) {
                if obj.contains_key("stages") {
                    obj.insert("recorder".into(), r.status());
                }
            }
            match then {
                Some(Then::Restart(id)) => pending_restarts.push(id),
                Some(Then::Stop) => stop_requested = true,
                None => {}
            }
            reply
        });
        for id in pending_restarts.drain(..) {
            tracing::info!("restart of {} requested", id.name());
            sup.restart(id);
        }
        if stop_requested {
            tracing::info!("stop requested");
            break;
        }
        if !ready_sent && sup.all_running() {
            let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Ready]);
            ready_sent = true;
            tracing::info!(
                "pipeline ready in {:.0} ms",
                started.elapsed().as_secs_f64() * 1e3
            );
        }
        if let Some(interval) = watchdog_interval {
            let overdue = sup.overdue_stage();
            if let Some(id) = overdue.filter(|_| !overdue_logged) {
                tracing::error!(
                    "supervisor left {} past its deadline; withholding WATCHDOG=1 so systemd \
                     restarts the service",
                    id.name()
                );
            }
            overdue_logged = overdue.is_some();
            if overdue.is_none() && watchdog::ping_due(last_watchdog.map(|t| t.elapsed()), interval)
            {
                let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Watchdog]);
                last_watchdog = Some(Instant::now());
            }
        }
        if last_status.elapsed() > Duration::from_millis(500) {
            last_status = Instant::now();
            shm_peak = shm_peak.max(monitor::shm_bytes(&instance));
            let line = status_line(&sup, &monitor);
            let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Status(&line)]);
            if tty {
                eprint!("\r\x1b[K{line}");
            }
        }
        if opts.duration.is_some_and(|d| started.elapsed() >= d) {
            break;
        }
        if opts.max_shots.is_some_and(|n| monitor.score.shots >= n) {
            tracing::info!("{} shots fired; stopping", monitor.score.shots);
            break;
        }
    }
    if tty {
        eprintln!();
    }
    let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Stopping]);
    shm_peak = shm_peak.max(monitor::shm_bytes(&instance));
    monitor.poll();
    // The recorder first: it finishes its file while the stages still publish.
    if let Some(r) = &mut recorder {
        r.stop();
    }
    sup.stop_all();
    let summary = summary_json(&cfg, started.elapsed(), &sup, &monitor, shm_peak);
    // A plot that cannot be written is said and makes the exit code 1; the run's summary stands.
    let plotted = match &opts.plot {
        Some(dir) => {
            match hawkeye_bench::plot::latency_histograms(
                &dir.join("latency.png"),
                &monitor.hops_named(),
            ) {
                Ok(p) => {
                    tracing::info!("wrote {}", p.path.display());
                    true
                }
                Err(e) => {
                    tracing::error!("{e}");
                    eprintln!("hawkeye: {e}");
                    false
                }
            }
        }
        None => true,
    };
    drop(control);
    drop(live);
    drop(sup);
    drop(monitor);
    drop(held);
    drop(node);
    let _ = services::clean_dead_nodes(&instance);
    services::remove_shm_if_unused(&instance);
    let _ = std::fs::remove_file(&config_path);
    let _ = std::fs::remove_file(dir.join("dump.request"));
    let _ = std::fs::remove_dir(&dir);
    match outcome {
        Some(Outcome::IntensityExceeded(why)) => {
            tracing::error!("{why}");
            eprintln!("hawkeye: {why}");
            Ok((ExitCode::from(EXIT_INTENSITY), summary))
        }
        Some(Outcome::ConfigError(why)) => {
            tracing::error!("{why}");
            eprintln!("hawkeye: {why}");
            Ok((ExitCode::from(EXIT_CONFIG), summary))
        }
        None if !plotted => Ok((ExitCode::FAILURE, summary)),
        None => Ok((ExitCode::SUCCESS, summary)),
    }
}

/// What the loop does after answering a control request.
enum Then {
    /// Restart this stage.
    Restart(StageId),
    /// Stop the pipeline.
    Stop,
}

/// The reply to one control request, and what the loop does then.
fn answer(
    req: Request,
    instance: &str,
    sup: &Supervisor,
    monitor: &Monitor,
    live: &mut LiveParams,
) -> (serde_json::Value, Option<Then>) {
    match req {
        Request::Status => (status_json(instance, sup, monitor), None),
        // The file is read again and checked first: a bad edit leaves the stage running.
        Request::Restart { stage } => match StageId::from_name(&stage) {
            Some(id) => match live.reload() {
                Ok(()) => (
                    serde_json::json!({ "restarting": stage }),
                    Some(Then::Restart(id)),
                ),
                Err(why) => (
                    serde_json::json!({"error": format!(
                        "{stage} not restarted, it keeps running as it is: {why}"),
                        "config_error": true}),
                    None,
                ),
            },
            None => (
                serde_json::json!({"error": format!(
                    "unknown stage {stage:?}; use sensor, detector or predictor")}),
                None,
            ),
        },
        Request::Params { stage } => (live.params_json(stage.as_deref()), None),
        Request::Set { key, value } => (live.set(&key, &value), None),
        Request::Save => (live.save(), None),
        Request::Stop => (
            serde_json::json!({ "stopping": instance }),
            Some(Then::Stop),
        ),
    }
}

fn status_line(sup: &Supervisor, m: &Monitor) -> String {
    let stages: Vec<String> = sup
        .stages
        .iter()
        .map(|s| format!("{} {} r{}", s.id.name(), s.state.name(), s.restarts))
        .collect();
    let e2e = m.e2e();
    format!(
        "{} | {} fps | capture→aim p50 {:.2} ms p99 {:.2} ms | skipped {} | gaps {} | hits {}/{}",
        stages.join(", "),
        m.fps(),
        e2e.p50 / 1e3,
        e2e.p99 / 1e3,
        m.detector_seq.gaps,
        m.sensor_seq.gaps,
        m.score.hits,
        m.score.shots
    )
}

fn status_json(instance: &str, sup: &Supervisor, m: &Monitor) -> serde_json::Value {
    serde_json::json!({
        "instance": instance,
        "supervisor_pid": std::process::id(),
        "stages": sup.status_rows(),
        "fps": m.fps(),
        "e2e_us": m.e2e(),
        "frames_published": m.frames_published,
        "sensor_seq_gaps": m.sensor_seq.gaps,
        "frames_skipped": m.detector_seq.gaps,
    })
}

fn summary_json(
    cfg: &Config,
    elapsed: Duration,
    sup: &Supervisor,
    m: &Monitor,
    shm: u64,
) -> serde_json::Value {
    let rows = sup.status_rows();
    let sensor_field = |key: &str| rows.iter().find_map(|r| r.get(key).cloned());
    let mut hops = m.hops_json();
    // The sensor's own hop: the frame whole in host memory to its publication (from its
    // counters: the frame header carries no receipt stamp).
    hops["sensor"] = sensor_field("camera")
        .and_then(|c| c.get("receipt_to_publish_us").cloned())
        .unwrap_or(serde_json::Value::Null);
    serde_json::json!({
        "instance": cfg.instance,
        "duration_s": (elapsed.as_secs_f64() * 1000.0).round() / 1000.0,
        "fps_target": cfg.camera.fps,
        "frames_published": m.frames_published,
        // Frames per second of capture time, first frame to last: the camera's delivered rate.
        "fps_published": m.published_fps(),
        "frames_detected": m.frames_detected,
        "aim_commands": m.aim_commands,
        "sensor_seq_gaps": m.sensor_seq.gaps,
        "frames_skipped": m.detector_seq.gaps,
        "e2e_us": m.e2e(),
        "hops_us": hops,
        "stages": sup.stages.iter().map(|s| serde_json::json!({
            "name": s.id.name(), "restarts": s.restarts,
            "last_downtime_ms": s.last_downtime_ms,
            "placement": s.placement.json(),
            "placement_refused": s.probed.refused})).collect::<Vec<_>>(),
        "shm_bytes": shm,
        "shots": m.score.shots,
        "hits": m.score.hits,
        "shot_miss_sum_m": m.score.shot_miss_sum_m,
        "first_hit_s": m.score.first_hit_s,
        "first_target_s": m.score.first_target_s,
        "time_to_first_hit_s": m.score.time_to_first_hit_s(),
        "rune_activations": m.score.rune_activations,
        "rune_resets": m.score.rune_resets,
        "aim": m.score.aim_json(),
        "detection": m.score.detection.json(),
        // The MCU link's counters at the end (frames each way, CRC errors, reconnects).
        "serial": sensor_field("serial"),
        // Frames published without a gimbal attitude: how many, the longest stretch, and how
        // many waited for late IMU samples.
        "attitude": sensor_field("attitude"),
        // The camera at the end: connected, stalled, the sensor's cost per frame.
        "camera": sensor_field("camera"),
    })
}
