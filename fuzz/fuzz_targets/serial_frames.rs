//! Fuzz target: see `check_serial_frames` in fuzz/checks/serial_frames.rs.
#![no_main]

include!("../checks/serial_frames.rs");

libfuzzer_sys::fuzz_target!(|data: &[u8]| check_serial_frames(data));
