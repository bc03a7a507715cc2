//! Aiming at the power rune (能量机关): from the detector's [`RuneTarget`] (camera frame) to the
//! lit target's angle in the rune plane, through [`RunePredictor`] to the point the target will
//! occupy when the projectile arrives, and the fire rule (one shot per lit target).
//!
//! Frames: the rune plane is estimated in the base frame (x forward, y left, z up, metres) from
//! the logo (rotation centre) and the plane normal, both smoothed over frames (the rune does not
//! move). Plane coordinates follow `hawkeye_sim::rune` and [`crate::rune`]: x to the right and y
//! down as the shooter sees the face (y = gravity projected into the plane), angles from +x
//! towards +y.

use super::angle::ARM_STEP_RAD;
use super::{RuneConfig, RuneKind, RunePredictor};
use crate::DISPERSION_MARGIN_SIGMAS;
use hawkeye_shared::messages::RuneTarget;
use nalgebra::{Point3, UnitQuaternion, Vector3};

pub use hawkeye_shared::rune::{TARGET_OUTER_M, TARGET_RADIUS_M};

/// A stored self-check prediction is compared with an observation this close to its time, s
/// (a little over half a 100 Hz frame interval).
const CHECK_SLACK_S: f64 = 0.006;

/// Settings of the rune aim.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RuneAimParams {
    /// Weight of a new frame in the plane's running estimate (centre, normal), 0..1; the
    /// first frames are averaged evenly (weight 1/k for the k-th) until 1/k falls below it.
    pub plane_smoothing: f64,
    /// Valid detections fused before the first shot (the plane average and the angle filter
    /// settle first).
    pub min_observations: u32,
    /// After a shot, hold fire for its flight time plus the latency plus this, seconds: the
    /// next target lights when the shot lands and must be seen before the next shot, or the
    /// shot would hit the target just lit for good (which resets the rune).
    pub fire_settle_s: f64,
    /// Fire only when the predicted miss (gimbal error + aim jump) plus the dispersion margin
    /// is within this fraction of the target's outer radius.
    pub fire_tolerance: f64,
    /// Angular dispersion of the shooter (standard deviation), rad.
    pub dispersion_rad: f64,
    /// Self-check horizon, s: every frame the predictor's angle this far ahead is stored and,
    /// when that time comes, compared with the angle then observed.
    pub check_horizon_s: f64,
    /// Fire only when the last [`RuneAimParams::checks`] self-checks all erred by less than
    /// this, rad (modulo 72°, so a target switch in between does not count).
    pub check_tolerance_rad: f64,
    /// Self-checks that must pass in a row.
    pub checks: usize,
}

impl Default for RuneAimParams {
    fn default() -> Self {
        Self {
            plane_smoothing: 0.05,
            min_observations: 40,
            fire_settle_s: 0.12,
            fire_tolerance: 0.6,
            dispersion_rad: 1.5e-3,
            check_horizon_s: 0.3,
            check_tolerance_rad: 1.5f64.to_radians(),
            checks: 10,
        }
    }
}

/// The rune plane in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunePlane {
    /// Rotation centre (the logo), metres.
    pub center: Point3<f64>,
    /// Unit normal, pointing from the rune towards the shooter.
    pub normal: Vector3<f64>,
    /// Unit plane x axis (right as the shooter sees the face).
    pub x: Vector3<f64>,
    /// Unit plane y axis (down, gravity projected into the plane).
    pub y: Vector3<f64>,
}

impl RunePlane {
    /// The plane through `center` with normal `normal` (base frame); `None` for a plane that
    /// is (nearly) horizontal, where "down" is undefined.
    pub fn new(center: Point3<f64>, normal: Vector3<f64>) -> Option<Self> {
        let n = normal.try_normalize(1e-9)?;
        let down = -Vector3::z();
        let y = (down - n * n.dot(&down)).try_normalize(1e-3)?;
        let x = n.cross(&y);
        Some(Self {
            center,
            normal: n,
            x,
            y,
        })
    }

    /// Angle of base point `point` around the centre, plane coordinates, radians.
    pub fn angle_of(&self, point: &Point3<f64>) -> f64 {
        let v = point - self.center;
        v.dot(&self.y).atan2(v.dot(&self.x))
    }

    /// Base point at `radius` and `angle` in the plane.
    pub fn point_at(&self, angle: f64, radius: f64) -> Point3<f64> {
        self.center + (self.x * angle.cos() + self.y * angle.sin()) * radius
    }

