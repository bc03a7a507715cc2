//! The `hawkeye` command line: every subcommand and flag, as clap structs. Nothing here runs a
//! command; `main` hands each one to the module that does.

use anyhow::Result;
use clap::{Args, Parser, Subcommand};
use hawkeye_shared::{services, Config};
use std::path::PathBuf;

/// hawkeye: RoboMaster auto-aim vision. Runs the sensor, detector and predictor stages as
/// supervised processes over iceoryx2 shared memory.
#[derive(Debug, Parser)]
#[command(name = "hawkeye", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Options naming a pipeline instance.
#[derive(Debug, Clone, Args)]
pub struct InstanceArgs {
    /// Configuration file (TOML); the embedded default (simulated arena) when absent.
    #[arg(long, value_name = "PATH", global = true)]
    pub config: Option<PathBuf>,
    /// Instance name (iceoryx2 prefix); overrides the file's `instance`.
    #[arg(long, value_name = "NAME", global = true)]
    pub instance: Option<String>,
}

impl InstanceArgs {
    /// The configuration these options name: the file (or the embedded default), with the
    /// instance name overridden when one is given.
    pub fn load_config(&self) -> Result<Config> {
        let mut cfg = Config::load(self.config.as_deref())?;
        if let Some(i) = &self.instance {
            services::validate_instance(i)?;
            cfg.instance = i.clone();
        }
        Ok(cfg)
    }
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Lifecycle: start the pipeline and supervise it until stopped.
    Run(RunArgs),
    /// Monitoring: show the stages of a running pipeline.
    Status(StatusArgs),
    /// Lifecycle: restart one stage of a running pipeline.
    Restart(RestartArgs),
    /// Lifecycle: stop a running pipeline.
    Stop(StopArgs),
    /// Monitoring: list every parameter of a running pipeline, its value and whether it is live.
    Params(crate::params::ParamsArgs),
    /// Setup: change a live parameter in the running stage from its next frame; `--save`
    /// writes the live values into the config file.
    Set(crate::params::SetArgs),
    /// Setup: print the configuration in effect as TOML.
    Config(ConfigArgs),
    /// Monitoring: record a running instance (frames, MCU states, armor lists, aim commands,
    /// the config in effect) into an MCAP file, as one more subscriber.
    Record(RecordArgs),
    /// Monitoring: serve a live view of a running instance in the browser (the camera image
    /// with the plates, aim point and fire decision drawn over it; fps, latency per hop,
    /// restarts, hit rate), as one more subscriber.
    View(ViewArgs),
    /// Tools: run the pipeline in the arena for a long while with faults injected on a seeded
    /// schedule (stages killed and hung, a crash loop, the supervisor killed, the MCU link
    /// pulled, garbage and NaN on it, CPU hogs) and report detection and recovery per fault,
    /// commands with NaN or fired while a stage was down, leaks. Exit 1 when a target is missed.
    Soak(SoakArgs),
    /// Tools: replay a recording in place of the sensor through a detector and predictor of
    /// its own, and hash what they publish.
    Replay(ReplayArgs),
    /// Tools: run the simulated MCU alone behind a pseudo-terminal (for testing other programs
    /// against hawkeye's serial protocol).
    SimMcu(SimMcuArgs),
    /// Benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Tools: data sets for the number classifier (`tools/train_number.py`).
    #[command(subcommand)]
    Dataset(DatasetCommand),
    /// Setup: calibrate the camera from views of a board.
    #[command(subcommand)]
    Calibrate(CalibrateCommand),
    /// Internal: the receiving side of `bench transport`.
    #[command(hide = true)]
    BenchPeer(BenchPeerArgs),
}

/// `hawkeye bench-peer`, the receiving side of `hawkeye bench transport`: the bench starts it
/// with these flags (`hawkeye_bench::transport::PeerArgs::command_line`).
#[derive(Debug, Clone, Args)]
pub struct BenchPeerArgs {
    /// Transport to receive on: `iceoryx2` or `unix-socket`.
    #[arg(long)]
    pub transport: String,
    /// Payload size in bytes.
    #[arg(long)]
    pub bytes: usize,
    /// Samples to measure (after the warm-up ones).
    #[arg(long)]
    pub samples: usize,
    /// iceoryx2 instance of the bench run.
    #[arg(long)]
    pub instance: String,
    /// Socket to connect to (unix-socket only).
    #[arg(long)]
    pub socket: Option<std::path::PathBuf>,
}

/// `hawkeye run`.
#[derive(Debug, Clone, Args)]
pub struct RunArgs {
    /// Instance selection.
    #[command(flatten)]
    pub instance: InstanceArgs,
    /// Stop after this many seconds (default: run until SIGINT/SIGTERM or `hawkeye stop`).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Print exactly one JSON summary object on stdout when the run ends:
    /// {"instance","duration_s","fps_target","frames_published","frames_detected","aim_commands",
    /// "sensor_seq_gaps","e2e_us":{"p50","p99","max"},"hops_us":{...},"stages":[{"name","restarts"}],
    /// "shm_bytes",...,"serial":{"frames_rx","frames_tx","crc_errors",...}}
    #[arg(long)]
    pub json: bool,
    /// Override `camera.fps`.
    #[arg(long, value_name = "F")]
    pub fps: Option<f64>,
    /// Write PNG plots into this folder (made if missing) when the run ends: latency.png, the
    /// monitor's latency histogram of each hop with p50 and p99.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
}

/// `hawkeye status`.
#[derive(Debug, Clone, Args)]
pub struct StatusArgs {
    /// Instance selection.
    #[command(flatten)]
    pub instance: InstanceArgs,
    /// Print JSON: {"instance","supervisor_pid","stages":[{"name","pid","state","restarts",
    /// "last_downtime_ms","uptime_s","heartbeat_age_ms",...}],...}
    #[arg(long)]
    pub json: bool,
}

/// `hawkeye restart`.
#[derive(Debug, Clone, Args)]
pub struct RestartArgs {
    /// Stage to restart: sensor, detector or predictor.
    pub stage: String,
    /// Instance selection.
    #[command(flatten)]
    pub instance: InstanceArgs,
}

/// `hawkeye stop`.
#[derive(Debug, Clone, Args)]
pub struct StopArgs {
    /// Instance selection.
    #[command(flatten)]
    pub instance: InstanceArgs,
}

/// `hawkeye config`.
#[derive(Debug, Clone, Args)]
pub struct ConfigArgs {
    /// Instance selection.
    #[command(flatten)]
    pub instance: InstanceArgs,
}

