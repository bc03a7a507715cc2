//! Distractor lights: static lamps, single light bars and LED strips in the enemy colour and in
//! white, placed in the arena (seeded) where a real field has them: beyond the target, above
//! or below it, in view of the gimbal camera. The detector must not take any of them for an
//! armor plate: a lamp is round, a strip is horizontal and long, a white light has no colour,
//! and a single bar has no partner.
//!
//! Positions are in the base frame (x forward, y left, z up), metres.

use crate::render::{bar_colors, Halo, PlanarSprite};
use hawkeye_shared::config::SimConfig;
use hawkeye_shared::rng::SplitMix64;
use nalgebra::{Point3, Rotation3, Unit, Vector3};

/// Shape of a distractor light.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LightKind {
    /// A round lamp.
    Lamp,
    /// A single light bar like an armor plate's, possibly tilted.
    Bar,
    /// A long horizontal LED strip.
    Strip,
}

/// One static distractor light; a [`PlanarSprite`].
#[derive(Debug, Clone, Copy)]
pub struct Distractor {
    /// Shape.
    pub kind: LightKind,
    /// Centre, base frame, metres.
    pub center: Point3<f64>,
    /// Axes in the base frame (plane x, plane y down, into the light).
    pub rotation: Rotation3<f64>,
    /// Half extent of the bright core along plane x and y, metres (a lamp's radius twice).
    pub core_half: [f64; 2],
    /// Width of the halo around the core, metres.
    pub glow_m: f64,
    /// Core colour (BGR).
    pub core: [u8; 3],
    /// Halo colour (BGR).
    pub glow: [u8; 3],
    /// Whether the light is white rather than in the enemy colour.
    pub white: bool,
}

/// White light: (core, halo), BGR.
const WHITE: ([u8; 3], [u8; 3]) = ([235, 235, 235], [80, 80, 80]);
/// Halo width around a distractor's core at the reference exposure, metres (as a plate's bar).
const GLOW_M: f64 = 0.009;
/// Smallest angle between two distractors seen from the gimbal (when there is room), radians:
/// 7° is 0.55 m at 4.5 m, more than 5.6 bar lengths, so two single bars never pass as a pair.
const MIN_SEPARATION_RAD: f64 = 0.122;

impl PlanarSprite for Distractor {
    fn center(&self) -> Point3<f64> {
        self.center
    }

    fn axes(&self) -> Rotation3<f64> {
        self.rotation
    }

    fn half_extent(&self) -> [f64; 2] {
        [
            self.core_half[0] + self.glow_m,
            self.core_half[1] + self.glow_m,
        ]
    }

    fn shade(&self, x: f64, y: f64) -> Option<[u8; 3]> {
        let [hx, hy] = self.core_half;
        match self.kind {
            LightKind::Lamp => {
                let r = x.hypot(y);
                if r <= hx {
                    Some(self.core)
                } else if r <= hx + self.glow_m {
                    Some(self.glow)
                } else {
                    None
                }
            }
            LightKind::Bar | LightKind::Strip => {
                if x.abs() <= hx && y.abs() <= hy {
                    Some(self.core)
                } else if x.abs() <= hx + self.glow_m && y.abs() <= hy + self.glow_m {
                    Some(self.glow)
                } else {
                    None
                }
            }
        }
    }
}

