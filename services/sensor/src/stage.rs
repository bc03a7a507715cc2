//! The sensor stage: a [`Sensor`] opens the camera ([`crate::source`]), the serial link to the
//! MCU ([`crate::serial`]) and, where configured, the simulated robot ([`crate::simulated`]);
//! then [`run`] repeats two steps until SIGINT/SIGTERM:
//!
//! - the **link cycle**, every millisecond between frames: GimbalState packets are read into the
//!   [`AttitudeEstimator`] and republished on `mcu/state`; aim commands from `predictor/aim` are
//!   written to the MCU and reported on `mcu/sent` (those of `calibrate/aim` instead while a
//!   tool drives the gimbal, [`Takeover`]);
//! - **capture and publish**: a frame is read into a loaned `camera/frame` sample, stamped with
//!   the gimbal attitude at its capture instant, and published (header copy on `camera/meta`).
//!
//! A frame whose capture instant the IMU stream does not reach yet (the MCU's packets are late:
//! a busy host, a USB hiccup) is held for up to [`MAX_ATTITUDE_WAIT_NS`] while the link cycle
//! keeps running, so its attitude is interpolated between two samples instead of extrapolated
//! far past the newest one or lost. Each packet is stamped when it is read (see
//! [`McuLink::poll`]): the clock mapping depends on stamps never earlier than arrival. `mcu/state` is kept although no stage subscribes: it is the
//! gimbal's own record (what a recorder or a tuning view plots), and publishing to no subscriber
//! costs a copy.

use crate::attitude_loss::AttitudeLoss;
use crate::imu::{AttitudeEstimator, AttitudeEstimatorConfig};
use crate::serial::McuLink;
use crate::simulated::{self, Simulated};
use crate::source::{self, FrameBuffer, FrameFormat, FrameSource, Readiness, SourceError};
use crate::takeover::Takeover;
use anyhow::{Context, Result};
use hawkeye_shared::clock::{monotonic_ns, sleep_until_ns};
use hawkeye_shared::frames::quat_to_wire;
use hawkeye_shared::messages::{
    counter, frame_flags, AimCommand, AimMode, FrameHeader, GimbalState, StageStamps,
};
use hawkeye_shared::services::{self, names, Ipc};
use hawkeye_shared::stage::{ConfigFault, StageRuntime};
use hawkeye_shared::wire::{aim_command_packet, GimbalReading};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;

/// Cycle of the MCU link (read GimbalState, write AimCommands), ns.
const LINK_CYCLE_NS: u64 = 1_000_000;

/// Longest a frame is held after its capture instant (as looked up on the IMU timeline) for the
/// IMU stream to reach it, ns. Past it the attitude is extrapolated from the newest sample (up
/// to the history's limit) or the frame goes out marked attitude-invalid.
pub const MAX_ATTITUDE_WAIT_NS: u64 = 10_000_000;

/// How far past the newest IMU sample a frame's attitude may be extrapolated (with the gyro's
/// rates) without holding the frame for more samples, ns: over a couple of milliseconds the
/// extrapolation is as good as an interpolation, and holding every frame for the next sample
/// would add its latency to every aim.
const EXTRAPOLATION_SLACK_NS: u64 = 2_000_000;

/// A stream whose newest sample is this much older than a frame's capture instant has stopped
/// (MCU unplugged or silent): frames are not held for it, ns.
const LIVE_STREAM_NS: u64 = 50_000_000;

/// Poll interval of the link while a frame waits for its attitude, ns.
const ATTITUDE_POLL_NS: u64 = 200_000;

/// A source error as the stage's error: a configuration problem is marked [`ConfigFault`], so
/// the sensor exits with code 2 and the supervisor does not restart it.
fn stage_error(err: SourceError) -> anyhow::Error {
    if err.is_config() {
        anyhow::Error::new(ConfigFault::new(err))
    } else {
        anyhow::Error::new(err)
    }
}

