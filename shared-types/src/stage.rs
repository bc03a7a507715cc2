//! The stage runtime every stage binary shares: argument parsing, logging, the node, heartbeats,
//! counters and the wait loop that ends on SIGINT/SIGTERM.

use crate::clock::monotonic_ns;
use crate::config::{Config, ConfigError};
use crate::messages::{Heartbeat, StageId, HEARTBEAT_COUNTERS};
use crate::services::{self, Ipc, ServiceError};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use std::path::PathBuf;
use std::time::Duration;

/// Command line every stage binary takes.
#[derive(Debug, Clone, clap::Parser)]
pub struct StageArgs {
    /// Configuration file (TOML); the embedded default when absent.
    #[arg(long, value_name = "PATH")]
    pub config: Option<PathBuf>,
    /// Instance name, overriding the file's `instance`.
    #[arg(long, value_name = "NAME")]
    pub instance: Option<String>,
}

impl StageArgs {
    /// Loads the configuration these arguments name.
    pub fn load_config(&self) -> Result<Config, ConfigError> {
        let mut cfg = Config::load(self.config.as_deref())?;
        if let Some(i) = &self.instance {
            if services::validate_instance(i).is_err() {
                return Err(ConfigError::Invalid {
                    path: "--instance".into(),
                    key: "instance".into(),
                    message: format!("{i:?}: use 1-32 characters from [A-Za-z0-9_-]"),
                });
            }
            cfg.instance = i.clone();
        }
        Ok(cfg)
    }
}

