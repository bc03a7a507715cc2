//! Control channel of a running supervisor: a Unix stream socket (mode 0600 inside a 0700
//! directory) carrying one JSON request line and one JSON reply line per connection. The peer's
//! uid is checked with SO_PEERCRED: only the user running the pipeline may control it.

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::io::{BufRead, BufReader, ErrorKind, Write};
use std::os::unix::fs::PermissionsExt;
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A control request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "cmd", rename_all = "lowercase")]
pub enum Request {
    /// Report the stages.
    Status,
    /// Restart one stage.
    Restart {
        /// Stage name.
        stage: String,
    },
    /// Stop the pipeline.
    Stop,
}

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

    /// Serves every pending connection with `handle`.
    pub fn poll(&self, mut handle: impl FnMut(Request) -> serde_json::Value) {
        loop {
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
    stream.set_nonblocking(false)?;
    stream.set_read_timeout(Some(Duration::from_millis(500)))?;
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
        let mut line = String::new();
        BufReader::new(&stream).read_line(&mut line)?;
        match serde_json::from_str::<Request>(line.trim()) {
            Ok(req) => handle(req),
            Err(e) => serde_json::json!({"error": format!("malformed request {line:?}: {e}")}),
        }
    };
    let mut text = reply.to_string();
    text.push('\n');
    stream.write_all(text.as_bytes())?;
    Ok(())
}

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
