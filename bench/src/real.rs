//! The real armor frames of `../shared/data/armor_real/` (next to the checkout; never copied
//! into it): `labels.csv` (light-bar end points, colour, number per plate), `labels_bbox.csv`
//! (boxes of the tiny `aichal_*` plates) and `images.csv` (which images are fully annotated).
//! Pixels, origin top-left.

use anyhow::{bail, Context, Result};
use hawkeye_shared::messages::{label, plate_size, ArmorColor};
use std::path::{Path, PathBuf};

/// Environment variable naming the data set directory (overrides the default location).
pub const ARMOR_REAL_ENV: &str = "HAWKEYE_ARMOR_REAL";

/// The data set directory: `$HAWKEYE_ARMOR_REAL`, else `../shared/data/armor_real` from the
/// checkout hawkeye was built in; `None` when it is absent.
pub fn data_dir() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os(ARMOR_REAL_ENV).filter(|p| !p.is_empty()) {
        return Some(PathBuf::from(p));
    }
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/armor_real");
    p.join("labels.csv").is_file().then_some(p)
}

/// One labelled plate.
#[derive(Debug, Clone)]
pub struct RealPlate {
    /// Colour when known.
    pub color: Option<ArmorColor>,
    /// Label (see `label`) when known.
    pub label: Option<u8>,
    /// Light-bar end points (left top, left bottom, right bottom, right top), when given.
    pub points: Option<[[f32; 2]; 4]>,
    /// Bounding box [x0, y0, x1, y1] when only a box is given.
    pub bbox: Option<[f32; 4]>,
}

/// One image and its plates.
#[derive(Debug, Clone)]
pub struct RealImage {
    /// Path relative to the data set directory (`images/...`).
    pub file: String,
    /// Every visible plate is labelled (false positives can be counted).
    pub fully_annotated: bool,
    /// Plate size of the image's robot ("small", "large"; else unknown).
    pub plate_size: Option<u8>,
    /// The plates.
    pub plates: Vec<RealPlate>,
}

/// Splits one CSV line (double-quoted fields may hold commas; `""` is a quote).
fn csv_fields(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '"' if quoted && chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// Rows of a CSV file as (header → value) lookups.
fn read_csv(path: &Path) -> Result<(Vec<String>, Vec<Vec<String>>)> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header = csv_fields(lines.next().unwrap_or_default());
    Ok((header, lines.map(csv_fields).collect()))
}

fn column(header: &[String], name: &str, path: &Path) -> Result<usize> {
    header
        .iter()
        .position(|h| h == name)
        .with_context(|| format!("{} has no column {name}", path.display()))
}

/// The label of a `label` cell: 1–5, outpost, sentry, base; empty or other: unknown.
pub fn parse_label(s: &str) -> Option<u8> {
    match s.trim() {
        "outpost" => Some(label::OUTPOST),
        "sentry" => Some(label::SENTRY),
        "base" => Some(label::BASE),
        n => n.parse::<u8>().ok().filter(|l| (1..=5).contains(l)),
    }
}

/// Loads the data set at `dir`.
pub fn load(dir: &Path) -> Result<Vec<RealImage>> {
    let images_csv = dir.join("images.csv");
    let (h, rows) = read_csv(&images_csv)?;
    let (f, full, size) = (
        column(&h, "file", &images_csv)?,
        column(&h, "all_plates_annotated", &images_csv)?,
        column(&h, "plate_size", &images_csv)?,
    );
    let mut images: Vec<RealImage> = rows
        .iter()
        .map(|r| RealImage {
            file: r[f].clone(),
            fully_annotated: r.get(full).is_some_and(|v| v.starts_with("yes")),
            plate_size: match r.get(size).map(String::as_str) {
                Some("small") => Some(plate_size::SMALL),
                Some("large") => Some(plate_size::LARGE),
                _ => None,
            },
            plates: Vec::new(),
        })
        .collect();
    let labels_csv = dir.join("labels.csv");
    let (h, rows) = read_csv(&labels_csv)?;
    let (f, c, l) = (
        column(&h, "file", &labels_csv)?,
        column(&h, "color", &labels_csv)?,
        column(&h, "label", &labels_csv)?,
    );
    let x1 = column(&h, "x1", &labels_csv)?;
    let bbox_csv = dir.join("labels_bbox.csv");
    let (bh, brows) = read_csv(&bbox_csv)?;
    let bf = column(&bh, "file", &bbox_csv)?;
    let bx = column(&bh, "x_min", &bbox_csv)?;
    let mut boxes: Vec<(String, [f32; 4], bool)> = brows
        .iter()
        .filter_map(|r| {
            let v: Vec<f32> = r[bx..bx + 4]
                .iter()
                .filter_map(|s| s.parse().ok())
                .collect();
            (v.len() == 4).then(|| (r[bf].clone(), [v[0], v[1], v[2], v[3]], false))
        })
        .collect();
    for r in &rows {
        let Some(img) = images.iter_mut().find(|i| i.file == r[f]) else {
            bail!("{}: {} is not in images.csv", labels_csv.display(), r[f]);
        };
        let nums: Vec<f32> = r[x1..]
            .iter()
            .take(8)
            .filter_map(|s| s.parse().ok())
            .collect();
        let points =
            (nums.len() == 8).then(|| [0, 1, 2, 3].map(|k| [nums[2 * k], nums[2 * k + 1]]));
        // A row without points takes the file's next unused box, if any.
        let bbox = if points.is_none() {
            boxes
                .iter_mut()
                .find(|(file, _, used)| *file == r[f] && !used)
                .map(|(_, b, used)| {
                    *used = true;
                    *b
                })
        } else {
            None
        };
        img.plates.push(RealPlate {
            color: match r[c].as_str() {
                "red" => Some(ArmorColor::Red),
                "blue" => Some(ArmorColor::Blue),
                _ => None,
            },
            label: parse_label(&r[l]),
            points,
            bbox,
        });
    }
    Ok(images)
}

