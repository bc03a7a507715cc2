//! Live parameters (`hawkeye params`, `hawkeye set [--save]`) and `hawkeye restart STAGE`
//! re-reading the config file, against the real pipeline on the simulated arena.

use hawkeye_e2e::{all_running, stage, Harness};
use hawkeye_shared::messages::AimCommand;
use hawkeye_shared::services::{self, Ipc};
use iceoryx2::port::subscriber::Subscriber;
use std::path::Path;
use std::time::{Duration, Instant};

/// How many of the next `n` aim commands fire, after skipping `skip` (commands of lists the
/// predictor took before a change); panics when the pipeline stops answering.
fn fires(aims: &Subscriber<Ipc, AimCommand, ()>, skip: usize, n: usize) -> usize {
    while let Ok(Some(_)) = aims.receive() {}
    let (mut seen, mut fired) = (0, 0);
    let start = Instant::now();
    while seen < skip + n {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "only {seen} aim commands in 60 s"
        );
        match aims.receive() {
            Ok(Some(cmd)) => {
                if seen >= skip && cmd.payload().fire == 1 {
                    fired += 1;
                }
                seen += 1;
            }
            _ => std::thread::sleep(Duration::from_millis(2)),
        }
    }
    fired
}

/// Runs `hawkeye ARGS`; returns (success, stdout, stderr).
fn hawkeye(h: &Harness, cfg: &Path, args: &[&str]) -> (bool, String, String) {
    let out = h.hawkeye(cfg, args).output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `hawkeye params --json`.
fn params(h: &Harness, cfg: &Path) -> serde_json::Value {
    let (ok, out, err) = hawkeye(h, cfg, &["params", "--json"]);
    assert!(ok, "{err}");
    serde_json::from_str(&out).unwrap()
}

/// The row of `key` in `hawkeye params --json`.
fn param(h: &Harness, cfg: &Path, key: &str) -> serde_json::Value {
    let v = params(h, cfg);
    v["params"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["key"] == key)
        .unwrap_or_else(|| panic!("no {key} in {v}"))
        .clone()
}

fn restart(h: &Harness, cfg: &Path, name: &str, restarts: u64) {
    let (ok, _, err) = hawkeye(h, cfg, &["restart", name]);
    assert!(ok, "{err}");
    h.wait_status(cfg, Duration::from_secs(30), |s| {
        stage(s, name)["restarts"] == restarts && all_running(s)
    })
    .unwrap_or_else(|| panic!("{name} did not come back"));
}

/// Widening the shooter's dispersion allowance (a fire tolerance) live stops fire from the
/// predictor's next list; a bad value is refused and changes nothing; a restart of the stage
/// forgets an unsaved value and keeps a saved one, which `set --save` wrote into the file in
/// place with its comments.
#[test]
fn a_live_fire_tolerance_stops_fire_and_survives_a_restart_only_when_saved() {
    let mut h = Harness::new("live");
    let cfg = h.config(
        "# my robot\n[predictor]\n# tuned on the range\ndispersion_mrad = 1.5 # measured\n",
    );
    let _run = h.spawn_run(&cfg, &["--duration", "240"]);
    h.wait_status(&cfg, Duration::from_secs(30), all_running)
        .expect("pipeline up");
    let node = services::create_node(&h.instance, "live-test-probe").unwrap();
    let aims = services::aim_service(&node)
        .unwrap()
        .subscriber_builder()
        .buffer_size(64)
        .create()
        .unwrap();
    assert!(fires(&aims, 0, 300) > 0, "the pipeline never fires");
    let row = param(&h, &cfg, "predictor.dispersion_mrad");
    assert_eq!(
        (&row["value"], &row["live"], &row["stage"]),
        (&1.5.into(), &true.into(), &"predictor".into())
    );

    let (ok, out, err) = hawkeye(&h, &cfg, &["set", "predictor.dispersion_mrad", "100"]);
    assert!(ok, "{err}");
    assert!(out.contains("predictor.dispersion_mrad = 100"), "{out}");
    assert_eq!(fires(&aims, 10, 200), 0, "still firing after the change");
    // The predictor reports the change in effect.
    let v = params(&h, &cfg);
    let predictor = v["live_stages"]
        .as_array()
        .and_then(|a| a.iter().find(|s| s["stage"] == "predictor"))
        .unwrap_or_else(|| panic!("no predictor in {v}"));
    assert_eq!(predictor["applied"], predictor["generation"], "{v}");
    assert_eq!(predictor["generation"], v["generation"], "{v}");
    let row = param(&h, &cfg, "predictor.dispersion_mrad");
    assert_eq!(
        (&row["value"], &row["changed"]),
        (&100.0.into(), &true.into())
    );

    // A bad value is refused with the reason and never reaches the stage.
    let (ok, _, err) = hawkeye(&h, &cfg, &["set", "predictor.dispersion_mrad", "-1"]);
    assert!(!ok);
    assert!(
        err.contains("predictor.dispersion_mrad") && err.contains("stays 100"),
        "{err}"
    );
    let (ok, _, err) = hawkeye(&h, &cfg, &["set", "predictor.mode", "baseline"]);
    assert!(!ok);
    assert!(
        err.contains("not live") && err.contains("hawkeye restart predictor"),
        "{err}"
    );
    let (ok, _, err) = hawkeye(&h, &cfg, &["set", "predictor.dispersion", "1"]);
    assert!(!ok && err.contains("there is no key"), "{err}");
    assert_eq!(param(&h, &cfg, "predictor.dispersion_mrad")["value"], 100.0);
    assert_eq!(fires(&aims, 0, 100), 0, "a refused value changed the stage");

    // Not saved: a restart of the predictor reads the file again.
    restart(&h, &cfg, "predictor", 1);
    assert_eq!(param(&h, &cfg, "predictor.dispersion_mrad")["value"], 1.5);
    assert!(fires(&aims, 10, 300) > 0, "no fire after the restart");

    // Saved: the file gets it in place, and a restart keeps it.
    let (ok, out, err) = hawkeye(
        &h,
        &cfg,
        &["set", "predictor.dispersion_mrad", "100", "--save"],
    );
    assert!(ok, "{err}");
    assert!(
        out.contains("saved predictor.dispersion_mrad = 100"),
        "{out}"
    );
    let text = std::fs::read_to_string(&cfg).unwrap();
    for kept in [
        "# my robot",
        "# tuned on the range",
        "dispersion_mrad = 100.0 # measured",
    ] {
        assert!(text.contains(kept), "lost {kept:?} in\n{text}");
    }
    restart(&h, &cfg, "predictor", 2);
    let row = param(&h, &cfg, "predictor.dispersion_mrad");
    assert_eq!(
        (&row["value"], &row["changed"]),
        (&100.0.into(), &false.into())
    );
    assert_eq!(fires(&aims, 10, 200), 0, "the saved value was lost");
}

/// `hawkeye restart STAGE` checks the edited file first: a bad value is refused naming the key,
/// the file and the line, and so is broken TOML, and the stage keeps running untouched; a good
/// edit is what the restarted stage runs with.
#[test]
fn a_bad_edit_is_refused_with_its_key_file_and_line_and_the_stage_is_left_alone() {
    let mut h = Harness::new("edit");
    let cfg = h.config("[detector]\nmin_label_confidence = 0.55\n");
    let run = h.spawn_run(&cfg, &["--duration", "120"]);
    let s = h
        .wait_status(&cfg, Duration::from_secs(30), all_running)
        .expect("pipeline up");
    let pid = stage(&s, "detector")["pid"].clone();
    let instance = format!("instance = \"{}\"\n", h.instance);

    std::fs::write(
        &cfg,
        format!("{instance}[detector]\nmin_label_confidence = 1.5\n"),
    )
    .unwrap();
    let out = h.hawkeye(&cfg, &["restart", "detector"]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "a configuration error: {err}");
    for says in [
        "detector.min_label_confidence",
        "line 3",
        &cfg.display().to_string(),
        "keeps running",
    ] {
        assert!(err.contains(says), "{says:?} not in {err}");
    }
    std::fs::write(
        &cfg,
        format!("{instance}[detector\nbinary_threshold = 90\n"),
    )
    .unwrap();
    let (ok, _, err) = hawkeye(&h, &cfg, &["restart", "detector"]);
    assert!(!ok && err.contains("line 2"), "{err}");
    let s = h.status(&cfg).expect("status");
    assert_eq!(stage(&s, "detector")["pid"], pid);
    assert_eq!(stage(&s, "detector")["restarts"], 0);
    assert_eq!(
        param(&h, &cfg, "detector.min_label_confidence")["value"],
        0.55
    );

    // The same bad value live is refused too, before it reaches the detector.
    let (ok, _, err) = hawkeye(&h, &cfg, &["set", "detector.min_label_confidence", "1.5"]);
    assert!(!ok && err.contains("[0, 1]"), "{err}");

    std::fs::write(
        &cfg,
        format!("{instance}[detector]\nmin_label_confidence = 0.7\n"),
    )
    .unwrap();
    restart(&h, &cfg, "detector", 1);
    assert_eq!(
        param(&h, &cfg, "detector.min_label_confidence")["value"],
        0.7
    );

    // The live-parameter service goes with the pipeline.
    let (ok, _, err) = hawkeye(&h, &cfg, &["stop"]);
    assert!(ok, "{err}");
    assert!(h.wait_output(run, Duration::from_secs(20)).status.success());
    assert!(h.shm_files().is_empty(), "left behind: {:?}", h.shm_files());
}
