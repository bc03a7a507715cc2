//! The control verbs: `hawkeye status`, `restart` and `stop` ask a running supervisor over its
//! control socket; `hawkeye config` prints the configuration an instance would run with.

use crate::cli::{ConfigArgs, RestartArgs, StatusArgs, StopArgs};
use crate::control::{self, Request};
use crate::paths;
use anyhow::{bail, Result};
use hawkeye_shared::messages::StageId;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// `hawkeye config`: the configuration in effect, as TOML.
pub fn execute_config(args: ConfigArgs) -> Result<ExitCode> {
    let cfg = args.instance.load_config()?;
    print!("{}", cfg.to_toml());
    Ok(ExitCode::SUCCESS)
}

/// `hawkeye status`.
pub fn execute_status(args: StatusArgs) -> Result<ExitCode> {
    // With --instance the file is not read: a pipeline can be watched while its file is edited.
    let instance = crate::params::instance_of(&args.instance)?;
    let v = control::request(&instance, &Request::Status)?;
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
        let sensor = v["stages"]
            .as_array()
            .and_then(|a| a.iter().find(|s| s["name"] == "sensor"));
        if let Some(attitude) = sensor.map(|s| &s["attitude"]).filter(|a| a.is_object()) {
            println!(
                "gimbal attitude: {} frames without it (longest stretch {} ms), {} waited for \
                 late IMU samples",
                attitude["lost_frames"], attitude["longest_gap_ms"], attitude["waited_frames"]
            );
        }
        if sensor.is_some_and(|s| s["camera"]["connected"] == false) {
            println!("camera: waiting for it (absent or unplugged); the MCU link keeps running");
        } else if let Some(age) = sensor
            .filter(|s| s["camera"]["stalled"] == true)
            .and_then(|s| s["camera"]["last_frame_ms_ago"].as_f64())
        {
            println!(
                "camera: STALLED, connected but no frame for {age:.0} ms (a frozen camera, or a \
                 trigger that does not come); the predictor stops aiming"
            );
        }
        if let Some(serial) = sensor.map(|s| &s["serial"]) {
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
    let instance = crate::params::instance_of(&args.instance)?;
    control::request(
        &instance,
        &Request::Restart {
            stage: args.stage.clone(),
        },
    )?;
    tracing::info!("restarting {} of instance {instance}", args.stage);
    Ok(ExitCode::SUCCESS)
}

/// `hawkeye stop`: asks the supervisor to stop and waits until its control socket is gone.
pub fn execute_stop(args: StopArgs) -> Result<ExitCode> {
    let cfg = args.instance.load_config()?;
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
