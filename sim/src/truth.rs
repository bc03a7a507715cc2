//! Ground truth of a simulated frame (the `sim/truth` message) and the scoring of a detector's
//! armor list against it. The detector and predictor never see the truth; benches and the
//! monitor do.

use crate::camera::{Distortion, Pinhole};
use crate::robot::PlatePose;
use crate::rune::ArmState;
use crate::world::World;
use hawkeye_shared::frames::LIGHT_BAR_LENGTH_M;
use hawkeye_shared::messages::{ArmorColor, ArmorList, Truth, TruthPlate, MAX_TRUTH_PLATES};
use nalgebra::{Isometry3, Point3};

/// Plates seen closer than this to edge-on (cos of the angle between the normal and the line of
/// sight) are not expected to be detected.
const MIN_VISIBLE_COS: f64 = 0.26;

fn f32x3(p: &Point3<f64>) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.z as f32]
}

/// The light-bar end points of a plate in [`hawkeye_shared::messages::Armor::corners`] order
/// (left top, left bottom, right bottom, right top), base frame.
pub fn bar_end_points(p: &PlatePose) -> [Point3<f64>; 4] {
    let (hw, hl) = (p.width / 2.0, LIGHT_BAR_LENGTH_M / 2.0);
    [
        p.point(-hw, -hl),
        p.point(-hw, hl),
        p.point(hw, hl),
        p.point(hw, -hl),
    ]
}

/// Ground truth of one plate seen by a camera at `world_to_camera` (base → camera) with
/// intrinsics `cam` and lens `lens`.
pub fn truth_plate(
    p: &PlatePose,
    world_to_camera: &Isometry3<f64>,
    cam: &Pinhole,
    lens: &Distortion,
) -> TruthPlate {
    let mut corners = [[f32::NAN; 2]; 4];
    let mut inside = true;
    for (c, x) in corners.iter_mut().zip(bar_end_points(p)) {
        match cam.project_distorted(lens, &(world_to_camera * x)) {
            Some([u, v]) => {
                *c = [u as f32, v as f32];
                inside &= u >= 0.0 && v >= 0.0 && u < cam.width as f64 && v < cam.height as f64;
            }
            None => inside = false,
        }
    }
    let camera_pos = world_to_camera.inverse() * Point3::origin();
    let facing = p.normal().dot(&(camera_pos - p.center).normalize());
    TruthPlate {
        corners_px: corners,
        center_camera: f32x3(&(world_to_camera * p.center)),
        center_base: f32x3(&p.center),
        normal_base: f32x3(&p.normal().into()),
        robot: p.robot as u8,
        index: p.index as u8,
        label: p.label,
        size: p.size,
        color: p.color as u8,
        visible: (inside && facing > MIN_VISIBLE_COS) as u8,
        reserved: [0; 2],
        view_angle_deg: facing.clamp(-1.0, 1.0).acos().to_degrees() as f32,
        normal_camera: f32x3(&(world_to_camera.rotation * p.normal()).into()),
    }
}

/// Ground truth at arena time `t` (the true exposure instant) for a camera at `world_to_camera`
/// (base → camera) with intrinsics `cam` and lens `lens` (pixel positions are distorted as the
/// rendered image is). `frame_seq` and `captured_ns` are left for the caller.
pub fn truth_at(
    world: &World,
    t: f64,
    world_to_camera: &Isometry3<f64>,
    cam: &Pinhole,
    lens: &Distortion,
) -> Truth {
    let mut truth = Truth {
        exposure_time_s: t,
        rune_active: u8::MAX,
        ..Truth::default()
    };
    for p in world.plates(t).iter().take(MAX_TRUTH_PLATES) {
        truth.plates[truth.count as usize] = truth_plate(p, world_to_camera, cam, lens);
        truth.count += 1;
    }
    if let Some(r) = world.rune() {
        truth.rune_mode = match r.params().kind {
            crate::rune::RuneKind::Small => 1,
            crate::rune::RuneKind::Big => 2,
        };
        truth.rune_active = r.active().map_or(u8::MAX, |a| a as u8);
        for (s, st) in truth.rune_states.iter_mut().zip(r.states()) {
            *s = match st {
                ArmState::Inactive => 0,
                ArmState::Active => 1,
                ArmState::Hit => 2,
            };
        }
        truth.rune_angle_rad = r.motion().angle(t) as f32;
        truth.rune_speed_rad_s = r.motion().speed(t) as f32;
        truth.rune_center_base = f32x3(&r.plane().0);
        for (px, c) in truth.rune_targets_px.iter_mut().zip(r.targets(t)) {
            *px = cam
                .project_distorted(lens, &(world_to_camera * c))
                .map_or([f32::NAN; 2], |[u, v]| [u as f32, v as f32]);
        }
    }
    truth
}