    /// Where the ray from `origin` along `dir` (base frame) meets the plane; `None` when it
    /// runs (nearly) parallel to the plane or meets it behind the origin.
    pub fn intersect_ray(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<Point3<f64>> {
        let den = self.normal.dot(dir);
        if den.abs() < 1e-6 * dir.norm() {
            return None;
        }
        let s = self.normal.dot(&(self.center - origin)) / den;
        (s > 0.0).then(|| origin + dir * s)
    }
}

/// A rune aim solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RuneAim {
    /// Point to hit, base frame, metres.
    pub point: Point3<f64>,
    /// Predicted angle of the lit target at impact, radians (plane coordinates).
    pub angle: f64,
    /// The prediction is ready (steady fit) and the aim is at the predicted position; false: at
    /// the target's current position.
    pub predicted: bool,
}

/// Per-rune aiming state: plane estimate, angle prediction, shot cooldown.
#[derive(Debug, Clone)]
pub struct RuneAimer {
    params: RuneAimParams,
    predictor: RunePredictor,
    plane: Option<RunePlane>,
    /// Last raw observation: time s, angle rad.
    last: Option<(f64, f64)>,
    hold_fire_until: f64,
    observations: u32,
    /// Stored predictions: (time s, predicted angle rad).
    pending_checks: std::collections::VecDeque<(f64, f64)>,
    /// Errors of the latest self-checks, rad.
    check_errors: std::collections::VecDeque<f64>,
}

impl RuneAimer {
    /// Takes the fire tolerances of the `[predictor]` live keys (`dispersion_mrad`,
    /// `rune_fire_settle_ms`) for the shots that follow; the fit and its history stay.
    pub fn set_fire_tolerances(&mut self, dispersion_rad: f64, fire_settle_s: f64) {
        self.params.dispersion_rad = dispersion_rad;
        self.params.fire_settle_s = fire_settle_s;
    }

    /// An aimer for a rune of `kind`.
    pub fn new(kind: RuneKind, params: RuneAimParams, cfg: RuneConfig) -> Self {
        Self {
            params,
            predictor: RunePredictor::new(kind, cfg),
            plane: None,
            last: None,
            hold_fire_until: f64::NEG_INFINITY,
            observations: 0,
            pending_checks: std::collections::VecDeque::new(),
            check_errors: std::collections::VecDeque::new(),
        }
    }

    /// The rune kind.
    pub fn kind(&self) -> RuneKind {
        self.predictor.kind()
    }

    /// The plane estimate.
    pub fn plane(&self) -> Option<&RunePlane> {
        self.plane.as_ref()
    }

    /// Fuses one detection captured at `t_s` (s), through `to_base` (camera → base for points,
    /// with the attitude at capture) and `rotation_camera_to_base` (the same for directions).
    /// Returns false (and changes nothing) when the detection is not valid or not finite.
    pub fn observe(
        &mut self,
        t_s: f64,
        rune: &RuneTarget,
        to_base: impl Fn(&Point3<f64>) -> Point3<f64>,
        rotation_camera_to_base: &UnitQuaternion<f64>,
    ) -> bool {
        if rune.valid != 1 {
            return false;
        }
        let p = |v: [f32; 3]| Point3::new(v[0] as f64, v[1] as f64, v[2] as f64);
        let (c_cam, t_cam) = (p(rune.center_camera), p(rune.target_camera));
        let n_cam = p(rune.normal_camera).coords;
        let finite = |q: &Point3<f64>| q.coords.iter().all(|v| v.is_finite());
        if !(finite(&c_cam) && finite(&t_cam) && n_cam.iter().all(|v| v.is_finite()))
            || c_cam.z <= 0.0
        {
            return false;
        }
        let center = to_base(&c_cam);
        let target = to_base(&t_cam);
        let Some(normal) = (rotation_camera_to_base * n_cam).try_normalize(1e-9) else {
            return false;
        };
        let plane = match self.plane {
            None => RunePlane::new(center, normal),
            Some(old) => {
                let k = f64::from(self.observations + 1);
                let a = self.params.plane_smoothing.clamp(0.0, 1.0).max(1.0 / k);
                let c = old.center + (center - old.center) * a;
                let n = old.normal * (1.0 - a) + normal * a;
                RunePlane::new(c, n)
            }
        };
        let Some(plane) = plane else {
            return false;
        };
        self.plane = Some(plane);
        self.observations += 1;
        // The target's direction from the camera is what the frame measures well (its pixel);
        // its depth comes from the frame's own pose, whose normal a bloomed ring can tilt by
        // 10° or more. So the target is taken where its line of sight meets the fused plane.
        let eye = to_base(&Point3::origin());
        let target = plane.intersect_ray(&eye, &(target - eye)).unwrap_or(target);
        let angle = plane.angle_of(&target);
        self.predictor.observe(t_s, angle);
        self.last = Some((t_s, angle));
        self.self_check(t_s, angle);
        true
    }

