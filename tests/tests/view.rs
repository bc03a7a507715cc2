//! `hawkeye view` in a real headless Chromium (Debian's chromium and chromium-driver, which the
//! set-up installs), driven over WebDriver: against the pipeline on the simulated arena the page
//! loads, its image updates, and the plate boxes it draws on its canvas lie within a few pixels
//! of where the arena's truth puts the plates. With nobody watching, the view holds no frame
//! subscriber; a port in use is refused with the address and the pipeline runs on.

use hawkeye_e2e::{all_running, binary, Harness};
use serde_json::{json, Value};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The arena at 30 fps: the detector, the browser and the view share this machine's 2 cores.
const ARENA: &str = "[camera]\nfps = 30.0\n";
const CHROMIUM: &str = "/usr/bin/chromium";
const CHROMEDRIVER: &str = "/usr/bin/chromedriver";

/// `GET path` on the view; status and body.
fn get(addr: SocketAddr, path: &str) -> (u16, String) {
    let mut s = TcpStream::connect(addr).expect("connecting to the view");
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    write!(s, "GET {path} HTTP/1.0\r\nHost: localhost\r\n\r\n").unwrap();
    let mut out = String::new();
    let _ = s.read_to_string(&mut out);
    let status = out.get(9..12).and_then(|c| c.parse().ok()).unwrap_or(0);
    let body = out
        .split_once("\r\n\r\n")
        .map_or("", |(_, b)| b)
        .to_string();
    (status, body)
}

/// Whether the view holds a frame subscriber, from `/api/stats`.
fn watching_frames(addr: SocketAddr) -> Option<bool> {
    let (st, body) = get(addr, "/api/stats");
    if st != 200 {
        return None;
    }
    serde_json::from_str::<Value>(&body).ok()?["watching_frames"].as_bool()
}

