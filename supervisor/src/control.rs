//! Control channel of a running supervisor: a Unix stream socket (mode 0600 inside a 0700
//! directory) carrying one JSON request line and one JSON reply line per connection. The peer's
//! uid is checked with SO_PEERCRED: only the user running the pipeline may control it.

use anyhow::{bail, Context, Result};
use std::io::{BufRead, BufReader, ErrorKind, Read, Write};
use std::os::unix::fs::PermissionsExt;
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Longest one control request may hold the supervisor loop: reading its line and writing the
/// reply together, whatever the client does (a client that trickles its request or does not
/// read the reply is cut off). Part of the loop's watchdog budget ([`crate::watchdog`]).
pub const CONTROL_IO_LIMIT: Duration = Duration::from_millis(200);

pub use hawkeye_shared::control::{parse_request, Request, MAX_REQUEST_BYTES};

/// The supervisor's end.
pub struct ControlServer {
    listener: UnixListener,
    path: PathBuf,
}

impl ControlServer {
    /// Binds the socket at `path` (replacing a stale one).
    pub fn bind(path: &Path) -> Result<Self> {
        let _ = std::fs::remove_file(path);
        let listener =
            UnixListener::bind(path).with_context(|| format!("binding {}", path.display()))?;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600))?;
        listener.set_nonblocking(true)?;
        Ok(ControlServer {
            listener,
            path: path.to_path_buf(),
        })
    }

    /// Serves one pending connection, if any, with `handle`, within [`CONTROL_IO_LIMIT`]
    /// (one per call, so a burst of clients cannot hold the supervisor loop; the loop turns
    /// every few milliseconds).
    pub fn poll(&self, mut handle: impl FnMut(Request) -> serde_json::Value) {
        let stream = match self.listener.accept() {
            Ok((s, _)) => s,
            Err(e) if e.kind() == ErrorKind::WouldBlock => return,
            Err(e) => {
                tracing::warn!("control socket accept failed: {e}");
                return;
            }
        };
        if let Err(e) = serve(stream, &mut handle) {
            tracing::warn!("control request failed: {e:#}");
        }
    }
}

impl Drop for ControlServer {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

fn serve(
    mut stream: UnixStream,
    handle: &mut impl FnMut(Request) -> serde_json::Value,
) -> Result<()> {
    let deadline = Instant::now() + CONTROL_IO_LIMIT;
    stream.set_nonblocking(false)?;
    let me = nix::unistd::geteuid().as_raw();
    let peer = nix::sys::socket::getsockopt(&stream, nix::sys::socket::sockopt::PeerCredentials)?;
    let reply = if peer.uid() != me {
        tracing::warn!(
            "refused control request from uid {} (pid {})",
            peer.uid(),
            peer.pid()
        );
        serde_json::json!({"error": format!(
            "refused: this pipeline belongs to uid {me}; uid {} may not control it", peer.uid())})
    } else {
        let line = read_line_by(&stream, deadline)?;
        match parse_request(&line) {
            Ok(req) => handle(req),
            Err(e) => serde_json::json!({ "error": e }),
        }
    };
    let mut text = reply.to_string();
    text.push('\n');
    stream.set_write_timeout(Some(remaining(deadline)?))?;
    stream.write_all(text.as_bytes())?;
    Ok(())
}

/// Time left until `deadline`; an error once it has passed.
fn remaining(deadline: Instant) -> std::io::Result<Duration> {
    let left = deadline.saturating_duration_since(Instant::now());
    if left.is_zero() {
        return Err(std::io::Error::new(
            ErrorKind::TimedOut,
            format!("client took more than {} ms", CONTROL_IO_LIMIT.as_millis()),
        ));
    }
    Ok(left)
}

/// Reads one request line (without its newline) from `stream` by `deadline`: each read waits
/// only for the time left, so a client sending a byte at a time cannot stretch it.
fn read_line_by(mut stream: &UnixStream, deadline: Instant) -> std::io::Result<String> {
    let mut bytes = Vec::new();
    let mut chunk = [0u8; 512];
    loop {
        stream.set_read_timeout(Some(remaining(deadline)?))?;
        match stream.read(&mut chunk) {
            Ok(0) => break,
            Ok(n) => {
                bytes.extend_from_slice(&chunk[..n]);
                if let Some(end) = bytes.iter().position(|&b| b == b'\n') {
                    bytes.truncate(end);
                    break;
                }
                if bytes.len() > MAX_REQUEST_BYTES {
                    return Err(std::io::Error::new(
                        ErrorKind::InvalidData,
                        format!("request longer than {MAX_REQUEST_BYTES} bytes"),
                    ));
                }
            }
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                return Err(std::io::Error::new(
                    ErrorKind::TimedOut,
                    format!(
                        "client sent no complete request within {} ms",
                        CONTROL_IO_LIMIT.as_millis()
                    ),
                ))
            }
            Err(e) => return Err(e),
        }
    }
    Ok(String::from_utf8_lossy(&bytes).into_owned())
}

