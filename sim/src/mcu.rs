//! The simulated gimbal MCU: speaks hawkeye's serial protocol (`docs/protocol.md`) exactly as a
//! robot's MCU does. It reports the gimbal attitude with IMU noise on its own drifting clock,
//! moves the gimbal by the AimCommands it receives, and scores each command by flying a
//! projectile with it.

use crate::gimbal::SimGimbal;
use crate::score::{score_shot, Ballistics, ShotScore};
use crate::world::World;
use hawkeye_shared::config::RuneMode;
use hawkeye_shared::frames::{attitude_from_yaw_pitch, quat_to_wire};
use hawkeye_shared::messages::{track_state, AimMode};
use hawkeye_shared::protocol::{Frame, FrameParser, GimbalStatePacket};
use hawkeye_shared::rng::SplitMix64;
use hawkeye_shared::Config;
use nalgebra::{UnitQuaternion, Vector3};
use std::io::{ErrorKind, Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::sync::{Arc, Mutex};

/// Counters of the simulated MCU.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct McuStats {
    /// GimbalState frames written.
    pub frames_tx: u64,
    /// GimbalState frames dropped because the host side did not read (buffer full).
    pub frames_dropped: u64,
    /// AimCommand frames received.
    pub commands_rx: u64,
    /// Frames the MCU's parser rejected.
    pub parse_errors: u64,
}

/// The outcome of one received aim command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandOutcome {
    /// Score of a virtual projectile flown exactly along the command (nominal speed, no
    /// dispersion): how good the aim itself was.
    pub score: ShotScore,
    /// Whether the command carried a target.
    pub had_target: bool,
    /// The projectile really fired because of this command (fire = 1 and the shooter ready):
    /// the barrel's actual direction, speed spread and dispersion.
    pub shot: Option<ShotScore>,
}

/// The simulated MCU's state.
pub struct SimMcu {
    gimbal: Arc<Mutex<SimGimbal>>,
    world: World,
    bias_yaw_rad: f64,
    bias_pitch_rad: f64,
    yaw_drift_rad_s: f64,
    mode: u8,
    parser: FrameParser,
    tx_seq: u8,
    boot_offset_us: u64,
    drift: f64,
    noise_rad: f64,
    rng: SplitMix64,
    nominal_speed: f64,
    bullet_speed: f64,
    speed_sd: f64,
    dispersion_rad: f64,
    fire_interval_s: f64,
    next_fire_t: f64,
    fire_delay_s: f64,
    physics: Ballistics,
    enemy_color: u8,
    /// Counters.
    pub stats: McuStats,
}

impl SimMcu {
    /// An MCU driving `gimbal` in the configured arena; `seed` makes the noise repeatable.
    pub fn new(cfg: &Config, gimbal: Arc<Mutex<SimGimbal>>, seed: u64) -> Self {
        let mut rng = SplitMix64(seed);
        SimMcu {
            gimbal,
            world: World::new(&cfg.sim),
            bias_yaw_rad: cfg.sim.imu_bias_deg[0].to_radians(),
            bias_pitch_rad: cfg.sim.imu_bias_deg[1].to_radians(),
            yaw_drift_rad_s: cfg.sim.imu_yaw_drift_deg_s.to_radians(),
            mode: match cfg.sim.rune {
                RuneMode::None => AimMode::Armor,
                RuneMode::Small => AimMode::SmallRune,
                RuneMode::Big => AimMode::BigRune,
            } as u8,
            parser: FrameParser::new(),
            tx_seq: 0,
            // The MCU booted some time before the arena started.
            boot_offset_us: 1_000_000 + rng.below(100_000_000),
            drift: cfg.sim.mcu_clock_drift_ppm * 1e-6,
            noise_rad: cfg.sim.imu_noise_deg.to_radians(),
            rng,
            nominal_speed: cfg.sim.muzzle_speed_m_s(),
            // No shot yet: the MCU reports 0 until the first one.
            bullet_speed: 0.0,
            speed_sd: cfg.sim.bullet_speed_sd_m_s,
            dispersion_rad: cfg.sim.dispersion_mrad * 1e-3,
            fire_interval_s: 1.0 / cfg.sim.fire_rate_hz.max(0.1),
            next_fire_t: 0.0,
            fire_delay_s: cfg.sim.fire_delay_ms * 1e-3,
            physics: Ballistics {
                g: cfg.predictor.gravity_m_s2,
                drag_k: cfg.sim.drag_k(),
            },
            enemy_color: cfg.sim.enemy_color as u8,
            stats: McuStats::default(),
        }
    }

