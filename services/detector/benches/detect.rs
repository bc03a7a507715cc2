//! Detector cost per 1440×1080 arena frame on one OpenCV thread (the production setting).
use criterion::{criterion_group, criterion_main, Criterion};
use hawkeye_detector::detector::Detector;
use hawkeye_detector::keypoint::{KEYPOINT_INPUT_H, KEYPOINT_INPUT_W};
use hawkeye_detector::letterbox::Letterbox;
use hawkeye_detector::{FrameView, RuneDetector};
use hawkeye_shared::messages::{ArmorColor, ArmorList, PixelFormat, RuneTarget};
use hawkeye_shared::Config;
use hawkeye_sim::Arena;
use opencv::core::Mat;

/// The arena's first BGR8 frame under `cfg` (one OpenCV thread set, as in production), its
/// width, height and row stride in bytes.
fn arena_frame(cfg: &Config) -> (Vec<u8>, u32, u32, usize) {
    opencv::core::set_num_threads(1).expect("opencv threads");
    let (w, h) = (cfg.camera.width, cfg.camera.height);
    let stride = w as usize * 3;
    let mut frame = vec![0u8; stride * h as usize];
    Arena::new(cfg).render(0.0, &mut frame, stride);
    (frame, w, h, stride)
}

fn detect(c: &mut Criterion) {
    let cfg = Config::default();
    let (frame, w, h, stride) = arena_frame(&cfg);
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
    let bayer = FrameView::new(&raw, w, h, w, PixelFormat::BayerRg8);
    det.detect_frame(bayer, ArmorColor::Red, &mut out).unwrap();
    assert_eq!(out.count, 1, "the Bayer frame's front plate is detected");
    c.bench_function("detect_bayer_rg8_arena_frame", |b| {
        b.iter(|| det.detect_frame(bayer, ArmorColor::Red, &mut out).unwrap())
    });
    c.bench_function("detect_empty_frame", |b| {
        b.iter(|| {
            det.detect(&empty, w, h, stride as u32, ArmorColor::Red, &mut out)
                .unwrap()
        })
    });
}

/// The arena frame with 40 bar-shaped lights added (8 × 40 px, in rows across the frame) either
/// clipped white, which the light-bar finder measures as pale bars (core, shape, ends) that
/// may partner a bar of the enemy colour, or grey at 200, which it refuses at the colour test:
/// the cost of the pale bars on a frame full of white lights, as a ratio within one run.
fn detect_white_lights(c: &mut Criterion) {
    let cfg = Config::default();
    let (arena, w, h, stride) = arena_frame(&cfg);
    let with_lights = |level: u8| {
        let mut f = arena.clone();
        for k in 0..40usize {
            let (x0, y0) = (40 + (k % 10) * 136, 60 + (k / 10) * 120);
            for y in y0..y0 + 40 {
                for x in x0..x0 + 8 {
                    f[y * stride + x * 3..y * stride + x * 3 + 3].fill(level);
                }
            }
        }
        f
    };
    let mut det = Detector::new(&cfg.detector, &cfg.camera).expect("detector");
    let mut out = ArmorList::default();
    for (name, level) in [
        ("detect_white_lights_clipped", 255u8),
        ("detect_white_lights_grey", 200),
    ] {
        let frame = with_lights(level);
        det.detect(&frame, w, h, stride as u32, ArmorColor::Red, &mut out)
            .unwrap();
        assert!(
            out.armors().iter().any(|a| a.label == 3),
            "{name}: the front plate is still found"
        );
        c.bench_function(name, |b| {
            b.iter(|| {
                det.detect(&frame, w, h, stride as u32, ArmorColor::Red, &mut out)
                    .unwrap()
            })
        });
    }
}

