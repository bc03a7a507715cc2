//! Step 2 of the rune pipeline, the rings: holes of the mask whose inside is dark (a hit
//! target lights its inner rings and bullseye, or all of it once its glow passes the
//! threshold), ringed by a thin lit band and dark again beyond 0.174 m. The hole is the ring's
//! inner edge (0.12 m); its points and those of the outer edge (0.15 m) move to the sub-pixel
//! crossing of the own channel halfway between the ring's level and the dark beside it, and
//! ellipses are fitted robustly ([`super::ellipse::fit_robust`]: an arc bent by something in
//! front of the ring is left out). Each such ring is a candidate for the active target
//! ([`Ring`]).

use super::ellipse::{fit_ellipse, fit_robust, median, unit, Ellipse};
use super::mask::Img;
use hawkeye_shared::rune::{TARGET_OUTER_M as RING_OUTER_M, TARGET_RING_INNER_M as RING_INNER_M};
use opencv::core::{Point, Point2f, Vector};
use std::f64::consts::TAU;

/// Fewest points of a hole contour worth fitting.
pub(super) const MIN_HOLE_POINTS: usize = 12;

/// Smallest semi-minor axis of a ring's inner ellipse, pixels.
const MIN_HOLE_SEMI_AXIS_PX: f64 = 3.0;

/// Smallest minor/major axis ratio of a ring (a target seen up to ~70° off its normal).
const MIN_AXIS_RATIO: f64 = 0.35;

/// Largest RMS distance of a ring edge's sub-pixel points from its ellipse, pixels (plus 1 %
/// of the semi-minor axis).
const MAX_EDGE_RMS_PX: f64 = 0.4;

/// Least own-channel contrast between a ring and its dark surroundings, grey levels.
const MIN_RING_CONTRAST: f64 = 40.0;

/// A target candidate: a lit ring with a dark interior.
#[derive(Debug, Clone, Copy)]
pub(super) struct Ring {
    /// Inner edge (0.12 m).
    pub(super) inner: Ellipse,
    /// Outer edge (0.15 m).
    pub(super) outer: Ellipse,
    /// Image of the target centre.
    pub(super) center: [f64; 2],
    /// Index of the ring's outer contour.
    pub(super) contour: usize,
}

impl Ring {
    /// Pixels per metre in the rune plane along the unit image vector `direction`, from the
    /// ring.
    pub(super) fn scale_towards(&self, direction: [f64; 2]) -> f64 {
        self.inner.radius_towards(direction) / RING_INNER_M
    }
}

