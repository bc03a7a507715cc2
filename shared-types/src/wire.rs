//! The one conversion between the MCU's serial packets ([`crate::protocol`]) and what the
//! pipeline works with: a GimbalState packet is checked here, once, and becomes a
//! [`GimbalReading`] (typed, validated values) and the `mcu/state` message [`GimbalState`]; an
//! [`AimCommand`] becomes the [`AimCommandPacket`] written to the MCU.
//!
//! Bad values from an MCU (a NaN from the IMU, a quaternion that is not unit, a bullet speed out
//! of range) are refused here with a [`ValueReject`] naming what was wrong; the serial link
//! counts them and carries on with the next packet.

use crate::frames::quat_from_wire;
use crate::messages::{AimCommand, GimbalState};
use crate::protocol::{AimCommandPacket, GimbalStatePacket, FLAG_RESET_TRACKER};
use nalgebra::UnitQuaternion;

/// Muzzle speeds at or below this are not a measurement (m/s); 0 means "no shot yet".
pub const MIN_BULLET_SPEED_M_S: f64 = 5.0;

/// Why a GimbalState packet's values were refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ValueReject {
    /// The quaternion is not finite or not of unit norm (±1 %).
    #[error("attitude quaternion is NaN or not unit")]
    Attitude,
    /// A rate is not finite.
    #[error("yaw or pitch rate is not finite")]
    Rates,
    /// The bullet speed is NaN, negative, at most [`MIN_BULLET_SPEED_M_S`] or beyond the
    /// configured maximum (0 = no shot yet is accepted).
    #[error("bullet speed out of range")]
    BulletSpeed,
}

/// A GimbalState packet whose values passed the checks of [`GimbalReading::from_packet`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GimbalReading {
    /// MCU clock at the measurement, µs (wraps at 2^32).
    pub mcu_time_us: u32,
    /// Attitude: rotates gimbal-frame vectors into the base frame (unit).
    pub attitude: UnitQuaternion<f64>,
    /// Yaw rate about base +z (counter-clockwise seen from above), rad/s.
    pub yaw_rate: f64,
    /// Pitch rate, positive when the barrel rises, rad/s.
    pub pitch_rate: f64,
    /// Muzzle speed of the last shot, m/s; 0 when the MCU has not measured one.
    pub bullet_speed: f32,
    /// Aim mode ([`crate::messages::AimMode`] as u8).
    pub mode: u8,
    /// Enemy colour ([`crate::messages::ArmorColor`] as u8).
    pub enemy_color: u8,
    /// The packet's flag bits (bit 0: [`FLAG_RESET_TRACKER`]).
    pub flags: u8,
    /// The packet as received (for `mcu/state`, which carries the wire values).
    packet: GimbalStatePacket,
}

impl GimbalReading {
    /// Checks a packet's values: a finite unit quaternion (±1 %), finite rates, and a bullet
    /// speed of 0 (none yet) or within (`MIN_BULLET_SPEED_M_S`, `max_bullet_speed_m_s`] m/s.
    ///
    /// # Errors
    /// The first check that failed.
    pub fn from_packet(
        packet: &GimbalStatePacket,
        max_bullet_speed_m_s: f64,
    ) -> Result<Self, ValueReject> {
        let attitude = quat_from_wire([packet.q_w, packet.q_x, packet.q_y, packet.q_z])
            .ok_or(ValueReject::Attitude)?;
        if !(packet.yaw_rate.is_finite() && packet.pitch_rate.is_finite()) {
            return Err(ValueReject::Rates);
        }
        let speed = f64::from(packet.bullet_speed);
        if !(speed == 0.0 || (speed > MIN_BULLET_SPEED_M_S && speed <= max_bullet_speed_m_s)) {
            return Err(ValueReject::BulletSpeed);
        }
        Ok(GimbalReading {
            mcu_time_us: packet.mcu_time_us,
            attitude,
            yaw_rate: f64::from(packet.yaw_rate),
            pitch_rate: f64::from(packet.pitch_rate),
            bullet_speed: packet.bullet_speed,
            mode: packet.mode,
            enemy_color: packet.enemy_color,
            flags: packet.flags,
            packet: *packet,
        })
    }

    /// Whether the MCU asks the host to drop its tracks (bit 0 of the flags).
    pub fn reset_tracker(&self) -> bool {
        self.flags & FLAG_RESET_TRACKER != 0
    }

