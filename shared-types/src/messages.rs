//! Message types that cross process boundaries through iceoryx2 shared memory.
//!
//! All are `#[repr(C)]`, `Copy`, contain no pointers and carry an explicit `type_name`, so that any
//! process built from this crate agrees on their layout. Units: metres, radians, seconds unless a
//! field name says otherwise; times are CLOCK_MONOTONIC nanoseconds (see [`crate::clock`]).

use iceoryx2::prelude::ZeroCopySend;

/// Time each stage touched the data of one frame, CLOCK_MONOTONIC nanoseconds; 0 = not yet.
///
/// Carried forward from the frame header into the armor list and the aim command, so every hop
/// of every frame is measurable in production.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("hawkeye::StageStamps")]
pub struct StageStamps {
    /// Exposure instant of the frame.
    pub captured_ns: u64,
    /// Frame handed to shared memory (after `send`).
    pub published_ns: u64,
    /// Detector took the frame.
    pub detector_start_ns: u64,
    /// Detector finished the armor list.
    pub detector_end_ns: u64,
    /// Predictor took the armor list.
    pub predictor_start_ns: u64,
    /// Predictor finished the aim command.
    pub predictor_end_ns: u64,
    /// Sensor wrote the aim command to the MCU.
    pub sent_ns: u64,
}

/// Pixel layout of a frame payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum PixelFormat {
    /// 3 bytes per pixel, blue green red.
    Bgr8 = 0,
    /// 1 byte per pixel, Bayer RGGB mosaic.
    BayerRg8 = 1,
    /// 1 byte per pixel, grey.
    Mono8 = 2,
    /// 1 byte per pixel, Bayer BGGR mosaic (B G on even rows, G R on odd rows).
    BayerBg8 = 3,
    /// 1 byte per pixel, Bayer GRBG mosaic (G R on even rows, B G on odd rows).
    BayerGr8 = 4,
    /// 1 byte per pixel, Bayer GBRG mosaic (G B on even rows, R G on odd rows).
    BayerGb8 = 5,
}

impl PixelFormat {
    /// Bytes per pixel of the layout.
    pub fn bytes_per_pixel(self) -> u32 {
        match self {
            PixelFormat::Bgr8 => 3,
            PixelFormat::BayerRg8
            | PixelFormat::Mono8
            | PixelFormat::BayerBg8
            | PixelFormat::BayerGr8
            | PixelFormat::BayerGb8 => 1,
        }
    }

    /// True for the Bayer mosaics (one colour sample per pixel, to be debayered).
    pub fn is_bayer(self) -> bool {
        matches!(
            self,
            PixelFormat::BayerRg8
                | PixelFormat::BayerBg8
                | PixelFormat::BayerGr8
                | PixelFormat::BayerGb8
        )
    }

    /// Decodes the wire value; `None` for an unknown layout.
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            0 => Some(PixelFormat::Bgr8),
            1 => Some(PixelFormat::BayerRg8),
            2 => Some(PixelFormat::Mono8),
            3 => Some(PixelFormat::BayerBg8),
            4 => Some(PixelFormat::BayerGr8),
            5 => Some(PixelFormat::BayerGb8),
            _ => None,
        }
    }
}

/// Aim mode requested by the MCU (wire values of the serial protocol).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum AimMode {
    /// Vision off.
    Idle = 0,
    /// Armor auto-aim.
    Armor = 1,
    /// Small power rune.
    SmallRune = 2,
    /// Big power rune.
    BigRune = 3,
}

/// Colour of light bars; wire values 0 red, 1 blue.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
#[repr(u8)]
pub enum ArmorColor {
    /// Red team.
    Red = 0,
    /// Blue team.
    Blue = 1,
}

impl ArmorColor {
    /// Decodes the wire value (anything but 1 is red).
    pub fn from_u8(v: u8) -> Self {
        if v == 1 {
            ArmorColor::Blue
        } else {
            ArmorColor::Red
        }
    }

