//! `hawkeye bench transport`: one-way latency of iceoryx2 zero-copy against a copying
//! Unix-domain stream socket, between two processes, for payloads from 1 KiB to 16 MiB.
//!
//! The bench process is the sender; it starts the receiving peer (`hawkeye bench-peer ...`) once
//! per (transport, size). One sample is in flight at a time: the sender writes the whole payload
//! (fill pattern, seq in the first and last 8 bytes), takes `sent_ns` (CLOCK_MONOTONIC), hands the
//! payload to the transport and waits until the peer acknowledges it. The peer wakes up (iceoryx2:
//! blocked on an event listener; socket: blocked in `read`), checks the seq and a checksum of the
//! first and last [`EDGE_BYTES`] bytes, stamps `t_checked` and keeps `t_checked - sent_ns`. At the
//! end it prints its latencies on stdout, where the bench reads them.
//!
//! Writing the payload is outside the measured span for both transports; the socket's copy into
//! and out of the kernel is inside it, which is exactly what zero-copy saves.

use anyhow::{anyhow, bail, Context, Result};
use hawkeye_shared::clock::monotonic_ns;
use hawkeye_shared::services::{self, Ipc};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStderr, ChildStdout, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Payload sizes measured: 1 KiB, 64 KiB, 1 MiB, one 1440×1080×3 BGR frame, 16 MiB.
pub const PAYLOAD_SIZES: [usize; 5] = [1024, 65536, 1048576, 4665600, 16777216];

/// Samples sent before the measured ones and not counted (page faults, connection set-up).
pub const WARMUP: usize = 20;

/// Bytes at each end of the payload the receiver sums for its checksum.
pub const EDGE_BYTES: usize = 64;

/// `transport` value of the iceoryx2 runs.
pub const IOX: &str = "iceoryx2";
/// `transport` value of the Unix-socket runs.
pub const UNIX: &str = "unix-socket";

/// Smallest payload: the seq is written into its first and last 8 bytes.
const MIN_BYTES: usize = 16;
/// Longest wait for one sample or its acknowledgement before the bench fails.
const STEP_TIMEOUT: Duration = Duration::from_secs(10);
/// Longest wait for the peer to start (or to finish and print its result).
const START_TIMEOUT: Duration = Duration::from_secs(30);
/// How often the sender checks that the peer is still alive while waiting for an ack.
const ALIVE_POLL: Duration = Duration::from_millis(200);
/// Prefix of the protocol lines the peer prints on stdout; other lines are ignored.
const PEER_TAG: &str = "hawkeye-bench-peer";
/// Unix-socket frame header: seq and sent_ns, little endian.
const UNIX_HEADER: usize = 16;

/// The hidden subcommand of the `hawkeye` binary that runs [`run_peer`].
pub const PEER_COMMAND: &str = "bench-peer";

/// Arguments of `hawkeye bench-peer`, the receiving side of `hawkeye bench transport` (the
/// binary parses its flags of the same names into this).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PeerArgs {
    /// Transport to receive on: `iceoryx2` or `unix-socket`.
    pub transport: String,
    /// Payload size in bytes.
    pub bytes: usize,
    /// Samples to measure (after the warm-up ones).
    pub samples: usize,
    /// iceoryx2 instance of the bench run.
    pub instance: String,
    /// Socket to connect to (unix-socket only).
    pub socket: Option<std::path::PathBuf>,
}

impl PeerArgs {
    /// The command line the bench starts its peer with (after the executable):
    /// `bench-peer --transport T --bytes N --samples S --instance I [--socket P]`.
    pub fn command_line(&self) -> Vec<std::ffi::OsString> {
        let mut v: Vec<std::ffi::OsString> = [
            PEER_COMMAND,
            "--transport",
            &self.transport,
            "--bytes",
            &self.bytes.to_string(),
            "--samples",
            &self.samples.to_string(),
            "--instance",
            &self.instance,
        ]
        .into_iter()
        .map(Into::into)
        .collect();
        if let Some(socket) = &self.socket {
            v.push("--socket".into());
            v.push(socket.into());
        }
        v
    }
}

/// Latency of one transport at one payload size.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TransportResult {
    /// `iceoryx2` or `unix-socket`.
    pub transport: String,
    /// Payload size in bytes.
    pub bytes: usize,
    /// Measured samples.
    pub samples: usize,
    /// Median latency, microseconds (0.1 µs resolution).
    pub p50_us: f64,
    /// 99th percentile latency, microseconds.
    pub p99_us: f64,
    /// Largest latency, microseconds.
    pub max_us: f64,
}

/// Result of `hawkeye bench transport`: one entry per (transport, size).
#[derive(Debug, Clone, serde::Serialize)]
pub struct TransportReport {
    /// Entries ordered by size, iceoryx2 before unix-socket.
    pub results: Vec<TransportResult>,
}

/// User header of a bench sample.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("hawkeye::BenchHeader")]
pub struct BenchHeader {
    /// Sample number, warm-up included, from 0.
    pub seq: u64,
    /// CLOCK_MONOTONIC ns when the payload was fully written.
    pub sent_ns: u64,
}

