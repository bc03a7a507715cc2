//! The power-rune detector against the simulated arena's ground truth: small and big runes at
//! 5–9 m, both colours, the default optics (noise, distractor lights, some in front of the
//! rune), the arms turning through every angle while the active target is shot (so the active
//! arm moves on, hit arms pile up, the rune activates and restarts). Scores the detection rate,
//! the logo and target pixels, the distance, the hit-arm count and the angle of the active
//! target in the rune plane as the predictor computes it from the camera-frame points (plane y
//! = gravity "down" projected into the plane) against `truth.rune_angle_rad` plus the arm's
//! offset.

use hawkeye_detector::{DetectError, FrameView, RuneDetector, RunePnpMethod};
use hawkeye_shared::config::{CameraPixelFormat, RobotKind, RuneMode, Scenario};
use hawkeye_shared::messages::{ArmorColor, PixelFormat, RuneTarget, Truth};
use hawkeye_shared::Config;
use hawkeye_sim::distractors::{Distractor, LightKind};
use hawkeye_sim::render::bar_colors;
use hawkeye_sim::Arena;
use nalgebra::{Isometry3, Point3, Rotation3, Vector3};
use std::f64::consts::{PI, TAU};

/// One arena setting.
#[derive(Debug, Clone, Copy)]
struct Case {
    mode: RuneMode,
    enemy: ArmorColor,
    distance_m: f64,
    seed: u64,
    /// Aim offset from the rune centre, [yaw, pitch] degrees (where in the frame it appears).
    aim_offset_deg: [f64; 2],
}

const CASES: [Case; 6] = [
    Case {
        mode: RuneMode::Small,
        enemy: ArmorColor::Red,
        distance_m: 5.0,
        seed: 1,
        aim_offset_deg: [0.0, 0.0],
    },
    Case {
        mode: RuneMode::Small,
        enemy: ArmorColor::Blue,
        distance_m: 7.0,
        seed: 2,
        aim_offset_deg: [3.0, -2.0],
    },
    Case {
        mode: RuneMode::Small,
        enemy: ArmorColor::Red,
        distance_m: 9.0,
        seed: 3,
        aim_offset_deg: [-4.0, 2.0],
    },
    Case {
        mode: RuneMode::Big,
        enemy: ArmorColor::Blue,
        distance_m: 5.0,
        seed: 4,
        aim_offset_deg: [-2.0, -1.0],
    },
    Case {
        mode: RuneMode::Big,
        enemy: ArmorColor::Red,
        distance_m: 7.0,
        seed: 5,
        aim_offset_deg: [0.0, 0.0],
    },
    Case {
        mode: RuneMode::Big,
        enemy: ArmorColor::Blue,
        distance_m: 9.0,
        seed: 6,
        aim_offset_deg: [5.0, 3.0],
    },
];

fn config(c: &Case) -> Config {
    let mut cfg = Config::default();
    cfg.sim.rune = c.mode;
    cfg.sim.enemy_color = c.enemy;
    cfg.sim.rune_distance_m = c.distance_m;
    cfg.sim.seed = c.seed;
    cfg.sim.optics.seed = c.seed;
    cfg.sim.initial_yaw_deg = c.aim_offset_deg[0];
    cfg.sim.initial_pitch_deg =
        (cfg.sim.rune_height_m / c.distance_m).atan().to_degrees() + c.aim_offset_deg[1];
    cfg
}

/// How a run detects.
#[derive(Debug, Clone, Copy)]
struct Setup {
    method: RunePnpMethod,
    /// Tell the detector where gravity points (as the stage does from the frame's attitude).
    gravity: bool,
    frames: usize,
    dt: f64,
}

const DEFAULT_SETUP: Setup = Setup {
    method: RunePnpMethod::Ippe,
    gravity: true,
    frames: 150,
    dt: 0.055,
};