    /// The other team's colour.
    pub fn other(self) -> Self {
        match self {
            ArmorColor::Red => ArmorColor::Blue,
            ArmorColor::Blue => ArmorColor::Red,
        }
    }
}

/// Armor plate label; wire values match the AimCommand `target` field of the serial protocol.
pub mod label {
    /// Not a plate (classifier rejected it) or no target.
    pub const NONE: u8 = 0;
    /// Hero.
    pub const HERO: u8 = 1;
    /// Outpost.
    pub const OUTPOST: u8 = 6;
    /// Sentry.
    pub const SENTRY: u8 = 7;
    /// Base.
    pub const BASE: u8 = 8;
    /// Power rune.
    pub const RUNE: u8 = 9;
}

/// Plate size class; wire values 0 small (135 mm), 1 large (230 mm).
pub mod plate_size {
    /// Small plate, 135 mm between light bars.
    pub const SMALL: u8 = 0;
    /// Large plate, 230 mm between light bars.
    pub const LARGE: u8 = 1;
}

/// User header of every `camera/frame` sample; the payload is `height * stride` bytes.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hawkeye::FrameHeader")]
pub struct FrameHeader {
    /// Frame counter of the sensor; one per capture deadline, so a gap means a lost frame.
    pub seq: u64,
    /// Stage timestamps; the sensor fills `captured_ns` and `published_ns`.
    pub stamps: StageStamps,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Bytes per row.
    pub stride: u32,
    /// [`PixelFormat`] as u32.
    pub pixel_format: u32,
    /// Exposure time in microseconds.
    pub exposure_us: f32,
    /// Gimbal attitude at the capture instant, unit quaternion `[w, x, y, z]` rotating gimbal-frame
    /// vectors into the base frame.
    pub attitude: [f32; 4],
    /// Bullet speed in m/s reported by the MCU (0 = unknown).
    pub bullet_speed: f32,
    /// [`AimMode`] as u8.
    pub mode: u8,
    /// Enemy [`ArmorColor`] as u8.
    pub enemy_color: u8,
    /// See [`frame_flags`].
    pub flags: u8,
    /// Reserved, zero.
    pub reserved: u8,
}

/// Bits of [`FrameHeader::flags`] and [`ArmorList::frame_flags`].
pub mod frame_flags {
    /// `attitude` is the IMU attitude interpolated to the capture instant. When clear (no IMU
    /// data: MCU unplugged, clock not yet locked) the attitude must not be used.
    pub const ATTITUDE_VALID: u8 = 1;
    /// The MCU asked the host to drop its tracks (GimbalState flag bit 0,
    /// [`crate::protocol::FLAG_RESET_TRACKER`]) since the previous frame: the predictor forgets
    /// every armor and rune track before it uses this frame.
    pub const RESET_TRACKER: u8 = 2;
    /// The frame comes from a recording (`hawkeye replay`), and `stamps.predictor_start_ns`
    /// is the instant the robot's predictor took this frame's list: the predictor aims from
    /// that instant instead of its clock, so a replay computes what the robot computed.
    pub const REPLAYED: u8 = 4;
}

/// Gimbal state as the MCU reports it (`mcu/state`).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hawkeye::GimbalState")]
pub struct GimbalState {
    /// Host CLOCK_MONOTONIC time (ns) the state refers to.
    pub host_time_ns: u64,
    /// MCU clock in microseconds (wraps).
    pub mcu_time_us: u32,
    /// Attitude `[w, x, y, z]`: gimbal frame to base frame.
    pub attitude: [f32; 4],
    /// Yaw rate about base +z, rad/s.
    pub yaw_rate: f32,
    /// Pitch rate, positive barrel rising, rad/s.
    pub pitch_rate: f32,
    /// Bullet speed of the last shot, m/s.
    pub bullet_speed: f32,
    /// [`AimMode`] as u8.
    pub mode: u8,
    /// Enemy [`ArmorColor`] as u8.
    pub enemy_color: u8,
    /// Bit 0: reset tracker.
    pub flags: u8,
    /// Reserved, zero.
    pub reserved: u8,
}

