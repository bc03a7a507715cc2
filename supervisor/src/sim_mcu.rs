//! `hawkeye sim-mcu --link PATH`: the arena's simulated MCU alone, behind a pseudo-terminal whose
//! slave side PATH points to. It sends GimbalState at `sim.imu_rate_hz` and moves its simulated
//! gimbal by the AimCommands it receives, until SIGINT/SIGTERM.

use crate::cli::SimMcuArgs;
use anyhow::{Context, Result};
use hawkeye_shared::clock::monotonic_ns;
use hawkeye_sim::gimbal::SimGimbal;
use hawkeye_sim::mcu::{run_on_port, sim_pty, SimMcu};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

/// Runs the simulated MCU until a signal.
pub fn execute(args: SimMcuArgs) -> Result<ExitCode> {
    let cfg = args.instance.load_config()?;
    let (master, slave) = sim_pty().context("creating a pseudo-terminal")?;
    if args.link.symlink_metadata().is_ok() {
        std::fs::remove_file(&args.link)
            .with_context(|| format!("replacing {}", args.link.display()))?;
    }
    std::os::unix::fs::symlink(&slave, &args.link)
        .with_context(|| format!("creating the link {} -> {slave}", args.link.display()))?;
    let stop = Arc::new(AtomicBool::new(false));
    let handler_stop = stop.clone();
    ctrlc::set_handler(move || handler_stop.store(true, Ordering::Relaxed))
        .context("installing the SIGINT/SIGTERM handler")?;
    let s = &cfg.sim;
    let gimbal = Arc::new(Mutex::new(SimGimbal::from_config(s)));
    let mcu = SimMcu::new(&cfg, gimbal, u64::from(std::process::id()));
    tracing::info!(
        "simulated MCU on {} -> {slave}, GimbalState at {} Hz; Ctrl-C stops it",
        args.link.display(),
        s.imu_rate_hz
    );
    let stats = run_on_port(master, mcu, monotonic_ns(), s.imu_rate_hz, stop, None);
    let _ = std::fs::remove_file(&args.link);
    tracing::info!(
        "simulated MCU stopped: {} GimbalState sent, {} dropped (host not reading), {} AimCommands received, {} corrupt frames",
        stats.frames_tx,
        stats.frames_dropped,
        stats.commands_rx,
        stats.parse_errors
    );
    Ok(ExitCode::SUCCESS)
}
