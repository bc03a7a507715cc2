//! The soak's simulated MCU and the wire between it and the sensor: the arena's MCU
//! ([`hawkeye_sim::mcu::SimMcu`]) behind a pseudo-terminal whose slave a symlink names (the
//! pipeline's `serial.device`), with a tap that corrupts what the MCU sends on request (bursts
//! of garbage bytes, IMU samples with NaN or absurd values, re-framed with valid CRCs so they
//! reach the sensor's value checks) and reads every AimCommand the host sends: the MCU's view,
//! which is where a NaN or a shot fired at the wrong time would do harm.

use anyhow::{Context, Result};
use hawkeye_shared::clock::monotonic_ns;
use hawkeye_shared::protocol::{decode_frame, Frame, ProtocolError};
use hawkeye_shared::rng::SplitMix64;
use hawkeye_shared::Config;
use hawkeye_sim::gimbal::SimGimbal;
use hawkeye_sim::mcu::{run_on_port, sim_pty, SimMcu};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

/// What the tap does to the MCU's next frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Corruption {
    /// Pass frames unchanged.
    #[default]
    None,
    /// Replace the attitude and rates of the next N IMU samples with NaN.
    Nan(u32),
    /// Replace them with absurd finite values (a quaternion of norm 5, rates of 10⁶ rad/s).
    Absurd(u32),
    /// Put N random bytes before the next frame.
    Garbage(u32),
}

/// What the MCU saw on the wire, shared with the soak.
#[derive(Debug, Default)]
pub struct WireLog {
    /// AimCommands received.
    pub commands: u64,
    /// AimCommands with a value that is not finite.
    pub nan_commands: u64,
    /// CLOCK_MONOTONIC of the last AimCommand, ns (0: none yet).
    pub last_command_ns: u64,
    /// CLOCK_MONOTONIC of every AimCommand with fire = 1 not yet taken by the soak, ns.
    pub fires_ns: Vec<u64>,
    /// Frames the tap corrupted (NaN or absurd) and garbage bytes it sent.
    pub corrupted_frames: u64,
    /// Garbage bytes sent.
    pub garbage_bytes: u64,
}

struct Tap<P> {
    port: P,
    corruption: Arc<Mutex<Corruption>>,
    log: Arc<Mutex<WireLog>>,
    rng: SplitMix64,
    rx: Vec<u8>,
}

impl<P: Read + Write> Write for Tap<P> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let mut c = self.corruption.lock().unwrap_or_else(|p| p.into_inner());
        let mut frame = buf.to_vec();
        match *c {
            Corruption::None => {}
            Corruption::Garbage(n) => {
                let mut g: Vec<u8> = (0..n).map(|_| self.rng.byte()).collect();
                g.extend_from_slice(&frame);
                frame = g;
                *c = Corruption::None;
                self.log
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .garbage_bytes += u64::from(n);
            }
            Corruption::Nan(n) | Corruption::Absurd(n) => {
                if let Some(bad) = corrupt_state(buf, matches!(*c, Corruption::Nan(_))) {
                    frame = bad;
                    self.log
                        .lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .corrupted_frames += 1;
                }
                *c = match (*c, n) {
                    (_, 0 | 1) => Corruption::None,
                    (Corruption::Nan(_), n) => Corruption::Nan(n - 1),
                    (_, n) => Corruption::Absurd(n - 1),
                };
            }
        }
        drop(c);
        // The MCU counts a short write as a dropped frame; the tap reports the frame's length
        // when the whole (possibly longer) corrupted frame went out.
        let n = self.port.write(&frame)?;
        Ok(if n == frame.len() { buf.len() } else { 0 })
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.port.flush()
    }
}

impl<P: Read + Write> Read for Tap<P> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.port.read(buf)?;
        self.rx.extend_from_slice(&buf[..n]);
        self.take_commands();
        Ok(n)
    }
}

impl<P> Tap<P> {
    /// Parses whole AimCommands out of the received bytes into the log.
    fn take_commands(&mut self) {
        let now = monotonic_ns();
        let mut log = self.log.lock().unwrap_or_else(|p| p.into_inner());
        let mut at = 0;
        while at < self.rx.len() {
            match decode_frame(&self.rx[at..]) {
                Ok((frame, len)) => {
                    if let Frame::AimCommand { packet, .. } = frame {
                        log.commands += 1;
                        log.last_command_ns = now;
                        let values = [
                            packet.yaw,
                            packet.pitch,
                            packet.yaw_velocity,
                            packet.pitch_velocity,
                        ];
                        if values.iter().any(|v| !v.is_finite()) {
                            log.nan_commands += 1;
                        }
                        if packet.fire == 1 {
                            log.fires_ns.push(now);
                        }
                    }
                    at += len;
                }
                Err(ProtocolError::Incomplete { .. }) => break,
                Err(_) => at += 1,
            }
        }
        self.rx.drain(..at);
    }
}

/// The GimbalState frame `buf` with its attitude and rates replaced; None when `buf` is not one.
fn corrupt_state(buf: &[u8], nan: bool) -> Option<Vec<u8>> {
    let Ok((Frame::GimbalState { seq, mut packet }, _)) = decode_frame(buf) else {
        return None;
    };
    let (q, rate) = if nan {
        (f32::NAN, f32::NAN)
    } else {
        (5.0, 1.0e6)
    };
    packet.q_w = q;
    packet.q_x = q;
    packet.yaw_rate = rate;
    packet.pitch_rate = -rate;
    Some(packet.encode(seq))
}

