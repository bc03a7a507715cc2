//! Fuzz target: see `check_config_toml` in fuzz/checks/config_toml.rs.
#![no_main]

include!("../checks/config_toml.rs");

libfuzzer_sys::fuzz_target!(|data: &[u8]| check_config_toml(data));