/// The sensor's iceoryx2 ports.
struct Ports {
    frames: Publisher<Ipc, [u8], FrameHeader>,
    frame_event: Notifier<Ipc>,
    meta: Publisher<Ipc, FrameHeader, ()>,
    state: Publisher<Ipc, GimbalState, ()>,
    sent: Publisher<Ipc, StageStamps, ()>,
    aims: Subscriber<Ipc, AimCommand, ()>,
    aim_event: Listener<Ipc>,
    takeover: Subscriber<Ipc, AimCommand, ()>,
}

impl Ports {
    fn open(rt: &StageRuntime, frame_bytes: usize) -> Result<Self> {
        let node = &rt.node;
        let frame_service = services::frame_service(node)?;
        Ok(Ports {
            frames: services::frame_publisher(&frame_service, frame_bytes)?,
            frame_event: services::wakeup_event(node, names::CAMERA_FRAME)?
                .notifier_builder()
                .create()
                .context("creating the camera/frame notifier")?,
            meta: services::meta_service(node)?
                .publisher_builder()
                .create()
                .context("creating the camera/meta publisher")?,
            state: services::state_service(node)?
                .publisher_builder()
                .create()
                .context("creating the mcu/state publisher")?,
            sent: services::sent_service(node)?
                .publisher_builder()
                .create()
                .context("creating the mcu/sent publisher")?,
            aims: services::aim_service(node)?
                .subscriber_builder()
                .buffer_size(64)
                .create()
                .context("creating the predictor/aim subscriber")?,
            aim_event: services::wakeup_event(node, names::PREDICTOR_AIM)?
                .listener_builder()
                .create()
                .context("creating the predictor/aim listener")?,
            takeover: services::calibrate_aim_service(node)?
                .subscriber_builder()
                .buffer_size(16)
                .create()
                .context("creating the calibrate/aim subscriber")?,
        })
    }
}

/// What the MCU last said besides its attitude, carried in every frame header.
struct McuReport {
    bullet_speed: f32,
    enemy_color: u8,
    mode: u8,
    /// The MCU asked to drop the tracks since the last published frame.
    reset_tracker: bool,
}

impl McuReport {
    fn take(&mut self, reading: &GimbalReading) {
        if reading.bullet_speed > 0.0 {
            self.bullet_speed = reading.bullet_speed;
        }
        self.enemy_color = reading.enemy_color;
        self.mode = reading.mode;
        self.reset_tracker |= reading.reset_tracker();
    }
}

/// The sensor stage: camera, MCU link, attitude at capture, and the simulated robot if any.
pub struct Sensor {
    ports: Ports,
    camera: Box<dyn FrameSource>,
    format: FrameFormat,
    link: McuLink,
    estimator: AttitudeEstimator,
    /// `serial.camera_to_imu_delay_ms` in ns.
    imu_delay_ns: i64,
    mcu: McuReport,
    /// The attitude of the last frame that had one (sent, marked invalid, when a frame has none).
    last_attitude: [f32; 4],
    loss: AttitudeLoss,
    sim: Simulated,
    next_link_ns: u64,
    said_ended: bool,
    /// Incomplete camera frames already counted as rejected.
    incomplete_counted: u64,
    /// `serial.max_command_age_ms` in ns.
    max_command_age_ns: u64,
    /// The kind of command refusal last logged (logged again only when it changes).
    refused_logged: Option<u8>,
    /// Whether a tool drives the gimbal (`calibrate/aim`).
    takeover: Takeover,
    /// The sensor's own cost per frame (receipt to publication), ns, since the stage started.
    cost: hdrhistogram::Histogram<u64>,
}

