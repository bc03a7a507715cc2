//! `hawkeye`: the one entry point users type. `main` only parses, sets up logging and reports the
//! error once; exit codes: 0 success, 1 runtime error, 2 usage or configuration error,
//! 3 the restart-intensity limit stopped the pipeline.

mod bench;
mod cli;
mod control;
mod dataset;
mod monitor;
mod paths;
mod run;
mod sim_mcu;
mod supervise;

use clap::Parser;
use cli::{Cli, Command};
use hawkeye_shared::config::ConfigError;
use std::process::ExitCode;

fn main() -> ExitCode {
    hawkeye_shared::stage::init_logging();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(a) => run::execute_run(a),
        Command::Status(a) => run::execute_status(a),
        Command::Restart(a) => run::execute_restart(a),
        Command::Stop(a) => run::execute_stop(a),
        Command::Config(a) => run::load_config(&a.instance).map(|c| {
            print!("{}", c.to_toml());
            ExitCode::SUCCESS
        }),
        Command::SimMcu(a) => sim_mcu::execute(a),
        Command::Bench(cli::BenchCommand::Transport(a)) => bench::execute_transport(a),
        Command::Bench(cli::BenchCommand::Pipeline(a)) => bench::execute_pipeline(a),
        Command::Bench(cli::BenchCommand::Serial(a)) => bench::execute_serial(a),
        Command::Bench(cli::BenchCommand::Detect(a)) => bench::detect::execute(a),
        Command::Dataset(cli::DatasetCommand::Patches(a)) => dataset::execute_patches(a),
        Command::Dataset(cli::DatasetCommand::Keypoints(a)) => dataset::execute_keypoints(a),
        Command::Bench(cli::BenchCommand::Aim(a)) => bench::execute_aim(a),
        Command::Bench(cli::BenchCommand::Rune(a)) => bench::rune::execute(a),
        Command::BenchPeer(a) => bench::transport::run_peer(&a).map(|_| ExitCode::SUCCESS),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("hawkeye: {e:#}");
            if e.downcast_ref::<ConfigError>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}
