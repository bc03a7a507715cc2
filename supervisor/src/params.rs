//! Live parameters of a running pipeline: `hawkeye params` and `hawkeye set` (the client side),
//! [`LiveParams`] (the supervisor's side: what each stage runs with, the checks, sending, saving)
//! and [`ConfigSource`], the configuration file `hawkeye restart` re-reads.
//!
//! Which keys are live is [`hawkeye_shared::config::live::LIVE`]; how a value travels to a stage
//! is that module's doc. The supervisor keeps, per stage, the configuration its process runs
//! with: the instance's `config.toml` when the process started, plus the live changes since.
//! A new process of a stage (a crash, `hawkeye restart`) starts from the file again, so a live
//! value lasts past it only when it was saved (`hawkeye set --save`), which writes it into the
//! user's config file in place and into the instance's `config.toml`.

use crate::cli::InstanceArgs;
use crate::control::{self, Request};
use crate::paths;
use crate::supervise::Supervisor;
use anyhow::{bail, Context, Result};
use clap::Args;
use hawkeye_shared::config::live::{self, LiveKind, LiveUpdate};
use hawkeye_shared::config::ConfigError;
use hawkeye_shared::messages::{counter, StageId};
use hawkeye_shared::services::{self, Ipc};
use hawkeye_shared::Config;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use serde_json::{json, Value};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// `hawkeye params`.
#[derive(Debug, Clone, Args)]
pub struct ParamsArgs {
    /// Only the keys this stage reads: sensor, detector, predictor or supervisor.
    pub stage: Option<String>,
    /// Print JSON: {"params":[{"key","value","live","stage","stages","changed"}],
    /// "config_file","generation","live_stages":[{"stage","generation","applied"}]}; `stage` is
    /// the stage that applies the key (the first of `stages`, every stage that reads it),
    /// `changed` a live value not yet saved; `live_stages` the generation of live values sent
    /// to each stage and the one it reports in effect.
    #[arg(long)]
    pub json: bool,
    /// Instance selection.
    #[command(flatten)]
    pub instance: InstanceArgs,
}

/// `hawkeye set`.
#[derive(Debug, Clone, Args)]
pub struct SetArgs {
    /// Dotted key, e.g. `predictor.dispersion_mrad` (`hawkeye params` lists which are live).
    #[arg(required_unless_present = "save", requires = "value")]
    pub key: Option<String>,
    /// The new value as the config file writes it: `2.5`, `120`, `true`.
    #[arg(allow_hyphen_values = true)]
    pub value: Option<String>,
    /// Write the live values not yet saved into the config file the pipeline was started with,
    /// in place (comments, order and other keys kept); with KEY VALUE, after setting it.
    #[arg(long)]
    pub save: bool,
    /// Instance selection.
    #[command(flatten)]
    pub instance: InstanceArgs,
}

/// Stage names `params STAGE` accepts.
const STAGE_NAMES: [&str; 4] = ["sensor", "detector", "predictor", "supervisor"];

/// The stages that read `key`, the one that applies it first (for a live key, the one that
/// takes it live). "supervisor" means the supervisor reads it when the pipeline starts.
pub fn stages_of(key: &str) -> &'static [&'static str] {
    if let Some(p) = live::live(key) {
        return match p.stage {
            StageId::Sensor => &["sensor"],
            StageId::Detector => &["detector"],
            StageId::Predictor => &["predictor"],
        };
    }
    let mut parts = key.split('.');
    let table = parts.next().unwrap_or("");
    let field = parts.next().unwrap_or("");
    match table {
        "detector" => &["detector"],
        "predictor" => &["predictor"],
        "extrinsics" => &["predictor", "detector"],
        "camera" if ["width", "height", "fx", "fy", "cx", "cy", "distortion"].contains(&field) => {
            &["sensor", "detector"]
        }
        "camera" | "sim" | "serial" => &["sensor"],
        _ => &["supervisor"],
    }
}

