//! PNG plots of the benches and of a run (`--plot DIR`), drawn with plotters' bitmap backend
//! and this module's own 5 × 7 pixel font ([`font`]), so no system font is needed:
//!
//! - [`latency_histograms`]: one histogram per hop of the pipeline, p50 and p99 marked
//!   (`hawkeye run`, `bench pipeline`: the monitor's histograms at the end of the run).
//! - [`detection`]: recall and distance error p95 by distance and by view angle
//!   (`bench detect`).
//! - [`aim_hit_rates`]: hit rate, the baseline's and the oracle's, per scenario (`bench aim`).
//! - [`rune_speed`]: the rune's fitted speed curve against the speed of the measured angles,
//!   and the measured angles' residual from the fitted law (`bench rune`).
//!
//! Every figure drawn is also in the command's JSON; the pictures are there to be looked at, so
//! the tests check only that each is written, decodes, has its size and has its marks where
//! they belong.

use crate::detect::{DistanceBucket, ViewAngleBucket};
use hdrhistogram::Histogram;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

mod font;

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
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Plot {
    /// The PNG file written.
    pub path: PathBuf,
    /// Its size, pixels (width, height).
    pub size: (u32, u32),
}

const BACKGROUND: RGBColor = WHITE;
const INK: RGBColor = RGBColor(30, 30, 30);
const GRID: RGBColor = RGBColor(228, 228, 228);
const MUTED: RGBColor = RGBColor(110, 110, 110);
/// hawkeye's own figures: bars, the fitted curve.
const MAIN: RGBColor = RGBColor(50, 100, 170);
/// The aim-where-it-is-now baseline.
const BASELINE: RGBColor = RGBColor(235, 140, 30);
/// The oracle, and the measured samples.
const ORACLE: RGBColor = RGBColor(160, 160, 160);
/// The median marker, and the truth.
const GREEN: RGBColor = RGBColor(0, 150, 70);
/// The 99th percentile marker.
const RED: RGBColor = RGBColor(205, 35, 35);

/// The picture being drawn, and where it goes.
struct Canvas<'a> {
    area: DrawingArea<BitMapBackend<'a>, Shift>,
    path: &'a Path,
    size: (u32, u32),
}

impl<'a> Canvas<'a> {
    /// A blank picture of `size` pixels, to be written to `path`.
    fn new(path: &'a Path, size: (u32, u32)) -> Result<Self, PlotError> {
        let c = Canvas {
            area: BitMapBackend::new(path, size).into_drawing_area(),
            path,
            size,
        };
        c.area.fill(&BACKGROUND).map_err(|e| c.err(e))?;
        Ok(c)
    }

    fn err(&self, e: impl std::fmt::Display) -> PlotError {
        PlotError {
            path: self.path.to_path_buf(),
            message: e.to_string(),
        }
    }

    /// A filled rectangle between two corners.
    fn rect(&self, a: (i32, i32), b: (i32, i32), colour: RGBColor) -> Result<(), PlotError> {
        self.area
            .draw(&Rectangle::new([a, b], colour.filled()))
            .map_err(|e| self.err(e))
    }

    /// A rectangle's outline.
    fn outline(&self, a: (i32, i32), b: (i32, i32), colour: RGBColor) -> Result<(), PlotError> {
        self.area
            .draw(&Rectangle::new([a, b], colour))
            .map_err(|e| self.err(e))
    }

    /// A polyline `width` pixels wide.
    fn line(&self, points: Vec<(i32, i32)>, colour: RGBColor, width: u32) -> Result<(), PlotError> {
        if points.len() < 2 {
            return Ok(());
        }
        self.area
            .draw(&PathElement::new(points, colour.stroke_width(width)))
            .map_err(|e| self.err(e))
    }

    /// A dashed straight line (6 px on, 4 px off).
    fn dashed(&self, a: (i32, i32), b: (i32, i32), colour: RGBColor) -> Result<(), PlotError> {
        let (dx, dy) = (f64::from(b.0 - a.0), f64::from(b.1 - a.1));
        let len = dx.hypot(dy);
        let mut s = 0.0;
        while s < len {
            let e = (s + 6.0).min(len);
            let at = |t: f64| {
                (
                    a.0 + (dx * t / len).round() as i32,
                    a.1 + (dy * t / len).round() as i32,
                )
            };
            self.line(vec![at(s), at(e)], colour, 1)?;
            s += 10.0;
        }
        Ok(())
    }

    /// A filled dot of radius `r`.
    fn dot(&self, p: (i32, i32), r: u32, colour: RGBColor) -> Result<(), PlotError> {
        self.area
            .draw(&Circle::new(p, r, colour.filled()))
            .map_err(|e| self.err(e))
    }

    /// `text` with its top left corner at `(x, y)`, each font pixel `scale` pixels wide.
    fn text(
        &self,
        x: i32,
        y: i32,
        text: &str,
        scale: i32,
        colour: RGBColor,
    ) -> Result<(), PlotError> {
        let mut result = Ok(());
        font::for_each_lit(text, x, y, scale, |px, py| {
            for (dx, dy) in (0..scale).flat_map(|dx| (0..scale).map(move |dy| (dx, dy))) {
                if result.is_ok() {
                    result = self
                        .area
                        .draw_pixel((px + dx, py + dy), &colour)
                        .map_err(|e| self.err(e));
                }
            }
        });
        result
    }

