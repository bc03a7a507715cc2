//! Fuzz target: see `check_live_value` in fuzz/checks/live_value.rs.
#![no_main]

include!("../checks/live_value.rs");

libfuzzer_sys::fuzz_target!(|data: &[u8]| check_live_value(data));
