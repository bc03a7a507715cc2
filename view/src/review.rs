//! `hawkeye dataset review DIR`: a page to accept, correct or reject each draft plate of a data
//! set made by `hawkeye dataset from-recording` — drag a light-bar end to correct it, keys to
//! accept, reject, renumber, recolour, mark a frame complete. Every change is saved to
//! `drafts.json` and the exports are written again at once (`hawkeye_record::labels`), so the
//! set on disk is always what the page shows and closing the page loses nothing.
//!
//! Routes: `/` the page, `/review.js` its script, `/api/set` the set (JSON), `/images/NAME` an
//! image of the set, `POST /api/frame?i=N` one frame's new state (JSON), answered with what
//! the exports now hold.

use crate::server::reply;
use hawkeye_record::labels::{Drafts, ExportSummary, Frame, LabelError};
use std::io::Read;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tiny_http::{Method, Request, Server};

const PAGE: &str = include_str!("page/review.html");
const SCRIPT: &str = include_str!("page/review.js");
/// Largest frame update accepted, bytes.
const MAX_BODY: usize = 1 << 20;

/// The review cannot run.
#[derive(Debug, thiserror::Error)]
pub enum ReviewError {
    /// The data set cannot be read.
    #[error(transparent)]
    Set(#[from] LabelError),
    /// The address cannot be bound.
    #[error(transparent)]
    Serve(#[from] crate::server::ServeError),
}

/// The set being reviewed.
struct Review {
    dir: PathBuf,
    drafts: Mutex<Drafts>,
}

/// Whether `name` is a plain file name of the set's images (no path, no `..`).
fn image_name_ok(name: &str) -> bool {
    !name.is_empty()
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
        && (name.ends_with(".jpg") || name.ends_with(".jpeg") || name.ends_with(".png"))
}

impl Review {
    /// Replaces frame `i` with `frame` and saves; the frame must be the one at `i`.
    fn update(&self, i: usize, frame: Frame) -> Result<ExportSummary, String> {
        let mut d = self.drafts.lock().unwrap_or_else(|e| e.into_inner());
        let Some(old) = d.frames.get(i) else {
            return Err(format!("no frame {i}: the set has {}", d.frames.len()));
        };
        if old.file != frame.file || old.seq != frame.seq {
            return Err(format!(
                "frame {i} is {} (seq {}), not {} (seq {})",
                old.file, old.seq, frame.file, frame.seq
            ));
        }
        let bad = frame.plates.iter().any(|p| {
            p.corners.iter().flatten().any(|v| !v.is_finite())
                || !matches!(p.color.as_str(), "red" | "blue")
        });
        if bad {
            return Err(
                "a plate with a corner that is not a number or a colour other than red \
                        or blue"
                    .into(),
            );
        }
        let keep = d.frames[i].clone();
        d.frames[i] = frame;
        match d.save(&self.dir) {
            Ok(s) => Ok(s),
            Err(e) => {
                d.frames[i] = keep;
                Err(e.to_string())
            }
        }
    }

    fn answer(&self, mut req: Request) -> std::io::Result<()> {
        let url = req.url().to_string();
        let path = url.split('?').next().unwrap_or("").to_string();
        match (req.method().clone(), path.as_str()) {
            (Method::Get, "/" | "/index.html") => {
                reply(req, 200, "text/html; charset=utf-8", PAGE.into())
            }
            (Method::Get, "/review.js") => {
                reply(req, 200, "text/javascript; charset=utf-8", SCRIPT.into())
            }
            (Method::Get, "/api/set") => {
                let d = self.drafts.lock().unwrap_or_else(|e| e.into_inner());
                let body = serde_json::to_vec(&*d).unwrap_or_default();
                drop(d);
                reply(req, 200, "application/json", body)
            }
            (Method::Get, p) if p.starts_with("/images/") => {
                let name = &p["/images/".len()..];
                if !image_name_ok(name) {
                    return reply(req, 404, "text/plain", b"no such image".to_vec());
                }
                match std::fs::read(self.dir.join("images").join(name)) {
                    Ok(b) => reply(req, 200, "image/jpeg", b),
                    Err(_) => reply(req, 404, "text/plain", b"no such image".to_vec()),
                }
            }
            (Method::Post, "/api/frame") => {
                let i = url
                    .split_once("?i=")
                    .and_then(|(_, v)| v.parse::<usize>().ok());
                let mut body = Vec::new();
                let read = req
                    .as_reader()
                    .take(MAX_BODY as u64 + 1)
                    .read_to_end(&mut body);
                let result = match (i, read) {
                    (None, _) => Err("POST /api/frame?i=N: N missing".to_string()),
                    (_, Err(e)) => Err(format!("reading the request: {e}")),
                    _ if body.len() > MAX_BODY => Err("frame update too large".into()),
                    (Some(i), Ok(_)) => serde_json::from_slice::<Frame>(&body)
                        .map_err(|e| format!("not a frame: {e}"))
                        .and_then(|f| self.update(i, f)),
                };
                match result {
                    Ok(s) => reply(
                        req,
                        200,
                        "application/json",
                        serde_json::to_vec(&s).unwrap_or_default(),
                    ),
                    Err(e) => reply(req, 400, "text/plain", e.into_bytes()),
                }
            }
            _ => reply(req, 404, "text/plain", b"not found".to_vec()),
        }
    }
}

/// A running review server.
pub struct ReviewServer {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    worker: std::thread::JoinHandle<()>,
}

impl ReviewServer {
    /// Loads the set in `dir` and serves it on `bind`.
    ///
    /// # Errors
    /// The set cannot be read or the address bound.
    pub fn start(dir: &Path, bind: &str) -> Result<Self, ReviewError> {
        let drafts = Drafts::load(dir)?;
        let bind_err = |reason: String| crate::server::ServeError::Bind {
            addr: bind.to_string(),
            reason,
        };
        let server = Server::http(bind).map_err(|e| bind_err(e.to_string()))?;
        let addr = server
            .server_addr()
            .to_ip()
            .ok_or_else(|| bind_err("not an IP address".into()))?;
        let review = Review {
            dir: dir.to_path_buf(),
            drafts: Mutex::new(drafts),
        };
        let stop = Arc::new(AtomicBool::new(false));
        let worker = {
            let stop = stop.clone();
            std::thread::spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    if let Ok(Some(req)) = server.recv_timeout(Duration::from_millis(200)) {
                        if let Err(e) = review.answer(req) {
                            tracing::debug!("review: a reply was not delivered: {e}");
                        }
                    }
                }
            })
        };
        Ok(ReviewServer { addr, stop, worker })
    }

    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Stops it.
    pub fn stop(self) {
        self.stop.store(true, Ordering::Relaxed);
        let _ = self.worker.join();
    }
}

