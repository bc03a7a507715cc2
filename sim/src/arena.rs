//! The arena: target robot, simulated gimbal, camera and renderer, advanced in lock-step by the
//! sensor stage. Times are arena seconds since the arena started.

use crate::camera::Pinhole;
use crate::gimbal::SimGimbal;
use crate::render::Renderer;
use crate::world::World;

use hawkeye_shared::frames::camera_to_gimbal;
use hawkeye_shared::Config;
use nalgebra::{Isometry3, Translation3};
use std::sync::{Arc, Mutex, MutexGuard};

/// The whole simulated world.
#[derive(Debug)]
pub struct Arena {
    /// The robots.
    pub world: World,
    /// The gimbal carrying the camera, shared with the simulated MCU that drives it.
    pub gimbal: Arc<Mutex<SimGimbal>>,
    /// The renderer.
    pub renderer: Renderer,
    camera_to_gimbal: Isometry3<f64>,
    exposure_offset_s: f64,
    pinhole: Pinhole,
}

impl Arena {
    /// An arena as configured, at time 0.
    pub fn new(cfg: &Config) -> Self {
        let s = &cfg.sim;
        Arena {
            world: World::new(s),
            exposure_offset_s: s.exposure_offset_ms * 1e-3,
            gimbal: Arc::new(Mutex::new(SimGimbal::from_config(s))),
            renderer: Renderer::new(Pinhole::from_config(&cfg.camera), s.background),
            pinhole: Pinhole::from_config(&cfg.camera),
            camera_to_gimbal: camera_to_gimbal(&cfg.extrinsics),
        }
    }

    /// The gimbal, locked (a poisoned lock is taken over: the gimbal state stays usable).
    pub fn gimbal(&self) -> MutexGuard<'_, SimGimbal> {
        self.gimbal.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Advances the gimbal to time `t`.
    pub fn advance_to(&mut self, t: f64) {
        self.gimbal().advance_to(t);
    }

    /// Camera pose in the base frame (camera → base) for the current gimbal attitude.
    pub fn camera_to_base(&self) -> Isometry3<f64> {
        let attitude = self.gimbal().attitude();
        Isometry3::from_parts(Translation3::identity(), attitude) * self.camera_to_gimbal
    }

    /// Ground truth of the frame stamped at time `t` (call after [`Arena::render`] of the same
    /// frame, so the gimbal is where the camera was); `frame_seq`/`captured_ns` left zero.
    pub fn truth(&self, t: f64) -> hawkeye_shared::messages::Truth {
        let t = t + self.exposure_offset_s;
        let world_to_camera = self.camera_to_base().inverse();
        crate::truth::truth_at(&self.world, t, &world_to_camera, &self.pinhole)
    }

    /// Renders the frame stamped at time `t` into a BGR8 buffer with rows of `stride` bytes:
    /// the world and the gimbal as they are at the true exposure instant `t +
    /// sim.exposure_offset_ms`.
    pub fn render(&mut self, t: f64, buf: &mut [u8], stride: usize) {
        let t = t + self.exposure_offset_s;
        self.advance_to(t);
        let world_to_camera = self.camera_to_base().inverse();
        let plates = self.world.plates(t);
        self.renderer.render(buf, stride, &world_to_camera, &plates);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::config::Scenario;

    fn frame(cfg: &Config, t: f64) -> (Vec<u8>, hawkeye_shared::messages::Truth) {
        let mut a = Arena::new(cfg);
        let stride = cfg.camera.width as usize * 3;
        let mut buf = vec![0u8; stride * cfg.camera.height as usize];
        a.render(t, &mut buf, stride);
        (buf, a.truth(t))
    }

    #[test]
    fn frames_are_exposed_at_the_configured_offset_from_their_stamp() {
        let mut cfg = Config::default();
        cfg.sim.scenario = Scenario::Translate;
        cfg.sim.translate_speed_m_s = 2.0;
        let (late, late_truth) = {
            let mut c = cfg.clone();
            c.sim.exposure_offset_ms = 8.0;
            frame(&c, 0.5)
        };
        let (same, same_truth) = frame(&cfg, 0.508);
        let (stamp, _) = frame(&cfg, 0.5);
        assert!(
            late == same,
            "offset frame equals the frame at stamp + offset"
        );
        assert!(late != stamp, "the robot moved in 8 ms");
        assert_eq!(
            late_truth.plates[0].corners_px,
            same_truth.plates[0].corners_px
        );
        assert!((late_truth.exposure_time_s - 0.508).abs() < 1e-12);
    }
}
