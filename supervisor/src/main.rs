//! `hawkeye`: the one entry point users type. `main` only parses, sets up logging, hands the
//! command to the module that runs it and reports the error once; exit codes: 0 success,
//! 1 runtime error, 2 ([`EXIT_CONFIG`]) usage or configuration error, 3 the restart-intensity
//! limit stopped the pipeline.
//!
//! Modules, each depending only on those after it: `cli` (the clap structs), then the commands:
//! `run` (supervise the pipeline: `watchdog`, `supervise`, `control`, `monitor`, `paths`), `verbs`
//! (`status`, `restart`, `stop`, `config`), `record` (`record`, `replay`: the `hawkeye-record`
//! crate), `view` (the `hawkeye-view` crate), `sim_mcu`, `calibrate` (the `hawkeye-calibrate` crate), and `bench` / `dataset`,
//! which call the `hawkeye-bench` crate (giving it `run` as the way to run the pipeline).

mod bench;
mod calibrate;
mod calibrate_live;
mod cli;
mod control;
mod dataset;
mod monitor;
mod params;
mod paths;
mod placement;
mod record;
mod run;
mod sidecar;
mod sim_mcu;
mod soak;
mod supervise;
mod verbs;
mod view;
mod watchdog;

use clap::Parser;
use cli::{Cli, Command};
use hawkeye_shared::config::ConfigError;
use hawkeye_shared::stage::EXIT_CONFIG;
use std::process::ExitCode;

fn main() -> ExitCode {
    hawkeye_shared::stage::init_logging();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(a) => run::execute_run(a),
        Command::Status(a) => verbs::execute_status(a),
        Command::Restart(a) => verbs::execute_restart(a),
        Command::Stop(a) => verbs::execute_stop(a),
        Command::Params(a) => params::execute_params(a),
        Command::Set(a) => params::execute_set(a),
        Command::Config(a) => verbs::execute_config(a),
        Command::Record(a) => record::execute_record(a),
        Command::Replay(a) => record::execute_replay(a),
        Command::View(a) => view::execute_view(a),
        Command::SimMcu(a) => sim_mcu::execute(a),
        Command::Soak(a) => soak::execute(a),
        Command::Bench(c) => bench::execute(c),
        Command::Dataset(c) => dataset::execute(c),
        Command::Calibrate(c) => calibrate::execute(c),
        Command::BenchPeer(a) => bench::execute_peer(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("hawkeye: {e:#}");
            if e.downcast_ref::<ConfigError>().is_some()
                || e.downcast_ref::<control::ConfigRefused>().is_some()
            {
                ExitCode::from(EXIT_CONFIG)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}
