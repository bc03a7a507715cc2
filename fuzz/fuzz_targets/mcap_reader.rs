//! Fuzz target: see `check_mcap_reader` in fuzz/checks/mcap_reader.rs.
#![no_main]

include!("../checks/mcap_reader.rs");

thread_local! {
    /// One directory per fuzzing process, for the input file the reader opens by path.
    static DIR: std::path::PathBuf = {
        let dir = std::env::temp_dir().join(format!("hawkeye-fuzz-mcap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("creating the fuzz input directory");
        dir
    };
}

libfuzzer_sys::fuzz_target!(|data: &[u8]| DIR.with(|dir| check_mcap_reader(dir, data)));
