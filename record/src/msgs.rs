//! What a recording holds: its topics, the CDR layout and ros2msg schema of each hawkeye
//! message, and Foxglove's `RawImage` / `CompressedImage` for the frames.
//!
//! Every hawkeye message is recorded field for field (reserved bytes too), so a replay gives
//! the stages exactly what they got on the robot.

use crate::cdr::{self, Cdr, CdrReader, CdrWriter, DecodeError, RosFields};
use crate::cdr_struct;
use hawkeye_shared::messages::{
    AimCommand, AimScore, Armor, ArmorList, FrameHeader, GimbalState, PixelFormat, RuneTarget,
    StageStamps, Truth, TruthPlate,
};

/// Schema encoding of every channel.
pub const SCHEMA_ENCODING: &str = "ros2msg";
/// Message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "cdr";
/// Name of the metadata record holding the configuration in effect (key `toml`, and
/// `source`: where it was read).
pub const CONFIG_METADATA: &str = "hawkeye.config";
/// Name of the metadata record describing the recording (`instance`, `frames`, `version`).
pub const RECORDING_METADATA: &str = "hawkeye.recording";

/// Topics of a recording: the iceoryx2 service names, plus the image channels.
pub mod topic {
    /// Raw images, Foxglove `RawImage` (`bgr8`, `bayer_rggb8`, ...); the message's MCAP
    /// sequence is the frame's `seq` (low 32 bits).
    pub const FRAME_RAW: &str = "camera/image";
    /// JPEG images, Foxglove `CompressedImage`.
    pub const FRAME_JPEG: &str = "camera/image_jpeg";
    /// The full [`FrameHeader`](hawkeye_shared::messages::FrameHeader) of each recorded image,
    /// written just before it with the same MCAP sequence.
    pub const FRAME_HEADER: &str = "camera/frame_header";
    /// Every frame header the sensor published (recorded image or not).
    pub const META: &str = hawkeye_shared::services::names::CAMERA_META;
    /// Gimbal states (~1 kHz).
    pub const MCU_STATE: &str = hawkeye_shared::services::names::MCU_STATE;
    /// Armor lists.
    pub const ARMORS: &str = hawkeye_shared::services::names::DETECTOR_ARMORS;
    /// Aim commands.
    pub const AIM: &str = hawkeye_shared::services::names::PREDICTOR_AIM;
    /// Stage stamps of each command written to the MCU.
    pub const SENT: &str = hawkeye_shared::services::names::MCU_SENT;
    /// Arena truth.
    pub const TRUTH: &str = hawkeye_shared::services::names::SIM_TRUTH;
    /// Arena scores.
    pub const SCORE: &str = hawkeye_shared::services::names::SIM_SCORE;
}

cdr_struct!(StageStamps, "hawkeye_msgs/StageStamps", {
    captured_ns: u64, published_ns: u64, detector_start_ns: u64, detector_end_ns: u64,
    predictor_start_ns: u64, predictor_end_ns: u64, sent_ns: u64,
});
cdr_struct!(FrameHeader, "hawkeye_msgs/FrameHeader", {
    seq: u64, stamps: StageStamps, width: u32, height: u32, stride: u32, pixel_format: u32,
    exposure_us: f32, attitude: [f32; 4], bullet_speed: f32, mode: u8, enemy_color: u8,
    flags: u8, reserved: u8,
});
cdr_struct!(GimbalState, "hawkeye_msgs/GimbalState", {
    host_time_ns: u64, mcu_time_us: u32, attitude: [f32; 4], yaw_rate: f32, pitch_rate: f32,
    bullet_speed: f32, mode: u8, enemy_color: u8, flags: u8, reserved: u8,
});
cdr_struct!(Armor, "hawkeye_msgs/Armor", {
    corners: [[f32; 2]; 4], label: u8, color: u8, size: u8, reserved: u8, confidence: f32,
    position: [f32; 3], orientation: [f32; 4], reprojection_error_px: f32,
});
cdr_struct!(RuneTarget, "hawkeye_msgs/RuneTarget", {
    valid: u8, hit_arms: u8, reserved: [u8; 2], center_px: [f32; 2], target_px: [f32; 2],
    target_ring_px: [[f32; 2]; 4], center_camera: [f32; 3], target_camera: [f32; 3],
    normal_camera: [f32; 3], reprojection_error_px: f32,
});
cdr_struct!(ArmorList, "hawkeye_msgs/ArmorList", {
    frame_seq: u64, stamps: StageStamps, attitude: [f32; 4], bullet_speed: f32,
    enemy_color: u8, mode: u8, frame_flags: u8, reserved: u8, count: u32,
    armors: [Armor; 16], rune: RuneTarget,
});
cdr_struct!(AimCommand, "hawkeye_msgs/AimCommand", {
    frame_seq: u64, stamps: StageStamps, yaw: f32, pitch: f32, yaw_velocity: f32,
    pitch_velocity: f32, distance: f32, flight_time: f32, fire: u8, target: u8,
    track_state: u8, reserved: u8,
});
cdr_struct!(TruthPlate, "hawkeye_msgs/TruthPlate", {
    corners_px: [[f32; 2]; 4], center_camera: [f32; 3], center_base: [f32; 3],
    normal_base: [f32; 3], robot: u8, index: u8, label: u8, size: u8, color: u8, visible: u8,
    reserved: [u8; 2], view_angle_deg: f32, normal_camera: [f32; 3],
});
cdr_struct!(Truth, "hawkeye_msgs/Truth", {
    frame_seq: u64, captured_ns: u64, exposure_time_s: f64, count: u32, rune_mode: u8,
    rune_active: u8, rune_states: [u8; 5], reserved: u8, rune_angle_rad: f32,
    rune_speed_rad_s: f32, rune_center_base: [f32; 3], rune_targets_px: [[f32; 2]; 5],
    plates: [TruthPlate; 32], gimbal_attitude: [f32; 4],
});
cdr_struct!(AimScore, "hawkeye_msgs/AimScore", {
    frame_seq: u64, miss_m: f32, on_plate: u8, had_target: u8, fired: u8, reserved: u8,
    rune_event: u8,
});

