//! From one armor list to one aim command: coordinate chain, per-plate matching and number
//! correction ([`crate::plate_tracker`]), one whole-robot EKF per corrected number
//! ([`crate::robot_ekf`]), anti-spin, target priority with hysteresis, drag ballistics with
//! latency and flight-time lead, and the fire rule. Base frame (x forward, y left, z up),
//! metres, radians, seconds.

use crate::antispin::{AntiSpin, AntiSpinParams};
use crate::ballistics::{Ballistics, SpeedFilter};
use crate::chain::Chain;
use crate::plate_tracker::{
    closest_pair, PlateMeasurement, PlateTrack, PlateTracker, PlateTrackerParams,
};
use crate::robot_ekf::{ix, EkfParams, RobotEkf};
use crate::rune::aim::{RuneAimParams, RuneAimer};
use crate::rune::{RuneConfig, RuneKind};
use crate::{wrap, DISPERSION_MARGIN_SIGMAS};
use hawkeye_shared::config::{Ammo, PredictorConfig, PredictorMode, SpinAim};
use hawkeye_shared::frames::{plate_width_m, quat_from_wire, yaw_pitch_of};
use hawkeye_shared::messages::{
    frame_flags, label, plate_size, track_state, AimCommand, AimMode, ArmorList,
};
use hawkeye_shared::Config;
use nalgebra::{Point3, Vector3};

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

/// State of a robot track.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackPhase {
    /// Seen, not yet confirmed.
    Detecting,
    /// Confirmed and seen in the last frame.
    Tracking,
    /// Confirmed, not seen recently; predicted only.
    TemporarilyLost,
}

/// One robot: its corrected number, EKF and anti-spin state.
#[derive(Debug, Clone)]
pub struct RobotTrack {
    /// Corrected label.
    pub label: u8,
    /// The whole-robot filter.
    pub ekf: RobotEkf,
    /// Anti-spin state.
    pub antispin: AntiSpin,
    /// Measurements fused.
    pub updates: u32,
    /// Last time seen, s.
    pub last_seen: f64,
    /// Consecutive NIS rejections.
    pub rejections: u32,
    /// Plates seen in the last frame (base frame) for the baseline.
    pub last_plates: Vec<Point3<f64>>,
    /// Phase.
    pub phase: TrackPhase,
}

/// One command as sent (for the gimbal tracking error).
#[derive(Debug, Clone, Copy)]
struct Sent {
    t: f64,
    yaw: f64,
    pitch: f64,
    yaw_rate: f64,
    pitch_rate: f64,
}

/// The predictor's state across frames.
#[derive(Debug, Clone)]
pub struct Predictor {
    cfg: PredictorConfig,
    chain: Chain,
    plate_tracker: PlateTracker,
    robots: Vec<RobotTrack>,
    ballistics: Ballistics,
    speed: SpeedFilter,
    target: Option<u8>,
    last_yaw_pitch: (f64, f64),
    sent: Vec<Sent>,
    last_t: f64,
    /// The power rune being shot at (rune modes only).
    rune: Option<RuneAimer>,
    /// The last usable live list, to coast from while none arrives ([`Predictor::coast`]);
    /// `None` after an unusable or replayed list and once a coast has stopped.
    coast_from: Option<CoastFrom>,
    /// Silence after the last usable list's capture before coasting, ns: [`COAST_AFTER_NS`], or
    /// three frame intervals of `camera.fps` where that is longer.
    coast_after_ns: u64,
}

/// What [`Predictor::coast`] aims from: the last usable list's frame and gimbal.
#[derive(Debug, Clone, Copy)]
struct CoastFrom {
    frame_seq: u64,
    stamps: hawkeye_shared::messages::StageStamps,
    /// The aim inputs of that list (`now` is replaced by the coast's instant).
    inputs: AimInputs,
    /// The list was in a rune mode: no coasting, the stop command at once.
    rune: bool,
}

/// Shortest silence after the last usable list's capture before [`Predictor::coast`] sends
/// anything, ns: three frame intervals at 100 fps, so a list that is merely late (a busy host)
/// never meets a coast command. A slower camera waits three of its own intervals
/// ([`coast_after_ns`]): at 50 fps the next list is due 20 ms after the capture plus the
/// detector's time, which would otherwise put a coast (or a stop) between every two lists.
pub const COAST_AFTER_NS: u64 = 30_000_000;

/// The silence before coasting at `fps` frames a second, ns.
pub fn coast_after_ns(fps: f64) -> u64 {
    let three_frames = if fps > 0.0 { 3e9 / fps } else { 0.0 };
    COAST_AFTER_NS.max(three_frames as u64)
}

/// A rune detection older than this stops the rune aim, s.
const RUNE_LOST_S: f64 = 0.5;

/// The rune kind of an aim mode (wire value), `None` in the other modes.
fn rune_kind(mode: u8) -> Option<RuneKind> {
    match mode {
        m if m == AimMode::SmallRune as u8 => Some(RuneKind::Small),
        m if m == AimMode::BigRune as u8 => Some(RuneKind::Big),
        _ => None,
    }
}

/// Plate radius of a new outpost track, metres.
const OUTPOST_RADIUS_M: f64 = hawkeye_shared::frames::OUTPOST_PLATE_RADIUS_M;
/// Radius a new track of any other robot starts with, metres; the EKF learns the true radii.
const DEFAULT_RADIUS_M: f64 = hawkeye_shared::frames::STANDARD_PLATE_RADIUS_M;
/// A robot whose estimated yaw rate exceeds this counts as spinning even before the anti-spin
/// has counted enough plate transitions, rad/s.
const SPIN_OMEGA_RAD_S: f64 = 2.0;
/// Weight of the angle off the crosshair in the target score, score points per radian (the
/// rank counts 1 per place, the distance 1 per metre; see `predictor.priority_hysteresis`).
const SCORE_WEIGHT_PER_RAD: f64 = 4.0;
/// Step of the finite difference that gives the feed-forward yaw and pitch rates, s.
const FEED_FORWARD_STEP_S: f64 = 0.01;
/// Commands remembered for the gimbal tracking error.
const SENT_HISTORY: usize = 64;
/// The seed's anti-spin fires when the computed delay is within one frame interval, taken
/// from the frame times within these bounds, s.
const SEED_FRAME_INTERVAL_S: (f64, f64) = (0.01, 0.02);
/// Flight time the seed's anti-spin assumes for a plate it cannot solve a shot to, s.
const SEED_FALLBACK_FLIGHT_S: f64 = 0.2;

/// Updates a robot needs before it can become the target.
const MIN_UPDATES_TO_TARGET: u32 = 3;
/// Consecutive NIS rejections that restart a robot's filter.
const MAX_REJECTIONS: u32 = 5;
/// Outer iterations of the lead / flight-time loop.
const LEAD_ITERATIONS: usize = 4;
/// Assumed MCU command latency used to compare the gimbal with the commands, s.
const GIMBAL_LATENCY_S: f64 = 0.002;

