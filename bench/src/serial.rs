//! `hawkeye bench serial`: throughput of the MCU frame parser
//! ([`hawkeye_shared::protocol::FrameParser`]) and its robustness: frames recovered and falsely
//! accepted from a reproducible stream with garbage between frames and corrupted bytes.

use anyhow::Result;
use hawkeye_shared::protocol::{
    encode_frame, AimCommandPacket, Frame, FrameParser, GimbalStatePacket, ParserStats,
    MAX_FRAME_LEN,
};
use hawkeye_shared::rng::SplitMix64;
use serde::Serialize;
use std::fmt::Write as _;
use std::time::Instant;

/// Result of [`bench_parser`]. Counts are frames or bytes; the JSON keys `mb_per_s`,
/// `frames_sent`, `frames_recovered` and `false_accepts` are a contract of
/// `hawkeye bench serial --json`, which prints the fields in this order (`parser`: the
/// [`ParserStats`] fields).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SerialBenchReport {
    /// Length of the generated stream, bytes (≥ the requested total).
    pub bytes: u64,
    /// Probability per byte that a byte was corrupted (clamped to [0, 1]).
    pub corruption_rate: f64,
    /// PRNG seed.
    pub seed: u64,
    /// Frames written into the stream (GimbalState, AimCommand and a few unknown-`cmd_id`).
    pub frames_sent: u64,
    /// Sent frames none of whose bytes was corrupted.
    pub frames_uncorrupted: u64,
    /// Accepted frames equal (bit for bit, at the same stream offset) to an uncorrupted sent frame.
    pub frames_recovered: u64,
    /// Accepted frames that were never sent, or sent but corrupted (altered content).
    pub false_accepts: u64,
    /// Bytes of random garbage inserted between frames.
    pub garbage_bytes: u64,
    /// Bytes altered by the corruption pass.
    pub corrupted_bytes: u64,
    /// Wall time of the parse (push + drain of the whole stream), seconds.
    pub elapsed_s: f64,
    /// Parser throughput over the whole stream, megabytes (10⁶ bytes) per second.
    pub mb_per_s: f64,
    /// The parser's counters at the end of the run.
    pub parser: ParserStats,
}

impl SerialBenchReport {
    /// The report as a human-readable table.
    pub fn to_table(&self) -> String {
        let pct = |n: u64, d: u64| {
            if d == 0 {
                100.0
            } else {
                100.0 * n as f64 / d as f64
            }
        };
        let p = &self.parser;
        let mut s = String::new();
        let _ = writeln!(s, "serial parser benchmark (seed {})", self.seed);
        let _ = writeln!(s, "  stream             {:>12} bytes", self.bytes);
        let _ = writeln!(s, "  garbage            {:>12} bytes", self.garbage_bytes);
        let _ = writeln!(
            s,
            "  corrupted          {:>12} bytes (rate {} per byte)",
            self.corrupted_bytes,
            if self.corruption_rate == 0.0 {
                "0".to_owned()
            } else {
                format!("{:e}", self.corruption_rate)
            }
        );
        let _ = writeln!(s, "  frames sent        {:>12}", self.frames_sent);
        let _ = writeln!(s, "  frames uncorrupted {:>12}", self.frames_uncorrupted);
        let _ = writeln!(
            s,
            "  frames recovered   {:>12} ({:.3} % of uncorrupted)",
            self.frames_recovered,
            pct(self.frames_recovered, self.frames_uncorrupted)
        );
        let _ = writeln!(s, "  false accepts      {:>12}", self.false_accepts);
        let _ = writeln!(
            s,
            "  throughput         {:>12.1} MB/s ({:.4} s)",
            self.mb_per_s, self.elapsed_s
        );
        let _ = write!(
            s,
            "  parser             crc8 {} | crc16 {} | bad length {} | unknown {} | discarded {} B | overflowed {} B",
            p.crc8_errors, p.crc16_errors, p.bad_length, p.unknown_cmd, p.bytes_discarded, p.bytes_overflowed
        );
        s
    }
}

