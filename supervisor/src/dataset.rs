//! `hawkeye dataset patches`: the number classifier's training and evaluation patches.
//!
//! Arena frames over a spread of conditions ([`crate::bench::scene`]) go through the detector's
//! candidate stage; every candidate's number patch is warped exactly as the ONNX classifier
//! warps it ([`hawkeye_detector::onnx::warp_number_patch`]) and labelled from the truth: a
//! candidate on a true plate, of the plate's size, with its corners on the plate's light-bar
//! ends carries the plate's label; any other candidate is a negative (0). The true plates are
//! also warped from their exact corners (and, as negatives, with the wrong size). Real patches
//! come from `../shared/data/armor_real` (labelled light-bar points; candidates away from every
//! plate of a fully annotated image are negatives), split by image into train and test.
//!
//! Output in `--out`: `patches.u8` (N patches of PATCH_H × PATCH_W grey bytes, row-major, one
//! after the other), `patches.csv` (one row per patch: index, label, source, split, size,
//! origin, distance_m, view_angle_deg, color, image) and `meta.json`.

use crate::bench::real;
use crate::bench::scene::{bar_length_px, sample_scene, SceneRenderer, Spread};
use crate::cli::DatasetPatchesArgs;
use anyhow::{Context, Result};
use hawkeye_detector::candidates::CandidateStage;
use hawkeye_detector::onnx::{self, warp_number_patch, PATCH_H, PATCH_W};
use hawkeye_shared::config::Config;
use hawkeye_shared::messages::{plate_size, ArmorColor, TruthPlate};
use hawkeye_shared::rng::SplitMix64;
use opencv::core::Mat;
use opencv::prelude::*;
use std::io::Write;
use std::process::ExitCode;

/// Plates seen more obliquely than this are neither positives nor negatives (unreadable).
const MAX_LABELLED_VIEW_DEG: f32 = 80.0;

/// The patch files being written.
struct Writer {
    bin: std::io::BufWriter<std::fs::File>,
    csv: std::io::BufWriter<std::fs::File>,
    count: usize,
    by_label: [usize; 9],
}

/// One patch's description.
struct Row<'a> {
    label: u8,
    source: &'a str,
    split: &'a str,
    size: u8,
    origin: &'a str,
    distance_m: f64,
    view_angle_deg: f64,
    color: ArmorColor,
    image: &'a str,
}

impl Writer {
    fn add(&mut self, patch: &Mat, row: &Row) -> Result<()> {
        let bytes = patch.data_bytes()?;
        anyhow::ensure!(
            bytes.len() == PATCH_W * PATCH_H,
            "patch of {} bytes",
            bytes.len()
        );
        self.bin.write_all(bytes)?;
        writeln!(
            self.csv,
            "{},{},{},{},{},{},{:.3},{:.1},{},{}",
            self.count,
            row.label,
            row.source,
            row.split,
            if row.size == plate_size::LARGE {
                "large"
            } else {
                "small"
            },
            row.origin,
            row.distance_m,
            row.view_angle_deg,
            match row.color {
                ArmorColor::Red => "red",
                ArmorColor::Blue => "blue",
            },
            row.image
        )?;
        self.count += 1;
        let k = onnx::CLASS_LABELS
            .iter()
            .position(|&l| l == row.label)
            .unwrap_or(8);
        self.by_label[k] += 1;
        Ok(())
    }
}

fn centroid(c: &[[f32; 2]; 4]) -> [f32; 2] {
    let mut m = [0.0; 2];
    for p in c {
        m[0] += p[0] / 4.0;
        m[1] += p[1] / 4.0;
    }
    m
}

/// Mean distance between corresponding corners, pixels.
pub fn mean_corner_err(a: &[[f32; 2]; 4], b: &[[f32; 2]; 4]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
        .sum::<f32>()
        / 4.0
}

/// The true plate a candidate lies on: same centre (within half the plate's width) and
/// corners within a fifth of a bar length (at least 2 px).
fn plate_of<'a>(corners: &[[f32; 2]; 4], plates: &'a [TruthPlate]) -> Option<&'a TruthPlate> {
    let c = centroid(corners);
    plates.iter().find(|p| {
        let t = centroid(&p.corners_px);
        let w = (p.corners_px[3][0] - p.corners_px[0][0])
            .hypot(p.corners_px[3][1] - p.corners_px[0][1]);
        (c[0] - t[0]).hypot(c[1] - t[1]) < (w / 2.0).max(8.0)
            && mean_corner_err(corners, &p.corners_px)
                < (0.2 * bar_length_px(&p.corners_px)).max(2.0)
    })
}

