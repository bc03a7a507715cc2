//! Live parameters: the keys a running stage takes between two frames (`hawkeye set KEY VALUE`).
//!
//! [`LIVE`] is the one table of them. `hawkeye params` reads it to say which keys are live, the
//! supervisor reads it to pick the values it sends, and the stages apply what they receive
//! through it ([`LiveParam::set`]), so the list cannot drift from what the stages do. Each
//! entry's key is spelled from the field it sets (`stringify!`), so a key cannot name another
//! field either.
//!
//! How a change travels: the supervisor applies it to the stage's configuration as the file would
//! ([`with_value`]: the whole configuration, changed, through [`Config::from_toml_str`], so the
//! same types and range checks), and only a configuration that passes is sent, as one
//! [`LiveUpdate`] holding every live value of the stage, on `hawkeye/params`
//! ([`crate::services::params_service`]). The stage's runtime polls that subscriber once per
//! frame before the frame is processed (an empty receive: a few atomic loads), applies the newest
//! update to its configuration and reports its generation in its heartbeat
//! ([`crate::messages::counter::PARAMS_GENERATION`]); the supervisor sends again until it is
//! reported, so an update lost to a stage that was starting is not lost for good. A restarted
//! stage starts from the configuration file again: live values that were not saved
//! (`hawkeye set --save`) are gone with the process that had them.

use super::{Config, ConfigError};
use crate::messages::StageId;
use iceoryx2::prelude::ZeroCopySend;

/// How a live value is written in the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LiveKind {
    /// A floating-point number.
    Float,
    /// A whole number.
    Integer,
    /// `true` or `false`.
    Bool,
}

/// One live key: which stage applies it and how its value is read from and written into a
/// [`Config`] (as an `f64`: a float as it is, an integer exactly, a bool as 0 or 1).
#[derive(Debug, Clone, Copy)]
pub struct LiveParam {
    /// Dotted key, as in the file (`predictor.dispersion_mrad`).
    pub key: &'static str,
    /// The stage that applies it.
    pub stage: StageId,
    /// Its type in the file.
    pub kind: LiveKind,
    /// Reads the value from a configuration.
    pub get: fn(&Config) -> f64,
    /// Writes a value into a configuration (one [`with_value`] accepted: no checks here).
    pub set: fn(&mut Config, f64),
}

/// A field type a live key may have.
trait LiveValue: Copy {
    fn to_f64(self) -> f64;
    fn from_f64(v: f64) -> Self;
}

impl LiveValue for f64 {
    fn to_f64(self) -> f64 {
        self
    }
    fn from_f64(v: f64) -> Self {
        v
    }
}

impl LiveValue for u8 {
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    fn from_f64(v: f64) -> Self {
        v as u8
    }
}

impl LiveValue for u32 {
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    fn from_f64(v: f64) -> Self {
        v as u32
    }
}

impl LiveValue for bool {
    fn to_f64(self) -> f64 {
        if self {
            1.0
        } else {
            0.0
        }
    }
    fn from_f64(v: f64) -> Self {
        v != 0.0
    }
}

/// Builds [`LIVE`]: `Stage Kind table.field` per entry.
macro_rules! live_table {
    ($( $stage:ident $kind:ident $table:ident . $field:ident ),+ $(,)?) => {
        /// Every live key, by stage. A key not here needs its stage restarted
        /// (`hawkeye restart STAGE` re-reads the file).
        pub const LIVE: &[LiveParam] = &[$(
            LiveParam {
                key: concat!(stringify!($table), ".", stringify!($field)),
                stage: StageId::$stage,
                kind: LiveKind::$kind,
                get: |c: &Config| LiveValue::to_f64(c.$table.$field),
                set: |c: &mut Config, v: f64| c.$table.$field = LiveValue::from_f64(v),
            },
        )+];
    };
}

live_table! {
    // Detector: light-bar thresholds, pairing geometry, number classifier, keypoint network.
    Detector Integer detector.binary_threshold,
    Detector Float detector.color_margin,
    Detector Float detector.rim_color_margin,
    Detector Float detector.min_light_area_px,
    Detector Float detector.max_light_tilt_deg,
    Detector Float detector.min_bar_length_ratio,
    Detector Float detector.max_pair_angle_deg,
    Detector Float detector.min_label_confidence,
    Detector Float detector.negative_reject,
    Detector Bool detector.label_size_check,
    Detector Bool detector.gravity_yaw_search,
    Detector Float detector.keypoint_min_objectness,
    Detector Float detector.keypoint_nms_iou,
    Detector Bool detector.keypoint_refine,
    Detector Integer detector.keypoint_full_search_every,
    // Predictor: system delay, tracker noises and gates, anti-spin, fire tolerances, ballistic
    // offsets.
    Predictor Float predictor.system_delay_ms,
    Predictor Float predictor.process_noise,
    Predictor Float predictor.measurement_noise_m,
    Predictor Float predictor.lost_timeout_ms,
    Predictor Float predictor.match_distance_m,
    Predictor Integer predictor.fire_min_updates,
    Predictor Integer predictor.label_inertia,
    Predictor Bool predictor.force_spin,
    Predictor Float predictor.spin_window_s,
    Predictor Integer predictor.spin_min_transitions,
    Predictor Float predictor.spin_min_spacing_ms,
    Predictor Float predictor.ekf_accel_noise,
    Predictor Float predictor.ekf_accel_tau_s,
    Predictor Float predictor.ekf_yaw_accel_noise,
    Predictor Float predictor.ekf_yaw_accel_tau_s,
    Predictor Float predictor.measurement_depth_noise_m,
    Predictor Float predictor.measurement_yaw_noise_deg,
    Predictor Float predictor.nis_gate,
    Predictor Float predictor.priority_hysteresis,
    Predictor Float predictor.dispersion_mrad,
    Predictor Float predictor.fire_facing_deg,
    Predictor Float predictor.rune_fire_settle_ms,
    Predictor Float predictor.aim_yaw_offset_mrad,
    Predictor Float predictor.aim_pitch_offset_mrad,
}