    /// Shares `world` (in hawkeye: the arena's, so rune hits show in the rendered frames)
    /// instead of the MCU's own copy of the configured world.
    pub fn with_world(mut self, world: World) -> Self {
        self.world = world;
        self
    }

    fn gimbal(&self) -> std::sync::MutexGuard<'_, SimGimbal> {
        self.gimbal.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// MCU clock (µs, wrapping like the wire field) at arena time `t` seconds.
    pub fn mcu_time_us(&self, t: f64) -> u32 {
        (self.boot_offset_us as f64 + t * (1.0 + self.drift) * 1e6) as u64 as u32
    }

    /// IMU bias at arena time `t`: (yaw, pitch) radians the reported attitude is off by.
    pub fn imu_bias(&self, t: f64) -> (f64, f64) {
        (
            self.bias_yaw_rad + self.yaw_drift_rad_s * t,
            self.bias_pitch_rad,
        )
    }

    /// Appends the GimbalState frame for arena time `t` (the gimbal advanced to `t`). The
    /// attitude carries the IMU's bias and noise.
    pub fn state_frame(&mut self, t: f64, out: &mut Vec<u8>) {
        let (by, bp) = self.imu_bias(t);
        let (attitude, yaw_rate, pitch_rate) = {
            let mut g = self.gimbal();
            g.advance_to(t);
            // The gimbal may already be past `t` (a command taken when it was read, a frame
            // rendered): the sample is of `t`, from the trajectory the gimbal kept.
            let (yaw, pitch, yaw_rate, pitch_rate) = g.state_at(t);
            (
                attitude_from_yaw_pitch(yaw + by, pitch + bp),
                yaw_rate + self.yaw_drift_rad_s,
                pitch_rate,
            )
        };
        let noise = Vector3::new(
            self.rng.gaussian(),
            self.rng.gaussian(),
            self.rng.gaussian(),
        ) * self.noise_rad;
        let measured = attitude * UnitQuaternion::from_scaled_axis(noise);
        let [q_w, q_x, q_y, q_z] = quat_to_wire(&measured);
        let packet = GimbalStatePacket {
            mcu_time_us: self.mcu_time_us(t),
            q_w,
            q_x,
            q_y,
            q_z,
            yaw_rate: yaw_rate as f32,
            pitch_rate: pitch_rate as f32,
            bullet_speed: self.bullet_speed as f32,
            mode: self.mode,
            enemy_color: self.enemy_color,
            flags: 0,
            reserved: 0,
        };
        packet.encode_into(self.tx_seq, out);
        self.tx_seq = self.tx_seq.wrapping_add(1);
    }

