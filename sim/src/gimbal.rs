//! The simulated gimbal: yaw and pitch are second-order systems (critically damped, natural
//! frequency 1/`time_constant`) with rate and acceleration limits, following the last aim
//! command plus its velocity feed-forward after a command latency. Radians, seconds.
//!
//! Two threads move one gimbal: the simulated MCU (every IMU tick) and the camera (each
//! sub-exposure of a frame). Whichever comes later asks for an instant the other has already
//! passed, so the gimbal keeps its recent trajectory and answers such queries from it, exactly
//! as the integration went; going back along the current rates instead would show the camera
//! (or the IMU) an attitude the gimbal never had, off by ½·a·Δt² (0.2° for a 5 ms-late frame
//! at 300 rad/s²), an error that grew with the host's load.

use hawkeye_shared::frames::attitude_from_yaw_pitch;
use nalgebra::UnitQuaternion;
use std::collections::VecDeque;

/// Gimbal state and its commands.
#[derive(Debug, Clone)]
pub struct SimGimbal {
    /// Current yaw, radians (about base +z).
    pub yaw: f64,
    /// Current pitch, radians (positive up).
    pub pitch: f64,
    /// Current yaw rate, rad/s.
    pub yaw_rate: f64,
    /// Current pitch rate, rad/s.
    pub pitch_rate: f64,
    active: Option<Command>,
    pending: VecDeque<Command>,
    omega_n: f64,
    max_rate: f64,
    max_accel: f64,
    latency: f64,
    time: f64,
    /// States after each integration step, oldest first, the current one last; bounded to
    /// [`HISTORY_S`].
    history: VecDeque<State>,
}

/// One point of the trajectory: angles (rad) and rates (rad/s) at `time` (s).
#[derive(Debug, Clone, Copy, PartialEq)]
struct State {
    time: f64,
    yaw: f64,
    pitch: f64,
    yaw_rate: f64,
    pitch_rate: f64,
}

#[derive(Debug, Clone, Copy)]
struct Command {
    yaw: f64,
    pitch: f64,
    yaw_velocity: f64,
    pitch_velocity: f64,
    /// When the command takes effect (receipt + latency), seconds.
    at: f64,
}

/// Largest integration step, seconds.
const MAX_STEP_S: f64 = 0.0005;
/// Commands waiting for their latency to pass; older ones are dropped beyond this.
const MAX_PENDING: usize = 64;
/// How much trajectory the gimbal keeps for queries of instants it has passed, seconds (a
/// frame rendered later than this goes back along the oldest state's rates).
pub const HISTORY_S: f64 = 0.25;

impl SimGimbal {
    /// A gimbal at rest at `yaw`, `pitch` at time 0, without acceleration limit or latency.
    pub fn new(yaw: f64, pitch: f64, time_constant_s: f64, max_rate_rad_s: f64) -> Self {
        SimGimbal {
            yaw,
            pitch,
            yaw_rate: 0.0,
            pitch_rate: 0.0,
            active: None,
            pending: VecDeque::new(),
            omega_n: 1.0 / time_constant_s.max(1e-4),
            max_rate: max_rate_rad_s.max(1e-3),
            max_accel: f64::INFINITY,
            latency: 0.0,
            time: 0.0,
            history: VecDeque::from([State {
                time: 0.0,
                yaw,
                pitch,
                yaw_rate: 0.0,
                pitch_rate: 0.0,
            }]),
        }
    }

    /// The gimbal the simulation configuration describes, at its initial attitude.
    pub fn from_config(s: &hawkeye_shared::config::SimConfig) -> Self {
        SimGimbal::new(
            s.initial_yaw_deg.to_radians(),
            s.initial_pitch_deg.to_radians(),
            s.gimbal_time_constant_s,
            s.gimbal_max_rate_rad_s,
        )
        .with_limits(
            s.gimbal_max_accel_rad_s2,
            s.gimbal_command_latency_ms * 1e-3,
        )
    }

    /// Sets the acceleration limit (rad/s²) and the command latency (s).
    pub fn with_limits(mut self, max_accel_rad_s2: f64, latency_s: f64) -> Self {
        self.max_accel = max_accel_rad_s2.max(1e-3);
        self.latency = latency_s.max(0.0);
        self
    }

    /// Simulation time of the state, seconds.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Takes a new command at the current time; it acts after the latency. Non-finite values
    /// are ignored.
    pub fn command(&mut self, yaw: f64, pitch: f64, yaw_velocity: f64, pitch_velocity: f64) {
        if ![yaw, pitch, yaw_velocity, pitch_velocity]
            .iter()
            .all(|v| v.is_finite())
        {
            return;
        }
        if self.pending.len() >= MAX_PENDING {
            self.pending.pop_front();
        }
        self.pending.push_back(Command {
            yaw,
            pitch: pitch.clamp(-0.8, 0.8),
            yaw_velocity,
            pitch_velocity,
            at: self.time + self.latency,
        });
    }

