//! Serial wire protocol between the host and the gimbal MCU (DJI referee-system framing).
//!
//! This module is a contract with the MCU firmware. Every integer and float is little-endian,
//! every struct is packed (no padding):
//!
//! ```text
//! offset    field     type  meaning
//! 0         SOF       u8    0xA5
//! 1         data_len  u16   length of `data`, bytes (at most MAX_DATA_LEN = 256)
//! 3         seq       u8    per-direction counter, wraps 255 -> 0
//! 4         crc8      u8    CRC-8 of bytes 0..4 (poly 0x31 reflected, init 0xFF, no final xor)
//! 5         cmd_id    u16   payload type
//! 7         data      data_len bytes
//! 7+len     crc16     u16   CRC-16/MCRF4XX of bytes 0..7+len
//! ```
//!
//! Payloads:
//!
//! | cmd_id   | direction   | data_len | type                  |
//! |----------|-------------|----------|-----------------------|
//! | `0x0001` | MCU → host  | 36       | [`GimbalStatePacket`] |
//! | `0x0002` | host → MCU  | 28       | [`AimCommandPacket`]  |
//! | other    | either      | ≤ 256    | skipped by length, reported as [`Frame::Unknown`] |
//!
//! # Bytes and structs
//!
//! The two payloads are plain old data: `#[repr(C)]` structs whose fields lie at their wire
//! offsets, every field naturally aligned and no padding (a 4-byte word, 4-byte floats, then
//! single bytes; `bytemuck`'s `Pod` derive refuses the struct otherwise). Their `to_bytes` and
//! `from_bytes` are `bytemuck` casts, bit for bit (NaN payloads included), which is the
//! little-endian wire format on the little-endian hosts hawkeye runs on; a big-endian build is
//! refused at compile time. The frame around a payload is written and checked byte by byte
//! instead: it is no fixed struct (the data length varies, the CRC-16 follows the data) and its
//! `data_len` sits unaligned at offset 1.
//!
//! # Parsing
//!
//! [`FrameParser`] is a streaming parser: [`FrameParser::push`] appends received bytes to a bounded
//! buffer and [`FrameParser::next_frame`] (or [`FrameParser::frames`]) pulls out every complete,
//! CRC-valid frame; [`FrameParser::feed`] does both for a slice of any size without ever
//! overflowing the buffer. The parser resynchronises on its own: bytes other than 0xA5 are
//! skipped, and any candidate frame that fails a check (header CRC-8, absurd `data_len`, wrong
//! `data_len` for a known `cmd_id`, body CRC-16) costs exactly its SOF byte, after which scanning
//! resumes at the next byte, so a valid frame that starts inside a rejected one is still found.
//! [`decode_frame`] is the one-shot, non-scanning form.
//!
//! Latency caveat, inherent in length-prefixed framing: a 0xA5 inside garbage or a corrupted
//! frame passes the header CRC-8 by chance (1 in 256) and, if its `data_len` is plausible and its
//! `cmd_id` unknown, the parser must wait for that many bytes (at most [`MAX_FRAME_LEN`]) before
//! the CRC-16 rejects it; valid frames behind it are then returned late, never lost.
//!
//! # Not this module's job
//!
//! - **Value checking.** Fields decode bit-exactly as sent: a NaN quaternion, an out-of-range
//!   `mode` or a non-zero `reserved` byte decodes fine and must be rejected by the consumer (the
//!   sensor stage).
//! - **Sequence tracking.** The header `seq` is exposed in every [`Frame`]; gap and duplicate
//!   detection per direction is the caller's job.
//! - **Timestamps.** The host receive time of a frame is the caller's to record.

use crc::{Algorithm, Crc, Table};

/// Start-of-frame byte.
pub const SOF: u8 = 0xA5;
/// Header length in bytes: SOF, `data_len`, `seq`, `crc8`.
pub const HEADER_LEN: usize = 5;
/// Length of the `cmd_id` field in bytes.
pub const CMD_ID_LEN: usize = 2;
/// Length of the CRC-16 tail in bytes.
pub const TAIL_LEN: usize = 2;
/// Bytes of a frame that are not `data`: header + `cmd_id` + CRC-16 (9).
pub const FRAME_OVERHEAD: usize = HEADER_LEN + CMD_ID_LEN + TAIL_LEN;
/// Largest `data_len` the parser accepts, bytes; longer frames are rejected as malformed.
pub const MAX_DATA_LEN: usize = 256;
/// Largest whole frame the parser accepts, bytes.
pub const MAX_FRAME_LEN: usize = MAX_DATA_LEN + FRAME_OVERHEAD;
/// Default cap of the parser's internal buffer, bytes.
pub const DEFAULT_BUFFER_CAPACITY: usize = 4096;

/// `cmd_id` of [`GimbalStatePacket`] (MCU → host).
pub const CMD_GIMBAL_STATE: u16 = 0x0001;
/// `cmd_id` of [`AimCommandPacket`] (host → MCU).
pub const CMD_AIM_COMMAND: u16 = 0x0002;
/// Bit of [`GimbalStatePacket::flags`]: the MCU asks the host to reset its tracker.
pub const FLAG_RESET_TRACKER: u8 = 0x01;

/// The header CRC-8: poly 0x31 (given in normal form, as the `crc` crate wants it; 0x8C
/// reflected), init 0xFF, reflected in and out, no final xor. Check ("123456789") 0x0B,
/// residue 0x00.
pub const CRC8_HEADER: Algorithm<u8> = Algorithm {
    width: 8,
    poly: 0x31,
    init: 0xFF,
    refin: true,
    refout: true,
    xorout: 0x00,
    check: 0x0B,
    residue: 0x00,
};

/// The frame CRC-16: CRC-16/MCRF4XX (poly 0x1021 reflected, init 0xFFFF, no final xor).
/// Check ("123456789") 0x6F91, residue 0x0000.
pub const CRC16_FRAME: Algorithm<u16> = crc::CRC_16_MCRF4XX;

static CRC8: Crc<u8> = Crc::<u8>::new(&CRC8_HEADER);
static CRC16: Crc<u16, Table<16>> = Crc::<u16, Table<16>>::new(&CRC16_FRAME);

/// CRC-8 of `bytes` with [`CRC8_HEADER`] (the header checksum, over frame bytes 0..4).
pub fn crc8(bytes: &[u8]) -> u8 {
    CRC8.checksum(bytes)
}

/// CRC-16 of `bytes` with [`CRC16_FRAME`] (the frame checksum, over frame bytes 0..7+len).
pub fn crc16(bytes: &[u8]) -> u16 {
    CRC16.checksum(bytes)
}

/// The `data_len` a known `cmd_id` must carry, bytes; `None` for unknown ids.
pub fn known_data_len(cmd_id: u16) -> Option<usize> {
    match cmd_id {
        CMD_GIMBAL_STATE => Some(GimbalStatePacket::DATA_LEN),
        CMD_AIM_COMMAND => Some(AimCommandPacket::DATA_LEN),
        _ => None,
    }
}

/// Errors of the one-shot codec ([`decode_frame`], the packets' `decode`, [`encode_frame`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ProtocolError {
    /// The input does not start with [`SOF`].
    #[error("no start-of-frame byte 0xA5 at the start of the input")]
    NoSof,
    /// The input ends before the frame does.
    #[error("incomplete frame: {needed} bytes needed for the next check, {available} available")]
    Incomplete {
        /// Bytes needed before the next check can run.
        needed: usize,
        /// Bytes available.
        available: usize,
    },
    /// The header CRC-8 does not match.
    #[error("header CRC-8 mismatch: computed {computed:#04x}, received {received:#04x}")]
    HeaderCrc {
        /// CRC-8 computed over bytes 0..4.
        computed: u8,
        /// CRC-8 in byte 4.
        received: u8,
    },
    /// `data_len` exceeds [`MAX_DATA_LEN`].
    #[error("data_len {len} exceeds the maximum of {max} bytes", max = MAX_DATA_LEN)]
    DataTooLong {
        /// The `data_len`, bytes.
        len: usize,
    },
    /// `data_len` differs from what a known `cmd_id` carries.
    #[error("cmd_id {cmd_id:#06x} carries {expected} data bytes, got {actual}")]
    WrongLength {
        /// The `cmd_id`.
        cmd_id: u16,
        /// Required `data_len`, bytes.
        expected: usize,
        /// Actual `data_len`, bytes.
        actual: usize,
    },
    /// The frame CRC-16 does not match.
    #[error("frame CRC-16 mismatch: computed {computed:#06x}, received {received:#06x}")]
    BodyCrc {
        /// CRC-16 computed over bytes 0..7+len.
        computed: u16,
        /// CRC-16 in the last two bytes.
        received: u16,
    },
}