impl Sensor {
    /// Opens the ports, the simulated robot if configured, the camera and the MCU link (which
    /// opens its device at the first cycle and reopens it when lost).
    ///
    /// # Errors
    /// The camera source cannot be opened (a missing device or file, or one the user may not
    /// open, is a [`ConfigFault`]); the MCU serial device exists but the user may not open it
    /// (a [`ConfigFault`]); the
    /// iceoryx2 services cannot be created; the simulated MCU cannot start.
    pub fn open(rt: &StageRuntime) -> Result<Self> {
        let cfg = &rt.config;
        // Every source delivers frames of the configured size and layout (they refuse another).
        let format = FrameFormat::of_camera(&cfg.camera);
        let ports = Ports::open(rt, format.frame_bytes())?;
        let mut sim = Simulated::open(cfg, &rt.node)?;
        let camera = source::open(cfg, sim.take_camera())
            .map_err(stage_error)
            .with_context(|| format!("opening the camera source {:?}", cfg.camera.source))?;
        anyhow::ensure!(
            camera.format() == format,
            "camera source {:?} delivers {:?}, the frame service is sized for {format:?}",
            cfg.camera.source,
            camera.format()
        );
        // The link opens its device later and waits for one that is missing, but one the user
        // may not open will not become openable by waiting: a configuration error now.
        crate::access::check_access(
            "MCU serial device",
            std::path::Path::new(sim.device()),
            crate::access::SERIAL_GROUP,
        )
        .map_err(ConfigFault::new)
        .context("checking the MCU serial device")?;
        let link = McuLink::new(sim.device(), &cfg.serial);
        let scenario = if simulated::camera_is_arena(cfg) {
            format!(", scenario {:?}", cfg.sim.scenario)
        } else {
            String::new()
        };
        tracing::info!(
            "sensor: {}{scenario}, MCU on {}",
            camera.describe(),
            link.device()
        );
        Ok(Sensor {
            ports,
            camera,
            format,
            link,
            estimator: AttitudeEstimator::new(AttitudeEstimatorConfig::default()),
            imu_delay_ns: (cfg.serial.camera_to_imu_delay_ms * 1e6) as i64,
            mcu: McuReport {
                bullet_speed: cfg.predictor.bullet_speed_m_s as f32,
                enemy_color: cfg.sim.enemy_color as u8,
                mode: AimMode::Armor as u8,
                reset_tracker: false,
            },
            last_attitude: [1.0, 0.0, 0.0, 0.0],
            loss: AttitudeLoss::default(),
            sim,
            next_link_ns: 0,
            said_ended: false,
            incomplete_counted: 0,
            max_command_age_ns: (cfg.serial.max_command_age_ms * 1e6) as u64,
            refused_logged: None,
            takeover: Takeover::default(),
            cost: hdrhistogram::Histogram::new_with_bounds(1_000, 10_000_000_000, 3)
                .expect("valid histogram bounds"),
        })
    }

    /// One turn of the loop: the link cycle when it is due, then a frame if one is ready before
    /// the next cycle.
    ///
    /// # Errors
    /// The camera fails for good or leaves a frame unwritten.
    pub fn step(&mut self, rt: &mut StageRuntime) -> Result<()> {
        let now = monotonic_ns();
        if now >= self.next_link_ns {
            self.next_link_ns = now + LINK_CYCLE_NS;
            self.link_cycle(rt, now);
        }
        // Until a frame is ready or the link is due (absolute deadlines: a socket timeout's
        // jiffy granularity would make frames late by milliseconds).
        match self
            .camera
            .wait_ready(self.next_link_ns)
            .map_err(stage_error)?
        {
            Readiness::Ready => self.capture_and_publish(rt),
            Readiness::Pending => Ok(()),
            Readiness::Ended => {
                if !self.said_ended {
                    tracing::warn!(
                        "sensor: {} has ended; no more frames (camera.video_loop = true replays \
                         it); the MCU link keeps running",
                        self.camera.describe()
                    );
                    self.said_ended = true;
                }
                sleep_until_ns(self.next_link_ns);
                Ok(())
            }
        }
    }