/// Places `cfg.optics.distractors` lights (seed `cfg.optics.seed`): kinds cycle bar, lamp,
/// strip, colours alternate enemy colour and white (the first is an enemy-colour bar). Each is
/// 4.5–8 m away within ±18° of the target's azimuth, 7–14° above or 7–12° below the plates,
/// at least 7° from every other (when there is room), facing the gimbal within ±30°. The halo follows the exposure
/// like the plates' (`halo`).
pub fn place(cfg: &SimConfig, halo: Halo) -> Vec<Distractor> {
    let n = cfg.optics.distractors as usize;
    let mut rng = SplitMix64(cfg.optics.seed ^ 0xD157_AC70_0000_0001);
    let target_az = cfg.lateral_m.atan2(cfg.distance_m);
    let target_el = cfg.height_m.atan2(cfg.distance_m.hypot(cfg.lateral_m));
    let mut dirs: Vec<Vector3<f64>> = Vec::with_capacity(n);
    let mut out = Vec::with_capacity(n);
    let glow_m = (GLOW_M + halo.growth_m()).max(0.0);
    for i in 0..n {
        let kind = [LightKind::Bar, LightKind::Lamp, LightKind::Strip][i % 3];
        let white = i % 2 == 1;
        let mut dir = Vector3::x();
        for _ in 0..200 {
            let az = target_az + (rng.next_f64() * 2.0 - 1.0) * 18f64.to_radians();
            let el = if rng.next_f64() < 0.65 {
                target_el + (7.0 + 7.0 * rng.next_f64()).to_radians()
            } else {
                target_el - (7.0 + 5.0 * rng.next_f64()).to_radians()
            };
            dir = Vector3::new(az.cos() * el.cos(), az.sin() * el.cos(), el.sin());
            if dirs.iter().all(|d| d.angle(&dir) >= MIN_SEPARATION_RAD) {
                break;
            }
        }
        dirs.push(dir);
        let dist = 4.5 + 3.5 * rng.next_f64();
        let center = Point3::from(dir * dist);
        // Facing the gimbal (outward normal towards the origin), turned about the vertical.
        let yaw = (rng.next_f64() * 2.0 - 1.0) * 30f64.to_radians();
        let toward = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw) * (-dir);
        let z = -toward.normalize();
        let down = -Vector3::z();
        let y0 = (down - z * z.dot(&down)).normalize();
        let roll = match kind {
            LightKind::Bar => (rng.next_f64() * 2.0 - 1.0) * 15f64.to_radians(),
            LightKind::Lamp | LightKind::Strip => 0.0,
        };
        let y = Rotation3::from_axis_angle(&Unit::new_normalize(z), roll) * y0;
        let x = y.cross(&z);
        let core_half = match kind {
            LightKind::Lamp => {
                let r = 0.02 + 0.03 * rng.next_f64();
                [r, r]
            }
            LightKind::Bar => [0.006, 0.02 + 0.02 * rng.next_f64()],
            LightKind::Strip => [0.2 + 0.3 * rng.next_f64(), 0.006],
        };
        let (core, glow) = if white {
            WHITE
        } else {
            bar_colors(cfg.enemy_color)
        };
        out.push(Distractor {
            kind,
            center,
            rotation: Rotation3::from_basis_unchecked(&[x, y, z]),
            core_half,
            glow_m,
            core,
            glow,
            white,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distractors_are_seeded_separated_and_face_the_gimbal() {
        let mut cfg = SimConfig::default();
        cfg.optics.distractors = 6;
        let a = place(&cfg, Halo::REFERENCE);
        let b = place(&cfg, Halo::REFERENCE);
        assert_eq!(a.len(), 6);
        for (p, q) in a.iter().zip(&b) {
            assert_eq!(p.center, q.center);
        }
        assert_eq!(a[0].kind, LightKind::Bar);
        assert!(!a[0].white && a[1].white);
        let target = Vector3::new(cfg.distance_m, cfg.lateral_m, cfg.height_m);
        for (i, d) in a.iter().enumerate() {
            let r = d.center.coords.norm();
            assert!((4.5..=8.0).contains(&r), "{r}");
            let el = (d.center.z / r).asin();
            let el_t = (target.z / target.norm()).asin();
            assert!((el - el_t).abs() >= 6.9f64.to_radians(), "{i}: {el}");
            let outward = -(d.rotation * Vector3::z());
            assert!(
                outward.dot(&(-d.center.coords)) > 0.8 * r,
                "{i} faces the gimbal"
            );
            assert!((d.rotation.matrix().determinant() - 1.0).abs() < 1e-9);
            for e in &a[..i] {
                assert!(e.center.coords.angle(&d.center.coords) >= MIN_SEPARATION_RAD - 1e-9);
            }
        }
        cfg.optics.seed = 2;
        assert_ne!(place(&cfg, Halo::REFERENCE)[0].center, a[0].center);
    }

    #[test]
    fn lamp_is_round_and_bar_has_a_halo() {
        let cfg = SimConfig::default();
        let d = place(&cfg, Halo::REFERENCE);
        let lamp = d.iter().find(|d| d.kind == LightKind::Lamp).unwrap();
        let r = lamp.core_half[0];
        assert_eq!(lamp.shade(0.7 * r, 0.7 * r), Some(lamp.core));
        assert_eq!(lamp.shade(r + 0.5 * GLOW_M, 0.0), Some(lamp.glow));
        assert_eq!(lamp.shade(0.9 * (r + GLOW_M), 0.9 * (r + GLOW_M)), None);
        let bar = d.iter().find(|d| d.kind == LightKind::Bar).unwrap();
        assert_eq!(bar.shade(0.0, 0.0), Some(bar_colors(cfg.enemy_color).0));
        assert_eq!(bar.shade(0.01, 0.0), Some(bar_colors(cfg.enemy_color).1));
        assert_eq!(bar.shade(0.02, 0.0), None);
    }
}