/// What the peer prints on stdout at the end.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct PeerOutput {
    latencies_ns: Vec<u64>,
}

// ---------------------------------------------------------------------------------------------
// Payload pattern and check

fn pattern_byte(i: usize, seq: u64) -> u8 {
    (i as u8).wrapping_mul(31).wrapping_add(seq as u8 ^ 0x5a)
}

/// The byte at `i` of a `len`-byte payload of sample `seq`: the seq (little endian) in the first
/// and last 8 bytes, the fill pattern between.
fn expected_byte(i: usize, len: usize, seq: u64) -> u8 {
    let s = seq.to_le_bytes();
    if i >= len - 8 {
        s[i - (len - 8)]
    } else if i < 8 {
        s[i]
    } else {
        pattern_byte(i, seq)
    }
}

/// Writes the seq into the first and last 8 bytes (`buf.len() >= 16`).
fn stamp_seq(buf: &mut [u8], seq: u64) {
    let s = seq.to_le_bytes();
    let n = buf.len();
    buf[..8].copy_from_slice(&s);
    buf[n - 8..].copy_from_slice(&s);
}

/// Writes the whole payload of sample `seq`.
fn fill_payload(buf: &mut [u8], seq: u64) {
    for (i, b) in buf.iter_mut().enumerate() {
        *b = pattern_byte(i, seq);
    }
    stamp_seq(buf, seq);
}

/// Indices summed by the checksum: the first and the last `EDGE_BYTES` bytes.
fn edge_indices(len: usize) -> impl Iterator<Item = usize> {
    let e = EDGE_BYTES.min(len);
    (0..e).chain(len - e..len)
}

fn edge_checksum(buf: &[u8]) -> u64 {
    edge_indices(buf.len()).map(|i| buf[i] as u64).sum()
}

fn expected_edge_checksum(len: usize, seq: u64) -> u64 {
    edge_indices(len)
        .map(|i| expected_byte(i, len, seq) as u64)
        .sum()
}

/// Checks a received payload: the seq of its header and of both ends, and the checksum of the
/// first and last [`EDGE_BYTES`] bytes against what the pattern of sample `expected_seq` implies.
pub fn check_payload(payload: &[u8], header_seq: u64, expected_seq: u64) -> Result<()> {
    let n = payload.len();
    if n < MIN_BYTES {
        bail!("sample {expected_seq}: payload of {n} B, expected at least {MIN_BYTES} B");
    }
    if header_seq != expected_seq {
        bail!("sample {expected_seq}: its header says seq {header_seq}");
    }
    let head = u64::from_le_bytes(payload[..8].try_into().expect("8 bytes"));
    let tail = u64::from_le_bytes(payload[n - 8..].try_into().expect("8 bytes"));
    if head != expected_seq || tail != expected_seq {
        bail!("sample {expected_seq}: payload carries seq {head} in its first and {tail} in its last 8 bytes");
    }
    let got = edge_checksum(payload);
    let want = expected_edge_checksum(n, expected_seq);
    if got != want {
        bail!(
            "sample {expected_seq}: checksum of the first and last {EDGE_BYTES} bytes is {got}, \
             the fill pattern implies {want} (corrupted payload)"
        );
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// iceoryx2 services and the two sides

type PayloadService = publish_subscribe::PortFactory<Ipc, [u8], BenchHeader>;
type AckService = publish_subscribe::PortFactory<Ipc, u64, ()>;

fn payload_name(bytes: usize) -> String {
    format!("bench/payload/{bytes}")
}

fn ack_name(bytes: usize) -> String {
    format!("bench/ack/{bytes}")
}

fn service_name(name: &str) -> Result<ServiceName> {
    ServiceName::new(name).map_err(|e| anyhow!("invalid service name {name:?}: {e:?}"))
}

/// `bench/payload/{bytes}`: one subscriber, buffer 1, no history.
fn payload_service(node: &Node<Ipc>, bytes: usize) -> Result<PayloadService> {
    let name = payload_name(bytes);
    node.service_builder(&service_name(&name)?)
        .publish_subscribe::<[u8]>()
        .user_header::<BenchHeader>()
        .max_publishers(1)
        .max_subscribers(1)
        .subscriber_max_buffer_size(1)
        .subscriber_max_borrowed_samples(1)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| anyhow!("cannot open service {name:?}: {e}"))
}

/// `bench/ack/{bytes}`: the peer's acknowledgement (the seq it checked).
fn ack_service(node: &Node<Ipc>, bytes: usize) -> Result<AckService> {
    let name = ack_name(bytes);
    node.service_builder(&service_name(&name)?)
        .publish_subscribe::<u64>()
        .max_publishers(1)
        .max_subscribers(1)
        .subscriber_max_buffer_size(1)
        .subscriber_max_borrowed_samples(1)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| anyhow!("cannot open service {name:?}: {e}"))
}

/// The wake-up event paired with a bench topic (same name).
fn event_service(node: &Node<Ipc>, name: &str) -> Result<event::PortFactory<Ipc>> {
    node.service_builder(&service_name(name)?)
        .event()
        .max_notifiers(1)
        .max_listeners(1)
        .open_or_create()
        .map_err(|e| anyhow!("cannot open event service {name:?}: {e}"))
}