    /// `text` as [`Canvas::text`] on a background-coloured box, readable over lines and bars.
    fn text_boxed(
        &self,
        x: i32,
        y: i32,
        text: &str,
        scale: i32,
        colour: RGBColor,
    ) -> Result<(), PlotError> {
        let (w, h) = (font::width(text, scale), font::height(scale));
        self.rect((x - 2, y - 2), (x + w + 2, y + h + 2), BACKGROUND)?;
        self.text(x, y, text, scale, colour)
    }

    /// `text` centred on `x`.
    fn text_centred(
        &self,
        x: i32,
        y: i32,
        text: &str,
        scale: i32,
        colour: RGBColor,
    ) -> Result<(), PlotError> {
        self.text(x - font::width(text, scale) / 2, y, text, scale, colour)
    }

    /// `text` ending at `x`.
    fn text_right(
        &self,
        x: i32,
        y: i32,
        text: &str,
        scale: i32,
        colour: RGBColor,
    ) -> Result<(), PlotError> {
        self.text(x - font::width(text, scale), y, text, scale, colour)
    }

    /// Writes the PNG.
    fn finish(self) -> Result<Plot, PlotError> {
        self.area.present().map_err(|e| self.err(e))?;
        Ok(Plot {
            path: self.path.to_path_buf(),
            size: self.size,
        })
    }
}

/// A plotting area: its pixel box and the data ranges it shows.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Panel {
    left: i32,
    top: i32,
    right: i32,
    bottom: i32,
    /// Data at the left and right edges.
    x: (f64, f64),
    /// Data at the bottom and top edges.
    y: (f64, f64),
}

impl Panel {
    /// Pixel column of data `x`.
    fn px(&self, x: f64) -> i32 {
        let t = (x - self.x.0) / (self.x.1 - self.x.0);
        self.left + (t * f64::from(self.right - self.left)).round() as i32
    }

    /// Pixel row of data `y`.
    fn py(&self, y: f64) -> i32 {
        let t = (y - self.y.0) / (self.y.1 - self.y.0);
        self.bottom - (t * f64::from(self.bottom - self.top)).round() as i32
    }

    /// Pixel of data `(x, y)`.
    fn at(&self, x: f64, y: f64) -> (i32, i32) {
        (self.px(x), self.py(y))
    }

    /// Whether data `y` lies within the vertical range.
    fn holds_y(&self, y: f64) -> bool {
        y.is_finite() && y >= self.y.0.min(self.y.1) && y <= self.y.0.max(self.y.1)
    }

    /// Title (above, large), y label (above the axis), grid lines and tick labels, the x label
    /// (below the tick labels) and the frame.
    fn axes(
        &self,
        c: &Canvas,
        labels: &Labels,
        x_ticks: &[(f64, String)],
        y_ticks: &[(f64, String)],
    ) -> Result<(), PlotError> {
        // Large when it fits over the panel.
        let scale = if font::width(labels.title, 2) <= self.right - self.left {
            2
        } else {
            1
        };
        c.text(
            self.left,
            self.top - 20 - font::height(scale),
            labels.title,
            scale,
            INK,
        )?;
        c.text(self.left, self.top - 13, labels.y, 1, MUTED)?;
        for (v, s) in y_ticks {
            let y = self.py(*v);
            c.line(vec![(self.left, y), (self.right, y)], GRID, 1)?;
            c.text_right(self.left - 5, y - 3, s, 1, INK)?;
        }
        for (v, s) in x_ticks {
            let x = self.px(*v);
            c.line(vec![(x, self.bottom), (x, self.bottom + 4)], INK, 1)?;
            c.text_centred(x, self.bottom + 7, s, 1, INK)?;
        }
        c.text_centred(
            (self.left + self.right) / 2,
            self.bottom + 33,
            labels.x,
            1,
            MUTED,
        )?;
        c.outline((self.left, self.top), (self.right, self.bottom), INK)
    }
}

/// The words around a panel.
struct Labels<'a> {
    title: &'a str,
    x: &'a str,
    y: &'a str,
}

/// Round tick values between `lo` and `hi`, about `n` of them (steps of 1, 2 or 5 × 10^k),
/// with their labels.
fn ticks(lo: f64, hi: f64, n: usize) -> Vec<(f64, String)> {
    if !lo.is_finite() || !hi.is_finite() || hi <= lo {
        return Vec::new();
    }
    let raw = (hi - lo) / n.max(1) as f64;
    let e = 10f64.powf(raw.log10().floor());
    let m = match raw / e {
        f if f <= 1.0 => 1.0,
        f if f <= 2.0 => 2.0,
        f if f <= 5.0 => 5.0,
        _ => 10.0,
    };
    let step = m * e;
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last)
        .map(|k| {
            let v = k as f64 * step;
            // 0 × a step is +0.0, never printed "-0".
            (v, format!("{v:.decimals$}"))
        })
        .collect()
}

/// Category ticks: label `i` at `i + 0.5`.
fn category_ticks(labels: &[String]) -> Vec<(f64, String)> {
    labels
        .iter()
        .enumerate()
        .map(|(i, s)| (i as f64 + 0.5, s.clone()))
        .collect()
}

/// Largest finite value of `v`, or `floor` when it is larger or nothing is finite.
fn finite_max(v: impl IntoIterator<Item = f64>, floor: f64) -> f64 {
    v.into_iter()
        .filter(|x| x.is_finite())
        .fold(floor, f64::max)
}

