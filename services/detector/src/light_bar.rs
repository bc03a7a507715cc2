//! Light bars: the two glowing strips at the left and right edge of an armor plate.
//!
//! All coordinates are image pixels (x right, y down, origin at the centre of the top-left
//! pixel, i.e. OpenCV's convention). A bar is found as a bright blob of the enemy colour channel
//! whose shape is a long, near-vertical strip and whose pixels are clearly more of the enemy
//! colour than of the other team's colour (which rejects the white number sticker).

use hawkeye_shared::config::DetectorConfig;
use hawkeye_shared::messages::ArmorColor;
use opencv::core::{self, Mat, Point, Vector};
use opencv::imgproc;
use opencv::prelude::*;

/// Byte offset of the blue, red channel in a BGR8 pixel.
const BLUE: usize = 0;
const RED: usize = 2;

/// One light bar in the image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightBar {
    /// Upper end point of the bar's centre line (smaller y), pixels.
    pub top: [f32; 2],
    /// Lower end point of the bar's centre line (larger y), pixels.
    pub bottom: [f32; 2],
    /// Centre of the bar, pixels.
    pub center: [f32; 2],
    /// Distance from `top` to `bottom`, pixels (the core's extent along its axis, to a
    /// fraction of a pixel).
    pub length: f32,
    /// Extent across the bar, pixels.
    pub width: f32,
    /// Signed angle of the bar's axis from vertical, degrees; positive when the top leans to the
    /// right (towards +x).
    pub tilt_deg: f32,
    /// Colour of the bar's light.
    pub color: ArmorColor,
    /// Brightness of the bar's centre line in its colour's channel, grey level (the median
    /// over the blob's rows of each row's brightest pixel); 255 where not measured. A plate's
    /// own bars are alike in it; a number sticker lit by a hall's coloured light, which can
    /// pass the colour and shape tests, is far dimmer than the bars beside it.
    pub peak: u8,
}

impl LightBar {
    /// Builds a bar from its two end points (in any order) and its width, pixels.
    pub fn from_end_points(a: [f32; 2], b: [f32; 2], width: f32, color: ArmorColor) -> Self {
        let (top, bottom) = if a[1] <= b[1] { (a, b) } else { (b, a) };
        let dx = top[0] - bottom[0];
        let dy = bottom[1] - top[1];
        LightBar {
            top,
            bottom,
            center: [(top[0] + bottom[0]) * 0.5, (top[1] + bottom[1]) * 0.5],
            length: (dx * dx + dy * dy).sqrt(),
            width,
            tilt_deg: dx.atan2(dy).to_degrees(),
            color,
            peak: u8::MAX,
        }
    }
}

/// The light bars of one frame, as [`LightBarFinder::find`] returns them.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct LightBars {
    /// Bars of the enemy colour.
    pub bars: Vec<LightBar>,
    /// Pale bars: bar-shaped, clipped white, their colour named by neither them nor their rim;
    /// each may only partner a bar of `bars` ([`crate::armor::find_pairs`]).
    pub pale: Vec<LightBar>,
}

/// The image channel that carries a team's light (BGR8 byte offset).
pub fn channel_of(color: ArmorColor) -> usize {
    match color {
        ArmorColor::Red => RED,
        ArmorColor::Blue => BLUE,
    }
}

/// Finds light bars; owns the scratch images so that no frame-sized buffer is allocated per
/// frame once the first frame of a size has been seen.
pub struct LightBarFinder {
    channel: Mat,
    binary: Mat,
    contours: Vector<Vector<Point>>,
    spans: Vec<(i32, i32)>,
    /// The split plane of the blob being split ([`split_seed`]), zero elsewhere; frame-sized.
    plane: Vec<u8>,
}

impl Default for LightBarFinder {
    fn default() -> Self {
        Self::new()
    }
}

impl LightBarFinder {
    /// A finder with empty scratch images.
    pub fn new() -> Self {
        LightBarFinder {
            channel: Mat::default(),
            binary: Mat::default(),
            contours: Vector::new(),
            spans: Vec::new(),
            plane: Vec::new(),
        }
    }

    /// The enemy colour channel of the last frame (8-bit, one channel, frame size); the number
    /// classifier reads the sticker from it.
    pub fn enemy_channel(&self) -> &Mat {
        &self.channel
    }

    /// Finds the light bars of colour `enemy` in a BGR8 frame.
    ///
    /// `frame` is the frame as a Mat and `bytes`/`stride` the same pixels as bytes (row `y`
    /// starts at `y * stride`); the shape and colour tests read the bytes directly. `out` is
    /// cleared, then filled.
    ///
    /// Shape: the blob's pixels (set pixels of the thresholded channel inside the contour's
    /// row spans) are reduced to their centroid and covariance; the major axis is the bar's
    /// axis, and length and width are `sqrt(12 λ + 1)` of the two eigenvalues λ (the extent
    /// of a uniform strip of whole pixels with that variance). Unlike a bounding rectangle,
    /// this is not lengthened by the slanted ends of a bar seen at an angle.
    ///
    /// Exposure: `cfg.binary_threshold` only seeds the blobs (and their colour test). The
    /// shape is measured on the blob's core, its pixels of at least [`CORE_FRACTION`] of the
    /// bar's own peak, so that the halo a bright bar has at high exposure neither lengthens
    /// nor widens it; then each end is placed to a fraction of a pixel half way between the
    /// core and what lies beyond it on the brightness profile along the axis. The profile is
    /// read on the least bloomed channel that does not saturate along the bar ([`end_plane`]:
    /// a bright bar clips its own colour, whose clipped edge reads long at high exposure),
    /// unless that gives a much shorter bar than the enemy channel (a white hot spot in a
    /// coloured glow, as real bloom makes).
    ///
    /// Glow: a blob of the enemy colour refused for its shape is cut again at a higher level
    /// ([`split_blob`]), so that two bars joined by a coloured glow around them are found as
    /// two bars.
    ///
    /// Pale: a blob of a bar's shape that is clipped white and whose colour neither it nor its
    /// rim names (a bar whose lens fringes it red on one side and lavender on the other, over
    /// a background that leaves its falloff grey) goes to `out.pale`, not `out.bars`: it may
    /// only partner a bar of the enemy colour.
    pub fn find(
        &mut self,
        frame: &impl core::ToInputArray,
        bytes: &[u8],
        stride: usize,
        enemy: ArmorColor,
        cfg: &DetectorConfig,
        out: &mut LightBars,
    ) -> opencv::Result<()> {
        out.bars.clear();
        out.pale.clear();
        core::extract_channel(frame, &mut self.channel, channel_of(enemy) as i32)?;
        imgproc::threshold(
            &self.channel,
            &mut self.binary,
            f64::from(cfg.binary_threshold),
            255.0,
            imgproc::THRESH_BINARY,
        )?;
        imgproc::find_contours(
            &self.binary,
            &mut self.contours,
            imgproc::RETR_EXTERNAL,
            imgproc::CHAIN_APPROX_NONE,
            Point::new(0, 0),
        )?;
        let cols = self.binary.cols() as usize;
        let rows = self.binary.rows() as usize;
        if self.plane.len() != cols * rows {
            self.plane = vec![0; cols * rows];
        }
        let image = FrameBytes {
            bgr: bytes,
            stride,
            channel: self.channel.data_bytes()?,
            offset: channel_of(enemy),
            cols,
            rows,
        };
        let seed = Mask {
            data: self.binary.data_bytes()?,
            level: 1,
        };
        for contour in self.contours.iter() {
            // A contour of fewer points cannot enclose min_light_area_px of a plausible bar.
            if contour.len() < 4 {
                continue;
            }
            if imgproc::contour_area(&contour, false)? < cfg.min_light_area_px {
                continue;
            }
            row_spans(&contour, &mut self.spans);
            let blob = Blob {
                mask: seed,
                spans: &self.spans,
                depth: 0,
            };
            match blob_bar(&image, &blob, enemy, cfg) {
                Verdict::Bar(bar) => out.bars.push(bar),
                Verdict::Pale(bar) => out.pale.push(bar),
                Verdict::Shapeless => {
                    split_seed(&image, &blob, &mut self.plane, enemy, cfg, &mut out.bars)?
                }
                Verdict::Refused => {}
            }
        }
        Ok(())
    }
}

