//! Every iceoryx2 service hawkeye uses, built by exactly one function each.
//!
//! iceoryx2 treats settings given on `open` as minimums and rejects a service opened with
//! different types, so every process must build a service the same way: they all call these.
//! The instance name becomes the iceoryx2 file prefix, so two pipelines (or two parallel tests)
//! never see each other's shared memory.

use crate::messages::{
    AimCommand, AimScore, ArmorList, FrameHeader, GimbalState, Heartbeat, StageStamps, Truth,
};
pub use crate::shm::instance_prefix;
use crate::shm::shm_space_note;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};

/// The iceoryx2 service flavour used everywhere (inter-process, single-threaded ports).
pub type Ipc = ipc::Service;

/// Service names.
pub mod names {
    /// Full camera frames: `[u8]` payload with a [`FrameHeader`](crate::messages::FrameHeader).
    pub const CAMERA_FRAME: &str = "camera/frame";
    /// Frame headers only, one per captured frame, for monitors and recorders of timing.
    pub const CAMERA_META: &str = "camera/meta";
    /// Gimbal state from the MCU.
    pub const MCU_STATE: &str = "mcu/state";
    /// Detector output.
    pub const DETECTOR_ARMORS: &str = "detector/armors";
    /// Predictor output.
    pub const PREDICTOR_AIM: &str = "predictor/aim";
    /// Aim commands of a tool that takes the gimbal over (`hawkeye calibrate … --sweep`):
    /// while they keep coming the sensor writes them to the MCU instead of the predictor's.
    pub const CALIBRATE_AIM: &str = "calibrate/aim";
    /// Stage heartbeats.
    pub const HEALTH: &str = "hawkeye/health";
    /// Simulated-arena score of each aim command.
    pub const SIM_SCORE: &str = "sim/score";
    /// Stamps of every aim command the sensor wrote to the MCU (`sent_ns` filled).
    pub const MCU_SENT: &str = "mcu/sent";
    /// Ground truth of every simulated frame (scorers and benches only).
    pub const SIM_TRUTH: &str = "sim/truth";
    /// Live parameters from the supervisor to the stages (`hawkeye set`).
    pub const PARAMS: &str = "hawkeye/params";
}

/// Subscribers a frame publisher serves: the detector, a recorder and a live view.
/// Each one costs `buffer + borrowed` = 2 frames of shared memory.
pub const FRAME_MAX_SUBSCRIBERS: usize = 3;

/// Error opening or creating a service or port, with the service name.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// The instance name cannot be used as a file prefix.
    #[error("instance name {0:?} is not usable: use 1-32 characters from [A-Za-z0-9_-]")]
    InvalidInstance(String),
    /// The service name was rejected by iceoryx2.
    #[error("invalid service name {0:?}")]
    InvalidName(String),
    /// iceoryx2 refused to open or create the service.
    #[error("cannot open service {name:?}: {reason} (another hawkeye build with different message types may be running on this instance; stop it or use another --instance)")]
    Open {
        /// Service name.
        name: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// /dev/shm cannot hold what a stage needs.
    #[error(transparent)]
    Shm(#[from] crate::shm::ShmError),
    /// iceoryx2 refused to create a port or node.
    #[error("cannot create {what}: {reason}")]
    Port {
        /// What was being created.
        what: String,
        /// iceoryx2's reason.
        reason: String,
    },
}

impl ServiceError {
    /// iceoryx2 refused to create `what` (a node or port) for `reason`; [`shm_space_note`]
    /// is added when /dev/shm is nearly full, the usual cause.
    pub fn port(what: impl Into<String>, reason: impl std::fmt::Display) -> ServiceError {
        ServiceError::Port {
            what: what.into(),
            reason: format!("{reason}{}", shm_space_note()),
        }
    }
}

/// Checks an instance name: 1–32 characters from `[A-Za-z0-9_-]`.
pub fn validate_instance(instance: &str) -> Result<(), ServiceError> {
    let ok = !instance.is_empty()
        && instance.len() <= 32
        && instance
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if ok {
        Ok(())
    } else {
        Err(ServiceError::InvalidInstance(instance.to_string()))
    }
}

/// iceoryx2 configuration of an instance: the default with the instance prefix.
pub fn iceoryx_config(instance: &str) -> Result<Config, ServiceError> {
    validate_instance(instance)?;
    let mut cfg = Config::default();
    cfg.global.prefix = FileName::new(instance_prefix(instance).as_bytes())
        .map_err(|_| ServiceError::InvalidInstance(instance.to_string()))?;
    Ok(cfg)
}

/// Creates the node of one process in an instance. Signals SIGINT/SIGTERM are handled by
/// iceoryx2 and reported through `Node::wait` and waitsets.
pub fn create_node(instance: &str, node_name: &str) -> Result<Node<Ipc>, ServiceError> {
    let cfg = iceoryx_config(instance)?;
    let name = NodeName::new(node_name)
        .map_err(|e| ServiceError::port(format!("node {node_name:?}"), format!("{e:?}")))?;
    NodeBuilder::new()
        .name(&name)
        .config(&cfg)
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Ipc>()
        .map_err(|e| ServiceError::port(format!("node {node_name:?}"), e))
}

fn service_name(name: &str) -> Result<ServiceName, ServiceError> {
    ServiceName::new(name).map_err(|_| ServiceError::InvalidName(name.to_string()))
}

fn open_err(name: &str, e: impl std::fmt::Display) -> ServiceError {
    ServiceError::Open {
        name: name.to_string(),
        reason: format!("{e}{}", shm_space_note()),
    }
}

/// Port factory of the `camera/frame` service.
pub type FrameService = publish_subscribe::PortFactory<Ipc, [u8], FrameHeader>;
/// Port factory of a fixed-size message service.
pub type TopicService<T> = publish_subscribe::PortFactory<Ipc, T, ()>;
/// Port factory of a wake-up event service.
pub type EventService = event::PortFactory<Ipc>;

/// `camera/frame`: latest wins (buffer 1, safe overflow), no history, at most
/// [`FRAME_MAX_SUBSCRIBERS`] subscribers borrowing one frame each, so one publisher of a
/// 1440×1080×3 frame costs 7 chunks (33 MB) instead of iceoryx2's default 33 (147 MiB).
pub fn frame_service(node: &Node<Ipc>) -> Result<FrameService, ServiceError> {
    let name = names::CAMERA_FRAME;
    node.service_builder(&service_name(name)?)
        .publish_subscribe::<[u8]>()
        .user_header::<FrameHeader>()
        .max_publishers(2)
        .max_subscribers(FRAME_MAX_SUBSCRIBERS)
        .subscriber_max_buffer_size(1)
        .subscriber_max_borrowed_samples(1)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| open_err(name, e))
}

