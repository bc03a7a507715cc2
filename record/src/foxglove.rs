//! Foxglove's scene messages, derived from hawkeye's while recording so a file shows more
//! than pixels in Foxglove or Lichtblick: the plates drawn over the image
//! (`ImageAnnotations` on `detector/annotations`), the gimbal attitude and the camera's mount
//! (`FrameTransform` on `tf`: base → gimbal per frame, gimbal → camera once) and the camera
//! intrinsics (`CameraCalibration` on `camera/calibration`, once). Replay ignores them.

use crate::cdr::CdrWriter;
use hawkeye_shared::frames::camera_to_gimbal;
use hawkeye_shared::messages::{frame_flags, ArmorColor, ArmorList, FrameHeader};
use hawkeye_shared::Config;

const SEPARATOR: &str =
    "================================================================================";

/// Topic of the plate annotations.
pub const ANNOTATIONS_TOPIC: &str = "detector/annotations";
/// Topic of the transforms.
pub const TF_TOPIC: &str = "tf";
/// Topic of the camera calibration.
pub const CALIBRATION_TOPIC: &str = "camera/calibration";
/// Schema name of `ImageAnnotations`.
pub const ANNOTATIONS_SCHEMA: &str = "foxglove_msgs/msg/ImageAnnotations";
/// Schema name of `FrameTransform`.
pub const TF_SCHEMA: &str = "foxglove_msgs/msg/FrameTransform";
/// Schema name of `CameraCalibration`.
pub const CALIBRATION_SCHEMA: &str = "foxglove_msgs/msg/CameraCalibration";

fn defs(own: &str, nested: &[&str]) -> String {
    let mut s = own.to_string();
    for n in nested {
        s.push_str(&format!("\n{SEPARATOR}\n{n}"));
    }
    s
}

const TIME: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec";
const POINT2: &str = "MSG: foxglove_msgs/Point2\nfloat64 x\nfloat64 y";
const COLOR: &str = "MSG: foxglove_msgs/Color\nfloat64 r\nfloat64 g\nfloat64 b\nfloat64 a";

/// ros2msg text of `ImageAnnotations`.
pub fn annotations_schema() -> String {
    defs(
        "foxglove_msgs/CircleAnnotation[] circles\nfoxglove_msgs/PointsAnnotation[] points\n\
         foxglove_msgs/TextAnnotation[] texts",
        &[
            "MSG: foxglove_msgs/CircleAnnotation\nbuiltin_interfaces/Time timestamp\n\
             foxglove_msgs/Point2 position\nfloat64 diameter\nfloat64 thickness\n\
             foxglove_msgs/Color fill_color\nfoxglove_msgs/Color outline_color",
            "MSG: foxglove_msgs/PointsAnnotation\nbuiltin_interfaces/Time timestamp\n\
             uint8 UNKNOWN=0\nuint8 POINTS=1\nuint8 LINE_LOOP=2\nuint8 LINE_STRIP=3\n\
             uint8 LINE_LIST=4\nuint8 type\nfoxglove_msgs/Point2[] points\n\
             foxglove_msgs/Color outline_color\nfoxglove_msgs/Color[] outline_colors\n\
             foxglove_msgs/Color fill_color\nfloat64 thickness",
            "MSG: foxglove_msgs/TextAnnotation\nbuiltin_interfaces/Time timestamp\n\
             foxglove_msgs/Point2 position\nstring text\nfloat64 font_size\n\
             foxglove_msgs/Color text_color\nfoxglove_msgs/Color background_color",
            POINT2,
            COLOR,
            TIME,
        ],
    )
}

/// ros2msg text of `FrameTransform`.
pub fn tf_schema() -> String {
    defs(
        "builtin_interfaces/Time timestamp\nstring parent_frame_id\nstring child_frame_id\n\
         geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation",
        &[
            "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z",
            "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w",
            TIME,
        ],
    )
}

/// ros2msg text of `CameraCalibration`.
pub fn calibration_schema() -> String {
    defs(
        "builtin_interfaces/Time timestamp\nstring frame_id\nuint32 width\nuint32 height\n\
         string distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p",
        &[TIME],
    )
}

fn time(w: &mut CdrWriter, ns: u64) {
    w.prim(((ns / 1_000_000_000) as i32).to_le_bytes());
    w.prim(((ns % 1_000_000_000) as u32).to_le_bytes());
}

fn f64s(w: &mut CdrWriter, v: &[f64]) {
    for x in v {
        w.prim(x.to_le_bytes());
    }
}

fn len(w: &mut CdrWriter, n: usize) {
    w.prim((n as u32).to_le_bytes());
}

/// Outline colour of a plate: its team's, opaque.
fn plate_color(color: u8) -> [f64; 4] {
    match ArmorColor::from_u8(color) {
        ArmorColor::Red => [1.0, 0.2, 0.2, 1.0],
        ArmorColor::Blue => [0.2, 0.5, 1.0, 1.0],
    }
}