/// Plates on a robot whose plates carry `plate_label` and are of `size` ([`plate_size`]): the
/// outpost 3, a balance infantry (large plates numbered 3–5) 2, everything else 4.
pub fn plates_of(plate_label: u8, size: u8) -> usize {
    match plate_label {
        label::OUTPOST => 3,
        3..=5 if size == plate_size::LARGE => 2,
        _ => 4,
    }
}

/// What the aim computations of one frame share.
#[derive(Debug, Clone, Copy)]
struct AimInputs {
    /// Capture instant of the frame, seconds on CLOCK_MONOTONIC.
    t_capture: f64,
    /// The instant the aim is computed, seconds on CLOCK_MONOTONIC.
    now: f64,
    /// Muzzle speed, m/s.
    speed: f64,
    /// Gimbal yaw at capture, base frame, radians.
    gimbal_yaw: f64,
    /// Gimbal pitch at capture, base frame, radians.
    gimbal_pitch: f64,
}

impl Predictor {
    /// A predictor as configured.
    pub fn new(cfg: &Config) -> Self {
        let p = &cfg.predictor;
        let drag = match p.ammo {
            Ammo::Small => &p.drag_17mm,
            Ammo::Large => &p.drag_42mm,
        };
        Predictor {
            cfg: p.clone(),
            chain: Chain::new(&cfg.extrinsics),
            plate_tracker: PlateTracker::new(PlateTrackerParams {
                process_noise: p.process_noise,
                meas_sigma: p.measurement_noise_m,
                gate: p.match_distance_m,
                lost_timeout: p.lost_timeout_ms * 1e-3,
                inertia: p.label_inertia,
            }),
            robots: Vec::new(),
            ballistics: Ballistics::new(p.gravity_m_s2, drag),
            speed: SpeedFilter::new(p.bullet_speed_m_s, p.bullet_speed_filter),
            target: None,
            last_yaw_pitch: (0.0, 0.0),
            sent: Vec::new(),
            last_t: 0.0,
            rune: None,
            coast_from: None,
            coast_after_ns: coast_after_ns(cfg.camera.fps),
        }
    }

    /// Takes the live keys of `cfg` ([`hawkeye_shared::config::live::LIVE`]: system delay,
    /// tracker noises and gates, anti-spin, fire tolerances) for the lists that follow, the
    /// tracks being followed included (their estimates stay). Keys outside that table are read
    /// once by [`Predictor::new`] (ballistics, bullet-speed filter, mode) and keep their values.
    /// Call it between lists, with a `cfg` that passed the file's checks.
    pub fn set_live(&mut self, cfg: &PredictorConfig) {
        let built = (
            self.cfg.mode,
            self.cfg.spin_aim,
            self.cfg.ekf_jerk_noise,
            self.cfg.ekf_yaw_jerk_noise,
        );
        self.cfg = cfg.clone();
        (
            self.cfg.mode,
            self.cfg.spin_aim,
            self.cfg.ekf_jerk_noise,
            self.cfg.ekf_yaw_jerk_noise,
        ) = built;
        let c = &self.cfg;
        self.plate_tracker.set_params(PlateTrackerParams {
            process_noise: c.process_noise,
            meas_sigma: c.measurement_noise_m,
            gate: c.match_distance_m,
            lost_timeout: c.lost_timeout_ms * 1e-3,
            inertia: c.label_inertia,
        });
        let (ekf, antispin) = (self.ekf_params(), self.antispin_params());
        for r in &mut self.robots {
            r.ekf.set_params(ekf);
            r.antispin.set_params(antispin);
        }
        if let Some(rune) = &mut self.rune {
            rune.set_fire_tolerances(c.dispersion_mrad * 1e-3, c.rune_fire_settle_ms * 1e-3);
        }
    }

    /// The live robot tracks.
    pub fn robots(&self) -> &[RobotTrack] {
        &self.robots
    }

    /// The live plate tracks of the number correction.
    pub fn tracks(&self) -> &[PlateTrack] {
        &self.plate_tracker.tracks
    }

    /// Drops every track: the plate tracks with their number votes, the robot filters, the
    /// target and the rune aim; the next list starts afresh. What the MCU's reset-tracker flag
    /// ([`frame_flags::RESET_TRACKER`]) asks for. The last aim (held while there is no target)
    /// and the record of the commands sent (the gimbal's tracking error) stay: they describe
    /// the gimbal, not a target.
    pub fn reset_tracks(&mut self) {
        self.plate_tracker.reset();
        self.robots.clear();
        self.target = None;
        self.rune = None;
    }

    fn ekf_params(&self) -> EkfParams {
        let c = &self.cfg;
        EkfParams {
            accel_noise: c.ekf_accel_noise,
            jerk_noise: c.ekf_jerk_noise,
            accel_tau: c.ekf_accel_tau_s,
            yaw_accel_noise: c.ekf_yaw_accel_noise,
            yaw_jerk_noise: c.ekf_yaw_jerk_noise,
            yaw_accel_tau: c.ekf_yaw_accel_tau_s,
            lateral_sigma: c.measurement_noise_m,
            depth_sigma: c.measurement_depth_noise_m,
            yaw_sigma: c.measurement_yaw_noise_deg.to_radians(),
            nis_gate: c.nis_gate,
        }
    }

    fn antispin_params(&self) -> AntiSpinParams {
        let c = &self.cfg;
        AntiSpinParams {
            window: c.spin_window_s,
            min_transitions: c.spin_min_transitions,
            min_spacing: c.spin_min_spacing_ms * 1e-3,
            forced: c.force_spin,
            process_noise: c.process_noise,
            meas_sigma: c.measurement_noise_m,
        }
    }

    /// Fuses `plates` (base position m, outward-normal yaw rad) of one robot (corrected label
    /// `plate_label`, plate size `size`) captured at `t_capture` (s).
    fn fuse_robot(
        &mut self,
        plate_label: u8,
        size: u8,
        t_capture: f64,
        plates: &[(Point3<f64>, f64)],
    ) {
        let ekf_params = self.ekf_params();
        let as_params = self.antispin_params();
        let idx = match self.robots.iter().position(|r| r.label == plate_label) {
            Some(i) => i,
            None => {
                let n = plates_of(plate_label, size);
                let r0 = if plate_label == label::OUTPOST {
                    OUTPOST_RADIUS_M
                } else {
                    DEFAULT_RADIUS_M
                };
                let (p, y) = plates[0];
                self.robots.push(RobotTrack {
                    label: plate_label,
                    ekf: RobotEkf::new(&p, y, r0, n, t_capture, ekf_params),
                    antispin: AntiSpin::new(as_params),
                    updates: 0,
                    last_seen: t_capture,
                    rejections: 0,
                    last_plates: Vec::new(),
                    phase: TrackPhase::Detecting,
                });
                self.robots.len() - 1
            }
        };
        let r = &mut self.robots[idx];
        r.ekf.predict(t_capture);
        let yaws: Vec<f64> = plates.iter().map(|(_, y)| *y).collect();
        let mut any = false;
        for ((p, y), i) in plates.iter().zip(r.ekf.assign_plates(&yaws)) {
            let out = r.ekf.update(p, *y, i);
            any |= out.accepted;
        }
        if any {
            r.rejections = 0;
        } else {
            r.rejections += 1;
            if r.rejections >= MAX_REJECTIONS {
                let (p, y) = plates[0];
                let n = r.ekf.plates;
                let r0 = r.ekf.x[ix::R1];
                r.ekf = RobotEkf::new(&p, y, r0, n, t_capture, ekf_params);
                r.rejections = 0;
                r.updates = 0;
            }
        }
        r.updates += 1;
        r.last_seen = t_capture;
        r.last_plates = plates.iter().map(|(p, _)| *p).collect();
        let positions: Vec<Point3<f64>> = r.last_plates.clone();
        r.antispin.observe(t_capture, &positions);
        r.phase = if r.updates >= MIN_UPDATES_TO_TARGET {
            TrackPhase::Tracking
        } else {
            TrackPhase::Detecting
        };
    }

