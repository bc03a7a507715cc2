//! What is drawn over one frame: the detector's plates (light-bar ends, number, colour,
//! confidence, distance), the rune target, the predictor's aim point and fire decision, and the
//! arena's true plates where the arena runs. Coordinates are full-resolution image pixels
//! (through the lens distortion, as the detector reports them); the page scales them to the
//! image it shows.

use hawkeye_shared::config::{CameraConfig, ExtrinsicsConfig};
use hawkeye_shared::frames::{attitude_from_yaw_pitch, camera_to_gimbal};
use hawkeye_shared::messages::{
    label, plate_size, track_state, AimCommand, ArmorColor, ArmorList, FrameHeader, Truth,
};
use nalgebra::{Isometry3, Point3, Quaternion, UnitQuaternion, Vector3};
use serde::Serialize;

/// One detected plate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlateView {
    /// Light-bar ends, pixels: left top, left bottom, right bottom, right top.
    pub corners: [[f32; 2]; 4],
    /// Number label (see `hawkeye_shared::messages::label`); 0 not read.
    pub label: u8,
    /// What the page writes beside the plate: `1`…`5`, `outpost`, `sentry`, `base`, `?`.
    pub name: String,
    /// `red` or `blue`.
    pub color: &'static str,
    /// `small` or `large`.
    pub size: &'static str,
    /// Classifier confidence 0–1.
    pub confidence: f32,
    /// Distance from the camera, metres (0 when PnP did not solve).
    pub distance_m: f32,
}

/// The rune target the detector found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RuneView {
    /// Rotation centre (the R logo), pixels.
    pub center: [f32; 2],
    /// Target centre, pixels.
    pub target: [f32; 2],
    /// Target ring's outer corners, pixels.
    pub ring: [[f32; 2]; 4],
}

/// The predictor's decision for this frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AimView {
    /// Where the commanded barrel direction meets the image at the aim distance, pixels
    /// (absent without a target, attitude or a point in front of the camera). The commanded
    /// pitch carries the ballistic lift, so the point sits above the target by the drop.
    pub point: Option<[f32; 2]>,
    /// The fire decision.
    pub fire: bool,
    /// Target label, 0 none.
    pub target: u8,
    /// `lost`, `tracking` or `spinning`.
    pub track: &'static str,
    /// Distance to the aim point, metres.
    pub distance_m: f32,
    /// Commanded yaw and pitch in the base frame, degrees.
    pub yaw_deg: f32,
    /// See `yaw_deg`.
    pub pitch_deg: f32,
}

/// A plate of the arena's ground truth.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TruthPlateView {
    /// Light-bar ends, pixels, in the detector's order.
    pub corners: [[f32; 2]; 4],
    /// Label.
    pub label: u8,
    /// True when the plate faces the camera with all corners in the image.
    pub visible: bool,
}

/// Everything drawn over one frame, as `/api/frame` serves it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameView {
    /// Frame sequence number.
    pub seq: u64,
    /// Capture stamp, CLOCK_MONOTONIC ns.
    pub captured_ns: u64,
    /// Full-resolution size, pixels.
    pub width: u32,
    /// See `width`.
    pub height: u32,
    /// The JPEG's size, pixels.
    pub image_width: u32,
    /// See `image_width`.
    pub image_height: u32,
    /// Where the JPEG is served.
    pub image: String,
    /// Whether the detector's list for this frame had arrived when the view was made.
    pub detected: bool,
    /// The detector's plates.
    pub plates: Vec<PlateView>,
    /// The rune target, when one was found.
    pub rune: Option<RuneView>,
    /// The predictor's command for this frame, when it had arrived.
    pub aim: Option<AimView>,
    /// The arena's true plates (empty on a robot).
    pub truth: Vec<TruthPlateView>,
}

/// The printed name of a label.
pub fn label_name(l: u8) -> String {
    match l {
        label::NONE => "?".into(),
        label::OUTPOST => "outpost".into(),
        label::SENTRY => "sentry".into(),
        label::BASE => "base".into(),
        label::RUNE => "rune".into(),
        n => n.to_string(),
    }
}

/// The plates and rune of a detector list.
pub fn plates(list: &ArmorList) -> (Vec<PlateView>, Option<RuneView>) {
    let n = (list.count as usize).min(list.armors.len());
    let plates = list.armors[..n]
        .iter()
        .map(|a| PlateView {
            corners: a.corners,
            label: a.label,
            name: label_name(a.label),
            color: match ArmorColor::from_u8(a.color) {
                ArmorColor::Red => "red",
                ArmorColor::Blue => "blue",
            },
            size: if a.size == plate_size::LARGE {
                "large"
            } else {
                "small"
            },
            confidence: a.confidence,
            distance_m: Vector3::from(a.position).norm(),
        })
        .collect();
    let r = &list.rune;
    let rune = (r.valid != 0).then_some(RuneView {
        center: r.center_px,
        target: r.target_px,
        ring: r.target_ring_px,
    });
    (plates, rune)
}

/// The arena's true plates of a frame.
pub fn truth_plates(t: &Truth) -> Vec<TruthPlateView> {
    t.plates()
        .iter()
        .map(|p| TruthPlateView {
            corners: p.corners_px,
            label: p.label,
            visible: p.visible != 0,
        })
        .collect()
}

/// The camera model the view projects the aim point with.
#[derive(Debug, Clone)]
pub struct Projector {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    dist: [f64; 5],
    camera_to_gimbal: Isometry3<f64>,
}

impl Projector {
    /// From the configuration in effect: intrinsics, distortion and hand-eye extrinsic.
    pub fn new(cam: &CameraConfig, ext: &ExtrinsicsConfig) -> Self {
        Projector {
            fx: cam.fx,
            fy: cam.fy,
            cx: cam.cx,
            cy: cam.cy,
            dist: cam.distortion,
            camera_to_gimbal: camera_to_gimbal(ext),
        }
    }