// The payload structs are cast to and from their wire bytes as they lie in memory, which is the
// little-endian wire format only on a little-endian host (every host hawkeye runs on: x86-64,
// AArch64). A big-endian build would send byte-swapped fields: refuse it instead.
#[cfg(not(target_endian = "little"))]
compile_error!("protocol.rs casts the packets to their little-endian wire bytes: a big-endian host needs per-field byte swaps");

const _: () = assert!(std::mem::size_of::<GimbalStatePacket>() == GimbalStatePacket::DATA_LEN);
const _: () = assert!(std::mem::size_of::<AimCommandPacket>() == AimCommandPacket::DATA_LEN);

/// Appends one whole frame; `data.len()` must not exceed [`MAX_DATA_LEN`] (checked by callers).
fn write_frame(out: &mut Vec<u8>, cmd_id: u16, seq: u8, data: &[u8]) {
    debug_assert!(data.len() <= MAX_DATA_LEN);
    let start = out.len();
    out.reserve(data.len() + FRAME_OVERHEAD);
    let len = (data.len() as u16).to_le_bytes();
    out.extend_from_slice(&[SOF, len[0], len[1], seq]);
    let c8 = crc8(&out[start..]);
    out.push(c8);
    out.extend_from_slice(&cmd_id.to_le_bytes());
    out.extend_from_slice(data);
    let c16 = crc16(&out[start..]);
    out.extend_from_slice(&c16.to_le_bytes());
}

/// Appends one whole frame with an arbitrary `cmd_id` and payload (e.g. a command this module
/// does not know yet). Fails with [`ProtocolError::DataTooLong`] if `data` exceeds
/// [`MAX_DATA_LEN`] bytes, and with [`ProtocolError::WrongLength`] if `cmd_id` is a known id and
/// `data` has the wrong length; `out` is untouched on error.
pub fn encode_frame(
    cmd_id: u16,
    seq: u8,
    data: &[u8],
    out: &mut Vec<u8>,
) -> Result<(), ProtocolError> {
    if data.len() > MAX_DATA_LEN {
        return Err(ProtocolError::DataTooLong { len: data.len() });
    }
    if let Some(expected) = known_data_len(cmd_id) {
        if expected != data.len() {
            return Err(ProtocolError::WrongLength {
                cmd_id,
                expected,
                actual: data.len(),
            });
        }
    }
    write_frame(out, cmd_id, seq, data);
    Ok(())
}

/// Gimbal state, MCU → host (`cmd_id` 0x0001, 36 data bytes).
///
/// Fields are the raw wire values; nothing is range-checked (see the module docs). Frames: the
/// **gimbal** frame has x along the barrel, y left, z up; the **base** frame is fixed to the
/// chassis with x forward, y left, z up (as in `hawkeye_shared::frames`).
///
/// The struct is the wire layout: `repr(C)` with the fields at their data offsets and no
/// padding (checked by the `Pod` derive), so it is cast to and from its bytes (see the module
/// docs).
#[derive(Debug, Clone, Copy, Default, PartialEq, bytemuck::Zeroable, bytemuck::Pod)]
#[repr(C)]
pub struct GimbalStatePacket {
    /// MCU clock at the measurement, microseconds (wraps). Data offset 0.
    pub mcu_time_us: u32,
    /// Attitude quaternion, scalar part (unit quaternion rotating gimbal-frame vectors into the
    /// base frame; dimensionless). Data offset 4.
    pub q_w: f32,
    /// Attitude quaternion, x part (gimbal → base, see `q_w`). Data offset 8.
    pub q_x: f32,
    /// Attitude quaternion, y part (gimbal → base, see `q_w`). Data offset 12.
    pub q_y: f32,
    /// Attitude quaternion, z part (gimbal → base, see `q_w`). Data offset 16.
    pub q_z: f32,
    /// Yaw rate about base +z, rad/s, positive counter-clockwise seen from above. Data offset 20.
    pub yaw_rate: f32,
    /// Pitch rate, rad/s, positive when the barrel rises. Data offset 24.
    pub pitch_rate: f32,
    /// Muzzle speed of the last shot, m/s (0 = unknown). Data offset 28.
    pub bullet_speed: f32,
    /// Aim mode: 0 idle, 1 armor, 2 small rune, 3 big rune (`hawkeye_shared::AimMode`). Offset 32.
    pub mode: u8,
    /// Enemy colour: 0 red, 1 blue (`hawkeye_shared::ArmorColor`). Data offset 33.
    pub enemy_color: u8,
    /// Flag bits; bit 0 ([`FLAG_RESET_TRACKER`]): reset the tracker. Data offset 34.
    pub flags: u8,
    /// Reserved, sent as zero; decoded as received. Data offset 35.
    pub reserved: u8,
}

impl GimbalStatePacket {
    /// The `cmd_id` of this packet.
    pub const CMD_ID: u16 = CMD_GIMBAL_STATE;
    /// Data length, bytes.
    pub const DATA_LEN: usize = 36;
    /// Whole frame length, bytes.
    pub const FRAME_LEN: usize = Self::DATA_LEN + FRAME_OVERHEAD;

    /// The 36 little-endian data bytes: the struct's own bytes.
    pub fn to_bytes(&self) -> [u8; Self::DATA_LEN] {
        let mut d = [0u8; Self::DATA_LEN];
        d.copy_from_slice(bytemuck::bytes_of(self));
        d
    }

    /// Decodes the 36 data bytes (bit-exact, no value checks: NaN payloads survive).
    pub fn from_bytes(data: &[u8; Self::DATA_LEN]) -> Self {
        bytemuck::pod_read_unaligned(data)
    }

    /// Decodes a data slice, which must be exactly 36 bytes ([`ProtocolError::WrongLength`]).
    pub fn decode(data: &[u8]) -> Result<Self, ProtocolError> {
        let arr: &[u8; Self::DATA_LEN] =
            data.try_into().map_err(|_| ProtocolError::WrongLength {
                cmd_id: Self::CMD_ID,
                expected: Self::DATA_LEN,
                actual: data.len(),
            })?;
        Ok(Self::from_bytes(arr))
    }

    /// Appends the whole frame (45 bytes) with header sequence number `seq`.
    pub fn encode_into(&self, seq: u8, out: &mut Vec<u8>) {
        write_frame(out, Self::CMD_ID, seq, &self.to_bytes());
    }

    /// The whole frame (45 bytes) with header sequence number `seq`.
    pub fn encode(&self, seq: u8) -> Vec<u8> {
        let mut out = Vec::with_capacity(Self::FRAME_LEN);
        self.encode_into(seq, &mut out);
        out
    }

    /// Whether bit 0 of `flags` (reset tracker) is set.
    pub fn reset_tracker(&self) -> bool {
        self.flags & FLAG_RESET_TRACKER != 0
    }
}