/// How `record` writes frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RecordFrames {
    /// As captured (Foxglove RawImage: bgr8, bayer_rggb8, ...); what `replay` needs.
    Raw,
    /// JPEG at --jpeg-quality (Foxglove CompressedImage); smaller, not replayable.
    Jpeg,
    /// Frame headers only.
    None,
}

/// `hawkeye record`.
#[derive(Debug, Clone, Args)]
pub struct RecordArgs {
    /// Instance selection (the instance to attach to; it may start later).
    #[command(flatten)]
    pub instance: InstanceArgs,
    /// The MCAP file to write (with --ring: the dumps are named after it,
    /// FILE-STEM-<unix s>-<reason>.mcap beside it).
    #[arg(long, value_name = "FILE", required_unless_present = "dump")]
    pub out: Option<PathBuf>,
    /// Keep the last S seconds in memory and write them only when a dump is triggered:
    /// `hawkeye record --dump`, a stage restart, a missed shot (see --dump-on).
    #[arg(long, value_name = "S")]
    pub ring: Option<f64>,
    /// Memory the ring may hold, MB (the oldest frames go first).
    #[arg(long, value_name = "MB", default_value_t = 2048)]
    pub ring_mb: usize,
    /// What else dumps the ring, comma-separated: `restart` (a stage's process changed),
    /// `miss` (a fired shot missed; the arena's score only), `none`.
    #[arg(
        long,
        value_name = "LIST",
        default_value = "restart",
        value_delimiter = ','
    )]
    pub dump_on: Vec<String>,
    /// Ask the instance's ring recorders to write their last seconds now, then exit.
    #[arg(long)]
    pub dump: bool,
    /// Stop after this many seconds (default: until SIGINT/SIGTERM).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Frames raw, as JPEG or none.
    #[arg(long, value_enum, default_value = "raw")]
    pub frames: RecordFrames,
    /// JPEG quality 1-100 (with --frames jpeg).
    #[arg(long, value_name = "Q", default_value_t = 80,
          value_parser = clap::value_parser!(u8).range(1..=100))]
    pub jpeg_quality: u8,
    /// Record at most this many frames a second (skipped ones are not counted as dropped).
    #[arg(long, value_name = "F")]
    pub max_fps: Option<f64>,
    /// Print one JSON object when the recording ends:
    /// {"file","duration_s","frames_recorded","frames_dropped","messages","bytes","dumps":[
    /// {"file","reason","seconds","frames","messages","bytes"}]} (dumps: ring mode)
    #[arg(long)]
    pub json: bool,
}

/// `hawkeye soak`.
#[derive(Debug, Clone, Args)]
pub struct SoakArgs {
    /// The configuration to soak (its instance is replaced by soak<pid>, its serial.device
    /// by the soak's own simulated MCU, supervisor.max_restarts lifted).
    #[command(flatten)]
    pub instance: InstanceArgs,
    /// Minutes of faults (at least 100 kills and 100 stops of random stages in 30).
    #[arg(long, value_name = "M", default_value_t = 30.0)]
    pub minutes: f64,
    /// Seed of the fault schedule.
    #[arg(long, value_name = "S", default_value_t = 1)]
    pub seed: u64,
    /// Soak the GenICam path: Aravis's GigE Vision simulator (arv-fake-gv-camera-0.8) on
    /// 127.0.0.1 as a 640x480 camera, stalled and killed among the faults. Its image is a test
    /// pattern: nothing is aimed at, commands still flow.
    #[arg(long)]
    pub gige: bool,
    /// Only faults of these kinds (prefixes, comma-separated: kill, stop_sensor, imu_nan, ...),
    /// to find which fault a figure comes with.
    #[arg(long, value_name = "KINDS", value_delimiter = ',')]
    pub only: Vec<String>,
    /// Run in a mount namespace of its own with a private /dev/shm of MB megabytes (the
    /// pipeline needs about 40), which the `shm_full` fault fills; 0: soak on this machine's
    /// /dev/shm and never fill it. Needs root or user namespaces; refused, the soak goes on
    /// without `shm_full` and says so in `left_out`.
    #[arg(long, value_name = "MB", default_value_t = 256)]
    pub shm_mb: u64,
    /// Print one JSON object: {"minutes","seed","faults":[{"kind","count","recovered",
    /// "detect_ms":{"p50","p99","max"},"recover_ms":{..},"sensor_frames_lost"}],
    /// "sensor_frames_lost_outside_sensor_faults","nan_commands","fire_while_upstream_down",
    /// "shm_leaked","rss_slope_mb_per_h":{"<process>":..},"fd_slope_per_h":{..},
    /// "mem_slope_mb_per_h":{..} (RssAnon + RssShmem),"memory_slope_mb_per_h":{..} (RssAnon +
    /// the size of every /dev/shm mapping: what the memory target judges),"elapsed_s",
    /// "commands","orphans_left","clean_stop","passed","failures","log","samples",
    /// "private_shm_mb","left_out"}
    #[arg(long)]
    pub json: bool,
}

/// `hawkeye view`.
#[derive(Debug, Clone, Args)]
pub struct ViewArgs {
    /// Instance selection (the instance to attach to; it may start later).
    #[command(flatten)]
    pub instance: InstanceArgs,
    /// Address to serve on, `HOST:PORT`. The default is this machine only; from a laptop use
    /// `--bind 0.0.0.0:8080` on the robot (or an SSH tunnel: `ssh -L 8080:localhost:8080 robot`).
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:8080")]
    pub bind: String,
    /// Most frames a second sent to the page.
    #[arg(long, value_name = "F", default_value_t = 15.0)]
    pub fps: f64,
    /// Widest image sent, pixels (the frame is shrunk by a whole factor to fit).
    #[arg(long, value_name = "PX", default_value_t = 720)]
    pub max_width: usize,
    /// JPEG quality 1-100 of the image sent.
    #[arg(long, value_name = "Q", default_value_t = 70,
          value_parser = clap::value_parser!(u8).range(1..=100))]
    pub jpeg_quality: u8,
    /// Also serve the live data as a Foxglove WebSocket server on `HOST:PORT` (Foxglove's
    /// default is 127.0.0.1:8765; port 0 picks a free one): the image, what is drawn over it
    /// and the figures, on /hawkeye/image, /hawkeye/annotations and /hawkeye/stats.
    #[arg(long, value_name = "ADDR")]
    pub foxglove: Option<String>,
    /// Print one JSON line once the page can be loaded:
    /// {"url","addr","instance","foxglove_port"}
    #[arg(long)]
    pub json: bool,
}

