//! `hawkeye-predictor`: the predictor stage binary (started by `hawkeye run`).
use clap::Parser;
use hawkeye_shared::messages::StageId;
use hawkeye_shared::stage::{init_logging, StageArgs, StageRuntime};
use std::process::ExitCode;

fn main() -> ExitCode {
    init_logging();
    let args = StageArgs::parse();
    let cfg = match args.load_config() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("hawkeye-predictor: {e:#}");
            return ExitCode::from(2);
        }
    };
    let result = StageRuntime::start(StageId::Predictor, cfg)
        .map_err(anyhow::Error::from)
        .and_then(|mut rt| hawkeye_predictor::stage::run(&mut rt));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hawkeye-predictor: {e:#}");
            ExitCode::FAILURE
        }
    }
}