/// The supervisor refused a request because the configuration file it read is not valid:
/// `hawkeye` exits 2 (a configuration error), as when it reads a bad file itself.
#[derive(Debug)]
pub struct ConfigRefused(pub String);

impl std::fmt::Display for ConfigRefused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ConfigRefused {}

/// Sends one request to the supervisor of `instance` and returns its reply.
pub fn request(instance: &str, req: &Request) -> Result<serde_json::Value> {
    let path = crate::paths::control_socket(instance);
    let mut stream = match UnixStream::connect(&path) {
        Ok(s) => s,
        Err(e)
            if matches!(e.kind(), ErrorKind::PermissionDenied) || e.raw_os_error() == Some(13) =>
        {
            let owner = crate::paths::instance_owner(instance)
                .map(|u| u.to_string())
                .unwrap_or_else(|| "another user".into());
            bail!(
                "refused: instance {instance:?} belongs to uid {owner} and you are uid {}; only that user may control it",
                nix::unistd::geteuid()
            );
        }
        Err(e) if matches!(e.kind(), ErrorKind::NotFound | ErrorKind::ConnectionRefused) => {
            bail!(
                "no hawkeye pipeline is running as instance {instance:?} (no live control socket at {}); start one with `hawkeye run --instance {instance}`",
                path.display()
            );
        }
        Err(e) => return Err(e).with_context(|| format!("connecting to {}", path.display())),
    };
    stream.set_read_timeout(Some(Duration::from_secs(10)))?;
    let mut text = serde_json::to_string(req)?;
    text.push('\n');
    stream.write_all(text.as_bytes())?;
    let mut line = String::new();
    BufReader::new(&stream)
        .read_line(&mut line)
        .context("reading the supervisor's reply")?;
    let v: serde_json::Value =
        serde_json::from_str(line.trim()).with_context(|| format!("malformed reply {line:?}"))?;
    if let Some(err) = v.get("error").and_then(|e| e.as_str()) {
        if v.get("config_error").and_then(|c| c.as_bool()) == Some(true) {
            return Err(ConfigRefused(err.to_string()).into());
        }
        bail!("{err}");
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_have_a_stable_wire_form() {
        assert_eq!(
            serde_json::to_string(&Request::Status).unwrap(),
            r#"{"cmd":"status"}"#
        );
        let r: Request = serde_json::from_str(r#"{"cmd":"restart","stage":"detector"}"#).unwrap();
        assert_eq!(
            r,
            Request::Restart {
                stage: "detector".into()
            }
        );
        let r: Request = serde_json::from_str(r#"{"cmd":"params"}"#).unwrap();
        assert_eq!(r, Request::Params { stage: None });
        assert_eq!(
            serde_json::to_string(&Request::Set {
                key: "predictor.dispersion_mrad".into(),
                value: "3".into()
            })
            .unwrap(),
            r#"{"cmd":"set","key":"predictor.dispersion_mrad","value":"3"}"#
        );
        assert_eq!(
            serde_json::to_string(&Request::Save).unwrap(),
            r#"{"cmd":"save"}"#
        );
    }

    #[test]
    fn a_client_that_sends_nothing_is_cut_off_and_the_next_one_is_served() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.sock");
        let server = ControlServer::bind(&path).unwrap();
        let silent = UnixStream::connect(&path).unwrap();
        let mut served = 0;
        // The silent client is accepted first; poll must return without a request from it.
        server.poll(|_| {
            served += 1;
            serde_json::json!({})
        });
        assert_eq!(served, 0);
        let mut rest = Vec::new();
        (&silent).read_to_end(&mut rest).unwrap();
        assert!(rest.is_empty(), "the silent client got {rest:?}");
        let mut s = UnixStream::connect(&path).unwrap();
        s.write_all(b"{\"cmd\":\"stop\"}\n").unwrap();
        let mut seen = None;
        server.poll(|r| {
            seen = Some(r);
            serde_json::json!({"ok": true})
        });
        assert_eq!(seen, Some(Request::Stop));
    }

    #[test]
    fn server_answers_its_own_user() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.sock");
        let server = ControlServer::bind(&path).unwrap();
        let client = std::thread::spawn({
            let path = path.clone();
            move || {
                let mut s = UnixStream::connect(&path).unwrap();
                s.write_all(b"{\"cmd\":\"status\"}\n").unwrap();
                let mut line = String::new();
                BufReader::new(&s).read_line(&mut line).unwrap();
                line
            }
        });
        let mut seen = None;
        for _ in 0..200 {
            server.poll(|r| {
                seen = Some(r);
                serde_json::json!({"ok": true})
            });
            if seen.is_some() {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(seen, Some(Request::Status));
        assert_eq!(client.join().unwrap().trim(), r#"{"ok":true}"#);
    }
}
