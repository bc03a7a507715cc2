//! What a tool attached to a running pipeline costs it (`hawkeye bench view`, `hawkeye bench
//! record`). One pipeline runs on the arena for the whole bench; windows of equal length take
//! turns, round after round — one per [`Tool`] — so drift of this noisy machine falls on every
//! mode alike. Each window starts its tool afresh (settling for [`SETTLE`]) and stops it after.
//!
//! In each window the bench, one more subscriber of `mcu/sent` and `camera/meta`, takes the
//! capture → written-to-MCU time of every command and counts the frames the sensor published
//! and lost (gaps in its sequence). Figures are compared as ratios against the window without a
//! tool, in the same run.

use anyhow::{bail, Context, Result};
use hawkeye_shared::services;
use hawkeye_shared::Config;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Seconds after a window's tool starts before the window is measured.
pub const SETTLE: Duration = Duration::from_secs(2);

/// What runs beside the pipeline in a window.
#[derive(Debug, Clone, PartialEq)]
pub enum Tool {
    /// Nothing: the baseline.
    Nothing,
    /// `hawkeye view --fps F`, with a client fetching frames as the page does, or idle.
    View {
        /// Frames a second the view serves at most.
        fps: f64,
        /// A client watches.
        watched: bool,
    },
    /// `hawkeye record --frames MODE` into a file of the bench's.
    Recorder {
        /// `raw`, `jpeg` or `none`.
        frames: &'static str,
    },
}

/// How long and how fast.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttachOptions {
    /// Frame rate of the arena.
    pub fps: f64,
    /// Seconds measured per window.
    pub window_s: f64,
    /// Rounds of all the modes.
    pub rounds: usize,
}

/// One mode's figures over all its windows.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ModeFigures {
    /// Commands written to the MCU in the windows.
    pub commands: usize,
    /// Median capture → MCU, microseconds.
    pub p50_us: u64,
    /// 99th percentile, microseconds.
    pub p99_us: u64,
    /// Largest, microseconds.
    pub max_us: u64,
    /// Frames the sensor published in the windows.
    pub frames: u64,
    /// Frames missing from the sensor's sequence in the windows.
    pub sensor_frames_lost: u64,
    /// Frames the watching client received (views watched only).
    pub frames_served: u64,
    /// Frames the recorder wrote, over its whole windows (recorders only).
    pub frames_recorded: u64,
    /// Frames the recorder dropped (recorders only).
    pub frames_dropped: u64,
}

/// Percentile `q` of sorted `v`.
fn at(v: &[u64], q: f64) -> u64 {
    if v.is_empty() {
        0
    } else {
        v[((v.len() - 1) as f64 * q).round() as usize]
    }
}

/// The figures of one mode from its latencies (µs) and frame counts.
pub fn figures(mut lat: Vec<u64>, frames: u64, lost: u64) -> ModeFigures {
    lat.sort_unstable();
    ModeFigures {
        commands: lat.len(),
        p50_us: at(&lat, 0.5),
        p99_us: at(&lat, 0.99),
        max_us: lat.last().copied().unwrap_or(0),
        frames,
        sensor_frames_lost: lost,
        ..ModeFigures::default()
    }
}

/// `a / b` to three decimals, 0 when `b` is 0.
pub fn ratio(a: u64, b: u64) -> f64 {
    if b == 0 {
        0.0
    } else {
        (a as f64 / b as f64 * 1000.0).round() / 1000.0
    }
}

/// A child process stopped on drop: SIGINT first (the tools finish their files and clean their
/// shared memory on the way out), SIGKILL after 10 s.
struct Proc(Child);

impl Proc {
    fn stop(&mut self) -> Option<std::process::ExitStatus> {
        let pid = nix::unistd::Pid::from_raw(self.0.id() as i32);
        let _ = nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGINT);
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(10) {
            if let Ok(Some(s)) = self.0.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.0.kill();
        self.0.wait().ok()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            self.stop();
        }
    }
}

/// Starts `hawkeye view` on a free port; returns it and its address.
fn start_view(exe: &Path, config: &Path, fps: f64) -> Result<(Proc, String)> {
    let mut child = Command::new(exe)
        .args(["view", "--bind", "127.0.0.1:0", "--json", "--fps"])
        .arg(fps.to_string())
        .arg("--config")
        .arg(config)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .context("starting hawkeye view")?;
    let mut line = String::new();
    BufReader::new(child.stdout.take().context("the view's stdout")?)
        .read_line(&mut line)
        .context("reading the view's address")?;
    let v: serde_json::Value = serde_json::from_str(&line)
        .with_context(|| format!("the view printed {line:?}, not its address"))?;
    let addr = v["addr"].as_str().context("no addr")?.to_string();
    Ok((Proc(child), addr))
}