/// One detected armor plate.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hawkeye::Armor")]
pub struct Armor {
    /// Light-bar end points in pixels: left top, left bottom, right bottom, right top.
    pub corners: [[f32; 2]; 4],
    /// Plate label (see [`label`]); 0 when the classifier rejected the number.
    pub label: u8,
    /// [`ArmorColor`] as u8.
    pub color: u8,
    /// Plate size (see [`plate_size`]).
    pub size: u8,
    /// Reserved, zero.
    pub reserved: u8,
    /// Classifier confidence in 0..=1.
    pub confidence: f32,
    /// Plate centre in the camera frame (x right, y down, z forward), metres.
    pub position: [f32; 3],
    /// Plate orientation in the camera frame, quaternion `[w, x, y, z]` rotating plate-frame
    /// vectors (x right, y down, z into the plate) into the camera frame.
    pub orientation: [f32; 4],
    /// RMS reprojection error of the PnP solution, pixels.
    pub reprojection_error_px: f32,
}

/// Maximum number of armors in one [`ArmorList`].
pub const MAX_ARMORS: usize = 16;

/// The detector's output for one frame (`detector/armors`); published for every processed frame,
/// empty ones too.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hawkeye::ArmorList")]
pub struct ArmorList {
    /// Sequence number of the frame the list was detected in.
    pub frame_seq: u64,
    /// Stamps carried forward from the frame, plus the detector's.
    pub stamps: StageStamps,
    /// Gimbal attitude at the frame's capture, `[w, x, y, z]` gimbal to base.
    pub attitude: [f32; 4],
    /// Bullet speed from the frame header, m/s (0 = unknown).
    pub bullet_speed: f32,
    /// Enemy colour the detector looked for.
    pub enemy_color: u8,
    /// Aim mode of the frame.
    pub mode: u8,
    /// The frame's [`frame_flags`].
    pub frame_flags: u8,
    /// Reserved, zero.
    pub reserved: u8,
    /// Number of valid entries in `armors`.
    pub count: u32,
    /// Detected plates; only the first `count` are valid.
    pub armors: [Armor; MAX_ARMORS],
    /// The power rune seen in this frame (filled in rune modes 2 / 3 only; `valid == 0`
    /// otherwise).
    pub rune: RuneTarget,
}

/// The power rune as the detector saw it in one frame: the "R" logo (the rotation centre) and
/// the active (lit, not yet hit) target, in pixels and in the camera frame (x right, y down,
/// z forward, metres). The predictor turns these into the target's angle in the rune plane.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hawkeye::RuneTarget")]
pub struct RuneTarget {
    /// 1 when the logo and an active target were both found and the pose solved, else 0.
    pub valid: u8,
    /// Number of arms seen fully lit (already hit), 0..=4.
    pub hit_arms: u8,
    /// Reserved, zero.
    pub reserved: [u8; 2],
    /// Centre of the "R" logo in pixels.
    pub center_px: [f32; 2],
    /// Centre of the active target's ring in pixels.
    pub target_px: [f32; 2],
    /// Four points of the active target's outer ring in pixels: towards the logo, then
    /// clockwise in the image (the object points of the PnP).
    pub target_ring_px: [[f32; 2]; 4],
    /// Rotation centre (the logo) in the camera frame, metres.
    pub center_camera: [f32; 3],
    /// Active target centre in the camera frame, metres.
    pub target_camera: [f32; 3],
    /// Unit normal of the rune plane in the camera frame, pointing from the rune towards the
    /// camera.
    pub normal_camera: [f32; 3],
    /// RMS reprojection error of the rune-plane PnP, pixels.
    pub reprojection_error_px: f32,
}

impl ArmorList {
    /// The valid armors.
    pub fn armors(&self) -> &[Armor] {
        &self.armors[..(self.count as usize).min(MAX_ARMORS)]
    }

    /// Appends an armor; returns false (and drops it) when the list is full.
    pub fn push(&mut self, armor: Armor) -> bool {
        let n = self.count as usize;
        if n >= MAX_ARMORS {
            return false;
        }
        self.armors[n] = armor;
        self.count += 1;
        true
    }
}