/// Blocks on `listener` until `poll` yields something, `STEP_TIMEOUT` passes or `alive` fails.
/// `poll` runs once before the first wait and once after every wake-up: no busy polling.
fn wait_event<T>(
    listener: &Listener<Ipc>,
    mut poll: impl FnMut() -> Result<Option<T>>,
    alive: &mut dyn FnMut() -> Result<()>,
    what: &dyn Fn() -> String,
) -> Result<T> {
    let start = Instant::now();
    loop {
        if let Some(v) = poll()? {
            return Ok(v);
        }
        let left = STEP_TIMEOUT
            .checked_sub(start.elapsed())
            .ok_or_else(|| anyhow!("{} did not arrive within {STEP_TIMEOUT:?}", what()))?;
        let woken = listener
            .timed_wait(|_| {}, left.min(ALIVE_POLL))
            .map_err(|e| anyhow!("waiting for {}: {e:?}", what()))?;
        if woken == 0 {
            alive()?;
        }
    }
}

/// Sending side of the iceoryx2 bench; fields drop in order, ports before services.
struct IoxSender {
    bytes: usize,
    publisher: Publisher<Ipc, [u8], BenchHeader>,
    notifier: Notifier<Ipc>,
    ack_sub: Subscriber<Ipc, u64, ()>,
    ack_listener: Listener<Ipc>,
    _services: (
        PayloadService,
        event::PortFactory<Ipc>,
        AckService,
        event::PortFactory<Ipc>,
    ),
}

impl IoxSender {
    fn new(node: &Node<Ipc>, bytes: usize) -> Result<Self> {
        let payload = payload_service(node, bytes)?;
        let payload_event = event_service(node, &payload_name(bytes))?;
        let ack = ack_service(node, bytes)?;
        let ack_event = event_service(node, &ack_name(bytes))?;
        let publisher = payload
            .publisher_builder()
            .initial_max_slice_len(bytes)
            .allocation_strategy(AllocationStrategy::Static)
            .max_loaned_samples(1)
            .create()
            .map_err(|e| anyhow!("cannot create the bench publisher: {e}"))?;
        let notifier = payload_event
            .notifier_builder()
            .create()
            .map_err(|e| anyhow!("cannot create the bench notifier: {e}"))?;
        let ack_sub = ack
            .subscriber_builder()
            .buffer_size(1)
            .create()
            .map_err(|e| anyhow!("cannot create the ack subscriber: {e}"))?;
        let ack_listener = ack_event
            .listener_builder()
            .create()
            .map_err(|e| anyhow!("cannot create the ack listener: {e}"))?;
        Ok(Self {
            bytes,
            publisher,
            notifier,
            ack_sub,
            ack_listener,
            _services: (payload, payload_event, ack, ack_event),
        })
    }

    /// Sends samples `0..total`, each after the previous one was acknowledged.
    fn send_all(&self, total: usize, alive: &mut dyn FnMut() -> Result<()>) -> Result<()> {
        for seq in 0..total as u64 {
            let sample = self
                .publisher
                .loan_slice_uninit(self.bytes)
                .map_err(|e| anyhow!("sample {seq}: cannot loan: {e}"))?;
            let mut sample = sample.write_from_fn(|i| pattern_byte(i, seq));
            stamp_seq(sample.payload_mut(), seq);
            let sent_ns = monotonic_ns();
            *sample.user_header_mut() = BenchHeader { seq, sent_ns };
            sample
                .send()
                .map_err(|e| anyhow!("sample {seq}: cannot send: {e}"))?;
            self.notifier
                .notify()
                .map_err(|e| anyhow!("sample {seq}: cannot notify: {e}"))?;
            let acked = wait_event(
                &self.ack_listener,
                || {
                    let s = self
                        .ack_sub
                        .receive()
                        .map_err(|e| anyhow!("sample {seq}: cannot receive the ack: {e}"))?;
                    Ok(s.map(|s| *s.payload()))
                },
                alive,
                &|| format!("acknowledgement of sample {seq}"),
            )?;
            if acked != seq {
                bail!("sample {seq}: the peer acknowledged sample {acked}");
            }
        }
        Ok(())
    }
}