    fn axis(&self, err: f64, rate: f64, ff: f64) -> f64 {
        let wn = self.omega_n;
        (wn * wn * err + 2.0 * wn * (ff - rate)).clamp(-self.max_accel, self.max_accel)
    }

    /// Integrates the dynamics up to time `t` (seconds); earlier times are ignored.
    pub fn advance_to(&mut self, t: f64) {
        while self.time < t {
            while self.pending.front().is_some_and(|c| c.at <= self.time) {
                self.active = self.pending.pop_front();
            }
            let dt = (t - self.time).min(MAX_STEP_S);
            if let Some(c) = self.active {
                let age = self.time - c.at;
                let ty = c.yaw + c.yaw_velocity * age;
                let tp = c.pitch + c.pitch_velocity * age;
                let ay = self.axis(wrap_angle(ty - self.yaw), self.yaw_rate, c.yaw_velocity);
                let ap = self.axis(tp - self.pitch, self.pitch_rate, c.pitch_velocity);
                self.yaw_rate = (self.yaw_rate + ay * dt).clamp(-self.max_rate, self.max_rate);
                self.pitch_rate = (self.pitch_rate + ap * dt).clamp(-self.max_rate, self.max_rate);
            }
            self.yaw += self.yaw_rate * dt;
            self.pitch += self.pitch_rate * dt;
            self.time += dt;
            self.remember();
        }
    }

    /// Appends the current state to the trajectory and forgets what is older than
    /// [`HISTORY_S`] (the current state always stays).
    fn remember(&mut self) {
        self.history.push_back(State {
            time: self.time,
            yaw: self.yaw,
            pitch: self.pitch,
            yaw_rate: self.yaw_rate,
            pitch_rate: self.pitch_rate,
        });
        while self.history.len() > 1
            && self
                .history
                .front()
                .is_some_and(|s| s.time < self.time - HISTORY_S)
        {
            self.history.pop_front();
        }
    }

    /// Yaw, pitch (rad) and their rates (rad/s) at time `t` (seconds): after the current time,
    /// the current state moved on at its rates; inside the kept trajectory, the integration's
    /// own path (angles linear within a step, as the step moved them; rates those of the step
    /// ending after `t`); before it, the oldest state gone back along its rates.
    pub fn state_at(&self, t: f64) -> (f64, f64, f64, f64) {
        let along = |s: &State, dt: f64| {
            (
                s.yaw + s.yaw_rate * dt,
                s.pitch + s.pitch_rate * dt,
                s.yaw_rate,
                s.pitch_rate,
            )
        };
        let current = State {
            time: self.time,
            yaw: self.yaw,
            pitch: self.pitch,
            yaw_rate: self.yaw_rate,
            pitch_rate: self.pitch_rate,
        };
        // The kept trajectory ends with the current state unless a caller moved the public
        // fields since; then the fields win.
        if t >= self.time || self.history.back() != Some(&current) {
            return along(&current, t - self.time);
        }
        let i = self.history.partition_point(|s| s.time <= t);
        if i == 0 {
            let oldest = &self.history[0];
            return along(oldest, t - oldest.time);
        }
        let a = &self.history[i - 1];
        let Some(b) = self.history.get(i).filter(|_| t > a.time) else {
            return along(a, t - a.time);
        };
        let u = (t - a.time) / (b.time - a.time);
        (
            a.yaw + (b.yaw - a.yaw) * u,
            a.pitch + (b.pitch - a.pitch) * u,
            b.yaw_rate,
            b.pitch_rate,
        )
    }

    /// Attitude (gimbal → base).
    pub fn attitude(&self) -> UnitQuaternion<f64> {
        attitude_from_yaw_pitch(self.yaw, self.pitch)
    }

    /// Attitude (gimbal → base) at time `t` (seconds), from [`state_at`](Self::state_at): the
    /// trajectory the gimbal took for instants it has passed (a frame's sub-exposures, rendered
    /// after the simulated MCU moved on), its current rates beyond.
    pub fn attitude_at(&self, t: f64) -> UnitQuaternion<f64> {
        let (yaw, pitch, _, _) = self.state_at(t);
        attitude_from_yaw_pitch(yaw, pitch)
    }
}

