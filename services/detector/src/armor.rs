//! Pairing light bars into armor-plate candidates.
//!
//! Two bars of the enemy colour form a plate when they are of similar length, their centres are
//! about one plate width apart (measured in bar lengths, which makes the test independent of the
//! distance), the line joining them is near horizontal and no other bar about as bright lies
//! between them (a much dimmer one is a lit sticker stroke, not a neighbour's bar). A
//! large plate seen at 50–60° yaw and a small one seen head-on look alike by that ratio: such a
//! pair becomes one candidate per size, and the number classifier (whose sticker warp depends on
//! the size) decides.
//! Coordinates are image pixels (x right, y down).

use crate::light_bar::LightBar;
use hawkeye_shared::config::DetectorConfig;
use hawkeye_shared::messages::{label, plate_size, ArmorColor};

/// A pair of light bars that passed the geometric tests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairCandidate {
    /// Index of the left bar (smaller x) in the bar list the pair was made from.
    pub left: usize,
    /// Index of the right bar in the bar list.
    pub right: usize,
    /// Plate size (see [`plate_size`]).
    pub size: u8,
    /// Light-bar end points in pixels in the order of `messages::Armor`: left top, left bottom,
    /// right bottom, right top.
    pub corners: [[f32; 2]; 4],
    /// Bar-centre distance over mean bar length (dimensionless).
    pub center_ratio: f32,
    /// Ranking cost; smaller is better. [`select_disjoint`] keeps the cheapest pairs first.
    pub cost: f32,
    /// Whether one bar is pale (clipped white, colour unknown; index `bars.len() + k` for the
    /// k-th pale bar): the pair stands only if its number is read.
    pub pale: bool,
    /// Plate label from the number classifier; `label::NONE` until classified or when rejected.
    pub label: u8,
    /// Classifier confidence in 0..=1; 0 until classified.
    pub confidence: f32,
}

/// Extra ranking cost of a pair with a pale bar, so that of a pair of two bars of the enemy
/// colour and a pale pair sharing a bar, alike in shape and number, the pale pair loses it.
pub const PALE_PENALTY: f32 = 1.5;

/// Appends to `out` (after clearing it) every pair of `bars` of colour `enemy` that passes the
/// pairing tests of `cfg`, as each plate size of `cfg.competition` the geometry allows; then
/// every pair of a bar of `bars` with a `pale` bar (flagged [`PairCandidate::pale`], the pale
/// bar indexed `bars.len() + k`). Two pale bars never pair, and a pale bar blocks (lies
/// inside) only the pairs with a pale bar.
pub fn find_pairs(
    bars: &[LightBar],
    pale: &[LightBar],
    enemy: ArmorColor,
    cfg: &DetectorConfig,
    out: &mut Vec<PairCandidate>,
) {
    out.clear();
    let n = bars.len();
    for i in 0..n {
        for j in (i + 1..n).chain(n..n + pale.len()) {
            let other = bar_at(bars, pale, j);
            if bars[i].color != enemy || other.color != enemy {
                continue;
            }
            let (l, r) = if bars[i].center[0] <= other.center[0] {
                (i, j)
            } else {
                (j, i)
            };
            for &size in cfg.competition.plate_sizes() {
                if let Some(c) = pair(l, r, size, (bars, pale), cfg) {
                    out.push(c);
                }
            }
        }
    }
}

/// Bar `k` of the index space of [`find_pairs`]: `bars`, then `pale`.
fn bar_at<'a>(bars: &'a [LightBar], pale: &'a [LightBar], k: usize) -> &'a LightBar {
    bars.get(k).unwrap_or_else(|| &pale[k - bars.len()])
}