/// `hawkeye bench serial`: [`bench_parser`] once `corruption_rate` is checked to lie in 0..=1.
pub fn run(total_bytes: usize, corruption_rate: f64, seed: u64) -> Result<SerialBenchReport> {
    if !(0.0..=1.0).contains(&corruption_rate) {
        anyhow::bail!("--corruption {corruption_rate} must be within 0..=1");
    }
    Ok(bench_parser(total_bytes, corruption_rate, seed))
}

/// The generated stream and what was written into it.
struct Stream {
    bytes: Vec<u8>,
    /// Every frame sent, with the offset of its SOF byte, in stream order.
    sent: Vec<(usize, Frame)>,
    garbage_bytes: u64,
}

/// A random aim command (host → MCU).
fn random_aim(rng: &mut SplitMix64) -> AimCommandPacket {
    AimCommandPacket {
        latency_us: 3_000 + rng.below(10_000) as u32,
        yaw: rng.range_f32(-3.2, 3.2),
        pitch: rng.range_f32(-0.5, 0.5),
        yaw_velocity: rng.range_f32(-10.0, 10.0),
        pitch_velocity: rng.range_f32(-2.0, 2.0),
        fire: rng.below(2) as u8,
        target: rng.below(10) as u8,
        track_state: rng.below(3) as u8,
        reserved: 0,
        distance: rng.range_f32(0.5, 10.0),
    }
}

/// A random gimbal state (MCU → host).
fn random_gimbal(rng: &mut SplitMix64) -> GimbalStatePacket {
    GimbalStatePacket {
        mcu_time_us: rng.next_u64() as u32,
        q_w: rng.range_f32(-1.0, 1.0),
        q_x: rng.range_f32(-1.0, 1.0),
        q_y: rng.range_f32(-1.0, 1.0),
        q_z: rng.range_f32(-1.0, 1.0),
        yaw_rate: rng.range_f32(-10.0, 10.0),
        pitch_rate: rng.range_f32(-3.0, 3.0),
        bullet_speed: rng.range_f32(10.0, 30.0),
        mode: rng.below(4) as u8,
        enemy_color: rng.below(2) as u8,
        flags: u8::from(rng.below(64) == 0),
        reserved: 0,
    }
}

/// At least `total_bytes` of frames: about 89 % GimbalState, 10 % AimCommand and 1 %
/// unknown-`cmd_id` frames, 1–48 random garbage bytes before about one frame in eight.
fn generate(total_bytes: usize, rng: &mut SplitMix64) -> Stream {
    let mut stream: Vec<u8> = Vec::with_capacity(total_bytes + MAX_FRAME_LEN + 64);
    let mut sent: Vec<(usize, Frame)> = Vec::with_capacity(total_bytes / 40 + 1);
    let mut garbage_bytes = 0u64;
    let (mut seq_up, mut seq_down, mut seq_other) = (0u8, 0u8, 0u8);
    let mut scratch = [0u8; 64];
    while stream.len() < total_bytes {
        if rng.below(8) == 0 {
            let n = 1 + rng.below(48) as usize;
            for _ in 0..n {
                stream.push(rng.byte());
            }
            garbage_bytes += n as u64;
        }
        let at = stream.len();
        let kind = rng.below(100);
        let frame = if kind < 10 {
            let packet = random_aim(rng);
            packet.encode_into(seq_down, &mut stream);
            let f = Frame::AimCommand {
                seq: seq_down,
                packet,
            };
            seq_down = seq_down.wrapping_add(1);
            f
        } else if kind < 11 {
            let len = rng.below(scratch.len() as u64 + 1) as usize;
            for b in &mut scratch[..len] {
                *b = rng.byte();
            }
            let cmd_id = 0x0100 + rng.below(0x0300) as u16;
            encode_frame(cmd_id, seq_other, &scratch[..len], &mut stream)
                .expect("an unknown cmd_id with at most 64 data bytes always encodes");
            let f = Frame::Unknown {
                seq: seq_other,
                cmd_id,
                len: len as u16,
            };
            seq_other = seq_other.wrapping_add(1);
            f
        } else {
            let packet = random_gimbal(rng);
            packet.encode_into(seq_up, &mut stream);
            let f = Frame::GimbalState {
                seq: seq_up,
                packet,
            };
            seq_up = seq_up.wrapping_add(1);
            f
        };
        sent.push((at, frame));
    }
    Stream {
        bytes: stream,
        sent,
        garbage_bytes,
    }
}