    /// Takes bytes from the host at arena time `t`: every complete AimCommand moves the gimbal
    /// and is scored.
    pub fn receive(&mut self, bytes: &[u8], t: f64) -> Vec<CommandOutcome> {
        let before = self.parser.stats().crc8_errors + self.parser.stats().crc16_errors;
        self.parser.push(bytes);
        let mut outcomes = Vec::new();
        while let Some(frame) = self.parser.next_frame() {
            let Frame::AimCommand { packet: c, .. } = frame else {
                continue;
            };
            self.stats.commands_rx += 1;
            let vals = [c.yaw, c.pitch, c.yaw_velocity, c.pitch_velocity];
            if !vals.iter().all(|v| v.is_finite()) {
                continue;
            }
            // The MCU servos on its (biased) IMU: the commanded angles are in that frame.
            let (by, bp) = self.imu_bias(t);
            let (cmd_yaw, cmd_pitch) = (c.yaw as f64 - by, c.pitch as f64 - bp);
            let (yaw, pitch) = {
                let mut g = self.gimbal();
                g.advance_to(t);
                g.command(
                    cmd_yaw,
                    cmd_pitch,
                    c.yaw_velocity as f64,
                    c.pitch_velocity as f64,
                );
                hawkeye_shared::frames::yaw_pitch_of(&g.attitude())
            };
            let had_target = c.track_state != track_state::LOST;
            let (sy, sp) = if had_target {
                (cmd_yaw, cmd_pitch)
            } else {
                (yaw, pitch)
            };
            let t_fire = t + self.fire_delay_s;
            let score = score_shot(
                &self.world,
                t_fire,
                sy,
                sp,
                self.nominal_speed,
                &self.physics,
                false,
            );
            let shot = (c.fire == 1 && t >= self.next_fire_t).then(|| {
                self.next_fire_t = t + self.fire_interval_s;
                self.bullet_speed = self.nominal_speed + self.speed_sd * self.rng.gaussian();
                let dy = self.dispersion_rad * self.rng.gaussian();
                let dp = self.dispersion_rad * self.rng.gaussian();
                score_shot(
                    &self.world,
                    t_fire,
                    yaw + dy,
                    pitch + dp,
                    self.bullet_speed,
                    &self.physics,
                    true,
                )
            });
            outcomes.push(CommandOutcome {
                score,
                had_target,
                shot,
            });
        }
        let after = self.parser.stats().crc8_errors + self.parser.stats().crc16_errors;
        self.stats.parse_errors += after - before;
        outcomes
    }
}

/// Runs the MCU on a serial port (in hawkeye: the master side of a pseudo-terminal) until `stop`
/// is set: a GimbalState every `1 / imu_rate_hz` on absolute deadlines, AimCommands read in
/// between. Arena time is CLOCK_MONOTONIC since `start_ns`. Outcomes of commands go to `outcomes`.
pub fn run_on_port<P: Read + Write>(
    mut port: P,
    mut mcu: SimMcu,
    start_ns: u64,
    imu_rate_hz: f64,
    stop: Arc<AtomicBool>,
    outcomes: Option<Sender<CommandOutcome>>,
) -> McuStats {
    use hawkeye_shared::clock::{monotonic_ns, sleep_until_ns};
    let period = (1e9 / imu_rate_hz.max(1.0)) as u64;
    let mut next = start_ns.max(monotonic_ns());
    let mut buf = [0u8; 1024];
    let mut out = Vec::with_capacity(64);
    while !stop.load(Ordering::Relaxed) {
        sleep_until_ns(next);
        // An MCU samples its IMU on a hardware timer: the packet describes the scheduled
        // instant, however late this thread woke to send it.
        let t = next.saturating_sub(start_ns) as f64 * 1e-9;
        next += period;
        let now = monotonic_ns();
        if now > next + 10 * period {
            next = now;
        }
        // Commands are taken at the instant their bytes were read (after the read returns: a
        // clock read before it would date commands that arrived while the thread was held up
        // before their arrival).
        let read_at = || monotonic_ns().saturating_sub(start_ns) as f64 * 1e-9;
        tick(
            &mut port,
            &mut mcu,
            t,
            read_at,
            &mut buf,
            &mut out,
            outcomes.as_ref(),
        );
    }
    mcu.stats
}

/// One tick of [`run_on_port`]: the IMU sample of the scheduled instant `t` (arena seconds) is
/// sent, then the bytes the host wrote are read and their commands taken at `read_at()` (arena
/// seconds, asked after each read returns), the instant they are read (never before `t`). A thread that wakes late (a loaded host) thus
/// neither moves the gimbal nor fires earlier than the commands arrived: a real MCU handles a
/// command when its bytes come in, and taking them at the scheduled instant instead fired up to
/// ten periods early, a miss on a fast-spinning plate.
fn tick<P: Read + Write>(
    port: &mut P,
    mcu: &mut SimMcu,
    t: f64,
    read_at: impl Fn() -> f64,
    buf: &mut [u8],
    out: &mut Vec<u8>,
    outcomes: Option<&Sender<CommandOutcome>>,
) {
    out.clear();
    mcu.state_frame(t, out);
    match port.write(out) {
        Ok(n) if n == out.len() => mcu.stats.frames_tx += 1,
        _ => mcu.stats.frames_dropped += 1,
    }
    loop {
        match port.read(buf) {
            Ok(0) => break,
            Ok(n) => {
                for o in mcu.receive(&buf[..n], read_at().max(t)) {
                    if let Some(tx) = outcomes {
                        let _ = tx.send(o);
                    }
                }
            }
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                ) =>
            {
                break
            }
            // The host closed its side (EIO on a pty master): keep ticking, it may reopen.
            Err(_) => break,
        }
    }
}

