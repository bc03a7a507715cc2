//! `hawkeye record` and `hawkeye replay` against the real pipeline on the simulated arena: a
//! recording reads back with the mcap crate's own reader (Foxglove image schema, hawkeye's
//! channels, the config record), replays fast twice to the same digest and to the armor lists
//! that were recorded, and a recorder killed mid-recording leaves a file readable up to its
//! last chunk. Each test runs on its own instances and leaves nothing in /dev/shm.

use hawkeye_e2e::{all_running, binary, json_of, Harness};
use hawkeye_record::msgs::{self, topic};
use hawkeye_record::reader::Recording;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The arena at 50 fps in Bayer RG8 (1 byte a pixel keeps the files small).
const ARENA: &str = "[camera]\npixel_format = \"bayer_rg8\"\nfps = 50.0\n";

/// `hawkeye replay FILE --fast --json [extra]` on the private instance of `h`.
fn replay(h: &Harness, file: &Path, extra: &[&str]) -> Output {
    Command::new(binary("hawkeye"))
        .arg("replay")
        .arg(file)
        .args(["--fast", "--json", "--instance", &h.instance])
        .args(extra)
        .env("HAWKEYE_LOG", "info")
        .stdin(Stdio::null())
        .output()
        .expect("running hawkeye replay")
}

/// Topics and messages per topic of an MCAP file, read with the mcap crate alone (what
/// Foxglove and other tools see), plus the schema of each topic.
struct Contents {
    messages: BTreeMap<String, u64>,
    schemas: BTreeMap<String, (String, String)>,
    first_image: Option<Vec<u8>>,
}

fn read_with_mcap(bytes: &[u8]) -> (Contents, Option<String>) {
    let mut c = Contents {
        messages: BTreeMap::new(),
        schemas: BTreeMap::new(),
        first_image: None,
    };
    let stream =
        mcap::MessageStream::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())
            .expect("an MCAP start");
    for m in stream {
        let m = match m {
            Ok(m) => m,
            Err(e) => return (c, Some(e.to_string())),
        };
        let t = m.channel.topic.clone();
        *c.messages.entry(t.clone()).or_insert(0) += 1;
        if let Some(s) = &m.channel.schema {
            c.schemas
                .insert(t.clone(), (s.name.clone(), s.encoding.clone()));
        }
        if t == topic::FRAME_RAW && c.first_image.is_none() {
            c.first_image = Some(m.data.to_vec());
        }
    }
    (c, None)
}

