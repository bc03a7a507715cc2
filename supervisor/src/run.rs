//! `hawkeye run` and the control verbs (`status`, `restart`, `stop`, `config`).

use crate::cli::{InstanceArgs, RestartArgs, RunArgs, StatusArgs, StopArgs};
use crate::control::{self, ControlServer, Request};
use crate::monitor::{self, Monitor};
use crate::paths;
use crate::supervise::{Outcome, Supervisor};
use anyhow::{bail, Context, Result};
use hawkeye_shared::messages::StageId;
use hawkeye_shared::services;
use hawkeye_shared::Config;
use std::io::{IsTerminal, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Exit code when the restart-intensity limit stopped the pipeline.
pub const EXIT_INTENSITY: u8 = 3;

/// Loads the configuration an instance selection names.
pub fn load_config(args: &InstanceArgs) -> Result<Config> {
    let mut cfg = Config::load(args.config.as_deref())?;
    if let Some(i) = &args.instance {
        services::validate_instance(i)?;
        cfg.instance = i.clone();
    }
    Ok(cfg)
}

/// Options of one supervised run.
pub struct RunOptions {
    /// Stop after this long.
    pub duration: Option<Duration>,
    /// Print the JSON summary.
    pub json: bool,
    /// Stop once the simulated shooter has fired this many projectiles (later ones are not
    /// counted); `duration` still bounds the run.
    pub max_shots: Option<u64>,
}

/// `hawkeye run`.
pub fn execute_run(args: RunArgs) -> Result<ExitCode> {
    let mut cfg = load_config(&args.instance)?;
    if let Some(fps) = args.fps {
        cfg.camera.fps = fps;
        cfg = Config::from_toml_str(&cfg.to_toml(), "--fps")?;
    }
    let (code, summary) = run_pipeline(
        cfg,
        RunOptions {
            duration: args.duration.map(Duration::from_secs_f64),
            json: args.json,
            max_shots: None,
        },
    )?;
    if args.json {
        println!("{summary}");
    }
    Ok(code)
}

/// Runs and supervises the pipeline until a signal, `hawkeye stop`, the duration, or the
/// restart-intensity limit.
/// Returns the exit code and the summary object of `run --json`.
pub fn run_pipeline(cfg: Config, opts: RunOptions) -> Result<(ExitCode, serde_json::Value)> {
    let instance = cfg.instance.clone();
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
    let config_path = dir.join("config.toml");
    {
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .mode(0o600)
            .open(&config_path)
            .with_context(|| format!("writing {}", config_path.display()))?;
        f.write_all(cfg.to_toml().as_bytes())?;
    }
    let node = services::create_node(&instance, "hawkeye-supervisor")?;
    let mut monitor = Monitor::new(&node)?;
    monitor.shot_limit = opts.max_shots;
    let control = ControlServer::bind(&paths::control_socket(&instance))?;
    let mut sup = Supervisor::new(&cfg, &config_path, &node)?;
    let started = Instant::now();
    sup.start_all();

    let tty = std::io::stderr().is_terminal() && !opts.json;
    let mut ready_sent = false;
    let mut watchdog_usec = 0u64;
    let watchdog = sd_notify::watchdog_enabled(false, &mut watchdog_usec);
    let mut last_watchdog = Instant::now();
    let mut last_status = Instant::now();
    let mut shm_peak = 0u64;
    let mut stop_requested = false;
    let mut outcome = None;
    let mut pending_restarts = Vec::new();

    loop {
        if node.wait(Duration::from_millis(5)).is_err() {
            tracing::info!("signal received; stopping");
            break;
        }
        if let Some(o) = sup.tick() {
            outcome = Some(o);
            break;
        }
        monitor.poll();
        control.poll(|req| match req {
            Request::Status => status_json(&instance, &sup, &monitor),
            Request::Restart { stage } => match StageId::from_name(&stage) {
                Some(id) => {
                    pending_restarts.push(id);
                    serde_json::json!({"restarting": stage})
                }
                None => serde_json::json!({"error": format!(
                    "unknown stage {stage:?}; use sensor, detector or predictor")}),
            },
            Request::Stop => {
                stop_requested = true;
                serde_json::json!({"stopping": instance})
            }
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
        if watchdog
            && sup.all_running()
            && last_watchdog.elapsed() > Duration::from_micros(watchdog_usec / 2)
        {
            let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Watchdog]);
            last_watchdog = Instant::now();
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
        if opts.max_shots.is_some_and(|n| monitor.shots >= n) {
            tracing::info!("{} shots fired; stopping", monitor.shots);
            break;
        }
    }
    if tty {
        eprintln!();
    }
    let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Stopping]);
    shm_peak = shm_peak.max(monitor::shm_bytes(&instance));
    monitor.poll();
    sup.stop_all();
    let summary = summary_json(&cfg, started.elapsed(), &sup, &monitor, shm_peak);
    drop(control);
    drop(sup);
    drop(monitor);
    drop(node);
    let _ = services::clean_dead_nodes(&instance);
    services::remove_shm_if_unused(&instance);
    let _ = std::fs::remove_file(&config_path);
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
            Ok((ExitCode::from(2), summary))
        }
        None => Ok((ExitCode::SUCCESS, summary)),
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
        m.hits,
        m.shots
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
    serde_json::json!({
        "instance": cfg.instance,
        "duration_s": (elapsed.as_secs_f64() * 1000.0).round() / 1000.0,
        "fps_target": cfg.camera.fps,
        "frames_published": m.frames_published,
        "frames_detected": m.frames_detected,
        "aim_commands": m.aim_commands,
        "sensor_seq_gaps": m.sensor_seq.gaps,
        "frames_skipped": m.detector_seq.gaps,
        "e2e_us": m.e2e(),
        "hops_us": m.hops_json(),
        "stages": sup.stages.iter().map(|s| serde_json::json!({
            "name": s.id.name(), "restarts": s.restarts,
            "last_downtime_ms": s.last_downtime_ms})).collect::<Vec<_>>(),
        "shm_bytes": shm,
        "shots": m.shots,
        "hits": m.hits,
        "shot_miss_sum_m": m.shot_miss_sum_m,
        "first_hit_s": m.first_hit_s,
        "first_target_s": m.first_target_s,
        "time_to_first_hit_s": m.time_to_first_hit_s(),
        "rune_activations": m.rune_activations,
        "rune_resets": m.rune_resets,
        "aim": m.aim_json(),
        "detection": m.detection.json(),
        // The MCU link's counters at the end (frames each way, CRC errors, reconnects).
        "serial": sup.status_rows().into_iter().find_map(|r| r.get("serial").cloned()),
    })
}

