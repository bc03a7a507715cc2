//! Lens bloom, as the real armor frames show it (`../shared/data/armor_real`): a lit strip is
//! far brighter than the 255 it clips to, and the light above the sensor's bloom floor spills
//! a few pixels past its edges, so a bar's glow reaches beyond its ends and its middle (lit
//! from both sides) ends up hotter than its ends.
//!
//! The model: in each channel of a BGR8 frame, the light above [`FLOOR`] is spread at the two
//! scales of [`SCALES`] (three box passes each way, close to a Gaussian) and added back,
//! clipped at 255. Matched to the real `purdue_easy` bars (saturated red falls to the
//! background over about 4 px beyond a bar's end, with a short tail). Used by the arena's
//! renderer (`sim.optics.bloom`) and by the real-look scenes of `hawkeye bench detect` and
//! `hawkeye dataset`.

/// Brightness (per channel) above which light blooms, grey levels.
pub const FLOOR: u8 = 120;
/// The two spreads: (radius of each of three box passes, pixels; how much of the light above
/// [`FLOOR`] comes back). The gains exceed 1 because a lit strip is far brighter than the 255
/// it clips to.
pub const SCALES: [(usize, f32); 2] = [(2, 2.0), (5, 0.8)];
/// Reach of the widest spread, pixels: a box grown by this around the bright pixels holds
/// all of their bloom.
pub const REACH: usize = 16;

/// Scratch of the bloom passes, kept between frames (no allocation once warm).
#[derive(Debug, Default, Clone)]
pub struct Bloom {
    src: Vec<f32>,
    pass: Vec<f32>,
    tmp: Vec<f32>,
    glow: Vec<f32>,
    line: Vec<f32>,
}

impl Bloom {
    /// Blooms the light inside the box `[x0, y0, x1, y1)` (pixels, exclusive ends, clipped to
    /// the frame) of a BGR8 `frame` of `width` × `height` pixels with rows every `stride`
    /// bytes, into the same box, at `gain` × the calibrated strength (1 is the real frames'
    /// look). Light outside the box neither blooms nor receives bloom, so the box should reach
    /// [`REACH`] beyond the bright pixels.
    pub fn apply_bgr8(
        &mut self,
        frame: &mut [u8],
        width: usize,
        height: usize,
        stride: usize,
        bounds: [usize; 4],
        gain: f32,
    ) {
        let [x0, y0, x1, y1] = bounds;
        let (x1, y1) = (x1.min(width), y1.min(height));
        if x0 >= x1 || y0 >= y1 || gain <= 0.0 {
            return;
        }
        let (bw, bh) = (x1 - x0, y1 - y0);
        let n = bw * bh;
        for ch in 0..3 {
            self.src.clear();
            let mut any = false;
            for y in y0..y1 {
                let row = &frame[y * stride + x0 * 3..y * stride + x1 * 3];
                self.src.extend(row.chunks_exact(3).map(|px| {
                    let v = px[ch].saturating_sub(FLOOR);
                    any |= v > 0;
                    f32::from(v)
                }));
            }
            if !any {
                continue;
            }
            self.glow.clear();
            self.glow.resize(n, 0.0);
            self.tmp.resize(n, 0.0);
            for (radius, weight) in SCALES {
                self.pass.clear();
                self.pass.extend_from_slice(&self.src);
                for _ in 0..3 {
                    blur_rows(&self.pass, &mut self.tmp, bw, bh, radius, &mut self.line);
                    blur_columns(&self.tmp, &mut self.pass, bw, bh, radius, &mut self.line);
                }
                for (g, v) in self.glow.iter_mut().zip(&self.pass) {
                    *g += weight * v;
                }
            }
            for (k, glow) in self.glow.iter().enumerate() {
                let (x, y) = (x0 + k % bw, y0 + k / bw);
                let v = &mut frame[y * stride + x * 3 + ch];
                *v = (f32::from(*v) + gain * glow).round().min(255.0) as u8;
            }
        }
    }
}

/// Merges boxes `[x0, y0, x1, y1)` that overlap or touch into their bounding boxes until none
/// do (so bloom is added once per pixel); order of the result unspecified.
pub fn disjoint_boxes(boxes: &mut Vec<[usize; 4]>) {
    let touch = |a: &[usize; 4], b: &[usize; 4]| {
        a[0] <= b[2] && b[0] <= a[2] && a[1] <= b[3] && b[1] <= a[3]
    };
    let mut merged = true;
    while merged {
        merged = false;
        let mut i = 0;
        while i < boxes.len() {
            let mut j = i + 1;
            while j < boxes.len() {
                if touch(&boxes[i], &boxes[j]) {
                    let b = boxes.swap_remove(j);
                    let a = &mut boxes[i];
                    *a = [
                        a[0].min(b[0]),
                        a[1].min(b[1]),
                        a[2].max(b[2]),
                        a[3].max(b[3]),
                    ];
                    merged = true;
                } else {
                    j += 1;
                }
            }
            i += 1;
        }
    }
}