    /// Pixel of a camera-frame point (OpenCV's k1 k2 p1 p2 k3 model), `None` behind the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<[f32; 2]> {
        if p.z <= 1e-6 {
            return None;
        }
        let (x, y) = (p.x / p.z, p.y / p.z);
        let [k1, k2, p1, p2, k3] = self.dist;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        Some([
            (self.fx * xd + self.cx) as f32,
            (self.fy * yd + self.cy) as f32,
        ])
    }

    /// Where a command's barrel direction meets the image of the frame taken at `attitude`
    /// (gimbal → base, `[w, x, y, z]`): the point `distance` metres along the commanded yaw and
    /// pitch from the gimbal centre, seen through the camera.
    pub fn aim_point(&self, cmd: &AimCommand, attitude: [f32; 4]) -> Option<[f32; 2]> {
        let [w, x, y, z] = attitude.map(f64::from);
        let q = Quaternion::new(w, x, y, z);
        let usable = q.norm() > 0.5 && cmd.distance.is_finite() && cmd.distance > 0.0;
        if !usable {
            return None;
        }
        let att = UnitQuaternion::from_quaternion(q);
        let dir = attitude_from_yaw_pitch(f64::from(cmd.yaw), f64::from(cmd.pitch));
        let p_base = dir * Point3::new(f64::from(cmd.distance), 0.0, 0.0);
        let p_cam = self.camera_to_gimbal.inverse() * (att.inverse() * p_base);
        self.project(&p_cam)
    }
}

/// The predictor's decision drawn for a frame taken at `h`'s attitude.
pub fn aim(cmd: &AimCommand, h: &FrameHeader, proj: &Projector) -> AimView {
    let has_target = cmd.track_state != track_state::LOST;
    AimView {
        point: if has_target {
            proj.aim_point(cmd, h.attitude)
        } else {
            None
        },
        fire: cmd.fire != 0,
        target: cmd.target,
        track: match cmd.track_state {
            track_state::TRACKING => "tracking",
            track_state::SPINNING => "spinning",
            _ => "lost",
        },
        distance_m: cmd.distance,
        yaw_deg: cmd.yaw.to_degrees(),
        pitch_deg: cmd.pitch.to_degrees(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::frames::yaw_pitch_of;
    use hawkeye_shared::messages::Armor;

    fn q(a: &UnitQuaternion<f64>) -> [f32; 4] {
        [a.w as f32, a.i as f32, a.j as f32, a.k as f32]
    }

    #[test]
    fn aiming_where_the_barrel_points_lands_on_the_image_centre_for_a_centred_camera() {
        let cam = CameraConfig::default();
        let proj = Projector::new(&cam, &ExtrinsicsConfig::default());
        let att = attitude_from_yaw_pitch(0.4, -0.1);
        let (yaw, pitch) = yaw_pitch_of(&att);
        let cmd = AimCommand {
            yaw: yaw as f32,
            pitch: pitch as f32,
            distance: 5.0,
            track_state: track_state::TRACKING,
            ..AimCommand::default()
        };
        let ext = ExtrinsicsConfig::default();
        let off = ext.translation_m;
        let p = proj.aim_point(&cmd, q(&att)).unwrap();
        // The camera sits `off` from the gimbal centre, so the point 5 m down the barrel is
        // off-centre by about f·offset/5 m.
        let tol = 2.0 + cam.fx * (off[1].abs().max(off[2].abs())) / 5.0;
        assert!(
            (f64::from(p[0]) - cam.cx).abs() <= tol && (f64::from(p[1]) - cam.cy).abs() <= tol,
            "{p:?} vs ({}, {}) ± {tol}",
            cam.cx,
            cam.cy
        );
        // Commanding 5° more yaw (to the left) moves the point left by about f·tan 5°.
        let left = AimCommand {
            yaw: cmd.yaw + 5f32.to_radians(),
            ..cmd
        };
        let pl = proj.aim_point(&left, q(&att)).unwrap();
        let expect = cam.fx * 5f64.to_radians().tan();
        let moved = f64::from(p[0] - pl[0]);
        assert!(
            (moved - expect).abs() < 0.05 * expect,
            "{moved} vs {expect}"
        );
        // Behind the camera, or without an attitude, there is no point.
        let back = AimCommand {
            yaw: cmd.yaw + std::f32::consts::PI,
            ..cmd
        };
        assert_eq!(proj.aim_point(&back, q(&att)), None);
        assert_eq!(proj.aim_point(&cmd, [0.0; 4]), None);
    }

    #[test]
    fn a_list_gives_its_plates_with_names_colours_and_distances() {
        let mut list = ArmorList::default();
        list.armors[0] = Armor {
            corners: [[1.0, 2.0], [1.0, 9.0], [8.0, 9.0], [8.0, 2.0]],
            label: 3,
            color: 1,
            size: plate_size::LARGE,
            confidence: 0.9,
            position: [0.0, 3.0, 4.0],
            ..Armor::default()
        };
        list.armors[1] = Armor {
            label: label::OUTPOST,
            ..Armor::default()
        };
        list.armors[2].label = 4;
        list.count = 2;
        let (p, rune) = plates(&list);
        assert_eq!(p.len(), 2, "only the first `count` plates");
        assert_eq!(
            (p[0].name.as_str(), p[0].color, p[0].size),
            ("3", "blue", "large")
        );
        assert!((p[0].distance_m - 5.0).abs() < 1e-6);
        assert_eq!((p[1].name.as_str(), p[1].color), ("outpost", "red"));
        assert!(rune.is_none());
    }
}
