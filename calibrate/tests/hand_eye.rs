//! Hand-eye calibration and its validation on synthetic pairs with a known camera → gimbal
//! extrinsic: a board fixed 1.6 m ahead, the gimbal at a grid of yaw and pitch angles, the IMU
//! attitude and the PnP board pose both noisy. Each method must recover the extrinsic; the
//! validation must pass it and fail a wrong one; bad sweeps must say which motion is missing.

use hawkeye_calibrate::hand_eye::{self, HandEyeError, HandEyeOptions, Method, Pair};
use hawkeye_calibrate::validate::{self, ValidateError, ValidateOptions};
use hawkeye_shared::config::ExtrinsicsConfig;
use hawkeye_shared::frames::{attitude_from_yaw_pitch, camera_to_gimbal};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Deterministic Gaussian noise (SplitMix64 + Box–Muller).
struct Noise(u64);

impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn gaussian(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
    fn vec(&mut self, sd: f64) -> Vector3<f64> {
        Vector3::new(self.gaussian(), self.gaussian(), self.gaussian()) * sd
    }
}

/// The true mount: 0.8° / −0.5° / 1.2° off the barrel, 85 mm ahead, 12 mm right, 47 mm up.
fn truth() -> Isometry3<f64> {
    camera_to_gimbal(&ExtrinsicsConfig {
        rotation_rpy_deg: [0.8, -0.5, 1.2],
        translation_m: [0.085, -0.012, 0.047],
    })
}

