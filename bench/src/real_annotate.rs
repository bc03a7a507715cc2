//! Pictures of what the detector got wrong on real frames (`hawkeye bench detect
//! --real-misses DIR`): one PNG per missed plate, per plate found without its number read
//! (`unsure`, `misread`) and per false detection, a crop around it
//! enlarged so that a few-pixel bar can be seen, with the labelled place (green), the light
//! bars the detector found in the plate's colour (yellow) and its detections (magenta).
//!
//! Looking at them is how the causes of real misses were found: a coloured glow that joins a
//! plate's bars into one blob, a plate's bar paired with a light beside it.

use crate::real::{RealImage, RealPlate};
use anyhow::{Context, Result};
use hawkeye_detector::LightBar;
use hawkeye_shared::messages::Armor;
use std::path::{Path, PathBuf};

/// How much a crop is enlarged (each image pixel becomes a square this many pixels wide).
const SCALE: i64 = 6;
/// Crops are at least this many image pixels wide and high.
const MIN_CROP_PX: f32 = 48.0;

const GREEN: [u8; 3] = [0, 255, 0];
const YELLOW: [u8; 3] = [255, 255, 0];
const MAGENTA: [u8; 3] = [255, 0, 255];

/// Writes the crops into one folder, counting what it wrote.
pub struct MissWriter {
    dir: PathBuf,
    /// PNGs written.
    pub written: usize,
}

/// One BGR8 frame and what the detector made of it.
pub struct Frame<'a> {
    pub bgr: &'a [u8],
    pub width: u32,
    pub height: u32,
    /// The light bars of the colour of the thing drawn.
    pub bars: &'a [LightBar],
    /// Every detection in the frame.
    pub detections: &'a [Armor],
}

impl<'a> Frame<'a> {
    /// A `width` × `height` BGR8 frame with the bars and detections to draw on it.
    pub fn new(
        bgr: &'a [u8],
        (width, height): (u32, u32),
        bars: &'a [LightBar],
        detections: &'a [Armor],
    ) -> Self {
        Frame {
            bgr,
            width,
            height,
            bars,
            detections,
        }
    }
}

impl MissWriter {
    /// A writer into `dir` (made if missing).
    pub fn new(dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot make the folder {}", dir.display()))?;
        Ok(MissWriter {
            dir: dir.to_path_buf(),
            written: 0,
        })
    }

    /// A crop around the missed plate `plate` of `img`.
    pub fn missed(&mut self, img: &RealImage, plate: &RealPlate, frame: &Frame<'_>) -> Result<()> {
        let Some(outline) = outline_of(plate) else {
            return Ok(()); // a plate without a place cannot be shown
        };
        self.write(img, "missed", &outline, frame)
    }

    /// A crop around the detection `det` of a labelled plate of `img` whose number it did not
    /// read (`unsure`) or read as another (`misread`).
    pub fn unread(&mut self, img: &RealImage, det: &Armor, frame: &Frame<'_>) -> Result<()> {
        let what = if det.label == hawkeye_shared::messages::label::NONE {
            "unsure"
        } else {
            "misread"
        };
        self.write(img, what, &det.corners, frame)
    }

    /// A crop around the false detection `det` of `img`.
    pub fn false_detection(
        &mut self,
        img: &RealImage,
        det: &Armor,
        frame: &Frame<'_>,
    ) -> Result<()> {
        self.write(img, "false", &det.corners, frame)
    }