/// The configuration file a pipeline was started with and the command-line overrides on top of
/// it, to read it again as `hawkeye run` did (`hawkeye restart`).
#[derive(Debug, Clone)]
pub struct ConfigSource {
    /// The file, absolute; `None`: the configuration was not read from a file (the embedded
    /// default, a bench), and reading it again gives what the pipeline started with.
    pub path: Option<PathBuf>,
    /// The instance the pipeline runs as (the file's `instance` may say otherwise).
    pub instance: String,
    /// `hawkeye run --fps`.
    pub fps: Option<f64>,
}

impl ConfigSource {
    /// Reads and checks the file again with the overrides; the error names the key, the file
    /// and the line. `Ok(None)` when there is no file.
    pub fn load(&self) -> Result<Option<Config>, String> {
        let Some(path) = &self.path else {
            return Ok(None);
        };
        let mut cfg = Config::load(Some(path)).map_err(|e| describe_config_error(&e, path))?;
        cfg.instance = self.instance.clone();
        if let Some(fps) = self.fps {
            cfg.camera.fps = fps;
        }
        let cfg = Config::from_toml_str(&cfg.to_toml(), "--fps")
            .map_err(|e| describe_config_error(&e, path))?;
        Ok(Some(cfg))
    }
}

/// A config error as the user should read it: the parser's message (which has the line), or
/// for a value out of range the key, the file and the line of the key in the file.
pub fn describe_config_error(err: &ConfigError, path: &Path) -> String {
    match err {
        ConfigError::Invalid { key, message, .. } => {
            let line = std::fs::read_to_string(path)
                .ok()
                .and_then(|text| key_line(&text, key));
            match line {
                Some(n) => format!(
                    "invalid config file {}: key `{key}` (line {n}): {message}",
                    path.display()
                ),
                None => format!(
                    "invalid config file {}: key `{key}`: {message}",
                    path.display()
                ),
            }
        }
        other => other.to_string(),
    }
}

/// The 1-based line of dotted `key` in the TOML `text` (of the deepest part of it the file has).
pub fn key_line(text: &str, key: &str) -> Option<usize> {
    let doc = toml_edit::Document::parse(text).ok()?;
    let mut table: &dyn toml_edit::TableLike = doc.as_table();
    let mut offset = None;
    for part in key.split('.') {
        let Some((k, item)) = table.get_key_value(part) else {
            break;
        };
        offset = k.span().or_else(|| item.span()).map(|s| s.start).or(offset);
        match item.as_table_like() {
            Some(t) => table = t,
            None => break,
        }
    }
    let offset = offset?;
    Some(text.get(..offset)?.matches('\n').count() + 1)
}

/// `text` (a config file) with each `(key, value)` set, as the file writes its type; every
/// comment, other key and their order kept (a replaced value keeps its trailing comment).
pub fn update_text(text: &str, values: &[(&str, LiveKind, f64)]) -> Result<String, String> {
    use toml_edit::{DocumentMut, Item, Table, Value as TomlValue};
    let mut doc: DocumentMut = text
        .parse()
        .map_err(|e: toml_edit::TomlError| format!("is not valid TOML: {e}"))?;
    for &(key, kind, v) in values {
        let parts: Vec<&str> = key.split('.').collect();
        let (last, tables) = parts.split_last().ok_or("empty key")?;
        let mut table: &mut dyn toml_edit::TableLike = doc.as_table_mut();
        for t in tables {
            table = table
                .entry(t)
                .or_insert_with(|| Item::Table(Table::new()))
                .as_table_like_mut()
                .ok_or_else(|| format!("`{t}` is not a table"))?;
        }
        let mut value = match kind {
            LiveKind::Float => TomlValue::from(v),
            LiveKind::Integer => TomlValue::from(v as i64),
            LiveKind::Bool => TomlValue::from(v != 0.0),
        };
        match table.get_mut(last).and_then(Item::as_value_mut) {
            Some(old) => {
                *value.decor_mut() = old.decor().clone();
                *old = value;
            }
            None => {
                table.insert(last, Item::Value(value));
            }
        }
    }
    Ok(doc.to_string())
}

