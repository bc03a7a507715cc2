//! `hawkeye dataset from-recording FILE --out DIR`: a recording made on the robot becomes a
//! data set to label: each chosen frame written as a JPEG (debayered at full resolution, as
//! the detector sees it), the detector's recorded plates of that frame as draft labels, and
//! the set's exports (see `hawkeye_record::labels`): the `labels.csv` / `images.csv` layout the
//! benches and `tools/` read, and LabelRoboMaster four-point labels for other teams' tools.
//! `hawkeye dataset review DIR` then accepts, corrects or rejects each plate.

use anyhow::{bail, Context, Result};
use hawkeye_detector::debayer::bayer_code;
use hawkeye_record::labels::{self, Drafts, ExportSummary};
use hawkeye_record::reader::{Frame, Recording};
use hawkeye_shared::messages::{ArmorList, PixelFormat};
use opencv::core::Mat;
use opencv::imgproc;
use opencv::prelude::*;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Which frames become labels.
#[derive(Debug, Clone, PartialEq)]
pub struct FromRecordingOptions {
    /// The data set directory (made if missing; an existing set is refused).
    pub out: PathBuf,
    /// Take every Nth frame that qualifies (consecutive frames are nearly the same picture).
    pub every: usize,
    /// Take frames with at least this many detected plates (0: empty frames too, which teach
    /// a detector what is not a plate once marked complete).
    pub min_plates: usize,
    /// Stop after this many frames.
    pub max_frames: Option<usize>,
    /// JPEG quality of the images.
    pub jpeg_quality: u8,
    /// Read a truncated recording up to its last complete chunk.
    pub partial: bool,
}

/// What `dataset from-recording --json` prints.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FromRecordingSummary {
    /// The recording.
    pub file: String,
    /// The data set directory.
    pub out: String,
    /// Frames in the recording.
    pub recorded_frames: usize,
    /// Frames written.
    pub frames: usize,
    /// Draft plates written.
    pub plates: usize,
    /// Draft plates whose number the detector did not read (no LabelRoboMaster class yet).
    pub unread: usize,
    /// What the exports hold.
    pub export: ExportSummary,
}

/// The frame as BGR (or grey) bytes, rows packed: `(bytes, channels)`.
fn picture(f: &Frame) -> Result<(Vec<u8>, usize)> {
    let h = &f.header;
    let format = PixelFormat::from_u32(h.pixel_format)
        .with_context(|| format!("frame {}: unknown pixel format {}", h.seq, h.pixel_format))?;
    let (w, ht, stride) = (h.width as usize, h.height as usize, h.stride as usize);
    let bpp = format.bytes_per_pixel() as usize;
    if f.pixels.len() < stride * ht || stride < w * bpp {
        bail!(
            "frame {}: {} bytes do not hold {w}x{ht} stride {stride}",
            h.seq,
            f.pixels.len()
        );
    }
    let packed: Vec<u8> = f
        .pixels
        .chunks(stride)
        .take(ht)
        .flat_map(|r| &r[..w * bpp])
        .copied()
        .collect();
    match bayer_code(format) {
        Some(code) => {
            let raw = Mat::from_slice(&packed)?;
            let raw = raw.reshape(1, ht as i32)?;
            let mut bgr = Mat::default();
            imgproc::cvt_color(&raw, &mut bgr, code, 0)?;
            Ok((bgr.data_bytes()?.to_vec(), 3))
        }
        None => Ok((packed, bpp)),
    }
}

fn encode(bytes: &[u8], channels: usize, w: u32, h: u32, q: u8) -> Result<Vec<u8>> {
    let color = if channels == 3 {
        jpeg_encoder::ColorType::Bgr
    } else {
        jpeg_encoder::ColorType::Luma
    };
    let mut out = Vec::new();
    jpeg_encoder::Encoder::new(&mut out, q.clamp(1, 100)).encode(
        bytes,
        u16::try_from(w).context("image too wide for JPEG")?,
        u16::try_from(h).context("image too high for JPEG")?,
        color,
    )?;
    Ok(out)
}

/// Writes the data set of recording `file`.
///
/// # Errors
/// The recording cannot be read or has no raw frames, the directory already holds a set, or a
/// file cannot be written.
pub fn from_recording(file: &Path, opts: &FromRecordingOptions) -> Result<FromRecordingSummary> {
    let rec = Recording::open(file, opts.partial)?;
    rec.require_raw_frames()?;
    if opts.out.join(labels::DRAFTS_FILE).exists() {
        bail!(
            "{} already holds a data set ({}); review it with `hawkeye dataset review {}` or \
             pick another --out",
            opts.out.display(),
            labels::DRAFTS_FILE,
            opts.out.display()
        );
    }
    let images = opts.out.join("images");
    std::fs::create_dir_all(&images).with_context(|| format!("creating {}", images.display()))?;
    let lists: HashMap<u64, &ArmorList> =
        rec.armor_lists.iter().map(|l| (l.frame_seq, l)).collect();
    let stem = file.file_stem().map_or_else(
        || "recording".to_string(),
        |s| s.to_string_lossy().into_owned(),
    );
    let mut drafts = Drafts {
        recording: file.display().to_string(),
        frames: Vec::new(),
    };
    let (mut qualifying, mut plates, mut unread) = (0usize, 0usize, 0usize);
    for frame in rec.frames() {
        if opts.max_frames.is_some_and(|m| drafts.frames.len() >= m) {
            break;
        }
        let frame = frame?;
        let seq = frame.header.seq;
        let Some(list) = lists.get(&seq) else {
            continue;
        };
        if (list.count as usize) < opts.min_plates {
            continue;
        }
        qualifying += 1;
        if (qualifying - 1) % opts.every.max(1) != 0 {
            continue;
        }
        let (bytes, channels) = picture(&frame)?;
        let (w, h) = (frame.header.width, frame.header.height);
        let name = format!("images/{stem}_{seq:06}.jpg");
        let path = opts.out.join(&name);
        std::fs::write(&path, encode(&bytes, channels, w, h, opts.jpeg_quality)?)
            .with_context(|| format!("writing {}", path.display()))?;
        let found = labels::drafts_of(list);
        plates += found.len();
        unread += found.iter().filter(|p| p.label.is_empty()).count();
        drafts.frames.push(labels::Frame {
            file: name,
            seq,
            width: w,
            height: h,
            plates: found,
            complete: false,
        });
    }
    if drafts.frames.is_empty() {
        bail!(
            "{}: no recorded frame has {} or more detected plates and an armor list",
            file.display(),
            opts.min_plates
        );
    }
    let export = drafts.save(&opts.out)?;
    Ok(FromRecordingSummary {
        file: file.display().to_string(),
        out: opts.out.display().to_string(),
        recorded_frames: rec.frame_headers.len(),
        frames: drafts.frames.len(),
        plates,
        unread,
        export,
    })
}