/// Aim command, host → MCU (`cmd_id` 0x0002, 28 data bytes).
///
/// Fields are the raw wire values; nothing is range-checked. Angles are absolute in the
/// **base** frame (x forward, y left, z up, fixed to the chassis).
///
/// The struct is the wire layout (`repr(C)`, fields at their data offsets, no padding), cast
/// to and from its bytes like [`GimbalStatePacket`].
#[derive(Debug, Clone, Copy, Default, PartialEq, bytemuck::Zeroable, bytemuck::Pod)]
#[repr(C)]
pub struct AimCommandPacket {
    /// Host latency from the capture of the frame this command was computed from to this send,
    /// microseconds. Data offset 0.
    pub latency_us: u32,
    /// Absolute yaw set-point, base frame, radians, counter-clockwise about +z seen from above.
    /// Data offset 4.
    pub yaw: f32,
    /// Absolute pitch set-point, base frame, radians, positive barrel up. Data offset 8.
    pub pitch: f32,
    /// Yaw velocity feed-forward, rad/s (same sign as `yaw`). Data offset 12.
    pub yaw_velocity: f32,
    /// Pitch velocity feed-forward, rad/s (same sign as `pitch`). Data offset 16.
    pub pitch_velocity: f32,
    /// 1 = fire, 0 = hold. Data offset 20.
    pub fire: u8,
    /// Target label: 0 none, 1–5 robot numbers, 6 outpost, 7 sentry, 8 base, 9 rune
    /// (`hawkeye_shared::label`). Data offset 21.
    pub target: u8,
    /// Tracking state: 0 lost, 1 tracking, 2 spinning (`hawkeye_shared::track_state`).
    /// Data offset 22.
    pub track_state: u8,
    /// Reserved, sent as zero; decoded as received. Data offset 23.
    pub reserved: u8,
    /// Distance to the aim point, metres. Data offset 24.
    pub distance: f32,
}

impl AimCommandPacket {
    /// The `cmd_id` of this packet.
    pub const CMD_ID: u16 = CMD_AIM_COMMAND;
    /// Data length, bytes.
    pub const DATA_LEN: usize = 28;
    /// Whole frame length, bytes.
    pub const FRAME_LEN: usize = Self::DATA_LEN + FRAME_OVERHEAD;

    /// The 28 little-endian data bytes: the struct's own bytes.
    pub fn to_bytes(&self) -> [u8; Self::DATA_LEN] {
        let mut d = [0u8; Self::DATA_LEN];
        d.copy_from_slice(bytemuck::bytes_of(self));
        d
    }

    /// Decodes the 28 data bytes (bit-exact, no value checks: NaN payloads survive).
    pub fn from_bytes(data: &[u8; Self::DATA_LEN]) -> Self {
        bytemuck::pod_read_unaligned(data)
    }

    /// Decodes a data slice, which must be exactly 28 bytes ([`ProtocolError::WrongLength`]).
    pub fn decode(data: &[u8]) -> Result<Self, ProtocolError> {
        let arr: &[u8; Self::DATA_LEN] =
            data.try_into().map_err(|_| ProtocolError::WrongLength {
                cmd_id: Self::CMD_ID,
                expected: Self::DATA_LEN,
                actual: data.len(),
            })?;
        Ok(Self::from_bytes(arr))
    }

    /// Appends the whole frame (37 bytes) with header sequence number `seq`.
    pub fn encode_into(&self, seq: u8, out: &mut Vec<u8>) {
        write_frame(out, Self::CMD_ID, seq, &self.to_bytes());
    }

    /// The whole frame (37 bytes) with header sequence number `seq`.
    pub fn encode(&self, seq: u8) -> Vec<u8> {
        let mut out = Vec::with_capacity(Self::FRAME_LEN);
        self.encode_into(seq, &mut out);
        out
    }
}

/// One CRC-valid frame. `seq` is the header's per-direction counter (wraps; tracking it is the
/// caller's job). The derived `PartialEq` compares floats numerically (NaN ≠ NaN); use
/// [`Frame::bitwise_eq`] for wire identity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Frame {
    /// `cmd_id` 0x0001.
    GimbalState {
        /// Header sequence number.
        seq: u8,
        /// The payload.
        packet: GimbalStatePacket,
    },
    /// `cmd_id` 0x0002.
    AimCommand {
        /// Header sequence number.
        seq: u8,
        /// The payload.
        packet: AimCommandPacket,
    },
    /// A CRC-valid frame with a `cmd_id` this module does not know; its payload was skipped.
    Unknown {
        /// Header sequence number.
        seq: u8,
        /// The unknown `cmd_id`.
        cmd_id: u16,
        /// Its `data_len`, bytes.
        len: u16,
    },
}

impl Frame {
    /// Header sequence number.
    pub fn seq(&self) -> u8 {
        match *self {
            Frame::GimbalState { seq, .. }
            | Frame::AimCommand { seq, .. }
            | Frame::Unknown { seq, .. } => seq,
        }
    }

    /// The frame's `cmd_id`.
    pub fn cmd_id(&self) -> u16 {
        match *self {
            Frame::GimbalState { .. } => CMD_GIMBAL_STATE,
            Frame::AimCommand { .. } => CMD_AIM_COMMAND,
            Frame::Unknown { cmd_id, .. } => cmd_id,
        }
    }

    /// The frame's `data_len`, bytes.
    pub fn data_len(&self) -> usize {
        match *self {
            Frame::GimbalState { .. } => GimbalStatePacket::DATA_LEN,
            Frame::AimCommand { .. } => AimCommandPacket::DATA_LEN,
            Frame::Unknown { len, .. } => usize::from(len),
        }
    }

    /// Whole frame length on the wire, bytes.
    pub fn frame_len(&self) -> usize {
        self.data_len() + FRAME_OVERHEAD
    }

    /// The wire bytes of a known frame (bit-identical to what was parsed); `None` for
    /// [`Frame::Unknown`], whose payload is not kept.
    pub fn encode(&self) -> Option<Vec<u8>> {
        match self {
            Frame::GimbalState { seq, packet } => Some(packet.encode(*seq)),
            Frame::AimCommand { seq, packet } => Some(packet.encode(*seq)),
            Frame::Unknown { .. } => None,
        }
    }

    /// Equality of the wire representation (floats compared by bit pattern).
    pub fn bitwise_eq(&self, other: &Frame) -> bool {
        match (self, other) {
            (
                Frame::GimbalState { seq: a, packet: p },
                Frame::GimbalState { seq: b, packet: q },
            ) => a == b && p.to_bytes() == q.to_bytes(),
            (Frame::AimCommand { seq: a, packet: p }, Frame::AimCommand { seq: b, packet: q }) => {
                a == b && p.to_bytes() == q.to_bytes()
            }
            (a @ Frame::Unknown { .. }, b @ Frame::Unknown { .. }) => a == b,
            _ => false,
        }
    }
}

/// Decodes the one frame that starts at `bytes[0]` (no scanning) and returns it with its length
/// in bytes. Checks, in order: SOF, header CRC-8, `data_len` ≤ [`MAX_DATA_LEN`], `data_len` of a
/// known `cmd_id`, CRC-16; [`ProtocolError::Incomplete`] when `bytes` ends before the next check
/// can run. Trailing bytes after the frame are ignored.
pub fn decode_frame(bytes: &[u8]) -> Result<(Frame, usize), ProtocolError> {
    let available = bytes.len();
    match bytes.first() {
        None => {
            return Err(ProtocolError::Incomplete {
                needed: HEADER_LEN,
                available,
            })
        }
        Some(&b) if b != SOF => return Err(ProtocolError::NoSof),
        Some(_) => {}
    }
    if available < HEADER_LEN {
        return Err(ProtocolError::Incomplete {
            needed: HEADER_LEN,
            available,
        });
    }
    let computed = crc8(&bytes[..HEADER_LEN - 1]);
    let received = bytes[HEADER_LEN - 1];
    if computed != received {
        return Err(ProtocolError::HeaderCrc { computed, received });
    }
    let len = usize::from(u16::from_le_bytes([bytes[1], bytes[2]]));
    if len > MAX_DATA_LEN {
        return Err(ProtocolError::DataTooLong { len });
    }
    let data_start = HEADER_LEN + CMD_ID_LEN;
    if available < data_start {
        return Err(ProtocolError::Incomplete {
            needed: data_start,
            available,
        });
    }
    let cmd_id = u16::from_le_bytes([bytes[5], bytes[6]]);
    if let Some(expected) = known_data_len(cmd_id) {
        if expected != len {
            return Err(ProtocolError::WrongLength {
                cmd_id,
                expected,
                actual: len,
            });
        }
    }
    let frame_len = len + FRAME_OVERHEAD;
    if available < frame_len {
        return Err(ProtocolError::Incomplete {
            needed: frame_len,
            available,
        });
    }
    let body_end = frame_len - TAIL_LEN;
    let computed = crc16(&bytes[..body_end]);
    let received = u16::from_le_bytes([bytes[body_end], bytes[body_end + 1]]);
    if computed != received {
        return Err(ProtocolError::BodyCrc { computed, received });
    }
    let seq = bytes[3];
    let data = &bytes[data_start..body_end];
    let frame = match cmd_id {
        CMD_GIMBAL_STATE => Frame::GimbalState {
            seq,
            packet: GimbalStatePacket::decode(data)?,
        },
        CMD_AIM_COMMAND => Frame::AimCommand {
            seq,
            packet: AimCommandPacket::decode(data)?,
        },
        _ => Frame::Unknown {
            seq,
            cmd_id,
            len: len as u16,
        },
    };
    Ok((frame, frame_len))
}