/// `hawkeye status`.
pub fn execute_status(args: StatusArgs) -> Result<ExitCode> {
    let cfg = load_config(&args.instance)?;
    let v = control::request(&cfg.instance, &Request::Status)?;
    if args.json {
        println!("{v}");
    } else {
        println!(
            "instance {}  supervisor pid {}",
            v["instance"].as_str().unwrap_or("?"),
            v["supervisor_pid"]
        );
        println!(
            "{:<10} {:>8} {:<9} {:>8} {:>12} {:>10}",
            "STAGE", "PID", "STATE", "RESTARTS", "DOWNTIME_MS", "BEAT_MS"
        );
        for s in v["stages"].as_array().into_iter().flatten() {
            let f = |k: &str| match &s[k] {
                serde_json::Value::Null => "-".to_string(),
                serde_json::Value::Number(n) => format!("{:.1}", n.as_f64().unwrap_or(0.0)),
                other => other.to_string().trim_matches('"').to_string(),
            };
            println!(
                "{:<10} {:>8} {:<9} {:>8} {:>12} {:>10}",
                f("name"),
                s["pid"]
                    .as_u64()
                    .map(|p| p.to_string())
                    .unwrap_or("-".into()),
                f("state"),
                s["restarts"],
                f("last_downtime_ms"),
                f("heartbeat_age_ms")
            );
        }
        println!(
            "fps {}  capture→aim p50 {} µs p99 {} µs",
            v["fps"], v["e2e_us"]["p50"], v["e2e_us"]["p99"]
        );
        if let Some(serial) = v["stages"]
            .as_array()
            .and_then(|a| a.iter().find(|s| s["name"] == "sensor"))
            .map(|s| &s["serial"])
        {
            println!(
                "MCU link {}: {}, {} frames in, {} out, {} CRC errors, {} bad values",
                serial["device"].as_str().unwrap_or("?"),
                if serial["connected"] == true {
                    "connected"
                } else {
                    "DOWN"
                },
                serial["frames_rx"],
                serial["frames_tx"],
                serial["crc_errors"],
                serial["rejected_values"]
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `hawkeye restart STAGE`.
pub fn execute_restart(args: RestartArgs) -> Result<ExitCode> {
    if StageId::from_name(&args.stage).is_none() {
        bail!(
            "unknown stage {:?}; use sensor, detector or predictor",
            args.stage
        );
    }
    let cfg = load_config(&args.instance)?;
    control::request(
        &cfg.instance,
        &Request::Restart {
            stage: args.stage.clone(),
        },
    )?;
    tracing::info!("restarting {} of instance {}", args.stage, cfg.instance);
    Ok(ExitCode::SUCCESS)
}

/// `hawkeye stop`: asks the supervisor to stop and waits until its control socket is gone.
pub fn execute_stop(args: StopArgs) -> Result<ExitCode> {
    let cfg = load_config(&args.instance)?;
    control::request(&cfg.instance, &Request::Stop)?;
    let sock = paths::control_socket(&cfg.instance);
    let start = Instant::now();
    while sock.exists() && start.elapsed() < Duration::from_secs(15) {
        std::thread::sleep(Duration::from_millis(20));
    }
    if sock.exists() {
        bail!("instance {:?} did not stop within 15 s", cfg.instance);
    }
    Ok(ExitCode::SUCCESS)
}