/// The pixels of one frame that the blob tests read.
struct FrameBytes<'a> {
    /// BGR8 frame, rows every `stride` bytes.
    bgr: &'a [u8],
    stride: usize,
    /// The enemy colour channel, one byte per pixel, rows `cols` bytes long.
    channel: &'a [u8],
    /// Byte offset of the enemy colour in a BGR8 pixel.
    offset: usize,
    cols: usize,
    rows: usize,
}

/// Which pixels belong to a blob: those of `data` (one byte per pixel, frame-sized) of at
/// least `level`, within the blob's row spans.
#[derive(Clone, Copy)]
struct Mask<'a> {
    data: &'a [u8],
    level: u8,
}

impl Mask<'_> {
    fn holds(&self, cols: usize, x: i32, y: i32) -> bool {
        x >= 0
            && y >= 0
            && (x as usize) < cols
            && self
                .data
                .get(y as usize * cols + x as usize)
                .is_some_and(|&m| m >= self.level)
    }
}

/// One blob: its pixels (`mask` within `spans`, see [`row_spans`]) and how many splits cut it
/// out of a seed blob of `binary_threshold` (0: the seed blob itself).
struct Blob<'a> {
    mask: Mask<'a>,
    spans: &'a [(i32, i32)],
    depth: u32,
}

/// What the colour and shape tests make of a blob.
enum Verdict {
    /// A light bar of the enemy colour.
    Bar(LightBar),
    /// The enemy colour, big enough to hold a bar, but not a bar's shape: worth splitting.
    Shapeless,
    /// A bar-shaped light clipped to white whose colour neither it nor its rim tells: the
    /// enemy's bar only if it pairs with one of the enemy's colour into a plate whose number
    /// is read ([`crate::armor::find_pairs`]).
    Pale(LightBar),
    /// Not the enemy's light.
    Refused,
}

/// A channel value at least this is clipped (white, in all three).
const PALE_WHITE: u8 = 240;
/// The fewest clipped-white pixels a pale bar has: a light the camera clips, not a sticker or
/// a reflection, which stay grey.
const PALE_MIN_WHITE_PX: f64 = 3.0;

/// How many times a blob refused for its shape is cut again at a higher level ([`split_blob`]).
const MAX_SPLIT_DEPTH: u32 = 3;
/// Each split cuts at this fraction of the way from the blob's dimmest to its brightest pixel.
const SPLIT_STEP: f32 = 0.5;
/// A blob is split only when its brightest pixel is at least this many grey levels above its
/// dimmest.
const MIN_SPLIT_RANGE: u8 = 24;

/// The light bar `blob` is, after the colour and shape tests.
fn blob_bar(
    image: &FrameBytes<'_>,
    blob: &Blob<'_>,
    enemy: ArmorColor,
    cfg: &DetectorConfig,
) -> Verdict {
    let (bgr, stride, channel, cols) = (image.bgr, image.stride, image.channel, image.cols);
    let mask = blob.mask;
    let Some(stats) = BlobStats::measure(bgr, stride, mask.data, mask.level, cols, blob.spans)
    else {
        return Verdict::Refused;
    };
    let floor = (f32::from(cfg.binary_threshold) * RIM_FLOOR_FRACTION) as u8;
    let rim = || rim_chroma(bgr, stride, mask, (cols, image.rows), blob.spans, floor);
    let [mx, my] = stats.mean;
    let pale = match bar_color(stats.color_difference, rim, cfg) {
        Some(color) if color == enemy => false,
        Some(_) => return Verdict::Refused,
        // Clipped white, at the top level (not a part of a split glow): perhaps a bar.
        None if blob.depth == 0 && stats.white >= PALE_MIN_WHITE_PX => true,
        None => {
            // White or grey: number sticker, reflections, white lights.
            tracing::trace!(
                "blob at ({mx:.0}, {my:.0}), {} px, depth {}: no colour (red − blue {:.1}, rim {:?})",
                stats.n,
                blob.depth,
                stats.color_difference,
                rim()
            );
            return Verdict::Refused;
        }
    };
    // Shape from the bar's core (pixels near its own peak), not from the halo the seed
    // threshold also took in; colour from the whole blob (a saturated core is nearly white,
    // its halo is not).
    let core = CoreLevels::measure(channel, cols, blob.spans, cfg.binary_threshold);
    let shape = core
        .and_then(|c| BlobStats::measure(bgr, stride, channel, c.core, cols, blob.spans))
        .unwrap_or(stats);
    let Some(mut bar) = shape.bar(enemy, cfg) else {
        tracing::trace!(
            "blob at ({mx:.0}, {my:.0}), {} px, depth {}: no bar's shape ({:?})",
            stats.n,
            blob.depth,
            shape.axes()
        );
        return if !pale && stats.n >= 2.0 * cfg.min_light_area_px {
            Verdict::Shapeless
        } else {
            Verdict::Refused
        };
    };
    if let Some(c) = core {
        let mut on_enemy = bar;
        refine_ends(&mut on_enemy, Plane::single(channel, cols), c.end);
        bar = match end_plane(bgr, stride, cols, &bar) {
            Some((plane, level)) => {
                let mut on_other = bar;
                refine_ends(&mut on_other, plane, level);
                if on_other.length >= MIN_OTHER_LENGTH * on_enemy.length {
                    on_other
                } else {
                    on_enemy
                }
            }
            None => on_enemy,
        };
        bar.peak = c.peak;
    }
    if pale {
        Verdict::Pale(bar)
    } else {
        Verdict::Bar(bar)
    }
}

/// The pixels of a blob, row by row: (x, y) of every pixel of its mask within its spans.
fn blob_pixels<'a>(blob: &'a Blob<'_>, cols: usize) -> impl Iterator<Item = (i32, i32)> + 'a {
    let (top, rows) = blob
        .spans
        .split_first()
        .map_or((0, &[][..]), |(t, r)| (t.0, r));
    rows.iter().enumerate().flat_map(move |(i, &(x0, x1))| {
        let y = top + i as i32;
        (x0.max(0)..=x1.min(cols as i32 - 1))
            .filter(move |&x| blob.mask.holds(cols, x, y))
            .map(move |x| (x, y))
    })
}

/// The split plane's value of a BGR8 pixel: the mean of the enemy colour (byte `offset`) and
/// green. A bar's core is white or nearly (bright in both); a coloured glow around it is
/// bright in the enemy colour only.
fn split_value(px: &[u8], offset: usize) -> u8 {
    (u16::from(px[offset]) + u16::from(px[1])).div_ceil(2) as u8
}

/// Splits a seed blob refused for its shape: writes its split plane ([`split_value`]) into
/// `plane` (frame-sized, all zero, and left so), then cuts it as [`split_blob`] says.
///
/// A coloured ambient glow (a hall lit in one team's colour, a robot's LED skirt, the bloom
/// around a plate seen from far) lifts the enemy channel above `binary_threshold` around and
/// between a plate's bars, up to saturation, so the seed threshold takes both bars and the
/// glow as one blob of no bar's shape. The bars are still the whitest parts of it.
fn split_seed(
    image: &FrameBytes<'_>,
    seed: &Blob<'_>,
    plane: &mut [u8],
    enemy: ArmorColor,
    cfg: &DetectorConfig,
    out: &mut Vec<LightBar>,
) -> opencv::Result<()> {
    let cols = image.cols;
    let pixels: Vec<(i32, i32)> = blob_pixels(seed, cols).collect();
    for &(x, y) in &pixels {
        let i = y as usize * image.stride + x as usize * 3;
        // Never 0, so that a dim pixel of the blob stays in it at level 1.
        plane[y as usize * cols + x as usize] =
            split_value(&image.bgr[i..i + 3], image.offset).max(1);
    }
    let whole = Blob {
        mask: Mask {
            data: plane,
            level: 1,
        },
        spans: seed.spans,
        depth: 0,
    };
    let result = split_blob(image, &whole, enemy, cfg, out);
    for &(x, y) in &pixels {
        plane[y as usize * cols + x as usize] = 0;
    }
    result
}