/// Most live keys a [`LiveUpdate`] carries.
pub const MAX_LIVE: usize = 64;

/// The live entry of `key`, if it is live.
pub fn live(key: &str) -> Option<&'static LiveParam> {
    LIVE.iter().find(|p| p.key == key)
}

/// Fingerprint of [`LIVE`] (its keys in order, FNV-1a): a [`LiveUpdate`] from a build with
/// another table is ignored rather than misread.
pub fn table_id() -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for p in LIVE {
        for b in p.key.bytes().chain([0u8]) {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

/// The live values of one stage, as the supervisor sends them on `hawkeye/params`: every entry
/// of [`LIVE`] by its index (those of other stages are not read).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hawkeye::LiveUpdate")]
pub struct LiveUpdate {
    /// Increases with every change the supervisor accepts (any stage); 0 is the configuration
    /// a stage started with.
    pub generation: u64,
    /// [`table_id`] of the sender.
    pub table_id: u64,
    /// [`StageId`] as u8: the stage these values are for.
    pub stage: u8,
    /// Reserved, zero.
    pub reserved: [u8; 7],
    /// Values by [`LIVE`] index, as [`LiveParam::get`] reads them.
    pub values: [f64; MAX_LIVE],
}

impl LiveUpdate {
    /// The live values of `stage` in `cfg`, as generation `generation`.
    pub fn of(cfg: &Config, stage: StageId, generation: u64) -> Self {
        let mut values = [0.0; MAX_LIVE];
        for (v, p) in values.iter_mut().zip(LIVE) {
            if p.stage == stage {
                *v = (p.get)(cfg);
            }
        }
        LiveUpdate {
            generation,
            table_id: table_id(),
            stage: stage as u8,
            reserved: [0; 7],
            values,
        }
    }

    /// Writes the values meant for `stage` into `cfg`; false (nothing written) when the update
    /// is for another stage or from a build with another table.
    pub fn apply(&self, stage: StageId, cfg: &mut Config) -> bool {
        if self.stage != stage as u8 || self.table_id != table_id() {
            return false;
        }
        for (v, p) in self.values.iter().zip(LIVE) {
            if p.stage == stage {
                (p.set)(cfg, *v);
            }
        }
        true
    }
}

/// A live change that was refused; the value in effect stays.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SetError {
    /// No such key in the configuration.
    #[error("there is no key `{0}`; `hawkeye params` lists them")]
    UnknownKey(String),
    /// The value does not pass the file's checks.
    #[error("`{key}` = {value}: {reason}")]
    Invalid {
        /// Dotted key.
        key: String,
        /// The value as given.
        value: String,
        /// What is wrong and what is allowed (the file's message).
        reason: String,
    },
}

/// `cfg` with `key` set to `value` (TOML: `100`, `0.5`, `true`; anything that is not a TOML
/// value is taken as a string), checked as a file holding it would be: the type of the key and
/// every range check of [`Config::from_toml_str`].
pub fn with_value(cfg: &Config, key: &str, value: &str) -> Result<Config, SetError> {
    let mut doc: toml::Table =
        toml::from_str(&cfg.to_toml()).map_err(|_| SetError::UnknownKey(key.to_string()))?;
    let parsed = toml::from_str::<toml::Table>(&format!("v = {value}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(value.to_string()));
    let slot = lookup_mut(&mut doc, key).ok_or_else(|| SetError::UnknownKey(key.to_string()))?;
    if slot.is_table() {
        return Err(SetError::UnknownKey(key.to_string()));
    }
    *slot = parsed;
    let text = toml::to_string(&doc).map_err(|e| SetError::Invalid {
        key: key.to_string(),
        value: value.to_string(),
        reason: e.to_string(),
    })?;
    Config::from_toml_str(&text, "hawkeye set").map_err(|e| SetError::Invalid {
        key: key.to_string(),
        value: value.to_string(),
        reason: reason_of(&e, key),
    })
}

/// The part of a config error about `key` that says what is wrong (the generated document's
/// line and column mean nothing to someone who typed one value).
fn reason_of(e: &ConfigError, key: &str) -> String {
    match e {
        ConfigError::Invalid {
            key: named,
            message,
            ..
        } if named == key => message.clone(),
        ConfigError::Parse { message, .. } => message
            .lines()
            .rev()
            .find(|l| !l.trim().is_empty() && !l.trim_start().starts_with('|'))
            .unwrap_or(message)
            .trim()
            .to_string(),
        ConfigError::Invalid { key, message, .. } => format!("`{key}`: {message}"),
        ConfigError::Read { .. } => e.to_string(),
    }
}

fn lookup_mut<'a>(doc: &'a mut toml::Table, key: &str) -> Option<&'a mut toml::Value> {
    let mut parts = key.split('.');
    let mut slot = doc.get_mut(parts.next()?)?;
    for part in parts {
        slot = slot.as_table_mut()?.get_mut(part)?;
    }
    Some(slot)
}

/// Every key of `cfg` with its value, sorted by key (tables flattened to dotted keys; arrays,
/// including arrays of tables, are one value).
pub fn flatten(cfg: &Config) -> Vec<(String, toml::Value)> {
    fn walk(prefix: &str, t: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
        for (k, v) in t {
            let key = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(inner) => walk(&key, inner, out),
                other => out.push((key, other.clone())),
            }
        }
    }
    let mut out = Vec::new();
    if let Ok(doc) = toml::from_str::<toml::Table>(&cfg.to_toml()) {
        walk("", &doc, &mut out);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn value_of(cfg: &Config, key: &str) -> toml::Value {
        flatten(cfg)
            .into_iter()
            .find(|(k, _)| k == key)
            .unwrap_or_else(|| panic!("{key} is not a key of the file"))
            .1
    }

    fn as_f64(v: &toml::Value) -> f64 {
        match v {
            toml::Value::Float(f) => *f,
            toml::Value::Integer(i) => *i as f64,
            toml::Value::Boolean(b) => f64::from(u8::from(*b)),
            other => panic!("{other:?} is not a live value"),
        }
    }

    #[test]
    fn every_live_key_reads_and_writes_the_file_key_of_its_name() {
        assert!(LIVE.len() <= MAX_LIVE);
        let base = Config::default();
        for p in LIVE {
            let v = value_of(&base, p.key);
            assert_eq!((p.get)(&base), as_f64(&v), "{}", p.key);
            let kind = match v {
                toml::Value::Float(_) => LiveKind::Float,
                toml::Value::Integer(_) => LiveKind::Integer,
                _ => LiveKind::Bool,
            };
            assert_eq!(p.kind, kind, "{}", p.key);
            let stage = p.key.split('.').next().unwrap();
            assert_eq!(p.stage.name(), stage, "{}", p.key);
            let mut changed = base.clone();
            let new = if p.kind == LiveKind::Bool {
                1.0 - (p.get)(&base)
            } else {
                (p.get)(&base) + 1.0
            };
            (p.set)(&mut changed, new);
            assert_eq!(as_f64(&value_of(&changed, p.key)), new, "{}", p.key);
            assert_eq!((p.get)(&changed), new, "{}", p.key);
        }
    }

    #[test]
    fn an_update_carries_the_values_of_its_stage_only() {
        let mut cfg = Config::default();
        cfg.predictor.dispersion_mrad = 40.0;
        cfg.detector.binary_threshold = 150;
        let u = LiveUpdate::of(&cfg, StageId::Predictor, 3);
        let mut target = Config::default();
        assert!(!u.apply(StageId::Detector, &mut target));
        assert!(u.apply(StageId::Predictor, &mut target));
        assert_eq!(target.predictor.dispersion_mrad, 40.0);
        assert_eq!(target.detector.binary_threshold, 100);
        let foreign = LiveUpdate { table_id: 1, ..u };
        assert!(!foreign.apply(StageId::Predictor, &mut Config::default()));
    }

    #[test]
    fn a_value_is_checked_as_the_file_would_check_it() {
        let cfg = Config::default();
        let ok = with_value(&cfg, "predictor.dispersion_mrad", "40").unwrap();
        assert_eq!(ok.predictor.dispersion_mrad, 40.0);
        let ok = with_value(&cfg, "detector.label_size_check", "false").unwrap();
        assert!(!ok.detector.label_size_check);
        for (key, value, says) in [
            (
                "predictor.ekf_accel_tau_s",
                "0",
                "predictor.ekf_accel_tau_s",
            ),
            ("detector.binary_threshold", "300", "u8"),
            ("detector.min_label_confidence", "1.5", "[0, 1]"),
            ("predictor.fire_min_updates", "many", "invalid type"),
        ] {
            let err = with_value(&cfg, key, value).unwrap_err();
            let text = err.to_string();
            assert!(text.contains(key) && text.contains(says), "{key}: {text}");
        }
        assert_eq!(
            with_value(&cfg, "predictor.dispersion", "1"),
            Err(SetError::UnknownKey("predictor.dispersion".into()))
        );
        assert!(matches!(
            with_value(&cfg, "predictor", "1"),
            Err(SetError::UnknownKey(_))
        ));
    }
}