/// The frame publisher: one loaned sample at a time, `frame_bytes` preallocated statically.
pub fn frame_publisher(
    service: &FrameService,
    frame_bytes: usize,
) -> Result<iceoryx2::port::publisher::Publisher<Ipc, [u8], FrameHeader>, ServiceError> {
    service
        .publisher_builder()
        .initial_max_slice_len(frame_bytes)
        .allocation_strategy(AllocationStrategy::Static)
        .max_loaned_samples(1)
        .create()
        .map_err(|e| ServiceError::port("frame publisher", e))
}

/// The frame subscriber: buffer 1, so a slow reader always gets the newest frame.
pub fn frame_subscriber(
    service: &FrameService,
) -> Result<iceoryx2::port::subscriber::Subscriber<Ipc, [u8], FrameHeader>, ServiceError> {
    service
        .subscriber_builder()
        .buffer_size(1)
        .create()
        .map_err(|e| ServiceError::port("frame subscriber", e))
}

/// Shape of a small fixed-size topic.
struct TopicQos {
    max_publishers: usize,
    max_subscribers: usize,
    max_buffer: usize,
}

fn topic<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<Ipc>,
    name: &str,
    qos: TopicQos,
) -> Result<TopicService<T>, ServiceError> {
    node.service_builder(&service_name(name)?)
        .publish_subscribe::<T>()
        .max_publishers(qos.max_publishers)
        .max_subscribers(qos.max_subscribers)
        .subscriber_max_buffer_size(qos.max_buffer)
        .subscriber_max_borrowed_samples(2)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| open_err(name, e))
}

/// A subscriber of `service` with a buffer of `buffer` samples, for a tool that can go on
/// without it (a recorder, a view): an error opening it is the caller's `Err` to log, with
/// the port named `what`.
///
/// # Errors
/// The service or the port cannot be opened.
pub fn topic_subscriber<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    service: Result<TopicService<T>, ServiceError>,
    what: &str,
    buffer: usize,
) -> Result<iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>, ServiceError> {
    service.and_then(|s| {
        s.subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(|e| ServiceError::port(format!("{what} subscriber"), e))
    })
}

/// `camera/meta`: every frame header, deep buffer, for the latency monitor and gap counter.
pub fn meta_service(node: &Node<Ipc>) -> Result<TopicService<FrameHeader>, ServiceError> {
    topic(
        node,
        names::CAMERA_META,
        TopicQos {
            max_publishers: 2,
            max_subscribers: 4,
            max_buffer: 256,
        },
    )
}

/// The deepest `mcu/state` subscriber buffer: 128 states, 128 ms at 1 kHz, so a reader busy
/// with one frame (a calibration verb turning it grey) loses none.
pub const STATE_MAX_BUFFER: usize = 128;

