//! `hawkeye soak`: the pipeline in the arena for a long while, with faults injected on a seeded
//! schedule ([`plan`]) — stages killed and hung, a crash loop, the supervisor killed and started
//! again, the MCU's link pulled and plugged back, garbage and NaN or absurd IMU values on it,
//! CPU hogs — each timed from injection to noticed and to whole again ([`faults`]), while the
//! MCU ([`mcu_tap`]) checks every command it receives (never NaN, never a shot while a stage
//! upstream has been down longer than the predictor may coast), the sensor's frame sequence
//! is followed ([`tree`]), and every process's memory and descriptors are sampled
//! ([`resources`]). The report judges the run against the targets of a robot's season.

pub mod faults;
pub mod mcu_tap;
pub mod plan;
pub mod resources;
pub mod shm;
pub mod tree;

use anyhow::{bail, Context, Result};
use faults::{Injector, Outcome};
use hawkeye_shared::Config;
use plan::Fault;
use resources::Resources;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tree::{all_running, StatusFn, Tree, Watchers};

/// How a soak runs.
#[derive(Debug, Clone, PartialEq)]
pub struct SoakOptions {
    /// Minutes of faults (the faults are spread over them; recovery may run a little past).
    pub minutes: f64,
    /// Seed of the schedule and of the MCU's noise.
    pub seed: u64,
    /// The `hawkeye` executable.
    pub exe: PathBuf,
    /// Soak the GenICam path: Aravis's GigE Vision simulator on 127.0.0.1 as the camera, with
    /// camera stalls and disappearances among the faults (else the arena's camera).
    pub gige: bool,
    /// Only the faults whose kind starts with one of these (`kill`, `stop_detector`,
    /// `imu_nan`, ...); empty: all.
    pub only: Vec<String>,
    /// Size of the soak's private /dev/shm, MB, when it runs in one ([`shm`]): then /dev/shm
    /// is filled among the faults. None: the machine's own, which is never filled.
    pub private_shm_mb: Option<u64>,
    /// Fault kinds left out of this soak, each with why (a private /dev/shm was refused).
    pub left_out: Vec<String>,
}

/// The camera keys of a GigE soak: a 640×480 BayerRG8 camera at 50 fps, the simulator named
/// by its address (found by discovery, Aravis would stream to another interface).
const GIGE_CAMERA: &str = "[camera]\nsource = \"genicam\"\nwidth = 640\nheight = 480\nfps = 50.0\n\
    exposure_us = 2000.0\npixel_format = \"bayer_rg8\"\ncx = 320.0\ncy = 240.0\n\
    [camera.genicam]\ndevice = \"127.0.0.1\"\n";

/// Target: p99 recovery of a killed detector or predictor, ms.
pub const KILL_RECOVERY_P99_MS: f64 = 300.0;
/// Target: RSS slope per process, MB per hour.
pub const RSS_SLOPE_MB_PER_H: f64 = 1.0;

/// Median, 99th percentile and maximum, ms.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Ms {
    /// Median.
    pub p50: f64,
    /// 99th percentile (nearest rank).
    pub p99: f64,
    /// Maximum.
    pub max: f64,
}

impl Ms {
    fn of(mut v: Vec<f64>) -> Option<Ms> {
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let rank = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        let r = |x: f64| (x * 10.0).round() / 10.0;
        Some(Ms {
            p50: r(rank(0.5)),
            p99: r(rank(0.99)),
            max: r(v[v.len() - 1]),
        })
    }
}

/// One kind of fault in the report.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct KindReport {
    /// `kill_detector`, `stop_sensor`, `crash_loop`, `supervisor_kill`, ...
    pub kind: String,
    /// Injected.
    pub count: usize,
    /// Recovered from within the limit.
    pub recovered: usize,
    /// Injection → noticed (null: nothing to notice, as for CPU hogs).
    pub detect_ms: Option<Ms>,
    /// Injection → whole again (CPU hogs: their end → whole).
    pub recover_ms: Option<Ms>,
    /// Sensor frames lost during these faults.
    pub sensor_frames_lost: u64,
}