/// How one detected armor matched its true plate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlateMatch {
    /// Mean distance of the four corners from the true ones, pixels.
    pub corner_err_px: f64,
    /// Distance of the PnP position from the true plate centre (camera frame), metres.
    pub position_err_m: f64,
    /// True distance of the plate, metres.
    pub distance_m: f64,
    /// The label was right.
    pub label_ok: bool,
    /// View angle of the true plate, degrees (0 head-on).
    pub view_angle_deg: f32,
    /// Error of the detected plate's yaw (its outward normal's heading about the camera's
    /// vertical axis, from the PnP orientation) against the true one, degrees, signed
    /// (wrapped to ±180°). The one that spin tracking and plate switching read.
    pub yaw_err_deg: f64,
}

/// One frame's detection scored against its truth.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FrameMatch {
    /// Visible true plates of the colour the detector looked for.
    pub visible: u32,
    /// Those a detection matched.
    pub matched: Vec<PlateMatch>,
    /// View angle (degrees, see `TruthPlate::view_angle_deg`) of every visible plate, and
    /// whether it was matched.
    pub by_angle: Vec<(f32, bool)>,
    /// Detections that matched no visible true plate.
    pub false_positives: u32,
}

/// Scores `list` against `truth`: each visible true plate of `color` is matched to the nearest
/// unmatched detection whose corner centroid lies within half the plate's pixel width (at least
/// 8 px) of the true centroid.
pub fn match_detections(truth: &Truth, list: &ArmorList, color: ArmorColor) -> FrameMatch {
    let centroid = |c: &[[f32; 2]; 4]| {
        let (mut x, mut y) = (0.0, 0.0);
        for p in c {
            x += p[0] as f64 / 4.0;
            y += p[1] as f64 / 4.0;
        }
        (x, y)
    };
    let dets = list.armors();
    let mut used = vec![false; dets.len()];
    let mut out = FrameMatch::default();
    for tp in truth
        .plates()
        .iter()
        .filter(|p| p.visible == 1 && p.color == color as u8)
    {
        out.visible += 1;
        let (tx, ty) = centroid(&tp.corners_px);
        let width_px = ((tp.corners_px[3][0] - tp.corners_px[0][0]) as f64)
            .hypot((tp.corners_px[3][1] - tp.corners_px[0][1]) as f64);
        let gate = (width_px / 2.0).max(8.0);
        let best = dets
            .iter()
            .enumerate()
            .filter(|(i, _)| !used[*i])
            .map(|(i, d)| {
                let (x, y) = centroid(&d.corners);
                (i, (x - tx).hypot(y - ty))
            })
            .filter(|(_, d)| *d <= gate)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        out.by_angle.push((tp.view_angle_deg, best.is_some()));
        if let Some((i, _)) = best {
            used[i] = true;
            let d = &dets[i];
            let corner_err_px = d
                .corners
                .iter()
                .zip(&tp.corners_px)
                .map(|(a, b)| ((a[0] - b[0]) as f64).hypot((a[1] - b[1]) as f64))
                .sum::<f64>()
                / 4.0;
            let c = tp.center_camera;
            let pe = [
                (d.position[0] - c[0]) as f64,
                (d.position[1] - c[1]) as f64,
                (d.position[2] - c[2]) as f64,
            ];
            out.matched.push(PlateMatch {
                corner_err_px,
                position_err_m: (pe[0] * pe[0] + pe[1] * pe[1] + pe[2] * pe[2]).sqrt(),
                distance_m: ((c[0] * c[0] + c[1] * c[1] + c[2] * c[2]) as f64).sqrt(),
                label_ok: d.label == tp.label,
                view_angle_deg: tp.view_angle_deg,
                yaw_err_deg: yaw_error_deg(&d.orientation, &tp.normal_camera),
            });
        }
    }
    out.false_positives = used.iter().filter(|u| !**u).count() as u32;
    out
}

/// Heading of a camera-frame direction about the camera's vertical (y) axis, radians (atan2 of
/// x over z).
fn heading(v: [f64; 3]) -> f64 {
    v[0].atan2(v[2])
}

