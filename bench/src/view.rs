//! `hawkeye bench view`: what the live view costs the pipeline. One pipeline runs on the arena
//! for the whole bench; windows of equal length take turns, round after round, so drift of this
//! noisy machine falls on every mode alike:
//!
//! - `none`: no view process;
//! - `idle`: `hawkeye view` running, nobody watching (it holds no frame subscriber);
//! - `watched`: a client fetching frames the way the page does (long poll for the overlay, then
//!   the JPEG), as fast as the view serves them.
//!
//! In each window the bench, one more subscriber of `mcu/sent` and `camera/meta`, takes the
//! capture → written-to-MCU time of every command and counts the frames the sensor published
//! and lost (gaps in its sequence). The figures are ratios against `none` of the same run; the
//! watching client runs in this process, as a browser would on the laptop, so its own CPU is
//! not the view's, but on a 2-core machine everything shares the cores.

use anyhow::{bail, Context, Result};
use hawkeye_shared::services;
use hawkeye_shared::Config;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The modes, in the order each round runs them.
pub const MODES: [&str; 3] = ["none", "idle", "watched"];
/// Seconds after a mode starts before its window is measured.
const SETTLE: Duration = Duration::from_secs(2);

/// What `bench view` runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewBenchOptions {
    /// Frame rate of the arena.
    pub fps: f64,
    /// Seconds measured per window.
    pub window_s: f64,
    /// Rounds of the three modes.
    pub rounds: usize,
    /// Most frames a second the view serves (`hawkeye view --fps`).
    pub view_fps: f64,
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
    /// Frames the watching client received (0 unless watched).
    pub frames_served: u64,
}

/// What `bench view --json` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ViewBenchReport {
    /// Arena frame rate.
    pub fps: f64,
    /// Seconds measured per window.
    pub window_s: f64,
    /// Rounds of the three modes.
    pub rounds: usize,
    /// The view's frame cap.
    pub view_fps: f64,
    /// Figures per mode (`none`, `idle`, `watched`).
    pub modes: BTreeMap<String, ModeFigures>,
    /// p99 with the view idle over p99 without it.
    pub p99_ratio_idle: f64,
    /// p99 with the view watched over p99 without it.
    pub p99_ratio_watched: f64,
    /// Median with the view watched over the median without it.
    pub p50_ratio_watched: f64,
    /// Frames a second the watching client received.
    pub served_fps: f64,
}

/// Percentile `q` of sorted `v`.
fn at(v: &[u64], q: f64) -> u64 {
    if v.is_empty() {
        0
    } else {
        v[((v.len() - 1) as f64 * q).round() as usize]
    }
}

/// The figures of one mode from its latencies (µs) and counts.
pub fn figures(mut lat: Vec<u64>, frames: u64, lost: u64, served: u64) -> ModeFigures {
    lat.sort_unstable();
    ModeFigures {
        commands: lat.len(),
        p50_us: at(&lat, 0.5),
        p99_us: at(&lat, 0.99),
        max_us: lat.last().copied().unwrap_or(0),
        frames,
        sensor_frames_lost: lost,
        frames_served: served,
    }
}