/// `hawkeye soak --json`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SoakReport {
    /// Minutes asked for.
    pub minutes: f64,
    /// Seed.
    pub seed: u64,
    /// Per kind.
    pub faults: Vec<KindReport>,
    /// Frames the sensor lost outside its own faults (its process, the whole tree) and the
    /// CPU hogs' windows.
    pub sensor_frames_lost_outside_sensor_faults: u64,
    /// AimCommands with a value that is not finite, as the MCU received them.
    pub nan_commands: u64,
    /// Shots commanded while a stage upstream had been down longer than `predictor.coast_ms`.
    pub fire_while_upstream_down: u64,
    /// Shared-memory files of the instance left after the pipeline stopped.
    pub shm_leaked: usize,
    /// Their names.
    pub shm_leaked_files: Vec<String>,
    /// RSS slope per process (null: no lifetime long enough to judge), MB per hour.
    pub rss_slope_mb_per_h: BTreeMap<String, Option<f64>>,
    /// Open-descriptor slope per process, per hour.
    pub fd_slope_per_h: BTreeMap<String, Option<f64>>,
    /// Slope of the resident private and shared memory (RssAnon + RssShmem) per process, MB
    /// per hour: the resident set less mapped files' pages (bounded by the mappings).
    pub mem_slope_mb_per_h: BTreeMap<String, Option<f64>>,
    /// Slope of the private memory plus the extent of the /dev/shm mappings (RssAnon + the
    /// size of every shared pool mapped) per process, MB per hour: shared pools counted by
    /// their size, not by the pages a reader has touched so far (a detector first reading one
    /// more chunk of the frame pool is not a leak; a pool mapped and never unmapped is). The
    /// memory target is judged on this.
    pub memory_slope_mb_per_h: BTreeMap<String, Option<f64>>,
    /// Seconds the soak ran.
    pub elapsed_s: f64,
    /// AimCommands the MCU received.
    pub commands: u64,
    /// Stage processes of a killed supervisor still alive after its fresh start.
    pub orphans_left: u64,
    /// The stop at the end was clean (exit within the grace).
    pub clean_stop: bool,
    /// Every target met.
    pub passed: bool,
    /// The targets not met, one line each.
    pub failures: Vec<String>,
    /// The pipeline's log of this soak, kept when a target was missed (null: passed, and
    /// the soak's folder removed).
    pub log: Option<PathBuf>,
    /// Every memory and descriptor sample behind the slopes (CSV `process,pid,t_s,rss_mb,
    /// mem_mb,fds,memory_mb`), kept with the log when a target was missed.
    pub samples: Option<PathBuf>,
    /// Size of the private /dev/shm the soak ran in, MB (null: the machine's own, not filled).
    pub private_shm_mb: Option<u64>,
    /// Fault kinds not soaked, each with why.
    pub left_out: Vec<String>,
}

/// The configuration the soak runs: `cfg` on instance `instance`, the MCU at `link`, and a
/// restart-intensity limit no soak reaches (it measures recovery, not the limit).
fn soak_config(cfg: &Config, instance: &str, link: &Path, gige: bool) -> Result<Config> {
    let mut c = cfg.clone();
    if gige {
        let camera = Config::from_toml_str(GIGE_CAMERA, "the soak's GigE camera")?;
        c.camera = camera.camera;
    }
    c.instance = instance.to_string();
    c.serial.device = link.display().to_string();
    c.supervisor.max_restarts = 1_000_000;
    c.record.enabled = false;
    Config::from_toml_str(&c.to_toml(), "the soak's configuration").map_err(Into::into)
}