/// Whether a candidate is near any true plate at all (centre within the plate's width).
fn near_any(corners: &[[f32; 2]; 4], plates: &[TruthPlate]) -> bool {
    let c = centroid(corners);
    plates.iter().any(|p| {
        let t = centroid(&p.corners_px);
        let w = (p.corners_px[3][0] - p.corners_px[0][0])
            .hypot(p.corners_px[3][1] - p.corners_px[0][1]);
        (c[0] - t[0]).hypot(c[1] - t[1]) < w.max(8.0)
    })
}

fn other_size(s: u8) -> u8 {
    if s == plate_size::LARGE {
        plate_size::SMALL
    } else {
        plate_size::LARGE
    }
}

/// `hawkeye dataset patches`.
pub fn execute_patches(args: DatasetPatchesArgs) -> Result<ExitCode> {
    opencv::core::set_num_threads(1)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let file = |name: &str| -> Result<std::io::BufWriter<std::fs::File>> {
        let p = args.out.join(name);
        Ok(std::io::BufWriter::new(
            std::fs::File::create(&p).with_context(|| format!("creating {}", p.display()))?,
        ))
    };
    let mut w = Writer {
        bin: file("patches.u8")?,
        csv: file("patches.csv")?,
        count: 0,
        by_label: [0; 9],
    };
    writeln!(
        w.csv,
        "index,label,source,split,size,origin,distance_m,view_angle_deg,color,image"
    )?;
    let cfg = Config::default();
    let mut scenes = SceneRenderer::new(&cfg);
    let mut stage = CandidateStage::new(&cfg.detector);
    let mut rng = SplitMix64(args.seed);
    let spread = Spread {
        distance_m: [1.0, 8.0],
        max_yaw_deg: 70.0,
    };
    let mut patch = Mat::default();
    let (width, height, stride) = (scenes.width, scenes.height, scenes.stride() as u32);
    for i in 0..args.count {
        let scene = sample_scene(i, &spread, scenes.camera(), &mut rng);
        let truth = scenes.render(&scene, &mut rng);
        let targets: Vec<TruthPlate> = truth
            .plates()
            .iter()
            .filter(|p| p.color == scene.color as u8)
            .copied()
            .collect();
        let split = if i % 10 == 9 { "test" } else { "train" };
        let row = |label: u8, size: u8, origin: &'static str, p: Option<&TruthPlate>| Row {
            label,
            source: "sim",
            split,
            size,
            origin,
            distance_m: p.map_or(scene.distance_m, |p| {
                let c = p.center_camera;
                f64::from(c[0].hypot(c[1]).hypot(c[2]))
            }),
            view_angle_deg: p.map_or(-1.0, |p| f64::from(p.view_angle_deg)),
            color: scene.color,
            image: "",
        };
        let cands = stage
            .run(&scenes.frame, width, height, stride, scene.color)?
            .to_vec();
        for c in &cands {
            let (lbl, p) = match plate_of(&c.corners, &targets) {
                Some(p) if p.view_angle_deg > MAX_LABELLED_VIEW_DEG => continue,
                Some(p) if p.size == c.size => (p.label, Some(p)),
                Some(p) => (0, Some(p)),
                None => (0, None),
            };
            warp_number_patch(stage.enemy_channel(), &c.corners, c.size, &mut patch)?;
            w.add(&patch, &row(lbl, c.size, "candidate", p))?;
        }
        for p in targets
            .iter()
            .filter(|p| p.visible == 1 && p.view_angle_deg <= MAX_LABELLED_VIEW_DEG)
        {
            warp_number_patch(stage.enemy_channel(), &p.corners_px, p.size, &mut patch)?;
            w.add(&patch, &row(p.label, p.size, "truth", Some(p)))?;
            if rng.below(4) == 0 {
                let s = other_size(p.size);
                warp_number_patch(stage.enemy_channel(), &p.corners_px, s, &mut patch)?;
                w.add(&patch, &row(0, s, "wrong-size", Some(p)))?;
            }
        }
    }
    let sim_count = w.count;
    let mut real_count = 0;
    if !args.no_real {
        match real::data_dir() {
            None => eprintln!(
                "hawkeye: ../shared/data/armor_real not found (set {}); no real patches",
                real::ARMOR_REAL_ENV
            ),
            Some(dir) => {
                real_count = real_patches(&dir, &cfg, &mut w)?;
            }
        }
    }
    w.bin.flush()?;
    w.csv.flush()?;
    let meta = serde_json::json!({
        "patch_w": PATCH_W,
        "patch_h": PATCH_H,
        "region_half_w_m": onnx::REGION_HALF_W_M,
        "region_half_h_m": onnx::REGION_HALF_H_M,
        "class_labels": onnx::CLASS_LABELS,
        "count": w.count,
        "sim": sim_count,
        "real": real_count,
        "seed": args.seed,
        "frames": args.count,
    });
    std::fs::write(
        args.out.join("meta.json"),
        serde_json::to_string_pretty(&meta)?,
    )?;
    eprintln!(
        "hawkeye: {} patches ({} sim from {} frames, {} real) in {}; per class (1-5, outpost, sentry, base, negative): {:?}",
        w.count,
        sim_count,
        args.count,
        real_count,
        args.out.display(),
        w.by_label
    );
    Ok(ExitCode::SUCCESS)
}

