//! A PNG of a calibration at a glance (plotters' bitmap backend): the image frame with the
//! coverage grid (cells no point reached in pale red, reached ones in green, deeper with more
//! points), every point of the views used as a dot, and each point's residual (found −
//! projected) as a line scaled up by [`Plot::scale`]; a scale bar in the lower left corner is
//! 1 px of residual long. Points of dropped views are orange. The picture has no text: the
//! numbers are in the command's report.

use crate::Calibration;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// A plot that could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[error("drawing {path}: {message}")]
pub struct PlotError {
    /// The PNG file.
    pub path: PathBuf,
    /// Why.
    pub message: String,
}

/// What was drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plot {
    /// Picture size, pixels.
    pub size: (u32, u32),
    /// Residual lines are this many times longer than the residual (in image pixels).
    pub scale: f64,
}

/// Longest side of the picture, pixels (an image is scaled down to fit).
pub const MAX_SIDE: u32 = 1200;

/// Draws `cal` into the PNG file at `path`.
pub fn draw(cal: &Calibration, path: &Path) -> Result<Plot, PlotError> {
    let err = |e: &dyn std::fmt::Display| PlotError {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let (w, h) = cal.image_size;
    let k = f64::from(MAX_SIDE) / f64::from(w.max(h).max(1));
    let k = k.min(1.0);
    let size = (
        ((f64::from(w) * k).round() as u32).max(1),
        ((f64::from(h) * k).round() as u32).max(1),
    );
    let at = |p: [f64; 2]| ((p[0] * k).round() as i32, (p[1] * k).round() as i32);
    // The largest residual is drawn 4 % of the picture's width long, at least ×20.
    let max_res = cal
        .solution
        .residuals
        .iter()
        .map(|(_, r)| f64::from(r[0].hypot(r[1])))
        .fold(0.0, f64::max);
    let scale = if max_res > 0.0 {
        (0.04 * f64::from(w) / max_res).max(20.0)
    } else {
        20.0
    };
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let cov = &cal.coverage;
    let most = cov.counts.iter().copied().max().unwrap_or(1).max(1);
    for r in 0..cov.rows {
        for c in 0..cov.cols {
            let n = cov.counts[(r * cov.cols + c) as usize];
            let colour = if n == 0 {
                RGBColor(255, 215, 215)
            } else {
                let t = f64::from(n) / f64::from(most);
                let g = (235.0 - 80.0 * t) as u8;
                RGBColor(g - 40, 235, g - 40)
            };
            let x0 = f64::from(c) * f64::from(w) / f64::from(cov.cols);
            let x1 = f64::from(c + 1) * f64::from(w) / f64::from(cov.cols);
            let y0 = f64::from(r) * f64::from(h) / f64::from(cov.rows);
            let y1 = f64::from(r + 1) * f64::from(h) / f64::from(cov.rows);
            root.draw(&Rectangle::new(
                [at([x0, y0]), at([x1, y1])],
                colour.filled(),
            ))
            .map_err(|e| err(&e))?;
            root.draw(&Rectangle::new(
                [at([x0, y0]), at([x1, y1])],
                RGBColor(200, 200, 200),
            ))
            .map_err(|e| err(&e))?;
        }
    }
    for (d, v) in cal.detections.iter().zip(&cal.solution.views) {
        if v.dropped {
            for p in &d.points {
                let q = at([f64::from(p[0]), f64::from(p[1])]);
                root.draw(&Circle::new(q, 2, RGBColor(255, 140, 0).filled()))
                    .map_err(|e| err(&e))?;
            }
        }
    }
    for (p, r) in &cal.solution.residuals {
        let (px, py) = (f64::from(p[0]), f64::from(p[1]));
        let from = at([px, py]);
        let to = at([px + scale * f64::from(r[0]), py + scale * f64::from(r[1])]);
        root.draw(&PathElement::new(vec![from, to], RGBColor(200, 0, 0)))
            .map_err(|e| err(&e))?;
        root.draw(&Circle::new(from, 1, BLACK.filled()))
            .map_err(|e| err(&e))?;
    }
    // Scale bar: 1 px of residual.
    let y = f64::from(h) * 0.97;
    let x = f64::from(w) * 0.02;
    root.draw(&PathElement::new(
        vec![at([x, y]), at([x + scale, y])],
        BLUE.stroke_width(3),
    ))
    .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(Plot { size, scale })
}
