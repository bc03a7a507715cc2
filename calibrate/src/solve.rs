//! The intrinsic solve: OpenCV's `calibrateCamera` (pinhole, distortion k1 k2 p1 p2 k3) over
//! the views where the board was found, each view's reprojection error, and outlier views
//! named and dropped.
//!
//! Errors are distances between a found point and the model point projected through the
//! solved camera and that view's solved pose, pixels: the RMS is sqrt(Σ d² / N) (what
//! `calibrateCamera` returns), the mean Σ d / N (what teams record, 0.10–0.31 px). A view is an
//! outlier when its RMS exceeds `outlier_factor` × the median view RMS and `outlier_floor_px`;
//! outliers are dropped (the worst first, never below `min_views`) and the camera solved again,
//! until none is left.

use crate::board::Pattern;
use opencv::calib3d;
use opencv::core::{Mat, Point2f, Point3f, Size, TermCriteria, TermCriteria_Type, Vector};
use opencv::prelude::*;
use serde::Serialize;

/// Where the board was found in one view.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// The view's name (file name or frame number).
    pub name: String,
    /// The board's points in the order of [`Pattern::object_points`], pixels.
    pub points: Vec<[f32; 2]>,
}

/// How the solve treats its views. Each field's default is in its doc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveOptions {
    /// Fewest views with the board to solve from (and to keep after dropping outliers).
    /// Default: 6.
    pub min_views: usize,
    /// A view whose RMS exceeds this many times the median view RMS is an outlier.
    /// Default: 3.
    pub outlier_factor: f64,
    /// ... and also exceeds this RMS, pixels (views all well below a pixel are not dropped
    /// for being relatively worse). Default: 0.3.
    pub outlier_floor_px: f64,
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions {
            min_views: 6,
            outlier_factor: 3.0,
            outlier_floor_px: 0.3,
        }
    }
}

/// One view's fit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ViewError {
    /// The view's name.
    pub name: String,
    /// RMS reprojection error, pixels.
    pub rms_px: f64,
    /// Mean reprojection error per point, pixels.
    pub mean_px: f64,
    /// Whether the view was dropped as an outlier (its errors are then against the final
    /// camera, with its pose solved alone).
    pub dropped: bool,
}

/// The solved camera.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Intrinsics {
    /// Focal length x, pixels.
    pub fx: f64,
    /// Focal length y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Distortion k1, k2, p1, p2, k3 (OpenCV order).
    pub dist: [f64; 5],
}

/// The result of a solve.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// The camera.
    pub intrinsics: Intrinsics,
    /// One standard deviation of each value of [`Solution::intrinsics`] (same units), as
    /// OpenCV estimates it from the residuals and the views' geometry. It says how well the
    /// views determine each value: the principal point is usually the least determined (more
    /// views, tilted and near the image's edges, shrink it). It assumes independent corner
    /// errors, so it is a lower bound where the corners share an error (blur, a bent board).
    pub std_dev: Intrinsics,
    /// RMS reprojection error over the views used, pixels.
    pub rms_px: f64,
    /// Mean reprojection error per point over the views used, pixels.
    pub mean_px: f64,
    /// Every view with the board, in input order.
    pub views: Vec<ViewError>,
    /// Residuals (found − projected, pixels) at each found point of the views used:
    /// (point, residual).
    pub residuals: Vec<([f32; 2], [f32; 2])>,
}

impl Solution {
    /// Names of the dropped views, in input order.
    pub fn dropped(&self) -> Vec<String> {
        self.views
            .iter()
            .filter(|v| v.dropped)
            .map(|v| v.name.clone())
            .collect()
    }
}