/// `mcu/state`: gimbal states, ~1 kHz; a subscriber's buffer may hold up to
/// [`STATE_MAX_BUFFER`] of them.
pub fn state_service(node: &Node<Ipc>) -> Result<TopicService<GimbalState>, ServiceError> {
    topic(
        node,
        names::MCU_STATE,
        TopicQos {
            max_publishers: 2,
            max_subscribers: 4,
            max_buffer: STATE_MAX_BUFFER,
        },
    )
}

/// `detector/armors`: one list per processed frame.
pub fn armors_service(node: &Node<Ipc>) -> Result<TopicService<ArmorList>, ServiceError> {
    topic(
        node,
        names::DETECTOR_ARMORS,
        TopicQos {
            max_publishers: 2,
            max_subscribers: 4,
            max_buffer: 64,
        },
    )
}

/// `predictor/aim`: one command per armor list.
pub fn aim_service(node: &Node<Ipc>) -> Result<TopicService<AimCommand>, ServiceError> {
    topic(
        node,
        names::PREDICTOR_AIM,
        TopicQos {
            max_publishers: 2,
            max_subscribers: 4,
            max_buffer: 64,
        },
    )
}

/// `calibrate/aim`: the commands of a tool driving the gimbal, one publisher at a time.
pub fn calibrate_aim_service(node: &Node<Ipc>) -> Result<TopicService<AimCommand>, ServiceError> {
    topic(
        node,
        names::CALIBRATE_AIM,
        TopicQos {
            max_publishers: 2,
            max_subscribers: 2,
            max_buffer: 16,
        },
    )
}

/// `hawkeye/health`: stage heartbeats.
pub fn health_service(node: &Node<Ipc>) -> Result<TopicService<Heartbeat>, ServiceError> {
    topic(
        node,
        names::HEALTH,
        TopicQos {
            max_publishers: 8,
            max_subscribers: 2,
            max_buffer: 64,
        },
    )
}

/// `mcu/sent`: the full stamp chain of each aim command once it was written to the MCU.
pub fn sent_service(node: &Node<Ipc>) -> Result<TopicService<StageStamps>, ServiceError> {
    topic(
        node,
        names::MCU_SENT,
        TopicQos {
            max_publishers: 2,
            max_subscribers: 4,
            max_buffer: 256,
        },
    )
}

/// `sim/score`: per-command score of the simulated arena.
pub fn score_service(node: &Node<Ipc>) -> Result<TopicService<AimScore>, ServiceError> {
    topic(
        node,
        names::SIM_SCORE,
        TopicQos {
            max_publishers: 2,
            max_subscribers: 4,
            max_buffer: 256,
        },
    )
}

/// `sim/truth`: ground truth of each simulated frame, for scorers and benches.
pub fn truth_service(node: &Node<Ipc>) -> Result<TopicService<Truth>, ServiceError> {
    topic(
        node,
        names::SIM_TRUTH,
        TopicQos {
            max_publishers: 2,
            max_subscribers: 4,
            max_buffer: 64,
        },
    )
}

/// `hawkeye/params`: the live values of one stage at a time, from the supervisor (see
/// [`crate::config::live`]); a few deep, no history (a stage that starts takes the file, not
/// the values of the process before it).
pub fn params_service(
    node: &Node<Ipc>,
) -> Result<TopicService<crate::config::live::LiveUpdate>, ServiceError> {
    topic(
        node,
        names::PARAMS,
        TopicQos {
            max_publishers: 2,
            max_subscribers: 4,
            max_buffer: 4,
        },
    )
}

/// The wake-up event paired with a topic (same name): publishers notify after `send`,
/// subscribers attach a listener to a waitset or wait on it.
pub fn wakeup_event(node: &Node<Ipc>, topic_name: &str) -> Result<EventService, ServiceError> {
    node.service_builder(&service_name(topic_name)?)
        .event()
        .max_notifiers(4)
        .max_listeners(4)
        .open_or_create()
        .map_err(|e| open_err(topic_name, e))
}

/// Every service of an instance, held open by one node (the supervisor's) for as long as the
/// pipeline runs.
///
/// A service lives while some node has it open. Without a holder, a service only one stage
/// uses (or one stage and a stage that is down) vanishes when that stage dies, and the next
/// process of the stage creates it again; a process killed in the middle of that creation
/// leaves its static configuration locked, and every later open of the service waits for a
/// creation that never ends (iceoryx2 0.10 does not reclaim it): the stage then hangs at
/// start-up after its first heartbeat, restart after restart. `hawkeye soak`'s crash loop
/// found it. Held by the supervisor from before the stages start, every service is created
/// once, and a stage only ever opens them.
pub struct HeldServices {
    _frame: FrameService,
    _meta: TopicService<FrameHeader>,
    _state: TopicService<GimbalState>,
    _armors: TopicService<ArmorList>,
    _aim: TopicService<AimCommand>,
    _calibrate_aim: TopicService<AimCommand>,
    _health: TopicService<Heartbeat>,
    _sent: TopicService<StageStamps>,
    _score: TopicService<AimScore>,
    _truth: TopicService<Truth>,
    _params: TopicService<crate::config::live::LiveUpdate>,
    _events: Vec<EventService>,
}

