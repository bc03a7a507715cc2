//! From one armor list to one aim command: coordinate chain, tracking, target choice, ballistics
//! with latency and flight-time compensation, fire decision.

use crate::ballistics::solve_pitch;
use crate::chain::Chain;
use crate::tracker::{Measurement, Track, Tracker, TrackerParams};
use hawkeye_shared::config::PredictorConfig;
use hawkeye_shared::frames::{plate_width_m, quat_from_wire, yaw_pitch_of};
use hawkeye_shared::messages::{frame_flags, track_state, AimCommand, ArmorList};
use hawkeye_shared::Config;
use nalgebra::Point3;

/// Why a list could not be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rejection {
    /// The attitude quaternion is NaN or not unit.
    BadAttitude,
    /// The sensor had no IMU attitude for the frame's capture instant.
    NoAttitude,
    /// An armor position is not finite (that armor is skipped).
    BadArmor,
}

/// The predictor's state across frames.
#[derive(Debug, Clone)]
pub struct Predictor {
    cfg: PredictorConfig,
    chain: Chain,
    tracker: Tracker,
    target: Option<u32>,
    last_yaw_pitch: (f64, f64),
}

/// Fixed-point iterations of the flight-time / aim-point loop.
const FLIGHT_ITERATIONS: usize = 6;
/// Updates a track needs before it can become the target.
const MIN_UPDATES_TO_TARGET: u32 = 3;

impl Predictor {
    /// A predictor as configured.
    pub fn new(cfg: &Config) -> Self {
        let p = &cfg.predictor;
        Predictor {
            cfg: p.clone(),
            chain: Chain::new(&cfg.extrinsics),
            tracker: Tracker::new(TrackerParams {
                process_noise: p.process_noise,
                meas_sigma: p.measurement_noise_m,
                gate: p.match_distance_m,
                lost_timeout: p.lost_timeout_ms * 1e-3,
                inertia: p.label_inertia,
            }),
            target: None,
            last_yaw_pitch: (0.0, 0.0),
        }
    }

    /// The live tracks.
    pub fn tracks(&self) -> &[Track] {
        &self.tracker.tracks
    }