/// A pseudo-terminal pair for the simulated MCU: the master for the MCU, and the slave's path
/// for the link to open like any serial device.
pub fn sim_pty() -> serialport::Result<(serialport::TTYPort, String)> {
    use serialport::{SerialPort, TTYPort};
    use std::time::Duration;
    let (mut master, slave) = TTYPort::pair()?;
    master.set_timeout(Duration::ZERO)?;
    // Processes started later (a supervisor's stages) must not inherit the master: while any
    // of them holds it, closing it here would not hang the line up, and a pulled cable could
    // never be simulated.
    use std::os::fd::AsRawFd;
    nix::fcntl::fcntl(
        master.as_raw_fd(),
        nix::fcntl::FcntlArg::F_SETFD(nix::fcntl::FdFlag::FD_CLOEXEC),
    )
    .map_err(|e| {
        serialport::Error::new(
            serialport::ErrorKind::Io(std::io::ErrorKind::Other),
            e.to_string(),
        )
    })?;
    let name = slave.name().ok_or_else(|| {
        serialport::Error::new(
            serialport::ErrorKind::Unknown,
            "pseudo-terminal without a name",
        )
    })?;
    drop(slave);
    Ok((master, name))
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::protocol::AimCommandPacket;

    #[test]
    fn the_pty_master_is_not_inherited_by_children() {
        use std::os::fd::AsRawFd;
        let (master, _) = sim_pty().unwrap();
        let flags = nix::fcntl::fcntl(master.as_raw_fd(), nix::fcntl::FcntlArg::F_GETFD).unwrap();
        assert!(
            nix::fcntl::FdFlag::from_bits_truncate(flags).contains(nix::fcntl::FdFlag::FD_CLOEXEC)
        );
    }

    fn mcu() -> (SimMcu, Arc<Mutex<SimGimbal>>) {
        let cfg = Config::default();
        let g = Arc::new(Mutex::new(SimGimbal::new(0.0, 0.0, 0.02, 12.0)));
        (SimMcu::new(&cfg, g.clone(), 1), g)
    }

    #[test]
    fn state_frames_parse_back_with_a_unit_quaternion_and_advancing_clock() {
        let (mut m, _) = mcu();
        let mut bytes = Vec::new();
        m.state_frame(0.0, &mut bytes);
        m.state_frame(0.001, &mut bytes);
        let mut p = FrameParser::new();
        p.push(&bytes);
        let frames: Vec<_> = p.frames().collect();
        assert_eq!(frames.len(), 2);
        let times: Vec<u32> = frames
            .iter()
            .map(|f| match f {
                Frame::GimbalState { packet, .. } => {
                    let n = (packet.q_w.powi(2)
                        + packet.q_x.powi(2)
                        + packet.q_y.powi(2)
                        + packet.q_z.powi(2))
                    .sqrt();
                    assert!((n - 1.0).abs() < 1e-5);
                    packet.mcu_time_us
                }
                other => panic!("{other:?}"),
            })
            .collect();
        let dt = times[1].wrapping_sub(times[0]);
        assert!((1000..=1001).contains(&dt), "{dt}");
    }

    /// A port that yields `input` once, then would block, and keeps what is written.
    struct Port {
        input: Vec<u8>,
        written: Vec<u8>,
    }

    impl Read for Port {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            if self.input.is_empty() {
                return Err(ErrorKind::WouldBlock.into());
            }
            let n = self.input.len().min(buf.len());
            buf[..n].copy_from_slice(&self.input[..n]);
            self.input.drain(..n);
            Ok(n)
        }
    }

    impl Write for Port {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.written.extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_late_tick_takes_commands_when_they_are_read_and_samples_its_own_instant() {
        let (mut m, g) = mcu();
        let cmd = AimCommandPacket {
            yaw: 0.2,
            fire: 1,
            track_state: track_state::TRACKING,
            ..AimCommandPacket::default()
        };
        let mut port = Port {
            input: cmd.encode(0),
            written: Vec::new(),
        };
        let (mut buf, mut out) = ([0u8; 64], Vec::new());
        let (tx, rx) = std::sync::mpsc::channel();
        // The tick scheduled at 1.000 s woke 8 ms late.
        tick(
            &mut port,
            &mut m,
            1.0,
            || 1.008,
            &mut buf,
            &mut out,
            Some(&tx),
        );
        let o = rx.try_recv().expect("the command was taken");
        assert!(o.shot.is_some());
        // Taken at 1.008 s: the shooter is ready again one fire interval after that, not
        // after 1.000 s.
        assert!((m.next_fire_t - (1.008 + m.fire_interval_s)).abs() < 1e-9);
        assert!((g.lock().unwrap().time() - 1.008).abs() < 1e-9);
        // The state frame went out first, stamped with the scheduled instant.
        let mut parser = FrameParser::default();
        parser.push(&port.written);
        match parser.next_frame() {
            Some(Frame::GimbalState { packet, .. }) => {
                assert_eq!(packet.mcu_time_us, m.mcu_time_us(1.0));
            }
            other => panic!("expected a state frame, got {other:?}"),
        }
        // The gimbal is now at 1.008 s, turning towards the command. Moved on to 1.02 s (a
        // frame rendered), a sample of 1.01 s reports where it was then, not where it is now
        // nor a step back along its present rate.
        let mut then = g.lock().unwrap().clone();
        then.advance_to(1.01);
        let (yaw_now, rate) = {
            let mut gg = g.lock().unwrap();
            gg.advance_to(1.02);
            (gg.yaw, gg.yaw_rate)
        };
        assert!(rate.abs() > 0.1, "turning: {rate}");
        out.clear();
        m.state_frame(1.01, &mut out);
        parser.push(&out);
        let Some(Frame::GimbalState { packet, .. }) = parser.next_frame() else {
            panic!("no state frame");
        };
        let q = hawkeye_shared::frames::quat_from_wire([
            packet.q_w, packet.q_x, packet.q_y, packet.q_z,
        ])
        .unwrap();
        let (yaw, _) = hawkeye_shared::frames::yaw_pitch_of(&q);
        let (by, _) = m.imu_bias(1.01);
        let expect = then.yaw + by;
        assert!(
            (yaw - expect).abs() < 1e-3,
            "{yaw} vs {expect} (now {yaw_now})"
        );
        let along_rate = yaw_now - rate * 0.01 + by;
        assert!(
            (along_rate - expect).abs() > 3e-3,
            "{along_rate} vs {expect}"
        );
    }

    #[test]
    fn aim_commands_move_the_gimbal_and_are_scored() {
        let (mut m, g) = mcu();
        let cmd = AimCommandPacket {
            latency_us: 3000,
            yaw: 0.1,
            pitch: 0.05,
            yaw_velocity: 0.0,
            pitch_velocity: 0.0,
            fire: 1,
            target: 3,
            track_state: track_state::TRACKING,
            reserved: 0,
            distance: 3.0,
        };
        let mut bytes = cmd.encode(0);
        bytes.extend_from_slice(&[0x55, 0xA5, 0x01]); // trailing garbage
        let out = m.receive(&bytes, 0.0);
        assert_eq!(out.len(), 1);
        assert!(out[0].had_target && !out[0].score.on_plate);
        assert!(out[0].shot.is_some(), "fire = 1 fires");
        // The fire rate limits shots: a second command right away fires nothing.
        let again = m.receive(&cmd.encode(1), 0.01);
        assert!(again[0].shot.is_none());
        assert!(
            (m.bullet_speed - 25.0).abs() < 2.0,
            "reported speed of the last shot"
        );
        // The MCU servos on its biased IMU: the true barrel ends at the command minus the bias.
        let (by, bp) = m.imu_bias(0.5);
        assert!(by > 0.0 && bp > 0.0, "the default IMU is biased");
        let mut g = g.lock().unwrap();
        g.advance_to(0.5);
        assert!((g.yaw - (0.1 - by)).abs() < 1e-3 && (g.pitch - (0.05 - bp)).abs() < 1e-3);
    }
}
