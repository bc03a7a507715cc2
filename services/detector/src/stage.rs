//! The detector stage: takes the newest frame from `camera/frame`, detects, publishes one
//! [`ArmorList`] per processed frame on `detector/armors` and notifies its wake-up event.
//!
//! What it detects follows the frame's aim mode ([`detect_into`]): armor plates of the enemy
//! colour, or in the rune modes (small / big rune) the power rune lit in our own colour, into
//! `ArmorList::rune` (no plates then).
//!
//! Frames are BGR8 or Bayer RG8 (debayered by the detector). Counters: [`counter::INPUTS`] every frame sample taken, [`counter::OUTPUTS`] every list sent,
//! [`counter::REJECTED`] frames with an unusable header, [`counter::ERRORS`] failed receives,
//! loans, sends, notifications and detections.

use crate::detector::Detector;
use crate::error::DetectError;
use crate::frame::FrameView;
use crate::rune::RuneDetector;
use anyhow::{anyhow, Context};
use hawkeye_shared::clock::monotonic_ns;
use hawkeye_shared::frames::{camera_to_gimbal, quat_from_wire};
use hawkeye_shared::messages::{
    counter, frame_flags, AimMode, ArmorColor, ArmorList, FrameHeader, PixelFormat, RuneTarget,
};
use hawkeye_shared::services::{self, names, Ipc};
use hawkeye_shared::stage::StageRuntime;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::sample::Sample;
use nalgebra::{Isometry3, Vector3};
use tracing::{info, warn};

/// Frames processed in one wake-up at most, so heartbeats and termination requests are served
/// even if frames arrive faster than they are detected (the remaining notifications wake the
/// stage again).
const MAX_FRAMES_PER_WAKEUP: usize = 4;

/// Why a frame sample was not processed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FrameReject {
    /// `pixel_format` is not a known [`PixelFormat`].
    #[error("unknown pixel format {0}")]
    UnknownPixelFormat(u32),
    /// The frame is neither BGR8 nor Bayer RG8.
    #[error("pixel format {0:?} is not Bgr8 or BayerRg8")]
    UnsupportedPixelFormat(PixelFormat),
    /// Width or height is 0, or the stride is shorter than a row of pixels.
    #[error("frame geometry {width}x{height} with stride {stride} is not usable")]
    Geometry {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// Bytes per row.
        stride: u32,
    },
    /// The payload is not `height * stride` bytes.
    #[error("payload is {len} bytes but the header says {expected} (height x stride)")]
    PayloadSize {
        /// Payload bytes.
        len: usize,
        /// `height * stride`.
        expected: u64,
    },
}

impl FrameReject {
    /// Bit of this kind of rejection in the warned-once mask.
    fn bit(&self) -> u32 {
        match self {
            FrameReject::UnknownPixelFormat(_) => 1 << 0,
            FrameReject::UnsupportedPixelFormat(_) => 1 << 1,
            FrameReject::Geometry { .. } => 1 << 2,
            FrameReject::PayloadSize { .. } => 1 << 3,
        }
    }
}

/// Checks that a frame header describes a BGR8 or Bayer (any layout) image that exactly fills
/// `payload_len` bytes; returns its layout.
pub fn check_frame(header: &FrameHeader, payload_len: usize) -> Result<PixelFormat, FrameReject> {
    let format = match PixelFormat::from_u32(header.pixel_format) {
        None => return Err(FrameReject::UnknownPixelFormat(header.pixel_format)),
        Some(f) if f == PixelFormat::Bgr8 || f.is_bayer() => f,
        Some(other) => return Err(FrameReject::UnsupportedPixelFormat(other)),
    };
    let (width, height, stride) = (header.width, header.height, header.stride);
    let row = u64::from(width) * u64::from(format.bytes_per_pixel());
    if width == 0 || height == 0 || u64::from(stride) < row {
        return Err(FrameReject::Geometry {
            width,
            height,
            stride,
        });
    }
    let expected = u64::from(height) * u64::from(stride);
    if payload_len as u64 != expected {
        return Err(FrameReject::PayloadSize {
            len: payload_len,
            expected,
        });
    }
    Ok(format)
}