const SEPARATOR: &str =
    "================================================================================";

/// A recorded message type: its schema name and full ros2msg definition (with the types it
/// uses).
pub trait Recorded: Cdr + RosFields {
    /// Schema name, `hawkeye_msgs/msg/ArmorList`.
    fn schema_name() -> String {
        Self::ROS_TYPE.replacen('/', "/msg/", 1)
    }
    /// The definitions of the nested types, in the order they are used.
    fn nested() -> Vec<(&'static str, String)> {
        Vec::new()
    }
    /// The ros2msg text: own fields, then each nested type after a separator line.
    fn schema_text() -> String {
        let mut s = Self::ros2msg_fields();
        for (name, fields) in Self::nested() {
            s.push_str(&format!("\n{SEPARATOR}\nMSG: {name}\n{fields}"));
        }
        s
    }
}

fn def<T: Cdr + RosFields>() -> (&'static str, String) {
    (T::ROS_TYPE, T::ros2msg_fields())
}

impl Recorded for StageStamps {}
impl Recorded for GimbalState {}
impl Recorded for AimScore {}
impl Recorded for FrameHeader {
    fn nested() -> Vec<(&'static str, String)> {
        vec![def::<StageStamps>()]
    }
}
impl Recorded for AimCommand {
    fn nested() -> Vec<(&'static str, String)> {
        vec![def::<StageStamps>()]
    }
}
impl Recorded for ArmorList {
    fn nested() -> Vec<(&'static str, String)> {
        vec![def::<StageStamps>(), def::<Armor>(), def::<RuneTarget>()]
    }
}
impl Recorded for Truth {
    fn nested() -> Vec<(&'static str, String)> {
        vec![def::<TruthPlate>()]
    }
}

/// Schema name of Foxglove's raw image.
pub const RAW_IMAGE_SCHEMA: &str = "foxglove_msgs/msg/RawImage";
/// Schema name of Foxglove's compressed image.
pub const COMPRESSED_IMAGE_SCHEMA: &str = "foxglove_msgs/msg/CompressedImage";
const TIME_DEF: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec";

/// ros2msg text of Foxglove's `RawImage`.
pub fn raw_image_schema() -> String {
    format!(
        "builtin_interfaces/Time timestamp\nstring frame_id\nuint32 width\nuint32 height\n\
         string encoding\nuint32 step\nuint8[] data\n{SEPARATOR}\n{TIME_DEF}"
    )
}

/// ros2msg text of Foxglove's `CompressedImage`.
pub fn compressed_image_schema() -> String {
    format!(
        "builtin_interfaces/Time timestamp\nstring frame_id\nuint8[] data\nstring format\n\
         {SEPARATOR}\n{TIME_DEF}"
    )
}

/// Foxglove's image encoding of a pixel layout (`bgr8`, `bayer_rggb8`, `mono8`, ...).
pub fn image_encoding(format: PixelFormat) -> &'static str {
    match format {
        PixelFormat::Bgr8 => "bgr8",
        PixelFormat::BayerRg8 => "bayer_rggb8",
        PixelFormat::Mono8 => "mono8",
        PixelFormat::BayerBg8 => "bayer_bggr8",
        PixelFormat::BayerGr8 => "bayer_grbg8",
        PixelFormat::BayerGb8 => "bayer_gbrg8",
    }
}

/// Frame id of the camera's coordinate frame in the image messages.
pub const CAMERA_FRAME_ID: &str = "camera";

fn put_time(w: &mut CdrWriter, ns: u64) {
    w.prim(((ns / 1_000_000_000) as i32).to_le_bytes());
    w.prim(((ns % 1_000_000_000) as u32).to_le_bytes());
}