/// Runs the soak; `status` asks the supervisor of an instance for its status.
pub fn run(cfg: &Config, opts: &SoakOptions, status: StatusFn) -> Result<SoakReport> {
    if opts.minutes.is_nan() || opts.minutes <= 0.0 {
        bail!(
            "--minutes {}: give a positive number of minutes",
            opts.minutes
        );
    }
    let instance = format!("soak{}", std::process::id());
    let dir = std::env::temp_dir().join(format!("hawkeye-{instance}"));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let link = dir.join("mcu");
    let cfg = soak_config(cfg, &instance, &link, opts.gige)?;
    let config = dir.join("config.toml");
    std::fs::write(&config, cfg.to_toml()).context("writing the soak's configuration")?;
    let log = dir.join("run.log");
    let camera = if opts.gige {
        Some(tree::FakeCamera::start(&format!(
            "SOAK{}",
            std::process::id()
        ))?)
    } else {
        None
    };
    let mut mcu = mcu_tap::McuLink::open(&cfg, &link, opts.seed)?;
    let mut tree = Tree::start(&opts.exe, &config, &log)?;
    let watchers = Watchers::start(&instance, status);
    let sampler = Sampler::start(&watchers, tree.pid());
    let extras = plan::Extras {
        camera: opts.gige,
        shm: opts.private_shm_mb.is_some(),
    };
    let mut plan = plan::schedule(opts.minutes, opts.seed, extras);
    if !opts.only.is_empty() {
        plan.retain(|f| opts.only.iter().any(|k| f.kind().starts_with(k.as_str())));
        if plan.is_empty() {
            bail!(
                "--only {}: no fault of the schedule is of that kind (kinds: kill_<stage>, stop_<stage>, crash_loop, supervisor_kill, serial_reopen, serial_garbage, imu_nan, imu_absurd, cpu_hog, shm_full in a private /dev/shm, and with --gige camera_stall, camera_gone)",
                opts.only.join(",")
            );
        }
    }
    let coast_ns = ((cfg.predictor.coast_ms + 50.0) * 1e6) as u64;
    let started = Instant::now();
    let mut inj = Injector {
        tree: &mut tree,
        mcu: &mut mcu,
        snapshot: watchers.snapshot.clone(),
        sequence: watchers.sequence.clone(),
        coast_ns,
        camera,
    };
    let up = inj.wait_status(0, all_running);
    if up.and_then(|t| inj.wait_command(t)).is_none() {
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        let tail: Vec<&str> = text.lines().rev().take(6).collect();
        let tail: Vec<&str> = tail.into_iter().rev().collect();
        bail!(
            "the pipeline did not come up and aim within {:?}; the end of its log ({}):\n{}",
            faults::RECOVERY_LIMIT,
            log.display(),
            tail.join("\n")
        );
    }
    tracing::info!(
        "soak: {} faults over {} min (seed {}), instance {instance}, log {}",
        plan.len(),
        opts.minutes,
        opts.seed,
        log.display()
    );
    let outcomes = inject_all(&mut inj, &plan, opts.minutes, &sampler);
    let elapsed_s = started.elapsed().as_secs_f64();
    // The soak's own node goes first: the pipeline's last process removes the instance's
    // global files only when no other node is left.
    watchers.sequence.detach();
    let clean_stop = tree.stop(Duration::from_secs(15));
    let (resources, stage_pids) = sampler.stop();
    let gaps = watchers
        .gaps
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .clone();
    drop(watchers);
    mcu.close();
    std::thread::sleep(Duration::from_millis(200));
    let shm_leaked_files = shm_files(&instance);
    hawkeye_shared::services::remove_shm_if_unused(&instance);
    let left = stage_pids.iter().filter(|&&p| tree::alive(p)).count() as u64;
    let wire = mcu.log.lock().unwrap_or_else(|p| p.into_inner());
    let mut report = SoakReport {
        minutes: opts.minutes,
        seed: opts.seed,
        faults: per_kind(&outcomes, &gaps),
        sensor_frames_lost_outside_sensor_faults: lost_outside(&outcomes, &gaps),
        nan_commands: wire.nan_commands,
        fire_while_upstream_down: outcomes.iter().map(|o| o.fire_while_down).sum(),
        shm_leaked: shm_leaked_files.len(),
        shm_leaked_files,
        rss_slope_mb_per_h: BTreeMap::new(),
        fd_slope_per_h: BTreeMap::new(),
        mem_slope_mb_per_h: BTreeMap::new(),
        memory_slope_mb_per_h: BTreeMap::new(),
        elapsed_s: (elapsed_s * 10.0).round() / 10.0,
        commands: wire.commands,
        orphans_left: outcomes.iter().map(|o| o.orphans).sum::<u64>() + left,
        clean_stop,
        passed: false,
        failures: Vec::new(),
        log: Some(log),
        samples: None,
        private_shm_mb: opts.private_shm_mb,
        left_out: opts.left_out.clone(),
    };
    let samples = dir.join("resources.csv");
    match resources.write_csv(&samples) {
        Ok(()) => report.samples = Some(samples),
        Err(e) => tracing::warn!("soak: cannot write {}: {e}", samples.display()),
    }
    drop(wire);
    for (name, slope) in resources.slopes() {
        let r = |x: f64| (x * 100.0).round() / 100.0;
        let of = |f: fn(&resources::Slopes) -> f64| slope.as_ref().map(|s| r(f(s)));
        report
            .rss_slope_mb_per_h
            .insert(name.clone(), of(|s| s.rss_mb_per_h));
        report
            .fd_slope_per_h
            .insert(name.clone(), of(|s| s.fds_per_h));
        report
            .mem_slope_mb_per_h
            .insert(name.clone(), of(|s| s.mem_mb_per_h));
        report
            .memory_slope_mb_per_h
            .insert(name, of(|s| s.memory_mb_per_h));
    }
    report.failures = judge(&report);
    report.passed = report.failures.is_empty();
    if report.passed {
        let _ = std::fs::remove_dir_all(&dir);
        report.log = None;
        report.samples = None;
    }
    Ok(report)
}