    fn write(
        &mut self,
        img: &RealImage,
        what: &str,
        around: &[[f32; 2]; 4],
        frame: &Frame<'_>,
    ) -> Result<()> {
        let (x0, y0, cw, ch) = crop_around(around, frame.width, frame.height);
        let mut out = image::RgbImage::new((cw * SCALE) as u32, (ch * SCALE) as u32);
        for y in 0..ch * SCALE {
            for x in 0..cw * SCALE {
                let (sx, sy) = ((x0 + x / SCALE) as usize, (y0 + y / SCALE) as usize);
                let i = (sy * frame.width as usize + sx) * 3;
                let px = &frame.bgr[i..i + 3];
                out.put_pixel(x as u32, y as u32, image::Rgb([px[2], px[1], px[0]]));
            }
        }
        let mut pen = Pen {
            out: &mut out,
            x0,
            y0,
        };
        if what == "missed" {
            pen.polygon(around, GREEN);
        }
        // Bars last: a detection's sides lie on its bars.
        for d in frame.detections {
            pen.polygon(&d.corners, MAGENTA);
        }
        for b in frame.bars {
            pen.line(b.top, b.bottom, YELLOW);
        }
        let stem = img.file.rsplit('/').next().unwrap_or(&img.file);
        let stem = stem.rsplit_once('.').map_or(stem, |(s, _)| s);
        let c = crate::detect::centroid(around);
        let name = format!("{stem}_{what}_{:.0}_{:.0}.png", c[0], c[1]);
        let path = self.dir.join(name);
        out.save(&path)
            .with_context(|| format!("cannot write {}", path.display()))?;
        self.written += 1;
        Ok(())
    }
}

/// The corners to draw for a labelled plate: its light-bar points, else its box.
fn outline_of(plate: &RealPlate) -> Option<[[f32; 2]; 4]> {
    plate.points.or(plate
        .bbox
        .map(|b| [[b[0], b[1]], [b[0], b[3]], [b[2], b[3]], [b[2], b[1]]]))
}

/// The crop (left, top, width, height; image pixels) around `corners`: three times their width
/// and four times their height, at least [`MIN_CROP_PX`], inside the image.
fn crop_around(corners: &[[f32; 2]; 4], width: u32, height: u32) -> (i64, i64, i64, i64) {
    let (mut lo, mut hi) = ([f32::MAX; 2], [f32::MIN; 2]);
    for p in corners {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let (w, h) = (i64::from(width), i64::from(height));
    let cw = (((hi[0] - lo[0]) * 3.0).max(MIN_CROP_PX) as i64).min(w);
    let ch = (((hi[1] - lo[1]) * 4.0).max(MIN_CROP_PX) as i64).min(h);
    let cx = ((lo[0] + hi[0]) / 2.0) as i64;
    let cy = ((lo[1] + hi[1]) / 2.0) as i64;
    (
        (cx - cw / 2).clamp(0, w - cw),
        (cy - ch / 2).clamp(0, h - ch),
        cw,
        ch,
    )
}

/// Draws on an enlarged crop in image-pixel coordinates.
struct Pen<'a> {
    out: &'a mut image::RgbImage,
    x0: i64,
    y0: i64,
}

