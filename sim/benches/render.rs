//! Renderer cost per 1440×1080 frame (the sensor's budget at 100–200 fps).
use criterion::{criterion_group, criterion_main, Criterion};
use hawkeye_shared::Config;
use hawkeye_sim::Arena;

fn render(c: &mut Criterion) {
    let cfg = Config::default();
    let mut arena = Arena::new(&cfg);
    let stride = cfg.camera.width as usize * 3;
    let mut bufs = vec![vec![0u8; stride * cfg.camera.height as usize]; 3];
    let mut t = 0.0;
    let mut i = 0;
    c.bench_function("render_frame_1440x1080", |b| {
        b.iter(|| {
            t += 0.01;
            i = (i + 1) % bufs.len();
            arena.render(t, &mut bufs[i], stride);
        })
    });
}

criterion_group!(benches, render);
criterion_main!(benches);