/// Files of `instance` in /dev/shm.
fn shm_files(instance: &str) -> Vec<String> {
    let prefix = hawkeye_shared::services::instance_prefix(instance);
    std::fs::read_dir("/dev/shm").map_or(Vec::new(), |it| {
        it.flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with(&prefix))
            .collect()
    })
}

/// Injects the plan's faults, spread evenly over `minutes`, one at a time: each waits for the
/// last to be recovered from and for its own slot. A fault not recovered from leaves a
/// pipeline that is started afresh if its supervisor died.
fn inject_all(inj: &mut Injector, plan: &[Fault], minutes: f64, sampler: &Sampler) -> Vec<Outcome> {
    let slot = Duration::from_secs_f64(minutes * 60.0 / plan.len() as f64);
    let start = Instant::now();
    let mut outcomes: Vec<Outcome> = Vec::with_capacity(plan.len());
    let mut last_progress = Instant::now();
    for (i, &fault) in plan.iter().enumerate() {
        let due = start + slot * i as u32;
        std::thread::sleep(due.saturating_duration_since(Instant::now()));
        let o = inj.inject(fault);
        if o.recover_ms.is_none() {
            tracing::warn!(
                "soak: {} not recovered within {:?}",
                fault.kind(),
                faults::RECOVERY_LIMIT
            );
            if inj
                .tree
                .child
                .as_mut()
                .is_some_and(|c| !matches!(c.try_wait(), Ok(None)))
            {
                let _ = inj.tree.restart();
            }
        }
        sampler.set_supervisor(inj.tree.pid());
        outcomes.push(o);
        // Let the pipeline settle before the next fault (a fresh detector, a fresh track).
        std::thread::sleep(Duration::from_millis(300));
        if last_progress.elapsed() >= Duration::from_secs(60) || i + 1 == plan.len() {
            last_progress = Instant::now();
            let unrecovered = outcomes.iter().filter(|o| o.recover_ms.is_none()).count();
            tracing::info!(
                "soak: {:.1} of {minutes} min, {} of {} faults, {unrecovered} not recovered",
                start.elapsed().as_secs_f64() / 60.0,
                i + 1,
                plan.len()
            );
        }
    }
    // The last fault's slot runs out too: a soak lasts its minutes, however few faults it has.
    let end = start + Duration::from_secs_f64(minutes * 60.0);
    std::thread::sleep(end.saturating_duration_since(Instant::now()));
    outcomes
}

/// Samples every process every [`Sampler::PERIOD`] on its own thread.
struct Sampler {
    stop: Arc<AtomicBool>,
    supervisor: Arc<AtomicU32>,
    thread: Option<std::thread::JoinHandle<(Resources, Vec<u32>)>>,
}

impl Sampler {
    const PERIOD: Duration = Duration::from_secs(5);

    fn start(w: &Watchers, supervisor: Option<u32>) -> Sampler {
        let stop = Arc::new(AtomicBool::new(false));
        let sup = Arc::new(AtomicU32::new(supervisor.unwrap_or(0)));
        let (s, p, snap) = (stop.clone(), sup.clone(), w.snapshot.clone());
        let thread = std::thread::spawn(move || sample(&s, &p, &snap));
        Sampler {
            stop,
            supervisor: sup,
            thread: Some(thread),
        }
    }

