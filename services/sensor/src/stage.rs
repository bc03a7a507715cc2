//! The sensor stage loop. The camera is the [`FrameSource`] `camera.source` names (the simulated
//! arena, a V4L2 camera, a video file); with `serial.device = "sim"` the arena's MCU runs on a
//! thread behind a pseudo-terminal and is spoken to through the same [`McuLink`] a robot uses.
//! Between frames the loop serves the MCU link every millisecond.

use crate::imu::{AttitudeEstimator, AttitudeEstimatorConfig};
use crate::link::McuLink;
use crate::source::{self, FrameBuffer, FrameFormat, FrameSource, Readiness, SourceError};
use anyhow::{Context, Result};
use hawkeye_shared::clock::{monotonic_ns, sleep_until_ns};
use hawkeye_shared::frames::quat_to_wire;
use hawkeye_shared::messages::{
    counter, frame_flags, rune_event, AimCommand, AimScore, FrameHeader, GimbalState, StageStamps,
};
use hawkeye_shared::protocol::{AimCommandPacket, GimbalStatePacket};
use hawkeye_shared::services::{self, names};
use hawkeye_shared::stage::{ConfigFault, StageRuntime};
use hawkeye_sim::mcu::{run_on_port, sim_pty, CommandOutcome, SimMcu};
use hawkeye_sim::Arena;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::Arc;

/// Cycle of the MCU link (poll for GimbalState, write AimCommands), ns.
const LINK_CYCLE_NS: u64 = 1_000_000;
/// Head start of the simulated MCU before the first frame, so the clock mapping has locked.
const MCU_HEAD_START_NS: u64 = 60_000_000;

/// Most commands waiting for the simulated MCU's outcome (about a second at 100 fps).
const MAX_UNSCORED: usize = 128;

/// The simulated MCU thread, stopped on drop.
struct SimMcuThread {
    stop: Arc<AtomicBool>,
    handle: Option<std::thread::JoinHandle<()>>,
    outcomes: mpsc::Receiver<CommandOutcome>,
}