/// Most plates one [`Truth`] carries.
pub const MAX_TRUTH_PLATES: usize = 32;

/// Ground truth of one plate in one frame (simulated arena only).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hawkeye::TruthPlate")]
pub struct TruthPlate {
    /// Light-bar end points in pixels, in [`Armor::corners`] order (left top, left bottom,
    /// right bottom, right top), through the camera's distortion.
    pub corners_px: [[f32; 2]; 4],
    /// Plate centre in the camera frame (x right, y down, z forward), metres.
    pub center_camera: [f32; 3],
    /// Plate centre in the base frame, metres.
    pub center_base: [f32; 3],
    /// Outward normal in the base frame.
    pub normal_base: [f32; 3],
    /// Robot index in the world (0 = the `[sim]` robot).
    pub robot: u8,
    /// Plate index on its robot.
    pub index: u8,
    /// Label (see [`label`]).
    pub label: u8,
    /// Size (see [`plate_size`]).
    pub size: u8,
    /// [`ArmorColor`] as u8.
    pub color: u8,
    /// 1 when the plate faces the camera (within 75° of head-on) and all four corners are
    /// inside the image: what a detector can be expected to find.
    pub visible: u8,
    /// Reserved, zero.
    pub reserved: [u8; 2],
    /// Angle between the plate's outward normal and the line of sight from the camera,
    /// degrees (0 head-on, 90 edge-on).
    pub view_angle_deg: f32,
    /// Outward normal in the camera frame (x right, y down, z forward), unit.
    pub normal_camera: [f32; 3],
}

/// Ground truth of one simulated frame (`sim/truth`): for scorers and benches only; the
/// detector and predictor never read it.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hawkeye::Truth")]
pub struct Truth {
    /// Sequence number of the frame.
    pub frame_seq: u64,
    /// The frame's capture stamp, CLOCK_MONOTONIC ns.
    pub captured_ns: u64,
    /// Arena time of the true exposure instant, seconds.
    pub exposure_time_s: f64,
    /// Number of valid entries in `plates`.
    pub count: u32,
    /// Rune: 0 none, 1 small, 2 big.
    pub rune_mode: u8,
    /// Index of the active arm, 255 when none.
    pub rune_active: u8,
    /// Arm states: 0 inactive, 1 active, 2 hit.
    pub rune_states: [u8; 5],
    /// Reserved, zero.
    pub reserved: u8,
    /// Rune rotation angle θ(t) in its plane, radians (positive clockwise seen by the shooter).
    pub rune_angle_rad: f32,
    /// Rune angular speed, rad/s (signed like the angle).
    pub rune_speed_rad_s: f32,
    /// Rune rotation centre in the base frame, metres.
    pub rune_center_base: [f32; 3],
    /// Rune target centres in pixels (through the distortion); NaN when behind the camera.
    pub rune_targets_px: [[f32; 2]; 5],
    /// The plates; only the first `count` are valid.
    pub plates: [TruthPlate; MAX_TRUTH_PLATES],
    /// The true gimbal attitude (gimbal → base, `[w, x, y, z]` as [`FrameHeader::attitude`])
    /// the frame was rendered through, at its exposure instant; all zero when unknown.
    pub gimbal_attitude: [f32; 4],
}

impl Truth {
    /// The valid plates.
    pub fn plates(&self) -> &[TruthPlate] {
        &self.plates[..(self.count as usize).min(MAX_TRUTH_PLATES)]
    }
}

/// Tracking state of an [`AimCommand`] (wire values of the serial protocol).
pub mod track_state {
    /// No target.
    pub const LOST: u8 = 0;
    /// Tracking a target.
    pub const TRACKING: u8 = 1;
    /// Tracking a spinning target.
    pub const SPINNING: u8 = 2;
}