/// Decodes a JPEG into BGR8 rows of `width * 3` bytes; returns (pixels, width, height).
pub fn decode_bgr(path: &Path) -> Result<(Vec<u8>, u32, u32)> {
    use zune_jpeg::zune_core::colorspace::ColorSpace;
    use zune_jpeg::zune_core::options::DecoderOptions;
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let opts = DecoderOptions::default().jpeg_set_out_colorspace(ColorSpace::BGR);
    let mut dec = zune_jpeg::JpegDecoder::new_with_options(&bytes[..], opts);
    let pixels = dec
        .decode()
        .map_err(|e| anyhow::anyhow!("decoding {}: {e:?}", path.display()))?;
    let info = dec.info().context("no JPEG header")?;
    let (w, h) = (u32::from(info.width), u32::from(info.height));
    if pixels.len() != (w * h * 3) as usize {
        bail!(
            "{}: decoded {} bytes for {w}x{h} BGR",
            path.display(),
            pixels.len()
        );
    }
    Ok((pixels, w, h))
}

/// The size a real plate is taken as: the image's, else by label (1 and base large).
pub fn plate_size_of(img: &RealImage, p: &RealPlate) -> u8 {
    img.plate_size.unwrap_or(match p.label {
        Some(1) | Some(label::BASE) => plate_size::LARGE,
        _ => plate_size::SMALL,
    })
}

/// Whether an image belongs to the held-out real split (about one image in three, by name, so
/// every plate of an image is on the same side).
pub fn held_out(file: &str) -> bool {
    // FNV-1a of the name.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in file.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h.is_multiple_of(3)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoted_csv_fields_keep_their_commas() {
        assert_eq!(
            csv_fields(r#"a,"b, c",,"say ""hi""""#),
            vec!["a", "b, c", "", r#"say "hi""#]
        );
    }

    #[test]
    fn labels_parse_to_plate_labels() {
        assert_eq!(parse_label("3"), Some(3));
        assert_eq!(parse_label("outpost"), Some(label::OUTPOST));
        assert_eq!(parse_label("sentry"), Some(label::SENTRY));
        assert_eq!(parse_label(""), None);
        assert_eq!(parse_label("9"), None);
    }

    #[test]
    fn the_real_set_loads_with_its_documented_counts() {
        let Some(dir) = data_dir() else {
            eprintln!("skipped: ../shared/data/armor_real not found (set {ARMOR_REAL_ENV})");
            return;
        };
        let images = load(&dir).unwrap();
        assert_eq!(images.len(), 124);
        let plates: Vec<&RealPlate> = images.iter().flat_map(|i| &i.plates).collect();
        assert_eq!(plates.len(), 201);
        assert_eq!(plates.iter().filter(|p| p.points.is_some()).count(), 73);
        assert_eq!(plates.iter().filter(|p| p.bbox.is_some()).count(), 79);
        assert_eq!(
            images.iter().filter(|i| i.fully_annotated).count(),
            32,
            "README: 32 fully annotated images"
        );
        let (w, h) = {
            let (px, w, h) = decode_bgr(&dir.join(&images[0].file)).unwrap();
            assert_eq!(px.len(), (w * h * 3) as usize);
            (w, h)
        };
        assert_eq!((w, h), (1288, 720));
    }
}