/// `hawkeye replay`.
#[derive(Debug, Clone, Args)]
pub struct ReplayArgs {
    /// The recording (MCAP from `hawkeye record`).
    pub file: PathBuf,
    /// Instance selection: --config replaces the recording's configuration; --instance names
    /// the replay's private instance (default `replay-<pid>`).
    #[command(flatten)]
    pub instance: InstanceArgs,
    /// As fast as the stages go, one frame at a time (deterministic) instead of at the
    /// recorded pace.
    #[arg(long)]
    pub fast: bool,
    /// Start this many seconds after the first recorded frame.
    #[arg(long, value_name = "S")]
    pub from: Option<f64>,
    /// End this many seconds after the first recorded frame.
    #[arg(long, value_name = "S")]
    pub to: Option<f64>,
    /// Replay a truncated recording (a recorder that was killed) up to its last complete
    /// chunk instead of refusing it.
    #[arg(long)]
    pub partial: bool,
    /// Print how the replay's plates and aim commands differ from the recorded ones, frame by
    /// frame (with --config: what the new configuration changes on this footage). The same
    /// figures are in the --json object under "changes".
    #[arg(long)]
    pub compare: bool,
    /// Print one JSON object: {"file","frames","armor_lists","aim_commands","digest",
    /// "recorded":{"armor_lists_compared","armor_lists_equal","aim_commands_compared",
    /// "aim_commands_equal"}} (the replay's outputs against the recorded ones of the same frames)
    #[arg(long)]
    pub json: bool,
}

/// `hawkeye sim-mcu`.
#[derive(Debug, Clone, Args)]
pub struct SimMcuArgs {
    /// Path of the symlink to create, pointing at the pseudo-terminal's slave side.
    #[arg(long, value_name = "PATH")]
    pub link: PathBuf,
    /// Instance selection (the config's `sim` and `serial` tables are used).
    #[command(flatten)]
    pub instance: InstanceArgs,
}

/// `hawkeye bench ...`.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// iceoryx2 against a copying Unix-socket transport, two processes, 1 KiB to 16 MiB.
    Transport(BenchTransportArgs),
    /// The real pipeline for a while; prints the same summary as `run --json`.
    Pipeline(BenchPipelineArgs),
    /// What the live view costs the pipeline: capture→MCU latency and lost frames with no view,
    /// an idle view and a watched one, in alternating windows of one run.
    View(BenchViewArgs),
    /// What recording costs the pipeline: capture→MCU latency and lost frames without and with
    /// `hawkeye record --frames raw`, in alternating windows of one run.
    Record(BenchRecordArgs),
    /// Closed-loop hit rate on one arena scenario, with the aim-where-it-is-now baseline.
    Aim(BenchAimArgs),
    /// MCU serial parser: throughput, and frames recovered / falsely accepted from a corrupted
    /// stream.
    Serial(BenchSerialArgs),
    /// The detector library on rendered arena frames with ground truth (distance 1–8 m, yaw
    /// ±60°, both colours, every label, exposure, blur, distractors) and on the real frames of
    /// ../shared/data/armor_real.
    Detect(BenchDetectArgs),
    /// Power rune: detector angle noise on arena frames, the predictor's fit and prediction over
    /// many synthetic trials with that noise, and closed-loop shooting at the arena's rune.
    Rune(BenchRuneArgs),
    /// Camera, hand-eye and timing calibration in the arena against its truth: a true camera,
    /// mount and exposure offset that differ from the config, chessboards rendered through
    /// them, the gimbal swept over the simulated MCU; then the closed-loop hit rate believing
    /// the config, the calibration and the truth.
    Calibrate(BenchCalibrateArgs),
}

/// `hawkeye bench calibrate`.
#[derive(Debug, Clone, Args)]
pub struct BenchCalibrateArgs {
    /// Instance selection (the config is what the robot believes; the arena's truth differs).
    #[command(flatten)]
    pub instance: InstanceArgs,
    /// Seed of the IMU noise and the validation attitudes.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the rendered views there as PNG with attitudes.csv (the MCU's reported attitude of
    /// each), to try `calibrate camera`, `hand-eye` and `validate` on; and timing/ with
    /// frames.csv and imu.csv, to try `calibrate timing` on.
    #[arg(long, value_name = "DIR")]
    pub dump: Option<PathBuf>,
    /// Shots in each closed-loop aim run (believed config, calibrated, true); 0: no aim runs
    /// (aim_* null).
    #[arg(long, value_name = "N", default_value_t = 200)]
    pub aim_shots: u64,
    /// The scenario of the aim runs (a name under config/scenarios or a .toml path).
    #[arg(long, value_name = "NAME", default_value = "translate-4m")]
    pub aim_scenario: String,
    /// What the arena's boards are: chessboards (9 x 6 of 30 mm held before the camera, 11 x 8
    /// of 40 mm fixed at 1.6 m), symmetric circle grids of the same sizes, or asymmetric circle
    /// grids (6 x 9 of 22 mm, 7 x 11 of 30 mm).
    #[arg(long, value_enum, default_value = "chessboard")]
    pub board: CalibrationBoard,
    /// Render every view as this many sub-exposures spread over camera.exposure_us (motion
    /// blur of the sweep; 1: none).
    #[arg(long, value_name = "N", default_value_t = 1,
          value_parser = clap::value_parser!(u32).range(1..=64))]
    pub motion_blur_samples: u32,
    /// A rolling shutter reading the rows out over this many ms (the middle row at the frame's
    /// instant; 0: a global shutter, as the industrial cameras teams use).
    #[arg(long, value_name = "MS", default_value_t = 0.0)]
    pub readout_ms: f64,
    /// Print one JSON object: {"board","shutter":{"blur_samples","readout_ms","exposure_ms"},
    /// "intrinsics":{"views","rms_px","mean_px","fx_err_pct",
    /// "fy_err_pct","cx_err_px","cy_err_px"},"hand_eye":[{"method","rot_err_deg",
    /// "trans_err_mm"}],"best_method","validate_spread_mm_p95","time_offset_err_ms",
    /// "aim_before","aim_after","aim_true","timing":{"delay_ms","xcorr_delay_ms",
    /// "true_delay_ms","believed_delay_ms","views","spread_mm_p95_before",
    /// "spread_mm_p95_after"},"aim_shots":[before,after,true]} (aim_*: hit rates, null with
    /// --aim-shots 0)
    #[arg(long)]
    pub json: bool,
}