/// The keypoint backend on the same arena frame, again and again as a camera's frames come:
/// the whole detector with its search window (`detector.keypoint_full_search_every` 10: nine
/// frames of ten read a window around the last plate), the same reading the whole frame every
/// time (`_whole`), and the letterbox alone (the network input of 384 × 288 from 1440 × 1080).
fn detect_keypoint(c: &mut Criterion) {
    let mut cfg = Config::default();
    cfg.detector.backend = hawkeye_shared::config::DetectorBackend::Keypoint;
    let (frame, w, h, stride) = arena_frame(&cfg);
    let mut det = Detector::new(&cfg.detector, &cfg.camera).expect("keypoint detector");
    let mut out = ArmorList::default();
    det.detect(&frame, w, h, stride as u32, ArmorColor::Red, &mut out)
        .unwrap();
    assert_eq!(out.count, 1, "the arena's front plate is detected");
    c.bench_function("detect_keypoint_arena_frame_one_plate", |b| {
        b.iter(|| {
            det.detect(&frame, w, h, stride as u32, ArmorColor::Red, &mut out)
                .unwrap()
        })
    });
    let mut whole_cfg = cfg.detector.clone();
    whole_cfg.keypoint_full_search_every = 1;
    det.set_live(&whole_cfg);
    c.bench_function("detect_keypoint_arena_frame_one_plate_whole", |b| {
        b.iter(|| {
            det.detect(&frame, w, h, stride as u32, ArmorColor::Red, &mut out)
                .unwrap()
        })
    });
    let lb = Letterbox::new(w, h, KEYPOINT_INPUT_W, KEYPOINT_INPUT_H);
    let mut m = [
        Mat::default(),
        Mat::default(),
        Mat::default(),
        Mat::default(),
    ];
    c.bench_function("keypoint_letterbox_1440x1080", |b| {
        b.iter(|| {
            let [h2, r, p, rgb] = &mut m;
            lb.apply_bytes(&frame, stride as u32, (h2, r), p, rgb)
                .unwrap()
        })
    });
}

/// The rune detector on a big rune 7 m ahead (two arms hit), looking up at its centre.
fn detect_rune(c: &mut Criterion) {
    opencv::core::set_num_threads(1).expect("opencv threads");
    let mut cfg = Config::default();
    cfg.sim.rune = hawkeye_shared::config::RuneMode::Big;
    cfg.sim.initial_yaw_deg = 0.0;
    cfg.sim.initial_pitch_deg = (1.0f64 / 7.0).atan().to_degrees();
    let (w, h) = (cfg.camera.width, cfg.camera.height);
    let stride = w as usize * 3;
    let mut frame = vec![0u8; stride * h as usize];
    let mut arena = Arena::new(&cfg);
    for t in [0.2, 0.4] {
        let mut r = arena.world.rune().expect("rune");
        r.update(t);
        let k = r.active().expect("an active arm");
        let p = r.targets(t)[k];
        let n = r.plane().1 * nalgebra::Vector3::z();
        r.score_segment(p - n * 0.3, t, p + n * 0.3, t);
    }
    arena.render(0.5, &mut frame, stride);
    let own = cfg.sim.enemy_color.other();
    let mut det = RuneDetector::new(&cfg.detector, &cfg.camera).expect("rune detector");
    let down = arena.camera_to_base().inverse().rotation * nalgebra::Vector3::new(0.0, 0.0, -1.0);
    det.set_gravity(Some([down.x, down.y, down.z]));
    let mut out = RuneTarget::default();
    det.detect(&frame, w, h, stride as u32, own, &mut out)
        .unwrap();
    assert_eq!((out.valid, out.hit_arms), (1, 2), "the rune is detected");
    c.bench_function("detect_rune_big_7m", |b| {
        b.iter(|| {
            det.detect(&frame, w, h, stride as u32, own, &mut out)
                .unwrap()
        })
    });
}

criterion_group!(
    benches,
    detect,
    detect_white_lights,
    detect_keypoint,
    detect_rune
);
criterion_main!(benches);