    fn priority_rank(&self, label_number: u8) -> f64 {
        self.cfg
            .priority
            .iter()
            .position(|x| *x == label_number)
            .unwrap_or(self.cfg.priority.len()) as f64
    }

    fn score(&self, robot: &RobotTrack, gimbal_yaw: f64, gimbal_pitch: f64) -> f64 {
        let c = robot.ekf.center();
        let (y, p) = direction(&c);
        let off = wrap(y - gimbal_yaw).abs() + (p - gimbal_pitch).abs();
        self.priority_rank(robot.label) + c.coords.norm() + SCORE_WEIGHT_PER_RAD * off
    }

    /// Direction (yaw, pitch) and flight time to hit base point `point` now.
    fn solve(&self, point: &Point3<f64>, speed: f64) -> Option<(f64, f64, f64)> {
        let d = (point.x * point.x + point.y * point.y).sqrt();
        let s = self.ballistics.solve(d, point.z, speed)?;
        Some((point.y.atan2(point.x), s.pitch, s.flight_time))
    }

    /// The gimbal's tracking error at capture time `t_capture` (yaw, pitch), from the commands
    /// sent and the gimbal's attitude then.
    fn tracking_error(
        &self,
        t_capture: f64,
        gimbal_yaw: f64,
        gimbal_pitch: f64,
    ) -> Option<(f64, f64)> {
        let c = self
            .sent
            .iter()
            .rev()
            .find(|s| s.t + GIMBAL_LATENCY_S <= t_capture)?;
        let age = t_capture - c.t - GIMBAL_LATENCY_S;
        Some((
            wrap(gimbal_yaw - (c.yaw + c.yaw_rate * age)),
            gimbal_pitch - (c.pitch + c.pitch_rate * age),
        ))
    }

    /// Processes one list at time `now_ns` (CLOCK_MONOTONIC) and returns the command; never
    /// returns non-finite values. A list whose frame flags carry
    /// [`frame_flags::RESET_TRACKER`] (the MCU asked) first drops every track
    /// ([`Predictor::reset_tracks`]), usable list or not. A rejection means the list was
    /// unusable: the command then holds the last aim with `track_state` lost.
    ///
    /// The ballistic offsets (`predictor.aim_yaw_offset_mrad`, `aim_pitch_offset_mrad`) are
    /// added to the command last: everything before (target choice, the gimbal's tracking
    /// error, the fire rule) works on the aim without them, the gimbal's attitude taken back
    /// by them.
    pub fn update(&mut self, list: &ArmorList, now_ns: u64) -> (AimCommand, Option<Rejection>) {
        let trim = self.trim();
        let (mut cmd, rejection) = self.update_untrimmed(list, now_ns, trim);
        cmd.yaw = wrap(f64::from(cmd.yaw) + trim.0) as f32;
        cmd.pitch = (f64::from(cmd.pitch) + trim.1) as f32;
        (cmd, rejection)
    }

    /// The ballistic offsets, radians (yaw, pitch).
    fn trim(&self) -> (f64, f64) {
        (
            self.cfg.aim_yaw_offset_mrad * 1e-3,
            self.cfg.aim_pitch_offset_mrad * 1e-3,
        )
    }