// ---------------------------------------------------------------------------------------------
// Latency histograms.

/// Width of the latency plot, pixels.
pub const LATENCY_WIDTH: u32 = 900;
/// Height of one hop's histogram in the latency plot, pixels.
pub const LATENCY_ROW_HEIGHT: u32 = 180;
/// Bins of each hop's histogram.
const LATENCY_BINS: usize = 80;

/// One hop's histogram, binned for drawing.
#[derive(Debug, Clone, PartialEq)]
struct LatencyBins {
    /// Microseconds per unit shown: 1 (µs) or 1000 (ms).
    unit_us: f64,
    /// The axis ends here, µs: the 99.9th percentile and 5 % more.
    axis_us: f64,
    /// Samples per bin, the bins equal slices of `0..axis_us`.
    counts: Vec<u64>,
    /// Samples beyond the axis.
    beyond: u64,
    /// All samples.
    total: u64,
    /// Median, 99th percentile and maximum, µs.
    p50_us: f64,
    p99_us: f64,
    max_us: f64,
}

impl LatencyBins {
    fn of(h: &Histogram<u64>) -> Self {
        let axis_us = (h.value_at_quantile(0.999) as f64 * 1.05).max(10.0);
        let unit_us = if axis_us >= 2000.0 { 1000.0 } else { 1.0 };
        let mut counts = vec![0u64; LATENCY_BINS];
        let mut beyond = 0;
        for v in h.iter_recorded() {
            let us = v.value_iterated_to() as f64;
            let n = v.count_at_value();
            if us > axis_us {
                beyond += n;
            } else {
                let i = (us / axis_us * LATENCY_BINS as f64) as usize;
                counts[i.min(LATENCY_BINS - 1)] += n;
            }
        }
        LatencyBins {
            unit_us,
            axis_us,
            counts,
            beyond,
            total: h.len(),
            p50_us: h.value_at_quantile(0.5) as f64,
            p99_us: h.value_at_quantile(0.99) as f64,
            max_us: h.max() as f64,
        }
    }

    /// Name of the unit shown.
    fn unit(&self) -> &'static str {
        if self.unit_us > 1.0 {
            "ms"
        } else {
            "µs"
        }
    }

    /// `us` in the unit shown, as text.
    fn show(&self, us: f64) -> String {
        if self.unit_us > 1.0 {
            format!("{:.2}", us / self.unit_us)
        } else {
            format!("{us:.0}")
        }
    }
}

/// The panel of hop `row` (axes in the hop's unit and samples per bin).
fn latency_panel(row: usize, bins: &LatencyBins) -> Panel {
    let top = row as i32 * LATENCY_ROW_HEIGHT as i32;
    let most = bins.counts.iter().copied().max().unwrap_or(0).max(1);
    Panel {
        left: 70,
        top: top + 48,
        right: LATENCY_WIDTH as i32 - 20,
        bottom: top + LATENCY_ROW_HEIGHT as i32 - 40,
        x: (0.0, bins.axis_us / bins.unit_us),
        y: (0.0, most as f64 * 1.1),
    }
}

/// Draws one histogram per hop, top to bottom in the order given (`(name, histogram of
/// microseconds)`, as the monitor keeps them): samples per bin over 0 to the hop's 99.9th
/// percentile (µs, or ms from 2 ms up), the median as a green line, the 99th percentile as a
/// red one; the title gives p50, p99, max, the sample count and how many lie beyond the axis.
/// Writes a PNG of [`LATENCY_WIDTH`] × ([`LATENCY_ROW_HEIGHT`] × hops) pixels to `path`.
pub fn latency_histograms(
    path: &Path,
    hops: &[(&str, &Histogram<u64>)],
) -> Result<Plot, PlotError> {
    let size = (LATENCY_WIDTH, LATENCY_ROW_HEIGHT * hops.len().max(1) as u32);
    let c = Canvas::new(path, size)?;
    for (row, (name, h)) in hops.iter().enumerate() {
        let bins = LatencyBins::of(h);
        let p = latency_panel(row, &bins);
        let unit = bins.unit();
        let title = if bins.total == 0 {
            format!("{name}: no samples")
        } else {
            let beyond = if bins.beyond > 0 {
                format!(", {} beyond the axis", bins.beyond)
            } else {
                String::new()
            };
            format!(
                "{name}: p50 {} p99 {} max {} {unit}, {} samples{beyond}",
                bins.show(bins.p50_us),
                bins.show(bins.p99_us),
                bins.show(bins.max_us),
                bins.total
            )
        };
        let labels = Labels {
            title: &title,
            x: &format!("latency, {unit}"),
            y: "samples per bin",
        };
        p.axes(
            &c,
            &labels,
            &ticks(p.x.0, p.x.1, 10),
            &ticks(p.y.0, p.y.1, 4),
        )?;
        let w = p.x.1 / LATENCY_BINS as f64;
        for (i, &n) in bins.counts.iter().enumerate().filter(|(_, &n)| n > 0) {
            let x0 = p.px(i as f64 * w);
            let x1 = p.px((i + 1) as f64 * w) - 1;
            c.rect((x0, p.py(n as f64)), (x1.max(x0), p.bottom - 1), MAIN)?;
        }
        if bins.total > 0 {
            for (us, colour, tag) in [(bins.p50_us, GREEN, "p50"), (bins.p99_us, RED, "p99")] {
                let x = p.px(us / bins.unit_us);
                c.line(vec![(x, p.top + 1), (x, p.bottom - 1)], colour, 2)?;
                c.text(x + 4, p.top + 4, tag, 1, colour)?;
            }
        }
    }
    c.finish()
}