/// `hawkeye bench detect`.
#[derive(Debug, Clone, Args)]
pub struct BenchDetectArgs {
    /// Instance selection (the config's `detector` and `camera` tables are used).
    #[command(flatten)]
    pub instance: InstanceArgs,
    /// Detector backend: classical or keypoint (overrides `detector.backend`).
    #[arg(long, default_value = "classical")]
    pub backend: String,
    /// Arena frames to render.
    #[arg(long, default_value_t = 1000)]
    pub frames: usize,
    /// Seed of the scene generator.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Read each real recording with the number model trained without it: a directory of fold
    /// models and their `folds.json`, as tools/train_number.py writes (target/number-folds).
    /// Without it the shipped model, trained on every real recording, reads them all.
    #[arg(long, value_name = "DIR")]
    pub number_folds: Option<std::path::PathBuf>,
    /// Write DIR/<frame>_missed_<x>_<y>.png, <frame>_unsure_<x>_<y>.png,
    /// <frame>_misread_<x>_<y>.png and <frame>_false_<x>_<y>.png (folder made if missing): an
    /// enlarged crop of every real plate missed, found without its number or with another
    /// number, and of every false detection on a real frame, with the labelled place (green),
    /// the light bars found (yellow) and the detections (magenta).
    #[arg(long, value_name = "DIR")]
    pub real_misses: Option<std::path::PathBuf>,
    /// Write DIR/detect.png (folder made if missing): recall and distance error p95 by
    /// distance and by view angle, with the targets.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
    /// Print one JSON object: {"backend","frames","recall","precision","label_accuracy",
    /// "corner_rms_px","distance_err_pct_p95","yaw_err_deg_p95","ms_per_frame_p50",
    /// "ms_per_frame_p99","by_distance":[{"m","recall",...}],"real":{"plates","recall",
    /// "color_accuracy","label_accuracy","false_positives_per_image","bar_end_err_px_p95",...},...}
    #[arg(long)]
    pub json: bool,
}

/// `hawkeye dataset ...`.
#[derive(Debug, Subcommand)]
pub enum DatasetCommand {
    /// Number patches with labels from arena frames (the detector's candidates, labelled from
    /// the ground truth; unmatched candidates are negatives) and from the real frames.
    Patches(DatasetPatchesArgs),
    /// Letterboxed frames (the keypoint backend's network input) with every plate's light-bar
    /// end points, colour, size and number, from arena renders and the real frames.
    Keypoints(DatasetKeypointsArgs),
    /// A recording becomes a data set to label: its frames as JPEGs, the detector's recorded
    /// plates as draft labels, exported as labels.csv/images.csv (the layout tools/ and the
    /// benches read) and LabelRoboMaster four-point labels.
    FromRecording(DatasetFromRecordingArgs),
    /// Accept, correct or reject each draft plate of a data set in the browser; every change
    /// is saved and exported at once.
    Review(DatasetReviewArgs),
}

/// `hawkeye dataset from-recording`.
#[derive(Debug, Clone, Args)]
pub struct DatasetFromRecordingArgs {
    /// The recording (MCAP from `hawkeye record --frames raw`).
    pub file: PathBuf,
    /// The data set directory (made if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Take every Nth frame that has plates (consecutive frames are nearly the same picture).
    #[arg(long, value_name = "N", default_value_t = 10)]
    pub every: usize,
    /// Take frames with at least this many detected plates (0: empty frames too).
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub min_plates: usize,
    /// Stop after this many frames.
    #[arg(long, value_name = "N")]
    pub max_frames: Option<usize>,
    /// JPEG quality of the images.
    #[arg(long, value_name = "Q", default_value_t = 95,
          value_parser = clap::value_parser!(u8).range(1..=100))]
    pub jpeg_quality: u8,
    /// Read a truncated recording up to its last complete chunk.
    #[arg(long)]
    pub partial: bool,
    /// Print one JSON object: {"file","out","recorded_frames","frames","plates","unread",
    /// "export":{"frames","plates","draft","reviewed","rejected","complete_frames","lrm_lines"}}
    #[arg(long)]
    pub json: bool,
}

/// `hawkeye dataset review`.
#[derive(Debug, Clone, Args)]
pub struct DatasetReviewArgs {
    /// The data set directory (from `hawkeye dataset from-recording`).
    pub dir: PathBuf,
    /// Address to serve the review page on, `HOST:PORT`.
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:8081")]
    pub bind: String,
    /// Print one JSON line once the page can be loaded: {"url","addr","dir"}
    #[arg(long)]
    pub json: bool,
}

/// `hawkeye dataset keypoints`: writes `images.u8` (N × 288 × 384 × 3 RGB bytes), `images.csv`,
/// `plates.csv` (corners in input pixels) and, last, `meta.json`.
#[derive(Debug, Clone, Args)]
pub struct DatasetKeypointsArgs {
    /// Output directory.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Arena frames to render.
    #[arg(long, default_value_t = 4000)]
    pub count: usize,
    /// Seed of the scene generator (not 1: `hawkeye bench detect` renders seed 1, so the
    /// network is measured on scenes it was not trained on).
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Leave out the real frames of ../shared/data/armor_real.
    #[arg(long)]
    pub no_real: bool,
    /// Also a team's own set (from `hawkeye dataset from-recording`, reviewed with `hawkeye
    /// dataset review`): its reviewed plates. Repeat for several.
    #[arg(long = "set", value_name = "DIR")]
    pub sets: Vec<PathBuf>,
}

/// `hawkeye dataset patches`.
#[derive(Debug, Clone, Args)]
pub struct DatasetPatchesArgs {
    /// Output directory (patches.u8, patches.csv, meta.json).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Arena frames to render.
    #[arg(long, default_value_t = 6000)]
    pub count: usize,
    /// Seed of the scene generator.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Leave out the real patches of ../shared/data/armor_real.
    #[arg(long)]
    pub no_real: bool,
    /// Also a team's own set (from `hawkeye dataset from-recording`, reviewed with `hawkeye
    /// dataset review`): its reviewed plates. Repeat for several.
    #[arg(long = "set", value_name = "DIR")]
    pub sets: Vec<PathBuf>,
}