/// Cuts `blob` (whose mask is the split plane) half way between its dimmest and brightest
/// pixel and tests each part as a blob of its own; a part refused for its shape is cut again,
/// up to [`MAX_SPLIT_DEPTH`] times.
fn split_blob(
    image: &FrameBytes<'_>,
    blob: &Blob<'_>,
    enemy: ArmorColor,
    cfg: &DetectorConfig,
    out: &mut Vec<LightBar>,
) -> opencv::Result<()> {
    let cols = image.cols;
    let plane = blob.mask.data;
    let (mut x_min, mut x_max, mut lo, mut hi) = (i32::MAX, i32::MIN, u8::MAX, 0u8);
    for (x, y) in blob_pixels(blob, cols) {
        let v = plane[y as usize * cols + x as usize];
        (x_min, x_max, lo, hi) = (x_min.min(x), x_max.max(x), lo.min(v), hi.max(v));
    }
    if x_min > x_max || hi < lo.saturating_add(MIN_SPLIT_RANGE) {
        return Ok(());
    }
    let level = lo + (SPLIT_STEP * f32::from(hi - lo)).ceil() as u8;
    let top = blob.spans[0].0;
    let (w, h) = (x_max - x_min + 1, blob.spans.len() as i32 - 1);
    let mut cut = Mat::new_rows_cols_with_default(h, w, core::CV_8UC1, core::Scalar::all(0.0))?;
    let bytes = cut.data_bytes_mut()?;
    for (x, y) in blob_pixels(blob, cols) {
        if plane[y as usize * cols + x as usize] >= level {
            bytes[(y - top) as usize * w as usize + (x - x_min) as usize] = 255;
        }
    }
    let mut parts: Vector<Vector<Point>> = Vector::new();
    imgproc::find_contours(
        &cut,
        &mut parts,
        imgproc::RETR_EXTERNAL,
        imgproc::CHAIN_APPROX_NONE,
        Point::new(x_min, top),
    )?;
    let mut spans = Vec::new();
    for part in parts.iter() {
        if part.len() < 4 || imgproc::contour_area(&part, false)? < cfg.min_light_area_px {
            continue;
        }
        row_spans(&part, &mut spans);
        let piece = Blob {
            mask: Mask { data: plane, level },
            spans: &spans,
            depth: blob.depth + 1,
        };
        match blob_bar(image, &piece, enemy, cfg) {
            Verdict::Bar(bar) => out.push(bar),
            Verdict::Shapeless if piece.depth < MAX_SPLIT_DEPTH => {
                split_blob(image, &piece, enemy, cfg, out)?
            }
            _ => {}
        }
    }
    Ok(())
}

/// The colour of a blob whose mean (red − blue) over its pixels is `color_difference`
/// (0–255 units), or `None` for white or grey light.
///
/// A blob clearly red or blue over its pixels (`cfg.color_margin`) is that colour. A paler one
/// may be a bar whose core the camera clips to white (real industrial cameras at match exposure
/// clip red bars to white or magenta and blue ones to cyan, with only a thin coloured fringe);
/// its colour is then read on its rim ([`rim_chroma`], computed only here, for the pale blobs),
/// where the light falls off unclipped, and must reach `cfg.rim_color_margin`. A white light,
/// a number sticker or a reflection has a grey rim and stays refused.
fn bar_color(
    color_difference: f64,
    rim: impl FnOnce() -> Option<f64>,
    cfg: &DetectorConfig,
) -> Option<ArmorColor> {
    if color_difference >= cfg.color_margin {
        return Some(ArmorColor::Red);
    }
    if -color_difference >= cfg.color_margin {
        return Some(ArmorColor::Blue);
    }
    if cfg.rim_color_margin > 1.0 {
        return None;
    }
    let chroma = rim()?;
    if chroma >= cfg.rim_color_margin {
        Some(ArmorColor::Red)
    } else if -chroma >= cfg.rim_color_margin {
        Some(ArmorColor::Blue)
    } else {
        None
    }
}

/// How far beyond a blob its rim reaches, pixels (across each row, and above and below it). Three,
/// not the one or two pixels of a clipped bar's fringe: real lenses fringe a white core red on
/// one side and lavender on the other, and the bar's own colour is in the dimmer falloff beyond.
const RIM_PX: i32 = 3;
/// The first pixels beyond a blob that the rim skips: there a lens's lateral chromatic
/// aberration shows, as the colour whose image the seed threshold did not take spilling out of
/// the blob on one side (the other colour's spill lies inside the blob), so the ring right at
/// the blob reads the bar's opposite colour.
const RIM_SKIP_PX: i32 = 1;
/// Rim pixels darker than this fraction of the seed threshold in both the red and the blue
/// channel are background, not the bar's falloff (15 grey levels at the default threshold).
const RIM_FLOOR_FRACTION: f32 = 0.15;
/// The fewest rim pixels that name a colour.
const RIM_MIN_PIXELS: u32 = 6;

/// Chroma Σ(R − B) / Σ(R + B) of a blob's rim, in [−1, 1]: positive for a red fringe,
/// negative for a blue one, near 0 for grey. The rim is the pixels up to [`RIM_PX`] beyond each
/// end of every row span of the blob (and above its top and below its bottom span) that lie
/// outside the blob's `mask` (`rows` × `cols`) and reach `floor` in red or blue; `bgr` is
/// the BGR8 frame (row `stride` bytes). `None` when fewer than [`RIM_MIN_PIXELS`] qualify.
fn rim_chroma(
    bgr: &[u8],
    stride: usize,
    mask: Mask<'_>,
    (cols, rows): (usize, usize),
    spans: &[(i32, i32)],
    floor: u8,
) -> Option<f64> {
    let (&(top, _), row_spans) = spans.split_first()?;
    let (mut n, mut diff, mut sum) = (0u32, 0i64, 0i64);
    let mut take = |x: i32, y: i32| {
        if x < 0 || y < 0 || x as usize >= cols || y as usize >= rows {
            return;
        }
        let (x, y) = (x as usize, y as usize);
        if mask.data.get(y * cols + x).is_none_or(|&m| m >= mask.level) {
            return;
        }
        let Some(px) = bgr.get(y * stride + x * 3..y * stride + x * 3 + 3) else {
            return;
        };
        let (b, r) = (px[BLUE], px[RED]);
        if r.max(b) < floor {
            return;
        }
        n += 1;
        diff += i64::from(r) - i64::from(b);
        sum += i64::from(r) + i64::from(b);
    };
    for (i, &(x0, x1)) in row_spans.iter().enumerate() {
        if x0 > x1 {
            continue;
        }
        let y = top + i as i32;
        for k in 1 + RIM_SKIP_PX..=RIM_PX {
            take(x0 - k, y);
            take(x1 + k, y);
        }
    }
    let ends = [
        (row_spans.first(), top - 1, -1),
        (row_spans.last(), top + row_spans.len() as i32, 1),
    ];
    for (span, start, step) in ends {
        let Some(&(x0, x1)) = span else { continue };
        for k in RIM_SKIP_PX..RIM_PX {
            for x in x0..=x1 {
                take(x, start + step * k);
            }
        }
    }
    (n >= RIM_MIN_PIXELS && sum > 0).then(|| diff as f64 / sum as f64)
}

/// Fills `spans` with the row extents of a contour: `spans[0]` is (top row, row count), then
/// one (min x, max x) of the contour's points per row from the top. For the convex blobs a bar
/// makes, the blob is exactly the set pixels within these spans (neighbouring blobs that share
/// the bounding box are left out).
fn row_spans(contour: &Vector<Point>, spans: &mut Vec<(i32, i32)>) {
    spans.clear();
    let (mut top, mut bottom) = (i32::MAX, i32::MIN);
    for p in contour.iter() {
        top = top.min(p.y);
        bottom = bottom.max(p.y);
    }
    if top > bottom {
        return;
    }
    let rows = (bottom - top + 1) as usize;
    spans.push((top, rows as i32));
    spans.resize(rows + 1, (i32::MAX, i32::MIN));
    for p in contour.iter() {
        let s = &mut spans[(p.y - top) as usize + 1];
        s.0 = s.0.min(p.x);
        s.1 = s.1.max(p.x);
    }
}

