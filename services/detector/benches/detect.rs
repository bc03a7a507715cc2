//! Detector cost per 1440×1080 arena frame on one OpenCV thread (the production setting).
use criterion::{criterion_group, criterion_main, Criterion};
use hawkeye_detector::detector::Detector;
use hawkeye_shared::messages::{ArmorColor, ArmorList, PixelFormat};
use hawkeye_shared::Config;
use hawkeye_sim::Arena;

fn detect(c: &mut Criterion) {
    opencv::core::set_num_threads(1).expect("opencv threads");
    let cfg = Config::default();
    let (w, h) = (cfg.camera.width, cfg.camera.height);
    let stride = w as usize * 3;
    let mut frame = vec![0u8; stride * h as usize];
    let mut arena = Arena::new(&cfg);
    arena.render(0.0, &mut frame, stride);
    let empty = vec![cfg.sim.background; stride * h as usize];
    let mut det = Detector::new(&cfg.detector, &cfg.camera).expect("detector");
    let mut out = ArmorList::default();
    det.detect(&frame, w, h, stride as u32, ArmorColor::Red, &mut out)
        .unwrap();
    assert_eq!(out.count, 1, "the arena's front plate is detected");
    c.bench_function("detect_arena_frame_one_plate", |b| {
        b.iter(|| {
            det.detect(&frame, w, h, stride as u32, ArmorColor::Red, &mut out)
                .unwrap()
        })
    });
    let mut bayer_cfg = cfg.clone();
    bayer_cfg.camera.pixel_format = hawkeye_shared::config::CameraPixelFormat::BayerRg8;
    let mut raw = vec![0u8; bayer_cfg.camera.frame_bytes()];
    Arena::new(&bayer_cfg).render(0.0, &mut raw, w as usize);
    det.detect_frame(
        &raw,
        w,
        h,
        w,
        PixelFormat::BayerRg8,
        ArmorColor::Red,
        &mut out,
    )
    .unwrap();
    assert_eq!(out.count, 1, "the Bayer frame's front plate is detected");
    c.bench_function("detect_bayer_rg8_arena_frame", |b| {
        b.iter(|| {
            det.detect_frame(
                &raw,
                w,
                h,
                w,
                PixelFormat::BayerRg8,
                ArmorColor::Red,
                &mut out,
            )
            .unwrap()
        })
    });
    c.bench_function("detect_empty_frame", |b| {
        b.iter(|| {
            det.detect(&empty, w, h, stride as u32, ArmorColor::Red, &mut out)
                .unwrap()
        })
    });
}

criterion_group!(benches, detect);
criterion_main!(benches);