/// The pair of bars `l` (left) and `r` (right), indexed as in [`find_pairs`], as a plate of
/// `size`, if the geometry allows that size and no other bar lies inside it ([`blocks`]).
fn pair(
    l: usize,
    r: usize,
    size: u8,
    (bars, pale): (&[LightBar], &[LightBar]),
    cfg: &DetectorConfig,
) -> Option<PairCandidate> {
    let (a, b) = (bar_at(bars, pale, l), bar_at(bars, pale, r));
    let corners = [a.top, a.bottom, b.bottom, b.top];
    let PairShape {
        center_ratio,
        length_ratio,
        angle_deg,
    } = plausible_plate(&corners, size, cfg)?;
    // A pale bar blocks only pairs that have one: a white light between two bars of the
    // enemy colour (a clipped sticker, glare) must not cost a plate.
    let pale_pair = l >= bars.len() || r >= bars.len();
    let blockers = bars.len() + if pale_pair { pale.len() } else { 0 };
    let blocked = bars
        .iter()
        .chain(pale)
        .take(blockers)
        .enumerate()
        .any(|(k, o)| {
            k != l && k != r && blocks(o, a, b) && inside_convex_quad(&corners, o.center)
        });
    if blocked {
        return None;
    }
    // Prefer tight pairs of equal bars that line up: the smaller centre ratio wins between
    // pairs sharing a bar (a plate's own bars are closer than bars of neighbouring plates).
    let cost = PairShape {
        center_ratio,
        length_ratio,
        angle_deg,
    }
    .cost()
        + if pale_pair { PALE_PENALTY } else { 0.0 };
    Some(PairCandidate {
        left: l,
        right: r,
        size,
        corners,
        center_ratio,
        cost,
        pale: pale_pair,
        label: label::NONE,
        confidence: 0.0,
    })
}

/// A bar inside a pair blocks it only when it is at least this fraction of the dimmer pair
/// bar's [`LightBar::peak`].
pub const BLOCKER_PEAK_FRACTION: f32 = 0.7;

/// Whether bar `inner`, lying between bars `a` and `b`, stops them from pairing: a bar as
/// bright as theirs (the bar of a neighbouring plate, which makes `a`–`b` a cross pair) does;
/// a much dimmer one ([`BLOCKER_PEAK_FRACTION`]) does not. That is what a number sticker lit
/// by a hall's coloured light looks like: a stroke of the enemy colour, bar-shaped (a "1"),
/// at half the brightness of the clipped bars beside it. A pair it does not block still
/// needs its number read to win over the pairs it competes with.
fn blocks(inner: &LightBar, a: &LightBar, b: &LightBar) -> bool {
    f32::from(inner.peak) >= BLOCKER_PEAK_FRACTION * f32::from(a.peak.min(b.peak))
}

/// The pairing measures of a plate's light bars.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairShape {
    /// Bar-centre distance over mean bar length.
    pub center_ratio: f32,
    /// Shorter over longer bar length.
    pub length_ratio: f32,
    /// Angle of the line joining the bar centres from horizontal, degrees.
    pub angle_deg: f32,
}

impl PairShape {
    /// Ranking cost of the shape (smaller is better): tight pairs of equal bars that line up.
    pub fn cost(&self) -> f32 {
        self.center_ratio + 2.0 * (1.0 - self.length_ratio) + self.angle_deg.to_radians()
    }
}

/// The shape of the plate whose light-bar end points are `corners` (left top, left bottom,
/// right bottom, right top, pixels) if it passes the pairing tests of `cfg` as a plate of
/// `size`: bars of similar length (`min_bar_length_ratio`), a centre distance in the size's
/// range of bar lengths (`small_center_ratio` / `large_center_ratio`, which bound how far the
/// plate is turned), a near-horizontal line between them (`max_pair_angle_deg`).
pub fn plausible_plate(
    corners: &[[f32; 2]; 4],
    size: u8,
    cfg: &DetectorConfig,
) -> Option<PairShape> {
    let len = |p: [f32; 2], q: [f32; 2]| (p[0] - q[0]).hypot(p[1] - q[1]);
    let mid = |p: [f32; 2], q: [f32; 2]| [(p[0] + q[0]) * 0.5, (p[1] + q[1]) * 0.5];
    let (la, lb) = (len(corners[0], corners[1]), len(corners[3], corners[2]));
    let (short, long) = if la <= lb { (la, lb) } else { (lb, la) };
    if long <= 0.0 {
        return None;
    }
    let length_ratio = short / long;
    if f64::from(length_ratio) < cfg.min_bar_length_ratio {
        return None;
    }
    let (ca, cb) = (mid(corners[0], corners[1]), mid(corners[3], corners[2]));
    let dx = cb[0] - ca[0];
    let dy = cb[1] - ca[1];
    let center_ratio = dx.hypot(dy) / (0.5 * (la + lb));
    let cr = f64::from(center_ratio);
    let range = if size == plate_size::LARGE {
        cfg.large_center_ratio
    } else {
        cfg.small_center_ratio
    };
    if !(cr >= range[0] && cr <= range[1]) {
        return None;
    }
    let angle_deg = dy.abs().atan2(dx.abs()).to_degrees();
    if f64::from(angle_deg) > cfg.max_pair_angle_deg {
        return None;
    }
    Some(PairShape {
        center_ratio,
        length_ratio,
        angle_deg,
    })
}