/// Sets up tracing to stderr; the filter comes from `HAWKEYE_LOG` (e.g. `debug`), default `info`.
pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_env("HAWKEYE_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}

/// A configuration problem a stage finds only in its `run` (e.g. a model file the detector
/// cannot load): anywhere in the error chain of `run`, it makes [`stage_main`] exit with code 2,
/// which the supervisor does not restart.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct StageConfigError(pub String);

/// Whether an error chain holds a [`StageConfigError`].
pub fn is_config_error(err: &(dyn std::error::Error + 'static)) -> bool {
    let mut e = Some(err);
    while let Some(cur) = e {
        if cur.is::<StageConfigError>() {
            return true;
        }
        e = cur.source();
    }
    false
}

/// The whole `main` of a stage binary: parses [`StageArgs`], sets up logging, loads the
/// configuration (on error: message, exit code 2, which the supervisor treats as a configuration
/// error and does not restart), starts the runtime and calls `run` until SIGINT/SIGTERM (exit 0);
/// a runtime error is printed once as `hawkeye-<stage>: <error chain>` with exit code 1, or 2
/// when the chain holds a [`StageConfigError`].
pub fn stage_main<E>(
    stage: StageId,
    run: impl FnOnce(&mut StageRuntime) -> Result<(), E>,
) -> std::process::ExitCode
where
    E: std::fmt::Display + AsRef<dyn std::error::Error + Send + Sync + 'static>,
{
    use clap::Parser;
    use std::process::ExitCode;
    let args = StageArgs::parse();
    init_logging();
    let name = format!("hawkeye-{}", stage.name());
    let cfg = match args.load_config() {
        Ok(cfg) => cfg,
        Err(err) => {
            eprintln!("{name}: {err:#}");
            return ExitCode::from(2);
        }
    };
    let mut rt = match StageRuntime::start(stage, cfg) {
        Ok(rt) => rt,
        Err(err) => {
            eprintln!("{name}: {err:#}");
            return ExitCode::from(1);
        }
    };
    match run(&mut rt) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("{name}: {err:#}");
            let e: &(dyn std::error::Error + 'static) = err.as_ref();
            ExitCode::from(if is_config_error(e) { 2 } else { 1 })
        }
    }
}

/// A running stage: its node, heartbeat publisher and counters.
pub struct StageRuntime {
    /// Which stage this is.
    pub stage: StageId,
    /// The configuration in effect.
    pub config: Config,
    /// The stage's iceoryx2 node.
    pub node: Node<Ipc>,
    health: Publisher<Ipc, Heartbeat, ()>,
    /// Counters reported in every heartbeat (see [`crate::messages::counter`]).
    pub counters: [u64; HEARTBEAT_COUNTERS],
    last_beat_ns: u64,
    period_ns: u64,
    supervisor: Option<nix::unistd::Pid>,
}

/// Environment variable the supervisor sets on its stages; a supervised stage exits when its
/// supervisor dies (so a SIGKILLed supervisor leaves no orphans behind).
pub const SUPERVISED_ENV: &str = "HAWKEYE_SUPERVISED";

impl StageRuntime {
    /// Creates the node and heartbeat publisher and sends the first heartbeat.
    pub fn start(stage: StageId, config: Config) -> Result<Self, ServiceError> {
        let node = services::create_node(&config.instance, &format!("hawkeye-{}", stage.name()))?;
        let health = services::health_service(&node)?
            .publisher_builder()
            .create()
            .map_err(|e| ServiceError::Port {
                what: "heartbeat publisher".into(),
                reason: e.to_string(),
            })?;
        let period_ns = config.supervisor.heartbeat_period_ms.max(1) * 1_000_000;
        let mut rt = StageRuntime {
            stage,
            config,
            node,
            health,
            counters: [0; HEARTBEAT_COUNTERS],
            last_beat_ns: 0,
            period_ns,
            supervisor: std::env::var_os(SUPERVISED_ENV).map(|_| nix::unistd::getppid()),
        };
        rt.beat();
        Ok(rt)
    }

    /// Publishes a heartbeat now.
    pub fn beat(&mut self) {
        let now = monotonic_ns();
        self.last_beat_ns = now;
        let hb = Heartbeat {
            time_ns: now,
            pid: std::process::id(),
            stage: self.stage as u8,
            reserved: [0; 3],
            counters: self.counters,
        };
        if let Err(e) = self.health.send_copy(hb) {
            tracing::warn!("heartbeat not sent: {e}");
        }
    }

    /// Publishes a heartbeat if a heartbeat period has passed since the last.
    pub fn beat_if_due(&mut self) {
        if monotonic_ns().saturating_sub(self.last_beat_ns) >= self.period_ns {
            self.beat();
        }
    }

    /// Adds `n` to counter `idx`.
    pub fn count(&mut self, idx: usize, n: u64) {
        if let Some(c) = self.counters.get_mut(idx) {
            *c += n;
        }
    }

    /// True once SIGINT or SIGTERM was received, or, for a supervised stage, once the
    /// supervisor is gone.
    pub fn stop_requested(&self) -> bool {
        self.node.wait(Duration::ZERO).is_err() || self.orphaned()
    }

    fn orphaned(&self) -> bool {
        let gone = self
            .supervisor
            .is_some_and(|pid| nix::unistd::getppid() != pid);
        if gone {
            tracing::warn!("{}: supervisor is gone; exiting", self.stage.name());
        }
        gone
    }

    /// Heartbeat period.
    pub fn heartbeat_period(&self) -> Duration {
        Duration::from_nanos(self.period_ns)
    }

    /// Runs until SIGINT/SIGTERM: calls `on_wakeup` each time `listener` is notified (after
    /// draining its notifications) and beats at least every heartbeat period.
    pub fn run_on_events(
        &mut self,
        listener: &Listener<Ipc>,
        mut on_wakeup: impl FnMut(&mut StageRuntime),
    ) -> Result<(), ServiceError> {
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<Ipc>()
            .map_err(|e| ServiceError::Port {
                what: "waitset".into(),
                reason: format!("{e:?}"),
            })?;
        let attach_err = |e: iceoryx2::waitset::WaitSetAttachmentError| ServiceError::Port {
            what: "waitset attachment".into(),
            reason: format!("{e:?}"),
        };
        let event_guard = waitset.attach_notification(listener).map_err(attach_err)?;
        let tick_guard = waitset
            .attach_interval(self.heartbeat_period() / 2)
            .map_err(attach_err)?;
        loop {
            let result = waitset.wait_and_process(|id| {
                if id.has_event_from(&event_guard) {
                    let _ = listener.try_wait(|_| {});
                    on_wakeup(self);
                }
                if id.has_event_from(&tick_guard) {
                    self.beat_if_due();
                    if self.orphaned() {
                        return CallbackProgression::Stop;
                    }
                }
                self.beat_if_due();
                CallbackProgression::Continue
            });
            match result {
                Ok(WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt) => {
                    tracing::info!("{} stopping on signal", self.stage.name());
                    return Ok(());
                }
                Ok(WaitSetRunResult::StopRequest) => return Ok(()),
                Ok(_) => {}
                Err(e) => {
                    return Err(ServiceError::Port {
                        what: "waitset run".into(),
                        reason: format!("{e:?}"),
                    })
                }
            }
        }
    }
}
