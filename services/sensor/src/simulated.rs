//! The simulated robot the sensor hosts when it is configured to: the arena and, with
//! `serial.device = "sim"`, the arena's MCU on its own thread behind a pseudo-terminal, scoring
//! every command it receives on `sim/score`; with `camera.source = "sim"`, the arena's camera,
//! whose ground truth goes out on `sim/truth`. On a robot (a real camera and a real serial
//! device) none of this exists.
//!
//! The simulated MCU is spoken to through the same serial driver a robot's MCU is
//! ([`crate::serial::McuLink`]), so the arena exercises the robot's code path byte for byte.

use crate::source::{FrameSource, SimSource};
use anyhow::{Context, Result};
use hawkeye_shared::clock::monotonic_ns;
use hawkeye_shared::config::CameraSource;
use hawkeye_shared::messages::{rune_event, AimScore, Truth};
use hawkeye_shared::services::{self, Ipc};
use hawkeye_shared::Config;
use hawkeye_sim::mcu::{run_on_port, sim_pty, CommandOutcome, McuStats, SimMcu};
use hawkeye_sim::score::ShotScore;
use hawkeye_sim::Arena;
use iceoryx2::node::Node;
use iceoryx2::port::publisher::Publisher;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};

/// The serial device name that runs the arena's MCU instead of opening a device.
pub const SIM_DEVICE: &str = "sim";

/// Head start of the simulated MCU before the first frame, so the clock mapping has locked, ns.
const MCU_HEAD_START_NS: u64 = 60_000_000;

/// Most commands waiting for the simulated MCU's outcome (about a second at 100 fps).
const MAX_UNSCORED: usize = 128;

/// Whether `cfg` asks for the arena's camera.
pub fn camera_is_arena(cfg: &Config) -> bool {
    cfg.camera.source == CameraSource::Sim
}

/// Whether `cfg` asks for the arena's MCU.
pub fn mcu_is_arena(cfg: &Config) -> bool {
    cfg.serial.device == SIM_DEVICE
}

/// The simulated MCU thread, stopped on drop.
struct McuThread {
    stop: Arc<AtomicBool>,
    handle: Option<std::thread::JoinHandle<McuStats>>,
    outcomes: mpsc::Receiver<CommandOutcome>,
}

impl Drop for McuThread {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(stats) = self.handle.take().and_then(|h| h.join().ok()) {
            tracing::info!(
                "simulated MCU stopped: {} GimbalState sent, {} dropped (host not reading), {} \
                 AimCommands received, {} corrupt frames",
                stats.frames_tx,
                stats.frames_dropped,
                stats.commands_rx,
                stats.parse_errors
            );
        }
    }
}

/// The arena's MCU and its scoring: the commands sent to it, in order, waiting for their
/// outcomes (one each; the MCU takes them in order).
struct ScoredMcu {
    thread: McuThread,
    unscored: VecDeque<u64>,
    scores: Publisher<Ipc, AimScore, ()>,
}

/// The simulated parts of a sensor (see the module docs); empty on a robot.
pub struct Simulated {
    /// The arena's camera until the sensor takes it ([`Simulated::take_camera`]).
    camera: Option<SimSource>,
    mcu: Option<ScoredMcu>,
    truths: Option<Publisher<Ipc, Truth, ()>>,
    /// The serial device the sensor opens: the simulated MCU's pseudo-terminal, or the
    /// configured device.
    device: String,
}