/// The armor list of a frame before detection: frame identity, stamps (plus
/// `detector_start_ns`), attitude, bullet speed, enemy colour and mode copied from the header.
pub fn list_for_frame(header: &FrameHeader, detector_start_ns: u64) -> ArmorList {
    let mut stamps = header.stamps;
    stamps.detector_start_ns = detector_start_ns;
    ArmorList {
        frame_seq: header.seq,
        stamps,
        attitude: header.attitude,
        bullet_speed: header.bullet_speed,
        enemy_color: ArmorColor::from_u8(header.enemy_color) as u8,
        mode: header.mode,
        frame_flags: header.flags,
        ..ArmorList::default()
    }
}

/// Whether an aim mode (wire value) is one of the power-rune modes.
pub fn is_rune_mode(mode: u8) -> bool {
    mode == AimMode::SmallRune as u8 || mode == AimMode::BigRune as u8
}

/// Gravity ("down") in the camera frame from a frame's attitude (`[w, x, y, z]`, gimbal to
/// base) and the camera's mounting; `None` when the attitude is not a unit quaternion.
pub fn down_in_camera(attitude: [f32; 4], camera_to_gimbal: &Isometry3<f64>) -> Option<[f64; 3]> {
    let gimbal_to_base = quat_from_wire(attitude)?;
    let camera_to_base = gimbal_to_base * camera_to_gimbal.rotation;
    let down = camera_to_base.inverse() * Vector3::new(0.0, 0.0, -1.0);
    Some([down.x, down.y, down.z])
}

/// Detects what the frame's mode asks for into `list` (made by [`list_for_frame`]): in the rune
/// modes (2, 3) the rune lit in our own colour (the enemy colour's other) into `list.rune`,
/// with gravity from the frame's attitude, and no plates; otherwise the plates of the enemy
/// colour, `list.rune` left invalid. On an error `list` holds no plates and no rune.
pub fn detect_into(
    detector: &mut Detector,
    rune: &mut RuneDetector,
    camera_to_gimbal: &Isometry3<f64>,
    header: &FrameHeader,
    format: PixelFormat,
    payload: &[u8],
    list: &mut ArmorList,
) -> Result<(), DetectError> {
    let enemy = ArmorColor::from_u8(header.enemy_color);
    list.count = 0;
    list.rune = RuneTarget::default();
    let frame = FrameView::new(payload, header.width, header.height, header.stride, format);
    // Gravity lets both PnPs use what is known of the target's attitude (a plate pitched back
    // 15°, an upright rune face); none when the frame has no valid attitude.
    let gravity = if header.flags & frame_flags::ATTITUDE_VALID != 0 {
        down_in_camera(header.attitude, camera_to_gimbal)
    } else {
        None
    };
    let result = if is_rune_mode(header.mode) {
        rune.set_gravity(gravity);
        rune.detect_frame(frame, enemy.other(), &mut list.rune)
    } else {
        detector.set_gravity(gravity.filter(|_| detector.gravity_yaw_search()));
        detector.detect_frame(frame, enemy, list)
    };
    if result.is_err() {
        list.count = 0;
        list.rune = RuneTarget::default();
    }
    result
}

// Warned-once bits of failures other than frame rejections.
const WARN_RECEIVE: u32 = 1 << 8;
const WARN_LOAN: u32 = 1 << 9;
const WARN_SEND: u32 = 1 << 10;
const WARN_NOTIFY: u32 = 1 << 11;
const WARN_DETECT: u32 = 1 << 12;

struct DetectorStage {
    subscriber: Subscriber<Ipc, [u8], FrameHeader>,
    publisher: Publisher<Ipc, ArmorList, ()>,
    notifier: Notifier<Ipc>,
    detector: Detector,
    rune: RuneDetector,
    camera_to_gimbal: Isometry3<f64>,
    warned: u32,
}

/// Runs the detector stage until SIGINT/SIGTERM.
pub fn run(rt: &mut StageRuntime) -> anyhow::Result<()> {
    // One OpenCV thread: the stages share the cores, and a frame is cheap enough for one.
    opencv::core::set_num_threads(1)?;
    let (mut stage, listener) = DetectorStage::open(rt)?;
    info!(
        "detector ready on instance {:?}: {} -> {}",
        rt.config.instance,
        names::CAMERA_FRAME,
        names::DETECTOR_ARMORS
    );
    rt.run_on_events(&listener, |rt| stage.on_wakeup(rt))?;
    Ok(())
}

type FrameSample = Sample<Ipc, [u8], FrameHeader>;

