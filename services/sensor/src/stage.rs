//! The sensor stage loop with the simulated arena as camera and MCU.

use crate::pacing::{FrameClock, Tick};
use anyhow::{Context, Result};
use hawkeye_shared::clock::{monotonic_ns, sleep_until_ns};
use hawkeye_shared::frames::{quat_to_wire, yaw_pitch_of};
use hawkeye_shared::messages::{
    counter, track_state, AimCommand, AimMode, AimScore, FrameHeader, GimbalState, PixelFormat,
    StageStamps,
};
use hawkeye_shared::services::{self, names};
use hawkeye_shared::stage::StageRuntime;
use hawkeye_sim::Arena;

/// Cycle of the simulated MCU link (gimbal state out, aim commands in), ns.
const MCU_CYCLE_NS: u64 = 1_000_000;

fn gimbal_state(
    arena: &Arena,
    host_time_ns: u64,
    t: f64,
    bullet_speed: f64,
    cfg: &hawkeye_shared::Config,
) -> GimbalState {
    GimbalState {
        host_time_ns,
        mcu_time_us: (t * 1e6) as u32,
        attitude: quat_to_wire(&arena.gimbal.attitude()),
        yaw_rate: arena.gimbal.yaw_rate as f32,
        pitch_rate: arena.gimbal.pitch_rate as f32,
        bullet_speed: bullet_speed as f32,
        mode: AimMode::Armor as u8,
        enemy_color: cfg.sim.enemy_color as u8,
        flags: 0,
        reserved: 0,
    }
}