/// A child process killed on drop.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        // SIGTERM first: the supervisor and the view clean their shared memory on the way out.
        let pid = nix::unistd::Pid::from_raw(self.0.id() as i32);
        let _ = nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM);
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(10) {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `hawkeye view` on a free port; returns it and its address.
fn start_view(exe: &Path, config: &Path, view_fps: f64) -> Result<(Proc, String)> {
    let mut child = Command::new(exe)
        .args(["view", "--bind", "127.0.0.1:0", "--json", "--fps"])
        .arg(view_fps.to_string())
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
            if std::io::Read::read_to_end(&mut r.into_reader(), &mut body).is_ok()
                && body.starts_with(&[0xFF, 0xD8])
            {
                served.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// Runs the bench with the pipeline of `cfg` (its arena), the `hawkeye` executable `exe`.
///
/// # Errors
/// The pipeline or the view does not start, or no command reaches the MCU.
pub fn run(mut cfg: Config, opts: &ViewBenchOptions, exe: &Path) -> Result<ViewBenchReport> {
    cfg.instance = format!("benchview{}", std::process::id());
    cfg.camera.fps = opts.fps;
    let cfg = Config::from_toml_str(&cfg.to_toml(), "--fps")?;
    let dir = std::env::temp_dir().join(format!("hawkeye-bench-view-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let config = dir.join("config.toml");
    std::fs::write(&config, cfg.to_toml())?;

    let window = Duration::from_secs_f64(opts.window_s);
    let total = (window + SETTLE) * (3 * opts.rounds) as u32 + Duration::from_secs(30);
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
    let node = services::create_node(&cfg.instance, "hawkeye-bench-view")?;
    let sent = services::sent_service(&node)?
        .subscriber_builder()
        .buffer_size(256)
        .create()?;
    let meta = services::meta_service(&node)?
        .subscriber_builder()
        .buffer_size(256)
        .create()?;
    // Wait for the pipeline's first commands.
    let start = Instant::now();
    loop {
        if start.elapsed() > Duration::from_secs(60) {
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
    let mut counts: BTreeMap<&str, (u64, u64, u64)> = BTreeMap::new();
    for round in 0..opts.rounds {
        let mut view: Option<Proc> = None;
        let mut addr = String::new();
        for mode in MODES {
            tracing::info!("bench view: round {} of {}, {mode}", round + 1, opts.rounds);
            if mode == "idle" {
                let (p, a) = start_view(exe, &config, opts.view_fps)?;
                view = Some(p);
                addr = a;
            }
            let stop = Arc::new(AtomicBool::new(false));
            let served = Arc::new(AtomicU64::new(0));
            let client = (mode == "watched").then(|| {
                let (a, s, n) = (addr.clone(), stop.clone(), served.clone());
                std::thread::spawn(move || watch(a, s, n))
            });
            let settle_until = Instant::now() + SETTLE;
            let mut measuring = false;
            let mut last_seq: Option<u64> = None;
            let until = settle_until + window;
            let served_at_start = Arc::new(AtomicU64::new(0));
            while Instant::now() < until {
                if node.wait(Duration::from_millis(2)).is_err() {
                    bail!("interrupted");
                }
                if !measuring && Instant::now() >= settle_until {
                    measuring = true;
                    served_at_start.store(served.load(Ordering::Relaxed), Ordering::Relaxed);
                }
                while let Some(s) = sent.receive()? {
                    let s = *s;
                    if measuring && s.captured_ns > 0 && s.sent_ns >= s.captured_ns {
                        lat.entry(mode)
                            .or_default()
                            .push((s.sent_ns - s.captured_ns) / 1000);
                    }
                }
                while let Some(h) = meta.receive()? {
                    let seq = h.seq;
                    if measuring {
                        let c = counts.entry(mode).or_default();
                        c.0 += 1;
                        if let Some(l) = last_seq {
                            c.1 += seq.saturating_sub(l + 1);
                        }
                    }
                    last_seq = Some(seq);
                }
            }
            stop.store(true, Ordering::Relaxed);
            if let Some(c) = client {
                let _ = c.join();
                counts.entry(mode).or_default().2 +=
                    served.load(Ordering::Relaxed) - served_at_start.load(Ordering::Relaxed);
            }
        }
        drop(view.take());
    }
    drop(pipeline);
    drop((sent, meta, node));
    let _ = services::clean_dead_nodes(&cfg.instance);
    services::remove_shm_if_unused(&cfg.instance);
    let _ = std::fs::remove_dir_all(&dir);

    let modes: BTreeMap<String, ModeFigures> = MODES
        .iter()
        .map(|m| {
            let (f, l, s) = counts.get(m).copied().unwrap_or_default();
            (
                m.to_string(),
                figures(lat.remove(m).unwrap_or_default(), f, l, s),
            )
        })
        .collect();
    let ratio = |a: u64, b: u64| {
        if b == 0 {
            0.0
        } else {
            (a as f64 / b as f64 * 1000.0).round() / 1000.0
        }
    };
    let (none, idle, watched) = (&modes["none"], &modes["idle"], &modes["watched"]);
    if none.commands == 0 || watched.commands == 0 {
        bail!(
            "no commands were measured (none: {}, watched: {})",
            none.commands,
            watched.commands
        );
    }
    let measured_s = opts.window_s * opts.rounds as f64;
    Ok(ViewBenchReport {
        fps: opts.fps,
        window_s: opts.window_s,
        rounds: opts.rounds,
        view_fps: opts.view_fps,
        p99_ratio_idle: ratio(idle.p99_us, none.p99_us),
        p99_ratio_watched: ratio(watched.p99_us, none.p99_us),
        p50_ratio_watched: ratio(watched.p50_us, none.p50_us),
        served_fps: (watched.frames_served as f64 / measured_s * 10.0).round() / 10.0,
        modes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_take_percentiles_of_the_sorted_latencies() {
        let lat: Vec<u64> = (1..=200).rev().collect();
        let f = figures(lat, 300, 2, 40);
        assert_eq!(f.commands, 200);
        assert_eq!((f.p50_us, f.p99_us, f.max_us), (101, 198, 200));
        assert_eq!(
            (f.frames, f.sensor_frames_lost, f.frames_served),
            (300, 2, 40)
        );
        let empty = figures(Vec::new(), 0, 0, 0);
        assert_eq!((empty.p50_us, empty.p99_us, empty.max_us), (0, 0, 0));
    }
}