/// The ring whose inner edge is the hole contour `hole` and whose outer edge is on the outer
/// contour `outer` (index `outer_idx`), if it is an active-target candidate: an ellipse ringed
/// by a thin lit band around a dark interior.
pub(super) fn ring_candidate(
    img: &Img<'_>,
    hole: &Vector<Point>,
    outer: &Vector<Point>,
    outer_idx: usize,
    fit: &mut Vector<Point2f>,
    refined: &mut Vec<[f64; 2]>,
) -> opencv::Result<Option<Ring>> {
    // Points next to an occluding light are left out (its own channel may cross too).
    let clear: Vec<[f64; 2]> = hole
        .iter()
        .filter(|p| !img.occluded_near(p.x, p.y))
        .map(|p| [f64::from(p.x), f64::from(p.y)])
        .collect();
    let n = clear.len();
    if n < MIN_HOLE_POINTS || (n as f64) < 0.4 * hole.len() as f64 {
        return Ok(None);
    }
    refined.clear();
    refined.extend_from_slice(&clear);
    let Some(plain) = fit_ellipse(refined, fit)? else {
        return Ok(None);
    };
    // A dark interior (of 25 samples, a hit target lights ~all: its inner rings and bullseye),
    // the centre dark too (not one of a hit target's inner rings, around its bullseye). Cheap,
    // and it rejects most holes, so it comes before the robust fit.
    let dark_inside = |e: &Ellipse| {
        let interior = std::iter::once(e.c)
            .chain((0..12).map(|i| e.scaled(0.46).point(i as f64 * TAU / 12.0)))
            .chain((0..12).map(|i| e.scaled(0.75).point(i as f64 * TAU / 12.0)))
            .filter(|p| img.lit(*p))
            .count();
        interior <= 8 && !img.lit_near(e.c)
    };
    if plain.minor() < MIN_HOLE_SEMI_AXIS_PX || !dark_inside(&plain) {
        return Ok(None);
    }
    let Some((coarse, _)) = fit_robust(refined, fit, (0.6 * n as f64).ceil() as usize)? else {
        return Ok(None);
    };
    refined.clear();
    refined.extend_from_slice(&clear);
    if coarse.minor() < MIN_HOLE_SEMI_AXIS_PX
        || coarse.minor() < MIN_AXIS_RATIO * coarse.major()
        || !dark_inside(&coarse)
    {
        return Ok(None);
    }
    // A thin lit ring around it (0.12–0.15 m; where not occluded), dark beyond (0.174 m) but
    // for the arm. (The hole contour runs on the ring's innermost pixels, a little outside
    // its inner edge.)
    let (lit, occluded) = img.fractions_on(&coarse.scaled(1.1), 36);
    if occluded > 0.5
        || lit < 0.85 * (1.0 - occluded)
        || img.fractions_on(&coarse.scaled(1.45), 36).0 > 0.4
    {
        return Ok(None);
    }
    // Edges to sub-pixel precision, where the own channel crosses halfway between the ring's
    // level and the dark inside (inner edge) or outside (outer edge) of it.
    let level = |k: f64, n: usize| median(&img.levels_on(&coarse.scaled(k), n));
    let (ring_level, inside, outside) = (level(1.1, 36), level(0.6, 24), level(1.45, 36));
    let contrast = ring_level - inside.max(outside);
    if contrast.is_nan() || contrast < MIN_RING_CONTRAST {
        return Ok(None);
    }
    let (thr_in, thr_out) = (0.5 * (ring_level + inside), 0.5 * (ring_level + outside));
    let n = refined.len();
    let mut kept = 0;
    for k in 0..n {
        if let Some(p) = img.refine_radial(refined[k], coarse.c, thr_in) {
            refined[kept] = p;
            kept += 1;
        }
    }
    refined.truncate(kept);
    if (kept as f64) < 0.8 * n as f64 {
        return Ok(None);
    }
    // The hole must be an ellipse (the R glyph's bowl, for one, is a rectangle) but for what
    // intrudes into it (a light of our colour in front of the ring).
    let Some((inner, rms)) = fit_robust(refined, fit, (0.6 * n as f64).ceil() as usize)? else {
        return Ok(None);
    };
    if inner.minor() < MIN_HOLE_SEMI_AXIS_PX
        || inner.minor() < MIN_AXIS_RATIO * inner.major()
        || rms > MAX_EDGE_RMS_PX + 0.01 * inner.minor()
    {
        return Ok(None);
    }
    // The outer edge: outer-contour points near the inner ellipse scaled to 0.15 m (leaving out
    // a chevron or anything else touching the ring).
    let expect = inner.scaled(RING_OUTER_M / RING_INNER_M);
    let tol = 1.5f64.max(0.06 * expect.minor());
    refined.clear();
    refined.extend(
        outer
            .iter()
            .filter(|p| !img.occluded_near(p.x, p.y))
            .filter_map(|p| img.refine_radial([f64::from(p.x), f64::from(p.y)], inner.c, thr_out))
            .filter(|p| {
                let r = expect.radius_towards(unit(p[0] - inner.c[0], p[1] - inner.c[1]));
                (expect.rho(*p) - 1.0).abs() * r <= tol
            }),
    );
    let fitted = if refined.len() as f64 >= 0.4 * outer.len() as f64 {
        fit_robust(refined, fit, MIN_HOLE_POINTS)?.and_then(|(o, rms)| {
            let off = (o.c[0] - inner.c[0]).hypot(o.c[1] - inner.c[1]);
            let ratio = (o.a * o.b / (inner.a * inner.b)).sqrt();
            let ok = rms <= MAX_EDGE_RMS_PX + 0.01 * o.minor()
                && off <= 1.0 + 0.05 * inner.minor()
                && (1.1..=1.45).contains(&ratio);
            ok.then_some(o)
        })
    } else {
        None
    };
    let (outer_e, center) = match fitted {
        Some(o) => (
            o,
            [(o.c[0] + inner.c[0]) * 0.5, (o.c[1] + inner.c[1]) * 0.5],
        ),
        None => (expect, inner.c),
    };
    Ok(Some(Ring {
        inner,
        outer: outer_e,
        center,
        contour: outer_idx,
    }))
}