/// Whether `point` lies strictly inside the convex quadrilateral `quad` (vertices in order,
/// either winding), pixels.
pub fn inside_convex_quad(quad: &[[f32; 2]; 4], point: [f32; 2]) -> bool {
    let (q, p) = (quad, point);
    let mut sign = 0.0f32;
    for k in 0..4 {
        let a = q[k];
        let b = q[(k + 1) % 4];
        let cross = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
        if cross == 0.0 {
            return false;
        }
        if sign == 0.0 {
            sign = cross.signum();
        } else if cross.signum() != sign {
            return false;
        }
    }
    true
}

/// Sorts `cands` by cost and keeps the cheapest pairs that share no bar with a cheaper kept
/// pair (so of the two size readings of one pair, only the cheaper survives); `used` is scratch
/// (one flag per bar of the list the pairs index).
pub fn select_disjoint(cands: &mut Vec<PairCandidate>, used: &mut Vec<bool>) {
    cands.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    used.clear();
    let n = cands
        .iter()
        .map(|c| c.left.max(c.right) + 1)
        .max()
        .unwrap_or(0);
    used.resize(n, false);
    cands.retain(|c| {
        if used[c.left] || used[c.right] {
            false
        } else {
            used[c.left] = true;
            used[c.right] = true;
            true
        }
    });
}

/// A floor reflection lies at least this many of its plate's bar lengths below the plate.
pub const REFLECTION_MIN_DROP: f32 = 1.5;
/// … and at most this many (a plate 0.1–0.2 m above the floor, its 55 mm bars about 10 mm
/// shorter lit: the mirror image is 4–8 bar lengths lower, more seen from above).
pub const REFLECTION_MAX_DROP: f32 = 10.0;
/// A reflection's bars are each within this many bar lengths of the plate's in x (a floor
/// mirrors straight down; a roughly level camera keeps it so).
pub const REFLECTION_MAX_SHIFT: f32 = 0.6;