    /// The link cycle at host time `now_ns`: MCU packets in, aim commands out, the simulated
    /// MCU's scores, the link counters, the heartbeat.
    pub fn link_cycle(&mut self, rt: &mut StageRuntime, now_ns: u64) {
        self.read_mcu(now_ns);
        self.forward_commands(rt);
        self.sim.publish_scores();
        self.report_link(rt);
        self.report_camera(rt);
        rt.beat_if_due();
    }

    /// Reads what the MCU sent (each packet stamped when its bytes were read).
    fn read_mcu(&mut self, now_ns: u64) {
        let Sensor {
            link,
            estimator,
            mcu,
            ports,
            ..
        } = self;
        link.poll(now_ns, |reading, receipt_ns| {
            match estimator.on_reading(reading, receipt_ns) {
                Ok(_) => {
                    mcu.take(reading);
                    let _ = ports.state.send_copy(reading.to_message(receipt_ns));
                }
                Err(e) => tracing::debug!("IMU sample refused: {e}"),
            }
        });
    }

    /// Writes the aim commands that arrived to the MCU: never a non-finite or a stale one
    /// ([`refusal`]), each refused one counted as rejected. While a tool drives the gimbal
    /// ([`Takeover`]: `calibrate/aim`), its commands go out and the predictor's are dropped.
    fn forward_commands(&mut self, rt: &mut StageRuntime) {
        let _ = self.ports.aim_event.try_wait(|_| {});
        while let Ok(Some(sample)) = self.ports.takeover.receive() {
            let cmd: AimCommand = *sample.payload();
            drop(sample);
            let now = monotonic_ns();
            if self.accepted(rt, &cmd, now) && self.link.send(&aim_command_packet(&cmd, now), now) {
                self.takeover.commanded(now);
            }
        }
        let now = monotonic_ns();
        match self.takeover.changed(now) {
            Some(true) => tracing::warn!(
                "a tool drives the gimbal (calibrate/aim): the predictor's commands are held back \
                 until it stops"
            ),
            Some(false) => tracing::info!("calibrate/aim stopped: the predictor aims again"),
            None => {}
        }
        let held_back = self.takeover.active(now);
        while let Ok(Some(sample)) = self.ports.aims.receive() {
            let cmd: AimCommand = *sample.payload();
            drop(sample);
            let now = monotonic_ns();
            if held_back || !self.accepted(rt, &cmd, now) {
                continue;
            }
            if self.link.send(&aim_command_packet(&cmd, now), now) {
                self.sim.command_sent(cmd.frame_seq);
                let mut stamps = cmd.stamps;
                stamps.sent_ns = monotonic_ns();
                let _ = self.ports.sent.send_copy(stamps);
            }
        }
    }

    /// Whether `cmd` may be written at `now` ([`refusal`]); a refused one is counted as
    /// rejected and its reason logged once per kind.
    fn accepted(&mut self, rt: &mut StageRuntime, cmd: &AimCommand, now: u64) -> bool {
        if let Some(why) = refusal(cmd, now, self.max_command_age_ns) {
            rt.count(counter::REJECTED, 1);
            if self.refused_logged != Some(why.kind()) {
                tracing::warn!(
                    "aim command for frame {} not sent: {why} (further ones are counted as \
                     rejected)",
                    cmd.frame_seq
                );
                self.refused_logged = Some(why.kind());
            }
            return false;
        }
        self.refused_logged = None;
        true
    }