/// What one stage's process runs with.
struct StageLive {
    id: StageId,
    /// The configuration in effect in the process.
    cfg: Config,
    /// Generation of `cfg` (0: as the process started).
    generation: u64,
    /// The process `cfg` belongs to.
    pid: Option<u32>,
    /// Live keys changed and not saved.
    changed: BTreeSet<&'static str>,
    /// When `cfg` was last sent.
    sent_at: Option<Instant>,
    /// The generation the process last reported in effect.
    applied: u64,
}

/// Resend an update a stage has not reported after this long.
const RESEND_AFTER: Duration = Duration::from_millis(100);

/// The supervisor's side of the live parameters.
pub struct LiveParams {
    source: ConfigSource,
    /// The configuration the pipeline started with (the supervisor's own keys).
    started: Config,
    /// What a stage process starts from: the instance's `config.toml`.
    current: Config,
    /// The instance's `config.toml`.
    instance_file: PathBuf,
    stages: Vec<StageLive>,
    generation: u64,
    publisher: Publisher<Ipc, LiveUpdate, ()>,
}

impl LiveParams {
    /// The live parameters of a pipeline started with `cfg`, written to `instance_file`, from
    /// `source`.
    pub fn new(
        node: &Node<Ipc>,
        cfg: &Config,
        instance_file: &Path,
        source: ConfigSource,
    ) -> Result<Self> {
        let publisher = services::params_service(node)?
            .publisher_builder()
            .create()
            .context("creating the hawkeye/params publisher")?;
        let stages = StageId::ALL
            .into_iter()
            .map(|id| StageLive {
                id,
                cfg: cfg.clone(),
                generation: 0,
                pid: None,
                changed: BTreeSet::new(),
                sent_at: None,
                applied: 0,
            })
            .collect();
        Ok(LiveParams {
            source,
            started: cfg.clone(),
            current: cfg.clone(),
            instance_file: instance_file.to_path_buf(),
            stages,
            generation: 0,
            publisher,
        })
    }

    /// One supervision step: a new process of a stage starts from the file; an update a stage
    /// has not reported yet is sent again.
    pub fn tick(&mut self, sup: &Supervisor) {
        for s in &mut self.stages {
            let Some(proc_) = sup.stages.iter().find(|p| p.id == s.id) else {
                continue;
            };
            let pid = proc_.pid();
            if pid != s.pid {
                s.pid = pid;
                s.cfg = self.current.clone();
                s.generation = 0;
                s.changed.clear();
                s.sent_at = None;
                s.applied = 0;
                continue;
            }
            let reported = proc_.counters[counter::PARAMS_GENERATION];
            s.applied = reported.min(s.generation);
            let due = s.sent_at.is_none_or(|t| t.elapsed() >= RESEND_AFTER);
            if pid.is_some() && s.generation > reported && due {
                send(&self.publisher, s);
            }
        }
    }

    fn stage(&self, name: &str) -> Option<&StageLive> {
        self.stages.iter().find(|s| s.id.name() == name)
    }