/// Patches of the real plates with points and known label, and negatives from the candidates
/// of fully annotated images that lie on no plate.
fn real_patches(dir: &std::path::Path, cfg: &Config, w: &mut Writer) -> Result<usize> {
    let images = real::load(dir)?;
    let mut stage = CandidateStage::new(&cfg.detector);
    let mut patch = Mat::default();
    let start = w.count;
    for img in &images {
        let colors: Vec<ArmorColor> = [ArmorColor::Red, ArmorColor::Blue]
            .into_iter()
            .filter(|c| img.plates.iter().any(|p| p.color == Some(*c)) || img.fully_annotated)
            .collect();
        if colors.is_empty() {
            continue;
        }
        let (bgr, width, height) = real::decode_bgr(&dir.join(&img.file))?;
        let split = if real::held_out(&img.file) {
            "test"
        } else {
            "train"
        };
        for color in colors {
            let cands = stage.run(&bgr, width, height, width * 3, color)?.to_vec();
            let boxes: Vec<[[f32; 2]; 4]> = img
                .plates
                .iter()
                .filter_map(|p| {
                    p.points.or(p.bbox.map(|b| {
                        let ym = (b[1] + b[3]) / 2.0;
                        [[b[0], ym], [b[0], ym], [b[2], ym], [b[2], ym]]
                    }))
                })
                .collect();
            for p in img.plates.iter().filter(|p| p.color == Some(color)) {
                let (Some(pts), Some(lbl)) = (p.points, p.label) else {
                    continue;
                };
                let size = real::plate_size_of(img, p);
                warp_number_patch(stage.enemy_channel(), &pts, size, &mut patch)?;
                w.add(
                    &patch,
                    &Row {
                        label: lbl,
                        source: "real",
                        split,
                        size,
                        origin: "truth",
                        distance_m: -1.0,
                        view_angle_deg: -1.0,
                        color,
                        image: &img.file,
                    },
                )?;
            }
            if img.fully_annotated {
                let truth: Vec<TruthPlate> = boxes
                    .iter()
                    .map(|c| TruthPlate {
                        corners_px: *c,
                        ..TruthPlate::default()
                    })
                    .collect();
                for c in cands.iter().filter(|c| !near_any(&c.corners, &truth)) {
                    warp_number_patch(stage.enemy_channel(), &c.corners, c.size, &mut patch)?;
                    w.add(
                        &patch,
                        &Row {
                            label: 0,
                            source: "real",
                            split,
                            size: c.size,
                            origin: "candidate",
                            distance_m: -1.0,
                            view_angle_deg: -1.0,
                            color,
                            image: &img.file,
                        },
                    )?;
                }
            }
        }
    }
    Ok(w.count - start)
}