/// Corrupts each byte (xor with a random non-zero value) with probability `rate`; returns, per
/// sent frame, whether one of its bytes was hit, and the number of bytes altered.
fn corrupt(s: &mut Stream, rate: f64, rng: &mut SplitMix64) -> (Vec<bool>, u64) {
    let mut corrupted = vec![false; s.sent.len()];
    let mut corrupted_bytes = 0u64;
    if rate > 0.0 {
        for (p, byte) in s.bytes.iter_mut().enumerate() {
            if rng.next_f64() < rate {
                *byte ^= 1 + rng.below(255) as u8;
                corrupted_bytes += 1;
                // The frame containing p, if any: the last one starting at or before p.
                let idx = s.sent.partition_point(|&(at, _)| at <= p);
                if idx > 0 {
                    let (at, f) = s.sent[idx - 1];
                    if p < at + f.frame_len() {
                        corrupted[idx - 1] = true;
                    }
                }
            }
        }
    }
    (corrupted, corrupted_bytes)
}

/// Accepted frames matched by stream offset and bit pattern against what was sent:
/// (recovered, falsely accepted).
fn score(accepted: &[(u64, Frame)], sent: &[(usize, Frame)], corrupted: &[bool]) -> (u64, u64) {
    let mut frames_recovered = 0u64;
    let mut false_accepts = 0u64;
    let mut j = 0;
    for (at, frame) in accepted {
        let at = *at as usize;
        while j < sent.len() && sent[j].0 < at {
            j += 1;
        }
        if j < sent.len() && sent[j].0 == at && !corrupted[j] && sent[j].1.bitwise_eq(frame) {
            frames_recovered += 1;
        } else {
            false_accepts += 1;
        }
    }
    (frames_recovered, false_accepts)
}

