//! The detector against the simulated arena's ground truth: every robot kind spinning slowly (so
//! plates pass every yaw), several robots at once — recall up to 60° of view angle, labels,
//! corner and position accuracy, false positives.

use hawkeye_detector::Detector;
use hawkeye_shared::config::{RobotKind, Scenario};
use hawkeye_shared::messages::{ArmorColor, ArmorList};
use hawkeye_shared::Config;
use hawkeye_sim::truth::match_detections;
use hawkeye_sim::Arena;

/// Plates seen within this angle of head-on must be found.
const MAX_VIEW_ANGLE_DEG: f32 = 60.0;

#[derive(Debug, Default)]
struct Score {
    within_60: u32,
    found_within_60: u32,
    matched: u32,
    label_ok: u32,
    matched_within_60: u32,
    label_ok_within_60: u32,
    false_pos: u32,
    worst_corner_px: f64,
    worst_rel_pos: f64,
}

fn run(cfg: &Config, times: &[f64]) -> Score {
    let mut arena = Arena::new(cfg);
    let mut det = Detector::new(&cfg.detector, &cfg.camera).unwrap();
    let (w, h) = (cfg.camera.width, cfg.camera.height);
    let stride = w as usize * 3;
    let mut buf = vec![0u8; stride * h as usize];
    let mut s = Score::default();
    for &t in times {
        arena.render(t, &mut buf, stride);
        let truth = arena.truth(t);
        let mut list = ArmorList::default();
        det.detect(&buf, w, h, stride as u32, cfg.sim.enemy_color, &mut list)
            .unwrap();
        let m = match_detections(&truth, &list, cfg.sim.enemy_color);
        for (angle, found) in &m.by_angle {
            if *angle <= MAX_VIEW_ANGLE_DEG {
                s.within_60 += 1;
                s.found_within_60 += *found as u32;
            }
        }
        s.matched += m.matched.len() as u32;
        // Unlabelled pairs beyond the visibility cone are reported too (the predictor ignores
        // label 0); only labelled detections without a plate count as false positives.
        s.false_pos += list
            .armors()
            .iter()
            .filter(|a| a.label != 0)
            .count()
            .saturating_sub(m.matched.len()) as u32;
        for p in &m.matched {
            s.label_ok += p.label_ok as u32;
            if p.view_angle_deg <= MAX_VIEW_ANGLE_DEG {
                s.matched_within_60 += 1;
                s.label_ok_within_60 += p.label_ok as u32;
            }
            s.worst_corner_px = s.worst_corner_px.max(p.corner_err_px);
            s.worst_rel_pos = s.worst_rel_pos.max(p.position_err_m / p.distance_m);
        }
    }
    s
}

fn times(n: usize, dt: f64) -> Vec<f64> {
    (0..n).map(|i| i as f64 * dt).collect()
}

#[test]
fn every_kind_is_found_up_to_60_degrees_with_its_label() {
    for (kind, color) in [
        (RobotKind::Standard, ArmorColor::Red),
        (RobotKind::Hero, ArmorColor::Blue),
        (RobotKind::Balance, ArmorColor::Red),
        (RobotKind::Outpost, ArmorColor::Blue),
        (RobotKind::Sentry, ArmorColor::Red),
    ] {
        let mut cfg = Config::default();
        cfg.sim.kind = kind;
        cfg.sim.enemy_color = color;
        cfg.sim.scenario = Scenario::Spin;
        cfg.sim.spin_rad_s = 1.0;
        cfg.sim.distance_m = 4.0;
        let s = run(&cfg, &times(63, 0.1));
        let recall = s.found_within_60 as f64 / s.within_60 as f64;
        let labels = s.label_ok_within_60 as f64 / s.matched_within_60 as f64;
        let labels_all = s.label_ok as f64 / s.matched as f64;
        assert!(s.within_60 >= 40, "{kind:?}: {s:?}");
        assert!(recall >= 0.99, "{kind:?}: recall {recall:.3} {s:?}");
        assert!(labels >= 0.99, "{kind:?}: label accuracy {labels:.3} {s:?}");
        assert!(
            labels_all >= 0.9,
            "{kind:?}: up to 75°: {labels_all:.3} {s:?}"
        );
        assert_eq!(s.false_pos, 0, "{kind:?}: {s:?}");
        assert!(s.worst_corner_px < 1.5, "{kind:?}: {s:?}");
        assert!(s.worst_rel_pos < 0.06, "{kind:?}: {s:?}");
    }
}

#[test]
fn several_robots_are_all_found_and_the_friendly_one_is_not() {
    let cfg = Config::load(Some(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/scenarios/several-robots.toml"
    ))))
    .unwrap();
    let s = run(&cfg, &times(40, 0.05));
    assert!(s.within_60 >= 120, "{s:?}");
    assert_eq!(s.found_within_60, s.within_60, "{s:?}");
    assert_eq!(s.false_pos, 0, "the friendly robot is not reported: {s:?}");
    assert!(s.label_ok as f64 >= 0.9 * s.matched as f64, "{s:?}");
    assert!(s.worst_rel_pos < 0.06, "{s:?}");
}