/// Errors of one detected frame against its truth.
#[derive(Debug, Clone, Copy)]
struct FrameErr {
    target_px: f64,
    center_px: f64,
    /// Distance of the logo from the camera against the truth, relative.
    distance_rel: f64,
    /// Target centre in the camera frame, metres.
    target_m: f64,
    /// Normal against the truth, degrees.
    normal_deg: f64,
    /// Angle of the active target in the rune plane, measured − true, degrees.
    angle_deg: f64,
    /// True angle of the active target in the plane, radians.
    truth_angle: f64,
    /// True number of hit arms, and whether the detector counted them.
    hits: usize,
    hit_ok: bool,
}

#[derive(Debug, Default)]
struct Stats {
    in_view: usize,
    found: usize,
    /// Detections whose target is not the active one, or with no target active.
    wrong: usize,
    errs: Vec<FrameErr>,
}

impl Stats {
    fn add(&mut self, o: Stats) {
        self.in_view += o.in_view;
        self.found += o.found;
        self.wrong += o.wrong;
        self.errs.extend(o.errs);
    }

    fn rate(&self) -> f64 {
        self.found as f64 / self.in_view.max(1) as f64
    }

    fn col(&self, f: impl Fn(&FrameErr) -> f64) -> Vec<f64> {
        self.errs.iter().map(f).collect()
    }

    fn angle_std(&self) -> f64 {
        std(&self.col(|e| e.angle_deg))
    }

    fn angle_p95(&self) -> f64 {
        pct(&self.col(|e| e.angle_deg.abs()), 0.95)
    }

    fn hit_ok(&self) -> f64 {
        self.errs.iter().filter(|e| e.hit_ok).count() as f64 / self.errs.len().max(1) as f64
    }

