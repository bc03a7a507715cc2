// The recording reader on any file, and the properties it must keep. Included (`include!`)
// by fuzz_targets/mcap_reader.rs and by record/tests/fuzz_corpus.rs, which replays the
// committed corpus and regressions on stable.

/// Writes `data` to a file in `dir` and reads it as `hawkeye replay` does: [`Recording::open`]
/// strict and with `partial`, then for an accepted file [`Recording::require_raw_frames`] and
/// every frame of [`Recording::frames`]. Each returns a value or a typed [`ReadError`], never
/// panics.
///
/// [`Recording::open`]: hawkeye_record::reader::Recording::open
/// [`Recording::require_raw_frames`]: hawkeye_record::reader::Recording::require_raw_frames
/// [`Recording::frames`]: hawkeye_record::reader::Recording::frames
/// [`ReadError`]: hawkeye_record::reader::ReadError
pub fn check_mcap_reader(dir: &std::path::Path, data: &[u8]) {
    use hawkeye_record::reader::Recording;
    let path = dir.join("input.mcap");
    std::fs::write(&path, data).expect("writing the input file");
    for partial in [false, true] {
        let Ok(rec) = Recording::open(&path, partial) else {
            continue;
        };
        let _ = rec.require_raw_frames();
        for frame in rec.frames().take(10_000) {
            let _ = frame;
        }
    }
}
