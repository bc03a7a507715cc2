//! `hawkeye soak`: the flags become [`hawkeye_bench::soak::SoakOptions`]; the supervisor's
//! status reaches the soak through the control socket; the report is printed as one JSON
//! object (`--json`) or a table.

use crate::cli::SoakArgs;
use crate::control::{self, Request};
use anyhow::{Context, Result};
use hawkeye_bench::soak::{self, SoakOptions, SoakReport};
use std::process::ExitCode;
use std::sync::Arc;

/// Runs the soak; exit 1 when a target is missed. With `--shm-mb` (the default) the soak
/// first runs itself again inside a mount namespace of its own with a private /dev/shm of
/// that size, so that filling it harms nothing else; where that is refused it soaks on the
/// machine's /dev/shm and leaves the full-/dev/shm fault out, saying why.
pub fn execute(args: SoakArgs) -> Result<ExitCode> {
    let cfg = args.instance.load_config()?;
    let exe = std::env::current_exe().context("locating the hawkeye executable")?;
    let mut left_out = Vec::new();
    let private_shm_mb = soak::shm::private_shm_mb();
    if args.shm_mb > 0 && private_shm_mb.is_none() {
        let argv: Vec<std::ffi::OsString> = std::env::args_os().skip(1).collect();
        match soak::shm::reexec_in_private_shm(args.shm_mb, &exe, &argv) {
            Ok(status) => {
                return Ok(status
                    .code()
                    .map_or(ExitCode::FAILURE, |c| ExitCode::from(c as u8)))
            }
            Err(why) => {
                tracing::warn!(
                    "soak: no private /dev/shm ({why}); soaking on this machine's /dev/shm without the shm_full fault (run as root, or allow user namespaces, to have it)"
                );
                left_out.push(format!("shm_full: no private /dev/shm: {why}"));
            }
        }
    }
    let opts = SoakOptions {
        minutes: args.minutes,
        seed: args.seed,
        exe,
        gige: args.gige,
        only: args.only,
        private_shm_mb,
        left_out,
    };
    let status: soak::tree::StatusFn =
        Arc::new(|instance: &str| control::request(instance, &Request::Status).ok());
    let report = soak::run(&cfg, &opts, status)?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_table(&report);
    }
    Ok(if report.passed {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

fn print_table(r: &SoakReport) {
    let ms = |m: Option<soak::Ms>| {
        m.map_or("-".to_string(), |m| {
            format!("{:.0}/{:.0}/{:.0}", m.p50, m.p99, m.max)
        })
    };
    println!(
        "soak: {} min (seed {}), {:.0} s, {} commands",
        r.minutes, r.seed, r.elapsed_s, r.commands
    );
    println!(
        "{:<18} {:>5} {:>9} {:>18} {:>18} {:>6}",
        "fault", "count", "recovered", "detect ms p50/p99/max", "recover ms", "lost"
    );
    for k in &r.faults {
        println!(
            "{:<18} {:>5} {:>9} {:>18} {:>18} {:>6}",
            k.kind,
            k.count,
            k.recovered,
            ms(k.detect_ms),
            ms(k.recover_ms),
            k.sensor_frames_lost
        );
    }
    println!(
        "NaN commands {}, fired while upstream down {}, /dev/shm files leaked {}, orphans {}, frames lost outside sensor faults {}",
        r.nan_commands, r.fire_while_upstream_down, r.shm_leaked, r.orphans_left, r.sensor_frames_lost_outside_sensor_faults
    );
    for (p, s) in &r.rss_slope_mb_per_h {
        let fd = r.fd_slope_per_h.get(p).copied().flatten();
        let mem = r.mem_slope_mb_per_h.get(p).copied().flatten();
        let memory = r.memory_slope_mb_per_h.get(p).copied().flatten();
        let show = |v: Option<f64>| v.map_or("-".to_string(), |s| format!("{s:+.2}"));
        println!(
            "{p:<11} memory {} MB/h (RSS {}, resident private+shared {}), fds {} /h",
            show(memory),
            show(*s),
            show(mem),
            show(fd)
        );
    }
    if r.passed {
        println!("passed");
    } else {
        for f in &r.failures {
            println!("FAILED {f}");
        }
    }
    if let Some(log) = &r.log {
        println!("log: {}", log.display());
    }
    if let Some(samples) = &r.samples {
        println!("memory and descriptor samples: {}", samples.display());
    }
}