/// A solve that could not be done.
#[derive(Debug, thiserror::Error)]
pub enum SolveError {
    /// Fewer views with the board than the solve needs.
    #[error("the board ({pattern}) was found in {found} views; calibration needs at least {needed}: take more views, tilted and spread over the image")]
    TooFewViews {
        /// The pattern searched for.
        pattern: String,
        /// Views with the board.
        found: usize,
        /// Views needed ([`SolveOptions::min_views`]).
        needed: usize,
    },
    /// A detection does not have the pattern's number of points.
    #[error("view {name}: {got} points, the board has {expected}")]
    PointCount {
        /// The view.
        name: String,
        /// Points given.
        got: usize,
        /// Points of the pattern.
        expected: usize,
    },
    /// OpenCV failed.
    #[error("opencv: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// Solves the camera from `detections` (each the whole board) in images of `image_size`
/// (width, height), dropping outlier views.
pub fn solve(
    detections: &[Detection],
    pattern: &Pattern,
    image_size: (u32, u32),
    options: &SolveOptions,
) -> Result<Solution, SolveError> {
    let needed = options.min_views.max(3);
    if detections.len() < needed {
        return Err(SolveError::TooFewViews {
            pattern: pattern.to_string(),
            found: detections.len(),
            needed,
        });
    }
    for d in detections {
        if d.points.len() != pattern.points() {
            return Err(SolveError::PointCount {
                name: d.name.clone(),
                got: d.points.len(),
                expected: pattern.points(),
            });
        }
    }
    let object = pattern.object_points_cv();
    let size = Size::new(image_size.0 as i32, image_size.1 as i32);
    let mut used: Vec<usize> = (0..detections.len()).collect();
    loop {
        let fit = fit(detections, &used, &object, size)?;
        let mut sorted: Vec<f64> = fit.view_rms.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[sorted.len() / 2];
        let limit = (options.outlier_factor * median).max(options.outlier_floor_px);
        let mut outliers: Vec<(usize, f64)> = fit
            .view_rms
            .iter()
            .enumerate()
            .filter(|(_, r)| **r > limit)
            .map(|(k, r)| (k, *r))
            .collect();
        let room = used.len().saturating_sub(needed);
        if outliers.is_empty() || room == 0 {
            if !outliers.is_empty() {
                tracing::warn!(
                    "{} outlier views kept: dropping them would leave fewer than {needed}",
                    outliers.len()
                );
            }
            return finish(detections, &used, &object, fit);
        }
        outliers.sort_by(|a, b| b.1.total_cmp(&a.1));
        outliers.truncate(room);
        let drop: Vec<usize> = outliers.iter().map(|(k, _)| used[*k]).collect();
        for (k, r) in &outliers {
            tracing::info!(
                "view {} dropped: RMS {r:.3} px > {limit:.3} px ({} × median {median:.3} px)",
                detections[used[*k]].name,
                options.outlier_factor
            );
        }
        used.retain(|i| !drop.contains(i));
    }
}

/// One `calibrateCamera` run over the views `used`.
struct Fit {
    camera: Mat,
    dist: Mat,
    /// fx, fy, cx, cy, k1, k2, p1, p2, k3, … (OpenCV's order).
    std_dev: Vec<f64>,
    /// Per used view: the residuals (found − projected).
    view_residuals: Vec<Vec<[f32; 2]>>,
    view_rms: Vec<f64>,
}

fn fit(
    detections: &[Detection],
    used: &[usize],
    object: &Vector<Point3f>,
    size: Size,
) -> Result<Fit, SolveError> {
    let mut objects = Vector::<Vector<Point3f>>::new();
    let mut images = Vector::<Vector<Point2f>>::new();
    for &i in used {
        objects.push(object.clone());
        images.push(points(&detections[i]));
    }
    let mut camera = Mat::default();
    let mut dist = Mat::default();
    let mut rvecs = Vector::<Mat>::new();
    let mut tvecs = Vector::<Mat>::new();
    let mut std_intrinsics = Mat::default();
    let mut std_extrinsics = Mat::default();
    let mut per_view = Mat::default();
    let criteria = TermCriteria::new(
        TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
        100,
        f64::EPSILON,
    )?;
    calib3d::calibrate_camera_extended(
        &objects,
        &images,
        size,
        &mut camera,
        &mut dist,
        &mut rvecs,
        &mut tvecs,
        &mut std_intrinsics,
        &mut std_extrinsics,
        &mut per_view,
        0,
        criteria,
    )?;
    let std_dev: Vec<f64> = std_intrinsics.iter::<f64>()?.map(|(_, v)| v).collect();
    let mut view_residuals = Vec::with_capacity(used.len());
    let mut view_rms = Vec::with_capacity(used.len());
    for (k, &i) in used.iter().enumerate() {
        let r = residuals(
            &detections[i],
            object,
            &rvecs.get(k)?,
            &tvecs.get(k)?,
            &camera,
            &dist,
        )?;
        view_rms.push(stats(&r).0);
        view_residuals.push(r);
    }
    Ok(Fit {
        camera,
        dist,
        std_dev,
        view_residuals,
        view_rms,
    })
}

fn points(d: &Detection) -> Vector<Point2f> {
    d.points.iter().map(|p| Point2f::new(p[0], p[1])).collect()
}

/// Found − projected for each point of `d` seen from pose (rvec, tvec).
fn residuals(
    d: &Detection,
    object: &Vector<Point3f>,
    rvec: &Mat,
    tvec: &Mat,
    camera: &Mat,
    dist: &Mat,
) -> opencv::Result<Vec<[f32; 2]>> {
    let mut projected = Vector::<Point2f>::new();
    calib3d::project_points_def(object, rvec, tvec, camera, dist, &mut projected)?;
    Ok(d.points
        .iter()
        .zip(projected.iter())
        .map(|(p, q)| [p[0] - q.x, p[1] - q.y])
        .collect())
}

/// (RMS, mean) of residual lengths.
fn stats(r: &[[f32; 2]]) -> (f64, f64) {
    let n = r.len().max(1) as f64;
    let (sq, abs) = r.iter().fold((0.0, 0.0), |(sq, abs), d| {
        let l2 = f64::from(d[0]).powi(2) + f64::from(d[1]).powi(2);
        (sq + l2, abs + l2.sqrt())
    });
    ((sq / n).sqrt(), abs / n)
}

fn finish(
    detections: &[Detection],
    used: &[usize],
    object: &Vector<Point3f>,
    fit: Fit,
) -> Result<Solution, SolveError> {
    let at = |r: i32, c: i32| -> opencv::Result<f64> { fit.camera.at_2d::<f64>(r, c).copied() };
    let mut dist = [0.0; 5];
    let coeffs: Vec<f64> = fit.dist.iter::<f64>()?.map(|(_, v)| v).collect();
    for (d, c) in dist.iter_mut().zip(coeffs) {
        *d = c;
    }
    let intrinsics = Intrinsics {
        fx: at(0, 0)?,
        fy: at(1, 1)?,
        cx: at(0, 2)?,
        cy: at(1, 2)?,
        dist,
    };
    let sd = |i: usize| fit.std_dev.get(i).copied().unwrap_or(f64::NAN);
    let std_dev = Intrinsics {
        fx: sd(0),
        fy: sd(1),
        cx: sd(2),
        cy: sd(3),
        dist: [sd(4), sd(5), sd(6), sd(7), sd(8)],
    };
    let mut views = Vec::with_capacity(detections.len());
    let mut all = Vec::new();
    let mut residual_points = Vec::new();
    for (i, d) in detections.iter().enumerate() {
        let (r, dropped) = match used.iter().position(|&u| u == i) {
            Some(k) => (fit.view_residuals[k].clone(), false),
            None => (alone(d, object, &fit.camera, &fit.dist)?, true),
        };
        let (rms_px, mean_px) = stats(&r);
        if !dropped {
            all.extend_from_slice(&r);
            residual_points.extend(d.points.iter().copied().zip(r.iter().copied()));
        }
        views.push(ViewError {
            name: d.name.clone(),
            rms_px,
            mean_px,
            dropped,
        });
    }
    let (rms_px, mean_px) = stats(&all);
    Ok(Solution {
        intrinsics,
        std_dev,
        rms_px,
        mean_px,
        views,
        residuals: residual_points,
    })
}

/// Residuals of a dropped view against the final camera, its pose solved alone (solvePnP).
fn alone(
    d: &Detection,
    object: &Vector<Point3f>,
    camera: &Mat,
    dist: &Mat,
) -> opencv::Result<Vec<[f32; 2]>> {
    let mut rvec = Mat::default();
    let mut tvec = Mat::default();
    calib3d::solve_pnp_def(object, &points(d), camera, dist, &mut rvec, &mut tvec)?;
    residuals(d, object, &rvec, &tvec, camera, dist)
}