/// Serves the review of `dir` on `bind` until SIGINT/SIGTERM; `ready` gets the address.
///
/// # Errors
/// The set cannot be read or the address bound.
pub fn serve(dir: &Path, bind: &str, ready: impl FnOnce(SocketAddr)) -> Result<(), ReviewError> {
    let server = ReviewServer::start(dir, bind)?;
    ready(server.addr());
    let signalled = Arc::new(AtomicBool::new(false));
    {
        let s = signalled.clone();
        if let Err(e) = ctrlc::set_handler(move || s.store(true, Ordering::Relaxed)) {
            tracing::warn!("review: no SIGINT handler ({e}); stop it with SIGKILL");
        }
    }
    while !signalled.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(100));
    }
    server.stop();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_record::labels::{Plate, Status};
    use std::io::Write;

    fn request(addr: SocketAddr, method: &str, path: &str, body: &str) -> (u16, String) {
        let mut s = std::net::TcpStream::connect(addr).unwrap();
        write!(
            s,
            "{method} {path} HTTP/1.0\r\nHost: x\r\nContent-Length: {}\r\n\r\n{body}",
            body.len()
        )
        .unwrap();
        let mut raw = Vec::new();
        s.read_to_end(&mut raw).unwrap();
        let out = String::from_utf8_lossy(&raw).into_owned();
        let status = out[9..12].parse().unwrap();
        let body = out.split_once("\r\n\r\n").map_or("", |x| x.1).to_string();
        (status, body)
    }

    fn set(dir: &Path) -> Drafts {
        std::fs::create_dir_all(dir.join("images")).unwrap();
        std::fs::write(dir.join("images/a_000001.jpg"), [0xFF, 0xD8, 0xFF, 0xD9]).unwrap();
        let d = Drafts {
            recording: "a.mcap".into(),
            frames: vec![Frame {
                file: "images/a_000001.jpg".into(),
                seq: 1,
                width: 100,
                height: 100,
                plates: vec![Plate {
                    corners: [[10.0, 10.0], [10.0, 20.0], [40.0, 20.0], [40.0, 10.0]],
                    color: "red".into(),
                    label: "3".into(),
                    size: "small".into(),
                    confidence: 0.9,
                    status: Status::Draft,
                }],
                complete: false,
            }],
        };
        d.save(dir).unwrap();
        d
    }

    #[test]
    fn a_posted_frame_is_saved_and_exported_and_a_bad_one_changes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let d = set(dir.path());
        let srv = ReviewServer::start(dir.path(), "127.0.0.1:0").unwrap();
        let addr = srv.addr();
        let (st, page) = request(addr, "GET", "/", "");
        assert!(st == 200 && page.contains("review.js"));
        let (st, body) = request(addr, "GET", "/api/set", "");
        assert_eq!(st, 200);
        assert_eq!(serde_json::from_str::<Drafts>(&body).unwrap(), d);
        assert_eq!(request(addr, "GET", "/images/a_000001.jpg", "").0, 200);
        assert_eq!(request(addr, "GET", "/images/..%2Fdrafts.json", "").0, 404);
        assert_eq!(request(addr, "GET", "/images/../drafts.json", "").0, 404);

        let mut f = d.frames[0].clone();
        f.plates[0].status = Status::Corrected;
        f.plates[0].label = "4".into();
        f.complete = true;
        let (st, body) = request(
            addr,
            "POST",
            "/api/frame?i=0",
            &serde_json::to_string(&f).unwrap(),
        );
        assert_eq!(st, 200, "{body}");
        let sum: serde_json::Value = serde_json::from_str(&body).unwrap();
        assert_eq!(
            (sum["reviewed"].as_u64(), sum["complete_frames"].as_u64()),
            (Some(1), Some(1))
        );
        assert_eq!(Drafts::load(dir.path()).unwrap().frames[0], f);
        let csv = std::fs::read_to_string(dir.path().join("labels.csv")).unwrap();
        assert!(
            csv.contains("images/a_000001.jpg,red,4,10.00,10.00"),
            "{csv}"
        );

        // Another frame's identity, a frame that is not there, NaN corners: refused, kept.
        let mut other = f.clone();
        other.seq = 9;
        let (st, body) = request(
            addr,
            "POST",
            "/api/frame?i=0",
            &serde_json::to_string(&other).unwrap(),
        );
        assert!(st == 400 && body.contains("seq 1"), "{body}");
        let (st, _) = request(
            addr,
            "POST",
            "/api/frame?i=5",
            &serde_json::to_string(&f).unwrap(),
        );
        assert_eq!(st, 400);
        let nan = serde_json::to_string(&f)
            .unwrap()
            .replace("10.0,10.0", "null,10.0");
        let (st, _) = request(addr, "POST", "/api/frame?i=0", &nan);
        assert_eq!(st, 400);
        assert_eq!(Drafts::load(dir.path()).unwrap().frames[0], f);
        srv.stop();
    }

    #[test]
    fn a_directory_without_a_set_is_refused_naming_what_makes_one() {
        let dir = tempfile::tempdir().unwrap();
        let e = ReviewServer::start(dir.path(), "127.0.0.1:0")
            .err()
            .unwrap();
        assert!(e.to_string().contains("drafts.json"), "{e}");
    }
}