    /// Compares the predictions stored for about `t_s` with the angle observed at `t_s`, then
    /// stores the prediction for `t_s` + horizon.
    fn self_check(&mut self, t_s: f64, angle: f64) {
        let step = ARM_STEP_RAD;
        while let Some(&(tc, pred)) = self.pending_checks.front() {
            if tc > t_s + CHECK_SLACK_S {
                break;
            }
            self.pending_checks.pop_front();
            if (tc - t_s).abs() <= CHECK_SLACK_S {
                let err = (pred - angle + step / 2.0).rem_euclid(step) - step / 2.0;
                self.check_errors.push_back(err);
                while self.check_errors.len() > self.params.checks.max(1) {
                    self.check_errors.pop_front();
                }
            }
        }
        if !self.predictor.ready() {
            self.check_errors.clear();
            self.pending_checks.clear();
            return;
        }
        let th = t_s + self.params.check_horizon_s;
        if let Some(pred) = self.predictor.predict_angle(th) {
            self.pending_checks.push_back((th, pred));
        }
    }

    /// The last [`RuneAimParams::checks`] self-checks passed: the prediction made one horizon
    /// ago matched what was then observed.
    pub fn validated(&self) -> bool {
        self.check_errors.len() >= self.params.checks.max(1)
            && self
                .check_errors
                .iter()
                .all(|e| e.abs() < self.params.check_tolerance_rad)
    }

    /// Where to aim for a projectile that meets the target at time `t_hit` (s).
    pub fn aim_at(&self, t_hit: f64) -> Option<RuneAim> {
        let plane = self.plane?;
        let (_, raw) = self.last?;
        if self.predictor.ready() {
            let angle = self.predictor.predict_angle(t_hit)?;
            return Some(RuneAim {
                point: plane.point_at(angle, TARGET_RADIUS_M),
                angle,
                predicted: true,
            });
        }
        Some(RuneAim {
            point: plane.point_at(raw, TARGET_RADIUS_M),
            angle: raw,
            predicted: false,
        })
    }

    /// Time of the last valid detection, s.
    pub fn last_seen(&self) -> Option<f64> {
        self.last.map(|(t, _)| t)
    }