    /// The reply to `params`: every key with the value in effect in the stage that applies it.
    pub fn params_json(&self, stage: Option<&str>) -> Value {
        if let Some(name) = stage.filter(|n| !STAGE_NAMES.contains(n)) {
            return json!({"error": format!(
                "unknown stage {name:?}; use sensor, detector, predictor or supervisor")});
        }
        // Each configuration flattened once: the reply is built within the control budget.
        let flat = |cfg: &Config| -> std::collections::HashMap<String, Value> {
            live::flatten(cfg)
                .into_iter()
                .filter_map(|(k, v)| Some((k, serde_json::to_value(v).ok()?)))
                .collect()
        };
        let started = flat(&self.started);
        let by_stage: Vec<(&str, std::collections::HashMap<String, Value>)> = self
            .stages
            .iter()
            .map(|s| (s.id.name(), flat(&s.cfg)))
            .collect();
        let mut rows = Vec::new();
        for (key, _) in live::flatten(&self.started) {
            let stages = stages_of(&key);
            if stage.is_some_and(|n| !stages.contains(&n)) {
                continue;
            }
            let values = by_stage
                .iter()
                .find(|(n, _)| *n == stages[0])
                .map_or(&started, |(_, v)| v);
            let value = values.get(&key).cloned().unwrap_or(Value::Null);
            let changed = self
                .stage(stages[0])
                .is_some_and(|s| s.changed.contains(key.as_str()));
            rows.push(json!({
                "key": key,
                "value": value,
                "live": live::live(&key).is_some(),
                "stage": stages[0],
                "stages": stages,
                "changed": changed,
            }));
        }
        // Per stage with live keys: the generation sent and the one it reports in effect.
        let live_stages: Vec<Value> = self
            .stages
            .iter()
            .filter(|s| live::LIVE.iter().any(|p| p.stage == s.id))
            .map(
                |s| json!({"stage": s.id.name(), "generation": s.generation, "applied": s.applied}),
            )
            .collect();
        json!({
            "params": rows,
            "config_file": self.source.path,
            "generation": self.generation,
            "live_stages": live_stages,
            "running": true,
        })
    }

    /// The reply to `set KEY VALUE`: the change checked as the file would be and sent to the
    /// stage, or an error saying why not (the value in effect stays).
    pub fn set(&mut self, key: &str, value: &str) -> Value {
        match self.try_set(key, value) {
            Ok(v) => v,
            Err(e) => json!({ "error": e }),
        }
    }

    fn try_set(&mut self, key: &str, value: &str) -> Result<Value, String> {
        let Some(param) = live::live(key) else {
            if value_of(&self.started, key).is_none() {
                return Err(format!(
                    "there is no key `{key}`; `hawkeye params` lists them"
                ));
            }
            return Err(self.not_live(key));
        };
        let generation = self.generation + 1;
        let s = self
            .stages
            .iter_mut()
            .find(|s| s.id == param.stage)
            .ok_or("no such stage")?;
        let name = s.id.name();
        if s.pid.is_none() {
            return Err(format!(
                "the {name} is not running; set `{key}` once `hawkeye status` shows it running"
            ));
        }
        let previous = value_of(&s.cfg, key).unwrap_or(Value::Null);
        let next = live::with_value(&s.cfg, key, value)
            .map_err(|e| format!("refused: {e}; `{key}` stays {previous}"))?;
        s.cfg = next;
        s.generation = generation;
        s.changed.insert(param.key);
        self.generation = generation;
        send(&self.publisher, s);
        tracing::info!("{key} set to {value} (was {previous}) in the {name}");
        Ok(json!({
            "key": key,
            "value": value_of(&s.cfg, key),
            "previous": previous,
            "stage": name,
            "generation": generation,
        }))
    }

    /// Why `key` cannot be set live, and what to do instead.
    fn not_live(&self, key: &str) -> String {
        let stages = stages_of(key);
        let file = match &self.source.path {
            Some(p) => format!("edit it in {}", p.display()),
            None => "start the pipeline with --config FILE, edit it there".to_string(),
        };
        if stages[0] == "supervisor" {
            return format!(
                "`{key}` is not live: the supervisor reads it when the pipeline starts; {file} \
                 and start the pipeline again (`hawkeye stop`, `hawkeye run`)"
            );
        }
        let restarts: Vec<String> = stages
            .iter()
            .map(|s| format!("`hawkeye restart {s}`"))
            .collect();
        let reads = if stages.len() > 1 { "read" } else { "reads" };
        format!(
            "`{key}` is not live: the {} {reads} it when it starts; {file} and run {}",
            stages.join(" and the "),
            restarts.join(" and ")
        )
    }