    /// [`Predictor::update`] before the ballistic offsets `trim` (radians), which the gimbal's
    /// attitude includes.
    fn update_untrimmed(
        &mut self,
        list: &ArmorList,
        now_ns: u64,
        trim: (f64, f64),
    ) -> (AimCommand, Option<Rejection>) {
        let mut cmd = AimCommand {
            frame_seq: list.frame_seq,
            stamps: list.stamps,
            yaw: self.last_yaw_pitch.0 as f32,
            pitch: self.last_yaw_pitch.1 as f32,
            track_state: track_state::LOST,
            ..Default::default()
        };
        // Only a usable live list is coasted from: after an unusable one (no or a bad attitude)
        // silence sends nothing that aims.
        self.coast_from = None;
        if list.frame_flags & frame_flags::RESET_TRACKER != 0 {
            self.reset_tracks();
        }
        if list.frame_flags & frame_flags::ATTITUDE_VALID == 0 {
            return (cmd, Some(Rejection::NoAttitude));
        }
        let Some(attitude) = quat_from_wire(list.attitude) else {
            return (cmd, Some(Rejection::BadAttitude));
        };
        let (gimbal_yaw, gimbal_pitch) = yaw_pitch_of(&attitude);
        let (gimbal_yaw, gimbal_pitch) = (wrap(gimbal_yaw - trim.0), gimbal_pitch - trim.1);
        if self.target.is_none() {
            self.last_yaw_pitch = (gimbal_yaw, gimbal_pitch);
            cmd.yaw = gimbal_yaw as f32;
            cmd.pitch = gimbal_pitch as f32;
        }
        let t = list.stamps.captured_ns as f64 * 1e-9;
        let now = now_ns as f64 * 1e-9;
        let speed = self.speed.observe(list.bullet_speed);
        let inputs = AimInputs {
            t_capture: t,
            now,
            speed,
            gimbal_yaw,
            gimbal_pitch,
        };
        if list.frame_flags & frame_flags::REPLAYED == 0 {
            self.coast_from = Some(CoastFrom {
                frame_seq: list.frame_seq,
                stamps: list.stamps,
                inputs,
                rune: rune_kind(list.mode).is_some(),
            });
        }
        if let Some(kind) = rune_kind(list.mode) {
            let aim = self.update_rune(kind, list, &attitude, inputs);
            return (self.command_from(now, cmd, aim, label::RUNE, 0), None);
        }
        self.rune = None;
        let mut rejection = None;
        let mut measurements = Vec::new();
        let mut extra = Vec::new();
        for a in list.armors() {
            let p = Point3::new(
                a.position[0] as f64,
                a.position[1] as f64,
                a.position[2] as f64,
            );
            if !(p.coords.iter().all(|v| v.is_finite()) && p.z > 0.0) {
                rejection = Some(Rejection::BadArmor);
                continue;
            }
            let pb = self.chain.camera_to_base(&p, &attitude);
            // Plate yaw from the PnP orientation; a plate facing the gun when there is none.
            let yaw = quat_from_wire(a.orientation)
                .map(|q| {
                    let n = -(self.chain.rotation_to_base(&q, &attitude) * Vector3::z());
                    n.y.atan2(n.x)
                })
                .unwrap_or_else(|| (-pb.y).atan2(-pb.x));
            measurements.push(PlateMeasurement {
                position: pb,
                label: a.label,
            });
            extra.push((yaw, a.size));
        }
        let labels = self.plate_tracker.step(t, &measurements);
        let mut seen_labels: Vec<u8> = labels.iter().copied().filter(|l| *l != 0).collect();
        seen_labels.sort_unstable();
        seen_labels.dedup();
        for l in &seen_labels {
            let idx: Vec<usize> = (0..labels.len()).filter(|i| labels[*i] == *l).collect();
            let pos: Vec<Point3<f64>> = idx.iter().map(|i| measurements[*i].position).collect();
            let keep = closest_pair(&pos);
            let plates: Vec<(Point3<f64>, f64)> = keep
                .iter()
                .map(|k| (measurements[idx[*k]].position, extra[idx[*k]].0))
                .collect();
            let size = extra[idx[keep[0]]].1;
            self.fuse_robot(*l, size, t, &plates);
        }
        let timeout = self.cfg.lost_timeout_ms * 1e-3;
        self.robots.retain(|r| t - r.last_seen <= timeout);
        for r in &mut self.robots {
            if r.last_seen < t {
                r.ekf.predict(t);
                r.antispin.observe(t, &[]);
                if r.phase == TrackPhase::Tracking {
                    r.phase = TrackPhase::TemporarilyLost;
                }
            }
        }
        self.last_t = t;

        // Target: best score among confirmed robots, with hysteresis for the current one.
        let cur = self
            .target
            .and_then(|l| self.robots.iter().find(|r| r.label == l));
        let best = self
            .robots
            .iter()
            .filter(|r| r.updates >= MIN_UPDATES_TO_TARGET && r.phase == TrackPhase::Tracking)
            .min_by(|a, b| {
                self.score(a, gimbal_yaw, gimbal_pitch)
                    .total_cmp(&self.score(b, gimbal_yaw, gimbal_pitch))
            });
        self.target = match (cur, best) {
            (Some(c), Some(b)) => {
                if self.score(b, gimbal_yaw, gimbal_pitch) + self.cfg.priority_hysteresis
                    < self.score(c, gimbal_yaw, gimbal_pitch)
                {
                    Some(b.label)
                } else {
                    Some(c.label)
                }
            }
            (Some(c), None) => Some(c.label),
            (None, b) => b.map(|b| b.label),
        };
        let Some(ri) = self
            .target
            .and_then(|l| self.robots.iter().position(|r| r.label == l))
        else {
            return (cmd, rejection);
        };
        (self.aim_at_robot(ri, inputs, cmd), rejection)
    }

    /// The command aiming at robot `ri` from `inputs` (`cmd` unchanged when there is no
    /// solution).
    fn aim_at_robot(&mut self, ri: usize, inputs: AimInputs, cmd: AimCommand) -> AimCommand {
        let AimInputs {
            t_capture: t,
            now,
            speed,
            gimbal_yaw,
            gimbal_pitch,
        } = inputs;
        let lead = (now - t).max(0.0) + self.cfg.system_delay_ms * 1e-3;
        let aim = match self.cfg.mode {
            PredictorMode::Baseline => self.aim_baseline(ri, speed, gimbal_yaw, gimbal_pitch),
            PredictorMode::Predict => self.aim_predict(ri, inputs, lead),
        };
        let (l, updates) = (self.robots[ri].label, self.robots[ri].updates);
        self.command_from(now, cmd, aim, l, updates)
    }

    /// What to send at `now_ns` (CLOCK_MONOTONIC) while no list arrives: the stage calls it
    /// every few milliseconds between lists. Until [`coast_after_ns`] after the capture of the
    /// last usable list, nothing. Then, while that capture is at most `predictor.coast_ms` old
    /// and the target's track at most `predictor.lost_timeout_ms`, a command aimed at the
    /// target's prediction for `now_ns` (fire as the fire rule allows, judged on the gimbal of
    /// that last frame): the tracks coast through a detector restart. After that, once, a
    /// command that stops: fire 0, track state lost, no target, the last aim held; then `None`
    /// until a list comes back. Nothing after an unusable list (no or a bad attitude: never
    /// aim with it), a replayed one, or before any list. The command carries the last list's
    /// frame sequence and stamps.
    pub fn coast(&mut self, now_ns: u64) -> Option<AimCommand> {
        let from = self.coast_from?;
        let since_ns = now_ns.saturating_sub(from.stamps.captured_ns);
        if since_ns < self.coast_after_ns {
            return None;
        }
        let trim = self.trim();
        let now = now_ns as f64 * 1e-9;
        let mut cmd = AimCommand {
            frame_seq: from.frame_seq,
            stamps: from.stamps,
            yaw: self.last_yaw_pitch.0 as f32,
            pitch: self.last_yaw_pitch.1 as f32,
            track_state: track_state::LOST,
            ..Default::default()
        };
        let timeout = self.cfg.lost_timeout_ms * 1e-3;
        let target = self.target.and_then(|l| {
            self.robots
                .iter()
                .position(|r| r.label == l && now - r.last_seen <= timeout)
        });
        let within = (since_ns as f64) * 1e-6 <= self.cfg.coast_ms;
        match target {
            Some(ri) if within && !from.rune => {
                let inputs = AimInputs { now, ..from.inputs };
                cmd = self.aim_at_robot(ri, inputs, cmd);
            }
            _ => self.coast_from = None,
        }
        cmd.yaw = wrap(f64::from(cmd.yaw) + trim.0) as f32;
        cmd.pitch = (f64::from(cmd.pitch) + trim.1) as f32;
        Some(cmd)
    }

