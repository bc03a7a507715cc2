//! Renderer cost per 1440×1080 frame (the sensor's budget at 100–200 fps), rendering into a
//! ring of three buffers as the sensor does: the default camera (noise and distractors on), an
//! ideal one (no noise, no distractors), Bayer output, and strong distortion + noise + 4-sample
//! motion blur on a spinning robot, and the big power rune filling the view.
use criterion::{criterion_group, criterion_main, Criterion};
use hawkeye_shared::config::{CameraPixelFormat, Scenario};
use hawkeye_shared::Config;
use hawkeye_sim::Arena;

fn bench_config(c: &mut Criterion, name: &str, cfg: &Config) {
    let mut arena = Arena::new(cfg);
    let stride = cfg.camera.row_bytes();
    let mut bufs = vec![vec![0u8; cfg.camera.frame_bytes()]; 3];
    let mut t = 0.0;
    let mut i = 0;
    c.bench_function(name, |b| {
        b.iter(|| {
            t += 0.01;
            i = (i + 1) % bufs.len();
            arena.render(t, &mut bufs[i], stride);
        })
    });
}

fn render(c: &mut Criterion) {
    let default = Config::default();
    bench_config(c, "render_frame_1440x1080", &default);

    let mut ideal = Config::default();
    ideal.sim.optics.noise_sd = 0.0;
    ideal.sim.optics.shot_noise = 0.0;
    ideal.sim.optics.distractors = 0;
    bench_config(c, "render_frame_ideal_camera", &ideal);

    let mut bayer = Config::default();
    bayer.camera.pixel_format = CameraPixelFormat::BayerRg8;
    bench_config(c, "render_frame_bayer_rg8", &bayer);

    let mut heavy = Config::default();
    heavy.camera.distortion = [-0.2, 0.1, 0.001, -0.0008, 0.0];
    heavy.sim.optics.motion_blur_samples = 4;
    heavy.sim.scenario = Scenario::Spin;
    bench_config(c, "render_frame_distortion_noise_blur4", &heavy);

    let mut rune = Config::default();
    rune.sim.rune = hawkeye_shared::config::RuneMode::Big;
    rune.sim.initial_yaw_deg = 0.0;
    rune.sim.initial_pitch_deg = 8.0;
    bench_config(c, "render_frame_big_rune", &rune);
    rune.sim.optics.noise_sd = 0.0;
    rune.sim.optics.shot_noise = 0.0;
    bench_config(c, "render_frame_big_rune_no_noise", &rune);
}

criterion_group!(benches, render);
criterion_main!(benches);