/// The predictor's command to the gimbal (`predictor/aim`).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hawkeye::AimCommand")]
pub struct AimCommand {
    /// Sequence number of the frame this command was computed from.
    pub frame_seq: u64,
    /// Stamps carried forward, plus the predictor's.
    pub stamps: StageStamps,
    /// Absolute yaw in the base frame, radians, counter-clockwise seen from above.
    pub yaw: f32,
    /// Absolute pitch in the base frame, radians, positive barrel up.
    pub pitch: f32,
    /// Yaw feed-forward, rad/s.
    pub yaw_velocity: f32,
    /// Pitch feed-forward, rad/s.
    pub pitch_velocity: f32,
    /// Distance to the aim point, metres.
    pub distance: f32,
    /// Predicted flight time of the projectile, seconds.
    pub flight_time: f32,
    /// 1 = fire.
    pub fire: u8,
    /// Target label (see [`label`]); 0 none.
    pub target: u8,
    /// See [`track_state`].
    pub track_state: u8,
    /// Reserved, zero.
    pub reserved: u8,
}

/// Stage identity in heartbeats and status.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum StageId {
    /// Camera and MCU link.
    Sensor = 0,
    /// Armor detection.
    Detector = 1,
    /// Tracking, ballistics, fire control.
    Predictor = 2,
}

impl StageId {
    /// All stages in start order.
    pub const ALL: [StageId; 3] = [StageId::Sensor, StageId::Detector, StageId::Predictor];

    /// Lower-case stage name, as used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            StageId::Sensor => "sensor",
            StageId::Detector => "detector",
            StageId::Predictor => "predictor",
        }
    }

    /// Parses a stage name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }

    /// Decodes the heartbeat value.
    pub fn from_u8(v: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|s| *s as u8 == v)
    }
}

/// Number of generic counters in a [`Heartbeat`].
pub const HEARTBEAT_COUNTERS: usize = 19;

/// Liveness message every stage publishes on `hawkeye/health` at least every heartbeat period.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hawkeye::Heartbeat")]
pub struct Heartbeat {
    /// CLOCK_MONOTONIC time of the beat, ns.
    pub time_ns: u64,
    /// Process id of the stage.
    pub pid: u32,
    /// [`StageId`] as u8.
    pub stage: u8,
    /// Reserved, zero.
    pub reserved: [u8; 3],
    /// Stage counters; meaning per stage in [`counter`].
    pub counters: [u64; HEARTBEAT_COUNTERS],
}

/// Indices into [`Heartbeat::counters`].
pub mod counter {
    /// Inputs (frames, lists) taken.
    pub const INPUTS: usize = 0;
    /// Outputs published.
    pub const OUTPUTS: usize = 1;
    /// Inputs rejected as malformed (bad header, NaN values).
    pub const REJECTED: usize = 2;
    /// Recoverable errors (failed loan, failed send).
    pub const ERRORS: usize = 3;
    /// Sensor: capture deadlines missed (frames not produced).
    pub const MISSED_DEADLINES: usize = 4;
    /// Sensor: frames published without a valid attitude (no IMU data for the capture instant).
    pub const NO_ATTITUDE: usize = 5;
    /// Sensor: the longest stretch without a valid attitude so far, milliseconds of capture time
    /// from the first attitude-less frame to the next frame with one (or to the latest frame while
    /// the stretch lasts).
    pub const NO_ATTITUDE_LONGEST_MS: usize = 6;
    /// Sensor: frames held back until the IMU stream covered their capture instant (the MCU's
    /// samples arrived late), then published with an interpolated attitude.
    pub const ATTITUDE_WAITED: usize = 7;
    /// Sensor: 1 while the MCU serial device is open.
    pub const SERIAL_CONNECTED: usize = 8;
    /// Sensor: frames received from the MCU.
    pub const SERIAL_FRAMES_RX: usize = 9;
    /// Sensor: frames sent to the MCU.
    pub const SERIAL_FRAMES_TX: usize = 10;
    /// Sensor: header or body CRC failures.
    pub const SERIAL_CRC_ERRORS: usize = 11;
    /// Sensor: bytes discarded while resynchronising.
    pub const SERIAL_BYTES_DISCARDED: usize = 12;
    /// Sensor: GimbalState packets dropped for bad values (NaN, non-unit quaternion, bullet speed).
    pub const SERIAL_REJECTED_VALUES: usize = 13;
    /// Sensor: times the device was (re)opened after being lost.
    pub const SERIAL_RECONNECTS: usize = 14;
    /// Sensor: 1 while the camera delivers (a GenICam camera that is absent or was unplugged:
    /// 0 while the sensor waits for it; the other sources are always 1).
    pub const CAMERA_CONNECTED: usize = 15;
    /// Sensor: its own cost per frame, from the frame's bytes whole in host memory (the
    /// camera's buffer popped, the arena's render done) to its publication, since the stage
    /// started: median, ns.
    pub const SENSOR_COST_P50_NS: usize = 16;
    /// Sensor: the same, 99th percentile, ns.
    pub const SENSOR_COST_P99_NS: usize = 17;
    /// Sensor: the same, largest, ns.
    pub const SENSOR_COST_MAX_NS: usize = 18;
    /// Detector, predictor: generation of the live parameters in effect
    /// ([`crate::config::live::LiveUpdate::generation`]; 0: the configuration the stage started
    /// with). The sensor, which has no live keys, uses this slot for [`SERIAL_CONNECTED`].
    pub const PARAMS_GENERATION: usize = 8;
}