    /// Reads the ready frame into a loaned sample, stamps it with the attitude at its capture
    /// instant and publishes it.
    fn capture_and_publish(&mut self, rt: &mut StageRuntime) -> Result<()> {
        let frame_bytes = self.format.frame_bytes();
        let mut sample = match self.ports.frames.loan_slice_uninit(frame_bytes) {
            Ok(s) => s,
            Err(e) => {
                rt.count(counter::ERRORS, 1);
                tracing::warn!("cannot loan a frame sample: {e}");
                sleep_until_ns(self.next_link_ns);
                return Ok(());
            }
        };
        let mut buf = FrameBuffer::new(sample.payload_mut());
        let shot = self.camera.read_into(&mut buf);
        let initialised = buf.is_initialised();
        let shot = match shot {
            Ok(shot) if initialised => shot,
            Ok(_) => anyhow::bail!(
                "camera source {:?} left its frame unwritten",
                rt.config.camera.source
            ),
            Err(e @ (SourceError::FrameLayout { .. } | SourceError::NotReady)) => {
                rt.count(counter::REJECTED, 1);
                tracing::warn!("frame dropped: {e}");
                return Ok(());
            }
            Err(e) => return Err(stage_error(e)).context("reading a frame"),
        };
        // SAFETY: the source initialised every byte of the chunk (`FrameBuffer` tracked it:
        // written just now, or by an earlier frame into the same chunk, whose bytes iceoryx2
        // hands back unchanged).
        let mut sample = unsafe { sample.assume_init() };
        let seq = shot.seq;
        if shot.skipped > 0 {
            rt.count(counter::MISSED_DEADLINES, shot.skipped);
            tracing::warn!("sensor lost {} frame(s) before frame {seq}", shot.skipped);
        }
        let mut flags = 0;
        if self.attitude_at_capture(rt, shot.captured_ns) {
            flags |= frame_flags::ATTITUDE_VALID;
        } else if self.loss.record(shot.captured_ns, false) {
            tracing::warn!(
                "no IMU attitude for frame {seq}: publishing it marked attitude-invalid (the \
                 MCU's GimbalState stream does not reach its capture instant; check the serial \
                 link)"
            );
        }
        if std::mem::take(&mut self.mcu.reset_tracker) {
            flags |= frame_flags::RESET_TRACKER;
        }
        rt.counters[counter::NO_ATTITUDE] = self.loss.frames();
        rt.counters[counter::NO_ATTITUDE_LONGEST_MS] = self.loss.longest_ms();
        let header = FrameHeader {
            seq,
            stamps: StageStamps {
                captured_ns: shot.captured_ns,
                published_ns: monotonic_ns(),
                ..Default::default()
            },
            width: self.format.width,
            height: self.format.height,
            stride: self.format.stride,
            pixel_format: self.format.pixel_format as u32,
            exposure_us: shot.exposure_us,
            attitude: self.last_attitude,
            bullet_speed: self.mcu.bullet_speed,
            mode: self.mcu.mode,
            enemy_color: self.mcu.enemy_color,
            flags,
            reserved: 0,
        };
        *sample.user_header_mut() = header;
        if let Err(e) = sample.send() {
            rt.count(counter::ERRORS, 1);
            tracing::warn!("cannot publish frame {seq}: {e}");
            return Ok(());
        }
        let _ = self.ports.frame_event.notify();
        self.record_cost(rt, shot.received_ns);
        let _ = self.ports.meta.send_copy(header);
        self.sim
            .publish_truth(self.camera.as_ref(), seq, shot.captured_ns);
        rt.count(counter::OUTPUTS, 1);
        Ok(())
    }

    /// The frame received at `received_ns` is published: its cost into the histogram and the
    /// counters (`hawkeye status`: `camera.receipt_to_publish_us`; `bench pipeline`:
    /// `hops_us.sensor`).
    fn record_cost(&mut self, rt: &mut StageRuntime, received_ns: u64) {
        if received_ns == 0 {
            return;
        }
        let cost = monotonic_ns()
            .saturating_sub(received_ns)
            .clamp(1_000, 10_000_000_000);
        let _ = self.cost.record(cost);
        // The quantiles walk the histogram: every 16th frame keeps that off the frame path.
        if self.cost.len() % 16 == 1 {
            rt.counters[counter::SENSOR_COST_P50_NS] = self.cost.value_at_quantile(0.5);
            rt.counters[counter::SENSOR_COST_P99_NS] = self.cost.value_at_quantile(0.99);
            rt.counters[counter::SENSOR_COST_MAX_NS] = self.cost.max();
        }
    }

