//! `hawkeye-detector`: the armor detector stage process.
//!
//! Exit codes: 0 after SIGINT/SIGTERM, 1 on a runtime error, 2 on a configuration error.

use clap::Parser;
use hawkeye_shared::messages::StageId;
use hawkeye_shared::stage::{self, StageArgs, StageRuntime};
use std::process::ExitCode;

fn main() -> ExitCode {
    let args = StageArgs::parse();
    stage::init_logging();
    let cfg = match args.load_config() {
        Ok(cfg) => cfg,
        Err(err) => {
            eprintln!("hawkeye-detector: {err:#}");
            return ExitCode::from(2);
        }
    };
    let result = StageRuntime::start(StageId::Detector, cfg)
        .map_err(anyhow::Error::from)
        .and_then(|mut rt| hawkeye_detector::stage::run(&mut rt));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("hawkeye-detector: {err:#}");
            ExitCode::from(1)
        }
    }
}