/// The plates of a list as `ImageAnnotations`: a closed outline through the four light-bar
/// ends and the label with its confidence, stamped with the frame's capture time.
pub fn encode_annotations(list: &ArmorList) -> Vec<u8> {
    let t = list.stamps.captured_ns;
    let armors = list.armors();
    let mut w = CdrWriter::with_capacity(256 + armors.len() * 256);
    len(&mut w, 0); // circles
    len(&mut w, armors.len());
    for a in armors {
        time(&mut w, t);
        w.prim(2u8.to_le_bytes()); // LINE_LOOP
        len(&mut w, 4);
        for c in a.corners {
            f64s(&mut w, &[f64::from(c[0]), f64::from(c[1])]);
        }
        f64s(&mut w, &plate_color(a.color));
        len(&mut w, 0); // outline_colors
        f64s(&mut w, &[0.0; 4]);
        f64s(&mut w, &[2.0]);
    }
    len(&mut w, armors.len());
    for a in armors {
        time(&mut w, t);
        f64s(
            &mut w,
            &[f64::from(a.corners[0][0]), f64::from(a.corners[0][1]) - 6.0],
        );
        w.string(&format!("{} {:.2}", a.label, a.confidence));
        f64s(&mut w, &[14.0]);
        f64s(&mut w, &plate_color(a.color));
        f64s(&mut w, &[0.0, 0.0, 0.0, 0.5]);
    }
    w.finish()
}

/// A `FrameTransform`; `rotation` is `[w, x, y, z]`.
pub fn encode_transform(
    t: u64,
    parent: &str,
    child: &str,
    translation: [f64; 3],
    rotation: [f64; 4],
) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(128);
    time(&mut w, t);
    w.string(parent);
    w.string(child);
    f64s(&mut w, &translation);
    let [qw, qx, qy, qz] = rotation;
    f64s(&mut w, &[qx, qy, qz, qw]);
    w.finish()
}

/// The gimbal's attitude at a frame's capture (base → gimbal), when the frame has one.
pub fn encode_gimbal_transform(h: &FrameHeader) -> Option<Vec<u8>> {
    (h.flags & frame_flags::ATTITUDE_VALID != 0).then(|| {
        encode_transform(
            h.stamps.captured_ns,
            "base",
            "gimbal",
            [0.0; 3],
            h.attitude.map(f64::from),
        )
    })
}

/// The camera's mount on the gimbal (gimbal → camera, from `[extrinsics]`).
pub fn encode_camera_transform(cfg: &Config, t: u64) -> Vec<u8> {
    let iso = camera_to_gimbal(&cfg.extrinsics);
    let v = iso.translation.vector;
    let q = iso.rotation;
    encode_transform(t, "gimbal", "camera", [v.x, v.y, v.z], [q.w, q.i, q.j, q.k])
}

/// The camera's intrinsics and distortion (`plumb_bob`: k1 k2 p1 p2 k3) as
/// `CameraCalibration` of the `camera` frame.
pub fn encode_calibration(cfg: &Config, t: u64) -> Vec<u8> {
    let c = &cfg.camera;
    let mut w = CdrWriter::with_capacity(512);
    time(&mut w, t);
    w.string(crate::msgs::CAMERA_FRAME_ID);
    w.prim(c.width.to_le_bytes());
    w.prim(c.height.to_le_bytes());
    w.string("plumb_bob");
    len(&mut w, c.distortion.len());
    f64s(&mut w, &c.distortion);
    f64s(&mut w, &[c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0]);
    f64s(&mut w, &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    f64s(
        &mut w,
        &[
            c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
    );
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cdr::CdrReader;

    fn f64_at(r: &mut CdrReader<'_>) -> f64 {
        f64::from_le_bytes(r.prim().unwrap())
    }

    #[test]
    fn plates_become_closed_outlines_through_their_light_bar_ends() {
        let mut list = ArmorList::default();
        let mut a = hawkeye_shared::messages::Armor {
            label: 3,
            color: 1,
            confidence: 0.5,
            ..Default::default()
        };
        a.corners = [[10.0, 20.0], [10.0, 40.0], [50.0, 40.0], [50.0, 20.0]];
        list.push(a);
        list.stamps.captured_ns = 2_500_000_000;
        let bytes = encode_annotations(&list);
        let mut r = CdrReader::new(&bytes).unwrap();
        assert_eq!(u32::from_le_bytes(r.prim().unwrap()), 0, "no circles");
        assert_eq!(u32::from_le_bytes(r.prim().unwrap()), 1, "one outline");
        assert_eq!(i32::from_le_bytes(r.prim().unwrap()), 2, "seconds");
        assert_eq!(u32::from_le_bytes(r.prim().unwrap()), 500_000_000);
        assert_eq!(u8::from_le_bytes(r.prim().unwrap()), 2, "LINE_LOOP");
        assert_eq!(u32::from_le_bytes(r.prim().unwrap()), 4, "four points");
        assert_eq!((f64_at(&mut r), f64_at(&mut r)), (10.0, 20.0));
        assert!(annotations_schema().contains("MSG: foxglove_msgs/PointsAnnotation\n"));
    }

    #[test]
    fn the_calibration_carries_the_configured_intrinsics() {
        let cfg = Config::default();
        let bytes = encode_calibration(&cfg, 0);
        let mut r = CdrReader::new(&bytes).unwrap();
        let _: [u8; 8] = [r.prim::<4>().unwrap(), r.prim::<4>().unwrap()]
            .concat()
            .try_into()
            .unwrap();
        assert_eq!(r.string().unwrap(), "camera");
        assert_eq!(u32::from_le_bytes(r.prim().unwrap()), cfg.camera.width);
        assert_eq!(u32::from_le_bytes(r.prim().unwrap()), cfg.camera.height);
        assert_eq!(r.string().unwrap(), "plumb_bob");
        assert_eq!(u32::from_le_bytes(r.prim().unwrap()), 5);
        for _ in 0..5 {
            f64_at(&mut r);
        }
        assert_eq!(f64_at(&mut r), cfg.camera.fx);
    }
}