/// `hawkeye bench serial`.
#[derive(Debug, Clone, Args)]
pub struct BenchSerialArgs {
    /// Bytes of framed stream to parse (at least 10^7 for a throughput figure).
    #[arg(long, default_value_t = 10_000_000)]
    pub bytes: usize,
    /// Probability that a byte is corrupted.
    #[arg(long, default_value_t = 1e-4)]
    pub corruption: f64,
    /// Seed of the stream generator.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print JSON: {"mb_per_s","frames_sent","frames_recovered","false_accepts",...}
    #[arg(long)]
    pub json: bool,
}

/// `hawkeye bench transport`.
#[derive(Debug, Clone, Args)]
pub struct BenchTransportArgs {
    /// Samples per payload size.
    #[arg(long, default_value_t = 300)]
    pub samples: usize,
    /// Print JSON: {"results":[{"transport","bytes","samples","p50_us","p99_us","max_us"}]}
    #[arg(long)]
    pub json: bool,
}

/// `hawkeye bench aim`.
#[derive(Debug, Clone, Args)]
pub struct BenchAimArgs {
    /// Scenario name: `config/scenarios/NAME.toml` (or a path to a scenario file).
    #[arg(long)]
    pub scenario: String,
    /// Shots to fire in each run (main and baseline).
    #[arg(long, default_value_t = 200)]
    pub shots: u64,
    /// Keep the report as DIR/aim-SCENARIO.json (folder made if missing) and draw every
    /// report kept there into DIR/aim.png: hit rate, baseline and oracle per scenario.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
    /// Print JSON: {"scenario","shots","hits","hit_rate","baseline_hit_rate","mean_miss_m",
    /// "time_to_first_hit_s","oracle_hit_rate","oracle_shots","oracle_strategy",
    /// "oracle_mean_miss_m","hit_rate_of_oracle"} (oracle: the same arena's gimbal, shooter and
    /// dispersion aimed by the truth, at the robots or at the rune's lit target)
    #[arg(long)]
    pub json: bool,
}

/// Which rune `bench rune` measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RuneBenchMode {
    /// Small rune (constant π/3 rad/s), scenario `small-rune`.
    Small,
    /// Big rune (a·sin(ωt + φ) + 2.090 − a), scenario `big-rune`.
    Big,
}

/// `hawkeye bench rune`.
#[derive(Debug, Clone, Args)]
pub struct BenchRuneArgs {
    /// Small or big rune (its default scenario `small-rune` / `big-rune`); may be left out
    /// with --scenario.
    #[arg(long, value_enum, required_unless_present = "scenario")]
    pub mode: Option<RuneBenchMode>,
    /// A rune scenario by name (`config/scenarios/NAME.toml`) or path, e.g. `match-big-rune`.
    #[arg(long)]
    pub scenario: Option<String>,
    /// Synthetic prediction trials (10 s each at 100 Hz, random a, ω, φ, direction).
    #[arg(long, default_value_t = 200)]
    pub trials: usize,
    /// Closed-loop trials on the arena (each a new rune seed).
    #[arg(long, default_value_t = 3)]
    pub closed_loop_trials: usize,
    /// Seconds of each closed-loop trial.
    #[arg(long, default_value_t = 15.0)]
    pub closed_loop_s: f64,
    /// Arena frames rendered to measure the detector's angle noise.
    #[arg(long, default_value_t = 300)]
    pub noise_frames: usize,
    /// Angle noise of the synthetic trials, degrees (default: the measured detector noise).
    #[arg(long)]
    pub noise_deg: Option<f64>,
    /// Seed of the trials.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write DIR/rune-SCENARIO.png (folder made if missing): 8 s of consecutive arena frames,
    /// the predictor's fitted speed curve against the speed of the measured angles and the
    /// truth, and the measured angles' residual from the fitted law.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
    /// Print JSON: {"mode","scenario","trials","fit_ms_p50","a_err_p95","w_err_p95",
    /// "converge_s_p95","ahead_1s_err_deg_p95","hit_rate","oracle_hit_rate",
    /// "hit_rate_of_oracle","noise_deg","detector":{...},"prediction":{...},"closed_loop":{...}}
    /// (oracle: the same trials' gimbal, shooter and dispersion aimed by the rune's truth)
    #[arg(long)]
    pub json: bool,
}

/// `hawkeye bench record`.
#[derive(Debug, Clone, Args)]
pub struct BenchRecordArgs {
    /// Instance selection (the config's arena and pixel format; the bench runs its own
    /// instance).
    #[command(flatten)]
    pub instance: InstanceArgs,
    /// Arena frame rate.
    #[arg(long, default_value_t = 100.0)]
    pub fps: f64,
    /// Seconds measured per window.
    #[arg(long, value_name = "S", default_value_t = 5.0)]
    pub window: f64,
    /// Rounds of the two windows (none, recording).
    #[arg(long, default_value_t = 3)]
    pub rounds: usize,
    /// Record the configured pixel format (e.g. BGR, 3 bytes a pixel) instead of the Bayer
    /// mosaic an industrial camera sends (1 byte a pixel, the default).
    #[arg(long)]
    pub configured_format: bool,
    /// Print one JSON object: {"fps","window_s","rounds","pixel_format","modes":{"none"|
    /// "recording":{"commands","p50_us","p99_us","max_us","frames","sensor_frames_lost",
    /// "frames_recorded","frames_dropped",...}},"p99_ratio","p50_ratio",
    /// "sensor_frames_lost_to_recording","recorder_drop_share"}
    #[arg(long)]
    pub json: bool,
}

/// `hawkeye bench view`.
#[derive(Debug, Clone, Args)]
pub struct BenchViewArgs {
    /// Instance selection (the config's arena; the bench runs its own instance).
    #[command(flatten)]
    pub instance: InstanceArgs,
    /// Arena frame rate.
    #[arg(long, default_value_t = 100.0)]
    pub fps: f64,
    /// Seconds measured per window.
    #[arg(long, value_name = "S", default_value_t = 5.0)]
    pub window: f64,
    /// Rounds of the three windows (none, idle, watched).
    #[arg(long, default_value_t = 3)]
    pub rounds: usize,
    /// Most frames a second the view serves.
    #[arg(long, value_name = "F", default_value_t = 15.0)]
    pub view_fps: f64,
    /// Print one JSON object: {"fps","window_s","rounds","view_fps","modes":{"none"|"idle"|
    /// "watched":{"commands","p50_us","p99_us","max_us","frames","sensor_frames_lost",
    /// "frames_served"}},"p99_ratio_idle","p99_ratio_watched","p50_ratio_watched","served_fps"}
    #[arg(long)]
    pub json: bool,
}