fn wait_until(what: &str, timeout: Duration, mut f: impl FnMut() -> bool) {
    let start = Instant::now();
    while !f() {
        assert!(start.elapsed() < timeout, "{what} within {timeout:?}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Starts `cmd` (a tool that prints one JSON line once it serves), hands the process to `h`
/// and returns its index there and that line; `what` names it in failures.
fn start_serving(h: &mut Harness, mut cmd: Command, what: &str) -> (usize, Value) {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap_or_else(|e| panic!("spawning {what}: {e}"));
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap_or_else(|e| panic!("the first line of {what}: {e}"));
    let i = h.adopt(child);
    let started = serde_json::from_str(&line)
        .unwrap_or_else(|e| panic!("{what} printed {line:?}, not one JSON line: {e}"));
    (i, started)
}

/// chromedriver on a free port, stopped on drop (it closes its browsers with it).
struct Driver(Child, u16);

impl Driver {
    fn start() -> Self {
        for p in [CHROMIUM, CHROMEDRIVER] {
            assert!(
                std::path::Path::new(p).exists(),
                "{p} is missing: run scripts/setup.sh (it installs Debian's chromium and \
                 chromium-driver)"
            );
        }
        let port = free_port();
        let child = Command::new(CHROMEDRIVER)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("starting chromedriver");
        let d = Driver(child, port);
        wait_until("chromedriver listens", Duration::from_secs(20), || {
            TcpStream::connect(("127.0.0.1", port)).is_ok()
        });
        d
    }
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// What the page drew, read from its canvas in one script (so the overlay and the pixels are
/// of the same frame): for each visible true plate, its box in canvas pixels and the box of
/// the plate-colour pixels around it.
const READ_CANVAS: &str = r#"
const v = window.hawkeyeView.last;
if (!v) return null;
const c = document.getElementById("picture");
const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
const s = v.image_width / v.width;
const plate = (x, y) => { const i = 4 * (y * c.width + x); return d[i] < 60 && d[i + 1] > 200 && d[i + 2] < 60; };
const boxes = v.truth.filter((t) => t.visible).map((t) => {
  const xs = t.corners.map((p) => p[0] * s), ys = t.corners.map((p) => p[1] * s);
  const truth = [Math.min(...xs), Math.min(...ys), Math.max(...xs), Math.max(...ys)];
  const m = 12;
  let drawn = null;
  for (let y = Math.max(0, Math.floor(truth[1] - m)); y < Math.min(c.height, truth[3] + m); y++) {
    for (let x = Math.max(0, Math.floor(truth[0] - m)); x < Math.min(c.width, truth[2] + m); x++) {
      if (!plate(x, y)) continue;
      drawn = drawn ? [Math.min(drawn[0], x), Math.min(drawn[1], y), Math.max(drawn[2], x), Math.max(drawn[3], y)] : [x, y, x, y];
    }
  }
  return { truth, drawn };
});
let sum = 0;
for (let i = 0; i < d.length; i += 997) sum = (sum * 31 + d[i]) % 1000000007;
return { seq: v.seq, frames: window.hawkeyeView.framesDrawn, plates: v.plates.length, scale: s, boxes, hash: sum };
"#;

/// A WebDriver session in headless Chromium through chromedriver on `driver_port`, with the
/// flags this closed network needs (no background networking, a fresh profile in `profile`).
async fn chromium(driver_port: u16, profile: &std::path::Path, window: &str) -> fantoccini::Client {
    let mut caps = serde_json::Map::new();
    caps.insert(
        "goog:chromeOptions".into(),
        json!({
            "binary": CHROMIUM,
            "args": [
                "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--disable-quic", "--no-first-run", "--disable-background-networking",
                "--disable-component-update", "--disable-sync",
                format!("--window-size={window}"),
                format!("--user-data-dir={}", profile.display()),
            ],
        }),
    );
    let connector = hyper_util::client::legacy::connect::HttpConnector::new();
    fantoccini::ClientBuilder::new(connector)
        .capabilities(caps)
        .connect(&format!("http://127.0.0.1:{driver_port}"))
        .await
        .expect("a WebDriver session in headless Chromium")
}

async fn browse(driver_port: u16, url: &str, profile: &std::path::Path) -> Vec<Value> {
    let client = chromium(driver_port, profile, "1280,900").await;
    client.goto(url).await.expect("loading the view");
    let title = client.title().await.expect("the page title");
    assert_eq!(title, "hawkeye view");
    // Read the canvas a few times, a second apart, once frames come.
    let mut reads = Vec::new();
    let start = Instant::now();
    while reads.len() < 4 {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the page drew no frames: {reads:?}"
        );
        let r = client
            .execute(READ_CANVAS, vec![])
            .await
            .expect("reading the canvas");
        if r.is_object() && r["frames"].as_u64().unwrap_or(0) >= 2 {
            reads.push(r);
            tokio::time::sleep(Duration::from_secs(1)).await;
        } else {
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    }
    client.close().await.expect("closing the browser");
    reads
}

#[test]
fn the_page_shows_the_arena_with_plate_boxes_where_the_truth_puts_them() {
    let mut h = Harness::new("view");
    let cfg = h.config(ARENA);
    h.spawn_run(&cfg, &["--duration", "120"]);
    assert!(
        h.wait_status(&cfg, Duration::from_secs(60), all_running)
            .is_some(),
        "the pipeline did not start"
    );
    let view = h.hawkeye(&cfg, &["view", "--bind", "127.0.0.1:0", "--json"]);
    let (v, started) = start_serving(&mut h, view, "hawkeye view");
    let addr: SocketAddr = started["addr"].as_str().unwrap().parse().unwrap();
    let url = started["url"].as_str().unwrap().to_string();

    // Nobody watching: no frame subscriber.
    wait_until("the view's first figures", Duration::from_secs(10), || {
        watching_frames(addr).is_some()
    });
    assert_eq!(watching_frames(addr), Some(false));

    // A second view on the same port is refused, naming it; the pipeline runs on.
    let taken = h
        .hawkeye(&cfg, &["view", "--bind", &addr.to_string()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&taken.stderr);
    assert!(
        !taken.status.success() && err.contains(&addr.to_string()) && err.contains("--bind"),
        "{err}"
    );

    let driver = Driver::start();
    let profile = tempfile::tempdir().unwrap();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let reads = rt.block_on(browse(driver.1, &url, profile.path()));
    drop(driver);

    // The image updates: newer frames, other pixels.
    let seqs: Vec<u64> = reads.iter().map(|r| r["seq"].as_u64().unwrap()).collect();
    assert!(
        seqs.windows(2).all(|w| w[1] > w[0]),
        "frames drawn: {seqs:?}"
    );
    let hashes: std::collections::BTreeSet<u64> =
        reads.iter().map(|r| r["hash"].as_u64().unwrap()).collect();
    assert!(hashes.len() > 1, "the canvas never changed: {reads:?}");

    // Boxes where the truth puts the plates: every visible plate the detector drew lies within
    // 3 canvas pixels of its true box (plus the 2-pixel line), and most visible plates were drawn.
    let (mut visible, mut drawn) = (0, 0);
    for r in &reads {
        for b in r["boxes"].as_array().unwrap() {
            visible += 1;
            let t: Vec<f64> = serde_json::from_value(b["truth"].clone()).unwrap();
            let Some(d) = b["drawn"].as_array() else {
                continue;
            };
            drawn += 1;
            let d: Vec<f64> = d.iter().map(|x| x.as_f64().unwrap()).collect();
            let off = t
                .iter()
                .zip(&d)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(
                off <= 4.0,
                "drawn box {d:?} vs truth {t:?} (canvas px): {r}"
            );
        }
    }
    assert!(visible >= 2, "the arena showed no plates: {reads:?}");
    assert!(
        drawn * 4 >= visible * 3,
        "{drawn} of {visible} visible plates drawn"
    );

    // The page closed: the frame subscriber is dropped again.
    assert_eq!(watching_frames(addr), Some(true));
    wait_until(
        "the view drops its frame subscriber",
        Duration::from_secs(15),
        || watching_frames(addr) == Some(false),
    );

    // SIGINT ends the view cleanly.
    let pid = nix::unistd::Pid::from_raw(h.child(v).id() as i32);
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGINT).unwrap();
    let start = Instant::now();
    let status = loop {
        if let Some(s) = h.child(v).try_wait().unwrap() {
            break s;
        }
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "the view did not stop"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "the view exited with {status}");
    assert!(
        h.wait_status(&cfg, Duration::from_secs(5), all_running)
            .is_some(),
        "the pipeline stopped with the view"
    );
}

/// Reads WebSocket messages until `done` says so or `timeout` passes.
fn read_ws(
    ws: &mut tungstenite::WebSocket<tungstenite::stream::MaybeTlsStream<TcpStream>>,
    timeout: Duration,
    mut done: impl FnMut(tungstenite::Message) -> bool,
) {
    let start = Instant::now();
    loop {
        assert!(start.elapsed() < timeout, "the Foxglove server went quiet");
        match ws.read() {
            Ok(m) => {
                if done(m) {
                    return;
                }
            }
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(e) => panic!("reading the Foxglove server: {e}"),
        }
    }
}

#[test]
fn a_foxglove_client_gets_the_image_and_its_annotations_at_the_same_stamps() {
    use tungstenite::client::IntoClientRequest;
    let mut h = Harness::new("fox");
    let cfg = h.config(ARENA);
    h.spawn_run(&cfg, &["--duration", "120"]);
    assert!(
        h.wait_status(&cfg, Duration::from_secs(60), all_running)
            .is_some(),
        "the pipeline did not start"
    );
    let view = h.hawkeye(
        &cfg,
        &[
            "view",
            "--bind",
            "127.0.0.1:0",
            "--foxglove",
            "127.0.0.1:0",
            "--json",
        ],
    );
    let (_, started) = start_serving(&mut h, view, "hawkeye view");
    let addr: SocketAddr = started["addr"].as_str().unwrap().parse().unwrap();
    let port = started["foxglove_port"].as_u64().expect("a Foxglove port");
    wait_until("the view's first figures", Duration::from_secs(10), || {
        watching_frames(addr).is_some()
    });
    assert_eq!(watching_frames(addr), Some(false), "nobody connected yet");

    let mut req = format!("ws://127.0.0.1:{port}/")
        .into_client_request()
        .unwrap();
    req.headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut ws, _) = tungstenite::connect(req).expect("a Foxglove WebSocket connection");
    if let tungstenite::stream::MaybeTlsStream::Plain(s) = ws.get_mut() {
        s.set_read_timeout(Some(Duration::from_millis(500)))
            .unwrap();
    }
    // The advertised channels: the image and its annotations as Foxglove's schemas.
    let mut channels: std::collections::BTreeMap<String, (u64, String)> = Default::default();
    read_ws(&mut ws, Duration::from_secs(20), |m| {
        if let tungstenite::Message::Text(t) = m {
            let v: Value = serde_json::from_str(t.as_str()).unwrap();
            if v["op"] == "advertise" {
                for c in v["channels"].as_array().unwrap() {
                    channels.insert(
                        c["topic"].as_str().unwrap().to_string(),
                        (
                            c["id"].as_u64().unwrap(),
                            c["schemaName"].as_str().unwrap_or("").to_string(),
                        ),
                    );
                }
            }
        }
        channels.contains_key("/hawkeye/image") && channels.contains_key("/hawkeye/annotations")
    });
    assert_eq!(channels["/hawkeye/image"].1, "foxglove.CompressedImage");
    assert_eq!(
        channels["/hawkeye/annotations"].1,
        "foxglove.ImageAnnotations"
    );
    let sub = json!({"op": "subscribe", "subscriptions": [
        {"id": 1, "channelId": channels["/hawkeye/image"].0},
        {"id": 2, "channelId": channels["/hawkeye/annotations"].0},
    ]});
    ws.send(tungstenite::Message::text(sub.to_string()))
        .unwrap();

    // Message data: opcode 1, subscription id (u32 LE), log time (u64 LE), the payload.
    let (mut images, mut notes) = (Vec::new(), Vec::new());
    read_ws(&mut ws, Duration::from_secs(30), |m| {
        if let tungstenite::Message::Binary(b) = m {
            if b.len() > 13 && b[0] == 1 {
                let id = u32::from_le_bytes(b[1..5].try_into().unwrap());
                let t = u64::from_le_bytes(b[5..13].try_into().unwrap());
                let payload = b[13..].to_vec();
                match id {
                    1 => images.push((t, payload)),
                    2 => notes.push((t, payload)),
                    _ => {}
                }
            }
        }
        images.len() >= 5 && notes.len() >= 5
    });
    assert_eq!(
        watching_frames(addr),
        Some(true),
        "a connected client watches"
    );
    for (_, p) in &images {
        assert!(
            p.windows(3).any(|w| w == [0xFF, 0xD8, 0xFF]) && p.windows(4).any(|w| w == b"jpeg"),
            "an image message without a JPEG"
        );
    }
    let image_times: std::collections::BTreeSet<u64> = images.iter().map(|x| x.0).collect();
    let paired = notes.iter().filter(|n| image_times.contains(&n.0)).count();
    assert!(
        paired >= 3,
        "annotations at the images' stamps: {paired} of {}",
        notes.len()
    );
    // Wall-clock stamps (Foxglove shows wall time): within a minute of now.
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64;
    assert!(images.iter().all(|(t, _)| t.abs_diff(now) < 60_000_000_000));
    let _ = ws.close(None);
    drop(ws);
    wait_until(
        "the view drops its frame subscriber after the client left",
        Duration::from_secs(15),
        || watching_frames(addr) == Some(false),
    );
}

/// Drives the review page: accept every draft of the first frame and mark it complete, reject
/// the first plate of the second; what the page posted is read back from the set on disk.
async fn review_in_browser(driver_port: u16, url: &str, profile: &std::path::Path) -> Value {
    use fantoccini::key::Key;
    use fantoccini::Locator;
    let client = chromium(driver_port, profile, "1400,900").await;
    client.goto(url).await.expect("loading the review page");
    let wait = |script: &'static str| {
        let client = client.clone();
        async move {
            let start = Instant::now();
            loop {
                let v = client.execute(script, vec![]).await.expect("a script");
                if v.as_bool() == Some(true) {
                    return;
                }
                assert!(
                    start.elapsed() < Duration::from_secs(30),
                    "waited for {script}"
                );
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        }
    };
    wait("return window.hawkeyeReview.img !== null && window.hawkeyeReview.frames.length > 1")
        .await;
    let body = client.find(Locator::Css("body")).await.unwrap();
    body.send_keys("A").await.unwrap();
    wait("return window.hawkeyeReview.saves >= 1").await;
    body.send_keys("c").await.unwrap();
    wait("return window.hawkeyeReview.saves >= 2").await;
    body.send_keys(&String::from(char::from(Key::Right)))
        .await
        .unwrap();
    wait("return window.hawkeyeReview.index === 1 && window.hawkeyeReview.img !== null").await;
    body.send_keys("x").await.unwrap();
    wait("return window.hawkeyeReview.saves >= 3").await;
    let error = client
        .execute("return window.hawkeyeReview.error", vec![])
        .await
        .unwrap();
    client.close().await.expect("closing the browser");
    error
}

#[test]
fn a_recording_becomes_a_data_set_whose_drafts_are_reviewed_in_the_browser() {
    let mut h = Harness::new("set");
    let cfg = h.config("[camera]\nfps = 30.0\npixel_format = \"bayer_rg8\"\n");
    let file = h.dir.path().join("match.mcap");
    let recorder = h
        .hawkeye(
            &cfg,
            &["record", "--out", file.to_str().unwrap(), "--duration", "5"],
        )
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawning hawkeye record");
    let run = h.spawn_run(&cfg, &["--duration", "6"]);
    assert!(recorder.wait_with_output().unwrap().status.success());
    assert!(h.wait_output(run, Duration::from_secs(60)).status.success());

    let set = h.dir.path().join("set");
    let out = Command::new(binary("hawkeye"))
        .args([
            "dataset",
            "from-recording",
            file.to_str().unwrap(),
            "--out",
            set.to_str().unwrap(),
            "--every",
            "10",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let made: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let frames = made["frames"].as_u64().unwrap();
    assert!(
        frames >= 2 && made["plates"].as_u64().unwrap() >= frames,
        "{made}"
    );
    // The images are the frames, debayered, at full size; the drafts open in LabelRoboMaster.
    let drafts: Value =
        serde_json::from_slice(&std::fs::read(set.join("drafts.json")).unwrap()).unwrap();
    let first = &drafts["frames"][0];
    let jpeg = std::fs::read(set.join(first["file"].as_str().unwrap())).unwrap();
    assert!(jpeg.starts_with(&[0xFF, 0xD8]));
    assert_eq!(
        (first["width"].as_u64(), first["height"].as_u64()),
        (Some(1440), Some(1080))
    );
    let stem = std::path::Path::new(first["file"].as_str().unwrap())
        .file_stem()
        .unwrap()
        .to_string_lossy()
        .into_owned();
    let lrm = std::fs::read_to_string(set.join("labels").join(format!("{stem}.txt"))).unwrap();
    for line in lrm.lines() {
        let v: Vec<f64> = line.split(' ').map(|x| x.parse().unwrap()).collect();
        assert!(v.len() == 13 && (0.0..16.0).contains(&v[0]), "{line}");
        assert!(v[1..].iter().all(|x| (0.0..=1.0).contains(x)), "{line}");
    }
    let csv = std::fs::read_to_string(set.join("labels.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1, "nothing reviewed yet: {csv}");

    // The review page, in headless Chromium.
    let mut review = Command::new(binary("hawkeye"));
    review.args([
        "dataset",
        "review",
        set.to_str().unwrap(),
        "--bind",
        "127.0.0.1:0",
        "--json",
    ]);
    let (_, started) = start_serving(&mut h, review, "hawkeye dataset review");
    let url = started["url"].as_str().unwrap().to_string();
    let driver = Driver::start();
    let profile = tempfile::tempdir().unwrap();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let error = rt.block_on(review_in_browser(driver.1, &url, profile.path()));
    drop(driver);
    assert_eq!(error, Value::Null, "the page reported a failed save");

    let after: Value =
        serde_json::from_slice(&std::fs::read(set.join("drafts.json")).unwrap()).unwrap();
    let f0 = &after["frames"][0];
    let n0 = f0["plates"].as_array().unwrap().len();
    assert!(f0["plates"]
        .as_array()
        .unwrap()
        .iter()
        .all(|p| p["status"] == "accepted"));
    assert_eq!(f0["complete"], true);
    assert_eq!(after["frames"][1]["plates"][0]["status"], "rejected");
    let csv = std::fs::read_to_string(set.join("labels.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + n0, "the accepted plates: {csv}");
    let images = std::fs::read_to_string(set.join("images.csv")).unwrap();
    assert!(images.lines().nth(1).unwrap().contains(",yes,"), "{images}");
}