/// Receiving side of the iceoryx2 bench: calls `ready` once its ports exist, then receives
/// samples `0..total` and returns the latencies of those from `warmup` on.
fn iox_receive(
    node: &Node<Ipc>,
    bytes: usize,
    total: usize,
    warmup: usize,
    ready: impl FnOnce() -> Result<()>,
) -> Result<Vec<u64>> {
    let payload = payload_service(node, bytes)?;
    let payload_event = event_service(node, &payload_name(bytes))?;
    let ack = ack_service(node, bytes)?;
    let ack_event = event_service(node, &ack_name(bytes))?;
    let subscriber = payload
        .subscriber_builder()
        .buffer_size(1)
        .create()
        .map_err(|e| anyhow!("cannot create the bench subscriber: {e}"))?;
    let listener = payload_event
        .listener_builder()
        .create()
        .map_err(|e| anyhow!("cannot create the bench listener: {e}"))?;
    let ack_pub = ack
        .publisher_builder()
        .max_loaned_samples(1)
        .create()
        .map_err(|e| anyhow!("cannot create the ack publisher: {e}"))?;
    let ack_notifier = ack_event
        .notifier_builder()
        .create()
        .map_err(|e| anyhow!("cannot create the ack notifier: {e}"))?;
    ready()?;

    let mut latencies = Vec::with_capacity(total.saturating_sub(warmup));
    for seq in 0..total as u64 {
        let sample = wait_event(
            &listener,
            || {
                subscriber
                    .receive()
                    .map_err(|e| anyhow!("sample {seq}: cannot receive: {e}"))
            },
            &mut || Ok(()),
            &|| format!("sample {seq}"),
        )?;
        let header = *sample.user_header();
        check_payload(sample.payload(), header.seq, seq)?;
        let checked_ns = monotonic_ns();
        drop(sample);
        if seq as usize >= warmup {
            latencies.push(checked_ns.saturating_sub(header.sent_ns));
        }
        ack_pub
            .send_copy(seq)
            .map_err(|e| anyhow!("sample {seq}: cannot send the ack: {e}"))?;
        ack_notifier
            .notify()
            .map_err(|e| anyhow!("sample {seq}: cannot notify the ack: {e}"))?;
    }
    Ok(latencies)
}

// ---------------------------------------------------------------------------------------------
// Unix socket: both sides

/// Sends samples `0..total` as `seq, sent_ns, payload` frames, each after the previous ack.
fn unix_send(stream: &mut UnixStream, bytes: usize, total: usize) -> Result<()> {
    let mut frame = vec![0u8; UNIX_HEADER + bytes];
    let mut ack = [0u8; 8];
    for seq in 0..total as u64 {
        fill_payload(&mut frame[UNIX_HEADER..], seq);
        let sent_ns = monotonic_ns();
        frame[..8].copy_from_slice(&seq.to_le_bytes());
        frame[8..16].copy_from_slice(&sent_ns.to_le_bytes());
        stream
            .write_all(&frame)
            .with_context(|| format!("sample {seq}: socket write"))?;
        stream
            .read_exact(&mut ack)
            .with_context(|| format!("sample {seq}: reading the acknowledgement"))?;
        let acked = u64::from_le_bytes(ack);
        if acked != seq {
            bail!("sample {seq}: the peer acknowledged sample {acked}");
        }
    }
    Ok(())
}

/// Receives samples `0..total`; returns the latencies of those from `warmup` on.
fn unix_receive(
    stream: &mut UnixStream,
    bytes: usize,
    total: usize,
    warmup: usize,
) -> Result<Vec<u64>> {
    let mut frame = vec![0u8; UNIX_HEADER + bytes];
    let mut latencies = Vec::with_capacity(total.saturating_sub(warmup));
    for seq in 0..total as u64 {
        stream
            .read_exact(&mut frame)
            .with_context(|| format!("sample {seq}: socket read"))?;
        let header_seq = u64::from_le_bytes(frame[..8].try_into().expect("8 bytes"));
        let sent_ns = u64::from_le_bytes(frame[8..16].try_into().expect("8 bytes"));
        check_payload(&frame[UNIX_HEADER..], header_seq, seq)?;
        let checked_ns = monotonic_ns();
        if seq as usize >= warmup {
            latencies.push(checked_ns.saturating_sub(sent_ns));
        }
        stream
            .write_all(&seq.to_le_bytes())
            .with_context(|| format!("sample {seq}: writing the acknowledgement"))?;
    }
    Ok(latencies)
}

