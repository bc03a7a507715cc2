//! The serial driver for the gimbal MCU: opens the device, reads and parses GimbalState frames,
//! checks their values once ([`GimbalReading::from_packet`]), writes AimCommand frames, and survives the device disappearing (unplug,
//! EIO, missing at start): it logs once, retries with exponential backoff, and reports
//! `connected = false` meanwhile. The same code talks to a robot's MCU and to the simulated one
//! behind a pseudo-terminal.

use hawkeye_shared::clock::monotonic_ns;
use hawkeye_shared::config::SerialConfig;
use hawkeye_shared::protocol::{AimCommandPacket, Frame, FrameParser};
use hawkeye_shared::wire::GimbalReading;
use serialport::TTYPort;
use std::io::{ErrorKind, Read, Write};
use std::time::Duration;

/// Link counters, as `hawkeye status` shows them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// The device is open.
    pub connected: bool,
    /// GimbalState frames accepted.
    pub frames_rx: u64,
    /// AimCommand frames written.
    pub frames_tx: u64,
    /// Header or body CRC failures.
    pub crc_errors: u64,
    /// Bytes discarded while resynchronising.
    pub bytes_discarded: u64,
    /// Packets dropped for bad values.
    pub rejected_values: u64,
    /// Successful opens after the device was lost.
    pub reconnects: u64,
}

/// The link.
pub struct McuLink {
    device: String,
    cfg: SerialConfig,
    port: Option<TTYPort>,
    parser: FrameParser,
    tx_seq: u8,
    frames_tx: u64,
    frames_rx: u64,
    rejected: u64,
    reconnects: u64,
    ever_open: bool,
    retry_at_ns: u64,
    backoff_ms: u64,
    down_logged: bool,
    buf: Vec<u8>,
    out: Vec<u8>,
}

impl McuLink {
    /// A link to `device`; nothing is opened until the first [`McuLink::poll`].
    pub fn new(device: &str, cfg: &SerialConfig) -> Self {
        McuLink {
            device: device.to_string(),
            cfg: cfg.clone(),
            port: None,
            parser: FrameParser::new(),
            tx_seq: 0,
            frames_tx: 0,
            frames_rx: 0,
            rejected: 0,
            reconnects: 0,
            ever_open: false,
            retry_at_ns: 0,
            backoff_ms: cfg.reconnect_initial_ms.max(1),
            down_logged: false,
            buf: vec![0; 4096],
            out: Vec::with_capacity(64),
        }
    }

    /// The device path.
    pub fn device(&self) -> &str {
        &self.device
    }

    /// Current counters.
    pub fn stats(&self) -> LinkStats {
        let p = self.parser.stats();
        LinkStats {
            connected: self.port.is_some(),
            frames_rx: self.frames_rx,
            frames_tx: self.frames_tx,
            crc_errors: p.crc8_errors + p.crc16_errors,
            bytes_discarded: p.bytes_discarded,
            rejected_values: self.rejected,
            reconnects: self.reconnects,
        }
    }

    fn open(&mut self, now_ns: u64) {
        let opened = serialport::new(&self.device, self.cfg.baud)
            .timeout(Duration::ZERO)
            .open_native();
        match opened {
            Ok(port) => {
                tracing::info!("MCU link open on {}", self.device);
                if self.ever_open {
                    self.reconnects += 1;
                }
                self.ever_open = true;
                self.port = Some(port);
                self.parser.clear();
                self.backoff_ms = self.cfg.reconnect_initial_ms.max(1);
                self.down_logged = false;
            }
            Err(e) => {
                if !self.down_logged {
                    // Refused after start (the device came back with other permissions, or
                    // udev has not applied its rule yet): keep retrying, but say what to fix.
                    let denied = match e.kind() {
                        serialport::ErrorKind::Io(kind) => crate::access::access_error(
                            kind,
                            "MCU serial device",
                            std::path::Path::new(&self.device),
                            crate::access::SERIAL_GROUP,
                        ),
                        _ => None,
                    };
                    match denied {
                        Some(denied) => tracing::warn!(
                            "{denied}; frames go on without gimbal attitude, retrying every ≤ {} ms",
                            self.cfg.reconnect_max_ms
                        ),
                        None => tracing::warn!(
                            "cannot open MCU serial device {}: {e}; frames go on without gimbal attitude, retrying every ≤ {} ms (check the cable and serial.device)",
                            self.device,
                            self.cfg.reconnect_max_ms
                        ),
                    }
                    self.down_logged = true;
                }
                self.schedule_retry(now_ns);
            }
        }
    }

    fn schedule_retry(&mut self, now_ns: u64) {
        self.retry_at_ns = now_ns + self.backoff_ms * 1_000_000;
        self.backoff_ms = (self.backoff_ms * 2).min(self.cfg.reconnect_max_ms.max(1));
    }