/// The MCU behind its link, which can be closed (the pty gone, as when a USB adapter is
/// pulled) and opened again at the same path.
pub struct McuLink {
    link: PathBuf,
    cfg: Config,
    gimbal: Arc<Mutex<SimGimbal>>,
    /// What the tap does next.
    pub corruption: Arc<Mutex<Corruption>>,
    /// What the MCU saw.
    pub log: Arc<Mutex<WireLog>>,
    running: Option<(Arc<AtomicBool>, JoinHandle<()>)>,
    seed: u64,
}

impl McuLink {
    /// Opens the MCU at `link` (a symlink to its pty's slave).
    pub fn open(cfg: &Config, link: &Path, seed: u64) -> Result<McuLink> {
        let mut m = McuLink {
            link: link.to_path_buf(),
            cfg: cfg.clone(),
            gimbal: Arc::new(Mutex::new(SimGimbal::from_config(&cfg.sim))),
            corruption: Arc::default(),
            log: Arc::default(),
            running: None,
            seed,
        };
        m.reopen()?;
        Ok(m)
    }

    /// Closes the pty: the sensor's next read or write fails.
    pub fn close(&mut self) {
        if let Some((stop, thread)) = self.running.take() {
            stop.store(true, Ordering::Relaxed);
            let _ = thread.join();
        }
        let _ = std::fs::remove_file(&self.link);
    }

    /// A fresh pty at the same link (after [`McuLink::close`], or the first time).
    pub fn reopen(&mut self) -> Result<()> {
        self.close();
        let (master, slave) = sim_pty().context("creating a pseudo-terminal for the MCU")?;
        std::os::unix::fs::symlink(&slave, &self.link)
            .with_context(|| format!("linking {} -> {slave}", self.link.display()))?;
        self.seed = self.seed.wrapping_add(1);
        let tap = Tap {
            port: master,
            corruption: self.corruption.clone(),
            log: self.log.clone(),
            rng: SplitMix64(self.seed),
            rx: Vec::new(),
        };
        let mcu = SimMcu::new(&self.cfg, self.gimbal.clone(), self.seed);
        let rate = self.cfg.sim.imu_rate_hz;
        let stop = Arc::new(AtomicBool::new(false));
        let thread_stop = stop.clone();
        let thread = std::thread::Builder::new()
            .name("soak-mcu".into())
            .spawn(move || {
                run_on_port(tap, mcu, monotonic_ns(), rate, thread_stop, None);
            })
            .context("starting the MCU thread")?;
        self.running = Some((stop, thread));
        Ok(())
    }
}

impl Drop for McuLink {
    fn drop(&mut self) {
        self.close();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::protocol::{AimCommandPacket, GimbalStatePacket};

    /// A port that keeps what is written and serves queued bytes.
    #[derive(Default)]
    struct Pipe {
        written: Vec<u8>,
        queued: Vec<u8>,
    }
    impl Write for Pipe {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.written.extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }
    impl Read for Pipe {
        fn read(&mut self, b: &mut [u8]) -> std::io::Result<usize> {
            let n = self.queued.len().min(b.len());
            b[..n].copy_from_slice(&self.queued[..n]);
            self.queued.drain(..n);
            Ok(n)
        }
    }

    fn tap() -> Tap<Pipe> {
        Tap {
            port: Pipe::default(),
            corruption: Arc::default(),
            log: Arc::default(),
            rng: SplitMix64(1),
            rx: Vec::new(),
        }
    }

    fn state() -> Vec<u8> {
        GimbalStatePacket {
            q_w: 1.0,
            ..Default::default()
        }
        .encode(3)
    }

    #[test]
    fn nan_samples_are_reframed_with_valid_crcs_for_as_many_frames_as_asked() {
        let mut t = tap();
        *t.corruption.lock().unwrap() = Corruption::Nan(2);
        for _ in 0..3 {
            assert_eq!(t.write(&state()).unwrap(), state().len());
        }
        let mut at = 0;
        let mut nan = Vec::new();
        while at < t.port.written.len() {
            let (f, len) = decode_frame(&t.port.written[at..]).expect("a valid frame");
            let Frame::GimbalState { packet, .. } = f else {
                panic!("not a state frame")
            };
            nan.push(packet.q_w.is_nan() && packet.yaw_rate.is_nan());
            at += len;
        }
        assert_eq!(nan, [true, true, false]);
        assert_eq!(t.log.lock().unwrap().corrupted_frames, 2);
    }

    #[test]
    fn garbage_goes_before_the_next_frame_once() {
        let mut t = tap();
        *t.corruption.lock().unwrap() = Corruption::Garbage(100);
        assert_eq!(t.write(&state()).unwrap(), state().len());
        assert_eq!(t.write(&state()).unwrap(), state().len());
        assert_eq!(t.port.written.len(), 100 + 2 * state().len());
        assert!(t.port.written.ends_with(&[state(), state()].concat()));
    }

    #[test]
    fn commands_are_read_through_split_reads_and_noise() {
        let mut t = tap();
        let fire = AimCommandPacket {
            fire: 1,
            ..Default::default()
        }
        .encode(1);
        let nan = AimCommandPacket {
            yaw: f32::NAN,
            ..Default::default()
        }
        .encode(2);
        let bytes = [vec![0x00, 0x13], fire, nan].concat();
        let (a, b) = bytes.split_at(20);
        let mut buf = [0u8; 64];
        for part in [a, b] {
            t.port.queued.extend_from_slice(part);
            while t.read(&mut buf).unwrap() > 0 {}
        }
        let log = t.log.lock().unwrap();
        assert_eq!(log.commands, 2);
        assert_eq!(log.nan_commands, 1);
        assert_eq!(log.fires_ns.len(), 1);
    }
}