impl DetectorStage {
    /// Opens the ports and builds the detector; also returns the frame wake-up listener.
    fn open(rt: &StageRuntime) -> anyhow::Result<(Self, Listener<Ipc>)> {
        let node = &rt.node;
        let frames = services::frame_service(node)?;
        let subscriber = services::frame_subscriber(&frames)?;
        let listener = services::wakeup_event(node, names::CAMERA_FRAME)?
            .listener_builder()
            .create()
            .map_err(|e| anyhow!("cannot create the {} listener: {e}", names::CAMERA_FRAME))?;
        let publisher = services::armors_service(node)?
            .publisher_builder()
            .create()
            .map_err(|e| {
                anyhow!(
                    "cannot create the {} publisher: {e}",
                    names::DETECTOR_ARMORS
                )
            })?;
        let notifier = services::wakeup_event(node, names::DETECTOR_ARMORS)?
            .notifier_builder()
            .create()
            .map_err(|e| anyhow!("cannot create the {} notifier: {e}", names::DETECTOR_ARMORS))?;
        // A detector that cannot be built (bad setting, number model, ONNX Runtime) is a
        // configuration error: exit 2, not restarted.
        let detector = Detector::new(&rt.config.detector, &rt.config.camera)
            .map_err(hawkeye_shared::stage::ConfigFault::new)
            .context("cannot set up the detector")?;
        let rune = RuneDetector::new(&rt.config.detector, &rt.config.camera)
            .map_err(hawkeye_shared::stage::ConfigFault::new)
            .context("cannot set up the rune detector")?;
        let stage = DetectorStage {
            subscriber,
            publisher,
            notifier,
            detector,
            rune,
            camera_to_gimbal: camera_to_gimbal(&rt.config.extrinsics),
            warned: 0,
        };
        Ok((stage, listener))
    }

    /// Warns about a kind of failure the first time it happens.
    fn warn_once(&mut self, bit: u32, message: impl FnOnce() -> String) {
        if self.warned & bit == 0 {
            self.warned |= bit;
            warn!("{} (further ones are only counted)", message());
        }
    }

    fn on_wakeup(&mut self, rt: &mut StageRuntime) {
        for _ in 0..MAX_FRAMES_PER_WAKEUP {
            let Some(frame) = self.take_newest(rt) else {
                return;
            };
            // Live parameters change between frames, never within one.
            if rt.take_live_params() {
                self.detector.set_live(&rt.config.detector);
                self.rune.set_live(&rt.config.detector);
            }
            self.process(rt, frame);
            rt.beat_if_due();
        }
    }

    /// Receives until the subscriber is empty and returns the newest sample. The subscriber may
    /// borrow only one frame, so an older sample is released before the newer is taken.
    fn take_newest(&mut self, rt: &mut StageRuntime) -> Option<FrameSample> {
        let mut newest: Option<FrameSample> = None;
        loop {
            if newest.is_some() && !matches!(self.subscriber.has_samples(), Ok(true)) {
                return newest;
            }
            drop(newest.take());
            match self.subscriber.receive() {
                Ok(Some(s)) => {
                    rt.count(counter::INPUTS, 1);
                    newest = Some(s);
                }
                Ok(None) => return None,
                Err(e) => {
                    rt.count(counter::ERRORS, 1);
                    self.warn_once(WARN_RECEIVE, || format!("cannot receive a frame: {e:?}"));
                    return None;
                }
            }
        }
    }