/// A bar's core takes the pixels of at least this fraction of its peak brightness (but never
/// fewer than the seed threshold takes). The halo of a bright bar, which passes the fixed seed
/// threshold at high exposure, stays below it (the simulated halo is at most 0.7 of the core).
pub const CORE_FRACTION: f32 = 0.8;

/// Where along its axis a bar ends: the profile crosses this fraction of the bar's peak.
pub const END_FRACTION: f32 = 0.75;

/// Brightness levels of one blob's core, enemy-channel grey levels.
#[derive(Debug, Clone, Copy)]
struct CoreLevels {
    /// The bar's peak: the median of the blob's row maxima.
    peak: u8,
    /// Pixels of the core are at least this bright.
    core: u8,
    /// A bar ends where its centre-line profile falls below this.
    end: f32,
}

impl CoreLevels {
    /// The levels of the blob within `spans` of the one-channel image `channel` (row length
    /// `cols`): the peak is the median of the row maxima (the centre line's brightness, blurred
    /// or not, robust to a few bright noise pixels and to the halo rows beyond the ends).
    fn measure(channel: &[u8], cols: usize, spans: &[(i32, i32)], seed: u8) -> Option<Self> {
        let (&(top, _), rows) = spans.split_first()?;
        let mut maxima: Vec<u8> = Vec::with_capacity(rows.len());
        for (i, &(x0, x1)) in rows.iter().enumerate() {
            let y = i64::from(top) + i as i64;
            if x0 > x1 || x0 < 0 || y < 0 {
                continue;
            }
            let (a, b) = (
                y as usize * cols + x0 as usize,
                y as usize * cols + x1 as usize + 1,
            );
            if let Some(row) = channel.get(a..b) {
                maxima.push(row.iter().copied().max().unwrap_or(0));
            }
        }
        if maxima.is_empty() {
            return None;
        }
        let mid = maxima.len() / 2;
        let peak_level = *maxima.select_nth_unstable(mid).1;
        let peak = f32::from(peak_level);
        let core = (CORE_FRACTION * peak).round().clamp(f32::from(seed), 255.0) as u8;
        Some(CoreLevels {
            peak: peak_level,
            core,
            end: (END_FRACTION * peak).max(1.0),
        })
    }
}

/// One channel of an 8-bit image whose pixels may be interleaved (a plane of BGR8 bytes or a
/// one-channel image), for bilinear sampling.
#[derive(Debug, Clone, Copy)]
struct Plane<'a> {
    data: &'a [u8],
    /// Bytes per row.
    stride: usize,
    /// Bytes per pixel.
    step: usize,
    /// Byte offset of the channel in a pixel.
    offset: usize,
    cols: usize,
    rows: usize,
}

impl<'a> Plane<'a> {
    /// A one-channel image of rows `cols` bytes long.
    fn single(data: &'a [u8], cols: usize) -> Self {
        Plane {
            data,
            stride: cols,
            step: 1,
            offset: 0,
            cols,
            rows: data.len().checked_div(cols).unwrap_or(0),
        }
    }

    /// Channel `offset` of BGR8 bytes with rows every `stride` bytes, `cols` pixels wide.
    fn bgr(data: &'a [u8], stride: usize, cols: usize, offset: usize) -> Self {
        Plane {
            data,
            stride,
            step: 3,
            offset,
            cols,
            rows: data.len().checked_div(stride).unwrap_or(0),
        }
    }

    /// Bilinear sample at pixel position (`x`, `y`); `None` outside the image.
    fn sample(&self, x: f32, y: f32) -> Option<f32> {
        if !(x >= 0.0 && y >= 0.0) {
            return None;
        }
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        if x0 + 1 >= self.cols || y0 + 1 >= self.rows {
            return None;
        }
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        let at = |xx: usize, yy: usize| {
            f32::from(self.data[yy * self.stride + xx * self.step + self.offset])
        };
        let top = at(x0, y0) * (1.0 - fx) + at(x0 + 1, y0) * fx;
        let bottom = at(x0, y0 + 1) * (1.0 - fx) + at(x0 + 1, y0 + 1) * fx;
        Some(top * (1.0 - fy) + bottom * fy)
    }
}

/// The ends placed on an unclipped channel are kept when that bar is at least this fraction
/// of the bar placed on the enemy channel; a much shorter one is a small white hot spot inside
/// a coloured glow (real bloom), whose ends are not the bar's. Low enough to keep every real
/// plate with corners, high enough not to give back the arena's high-exposure length bias
/// (the sweep is in docs/decisions/bar-ends-and-bloom.md).
const MIN_OTHER_LENGTH: f32 = 0.8;
/// A channel at least this bright along a bar's centre line is taken as saturated there.
const SATURATED: f32 = 248.0;
/// Dimmest centre-line brightness of a channel the bar ends are placed on.
const MIN_END_PEAK: f32 = 60.0;