    /// Looks up the attitude at `captured_ns` into `last_attitude`; false when there is none.
    /// While the IMU stream is live but its newest sample is more than
    /// [`EXTRAPOLATION_SLACK_NS`] before the capture instant, the link cycle runs until the
    /// samples arrive or [`MAX_ATTITUDE_WAIT_NS`] has passed.
    fn attitude_at_capture(&mut self, rt: &mut StageRuntime, captured_ns: u64) -> bool {
        let delay = self.imu_delay_ns;
        let query_ns = captured_ns.saturating_add_signed(delay);
        let give_up_ns = query_ns + MAX_ATTITUDE_WAIT_NS;
        let mut waited = false;
        loop {
            let now = monotonic_ns();
            if !hold_for_imu(self.estimator.newest_host_ns(), query_ns, now) {
                break;
            }
            waited = true;
            sleep_until_ns((now + ATTITUDE_POLL_NS).min(give_up_ns));
            let now = monotonic_ns();
            if now >= self.next_link_ns {
                self.next_link_ns = now + LINK_CYCLE_NS;
            }
            self.link_cycle(rt, now);
        }
        if waited {
            rt.count(counter::ATTITUDE_WAITED, 1);
        }
        match self.estimator.attitude_at_capture(captured_ns, delay) {
            Some(q) => {
                self.last_attitude = quat_to_wire(&q);
                self.loss.record(captured_ns, true);
                true
            }
            None => false,
        }
    }

    /// The camera's health into the counters: connected, and its incomplete frames as rejected
    /// inputs.
    fn report_camera(&mut self, rt: &mut StageRuntime) {
        let h = self.camera.health();
        rt.counters[counter::CAMERA_CONNECTED] = u64::from(h.connected);
        if h.incomplete > self.incomplete_counted {
            rt.count(counter::REJECTED, h.incomplete - self.incomplete_counted);
            self.incomplete_counted = h.incomplete;
        }
    }

    fn report_link(&self, rt: &mut StageRuntime) {
        let s = self.link.stats();
        rt.counters[counter::SERIAL_CONNECTED] = s.connected as u64;
        rt.counters[counter::SERIAL_FRAMES_RX] = s.frames_rx;
        rt.counters[counter::SERIAL_FRAMES_TX] = s.frames_tx;
        rt.counters[counter::SERIAL_CRC_ERRORS] = s.crc_errors;
        rt.counters[counter::SERIAL_BYTES_DISCARDED] = s.bytes_discarded;
        rt.counters[counter::SERIAL_REJECTED_VALUES] = s.rejected_values;
        rt.counters[counter::SERIAL_RECONNECTS] = s.reconnects;
    }
}

/// Why an aim command is not written to the MCU.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum CommandRefusal {
    /// A yaw, pitch or rate is NaN or infinite.
    #[error("it has non-finite values")]
    NonFinite,
    /// It was computed longer ago than `serial.max_command_age_ms` (the sensor stalled, or the
    /// command waited while the link was down): the gimbal would be told a stale aim.
    #[error("it is stale: computed {age_ms:.1} ms ago, more than serial.max_command_age_ms")]
    Stale {
        /// From the predictor's end stamp to now, ms.
        age_ms: f64,
    },
}

impl CommandRefusal {
    /// 0 non-finite, 1 stale: which kind was last logged.
    fn kind(&self) -> u8 {
        match self {
            CommandRefusal::NonFinite => 0,
            CommandRefusal::Stale { .. } => 1,
        }
    }
}