/// Drops from `cands` every pair whose number is not read that is the floor reflection of
/// another pair of `cands`: its left and right bars each straight below the other's
/// ([`REFLECTION_MAX_SHIFT`], [`REFLECTION_MIN_DROP`]–[`REFLECTION_MAX_DROP`] bar lengths of
/// the plate lower) and both dimmer than the plate's dimmer bar ([`LightBar::peak`]; a floor
/// reflects part of the light). Polished arena floors mirror a plate's bars into a pair that
/// passes every pairing test and has no sticker between. `bars` and `pale` are the lists the
/// pairs index (see [`find_pairs`]); a pair with an index past both (a keypoint detection's
/// own) is never taken for either.
pub fn drop_reflections(cands: &mut Vec<PairCandidate>, bars: &[LightBar], pale: &[LightBar]) {
    let n = bars.len() + pale.len();
    let known = |c: &PairCandidate| c.left < n && c.right < n;
    let peaks = |c: &PairCandidate| {
        let (a, b) = (bar_at(bars, pale, c.left), bar_at(bars, pale, c.right));
        (a.peak.min(b.peak), a.peak.max(b.peak))
    };
    let mid = |p: [f32; 2], q: [f32; 2]| [(p[0] + q[0]) * 0.5, (p[1] + q[1]) * 0.5];
    let below = |img: &PairCandidate, plate: &PairCandidate| {
        let (c, p) = (&img.corners, &plate.corners);
        let dist = |a: [f32; 2], b: [f32; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
        let len = 0.5 * (dist(p[0], p[1]) + dist(p[3], p[2]));
        [((c[0], c[1]), (p[0], p[1])), ((c[3], c[2]), (p[3], p[2]))]
            .iter()
            .all(|&((it, ib), (pt, pb))| {
                let (ci, cp) = (mid(it, ib), mid(pt, pb));
                let drop = ci[1] - cp[1];
                (ci[0] - cp[0]).abs() <= REFLECTION_MAX_SHIFT * len
                    && drop >= REFLECTION_MIN_DROP * len
                    && drop <= REFLECTION_MAX_DROP * len
            })
    };
    let reflection: Vec<bool> = cands
        .iter()
        .enumerate()
        .map(|(i, r)| {
            r.label == label::NONE
                && known(r)
                && cands
                    .iter()
                    .enumerate()
                    .any(|(j, p)| j != i && known(p) && peaks(r).1 < peaks(p).0 && below(r, p))
        })
        .collect();
    let mut flags = reflection.iter();
    cands.retain(|_| !flags.next().copied().unwrap_or(false));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bar(x: f32, y: f32, len: f32) -> LightBar {
        LightBar::from_end_points(
            [x, y - len / 2.0],
            [x, y + len / 2.0],
            len / 5.0,
            ArmorColor::Red,
        )
    }

    /// Pairs under size bands that overlap in [2.0, 2.7] only (the defaults overlap wider).
    fn pairs(bars: &[LightBar]) -> Vec<PairCandidate> {
        let cfg = DetectorConfig {
            small_center_ratio: [1.0, 2.7],
            large_center_ratio: [2.0, 5.6],
            ..DetectorConfig::default()
        };
        let mut out = Vec::new();
        find_pairs(bars, &[], ArmorColor::Red, &cfg, &mut out);
        out
    }

    #[test]
    fn two_bars_a_plate_apart_make_a_plate_with_ordered_corners() {
        // Ratio 1.8: only a small plate (a large one would be seen beyond 60°).
        let bars = [bar(300.0, 100.0, 30.0), bar(246.0, 100.0, 30.0)];
        let p = pairs(&bars);
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].size, plate_size::SMALL);
        assert_eq!((p[0].left, p[0].right), (1, 0));
        assert_eq!(
            p[0].corners,
            [[246.0, 85.0], [246.0, 115.0], [300.0, 115.0], [300.0, 85.0]]
        );
        // Ratio 4: only large.
        let p = pairs(&[bar(100.0, 100.0, 30.0), bar(220.0, 100.0, 30.0)]);
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].size, plate_size::LARGE);
        // Ratio 2.5: a small plate head-on or a large one at ~55°: one candidate per size.
        let p = pairs(&[bar(100.0, 100.0, 30.0), bar(175.0, 100.0, 30.0)]);
        let sizes: Vec<u8> = p.iter().map(|c| c.size).collect();
        assert_eq!(sizes, vec![plate_size::SMALL, plate_size::LARGE]);
    }

    #[test]
    fn ai_challenge_pairs_are_small_plates_only() {
        let cfg = DetectorConfig {
            competition: hawkeye_shared::config::Competition::AiChallenge,
            ..DetectorConfig::default()
        };
        let mut out = Vec::new();
        // Ratio 2.5 (both sizes under RMUC rules), then 4.5 (large only).
        find_pairs(
            &[bar(100.0, 100.0, 30.0), bar(175.0, 100.0, 30.0)],
            &[],
            ArmorColor::Red,
            &cfg,
            &mut out,
        );
        assert_eq!(
            out.iter().map(|c| c.size).collect::<Vec<_>>(),
            vec![plate_size::SMALL]
        );
        find_pairs(
            &[bar(100.0, 100.0, 30.0), bar(235.0, 100.0, 30.0)],
            &[],
            ArmorColor::Red,
            &cfg,
            &mut out,
        );
        assert!(out.is_empty());
    }

    #[test]
    fn unequal_steep_far_or_blocked_pairs_are_rejected() {
        assert!(pairs(&[bar(100.0, 100.0, 30.0), bar(175.0, 100.0, 15.0)]).is_empty());
        assert!(pairs(&[bar(100.0, 100.0, 30.0), bar(150.0, 160.0, 30.0)]).is_empty());
        assert!(pairs(&[bar(100.0, 100.0, 30.0), bar(400.0, 100.0, 30.0)]).is_empty());
        assert!(pairs(&[bar(100.0, 100.0, 30.0), bar(110.0, 100.0, 30.0)]).is_empty());
        // A bar between the two blocks the outer pair (ratio 4); the two inner pairs (ratio
        // 1.8, small only) remain.
        let p = pairs(&[
            bar(100.0, 100.0, 30.0),
            bar(154.0, 100.0, 30.0),
            bar(208.0, 100.0, 30.0),
        ]);
        assert_eq!(p.len(), 2, "{p:?}");
        assert!(p.iter().all(|c| c.size == plate_size::SMALL));
    }

    #[test]
    fn only_a_bar_about_as_bright_as_the_pair_blocks_it() {
        // Two clipped bars (ratio 2.4, both sizes) with a longer stroke between them at a
        // given brightness: a sticker's "1" lit by the hall at half their brightness, or a
        // neighbouring plate's bar at theirs.
        let with_inner = |peak: u8| {
            let mut inner = bar(136.0, 100.0, 40.0);
            inner.peak = peak;
            let p = pairs(&[bar(100.0, 100.0, 30.0), inner, bar(172.0, 100.0, 30.0)]);
            p.iter().any(|c| (c.left, c.right) == (0, 2))
        };
        assert!(
            with_inner(128),
            "a stroke at half the bars' peak blocks nothing"
        );
        assert!(with_inner(178), "just under the fraction");
        assert!(
            !with_inner(179),
            "at 0.7 of their peak it is a bar between them"
        );
        assert!(!with_inner(255));
        // The dimmer pair bar sets the level.
        let mut left = bar(100.0, 100.0, 30.0);
        left.peak = 150;
        let mut inner = bar(136.0, 100.0, 40.0);
        inner.peak = 128;
        let p = pairs(&[left, inner, bar(172.0, 100.0, 30.0)]);
        assert!(!p.iter().any(|c| (c.left, c.right) == (0, 2)), "{p:?}");
    }

    #[test]
    fn a_dimmer_unread_pair_straight_below_a_plate_is_its_reflection() {
        // A plate (bars 30 px, peak 255, centres at y 100) and a pair 200 px (6.7 bar lengths)
        // lower.
        let cands = |lower_peak: u8, lower_x: f32, drop: f32, label: u8| {
            let mut bars = vec![bar(100.0, 100.0, 30.0), bar(172.0, 100.0, 30.0)];
            for x in [lower_x, lower_x + 72.0] {
                let mut b = bar(x, 100.0 + drop, 34.0);
                b.peak = lower_peak;
                bars.push(b);
            }
            let mut out = pairs(&bars);
            let mut used = Vec::new();
            select_disjoint(&mut out, &mut used);
            assert_eq!(out.len(), 2, "{out:?}");
            for c in &mut out {
                c.label = if c.left >= 2 { label } else { 3 };
            }
            drop_reflections(&mut out, &bars, &[]);
            out.iter()
                .map(|c| (c.left.min(c.right), c.label))
                .collect::<Vec<_>>()
        };
        assert_eq!(cands(150, 100.0, 200.0, label::NONE), vec![(0, 3)]);
        assert_eq!(
            cands(150, 112.0, 200.0, label::NONE),
            vec![(0, 3)],
            "12 px aside"
        );
        // Kept: as bright as the plate, read, beside it, too close or too far below.
        assert_eq!(cands(255, 100.0, 200.0, label::NONE).len(), 2);
        assert_eq!(cands(150, 100.0, 200.0, 4).len(), 2);
        assert_eq!(cands(150, 125.0, 200.0, label::NONE).len(), 2);
        assert_eq!(cands(150, 100.0, 40.0, label::NONE).len(), 2);
        assert_eq!(cands(150, 100.0, 320.0, label::NONE).len(), 2);
        // Above the plate it is no reflection.
        assert_eq!(cands(150, 100.0, -200.0, label::NONE).len(), 2);
    }

    #[test]
    fn shared_bars_go_to_the_tighter_pair() {
        // Plate A: 100/160, plate B: 262/322 (ratio 2, small or large); the gap pair 160/262
        // (ratio 3.4, large only) is looser than either.
        let bars = [
            bar(100.0, 100.0, 30.0),
            bar(160.0, 100.0, 30.0),
            bar(262.0, 100.0, 30.0),
            bar(322.0, 100.0, 30.0),
        ];
        let mut p = pairs(&bars);
        assert_eq!(p.len(), 5, "{p:?}");
        let mut used = Vec::new();
        select_disjoint(&mut p, &mut used);
        let mut kept: Vec<_> = p.iter().map(|c| (c.left, c.right)).collect();
        kept.sort();
        assert_eq!(kept, vec![(0, 1), (2, 3)]);
    }

    #[test]
    fn a_pale_bar_partners_a_bar_but_never_another_pale_one_and_loses_a_shared_bar() {
        let cfg = DetectorConfig {
            small_center_ratio: [1.0, 2.7],
            large_center_ratio: [2.0, 5.6],
            ..DetectorConfig::default()
        };
        let mut out = Vec::new();
        // Bar 0 at x 100; pale bars at 154 (index 1) and 208 (index 2).
        let pale = [bar(154.0, 100.0, 30.0), bar(208.0, 100.0, 30.0)];
        find_pairs(
            &[bar(100.0, 100.0, 30.0)],
            &pale,
            ArmorColor::Red,
            &cfg,
            &mut out,
        );
        // 100/154 (ratio 1.8) is a pale pair; 100/208 is blocked by the pale bar inside it;
        // the two pale bars do not pair.
        assert_eq!(out.len(), 1, "{out:?}");
        assert_eq!((out[0].left, out[0].right, out[0].pale), (0, 1, true));
        // A pale bar lies inside a pair of two bars without blocking it.
        let bars = [bar(100.0, 100.0, 30.0), bar(208.0, 100.0, 30.0)];
        find_pairs(&bars, &pale[..1], ArmorColor::Red, &cfg, &mut out);
        assert!(
            out.iter()
                .any(|c| (c.left, c.right, c.pale) == (0, 1, false)),
            "{out:?}"
        );
        // Of a pair of two bars and a pale pair of the same shape sharing a bar, the pale one
        // loses it (and the pale pair across the bar between is blocked).
        let bars = [bar(100.0, 100.0, 30.0), bar(154.0, 100.0, 30.0)];
        find_pairs(&bars, &pale[1..], ArmorColor::Red, &cfg, &mut out);
        assert_eq!(out.len(), 2, "{out:?}");
        let mut used = Vec::new();
        select_disjoint(&mut out, &mut used);
        assert_eq!(out.len(), 1, "{out:?}");
        assert_eq!((out[0].left, out[0].right, out[0].pale), (0, 1, false));
    }

    #[test]
    fn quad_containment_is_strict_and_winding_independent() {
        let q = [[0.0, 0.0], [0.0, 10.0], [10.0, 10.0], [10.0, 0.0]];
        assert!(inside_convex_quad(&q, [5.0, 5.0]));
        assert!(!inside_convex_quad(&q, [15.0, 5.0]));
        assert!(!inside_convex_quad(&q, [0.0, 5.0]));
        let mut r = q;
        r.reverse();
        assert!(inside_convex_quad(&r, [5.0, 5.0]));
    }
}
