//! Arena renders for the detector's model tests: plates placed directly in the camera frame
//! (x right, y down, z forward, metres; the renderer's world-to-camera transform is the
//! identity).
#![allow(dead_code)]

use hawkeye_shared::config::Config;
use hawkeye_shared::frames::{plate_width_m, PLATE_PITCH_RAD};
use hawkeye_shared::messages::ArmorColor;
use hawkeye_sim::camera::Pinhole;
use hawkeye_sim::render::Renderer;
use hawkeye_sim::robot::PlatePose;
use hawkeye_sim::truth::bar_end_points;
use nalgebra::{Isometry3, Point3, Rotation3, Vector3};

/// A plate whose centre is at `center` (camera frame, metres), yawed `yaw_deg` about camera y
/// and pitched back 15°.
pub fn plate(size: u8, lbl: u8, color: ArmorColor, center: [f64; 3], yaw_deg: f64) -> PlatePose {
    PlatePose {
        robot: 0,
        index: 0,
        center: Point3::from(center),
        rotation: Rotation3::from_axis_angle(&Vector3::y_axis(), yaw_deg.to_radians())
            * Rotation3::from_axis_angle(&Vector3::x_axis(), -PLATE_PITCH_RAD),
        width: plate_width_m(size),
        label: lbl,
        size,
        color,
    }
}

pub fn corners(cam: &Pinhole, p: &PlatePose) -> [[f32; 2]; 4] {
    bar_end_points(p).map(|x| {
        let [u, v] = cam.project(&x).unwrap();
        [u as f32, v as f32]
    })
}

pub struct Scene {
    pub cfg: Config,
    pub cam: Pinhole,
    renderer: Renderer,
    frame: Vec<u8>,
}

impl Scene {
    pub fn new() -> Self {
        let cfg = Config::default();
        let cam = Pinhole::from_config(&cfg.camera);
        Scene {
            renderer: Renderer::new(cam, cfg.sim.background),
            frame: vec![0; cfg.camera.frame_bytes()],
            cam,
            cfg,
        }
    }

    pub fn render(&mut self, plates: &[PlatePose]) -> &[u8] {
        let stride = self.cfg.camera.width as usize * 3;
        self.renderer
            .render(&mut self.frame, stride, &Isometry3::identity(), plates);
        &self.frame
    }
}