    fn summary(&self, name: &str) -> String {
        let q = |f: fn(&FrameErr) -> f64, p: f64| pct(&self.col(f), p);
        format!(
            "{name}: found {}/{} ({:.2} %), wrong {}; target px p50 {:.3} p95 {:.3} max {:.3}; \
             logo px p50 {:.3} p95 {:.3} max {:.3}; distance % mean {:+.2} p95 {:.2}; \
             target m p95 {:.3}; normal deg p50 {:.1} p95 {:.1}; ANGLE deg mean {:+.3} \
             std {:.3} p95 {:.3} max {:.3}; hit arms ok {:.2} %",
            self.found,
            self.in_view,
            100.0 * self.rate(),
            self.wrong,
            q(|e| e.target_px, 0.5),
            q(|e| e.target_px, 0.95),
            q(|e| e.target_px, 1.0),
            q(|e| e.center_px, 0.5),
            q(|e| e.center_px, 0.95),
            q(|e| e.center_px, 1.0),
            100.0 * mean(&self.col(|e| e.distance_rel)),
            100.0 * q(|e| e.distance_rel.abs(), 0.95),
            q(|e| e.target_m, 0.95),
            q(|e| e.normal_deg, 0.5),
            q(|e| e.normal_deg, 0.95),
            mean(&self.col(|e| e.angle_deg)),
            self.angle_std(),
            self.angle_p95(),
            q(|e| e.angle_deg.abs(), 1.0),
            100.0 * self.hit_ok(),
        )
    }
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn std(v: &[f64]) -> f64 {
    let m = mean(v);
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

/// The `q` quantile (nearest rank) of `v`; 0 when empty.
fn pct(v: &[f64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    if s.is_empty() {
        return 0.0;
    }
    s[((q * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1]
}

fn wrap_pi(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

fn v3(a: [f32; 3]) -> Vector3<f64> {
    Vector3::new(a[0].into(), a[1].into(), a[2].into())
}

/// Gravity ("down") in the camera frame.
fn down_in_camera(world_to_camera: &Isometry3<f64>) -> Vector3<f64> {
    world_to_camera.rotation * Vector3::new(0.0, 0.0, -1.0)
}

/// The active target's angle in the rune plane from the detection's camera-frame points, as
/// the predictor computes it: the plane's y is gravity "down" projected into the plane, x is
/// y × (into the plane), the angle runs from +x towards +y (the sim's plane coordinates).
fn measured_angle(out: &RuneTarget, world_to_camera: &Isometry3<f64>) -> f64 {
    let into = -v3(out.normal_camera).normalize();
    let down = down_in_camera(world_to_camera);
    let y = (down - into * down.dot(&into)).normalize();
    let x = y.cross(&into);
    let r = v3(out.target_camera) - v3(out.center_camera);
    r.dot(&y).atan2(r.dot(&x))
}

/// Shoots the active target dead centre at time `t` (it turns hit and another arm lights up;
/// the fifth hit activates the rune).
fn hit_active(arena: &Arena, t: f64) {
    let Some(mut r) = arena.world.rune() else {
        return;
    };
    r.update(t);
    let Some(k) = r.active() else {
        return;
    };
    let p = r.targets(t)[k];
    let n = r.plane().1 * Vector3::z();
    r.score_segment(p - n * 0.3, t, p + n * 0.3, t);
}

/// Scores one detection against the truth of its frame (the counts into `stats`); the errors
/// when the detection is of the active target, which is in view.
fn score(
    arena: &Arena,
    cfg: &Config,
    truth: &Truth,
    out: &RuneTarget,
    stats: &mut Stats,
) -> Option<FrameErr> {
    let t = truth.exposure_time_s;
    let world_to_camera = arena.camera_to_base_at(t).inverse();
    let c = &cfg.camera;
    let project = |p: &Point3<f64>| {
        let q = world_to_camera * p;
        (q, [c.fx * q.x / q.z + c.cx, c.fy * q.y / q.z + c.cy])
    };
    let rune = arena.world.rune().expect("a rune arena");
    let (center_base, plane) = rune.plane();
    let a = truth.rune_active as usize;
    if a >= 5 {
        stats.wrong += (out.valid == 1) as usize; // activated: nothing to hit
        return None;
    }
    let (center_cam, center_px) = project(&center_base);
    let (target_cam, target_px) = project(&rune.targets(t)[a]);
    let inside = |p: [f64; 2], margin: f64| {
        p[0] >= margin
            && p[1] >= margin
            && p[0] <= f64::from(c.width) - 1.0 - margin
            && p[1] <= f64::from(c.height) - 1.0 - margin
    };
    if !(inside(target_px, 0.15 * c.fx / target_cam.z + 2.0)
        && inside(center_px, 0.06 * c.fx / center_cam.z + 2.0))
    {
        return None;
    }
    stats.in_view += 1;
    if out.valid == 0 {
        return None;
    }
    stats.found += 1;
    let d2 = |a: [f32; 2], b: [f64; 2]| (f64::from(a[0]) - b[0]).hypot(f64::from(a[1]) - b[1]);
    let target_err = d2(out.target_px, target_px);
    if target_err > 0.1 * c.fx / target_cam.z {
        stats.wrong += 1;
        return None;
    }
    let truth_angle = rune.arm_angle(a, t);
    let normal_truth = world_to_camera.rotation * (plane * -Vector3::z());
    let hits = truth.rune_states.iter().filter(|s| **s == 2).count();
    Some(FrameErr {
        target_px: target_err,
        center_px: d2(out.center_px, center_px),
        distance_rel: v3(out.center_camera).norm() / center_cam.coords.norm() - 1.0,
        target_m: (v3(out.target_camera) - target_cam.coords).norm(),
        normal_deg: v3(out.normal_camera).angle(&normal_truth).to_degrees(),
        angle_deg: wrap_pi(measured_angle(out, &world_to_camera) - truth_angle).to_degrees(),
        truth_angle,
        hits,
        hit_ok: usize::from(out.hit_arms) == hits,
    })
}

/// Renders `setup.frames` frames `setup.dt` apart of the arena `cfg` describes (after `edit`),
/// shooting the active target every 0.6 s but every sixth time, and scores each detection.
fn run(cfg: &Config, setup: Setup, edit: impl Fn(&mut Arena)) -> Stats {
    let mut arena = Arena::new(cfg);
    edit(&mut arena);
    let mut det = RuneDetector::new(&cfg.detector, &cfg.camera).unwrap();
    det.set_pnp_method(setup.method);
    let (w, h) = (cfg.camera.width, cfg.camera.height);
    let bayer = cfg.camera.pixel_format == CameraPixelFormat::BayerRg8;
    let (stride, format) = if bayer {
        (w as usize, PixelFormat::BayerRg8)
    } else {
        (w as usize * 3, PixelFormat::Bgr8)
    };
    let mut buf = vec![0u8; stride * h as usize];
    let mut stats = Stats::default();
    let mut shot = 0;
    for i in 0..setup.frames {
        let t = i as f64 * setup.dt;
        while 0.3 + 0.6 * shot as f64 <= t {
            if shot % 6 != 5 {
                hit_active(&arena, 0.3 + 0.6 * shot as f64);
            }
            shot += 1;
        }
        arena.render(t, &mut buf, stride);
        let truth = arena.truth(t);
        let down = down_in_camera(&arena.camera_to_base_at(t).inverse());
        det.set_gravity(setup.gravity.then_some([down.x, down.y, down.z]));
        let mut out = RuneTarget::default();
        let own = cfg.sim.enemy_color.other();
        let frame = FrameView::new(&buf, w, h, stride as u32, format);
        det.detect_frame(frame, own, &mut out).unwrap();
        if out.valid == 1 {
            let n = v3(out.normal_camera);
            assert!((n.norm() - 1.0).abs() < 1e-4 && n.dot(&v3(out.center_camera)) < 0.0);
            // Bloom bends the ring's edges: the pose fits them less well (up to ~2 px).
            let reprojection_bound = if cfg.sim.optics.bloom > 0.0 { 3.0 } else { 1.0 };
            assert!(
                out.reprojection_error_px.is_finite()
                    && out.reprojection_error_px < reprojection_bound,
                "frame {i}: {out:?}"
            );

            assert!(out.hit_arms <= 4);
        }
        if let Some(e) = score(&arena, cfg, &truth, &out, &mut stats) {
            stats.errs.push(e);
        }
    }
    stats
}

fn name(c: &Case) -> String {
    format!("{:?} rune, enemy {:?}, {} m", c.mode, c.enemy, c.distance_m)
}

#[test]
fn small_and_big_runes_are_found_with_their_active_target_and_angle() {
    let mut all = Stats::default();
    for c in &CASES {
        let s = run(&config(c), DEFAULT_SETUP, |_| {});
        println!("{}", s.summary(&name(c)));
        assert!(s.in_view >= 100, "{}", s.summary(&name(c)));
        assert!(s.rate() >= 0.98, "{}", s.summary(&name(c)));
        assert_eq!(s.wrong, 0, "{}", s.summary(&name(c)));
        all.add(s);
    }
    let summary = all.summary("all");
    println!("{summary}");
    // The arms went all the way round and every number of hit arms was seen.
    let mut sectors = [false; 12];
    for e in &all.errs {
        sectors[(e.truth_angle.rem_euclid(TAU) / (TAU / 12.0)) as usize % 12] = true;
    }
    assert!(sectors.iter().all(|s| *s), "angles seen: {sectors:?}");
    for n in 0..=4 {
        assert!(
            all.errs.iter().any(|e| e.hits == n),
            "{n} hit arms never seen"
        );
    }
    let q = |f: fn(&FrameErr) -> f64, p: f64| pct(&all.col(f), p);
    assert!(q(|e| e.target_px, 0.95) < 0.1, "{summary}");
    assert!(q(|e| e.target_px, 1.0) < 0.3, "{summary}");
    // The logo's box edges are rendered to a quarter pixel (2×2 supersampling).
    assert!(q(|e| e.center_px, 0.95) < 0.4, "{summary}");
    assert!(q(|e| e.center_px, 1.0) < 0.5, "{summary}");
    assert!(q(|e| e.distance_rel.abs(), 0.95) < 0.005, "{summary}");
    assert!(q(|e| e.target_m, 0.95) < 0.02, "{summary}");
    assert!(q(|e| e.normal_deg, 0.95) < 3.0, "{summary}");
    assert!(all.hit_ok() >= 0.98, "{summary}");
    // The angle noise the predictor sees (the figure the bench needs).
    assert!(mean(&all.col(|e| e.angle_deg)).abs() < 0.05, "{summary}");
    assert!(all.angle_std() < 0.12, "{summary}");
    assert!(all.angle_p95() < 0.25, "{summary}");
    assert!(q(|e| e.angle_deg.abs(), 1.0) < 0.5, "{summary}");
}

#[test]
fn without_gravity_the_planar_ambiguity_costs_angle_accuracy() {
    // Small rune at 9 m: the face is small, so either tilt of IPPE fits about as well.
    let c = CASES[2];
    let cfg = config(&c);
    let setup = Setup {
        frames: 70,
        dt: 0.115,
        ..DEFAULT_SETUP
    };
    let with = run(&cfg, setup, |_| {});
    println!("{}", with.summary("IPPE, gravity known"));
    for method in [RunePnpMethod::Ippe, RunePnpMethod::Iterative] {
        let s = run(
            &cfg,
            Setup {
                method,
                gravity: false,
                ..setup
            },
            |_| {},
        );
        let summary = s.summary(&format!("{method:?}, no gravity"));
        println!("{summary}");
        assert!(s.rate() >= 0.98 && s.wrong == 0, "{summary}");
        assert!(s.angle_p95() < 1.5, "{summary}");
        assert!(s.angle_std() > with.angle_std(), "{summary}");
    }
}

#[test]
fn exposure_bayer_frames_and_lights_of_our_own_colour() {
    let c = CASES[4];
    let setup = Setup {
        frames: 45,
        dt: 0.15,
        ..DEFAULT_SETUP
    };
    let check = |what: &str, s: &Stats| {
        let summary = s.summary(what);
        println!("{summary}");
        assert!(s.in_view >= 30, "{summary}");
        assert!(s.rate() >= 0.95, "{summary}");
        assert_eq!(s.wrong, 0, "{summary}");
        assert!(s.angle_p95() < 0.6, "{summary}");
    };
    for exposure_us in [1800.0, 4000.0] {
        let mut cfg = config(&c);
        cfg.camera.exposure_us = exposure_us;
        check(
            &format!("exposure {exposure_us} µs"),
            &run(&cfg, setup, |_| {}),
        );
    }
    let mut cfg = config(&c);
    cfg.camera.pixel_format = CameraPixelFormat::BayerRg8;
    check("Bayer RG8", &run(&cfg, setup, |_| {}));
    // A lamp, a light bar and a strip lit in our own colour in front of and around the rune.
    let cfg = config(&c);
    let (core, glow) = bar_colors(c.enemy.other());
    let light = |kind, at: [f64; 3], core_half: [f64; 2]| {
        let center = Point3::from(at);
        let z = center.coords.normalize();
        let y = (Vector3::new(0.0, 0.0, -1.0) - z * -z.z).normalize();
        Distractor {
            kind,
            center,
            rotation: Rotation3::from_basis_unchecked(&[y.cross(&z), y, z]),
            core_half,
            glow_m: 0.009,
            core,
            glow,
            white: false,
        }
    };
    let own = [
        light(LightKind::Lamp, [6.0, 0.5, 0.7], [0.04, 0.04]),
        light(LightKind::Bar, [6.5, -0.45, 1.3], [0.006, 0.03]),
        light(LightKind::Strip, [6.8, 0.0, 0.1], [0.4, 0.006]),
    ];
    let s = run(&cfg, setup, |arena| arena.distractors.extend(own));
    check("own-colour lights", &s);
}

#[test]
fn robot_scenes_show_no_rune() {
    let mut scenes = Vec::new();
    for (kind, color) in [
        (RobotKind::Standard, ArmorColor::Red),
        (RobotKind::Hero, ArmorColor::Blue),
        (RobotKind::Outpost, ArmorColor::Red),
    ] {
        let mut cfg = Config::default();
        cfg.sim.kind = kind;
        cfg.sim.enemy_color = color;
        cfg.sim.scenario = Scenario::Spin;
        cfg.sim.spin_rad_s = 2.0;
        cfg.sim.distance_m = 4.0;
        scenes.push(cfg);
    }
    scenes.push(
        Config::load(Some(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/scenarios/several-robots.toml"
        ))))
        .unwrap(),
    );
    for cfg in &scenes {
        let mut arena = Arena::new(cfg);
        let mut det = RuneDetector::new(&cfg.detector, &cfg.camera).unwrap();
        let (w, h) = (cfg.camera.width, cfg.camera.height);
        let stride = w as usize * 3;
        let mut buf = vec![0u8; stride * h as usize];
        for i in 0..20 {
            arena.render(i as f64 * 0.1, &mut buf, stride);
            // Neither the enemy's lights nor the friendly robot's are a rune.
            for color in [ArmorColor::Red, ArmorColor::Blue] {
                let mut out = RuneTarget {
                    valid: 1,
                    ..RuneTarget::default()
                };
                det.detect(&buf, w, h, stride as u32, color, &mut out)
                    .unwrap();
                assert_eq!(out, RuneTarget::default(), "{:?} frame {i}", cfg.sim.kind);
            }
        }
    }
}

#[test]
fn bad_geometry_is_a_typed_error_and_clears_the_output() {
    let cfg = Config::default();
    let mut det = RuneDetector::new(&cfg.detector, &cfg.camera).unwrap();
    let mut out = RuneTarget {
        valid: 1,
        hit_arms: 3,
        ..RuneTarget::default()
    };
    let buf = vec![0u8; 1000];
    let err = det
        .detect(&buf, 1440, 1080, 4320, ArmorColor::Blue, &mut out)
        .unwrap_err();
    assert!(
        matches!(err, DetectError::BufferSize { len: 1000, .. }),
        "{err}"
    );
    assert_eq!(out, RuneTarget::default());
    let err = det
        .detect(&buf, 100, 10, 200, ArmorColor::Blue, &mut out)
        .unwrap_err();
    assert!(matches!(err, DetectError::BadStride { .. }), "{err}");
    let err = det
        .detect(&[], 0, 10, 0, ArmorColor::Blue, &mut out)
        .unwrap_err();
    assert!(matches!(err, DetectError::BadSize { .. }), "{err}");
    let err = det
        .detect_frame(
            FrameView::new(&buf, 10, 10, 10, PixelFormat::Mono8),
            ArmorColor::Blue,
            &mut out,
        )
        .unwrap_err();
    assert!(matches!(err, DetectError::UnsupportedFormat(_)), "{err}");
    // An empty frame is no rune, not an error.
    let grey = vec![24u8; 320 * 240 * 3];
    det.detect(&grey, 320, 240, 960, ArmorColor::Red, &mut out)
        .unwrap();
    assert_eq!(out, RuneTarget::default());
}

#[test]
fn under_bloom_the_target_and_logo_pixels_stay_right_though_the_pose_tilts() {
    // The match scenarios' bloom (sim.optics.bloom = 1): the lit strip and the hit arms glow
    // into the 30 px ring, whose ellipse then tilts the frame's PnP normal by degrees. The
    // predictor reads the target on its line of sight through the fused plane, which needs
    // the pixels to stay right: they do.
    let c = CASES[0];
    let setup = Setup {
        frames: 60,
        dt: 0.15,
        ..DEFAULT_SETUP
    };
    let mut cfg = config(&c);
    cfg.sim.optics.bloom = 1.0;
    let s = run(&cfg, setup, |_| {});
    let summary = s.summary(&format!("bloom 1.0, {}", name(&c)));
    println!("{summary}");
    assert!(
        s.in_view >= 40 && s.rate() >= 0.9 && s.wrong == 0,
        "{summary}"
    );
    assert!(pct(&s.col(|e| e.target_px), 0.95) < 0.5, "{summary}");
    assert!(pct(&s.col(|e| e.center_px), 0.95) < 0.5, "{summary}");
}