/// One box-blur pass of radius `r` along the rows of a `w` × `h` image (row-major), edges
/// clamped; `pad` is scratch.
fn blur_rows(src: &[f32], dst: &mut [f32], w: usize, h: usize, r: usize, pad: &mut Vec<f32>) {
    let norm = 1.0 / (2 * r + 1) as f32;
    for y in 0..h {
        let row = &src[y * w..(y + 1) * w];
        // The row with `r + 1` copies of its edge samples either side: the sliding sum below
        // then needs no clamping.
        pad.clear();
        pad.extend(std::iter::repeat_n(row[0], r + 1));
        pad.extend_from_slice(row);
        pad.extend(std::iter::repeat_n(row[w - 1], r + 1));
        let out = &mut dst[y * w..(y + 1) * w];
        // Sample k of the row is pad[k + r + 1].
        let mut acc: f32 = pad[1..2 * r + 2].iter().sum();
        for (k, o) in out.iter_mut().enumerate() {
            *o = acc * norm;
            acc += pad[k + 2 * r + 2] - pad[k + 1];
        }
    }
}

/// One box-blur pass of radius `r` down the columns of a `w` × `h` image (row-major), edges
/// clamped: every column slides at once, row by row (cache-friendly); `acc` is scratch.
fn blur_columns(src: &[f32], dst: &mut [f32], w: usize, h: usize, r: usize, acc: &mut Vec<f32>) {
    let norm = 1.0 / (2 * r + 1) as f32;
    let row = |y: isize| {
        let y = y.clamp(0, h as isize - 1) as usize;
        &src[y * w..(y + 1) * w]
    };
    acc.clear();
    acc.resize(w, 0.0);
    for k in -(r as isize)..=r as isize {
        for (a, v) in acc.iter_mut().zip(row(k)) {
            *a += v;
        }
    }
    for y in 0..h {
        for (o, a) in dst[y * w..(y + 1) * w].iter_mut().zip(acc.iter()) {
            *o = a * norm;
        }
        let (add, sub) = (
            row(y as isize + r as isize + 1),
            row(y as isize - r as isize),
        );
        for ((a, p), m) in acc.iter_mut().zip(add).zip(sub) {
            *a += p - m;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 100 × 80 BGR8 frame at grey 20 with a vertical red bar (x 48..52, y 20..60; red 255,
    /// green and blue 100) and a dim lamp (grey 110) at x 10..14, y 10..14.
    fn frame() -> Vec<u8> {
        let (w, h) = (100, 80);
        let mut f = vec![20u8; w * h * 3];
        for y in 20..60 {
            for x in 48..52 {
                f[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&[100, 100, 255]);
            }
        }
        for y in 10..14 {
            for x in 10..14 {
                f[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&[110, 110, 110]);
            }
        }
        f
    }

    #[test]
    fn bright_light_glows_past_its_edges_and_dim_light_does_not() {
        let mut f = frame();
        let before = f.clone();
        Bloom::default().apply_bgr8(&mut f, 100, 80, 300, [0, 0, 100, 80], 1.0);
        let red = |f: &[u8], x: usize, y: usize| f[(y * 100 + x) * 3 + 2];
        // Red glows beyond the bar's end (y 60) and sides, fading with distance...
        assert!(red(&f, 50, 62) > 40, "{}", red(&f, 50, 62));
        assert!(red(&f, 50, 62) > red(&f, 50, 66));
        assert!(red(&f, 55, 40) > 40);
        // ...and the bar's middle is lit from both sides: hotter than its ends (on green,
        // which does not clip there).
        let green = |x: usize, y: usize| f[(y * 100 + x) * 3 + 1];
        assert!(
            green(50, 40) >= green(50, 21),
            "{} {}",
            green(50, 40),
            green(50, 21)
        );
        // Green and blue (100) are under the floor: no green glow off the bar.
        assert_eq!(f[(62 * 100 + 50) * 3 + 1], before[(62 * 100 + 50) * 3 + 1]);
        // The dim lamp and the far background are untouched.
        assert_eq!(
            f[(12 * 100 + 12) * 3..(12 * 100 + 12) * 3 + 3],
            [110, 110, 110]
        );
        assert_eq!(red(&f, 50, 60 + REACH + 1), 20);
    }

    #[test]
    fn only_the_box_blooms_and_zero_gain_changes_nothing() {
        let mut f = frame();
        let before = f.clone();
        Bloom::default().apply_bgr8(&mut f, 100, 80, 300, [0, 0, 100, 80], 0.0);
        assert_eq!(f, before);
        // A box around the lamp only: the bar (outside) stays as it was.
        Bloom::default().apply_bgr8(&mut f, 100, 80, 300, [0, 0, 30, 30], 1.0);
        assert_eq!(f, before);
        // Boxes are clipped to the frame.
        Bloom::default().apply_bgr8(&mut f, 100, 80, 300, [40, 10, 500, 500], 1.0);
        assert_ne!(f, before);
    }

    #[test]
    fn overlapping_boxes_merge_into_disjoint_ones() {
        let mut b = vec![
            [0, 0, 10, 10],
            [50, 50, 60, 60],
            [8, 8, 20, 20],
            [19, 0, 30, 5],
        ];
        disjoint_boxes(&mut b);
        b.sort();
        assert_eq!(b, vec![[0, 0, 30, 20], [50, 50, 60, 60]]);
    }
}
