//! The stage runtime every stage binary shares: argument parsing, logging, the node, heartbeats,
//! counters and the wait loop that ends on SIGINT/SIGTERM.

use crate::clock::monotonic_ns;
use crate::config::live::{LiveUpdate, LIVE};
use crate::config::{Config, ConfigError};
use crate::messages::{counter, Heartbeat, StageId, HEARTBEAT_COUNTERS};
use crate::services::{self, Ipc, ServiceError};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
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

/// Exit code of a stage whose configuration is unusable; the supervisor does not restart it.
/// The one definition of exit code 2: `hawkeye` itself ends with it on a usage or configuration
/// error too.
pub const EXIT_CONFIG: u8 = 2;

/// A run-time error that is the configuration's fault: a camera device or video file that does
/// not exist, a resolution the camera refuses. Restarting the stage cannot help, so when one is
/// anywhere in the chain of the error `run` returns, [`stage_main`] exits with [`EXIT_CONFIG`]
/// and the supervisor stops instead of restarting. Displays as the error it wraps.
#[derive(Debug, thiserror::Error)]
#[error(transparent)]
pub struct ConfigFault(pub Box<dyn std::error::Error + Send + Sync + 'static>);

impl ConfigFault {
    /// Marks `err` as the configuration's fault.
    pub fn new(err: impl Into<Box<dyn std::error::Error + Send + Sync + 'static>>) -> Self {
        ConfigFault(err.into())
    }
}

/// Exit code for an error a stage's `run` returned: [`EXIT_CONFIG`] when its chain holds a
/// [`ConfigFault`] or a [`ConfigError`], else 1.
pub fn exit_code_of(err: &(dyn std::error::Error + 'static)) -> u8 {
    let mut next = Some(err);
    while let Some(e) = next {
        if e.is::<ConfigFault>() || e.is::<ConfigError>() {
            return EXIT_CONFIG;
        }
        next = e.source();
    }
    1
}

/// The whole `main` of a stage binary: parses [`StageArgs`], sets up logging, loads the
/// configuration (on error: message, exit code 2, which the supervisor treats as a configuration
/// error and does not restart), starts the runtime and calls `run` until SIGINT/SIGTERM (exit 0).
/// An error of `run` is printed once as `hawkeye-<stage>: <error chain>`; its exit code is 2 when
/// the chain holds a [`ConfigFault`] or [`ConfigError`] (see [`exit_code_of`]), else 1.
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
            return ExitCode::from(EXIT_CONFIG);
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
            ExitCode::from(exit_code_of(e))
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
    /// `hawkeye/params`, for a stage with live keys ([`crate::config::live::LIVE`]).
    live: Option<Subscriber<Ipc, LiveUpdate, ()>>,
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
            .map_err(|e| ServiceError::port("heartbeat publisher", e))?;
        let period_ns = config.supervisor.heartbeat_period_ms.max(1) * 1_000_000;
        // Subscribed before the first heartbeat: once the supervisor sees this stage running,
        // a live change reaches it.
        let live = if LIVE.iter().any(|p| p.stage == stage) {
            let sub = services::params_service(&node)?
                .subscriber_builder()
                .create()
                .map_err(|e| ServiceError::port("live-parameter subscriber", e))?;
            Some(sub)
        } else {
            None
        };
        let mut rt = StageRuntime {
            stage,
            config,
            node,
            health,
            counters: [0; HEARTBEAT_COUNTERS],
            last_beat_ns: 0,
            period_ns,
            supervisor: std::env::var_os(SUPERVISED_ENV).map(|_| nix::unistd::getppid()),
            live,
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

    /// Takes the newest live-parameter update sent for this stage, if one came since the last
    /// call, into [`StageRuntime::config`] and reports its generation in a heartbeat at once
    /// ([`counter::PARAMS_GENERATION`]); true when the configuration changed, and the stage
    /// then hands the new values to what uses them. A stage calls it between two frames, so a
    /// frame is processed with one set of values; with nothing pending it costs one empty
    /// receive. An update that does not pass the file's checks (not one the supervisor sent) is
    /// refused with a warning and the values in effect stay.
    pub fn take_live_params(&mut self) -> bool {
        let Some(sub) = &self.live else {
            return false;
        };
        let mut newest = None;
        loop {
            match sub.receive() {
                Ok(Some(sample)) => {
                    let update = *sample.payload();
                    if update.stage == self.stage as u8 {
                        newest = Some(update);
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!("cannot receive live parameters: {e:?}");
                    break;
                }
            }
        }
        let Some(update) = newest else {
            return false;
        };
        if update.generation <= self.counters[counter::PARAMS_GENERATION] {
            return false;
        }
        let mut next = self.config.clone();
        if !update.apply(self.stage, &mut next) {
            tracing::warn!(
                "{}: ignored live parameters from a hawkeye build with another table of live keys",
                self.stage.name()
            );
            return false;
        }
        if let Err(e) = Config::from_toml_str(&next.to_toml(), "live parameters") {
            tracing::warn!("{}: refused live parameters: {e}", self.stage.name());
            return false;
        }
        self.config = next;
        self.counters[counter::PARAMS_GENERATION] = update.generation;
        tracing::info!(
            "{}: live parameters of generation {} in effect",
            self.stage.name(),
            update.generation
        );
        self.beat();
        true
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

    /// Reserves and maps every page of this stage's sample pools in /dev/shm
    /// ([`crate::shm::prefault_segments`]), so that no pool page is first allocated mid-run
    /// (a page fault then, a SIGBUS with /dev/shm full). Call once the ports exist; the event
    /// loops call it themselves.
    ///
    /// # Errors
    /// /dev/shm lacks the room, named with its free space.
    pub fn reserve_shared_memory(&self) -> Result<crate::shm::Prefaulted, ServiceError> {
        let done = crate::shm::prefault_segments(&self.config.instance)?;
        tracing::debug!(
            "{}: {} segments ({:.1} MB) of /dev/shm reserved{}",
            self.stage.name(),
            done.segments,
            done.bytes as f64 / 1e6,
            if done.mapped { " and mapped" } else { "" }
        );
        Ok(done)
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
        on_wakeup: impl FnMut(&mut StageRuntime),
    ) -> Result<(), ServiceError> {
        let tick = self.heartbeat_period() / 2;
        self.run_on_events_ticking(listener, tick, on_wakeup, |_| {})
    }

    /// [`StageRuntime::run_on_events`], and besides calls `on_tick` every `tick` (at most
    /// half the heartbeat period apart; a zero `tick` counts as 1 ms) whether or not
    /// `listener` was notified: what a stage does while its input is silent (the predictor
    /// coasting its tracks).
    pub fn run_on_events_ticking(
        &mut self,
        listener: &Listener<Ipc>,
        tick: Duration,
        mut on_wakeup: impl FnMut(&mut StageRuntime),
        mut on_tick: impl FnMut(&mut StageRuntime),
    ) -> Result<(), ServiceError> {
        let tick = tick
            .min(self.heartbeat_period() / 2)
            .max(Duration::from_millis(1));
        self.reserve_shared_memory()?;
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<Ipc>()
            .map_err(|e| ServiceError::port("waitset", format!("{e:?}")))?;
        let attach_err = |e: iceoryx2::waitset::WaitSetAttachmentError| {
            ServiceError::port("waitset attachment", format!("{e:?}"))
        };
        let event_guard = waitset.attach_notification(listener).map_err(attach_err)?;
        let tick_guard = waitset.attach_interval(tick).map_err(attach_err)?;
        loop {
            let result = waitset.wait_and_process(|id| {
                if id.has_event_from(&event_guard) {
                    let _ = listener.try_wait(|_| {});
                    on_wakeup(self);
                }
                if id.has_event_from(&tick_guard) {
                    on_tick(self);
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
                Err(e) => return Err(ServiceError::port("waitset run", format!("{e:?}"))),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("opening the camera source")]
    struct Outer(#[source] ConfigFault);

    #[derive(Debug, thiserror::Error)]
    #[error("camera device /dev/video7 does not exist")]
    struct Missing;

    #[derive(Debug, thiserror::Error)]
    #[error("frame grab failed")]
    struct Transient;

    #[test]
    fn a_config_fault_anywhere_in_the_chain_exits_2_and_anything_else_1() {
        let wrapped = Outer(ConfigFault::new(Missing));
        assert_eq!(exit_code_of(&wrapped), EXIT_CONFIG);
        assert_eq!(exit_code_of(&ConfigFault::new(Missing)), EXIT_CONFIG);
        // Transparent: the fault displays as the error it wraps.
        assert_eq!(
            ConfigFault::new(Missing).to_string(),
            "camera device /dev/video7 does not exist"
        );
        assert_eq!(exit_code_of(&Transient), 1);
        let bad = ConfigError::Invalid {
            path: "a.toml".into(),
            key: "camera.source".into(),
            message: "no".into(),
        };
        assert_eq!(exit_code_of(&bad), EXIT_CONFIG);
    }
}
