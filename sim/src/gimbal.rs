//! The simulated gimbal: yaw and pitch follow the last aim command as first-order systems with a
//! rate limit, plus the command's velocity feed-forward. Radians, seconds.

use hawkeye_shared::frames::attitude_from_yaw_pitch;
use nalgebra::UnitQuaternion;

/// Gimbal state and its last command.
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
    cmd: Option<Command>,
    time_constant: f64,
    max_rate: f64,
    time: f64,
}

#[derive(Debug, Clone, Copy)]
struct Command {
    yaw: f64,
    pitch: f64,
    yaw_velocity: f64,
    pitch_velocity: f64,
    at: f64,
}

/// Largest integration step, seconds.
const MAX_STEP_S: f64 = 0.0005;

impl SimGimbal {
    /// A gimbal at rest at `yaw`, `pitch` at time 0.
    pub fn new(yaw: f64, pitch: f64, time_constant_s: f64, max_rate_rad_s: f64) -> Self {
        SimGimbal {
            yaw,
            pitch,
            yaw_rate: 0.0,
            pitch_rate: 0.0,
            cmd: None,
            time_constant: time_constant_s.max(1e-4),
            max_rate: max_rate_rad_s.max(1e-3),
            time: 0.0,
        }
    }

    /// Simulation time of the state, seconds.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Takes a new command at the current time. Non-finite values are ignored.
    pub fn command(&mut self, yaw: f64, pitch: f64, yaw_velocity: f64, pitch_velocity: f64) {
        if ![yaw, pitch, yaw_velocity, pitch_velocity]
            .iter()
            .all(|v| v.is_finite())
        {
            return;
        }
        self.cmd = Some(Command {
            yaw,
            pitch: pitch.clamp(-0.8, 0.8),
            yaw_velocity,
            pitch_velocity,
            at: self.time,
        });
    }

    /// Integrates the dynamics up to time `t` (seconds); earlier times are ignored.
    pub fn advance_to(&mut self, t: f64) {
        while self.time < t {
            let dt = (t - self.time).min(MAX_STEP_S);
            if let Some(c) = self.cmd {
                let age = self.time - c.at;
                let ty = c.yaw + c.yaw_velocity * age;
                let tp = c.pitch + c.pitch_velocity * age;
                let err_y = wrap_angle(ty - self.yaw);
                self.yaw_rate = (err_y / self.time_constant + c.yaw_velocity)
                    .clamp(-self.max_rate, self.max_rate);
                self.pitch_rate = ((tp - self.pitch) / self.time_constant + c.pitch_velocity)
                    .clamp(-self.max_rate, self.max_rate);
                self.yaw += self.yaw_rate * dt;
                self.pitch += self.pitch_rate * dt;
            } else {
                self.yaw_rate = 0.0;
                self.pitch_rate = 0.0;
            }
            self.time += dt;
        }
    }

    /// Attitude (gimbal → base).
    pub fn attitude(&self) -> UnitQuaternion<f64> {
        attitude_from_yaw_pitch(self.yaw, self.pitch)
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
    fn gimbal_settles_on_the_command() {
        let mut g = SimGimbal::new(0.1, 0.05, 0.02, 12.0);
        g.command(-0.05, 0.0, 0.0, 0.0);
        g.advance_to(0.3);
        assert!((g.yaw + 0.05).abs() < 1e-4, "{}", g.yaw);
        assert!(g.pitch.abs() < 1e-4);
    }

    #[test]
    fn rate_limit_bounds_the_slew() {
        let mut g = SimGimbal::new(0.0, 0.0, 0.001, 2.0);
        g.command(3.0, 0.0, 0.0, 0.0);
        g.advance_to(0.5);
        assert!(g.yaw <= 1.0 + 1e-9 && g.yaw > 0.99, "{}", g.yaw);
    }

    #[test]
    fn feed_forward_tracks_a_moving_command_without_lag() {
        let mut g = SimGimbal::new(0.0, 0.0, 0.02, 12.0);
        g.command(0.0, 0.0, 0.5, 0.0);
        g.advance_to(1.0);
        assert!((g.yaw - 0.5).abs() < 1e-3, "{}", g.yaw);
    }

    #[test]
    fn nan_commands_are_ignored() {
        let mut g = SimGimbal::new(0.2, 0.0, 0.02, 12.0);
        g.command(f64::NAN, 0.0, 0.0, 0.0);
        g.advance_to(0.1);
        assert_eq!(g.yaw, 0.2);
        assert!((wrap_angle(3.5) - (3.5 - std::f64::consts::TAU)).abs() < 1e-12);
    }
}