/// The channel a bar's ends are placed on, and its end level ([`END_FRACTION`] of its
/// centre-line peak): the dimmest channel of the BGR8 frame along the bar's centre line that is
/// still at least [`MIN_END_PEAK`] bright, does not saturate there and is flat along it
/// ([`flat_along`]). A bright bar clips its own colour's channel; a clipped profile reaches the
/// end level further out (the clipped core's edge is stretched), which lengthens the bar by
/// about a pixel at high exposure, while the unclipped channels still have the core's true
/// edge. Of those, the dimmest blooms least: bloom is light spilled past the strip's end in
/// proportion to how far a channel rises above the sensor's bloom floor, so a bright unclipped
/// red channel carries a tail a few pixels long past the end that its white core's green
/// channel does not, and would read the bar long. When every channel saturates (a white core)
/// or none is bright enough: the dimmest other channel that clips too (a white, blooming core:
/// its clipped extent is the shortest, the nearest to the strip's end), else `None` (the enemy
/// channel is used). What each choice measured: docs/decisions/bar-ends-and-bloom.md.
fn end_plane<'a>(
    bgr: &'a [u8],
    stride: usize,
    cols: usize,
    bar: &LightBar,
) -> Option<(Plane<'a>, f32)> {
    let (dx, dy) = (bar.top[0] - bar.bottom[0], bar.top[1] - bar.bottom[1]);
    let mut best: Option<(Plane<'a>, f32)> = None;
    // The dimmest other channel that clips too (a white, blooming core): its clipped extent
    // is the shortest, the nearest to the strip's end.
    let mut dimmest_clipped: Option<(Plane<'a>, f32)> = None;
    let enemy = channel_of(bar.color);
    for offset in 0..3 {
        let plane = Plane::bgr(bgr, stride, cols, offset);
        let mut v = [0f32; 5];
        for (k, t) in [-0.25f32, -0.125, 0.0, 0.125, 0.25].into_iter().enumerate() {
            v[k] = plane.sample(bar.center[0] + dx * t, bar.center[1] + dy * t)?;
        }
        v.sort_by(f32::total_cmp);
        let peak = v[2];
        if v[4] >= SATURATED && offset != enemy && dimmest_clipped.is_none_or(|(_, b)| peak < b) {
            dimmest_clipped = Some((plane, peak));
        }
        if v[4] >= SATURATED || peak < MIN_END_PEAK || !flat_along(&plane, bar) {
            continue;
        }
        if best.is_none_or(|(_, b)| peak < b) {
            best = Some((plane, peak));
        }
    }
    best.or(dimmest_clipped)
        .map(|(plane, peak)| (plane, END_FRACTION * peak))
}

/// Whether `plane` is flat along the bar's centre line between points near its ends (the
/// larger of [`END_FLAT_INSET_PX`] and [`END_FLAT_INSET`] of the length inside each): seven
/// samples spanning at most [`END_FLAT_SPREAD`] of their median. A channel that varies along
/// the bar is a colour gradient (a real bar's hotter, yellower middle), not a scaled copy of
/// the bar: its level crossings are not the bar's ends and fall inside it (a real bar's top
/// reads several pixels short on such a channel).
fn flat_along(plane: &Plane<'_>, bar: &LightBar) -> bool {
    let (dx, dy) = (bar.top[0] - bar.bottom[0], bar.top[1] - bar.bottom[1]);
    let len = dx.hypot(dy).max(1.0);
    let near_end = 0.5 - (END_FLAT_INSET_PX.max(END_FLAT_INSET * len) / len).min(0.25);
    let mut v = [0f32; 7];
    for (k, s) in v.iter_mut().enumerate() {
        let t = near_end * (k as f32 / 3.0 - 1.0);
        match plane.sample(bar.center[0] + dx * t, bar.center[1] + dy * t) {
            Some(x) => *s = x,
            None => return false,
        }
    }
    v.sort_by(f32::total_cmp);
    v[6] - v[0] <= END_FLAT_SPREAD * v[3]
}

/// See [`flat_along`], pixels.
const END_FLAT_INSET_PX: f32 = 2.0;
/// See [`flat_along`], fraction of the bar's length.
const END_FLAT_INSET: f32 = 0.15;
/// See [`flat_along`].
const END_FLAT_SPREAD: f32 = 0.3;

/// Farthest from the centre line the end profile is sampled (a quarter of the bar's width
/// either side, at most this), pixels.
const END_ACROSS_MAX_PX: f32 = 1.0;

/// Step of the end search along the bar axis, pixels.
const END_STEP_PX: f32 = 0.25;
/// Farthest the end search moves an end from its moment estimate, pixels.
const END_SEARCH_PX: f32 = 4.0;

/// Longest dip below the end level inside a bar that the end search steps over, pixels.
const END_GAP_PX: f32 = 1.5;
/// How far inside the first crossing the profile gives the core level of an end, pixels.
const END_INNER_PX: f32 = 1.5;
/// How far beyond the first crossing the profile gives the level outside an end, pixels. The
/// first crossing of the end level ([`END_FRACTION`] of the peak) lies inside a blurred edge;
/// closer to it the profile is still on the edge's lower shoulder, the half-way level falls
/// inside the strip and small, far or blurred bars read short. Further out, unread pairs of
/// tiny real bars start to pass as plates. Why 1.5: docs/decisions/bar-ends-and-bloom.md.
const END_OUTER_PX: f32 = 1.5;
/// Smallest core-to-outside step (grey levels) for which an end is placed at the step's
/// half-way level rather than at the first crossing.
const END_MIN_STEP: f32 = 8.0;

/// Moves both ends of `bar` to the edge of its core along the profile of its centre line in
/// `plane` (mean of three bilinear samples across the bar), to a fraction of a pixel (linear
/// interpolation between samples): half way between the levels just inside and just outside
/// the first crossing of `level` going outwards (the edge of a blurred step, whether a halo
/// or the background lies beyond), or at that crossing when the two differ too little. Dips of up to [`END_GAP_PX`]
/// below the level (a thin, tilted, aliased bar between its staircase steps) are stepped
/// over. An end whose profile does not start above `level` or does not cross it
/// within [`END_SEARCH_PX`] keeps its estimate.
fn refine_ends(bar: &mut LightBar, plane: Plane<'_>, level: f32) {
    let (dx, dy) = (bar.top[0] - bar.bottom[0], bar.top[1] - bar.bottom[1]);
    let len = dx.hypot(dy);
    if len < 2.0 {
        return;
    }
    let u = [dx / len, dy / len]; // towards the top end
    let v = [-u[1], u[0]];
    // Near the centre line: a bloomed blob is wider than the core whose ends are sought.
    let across = (0.25 * bar.width.max(1.0)).min(END_ACROSS_MAX_PX);
    let profile = |p: [f32; 2], dir: [f32; 2], t: f32| -> Option<f32> {
        let (cx, cy) = (p[0] + dir[0] * t, p[1] + dir[1] * t);
        let mut sum = 0.0;
        for s in [-across, 0.0, across] {
            sum += plane.sample(cx + v[0] * s, cy + v[1] * s)?;
        }
        Some(sum / 3.0)
    };
    let start = -(0.3 * len).min(END_SEARCH_PX);
    // Where the profile from `end` along `dir` falls below `level` for good (for more than
    // END_GAP_PX: an aliased thin bar dips between its steps), as an offset.
    let crossing = |end: [f32; 2], dir: [f32; 2], level: f32| -> Option<f32> {
        let mut t = start;
        let mut prev = profile(end, dir, t)?;
        if prev < level {
            return None;
        }
        let mut found = None;
        while t < END_SEARCH_PX {
            let next_t = t + END_STEP_PX;
            let next = profile(end, dir, next_t)?;
            if next < level && prev >= level {
                let f = (prev - level) / (prev - next);
                found = Some(t + f * END_STEP_PX);
            }
            if let Some(at) = found {
                if next_t - at > END_GAP_PX {
                    return found;
                }
                if next >= level {
                    found = None;
                }
            }
            (t, prev) = (next_t, next);
        }
        found
    };
    let find = |end: [f32; 2], dir: [f32; 2]| -> Option<[f32; 2]> {
        let c0 = crossing(end, dir, level)?;
        // Half way between the levels either side of that first crossing: the edge of the
        // core whether a halo (a plateau below the core) or the background lies beyond.
        let inner = profile(end, dir, (c0 - END_INNER_PX).max(start))?;
        let outer = profile(end, dir, c0 + END_OUTER_PX)?;
        let half_way = 0.5 * (inner + outer);
        let at = if inner - outer >= END_MIN_STEP {
            crossing(end, dir, half_way).unwrap_or(c0)
        } else {
            c0
        };
        Some([end[0] + dir[0] * at, end[1] + dir[1] * at])
    };
    let top = find(bar.top, u).unwrap_or(bar.top);
    let bottom = find(bar.bottom, [-u[0], -u[1]]).unwrap_or(bar.bottom);
    *bar = LightBar::from_end_points(top, bottom, bar.width, bar.color);
}

/// Pixel statistics of one blob.
#[derive(Clone, Copy)]
struct BlobStats {
    n: f64,
    mean: [f64; 2],
    /// Covariance xx, yy, xy, pixels².
    cov: [f64; 3],
    /// Mean (red − blue) over the blob, 0–255 units: positive for red light, negative for
    /// blue, near 0 for white.
    color_difference: f64,
    /// Pixels clipped white: all three channels at least [`PALE_WHITE`].
    white: f64,
}

impl BlobStats {
    /// Statistics of the pixels of `mask` (one byte per pixel, row length `cols`) of at least
    /// `level` within `spans` (see [`row_spans`]), reading colours from the BGR8 `bgr` (row
    /// `stride` bytes).
    fn measure(
        bgr: &[u8],
        stride: usize,
        binary: &[u8],
        level: u8,
        cols: usize,
        spans: &[(i32, i32)],
    ) -> Option<Self> {
        let (&(top, _), rows) = spans.split_first()?;
        let (mut n, mut sx, mut sy, mut sxx, mut syy, mut sxy, mut sd) =
            (0i64, 0i64, 0i64, 0i64, 0i64, 0i64, 0i64);
        let mut white = 0i64;
        for (i, &(x0, x1)) in rows.iter().enumerate() {
            let y = top as i64 + i as i64;
            if x0 > x1 || x0 < 0 || y < 0 {
                continue;
            }
            let (x0u, x1u, yu) = (x0 as usize, x1 as usize + 1, y as usize);
            let (Some(mask), Some(row)) = (
                binary.get(yu * cols + x0u..yu * cols + x1u),
                bgr.get(yu * stride + x0u * 3..yu * stride + x1u * 3),
            ) else {
                continue;
            };
            for (k, (m, px)) in mask.iter().zip(row.chunks_exact(3)).enumerate() {
                if *m >= level {
                    let x = x0 as i64 + k as i64;
                    n += 1;
                    sx += x;
                    sy += y;
                    sxx += x * x;
                    syy += y * y;
                    sxy += x * y;
                    sd += i64::from(px[RED]) - i64::from(px[BLUE]);
                    white += i64::from(px.iter().all(|&v| v >= PALE_WHITE));
                }
            }
        }
        if n < 2 {
            return None;
        }
        let nf = n as f64;
        let mean = [sx as f64 / nf, sy as f64 / nf];
        let cov = [
            sxx as f64 / nf - mean[0] * mean[0],
            syy as f64 / nf - mean[1] * mean[1],
            sxy as f64 / nf - mean[0] * mean[1],
        ];
        Some(BlobStats {
            n: nf,
            mean,
            cov,
            color_difference: sd as f64 / nf,
            white: white as f64,
        })
    }

    /// The bar this blob is, if its shape passes the ratio and tilt tests.
    /// The covariance's eigen-decomposition: the major and minor eigenvalues (pixels²) and the
    /// major axis's direction (not normalised).
    fn principal_axes(&self) -> (f64, f64, (f64, f64)) {
        let [a, b, c] = self.cov;
        let half_trace = 0.5 * (a + b);
        let disc = (0.25 * (a - b) * (a - b) + c * c).sqrt();
        let major = half_trace + disc;
        let minor = (half_trace - disc).max(0.0);
        // Major-axis direction: eigenvector of [[a, c], [c, b]] for `major`.
        let direction = if c.abs() > 1e-12 {
            (major - b, c)
        } else if a >= b {
            (1.0, 0.0)
        } else {
            (0.0, 1.0)
        };
        (major, minor, direction)
    }

    /// Length and width (pixels, see [`LightBarFinder::find`]) and the major axis's angle from
    /// vertical, degrees (for the trace of a refused blob).
    fn axes(&self) -> (f64, f64, f64) {
        let (major, minor, (dx, dy)) = self.principal_axes();
        (
            (12.0 * major + 1.0).sqrt(),
            (12.0 * minor + 1.0).sqrt(),
            dx.atan2(dy).to_degrees(),
        )
    }

    fn bar(&self, color: ArmorColor, cfg: &DetectorConfig) -> Option<LightBar> {
        let (major, minor, (dx, dy)) = self.principal_axes();
        let norm = dx.hypot(dy);
        if norm <= 0.0 || self.n < 2.0 {
            return None;
        }
        let length = (12.0 * major + 1.0).sqrt();
        let width = (12.0 * minor + 1.0).sqrt();
        let ratio = length / width;
        if ratio < cfg.light_ratio[0] || ratio > cfg.light_ratio[1] {
            return None;
        }
        let (mut ux, mut uy) = (dx / norm, dy / norm);
        if uy > 0.0 {
            (ux, uy) = (-ux, -uy); // point upwards (towards smaller y)
        }
        let h = 0.5 * length;
        let [mx, my] = self.mean;
        let bar = LightBar::from_end_points(
            [(mx + ux * h) as f32, (my + uy * h) as f32],
            [(mx - ux * h) as f32, (my - uy * h) as f32],
            width as f32,
            color,
        );
        if f64::from(bar.tilt_deg.abs()) > cfg.max_light_tilt_deg {
            return None;
        }
        Some(bar)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Scalar, CV_8UC3};

    fn frame_with(rects: &[(core::Rect, Scalar)]) -> Mat {
        let mut m = Mat::new_rows_cols_with_default(200, 300, CV_8UC3, Scalar::all(24.0)).unwrap();
        for (r, c) in rects {
            imgproc::rectangle(&mut m, *r, *c, -1, imgproc::LINE_8, 0).unwrap();
        }
        m
    }

    fn find(m: &Mat, enemy: ArmorColor) -> Vec<LightBar> {
        find_with_pale(m, enemy).0
    }

    /// The bars and the pale bars of `m`.
    fn find_with_pale(m: &Mat, enemy: ArmorColor) -> (Vec<LightBar>, Vec<LightBar>) {
        let mut f = LightBarFinder::new();
        let mut out = LightBars::default();
        let bytes = m.data_bytes().unwrap();
        f.find(m, bytes, 900, enemy, &DetectorConfig::default(), &mut out)
            .unwrap();
        (out.bars, out.pale)
    }

    /// A bar whose core (x 100..=105, y 50..=79) is `core` inside a 2-px rim of colour `rim`
    /// (BGR), found with `rim_color_margin` = `margin`.
    fn clipped_bar(core: Scalar, rim: Scalar, enemy: ArmorColor, margin: f64) -> Vec<LightBar> {
        let m = frame_with(&[
            (core::Rect::new(98, 48, 10, 34), rim),
            (core::Rect::new(100, 50, 6, 30), core),
        ]);
        let cfg = DetectorConfig {
            rim_color_margin: margin,
            ..DetectorConfig::default()
        };
        let mut f = LightBarFinder::new();
        let mut out = LightBars::default();
        let bytes = m.data_bytes().unwrap();
        f.find(&m, bytes, 900, enemy, &cfg, &mut out).unwrap();
        out.bars
    }

    const RED_CORE: Scalar = Scalar::new(150.0, 150.0, 255.0, 0.0);
    const WHITE: Scalar = Scalar::new(200.0, 200.0, 200.0, 0.0);

    /// A white-cored bar 20 rows high as a real lens renders it (columns from left to right,
    /// BGR; the values of a koala recording's red bar): a falloff `far` on the outside, the
    /// colour spilled by lateral chromatic aberration next to a white core, then the bar's
    /// colour again. `swap` exchanges red and blue everywhere (the same bar in blue).
    fn fringed_bar(far: [f64; 3], enemy: ArmorColor, swap: bool) -> Vec<LightBar> {
        let columns = [
            far,
            [15.0, 5.0, 30.0],
            [106.0, 58.0, 94.0],
            [255.0, 245.0, 250.0],
            [255.0, 245.0, 250.0],
            [255.0, 245.0, 250.0],
            [255.0, 245.0, 250.0],
            [175.0, 103.0, 103.0],
            [33.0, 13.0, 26.0],
            far,
        ];
        let mut m = Mat::new_rows_cols_with_default(200, 300, CV_8UC3, Scalar::all(4.0)).unwrap();
        for (i, c) in columns.iter().enumerate() {
            let c = if swap { [c[2], c[1], c[0]] } else { *c };
            let r = core::Rect::new(96 + i as i32, 50, 1, 20);
            let colour = Scalar::new(c[0], c[1], c[2], 0.0);
            imgproc::rectangle(&mut m, r, colour, -1, imgproc::LINE_8, 0).unwrap();
        }
        find(&m, enemy)
    }

    #[test]
    fn a_white_bar_fringed_by_chromatic_aberration_is_known_by_the_colour_beyond_the_fringe() {
        // Over the ring right at the blob the lavender spill (and the red one inside the blob)
        // make the bar read nearly grey (chroma 0.09); beyond it the falloff is the bar's red.
        let red = [0.0, 2.0, 20.0];
        let bars = fringed_bar(red, ArmorColor::Red, false);
        assert_eq!(bars.len(), 1, "{bars:?}");
        assert_eq!(bars[0].color, ArmorColor::Red);
        assert!((bars[0].center[0] - 100.5).abs() < 1.0, "{bars:?}");
        // The same bar in blue is blue, and is no red bar.
        let blue = fringed_bar(red, ArmorColor::Blue, true);
        assert_eq!(blue.len(), 1, "{blue:?}");
        assert_eq!(blue[0].color, ArmorColor::Blue);
        assert!(fringed_bar(red, ArmorColor::Red, true).is_empty());
        // A white light with the same fringes but a grey falloff is no bar.
        assert!(fringed_bar([20.0, 20.0, 20.0], ArmorColor::Red, false).is_empty());
        assert!(fringed_bar([20.0, 20.0, 20.0], ArmorColor::Blue, true).is_empty());
    }

    #[test]
    fn two_bars_inside_a_saturated_glow_of_their_colour_are_split_apart() {
        // A hall lit blue: a glow 70 x 40 px that saturates the blue channel around and between
        // a plate's two white-cored bars (x 110..=113 and 150..=153, y 60..=79). The seed
        // threshold takes all of it as one blob of no bar's shape.
        let glow = Scalar::new(255.0, 60.0, 10.0, 0.0);
        let core = Scalar::new(255.0, 255.0, 190.0, 0.0);
        let m = frame_with(&[
            (core::Rect::new(97, 50, 70, 40), glow),
            (core::Rect::new(110, 60, 4, 20), core),
            (core::Rect::new(150, 60, 4, 20), core),
        ]);
        let mut bars = find(&m, ArmorColor::Blue);
        bars.sort_by(|a, b| a.center[0].total_cmp(&b.center[0]));
        assert_eq!(bars.len(), 2, "{bars:?}");
        for (bar, x) in bars.iter().zip([111.5, 151.5]) {
            assert!((bar.center[0] - x).abs() < 0.5, "{bar:?}");
            assert!((bar.center[1] - 69.5).abs() < 0.5, "{bar:?}");
            assert!((bar.length - 20.0).abs() < 2.0, "{bar:?}");
            assert!(bar.width < 6.0, "{bar:?}");
            assert_eq!(bar.color, ArmorColor::Blue);
        }
        // Without the white cores the glow holds no bar, and none is made up.
        assert!(find(
            &frame_with(&[(core::Rect::new(97, 50, 70, 40), glow)]),
            ArmorColor::Blue
        )
        .is_empty());
        // A red team's bars in the same blue glow are not the blue team's.
        assert!(find(&m, ArmorColor::Red).is_empty());
    }

    #[test]
    fn a_red_strip_is_one_vertical_bar_with_its_end_points() {
        // Pixels x 100..=105, y 50..=79: 6 wide, 30 long.
        let m = frame_with(&[(core::Rect::new(100, 50, 6, 30), RED_CORE)]);
        let bars = find(&m, ArmorColor::Red);
        assert_eq!(bars.len(), 1, "{bars:?}");
        let b = bars[0];
        assert!((b.length - 30.0).abs() < 0.6, "{b:?}");
        assert!((b.width - 6.0).abs() < 0.6, "{b:?}");
        assert!(b.tilt_deg.abs() < 1.0, "{b:?}");
        assert!((b.top[1] - 49.5).abs() < 0.6 && (b.bottom[1] - 79.5).abs() < 0.6);
        assert!((b.center[0] - 102.5).abs() < 0.6);
        assert_eq!(b.color, ArmorColor::Red);
    }

    #[test]
    fn white_strips_and_wrong_colour_are_not_bars() {
        let m = frame_with(&[
            (core::Rect::new(100, 50, 6, 30), WHITE),
            (core::Rect::new(200, 50, 6, 30), RED_CORE),
        ]);
        assert!(find(&m, ArmorColor::Blue).is_empty());
        let bars = find(&m, ArmorColor::Red);
        assert_eq!(bars.len(), 1);
        assert!((bars[0].center[0] - 202.5).abs() < 0.6);
    }

    #[test]
    fn a_bar_clipped_white_that_no_rim_colours_is_pale_and_a_grey_stroke_is_nothing() {
        // Clipped white inside a grey falloff: no colour, but a light's shape and clipping.
        let clipped = Scalar::all(255.0);
        let m = frame_with(&[
            (core::Rect::new(98, 48, 10, 34), Scalar::all(90.0)),
            (core::Rect::new(100, 50, 6, 30), clipped),
            (core::Rect::new(200, 50, 6, 30), WHITE),
        ]);
        for enemy in [ArmorColor::Red, ArmorColor::Blue] {
            let (bars, pale) = find_with_pale(&m, enemy);
            assert!(bars.is_empty(), "{bars:?}");
            // The grey (200) stroke, a sticker's, is not clipped: not even pale.
            assert_eq!(pale.len(), 1, "{pale:?}");
            assert!((pale[0].center[0] - 102.5).abs() < 0.6, "{pale:?}");
            assert_eq!(pale[0].color, enemy);
        }
        // A clipped bar whose rim is red is a red bar, not a pale one.
        let m = frame_with(&[
            (
                core::Rect::new(98, 48, 10, 34),
                Scalar::new(0.0, 0.0, 120.0, 0.0),
            ),
            (core::Rect::new(100, 50, 6, 30), clipped),
        ]);
        let (bars, pale) = find_with_pale(&m, ArmorColor::Red);
        assert_eq!((bars.len(), pale.len()), (1, 0), "{bars:?} {pale:?}");
    }

    #[test]
    fn a_bar_clipped_to_white_is_known_by_the_colour_of_its_rim() {
        // The core is clipped near white (too pale for color_margin 40 either way); the
        // falloff around it, below the seed threshold, keeps the light's colour.
        let core = Scalar::new(245.0, 250.0, 255.0, 0.0);
        let red_rim = Scalar::new(20.0, 30.0, 90.0, 0.0);
        let blue_rim = Scalar::new(90.0, 40.0, 20.0, 0.0);
        let grey_rim = Scalar::new(80.0, 80.0, 80.0, 0.0);
        let red = clipped_bar(core, red_rim, ArmorColor::Red, 0.2);
        assert_eq!(red.len(), 1, "{red:?}");
        assert_eq!(red[0].color, ArmorColor::Red);
        assert!((red[0].length - 30.0).abs() < 1.0, "{red:?}");
        assert!(clipped_bar(core, red_rim, ArmorColor::Blue, 0.2).is_empty());
        let blue = clipped_bar(core, blue_rim, ArmorColor::Blue, 0.2);
        assert_eq!(blue.len(), 1, "{blue:?}");
        assert_eq!(blue[0].color, ArmorColor::Blue);
        // A white light with a grey surround stays refused; so does everything pale with the
        // rim test off.
        assert!(clipped_bar(core, grey_rim, ArmorColor::Red, 0.2).is_empty());
        assert!(clipped_bar(core, grey_rim, ArmorColor::Blue, 0.2).is_empty());
        assert!(clipped_bar(core, red_rim, ArmorColor::Red, 1.5).is_empty());
    }

    #[test]
    fn squares_lying_strips_and_specks_are_rejected() {
        let m = frame_with(&[
            (core::Rect::new(20, 20, 20, 20), RED_CORE),  // ratio 1
            (core::Rect::new(100, 100, 40, 6), RED_CORE), // horizontal
            (core::Rect::new(200, 150, 2, 3), RED_CORE),  // too small
        ]);
        assert!(find(&m, ArmorColor::Red).is_empty());
    }

    #[test]
    fn a_bright_halo_does_not_lengthen_or_widen_the_bar() {
        // A saturated core (x 100..=105, y 50..=79) in a halo that passes the seed threshold
        // (red 176, as a high exposure renders it) 4 px beyond each side and end.
        let halo = Scalar::new(32.0, 32.0, 176.0, 0.0);
        let core = Scalar::new(240.0, 240.0, 255.0, 0.0);
        let m = frame_with(&[
            (core::Rect::new(96, 46, 14, 38), halo),
            (core::Rect::new(100, 50, 6, 30), core),
        ]);
        let bars = find(&m, ArmorColor::Red);
        assert_eq!(bars.len(), 1, "{bars:?}");
        let b = bars[0];
        assert!((b.length - 30.0).abs() < 0.5, "{b:?}");
        assert!((b.width - 6.0).abs() < 1.0, "{b:?}");
        assert!(
            (b.top[1] - 49.5).abs() < 0.3 && (b.bottom[1] - 79.5).abs() < 0.3,
            "{b:?}"
        );
        assert_eq!(b.color, ArmorColor::Red);
    }

    #[test]
    fn bar_ends_are_found_to_a_fraction_of_a_pixel() {
        // Rows 50..=79 full, row 80 partly covered (its grey level is the covered fraction
        // of the way from the background to the core): the end moves with the fraction.
        let mut ends = Vec::new();
        for fraction in [0.25, 0.5, 0.75] {
            let mix = |core: f64| 24.0 + (core - 24.0) * fraction;
            let partial = Scalar::new(mix(150.0), mix(150.0), mix(255.0), 0.0);
            let m = frame_with(&[
                (core::Rect::new(100, 50, 6, 30), RED_CORE),
                (core::Rect::new(100, 80, 6, 1), partial),
            ]);
            let bars = find(&m, ArmorColor::Red);
            assert_eq!(bars.len(), 1, "{bars:?}");
            let b = bars[0];
            let want = 79.5 + fraction as f32;
            assert!((b.bottom[1] - want).abs() < 0.45, "{fraction}: {b:?}");
            assert!((b.top[1] - 49.5).abs() < 0.3, "{fraction}: {b:?}");
            ends.push(b.bottom[1]);
        }
        assert!(ends[0] < ends[1] && ends[1] < ends[2], "{ends:?}");
    }

    #[test]
    fn a_clipped_bar_is_measured_on_its_unclipped_channel() {
        // A bar over-exposed 1.6×: red clips at 255 in the core and in the rows its ends half
        // cover (49 and 80: the true ends are at y 49.0 and 80.0), the green channel does not.
        // A halo (red 176) beyond.
        let level = |f: f64| {
            let (r, g) = (408.0 * f + 176.0 * (1.0 - f), 240.0 * f + 32.0 * (1.0 - f));
            Scalar::new(g, g, r.min(255.0), 0.0)
        };
        let m = frame_with(&[
            (core::Rect::new(96, 44, 14, 42), level(0.0)),
            (core::Rect::new(100, 49, 6, 1), level(0.5)),
            (core::Rect::new(100, 50, 6, 30), level(1.0)),
            (core::Rect::new(100, 80, 6, 1), level(0.5)),
        ]);
        let bars = find(&m, ArmorColor::Red);
        assert_eq!(bars.len(), 1, "{bars:?}");
        let b = bars[0];
        // On the clipped red channel the ends read at y 48.5 / 80.5 (half a pixel each too
        // long); on green a little inside (the level beyond is sampled END_OUTER_PX past the
        // first crossing, still on the interpolated edge).
        assert!((b.top[1] - 49.0).abs() < 0.3, "{b:?}");
        assert!((b.bottom[1] - 80.0).abs() < 0.3, "{b:?}");
        assert!((b.length - 31.0).abs() < 0.5, "{b:?}");
    }

    #[test]
    fn a_channel_brighter_in_the_bar_middle_is_not_flat() {
        // One channel, 40 × 60 pixels, a vertical bar in columns 18..22 from row 10 to 50.
        let bar = LightBar::from_end_points([20.0, 10.0], [20.0, 50.0], 4.0, ArmorColor::Red);
        let image = |shade: &dyn Fn(f32) -> u8| -> Vec<u8> {
            (0..60)
                .flat_map(|y| (0..40).map(move |x| (x, y)))
                .map(|(x, y)| {
                    if (18..22).contains(&x) && (10..50).contains(&y) {
                        shade(y as f32)
                    } else {
                        20
                    }
                })
                .collect()
        };
        let uniform = image(&|_| 150);
        assert!(flat_along(&Plane::single(&uniform, 40), &bar));
        // A real bar's yellow middle: green 80 at the ends rising to 200 at the centre.
        let hump = image(&|y| (200.0 - 6.0 * (y - 30.0).abs()) as u8);
        assert!(!flat_along(&Plane::single(&hump, 40), &bar));
    }

    #[test]
    fn a_white_blooming_core_is_measured_on_its_least_bloomed_channel() {
        // A bar so bright that every channel clips in its core (rows 50..=79, the ends half
        // cover rows 49 and 80: true ends at y 49.0 and 80.0), and its red bloom, clipped too,
        // reaches 3 px beyond the ends. Green and blue clip only on the core.
        let m = frame_with(&[
            (
                core::Rect::new(98, 46, 10, 38),
                Scalar::new(60.0, 60.0, 255.0, 0.0),
            ),
            (
                core::Rect::new(100, 49, 6, 1),
                Scalar::new(158.0, 158.0, 255.0, 0.0),
            ),
            (
                core::Rect::new(100, 50, 6, 30),
                Scalar::new(255.0, 255.0, 255.0, 0.0),
            ),
            (
                core::Rect::new(100, 80, 6, 1),
                Scalar::new(158.0, 158.0, 255.0, 0.0),
            ),
        ]);
        let bars = find(&m, ArmorColor::Red);
        assert_eq!(bars.len(), 1, "{bars:?}");
        let b = bars[0];
        // On red the ends would read at the bloom's end, 3 px out on each side.
        assert!((b.top[1] - 49.0).abs() < 0.5, "{b:?}");
        assert!((b.bottom[1] - 80.0).abs() < 0.5, "{b:?}");
    }

    #[test]
    fn a_blurred_short_bar_keeps_its_length() {
        // A far bar (x 100..=102, y 50..=69: true ends at y 49.5 and 69.5) seen through a lens
        // blur of sigma 1.2 px: its ends soften over ~3 px. The half-way estimate still reads
        // a blurred end inside the strip; sampling the level outside 1 px past the first
        // crossing (on the edge's shoulder) put each end 0.69 px inside, 1.5 px puts it 0.41.
        let sharp = frame_with(&[(
            core::Rect::new(100, 50, 3, 20),
            Scalar::new(140.0, 140.0, 230.0, 0.0),
        )]);
        let mut m = Mat::default();
        imgproc::gaussian_blur(
            &sharp,
            &mut m,
            core::Size::new(0, 0),
            1.2,
            1.2,
            core::BORDER_REPLICATE,
        )
        .unwrap();
        let bars = find(&m, ArmorColor::Red);
        assert_eq!(bars.len(), 1, "{bars:?}");
        let b = bars[0];
        assert!((b.top[1] - 49.5).abs() < 0.45, "{b:?}");
        assert!((b.bottom[1] - 69.5).abs() < 0.45, "{b:?}");
    }

    #[test]
    fn an_unclipped_bar_is_measured_on_its_least_bloomed_channel() {
        // Low exposure: nothing clips. The core (rows 50..=79, pixel centres at integers: true
        // ends at y 49.5 and 79.5) is red 170 over green and blue 140; red's bloom falls off
        // past the ends (150 for 2 px, then 110 for 2 px), the other channels end sharply.
        // Red, the brightest channel, would put the ends 2 px out.
        let m = frame_with(&[
            (
                core::Rect::new(99, 46, 8, 38),
                Scalar::new(25.0, 25.0, 110.0, 0.0),
            ),
            (
                core::Rect::new(100, 48, 6, 34),
                Scalar::new(25.0, 25.0, 150.0, 0.0),
            ),
            (
                core::Rect::new(100, 50, 6, 30),
                Scalar::new(140.0, 140.0, 170.0, 0.0),
            ),
        ]);
        let bars = find(&m, ArmorColor::Red);
        assert_eq!(bars.len(), 1, "{bars:?}");
        let b = bars[0];
        assert!((b.top[1] - 49.5).abs() < 0.5, "{b:?}");
        assert!((b.bottom[1] - 79.5).abs() < 0.5, "{b:?}");
    }

    #[test]
    fn a_white_hot_spot_in_a_coloured_bar_does_not_shorten_it() {
        // Real bloom: a red bar (rows 50..=79) whose middle third is nearly white.
        let glow = Scalar::new(60.0, 60.0, 255.0, 0.0);
        let spot = Scalar::new(200.0, 200.0, 255.0, 0.0);
        let m = frame_with(&[
            (core::Rect::new(100, 50, 6, 30), glow),
            (core::Rect::new(101, 60, 4, 10), spot),
        ]);
        let bars = find(&m, ArmorColor::Red);
        assert_eq!(bars.len(), 1, "{bars:?}");
        assert!((bars[0].length - 30.0).abs() < 0.6, "{:?}", bars[0]);
    }

    #[test]
    fn tilt_sign_follows_the_top_end() {
        let b = LightBar::from_end_points([10.0, 0.0], [0.0, 10.0], 2.0, ArmorColor::Red);
        assert!((b.tilt_deg - 45.0).abs() < 1e-4, "{b:?}");
        assert_eq!(b.top, [10.0, 0.0]);
        let b = LightBar::from_end_points([0.0, 10.0], [10.0, 20.0], 2.0, ArmorColor::Red);
        assert!((b.tilt_deg + 45.0).abs() < 1e-4, "{b:?}");
    }
}