    fn process(&mut self, rt: &mut StageRuntime, frame: FrameSample) {
        let header = *frame.user_header();
        let format = match check_frame(&header, frame.payload().len()) {
            Ok(f) => f,
            Err(reject) => {
                rt.count(counter::REJECTED, 1);
                self.warn_once(reject.bit(), || {
                    format!("frame {} rejected: {reject}", header.seq)
                });
                return;
            }
        };
        let start = monotonic_ns();
        let sample = match self.publisher.loan_uninit() {
            Ok(s) => s,
            Err(e) => {
                rt.count(counter::ERRORS, 1);
                self.warn_once(WARN_LOAN, || format!("cannot loan an armor list: {e:?}"));
                return;
            }
        };
        let mut sample = sample.write_payload(list_for_frame(&header, start));
        let list = sample.payload_mut();
        let result = detect_into(
            &mut self.detector,
            &mut self.rune,
            &self.camera_to_gimbal,
            &header,
            format,
            frame.payload(),
            list,
        );
        drop(frame);
        if let Err(e) = result {
            rt.count(counter::ERRORS, 1);
            self.warn_once(WARN_DETECT, || {
                format!("detection failed on frame {}: {e}", header.seq)
            });
        }
        list.stamps.detector_end_ns = monotonic_ns();
        match sample.send() {
            Ok(_) => rt.count(counter::OUTPUTS, 1),
            Err(e) => {
                rt.count(counter::ERRORS, 1);
                self.warn_once(WARN_SEND, || format!("cannot send an armor list: {e:?}"));
                return;
            }
        }
        if let Err(e) = self.notifier.notify() {
            rt.count(counter::ERRORS, 1);
            self.warn_once(WARN_NOTIFY, || {
                format!("cannot notify {}: {e:?}", names::DETECTOR_ARMORS)
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> FrameHeader {
        FrameHeader {
            seq: 42,
            width: 1440,
            height: 1080,
            stride: 4320,
            pixel_format: PixelFormat::Bgr8 as u32,
            attitude: [1.0, 0.0, 0.0, 0.0],
            bullet_speed: 25.0,
            mode: 1,
            enemy_color: 1,
            ..FrameHeader::default()
        }
    }

    #[test]
    fn consistent_bgr_frames_pass_the_header_check() {
        assert_eq!(check_frame(&header(), 4320 * 1080), Ok(PixelFormat::Bgr8));
        let padded = FrameHeader {
            stride: 4352,
            ..header()
        };
        assert_eq!(check_frame(&padded, 4352 * 1080), Ok(PixelFormat::Bgr8));
        let bayer = FrameHeader {
            stride: 1440,
            pixel_format: PixelFormat::BayerRg8 as u32,
            ..header()
        };
        assert_eq!(check_frame(&bayer, 1440 * 1080), Ok(PixelFormat::BayerRg8));
        assert!(matches!(
            check_frame(
                &FrameHeader {
                    stride: 1439,
                    ..bayer
                },
                1439 * 1080
            ),
            Err(FrameReject::Geometry { .. })
        ));
    }

    #[test]
    fn inconsistent_headers_are_rejected_by_kind() {
        let h = header();
        assert!(matches!(
            check_frame(
                &FrameHeader {
                    pixel_format: 9,
                    ..h
                },
                4320 * 1080
            ),
            Err(FrameReject::UnknownPixelFormat(9))
        ));
        assert!(matches!(
            check_frame(
                &FrameHeader {
                    pixel_format: PixelFormat::Mono8 as u32,
                    ..h
                },
                4320 * 1080
            ),
            Err(FrameReject::UnsupportedPixelFormat(PixelFormat::Mono8))
        ));
        assert!(matches!(
            check_frame(&FrameHeader { stride: 1440, ..h }, 1440 * 1080),
            Err(FrameReject::Geometry { .. })
        ));
        assert!(matches!(
            check_frame(&FrameHeader { width: 0, ..h }, 4320 * 1080),
            Err(FrameReject::Geometry { .. })
        ));
        let e = check_frame(&h, 100).unwrap_err();
        assert!(matches!(
            e,
            FrameReject::PayloadSize {
                len: 100,
                expected: 4_665_600
            }
        ));
        assert!(e.to_string().contains("4665600"), "{e}");
    }

    /// Publishes frames through iceoryx2 on a private instance, wakes the stage and reads the
    /// lists it publishes.
    #[test]
    fn frames_in_shared_memory_become_published_armor_lists() {
        use crate::test_scene::{render, Plate};
        use hawkeye_shared::config::Config;
        use hawkeye_shared::messages::{plate_size, StageId};
        use opencv::prelude::*;

        let cfg = Config {
            instance: format!("dettest{}", std::process::id()),
            ..Config::default()
        };
        // Declared first, dropped last: removes the instance's files once every port is gone.
        let _cleanup = ShmCleanup(cfg.instance.clone());
        let mut rt = StageRuntime::start(StageId::Detector, cfg.clone()).unwrap();
        let (mut stage, _listener) = DetectorStage::open(&rt).unwrap();

        let node = services::create_node(&cfg.instance, "fake-sensor").unwrap();
        let frames = services::frame_service(&node).unwrap();
        let bytes = cfg.camera.frame_bytes();
        let publisher = services::frame_publisher(&frames, bytes).unwrap();
        let lists = services::armors_service(&node)
            .unwrap()
            .subscriber_builder()
            .create()
            .unwrap();

        let plate = Plate::new(plate_size::SMALL, 3, ArmorColor::Blue, [0.1, 0.1, 3.0], 0.0);
        let img = render(&cfg.camera, &[plate]);
        let send = |h: FrameHeader, payload: &[u8]| {
            let mut s = publisher
                .loan_slice_uninit(payload.len())
                .unwrap()
                .write_from_slice(payload);
            *s.user_header_mut() = h;
            s.send().unwrap();
        };
        let mut h = header();
        h.stamps.captured_ns = 123;
        send(h, img.data_bytes().unwrap());
        stage.on_wakeup(&mut rt);
        let got = lists.receive().unwrap().expect("a list for the frame");
        let list = *got.payload();
        assert_eq!(list.frame_seq, 42);
        assert_eq!(list.count, 1, "{:?}", list.armors());
        assert_eq!(list.armors()[0].label, 3);
        assert_eq!(list.stamps.captured_ns, 123);
        assert!(list.stamps.detector_start_ns > 0);
        assert!(list.stamps.detector_end_ns >= list.stamps.detector_start_ns);
        assert_eq!(list.enemy_color, ArmorColor::Blue as u8);
        drop(got);

        // Red enemy: an empty list is still published.
        send(
            FrameHeader {
                seq: 43,
                enemy_color: 0,
                ..h
            },
            img.data_bytes().unwrap(),
        );
        stage.on_wakeup(&mut rt);
        let list = *lists.receive().unwrap().unwrap().payload();
        assert_eq!((list.frame_seq, list.count), (43, 0));

        // A header that does not match its payload is rejected and nothing is published.
        send(
            FrameHeader {
                seq: 44,
                stride: 4000,
                ..h
            },
            img.data_bytes().unwrap(),
        );
        stage.on_wakeup(&mut rt);
        assert!(lists.receive().unwrap().is_none());
        assert_eq!(rt.counters[counter::INPUTS], 3);
        assert_eq!(rt.counters[counter::OUTPUTS], 2);
        assert_eq!(rt.counters[counter::REJECTED], 1);

        // Two frames before a wake-up: only the newest is detected.
        send(FrameHeader { seq: 45, ..h }, img.data_bytes().unwrap());
        send(FrameHeader { seq: 46, ..h }, img.data_bytes().unwrap());
        stage.on_wakeup(&mut rt);
        let list = *lists.receive().unwrap().unwrap().payload();
        assert_eq!((list.frame_seq, list.count), (46, 1));
        assert!(lists.receive().unwrap().is_none());
        assert_eq!(rt.counters[counter::OUTPUTS], 3);
        assert_eq!(rt.counters[counter::ERRORS], 0);
    }

    #[test]
    fn the_frame_mode_picks_armor_or_rune_detection() {
        use crate::test_scene::{render, Plate};
        use hawkeye_shared::config::{Config, RuneMode};
        use hawkeye_shared::frames::quat_to_wire;
        use hawkeye_shared::messages::plate_size;
        use hawkeye_sim::Arena;
        use opencv::prelude::*;

        let mut cfg = Config::default();
        cfg.detector.classifier = hawkeye_shared::config::ClassifierKind::Template; // no ONNX Runtime needed
        let mut det = Detector::new(&cfg.detector, &cfg.camera).unwrap();
        let mut rune = RuneDetector::new(&cfg.detector, &cfg.camera).unwrap();
        let c2g = camera_to_gimbal(&cfg.extrinsics);
        let bgr = PixelFormat::Bgr8;
        // A blue plate (the enemy in `header()`), armor mode: exactly the armor detector's list.
        let plate = Plate::new(plate_size::SMALL, 3, ArmorColor::Blue, [0.1, 0.1, 3.0], 0.0);
        let img = render(&cfg.camera, &[plate]);
        let plate_frame = img.data_bytes().unwrap();
        let h = header();
        let mut want = list_for_frame(&h, 0);
        det.detect(plate_frame, 1440, 1080, 4320, ArmorColor::Blue, &mut want)
            .unwrap();
        let mut got = list_for_frame(&h, 0);
        detect_into(&mut det, &mut rune, &c2g, &h, bgr, plate_frame, &mut got).unwrap();
        assert_eq!(got.count, 1);
        assert_eq!(got, want);
        assert_eq!(got.rune, RuneTarget::default());
        // The rune modes look for the rune only: no plates, and no rune in this frame.
        for mode in [AimMode::SmallRune as u8, AimMode::BigRune as u8] {
            let h = FrameHeader { mode, ..header() };
            let mut got = list_for_frame(&h, 0);
            detect_into(&mut det, &mut rune, &c2g, &h, bgr, plate_frame, &mut got).unwrap();
            assert_eq!(
                (got.count, got.rune),
                (0, RuneTarget::default()),
                "mode {mode}"
            );
        }
        // A big rune lit red (ours, the enemy being blue), seen from the arena's gimbal.
        let mut rc = Config::default();
        rc.sim.rune = RuneMode::Big;
        rc.sim.enemy_color = ArmorColor::Blue;
        rc.sim.initial_yaw_deg = 0.0;
        rc.sim.initial_pitch_deg = (1.0f64 / 7.0).atan().to_degrees();
        let mut arena = Arena::new(&rc);
        let mut frame = vec![0u8; 4320 * 1080];
        arena.render(0.3, &mut frame, 4320);
        let truth = arena.truth(0.3);
        let attitude = quat_to_wire(&arena.gimbal().attitude());
        let h = FrameHeader {
            mode: AimMode::BigRune as u8,
            attitude,
            flags: frame_flags::ATTITUDE_VALID,
            ..header()
        };
        let mut got = list_for_frame(&h, 0);
        detect_into(&mut det, &mut rune, &c2g, &h, bgr, &frame, &mut got).unwrap();
        assert_eq!((got.count, got.rune.valid), (0, 1), "{:?}", got.rune);
        let [u, v] = truth.rune_targets_px[truth.rune_active as usize];
        let [x, y] = got.rune.target_px;
        assert!((x - u).hypot(y - v) < 0.5, "{:?} vs {u}, {v}", got.rune);
        // Its face is vertical: the normal is level in the base frame.
        let cam_to_base = quat_from_wire(attitude).unwrap() * c2g.rotation;
        let n = cam_to_base * Vector3::from(got.rune.normal_camera.map(f64::from));
        assert!(n.z.abs() < 0.01, "{n}");
        // Armor mode on the rune frame: no rune, and its lights are not the enemy's plates.
        let h = FrameHeader {
            attitude,
            ..header()
        };
        let mut got = list_for_frame(&h, 0);
        detect_into(&mut det, &mut rune, &c2g, &h, bgr, &frame, &mut got).unwrap();
        assert_eq!(got.rune, RuneTarget::default());
        // A bad payload is an error with an empty list.
        let h = FrameHeader {
            mode: AimMode::BigRune as u8,
            ..header()
        };
        let mut got = list_for_frame(&h, 0);
        got.rune.valid = 1;
        assert!(detect_into(&mut det, &mut rune, &c2g, &h, bgr, &frame[1..], &mut got).is_err());
        assert_eq!((got.count, got.rune), (0, RuneTarget::default()));
    }

    #[test]
    fn gravity_in_the_camera_frame_follows_the_attitude() {
        let c2g = camera_to_gimbal(&hawkeye_shared::config::ExtrinsicsConfig::default());
        // Level gimbal: down is the camera's +y.
        let d = down_in_camera([1.0, 0.0, 0.0, 0.0], &c2g).unwrap();
        assert!((Vector3::from(d) - Vector3::y()).norm() < 1e-9, "{d:?}");
        // Pitched up 30°: down tilts towards the camera's −z (behind the view).
        let q = hawkeye_shared::frames::attitude_from_yaw_pitch(0.3, 30f64.to_radians());
        let d = down_in_camera(hawkeye_shared::frames::quat_to_wire(&q), &c2g).unwrap();
        assert!(
            (d[1] - 30f64.to_radians().cos()).abs() < 1e-6 && d[2] < -0.49,
            "{d:?}"
        );
        assert_eq!(down_in_camera([0.0; 4], &c2g), None);
    }

    struct ShmCleanup(String);

    impl Drop for ShmCleanup {
        fn drop(&mut self) {
            hawkeye_shared::services::remove_shm_if_unused(&self.0);
        }
    }

    #[test]
    fn the_list_carries_the_frame_identity_forward() {
        let mut h = header();
        h.stamps.captured_ns = 5;
        h.stamps.published_ns = 7;
        let l = list_for_frame(&h, 11);
        assert_eq!(l.frame_seq, 42);
        assert_eq!(
            (
                l.stamps.captured_ns,
                l.stamps.published_ns,
                l.stamps.detector_start_ns
            ),
            (5, 7, 11)
        );
        assert_eq!(l.enemy_color, ArmorColor::Blue as u8);
        assert_eq!(
            (l.mode, l.bullet_speed, l.attitude),
            (1, 25.0, [1.0, 0.0, 0.0, 0.0])
        );
        assert_eq!(l.count, 0);
    }
}
