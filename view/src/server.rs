//! The HTTP side of the view: a page that needs nothing installed, and the JSON and JPEG it
//! polls. A few worker threads answer; a frame request waits (long poll) for the next frame,
//! so the page shows frames as they come without asking in a tight loop.
//!
//! Routes: `/` the page, `/view.js` its script, `/api/frame?after=SEQ` the overlay of the
//! newest frame after `SEQ` (JSON, 204 when none came within a second), `/api/image/SEQ.jpg`
//! that frame's JPEG, `/api/stats` the running figures.

use crate::watch::Shared;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tiny_http::{Header, Request, Response, Server};

const PAGE: &str = include_str!("page/index.html");
const SCRIPT: &str = include_str!("page/view.js");
/// Worker threads answering requests (a page holds one long poll and one stats request).
pub const WORKERS: usize = 4;
/// Longest a frame request waits for a new frame.
pub const LONG_POLL: Duration = Duration::from_secs(1);

/// The server cannot start.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The address is taken or not this machine's.
    #[error(
        "cannot serve the view on {addr}: {reason} (is another view running? pick another port \
         with --bind, e.g. --bind 127.0.0.1:8081); the pipeline is not affected"
    )]
    Bind {
        /// The address asked for.
        addr: String,
        /// The system's words.
        reason: String,
    },
}

/// A running server: its address and its worker threads.
pub struct ViewServer {
    addr: SocketAddr,
    workers: Vec<std::thread::JoinHandle<()>>,
}

impl ViewServer {
    /// Binds `addr` (`host:port`; port 0 picks a free one) and starts the workers.
    ///
    /// # Errors
    /// The address cannot be bound.
    pub fn start(addr: &str, shared: Arc<Shared>) -> Result<Self, ServeError> {
        let bind_err = |reason: String| ServeError::Bind {
            addr: addr.to_string(),
            reason,
        };
        let server = Server::http(addr).map_err(|e| bind_err(e.to_string()))?;
        let local = server
            .server_addr()
            .to_ip()
            .ok_or_else(|| bind_err("not an IP address".into()))?;
        let server = Arc::new(server);
        let workers = (0..WORKERS)
            .map(|i| {
                let (server, shared) = (server.clone(), shared.clone());
                std::thread::Builder::new()
                    .name(format!("view-http-{i}"))
                    .spawn(move || worker(&server, &shared))
                    .map_err(|e| bind_err(e.to_string()))
            })
            .collect::<Result<_, _>>()?;
        Ok(ViewServer {
            addr: local,
            workers,
        })
    }

    /// The address the server listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Waits for the workers, which end once the shared state is asked to stop.
    pub fn join(self) {
        for w in self.workers {
            let _ = w.join();
        }
    }
}

fn worker(server: &Server, shared: &Shared) {
    while !shared.stopping() {
        match server.recv_timeout(Duration::from_millis(200)) {
            Ok(Some(req)) => {
                if let Err(e) = answer(req, shared) {
                    tracing::debug!("view: a reply was not delivered: {e}");
                }
            }
            Ok(None) => {}
            Err(e) => {
                tracing::warn!("view: accepting a request failed: {e}");
                std::thread::sleep(Duration::from_millis(50));
            }
        }
    }
}

/// A response header (ASCII name and value).
pub(crate) fn header(name: &str, value: &str) -> Header {
    Header::from_bytes(name.as_bytes(), value.as_bytes()).expect("ASCII header")
}

/// Answers `req` with `body` of content type `kind`, never cached.
pub(crate) fn reply(req: Request, status: u16, kind: &str, body: Vec<u8>) -> std::io::Result<()> {
    req.respond(
        Response::from_data(body)
            .with_status_code(status)
            .with_header(header("Content-Type", kind))
            .with_header(header("Cache-Control", "no-store")),
    )
}

/// The value of query parameter `key` in `url`.
fn query<'a>(url: &'a str, key: &str) -> Option<&'a str> {
    let (_, q) = url.split_once('?')?;
    q.split('&')
        .filter_map(|kv| kv.split_once('='))
        .find(|(k, _)| *k == key)
        .map(|(_, v)| v)
}

fn answer(req: Request, shared: &Shared) -> std::io::Result<()> {
    let url = req.url().to_string();
    let path = url.split('?').next().unwrap_or("");
    match path {
        "/" | "/index.html" => reply(req, 200, "text/html; charset=utf-8", PAGE.into()),
        "/view.js" => reply(req, 200, "text/javascript; charset=utf-8", SCRIPT.into()),
        "/api/stats" => {
            let body = serde_json::to_vec(&shared.stats_json()).unwrap_or_default();
            reply(req, 200, "application/json", body)
        }
        "/api/frame" => {
            shared.touch();
            let after = query(&url, "after").and_then(|v| v.parse().ok());
            match shared.frame_after(after, LONG_POLL) {
                Some(s) => {
                    let body = serde_json::to_vec(&s.view).unwrap_or_default();
                    reply(req, 200, "application/json", body)
                }
                None => req.respond(Response::empty(204)),
            }
        }
        p if p.starts_with("/api/image/") && p.ends_with(".jpg") => {
            let seq = p["/api/image/".len()..p.len() - 4].parse::<u64>().ok();
            match seq.and_then(|s| shared.image(s)) {
                Some(j) => reply(req, 200, "image/jpeg", j.as_ref().clone()),
                None => reply(req, 404, "text/plain", b"no such frame kept".to_vec()),
            }
        }
        _ => reply(req, 404, "text/plain", b"not found".to_vec()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Read, Write};

    fn get(addr: SocketAddr, path: &str) -> (u16, String) {
        let mut s = std::net::TcpStream::connect(addr).unwrap();
        write!(s, "GET {path} HTTP/1.0\r\nHost: x\r\n\r\n").unwrap();
        let mut out = String::new();
        s.read_to_string(&mut out).unwrap();
        let status = out[9..12].parse().unwrap();
        (status, out)
    }

    #[test]
    fn the_page_and_its_script_are_served_and_a_frame_request_without_frames_is_204() {
        let shared = Arc::new(Shared::default());
        let srv = ViewServer::start("127.0.0.1:0", shared.clone()).unwrap();
        let addr = srv.addr();
        let (st, page) = get(addr, "/");
        assert_eq!(st, 200);
        assert!(
            page.contains("text/html") && page.contains("view.js"),
            "{page}"
        );
        let (st, js) = get(addr, "/view.js");
        assert_eq!(st, 200);
        assert!(js.contains("/api/frame"));
        let (st, _) = get(addr, "/api/frame?after=3");
        assert_eq!(st, 204, "no frame within the long poll");
        let (st, _) = get(addr, "/api/image/5.jpg");
        assert_eq!(st, 404);
        let (st, body) = get(addr, "/api/stats");
        assert_eq!(st, 200);
        assert!(body.contains("\"watching_frames\":false"), "{body}");
        // A second server on the same port is refused, naming the address and what to do.
        let e = ViewServer::start(&addr.to_string(), Arc::new(Shared::default()))
            .err()
            .expect("the port is taken");
        let msg = e.to_string();
        assert!(
            msg.contains(&addr.to_string()) && msg.contains("--bind"),
            "{msg}"
        );
        shared.request_stop();
        srv.join();
    }

    #[test]
    fn query_values_are_found_by_key() {
        assert_eq!(query("/api/frame?after=12&x=1", "after"), Some("12"));
        assert_eq!(query("/api/frame?x=1&after=7", "after"), Some("7"));
        assert_eq!(query("/api/frame", "after"), None);
    }
}
