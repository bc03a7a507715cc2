//! `hawkeye record` and `hawkeye replay`: thin verbs over the `hawkeye-record` crate. `record`
//! finds the configuration in effect (the running supervisor's copy, else the one the options
//! name); `replay` starts a detector and a predictor of its own on a private instance with the
//! recording's configuration, replays into them and stops them.

use crate::cli::{RecordArgs, RecordFrames, ReplayArgs};
use crate::control::{self, Request};
use crate::paths;
use crate::supervise::stage_binary;
use anyhow::{Context, Result};
use hawkeye_record::reader::Recording;
use hawkeye_record::recorder::{self, RecordOptions};
use hawkeye_record::replay::{self, ReplayOptions};
use hawkeye_record::ring::RingOptions;
use hawkeye_record::writer::{FrameMode, WriterOptions};
use hawkeye_shared::messages::StageId;
use hawkeye_shared::services;
use hawkeye_shared::stage::SUPERVISED_ENV;
use hawkeye_shared::Config;
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

/// The file in the instance directory a `hawkeye record --dump` raises and ring recorders watch.
const DUMP_REQUEST: &str = "dump.request";

/// The configuration a running supervisor wrote for its stages, once it is complete (a
/// supervisor starting at this moment may have created the file and not yet written it).
pub(crate) fn running_config(path: &std::path::Path) -> Option<String> {
    for _ in 0..20 {
        let text = std::fs::read_to_string(path).ok()?;
        if Config::from_toml_str(&text, &path.display().to_string()).is_ok() && !text.is_empty() {
            return Some(text);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    None
}

/// `hawkeye record`.
pub fn execute_record(args: RecordArgs) -> Result<ExitCode> {
    let cfg = args.instance.load_config()?;
    let request_file = paths::instance_dir(&cfg.instance).join(DUMP_REQUEST);
    if args.dump {
        paths::create_instance_dir(&cfg.instance)?;
        let n = hawkeye_record::ring::request_dump(&request_file)
            .with_context(|| format!("writing {}", request_file.display()))?;
        tracing::info!(
            "asked the ring recorders of instance {:?} for a dump (request {n})",
            cfg.instance
        );
        return Ok(ExitCode::SUCCESS);
    }
    let out = args.out.clone().context("--out FILE is needed to record")?;
    let running = paths::instance_dir(&cfg.instance).join("config.toml");
    let (config_toml, config_source) = match running_config(&running) {
        Some(text) => (text, running.display().to_string()),
        None => {
            tracing::warn!(
                "instance {:?} has no running supervisor yet: recording the configuration it \
                 would run with",
                cfg.instance
            );
            let origin = args.instance.config.as_ref().map_or_else(
                || "<embedded default>".to_string(),
                |p| p.display().to_string(),
            );
            (cfg.to_toml(), origin)
        }
    };
    let opts = RecordOptions {
        writer: WriterOptions {
            frames: match args.frames {
                RecordFrames::Raw => FrameMode::Raw,
                RecordFrames::Jpeg => FrameMode::Jpeg,
                RecordFrames::None => FrameMode::None,
            },
            jpeg_quality: args.jpeg_quality,
        },
        max_fps: args.max_fps,
        duration: args.duration.map(Duration::from_secs_f64),
        config_toml,
        config_source,
        ring: match args.ring {
            None => None,
            Some(seconds) => {
                if !(seconds > 0.0 && seconds.is_finite()) {
                    anyhow::bail!("--ring {seconds}: give the seconds to keep, e.g. --ring 10");
                }
                for d in &args.dump_on {
                    if !matches!(d.as_str(), "restart" | "miss" | "none") {
                        anyhow::bail!("--dump-on {d}: use restart, miss or none");
                    }
                }
                paths::create_instance_dir(&cfg.instance)?;
                let dir = out
                    .parent()
                    .filter(|p| !p.as_os_str().is_empty())
                    .map_or_else(|| std::path::PathBuf::from("."), |p| p.to_path_buf());
                Some(RingOptions {
                    seconds,
                    max_bytes: args.ring_mb.saturating_mul(1 << 20),
                    on_restart: args.dump_on.iter().any(|d| d == "restart"),
                    on_miss: args.dump_on.iter().any(|d| d == "miss"),
                    out_dir: dir,
                    stem: out
                        .file_stem()
                        .map_or_else(|| "ring".into(), |s| s.to_string_lossy().into_owned()),
                    request_file,
                })
            }
        },
    };
    let summary = recorder::record(&cfg.instance, &out, &opts)
        .with_context(|| format!("recording instance {:?}", cfg.instance))?;
    tracing::info!(
        "recorded {} frames ({} dropped), {} messages, {} bytes into {}",
        summary.frames_recorded,
        summary.frames_dropped,
        summary.messages,
        summary.bytes,
        summary.file
    );
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
    }
    Ok(ExitCode::SUCCESS)
}

/// The replay's stage processes: stopped (SIGTERM, then SIGKILL) and their shared memory
/// removed on drop, whatever way the replay ends.
struct Stages {
    instance: String,
    children: Vec<Child>,
    dir: std::path::PathBuf,
}

impl Drop for Stages {
    fn drop(&mut self) {
        for c in &self.children {
            let _ = nix::sys::signal::kill(
                nix::unistd::Pid::from_raw(c.id() as i32),
                nix::sys::signal::Signal::SIGTERM,
            );
        }
        let start = Instant::now();
        for c in &mut self.children {
            while start.elapsed() < Duration::from_secs(5) {
                if let Ok(Some(_)) = c.try_wait() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
        let _ = services::clean_dead_nodes(&self.instance);
        services::remove_shm_if_unused(&self.instance);
        let _ = std::fs::remove_file(self.dir.join("config.toml"));
        let _ = std::fs::remove_dir(&self.dir);
    }
}

/// How long the replay's detector and predictor may take to open their ports.
const STAGE_START: Duration = Duration::from_secs(60);

/// `hawkeye replay FILE`.
pub fn execute_replay(args: ReplayArgs) -> Result<ExitCode> {
    let rec = Recording::open(&args.file, args.partial)?;
    rec.require_raw_frames()?;
    let mut cfg = match &args.instance.config {
        Some(path) => Config::load(Some(path))?,
        None => Config::from_toml_str(
            &rec.config_toml,
            &format!("{} (its hawkeye.config record)", args.file.display()),
        )?,
    };
    cfg.instance = match &args.instance.instance {
        Some(i) => i.clone(),
        None => format!("replay-{}", std::process::id()),
    };
    services::validate_instance(&cfg.instance)?;
    let instance = cfg.instance.clone();
    if control::request(&instance, &Request::Status).is_ok() {
        anyhow::bail!(
            "instance {instance:?} is running a pipeline; a replay needs an instance of its own \
             (leave out --instance, or name an unused one)"
        );
    }
    let dir = paths::create_instance_dir(&instance)?;
    services::clean_dead_nodes(&instance)?;
    services::remove_shm_if_unused(&instance);
    let config_path = paths::write_instance_config(&dir, &cfg)?;
    let node = services::create_node(&instance, "hawkeye-replay")?;
    let mut stages = Stages {
        instance: instance.clone(),
        children: Vec::new(),
        dir,
    };
    for id in [StageId::Detector, StageId::Predictor] {
        let program = stage_binary(id)?;
        let child = Command::new(&program)
            .arg("--config")
            .arg(&config_path)
            .arg("--instance")
            .arg(&instance)
            .env(SUPERVISED_ENV, "1")
            .stdin(Stdio::null())
            .spawn()
            .with_context(|| format!("starting {}", program.display()))?;
        stages.children.push(child);
    }
    let started = Instant::now();
    loop {
        match replay::wait_for_stages(&node, Duration::from_millis(500)) {
            Ok(()) => break,
            Err(replay::ReplayError::StagesNotReady(_)) => {
                if started.elapsed() >= STAGE_START {
                    anyhow::bail!(
                        "the replay's detector and predictor did not open their ports within {} s",
                        STAGE_START.as_secs()
                    );
                }
            }
            Err(e) => return Err(e.into()),
        }
        for (c, id) in stages
            .children
            .iter_mut()
            .zip([StageId::Detector, StageId::Predictor])
        {
            if let Ok(Some(status)) = c.try_wait() {
                anyhow::bail!(
                    "the replay's {} exited before it was ready ({status})",
                    id.name()
                );
            }
        }
    }
    let opts = ReplayOptions {
        fast: args.fast,
        from_s: args.from,
        to_s: args.to,
        ..ReplayOptions::default()
    };
    let summary = replay::replay(&rec, &node, &opts)
        .with_context(|| format!("replaying {}", args.file.display()))?;
    drop(stages);
    drop(node);
    let _ = services::clean_dead_nodes(&instance);
    services::remove_shm_if_unused(&instance);
    tracing::info!(
        "replayed {} frames: {} armor lists ({} of {} recorded ones equal), {} aim commands \
         ({} of {} equal), digest {}",
        summary.frames,
        summary.armor_lists,
        summary.recorded.armor_lists_equal,
        summary.recorded.armor_lists_compared,
        summary.aim_commands,
        summary.recorded.aim_commands_equal,
        summary.recorded.aim_commands_compared,
        summary.digest
    );
    if args.compare {
        // With --json stdout holds the one JSON object; the report goes to stderr.
        let text = changes_report(&summary.changes, args.instance.config.as_deref());
        if args.json {
            eprint!("{text}");
        } else {
            print!("{text}");
        }
    }
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
    }
    Ok(ExitCode::SUCCESS)
}

/// `replay --compare`'s report: what changed against the recording, in the terms a tuner
/// reads (found, lost, relabelled plates; fire decisions started and stopped; aim moved).
fn changes_report(
    c: &hawkeye_record::compare::Changes,
    config: Option<&std::path::Path>,
) -> String {
    use std::fmt::Write;
    let under = config.map_or_else(
        || "the recording's own configuration".to_string(),
        |p| p.display().to_string(),
    );
    let (p, a) = (&c.plates, &c.aim);
    let pct = |n: u64, of: u64| {
        if of == 0 {
            0.0
        } else {
            100.0 * n as f64 / of as f64
        }
    };
    let mut s = String::new();
    let _ = writeln!(
        s,
        "replayed under {under}, against the recorded outputs of the same frames:"
    );
    let _ = writeln!(
        s,
        "  plates   {} frames compared, {} changed ({:.1} %): {} recorded, {} now; kept {}, \
         lost {}, new {}, relabelled {}; kept ones moved {:.2} px (median)",
        p.frames,
        p.frames_changed,
        pct(p.frames_changed, p.frames),
        p.plates_recorded,
        p.plates_replayed,
        p.plates_kept,
        p.plates_lost,
        p.plates_new,
        p.labels_changed,
        p.center_shift_px_p50
    );
    let _ = writeln!(
        s,
        "  fire     {} commands compared: fired {} then, {} now; started {}, stopped {}",
        a.commands, a.fire_recorded, a.fire_replayed, a.fire_started, a.fire_stopped
    );
    let _ = writeln!(
        s,
        "  aim      target changed {}, tracking changed {}; yaw moved {:.2} / {:.2} mrad \
         (p50 / p95), pitch {:.2} / {:.2} mrad",
        a.target_changed,
        a.tracking_changed,
        a.yaw_diff_mrad_p50,
        a.yaw_diff_mrad_p95,
        a.pitch_diff_mrad_p50,
        a.pitch_diff_mrad_p95
    );
    if !c.frames_with_plate_changes.is_empty() {
        let _ = writeln!(
            s,
            "  frames whose plates changed: {:?}",
            c.frames_with_plate_changes
        );
    }
    if !c.frames_with_fire_changes.is_empty() {
        let _ = writeln!(
            s,
            "  frames whose fire decision changed: {:?}",
            c.frames_with_fire_changes
        );
    }
    s
}