    /// Fills `cmd` from `aim` at target `target_label` (a robot fused `updates` times; 0 for the rune,
    /// whose fire rule is its own) and records it as sent; `cmd` unchanged when there is no
    /// aim or a value is not finite.
    fn command_from(
        &mut self,
        now: f64,
        mut cmd: AimCommand,
        aim: Option<Aim>,
        target_label: u8,
        updates: u32,
    ) -> AimCommand {
        let Some(aim) = aim else {
            return cmd;
        };
        let values = [
            aim.yaw,
            aim.pitch,
            aim.yaw_rate,
            aim.pitch_rate,
            aim.distance,
            aim.flight,
        ];
        if !values.iter().all(|v| v.is_finite()) {
            return cmd;
        }
        self.last_yaw_pitch = (aim.yaw, aim.pitch);
        self.sent.push(Sent {
            t: now,
            yaw: aim.yaw,
            pitch: aim.pitch,
            yaw_rate: aim.yaw_rate,
            pitch_rate: aim.pitch_rate,
        });
        if self.sent.len() > SENT_HISTORY {
            self.sent.remove(0);
        }
        cmd.yaw = aim.yaw as f32;
        cmd.pitch = aim.pitch as f32;
        cmd.yaw_velocity = aim.yaw_rate as f32;
        cmd.pitch_velocity = aim.pitch_rate as f32;
        cmd.distance = aim.distance as f32;
        cmd.flight_time = aim.flight as f32;
        cmd.target = target_label;
        cmd.track_state = if aim.spinning {
            track_state::SPINNING
        } else {
            track_state::TRACKING
        };
        let confirmed = target_label == label::RUNE || updates >= self.cfg.fire_min_updates;
        cmd.fire = (confirmed && aim.fire) as u8;
        cmd
    }

    /// Rune mode: fuse the frame's rune detection and aim at where the lit target will be
    /// when the projectile arrives.
    fn update_rune(
        &mut self,
        kind: RuneKind,
        list: &ArmorList,
        attitude: &nalgebra::UnitQuaternion<f64>,
        inputs: AimInputs,
    ) -> Option<Aim> {
        let t_capture = inputs.t_capture;
        if self.rune.as_ref().is_none_or(|r| r.kind() != kind) {
            self.target = None;
            self.robots.clear();
            self.rune = Some(RuneAimer::new(
                kind,
                RuneAimParams {
                    dispersion_rad: self.cfg.dispersion_mrad * 1e-3,
                    fire_settle_s: self.cfg.rune_fire_settle_ms * 1e-3,
                    ..RuneAimParams::default()
                },
                RuneConfig::default(),
            ));
        }
        let chain = &self.chain;
        let rot = *attitude * chain.camera_rotation();
        let mut aimer = self.rune.take()?;
        aimer.observe(
            t_capture,
            &list.rune,
            |p| chain.camera_to_base(p, attitude),
            &rot,
        );
        let aim = self.rune_aim(&mut aimer, inputs);
        self.rune = Some(aimer);
        self.last_t = t_capture;
        aim
    }

    fn rune_aim(&self, aimer: &mut RuneAimer, inputs: AimInputs) -> Option<Aim> {
        let AimInputs {
            t_capture,
            now,
            speed,
            gimbal_yaw,
            gimbal_pitch,
        } = inputs;
        if aimer
            .last_seen()
            .is_none_or(|s| t_capture - s > RUNE_LOST_S)
        {
            return None;
        }
        let latency = self.cfg.system_delay_ms * 1e-3;
        let base = now.max(t_capture) + latency;
        let mut flight = 0.0;
        let mut sol = None;
        for _ in 0..LEAD_ITERATIONS {
            let a = aimer.aim_at(base + flight)?;
            let (yaw, pitch, tf) = self.solve(&a.point, speed)?;
            flight = tf;
            sol = Some((a, yaw, pitch, tf));
        }
        let (a, yaw, pitch, flight) = sol?;
        let h = FEED_FORWARD_STEP_S;
        let later = aimer.aim_at(base + flight + h)?;
        let (y2, p2, _) = self.solve(&later.point, speed)?;
        let distance = a.point.coords.norm();
        let err = self
            .tracking_error(t_capture, gimbal_yaw, gimbal_pitch)
            .unwrap_or((0.0, 0.0));
        let jump = self.jump_to(now, yaw, pitch);
        let miss = ((err.0.abs() + jump.0.abs()) * distance)
            .hypot((err.1.abs() + jump.1.abs()) * distance);
        // Fire only on a target seen in this very frame: a lit target that just vanished (the
        // rune activated, all arms lit for its hold) must not be shot at from the prediction.
        let fresh = aimer.last_seen() == Some(t_capture);
        let fire = fresh && aimer.fire(now, &a, distance, miss, flight, latency);
        Some(Aim {
            yaw,
            pitch,
            yaw_rate: wrap(y2 - yaw) / h,
            pitch_rate: (p2 - pitch) / h,
            distance,
            flight,
            fire,
            spinning: false,
        })
    }

    /// The change from the last command (extrapolated to `now`) to (`yaw`, `pitch`), rad.
    fn jump_to(&self, now: f64, yaw: f64, pitch: f64) -> (f64, f64) {
        self.sent
            .last()
            .map(|s| {
                let age = now - s.t;
                (
                    wrap(yaw - (s.yaw + s.yaw_rate * age)),
                    pitch - (s.pitch + s.pitch_rate * age),
                )
            })
            .unwrap_or((0.0, 0.0))
    }

    /// Baseline: aim at where the plate nearest the crosshair is now (ballistics only), fire
    /// whenever there is a target.
    fn aim_baseline(
        &self,
        robot_index: usize,
        speed: f64,
        gimbal_yaw: f64,
        gimbal_pitch: f64,
    ) -> Option<Aim> {
        let r = &self.robots[robot_index];
        let p = r.last_plates.iter().min_by(|a, b| {
            let (ya, pa) = direction(a);
            let (yb, pb) = direction(b);
            (wrap(ya - gimbal_yaw).abs() + (pa - gimbal_pitch).abs())
                .total_cmp(&(wrap(yb - gimbal_yaw).abs() + (pb - gimbal_pitch).abs()))
        })?;
        let (yaw, pitch, flight) = self.solve(p, speed)?;
        Some(Aim {
            yaw,
            pitch,
            yaw_rate: 0.0,
            pitch_rate: 0.0,
            distance: p.coords.norm(),
            flight,
            fire: r.phase == TrackPhase::Tracking,
            spinning: false,
        })
    }

