//! Fuzz target: see `check_control_request` in fuzz/checks/control_request.rs.
#![no_main]

include!("../checks/control_request.rs");

libfuzzer_sys::fuzz_target!(|data: &[u8]| check_control_request(data));
