//! The fuzz corpus and every crash the fuzzer found for the recording reader, replayed on
//! stable: each file under `fuzz/corpus/mcap_reader/` and `fuzz/regressions/mcap_reader/`
//! runs through the same check as the fuzz target (`fuzz/checks/mcap_reader.rs`, included
//! here): the reader returns a recording or a typed error, never panics. How to fuzz:
//! docs/testing.md, "Fuzzing".

use std::path::{Path, PathBuf};

include!("../../fuzz/checks/mcap_reader.rs");

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz")
}

#[test]
fn every_mcap_corpus_and_regression_file_reads_or_is_refused_without_a_panic() {
    let mut files = Vec::new();
    for dir in ["corpus", "regressions"] {
        let Ok(entries) = std::fs::read_dir(fuzz_dir().join(dir).join("mcap_reader")) else {
            continue;
        };
        files.extend(entries.map(|e| e.unwrap().path()).filter(|p| p.is_file()));
    }
    files.sort();
    assert!(!files.is_empty(), "no corpus for mcap_reader under fuzz/");
    let tmp = tempfile::tempdir().unwrap();
    for f in files {
        let data = std::fs::read(&f).unwrap();
        if std::panic::catch_unwind(|| check_mcap_reader(tmp.path(), &data)).is_err() {
            panic!("{} fails its fuzz check", f.display());
        }
    }
}

/// Writes the seed corpus of the `mcap_reader` target: a small complete recording (two 16 × 8
/// Bayer frames with their headers, a list, a command, the config record), the same cut
/// before its footer, and one without frames. Run by hand to refresh the seeds:
/// `cargo test -p hawkeye-record --test fuzz_corpus -- --ignored`.
#[test]
#[ignore = "writes fuzz/corpus/mcap_reader; run by hand"]
fn write_the_mcap_seed_corpus() {
    use hawkeye_record::msgs::topic;
    use hawkeye_record::writer::{FrameMode, RecordingWriter, WriterOptions};
    use hawkeye_shared::messages::{AimCommand, ArmorList, FrameHeader, PixelFormat};
    let record = |frames: FrameMode, n: u64| {
        let mut w = RecordingWriter::new(
            std::io::Cursor::new(Vec::new()),
            WriterOptions {
                frames,
                jpeg_quality: 70,
            },
        )
        .unwrap();
        w.write_config("instance = \"seed\"\n", "seed").unwrap();
        for seq in 0..n {
            let h = FrameHeader {
                seq,
                width: 16,
                height: 8,
                stride: 16,
                pixel_format: PixelFormat::BayerRg8 as u32,
                ..Default::default()
            };
            let px: Vec<u8> = (0..128).map(|i| (i as u64 * 7 + seq) as u8).collect();
            w.write(topic::META, &h, seq, seq).unwrap();
            w.write_frame(&h, &px, seq).unwrap();
            let list = ArmorList {
                frame_seq: seq,
                ..Default::default()
            };
            w.write(topic::ARMORS, &list, seq, seq).unwrap();
            let aim = AimCommand {
                frame_seq: seq,
                ..Default::default()
            };
            w.write(topic::AIM, &aim, seq, seq).unwrap();
            w.flush().unwrap();
        }
        w.finish().unwrap().into_inner()
    };
    let dir = fuzz_dir().join("corpus/mcap_reader");
    std::fs::create_dir_all(&dir).unwrap();
    let full = record(FrameMode::Raw, 2);
    std::fs::write(dir.join("raw-2-frames.mcap"), &full).unwrap();
    std::fs::write(dir.join("raw-cut.mcap"), &full[..full.len() * 2 / 3]).unwrap();
    std::fs::write(dir.join("no-frames.mcap"), record(FrameMode::None, 1)).unwrap();
}