impl Drop for SimMcuThread {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

fn to_gimbal_state(p: &GimbalStatePacket, host_time_ns: u64) -> GimbalState {
    GimbalState {
        host_time_ns,
        mcu_time_us: p.mcu_time_us,
        attitude: [p.q_w, p.q_x, p.q_y, p.q_z],
        yaw_rate: p.yaw_rate,
        pitch_rate: p.pitch_rate,
        bullet_speed: p.bullet_speed,
        mode: p.mode,
        enemy_color: p.enemy_color,
        flags: p.flags,
        reserved: 0,
    }
}

fn to_packet(cmd: &AimCommand, now_ns: u64) -> AimCommandPacket {
    AimCommandPacket {
        latency_us: (now_ns.saturating_sub(cmd.stamps.captured_ns) / 1_000).min(u32::MAX as u64)
            as u32,
        yaw: cmd.yaw,
        pitch: cmd.pitch,
        yaw_velocity: cmd.yaw_velocity,
        pitch_velocity: cmd.pitch_velocity,
        fire: cmd.fire,
        target: cmd.target,
        track_state: cmd.track_state,
        reserved: 0,
        distance: cmd.distance,
    }
}

/// A source error as the stage's error: a configuration problem is marked [`ConfigFault`], so
/// the sensor exits with code 2 and the supervisor does not restart it.
fn stage_error(err: SourceError) -> anyhow::Error {
    if err.is_config() {
        anyhow::Error::new(ConfigFault::new(err))
    } else {
        anyhow::Error::new(err)
    }
}

/// Runs the sensor until SIGINT/SIGTERM.
///
/// # Errors
/// The camera source cannot be opened (a missing device or file is a [`ConfigFault`]) or fails
/// for good; the iceoryx2 services cannot be created; the simulated MCU cannot start.
pub fn run(rt: &mut StageRuntime) -> Result<()> {
    let cfg = rt.config.clone();
    let cam = &cfg.camera;
    // Every source delivers frames of the configured size and layout (they refuse another).
    let format = FrameFormat::of_camera(cam);
    let frame_bytes = format.frame_bytes();
    let node = &rt.node;

    let frame_service = services::frame_service(node)?;
    let frames = services::frame_publisher(&frame_service, frame_bytes)?;
    let frame_event = services::wakeup_event(node, names::CAMERA_FRAME)?
        .notifier_builder()
        .create()
        .context("creating the camera/frame notifier")?;
    let meta = services::meta_service(node)?
        .publisher_builder()
        .create()
        .context("creating the camera/meta publisher")?;
    let state = services::state_service(node)?
        .publisher_builder()
        .create()
        .context("creating the mcu/state publisher")?;
    let sent = services::sent_service(node)?
        .publisher_builder()
        .create()
        .context("creating the mcu/sent publisher")?;
    let scores = services::score_service(node)?
        .publisher_builder()
        .create()
        .context("creating the sim/score publisher")?;
    let truths = services::truth_service(node)?
        .publisher_builder()
        .create()
        .context("creating the sim/truth publisher")?;
    let aims = services::aim_service(node)?
        .subscriber_builder()
        .buffer_size(64)
        .create()
        .context("creating the predictor/aim subscriber")?;
    let aim_event = services::wakeup_event(node, names::PREDICTOR_AIM)?
        .listener_builder()
        .create()
        .context("creating the predictor/aim listener")?;

    // The arena: the camera of `camera.source = "sim"`, and the gimbal the simulated MCU drives.
    let arena = Arena::new(&cfg);
    let gimbal = arena.gimbal.clone();
    // Shared with the simulated MCU, so its rune hits show in the rendered frames.
    let world = arena.world.clone();
    let mcu_start_ns = monotonic_ns();
    let start_ns = mcu_start_ns + MCU_HEAD_START_NS;
    // Arena time is measured from the MCU's start, so both threads share one time base.
    let mut camera: Box<dyn FrameSource> = source::open(&cfg, arena, mcu_start_ns, start_ns)
        .map_err(stage_error)
        .with_context(|| format!("opening the camera source {:?}", cfg.camera.source))?;
    anyhow::ensure!(
        camera.format() == format,
        "camera source {:?} delivers {:?}, the frame service is sized for {format:?}",
        cfg.camera.source,
        camera.format()
    );

    let (device, sim_mcu) = if cfg.serial.device == "sim" {
        let (master, slave_path) =
            sim_pty().context("creating the simulated MCU's pseudo-terminal")?;
        let mcu = SimMcu::new(&cfg, gimbal, 0x5EED ^ u64::from(std::process::id()))
            .with_world(world.clone());
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = mpsc::channel();
        let rate = cfg.sim.imu_rate_hz;
        let thread_stop = stop.clone();
        let handle = std::thread::Builder::new()
            .name("sim-mcu".into())
            .spawn(move || {
                run_on_port(master, mcu, mcu_start_ns, rate, thread_stop, Some(tx));
            })
            .context("starting the simulated MCU thread")?;
        tracing::info!("simulated MCU on {slave_path}");
        (
            slave_path,
            Some(SimMcuThread {
                stop,
                handle: Some(handle),
                outcomes: rx,
            }),
        )
    } else {
        (cfg.serial.device.clone(), None)
    };
    let mut link = McuLink::new(&device, &cfg.serial);
    let mut estimator = AttitudeEstimator::new(AttitudeEstimatorConfig::default());
    let imu_delay_ns = (cfg.serial.camera_to_imu_delay_ms * 1e6) as i64;
    let mut last_attitude = [1.0f32, 0.0, 0.0, 0.0];
    let mut bullet_speed = cfg.predictor.bullet_speed_m_s as f32;
    let mut enemy_color = cfg.sim.enemy_color as u8;
    let mut mode = hawkeye_shared::messages::AimMode::Armor as u8;
    let mut warned_no_attitude = false;
    // Frames of the commands sent to the simulated MCU and not yet scored: it takes them in
    // order, one outcome each (a command the MCU drops shifts the rest; bounded).
    let mut unscored: std::collections::VecDeque<u64> = std::collections::VecDeque::new();

    tracing::info!(
        "sensor: {}{}, MCU on {device}",
        camera.describe(),
        if cfg.camera.source == "sim" {
            format!(", scenario {:?}", cfg.sim.scenario)
        } else {
            String::new()
        }
    );

    let mut next_link_ns = 0u64;
    let mut said_ended = false;
    while !rt.stop_requested() {
        let now = monotonic_ns();
        if now >= next_link_ns {
            // The link cycle, every millisecond between frames.
            next_link_ns = now + LINK_CYCLE_NS;
            {
                link.poll(now, |p| {
                    match estimator.on_packet(
                        p.mcu_time_us,
                        [p.q_w, p.q_x, p.q_y, p.q_z],
                        p.yaw_rate,
                        p.pitch_rate,
                        now,
                    ) {
                        Ok(_) => {
                            if p.bullet_speed > 0.0 {
                                bullet_speed = p.bullet_speed;
                            }
                            enemy_color = p.enemy_color;
                            mode = p.mode;
                            let _ = state.send_copy(to_gimbal_state(p, now));
                        }
                        Err(e) => tracing::debug!("IMU sample refused: {e}"),
                    }
                });
                let _ = aim_event.try_wait(|_| {});
                while let Ok(Some(sample)) = aims.receive() {
                    let cmd: AimCommand = *sample.payload();
                    drop(sample);
                    if ![cmd.yaw, cmd.pitch, cmd.yaw_velocity, cmd.pitch_velocity]
                        .iter()
                        .all(|v| v.is_finite())
                    {
                        rt.count(counter::REJECTED, 1);
                        tracing::warn!(
                            "aim command for frame {} has non-finite values; not sent",
                            cmd.frame_seq
                        );
                        continue;
                    }
                    let now = monotonic_ns();
                    if link.send(&to_packet(&cmd, now), now) {
                        if sim_mcu.is_some() {
                            if unscored.len() >= MAX_UNSCORED {
                                unscored.pop_front();
                            }
                            unscored.push_back(cmd.frame_seq);
                        }
                        let mut stamps = cmd.stamps;
                        stamps.sent_ns = monotonic_ns();
                        let _ = sent.send_copy(stamps);
                    }
                }
                if let Some(m) = &sim_mcu {
                    while let Ok(o) = m.outcomes.try_recv() {
                        let frame_seq = unscored.pop_front().unwrap_or(0);
                        let fired = o.shot.map(|s| (s, 1u8));
                        for (s, fired) in std::iter::once((o.score, 0u8)).chain(fired) {
                            let _ = scores.send_copy(AimScore {
                                frame_seq,
                                miss_m: s.miss_m.min(1e3) as f32,
                                on_plate: s.on_plate as u8,
                                had_target: o.had_target as u8,
                                fired,
                                reserved: 0,
                                rune_event: if s.rune {
                                    rune_event::RUNE
                                        | if s.rune_activated {
                                            rune_event::ACTIVATED
                                        } else {
                                            0
                                        }
                                        | if s.rune_reset { rune_event::RESET } else { 0 }
                                } else {
                                    0
                                },
                            });
                        }
                    }
                }
                report_link(rt, &link);
                rt.beat_if_due();
            }
        }
        // Until a frame is ready or the link is due (absolute deadlines: a socket timeout's
        // jiffy granularity would make frames late by milliseconds).
        match camera.wait_ready(next_link_ns).map_err(stage_error)? {
            Readiness::Ready => {}
            Readiness::Pending => continue,
            Readiness::Ended => {
                if !said_ended {
                    tracing::warn!(
                        "sensor: {} has ended; no more frames (camera.video_loop = true replays \
                         it); the MCU link keeps running",
                        camera.describe()
                    );
                    said_ended = true;
                }
                sleep_until_ns(next_link_ns);
                continue;
            }
        }

        let mut sample = match frames.loan_slice_uninit(frame_bytes) {
            Ok(s) => s,
            Err(e) => {
                rt.count(counter::ERRORS, 1);
                tracing::warn!("cannot loan a frame sample: {e}");
                sleep_until_ns(next_link_ns);
                continue;
            }
        };
        let mut buf = FrameBuffer::new(sample.payload_mut());
        let shot = camera.read_into(&mut buf);
        let initialised = buf.is_initialised();
        let shot = match shot {
            Ok(shot) if initialised => shot,
            Ok(_) => anyhow::bail!(
                "camera source {:?} left its frame unwritten",
                cfg.camera.source
            ),
            Err(e @ (SourceError::FrameLayout { .. } | SourceError::NotReady)) => {
                rt.count(counter::REJECTED, 1);
                tracing::warn!("frame dropped: {e}");
                continue;
            }
            Err(e) => return Err(stage_error(e)).context("reading a frame"),
        };
        // SAFETY: the source initialised every byte of the chunk (`FrameBuffer` tracked it:
        // written just now, or by an earlier frame into the same chunk, whose bytes iceoryx2
        // hands back unchanged).
        let sample = unsafe { sample.assume_init() };
        let seq = shot.seq;
        if shot.skipped > 0 {
            rt.count(counter::MISSED_DEADLINES, shot.skipped);
            tracing::warn!("sensor lost {} frame(s) before frame {seq}", shot.skipped);
        }
        let attitude = estimator.attitude_at_capture(shot.captured_ns, imu_delay_ns);
        let mut flags = 0;
        match attitude {
            Some(q) => {
                last_attitude = quat_to_wire(&q);
                flags |= frame_flags::ATTITUDE_VALID;
                warned_no_attitude = false;
            }
            None => {
                rt.count(counter::NO_ATTITUDE, 1);
                if !warned_no_attitude {
                    tracing::warn!(
                        "no IMU attitude for frame {seq}: publishing it marked attitude-invalid"
                    );
                    warned_no_attitude = true;
                }
            }
        }
        let header = FrameHeader {
            seq,
            stamps: StageStamps {
                captured_ns: shot.captured_ns,
                published_ns: monotonic_ns(),
                ..Default::default()
            },
            width: format.width,
            height: format.height,
            stride: format.stride,
            pixel_format: format.pixel_format as u32,
            exposure_us: shot.exposure_us,
            attitude: last_attitude,
            bullet_speed,
            mode,
            enemy_color,
            flags,
            reserved: 0,
        };
        let mut sample = sample;
        *sample.user_header_mut() = header;
        if let Err(e) = sample.send() {
            rt.count(counter::ERRORS, 1);
            tracing::warn!("cannot publish frame {seq}: {e}");
            continue;
        }
        let _ = frame_event.notify();
        let _ = meta.send_copy(header);
        if let Some(mut truth) = camera.truth() {
            truth.frame_seq = seq;
            truth.captured_ns = shot.captured_ns;
            let _ = truths.send_copy(truth);
        }
        rt.count(counter::OUTPUTS, 1);
    }
    drop(sim_mcu);
    tracing::info!("sensor stopping");
    Ok(())
}

fn report_link(rt: &mut StageRuntime, link: &McuLink) {
    let s = link.stats();
    rt.counters[counter::SERIAL_CONNECTED] = s.connected as u64;
    rt.counters[counter::SERIAL_FRAMES_RX] = s.frames_rx;
    rt.counters[counter::SERIAL_FRAMES_TX] = s.frames_tx;
    rt.counters[counter::SERIAL_CRC_ERRORS] = s.crc_errors;
    rt.counters[counter::SERIAL_BYTES_DISCARDED] = s.bytes_discarded;
    rt.counters[counter::SERIAL_REJECTED_VALUES] = s.rejected_values;
    rt.counters[counter::SERIAL_RECONNECTS] = s.reconnects;
}