    /// The fire rule at time `now` (s) for an aim `aim` at `distance` metres whose predicted
    /// miss (gimbal tracking error plus the jump to this aim) is `miss_m` metres: the prediction
    /// is ready and its own recent predictions came true ([`RuneAimer::validated`]), enough
    /// detections were fused, the cooldown of the last shot is over and the
    /// miss plus twice the dispersion
    /// fits the target. Records the shot (and its cooldown of `flight` + `latency` +
    /// settle seconds) when it fires.
    pub fn fire(
        &mut self,
        now: f64,
        aim: &RuneAim,
        distance: f64,
        miss_m: f64,
        flight: f64,
        latency: f64,
    ) -> bool {
        let margin = DISPERSION_MARGIN_SIGMAS * self.params.dispersion_rad * distance;
        let ok = aim.predicted
            && self.observations >= self.params.min_observations
            && self.validated()
            && now >= self.hold_fire_until
            && miss_m + margin < self.params.fire_tolerance * TARGET_OUTER_M;
        if ok {
            self.hold_fire_until = now + flight + latency + self.params.fire_settle_s;
        }
        ok
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn a_target_seen_at_the_wrong_depth_is_read_on_its_line_of_sight() {
        // The rune 7 m ahead, turned 30° away from facing the camera, the lit target at 45°.
        // The frame's pose put the target 8 % too far along its line of sight (a normal tilted
        // by a bloomed ring does that); its direction is right.
        let a = std::f64::consts::FRAC_PI_4;
        let center = Point3::new(7.0, 0.0, 0.0);
        let turned = 30f64.to_radians();
        let normal = Vector3::new(-turned.cos(), turned.sin(), 0.0);
        let truth = RunePlane::new(center, normal).unwrap();
        let p = truth.point_at(a, 0.7);
        let to_cam = |q: Point3<f64>| [(-q.y) as f32, (-q.z) as f32, q.x as f32];
        let det = RuneTarget {
            valid: 1,
            center_camera: to_cam(center),
            target_camera: to_cam(Point3::from(p.coords * 1.08)),
            normal_camera: [-normal.y as f32, -normal.z as f32, normal.x as f32],
            ..Default::default()
        };
        let mut aimer = RuneAimer::new(
            RuneKind::Small,
            RuneAimParams::default(),
            RuneConfig::default(),
        );
        assert!(aimer.observe(0.0, &det, cam_to_base, &cam_rotation()));
        let aim = aimer.aim_at(0.0).unwrap();
        assert!(!aim.predicted);
        assert!((aim.angle - a).abs() < 1e-5, "{} vs {a}", aim.angle);
        // Taken as the frame gave it, the same point reads degrees off.
        let raw = truth.angle_of(&Point3::from(p.coords * 1.08));
        assert!((raw - a).abs() > 0.03, "{raw}");
        // A ray parallel to the plane, or meeting it behind its origin, gives no point.
        let o = Point3::origin();
        let along = truth.x;
        assert!(truth.intersect_ray(&o, &along).is_none());
        assert!(truth
            .intersect_ray(&o, &Vector3::new(-1.0, 0.0, 0.0))
            .is_none());
    }

    #[test]
    fn the_plane_axes_follow_the_simulator_convention() {
        // A rune 7 m ahead facing the shooter: normal −x; right as seen from the shooter is
        // base −y, down is −z.
        let p = RunePlane::new(Point3::new(7.0, 0.0, 1.0), Vector3::new(-1.0, 0.0, 0.0)).unwrap();
        assert!(
            (p.x - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12,
            "{}",
            p.x
        );
        assert!(
            (p.y - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12,
            "{}",
            p.y
        );
        // A target straight below the centre is at +90° (clockwise from "right").
        let below = Point3::new(7.0, 0.0, 0.3);
        assert!((p.angle_of(&below) - FRAC_PI_2).abs() < 1e-12);
        for a in [-3.0, -1.0, 0.0, 0.5, 2.0, 3.1] {
            let q = p.point_at(a, 0.7);
            assert!((p.angle_of(&q) - a).abs() < 1e-12);
            assert!(((q - p.center).norm() - 0.7).abs() < 1e-12);
        }
        assert!(RunePlane::new(Point3::origin(), Vector3::z()).is_none());
    }

    fn target(center_cam: [f32; 3], target_cam: [f32; 3]) -> RuneTarget {
        RuneTarget {
            valid: 1,
            center_camera: center_cam,
            target_camera: target_cam,
            normal_camera: [0.0, 0.0, -1.0],
            ..Default::default()
        }
    }

    /// Camera frame (x right, y down, z forward) to base (x forward, y left, z up) with the
    /// gimbal level and the camera at the base origin.
    fn cam_to_base(p: &Point3<f64>) -> Point3<f64> {
        Point3::new(p.z, -p.x, -p.y)
    }

    fn cam_rotation() -> UnitQuaternion<f64> {
        UnitQuaternion::from_matrix(&nalgebra::Matrix3::new(
            0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0,
        ))
    }

    #[test]
    fn a_small_rune_is_predicted_fired_at_once_and_held_until_the_cooldown() {
        let mut aimer = RuneAimer::new(
            RuneKind::Small,
            RuneAimParams::default(),
            RuneConfig::default(),
        );
        let w = std::f64::consts::FRAC_PI_3;
        let rot = cam_rotation();
        let mut fired = Vec::new();
        for k in 0..300 {
            let t = 100.0 + k as f64 * 0.01;
            let a = w * t;
            // Plane x right = camera +x, plane y down = camera +y; rune 7 m ahead.
            let c = [0.0f32, -1.0, 7.0];
            let tc = [
                (0.7 * a.cos()) as f32,
                (-1.0 + 0.7 * a.sin()) as f32,
                7.0f32,
            ];
            assert!(aimer.observe(t, &target(c, tc), cam_to_base, &rot));
            let aim = aimer.aim_at(t + 0.3).unwrap();
            if aim.predicted {
                let truth = w * (t + 0.3);
                let err = (aim.angle - truth).sin().abs();
                assert!(err < 0.02, "angle error {err} at {t}");
                if aimer.fire(t, &aim, 7.0, 0.01, 0.28, 0.02) {
                    fired.push(t);
                }
            }
        }
        assert!(!fired.is_empty(), "never fired");
        for w in fired.windows(2) {
            assert!(w[1] - w[0] >= 0.28 + 0.02 + 0.12 - 1e-9, "{fired:?}");
        }
        // A large predicted miss holds fire.
        let aim = aimer.aim_at(103.3).unwrap();
        assert!(!aimer.fire(1e6, &aim, 7.0, 0.2, 0.28, 0.02));
    }

    #[test]
    fn invalid_or_non_finite_detections_change_nothing() {
        let mut aimer = RuneAimer::new(
            RuneKind::Big,
            RuneAimParams::default(),
            RuneConfig::default(),
        );
        let rot = cam_rotation();
        let mut bad = target([0.0, 0.0, 7.0], [0.7, 0.0, 7.0]);
        bad.valid = 0;
        assert!(!aimer.observe(0.0, &bad, cam_to_base, &rot));
        let nan = target([f32::NAN, 0.0, 7.0], [0.7, 0.0, 7.0]);
        assert!(!aimer.observe(0.0, &nan, cam_to_base, &rot));
        assert!(aimer.plane().is_none() && aimer.aim_at(1.0).is_none());
    }
}