/// Records about 10 s of the arena (the recorder started first, so it sees the pipeline from
/// its first frame), reads the file back with the mcap crate, and replays it fast twice:
/// the same digest both times, one armor list and one aim command per frame, every armor
/// list of a recorded frame equal to the recorded one, and, when the detector skipped no
/// frame while recording, every aim command too.
#[test]
fn a_recording_of_the_arena_replays_fast_twice_to_the_same_digest_and_the_recorded_lists() {
    let mut h = Harness::new("rec");
    let cfg = h.config(ARENA);
    let file = h.dir.path().join("arena.mcap");
    let recorder = h
        .hawkeye(
            &cfg,
            &[
                "record",
                "--out",
                file.to_str().unwrap(),
                "--duration",
                "10",
                "--json",
            ],
        )
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawning hawkeye record");
    let run = h.spawn_run(&cfg, &["--duration", "11"]);
    let rec_out = recorder.wait_with_output().expect("hawkeye record");
    let summary = json_of(&rec_out, "hawkeye record");
    let run_out = h.wait_output(run, Duration::from_secs(60));
    assert!(run_out.status.success(), "hawkeye run failed");

    for key in [
        "file",
        "duration_s",
        "frames_recorded",
        "frames_dropped",
        "messages",
        "bytes",
    ] {
        assert!(summary.get(key).is_some(), "{key} missing from {summary}");
    }
    let frames = summary["frames_recorded"].as_u64().unwrap();
    assert!(frames > 0, "{summary}");
    let bytes = std::fs::read(&file).unwrap();
    assert_eq!(summary["bytes"].as_u64(), Some(bytes.len() as u64));

    // What any MCAP tool sees.
    let (c, error) = read_with_mcap(&bytes);
    assert_eq!(error, None, "a finished recording reads to its end");
    assert_eq!(c.messages.get(topic::FRAME_RAW), Some(&frames));
    assert_eq!(c.messages.get(topic::FRAME_HEADER), Some(&frames));
    for t in [topic::META, topic::MCU_STATE, topic::ARMORS, topic::AIM] {
        assert!(
            c.messages.get(t).is_some_and(|n| *n > 0),
            "no {t}: {:?}",
            c.messages
        );
    }
    assert!(
        c.messages[topic::MCU_STATE] > c.messages[topic::META],
        "states at 1 kHz"
    );
    assert_eq!(
        summary["messages"].as_u64(),
        Some(c.messages.values().sum::<u64>())
    );
    assert_eq!(
        c.schemas[topic::FRAME_RAW],
        (
            "foxglove_msgs/msg/RawImage".to_string(),
            "ros2msg".to_string()
        )
    );
    assert_eq!(c.schemas[topic::ARMORS].0, "hawkeye_msgs/msg/ArmorList");
    let image = msgs::decode_raw_image(c.first_image.as_ref().unwrap()).unwrap();
    assert_eq!(
        (image.encoding, image.width, image.height),
        ("bayer_rggb8", 1440, 1080)
    );
    let summary_section = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let names: BTreeSet<String> = summary_section
        .metadata_indexes
        .iter()
        .map(|m| m.name.clone())
        .collect();
    assert!(names.contains(msgs::CONFIG_METADATA), "{names:?}");
    let rec = Recording::open(&file, false).unwrap();
    let first_seq = rec.frame_headers[0].seq;
    let recorded_cfg = hawkeye_shared::Config::from_toml_str(&rec.config_toml, "record").unwrap();
    assert_eq!(
        recorded_cfg.instance, h.instance,
        "the running pipeline's config"
    );

    // Two fast replays, each on its own private instance.
    let mut digests = Vec::new();
    for _ in 0..2 {
        let r = Harness::new("rpl");
        let out = json_of(&replay(&r, &file, &[]), "hawkeye replay");
        assert_eq!(out["frames"].as_u64(), Some(frames), "{out}");
        assert_eq!(out["armor_lists"].as_u64(), Some(frames), "{out}");
        assert_eq!(out["aim_commands"].as_u64(), Some(frames), "{out}");
        let compared = out["recorded"]["armor_lists_compared"].as_u64().unwrap();
        assert!(compared > 0, "{out}");
        assert_eq!(
            out["recorded"]["armor_lists_equal"].as_u64(),
            Some(compared),
            "every recorded armor list comes back: {out}"
        );
        // With the pipeline recorded from its first frame, no frame dropped by the recorder
        // and every frame's list recorded (the detector skipped none), the replay's predictor
        // sees what the robot's saw: every command comes back too.
        if first_seq == 0 && summary["frames_dropped"] == 0 && compared == frames {
            assert_eq!(
                out["recorded"]["aim_commands_equal"], out["recorded"]["aim_commands_compared"],
                "{out}"
            );
        }
        // Under its own configuration nothing changed.
        let p = &out["changes"]["plates"];
        assert_eq!(p["frames"].as_u64(), Some(compared), "{out}");
        assert!(p["plates_kept"].as_u64().unwrap() > 0, "{out}");
        assert_eq!(
            (p["plates_lost"].as_u64(), p["plates_new"].as_u64()),
            (Some(0), Some(0))
        );
        digests.push(out["digest"].as_str().unwrap().to_string());
        drop(r);
    }
    assert_eq!(digests[0], digests[1]);

    // --config --compare: a binarisation threshold no light bar passes loses every plate, and
    // the fire decisions with them; the report says so.
    let r = Harness::new("rpl");
    let blind = h.dir.path().join("blind.toml");
    std::fs::write(
        &blind,
        format!("{ARENA}[detector]\nbinary_threshold = 255\n"),
    )
    .unwrap();
    let out = replay(
        &r,
        &file,
        &["--config", blind.to_str().unwrap(), "--compare"],
    );
    let text = String::from_utf8_lossy(&out.stderr).to_string();
    let out = json_of(&out, "hawkeye replay --compare");
    let p = &out["changes"]["plates"];
    let recorded = p["plates_recorded"].as_u64().unwrap();
    assert!(recorded > 0, "{out}");
    assert_eq!(p["plates_lost"].as_u64(), Some(recorded), "{out}");
    assert_eq!(p["plates_replayed"].as_u64(), Some(0), "{out}");
    let a = &out["changes"]["aim"];
    assert_eq!(a["fire_replayed"].as_u64(), Some(0), "{out}");
    assert_eq!(a["fire_stopped"], a["fire_recorded"], "{out}");
    assert!(
        text.contains("plates") && text.contains(&format!("lost {recorded}")),
        "the printed report: {text}"
    );
    drop(r);

    // A time range replays the frames within it only.
    let r = Harness::new("rpl");
    let part = json_of(
        &replay(&r, &file, &["--from", "2", "--to", "4"]),
        "replay range",
    );
    let n = part["frames"].as_u64().unwrap();
    assert!(n > 0 && n < frames, "{part}");
    assert!(r.shm_files().is_empty(), "replay left {:?}", r.shm_files());
}