/// Opens (or creates) every topic and wake-up event of the pipeline on `node` and holds them.
pub fn hold_services(node: &Node<Ipc>) -> Result<HeldServices, ServiceError> {
    let events = [
        names::CAMERA_FRAME,
        names::DETECTOR_ARMORS,
        names::PREDICTOR_AIM,
    ]
    .iter()
    .map(|t| wakeup_event(node, t))
    .collect::<Result<Vec<_>, _>>()?;
    Ok(HeldServices {
        _frame: frame_service(node)?,
        _meta: meta_service(node)?,
        _state: state_service(node)?,
        _armors: armors_service(node)?,
        _aim: aim_service(node)?,
        _calibrate_aim: calibrate_aim_service(node)?,
        _health: health_service(node)?,
        _sent: sent_service(node)?,
        _score: score_service(node)?,
        _truth: truth_service(node)?,
        _params: params_service(node)?,
        _events: events,
    })
}

/// Removes the files a process of `instance` abandoned half-made in /dev/shm
/// ([`crate::shm::remove_abandoned_empty_files`]), saying so: before iceoryx2 touches them,
/// since its clean-up of dead nodes would wait on them forever.
pub fn remove_abandoned_files(instance: &str) -> usize {
    let removed = crate::shm::remove_abandoned_empty_files(instance, crate::shm::ABANDONED_AFTER);
    if !removed.is_empty() {
        tracing::warn!(
            "removed {} empty shared-memory file(s) of instance {instance:?} that a process killed while creating them left behind (iceoryx2 would wait on them forever): {}",
            removed.len(),
            removed.join(", ")
        );
    }
    removed.len()
}

/// Removes the resources of every dead node of an instance (processes that died without
/// cleaning up). Returns how many were removed.
pub fn clean_dead_nodes(instance: &str) -> Result<usize, ServiceError> {
    let cfg = iceoryx_config(instance)?;
    remove_abandoned_files(instance);
    let mut removed = 0;
    let _ = Node::<Ipc>::list(&cfg, |state| {
        if let NodeState::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                removed += 1;
            }
        }
        CallbackProgression::Continue
    });
    Ok(removed)
}

/// Removes an instance's leftover files in /dev/shm when none of its nodes is alive.
pub fn remove_shm_if_unused(instance: &str) -> usize {
    let Ok(cfg) = iceoryx_config(instance) else {
        return 0;
    };
    let mut alive = 0;
    let _ = Node::<Ipc>::list(&cfg, |state| {
        if matches!(state, NodeState::Alive(_)) {
            alive += 1;
        }
        CallbackProgression::Continue
    });
    if alive > 0 {
        return 0;
    }
    let prefix = instance_prefix(instance);
    let mut n = 0;
    if let Ok(it) = std::fs::read_dir("/dev/shm") {
        for e in it.filter_map(|e| e.ok()) {
            if e.file_name().to_string_lossy().starts_with(&prefix)
                && std::fs::remove_file(e.path()).is_ok()
            {
                n += 1;
            }
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instance_names_are_checked() {
        assert!(validate_instance("default").is_ok());
        assert!(validate_instance("test-17_a").is_ok());
        for bad in ["", "a/b", "white space", "ünï", &"x".repeat(33)] {
            let err = validate_instance(bad).unwrap_err().to_string();
            assert!(err.contains("[A-Za-z0-9_-]"), "{err}");
        }
    }

    #[test]
    fn every_service_opens_twice_with_the_same_builder() {
        let instance = format!("unit{}", std::process::id());
        let node = create_node(&instance, "unit").unwrap();
        let a = frame_service(&node).unwrap();
        let b = frame_service(&node).unwrap();
        let _pubr = frame_publisher(&a, 1024).unwrap();
        let _sub = frame_subscriber(&b).unwrap();
        meta_service(&node).unwrap();
        meta_service(&node).unwrap();
        state_service(&node).unwrap();
        armors_service(&node).unwrap();
        aim_service(&node).unwrap();
        health_service(&node).unwrap();
        score_service(&node).unwrap();
        sent_service(&node).unwrap();
        wakeup_event(&node, names::CAMERA_FRAME).unwrap();
        wakeup_event(&node, names::CAMERA_FRAME).unwrap();
        drop(node);
        // iceoryx2 keeps a 16-byte management file per prefix; leave nothing behind.
        for e in std::fs::read_dir("/dev/shm").unwrap().flatten() {
            if e.file_name()
                .to_string_lossy()
                .starts_with(&instance_prefix(&instance))
            {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}
