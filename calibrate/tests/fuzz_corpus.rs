//! The fuzz corpus of the calibration CSV files and every crash the fuzzer found, replayed on
//! stable: each file under `fuzz/corpus/calibration_csv/` and
//! `fuzz/regressions/calibration_csv/` runs through the fuzz target's own check
//! (`fuzz/checks/calibration_csv.rs`, included here). How to fuzz: docs/testing.md,
//! "Fuzzing".

include!("../../fuzz/checks/calibration_csv.rs");

#[test]
fn every_calibration_csv_corpus_and_regression_input_parses_or_is_refused_without_a_panic() {
    let fuzz = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz");
    let mut files = Vec::new();
    for dir in ["corpus", "regressions"] {
        if let Ok(entries) = std::fs::read_dir(fuzz.join(dir).join("calibration_csv")) {
            files.extend(entries.map(|e| e.unwrap().path()).filter(|p| p.is_file()));
        }
    }
    files.sort();
    assert!(
        files.len() >= 5,
        "the calibration_csv corpus is missing: {files:?}"
    );
    for f in files {
        let data = std::fs::read(&f).unwrap();
        if std::panic::catch_unwind(|| check_calibration_csv(&data)).is_err() {
            panic!("{} fails its fuzz check", f.display());
        }
    }
}
