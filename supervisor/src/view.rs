//! `hawkeye view`: a thin verb over the `hawkeye-view` crate. It takes the camera model from
//! the configuration in effect (the running supervisor's copy, else the one the options name),
//! asks the supervisor for its stage list once a second, and serves the page until
//! SIGINT/SIGTERM.

use crate::cli::ViewArgs;
use crate::control::{self, Request};
use crate::paths;
use anyhow::{Context, Result};
use hawkeye_shared::Config;
use hawkeye_view::{Projector, ViewOptions};
use std::io::Write;
use std::process::ExitCode;
use std::time::Duration;

/// `hawkeye view`.
pub fn execute_view(args: ViewArgs) -> Result<ExitCode> {
    let mut cfg = args.instance.load_config()?;
    let running = paths::instance_dir(&cfg.instance).join("config.toml");
    if let Some(text) = crate::record::running_config(&running) {
        let instance = cfg.instance.clone();
        cfg = Config::from_toml_str(&text, &running.display().to_string())?;
        cfg.instance = instance;
    } else {
        tracing::warn!(
            "instance {:?} has no running supervisor yet: the view draws with the camera model \
             the options name",
            cfg.instance
        );
    }
    let opts = ViewOptions {
        max_width: args.max_width,
        fps: args.fps,
        jpeg_quality: args.jpeg_quality,
        idle: Duration::from_secs(3),
    };
    let projector = Projector::new(&cfg.camera, &cfg.extrinsics);
    let instance = cfg.instance.clone();
    let status = {
        let instance = instance.clone();
        Box::new(move || {
            control::request(&instance, &Request::Status)
                .ok()
                .map(|v| v["stages"].clone())
        })
    };
    let json = args.json;
    hawkeye_view::serve(
        &instance,
        &args.bind,
        args.foxglove.as_deref(),
        &projector,
        &opts,
        Some(status),
        |s| {
            let url = format!("http://{}/", s.http);
            tracing::info!("serving the view of instance {instance} on {url}");
            if let Some(p) = s.foxglove_port {
                tracing::info!(
                    "Foxglove WebSocket server on port {p}: open ws://<this host>:{p} in Foxglove"
                );
            }
            if json {
                println!(
                    "{}",
                    serde_json::json!({"url": url, "addr": s.http.to_string(),
                                       "instance": instance, "foxglove_port": s.foxglove_port})
                );
                let _ = std::io::stdout().flush();
            }
        },
    )
    .with_context(|| format!("viewing instance {:?}", cfg.instance))?;
    Ok(ExitCode::SUCCESS)
}