/// `hawkeye bench pipeline`.
#[derive(Debug, Clone, Args)]
pub struct BenchPipelineArgs {
    /// Instance selection.
    #[command(flatten)]
    pub instance: InstanceArgs,
    /// Frame rate.
    #[arg(long, default_value_t = 100.0)]
    pub fps: f64,
    /// Seconds to run.
    #[arg(long, default_value_t = 10.0)]
    pub duration: f64,
    /// Write DIR/latency.png (folder made if missing) when the run ends, as `run --plot`.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
    /// Run N CPU hogs (spinning threads, time-shared) beside the pipeline; the summary gains
    /// "load".
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub load: usize,
    /// Run twice under the same --load: every stage time-shared, then with the CPU placement
    /// of stages.* (every stage SCHED_FIFO, sensor 60 / predictor 55 / detector 50, where
    /// the config sets none). The summary is the placed run's, plus "placement_compare":
    /// {"load","suggested","without","with","e2e_p99_ratio","e2e_p50_ratio"}.
    #[arg(long)]
    pub compare_placement: bool,
    /// Print the JSON summary (same shape as `run --json`).
    #[arg(long)]
    pub json: bool,
}

/// `hawkeye calibrate ...`.
#[derive(Debug, Subcommand)]
pub enum CalibrateCommand {
    /// Intrinsics and distortion from a folder of images, a video or a recording of a
    /// chessboard or circle grid (OpenCV calibrateCamera); outlier views are named and
    /// dropped. Writes camera.fx/fy/cx/cy/distortion into --config in place (comments and
    /// other keys kept). For the robot's own camera: `hawkeye record --frames raw` while the
    /// board is moved, then --recording.
    Camera(CalibrateCameraArgs),
    /// The camera's mount on the gimbal (AX = XB) from views of a fixed board and the gimbal
    /// attitude of each (a folder and a CSV, or a recording of the gimbal held at stations):
    /// all five OpenCV methods, compared on held-back views; the best goes into extrinsics.*
    /// of --config in place.
    HandEye(CalibrateHandEyeArgs),
    /// The design document's check of extrinsics.* in --config: views of a fixed board while
    /// the gimbal moves, the spread of the board's position (mm) and orientation (deg) in the
    /// base frame, with a verdict. Exit 1 when it fails.
    Validate(CalibrateValidateArgs),
    /// serial.camera_to_imu_delay_ms from a recorded gimbal sweep before a fixed board (views
    /// with their capture stamps, the IMU's attitude stream): the board's rate from PnP
    /// cross-correlated with the IMU's, refined by minimising the fixed-board spread; written
    /// into --config in place. Calibrate the camera and the mount first.
    Timing(CalibrateTimingArgs),
}

/// `hawkeye calibrate timing`.
#[derive(Debug, Clone, Args)]
pub struct CalibrateTimingArgs {
    /// Folder of the sweep's views of the fixed board (.png, .jpg, .jpeg, .bmp).
    #[arg(long, value_name = "DIR", required_unless_present_any = ["recording", "live"],
          requires_all = ["frames", "imu"])]
    pub images: Option<PathBuf>,
    /// CSV with a header and one line per view: name,t_s (its capture stamp, seconds, on the
    /// clock of the IMU's stamps). `hawkeye bench calibrate --dump` writes timing/frames.csv.
    #[arg(long, value_name = "FILE", requires = "images")]
    pub frames: Option<PathBuf>,
    /// CSV with a header and one line per IMU sample, at the IMU's rate: t_s,qw,qx,qy,qz (its
    /// stamp, seconds, and the gimbal → base quaternion).
    #[arg(long, value_name = "FILE", requires = "images")]
    pub imu: Option<PathBuf>,
    /// Instead of --images/--frames/--imu: a recording of the sweep (`hawkeye record --frames
    /// raw`); its frames' capture stamps and its recorded gimbal states are the two clocks.
    #[command(flatten)]
    pub from: RecordedViews,
    /// Or the running pipeline's frames and gimbal states during a sweep.
    #[command(flatten)]
    pub live: LiveViews,
    /// With --live: how long the sweep's frames are taken, seconds.
    #[arg(long, value_name = "S", default_value_t = 4.0)]
    pub sweep_s: f64,
    /// What is printed on the board.
    #[arg(long, value_enum, default_value = "chessboard")]
    pub board: CalibrationBoard,
    /// Inner corners (chessboard) or circles per row.
    #[arg(long, value_name = "N", default_value_t = 11)]
    pub cols: u32,
    /// Inner corners (chessboard) or circles per column.
    #[arg(long, value_name = "M", default_value_t = 8)]
    pub rows: u32,
    /// Side of a square, or the circle spacing, metres.
    #[arg(long, value_name = "S", default_value_t = 0.04)]
    pub square_m: f64,
    /// The delay is searched within ± this, ms.
    #[arg(long, value_name = "MS", default_value_t = 50.0)]
    pub max_delay_ms: f64,
    /// Config file (TOML): its camera.* and extrinsics.* solve the poses and rates;
    /// serial.camera_to_imu_delay_ms is written (the embedded default when absent: nothing
    /// written).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Estimate and report, but leave --config as it is.
    #[arg(long)]
    pub dry_run: bool,
    /// Print one JSON object: {"delay_ms","xcorr_delay_ms","refined_delay_ms","correlation",
    /// "believed_delay_ms","views","not_found":[names],"yaw_rate_rms_rad_s",
    /// "pitch_rate_rms_rad_s","spread_mm_p95_before","spread_mm_p95_after","written"}
    #[arg(long)]
    pub json: bool,
}

/// A recording to take views from, in place of a folder of images and a CSV.
#[derive(Debug, Clone, Args)]
pub struct RecordedViews {
    /// A recording (MCAP from `hawkeye record --frames raw`) to take the views from: its frames
    /// with the attitudes and capture stamps the sensor recorded with them, and its gimbal
    /// states. Without --config, the recording's own configuration is the camera believed in.
    #[arg(long, value_name = "FILE.mcap", conflicts_with = "images")]
    pub recording: Option<PathBuf>,
    /// Read a truncated --recording (a recorder that was killed) up to its last complete chunk.
    #[arg(long)]
    pub partial: bool,
}