/// Why `cmd` must not be written to the MCU at host time `now_ns` (CLOCK_MONOTONIC), if it must
/// not: a non-finite value, or computed (its `stamps.predictor_end_ns`, 0 counting as never)
/// more than `max_age_ns` ago.
pub fn refusal(cmd: &AimCommand, now_ns: u64, max_age_ns: u64) -> Option<CommandRefusal> {
    if ![cmd.yaw, cmd.pitch, cmd.yaw_velocity, cmd.pitch_velocity]
        .iter()
        .all(|v| v.is_finite())
    {
        return Some(CommandRefusal::NonFinite);
    }
    let age_ns = now_ns.saturating_sub(cmd.stamps.predictor_end_ns);
    if cmd.stamps.predictor_end_ns == 0 || age_ns > max_age_ns {
        return Some(CommandRefusal::Stale {
            age_ms: age_ns as f64 * 1e-6,
        });
    }
    None
}

/// Whether a frame looked up at host instant `query_ns` (its capture plus the camera-to-IMU
/// delay) should wait at `now_ns` for more IMU samples, given the host time of the newest one:
/// yes while the stream is live (newest within [`LIVE_STREAM_NS`]) but more than
/// [`EXTRAPOLATION_SLACK_NS`] short of the instant, and [`MAX_ATTITUDE_WAIT_NS`] has not passed.
fn hold_for_imu(newest_host_ns: Option<u64>, query_ns: u64, now_ns: u64) -> bool {
    let Some(newest) = newest_host_ns else {
        return false;
    };
    let reached = newest + EXTRAPOLATION_SLACK_NS >= query_ns;
    let stopped = newest + LIVE_STREAM_NS < query_ns;
    !reached && !stopped && now_ns < query_ns + MAX_ATTITUDE_WAIT_NS
}

/// Runs the sensor until SIGINT/SIGTERM.
///
/// # Errors
/// What [`Sensor::open`] and [`Sensor::step`] return.
pub fn run(rt: &mut StageRuntime) -> Result<()> {
    let mut sensor = Sensor::open(rt)?;
    rt.reserve_shared_memory()?;
    while !rt.stop_requested() {
        sensor.step(rt)?;
    }
    drop(sensor);
    tracing::info!("sensor stopping");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_stale_or_non_finite_command_is_refused_and_a_fresh_one_is_sent() {
        let max = 100 * MS;
        let now = 10_000 * MS;
        let mut cmd = AimCommand {
            fire: 1,
            ..Default::default()
        };
        cmd.stamps.predictor_end_ns = now - 2 * MS;
        assert_eq!(refusal(&cmd, now, max), None);
        // Computed before the sensor stalled (or while the link was down): not sent.
        cmd.stamps.predictor_end_ns = now - 101 * MS;
        assert!(matches!(
            refusal(&cmd, now, max),
            Some(CommandRefusal::Stale { age_ms }) if (age_ms - 101.0).abs() < 1e-6
        ));
        // A command with no predictor stamp has no known age: refused.
        cmd.stamps.predictor_end_ns = 0;
        assert!(matches!(
            refusal(&cmd, now, max),
            Some(CommandRefusal::Stale { .. })
        ));
        cmd.stamps.predictor_end_ns = now;
        cmd.pitch_velocity = f32::NAN;
        assert_eq!(refusal(&cmd, now, max), Some(CommandRefusal::NonFinite));
    }

    #[test]
    fn a_frame_waits_only_for_a_live_stream_that_has_not_reached_it_and_not_for_ever() {
        let query = 1_000 * MS;
        // Samples up to 1 ms before the capture: extrapolated at once, no wait.
        assert!(!hold_for_imu(Some(query - MS), query, query + MS));
        // 5 ms short (late samples on a busy host): wait...
        assert!(hold_for_imu(Some(query - 5 * MS), query, query + MS));
        // ...but not past the bound.
        assert!(!hold_for_imu(
            Some(query - 5 * MS),
            query,
            query + MAX_ATTITUDE_WAIT_NS
        ));
        // A stream that stopped (MCU unplugged) or never started: no wait.
        assert!(!hold_for_imu(Some(query - 200 * MS), query, query + MS));
        assert!(!hold_for_imu(None, query, query + MS));
    }
}