    fn lost(&mut self, now_ns: u64, why: &std::io::Error) {
        tracing::warn!(
            "MCU serial device {} lost ({why}); retrying with backoff",
            self.device
        );
        self.down_logged = true;
        self.port = None;
        self.schedule_retry(now_ns);
    }

    /// Reads what arrived (opening or reopening the device when due, `now_ns` being the host
    /// CLOCK_MONOTONIC time of the call) and calls `on_state` for every GimbalState whose CRCs and
    /// values check, with its receipt stamp (CLOCK_MONOTONIC ns).
    ///
    /// The receipt stamp is read *after* the `read` that completed the packet returned, never
    /// before: the MCU clock mapping ([`crate::imu::McuClock`]) assumes a stamp is never earlier
    /// than the packet's arrival (delays ≥ 0) and follows the lowest `stamp − mcu time`, so a
    /// stamp taken before a read that was held up (the process preempted on a busy host) would
    /// pull the whole mapping early by that hold-up for seconds, and every frame would get the
    /// attitude of an instant after its capture.
    pub fn poll(&mut self, now_ns: u64, mut on_state: impl FnMut(&GimbalReading, u64)) {
        if self.port.is_none() {
            if now_ns < self.retry_at_ns {
                return;
            }
            self.open(now_ns);
        }
        loop {
            let Some(port) = self.port.as_mut() else {
                return;
            };
            match port.read(&mut self.buf) {
                Ok(0) => return,
                Ok(n) => {
                    let receipt_ns = monotonic_ns();
                    self.parser.push(&self.buf[..n]);
                    while let Some(frame) = self.parser.next_frame() {
                        if let Frame::GimbalState { packet, .. } = frame {
                            match GimbalReading::from_packet(&packet, self.cfg.max_bullet_speed_m_s)
                            {
                                Ok(reading) => {
                                    self.frames_rx += 1;
                                    on_state(&reading, receipt_ns);
                                }
                                Err(why) => {
                                    if self.rejected == 0 {
                                        tracing::warn!(
                                            "GimbalState dropped: {why} (further ones are counted)"
                                        );
                                    }
                                    self.rejected += 1;
                                }
                            }
                        }
                    }
                    if n < self.buf.len() {
                        return;
                    }
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                    ) =>
                {
                    return
                }
                Err(e) => {
                    self.lost(now_ns, &e);
                    return;
                }
            }
        }
    }

