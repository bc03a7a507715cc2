//! The fuzz corpus and every crash the fuzzers found, replayed on stable: each file under
//! `fuzz/corpus/<target>/` and `fuzz/regressions/<target>/` for the decoders this crate owns
//! (the serial frames, the config file, `hawkeye set`'s key and value, the control socket's
//! request line) runs through the same
//! check as the fuzz target (`fuzz/checks/<target>.rs`, included here): the decoder returns a
//! value or a typed error and keeps its properties, never panics. How to fuzz:
//! docs/testing.md, "Fuzzing".

use std::path::{Path, PathBuf};

include!("../../fuzz/checks/serial_frames.rs");
include!("../../fuzz/checks/config_toml.rs");
include!("../../fuzz/checks/live_value.rs");
include!("../../fuzz/checks/control_request.rs");

/// The committed inputs of fuzz target `target`: its corpus and its regressions.
fn inputs(target: &str) -> Vec<PathBuf> {
    let fuzz = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz");
    let mut files = Vec::new();
    for dir in ["corpus", "regressions"] {
        let Ok(entries) = std::fs::read_dir(fuzz.join(dir).join(target)) else {
            continue;
        };
        files.extend(entries.map(|e| e.unwrap().path()).filter(|p| p.is_file()));
    }
    files.sort();
    files
}

/// Runs `check` on every input of `target`, naming the file that panics.
fn replay(target: &str, check: fn(&[u8])) {
    let files = inputs(target);
    assert!(!files.is_empty(), "no corpus for {target} under fuzz/");
    for f in files {
        let data = std::fs::read(&f).unwrap();
        if std::panic::catch_unwind(|| check(&data)).is_err() {
            panic!("{} fails its fuzz check", f.display());
        }
    }
}

#[test]
fn every_serial_corpus_and_regression_input_decodes_without_a_panic() {
    replay("serial_frames", check_serial_frames);
}

#[test]
fn every_config_corpus_and_regression_input_loads_or_is_refused_without_a_panic() {
    replay("config_toml", check_config_toml);
}

#[test]
fn every_live_value_corpus_and_regression_input_is_set_or_refused_without_a_panic() {
    replay("live_value", check_live_value);
}

#[test]
fn every_control_request_corpus_and_regression_input_decodes_or_is_refused_without_a_panic() {
    replay("control_request", check_control_request);
}

/// Writes the seed corpora of the `serial_frames`, `config_toml`, `live_value` and
/// `control_request` targets (small files: a few frames, the default config, a few `set` and
/// request lines). Run by hand to refresh
/// them: `cargo test -p hawkeye-shared --test fuzz_corpus -- --ignored`.
#[test]
#[ignore = "writes fuzz/corpus; run by hand"]
fn write_the_seed_corpus() {
    use hawkeye_shared::protocol::{AimCommandPacket, GimbalStatePacket};
    let fuzz = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus");
    let write = |target: &str, name: &str, bytes: &[u8]| {
        let dir = fuzz.join(target);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(name), bytes).unwrap();
    };
    let state = GimbalStatePacket {
        mcu_time_us: 0x0403_0201,
        q_w: 1.0,
        yaw_rate: 0.5,
        pitch_rate: -0.25,
        bullet_speed: 25.0,
        mode: 1,
        enemy_color: 1,
        ..Default::default()
    };
    let aim = AimCommandPacket {
        latency_us: 5000,
        yaw: 0.5,
        pitch: -0.125,
        fire: 1,
        target: 3,
        ..Default::default()
    };
    // The first byte picks the read size (value + 1 bytes).
    let with_split = |split: u8, frames: &[Vec<u8>]| {
        let mut v = vec![split];
        for f in frames {
            v.extend_from_slice(f);
        }
        v
    };
    write(
        "serial_frames",
        "state",
        &with_split(255, &[state.encode(7)]),
    );
    write("serial_frames", "aim", &with_split(255, &[aim.encode(255)]));
    let nan = GimbalStatePacket {
        q_w: f32::NAN,
        ..state
    };
    let fast = GimbalStatePacket {
        bullet_speed: 400.0,
        flags: 1,
        ..state
    };
    let mut garbage = vec![0xa5, 0x24, 0x00, 0x07, 0x00, 0x13, 0x37];
    garbage.extend_from_slice(&state.encode(8)[..20]);
    write(
        "serial_frames",
        "garbage-nan-fast-in-3-byte-reads",
        &with_split(
            2,
            &[garbage, nan.encode(9), fast.encode(10), state.encode(11)],
        ),
    );
    let mut flipped = state.encode(12);
    flipped[20] ^= 0x40;
    write(
        "serial_frames",
        "bad-crc-then-good-bytewise",
        &with_split(0, &[flipped, aim.encode(13)]),
    );

    for (name, line) in [
        ("status", "{\"cmd\":\"status\"}\n"),
        ("restart", "{\"cmd\":\"restart\",\"stage\":\"detector\"}\n"),
        ("params", "{\"cmd\":\"params\",\"stage\":\"predictor\"}"),
        (
            "set",
            "{\"cmd\":\"set\",\"key\":\"predictor.dispersion_mrad\",\"value\":\"3\"}",
        ),
        ("unknown-cmd", "{\"cmd\":\"reboot\"}"),
        ("not-json", "status please\n{\"cmd\":\"stop\"}"),
    ] {
        write("control_request", name, line.as_bytes());
    }

    write(
        "config_toml",
        "default.toml",
        hawkeye_shared::config::DEFAULT_TOML.as_bytes(),
    );
    write(
        "config_toml",
        "robot.toml",
        b"instance = \"robot\"\n[serial]\ndevice = \"/dev/ttyACM0\"\n[predictor]\ncoast_ms = 150.0\ndrag_17mm = [[0.0, 0.019], [20.0, 0.02]]\n[camera]\nsource = \"v4l2\"\n",
    );
    write(
        "config_toml",
        "unknown-key.toml",
        b"[predictor]\nlost_timout_ms = 300\n",
    );
    write(
        "config_toml",
        "bad-value.toml",
        b"[predictor]\nbullet_speed_m_s = nan\ndispersion_mrad = -1\n",
    );

    write(
        "live_value",
        "dispersion",
        b"predictor.dispersion_mrad\n100",
    );
    write("live_value", "negative", b"predictor.lost_timeout_ms\n-1");
    write("live_value", "not-live", b"predictor.mode\nbaseline");
    write("live_value", "string", b"serial.device\n/dev/ttyACM0");
    write("live_value", "huge", b"detector.binary_threshold\n1e400");
    write("live_value", "table", b"predictor\n{ a = 1 }");
}