/// Wraps an angle into (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a % two_pi;
    if r > std::f64::consts::PI {
        r -= two_pi;
    } else if r <= -std::f64::consts::PI {
        r += two_pi;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gimbal_settles_on_the_command_without_overshoot() {
        let mut g = SimGimbal::new(0.1, 0.05, 0.02, 12.0);
        g.command(-0.05, 0.0, 0.0, 0.0);
        let mut lowest = f64::INFINITY;
        for k in 1..=600 {
            g.advance_to(k as f64 * 0.0005);
            lowest = lowest.min(g.yaw);
        }
        assert!((g.yaw + 0.05).abs() < 1e-4, "{}", g.yaw);
        assert!(g.pitch.abs() < 1e-4);
        assert!(
            lowest > -0.05 - 1e-3,
            "critically damped: overshoot to {lowest}"
        );
    }

    #[test]
    fn rate_limit_bounds_the_slew() {
        let mut g = SimGimbal::new(0.0, 0.0, 0.001, 2.0);
        g.command(3.0, 0.0, 0.0, 0.0);
        g.advance_to(0.5);
        assert!(g.yaw <= 1.0 + 1e-9 && g.yaw > 0.95, "{}", g.yaw);
    }

    #[test]
    fn acceleration_limit_bounds_the_rate_change() {
        let mut g = SimGimbal::new(0.0, 0.0, 0.001, 100.0).with_limits(50.0, 0.0);
        g.command(3.0, 0.0, 0.0, 0.0);
        g.advance_to(0.1);
        // At most 50 rad/s² for 0.1 s: rate ≤ 5 rad/s, angle ≤ ½·50·0.01 = 0.25 rad.
        // (+ one 0.5 ms Euler step of slack on the angle)
        assert!(
            g.yaw_rate <= 5.0 + 1e-9 && g.yaw <= 0.2513,
            "{} {}",
            g.yaw_rate,
            g.yaw
        );
        assert!(g.yaw > 0.2);
    }

    #[test]
    fn commands_act_only_after_the_latency() {
        let mut g = SimGimbal::new(0.0, 0.0, 0.02, 12.0).with_limits(1000.0, 0.005);
        g.command(0.1, 0.0, 0.0, 0.0);
        g.advance_to(0.005);
        assert_eq!(g.yaw, 0.0, "nothing moves during the latency");
        g.advance_to(0.3);
        assert!((g.yaw - 0.1).abs() < 1e-3);
    }

    #[test]
    fn feed_forward_tracks_a_moving_command() {
        let mut g = SimGimbal::new(0.0, 0.0, 0.02, 12.0);
        g.command(0.0, 0.0, 0.5, 0.0);
        g.advance_to(1.0);
        assert!((g.yaw - 0.5).abs() < 1e-3, "{}", g.yaw);
        assert!((g.yaw_rate - 0.5).abs() < 1e-3);
    }

    #[test]
    fn nan_commands_are_ignored() {
        let mut g = SimGimbal::new(0.2, 0.0, 0.02, 12.0);
        g.command(f64::NAN, 0.0, 0.0, 0.0);
        g.advance_to(0.1);
        assert_eq!(g.yaw, 0.2);
        assert!((wrap_angle(3.5) - (3.5 - std::f64::consts::TAU)).abs() < 1e-12);
    }

    #[test]
    fn an_instant_the_gimbal_has_passed_is_answered_from_its_trajectory() {
        // A hard slew (the acceleration limit holds for the first ~6 ms): the camera asks for
        // 10 ms after the MCU thread moved the gimbal on to 30 ms.
        let mut g = SimGimbal::new(0.0, 0.0, 0.02, 12.0).with_limits(300.0, 0.0);
        g.command(0.5, -0.2, 0.0, 0.0);
        g.advance_to(0.010);
        let then = (g.yaw, g.pitch, g.yaw_rate, g.pitch_rate);
        let attitude_then = g.attitude();
        g.advance_to(0.030);
        let (yaw, pitch, yaw_rate, pitch_rate) = g.state_at(0.010);
        assert!((yaw - then.0).abs() < 1e-12 && (pitch - then.1).abs() < 1e-12);
        assert!((yaw_rate - then.2).abs() < 1e-12 && (pitch_rate - then.3).abs() < 1e-12);
        assert!(g.attitude_at(0.010).angle_to(&attitude_then) < 1e-12);
        // Going back along the current rates would have been far off.
        let back = g.yaw + g.yaw_rate * (0.010 - 0.030);
        assert!((back - then.0).abs() > 0.01, "{back} vs {}", then.0);
        // Between steps: on the step's straight line; past the present: the current rates.
        let (mid, ..) = g.state_at(0.01025);
        let (lo, ..) = g.state_at(0.0100);
        let (hi, ..) = g.state_at(0.0105);
        assert!((mid - (lo + hi) / 2.0).abs() < 1e-12);
        let (ahead, ..) = g.state_at(0.031);
        assert!((ahead - (g.yaw + g.yaw_rate * 0.001)).abs() < 1e-12);
        // The trajectory kept is bounded; older instants go back from its oldest state.
        g.advance_to(0.030 + HISTORY_S + 0.1);
        assert!(g.history.len() <= (HISTORY_S / MAX_STEP_S) as usize + 2);
        let oldest = g.history[0];
        assert!(oldest.time > 0.1);
        let (old, ..) = g.state_at(0.0);
        assert!((old - (oldest.yaw - oldest.yaw_rate * oldest.time)).abs() < 1e-12);
    }
}
