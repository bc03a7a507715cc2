//! `[record]`: a recorder the supervisor runs beside the stages (`hawkeye record` as a
//! supervised process: started with the pipeline, started again if it dies, stopped with it),
//! so a robot's service records every match without a second command.

use super::{invalid, Invalid};
use serde::{Deserialize, Serialize};

/// What the supervised recorder writes of the frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RecordedFrames {
    /// As captured (what `hawkeye replay` needs).
    Raw,
    /// JPEG at `record.jpeg_quality`.
    Jpeg,
    /// Headers only.
    None,
}

impl RecordedFrames {
    /// The `hawkeye record --frames` value.
    pub fn name(self) -> &'static str {
        match self {
            RecordedFrames::Raw => "raw",
            RecordedFrames::Jpeg => "jpeg",
            RecordedFrames::None => "none",
        }
    }
}

/// The supervised recorder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecordConfig {
    /// Run it. Default: false.
    pub enabled: bool,
    /// The file (with `ring_s`: the dumps are named after it, beside it). Default:
    /// "hawkeye.mcap".
    pub out: String,
    /// Frames raw, as JPEG or none. Default: "raw".
    pub frames: RecordedFrames,
    /// JPEG quality 1–100 (frames = "jpeg"). Default: 80.
    pub jpeg_quality: u8,
    /// Record at most this many frames a second; 0: every frame. Default: 0.
    pub max_fps: f64,
    /// Keep the last seconds in memory and write them only on a dump (`hawkeye record --dump`,
    /// `dump_on`); 0: write everything into `out`. Default: 10.
    pub ring_s: f64,
    /// Memory the ring may hold, MB. Default: 2048.
    pub ring_mb: u64,
    /// What else dumps the ring: "restart" (a stage's process changed), "miss" (a fired shot
    /// missed; the arena only). Default: ["restart"].
    pub dump_on: Vec<String>,
}

impl Default for RecordConfig {
    fn default() -> Self {
        RecordConfig {
            enabled: false,
            out: "hawkeye.mcap".into(),
            frames: RecordedFrames::Raw,
            jpeg_quality: 80,
            max_fps: 0.0,
            ring_s: 10.0,
            ring_mb: 2048,
            dump_on: vec!["restart".into()],
        }
    }
}

impl RecordConfig {
    /// Checks the `[record]` values.
    pub(super) fn validate(&self) -> Result<(), Invalid> {
        if self.enabled && self.out.trim().is_empty() {
            return invalid("record.out", "give the file to record into");
        }
        if !(1..=100).contains(&self.jpeg_quality) {
            return invalid(
                "record.jpeg_quality",
                format!("{} is not in 1..=100", self.jpeg_quality),
            );
        }
        if !(self.max_fps.is_finite() && self.max_fps >= 0.0) {
            return invalid(
                "record.max_fps",
                format!("{} must be 0 (every frame) or more", self.max_fps),
            );
        }
        if !(self.ring_s.is_finite() && (0.0..=600.0).contains(&self.ring_s)) {
            return invalid(
                "record.ring_s",
                format!("{} is not in 0..=600 s (0: no ring)", self.ring_s),
            );
        }
        if self.ring_s > 0.0 && !(16..=1 << 20).contains(&self.ring_mb) {
            return invalid(
                "record.ring_mb",
                format!("{} MB is not in 16..=1048576", self.ring_mb),
            );
        }
        if let Some(d) = self
            .dump_on
            .iter()
            .find(|d| !matches!(d.as_str(), "restart" | "miss"))
        {
            return invalid(
                "record.dump_on",
                format!("{d:?}: use \"restart\" or \"miss\""),
            );
        }
        Ok(())
    }

    /// The `hawkeye record` arguments after `--config` and `--instance`.
    pub fn args(&self) -> Vec<String> {
        let mut a = vec![
            "record".to_string(),
            "--out".into(),
            self.out.clone(),
            "--frames".into(),
            self.frames.name().into(),
            "--jpeg-quality".into(),
            self.jpeg_quality.to_string(),
        ];
        if self.max_fps > 0.0 {
            a.extend(["--max-fps".into(), self.max_fps.to_string()]);
        }
        if self.ring_s > 0.0 {
            a.extend(["--ring".into(), self.ring_s.to_string()]);
            a.extend(["--ring-mb".into(), self.ring_mb.to_string()]);
            let on = if self.dump_on.is_empty() {
                "none".to_string()
            } else {
                self.dump_on.join(",")
            };
            a.extend(["--dump-on".into(), on]);
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_values_name_their_key_and_good_ones_become_record_arguments() {
        let mut r = RecordConfig {
            enabled: true,
            ..RecordConfig::default()
        };
        assert!(r.validate().is_ok());
        assert_eq!(
            r.args().join(" "),
            "record --out hawkeye.mcap --frames raw --jpeg-quality 80 --ring 10 --ring-mb 2048 \
             --dump-on restart"
        );
        r.ring_s = 0.0;
        r.max_fps = 30.0;
        assert_eq!(
            r.args().join(" "),
            "record --out hawkeye.mcap --frames raw --jpeg-quality 80 --max-fps 30"
        );
        for (key, bad) in [
            (
                "record.out",
                RecordConfig {
                    enabled: true,
                    out: " ".into(),
                    ..RecordConfig::default()
                },
            ),
            (
                "record.ring_s",
                RecordConfig {
                    ring_s: -1.0,
                    ..RecordConfig::default()
                },
            ),
            (
                "record.ring_mb",
                RecordConfig {
                    ring_mb: 1,
                    ..RecordConfig::default()
                },
            ),
            (
                "record.dump_on",
                RecordConfig {
                    dump_on: vec!["crash".into()],
                    ..RecordConfig::default()
                },
            ),
            (
                "record.jpeg_quality",
                RecordConfig {
                    jpeg_quality: 0,
                    ..RecordConfig::default()
                },
            ),
        ] {
            assert_eq!(bad.validate().unwrap_err().key, key);
        }
    }
}