/// Runs the sensor until SIGINT/SIGTERM.
pub fn run(rt: &mut StageRuntime) -> Result<()> {
    let cfg = rt.config.clone();
    let cam = &cfg.camera;
    let stride = cam.width as usize * 3;
    let frame_bytes = stride * cam.height as usize;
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
    let scores = services::score_service(node)?
        .publisher_builder()
        .create()
        .context("creating the sim/score publisher")?;
    let aims = services::aim_service(node)?
        .subscriber_builder()
        .buffer_size(64)
        .create()
        .context("creating the predictor/aim subscriber")?;
    let aim_event = services::wakeup_event(node, names::PREDICTOR_AIM)?
        .listener_builder()
        .create()
        .context("creating the predictor/aim listener")?;

    let mut arena = Arena::new(&cfg);
    let start_ns = monotonic_ns() + 5_000_000;
    let mut clock = FrameClock::new(start_ns, cam.fps);
    let mut next_state_ns = start_ns;
    let to_s = |ns: u64| ns.saturating_sub(start_ns) as f64 * 1e-9;
    let fire_delay_s = cfg.sim.fire_delay_ms * 1e-3;
    let bullet_speed = cfg.sim.bullet_speed_m_s;
    tracing::info!(
        "sensor: simulated arena, {}x{} at {} fps, scenario {:?}",
        cam.width,
        cam.height,
        cam.fps,
        cfg.sim.scenario
    );

    while !rt.stop_requested() {
        rt.beat_if_due();
        let (seq, deadline_ns, skipped) = match clock.poll(monotonic_ns()) {
            Tick::WaitUntil(due) => {
                // The simulated MCU link runs a 1 kHz cycle: sleep on absolute deadlines (never
                // on a socket timeout, whose jiffy granularity would make frames late by
                // milliseconds), then take the aim commands that arrived and report the gimbal.
                let now = monotonic_ns();
                let wake = due.min(now + MCU_CYCLE_NS);
                sleep_until_ns(wake);
                let _ = aim_event.try_wait(|_| {});
                let now = monotonic_ns();
                if now >= next_state_ns {
                    // Keep the 1 kHz grid; after a stall, resume from now instead of bursting.
                    next_state_ns = (next_state_ns + MCU_CYCLE_NS).max(now);
                    let now_t = to_s(monotonic_ns());
                    arena.advance_to(now_t);
                    let _ = state.send_copy(gimbal_state(
                        &arena,
                        monotonic_ns(),
                        now_t,
                        bullet_speed,
                        &cfg,
                    ));
                }
                while let Ok(Some(sample)) = aims.receive() {
                    let cmd: AimCommand = *sample.payload();
                    drop(sample);
                    let now_t = to_s(monotonic_ns());
                    if ![cmd.yaw, cmd.pitch, cmd.yaw_velocity, cmd.pitch_velocity]
                        .iter()
                        .all(|v| v.is_finite())
                    {
                        rt.count(counter::REJECTED, 1);
                        tracing::warn!(
                            "aim command for frame {} has non-finite values; ignored",
                            cmd.frame_seq
                        );
                        continue;
                    }
                    arena.advance_to(now_t);
                    arena.gimbal.command(
                        cmd.yaw as f64,
                        cmd.pitch as f64,
                        cmd.yaw_velocity as f64,
                        cmd.pitch_velocity as f64,
                    );
                    let had_target = cmd.track_state != track_state::LOST;
                    let s = if had_target {
                        arena.score(
                            now_t + fire_delay_s,
                            cmd.yaw as f64,
                            cmd.pitch as f64,
                            bullet_speed,
                        )
                    } else {
                        let (yaw, pitch) = yaw_pitch_of(&arena.gimbal.attitude());
                        arena.score(now_t + fire_delay_s, yaw, pitch, bullet_speed)
                    };
                    let _ = scores.send_copy(AimScore {
                        frame_seq: cmd.frame_seq,
                        miss_m: s.miss_m.min(1e3) as f32,
                        on_plate: s.on_plate as u8,
                        had_target: had_target as u8,
                        reserved: [0; 2],
                    });
                }
                continue;
            }
            Tick::Frame {
                seq,
                deadline_ns,
                skipped,
            } => (seq, deadline_ns, skipped),
        };
        if skipped > 0 {
            rt.count(counter::MISSED_DEADLINES, skipped);
            tracing::warn!("sensor missed {skipped} frame deadline(s) before frame {seq}");
        }
        let t = to_s(deadline_ns);
        arena.advance_to(t);
        let attitude = quat_to_wire(&arena.gimbal.attitude());

        let mut sample = match frames.loan_slice_uninit(frame_bytes) {
            Ok(s) => s,
            Err(e) => {
                rt.count(counter::ERRORS, 1);
                tracing::warn!("cannot loan a frame sample: {e}");
                continue;
            }
        };
        let addr = sample.payload_mut().as_ptr() as usize;
        if !arena.renderer.knows(addr) {
            for b in sample.payload_mut().iter_mut() {
                b.write(cfg.sim.background);
            }
        }
        // SAFETY: every byte of this chunk is initialised: either just now (a chunk the renderer
        // has not seen), or by an earlier render into the same chunk, whose bytes iceoryx2 hands
        // back unchanged (the renderer tracks chunks by address and only repaints what changed).
        let mut sample = unsafe { sample.assume_init() };
        arena.render(t, sample.payload_mut(), stride);
        let header = FrameHeader {
            seq,
            stamps: StageStamps {
                captured_ns: deadline_ns,
                published_ns: monotonic_ns(),
                ..Default::default()
            },
            width: cam.width,
            height: cam.height,
            stride: stride as u32,
            pixel_format: PixelFormat::Bgr8 as u32,
            exposure_us: cam.exposure_us as f32,
            attitude,
            bullet_speed: bullet_speed as f32,
            mode: AimMode::Armor as u8,
            enemy_color: cfg.sim.enemy_color as u8,
            reserved: [0; 2],
        };
        *sample.user_header_mut() = header;
        if let Err(e) = sample.send() {
            rt.count(counter::ERRORS, 1);
            tracing::warn!("cannot publish frame {seq}: {e}");
            continue;
        }
        let _ = frame_event.notify();
        let _ = meta.send_copy(header);
        rt.count(counter::OUTPUTS, 1);
    }
    tracing::info!("sensor stopping");
    Ok(())
}