    /// Predict mode: the EKF's plate that best faces the gun at impact, or on a spinning robot
    /// with `spin_aim = "seed"` the design document's timing.
    fn aim_predict(&self, robot_index: usize, inputs: AimInputs, lead: f64) -> Option<Aim> {
        let AimInputs {
            t_capture,
            now,
            speed,
            gimbal_yaw,
            gimbal_pitch,
        } = inputs;
        let r = &self.robots[robot_index];
        let spinning = r.antispin.spinning(t_capture) || r.ekf.omega().abs() > SPIN_OMEGA_RAD_S;
        let width = plate_width_m(if r.label == label::HERO || r.ekf.plates == 2 {
            plate_size::LARGE
        } else {
            plate_size::SMALL
        });
        let disp = self.cfg.dispersion_mrad * 1e-3;
        let err = self
            .tracking_error(t_capture, gimbal_yaw, gimbal_pitch)
            .unwrap_or((0.0, 0.0));
        if spinning && self.cfg.spin_aim == SpinAim::Seed && r.antispin.spinning(t_capture) {
            return self.aim_seed(r, inputs, lead, width, disp, err);
        }
        // Fixed point: which plate, where, after lead + flight.
        let mut flight = 0.0;
        let mut best = None;
        for _ in 0..LEAD_ITERATIONS {
            let dt = lead + flight + (now - t_capture).min(0.0);
            let plates = r.ekf.plates_after(dt + (t_capture - r.ekf.t));
            let pick = plates
                .iter()
                .map(|pl| {
                    let to_gun = (-pl.position.coords.xy()).normalize();
                    let facing = Vector3::new(pl.yaw.cos(), pl.yaw.sin(), 0.0)
                        .xy()
                        .dot(&to_gun);
                    (facing, *pl)
                })
                .max_by(|a, b| a.0.total_cmp(&b.0))?;
            let (yaw, pitch, tf) = self.solve(&pick.1.position, speed)?;
            flight = tf;
            best = Some((pick, yaw, pitch, tf));
        }
        let ((facing, plate), yaw, pitch, flight) = best?;
        // Feed-forward: the same plate 10 ms later.
        let h = FEED_FORWARD_STEP_S;
        let later = r
            .ekf
            .plates_after(lead + flight + (t_capture - r.ekf.t) + h);
        let (y2, p2, _) = self.solve(&later[plate.index].position, speed)?;
        let (yaw_rate, pitch_rate) = (wrap(y2 - yaw) / h, (p2 - pitch) / h);
        let distance = plate.position.coords.norm();
        // Predicted miss: the gimbal's current tracking error plus the jump from the last
        // command (extrapolated to now) to this one.
        let jump = self.jump_to(now, yaw, pitch);
        let miss_yaw = (err.0.abs() + jump.0.abs()) * distance;
        let miss_pitch = (err.1.abs() + jump.1.abs()) * distance;
        let half_w = width / 2.0 * facing.clamp(0.0, 1.0);
        let half_h = hawkeye_shared::frames::PLATE_HEIGHT_M / 2.0;
        let margin = DISPERSION_MARGIN_SIGMAS * disp * distance;
        let facing_ok = facing >= self.cfg.fire_facing_deg.to_radians().cos();
        let fire = facing_ok
            && miss_yaw + margin < half_w
            && miss_pitch + margin < half_h
            && r.phase == TrackPhase::Tracking;
        Some(Aim {
            yaw,
            pitch,
            yaw_rate,
            pitch_rate,
            distance,
            flight,
            fire,
            spinning,
        })
    }

    /// The seed's anti-spin: hold on the translation filter's point, fire on the delay.
    fn aim_seed(
        &self,
        robot: &RobotTrack,
        inputs: AimInputs,
        lead: f64,
        plate_width: f64,
        dispersion: f64,
        gimbal_error: (f64, f64),
    ) -> Option<Aim> {
        let AimInputs {
            t_capture,
            now,
            speed,
            ..
        } = inputs;
        let latency = lead - (now - t_capture).max(0.0);
        let flight_at = |tf: f64| {
            robot
                .antispin
                .aim_point(tf)
                .and_then(|p| self.solve(&p, speed))
                .map_or(SEED_FALLBACK_FLIGHT_S, |s| s.2)
        };
        let (delay, t_face) =
            robot
                .antispin
                .fire_delay(now, latency, robot.ekf.plates, flight_at)?;
        let p = robot.antispin.aim_point(t_face)?;
        let (yaw, pitch, flight) = self.solve(&p, speed)?;
        let distance = p.coords.norm();
        let frame =
            (t_capture - self.last_t).clamp(SEED_FRAME_INTERVAL_S.0, SEED_FRAME_INTERVAL_S.1);
        let steady = (gimbal_error.0.abs() * distance
            + DISPERSION_MARGIN_SIGMAS * dispersion * distance)
            < plate_width / 2.0;
        Some(Aim {
            yaw,
            pitch,
            yaw_rate: 0.0,
            pitch_rate: 0.0,
            distance,
            flight,
            fire: delay < frame && steady,
            spinning: true,
        })
    }
}

/// One aim solution.
#[derive(Debug, Clone, Copy)]
struct Aim {
    yaw: f64,
    pitch: f64,
    yaw_rate: f64,
    pitch_rate: f64,
    distance: f64,
    flight: f64,
    fire: bool,
    spinning: bool,
}