/// Signed yaw error (degrees, ±180) of a detected orientation (quaternion `[w, x, y, z]`,
/// plate → camera, plate z into the plate) against a true outward normal (camera frame).
/// NaN when the orientation is not a unit quaternion.
fn yaw_error_deg(orientation: &[f32; 4], true_normal: &[f32; 3]) -> f64 {
    let Some(q) = hawkeye_shared::frames::quat_from_wire(*orientation) else {
        return f64::NAN;
    };
    let n = q * nalgebra::Vector3::new(0.0, 0.0, -1.0);
    let t = true_normal.map(f64::from);
    let e = (heading([n.x, n.y, n.z]) - heading(t)).to_degrees();
    (e + 180.0).rem_euclid(360.0) - 180.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::config::{CameraConfig, ExtrinsicsConfig, SimConfig};
    use hawkeye_shared::frames::camera_to_gimbal;
    use hawkeye_shared::messages::Armor;

    fn setup(cfg: &SimConfig) -> (World, Isometry3<f64>, Pinhole) {
        let ext = ExtrinsicsConfig {
            rotation_rpy_deg: [0.0; 3],
            translation_m: [0.0; 3],
        };
        (
            World::new(cfg),
            camera_to_gimbal(&ext).inverse(),
            Pinhole::from_config(&CameraConfig::default()),
        )
    }

    #[test]
    fn truth_lists_every_plate_and_only_the_front_one_is_visible() {
        let (w, w2c, cam) = setup(&SimConfig::default());
        let t = truth_at(&w, 0.0, &w2c, &cam, &Distortion::default());
        assert_eq!(t.count, 4);
        let vis: Vec<u8> = t.plates().iter().map(|p| p.visible).collect();
        assert_eq!(vis, vec![1, 0, 0, 0]);
        let p = t.plates[0];
        // Left bars are left of right bars, top above bottom, around the principal point.
        assert!(p.corners_px[0][0] < p.corners_px[3][0]);
        assert!(p.corners_px[0][1] < p.corners_px[1][1]);
        assert!(
            (p.center_camera[2] - 2.75).abs() < 0.01,
            "{:?}",
            p.center_camera
        );
        // Seen from 0.1 m above at 2.75 m (2.1° up), leaning back 15°: 12.9° off head-on.
        assert!(
            (p.view_angle_deg - 12.9).abs() < 0.1,
            "{}",
            p.view_angle_deg
        );
        assert!(t.plates[2].view_angle_deg > 150.0, "the back plate");
        assert_eq!(t.rune_mode, 0);
        assert_eq!(t.rune_active, u8::MAX);
    }

    #[test]
    fn rune_truth_carries_its_state() {
        let cfg = SimConfig {
            rune: hawkeye_shared::config::RuneMode::Big,
            ..SimConfig::default()
        };
        let (w, w2c, cam) = setup(&cfg);
        let t = truth_at(&w, 1.0, &w2c, &cam, &Distortion::default());
        assert_eq!((t.count, t.rune_mode), (0, 2));
        let active = t.rune_active as usize;
        assert!(active < 5 && t.rune_states[active] == 1);
        assert_eq!(t.rune_states.iter().filter(|s| **s == 1).count(), 1);
        let s = t.rune_speed_rad_s.abs();
        assert!((0.0..=2.09).contains(&s), "{s}");
        // Targets project around the rune centre, 0.7 m · f / 7 m ≈ 180 px away.
        for px in t.rune_targets_px {
            let d = ((px[0] - 720.0) as f64).hypot((px[1] - (540.0 - 257.0)) as f64);
            assert!((d - 180.0).abs() < 15.0, "{px:?} {d}");
        }
    }

    #[test]
    fn detections_are_matched_to_the_truth() {
        let (w, w2c, cam) = setup(&SimConfig::default());
        let t = truth_at(&w, 0.0, &w2c, &cam, &Distortion::default());
        let tp = t.plates[0];
        let mut list = ArmorList::default();
        let mut corners = tp.corners_px;
        for c in &mut corners {
            c[0] += 0.5;
        }
        // The detected plate is turned 10° further about the camera's vertical axis.
        let n = tp.normal_camera.map(f64::from);
        let turned =
            nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::y_axis(), 10f64.to_radians())
                * nalgebra::Vector3::new(n[0], n[1], n[2]);
        let q = nalgebra::UnitQuaternion::rotation_between(
            &nalgebra::Vector3::new(0.0, 0.0, -1.0),
            &turned,
        )
        .unwrap();
        list.push(Armor {
            corners,
            orientation: [q.w, q.i, q.j, q.k].map(|v| v as f32),
            label: 3,
            position: [
                tp.center_camera[0],
                tp.center_camera[1],
                tp.center_camera[2] + 0.03,
            ],
            ..Armor::default()
        });
        // A detection far from any plate is a false positive.
        list.push(Armor {
            corners: [[10.0, 10.0]; 4],
            ..Armor::default()
        });
        let m = match_detections(&t, &list, ArmorColor::Red);
        assert_eq!((m.visible, m.matched.len(), m.false_positives), (1, 1, 1));
        let pm = m.matched[0];
        assert!((pm.corner_err_px - 0.5).abs() < 1e-4, "{pm:?}");
        assert!((pm.position_err_m - 0.03).abs() < 1e-4 && pm.label_ok);
        assert!((pm.yaw_err_deg - 10.0).abs() < 1e-3, "{pm:?}");
        // The true normal faces the camera (outward towards it: -z in the camera frame).
        assert!(tp.normal_camera[2] < -0.5, "{:?}", tp.normal_camera);
        // The detector looked for blue: nothing to find, both are false positives.
        let m = match_detections(&t, &list, ArmorColor::Blue);
        assert_eq!((m.visible, m.matched.len(), m.false_positives), (0, 0, 2));
    }
}