// ---------------------------------------------------------------------------------------------
// Detection by distance and view angle.

/// Size of the detection plot, pixels.
pub const DETECTION_SIZE: (u32, u32) = (1000, 720);
/// The headline recall target (`bench detect`: ≥ 99 %).
const RECALL_TARGET: f64 = 0.99;
/// The distance error target at 5 m (`bench detect`: ≤ 2 %), percent.
const DISTANCE_TARGET_PCT: f64 = 2.0;

/// The four panels of [`detection`]: recall by distance, distance error by distance (top);
/// recall by view angle, distance error by view angle (bottom).
fn detection_panels(
    by_distance: &[DistanceBucket],
    by_view_angle: &[ViewAngleBucket],
) -> [Panel; 4] {
    let (w, h) = (DETECTION_SIZE.0 as i32 / 2, DETECTION_SIZE.1 as i32 / 2);
    let cell = |col: i32, row: i32, n: usize, y_top: f64| Panel {
        left: col * w + 60,
        top: row * h + 52,
        right: col * w + w - 20,
        bottom: row * h + h - 52,
        x: (0.0, n.max(1) as f64),
        y: (0.0, y_top),
    };
    let err_top = |v: Vec<f64>| finite_max(v, DISTANCE_TARGET_PCT * 1.25) * 1.15;
    let d_err = by_distance.iter().map(|b| b.distance_err_pct_p95).collect();
    let a_err = by_view_angle
        .iter()
        .map(|b| b.distance_err_pct_p95)
        .collect();
    [
        cell(0, 0, by_distance.len(), 1.1),
        cell(1, 0, by_distance.len(), err_top(d_err)),
        cell(0, 1, by_view_angle.len(), 1.1),
        cell(1, 1, by_view_angle.len(), err_top(a_err)),
    ]
}

/// The band label of a view-angle bucket (its lower edge `deg`; the last holds everything
/// steeper).
fn band_label(deg: u32, last: bool) -> String {
    if last {
        format!("{deg}+")
    } else {
        format!("{deg}-{}", deg + 15)
    }
}

/// One bar per category: `values` (NaN: no bar, a dash), the value written above each bar
/// with `decimals`, and each category's plate count below its label.
fn bars(
    c: &Canvas,
    p: &Panel,
    values: &[f64],
    plates: &[u32],
    decimals: usize,
) -> Result<(), PlotError> {
    for (i, (&v, &n)) in values.iter().zip(plates).enumerate() {
        let centre = p.px(i as f64 + 0.5);
        c.text_centred(centre, p.bottom + 19, &format!("n={n}"), 1, MUTED)?;
        if !v.is_finite() {
            c.text_centred(centre, p.bottom - 12, "-", 1, MUTED)?;
            continue;
        }
        let (x0, x1) = (p.px(i as f64 + 0.18), p.px(i as f64 + 0.82));
        let top = p.py(v.min(p.y.1));
        c.rect((x0, top), (x1, p.bottom - 1), MAIN)?;
        let label = format!("{v:.decimals$}");
        let x = centre - font::width(&label, 1) / 2;
        c.text_boxed(x, top - 10, &label, 1, INK)?;
    }
    Ok(())
}

/// A dashed horizontal target line at `y`, labelled above the panel's right end.
fn target_line(c: &Canvas, p: &Panel, y: f64, label: &str) -> Result<(), PlotError> {
    if !p.holds_y(y) {
        return Ok(());
    }
    let py = p.py(y);
    c.dashed((p.left, py), (p.right, py), RED)?;
    // Named above the panel's top right corner, where no bar reaches.
    let x = p.right - font::width(label, 1);
    c.text(x, p.top - 13, label, 1, RED)?;
    c.dashed((x - 26, p.top - 10), (x - 6, p.top - 10), RED)
}