    /// Processes one list at time `now_ns` (CLOCK_MONOTONIC) and returns the command; never
    /// returns non-finite values. `Err` means the list was unusable: the command then holds the
    /// last aim with `track_state` lost.
    pub fn update(&mut self, list: &ArmorList, now_ns: u64) -> (AimCommand, Option<Rejection>) {
        let mut cmd = AimCommand {
            frame_seq: list.frame_seq,
            stamps: list.stamps,
            yaw: self.last_yaw_pitch.0 as f32,
            pitch: self.last_yaw_pitch.1 as f32,
            track_state: track_state::LOST,
            ..Default::default()
        };
        if list.frame_flags & frame_flags::ATTITUDE_VALID == 0 {
            return (cmd, Some(Rejection::NoAttitude));
        }
        let Some(attitude) = quat_from_wire(list.attitude) else {
            return (cmd, Some(Rejection::BadAttitude));
        };
        let (gimbal_yaw, gimbal_pitch) = yaw_pitch_of(&attitude);
        if self.target.is_none() {
            self.last_yaw_pitch = (gimbal_yaw, gimbal_pitch);
            cmd.yaw = gimbal_yaw as f32;
            cmd.pitch = gimbal_pitch as f32;
        }
        let t = list.stamps.captured_ns as f64 * 1e-9;
        let mut rejection = None;
        let measurements: Vec<Measurement> = list
            .armors()
            .iter()
            .filter_map(|a| {
                let p = Point3::new(
                    a.position[0] as f64,
                    a.position[1] as f64,
                    a.position[2] as f64,
                );
                if !(p.coords.iter().all(|v| v.is_finite()) && p.z > 0.0) {
                    rejection = Some(Rejection::BadArmor);
                    return None;
                }
                Some(Measurement {
                    position: self.chain.camera_to_base(&p, &attitude),
                    label: a.label,
                })
            })
            .collect();
        self.tracker.step(t, &measurements);

        // Keep the current target while it lives; otherwise take the confirmed track closest to
        // the barrel direction.
        let alive = |id: u32| self.tracker.tracks.iter().any(|tr| tr.id == id);
        if !self.target.is_some_and(alive) {
            self.target = self
                .tracker
                .tracks
                .iter()
                .filter(|tr| tr.updates >= MIN_UPDATES_TO_TARGET && tr.last_seen == t)
                .min_by(|a, b| {
                    let off = |tr: &Track| {
                        let (y, p) = direction(&tr.filter.position());
                        angle_diff(y, gimbal_yaw).abs() + (p - gimbal_pitch).abs()
                    };
                    off(a).total_cmp(&off(b))
                })
                .map(|tr| tr.id);
        }
        let Some(track) = self
            .target
            .and_then(|id| self.tracker.tracks.iter().find(|tr| tr.id == id))
        else {
            return (cmd, rejection);
        };

        let speed =
            if list.bullet_speed.is_finite() && list.bullet_speed > 5.0 && list.bullet_speed < 40.0
            {
                list.bullet_speed as f64
            } else {
                self.cfg.bullet_speed_m_s
            };
        let g = self.cfg.gravity_m_s2;
        // Latency from the estimate's time (the capture) to the projectile leaving.
        let lead = now_ns.saturating_sub(list.stamps.captured_ns) as f64 * 1e-9
            + self.cfg.system_delay_ms * 1e-3;
        let mut flight = 0.0;
        let mut aim = None;
        for _ in 0..FLIGHT_ITERATIONS {
            let p = track.filter.position_after(lead + flight);
            let d = (p.x * p.x + p.y * p.y).sqrt();
            match solve_pitch(d, p.z, speed, g) {
                Some((pitch, tf)) => {
                    flight = tf;
                    aim = Some((p, pitch));
                }
                None => break,
            }
        }
        let Some((p, pitch)) = aim else {
            return (cmd, rejection);
        };
        let yaw = p.y.atan2(p.x);
        let v = track.filter.velocity();
        let d2 = p.x * p.x + p.y * p.y;
        let d = d2.sqrt();
        let yaw_velocity = (p.x * v.y - p.y * v.x) / d2.max(1e-6);
        let d_dot = (p.x * v.x + p.y * v.y) / d.max(1e-6);
        let pitch_velocity = (d * v.z - p.z * d_dot) / (d2 + p.z * p.z).max(1e-6);
        let distance = p.coords.norm();
        let values = [yaw, pitch, yaw_velocity, pitch_velocity, distance, flight];
        if !values.iter().all(|v| v.is_finite()) {
            return (cmd, rejection);
        }
        // Fire when the track is established and the barrel already points within half a plate.
        let tolerance = (plate_width_m(0) / 2.0 / distance.max(0.1)).atan();
        let on_target = angle_diff(gimbal_yaw, yaw).abs() < tolerance
            && (gimbal_pitch - pitch).abs() < tolerance;
        self.last_yaw_pitch = (yaw, pitch);
        cmd.yaw = yaw as f32;
        cmd.pitch = pitch as f32;
        cmd.yaw_velocity = yaw_velocity as f32;
        cmd.pitch_velocity = pitch_velocity as f32;
        cmd.distance = distance as f32;
        cmd.flight_time = flight as f32;
        cmd.target = track.vote.label;
        cmd.track_state = track_state::TRACKING;
        cmd.fire = (track.updates >= self.cfg.fire_min_updates && on_target) as u8;
        (cmd, rejection)
    }
}

fn direction(p: &Point3<f64>) -> (f64, f64) {
    (p.y.atan2(p.x), p.z.atan2((p.x * p.x + p.y * p.y).sqrt()))
}

fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b) % std::f64::consts::TAU;
    if d > std::f64::consts::PI {
        d - std::f64::consts::TAU
    } else if d < -std::f64::consts::PI {
        d + std::f64::consts::TAU
    } else {
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::frames::{attitude_from_yaw_pitch, camera_to_gimbal, quat_to_wire};
    use hawkeye_shared::messages::{Armor, StageStamps};

    /// A list with one plate at base position `p`, seen with the gimbal at yaw/pitch 0.
    fn list_with_plate(cfg: &Config, p: Point3<f64>, seq: u64, t_ns: u64) -> ArmorList {
        let att = attitude_from_yaw_pitch(0.0, 0.0);
        let cam = camera_to_gimbal(&cfg.extrinsics).inverse() * (att.inverse() * p);
        let mut l = ArmorList {
            frame_seq: seq,
            stamps: StageStamps {
                captured_ns: t_ns,
                ..Default::default()
            },
            attitude: quat_to_wire(&att),
            bullet_speed: 25.0,
            frame_flags: frame_flags::ATTITUDE_VALID,
            ..Default::default()
        };
        l.push(Armor {
            position: [cam.x as f32, cam.y as f32, cam.z as f32],
            label: 3,
            ..Default::default()
        });
        l
    }

    #[test]
    fn static_plate_gets_a_ballistic_command_at_it() {
        let cfg = Config::default();
        let mut pr = Predictor::new(&cfg);
        let target = Point3::new(3.0, 0.2, -0.1);
        let mut cmd = AimCommand::default();
        for k in 0..20u64 {
            let t = 1_000_000_000 + k * 10_000_000;
            cmd = pr
                .update(&list_with_plate(&cfg, target, k, t), t + 3_000_000)
                .0;
        }
        assert_eq!(cmd.track_state, track_state::TRACKING);
        assert_eq!(cmd.target, 3);
        assert!(
            (cmd.yaw as f64 - 0.2f64.atan2(3.0)).abs() < 2e-3,
            "yaw {}",
            cmd.yaw
        );
        let (pitch, _) = solve_pitch((3.0f64 * 3.0 + 0.04).sqrt(), -0.1, 25.0, 9.8).unwrap();
        assert!(
            (cmd.pitch as f64 - pitch).abs() < 2e-3,
            "pitch {} vs {pitch}",
            cmd.pitch
        );
        assert!(cmd.distance > 2.9 && cmd.distance < 3.1);
    }

    #[test]
    fn moving_plate_is_led_by_latency_plus_flight_time() {
        let cfg = Config::default();
        let mut pr = Predictor::new(&cfg);
        let mut cmd = AimCommand::default();
        for k in 0..60u64 {
            let t = 1_000_000_000 + k * 10_000_000;
            let y = 1.0 * k as f64 * 0.01;
            cmd = pr
                .update(&list_with_plate(&cfg, Point3::new(3.0, y, 0.0), k, t), t)
                .0;
        }
        // At the last frame the plate is at y = 0.59; it moves 1 m/s, so the aim point leads by
        // (system delay 5 ms + flight ≈ 0.12 s) · 1 m/s ≈ 0.125 m.
        let aim_y = 3.0 * (cmd.yaw as f64).tan();
        assert!((aim_y - 0.59 - 0.125).abs() < 0.02, "aim y {aim_y}");
        assert!(cmd.yaw_velocity > 0.3, "{}", cmd.yaw_velocity);
    }

    #[test]
    fn nan_attitude_is_rejected_and_the_command_stays_finite() {
        let cfg = Config::default();
        let mut pr = Predictor::new(&cfg);
        let mut l = list_with_plate(&cfg, Point3::new(3.0, 0.0, 0.0), 0, 1_000);
        l.attitude = [f32::NAN, 0.0, 0.0, 0.0];
        let (cmd, why) = pr.update(&l, 2_000);
        assert_eq!(why, Some(Rejection::BadAttitude));
        assert_eq!(cmd.track_state, track_state::LOST);
        assert!(cmd.yaw.is_finite() && cmd.pitch.is_finite());
    }

    #[test]
    fn a_frame_without_imu_attitude_is_not_used() {
        let cfg = Config::default();
        let mut pr = Predictor::new(&cfg);
        let mut l = list_with_plate(&cfg, Point3::new(3.0, 0.0, 0.0), 0, 1_000);
        l.frame_flags = 0;
        let (cmd, why) = pr.update(&l, 2_000);
        assert_eq!(why, Some(Rejection::NoAttitude));
        assert_eq!(cmd.track_state, track_state::LOST);
        assert!(pr.tracks().is_empty());
    }

    #[test]
    fn nan_armor_position_is_skipped() {
        let cfg = Config::default();
        let mut pr = Predictor::new(&cfg);
        let mut l = list_with_plate(&cfg, Point3::new(3.0, 0.0, 0.0), 0, 1_000);
        l.armors[0].position[1] = f32::NAN;
        let (cmd, why) = pr.update(&l, 2_000);
        assert_eq!(why, Some(Rejection::BadArmor));
        assert!(pr.tracks().is_empty());
        assert!(cmd.yaw.is_finite());
    }
}
