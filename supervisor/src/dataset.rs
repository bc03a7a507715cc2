//! `hawkeye dataset ...`: the training data sets, written by `hawkeye_bench::dataset`.

use crate::cli::{DatasetCommand, DatasetKeypointsArgs, DatasetPatchesArgs};
use anyhow::Result;
use hawkeye_bench::dataset::{self, DatasetOptions};
use std::process::ExitCode;

/// Runs one `hawkeye dataset` subcommand.
pub fn execute(command: DatasetCommand) -> Result<ExitCode> {
    match command {
        DatasetCommand::Patches(a) => dataset::patches(&patches_options(a))?,
        DatasetCommand::Keypoints(a) => dataset::keypoints(&keypoints_options(a))?,
    }
    Ok(ExitCode::SUCCESS)
}

fn patches_options(a: DatasetPatchesArgs) -> DatasetOptions {
    DatasetOptions {
        out: a.out,
        count: a.count,
        seed: a.seed,
        no_real: a.no_real,
    }
}

fn keypoints_options(a: DatasetKeypointsArgs) -> DatasetOptions {
    DatasetOptions {
        out: a.out,
        count: a.count,
        seed: a.seed,
        no_real: a.no_real,
    }
}