/// The running pipeline to take views from, in place of files.
#[derive(Debug, Clone, Args)]
pub struct LiveViews {
    /// Take the views from the running pipeline (`hawkeye run` on --instance, else on the
    /// config's instance): its frames with their attitudes and stamps, and its gimbal states,
    /// straight from shared memory. Without --config, the running instance's configuration is
    /// the camera believed in and nothing is written.
    #[arg(long, conflicts_with_all = ["images", "recording"])]
    pub live: bool,
    /// With --live: the instance (iceoryx2 prefix) of the running pipeline.
    #[arg(long, value_name = "NAME", requires = "live")]
    pub instance: Option<String>,
    /// With --live: drive the gimbal through the motion the verb needs, over `calibrate/aim`
    /// (the predictor's commands are held back meanwhile; fire is never commanded): a grid of
    /// stations for camera, hand-eye and validate, a two-axis swing for timing, each kept
    /// within the room the fixed board leaves in the image. Without it, move the gimbal (or
    /// the board) by hand.
    #[arg(long, conflicts_with_all = ["images", "recording"])]
    pub sweep: bool,
    /// With --live: the longest the verb takes views, seconds.
    #[arg(long, value_name = "S", default_value_t = 120.0)]
    pub live_s: f64,
}

/// The board and views of `calibrate hand-eye` and `calibrate validate`.
#[derive(Debug, Clone, Args)]
pub struct FixedBoardViews {
    /// Folder of views of the fixed board (.png, .jpg, .jpeg, .bmp).
    #[arg(
        long,
        value_name = "DIR",
        required_unless_present_any = ["recording", "live"],
        requires = "attitudes"
    )]
    pub images: Option<PathBuf>,
    /// CSV with a header and one line per view: name,qw,qx,qy,qz[,rate_rad_s] (the gimbal →
    /// base attitude at the exposure; `hawkeye bench calibrate --dump` writes one).
    #[arg(long, value_name = "FILE", requires = "images")]
    pub attitudes: Option<PathBuf>,
    /// Instead of --images/--attitudes: a recording of the gimbal moved from station to station
    /// and held still at each; the frame in the middle of each still dwell is its view.
    #[command(flatten)]
    pub from: RecordedViews,
    /// Or the running pipeline's frames, one still view per station.
    #[command(flatten)]
    pub live: LiveViews,
    /// With --recording or --live: a frame whose gimbal turned faster than this at its
    /// exposure is moving and not taken, rad/s.
    #[arg(long, value_name = "RAD_S", default_value_t = 0.02)]
    pub still_rad_s: f64,
    /// With --live: stations to take (with --sweep: the sweep's grid, at least 6).
    #[arg(long, value_name = "N", default_value_t = 12)]
    pub stations: usize,
    /// What is printed on the board.
    #[arg(long, value_enum, default_value = "chessboard")]
    pub board: CalibrationBoard,
    /// Inner corners (chessboard) or circles per row.
    #[arg(long, value_name = "N", default_value_t = 11)]
    pub cols: u32,
    /// Inner corners (chessboard) or circles per column.
    #[arg(long, value_name = "M", default_value_t = 8)]
    pub rows: u32,
    /// Side of a square, or the circle spacing, metres.
    #[arg(long, value_name = "S", default_value_t = 0.04)]
    pub square_m: f64,
    /// Config file (TOML): its camera.* solve the board poses; extrinsics.* are written
    /// (hand-eye) or checked (validate). The embedded default when absent.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

/// `hawkeye calibrate hand-eye`.
#[derive(Debug, Clone, Args)]
pub struct CalibrateHandEyeArgs {
    /// Views, attitudes, board, config.
    #[command(flatten)]
    pub views: FixedBoardViews,
    /// Solve and report, but leave --config as it is.
    #[arg(long)]
    pub dry_run: bool,
    /// Print one JSON object: {"views","kept","rejected":[{"name","why"}],"not_found":[names],
    /// "methods":[{"method","rotation_rpy_deg","translation_m","held_back_rms_mm",
    /// "held_back_p95_mm","held_back_rot_deg"}],"best_method","written"}
    #[arg(long)]
    pub json: bool,
}

/// `hawkeye calibrate validate`.
#[derive(Debug, Clone, Args)]
pub struct CalibrateValidateArgs {
    /// Views, attitudes, board, config.
    #[command(flatten)]
    pub views: FixedBoardViews,
    /// The p95 position spread that passes, mm.
    #[arg(long, value_name = "MM", default_value_t = 3.0)]
    pub max_mm: f64,
    /// The p95 orientation spread that passes, degrees.
    #[arg(long, value_name = "DEG", default_value_t = 0.2)]
    pub max_deg: f64,
    /// Print the result as one JSON object (hawkeye_calibrate::validate::Validation's fields).
    #[arg(long)]
    pub json: bool,
}

/// The printed board of `hawkeye calibrate camera --board`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CalibrationBoard {
    /// Black and white squares (--cols x --rows inner corners; findChessboardCornersSB).
    Chessboard,
    /// A symmetric grid of dark circles (--cols per row, --rows rows).
    Circles,
    /// OpenCV's asymmetric circle grid (--cols per row, --rows rows).
    Acircles,
}

/// `hawkeye calibrate camera`.
#[derive(Debug, Clone, Args)]
#[command(group(clap::ArgGroup::new("source").required(true)
    .args(["images", "video", "recording", "live"])))]