/// Draws `bench detect`'s recall and distance error p95 (percent) by distance (1–8 m; recall
/// within 60° of view angle) and by 15° band of view angle (all distances), as bars with the
/// value above and the plate count below; dashed red lines mark the recall target (0.99) and
/// the distance error target (2 % at 5 m). Writes a PNG of [`DETECTION_SIZE`] to `path`.
pub fn detection(
    path: &Path,
    by_distance: &[DistanceBucket],
    by_view_angle: &[ViewAngleBucket],
) -> Result<Plot, PlotError> {
    let c = Canvas::new(path, DETECTION_SIZE)?;
    let [rd, ed, ra, ea] = detection_panels(by_distance, by_view_angle);
    let dist_labels: Vec<String> = by_distance.iter().map(|b| format!("{} m", b.m)).collect();
    let n = by_view_angle.len();
    let angle_labels: Vec<String> = by_view_angle
        .iter()
        .enumerate()
        .map(|(i, b)| band_label(b.deg, i + 1 == n && b.deg >= 75))
        .collect();
    let d_plates: Vec<u32> = by_distance.iter().map(|b| b.plates).collect();
    let a_plates: Vec<u32> = by_view_angle.iter().map(|b| b.plates).collect();
    let panels = [
        (
            &rd,
            "recall by distance",
            "distance, m (plates within 60°)",
            "found / visible",
            &dist_labels,
        ),
        (
            &ed,
            "distance error by distance",
            "distance, m",
            "distance error p95, %",
            &dist_labels,
        ),
        (
            &ra,
            "recall by view angle",
            "view angle, ° (all distances)",
            "found / visible",
            &angle_labels,
        ),
        (
            &ea,
            "distance error by view angle",
            "view angle, °",
            "distance error p95, %",
            &angle_labels,
        ),
    ];
    for (p, title, x, y, cats) in panels {
        p.axes(
            &c,
            &Labels { title, x, y },
            &category_ticks(cats),
            &ticks(p.y.0, p.y.1, 5),
        )?;
    }
    bars(
        &c,
        &rd,
        &by_distance.iter().map(|b| b.recall).collect::<Vec<_>>(),
        &d_plates,
        2,
    )?;
    bars(
        &c,
        &ed,
        &by_distance
            .iter()
            .map(|b| b.distance_err_pct_p95)
            .collect::<Vec<_>>(),
        &d_plates,
        1,
    )?;
    bars(
        &c,
        &ra,
        &by_view_angle.iter().map(|b| b.recall).collect::<Vec<_>>(),
        &a_plates,
        2,
    )?;
    bars(
        &c,
        &ea,
        &by_view_angle
            .iter()
            .map(|b| b.distance_err_pct_p95)
            .collect::<Vec<_>>(),
        &a_plates,
        1,
    )?;
    target_line(&c, &rd, RECALL_TARGET, "target 0.99")?;
    target_line(&c, &ra, RECALL_TARGET, "target 0.99")?;
    target_line(&c, &ed, DISTANCE_TARGET_PCT, "target 2 % at 5 m")?;
    c.finish()
}

// ---------------------------------------------------------------------------------------------
// Hit rate per scenario.

/// One scenario's hit rates, as `bench aim` reports them.
#[derive(Debug, Clone, PartialEq)]
pub struct AimRates {
    /// The scenario's name.
    pub scenario: String,
    /// hawkeye's hit rate, hits / shots (0–1).
    pub hit_rate: f64,
    /// The aim-where-it-is-now baseline's hit rate (0–1).
    pub baseline_hit_rate: f64,
    /// The oracle's hit rate (0–1); `None` where it fired no shot.
    pub oracle_hit_rate: Option<f64>,
}

/// Height of the hit-rate plot, pixels (its width grows with the scenarios: [`aim_size`]).
pub const AIM_HEIGHT: u32 = 440;

/// Narrowest hit-rate plot, pixels.
const AIM_MIN_WIDTH: i32 = 620;

/// Width of one scenario's group of bars, pixels: its longest name, at least 150, and the
/// groups together at least as wide as the narrowest plot.
fn aim_group_width(rows: &[AimRates]) -> i32 {
    let longest = rows
        .iter()
        .map(|r| font::width(&r.scenario, 1))
        .max()
        .unwrap_or(0);
    (longest + 24)
        .max(150)
        .max((AIM_MIN_WIDTH - 80) / rows.len().max(1) as i32)
}

/// Size of the hit-rate plot of `rows`, pixels.
pub fn aim_size(rows: &[AimRates]) -> (u32, u32) {
    let w = 80 + aim_group_width(rows) * rows.len().max(1) as i32;
    (w as u32, AIM_HEIGHT)
}

/// The panel of [`aim_hit_rates`]: scenario `i` spans `i..i + 1`, hit rate 0–1.1.
fn aim_panel(rows: &[AimRates]) -> Panel {
    Panel {
        left: 60,
        top: 78,
        right: 60 + aim_group_width(rows) * rows.len().max(1) as i32,
        bottom: AIM_HEIGHT as i32 - 48,
        x: (0.0, rows.len().max(1) as f64),
        y: (0.0, 1.1),
    }
}

/// Data range of bar `k` (0 hawkeye, 1 baseline, 2 oracle) of scenario `i`.
fn aim_bar(i: usize, k: usize) -> (f64, f64) {
    let x0 = i as f64 + 0.14 + k as f64 * 0.25;
    (x0, x0 + 0.22)
}

/// Draws `bench aim`'s hit rates per scenario: hawkeye (blue), the aim-where-it-is-now
/// baseline (orange) and the oracle (grey; absent where it fired no shot), each bar with its
/// value above. Writes a PNG of [`aim_size`] to `path`.
pub fn aim_hit_rates(path: &Path, rows: &[AimRates]) -> Result<Plot, PlotError> {
    let c = Canvas::new(path, aim_size(rows))?;
    let p = aim_panel(rows);
    let names: Vec<String> = rows.iter().map(|r| r.scenario.clone()).collect();
    let labels = Labels {
        title: "hit rate per scenario",
        x: "scenario",
        y: "hits / shots",
    };
    p.axes(&c, &labels, &category_ticks(&names), &ticks(0.0, 1.0, 5))?;
    let mut x = p.left;
    for (colour, name) in [
        (MAIN, "hawkeye"),
        (BASELINE, "baseline (aim where it is)"),
        (ORACLE, "oracle"),
    ] {
        c.rect((x, p.top - 58), (x + 9, p.top - 50), colour)?;
        c.text(x + 14, p.top - 58, name, 1, INK)?;
        x += 24 + font::width(name, 1);
    }
    for (i, r) in rows.iter().enumerate() {
        let values = [
            Some(r.hit_rate),
            Some(r.baseline_hit_rate),
            r.oracle_hit_rate,
        ];
        for (k, (v, colour)) in values.iter().zip([MAIN, BASELINE, ORACLE]).enumerate() {
            let Some(v) = v.filter(|v| v.is_finite()) else {
                continue;
            };
            let (x0, x1) = aim_bar(i, k);
            let top = p.py(v.clamp(0.0, 1.1));
            c.rect((p.px(x0), top), (p.px(x1), p.bottom - 1), colour)?;
            c.text_centred(p.px((x0 + x1) / 2.0), top - 10, &format!("{v:.2}"), 1, INK)?;
        }
    }
    c.finish()
}

