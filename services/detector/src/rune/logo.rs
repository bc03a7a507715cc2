//! Step 3 of the rune pipeline, the logo: a blob lit in our colour, of the logo's size (0.08 m
//! square, or the R glyph inside it, scaled by the ring), 0.7 m from the ring (its pixel distance
//! predicted from the ring's ellipse in that direction), with the active arm's chevrons lit on
//! part, not all, of the line between them ([`find_logo`]). The logo's centre is the centre of
//! its box, refined to the sub-pixel crossings of the channel's row and column maxima
//! ([`refine_logo`]: the glyph's box is centred on the logo, so this holds with or without its
//! glow square lit).

use super::mask::Img;
use super::rings::Ring;
use hawkeye_shared::rune::{LOGO_SIDE_M, TARGET_RADIUS_M};
use opencv::core;

/// Largest relative error of the logo's distance from the ring against the prediction.
const LOGO_DISTANCE_TOL: f64 = 0.12;

/// Lit fraction of the active arm's centre strip between logo and target, within which the
/// chevrons are accepted (nominally 0.4 lit; a hit strip is fully lit, an inactive one dark).
const CHEVRON_FILL: [f64; 2] = [0.12, 0.85];

/// A top-level blob of the mask (logo candidate): contour index and bounding box.
#[derive(Debug, Clone, Copy)]
pub(super) struct Blob {
    pub(super) contour: usize,
    pub(super) rect: core::Rect,
}

impl Blob {
    fn center(&self) -> [f64; 2] {
        [
            f64::from(self.rect.x) + f64::from(self.rect.width - 1) * 0.5,
            f64::from(self.rect.y) + f64::from(self.rect.height - 1) * 0.5,
        ]
    }
}

/// The logo for the active-target candidate `ring`: among `blobs`, one of the logo's size at the
/// predicted 0.7 m from the ring with the active arm's chevrons between them. Returns (score,
/// logo centre, logo side in pixels); the smaller the score, the better the distance fits.
pub(super) fn find_logo(
    img: &Img<'_>,
    ring: &Ring,
    blobs: &[Blob],
) -> Option<(f64, [f64; 2], f64)> {
    let t = ring.center;
    let sx = ring.scale_towards([1.0, 0.0]);
    let sy = ring.scale_towards([0.0, 1.0]);
    let mut best: Option<(f64, [f64; 2], f64)> = None;
    for b in blobs.iter().filter(|b| b.contour != ring.contour) {
        let q = b.center();
        let (dx, dy) = (q[0] - t[0], q[1] - t[1]);
        let dist = dx.hypot(dy);
        if dist < 1.0 {
            continue;
        }
        let u = [dx / dist, dy / dist];
        let expected = TARGET_RADIUS_M * ring.scale_towards(u);
        let ratio = dist / expected;
        if (ratio - 1.0).abs() > LOGO_DISTANCE_TOL {
            continue;
        }
        // The R glyph is 5/7 of the logo wide and as high; the glow square is the logo.
        let wr = f64::from(b.rect.width) / (LOGO_SIDE_M * sx);
        let hr = f64::from(b.rect.height) / (LOGO_SIDE_M * sy);
        if !(0.55..=1.45).contains(&hr) || !(0.45..=1.45).contains(&wr) {
            continue;
        }
        if own_fill(img, &b.rect) < 0.3 {
            continue; // not lit in the rune's colour (a light of another colour)
        }
        let fill = arm_fill(img, q, t, ring);
        if !(CHEVRON_FILL[0]..=CHEVRON_FILL[1]).contains(&fill) {
            continue;
        }
        let score = (ratio - 1.0).abs() + 0.05 * (hr - 1.0).abs();
        if best.is_none_or(|bb| score < bb.0) {
            best = Some((score, q, LOGO_SIDE_M * sx.max(sy)));
        }
    }
    best
}

/// Fraction of the pixels of `rect` lit in the rune's colour.
fn own_fill(img: &Img<'_>, rect: &core::Rect) -> f64 {
    let lit: usize = (rect.y..rect.y + rect.height)
        .map(|y| {
            (rect.x..rect.x + rect.width)
                .filter(|&x| img.lit([f64::from(x), f64::from(y)]))
                .count()
        })
        .sum();
    lit as f64 / f64::from((rect.width * rect.height).max(1))
}