    /// Writes one AimCommand; false when the link is down or the write failed (the frame is
    /// dropped, never queued: a stale aim is worse than none).
    pub fn send(&mut self, packet: &AimCommandPacket, now_ns: u64) -> bool {
        let Some(port) = self.port.as_mut() else {
            return false;
        };
        self.out.clear();
        packet.encode_into(self.tx_seq, &mut self.out);
        self.tx_seq = self.tx_seq.wrapping_add(1);
        match port.write(&self.out) {
            Ok(n) if n == self.out.len() => {
                self.frames_tx += 1;
                true
            }
            Ok(_) => false,
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => false,
            Err(e) => {
                self.lost(now_ns, &e);
                false
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::protocol::GimbalStatePacket;
    use hawkeye_sim::mcu::sim_pty;

    fn state(q_w: f32, speed: f32) -> GimbalStatePacket {
        GimbalStatePacket {
            mcu_time_us: 1,
            q_w,
            q_x: 0.0,
            q_y: 0.0,
            q_z: 0.0,
            yaw_rate: 0.0,
            pitch_rate: 0.0,
            bullet_speed: speed,
            mode: 1,
            enemy_color: 0,
            flags: 0,
            reserved: 0,
        }
    }

    #[test]
    fn a_missing_device_is_retried_with_backoff_and_reported_down() {
        let cfg = SerialConfig::default();
        let mut link = McuLink::new("/dev/hawkeye-no-such-tty", &cfg);
        let t0 = monotonic_ns();
        link.poll(t0, |_, _| panic!("no data"));
        assert!(!link.stats().connected);
        // Not retried before the backoff has passed.
        link.poll(t0 + 50_000_000, |_, _| panic!("no data"));
        assert_eq!(link.retry_at_ns, t0 + 100_000_000);
        link.poll(t0 + 100_000_000, |_, _| panic!("no data"));
        assert_eq!(link.retry_at_ns, t0 + 300_000_000, "backoff doubled");
        assert!(!link.send(&AimCommandPacket::default(), t0));
    }

    #[test]
    fn a_packet_is_stamped_when_it_is_read_not_when_the_poll_began() {
        let (mut master, name) = sim_pty().unwrap();
        let mut link = McuLink::new(&name, &SerialConfig::default());
        // The cycle began here, then the thread was held up (preempted) before its read.
        let cycle_start = monotonic_ns();
        link.poll(cycle_start, |_, _| {});
        std::thread::sleep(Duration::from_millis(5));
        let written = monotonic_ns();
        master.write_all(&state(1.0, 25.0).encode(0)).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        let mut stamps = Vec::new();
        link.poll(cycle_start, |_, receipt| stamps.push(receipt));
        assert_eq!(stamps.len(), 1);
        assert!(
            stamps[0] >= written,
            "stamped {} ns before the packet was written",
            written - stamps[0]
        );
    }

    /// The AimCommands the MCU side of a pseudo-terminal has received.
    fn commands_at(master: &mut TTYPort) -> Vec<AimCommandPacket> {
        std::thread::sleep(Duration::from_millis(20));
        let mut p = FrameParser::new();
        let mut buf = [0u8; 1024];
        while let Ok(n @ 1..) = master.read(&mut buf) {
            p.push(&buf[..n]);
        }
        p.frames()
            .filter_map(|f| match f {
                Frame::AimCommand { packet, .. } => Some(packet),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn commands_while_the_mcu_is_gone_are_dropped_and_never_reach_it_when_it_comes_back() {
        let dir = tempfile::tempdir().unwrap();
        let dev = dir.path().join("ttyMCU");
        let (first, name) = sim_pty().unwrap();
        std::os::unix::fs::symlink(&name, &dev).unwrap();
        let mut link = McuLink::new(dev.to_str().unwrap(), &SerialConfig::default());
        let t = monotonic_ns();
        link.poll(t, |_, _| {});
        assert!(link.stats().connected);
        // The MCU is unplugged: its end closes, the link notices on its next read or write.
        drop(first);
        let firing = AimCommandPacket {
            yaw: 0.3,
            fire: 1,
            ..Default::default()
        };
        for _ in 0..3 {
            link.poll(t, |_, _| {});
            let _ = link.send(&firing, t);
        }
        assert!(!link.stats().connected, "the lost MCU is reported down");
        // While it is gone every command is refused, none queued.
        assert!(!link.send(&firing, t));
        // It comes back (a new device behind the same path) after the backoff.
        let (mut second, name) = sim_pty().unwrap();
        std::fs::remove_file(&dev).unwrap();
        std::os::unix::fs::symlink(&name, &dev).unwrap();
        link.poll(t + 10_000_000_000, |_, _| {});
        assert!(link.stats().connected);
        assert_eq!(link.stats().reconnects, 1);
        let fresh = AimCommandPacket {
            yaw: 0.7,
            ..Default::default()
        };
        assert!(link.send(&fresh, t + 10_000_000_000));
        let got = commands_at(&mut second);
        assert_eq!(
            got.len(),
            1,
            "only the command sent after the return: {got:?}"
        );
        assert_eq!((got[0].yaw, got[0].fire), (0.7, 0));
    }

    #[test]
    fn frames_cross_a_pseudo_terminal_and_corrupt_ones_are_counted() {
        let (mut master, name) = sim_pty().unwrap();
        let mut link = McuLink::new(&name, &SerialConfig::default());
        let t = monotonic_ns();
        link.poll(t, |_, _| {});
        assert!(link.stats().connected);
        let mut bytes = state(1.0, 25.0).encode(0);
        let mut bad = state(1.0, 25.0).encode(1);
        bad[20] ^= 0x40; // body corrupted: CRC-16 fails
        bytes.extend_from_slice(&bad);
        bytes.extend_from_slice(&state(f32::NAN, 25.0).encode(2)); // CRC fine, value bad
        bytes.extend_from_slice(&state(1.0, 24.0).encode(3));
        master.write_all(&bytes).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        let mut got = Vec::new();
        link.poll(t, |p, _| got.push(p.bullet_speed));
        assert_eq!(got, vec![25.0, 24.0]);
        let s = link.stats();
        assert_eq!((s.frames_rx, s.rejected_values), (2, 1));
        assert!(s.crc_errors >= 1);
        // And commands reach the MCU side.
        assert!(link.send(
            &AimCommandPacket {
                yaw: 0.5,
                ..Default::default()
            },
            t
        ));
        std::thread::sleep(Duration::from_millis(20));
        let mut buf = [0u8; 128];
        let n = master.read(&mut buf).unwrap();
        let mut p = FrameParser::new();
        p.push(&buf[..n]);
        match p.next_frame() {
            Some(Frame::AimCommand { packet, .. }) => assert_eq!(packet.yaw, 0.5),
            other => panic!("{other:?}"),
        }
    }
}