/// Counters of a [`FrameParser`] since creation (or [`FrameParser::reset_stats`]).
///
/// Accounting identity: `bytes_received` = bytes of returned frames + `bytes_discarded` +
/// [`FrameParser::buffered`]. Serialises as an object keyed by the field names, in this order
/// (`hawkeye bench serial --json` prints it as its `parser`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct ParserStats {
    /// Bytes pushed into the parser.
    pub bytes_received: u64,
    /// CRC-valid frames returned, known and unknown `cmd_id` alike.
    pub frames_ok: u64,
    /// Candidates rejected by the header CRC-8.
    pub crc8_errors: u64,
    /// Candidates rejected by the frame CRC-16.
    pub crc16_errors: u64,
    /// Candidates with `data_len` > [`MAX_DATA_LEN`] or the wrong `data_len` for a known `cmd_id`.
    pub bad_length: u64,
    /// Returned frames with an unknown `cmd_id` (a subset of `frames_ok`).
    pub unknown_cmd: u64,
    /// Bytes dropped without being part of a returned frame: garbage skipped while scanning for
    /// SOF, the SOF byte of every rejected candidate, and buffer-overflow evictions.
    pub bytes_discarded: u64,
    /// Bytes evicted because the buffer cap was reached (a subset of `bytes_discarded`); non-zero
    /// means the caller pushed faster than it drained.
    pub bytes_overflowed: u64,
}

/// Streaming frame parser with a bounded buffer.
///
/// Pull API: [`push`](Self::push) received bytes, then call [`next_frame`](Self::next_frame)
/// until it returns `None` (or iterate [`frames`](Self::frames)); a frame split across pushes is
/// returned once its last byte has arrived. The buffer holds at most
/// [`capacity`](Self::capacity) bytes: a push that would exceed it evicts the oldest bytes
/// (counted in [`ParserStats::bytes_overflowed`]). Draining after every push of at most
/// `capacity - MAX_FRAME_LEN` bytes never overflows, and [`feed`](Self::feed) does exactly that
/// for a slice of any size. The parser never panics on any input.
#[derive(Debug, Clone)]
pub struct FrameParser {
    buf: Vec<u8>,
    /// Index in `buf` of the first unparsed byte.
    start: usize,
    capacity: usize,
    /// Stream offset (bytes since creation) of `buf[start]`.
    offset: u64,
    stats: ParserStats,
}

impl Default for FrameParser {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameParser {
    /// A parser with a [`DEFAULT_BUFFER_CAPACITY`] (4 KiB) buffer.
    pub fn new() -> Self {
        Self::with_capacity(DEFAULT_BUFFER_CAPACITY)
    }

    /// A parser whose buffer holds at most `capacity` bytes (raised to [`MAX_FRAME_LEN`] so that
    /// the largest frame fits).
    pub fn with_capacity(capacity: usize) -> Self {
        let capacity = capacity.max(MAX_FRAME_LEN);
        Self {
            buf: Vec::with_capacity(capacity),
            start: 0,
            capacity,
            offset: 0,
            stats: ParserStats::default(),
        }
    }

    /// The buffer cap, bytes.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Bytes pushed but not yet returned or discarded (≤ [`capacity`](Self::capacity)).
    pub fn buffered(&self) -> usize {
        self.buf.len() - self.start
    }

    /// The counters.
    pub fn stats(&self) -> &ParserStats {
        &self.stats
    }

    /// Zeroes the counters (the buffer is kept).
    pub fn reset_stats(&mut self) {
        self.stats = ParserStats::default();
    }

    /// Drops every buffered byte (counted as discarded), e.g. after the port was reopened.
    pub fn clear(&mut self) {
        let n = self.buffered();
        self.discard(n);
        self.buf.clear();
        self.start = 0;
    }

    fn discard(&mut self, n: usize) {
        self.start += n;
        self.offset += n as u64;
        self.stats.bytes_discarded += n as u64;
    }

    fn overflow(&mut self, n: usize) {
        self.discard(n);
        self.stats.bytes_overflowed += n as u64;
    }

    /// Appends received bytes. If the buffer would exceed its cap, the oldest bytes are evicted
    /// (and counted); frames are not parsed until [`next_frame`](Self::next_frame) is called.
    pub fn push(&mut self, bytes: &[u8]) {
        self.stats.bytes_received += bytes.len() as u64;
        let mut bytes = bytes;
        if bytes.len() > self.capacity {
            // Only the newest `capacity` bytes can be kept: drop the whole buffer and the head.
            let excess = bytes.len() - self.capacity;
            let buffered = self.buffered();
            self.overflow(buffered);
            self.offset += excess as u64;
            self.stats.bytes_discarded += excess as u64;
            self.stats.bytes_overflowed += excess as u64;
            bytes = &bytes[excess..];
            tracing::debug!(
                dropped = buffered + excess,
                "serial parser buffer overflow: oldest bytes dropped"
            );
        } else {
            let over = (self.buffered() + bytes.len()).saturating_sub(self.capacity);
            if over > 0 {
                self.overflow(over);
                tracing::debug!(
                    dropped = over,
                    "serial parser buffer overflow: oldest bytes dropped"
                );
            }
        }
        if self.start > 0 {
            self.buf.drain(..self.start);
            self.start = 0;
        }
        self.buf.extend_from_slice(bytes);
    }

    /// The next complete, CRC-valid frame in the buffer, or `None` when more bytes are needed.
    pub fn next_frame(&mut self) -> Option<Frame> {
        self.next_frame_with_offset().map(|(_, f)| f)
    }

    /// Like [`next_frame`](Self::next_frame), with the stream offset of the frame's SOF byte
    /// (bytes since the parser was created, counting bytes later discarded).
    pub fn next_frame_with_offset(&mut self) -> Option<(u64, Frame)> {
        loop {
            let avail = &self.buf[self.start..];
            match avail.iter().position(|&b| b == SOF) {
                Some(0) => {}
                Some(i) => self.discard(i),
                None => {
                    let n = avail.len();
                    self.discard(n);
                    self.buf.clear();
                    self.start = 0;
                    return None;
                }
            }
            match decode_frame(&self.buf[self.start..]) {
                Ok((frame, len)) => {
                    let at = self.offset;
                    self.start += len;
                    self.offset += len as u64;
                    self.stats.frames_ok += 1;
                    if matches!(frame, Frame::Unknown { .. }) {
                        self.stats.unknown_cmd += 1;
                    }
                    return Some((at, frame));
                }
                Err(ProtocolError::Incomplete { .. }) => return None,
                Err(e) => {
                    match e {
                        ProtocolError::HeaderCrc { .. } => self.stats.crc8_errors += 1,
                        ProtocolError::BodyCrc { .. } => self.stats.crc16_errors += 1,
                        _ => self.stats.bad_length += 1,
                    }
                    tracing::trace!(offset = self.offset, error = %e, "serial frame rejected");
                    // Drop just the SOF byte: a frame may start inside the rejected candidate.
                    self.discard(1);
                }
            }
        }
    }