/// A client fetching frames as the page does until `stop`; counts what it received.
fn watch(addr: String, stop: Arc<AtomicBool>, served: Arc<AtomicU64>) {
    let agent = ureq::AgentBuilder::new()
        .timeout(Duration::from_secs(5))
        .build();
    let mut after: Option<u64> = None;
    while !stop.load(Ordering::Relaxed) {
        let q = after.map_or(String::new(), |s| format!("?after={s}"));
        let Ok(r) = agent.get(&format!("http://{addr}/api/frame{q}")).call() else {
            std::thread::sleep(Duration::from_millis(100));
            continue;
        };
        if r.status() != 200 {
            continue;
        }
        let Ok(v) = r.into_json::<serde_json::Value>() else {
            continue;
        };
        after = v["seq"].as_u64();
        let Some(img) = v["image"].as_str() else {
            continue;
        };
        if let Ok(r) = agent.get(&format!("http://{addr}{img}")).call() {
            let mut body = Vec::new();
            if r.into_reader().read_to_end(&mut body).is_ok() && body.starts_with(&[0xFF, 0xD8]) {
                served.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// A tool running for one window.
struct Running {
    proc: Option<Proc>,
    client: Option<(Arc<AtomicBool>, std::thread::JoinHandle<()>)>,
    served: Arc<AtomicU64>,
}

fn start(tool: &Tool, exe: &Path, config: &Path, file: &Path) -> Result<Running> {
    let served = Arc::new(AtomicU64::new(0));
    let (proc, client) = match tool {
        Tool::Nothing => (None, None),
        Tool::View { fps, watched } => {
            let (p, addr) = start_view(exe, config, *fps)?;
            let client = watched.then(|| {
                let stop = Arc::new(AtomicBool::new(false));
                let (s, n) = (stop.clone(), served.clone());
                (stop, std::thread::spawn(move || watch(addr, s, n)))
            });
            (Some(p), client)
        }
        Tool::Recorder { frames } => {
            let child = Command::new(exe)
                .args(["record", "--json", "--frames", frames, "--out"])
                .arg(file)
                .arg("--config")
                .arg(config)
                .stdin(Stdio::null())
                .stdout(Stdio::piped())
                .stderr(Stdio::null())
                .spawn()
                .context("starting hawkeye record")?;
            (Some(Proc(child)), None)
        }
    };
    Ok(Running {
        proc,
        client,
        served,
    })
}

/// Stops a window's tool; adds what it did to `fig`.
fn finish(r: Running, fig: &mut ModeFigures) -> Result<()> {
    if let Some((stop, handle)) = r.client {
        stop.store(true, Ordering::Relaxed);
        let _ = handle.join();
    }
    fig.frames_served += r.served.load(Ordering::Relaxed);
    if let Some(mut p) = r.proc {
        let stdout = p.0.stdout.take();
        p.stop();
        if let Some(mut out) = stdout {
            let mut text = String::new();
            let _ = out.read_to_string(&mut text);
            if let Some(line) = text.lines().last() {
                if let Ok(v) = serde_json::from_str::<serde_json::Value>(line) {
                    fig.frames_recorded += v["frames_recorded"].as_u64().unwrap_or(0);
                    fig.frames_dropped += v["frames_dropped"].as_u64().unwrap_or(0);
                }
            }
        }
    }
    Ok(())
}

/// Runs the pipeline of `cfg` (its arena) with each `(name, tool)` of `modes` beside it in
/// turn; `exe` is the `hawkeye` executable. Returns each mode's figures by name.
///
/// # Errors
/// The pipeline or a tool does not start, or no command reaches the MCU.
pub fn run(
    mut cfg: Config,
    opts: &AttachOptions,
    modes: &[(&'static str, Tool)],
    exe: &Path,
) -> Result<BTreeMap<String, ModeFigures>> {
    cfg.instance = format!("benchattach{}", std::process::id());
    cfg.camera.fps = opts.fps;
    let cfg = Config::from_toml_str(&cfg.to_toml(), "--fps")?;
    let dir: PathBuf =
        std::env::temp_dir().join(format!("hawkeye-bench-attach-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let config = dir.join("config.toml");
    std::fs::write(&config, cfg.to_toml())?;

    let window = Duration::from_secs_f64(opts.window_s);
    let total =
        (window + SETTLE * 2) * (modes.len() * opts.rounds) as u32 + Duration::from_secs(30);
    let pipeline = Proc(
        Command::new(exe)
            .args(["run", "--duration"])
            .arg(total.as_secs().to_string())
            .arg("--config")
            .arg(&config)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .context("starting hawkeye run")?,
    );
    let node = services::create_node(&cfg.instance, "hawkeye-bench-attach")?;
    let sent = services::sent_service(&node)?
        .subscriber_builder()
        .buffer_size(256)
        .create()?;
    let meta = services::meta_service(&node)?
        .subscriber_builder()
        .buffer_size(256)
        .create()?;
    let start_t = Instant::now();
    loop {
        if start_t.elapsed() > Duration::from_secs(60) {
            bail!("no aim command reached the MCU within 60 s of starting the pipeline");
        }
        if node.wait(Duration::from_millis(10)).is_err() {
            bail!("interrupted");
        }
        if sent.receive()?.is_some() {
            break;
        }
    }

    let mut lat: BTreeMap<&str, Vec<u64>> = BTreeMap::new();
    let mut figs: BTreeMap<&str, ModeFigures> = BTreeMap::new();
    for round in 0..opts.rounds {
        for (i, (name, tool)) in modes.iter().enumerate() {
            tracing::info!("bench: round {} of {}, {name}", round + 1, opts.rounds);
            let file = dir.join(format!("r{round}-{i}.mcap"));
            let running = start(tool, exe, &config, &file)?;
            let settle_until = Instant::now() + SETTLE;
            let until = settle_until + window;
            let mut last_seq: Option<u64> = None;
            let mut last_captured: Option<u64> = None;
            let fig = figs.entry(name).or_default();
            while Instant::now() < until {
                if node.wait(Duration::from_millis(2)).is_err() {
                    bail!("interrupted");
                }
                let measuring = Instant::now() >= settle_until;
                while let Some(s) = sent.receive()? {
                    let s = *s;
                    // A coast command (no list came) carries its last list's stamps again:
                    // it is no measure of a frame's journey.
                    if last_captured.replace(s.captured_ns) == Some(s.captured_ns) {
                        continue;
                    }
                    if measuring && s.captured_ns > 0 && s.sent_ns >= s.captured_ns {
                        lat.entry(name)
                            .or_default()
                            .push((s.sent_ns - s.captured_ns) / 1000);
                    }
                }
                while let Some(h) = meta.receive()? {
                    let seq = h.seq;
                    if measuring {
                        fig.frames += 1;
                        if let Some(l) = last_seq {
                            fig.sensor_frames_lost += seq.saturating_sub(l + 1);
                        }
                    }
                    last_seq = Some(seq);
                }
            }
            finish(running, fig)?;
            let _ = std::fs::remove_file(&file);
        }
    }
    drop(pipeline);
    drop((sent, meta, node));
    let _ = services::clean_dead_nodes(&cfg.instance);
    services::remove_shm_if_unused(&cfg.instance);
    let _ = std::fs::remove_dir_all(&dir);
    Ok(modes
        .iter()
        .map(|(name, _)| {
            let f = figs.remove(name).unwrap_or_default();
            let mut out = figures(
                lat.remove(name).unwrap_or_default(),
                f.frames,
                f.sensor_frames_lost,
            );
            out.frames_served = f.frames_served;
            out.frames_recorded = f.frames_recorded;
            out.frames_dropped = f.frames_dropped;
            (name.to_string(), out)
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_take_percentiles_of_the_sorted_latencies() {
        let lat: Vec<u64> = (1..=200).rev().collect();
        let f = figures(lat, 300, 2);
        assert_eq!(f.commands, 200);
        assert_eq!((f.p50_us, f.p99_us, f.max_us), (101, 198, 200));
        assert_eq!((f.frames, f.sensor_frames_lost), (300, 2));
        let empty = figures(Vec::new(), 0, 0);
        assert_eq!((empty.p50_us, empty.p99_us, empty.max_us), (0, 0, 0));
        assert_eq!(ratio(150, 100), 1.5);
        assert_eq!(ratio(1, 0), 0.0);
    }
}
