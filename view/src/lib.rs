//! hawkeye's live view: what the pipeline sees, in a browser, from a process that is one more
//! subscriber of a running instance (any start order; the pipeline never waits for it).
//!
//! - [`watch`]: the subscriber — figures from the small topics always, frames only while the
//!   page is open.
//! - [`picture`]: the frame shrunk and JPEG-encoded.
//! - [`overlay`]: what is drawn over a frame (plates, rune, aim point, fire, arena truth).
//! - [`stats`]: frame rate, per-hop latency histograms, hit rate, the live plots' series.
//! - [`server`]: the page and its JSON over HTTP.
//! - [`foxglove_live`]: the same as a Foxglove WebSocket server.
//! - [`review`]: `hawkeye dataset review`, the page that turns draft labels into reviewed ones.

pub mod foxglove_live;
pub mod overlay;
pub mod picture;
pub mod review;
pub mod server;
pub mod stats;
pub mod watch;

use hawkeye_shared::services::ServiceError;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

pub use overlay::Projector;
pub use watch::ViewOptions;

/// The view cannot run.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    /// The HTTP address cannot be bound.
    #[error(transparent)]
    Serve(#[from] server::ServeError),
    /// The instance's services cannot be opened.
    #[error(transparent)]
    Service(#[from] ServiceError),
}

/// The supervisor's stage list, asked for once a second (`None`: no supervisor answered).
pub type StatusSource = Box<dyn Fn() -> Option<serde_json::Value> + Send>;

/// Where the view serves, once it does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Serving {
    /// The page's address.
    pub http: SocketAddr,
    /// The Foxglove WebSocket server's port, when one was asked for.
    pub foxglove_port: Option<u16>,
}

/// Serves the view of instance `instance` on `bind` (and a Foxglove WebSocket server on
/// `foxglove`, `host:port`, when given) until SIGINT/SIGTERM. `ready` is called once the page
/// can be loaded.
///
/// # Errors
/// An address cannot be bound (nothing else was started), or the instance's services cannot
/// be opened.
pub fn serve(
    instance: &str,
    bind: &str,
    foxglove: Option<&str>,
    projector: &Projector,
    opts: &ViewOptions,
    status: Option<StatusSource>,
    ready: impl FnOnce(Serving),
) -> Result<(), ViewError> {
    let shared = Arc::new(watch::Shared::default());
    let fox = foxglove
        .map(foxglove_live::FoxgloveLive::start)
        .transpose()?;
    let server = server::ViewServer::start(bind, shared.clone())?;
    ready(Serving {
        http: server.addr(),
        foxglove_port: fox.as_ref().map(foxglove_live::FoxgloveLive::port),
    });
    let poller = status.map(|f| {
        let shared = shared.clone();
        std::thread::spawn(move || {
            while !shared.stopping() {
                shared.set_stages(f());
                for _ in 0..10 {
                    if shared.stopping() {
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(100));
                }
            }
        })
    });
    let watched = watch::watch(instance, projector, opts, &shared, fox.as_ref());
    shared.request_stop();
    server.join();
    if let Some(f) = fox {
        f.stop();
    }
    // The last process of an instance out removes its shared memory: a view that outlives
    // the pipeline must not leave the pipeline's files in /dev/shm.
    let _ = hawkeye_shared::services::clean_dead_nodes(instance);
    hawkeye_shared::services::remove_shm_if_unused(instance);
    if let Some(p) = poller {
        let _ = p.join();
    }
    watched.map_err(ViewError::from)
}