    /// The `mcu/state` message of this reading, received at host CLOCK_MONOTONIC
    /// `host_time_ns`; it carries the values exactly as the MCU sent them.
    pub fn to_message(&self, host_time_ns: u64) -> GimbalState {
        let p = &self.packet;
        GimbalState {
            host_time_ns,
            mcu_time_us: p.mcu_time_us,
            attitude: [p.q_w, p.q_x, p.q_y, p.q_z],
            yaw_rate: p.yaw_rate,
            pitch_rate: p.pitch_rate,
            bullet_speed: p.bullet_speed,
            mode: p.mode,
            enemy_color: p.enemy_color,
            flags: p.flags,
            reserved: 0,
        }
    }
}

/// The AimCommand packet for `cmd`, written at host CLOCK_MONOTONIC `now_ns`: its latency field
/// is the time since the frame's capture (µs, saturating).
pub fn aim_command_packet(cmd: &AimCommand, now_ns: u64) -> AimCommandPacket {
    let latency_us = now_ns.saturating_sub(cmd.stamps.captured_ns) / 1_000;
    AimCommandPacket {
        latency_us: latency_us.min(u64::from(u32::MAX)) as u32,
        yaw: cmd.yaw,
        pitch: cmd.pitch,
        yaw_velocity: cmd.yaw_velocity,
        pitch_velocity: cmd.pitch_velocity,
        fire: cmd.fire,
        target: cmd.target,
        track_state: cmd.track_state,
        reserved: 0,
        distance: cmd.distance,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::StageStamps;

    fn packet() -> GimbalStatePacket {
        GimbalStatePacket {
            mcu_time_us: 1234,
            q_w: 1.0,
            q_x: 0.0,
            q_y: 0.0,
            q_z: 0.0,
            yaw_rate: 0.5,
            pitch_rate: -0.25,
            bullet_speed: 0.0,
            mode: 1,
            enemy_color: 1,
            flags: FLAG_RESET_TRACKER,
            reserved: 0,
        }
    }

    #[test]
    fn a_good_packet_becomes_a_reading_and_the_message_keeps_the_wire_values() {
        let r = GimbalReading::from_packet(&packet(), 30.0).unwrap();
        assert_eq!(r.mcu_time_us, 1234);
        assert_eq!(r.attitude, UnitQuaternion::identity());
        assert_eq!((r.yaw_rate, r.pitch_rate), (0.5, -0.25));
        assert!(r.reset_tracker());
        let m = r.to_message(99);
        assert_eq!(m.host_time_ns, 99);
        assert_eq!(m.attitude, [1.0, 0.0, 0.0, 0.0]);
        assert_eq!((m.mode, m.enemy_color, m.flags), (1, 1, FLAG_RESET_TRACKER));
    }

    #[test]
    fn bad_values_are_refused_with_what_was_wrong() {
        type Spoil = fn(&mut GimbalStatePacket);
        let cases: [(Spoil, ValueReject); 6] = [
            (|p| p.q_x = f32::NAN, ValueReject::Attitude),
            (|p| p.q_w = 0.9, ValueReject::Attitude),
            (|p| p.yaw_rate = f32::INFINITY, ValueReject::Rates),
            (|p| p.pitch_rate = f32::NAN, ValueReject::Rates),
            (|p| p.bullet_speed = -1.0, ValueReject::BulletSpeed),
            (|p| p.bullet_speed = 31.0, ValueReject::BulletSpeed),
        ];
        for (spoil, why) in cases {
            let mut p = packet();
            spoil(&mut p);
            assert_eq!(GimbalReading::from_packet(&p, 30.0), Err(why), "{p:?}");
        }
        let mut p = packet();
        p.bullet_speed = 15.5;
        assert_eq!(
            GimbalReading::from_packet(&p, 30.0).unwrap().bullet_speed,
            15.5
        );
    }

    #[test]
    fn an_aim_command_becomes_its_packet_with_the_latency_since_capture() {
        let cmd = AimCommand {
            yaw: 0.1,
            pitch: -0.2,
            yaw_velocity: 1.5,
            pitch_velocity: -0.5,
            fire: 1,
            target: 3,
            track_state: 2,
            distance: 4.5,
            stamps: StageStamps {
                captured_ns: 1_000_000,
                ..Default::default()
            },
            ..Default::default()
        };
        let p = aim_command_packet(&cmd, 8_500_000);
        assert_eq!(p.latency_us, 7_500);
        assert_eq!(
            (p.yaw, p.pitch, p.yaw_velocity, p.pitch_velocity),
            (0.1, -0.2, 1.5, -0.5)
        );
        assert_eq!(
            (p.fire, p.target, p.track_state, p.distance),
            (1, 3, 2, 4.5)
        );
        assert_eq!(aim_command_packet(&cmd, 0).latency_us, 0);
    }
}