// ---------------------------------------------------------------------------------------------
// The rune's speed.

/// The rune's measured angles and the predictor's fitted law over one stretch of frames, as
/// `bench rune` traces them for its plot. The vectors are parallel, one entry per frame the
/// detector found the rune in; speeds are unsigned, rad/s; NaN where a value is undefined.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RuneTrace {
    /// What was traced, e.g. "big-rune" (the scenario).
    pub scenario: String,
    /// "small" or "big".
    pub kind: String,
    /// Frame times, seconds since the trace began.
    pub t_s: Vec<f64>,
    /// Speed from the measured angles (a central difference over ±2 frames), rad/s.
    pub measured_speed_rad_s: Vec<f64>,
    /// Speed of the predictor's law at the end of the trace, rad/s (NaN: no fit).
    pub fitted_speed_rad_s: Vec<f64>,
    /// The arena's true speed, rad/s.
    pub true_speed_rad_s: Vec<f64>,
    /// Measured angle minus the fitted law's angle (its offset fitted to the measured ones),
    /// degrees (NaN: no fit).
    pub residual_deg: Vec<f64>,
    /// When the predictor first said it was ready to fire, seconds since the trace began.
    pub ready_s: Option<f64>,
    /// Fitted big-rune amplitude and angular frequency `(a, ω)`, rad/s.
    pub fit: Option<(f64, f64)>,
    /// The arena's true `(a, ω)`, rad/s (big rune).
    pub truth: Option<(f64, f64)>,
}

/// Size of the rune plot, pixels.
pub const RUNE_SIZE: (u32, u32) = (1000, 700);

/// The speed panel (top) and the residual panel (bottom) of [`rune_speed`].
fn rune_panels(trace: &RuneTrace) -> [Panel; 2] {
    let t_max = finite_max(trace.t_s.iter().copied(), 0.1);
    let speeds = trace
        .measured_speed_rad_s
        .iter()
        .chain(&trace.fitted_speed_rad_s)
        .chain(&trace.true_speed_rad_s)
        .copied();
    // Robust top: a measured speed across a missed frame can be wild.
    let s_top = finite_max(speeds.filter(|s| *s < 4.0), 1.2) * 1.12;
    let mut abs: Vec<f64> = trace
        .residual_deg
        .iter()
        .filter(|r| r.is_finite())
        .map(|r| r.abs())
        .collect();
    abs.sort_by(f64::total_cmp);
    let r99 = abs.get(abs.len() * 99 / 100).copied().unwrap_or(0.0);
    let r_top = (r99 * 1.5).max(0.1);
    let (l, r) = (70, RUNE_SIZE.0 as i32 - 20);
    [
        Panel {
            left: l,
            top: 80,
            right: r,
            bottom: 400,
            x: (0.0, t_max),
            y: (0.0, s_top),
        },
        Panel {
            left: l,
            top: 480,
            right: r,
            bottom: 650,
            x: (0.0, t_max),
            y: (-r_top, r_top),
        },
    ]
}