    /// Iterator over the frames currently complete in the buffer (ends when more bytes are
    /// needed; push more and iterate again).
    pub fn frames(&mut self) -> impl Iterator<Item = Frame> + '_ {
        std::iter::from_fn(move || self.next_frame())
    }

    /// Push-and-drain for a slice of any size: calls `on_frame` for every frame completed by
    /// `bytes`, in stream order, pushing in pieces that fit the buffer so nothing overflows.
    pub fn feed(&mut self, bytes: &[u8], mut on_frame: impl FnMut(Frame)) {
        let mut rest = bytes;
        loop {
            // After a drain at most one incomplete candidate (< MAX_FRAME_LEN ≤ capacity bytes)
            // is buffered, so `room` is positive from the second round on.
            let room = self.capacity - self.buffered();
            let take = room.min(rest.len());
            self.push(&rest[..take]);
            rest = &rest[take..];
            while let Some(f) = self.next_frame() {
                on_frame(f);
            }
            if rest.is_empty() {
                break;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    // ---------- helpers ----------

    fn gimbal_sample() -> GimbalStatePacket {
        GimbalStatePacket {
            mcu_time_us: 0x0403_0201,
            q_w: 1.0,
            q_x: -0.5,
            q_y: 0.25,
            q_z: 2.0,
            yaw_rate: 3.0,
            pitch_rate: -1.5,
            bullet_speed: 27.5,
            mode: 1,
            enemy_color: 1,
            flags: FLAG_RESET_TRACKER,
            reserved: 0,
        }
    }

    fn aim_sample() -> AimCommandPacket {
        AimCommandPacket {
            latency_us: 5_000,
            yaw: 0.5,
            pitch: -0.125,
            yaw_velocity: 4.0,
            pitch_velocity: -0.75,
            fire: 1,
            target: 3,
            track_state: 2,
            reserved: 0,
            distance: 6.5,
        }
    }

    fn hex(bytes: &[u8]) -> String {
        bytes.iter().map(|b| format!("{b:02x}")).collect()
    }

    fn same(a: &[(u64, Frame)], b: &[(u64, Frame)]) -> bool {
        a.len() == b.len()
            && a.iter()
                .zip(b)
                .all(|((oa, fa), (ob, fb))| oa == ob && fa.bitwise_eq(fb))
    }

    /// Pushes `stream` in chunks (sizes cycled from `chunks`, each clamped to 1..=3000 so the
    /// default 4 KiB buffer never overflows) and drains after each push.
    fn run_chunked(stream: &[u8], chunks: &[usize]) -> (Vec<(u64, Frame)>, FrameParser) {
        let mut p = FrameParser::new();
        let mut out = Vec::new();
        let mut pos = 0;
        let mut k = 0;
        while pos < stream.len() {
            let c = chunks.get(k % chunks.len().max(1)).copied().unwrap_or(1);
            let c = c.clamp(1, 3000).min(stream.len() - pos);
            k += 1;
            p.push(&stream[pos..pos + c]);
            pos += c;
            while let Some(x) = p.next_frame_with_offset() {
                out.push(x);
            }
        }
        (out, p)
    }

    /// Independent whole-slice model of the parser: at each position, accept a frame that
    /// checks, otherwise advance one byte; stop where the parser would wait for more bytes.
    fn reference_scan(s: &[u8]) -> Vec<(u64, Frame)> {
        let mut out = Vec::new();
        let mut i = 0;
        while i < s.len() {
            let c = &s[i..];
            if c[0] != SOF {
                i += 1;
                continue;
            }
            if c.len() < 5 {
                break;
            }
            if crc8(&c[..4]) != c[4] {
                i += 1;
                continue;
            }
            let len = usize::from(u16::from_le_bytes([c[1], c[2]]));
            if len > MAX_DATA_LEN {
                i += 1;
                continue;
            }
            if c.len() < 7 {
                break;
            }
            let cmd = u16::from_le_bytes([c[5], c[6]]);
            let want = match cmd {
                1 => Some(36),
                2 => Some(28),
                _ => None,
            };
            if want.is_some_and(|w| w != len) {
                i += 1;
                continue;
            }
            let n = len + 9;
            if c.len() < n {
                break;
            }
            if crc16(&c[..n - 2]) != u16::from_le_bytes([c[n - 2], c[n - 1]]) {
                i += 1;
                continue;
            }
            let seq = c[3];
            let frame = match cmd {
                1 => Frame::GimbalState {
                    seq,
                    packet: GimbalStatePacket::from_bytes(c[7..43].try_into().unwrap()),
                },
                2 => Frame::AimCommand {
                    seq,
                    packet: AimCommandPacket::from_bytes(c[7..35].try_into().unwrap()),
                },
                _ => Frame::Unknown {
                    seq,
                    cmd_id: cmd,
                    len: len as u16,
                },
            };
            out.push((i as u64, frame));
            i += n;
        }
        out
    }

    /// Every accepted frame is exactly the bytes at its offset: known frames re-encode to them,
    /// unknown ones pass both CRCs there.
    fn assert_frames_are_the_bytes(stream: &[u8], frames: &[(u64, Frame)]) {
        for (at, f) in frames {
            let at = *at as usize;
            let n = f.frame_len();
            let wire = &stream[at..at + n];
            match f.encode() {
                Some(bytes) => assert_eq!(bytes, wire, "frame at {at} re-encodes differently"),
                None => {
                    assert_eq!(wire[0], SOF);
                    assert_eq!(crc8(&wire[..4]), wire[4]);
                    assert_eq!(
                        crc16(&wire[..n - 2]),
                        u16::from_le_bytes([wire[n - 2], wire[n - 1]])
                    );
                    assert_eq!(usize::from(u16::from_le_bytes([wire[1], wire[2]])), n - 9);
                    assert_eq!(u16::from_le_bytes([wire[5], wire[6]]), f.cmd_id());
                    assert_eq!(wire[3], f.seq());
                }
            }
        }
    }

    fn assert_accounting(p: &FrameParser, frames: &[(u64, Frame)]) {
        let s = p.stats();
        let in_frames: u64 = frames.iter().map(|(_, f)| f.frame_len() as u64).sum();
        assert_eq!(
            s.bytes_received,
            in_frames + s.bytes_discarded + p.buffered() as u64
        );
        assert_eq!(s.frames_ok, frames.len() as u64);
        assert!(p.buffered() <= p.capacity());
    }

    fn arb_f32() -> BoxedStrategy<f32> {
        prop_oneof![
            6 => any::<u32>().prop_map(f32::from_bits),
            2 => any::<f32>(),
            1 => Just(f32::NAN),
            1 => Just(f32::from_bits(0x7F80_0001)), // signalling NaN
            1 => Just(f32::NEG_INFINITY),
            1 => Just(-0.0f32),
        ]
        .boxed()
    }

    fn arb_gimbal() -> BoxedStrategy<GimbalStatePacket> {
        (
            any::<u32>(),
            prop::array::uniform7(arb_f32()),
            prop::array::uniform4(any::<u8>()),
        )
            .prop_map(|(t, f, b)| GimbalStatePacket {
                mcu_time_us: t,
                q_w: f[0],
                q_x: f[1],
                q_y: f[2],
                q_z: f[3],
                yaw_rate: f[4],
                pitch_rate: f[5],
                bullet_speed: f[6],
                mode: b[0],
                enemy_color: b[1],
                flags: b[2],
                reserved: b[3],
            })
            .boxed()
    }

    fn arb_aim() -> BoxedStrategy<AimCommandPacket> {
        (
            any::<u32>(),
            prop::array::uniform5(arb_f32()),
            prop::array::uniform4(any::<u8>()),
        )
            .prop_map(|(t, f, b)| AimCommandPacket {
                latency_us: t,
                yaw: f[0],
                pitch: f[1],
                yaw_velocity: f[2],
                pitch_velocity: f[3],
                fire: b[0],
                target: b[1],
                track_state: b[2],
                reserved: b[3],
                distance: f[4],
            })
            .boxed()
    }

    /// A valid frame and its wire bytes: GimbalState, AimCommand or an unknown cmd_id.
    fn arb_wire_frame() -> BoxedStrategy<(Frame, Vec<u8>)> {
        prop_oneof![
            4 => (any::<u8>(), arb_gimbal()).prop_map(|(seq, packet)| {
                (Frame::GimbalState { seq, packet }, packet.encode(seq))
            }),
            3 => (any::<u8>(), arb_aim()).prop_map(|(seq, packet)| {
                (Frame::AimCommand { seq, packet }, packet.encode(seq))
            }),
            1 => (
                any::<u8>(),
                any::<u16>().prop_filter("unknown id", |c| known_data_len(*c).is_none()),
                prop::collection::vec(any::<u8>(), 0..=MAX_DATA_LEN),
            )
                .prop_map(|(seq, cmd_id, data)| {
                    let mut bytes = Vec::new();
                    encode_frame(cmd_id, seq, &data, &mut bytes).unwrap();
                    let len = data.len() as u16;
                    (Frame::Unknown { seq, cmd_id, len }, bytes)
                }),
        ]
        .boxed()
    }

    /// Adversarial noise pieces: random bytes, valid frames, truncated frames, bit-flipped
    /// frames, headers with a valid CRC-8 and a garbage body, wrong-length known frames.
    fn arb_noise_piece() -> BoxedStrategy<Vec<u8>> {
        prop_oneof![
            prop::collection::vec(any::<u8>(), 0..64),
            prop::collection::vec(prop_oneof![Just(SOF), any::<u8>()], 0..32),
            arb_wire_frame().prop_map(|(_, b)| b),
            (arb_wire_frame(), any::<prop::sample::Index>()).prop_map(|((_, b), i)| {
                let k = i.index(b.len());
                b[..k].to_vec()
            }),
            (arb_wire_frame(), any::<prop::sample::Index>(), 0u8..8).prop_map(
                |((_, mut b), i, bit)| {
                    let k = i.index(b.len());
                    b[k] ^= 1 << bit;
                    b
                }
            ),
            (
                any::<u16>(),
                any::<u8>(),
                prop::collection::vec(any::<u8>(), 0..300)
            )
                .prop_map(|(len, seq, body)| {
                    let l = len.to_le_bytes();
                    let mut v = vec![SOF, l[0], l[1], seq];
                    v.push(crc8(&v));
                    v.extend(body);
                    v
                }),
            (
                any::<u8>(),
                prop::sample::select(vec![0usize, 1, 27, 28, 35, 37, 200])
            )
                .prop_map(|(seq, len)| {
                    let mut v = Vec::new();
                    write_frame(&mut v, CMD_GIMBAL_STATE, seq, &vec![0x5A; len]);
                    v
                }),
        ]
        .boxed()
    }

    // ---------- CRCs and layout ----------

    #[test]
    fn crc8_check_value() {
        assert_eq!(crc8(b"123456789"), 0x0B);
        assert_eq!(crc8(b"123456789"), CRC8_HEADER.check);
    }

    #[test]
    fn crc16_check_value() {
        assert_eq!(crc16(b"123456789"), 0x6F91);
        assert_eq!(crc16(b"123456789"), CRC16_FRAME.check);
        assert_eq!(CRC16_FRAME.poly, 0x1021);
        assert_eq!(CRC16_FRAME.init, 0xFFFF);
        assert_eq!((CRC16_FRAME.refin, CRC16_FRAME.refout), (true, true));
        assert_eq!(CRC16_FRAME.xorout, 0);
    }

    #[test]
    fn crc_residues() {
        let mut m = b"123456789".to_vec();
        m.push(0x0B);
        assert_eq!(crc8(&m), CRC8_HEADER.residue);
        let mut m = b"123456789".to_vec();
        m.extend_from_slice(&0x6F91u16.to_le_bytes());
        assert_eq!(crc16(&m), CRC16_FRAME.residue);
    }

    #[test]
    fn gimbal_state_frame_layout_is_pinned() {
        let p = gimbal_sample();
        let frame = p.encode(7);
        assert_eq!(frame.len(), 45);
        let mut expect = vec![0xA5, 36, 0, 7];
        expect.push(crc8(&expect));
        expect.extend_from_slice(&[0x01, 0x00]);
        expect.extend_from_slice(&[0x01, 0x02, 0x03, 0x04]);
        for v in [1.0f32, -0.5, 0.25, 2.0, 3.0, -1.5, 27.5] {
            expect.extend_from_slice(&v.to_le_bytes());
        }
        expect.extend_from_slice(&[1, 1, 1, 0]);
        let c = crc16(&expect);
        expect.extend_from_slice(&c.to_le_bytes());
        assert_eq!(frame, expect);
        // Golden bytes for firmware authors.
        assert_eq!(
            hex(&frame),
            "a52400074a010001020304\
             0000803f000000bf0000803e00000040000040400000c0bf0000dc41\
             01010100e310"
        );
    }

    #[test]
    fn aim_command_frame_layout_is_pinned() {
        let p = aim_sample();
        let frame = p.encode(0xFF);
        assert_eq!(frame.len(), 37);
        let mut expect = vec![0xA5, 28, 0, 0xFF];
        expect.push(crc8(&expect));
        expect.extend_from_slice(&[0x02, 0x00]);
        expect.extend_from_slice(&5_000u32.to_le_bytes());
        for v in [0.5f32, -0.125, 4.0, -0.75] {
            expect.extend_from_slice(&v.to_le_bytes());
        }
        expect.extend_from_slice(&[1, 3, 2, 0]);
        expect.extend_from_slice(&6.5f32.to_le_bytes());
        let c = crc16(&expect);
        expect.extend_from_slice(&c.to_le_bytes());
        assert_eq!(frame, expect);
        assert_eq!(
            hex(&frame),
            "a51c00ff070200881300000000003f000000be00008040000040bf\
             010302000000d040d302"
        );
    }

    #[test]
    fn packets_decode_from_data_slices() {
        let g = gimbal_sample();
        assert_eq!(GimbalStatePacket::decode(&g.to_bytes()), Ok(g));
        assert!(g.reset_tracker());
        let a = aim_sample();
        assert_eq!(AimCommandPacket::decode(&a.to_bytes()), Ok(a));
        assert_eq!(
            GimbalStatePacket::decode(&[0; 35]),
            Err(ProtocolError::WrongLength {
                cmd_id: 1,
                expected: 36,
                actual: 35
            })
        );
        assert!(AimCommandPacket::decode(&[0; 29]).is_err());
    }

    #[test]
    fn encode_frame_rejects_bad_lengths() {
        let mut out = Vec::new();
        assert_eq!(
            encode_frame(0x0301, 0, &[0; MAX_DATA_LEN + 1], &mut out),
            Err(ProtocolError::DataTooLong { len: 257 })
        );
        assert!(encode_frame(CMD_GIMBAL_STATE, 0, &[0; 28], &mut out).is_err());
        assert!(out.is_empty());
        encode_frame(0x0301, 0, &[0; MAX_DATA_LEN], &mut out).unwrap();
        assert_eq!(out.len(), MAX_FRAME_LEN);
    }

    #[test]
    fn decode_frame_reports_each_check() {
        let f = gimbal_sample().encode(3);
        assert!(matches!(
            decode_frame(&f),
            Ok((Frame::GimbalState { seq: 3, .. }, 45))
        ));
        assert_eq!(decode_frame(&f[1..]), Err(ProtocolError::NoSof));
        assert!(matches!(
            decode_frame(&f[..44]),
            Err(ProtocolError::Incomplete { needed: 45, .. })
        ));
        let mut bad = f.clone();
        bad[4] ^= 1;
        assert!(matches!(
            decode_frame(&bad),
            Err(ProtocolError::HeaderCrc { .. })
        ));
        let mut bad = f.clone();
        bad[20] ^= 0x80;
        assert!(matches!(
            decode_frame(&bad),
            Err(ProtocolError::BodyCrc { .. })
        ));
        let mut long = vec![SOF, 0x01, 0x01, 0];
        long.push(crc8(&long));
        assert_eq!(
            decode_frame(&long),
            Err(ProtocolError::DataTooLong { len: 257 })
        );
    }

    #[test]
    fn nan_and_out_of_range_values_decode_unchanged() {
        let mut g = gimbal_sample();
        g.q_w = f32::NAN;
        g.mode = 200;
        g.reserved = 0xEE;
        let (f, _) = decode_frame(&g.encode(1)).unwrap();
        match f {
            Frame::GimbalState { packet, .. } => {
                assert!(packet.q_w.is_nan());
                assert_eq!(packet.to_bytes(), g.to_bytes());
            }
            other => panic!("unexpected {other:?}"),
        }
    }

    // ---------- parser behaviour ----------

    #[test]
    fn parser_resyncs_after_garbage_and_exposes_seq() {
        let mut s = vec![0x00, 0xA5, 0x13, 0xA5, 0xA5, 0xFF];
        s.extend(gimbal_sample().encode(255));
        s.extend([0x42; 17]);
        s.extend(aim_sample().encode(0));
        s.extend(gimbal_sample().encode(0));
        let (frames, p) = run_chunked(&s, &[1]);
        let seqs: Vec<(u16, u8)> = frames.iter().map(|(_, f)| (f.cmd_id(), f.seq())).collect();
        assert_eq!(seqs, vec![(1, 255), (2, 0), (1, 0)]);
        assert_eq!(frames[0].0, 6);
        assert_accounting(&p, &frames);
        assert_eq!(p.stats().frames_ok, 3);
    }

    #[test]
    fn header_crc_failure_drops_only_the_sof() {
        // A lone 0xA5 right before a frame: its "header" is A5 A5 24 00 07 → CRC-8 fails.
        let mut s = vec![SOF];
        s.extend(gimbal_sample().encode(9));
        let mut p = FrameParser::new();
        p.push(&s);
        let frames: Vec<Frame> = p.frames().collect();
        assert_eq!(frames.len(), 1);
        assert_eq!(p.stats().crc8_errors, 1);
        assert_eq!(p.stats().bytes_discarded, 1);
    }

    #[test]
    fn body_crc_failure_then_adjacent_and_embedded_frames_are_found() {
        let good = gimbal_sample().encode(1);
        let mut corrupt = good.clone();
        corrupt[30] ^= 0x10;
        // A bogus unknown-cmd header (valid CRC-8, len 200) whose "data" holds a real frame.
        let mut bogus = vec![SOF, 200, 0, 0];
        bogus.push(crc8(&bogus));
        bogus.extend_from_slice(&[0x01, 0x03]);
        let mut s = corrupt.clone();
        s.extend(&good);
        s.extend(&bogus);
        s.extend(aim_sample().encode(2));
        s.extend([0u8; 250]);
        let frames = reference_scan(&s);
        let (got, p) = run_chunked(&s, &[7, 1, 100]);
        assert!(same(&got, &frames));
        let ids: Vec<u16> = got.iter().map(|(_, f)| f.cmd_id()).collect();
        assert_eq!(ids, vec![1, 2]);
        assert_eq!(got[0].0, 45);
        assert_eq!(got[1].0, 90 + bogus.len() as u64);
        assert!(p.stats().crc16_errors >= 2);
        assert_accounting(&p, &got);
    }

    #[test]
    fn false_header_delays_but_never_loses_the_next_frame() {
        // A stray 0xA5 whose header passes the CRC-8 (data_len 100); its cmd_id comes from the
        // next frame's first bytes (0x24A5, unknown), so the parser must wait for 109 bytes.
        let mut fake = vec![SOF, 100, 0, 0];
        fake.push(crc8(&fake));
        let good = gimbal_sample().encode(1);
        let mut p = FrameParser::new();
        p.push(&fake);
        p.push(&good);
        assert_eq!(p.next_frame_with_offset(), None);
        p.push(&[0u8; 100]);
        let (at, f) = p.next_frame_with_offset().unwrap();
        assert_eq!((at, f.seq()), (5, 1));
        assert_eq!(p.stats().crc16_errors, 1);
    }

    #[test]
    fn wrong_length_for_known_cmd_is_rejected() {
        let mut s = Vec::new();
        write_frame(&mut s, CMD_GIMBAL_STATE, 0, &[0; 28]); // CRC-valid, but 28 ≠ 36
        write_frame(&mut s, CMD_AIM_COMMAND, 0, &[0; 36]); // CRC-valid, but 36 ≠ 28
        let mut long = vec![SOF, 0x2C, 0x01, 0]; // data_len 300
        long.push(crc8(&long));
        s.extend(long);
        s.extend(gimbal_sample().encode(5));
        let mut p = FrameParser::new();
        p.push(&s);
        let frames: Vec<Frame> = p.frames().collect();
        assert_eq!(frames.len(), 1);
        assert_eq!(frames[0].seq(), 5);
        assert_eq!(p.stats().bad_length, 3);
        // Rejected as soon as cmd_id is known, not after waiting for the claimed 200 bytes.
        let mut hdr = vec![SOF, 200, 0, 0];
        hdr.push(crc8(&hdr));
        hdr.extend_from_slice(&CMD_GIMBAL_STATE.to_le_bytes());
        let mut p = FrameParser::new();
        p.push(&hdr);
        p.push(&gimbal_sample().encode(8));
        assert_eq!(p.next_frame().map(|f| f.seq()), Some(8));
        assert_eq!(p.stats().bad_length, 1);
    }

    #[test]
    fn unknown_cmd_is_skipped_by_length() {
        let mut s = Vec::new();
        // Payload full of valid-looking frames: skipped as a whole, not parsed inside.
        let inner = gimbal_sample().encode(1);
        encode_frame(0x0301, 4, &inner, &mut s).unwrap();
        encode_frame(0x0000, 5, &[], &mut s).unwrap();
        s.extend(gimbal_sample().encode(6));
        let mut p = FrameParser::new();
        p.push(&s);
        let frames: Vec<Frame> = p.frames().collect();
        assert_eq!(
            frames[..2],
            [
                Frame::Unknown {
                    seq: 4,
                    cmd_id: 0x0301,
                    len: 45
                },
                Frame::Unknown {
                    seq: 5,
                    cmd_id: 0,
                    len: 0
                },
            ]
        );
        assert_eq!(frames.len(), 3);
        assert_eq!(p.stats().unknown_cmd, 2);
        assert_eq!(p.stats().frames_ok, 3);
    }

    #[test]
    fn buffer_is_capped_and_overflow_is_counted() {
        let mut p = FrameParser::new();
        let mut s = vec![0x11u8; 10_000];
        s.extend(gimbal_sample().encode(3));
        // One huge push without draining: only the newest 4 KiB are kept.
        p.push(&s);
        assert_eq!(p.buffered(), DEFAULT_BUFFER_CAPACITY);
        assert_eq!(p.stats().bytes_overflowed, (s.len() - 4096) as u64);
        let got: Vec<(u64, Frame)> = std::iter::from_fn(|| p.next_frame_with_offset()).collect();
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].0, 10_000);
        assert_accounting(&p, &got);
        // Many small pushes without draining.
        let mut p = FrameParser::with_capacity(0);
        assert_eq!(p.capacity(), MAX_FRAME_LEN);
        for _ in 0..100 {
            p.push(&[SOF; 7]);
            assert!(p.buffered() <= MAX_FRAME_LEN);
        }
        assert_eq!(p.stats().bytes_overflowed, 700 - MAX_FRAME_LEN as u64);
        p.clear();
        assert_eq!(p.buffered(), 0);
        assert_eq!(p.stats().bytes_discarded, 700);
    }

    #[test]
    fn feed_handles_huge_slices_without_loss() {
        let mut s = Vec::new();
        for i in 0..30_000u32 {
            gimbal_sample().encode_into(i as u8, &mut s);
            if i % 3 == 0 {
                s.push(0xA5);
            }
        }
        let mut p = FrameParser::new();
        let mut n = 0u32;
        p.feed(&s, |f| {
            assert_eq!(f.seq(), n as u8);
            n += 1;
        });
        assert_eq!(n, 30_000);
        assert_eq!(p.stats().bytes_overflowed, 0);
        assert_eq!(p.stats().bytes_received, s.len() as u64);
        // A full buffer before feed is drained first.
        let mut p = FrameParser::new();
        p.push(&[0x00; 5000]);
        let mut m = 0;
        p.feed(&gimbal_sample().encode(1), |_| m += 1);
        assert_eq!(m, 1);
    }

    // ---------- properties ----------

    proptest! {
        // No regression files are written into the source tree; a failure prints its minimal
        // input, which can be pinned as a unit test.
        #![proptest_config(ProptestConfig {
            failure_persistence: None,
            ..ProptestConfig::default()
        })]

        /// (1) Any packet values, any seq: encode → parse gives the same frame, bit for bit.
        #[test]
        fn prop_round_trip_any_values(
            frames in prop::collection::vec(arb_wire_frame(), 1..8),
            chunk in 1usize..64,
        ) {
            let mut s = Vec::new();
            let mut expect = Vec::new();
            for (f, b) in &frames {
                expect.push((s.len() as u64, *f));
                s.extend(b);
            }
            let (got, p) = run_chunked(&s, &[chunk]);
            prop_assert!(same(&got, &expect), "got {:?}", got);
            for (_, f) in &got {
                if let Some(b) = f.encode() {
                    let (g, n) = decode_frame(&b).unwrap();
                    prop_assert!(g.bitwise_eq(f));
                    prop_assert_eq!(n, b.len());
                }
            }
            prop_assert_eq!(p.buffered(), 0);
            assert_accounting(&p, &got);
        }

        /// (2) Random bytes: no panic, and every accepted frame is CRC-valid and re-encodes to
        /// exactly the bytes it was parsed from; the parser matches the reference model.
        #[test]
        fn prop_random_bytes_never_panic_and_only_valid_frames(
            s in prop::collection::vec(any::<u8>(), 0..4096),
            chunks in prop::collection::vec(1usize..700, 1..8),
        ) {
            let (got, p) = run_chunked(&s, &chunks);
            assert_frames_are_the_bytes(&s, &got);
            prop_assert!(same(&got, &reference_scan(&s)));
            assert_accounting(&p, &got);
        }

        /// (2b) Adversarial noise (valid, truncated, bit-flipped, wrong-length and fake-header
        /// pieces): the streaming parser equals the whole-slice reference model for any chunking,
        /// `feed` agrees, and every accepted frame is exactly its bytes.
        #[test]
        fn prop_structured_noise_matches_reference(
            pieces in prop::collection::vec(arb_noise_piece(), 0..24),
            chunks in prop::collection::vec(1usize..400, 1..8),
        ) {
            let s: Vec<u8> = pieces.concat();
            let (got, p) = run_chunked(&s, &chunks);
            prop_assert!(same(&got, &reference_scan(&s)));
            assert_frames_are_the_bytes(&s, &got);
            assert_accounting(&p, &got);
            let mut fed = Vec::new();
            let mut q = FrameParser::new();
            q.feed(&s, |f| fed.push(f));
            prop_assert_eq!(fed.len(), got.len());
            prop_assert!(fed.iter().zip(&got).all(|(a, (_, b))| a.bitwise_eq(b)));
        }

        /// (3) A single-bit flip anywhere in a valid frame: that frame is never accepted (CRC-8
        /// and CRC-16 detect every single-bit error), and the next frame is still recovered.
        #[test]
        fn prop_single_bit_flip_never_accepted(
            (frame, bytes) in arb_wire_frame(),
            (next, next_bytes) in arb_wire_frame(),
        ) {
            let mut skipped = 0;
            for bit in 0..bytes.len() * 8 {
                let mut s = bytes.clone();
                s[bit / 8] ^= 1 << (bit % 8);
                s.extend(&next_bytes);
                // Padding resolves any pending candidate (a false header with a valid CRC-8
                // inside the flipped frame waits for up to MAX_FRAME_LEN bytes).
                s.extend([0u8; MAX_FRAME_LEN]);
                let (got, p) = run_chunked(&s, &[13]);
                prop_assert!(same(&got, &reference_scan(&s)));
                prop_assert!(got.iter().all(|(at, _)| *at != 0), "flipped frame accepted");
                prop_assert!(got.iter().all(|(_, f)| !f.bitwise_eq(&frame) || f.bitwise_eq(&next)));
                let want = (bytes.len() as u64, next);
                if got.last().is_some_and(|(at, f)| *at == want.0 && f.bitwise_eq(&want.1)) {
                    assert_accounting(&p, &got);
                } else {
                    // Only possible if the flipped bytes plus `next` hold an accidental valid
                    // frame that overlaps `next` (the reference model agrees, checked above).
                    skipped += 1;
                }
            }
            prop_assert!(skipped <= 1, "next frame lost after {} flips", skipped);
        }

        /// (4) A frame truncated at any point, followed by a complete frame: no panic, nothing
        /// from the truncated one is accepted, and the complete frame is recovered.
        #[test]
        fn prop_truncation_then_recovery(
            (_, bytes) in arb_wire_frame(),
            (next, next_bytes) in arb_wire_frame(),
            cut in any::<prop::sample::Index>(),
            chunk in 1usize..80,
        ) {
            let k = cut.index(bytes.len());
            let mut s = bytes[..k].to_vec();
            s.extend(&next_bytes);
            // Padding resolves the truncated frame's pending candidate, which waits for its
            // claimed length (up to MAX_FRAME_LEN bytes) before its CRC-16 can fail.
            s.extend([0u8; MAX_FRAME_LEN]);
            let expect = vec![(k as u64, next)];
            // The truncated head's CRC-16 is checked over bytes taken from `next` and padding;
            // with probability ~2^-16 they happen to match. Filter exactly those cases.
            prop_assume!(same(&reference_scan(&s), &expect));
            let (got, p) = run_chunked(&s, &[chunk]);
            prop_assert!(same(&got, &expect), "got {:?}", got);
            assert_accounting(&p, &got);
            // Truncation at the very end of the stream: nothing accepted, nothing lost.
            let (tail, _) = run_chunked(&bytes[..k], &[chunk]);
            prop_assert!(tail.is_empty());
        }

        /// (5) Many valid frames separated by random garbage, fed in random chunk sizes: all
        /// recovered, in order, at their offsets. Garbage creates a valid frame only if an
        /// 0xA5 is followed by a matching CRC-8, a plausible length and a matching CRC-16
        /// (~2^-40 per position); such inputs are filtered with the reference model.
        #[test]
        fn prop_frames_in_garbage_random_chunks_all_recovered_in_order(
            items in prop::collection::vec(
                (prop::collection::vec(any::<u8>(), 0..80), arb_wire_frame()),
                1..24,
            ),
            trailing in prop::collection::vec(any::<u8>(), 0..40),
            chunks in prop::collection::vec(1usize..300, 1..16),
        ) {
            let mut s = Vec::new();
            let mut expect = Vec::new();
            for (garbage, (f, b)) in &items {
                s.extend(garbage);
                expect.push((s.len() as u64, *f));
                s.extend(b);
            }
            s.extend(&trailing);
            // Trailing garbage may leave an incomplete candidate waiting; that is fine.
            let reference = reference_scan(&s);
            prop_assume!(same(&reference, &expect));
            let (got, p) = run_chunked(&s, &chunks);
            prop_assert!(same(&got, &expect), "got {:?}", got);
            assert_accounting(&p, &got);
        }
    }
}