    /// The reply to `set --save`: the live values not yet saved written into the config file in
    /// place, and into the instance's `config.toml` (a stage's next process starts with them).
    pub fn save(&mut self) -> Value {
        match self.try_save() {
            Ok(v) => v,
            Err(e) => json!({ "error": e }),
        }
    }

    fn try_save(&mut self) -> Result<Value, String> {
        let Some(path) = self.source.path.clone() else {
            return Err(
                "this pipeline was started without --config (the embedded default): \
                        there is no file to save into; start it with --config FILE"
                    .into(),
            );
        };
        let mut values = Vec::new();
        for s in &self.stages {
            for key in &s.changed {
                let p = live::live(key).ok_or("not a live key")?;
                values.push((p.key, p.kind, (p.get)(&s.cfg)));
            }
        }
        let shown = |values: &[(&str, LiveKind, f64)]| -> Vec<Value> {
            values
                .iter()
                .map(|(k, _, _)| {
                    let s = self
                        .stage(stages_of(k)[0])
                        .map_or(&self.started, |s| &s.cfg);
                    json!({"key": k, "value": value_of(s, k)})
                })
                .collect()
        };
        let reply = json!({"file": path, "saved": shown(&values)});
        if values.is_empty() {
            return Ok(reply);
        }
        let text = std::fs::read_to_string(&path)
            .map_err(|e| format!("reading {}: {e}", path.display()))?;
        let new = update_text(&text, &values).map_err(|e| format!("{}: {e}", path.display()))?;
        Config::from_toml_str(&new, &path.display().to_string())
            .map_err(|e| format!("not saved: {} would not load: {e}", path.display()))?;
        hawkeye_calibrate::config_write::write_atomic(&path, new.as_bytes())
            .map_err(|e| e.to_string())?;
        for &(key, _, v) in &values {
            if let Some(p) = live::live(key) {
                (p.set)(&mut self.current, v);
            }
        }
        self.write_current()?;
        for s in &mut self.stages {
            s.changed.clear();
        }
        tracing::info!(
            "saved {} live value(s) into {}",
            values.len(),
            path.display()
        );
        Ok(reply)
    }

    /// Before `restart STAGE`: reads the config file again, checked; on success it becomes what
    /// a stage process starts from. On error (key, file and line) nothing changes.
    pub fn reload(&mut self) -> Result<(), String> {
        if let Some(cfg) = self.source.load()? {
            self.current = cfg;
            self.write_current()?;
        }
        Ok(())
    }

    fn write_current(&self) -> Result<(), String> {
        let dir = self.instance_file.parent().unwrap_or(Path::new("."));
        paths::write_instance_config(dir, &self.current)
            .map(|_| ())
            .map_err(|e| format!("{e:#}"))
    }
}

/// Sends the live values of stage `s`.
fn send(publisher: &Publisher<Ipc, LiveUpdate, ()>, s: &mut StageLive) {
    match publisher.send_copy(LiveUpdate::of(&s.cfg, s.id, s.generation)) {
        Ok(_) => s.sent_at = Some(Instant::now()),
        Err(e) => tracing::warn!("cannot send live parameters to the {}: {e}", s.id.name()),
    }
}

/// The value of dotted `key` in `cfg`, as JSON.
fn value_of(cfg: &Config, key: &str) -> Option<Value> {
    live::flatten(cfg)
        .into_iter()
        .find(|(k, _)| k == key)
        .and_then(|(_, v)| serde_json::to_value(v).ok())
}

/// The instance these options name: `--instance`, else the file's (which must then load).
pub fn instance_of(args: &InstanceArgs) -> Result<String> {
    if let Some(i) = &args.instance {
        services::validate_instance(i)?;
        return Ok(i.clone());
    }
    match Config::load(args.config.as_deref()) {
        Ok(cfg) => Ok(cfg.instance),
        Err(e) => match &args.config {
            Some(p) => bail!("{}", describe_config_error(&e, p)),
            None => Err(e.into()),
        },
    }
}

