//! `hawkeye dataset ...`: the training data sets, written by `hawkeye_bench::dataset`.

use crate::cli::{DatasetCommand, DatasetKeypointsArgs, DatasetPatchesArgs};
use anyhow::{Context, Result};
use hawkeye_bench::dataset::{self, DatasetOptions};
use std::process::ExitCode;

/// Runs one `hawkeye dataset` subcommand.
pub fn execute(command: DatasetCommand) -> Result<ExitCode> {
    match command {
        DatasetCommand::Patches(a) => dataset::patches(&patches_options(a))?,
        DatasetCommand::Keypoints(a) => dataset::keypoints(&keypoints_options(a))?,
        DatasetCommand::FromRecording(a) => from_recording(a)?,
        DatasetCommand::Review(a) => review(a)?,
    }
    Ok(ExitCode::SUCCESS)
}

fn from_recording(a: crate::cli::DatasetFromRecordingArgs) -> Result<()> {
    use hawkeye_bench::from_recording::{self, FromRecordingOptions};
    let opts = FromRecordingOptions {
        out: a.out,
        every: a.every.max(1),
        min_plates: a.min_plates,
        max_frames: a.max_frames,
        jpeg_quality: a.jpeg_quality,
        partial: a.partial,
    };
    let s = from_recording::from_recording(&a.file, &opts)
        .with_context(|| format!("making a data set of {}", a.file.display()))?;
    tracing::info!(
        "{} of {} recorded frames written into {} with {} draft plates ({} numbers unread); \
         review them with `hawkeye dataset review {}`",
        s.frames,
        s.recorded_frames,
        s.out,
        s.plates,
        s.unread,
        s.out
    );
    if a.json {
        println!("{}", serde_json::to_string(&s)?);
    }
    Ok(())
}

fn review(a: crate::cli::DatasetReviewArgs) -> Result<()> {
    let json = a.json;
    let dir = a.dir.clone();
    hawkeye_view::review::serve(&a.dir, &a.bind, |addr| {
        let url = format!("http://{addr}/");
        tracing::info!("reviewing {} on {url}", dir.display());
        if json {
            println!(
                "{}",
                serde_json::json!({"url": url, "addr": addr.to_string(), "dir": dir.display().to_string()})
            );
            let _ = std::io::Write::flush(&mut std::io::stdout());
        }
    })
    .with_context(|| format!("reviewing {}", a.dir.display()))?;
    Ok(())
}

fn patches_options(a: DatasetPatchesArgs) -> DatasetOptions {
    DatasetOptions {
        out: a.out,
        count: a.count,
        seed: a.seed,
        no_real: a.no_real,
        sets: a.sets,
    }
}

fn keypoints_options(a: DatasetKeypointsArgs) -> DatasetOptions {
    DatasetOptions {
        out: a.out,
        count: a.count,
        seed: a.seed,
        no_real: a.no_real,
        sets: a.sets,
    }
}