/// Parser benchmark and robustness check for `hawkeye bench serial`.
///
/// Builds a reproducible stream (seeded SplitMix64) of at least `total_bytes` bytes: about 89 %
/// GimbalState, 10 % AimCommand and 1 % unknown-`cmd_id` frames, 1–48 random garbage bytes
/// before about one frame in eight, then each byte corrupted (xor with a random non-zero value)
/// with probability `corruption_rate` (clamped to [0, 1]; NaN counts as 0). The stream is fed to
/// a [`FrameParser`] in random chunks of 1–1024 bytes, draining after each, and only that is
/// timed with [`Instant`]. Accepted frames are then matched by stream offset and bit pattern
/// against what was sent. Use `total_bytes` ≥ 10⁷ for a throughput figure.
pub fn bench_parser(total_bytes: usize, corruption_rate: f64, seed: u64) -> SerialBenchReport {
    let rate = if corruption_rate.is_nan() {
        0.0
    } else {
        corruption_rate.clamp(0.0, 1.0)
    };
    let mut rng = SplitMix64(seed);
    let mut stream = generate(total_bytes, &mut rng);
    let (corrupted, corrupted_bytes) = corrupt(&mut stream, rate, &mut rng);
    let mut chunks = Vec::with_capacity(stream.bytes.len() / 256 + 1);
    let mut left = stream.bytes.len();
    while left > 0 {
        let c = (1 + rng.below(1024) as usize).min(left);
        chunks.push(c);
        left -= c;
    }

    // Parse (timed).
    let mut parser = FrameParser::new();
    let mut accepted: Vec<(u64, Frame)> = Vec::with_capacity(stream.sent.len() + 16);
    let t0 = Instant::now();
    let mut pos = 0;
    for &c in &chunks {
        parser.push(&stream.bytes[pos..pos + c]);
        pos += c;
        while let Some(x) = parser.next_frame_with_offset() {
            accepted.push(x);
        }
    }
    let elapsed_s = t0.elapsed().as_secs_f64();

    let (frames_recovered, false_accepts) = score(&accepted, &stream.sent, &corrupted);
    let bytes = stream.bytes.len() as u64;
    let mb_per_s = if elapsed_s > 0.0 {
        bytes as f64 / elapsed_s / 1e6
    } else {
        0.0
    };
    SerialBenchReport {
        bytes,
        corruption_rate: rate,
        seed,
        frames_sent: stream.sent.len() as u64,
        frames_uncorrupted: corrupted.iter().filter(|&&c| !c).count() as u64,
        frames_recovered,
        false_accepts,
        garbage_bytes: stream.garbage_bytes,
        corrupted_bytes,
        elapsed_s,
        mb_per_s,
        parser: *parser.stats(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bench_clean_stream_recovers_everything() {
        let r = bench_parser(1_000_000, 0.0, 7);
        assert!(r.bytes >= 1_000_000);
        assert!(r.frames_sent > 20_000);
        assert_eq!(r.frames_uncorrupted, r.frames_sent);
        assert_eq!(r.frames_recovered, r.frames_sent);
        assert_eq!(r.false_accepts, 0);
        assert_eq!(r.corrupted_bytes, 0);
        assert_eq!(r.parser.bytes_overflowed, 0);
        assert!(r.parser.unknown_cmd > 0);
    }

    #[test]
    fn bench_corrupted_stream_has_no_false_accepts() {
        let r = bench_parser(2_000_000, 1e-4, 3);
        assert!(r.corrupted_bytes > 100);
        assert!(r.frames_uncorrupted < r.frames_sent);
        assert_eq!(r.false_accepts, 0);
        assert!(
            r.frames_recovered as f64 >= 0.99 * r.frames_uncorrupted as f64,
            "{}",
            r.to_table()
        );
        assert!(r.frames_recovered <= r.frames_uncorrupted);
    }

    #[test]
    fn bench_is_reproducible_and_reports_json() {
        let a = bench_parser(100_000, 1e-3, 42);
        let b = bench_parser(100_000, 1e-3, 42);
        assert_eq!(
            (a.bytes, a.frames_sent, a.frames_recovered, a.parser),
            (b.bytes, b.frames_sent, b.frames_recovered, b.parser)
        );
        let j = serde_json::to_string(&a).unwrap();
        for key in [
            "\"mb_per_s\":",
            "\"frames_sent\":",
            "\"frames_recovered\":",
            "\"false_accepts\":",
            "\"bytes\":",
            "\"corruption_rate\":0.001",
        ] {
            assert!(j.contains(key), "{key} missing in {j}");
        }
        assert!(j.starts_with('{') && j.ends_with('}'));
        assert!(a.to_table().contains("false accepts"));
        let n = bench_parser(0, f64::NAN, 1);
        assert_eq!((n.bytes, n.frames_sent, n.corruption_rate), (0, 0, 0.0));
        assert!(!serde_json::to_string(&n).unwrap().contains("NaN"));
    }

    #[test]
    fn json_keeps_the_fields_in_their_documented_order() {
        let v = serde_json::to_string(&bench_parser(10_000, 1e-3, 5)).unwrap();
        let keys = [
            "bytes",
            "corruption_rate",
            "seed",
            "frames_sent",
            "frames_uncorrupted",
            "frames_recovered",
            "false_accepts",
            "garbage_bytes",
            "corrupted_bytes",
            "elapsed_s",
            "mb_per_s",
            "parser",
            "bytes_received",
            "frames_ok",
            "crc8_errors",
            "crc16_errors",
            "bad_length",
            "unknown_cmd",
            "bytes_discarded",
            "bytes_overflowed",
        ];
        let at: Vec<usize> = keys
            .iter()
            .map(|k| {
                v.find(&format!("\"{k}\":"))
                    .unwrap_or_else(|| panic!("{k} in {v}"))
            })
            .collect();
        assert!(at.windows(2).all(|w| w[0] < w[1]), "{v}");
    }

    #[test]
    fn out_of_range_corruption_is_refused() {
        let err = run(1000, 1.5, 1).unwrap_err().to_string();
        assert_eq!(err, "--corruption 1.5 must be within 0..=1");
        assert!(run(1000, 0.5, 1).is_ok());
    }
}