/// `hawkeye params` with no pipeline running: every key of `cfg` with its value and whether it
/// would be live, in the running pipeline's shape (`changed` false, no generations) plus
/// `"running": false`.
pub fn file_params_json(
    cfg: &Config,
    stage: Option<&str>,
    file: Option<&std::path::Path>,
) -> Value {
    let rows: Vec<Value> = live::flatten(cfg)
        .into_iter()
        .filter_map(|(key, value)| {
            let stages = stages_of(&key);
            if stage.is_some_and(|n| !stages.contains(&n)) {
                return None;
            }
            Some(json!({
                "key": key,
                "value": serde_json::to_value(value).ok()?,
                "live": live::live(&key).is_some(),
                "stage": stages[0],
                "stages": stages,
                "changed": false,
            }))
        })
        .collect();
    json!({
        "params": rows,
        "config_file": file,
        "generation": 0,
        "live_stages": [],
        "running": false,
    })
}

/// `hawkeye params`.
pub fn execute_params(args: ParamsArgs) -> Result<ExitCode> {
    if let Some(s) = args.stage.as_deref().filter(|s| !STAGE_NAMES.contains(s)) {
        bail!("unknown stage {s:?}; use sensor, detector, predictor or supervisor");
    }
    let instance = instance_of(&args.instance)?;
    let v = match control::request(
        &instance,
        &Request::Params {
            stage: args.stage.clone(),
        },
    ) {
        Ok(v) => v,
        // No pipeline: what the configuration would run with, read from the file.
        Err(_) if !crate::paths::control_socket(&instance).exists() => {
            let cfg = args.instance.load_config()?;
            tracing::warn!(
                "no pipeline is running as instance {instance:?}: these are the values it would \
                 start with, from {}",
                args.instance
                    .config
                    .as_ref()
                    .map_or("the embedded default".into(), |p| p.display().to_string())
            );
            file_params_json(&cfg, args.stage.as_deref(), args.instance.config.as_deref())
        }
        Err(e) => return Err(e),
    };
    if args.json {
        println!("{v}");
        return Ok(ExitCode::SUCCESS);
    }
    println!("{:<44} {:<6} {:<22} VALUE", "KEY", "LIVE", "STAGE");
    for p in v["params"].as_array().into_iter().flatten() {
        let stages: Vec<&str> = p["stages"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(Value::as_str)
            .collect();
        let live = match (p["live"] == true, p["changed"] == true) {
            (true, true) => "live*",
            (true, false) => "live",
            _ => "-",
        };
        println!(
            "{:<44} {:<6} {:<22} {}",
            p["key"].as_str().unwrap_or("?"),
            live,
            stages.join(","),
            p["value"]
        );
    }
    for s in v["live_stages"].as_array().into_iter().flatten() {
        if s["generation"] != s["applied"] {
            println!(
                "{}: live values of generation {} sent, {} in effect (it takes them with its \
                 next frame)",
                s["stage"].as_str().unwrap_or("?"),
                s["generation"],
                s["applied"]
            );
        }
    }
    println!(
        "live: `hawkeye set KEY VALUE` applies it from the stage's next frame (* changed, not \
         saved: `hawkeye set --save`); -: `hawkeye restart STAGE` after editing {}",
        v["config_file"].as_str().unwrap_or("the config file")
    );
    Ok(ExitCode::SUCCESS)
}

/// `hawkeye set KEY VALUE [--save]`, `hawkeye set --save`.
pub fn execute_set(args: SetArgs) -> Result<ExitCode> {
    let instance = instance_of(&args.instance)?;
    if let (Some(key), Some(value)) = (args.key, args.value) {
        let v = control::request(&instance, &Request::Set { key, value })?;
        println!(
            "{} = {} (was {}); the {} takes it from its next frame",
            v["key"].as_str().unwrap_or("?"),
            v["value"],
            v["previous"],
            v["stage"].as_str().unwrap_or("stage")
        );
    }
    if args.save {
        let v = control::request(&instance, &Request::Save)?;
        let saved = v["saved"].as_array().cloned().unwrap_or_default();
        let file = v["file"].as_str().unwrap_or("?");
        if saved.is_empty() {
            println!("nothing to save: no live value differs from {file}");
        }
        for s in saved {
            println!(
                "saved {} = {} into {file}",
                s["key"].as_str().unwrap_or("?"),
                s["value"]
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_a_pipeline_the_file_s_values_are_listed_with_what_would_be_live() {
        let mut cfg = Config::default();
        cfg.predictor.dispersion_mrad = 2.5;
        let v = file_params_json(&cfg, Some("predictor"), None);
        assert_eq!(v["running"], false);
        let rows = v["params"].as_array().unwrap();
        let row = |k: &str| rows.iter().find(|r| r["key"] == k).cloned();
        let d = row("predictor.dispersion_mrad").expect("a predictor key");
        assert_eq!(
            (d["value"].as_f64(), d["live"].as_bool()),
            (Some(2.5), Some(true))
        );
        assert!(rows.iter().all(|r| r["stages"]
            .as_array()
            .unwrap()
            .iter()
            .any(|s| s == "predictor")));
        assert!(row("camera.fps").is_none(), "not the predictor's");
        let all = file_params_json(&cfg, None, None);
        let n = all["params"].as_array().unwrap().len();
        assert_eq!(n, live::flatten(&cfg).len(), "every key");
    }

    #[test]
    fn a_saved_value_replaces_the_old_one_in_place_keeping_comments_and_other_keys() {
        let text = "# robot\ninstance = \"r\"\n\n[predictor]\n# fire rule\ndispersion_mrad = 1.5 # measured\nmode = \"predict\"\n";
        let out = update_text(
            text,
            &[
                ("predictor.dispersion_mrad", LiveKind::Float, 3.0),
                ("predictor.fire_min_updates", LiveKind::Integer, 12.0),
                ("detector.label_size_check", LiveKind::Bool, 0.0),
            ],
        )
        .unwrap();
        for kept in ["# robot", "# fire rule", "mode = \"predict\"", "# measured"] {
            assert!(out.contains(kept), "lost {kept:?} in\n{out}");
        }
        assert!(out.contains("dispersion_mrad = 3.0 # measured"), "{out}");
        assert!(out.contains("fire_min_updates = 12"), "{out}");
        assert!(
            out.contains("[detector]\nlabel_size_check = false"),
            "{out}"
        );
        let cfg = Config::from_toml_str(&out, "out").unwrap();
        assert_eq!(cfg.predictor.dispersion_mrad, 3.0);
        assert_eq!(cfg.predictor.fire_min_updates, 12);
        assert!(!cfg.detector.label_size_check);
    }

    #[test]
    fn a_bad_value_in_the_file_is_named_with_its_key_file_and_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("robot.toml");
        let text =
            "instance = \"r\"\n\n[predictor]\nsystem_delay_ms = 5.0\ndispersion_mrad = -2.0\n";
        std::fs::write(&path, text).unwrap();
        let err = Config::load(Some(&path)).unwrap_err();
        let said = describe_config_error(&err, &path);
        assert!(
            said.contains("predictor.dispersion_mrad")
                && said.contains("line 5")
                && said.contains(&path.display().to_string()),
            "{said}"
        );
        assert_eq!(key_line(text, "predictor"), Some(3));
        assert_eq!(key_line(text, "predictor.nis_gate"), Some(3));
        assert_eq!(key_line(text, "serial.device"), None);
    }

    #[test]
    fn every_key_has_the_stages_that_read_it() {
        assert_eq!(stages_of("predictor.dispersion_mrad"), ["predictor"]);
        assert_eq!(stages_of("detector.backend"), ["detector"]);
        assert_eq!(stages_of("camera.fx"), ["sensor", "detector"]);
        assert_eq!(stages_of("camera.fps"), ["sensor"]);
        assert_eq!(stages_of("supervisor.max_restarts"), ["supervisor"]);
        assert_eq!(stages_of("instance"), ["supervisor"]);
    }
}