pub struct CalibrateCameraArgs {
    /// Folder of views (.png, .jpg, .jpeg, .bmp; in name order).
    #[arg(long, value_name = "DIR")]
    pub images: Option<PathBuf>,
    /// Video file of the board moving; every --video-step-th frame is a view.
    #[arg(long, value_name = "FILE")]
    pub video: Option<PathBuf>,
    /// Or a recording of the board moving before the camera (`hawkeye record --frames raw`);
    /// every --video-step-th frame is a view.
    #[command(flatten)]
    pub from: RecordedViews,
    /// Or the running pipeline's frames: a view whenever the board stands somewhere new.
    #[command(flatten)]
    pub live: LiveViews,
    /// With --live: views to take.
    #[arg(long, value_name = "N", default_value_t = 25)]
    pub views: usize,
    /// Take every N-th frame of --video or --recording.
    #[arg(long, value_name = "N", default_value_t = 10,
          value_parser = clap::value_parser!(u32).range(1..))]
    pub video_step: u32,
    /// What is printed on the board.
    #[arg(long, value_enum, default_value = "chessboard")]
    pub board: CalibrationBoard,
    /// Inner corners (chessboard) or circles per row.
    #[arg(long, value_name = "N", default_value_t = 9)]
    pub cols: u32,
    /// Inner corners (chessboard) or circles per column.
    #[arg(long, value_name = "M", default_value_t = 6)]
    pub rows: u32,
    /// Side of a square, or the circle spacing, metres (it scales the poses, not the camera).
    #[arg(long, value_name = "S", default_value_t = 0.025)]
    pub square_m: f64,
    /// Fewest views with the board to solve from.
    #[arg(long, value_name = "N", default_value_t = 6)]
    pub min_views: usize,
    /// Config file (TOML) to write camera.fx, fy, cx, cy and distortion into, in place.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Draw coverage and residual vectors into this PNG.
    #[arg(long, value_name = "FILE.png")]
    pub plot: Option<PathBuf>,
    /// Print one JSON object: {"views","views_used","dropped":[names],"rms_px","mean_px",
    /// "fx","fy","cx","cy","dist":[k1,k2,p1,p2,k3],"coverage"}
    #[arg(long)]
    pub json: bool,
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn cli_definition_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn calibrate_verbs_take_a_recording_in_place_of_images_but_not_both() {
        let parse = |args: &[&str]| {
            let mut all = vec!["hawkeye", "calibrate"];
            all.extend_from_slice(args);
            Cli::try_parse_from(all)
        };
        for verb in ["hand-eye", "validate", "timing", "camera"] {
            assert!(parse(&[verb, "--recording", "r.mcap"]).is_ok(), "{verb}");
            assert!(parse(&[verb]).is_err(), "{verb} without views");
            assert!(
                parse(&[verb, "--recording", "r.mcap", "--images", "d"]).is_err(),
                "{verb} with both"
            );
            assert!(
                parse(&[verb, "--live", "--sweep", "--instance", "a"]).is_ok(),
                "{verb}"
            );
            assert!(
                parse(&[verb, "--live", "--recording", "r.mcap"]).is_err(),
                "{verb}: live and a recording"
            );
            assert!(
                parse(&[verb, "--recording", "r.mcap", "--sweep"]).is_err(),
                "{verb}"
            );
        }
        assert!(
            parse(&["hand-eye", "--images", "d"]).is_err(),
            "no attitudes"
        );
        assert!(
            parse(&["timing", "--images", "d", "--frames", "f.csv"]).is_err(),
            "no imu"
        );
        let cli = parse(&[
            "hand-eye",
            "--recording",
            "r.mcap",
            "--partial",
            "--still-rad-s",
            "0.05",
        ])
        .unwrap();
        let Command::Calibrate(CalibrateCommand::HandEye(CalibrateHandEyeArgs { views, .. })) =
            cli.command
        else {
            panic!("hand-eye --recording");
        };
        assert_eq!(
            views.from.recording.as_deref(),
            Some(std::path::Path::new("r.mcap"))
        );
        assert!(views.from.partial);
        assert_eq!(views.still_rad_s, 0.05);
    }

    #[test]
    fn calibrate_camera_needs_images_or_a_video_and_parses_its_board() {
        assert!(Cli::try_parse_from(["hawkeye", "calibrate", "camera"]).is_err());
        assert!(Cli::try_parse_from([
            "hawkeye",
            "calibrate",
            "camera",
            "--images",
            "d",
            "--video",
            "v.mp4"
        ])
        .is_err());
        let cli = Cli::try_parse_from([
            "hawkeye",
            "calibrate",
            "camera",
            "--images",
            "d",
            "--board",
            "acircles",
            "--cols",
            "4",
            "--rows",
            "11",
            "--square-m",
            "0.02",
            "--json",
        ])
        .unwrap();
        let Command::Calibrate(CalibrateCommand::Camera(a)) = cli.command else {
            panic!("not calibrate camera");
        };
        assert_eq!(a.board, CalibrationBoard::Acircles);
        assert_eq!((a.cols, a.rows, a.square_m, a.json), (4, 11, 0.02, true));
    }

    #[test]
    fn run_flags_parse() {
        let cli = Cli::try_parse_from([
            "hawkeye",
            "run",
            "--duration",
            "3",
            "--json",
            "--instance",
            "t1",
        ])
        .unwrap();
        match cli.command {
            Command::Run(a) => {
                assert_eq!(a.duration, Some(3.0));
                assert!(a.json);
                assert_eq!(a.instance.instance.as_deref(), Some("t1"));
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn plot_takes_a_folder_on_run_and_on_the_benches_that_draw() {
        let dir = |line: &str| {
            let words = line.split_whitespace();
            match Cli::try_parse_from(words).unwrap().command {
                Command::Run(a) => a.plot,
                Command::Bench(BenchCommand::Pipeline(a)) => a.plot,
                Command::Bench(BenchCommand::Aim(a)) => a.plot,
                Command::Bench(BenchCommand::Detect(a)) => a.plot,
                Command::Bench(BenchCommand::Rune(a)) => a.plot,
                other => panic!("{other:?}"),
            }
        };
        let p = Some(PathBuf::from("target/plots"));
        assert_eq!(dir("hawkeye run --plot target/plots"), p);
        assert_eq!(dir("hawkeye bench pipeline --plot target/plots"), p);
        assert_eq!(dir("hawkeye bench aim --scenario s --plot target/plots"), p);
        assert_eq!(dir("hawkeye bench detect --plot target/plots"), p);
        assert_eq!(dir("hawkeye bench rune --mode big --plot target/plots"), p);
        assert_eq!(dir("hawkeye run"), None);
    }

    #[test]
    fn bench_peer_parses_the_command_line_the_bench_starts_it_with() {
        let sent = hawkeye_bench::transport::PeerArgs {
            transport: "unix-socket".into(),
            bytes: 1024,
            samples: 5,
            instance: "b1".into(),
            socket: Some("/tmp/s".into()),
        };
        let mut line = vec![std::ffi::OsString::from("hawkeye")];
        line.extend(sent.command_line());
        match Cli::try_parse_from(line).unwrap().command {
            Command::BenchPeer(a) => {
                assert_eq!(a.transport, "unix-socket");
                assert_eq!((a.bytes, a.samples), (1024, 5));
                assert_eq!(a.instance, "b1");
                assert_eq!(a.socket.as_deref(), Some(std::path::Path::new("/tmp/s")));
            }
            other => panic!("{other:?}"),
        }
    }
}
