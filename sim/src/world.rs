//! Everything in the arena that can be seen and shot: the robots (the `[sim]` robot first, then
//! `[[sim.extra_robots]]`). Base frame (x forward, y left, z up), metres, arena seconds.

use crate::render::bar_colors;
use crate::robot::{PlatePose, Robot};
use crate::rune::{Rune, RuneKind, RuneParams};
use hawkeye_shared::config::{RuneMode, SimConfig};
use nalgebra::Point3;
use std::sync::{Arc, Mutex, MutexGuard};

/// The arena's targets. Clones share the rune (its activation state changes with hits, which
/// the simulated MCU scores and the renderer shows).
#[derive(Debug, Clone)]
pub struct World {
    /// The robots; index 0 is the one the flat `[sim]` keys describe (absent in rune mode).
    pub robots: Vec<Robot>,
    /// The power rune, in rune mode.
    pub rune: Option<Arc<Mutex<Rune>>>,
}

impl World {
    /// The world the configuration describes: in rune mode no robots.
    pub fn new(cfg: &SimConfig) -> Self {
        let robots = if cfg.rune == RuneMode::None {
            std::iter::once(Robot::new(cfg))
                .chain(
                    cfg.extra_robots
                        .iter()
                        .enumerate()
                        .map(|(i, spec)| Robot::from_spec(spec, i, cfg)),
                )
                .collect()
        } else {
            Vec::new()
        };
        let rune = match cfg.rune {
            RuneMode::None => None,
            mode => {
                let kind = if mode == RuneMode::Big {
                    RuneKind::Big
                } else {
                    RuneKind::Small
                };
                let center = Point3::new(cfg.rune_distance_m, 0.0, cfg.rune_height_m);
                // The rune lights up in the colour of the team that must hit it: ours.
                let (core, glow) = bar_colors(cfg.enemy_color.other());
                Some(Arc::new(Mutex::new(Rune::new(RuneParams {
                    color_core: core,
                    color_glow: glow,
                    ..RuneParams::facing_origin(kind, center, cfg.seed)
                }))))
            }
        };
        World { robots, rune }
    }

    /// The rune, locked (a poisoned lock is taken over: the rune state stays usable).
    pub fn rune(&self) -> Option<MutexGuard<'_, Rune>> {
        self.rune
            .as_ref()
            .map(|r| r.lock().unwrap_or_else(|e| e.into_inner()))
    }

    /// Appends every plate at time `t` to `out` (tagged with its robot's index).
    pub fn plates_into(&self, t: f64, out: &mut Vec<PlatePose>) {
        for (i, r) in self.robots.iter().enumerate() {
            r.plates_into(t, i, out);
        }
    }

    /// Every plate at time `t`.
    pub fn plates(&self, t: f64) -> Vec<PlatePose> {
        let mut v = Vec::with_capacity(4 * self.robots.len());
        self.plates_into(t, &mut v);
        v
    }

    /// Distance from the gimbal beyond which nothing can be hit at time `t`, metres.
    pub fn reach(&self, t: f64) -> f64 {
        let rune = self
            .rune()
            .map_or(0.0, |r| r.plane().0.coords.norm() + r.extent());
        self.robots
            .iter()
            .map(|r| r.center(t).coords.norm() + 1.0)
            .fold(rune, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::config::{RobotKind, RobotSpec};

    #[test]
    fn several_robots_contribute_their_plates() {
        let cfg = SimConfig {
            extra_robots: vec![
                RobotSpec {
                    kind: RobotKind::Balance,
                    ..RobotSpec::default()
                },
                RobotSpec {
                    kind: RobotKind::Outpost,
                    distance_m: 8.0,
                    ..RobotSpec::default()
                },
            ],
            ..SimConfig::default()
        };
        let w = World::new(&cfg);
        let p = w.plates(0.0);
        assert_eq!(p.len(), 4 + 2 + 3);
        assert_eq!(p.iter().filter(|q| q.robot == 2).count(), 3);
        assert!((w.reach(0.0) - (8.0f64.hypot(1.0) + 1.0)).abs() < 0.02);
        let rune = SimConfig {
            rune: RuneMode::Small,
            ..cfg
        };
        let w = World::new(&rune);
        assert!(w.plates(0.0).is_empty());
        // Clones share the rune.
        let w2 = w.clone();
        assert!(Arc::ptr_eq(
            w.rune.as_ref().unwrap(),
            w2.rune.as_ref().unwrap()
        ));
        assert!((w.reach(0.0) - (7.0f64.hypot(1.0) + w.rune().unwrap().extent())).abs() < 1e-9);
    }
}