/// The board: its first point 1.6 m ahead, its face towards the robot (board z = base −x).
fn board_to_base() -> Isometry3<f64> {
    let r = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
        0.0, 0.0, -1.0, //
        -1.0, 0.0, 0.0, //
        0.0, -1.0, 0.0,
    ));
    Isometry3::from_parts(
        Translation3::new(1.6, 0.12, 0.09),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// Noise of a capture: IMU attitude (rad), PnP rotation (rad), PnP position across and along
/// the line of sight (m).
#[derive(Clone, Copy)]
struct Sd {
    imu: f64,
    pnp_rot: f64,
    pnp_lateral: f64,
    pnp_depth: f64,
}

const NOISY: Sd = Sd {
    imu: 0.02 * std::f64::consts::PI / 180.0,
    pnp_rot: 0.03 * std::f64::consts::PI / 180.0,
    pnp_lateral: 0.05e-3,
    pnp_depth: 0.4e-3,
};

fn pair(
    name: String,
    yaw_deg: f64,
    pitch_deg: f64,
    x: &Isometry3<f64>,
    sd: Sd,
    n: &mut Noise,
) -> Pair {
    let att = attitude_from_yaw_pitch(yaw_deg.to_radians(), pitch_deg.to_radians());
    let g2b = Isometry3::from_parts(Translation3::identity(), att);
    let true_tc = (g2b * x).inverse() * board_to_base();
    let measured_att = att * UnitQuaternion::from_scaled_axis(n.vec(sd.imu));
    let mut t = true_tc.translation.vector;
    let along = t.normalize();
    t += n.vec(sd.pnp_lateral) + along * (n.gaussian() * sd.pnp_depth);
    let r = UnitQuaternion::from_scaled_axis(n.vec(sd.pnp_rot)) * true_tc.rotation;
    Pair {
        name,
        gimbal_to_base: Isometry3::from_parts(Translation3::identity(), measured_att),
        board_to_camera: Isometry3::from_parts(Translation3::from(t), r),
        rate_rad_s: Some(0.0),
        reproj_rms_px: Some(0.1),
    }
}

/// Yaw −12…12° × pitch −8…7°: 20 poses.
fn grid(x: &Isometry3<f64>, sd: Sd, seed: u64) -> Vec<Pair> {
    let mut n = Noise(seed);
    let mut out = Vec::new();
    for yaw in [-12.0, -6.0, 0.0, 6.0, 12.0] {
        for pitch in [-8.0, -3.0, 2.0, 7.0] {
            out.push(pair(format!("y{yaw}p{pitch}"), yaw, pitch, x, sd, &mut n));
        }
    }
    out
}

fn errors(got: &Isometry3<f64>, want: &Isometry3<f64>) -> (f64, f64) {
    (
        got.rotation.angle_to(&want.rotation).to_degrees(),
        (got.translation.vector - want.translation.vector).norm() * 1e3,
    )
}

#[test]
fn every_method_recovers_the_mount_from_noisy_poses() {
    let x = truth();
    let he = hand_eye::calibrate(&grid(&x, NOISY, 7), &HandEyeOptions::default()).unwrap();
    assert!(he.failed.is_empty(), "{:?}", he.failed);
    assert_eq!(he.methods.len(), 5);
    assert_eq!(he.kept.len(), 20);
    for m in &he.methods {
        let (rot, trans) = errors(&m.camera_to_gimbal, &x);
        eprintln!(
            "{:<10} rot {rot:.4}° trans {trans:.3} mm  held back {:?}",
            m.method, m.held_back
        );
        // Rotation: a motion's axis is off by about its noise over its angle (0.06° over
        // 6–25° here), which all methods share; OpenCV's own test accepts 0.6–1.2° / 50 mm.
        assert!(rot < 0.3, "{}: rotation off by {rot}°", m.method);
        assert!(trans < 5.0, "{}: translation off by {trans} mm", m.method);
    }
    let best = he.best();
    assert!(
        he.methods
            .iter()
            .all(|m| best.held_back.position_rms_mm <= m.held_back.position_rms_mm),
        "the best method has the smallest held-back residual"
    );
}

#[test]
fn without_noise_every_method_is_exact() {
    let x = truth();
    let exact = Sd {
        imu: 0.0,
        pnp_rot: 0.0,
        pnp_lateral: 0.0,
        pnp_depth: 0.0,
    };
    let he = hand_eye::calibrate(&grid(&x, exact, 1), &HandEyeOptions::default()).unwrap();
    assert!(he.failed.is_empty(), "{:?}", he.failed);
    assert_eq!(he.methods.len(), 5);
    for m in &he.methods {
        let (rot, trans) = errors(&m.camera_to_gimbal, &x);
        assert!(
            rot < 1e-6 && trans < 1e-3,
            "{}: {rot}° {trans} mm",
            m.method
        );
        assert!(m.held_back.position_rms_mm < 1e-3, "{:?}", m.held_back);
    }
}

#[test]
fn a_sweep_in_yaw_only_is_refused_asking_for_pitch() {
    let x = truth();
    let mut n = Noise(3);
    let pairs: Vec<Pair> = (0..10)
        .map(|i| {
            pair(
                format!("{i}"),
                -15.0 + 3.0 * i as f64,
                2.0,
                &x,
                NOISY,
                &mut n,
            )
        })
        .collect();
    let e = hand_eye::calibrate(&pairs, &HandEyeOptions::default()).unwrap_err();
    assert!(
        matches!(e, HandEyeError::OneAxis { moved: "yaw", .. }),
        "{e}"
    );
    assert!(e.to_string().contains("pitch the gimbal"), "{e}");
}

#[test]
fn a_sweep_in_pitch_only_is_refused_asking_for_yaw() {
    let x = truth();
    let mut n = Noise(4);
    let pairs: Vec<Pair> = (0..10)
        .map(|i| {
            pair(
                format!("{i}"),
                5.0,
                -10.0 + 2.0 * i as f64,
                &x,
                NOISY,
                &mut n,
            )
        })
        .collect();
    let e = hand_eye::calibrate(&pairs, &HandEyeOptions::default()).unwrap_err();
    assert!(
        matches!(e, HandEyeError::OneAxis { moved: "pitch", .. }),
        "{e}"
    );
    assert!(e.to_string().contains("yaw the gimbal"), "{e}");
}

#[test]
fn motions_too_small_are_refused_with_the_largest_rotation() {
    let x = truth();
    let mut n = Noise(5);
    let mut pairs = Vec::new();
    for yaw in [-2.0, 0.0, 2.0] {
        for pitch in [-1.5, 0.0, 1.5] {
            pairs.push(pair(
                format!("{yaw},{pitch}"),
                yaw,
                pitch,
                &x,
                NOISY,
                &mut n,
            ));
        }
    }
    let e = hand_eye::calibrate(&pairs, &HandEyeOptions::default()).unwrap_err();
    let HandEyeError::MotionTooSmall { largest_deg, .. } = e else {
        panic!("{e}");
    };
    assert!((4.0..6.0).contains(&largest_deg), "{largest_deg}");
    assert!(e.to_string().contains("sweep the gimbal further"), "{e}");
}

#[test]
fn near_duplicate_and_blurred_poses_are_rejected_by_name() {
    let x = truth();
    let mut pairs = grid(&x, NOISY, 9);
    let mut dup = pairs[3].clone();
    dup.name = "again".into();
    pairs.push(dup);
    pairs[5].rate_rad_s = Some(1.5);
    pairs[6].reproj_rms_px = Some(4.0);
    let he = hand_eye::calibrate(&pairs, &HandEyeOptions::default()).unwrap();
    let why = |name: &str| {
        he.rejected
            .iter()
            .find(|r| r.name == name)
            .map(|r| r.why.clone())
            .unwrap_or_default()
    };
    assert!(
        why("again").starts_with("near-duplicate"),
        "{:?}",
        he.rejected
    );
    assert!(
        why(&pairs[5].name).starts_with("moving"),
        "{:?}",
        he.rejected
    );
    assert!(
        why(&pairs[6].name).starts_with("badly fitted"),
        "{:?}",
        he.rejected
    );
    assert_eq!(he.rejected.len(), 3);
    assert_eq!(he.kept.len(), 18);
}

#[test]
fn too_few_usable_poses_are_refused_with_the_reasons() {
    let x = truth();
    let mut pairs = grid(&x, NOISY, 11);
    for p in pairs.iter_mut().skip(4) {
        p.rate_rad_s = Some(2.0);
    }
    let e = hand_eye::calibrate(&pairs, &HandEyeOptions::default()).unwrap_err();
    assert!(
        matches!(e, HandEyeError::TooFewPoses { kept: 4, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("16 moving"), "{e}");
}

/// The mount `x` turned by `deg` about camera-frame `axis` (right-multiplied).
fn turned(x: &Isometry3<f64>, axis: Vector3<f64>, deg: f64) -> Isometry3<f64> {
    x * UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), deg.to_radians())
}

#[test]
fn the_validation_passes_the_true_mount_and_fails_a_rolled_or_shifted_one() {
    let x = truth();
    let views = grid(&x, NOISY, 13);
    let opts = ValidateOptions::default();
    let good = validate::validate(&x, &views, &opts).unwrap();
    assert!(good.pass, "{good:?}");
    assert!((good.board_distance_m - 1.607).abs() < 0.01, "{good:?}");
    assert_eq!(good.views, 20);
    // Rolled 2° about the optical axis: the board swings with the gimbal's yaw and pitch.
    let rolled = validate::validate(&turned(&x, Vector3::z(), 2.0), &views, &opts).unwrap();
    assert!(!rolled.pass, "{rolled:?}");
    assert!(
        rolled.position_p95_mm > 3.0 * good.position_p95_mm,
        "{rolled:?}"
    );
    // 30 mm to the side in the gimbal frame: the board moves by R·δ as the gimbal yaws.
    let shifted = Isometry3::from_parts(
        Translation3::new(0.0, 0.03, 0.0),
        UnitQuaternion::identity(),
    ) * x;
    let shifted = validate::validate(&shifted, &views, &opts).unwrap();
    assert!(!shifted.pass, "30 mm off: {shifted:?}");
}

/// The check's blind spot, kept visible: a mount error about the yaw or pitch axis turns the
/// whole scene as seen from the gimbal, and a board on the barrel's line hardly moves; it shows
/// only in the board's orientation. Hand-eye (AX = XB) determines it; this check does not.
#[test]
fn a_mount_error_in_yaw_shows_in_the_board_orientation_not_its_position() {
    let x = truth();
    let views = grid(&x, NOISY, 13);
    let opts = ValidateOptions::default();
    let good = validate::validate(&x, &views, &opts).unwrap();
    let yawed = validate::validate(&turned(&x, Vector3::y(), 1.0), &views, &opts).unwrap();
    assert!(
        yawed.position_p95_mm < good.position_p95_mm + 1.0,
        "{yawed:?}"
    );
    assert!(
        yawed.rotation_p95_deg > good.rotation_p95_deg + 0.03,
        "{yawed:?} vs {good:?}"
    );
}

#[test]
fn a_validation_with_a_still_gimbal_is_refused() {
    let x = truth();
    let mut n = Noise(17);
    let views: Vec<Pair> = (0..8)
        .map(|i| pair(format!("{i}"), 0.5 * i as f64, 0.0, &x, NOISY, &mut n))
        .collect();
    let e = validate::validate(&x, &views, &ValidateOptions::default()).unwrap_err();
    assert!(matches!(e, ValidateError::NoMotion { .. }), "{e}");
    let e = validate::validate(&x, &views[..2], &ValidateOptions::default()).unwrap_err();
    assert!(
        matches!(e, ValidateError::TooFewViews { got: 2, .. }),
        "{e}"
    );
}

#[test]
fn methods_are_named_as_on_the_command_line() {
    let names: Vec<&str> = Method::ALL.iter().map(|m| m.name()).collect();
    assert_eq!(names, ["tsai", "park", "horaud", "andreff", "daniilidis"]);
}
