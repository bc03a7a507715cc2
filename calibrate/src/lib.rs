//! Camera calibration for hawkeye: a board (chessboard or circle grid) found in a set of
//! views, OpenCV's `calibrateCamera`, per-view and overall errors with outlier views named and
//! dropped, image coverage, the camera keys written into a config file in place, and a PNG of
//! coverage and residuals. `hawkeye calibrate camera` is the command over it.
//!
//! Modules, one concept each: [`board`] (the pattern and finding it in one image), [`solve`]
//! (the intrinsic solve and outliers), [`coverage`], [`input`] (views from a folder of images
//! or a video), [`synth`] (views rendered from a known camera, for tests), [`config_write`] (the `[camera]` keys into a TOML file, in place), [`plot`];
//! and for the camera's mount on the gimbal: [`pose`] (the board's pose in one view, PnP),
//! [`pairs`] (views and a CSV of gimbal attitudes paired),
//! [`hand_eye`] (AX = XB with OpenCV's five methods, screened and compared on held-back poses)
//! and [`validate`] (the design document's fixed-board check of an extrinsic); and for the
//! camera's clock against the IMU's: [`timing`] (`serial.camera_to_imu_delay_ms` from a gimbal
//! sweep, cross-correlated rates refined by the fixed-board spread). [`recorded`] takes all
//! three's views from a recording of the robot's own pipeline: frames of any pixel layout, one
//! still view per gimbal station, the recorded gimbal states as the IMU stream.
//!
//! ```no_run
//! use hawkeye_calibrate::{board::{BoardKind, Pattern}, calibrate, input, Options};
//! let pattern = Pattern { kind: BoardKind::Chessboard, cols: 9, rows: 6, square_m: 0.025 };
//! let views = input::images_in(std::path::Path::new("calib/"))?;
//! let cal = calibrate(&views, &Options::new(pattern))?;
//! println!("fx {:.1} px, RMS {:.3} px, dropped {:?}", cal.solution.intrinsics.fx,
//!          cal.solution.rms_px, cal.solution.dropped());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! [`live`] picks the same views online, as the running pipeline's frames arrive, and [`sweep`]
//! plans the gimbal motions the verbs command so that a fixed board stays in view.
//!
//! Not this crate's job: reading the MCAP file (the binary does, through `hawkeye_record`) or
//! subscribing to the running pipeline's shared memory (the binary does, through iceoryx2).

#![warn(missing_docs)]

pub mod board;
pub mod config_write;
pub mod coverage;
pub mod hand_eye;
pub mod input;
pub mod live;
pub mod pairs;
pub mod plot;
pub mod pose;
pub mod recorded;
pub mod solve;
pub mod sweep;
pub mod synth;
pub mod timing;
pub mod validate;

use board::{GrayImage, Pattern, PatternError};
use coverage::Coverage;
use solve::{Detection, Solution, SolveError, SolveOptions};

/// One view to calibrate from.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// Its name in reports (file name or frame number).
    pub name: String,
    /// The image.
    pub image: GrayImage,
}

/// What to search for and how to solve. Each field's default is in its doc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// The board. No default.
    pub pattern: Pattern,
    /// The solve. Default: [`SolveOptions::default`].
    pub solve: SolveOptions,
    /// Columns of the coverage grid ([`coverage`]). Default: 8.
    pub coverage_cols: u32,
}

impl Options {
    /// Defaults for `pattern`.
    pub fn new(pattern: Pattern) -> Self {
        Options {
            pattern,
            solve: SolveOptions::default(),
            coverage_cols: 8,
        }
    }
}

/// A calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// Views given.
    pub views: usize,
    /// Names of the views in which the board was not found.
    pub not_found: Vec<String>,
    /// Image size, pixels (width, height).
    pub image_size: (u32, u32),
    /// The solved camera with its errors.
    pub solution: Solution,
    /// Coverage by the points of the views used.
    pub coverage: Coverage,
    /// The found points of every view with the board, in input order.
    pub detections: Vec<Detection>,
}

/// A calibration that could not be done.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    /// The board as given cannot be searched for.
    #[error(transparent)]
    Pattern(#[from] PatternError),
    /// No view given.
    #[error("no views to calibrate from")]
    NoViews,
    /// The views are not all the same size.
    #[error("view {name} is {got_w}x{got_h}, the first view {w}x{h}: all views must come from one camera at one resolution")]
    MixedSizes {
        /// The odd view.
        name: String,
        /// Its width.
        got_w: u32,
        /// Its height.
        got_h: u32,
        /// The first view's width.
        w: u32,
        /// The first view's height.
        h: u32,
    },
    /// The board was in none of the views.
    #[error("no {pattern} found in any of the {views} views: check --board, --cols and --rows (inner corners for a chessboard) and that the whole board is in the image")]
    NoBoard {
        /// The pattern searched for.
        pattern: String,
        /// Views searched.
        views: usize,
    },
    /// The solve failed (too few views with the board, OpenCV).
    #[error(transparent)]
    Solve(#[from] SolveError),
    /// OpenCV failed while searching.
    #[error("opencv: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// Finds the board in each view and solves the camera.
pub fn calibrate(views: &[View], options: &Options) -> Result<Calibration, CalibrateError> {
    options.pattern.validate()?;
    let first = views.first().ok_or(CalibrateError::NoViews)?;
    let (w, h) = (first.image.width, first.image.height);
    for v in views {
        if (v.image.width, v.image.height) != (w, h) {
            return Err(CalibrateError::MixedSizes {
                name: v.name.clone(),
                got_w: v.image.width,
                got_h: v.image.height,
                w,
                h,
            });
        }
    }
    let mut detections = Vec::new();
    let mut not_found = Vec::new();
    for v in views {
        match board::find(&v.image, &options.pattern)? {
            Some(points) => detections.push(Detection {
                name: v.name.clone(),
                points,
            }),
            None => {
                tracing::info!("view {}: no board", v.name);
                not_found.push(v.name.clone());
            }
        }
    }
    if detections.is_empty() {
        return Err(CalibrateError::NoBoard {
            pattern: options.pattern.to_string(),
            views: views.len(),
        });
    }
    let solution = solve::solve(&detections, &options.pattern, (w, h), &options.solve)?;
    let coverage = Coverage::of(
        (w, h),
        options.coverage_cols,
        detections
            .iter()
            .zip(&solution.views)
            .filter(|(_, v)| !v.dropped)
            .flat_map(|(d, _)| d.points.iter()),
    );
    Ok(Calibration {
        views: views.len(),
        not_found,
        image_size: (w, h),
        solution,
        coverage,
        detections,
    })
}
