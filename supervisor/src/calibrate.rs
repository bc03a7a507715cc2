//! `hawkeye calibrate camera`: views from a folder or a video, the `hawkeye-calibrate` solve,
//! a report (table or `--json`), the camera keys into `--config` in place, a `--plot` PNG.

use crate::cli::{CalibrateCameraArgs, CalibrateCommand, CalibrationBoard};
use anyhow::{Context, Result};
use hawkeye_calibrate::board::{BoardKind, Pattern};
use hawkeye_calibrate::solve::SolveOptions;
use hawkeye_calibrate::{calibrate, config_write, input, plot, Calibration, Options};
use hawkeye_shared::Config;
use serde::Serialize;
use std::process::ExitCode;

/// Runs one `hawkeye calibrate` subcommand.
pub fn execute(command: CalibrateCommand) -> Result<ExitCode> {
    match command {
        CalibrateCommand::Camera(a) => camera(a),
    }
}

/// The `--json` object.
#[derive(Debug, Serialize)]
struct Report {
    views: usize,
    views_used: usize,
    dropped: Vec<String>,
    rms_px: f64,
    mean_px: f64,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    dist: [f64; 5],
    coverage: f64,
}

fn camera(a: CalibrateCameraArgs) -> Result<ExitCode> {
    let pattern = Pattern {
        kind: match a.board {
            CalibrationBoard::Chessboard => BoardKind::Chessboard,
            CalibrationBoard::Circles => BoardKind::Circles,
            CalibrationBoard::Acircles => BoardKind::AsymmetricCircles,
        },
        cols: a.cols,
        rows: a.rows,
        square_m: a.square_m,
    };
    // Refuse a bad --config before the (slow) search, not after it.
    let before = match &a.config {
        Some(path) => Some(Config::load(Some(path)).with_context(|| {
            format!("--config {} must load before it is updated", path.display())
        })?),
        None => None,
    };
    let views = match (&a.images, &a.video) {
        (Some(dir), _) => input::images_in(dir)?,
        (None, Some(video)) => input::video_frames(video, a.video_step as usize)?,
        (None, None) => unreachable!("clap requires --images or --video"),
    };
    let options = Options {
        solve: SolveOptions {
            min_views: a.min_views,
            ..SolveOptions::default()
        },
        ..Options::new(pattern)
    };
    let cal = calibrate(&views, &options)?;
    let sol = &cal.solution;
    let report = Report {
        views: cal.views,
        views_used: sol.views.iter().filter(|v| !v.dropped).count(),
        dropped: sol.dropped(),
        rms_px: sol.rms_px,
        mean_px: sol.mean_px,
        fx: sol.intrinsics.fx,
        fy: sol.intrinsics.fy,
        cx: sol.intrinsics.cx,
        cy: sol.intrinsics.cy,
        dist: sol.intrinsics.dist,
        coverage: cal.coverage.fraction,
    };
    if let Some(path) = &a.plot {
        let p = plot::draw(&cal, path)?;
        if !a.json {
            println!(
                "plot: {} ({}x{}, residuals drawn x{:.0}; the blue bar is 1 px)",
                path.display(),
                p.size.0,
                p.size.1,
                p.scale
            );
        }
    }
    if let (Some(path), Some(before)) = (&a.config, &before) {
        let (w, h) = cal.image_size;
        if (before.camera.width, before.camera.height) != (w, h) {
            eprintln!(
                "hawkeye: warning: the views are {w}x{h} but {} says camera.width x height = {}x{}; the intrinsics hold for {w}x{h}",
                path.display(),
                before.camera.width,
                before.camera.height
            );
        }
        let origin = path.display().to_string();
        config_write::write_camera_keys(path, &sol.intrinsics, |text| {
            Config::from_toml_str(text, &origin)
                .map(drop)
                .map_err(|e| e.to_string())
        })?;
        if !a.json {
            println!("wrote camera.fx, fy, cx, cy, distortion into {origin}");
        }
    }
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_table(&cal, &report);
    }
    Ok(ExitCode::SUCCESS)
}

fn print_table(cal: &Calibration, r: &Report) {
    println!("{:<32} {:>9} {:>9}", "view", "rms_px", "mean_px");
    for v in &cal.solution.views {
        let line = format!("{:<32} {:>9.3} {:>9.3}", v.name, v.rms_px, v.mean_px);
        if v.dropped {
            println!("{line}  dropped (outlier)");
        } else {
            println!("{line}");
        }
    }
    for name in &cal.not_found {
        println!("{name:<32} {:>9} {:>9}  no board", "-", "-");
    }
    println!(
        "views {} (board in {}, used {}), RMS {:.3} px, mean {:.3} px per point",
        r.views,
        cal.solution.views.len(),
        r.views_used,
        r.rms_px,
        r.mean_px
    );
    println!(
        "fx {:.3}  fy {:.3}  cx {:.3}  cy {:.3}  distortion [{}]",
        r.fx,
        r.fy,
        r.cx,
        r.cy,
        r.dist
            .iter()
            .map(|d| format!("{d:.6}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let cov = &cal.coverage;
    let missing = cov.missing();
    println!(
        "coverage {:.0} % of a {}x{} grid{}",
        100.0 * cov.fraction,
        cov.cols,
        cov.rows,
        if missing.is_empty() {
            String::new()
        } else {
            format!(
                "; never reached (column,row from the top left): {}",
                missing
                    .iter()
                    .map(|(c, r)| format!("{c},{r}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            )
        }
    );
}