impl Pen<'_> {
    /// A 2-pixel dot at image position `p` (pixel centres at integers).
    fn dot(&mut self, p: [f32; 2], color: [u8; 3]) {
        let x = ((p[0] - self.x0 as f32 + 0.5) * SCALE as f32) as i64;
        let y = ((p[1] - self.y0 as f32 + 0.5) * SCALE as f32) as i64;
        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            let (qx, qy) = (x + dx, y + dy);
            if qx >= 0
                && qy >= 0
                && qx < i64::from(self.out.width())
                && qy < i64::from(self.out.height())
            {
                self.out.put_pixel(qx as u32, qy as u32, image::Rgb(color));
            }
        }
    }

    fn line(&mut self, a: [f32; 2], b: [f32; 2], color: [u8; 3]) {
        let steps = ((b[0] - a[0]).hypot(b[1] - a[1]) * SCALE as f32 / 2.0)
            .ceil()
            .max(1.0) as usize;
        for k in 0..=steps {
            let f = k as f32 / steps as f32;
            self.dot([a[0] + (b[0] - a[0]) * f, a[1] + (b[1] - a[1]) * f], color);
        }
    }

    fn polygon(&mut self, corners: &[[f32; 2]; 4], color: [u8; 3]) {
        for k in 0..4 {
            self.line(corners[k], corners[(k + 1) % 4], color);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crops_hold_their_plate_and_stay_inside_the_image() {
        let plate = [[100.0, 50.0], [100.0, 60.0], [130.0, 60.0], [130.0, 50.0]];
        let (x0, y0, w, h) = crop_around(&plate, 640, 480);
        assert_eq!((w, h), (90, 48));
        assert!(x0 <= 100 && x0 + w >= 130 && y0 <= 50 && y0 + h >= 60);
        // At the image's corner the crop is moved inside.
        let corner = [[0.0, 0.0], [0.0, 10.0], [20.0, 10.0], [20.0, 0.0]];
        assert_eq!(crop_around(&corner, 640, 480), (0, 0, 60, 48));
    }

    #[test]
    fn a_missed_plate_is_drawn_with_its_box_and_the_bars_found() {
        let dir = tempfile::tempdir().unwrap();
        let mut w = MissWriter::new(dir.path()).unwrap();
        let (width, height) = (200u32, 100u32);
        let bgr = vec![30u8; (width * height * 3) as usize];
        let bar = LightBar::from_end_points(
            [60.0, 40.0],
            [60.0, 60.0],
            3.0,
            hawkeye_shared::messages::ArmorColor::Red,
        );
        let img = RealImage {
            file: "images/rec_0001.jpg".into(),
            recording: "armor_boxes/rec".into(),
            fully_annotated: true,
            plate_size: None,
            plates: vec![],
        };
        let plate = RealPlate {
            color: None,
            label: None,
            points: None,
            bbox: Some([58.0, 38.0, 90.0, 62.0]),
        };
        let frame = Frame {
            bgr: &bgr,
            width,
            height,
            bars: &[bar],
            detections: &[],
        };
        w.missed(&img, &plate, &frame).unwrap();
        assert_eq!(w.written, 1);
        let path = dir.path().join("rec_0001_missed_74_50.png");
        let png = image::open(&path).unwrap().to_rgb8();
        let px = |x: f32, y: f32| {
            let (x0, y0, _, _) = crop_around(&outline_of(&plate).unwrap(), width, height);
            *png.get_pixel(
                ((x - x0 as f32 + 0.5) * SCALE as f32) as u32,
                ((y - y0 as f32 + 0.5) * SCALE as f32) as u32,
            )
        };
        assert_eq!(px(74.0, 38.0).0, GREEN, "the box's top edge");
        assert_eq!(px(60.0, 50.0).0, YELLOW, "the bar");
        assert_eq!(px(75.0, 50.0).0, [30, 30, 30], "the frame itself");
    }

    #[test]
    fn plates_found_without_their_number_are_named_unsure_or_misread() {
        let dir = tempfile::tempdir().unwrap();
        let mut w = MissWriter::new(dir.path()).unwrap();
        let (width, height) = (200u32, 100u32);
        let bgr = vec![30u8; (width * height * 3) as usize];
        let img = RealImage {
            file: "images/rec_0002.jpg".into(),
            recording: "armor_boxes/rec".into(),
            fully_annotated: true,
            plate_size: None,
            plates: vec![],
        };
        let mut det = Armor {
            corners: [[60.0, 40.0], [60.0, 60.0], [90.0, 60.0], [90.0, 40.0]],
            ..Armor::default()
        };
        for label in [0, 3] {
            det.label = label;
            let frame = Frame::new(&bgr, (width, height), &[], std::slice::from_ref(&det));
            w.unread(&img, &det, &frame).unwrap();
        }
        assert_eq!(w.written, 2);
        for name in ["rec_0002_unsure_75_50.png", "rec_0002_misread_75_50.png"] {
            let png = image::open(dir.path().join(name)).unwrap().to_rgb8();
            assert!(
                png.pixels().any(|p| p.0 == MAGENTA),
                "{name}: the detection"
            );
        }
    }
}