/// Encodes a frame as a Foxglove `RawImage` stamped with its capture time.
pub fn encode_raw_image(header: &FrameHeader, pixels: &[u8]) -> Vec<u8> {
    let format = PixelFormat::from_u32(header.pixel_format).unwrap_or(PixelFormat::Mono8);
    let mut w = CdrWriter::with_capacity(pixels.len() + 64);
    put_time(&mut w, header.stamps.captured_ns);
    w.string(CAMERA_FRAME_ID);
    w.prim(header.width.to_le_bytes());
    w.prim(header.height.to_le_bytes());
    w.string(image_encoding(format));
    w.prim(header.stride.to_le_bytes());
    w.bytes(pixels);
    w.finish()
}

/// A decoded `RawImage`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawImage<'a> {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Foxglove encoding.
    pub encoding: &'a str,
    /// Bytes per row.
    pub step: u32,
    /// Pixels.
    pub data: &'a [u8],
}

/// Decodes a `RawImage`.
///
/// # Errors
/// The bytes are not one.
pub fn decode_raw_image(buf: &[u8]) -> Result<RawImage<'_>, DecodeError> {
    let mut r = CdrReader::new(buf)?;
    let _sec: [u8; 4] = r.prim()?;
    let _nsec: [u8; 4] = r.prim()?;
    let _frame_id = r.string()?;
    let width = u32::from_le_bytes(r.prim()?);
    let height = u32::from_le_bytes(r.prim()?);
    let encoding = r.string()?;
    let step = u32::from_le_bytes(r.prim()?);
    let data = r.bytes()?;
    Ok(RawImage {
        width,
        height,
        encoding,
        step,
        data,
    })
}

/// Encodes JPEG bytes as a Foxglove `CompressedImage` stamped with the capture time.
pub fn encode_compressed_image(captured_ns: u64, jpeg: &[u8]) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(jpeg.len() + 64);
    put_time(&mut w, captured_ns);
    w.string(CAMERA_FRAME_ID);
    w.bytes(jpeg);
    w.string("jpeg");
    w.finish()
}

/// Encodes a hawkeye message.
pub fn encode<T: Recorded>(msg: &T) -> Vec<u8> {
    cdr::encode(msg)
}

/// Decodes a hawkeye message.
///
/// # Errors
/// The bytes are not one.
pub fn decode<T: Recorded>(buf: &[u8]) -> Result<T, DecodeError> {
    cdr::decode(buf)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_hawkeye_message_round_trips_bit_for_bit() {
        let mut list = ArmorList {
            frame_seq: 77,
            count: 2,
            reserved: 5,
            ..Default::default()
        };
        list.armors[1].corners[3] = [1.25, f32::NAN];
        list.armors[1].confidence = 0.75;
        list.rune.target_ring_px[2] = [3.0, 4.0];
        list.stamps.detector_end_ns = u64::MAX;
        let back: ArmorList = decode(&encode(&list)).unwrap();
        assert_eq!(back.armors[1].corners[3][1].to_bits(), f32::NAN.to_bits());
        let mut a = back;
        a.armors[1].corners[3][1] = 0.0;
        let mut b = list;
        b.armors[1].corners[3][1] = 0.0;
        assert_eq!(a, b);

        let h = FrameHeader {
            seq: 3,
            width: 4,
            attitude: [1.0, 0.0, 0.5, 0.0],
            flags: 3,
            ..Default::default()
        };
        assert_eq!(decode::<FrameHeader>(&encode(&h)).unwrap(), h);
        let mut t = Truth {
            count: 1,
            ..Default::default()
        };
        t.plates[31].view_angle_deg = 12.0;
        assert_eq!(decode::<Truth>(&encode(&t)).unwrap(), t);
        let s = GimbalState {
            host_time_ns: 9,
            yaw_rate: 0.5,
            ..Default::default()
        };
        assert_eq!(decode::<GimbalState>(&encode(&s)).unwrap(), s);
    }

    #[test]
    fn schemas_name_every_nested_type_once() {
        let text = ArmorList::schema_text();
        assert!(text.starts_with("uint64 frame_seq\nhawkeye_msgs/StageStamps stamps\n"));
        assert!(text.contains("hawkeye_msgs/Armor[16] armors"));
        assert!(text.contains("MSG: hawkeye_msgs/Armor\nfloat32[8] corners\n"));
        assert_eq!(text.matches("MSG: ").count(), 3);
        assert_eq!(ArmorList::schema_name(), "hawkeye_msgs/msg/ArmorList");
    }

    #[test]
    fn raw_images_keep_their_layout() {
        let h = FrameHeader {
            width: 2,
            height: 2,
            stride: 3,
            pixel_format: PixelFormat::BayerRg8 as u32,
            ..Default::default()
        };
        let px = [1, 2, 0, 3, 4, 0];
        let enc = encode_raw_image(&h, &px);
        let img = decode_raw_image(&enc).unwrap();
        assert_eq!(
            (img.width, img.height, img.step, img.encoding),
            (2, 2, 3, "bayer_rggb8")
        );
        assert_eq!(img.data, &px);
    }
}
