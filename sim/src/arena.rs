//! The arena: target robot, simulated gimbal, camera and renderer, advanced in lock-step by the
//! sensor stage. Times are arena seconds since the arena started.

use crate::camera::Pinhole;
use crate::distractors::{self, Distractor};
use crate::gimbal::SimGimbal;
use crate::render::{sub_exposure_times, PlanarSprite, RenderOptions, Renderer};
use crate::robot::Robot;

use hawkeye_shared::frames::camera_to_gimbal;
use hawkeye_shared::Config;
use nalgebra::{Isometry3, Translation3};
use std::sync::{Arc, Mutex, MutexGuard};

/// The whole simulated world.
#[derive(Debug)]
pub struct Arena {
    /// The target robot.
    pub robot: Robot,
    /// The gimbal carrying the camera, shared with the simulated MCU that drives it.
    pub gimbal: Arc<Mutex<SimGimbal>>,
    /// The renderer.
    pub renderer: Renderer,
    /// Static distractor lights (`sim.optics.distractors`).
    pub distractors: Vec<Distractor>,
    camera_to_gimbal: Isometry3<f64>,
    /// Exposure time, seconds, and sub-exposures per frame (motion blur).
    exposure: (f64, u32),
}

impl Arena {
    /// An arena as configured, at time 0.
    pub fn new(cfg: &Config) -> Self {
        let s = &cfg.sim;
        let renderer = Renderer::with_options(
            Pinhole::from_config(&cfg.camera),
            &RenderOptions::from_config(cfg),
        );
        Arena {
            robot: Robot::new(s),
            gimbal: Arc::new(Mutex::new(SimGimbal::from_config(s))),
            distractors: distractors::place(s, renderer.halo()),
            renderer,
            camera_to_gimbal: camera_to_gimbal(&cfg.extrinsics),
            exposure: (cfg.camera.exposure_us * 1e-6, s.optics.motion_blur_samples),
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

    /// Camera pose in the base frame (camera → base) at time `t` near the gimbal's time.
    pub fn camera_to_base_at(&self, t: f64) -> Isometry3<f64> {
        let attitude = self.gimbal().attitude_at(t);
        Isometry3::from_parts(Translation3::identity(), attitude) * self.camera_to_gimbal
    }

    /// Renders the view at time `t` (the gimbal advanced to `t` first) into a buffer in the
    /// configured pixel layout with rows of `stride` bytes. With motion blur the frame averages
    /// sub-exposures spread over the exposure time, centred on `t`.
    pub fn render(&mut self, t: f64, buf: &mut [u8], stride: usize) {
        let (exposure_s, samples) = self.exposure;
        let subs: Vec<_> = sub_exposure_times(t, exposure_s, samples)
            .into_iter()
            .map(|ti| {
                self.advance_to(ti);
                (self.camera_to_base_at(ti).inverse(), self.robot.plates(ti))
            })
            .collect();
        let statics: Vec<&dyn PlanarSprite> = self
            .distractors
            .iter()
            .map(|d| d as &dyn PlanarSprite)
            .collect();
        self.renderer
            .render_plates_exposure(buf, stride, &subs, &statics);
    }
}