/// A recorder SIGKILLed mid-recording leaves a file the mcap reader reads up to its last
/// complete chunk; `replay` refuses it as truncated, naming the footer, and replays it with
/// `--partial`. A file that is not MCAP is refused naming the missing magic.
#[test]
fn a_recorder_killed_mid_recording_leaves_a_file_readable_up_to_its_last_chunk() {
    let mut h = Harness::new("crash");
    let cfg = h.config(ARENA);
    h.spawn_run(&cfg, &["--duration", "60"]);
    assert!(
        h.wait_status(&cfg, Duration::from_secs(30), all_running)
            .is_some(),
        "the pipeline did not come up"
    );
    let file = h.dir.path().join("crash.mcap");
    let mut recorder = h
        .hawkeye(
            &cfg,
            &[
                "record",
                "--out",
                file.to_str().unwrap(),
                "--duration",
                "120",
            ],
        )
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawning hawkeye record");
    // Kill it once at least a few frames are in complete chunks.
    let start = Instant::now();
    loop {
        let frames = Recording::open(&file, true).map_or(0, |r| r.raw_frames);
        if frames >= 5 {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "nothing recorded"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    recorder.kill().unwrap();
    recorder.wait().unwrap();

    let bytes = std::fs::read(&file).unwrap();
    let (c, _end) = read_with_mcap(&bytes);
    assert!(c.messages.get(topic::FRAME_RAW).is_some_and(|n| *n >= 5));
    assert!(c.messages.get(topic::MCU_STATE).is_some_and(|n| *n > 0));

    let r = Harness::new("rpl");
    let refused = replay(&r, &file, &[]);
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(err.contains("truncated") && err.contains("footer"), "{err}");
    let out = json_of(&replay(&r, &file, &["--partial"]), "replay --partial");
    assert!(out["frames"].as_u64().unwrap() >= 5, "{out}");

    let foreign = h.dir.path().join("foreign.mcap");
    std::fs::write(&foreign, b"not a recording\n").unwrap();
    let refused = replay(&r, &foreign, &[]);
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(err.contains("MCAP magic"), "{err}");
    assert!(r.shm_files().is_empty(), "replay left {:?}", r.shm_files());
}

/// The file of `dir` whose name ends with `suffix`, once one is complete (readable to its
/// footer), within `timeout`.
fn wait_for_dump(dir: &Path, suffix: &str, timeout: Duration) -> std::path::PathBuf {
    let start = Instant::now();
    loop {
        let found = std::fs::read_dir(dir).unwrap().flatten().find(|e| {
            e.file_name().to_string_lossy().ends_with(suffix)
                && Recording::open(&e.path(), false).is_ok()
        });
        if let Some(e) = found {
            return e.path();
        }
        assert!(
            start.elapsed() < timeout,
            "no complete *{suffix} in {}",
            dir.display()
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// A ring recorder keeps the last seconds in memory and writes them when asked
/// (`hawkeye record --dump`) and when a stage restarts; each dump is a complete recording of
/// about the ring's length, ending at the trigger.
#[test]
fn a_ring_recorder_writes_its_last_seconds_when_asked_and_when_a_stage_restarts() {
    let mut h = Harness::new("ring");
    let cfg = h.config(ARENA);
    h.spawn_run(&cfg, &["--duration", "90"]);
    assert!(
        h.wait_status(&cfg, Duration::from_secs(30), all_running)
            .is_some(),
        "the pipeline did not come up"
    );
    let dir = h.dir.path().join("dumps");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("ring.mcap");
    let recorder = h
        .hawkeye(
            &cfg,
            &[
                "record",
                "--out",
                out.to_str().unwrap(),
                "--ring",
                "2",
                "--dump-on",
                "restart",
                "--json",
            ],
        )
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawning hawkeye record --ring");
    // Fill the ring, then ask.
    std::thread::sleep(Duration::from_secs(4));
    assert!(!out.exists(), "a ring recorder writes nothing unasked");
    let asked = h.hawkeye(&cfg, &["record", "--dump"]).output().unwrap();
    assert!(
        asked.status.success(),
        "{}",
        String::from_utf8_lossy(&asked.stderr)
    );
    let requested = wait_for_dump(&dir, "-request.mcap", Duration::from_secs(20));
    // A restart of the detector dumps too.
    let restarted = h.hawkeye(&cfg, &["restart", "detector"]).output().unwrap();
    assert!(restarted.status.success());
    let crashed = wait_for_dump(&dir, "-restart-detector.mcap", Duration::from_secs(30));

    let pid = nix::unistd::Pid::from_raw(recorder.id() as i32);
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGINT).unwrap();
    let summary = json_of(
        &recorder.wait_with_output().unwrap(),
        "hawkeye record --ring",
    );
    let dumps = summary["dumps"].as_array().expect("dumps");
    assert_eq!(dumps.len(), 2, "{summary}");
    for (d, path) in dumps.iter().zip([&requested, &crashed]) {
        assert_eq!(
            d["file"].as_str(),
            Some(path.to_str().unwrap()),
            "{summary}"
        );
        let rec = Recording::open(path, false).expect("a complete recording");
        rec.require_raw_frames().unwrap();
        // About two seconds of frames at 50 fps: more than one second's, no more than the ring.
        let frames = rec.raw_frames;
        assert_eq!(d["frames"].as_u64(), Some(frames));
        assert!(
            (50..=105).contains(&frames),
            "{frames} frames in {}",
            path.display()
        );
        let t: Vec<u64> = rec
            .frame_headers
            .iter()
            .map(|h| h.stamps.captured_ns)
            .collect();
        let span_s = (t.last().unwrap() - t[0]) as f64 / 1e9;
        assert!(span_s <= 2.1, "{span_s} s in a ring of 2 s");
        assert!(!rec.armor_lists.is_empty() && !rec.states.is_empty());
    }
}

/// `[record] enabled = true`: the supervisor runs the recorder beside the stages (here a ring
/// of 2 s), shows it in `status`, starts it again when it dies without touching the stages,
/// and stops it with the pipeline.
#[test]
fn the_supervisor_runs_the_configured_recorder_and_starts_it_again_when_it_dies() {
    let mut h = Harness::new("side");
    let dir = h.dir.path().join("side");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("match.mcap");
    let cfg = h.config(&format!(
        "{ARENA}[record]\nenabled = true\nout = \"{}\"\nring_s = 2.0\n",
        out.display()
    ));
    let run = h.spawn_run(&cfg, &["--duration", "90"]);
    let s = h
        .wait_status(&cfg, Duration::from_secs(30), |s| {
            all_running(s) && s["recorder"]["pid"].is_u64()
        })
        .expect("the pipeline and its recorder");
    let pid = s["recorder"]["pid"].as_u64().unwrap();
    std::thread::sleep(Duration::from_secs(3));
    let asked = h.hawkeye(&cfg, &["record", "--dump"]).output().unwrap();
    assert!(asked.status.success());
    let dump = wait_for_dump(&dir, "-request.mcap", Duration::from_secs(20));
    assert!(Recording::open(&dump, false).unwrap().raw_frames > 0);

    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(pid as i32),
        nix::sys::signal::Signal::SIGKILL,
    )
    .unwrap();
    let s = h
        .wait_status(&cfg, Duration::from_secs(20), |s| {
            s["recorder"]["restarts"] == 1
                && s["recorder"]["pid"].as_u64().is_some_and(|p| p != pid)
        })
        .expect("the recorder started again");
    for name in ["sensor", "detector", "predictor"] {
        assert_eq!(hawkeye_e2e::stage(&s, name)["restarts"], 0, "{s}");
    }
    let again = s["recorder"]["pid"].as_u64().unwrap() as i32;
    assert!(h
        .hawkeye(&cfg, &["stop"])
        .output()
        .unwrap()
        .status
        .success());
    let out = h.wait_output(run, Duration::from_secs(60));
    assert!(out.status.success());
    assert!(
        nix::sys::signal::kill(nix::unistd::Pid::from_raw(again), None).is_err(),
        "the recorder outlived the pipeline"
    );
}