impl Simulated {
    /// Builds what `cfg` asks for: the arena (time 0 now, first frame after the MCU's head
    /// start) when either the camera or the MCU is the arena's, the MCU thread and its
    /// `sim/score` publisher, the arena camera and its `sim/truth` publisher.
    ///
    /// # Errors
    /// The pseudo-terminal, the MCU thread or an iceoryx2 publisher cannot be created.
    pub fn open(cfg: &Config, node: &Node<Ipc>) -> Result<Self> {
        let mut sim = Simulated {
            camera: None,
            mcu: None,
            truths: None,
            device: cfg.serial.device.clone(),
        };
        if !(camera_is_arena(cfg) || mcu_is_arena(cfg)) {
            return Ok(sim);
        }
        let arena = Arena::new(cfg);
        // Arena time is measured from the MCU's start, so both threads share one time base.
        let origin_ns = monotonic_ns();
        if mcu_is_arena(cfg) {
            let (master, slave_path) =
                sim_pty().context("creating the simulated MCU's pseudo-terminal")?;
            let mcu = SimMcu::new(
                cfg,
                arena.gimbal.clone(),
                0x5EED ^ u64::from(std::process::id()),
            )
            // Shared with the arena, so its rune hits show in the rendered frames.
            .with_world(arena.world.clone());
            let stop = Arc::new(AtomicBool::new(false));
            let (tx, rx) = mpsc::channel();
            let rate = cfg.sim.imu_rate_hz;
            let thread_stop = stop.clone();
            let handle = std::thread::Builder::new()
                .name("sim-mcu".into())
                .spawn(move || run_on_port(master, mcu, origin_ns, rate, thread_stop, Some(tx)))
                .context("starting the simulated MCU thread")?;
            tracing::info!("simulated MCU on {slave_path}");
            let scores = services::score_service(node)?
                .publisher_builder()
                .create()
                .context("creating the sim/score publisher")?;
            sim.mcu = Some(ScoredMcu {
                thread: McuThread {
                    stop,
                    handle: Some(handle),
                    outcomes: rx,
                },
                unscored: VecDeque::new(),
                scores,
            });
            sim.device = slave_path;
        }
        if camera_is_arena(cfg) {
            let first_frame_ns = origin_ns + MCU_HEAD_START_NS;
            sim.camera = Some(SimSource::new(cfg, arena, origin_ns, first_frame_ns));
            sim.truths = Some(
                services::truth_service(node)?
                    .publisher_builder()
                    .create()
                    .context("creating the sim/truth publisher")?,
            );
        }
        Ok(sim)
    }

    /// The arena's camera, once (when `camera.source = "sim"`).
    pub fn take_camera(&mut self) -> Option<SimSource> {
        self.camera.take()
    }

    /// The serial device to open: the simulated MCU's pseudo-terminal or `serial.device`.
    pub fn device(&self) -> &str {
        &self.device
    }

    /// Whether the arena's MCU is running.
    pub fn has_mcu(&self) -> bool {
        self.mcu.is_some()
    }

    /// Notes that the command computed from frame `frame_seq` was written to the simulated MCU,
    /// so its outcome can be attributed to it.
    pub fn command_sent(&mut self, frame_seq: u64) {
        if let Some(m) = &mut self.mcu {
            if m.unscored.len() >= MAX_UNSCORED {
                m.unscored.pop_front();
            }
            m.unscored.push_back(frame_seq);
        }
    }

    /// Publishes the simulated MCU's outcomes received so far on `sim/score`: one score per
    /// command (a virtual shot along it), and one more for each projectile it really fired.
    pub fn publish_scores(&mut self) {
        let Some(m) = &mut self.mcu else {
            return;
        };
        while let Ok(outcome) = m.thread.outcomes.try_recv() {
            let frame_seq = m.unscored.pop_front().unwrap_or(0);
            let fired = outcome.shot.map(|s| (s, 1u8));
            for (score, fired) in std::iter::once((outcome.score, 0u8)).chain(fired) {
                let _ = m
                    .scores
                    .send_copy(aim_score(frame_seq, &score, outcome.had_target, fired));
            }
        }
    }

    /// Publishes the arena camera's ground truth for the frame `frame_seq` just published,
    /// captured at `captured_ns` (nothing without the arena's camera).
    pub fn publish_truth(&self, camera: &dyn FrameSource, frame_seq: u64, captured_ns: u64) {
        let (Some(truths), Some(mut truth)) = (&self.truths, camera.truth()) else {
            return;
        };
        truth.frame_seq = frame_seq;
        truth.captured_ns = captured_ns;
        let _ = truths.send_copy(truth);
    }
}

/// The `sim/score` message of one scored projectile.
fn aim_score(frame_seq: u64, score: &ShotScore, had_target: bool, fired: u8) -> AimScore {
    let rune = if score.rune {
        rune_event::RUNE
            | if score.rune_activated {
                rune_event::ACTIVATED
            } else {
                0
            }
            | if score.rune_reset {
                rune_event::RESET
            } else {
                0
            }
    } else {
        0
    };
    AimScore {
        frame_seq,
        miss_m: score.miss_m.min(1e3) as f32,
        on_plate: score.on_plate as u8,
        had_target: had_target as u8,
        fired,
        reserved: 0,
        rune_event: rune,
    }
}