/// Simulated-arena score (`sim/score`), published by the sim sensor: for every aim command, where
/// a projectile fired with that command when it reached the MCU would pass the target plate; and
/// for every projectile the simulated shooter actually fired, where it went.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hawkeye::AimScore")]
pub struct AimScore {
    /// Frame the command was computed from.
    pub frame_seq: u64,
    /// Closest approach of the projectile to the nearest plate centre, metres.
    pub miss_m: f32,
    /// 1 when the projectile passes within the plate's half-width and half-height.
    pub on_plate: u8,
    /// 1 when the command carried a target (track_state != lost).
    pub had_target: u8,
    /// 1: a projectile the simulated shooter really fired (the barrel's actual direction,
    /// speed spread, dispersion); 0: the command's own aim scored as a virtual shot.
    pub fired: u8,
    /// Reserved, zero.
    pub reserved: u8,
    /// Rune shots only, see [`rune_event`]: what the shot did to the rune's activation.
    pub rune_event: u8,
}

/// Bits of [`AimScore::rune_event`].
pub mod rune_event {
    /// The shot was scored against the power rune.
    pub const RUNE: u8 = 1;
    /// The fifth good hit: the rune is activated.
    pub const ACTIVATED: u8 = 2;
    /// A target other than the lit one was hit: the rune reset.
    pub const RESET: u8 = 4;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn armor_list_refuses_more_than_capacity() {
        let mut l = ArmorList::default();
        for _ in 0..MAX_ARMORS {
            assert!(l.push(Armor::default()));
        }
        assert!(!l.push(Armor::default()));
        assert_eq!(l.armors().len(), MAX_ARMORS);
    }

    #[test]
    fn corrupt_count_never_reads_past_the_array() {
        let l = ArmorList {
            count: 1000,
            ..Default::default()
        };
        assert_eq!(l.armors().len(), MAX_ARMORS);
    }

    #[test]
    fn stage_names_round_trip() {
        for s in StageId::ALL {
            assert_eq!(StageId::from_name(s.name()), Some(s));
            assert_eq!(StageId::from_u8(s as u8), Some(s));
        }
        assert_eq!(StageId::from_name("detecter"), None);
    }

    #[test]
    fn pixel_formats_round_trip() {
        for f in [
            PixelFormat::Bgr8,
            PixelFormat::BayerRg8,
            PixelFormat::Mono8,
            PixelFormat::BayerBg8,
            PixelFormat::BayerGr8,
            PixelFormat::BayerGb8,
        ] {
            assert_eq!(PixelFormat::from_u32(f as u32), Some(f));
        }
        assert_eq!(PixelFormat::from_u32(7), None);
    }
}