fn direction(point: &Point3<f64>) -> (f64, f64) {
    (
        point.y.atan2(point.x),
        point
            .z
            .atan2((point.x * point.x + point.y * point.y).sqrt()),
    )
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
        let pitch = Ballistics::new(9.8, &[[0.0, 0.019]])
            .solve((3.0f64 * 3.0 + 0.04).sqrt(), -0.1, 25.0)
            .unwrap()
            .pitch;
        assert!(
            (cmd.pitch as f64 - pitch).abs() < 2e-3,
            "pitch {} vs {pitch}",
            cmd.pitch
        );
        assert!(cmd.distance > 2.9 && cmd.distance < 3.1);
    }

    /// List `k` (10 ms apart) of a still plate 3 m ahead, seen through a gimbal that followed
    /// the last command at once; the predictor's command for it.
    fn still_plate_step(cfg: &Config, pr: &mut Predictor, k: u64, last: &AimCommand) -> AimCommand {
        let target = Point3::new(3.0, 0.0, 0.0);
        let t = 1_000_000_000 + k * 10_000_000;
        let att = attitude_from_yaw_pitch(f64::from(last.yaw), f64::from(last.pitch));
        let mut list = list_with_plate(cfg, target, k, t);
        let cam = camera_to_gimbal(&cfg.extrinsics).inverse() * (att.inverse() * target);
        list.attitude = quat_to_wire(&att);
        list.armors[0].position = [cam.x as f32, cam.y as f32, cam.z as f32];
        pr.update(&list, t + 3_000_000).0
    }

    #[test]
    fn a_live_fire_tolerance_stops_and_resumes_fire_on_the_next_list_keeping_the_track() {
        let cfg = Config::default();
        let mut pr = Predictor::new(&cfg);
        let mut cmd = AimCommand::default();
        let step =
            |pr: &mut Predictor, k: u64, last: &AimCommand| still_plate_step(&cfg, pr, k, last);
        for k in 0..40 {
            cmd = step(&mut pr, k, &cmd);
        }
        assert_eq!((cmd.track_state, cmd.fire), (track_state::TRACKING, 1));
        let mut wide = cfg.predictor.clone();
        wide.dispersion_mrad = 100.0;
        pr.set_live(&wide);
        cmd = step(&mut pr, 40, &cmd);
        assert_eq!((cmd.track_state, cmd.fire), (track_state::TRACKING, 0));
        pr.set_live(&cfg.predictor);
        cmd = step(&mut pr, 41, &cmd);
        assert_eq!((cmd.track_state, cmd.fire), (track_state::TRACKING, 1));
    }

    /// A predictor firing at a still plate after `n` lists 10 ms apart (the last captured at
    /// `1 s + (n − 1) · 10 ms`), with its last command.
    fn firing_at_a_still_plate(cfg: &Config, n: u64) -> (Predictor, AimCommand) {
        let mut pr = Predictor::new(cfg);
        let mut cmd = AimCommand::default();
        for k in 0..n {
            cmd = still_plate_step(cfg, &mut pr, k, &cmd);
        }
        assert_eq!(
            (cmd.track_state, cmd.fire, cmd.target),
            (track_state::TRACKING, 1, 3)
        );
        (pr, cmd)
    }

    const MS: u64 = 1_000_000;

    #[test]
    fn through_a_detector_restart_the_tracks_coast_for_coast_ms_then_fire_stops_once() {
        let mut cfg = Config::default();
        cfg.predictor.coast_ms = 120.0;
        let (mut pr, _) = firing_at_a_still_plate(&cfg, 40);
        let last_capture = 1_000 * MS + 39 * 10 * MS;
        // A list merely late is not coasted over.
        assert!(pr.coast(last_capture + COAST_AFTER_NS - MS).is_none());
        // A slower camera's lists are further apart: three of its intervals.
        assert_eq!(coast_after_ns(100.0), COAST_AFTER_NS);
        assert_eq!(coast_after_ns(50.0), 60_000_000);
        assert_eq!(coast_after_ns(0.0), COAST_AFTER_NS);
        // The stage asks every 10 ms while no list comes.
        let mut coasted = Vec::new();
        let mut stop = None;
        let mut after_stop = 0;
        for tick in 1..=100u64 {
            let now = last_capture + tick * 10 * MS;
            let Some(cmd) = pr.coast(now) else { continue };
            assert!(cmd.yaw.is_finite() && cmd.pitch.is_finite());
            assert_eq!(
                cmd.frame_seq, 39,
                "a coast command names the last list's frame"
            );
            if stop.is_some() {
                after_stop += 1;
            } else if cmd.track_state == track_state::LOST {
                stop = Some((now - last_capture, cmd));
            } else {
                coasted.push((now - last_capture, cmd));
            }
        }
        // Coasting: from 30 ms to 120 ms after the last capture, aimed at the plate (3 m
        // ahead, yaw 0) and firing as the fire rule allows.
        assert_eq!(coasted.len(), 10, "{coasted:?}");
        assert!(coasted.iter().all(|(since, c)| *since <= 120 * MS
            && c.target == 3
            && f64::from(c.yaw).abs() < 2e-3));
        assert!(
            coasted.iter().any(|(_, c)| c.fire == 1),
            "never fired while coasting"
        );
        // Then one command that stops, on the first tick past coast_ms, and nothing more.
        let (since, stop) = stop.expect("the coast never stopped");
        assert_eq!(since, 130 * MS);
        assert_eq!((stop.fire, stop.target), (0, 0));
        assert_eq!(after_stop, 0);
        // The detector is back: the track (within lost_timeout_ms) is aimed at again.
        let mut cmd = coasted.last().unwrap().1;
        for k in 56..70 {
            cmd = still_plate_step(&cfg, &mut pr, k, &cmd);
        }
        assert_eq!((cmd.track_state, cmd.target), (track_state::TRACKING, 3));
    }

    #[test]
    fn with_the_camera_gone_the_aim_stops_within_coast_ms_and_stays_stopped() {
        for coast_ms in [0.0, 200.0] {
            let mut cfg = Config::default();
            cfg.predictor.coast_ms = coast_ms;
            let (mut pr, _) = firing_at_a_still_plate(&cfg, 40);
            let last_capture = 1_000 * MS + 39 * 10 * MS;
            // Ten seconds of no frames at all, asked every 7 ms.
            let mut last_aimed = None;
            let mut stops = 0;
            for tick in 1..=1500u64 {
                let since = tick * 7 * MS;
                match pr.coast(last_capture + since) {
                    Some(c) if c.track_state == track_state::LOST => {
                        assert_eq!((c.fire, c.target), (0, 0));
                        stops += 1;
                    }
                    Some(_) => last_aimed = Some(since),
                    None => {}
                }
            }
            assert_eq!(stops, 1, "coast_ms {coast_ms}");
            let bound = (coast_ms * 1e6) as u64;
            assert!(
                last_aimed.is_none_or(|s| s <= bound),
                "coast_ms {coast_ms}: aimed {last_aimed:?} ns after the last frame"
            );
            if coast_ms == 0.0 {
                assert_eq!(last_aimed, None);
            }
        }
    }

    #[test]
    fn an_invalid_attitude_is_never_aimed_with_nor_coasted_from() {
        let cfg = Config::default();
        for bad in ["nan quaternion", "no imu attitude", "not unit"] {
            let (mut pr, last) = firing_at_a_still_plate(&cfg, 40);
            let t = 1_000 * MS + 40 * 10 * MS;
            let mut l = list_with_plate(&cfg, Point3::new(3.0, 0.0, 0.0), 40, t);
            match bad {
                "nan quaternion" => l.attitude = [f32::NAN, 0.0, 0.0, 0.0],
                "no imu attitude" => l.frame_flags &= !frame_flags::ATTITUDE_VALID,
                _ => l.attitude = [0.9, 0.1, 0.0, 0.0],
            }
            let (cmd, why) = pr.update(&l, t + 3 * MS);
            assert!(why.is_some(), "{bad}");
            assert_eq!(
                (cmd.fire, cmd.target, cmd.track_state),
                (0, 0, track_state::LOST)
            );
            // The aim is held where it was, not moved.
            assert_eq!((cmd.yaw, cmd.pitch), (last.yaw, last.pitch), "{bad}");
            // And silence after it coasts nothing from the lists before.
            for tick in 1..100u64 {
                assert!(pr.coast(t + tick * 10 * MS).is_none(), "{bad}");
            }
        }
    }

    #[test]
    fn a_live_ballistic_offset_moves_the_command_and_fire_goes_on() {
        let cfg = Config::default();
        let mut pr = Predictor::new(&cfg);
        let mut cmd = AimCommand::default();
        let step =
            |pr: &mut Predictor, k: u64, last: &AimCommand| still_plate_step(&cfg, pr, k, last);
        for k in 0..40 {
            cmd = step(&mut pr, k, &cmd);
        }
        let (yaw, pitch) = (f64::from(cmd.yaw), f64::from(cmd.pitch));
        let mut trimmed = cfg.predictor.clone();
        trimmed.aim_yaw_offset_mrad = 4.0;
        trimmed.aim_pitch_offset_mrad = -2.0;
        pr.set_live(&trimmed);
        cmd = step(&mut pr, 40, &cmd);
        assert!((f64::from(cmd.yaw) - (yaw + 0.004)).abs() < 5e-4, "{cmd:?}");
        assert!(
            (f64::from(cmd.pitch) - (pitch - 0.002)).abs() < 5e-4,
            "{cmd:?}"
        );
        for k in 41..60 {
            cmd = step(&mut pr, k, &cmd);
        }
        assert_eq!((cmd.track_state, cmd.fire), (track_state::TRACKING, 1));
        assert!((f64::from(cmd.yaw) - (yaw + 0.004)).abs() < 5e-4, "{cmd:?}");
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

    #[test]
    fn the_mcu_reset_flag_drops_the_armor_tracks_and_the_next_list_starts_afresh() {
        let cfg = Config::default();
        let mut pr = Predictor::new(&cfg);
        let target = Point3::new(3.0, 0.2, -0.1);
        let at = |k: u64| 1_000_000_000 + k * 10_000_000;
        let mut cmd = AimCommand::default();
        for k in 0..20u64 {
            cmd = pr.update(&list_with_plate(&cfg, target, k, at(k)), at(k)).0;
        }
        assert_eq!(cmd.track_state, track_state::TRACKING);
        assert_eq!((pr.tracks().len(), pr.robots().len()), (1, 1));
        let first_id = pr.tracks()[0].id;
        // The flag drops the tracks even on a list that is otherwise unusable (no attitude):
        // the sensor reports it once.
        let mut reset = list_with_plate(&cfg, target, 20, at(20));
        reset.frame_flags = frame_flags::RESET_TRACKER;
        let (cmd, why) = pr.update(&reset, at(20));
        assert_eq!(why, Some(Rejection::NoAttitude));
        assert!(pr.tracks().is_empty() && pr.robots().is_empty());
        assert!(pr.target.is_none());
        assert_eq!((cmd.track_state, cmd.fire), (track_state::LOST, 0));
        // With attitude: dropped, then this list starts a new plate track and robot, not yet
        // confirmed (no target, no fire) whatever the robot's history was.
        for k in 21..41u64 {
            pr.update(&list_with_plate(&cfg, target, k, at(k)), at(k));
        }
        assert_eq!(pr.target, Some(3));
        let mut reset = list_with_plate(&cfg, target, 41, at(41));
        reset.frame_flags |= frame_flags::RESET_TRACKER;
        let (cmd, why) = pr.update(&reset, at(41));
        assert_eq!(why, None);
        assert_eq!(pr.tracks().len(), 1);
        assert_ne!(pr.tracks()[0].id, first_id);
        assert_eq!(pr.robots()[0].updates, 1);
        assert_eq!(cmd.track_state, track_state::LOST);
        assert_eq!((cmd.target, cmd.fire), (0, 0));
        // Without the flag the tracks carry on.
        pr.update(&list_with_plate(&cfg, target, 42, at(42)), at(42));
        assert_eq!(pr.robots()[0].updates, 2);
    }

    #[test]
    fn in_small_rune_mode_the_lit_target_is_led_and_fired_at_once_per_target() {
        // A small rune 7 m ahead, 1 m up, facing the gun, turning clockwise (as seen from the
        // gun) at π/3 rad/s; the MCU reports mode 2 and the gimbal follows each command.
        let cfg = Config::default();
        let mut pr = Predictor::new(&cfg);
        let c2g = camera_to_gimbal(&cfg.extrinsics);
        let centre = Point3::new(7.0, 0.0, 1.0);
        // Plane x (right as the gun sees it) = base −y, plane y (down) = base −z.
        let at = |a: f64| centre + Vector3::new(0.0, -a.cos(), -a.sin()) * 0.7;
        let w = std::f64::consts::FRAC_PI_3;
        let mut fires = 0;
        let mut cmd = AimCommand::default();
        let mut last = ArmorList::default();
        for k in 0..400u64 {
            let att = attitude_from_yaw_pitch(cmd.yaw as f64, cmd.pitch as f64);
            let to_cam = |p: Point3<f64>| c2g.inverse() * (att.inverse() * p);
            let normal_cam = c2g.rotation.inverse() * (att.inverse() * -Vector3::x());
            let t_ns = 5_000_000_000 + k * 10_000_000;
            let t = t_ns as f64 * 1e-9;
            let (c, tg) = (to_cam(centre), to_cam(at(w * t)));
            let list = ArmorList {
                frame_seq: k,
                stamps: StageStamps {
                    captured_ns: t_ns,
                    ..Default::default()
                },
                attitude: quat_to_wire(&att),
                bullet_speed: 25.0,
                frame_flags: frame_flags::ATTITUDE_VALID,
                mode: AimMode::SmallRune as u8,
                rune: hawkeye_shared::messages::RuneTarget {
                    valid: 1,
                    center_camera: [c.x as f32, c.y as f32, c.z as f32],
                    target_camera: [tg.x as f32, tg.y as f32, tg.z as f32],
                    normal_camera: [
                        normal_cam.x as f32,
                        normal_cam.y as f32,
                        normal_cam.z as f32,
                    ],
                    ..Default::default()
                },
                ..Default::default()
            };
            cmd = pr.update(&list, t_ns + 2_000_000).0;
            assert_eq!(cmd.target, label::RUNE);
            fires += cmd.fire as u32;
            last = list;
        }
        // The last command leads the target by latency + flight (~0.3 s at 7 m, 25 m/s).
        let lead = cmd.flight_time as f64 + 0.002 + cfg.predictor.system_delay_ms * 1e-3;
        let t_end = (5_000_000_000u64 + 399 * 10_000_000) as f64 * 1e-9;
        let expect = at(w * (t_end + lead));
        assert!(
            (cmd.yaw as f64 - expect.y.atan2(expect.x)).abs() < 3e-3,
            "yaw {} vs {}",
            cmd.yaw,
            expect.y.atan2(expect.x)
        );
        assert!(cmd.flight_time > 0.25 && cmd.flight_time < 0.4);
        // Fired, but never twice within flight + settle (one shot per lit target).
        let cooldown = cmd.flight_time as f64 + cfg.predictor.rune_fire_settle_ms * 1e-3;
        assert!(
            fires >= 2 && (fires as f64) <= 4.0 / cooldown + 1.0,
            "{fires} shots in 4 s"
        );
        // The MCU's reset flag drops the rune track too: the next list starts a new aimer, whose
        // prediction is not ready.
        let t_next = t_end + 0.01;
        assert!(pr.rune.as_ref().unwrap().aim_at(t_next).unwrap().predicted);
        let mut reset = last;
        reset.frame_seq += 1;
        reset.stamps.captured_ns += 10_000_000;
        reset.frame_flags |= frame_flags::RESET_TRACKER;
        let cmd = pr.update(&reset, reset.stamps.captured_ns + 2_000_000).0;
        let aimer = pr.rune.as_ref().unwrap();
        assert_eq!(aimer.last_seen(), Some(t_next));
        assert!(!aimer.aim_at(t_next).unwrap().predicted);
        assert_eq!(cmd.fire, 0);
        // Back in armor mode the rune state is dropped.
        let l = list_with_plate(&cfg, Point3::new(3.0, 0.0, 0.0), 1000, 10_000_000_000);
        assert_eq!(pr.update(&l, 10_000_000_000).0.target, 0);
        assert!(pr.rune.is_none());
    }
}
