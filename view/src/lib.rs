//! hawkeye's live view: what the pipeline sees, in a browser, from a process that is one more
//! subscriber of a running instance (any start order; the pipeline never waits for it).
//!
//! - [`watch`]: the subscriber — figures from the small topics always, frames only while the
//!   page is open.
//! - [`picture`]: the frame shrunk and JPEG-encoded.
//! - [`overlay`]: what is drawn over a frame (plates, rune, aim point, fire, arena truth).
//! - [`stats`]: frame rate, per-hop latency histograms, hit rate, the live plots' series.
//! - [`server`]: the page and its JSON over HTTP.

pub mod overlay;
pub mod picture;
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

/// Serves the view of instance `instance` on `bind` until SIGINT/SIGTERM. `ready` is called
/// with the bound address once the page can be loaded.
///
/// # Errors
/// The address cannot be bound (nothing else was started), or the instance's services cannot
/// be opened.
pub fn serve(
    instance: &str,
    bind: &str,
    projector: &Projector,
    opts: &ViewOptions,
    status: Option<StatusSource>,
    ready: impl FnOnce(SocketAddr),
) -> Result<(), ViewError> {
    let shared = Arc::new(watch::Shared::default());
    let server = server::ViewServer::start(bind, shared.clone())?;
    ready(server.addr());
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
    let watched = watch::watch(instance, projector, opts, &shared);
    shared.request_stop();
    server.join();
    if let Some(p) = poller {
        let _ = p.join();
    }
    watched.map_err(ViewError::from)
}