/// Lit fraction of the strip between the logo `l` and the target `t` (0.14–0.52 m from the
/// logo, on the centre line and 2 cm either side).
fn arm_fill(img: &Img<'_>, l: [f64; 2], t: [f64; 2], ring: &Ring) -> f64 {
    let (dx, dy) = (t[0] - l[0], t[1] - l[1]);
    let len = dx.hypot(dy);
    let u = [dx / len, dy / len];
    let n = [-u[1], u[0]];
    let k = len / TARGET_RADIUS_M;
    let kp = ring.scale_towards(n);
    let (mut lit, mut total) = (0usize, 0usize);
    for i in 0..20 {
        let a = 0.14 + 0.02 * i as f64;
        for o in [-0.02, 0.0, 0.02] {
            let p = [
                l[0] + u[0] * a * k + n[0] * o * kp,
                l[1] + u[1] * a * k + n[1] * o * kp,
            ];
            total += 1;
            lit += img.lit(p) as usize;
        }
    }
    lit as f64 / total as f64
}

/// The logo centre near `coarse`: the centre of the box where the maxima of the own channel
/// over the columns and rows of a window of half side `half` (pixels) cross halfway between their
/// extremes, to sub-pixel precision. `None` when the window leaves the frame or is lit at its
/// edge.
pub(super) fn refine_logo(img: &Img<'_>, coarse: [f64; 2], half: f64) -> Option<[f64; 2]> {
    let x0 = (coarse[0] - half).floor();
    let x1 = (coarse[0] + half).ceil();
    let y0 = (coarse[1] - half).floor();
    let y1 = (coarse[1] + half).ceil();
    if x0 < 0.0 || y0 < 0.0 || x1 >= img.w as f64 || y1 >= img.h as f64 {
        return None;
    }
    let (x0, x1, y0, y1) = (x0 as usize, x1 as usize, y0 as usize, y1 as usize);
    let cols: Vec<f64> = (x0..=x1)
        .map(|x| f64::from((y0..=y1).map(|y| img.own(x, y)).max().unwrap_or(0)))
        .collect();
    let rows: Vec<f64> = (y0..=y1)
        .map(|y| f64::from((x0..=x1).map(|x| img.own(x, y)).max().unwrap_or(0)))
        .collect();
    let mid = |p: &[f64]| {
        let (lo, hi) = p
            .iter()
            .fold((f64::MAX, f64::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
        0.5 * (lo + hi)
    };
    let cx = profile_center(&cols, mid(&cols))?;
    let cy = profile_center(&rows, mid(&rows))?;
    Some([x0 as f64 + cx, y0 as f64 + cy])
}

/// Midpoint of the first rising and last falling crossing of `thr` in `p` (index units,
/// linear interpolation); `None` when `p` starts or ends at or above `thr` or never reaches it.
fn profile_center(p: &[f64], thr: f64) -> Option<f64> {
    let first = p.iter().position(|&v| v >= thr)?;
    let last = p.iter().rposition(|&v| v >= thr)?;
    if first == 0 || last + 1 >= p.len() {
        return None;
    }
    let lo = (first - 1) as f64 + (thr - p[first - 1]) / (p[first] - p[first - 1]);
    let hi = last as f64 + (p[last] - thr) / (p[last] - p[last + 1]);
    Some(0.5 * (lo + hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_centre_interpolates_both_edges() {
        // Rising from 0 to 200 between 1 and 2 (crossing 100 at 1.5), falling between 5 and 6
        // (crossing at 5.25): centre 3.375.
        let p = [0.0, 0.0, 200.0, 200.0, 200.0, 200.0, 50.0, 0.0];
        let c = profile_center(&p, 100.0).unwrap();
        assert!((c - 0.5 * (1.5 + 5.0 + 100.0 / 150.0)).abs() < 1e-12, "{c}");
        assert_eq!(profile_center(&[200.0, 0.0], 100.0), None);
        assert_eq!(profile_center(&[0.0, 0.0], 100.0), None);
    }
}