/// A private directory for the socket, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> Result<Self> {
        use std::os::unix::fs::DirBuilderExt;
        let path = std::env::temp_dir().join(format!(
            "hawkeye-bench-{}-{}",
            std::process::id(),
            monotonic_ns()
        ));
        std::fs::DirBuilder::new()
            .mode(0o700)
            .create(&path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        Ok(Self(path))
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

// ---------------------------------------------------------------------------------------------
// The receiving peer process, seen from the bench

/// A running `bench-peer`: killed and reaped on drop unless it finished.
struct Peer {
    child: Child,
    lines: mpsc::Receiver<String>,
    stderr: Option<JoinHandle<String>>,
    reaped: bool,
}

impl Peer {
    fn spawn(exe: &Path, args: &PeerArgs) -> Result<Self> {
        let mut child = Command::new(exe)
            .args(args.command_line())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .with_context(|| format!("cannot start {} bench-peer", exe.display()))?;
        let stdout = child.stdout.take().expect("piped stdout");
        let stderr = child.stderr.take().expect("piped stderr");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || forward_lines(stdout, tx));
        let stderr = Some(std::thread::spawn(move || collect_stderr(stderr)));
        Ok(Self {
            child,
            lines,
            stderr,
            reaped: false,
        })
    }

    /// Fails when the peer has exited.
    fn alive(&mut self) -> Result<()> {
        match self.child.try_wait()? {
            None => Ok(()),
            Some(status) => bail!("the receiving peer exited early ({status})"),
        }
    }

    /// The next protocol line of the peer, without its tag.
    fn line(&mut self, what: &str) -> Result<String> {
        let start = Instant::now();
        loop {
            let left = START_TIMEOUT.checked_sub(start.elapsed()).ok_or_else(|| {
                anyhow!("the receiving peer did not send {what} within {START_TIMEOUT:?}")
            })?;
            match self.lines.recv_timeout(left) {
                Ok(line) => {
                    if let Some(rest) = line.strip_prefix(PEER_TAG) {
                        return Ok(rest.trim().to_string());
                    }
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    bail!("the receiving peer closed its stdout before sending {what}")
                }
            }
        }
    }

    fn wait_ready(&mut self) -> Result<()> {
        let line = self.line("ready")?;
        if line != "ready" {
            bail!("the receiving peer said {line:?} instead of ready");
        }
        Ok(())
    }

    /// Reads the latencies, then waits for a clean exit.
    fn finish(&mut self, samples: usize) -> Result<Vec<u64>> {
        let line = self.line("its result")?;
        let json = line
            .strip_prefix("result")
            .ok_or_else(|| anyhow!("the receiving peer said {line:?} instead of its result"))?;
        let out: PeerOutput = serde_json::from_str(json.trim())
            .context("the receiving peer sent an unreadable result")?;
        if out.latencies_ns.len() != samples {
            bail!(
                "the receiving peer measured {} samples, expected {samples}",
                out.latencies_ns.len()
            );
        }
        let start = Instant::now();
        let status = loop {
            if let Some(status) = self.child.try_wait()? {
                break status;
            }
            if start.elapsed() > START_TIMEOUT {
                bail!("the receiving peer did not exit within {START_TIMEOUT:?}");
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        self.reaped = true;
        if !status.success() {
            bail!("the receiving peer exited with {status}");
        }
        Ok(out.latencies_ns)
    }

    /// Kills and reaps the peer and adds its exit status and stderr to `err`.
    fn fail(&mut self, err: anyhow::Error) -> anyhow::Error {
        let status = self.kill_and_reap();
        let stderr = self
            .stderr
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default();
        let status = status.map_or_else(|| "unknown status".to_string(), |s| s.to_string());
        let stderr = stderr.trim_end();
        if stderr.is_empty() {
            err.context(format!("receiving peer ({status}), no stderr"))
        } else {
            err.context(format!("receiving peer ({status}), its stderr:\n{stderr}"))
        }
    }

    fn kill_and_reap(&mut self) -> Option<ExitStatus> {
        if self.reaped {
            return None;
        }
        if let Ok(Some(status)) = self.child.try_wait() {
            self.reaped = true;
            return Some(status);
        }
        let _ = self.child.kill();
        let status = self.child.wait().ok();
        self.reaped = true;
        status
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        self.kill_and_reap();
    }
}

fn forward_lines(stdout: ChildStdout, tx: mpsc::Sender<String>) {
    for line in BufReader::new(stdout).lines() {
        match line {
            Ok(line) => {
                if tx.send(line).is_err() {
                    return;
                }
            }
            Err(_) => return,
        }
    }
}

/// The peer's stderr, at most its last 8 KiB.
fn collect_stderr(mut stderr: ChildStderr) -> String {
    let mut buf = Vec::new();
    let _ = stderr.read_to_end(&mut buf);
    let keep = buf.len().saturating_sub(8192);
    String::from_utf8_lossy(&buf[keep..]).into_owned()
}

/// Starts the peer, runs `drive` against it and returns the peer's latencies. On any error the
/// peer is killed and reaped and its stderr is part of the error.
fn with_peer(
    exe: &Path,
    args: &PeerArgs,
    drive: impl FnOnce(&mut Peer) -> Result<()>,
) -> Result<Vec<u64>> {
    let mut peer = Peer::spawn(exe, args)?;
    let result = drive(&mut peer).and_then(|()| peer.finish(args.samples));
    result.map_err(|e| peer.fail(e))
}

// ---------------------------------------------------------------------------------------------
// The bench

fn bench_iceoryx2(node: &Node<Ipc>, exe: &Path, args: &PeerArgs) -> Result<Vec<u64>> {
    let sender = IoxSender::new(node, args.bytes)?;
    let total = WARMUP + args.samples;
    with_peer(exe, args, |peer| {
        peer.wait_ready()?;
        sender.send_all(total, &mut || peer.alive())
    })
}

fn bench_unix(dir: &TempDir, exe: &Path, args: &PeerArgs) -> Result<Vec<u64>> {
    let path = dir.0.join(format!("bench-{}.sock", args.bytes));
    let listener =
        UnixListener::bind(&path).with_context(|| format!("cannot bind {}", path.display()))?;
    let args = PeerArgs {
        socket: Some(path.clone()),
        ..args.clone()
    };
    let total = WARMUP + args.samples;
    let result = with_peer(exe, &args, |peer| {
        // The peer connects before it says ready, so accept does not block.
        peer.wait_ready()?;
        let (mut stream, _) = listener.accept().context("accepting the peer")?;
        stream.set_read_timeout(Some(STEP_TIMEOUT))?;
        unix_send(&mut stream, args.bytes, total)
    });
    let _ = std::fs::remove_file(&path);
    result
}

fn to_us(ns: u64) -> f64 {
    (ns as f64 / 100.0).round() / 10.0
}

/// Histogram of the latencies in ns, 4 significant digits (at most 64 ns error below 1 ms, so
/// the 0.1 µs of the report hold), values above 60 s clamped.
fn summarize(transport: &str, bytes: usize, latencies_ns: &[u64]) -> Result<TransportResult> {
    let mut hist = hdrhistogram::Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 4)
        .context("cannot create the latency histogram")?;
    for &ns in latencies_ns {
        hist.saturating_record(ns.max(1));
    }
    Ok(TransportResult {
        transport: transport.to_string(),
        bytes,
        samples: hist.len() as usize,
        p50_us: to_us(hist.value_at_quantile(0.50)),
        p99_us: to_us(hist.value_at_quantile(0.99)),
        max_us: to_us(hist.max()),
    })
}

/// Files of `instance` still in /dev/shm.
fn shm_leftovers(instance: &str) -> Vec<PathBuf> {
    let prefix = services::instance_prefix(instance);
    std::fs::read_dir("/dev/shm")
        .map(|dir| {
            dir.filter_map(|e| e.ok())
                .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
                .map(|e| e.path())
                .collect()
        })
        .unwrap_or_default()
}

/// Removes what is left of the bench's private instance once its nodes are gone: resources of
/// dead nodes, then the files iceoryx2 keeps per prefix (its global management file).
fn clean_instance(instance: &str) -> Result<()> {
    services::clean_dead_nodes(instance)?;
    let cfg = services::iceoryx_config(instance)?;
    let mut alive = 0;
    let _ = Node::<Ipc>::list(&cfg, |state| {
        if !matches!(state, NodeState::Dead(_)) {
            alive += 1;
        }
        CallbackProgression::Continue
    });
    if alive > 0 {
        bail!("{alive} node(s) of bench instance {instance:?} are still alive");
    }
    for path in shm_leftovers(instance) {
        let _ = std::fs::remove_file(path);
    }
    let left = shm_leftovers(instance);
    if !left.is_empty() {
        bail!("bench instance {instance:?} left {left:?} in /dev/shm");
    }
    Ok(())
}

/// Runs the whole benchmark; `exe` is the `hawkeye` binary, started as the receiving peer with
/// `exe bench-peer --transport T --bytes N --samples S --instance I [--socket P]`.
pub fn run(samples: usize, exe: &std::path::Path) -> anyhow::Result<TransportReport> {
    if samples == 0 {
        bail!("--samples must be at least 1");
    }
    let instance = format!("bench{}", std::process::id());
    services::clean_dead_nodes(&instance)?;
    let result = run_sizes(&instance, samples, exe);
    let cleaned = clean_instance(&instance);
    let report = result?;
    cleaned?;
    Ok(report)
}

fn run_sizes(instance: &str, samples: usize, exe: &Path) -> Result<TransportReport> {
    let node = services::create_node(instance, "bench")?;
    let dir = TempDir::new()?;
    let mut results = Vec::new();
    for bytes in PAYLOAD_SIZES {
        let args = PeerArgs {
            transport: IOX.to_string(),
            bytes,
            samples,
            instance: instance.to_string(),
            socket: None,
        };
        let lat = bench_iceoryx2(&node, exe, &args)
            .with_context(|| format!("{IOX} bench with {bytes} B payloads"))?;
        results.push(summarize(IOX, bytes, &lat)?);

        let args = PeerArgs {
            transport: UNIX.to_string(),
            ..args
        };
        let lat = bench_unix(&dir, exe, &args)
            .with_context(|| format!("{UNIX} bench with {bytes} B payloads"))?;
        results.push(summarize(UNIX, bytes, &lat)?);
    }
    Ok(TransportReport { results })
}

/// The receiving side (what `hawkeye bench-peer` runs).
pub fn run_peer(args: &PeerArgs) -> anyhow::Result<()> {
    if args.bytes < MIN_BYTES {
        bail!("--bytes must be at least {MIN_BYTES}");
    }
    let total = WARMUP + args.samples;
    let ready = || -> Result<()> {
        let mut out = std::io::stdout().lock();
        writeln!(out, "{PEER_TAG} ready")?;
        out.flush()?;
        Ok(())
    };
    let latencies_ns = match args.transport.as_str() {
        IOX => {
            let node = services::create_node(&args.instance, "bench-peer")?;
            iox_receive(&node, args.bytes, total, WARMUP, ready)?
        }
        UNIX => {
            let path = args
                .socket
                .as_ref()
                .ok_or_else(|| anyhow!("--socket is required with --transport {UNIX}"))?;
            let mut stream = UnixStream::connect(path)
                .with_context(|| format!("cannot connect to {}", path.display()))?;
            stream.set_read_timeout(Some(STEP_TIMEOUT))?;
            ready()?;
            unix_receive(&mut stream, args.bytes, total, WARMUP)?
        }
        other => bail!("unknown transport {other:?}: use {IOX} or {UNIX}"),
    };
    let json = serde_json::to_string(&PeerOutput { latencies_ns })?;
    let mut out = std::io::stdout().lock();
    writeln!(out, "{PEER_TAG} result {json}")?;
    out.flush()?;
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Table

fn size_label(bytes: usize) -> String {
    const KIB: usize = 1024;
    const MIB: usize = 1024 * 1024;
    if bytes == 1440 * 1080 * 3 {
        format!("{bytes} B (1440x1080x3)")
    } else if bytes >= MIB && bytes & (MIB - 1) == 0 {
        format!("{} MiB", bytes / MIB)
    } else if bytes >= KIB && bytes & (KIB - 1) == 0 {
        format!("{} KiB", bytes / KIB)
    } else {
        format!("{bytes} B")
    }
}

impl TransportReport {
    /// Human-readable table: one row per (size, transport), and on each unix-socket row the ratio
    /// of its p50 to the iceoryx2 p50 of the same size.
    pub fn to_table(&self) -> String {
        let mut sizes: Vec<usize> = Vec::new();
        for r in &self.results {
            if !sizes.contains(&r.bytes) {
                sizes.push(r.bytes);
            }
        }
        let mut out = String::from(
            "one-way latency, payload written by the sender -> checked by the receiver (separate processes)\n",
        );
        out.push_str(&format!(
            "{:<24} {:<12} {:>8} {:>10} {:>10} {:>10} {:>18}\n",
            "payload", "transport", "samples", "p50 µs", "p99 µs", "max µs", "p50 unix/iceoryx2"
        ));
        for bytes in sizes {
            let iox_p50 = self
                .results
                .iter()
                .find(|r| r.bytes == bytes && r.transport == IOX)
                .map(|r| r.p50_us);
            for r in self.results.iter().filter(|r| r.bytes == bytes) {
                let ratio = match (r.transport.as_str(), iox_p50) {
                    (UNIX, Some(iox)) if iox > 0.0 => format!("{:.1}x", r.p50_us / iox),
                    (UNIX, _) => "-".to_string(),
                    _ => String::new(),
                };
                out.push_str(&format!(
                    "{:<24} {:<12} {:>8} {:>10.1} {:>10.1} {:>10.1} {:>18}\n",
                    size_label(bytes),
                    r.transport,
                    r.samples,
                    r.p50_us,
                    r.p99_us,
                    r.max_us,
                    ratio
                ));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn payload_check_accepts_the_pattern_and_detects_corruption() {
        for len in [16, 100, 1024, 4665600] {
            let mut buf = vec![0u8; len];
            fill_payload(&mut buf, 7);
            check_payload(&buf, 7, 7).unwrap();
            for i in edge_indices(len).filter(|&i| i >= 8 && i < len - 8) {
                buf[i] ^= 0x01;
                let err = check_payload(&buf, 7, 7).unwrap_err().to_string();
                assert!(
                    err.contains("sample 7") && err.contains("checksum"),
                    "{err}"
                );
                buf[i] ^= 0x01;
            }
            check_payload(&buf, 7, 7).unwrap();
        }
    }

    #[test]
    fn payload_check_detects_wrong_or_stale_seq() {
        let mut buf = vec![0u8; 1024];
        fill_payload(&mut buf, 6);
        // A stale payload (sample 6) delivered as sample 7.
        let err = check_payload(&buf, 7, 7).unwrap_err().to_string();
        assert!(err.contains("sample 7"), "{err}");
        // The header names another sample.
        let err = check_payload(&buf, 6, 7).unwrap_err().to_string();
        assert!(err.contains("sample 7") && err.contains("seq 6"), "{err}");
        // Only the last 8 bytes still carry the old seq (torn write).
        fill_payload(&mut buf, 7);
        buf[1016..].copy_from_slice(&6u64.to_le_bytes());
        assert!(check_payload(&buf, 7, 7).is_err());
        // Too short to carry a seq at both ends.
        assert!(check_payload(&[0u8; 15], 0, 0).is_err());
    }

    fn fake_report() -> TransportReport {
        let mut results = Vec::new();
        for (k, bytes) in PAYLOAD_SIZES.into_iter().enumerate() {
            for (transport, p50) in [(IOX, 20.0), (UNIX, 40.0 * (k + 1) as f64)] {
                results.push(TransportResult {
                    transport: transport.to_string(),
                    bytes,
                    samples: 300,
                    p50_us: p50,
                    p99_us: p50 * 2.0,
                    max_us: p50 * 3.0,
                });
            }
        }
        TransportReport { results }
    }

    #[test]
    fn table_lists_every_size_for_both_transports_with_the_ratio() {
        let table = fake_report().to_table();
        let rows: Vec<&str> = table.lines().skip(2).collect();
        assert_eq!(rows.len(), 2 * PAYLOAD_SIZES.len(), "{table}");
        for (k, bytes) in PAYLOAD_SIZES.into_iter().enumerate() {
            let label = size_label(bytes);
            let of_size: Vec<&&str> = rows.iter().filter(|r| r.starts_with(&label)).collect();
            assert_eq!(of_size.len(), 2, "{label}: {table}");
            assert!(of_size.iter().any(|r| r.contains(IOX)), "{table}");
            let unix = of_size.iter().find(|r| r.contains(UNIX)).expect("unix row");
            let ratio = format!("{:.1}x", 2.0 * (k + 1) as f64);
            assert!(unix.trim_end().ends_with(&ratio), "{unix}");
        }
        assert!(table.contains("1 KiB") && table.contains("16 MiB"));
        assert!(table.contains("4665600 B"));
    }

    #[test]
    fn json_has_the_contract_shape() {
        let v = serde_json::to_value(fake_report()).unwrap();
        let results = v["results"].as_array().unwrap();
        assert_eq!(results.len(), 10);
        let e = results[6].as_object().unwrap();
        let mut keys: Vec<&str> = e.keys().map(String::as_str).collect();
        keys.sort_unstable();
        assert_eq!(
            keys,
            [
                "bytes",
                "max_us",
                "p50_us",
                "p99_us",
                "samples",
                "transport"
            ]
        );
        assert_eq!(e["transport"], "iceoryx2");
        assert_eq!(e["bytes"], 4665600);
        assert!(e["p50_us"].is_f64());
    }

    #[test]
    fn histogram_summary_reports_microseconds_with_a_tenth_resolution() {
        let lat: Vec<u64> = (1..=100).map(|k| k * 1_000 + 40).collect();
        let r = summarize(IOX, 1024, &lat).unwrap();
        assert_eq!(r.samples, 100);
        assert_eq!(r.p50_us, 50.0);
        assert_eq!(r.p99_us, 99.0);
        assert_eq!(r.max_us, 100.0);
    }

    #[test]
    fn the_peer_command_line_names_every_argument() {
        let args = PeerArgs {
            transport: UNIX.to_string(),
            bytes: 1024,
            samples: 5,
            instance: "b1".to_string(),
            socket: Some("/tmp/s".into()),
        };
        let line: Vec<String> = args
            .command_line()
            .iter()
            .map(|a| a.to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            line,
            [
                PEER_COMMAND,
                "--transport",
                UNIX,
                "--bytes",
                "1024",
                "--samples",
                "5",
                "--instance",
                "b1",
                "--socket",
                "/tmp/s"
            ]
        );
        let no_socket = PeerArgs {
            socket: None,
            ..args
        };
        assert_eq!(no_socket.command_line().len(), 9);
    }

    #[test]
    fn unix_socket_framing_round_trips_in_process() {
        let (mut a, mut b) = UnixStream::pair().unwrap();
        let receiver = std::thread::spawn(move || unix_receive(&mut b, 4096, WARMUP + 5, WARMUP));
        unix_send(&mut a, 4096, WARMUP + 5).unwrap();
        let lat = receiver.join().unwrap().unwrap();
        assert_eq!(lat.len(), 5);
    }

    #[test]
    fn unix_receiver_names_the_sample_of_a_corrupted_frame() {
        let (mut a, mut b) = UnixStream::pair().unwrap();
        let receiver = std::thread::spawn(move || unix_receive(&mut b, 1024, 1, 0));
        let mut frame = vec![0u8; UNIX_HEADER + 1024];
        fill_payload(&mut frame[UNIX_HEADER..], 0);
        frame[UNIX_HEADER + 20] ^= 0xff;
        a.write_all(&frame).unwrap();
        let err = receiver.join().unwrap().unwrap_err().to_string();
        assert!(err.contains("sample 0"), "{err}");
    }

    #[test]
    fn a_failing_peer_is_reaped_and_its_stderr_reported() {
        // `/bin/sh bench-peer ...` fails at once: no such script.
        let args = PeerArgs {
            transport: UNIX.to_string(),
            bytes: 1024,
            samples: 1,
            instance: "unused".to_string(),
            socket: None,
        };
        let err = with_peer(Path::new("/bin/sh"), &args, |peer| peer.wait_ready()).unwrap_err();
        let msg = format!("{err:#}");
        assert!(msg.contains("exit status"), "{msg}");
        assert!(
            msg.contains("stderr") && msg.contains("bench-peer"),
            "{msg}"
        );
        assert!(msg.contains("ready"), "{msg}");
    }

    #[test]
    fn iceoryx2_round_trip_in_process_leaves_no_shared_memory() {
        let instance = format!("tbench{}", std::process::id());
        let (tx, rx) = mpsc::channel();
        let inst = instance.clone();
        let receiver = std::thread::spawn(move || -> Result<Vec<u64>> {
            let node = services::create_node(&inst, "peer")?;
            iox_receive(&node, 1024, WARMUP + 5, WARMUP, || {
                tx.send(()).map_err(|e| anyhow!("{e}"))
            })
        });
        {
            let node = services::create_node(&instance, "bench").unwrap();
            let sender = IoxSender::new(&node, 1024).unwrap();
            rx.recv_timeout(START_TIMEOUT).unwrap();
            sender.send_all(WARMUP + 5, &mut || Ok(())).unwrap();
        }
        let lat = receiver.join().unwrap().unwrap();
        assert_eq!(lat.len(), 5);
        clean_instance(&instance).unwrap();
        assert!(shm_leftovers(&instance).is_empty());
    }
}
