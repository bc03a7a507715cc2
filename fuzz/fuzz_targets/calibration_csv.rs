//! Fuzz target: see `check_calibration_csv` in fuzz/checks/calibration_csv.rs.
#![no_main]

include!("../checks/calibration_csv.rs");

libfuzzer_sys::fuzz_target!(|data: &[u8]| check_calibration_csv(data));
