//! Step 5 of the rune pipeline, the hit arms: the other four arms' targets and strips,
//! projected with the solved pose, count as hit when they are lit
//! ([`PlanePnp::count_hit_arms`]).

use super::mask::Img;
use super::pose::{PlanePnp, Pose};
use hawkeye_shared::rune::{ARM_COUNT, TARGET_RADIUS_M};
use opencv::calib3d;
use opencv::core::{self, Mat, Point2d, Point3d};
use opencv::prelude::*;
use std::f64::consts::TAU;

/// Fraction of an arm's samples that must be lit for the arm to count as hit.
const HIT_FILL: f64 = 0.7;

impl PlanePnp {
    /// How many of the other four arms are lit like a hit arm (target rings, bullseye and
    /// strip), sampled where `pose` puts them.
    pub(super) fn count_hit_arms(&mut self, img: &Img<'_>, pose: &Pose) -> opencv::Result<usize> {
        const PER_ARM: usize = 20;
        self.object.clear();
        for j in 1..ARM_COUNT {
            let (s, c) = (j as f64 * TAU / ARM_COUNT as f64).sin_cos();
            let at = |along: f64, across: f64| {
                Point3d::new(along * c - across * s, along * s + across * c, 0.0)
            };
            self.object.push(at(TARGET_RADIUS_M, 0.0));
            for k in 0..8 {
                let (ks, kc) = (k as f64 * TAU / 8.0).sin_cos();
                for r in [0.09, 0.135] {
                    self.object.push(at(TARGET_RADIUS_M + r * kc, r * ks));
                }
            }
            for along in [0.25, 0.35, 0.45] {
                self.object.push(at(along, 0.0));
            }
        }
        let rvec = Mat::from_slice(pose.rvec.as_slice())?;
        let tvec = Mat::from_slice(pose.tvec.as_slice())?;
        calib3d::project_points(
            &self.object,
            &rvec,
            &tvec,
            &self.camera_matrix,
            &self.distortion,
            &mut self.projected,
            &mut core::no_array(),
            0.0,
        )?;
        let pts: Vec<Point2d> = self.projected.to_vec();
        Ok(pts
            .chunks_exact(PER_ARM)
            .filter(|arm| {
                let lit = arm.iter().filter(|p| img.lit_near([p.x, p.y])).count();
                lit as f64 >= HIT_FILL * PER_ARM as f64
            })
            .count())
    }
}