    fn set_supervisor(&self, pid: Option<u32>) {
        self.supervisor.store(pid.unwrap_or(0), Ordering::Relaxed);
    }

    /// Stops sampling; the samples and every stage pid seen.
    fn stop(mut self) -> (Resources, Vec<u32>) {
        self.stop.store(true, Ordering::Relaxed);
        self.thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default()
    }
}

fn sample(
    stop: &AtomicBool,
    supervisor: &AtomicU32,
    snap: &tree::Snapshot,
) -> (Resources, Vec<u32>) {
    let t0 = Instant::now();
    let mut r = Resources::default();
    let mut pids: Vec<u32> = Vec::new();
    let mut next = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        if Instant::now() >= next {
            next += Sampler::PERIOD;
            let t = t0.elapsed().as_secs_f64();
            let sup = supervisor.load(Ordering::Relaxed);
            if sup != 0 {
                r.sample("supervisor", sup, t);
            }
            let status = snap.lock().unwrap_or_else(|p| p.into_inner()).clone();
            for name in ["sensor", "detector", "predictor"] {
                let pid = status
                    .as_ref()
                    .and_then(|(_, s)| tree::stage_row(s, name)?["pid"].as_u64());
                if let Some(pid) = pid.map(|p| p as u32) {
                    r.sample(name, pid, t);
                    if !pids.contains(&pid) {
                        pids.push(pid);
                    }
                }
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    (r, pids)
}

/// The report's rows, one per kind in the order kinds first appear in `outcomes`.
fn per_kind(outcomes: &[Outcome], gaps: &[(u64, u64)]) -> Vec<KindReport> {
    let mut kinds: Vec<String> = Vec::new();
    for o in outcomes {
        if !kinds.contains(&o.fault.kind()) {
            kinds.push(o.fault.kind());
        }
    }
    kinds.sort();
    kinds
        .into_iter()
        .map(|kind| {
            let of: Vec<&Outcome> = outcomes.iter().filter(|o| o.fault.kind() == kind).collect();
            KindReport {
                count: of.len(),
                recovered: of.iter().filter(|o| o.recover_ms.is_some()).count(),
                detect_ms: Ms::of(of.iter().filter_map(|o| o.detect_ms).collect()),
                recover_ms: Ms::of(of.iter().filter_map(|o| o.recover_ms).collect()),
                sensor_frames_lost: of.iter().map(|o| lost_in(o, gaps)).sum(),
                kind,
            }
        })
        .collect()
}

/// Frames lost in a fault's window (and the second after, while the sensor catches up).
fn lost_in(o: &Outcome, gaps: &[(u64, u64)]) -> u64 {
    let (a, b) = o.window_ns;
    gaps.iter()
        .filter(|(t, _)| *t >= a && *t <= b + 1_000_000_000)
        .map(|(_, n)| n)
        .sum()
}

/// Frames lost outside the windows of the sensor's own faults and of the CPU hogs.
fn lost_outside(outcomes: &[Outcome], gaps: &[(u64, u64)]) -> u64 {
    let excused: Vec<(u64, u64)> = outcomes
        .iter()
        .filter(|o| o.fault.hits_the_sensor() || o.fault == Fault::CpuHog)
        .map(|o| (o.window_ns.0, o.window_ns.1 + 1_000_000_000))
        .collect();
    gaps.iter()
        .filter(|(t, _)| !excused.iter().any(|(a, b)| t >= a && t <= b))
        .map(|(_, n)| n)
        .sum()
}

/// The targets the report misses, one line each.
pub fn judge(r: &SoakReport) -> Vec<String> {
    let mut f = Vec::new();
    for k in &r.faults {
        if k.recovered < k.count {
            f.push(format!(
                "{}: {} of {} recovered",
                k.kind, k.recovered, k.count
            ));
        }
        if k.kind == "kill_detector" || k.kind == "kill_predictor" {
            if let Some(ms) = k.recover_ms.filter(|m| m.p99 > KILL_RECOVERY_P99_MS) {
                f.push(format!(
                    "{}: p99 recovery {} ms > {KILL_RECOVERY_P99_MS} ms",
                    k.kind, ms.p99
                ));
            }
        }
    }
    let counts = [
        ("nan_commands", r.nan_commands),
        ("fire_while_upstream_down", r.fire_while_upstream_down),
        ("shm_leaked", r.shm_leaked as u64),
        ("orphans_left", r.orphans_left),
    ];
    for (what, n) in counts {
        if n > 0 {
            f.push(format!("{what}: {n}, must be 0"));
        }
    }
    for (p, s) in &r.memory_slope_mb_per_h {
        if let Some(s) = s.filter(|s| *s > RSS_SLOPE_MB_PER_H) {
            f.push(format!("{p}: memory grows {s} MB/h > {RSS_SLOPE_MB_PER_H}"));
        }
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::messages::StageId;

    fn outcome(fault: Fault, recover: Option<f64>, window: (u64, u64)) -> Outcome {
        Outcome {
            fault,
            detect_ms: Some(1.0),
            recover_ms: recover,
            window_ns: window,
            fire_while_down: 0,
            orphans: 0,
        }
    }

    #[test]
    fn lost_frames_are_excused_only_in_the_sensors_own_faults_and_the_hogs() {
        let s = 1_000_000_000;
        let outcomes = [
            outcome(Fault::Kill(StageId::Sensor), Some(200.0), (10 * s, 11 * s)),
            outcome(
                Fault::Kill(StageId::Detector),
                Some(200.0),
                (20 * s, 21 * s),
            ),
            outcome(Fault::CpuHog, Some(5.0), (30 * s, 34 * s)),
        ];
        let gaps = [(10 * s + 5, 3), (20 * s + 5, 2), (31 * s, 7), (50 * s, 1)];
        assert_eq!(lost_outside(&outcomes, &gaps), 3);
        let rows = per_kind(&outcomes, &gaps);
        let lost: Vec<(String, u64)> = rows
            .iter()
            .map(|r| (r.kind.clone(), r.sensor_frames_lost))
            .collect();
        assert_eq!(
            lost,
            [
                ("cpu_hog".into(), 7),
                ("kill_detector".into(), 2),
                ("kill_sensor".into(), 3)
            ]
        );
    }

    #[test]
    fn the_verdict_names_every_target_missed() {
        let outcomes: Vec<Outcome> = (0..100)
            .map(|i| {
                outcome(
                    Fault::Kill(StageId::Detector),
                    Some(f64::from(i) * 4.0),
                    (0, 0),
                )
            })
            .chain([outcome(Fault::SerialReopen, None, (0, 0))])
            .collect();
        let mut r = SoakReport {
            minutes: 1.0,
            seed: 1,
            faults: per_kind(&outcomes, &[]),
            sensor_frames_lost_outside_sensor_faults: 0,
            nan_commands: 0,
            fire_while_upstream_down: 1,
            shm_leaked: 0,
            shm_leaked_files: Vec::new(),
            rss_slope_mb_per_h: BTreeMap::new(),
            mem_slope_mb_per_h: BTreeMap::new(),
            memory_slope_mb_per_h: [("detector".to_string(), Some(3.0))].into(),
            fd_slope_per_h: BTreeMap::new(),
            elapsed_s: 60.0,
            commands: 1,
            orphans_left: 0,
            clean_stop: true,
            passed: false,
            failures: Vec::new(),
            log: None,
            samples: None,
            private_shm_mb: None,
            left_out: Vec::new(),
        };
        let f = judge(&r);
        assert_eq!(f.len(), 4, "{f:?}");
        assert!(
            f[0].starts_with("kill_detector: p99 recovery 392 ms"),
            "{f:?}"
        );
        assert!(f[1].starts_with("serial_reopen: 0 of 1"), "{f:?}");
        assert!(f
            .iter()
            .any(|l| l.starts_with("fire_while_upstream_down: 1")));
        assert!(f.iter().any(|l| l.starts_with("detector: memory grows 3")));
        r.fire_while_upstream_down = 0;
        r.memory_slope_mb_per_h.clear();
        r.faults.retain(|k| k.kind == "serial_reopen");
        assert_eq!(judge(&r).len(), 1);
    }

    #[test]
    fn percentiles_are_nearest_rank() {
        let m = Ms::of((1..=200).map(f64::from).collect()).unwrap();
        assert_eq!((m.p50, m.p99, m.max), (100.0, 198.0, 200.0));
        assert_eq!(Ms::of(Vec::new()), None);
    }
}