/// Draws `bench rune`'s trace: on top the speed from the measured angles (grey dots), the
/// predictor's fitted law (wide, blue) and the arena's truth (thin, green), rad/s over seconds, the moment
/// the predictor was first ready dashed; below the measured angles' residual from the fitted
/// law, degrees. Writes a PNG of [`RUNE_SIZE`] to `path`.
pub fn rune_speed(path: &Path, trace: &RuneTrace) -> Result<Plot, PlotError> {
    let c = Canvas::new(path, RUNE_SIZE)?;
    let [sp, rp] = rune_panels(trace);
    let params =
        |p: Option<(f64, f64)>| p.map_or("-".to_string(), |(a, w)| format!("a {a:.3}, ω {w:.3}"));
    let title = match trace.kind.as_str() {
        "big" => format!(
            "{} speed: fit {}; truth {}",
            trace.scenario,
            params(trace.fit),
            params(trace.truth)
        ),
        _ => format!("{} speed ({} rune)", trace.scenario, trace.kind),
    };
    sp.axes(
        &c,
        &Labels {
            title: &title,
            x: "time, s",
            y: "speed, rad/s",
        },
        &ticks(sp.x.0, sp.x.1, 10),
        &ticks(sp.y.0, sp.y.1, 5),
    )?;
    rp.axes(
        &c,
        &Labels {
            title: "measured angle - fitted law",
            x: "time, s",
            y: "residual, °",
        },
        &ticks(rp.x.0, rp.x.1, 10),
        &ticks(rp.y.0, rp.y.1, 4),
    )?;
    let dots = |p: &Panel, ys: &[f64], colour: RGBColor| -> Result<(), PlotError> {
        for (&t, &y) in trace.t_s.iter().zip(ys) {
            if p.holds_y(y) {
                c.dot(p.at(t, y), 1, colour)?;
            }
        }
        Ok(())
    };
    let curve = |ys: &[f64], colour: RGBColor, width: u32| -> Result<(), PlotError> {
        let mut run = Vec::new();
        for (&t, &y) in trace.t_s.iter().zip(ys) {
            if sp.holds_y(y) {
                run.push(sp.at(t, y));
            } else {
                c.line(std::mem::take(&mut run), colour, width)?;
            }
        }
        c.line(run, colour, width)
    };
    // Widest first, so that all three show where they agree.
    curve(&trace.fitted_speed_rad_s, MAIN, 3)?;
    curve(&trace.true_speed_rad_s, GREEN, 1)?;
    dots(&sp, &trace.measured_speed_rad_s, MUTED)?;
    let zero = rp.py(0.0);
    c.line(vec![(rp.left, zero), (rp.right, zero)], MUTED, 1)?;
    dots(&rp, &trace.residual_deg, MAIN)?;
    if let Some(t) = trace.ready_s {
        for p in [&sp, &rp] {
            let x = p.px(t);
            c.dashed((x, p.top), (x, p.bottom), RED)?;
        }
        c.text(sp.px(t) + 4, sp.top + 4, "ready", 1, RED)?;
    }
    let mut x = sp.left;
    for (colour, name) in [
        (MUTED, "from the measured angles"),
        (MAIN, "fitted law"),
        (GREEN, "truth"),
    ] {
        c.rect((x, sp.top - 58), (x + 9, sp.top - 50), colour)?;
        c.text(x + 14, sp.top - 58, name, 1, INK)?;
        x += 24 + font::width(name, 1);
    }
    c.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The colour at `(x, y)` of the PNG at `path`, which must be `size` pixels.
    fn pixel(path: &Path, size: (u32, u32), at: (i32, i32)) -> RGBColor {
        let img = image::open(path).expect("the PNG decodes").to_rgb8();
        assert_eq!(img.dimensions(), size);
        let p = img.get_pixel(at.0 as u32, at.1 as u32);
        RGBColor(p[0], p[1], p[2])
    }

    #[test]
    fn a_latency_histogram_is_drawn_per_hop_with_bars_where_the_samples_are() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("latency.png");
        let mut h = crate::hist::hist();
        for v in 900..=1100 {
            h.record(v).unwrap();
        }
        let empty = crate::hist::hist();
        let plot = latency_histograms(&path, &[("detector", &h), ("predictor", &empty)]).unwrap();
        assert_eq!(plot.size, (LATENCY_WIDTH, 2 * LATENCY_ROW_HEIGHT));
        let bins = LatencyBins::of(&h);
        assert_eq!(bins.total, 201);
        assert_eq!(bins.counts.iter().sum::<u64>() + bins.beyond, 201);
        assert_eq!(bins.unit(), "µs");
        let p = latency_panel(0, &bins);
        // Inside the bar at 950 µs, and nothing at 500 µs where no sample is.
        assert_eq!(pixel(&path, plot.size, (p.px(950.0), p.bottom - 3)), MAIN);
        assert_eq!(
            pixel(&path, plot.size, (p.px(500.0), p.bottom - 3)),
            BACKGROUND
        );
        // The empty hop's panel has its frame but no bar.
        let q = latency_panel(1, &LatencyBins::of(&empty));
        assert_eq!(
            pixel(&path, plot.size, (q.left, (q.top + q.bottom) / 2)),
            INK
        );
        assert_eq!(
            pixel(&path, plot.size, ((q.left + q.right) / 2, q.bottom - 3)),
            BACKGROUND
        );
    }

    #[test]
    fn latencies_from_two_milliseconds_up_are_shown_in_milliseconds() {
        let mut h = crate::hist::hist();
        for v in [3000, 4000, 5000] {
            h.record(v).unwrap();
        }
        let b = LatencyBins::of(&h);
        assert_eq!((b.unit(), b.show(4000.0).as_str()), ("ms", "4.00"));
    }

    fn distance(m: u32, recall: f64, err: f64) -> DistanceBucket {
        DistanceBucket {
            m,
            recall,
            plates: 10,
            distance_err_pct_p95: err,
            distance_bias_pct_p50: 0.0,
        }
    }

    fn band(deg: u32, recall: f64, err: f64) -> ViewAngleBucket {
        ViewAngleBucket {
            deg,
            plates: 10,
            recall,
            distance_err_pct_p95: err,
            yaw_err_deg_p95: 1.0,
            corner_rms_px: 0.3,
        }
    }

    #[test]
    fn detection_bars_stand_where_each_bucket_is_and_a_bucket_without_plates_has_none() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("detect.png");
        let by_d: Vec<_> = (1..=8)
            .map(|m| distance(m, 1.0 - f64::from(m) * 0.05, f64::from(m)))
            .collect();
        let mut by_a: Vec<_> = (0..6).map(|k| band(k * 15, 0.9, 1.5)).collect();
        by_a[5].recall = f64::NAN;
        by_a[5].distance_err_pct_p95 = f64::NAN;
        let plot = detection(&path, &by_d, &by_a).unwrap();
        assert_eq!(plot.size, DETECTION_SIZE);
        let [rd, ed, ra, ea] = detection_panels(&by_d, &by_a);
        for i in [0usize, 7] {
            let x = i as f64 + 0.5;
            assert_eq!(
                pixel(&path, plot.size, rd.at(x, by_d[i].recall / 2.0)),
                MAIN,
                "recall at {} m",
                i + 1
            );
            assert_eq!(
                pixel(
                    &path,
                    plot.size,
                    ed.at(x, by_d[i].distance_err_pct_p95 / 2.0)
                ),
                MAIN
            );
        }
        assert_eq!(pixel(&path, plot.size, ra.at(0.5, 0.45)), MAIN);
        // 8 % error at 8 m is inside its panel.
        assert!(ed.holds_y(8.0));
        assert_eq!(pixel(&path, plot.size, ra.at(5.5, 0.45)), BACKGROUND);
        assert_eq!(pixel(&path, plot.size, ea.at(5.5, 0.5)), BACKGROUND);
        assert_eq!(band_label(75, true), "75+");
        assert_eq!(band_label(15, false), "15-30");
    }

    #[test]
    fn hit_rates_are_grouped_per_scenario_and_a_missing_oracle_leaves_a_gap() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("aim.png");
        let rows = vec![
            AimRates {
                scenario: "spin-7".into(),
                hit_rate: 0.95,
                baseline_hit_rate: 0.25,
                oracle_hit_rate: Some(0.97),
            },
            AimRates {
                scenario: "big-rune".into(),
                hit_rate: 0.8,
                baseline_hit_rate: 0.1,
                oracle_hit_rate: None,
            },
        ];
        let plot = aim_hit_rates(&path, &rows).unwrap();
        assert_eq!(plot.size, aim_size(&rows));
        let p = aim_panel(&rows);
        let mid = |i, k| {
            let (a, b) = aim_bar(i, k);
            (a + b) / 2.0
        };
        assert_eq!(pixel(&path, plot.size, p.at(mid(0, 0), 0.4)), MAIN);
        assert_eq!(pixel(&path, plot.size, p.at(mid(0, 1), 0.1)), BASELINE);
        assert_eq!(pixel(&path, plot.size, p.at(mid(0, 2), 0.4)), ORACLE);
        assert_eq!(pixel(&path, plot.size, p.at(mid(1, 2), 0.5)), BACKGROUND);
        // The baseline's bar ends at its rate.
        assert_eq!(pixel(&path, plot.size, p.at(mid(0, 1), 0.5)), BACKGROUND);
        let wide: Vec<_> = (0..12)
            .map(|i| AimRates {
                scenario: format!("match-spin-strafe-{i}m"),
                ..rows[0].clone()
            })
            .collect();
        assert!(aim_size(&wide).0 > 12 * 150);
    }

    #[test]
    fn the_rune_plot_draws_the_fitted_curve_over_the_measured_speeds() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rune.png");
        let t: Vec<f64> = (0..500).map(|i| f64::from(i) * 0.01).collect();
        let speed: Vec<f64> = t.iter().map(|t| 0.9 * (1.9 * t).sin() + 1.19).collect();
        let trace = RuneTrace {
            scenario: "big-rune".into(),
            kind: "big".into(),
            measured_speed_rad_s: speed.iter().map(|s| s + 0.3).collect(),
            fitted_speed_rad_s: speed.clone(),
            true_speed_rad_s: speed.iter().map(|s| s - 0.3).collect(),
            residual_deg: t.iter().map(|t| 0.05 * (7.0 * t).sin()).collect(),
            t_s: t,
            ready_s: Some(1.2),
            fit: Some((0.9, 1.9)),
            truth: Some((0.9, 1.9)),
        };
        let plot = rune_speed(&path, &trace).unwrap();
        assert_eq!(plot.size, RUNE_SIZE);
        let [sp, rp] = rune_panels(&trace);
        // The fitted curve, the truth over it and the measured speeds over both.
        let x = 3.0;
        assert_eq!(pixel(&path, plot.size, sp.at(x, speed[300])), MAIN);
        assert_eq!(pixel(&path, plot.size, sp.at(x, speed[300] - 0.3)), GREEN);
        assert_eq!(pixel(&path, plot.size, sp.at(x, speed[300] + 0.3)), MUTED);
        // Residual dots lie around zero, none at the top of the residual panel.
        assert!(rp.holds_y(0.05) && !rp.holds_y(1.0));
        let empty = RuneTrace {
            scenario: "small-rune".into(),
            kind: "small".into(),
            ..RuneTrace::default()
        };
        rune_speed(&path, &empty).unwrap();
    }

    #[test]
    fn ticks_fall_on_round_values() {
        let t: Vec<String> = ticks(0.0, 1.0, 5).into_iter().map(|(_, s)| s).collect();
        assert_eq!(t, ["0.0", "0.2", "0.4", "0.6", "0.8", "1.0"]);
        let t: Vec<String> = ticks(-0.3, 0.3, 4).into_iter().map(|(_, s)| s).collect();
        assert_eq!(t, ["-0.2", "0.0", "0.2"]);
        assert!(ticks(1.0, 1.0, 5).is_empty());
    }

    #[test]
    fn a_plot_into_a_missing_folder_is_an_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("no/such/dir/latency.png");
        let err = latency_histograms(&path, &[("e2e", &crate::hist::hist())]).unwrap_err();
        assert!(err.to_string().contains("latency.png"), "{err}");
    }
}
