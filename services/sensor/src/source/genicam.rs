//! `camera.source = "genicam"`: a USB3 Vision or GigE Vision industrial camera (Hikrobot,
//! Daheng, MindVision, Basler...) through Aravis, the open GenICam implementation.
//!
//! Set-up, in this order, each value checked against what the camera allows and refused with
//! that range ([`SourceError::Rejected`], a configuration error): GigE packet size
//! (`camera.genicam.packet_size`, 0 negotiates) or USB asynchronous streaming
//! (`camera.genicam.usb_async`); pixel format (`camera.pixel_format`: BayerRG8/BG8/GR8/GB8,
//! Mono8, BGR8, RGB8); `camera.width` × `camera.height` from the sensor's top-left corner;
//! manual exposure `camera.exposure_us`; gain `camera.genicam.gain_db` (dB where the camera has
//! `Gain`, its raw units where it has only `GainRaw`); white balance (`"keep"`, `"once"`,
//! `"ratios"`); trigger (free-run at `camera.fps`, software-triggered at `camera.fps` on absolute
//! CLOCK_MONOTONIC deadlines, or a hardware line).
//!
//! Frames: a capture thread owns the camera and its stream (Aravis fills
//! `camera.genicam.buffers` buffers of its own in its stream thread); a completed buffer is
//! handed to the sensor, which copies it once into the loaned shared-memory sample (RGB8 is
//! reordered into BGR8 during that copy) and gives the buffer back to the stream. Buffers that
//! are not complete (lost packets, timeout, size mismatch) are counted
//! ([`super::SourceHealth::incomplete`]) and never passed on. The camera's frame ids give the
//! frames lost before each delivered one ([`Capture::skipped`]).
//!
//! Capture instant: the camera's timestamp mapped onto CLOCK_MONOTONIC where the camera has one
//! ([`TimestampMap`]: the smallest receipt-minus-timestamp offset seen recently, less one
//! frame period of read-out and transfer), plus half the exposure; a camera without timestamps,
//! or whose timestamps do not advance at one nanosecond per nanosecond (Hikrobot USB3 cameras'
//! are off by 10×), is stamped at host receipt less [`super::capture_delay_ns`].
//!
//! Faults: a camera absent at start or unplugged while running (Aravis's control-lost signal,
//! or a camera silent for [`silence_ns`] that does not answer a register read) is said once
//! ("waiting for camera"), reopened with backoff (100 ms doubling to 2 s) and set up again; the
//! MCU link keeps running meanwhile and `hawkeye status` shows `camera.connected: false`
//! (counter `CAMERA_CONNECTED`).
//!
//! Zero copy: Aravis can fill caller memory (`arv_buffer_new_full`), but a buffer queued to the
//! stream is filled at a time Aravis chooses, while an iceoryx2 sample must stay loaned from
//! queueing to publishing; queueing `buffers` loaned samples would hold that many chunks of the
//! frame service for ever and publish them out of loan order. The one copy (a 4.67 MB frame:
//! about 0.5 ms here) is the simpler, safe path; see docs/architecture.md.

use super::{Capture, FrameBuffer, FrameFormat, FrameSource, Readiness, SourceError, SourceHealth};
use aravis::prelude::*;
use aravis::{glib, AcquisitionMode, Auto, Buffer, BufferStatus, Camera, Stream, UvUsbMode};
use hawkeye_shared::clock::monotonic_ns;
use hawkeye_shared::config::{
    CameraConfig, CameraPixelFormat, GenicamTrigger, GenicamWhiteBalance,
};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, Once};
use std::thread::JoinHandle;
use std::time::Duration;

/// First reopen delay after the camera is lost or absent, ns; doubles up to [`REOPEN_MAX_NS`].
const REOPEN_INITIAL_NS: u64 = 100_000_000;
/// Reopen delay cap, ns.
const REOPEN_MAX_NS: u64 = 2_000_000_000;
/// Longest the capture thread blocks in Aravis before it looks at its stop flag, µs.
const POP_TIMEOUT_US: u64 = 20_000;
/// Longest the source waits for its capture thread to stop when dropped, ns.
const STOP_WAIT_NS: u64 = 1_500_000_000;
/// Frames over which [`TimestampMap`] keeps its smallest offset before starting a new window.
const MAP_WINDOW: u32 = 256;

/// How long a camera may deliver nothing before it is probed (a register read) and, when it
/// does not answer, treated as lost: 20 frame periods, at least 1 s, ns.
pub fn silence_ns(fps: f64) -> u64 {
    let period = if fps > 0.0 { 1e9 / fps } else { 0.0 };
    ((20.0 * period) as u64).max(1_000_000_000)
}

/// Makes Aravis's in-process simulated camera ("Fake_1") discoverable. Aravis keeps it off
/// unless asked; the `aravis` crate does not bind the call.
pub fn enable_fake_interface() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // SAFETY: a NUL-terminated static string; Aravis copies what it needs and the call has
        // no other precondition (it only flags an interface as enabled).
        unsafe { aravis_sys::arv_enable_interface(c"Fake".as_ptr()) };
    });
}

/// Maps a camera's timestamps (ns of its own clock) onto CLOCK_MONOTONIC: the offset is the
/// smallest (host receipt − camera timestamp) seen over the current and the previous window of
/// [`MAP_WINDOW`] frames (the least delayed receipts; a window lets slow drift through), less
/// `transfer_ns` (read-out and transfer, which even the fastest receipt includes). A clock that
/// does not run at 1 ns per ns (within 2 %, checked after 1 s) is refused: frames are stamped at
/// receipt instead.
#[derive(Debug, Clone)]
pub struct TimestampMap {
    transfer_ns: u64,
    window_min: Option<i128>,
    previous_min: Option<i128>,
    in_window: u32,
    first: Option<(u64, u64)>,
    rate_ok: Option<bool>,
}

impl TimestampMap {
    /// A map that subtracts `transfer_ns` from the fastest receipt.
    pub fn new(transfer_ns: u64) -> Self {
        TimestampMap {
            transfer_ns,
            window_min: None,
            previous_min: None,
            in_window: 0,
            first: None,
            rate_ok: None,
        }
    }

    /// The CLOCK_MONOTONIC instant of camera time `device_ns`, a frame received at host time
    /// `receipt_ns`; `None` when the camera has no usable clock (a zero timestamp, or a rate
    /// that is not 1).
    pub fn map(&mut self, device_ns: u64, receipt_ns: u64) -> Option<u64> {
        if device_ns == 0 || self.rate_ok == Some(false) {
            return None;
        }
        match self.first {
            None => self.first = Some((device_ns, receipt_ns)),
            Some((d0, h0)) if self.rate_ok.is_none() && receipt_ns > h0 + 1_000_000_000 => {
                let rate = device_ns.wrapping_sub(d0) as f64 / (receipt_ns - h0) as f64;
                let ok = (0.98..=1.02).contains(&rate);
                self.rate_ok = Some(ok);
                if !ok {
                    tracing::warn!(
                        "camera timestamps advance {rate:.3} ns per host ns, not 1: stamping \
                         frames at host receipt"
                    );
                    return None;
                }
            }
            Some(_) => {}
        }
        let offset = i128::from(receipt_ns) - i128::from(device_ns);
        self.window_min = Some(self.window_min.map_or(offset, |m| m.min(offset)));
        self.in_window += 1;
        let best = match self.previous_min {
            Some(p) => p.min(self.window_min.unwrap_or(p)),
            None => self.window_min.unwrap_or(offset),
        };
        if self.in_window >= MAP_WINDOW {
            self.previous_min = self.window_min.take();
            self.in_window = 0;
        }
        let t = i128::from(device_ns) + best - i128::from(self.transfer_ns);
        Some(t.clamp(0, i128::from(receipt_ns)) as u64)
    }
}

/// A completed frame waiting for the sensor.
struct Ready {
    buffer: Buffer,
    /// Stream generation it came from (a new one after each reconnection).
    generation: u64,
    frame_id: u64,
    captured_ns: u64,
    /// When the stream handed the whole buffer over, CLOCK_MONOTONIC ns.
    received_ns: u64,
}

/// State shared by the capture thread and the sensor.
struct Shared {
    ready: Option<Ready>,
    /// Buffers the sensor has copied, to be queued again (by the thread, to its stream).
    returned: Vec<(Buffer, u64)>,
    connected: bool,
    incomplete: u64,
    lost_packets: u64,
    failure: Option<SourceError>,
    exposure_us: f32,
    /// Vendor, model and id of the camera once connected.
    id: Option<String>,
}

struct Handoff {
    shared: Mutex<Shared>,
    put: Condvar,
    stop: AtomicBool,
}

impl Handoff {
    fn lock(&self) -> MutexGuard<'_, Shared> {
        self.shared.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A GenICam camera through Aravis.
pub struct GenicamSource {
    handoff: Arc<Handoff>,
    thread: Option<JoinHandle<()>>,
    format: FrameFormat,
    /// Bytes per pixel the camera sends in RGB order (reordered to BGR in the copy).
    swap_rgb: bool,
    describe: String,
    seq: u64,
    last: Option<(u64, u64)>,
}

/// The camera, its stream and what was set.
struct Opened {
    camera: Camera,
    stream: Stream,
    id: String,
    exposure_us: f64,
    payload: usize,
}

/// `camera.genicam.device` for messages.
fn device_name(cam: &CameraConfig) -> String {
    if cam.genicam.device.is_empty() {
        "(first camera)".into()
    } else {
        cam.genicam.device.clone()
    }
}

fn aravis_err(device: &str, what: &str, e: glib::Error) -> SourceError {
    SourceError::Genicam {
        device: device.into(),
        what: what.into(),
        reason: e.message().to_string(),
    }
}

fn rejected(device: &str, key: &str, value: impl ToString, allowed: impl ToString) -> SourceError {
    SourceError::Rejected {
        device: device.into(),
        key: key.into(),
        value: value.to_string(),
        allowed: allowed.to_string(),
    }
}

/// The Aravis device id of the discovered camera whose serial number is `serial`.
fn device_id_of_serial(serial: &str) -> Option<String> {
    let text = |p: *const std::ffi::c_char| {
        // SAFETY: Aravis returns NULL or a NUL-terminated string it owns, valid until the
        // next device-list update (this thread copies it at once; updates happen in this
        // function only, which the capture thread alone calls).
        (!p.is_null()).then(|| {
            unsafe { std::ffi::CStr::from_ptr(p) }
                .to_string_lossy()
                .into_owned()
        })
    };
    // SAFETY: no arguments; Aravis rebuilds its device list (its own lock guards it).
    unsafe { aravis_sys::arv_update_device_list() };
    // SAFETY: no arguments.
    let n = unsafe { aravis_sys::arv_get_n_devices() };
    (0..n).find_map(|i| {
        // SAFETY: `i` is below the device count just read.
        let (sn, id) = unsafe {
            (
                text(aravis_sys::arv_get_device_serial_nbr(i)),
                text(aravis_sys::arv_get_device_id(i)),
            )
        };
        (sn.as_deref() == Some(serial)).then_some(id).flatten()
    })
}

/// Checks `value` against the camera's `bounds` of `key` and sets it.
fn set_bounded(
    device: &str,
    key: &str,
    value: f64,
    bounds: Result<(f64, f64), glib::Error>,
    set: impl FnOnce(f64) -> Result<(), glib::Error>,
) -> Result<(), SourceError> {
    let (lo, hi) = bounds.map_err(|e| rejected(device, key, value, format!("nothing ({e})")))?;
    if !(lo..=hi).contains(&value) {
        return Err(rejected(device, key, value, format!("{lo} ..= {hi}")));
    }
    set(value).map_err(|e| rejected(device, key, value, format!("{lo} ..= {hi} ({e})")))
}

/// Opens the camera `cam.genicam.device` names and sets it up.
///
/// # Errors
/// [`SourceError::GenicamNotFound`] when no such camera answers (not a configuration error:
/// the sensor waits for it); [`SourceError::Rejected`] when the camera refuses a configured
/// value (a configuration error); [`SourceError::Genicam`] for another Aravis failure.
fn open_camera(cam: &CameraConfig) -> Result<Opened, SourceError> {
    let g = &cam.genicam;
    let name = device_name(cam);
    if g.device.starts_with("Fake_") {
        enable_fake_interface();
    }
    let id = (!g.device.is_empty()).then_some(g.device.as_str());
    let camera = match Camera::new(id) {
        Ok(c) => c,
        // Aravis matches ids, "Vendor-Serial", user ids and addresses; a bare serial number
        // is looked up among the discovered cameras.
        Err(e) => match id.and_then(device_id_of_serial) {
            Some(found) => Camera::new(Some(&found)),
            None => Err(e),
        }
        .map_err(|e| SourceError::GenicamNotFound {
            device: name.clone(),
            reason: e.message().to_string(),
        })?,
    };
    let dev = &name;
    if camera.is_gv_device() {
        if g.packet_size == 0 {
            if let Err(e) = camera.gv_auto_packet_size() {
                tracing::warn!(
                    "camera {dev}: packet size negotiation failed ({e}); keeping its own"
                );
            }
        } else {
            camera
                .gv_set_packet_size(g.packet_size as i32)
                .map_err(|e| rejected(dev, "camera.genicam.packet_size", g.packet_size, e))?;
        }
    }
    if camera.is_uv_device() {
        camera.uv_set_usb_mode(if g.usb_async {
            UvUsbMode::Async
        } else {
            UvUsbMode::Sync
        });
    }
    // Pixel format.
    let available: Vec<String> = camera
        .dup_available_pixel_formats_as_strings()
        .map_err(|e| aravis_err(dev, "listing pixel formats", e))?
        .iter()
        .map(|s| s.to_string())
        .collect();
    let wanted = cam.pixel_format.genicam_names();
    let Some(pf) = wanted.iter().find(|n| available.iter().any(|a| a == *n)) else {
        return Err(rejected(
            dev,
            "camera.pixel_format",
            format!(
                "\"{}\" ({})",
                cam.pixel_format.as_str(),
                wanted.join(" or ")
            ),
            available.join(", "),
        ));
    };
    camera
        .set_pixel_format_from_string(pf)
        .map_err(|e| rejected(dev, "camera.pixel_format", pf, e))?;
    // Region.
    let (wlo, whi) = camera
        .width_bounds()
        .map_err(|e| aravis_err(dev, "reading the width range", e))?;
    let (hlo, hhi) = camera
        .height_bounds()
        .map_err(|e| aravis_err(dev, "reading the height range", e))?;
    let (w, h) = (cam.width as i32, cam.height as i32);
    if !(wlo..=whi).contains(&w) || !(hlo..=hhi).contains(&h) {
        return Err(rejected(
            dev,
            "camera.width x camera.height",
            format!("{w}x{h}"),
            format!("{wlo}..={whi} x {hlo}..={hhi}"),
        ));
    }
    camera
        .set_region(0, 0, w, h)
        .map_err(|e| rejected(dev, "camera.width x camera.height", format!("{w}x{h}"), e))?;
    let (_, _, gw, gh) = camera
        .region()
        .map_err(|e| aravis_err(dev, "reading the region", e))?;
    if (gw, gh) != (w, h) {
        return Err(rejected(
            dev,
            "camera.width x camera.height",
            format!("{w}x{h}"),
            format!(
                "sizes on its increments ({}, {}); it set {gw}x{gh}",
                camera.width_increment().unwrap_or(1),
                camera.height_increment().unwrap_or(1)
            ),
        ));
    }
    // Exposure.
    if camera.is_exposure_auto_available().unwrap_or(false) {
        let _ = camera.set_exposure_time_auto(Auto::Off);
    }
    set_bounded(
        dev,
        "camera.exposure_us",
        cam.exposure_us,
        camera.exposure_time_bounds(),
        |v| camera.set_exposure_time(v),
    )?;
    let exposure_us = camera.exposure_time().unwrap_or(cam.exposure_us);
    // Gain.
    if let Some(gain) = g.gain_db {
        if camera.is_gain_auto_available().unwrap_or(false) {
            let _ = camera.set_gain_auto(Auto::Off);
        }
        set_bounded(
            dev,
            "camera.genicam.gain_db",
            gain,
            camera.gain_bounds(),
            |v| camera.set_gain(v),
        )?;
    }
    // White balance.
    match g.white_balance {
        GenicamWhiteBalance::Keep => {}
        GenicamWhiteBalance::Once => {
            camera.set_string("BalanceWhiteAuto", "Once").map_err(|e| {
                rejected(
                    dev,
                    "camera.genicam.white_balance",
                    "\"once\"",
                    format!("\"keep\" only (no BalanceWhiteAuto: {e})"),
                )
            })?
        }
        GenicamWhiteBalance::Ratios => {
            for (channel, ratio) in ["Red", "Green", "Blue"].iter().zip(g.balance_ratios) {
                if let Err(e) = camera.set_string("BalanceRatioSelector", channel) {
                    if *channel == "Green" && ratio == 1.0 {
                        continue; // many cameras balance red and blue against a fixed green
                    }
                    return Err(rejected(
                        dev,
                        "camera.genicam.balance_ratios",
                        format!("{channel} {ratio}"),
                        format!("no BalanceRatioSelector {channel} ({e})"),
                    ));
                }
                set_bounded(
                    dev,
                    "camera.genicam.balance_ratios",
                    ratio,
                    camera.float_bounds("BalanceRatio"),
                    |v| camera.set_float("BalanceRatio", v),
                )?;
            }
        }
    }
    // Trigger and rate.
    match g.trigger {
        GenicamTrigger::FreeRun => {
            let _ = camera.clear_triggers();
            if camera.is_frame_rate_available().unwrap_or(false) {
                // (arv_camera_set_frame_rate_enable is newer than Aravis 0.8.26.)
                let _ = camera.set_boolean("AcquisitionFrameRateEnable", true);
                set_bounded(
                    dev,
                    "camera.fps",
                    cam.fps,
                    camera.frame_rate_bounds(),
                    |v| camera.set_frame_rate(v),
                )?;
            } else {
                tracing::warn!("camera {dev} has no frame-rate control; it runs at its own rate");
            }
        }
        GenicamTrigger::Software => {
            camera.set_trigger("Software").map_err(|e| {
                rejected(
                    dev,
                    "camera.genicam.trigger",
                    "\"software\"",
                    format!("no software trigger ({e})"),
                )
            })?;
        }
        GenicamTrigger::Line => {
            camera.set_trigger(&g.trigger_line).map_err(|e| {
                let sources = camera
                    .dup_available_trigger_sources()
                    .map(|v| {
                        v.iter()
                            .map(|s| s.to_string())
                            .collect::<Vec<_>>()
                            .join(", ")
                    })
                    .unwrap_or_default();
                rejected(
                    dev,
                    "camera.genicam.trigger_line",
                    &g.trigger_line,
                    format!("{sources} ({e})"),
                )
            })?;
        }
    }
    camera
        .set_acquisition_mode(AcquisitionMode::Continuous)
        .map_err(|e| aravis_err(dev, "setting continuous acquisition", e))?;
    let payload = camera
        .payload()
        .map_err(|e| aravis_err(dev, "reading the payload size", e))? as usize;
    let stream = camera
        .create_stream()
        .map_err(|e| aravis_err(dev, "creating the stream", e))?;
    for _ in 0..g.buffers {
        stream.push_buffer(Buffer::new_allocate(payload));
    }
    camera
        .start_acquisition()
        .map_err(|e| aravis_err(dev, "starting acquisition", e))?;
    let id = [
        camera.vendor_name().map(|s| s.to_string()),
        camera.model_name().map(|s| s.to_string()),
        camera.device_id().map(|s| s.to_string()),
    ]
    .into_iter()
    .flatten()
    .filter(|s| !s.is_empty())
    .collect::<Vec<_>>()
    .join(" ");
    let id = if id.is_empty() { name.clone() } else { id };
    Ok(Opened {
        camera,
        stream,
        id,
        exposure_us,
        payload,
    })
}

impl GenicamSource {
    /// Starts the capture thread, which opens the camera `cam.genicam.device` names (the first
    /// one when empty), sets it up and streams; a camera that is not there yet is waited for.
    ///
    /// # Errors
    /// [`SourceError::ThreadGone`] when no thread can start. Set-up failures come from
    /// [`FrameSource::wait_ready`]: [`SourceError::Rejected`] (a configuration error) when the
    /// camera refuses a configured value, the message giving what it allows.
    pub fn open(cam: &CameraConfig) -> Result<Self, SourceError> {
        let format = FrameFormat::of_camera(cam);
        let name = device_name(cam);
        // Opening blocks (GigE discovery, a USB reset): it happens on the capture thread, so the
        // stage's heartbeats and MCU link start at once. A refused value arrives as the error
        // of the next `wait_ready`.
        let connected = false;
        let describe = format!(
            "GenICam camera {name}, {}x{} {} at {} fps ({}), exposure {} µs",
            cam.width,
            cam.height,
            cam.pixel_format.as_str(),
            cam.fps,
            cam.genicam.trigger,
            cam.exposure_us,
        );
        let handoff = Arc::new(Handoff {
            shared: Mutex::new(Shared {
                ready: None,
                returned: Vec::new(),
                connected,
                incomplete: 0,
                lost_packets: 0,
                failure: None,
                exposure_us: cam.exposure_us as f32,
                id: None,
            }),
            put: Condvar::new(),
            stop: AtomicBool::new(false),
        });
        let grabber = Grabber {
            cam: cam.clone(),
            name,
            format,
            handoff: handoff.clone(),
        };
        let thread = std::thread::Builder::new()
            .name("genicam-grabber".into())
            .spawn(move || grabber.run())
            .map_err(|e| SourceError::ThreadGone(format!("GenICam camera: {e}")))?;
        Ok(GenicamSource {
            handoff,
            thread: Some(thread),
            format,
            swap_rgb: cam.pixel_format == CameraPixelFormat::Rgb8,
            describe,
            seq: 0,
            last: None,
        })
    }
}

impl FrameSource for GenicamSource {
    fn format(&self) -> FrameFormat {
        self.format
    }

    fn wait_ready(&mut self, until_ns: u64) -> Result<Readiness, SourceError> {
        let mut s = self.handoff.lock();
        loop {
            if s.ready.is_some() {
                return Ok(Readiness::Ready);
            }
            if let Some(e) = s.failure.take() {
                return Err(e);
            }
            let now = monotonic_ns();
            if now >= until_ns {
                return Ok(Readiness::Pending);
            }
            s = self
                .handoff
                .put
                .wait_timeout(s, Duration::from_nanos(until_ns - now))
                .unwrap_or_else(|e| e.into_inner())
                .0;
            if s.ready.is_none()
                && s.failure.is_none()
                && self.thread.as_ref().is_some_and(|t| t.is_finished())
            {
                return Err(SourceError::ThreadGone("GenICam camera".into()));
            }
        }
    }

    fn read_into(&mut self, buf: &mut FrameBuffer<'_>) -> Result<Capture, SourceError> {
        let (ready, exposure_us) = {
            let mut s = self.handoff.lock();
            (s.ready.take().ok_or(SourceError::NotReady)?, s.exposure_us)
        };
        let n = self.format.frame_bytes();
        let (data, len) = ready.buffer.data();
        let copied = if data.is_null() || len < n {
            Err(SourceError::FrameLayout {
                what: self.describe.clone(),
                got: format!("{len} bytes"),
                expected: format!("{n} bytes"),
            })
        } else {
            // SAFETY: Aravis's buffer holds `len` >= `n` bytes at `data`, written by its stream
            // (the status was checked as Success); the buffer is owned here until it is given
            // back below, so nothing writes them meanwhile.
            let src = unsafe { std::slice::from_raw_parts(data, n) };
            if self.swap_rgb {
                let dst = buf.uninit_mut();
                if dst.len() != n {
                    Err(SourceError::BufferSize {
                        needed: n,
                        got: dst.len(),
                    })
                } else {
                    for (d, s) in dst.chunks_exact_mut(3).zip(src.chunks_exact(3)) {
                        d[0].write(s[2]);
                        d[1].write(s[1]);
                        d[2].write(s[0]);
                    }
                    // SAFETY: every byte was written just now (n is a multiple of 3).
                    unsafe { buf.assume_init() };
                    Ok(())
                }
            } else {
                buf.copy_from(src)
            }
        };
        let Ready {
            buffer,
            generation,
            frame_id,
            captured_ns,
            received_ns,
        } = ready;
        self.handoff.lock().returned.push((buffer, generation));
        copied?;
        // Frame ids restart with a new stream (reconnection) and may wrap: only a step forward
        // within one stream counts lost frames.
        let skipped = match self.last {
            Some((gen, last)) if gen == generation && frame_id > last => frame_id - last - 1,
            _ => 0,
        };
        self.last = Some((generation, frame_id));
        self.seq += 1 + skipped;
        Ok(Capture {
            seq: self.seq - 1,
            skipped,
            captured_ns,
            exposure_us,
            received_ns,
        })
    }

    fn describe(&self) -> String {
        match &self.handoff.lock().id {
            Some(id) => format!("{} ({id})", self.describe),
            None => self.describe.clone(),
        }
    }

    fn health(&self) -> SourceHealth {
        let s = self.handoff.lock();
        SourceHealth {
            connected: s.connected,
            incomplete: s.incomplete,
            lost_packets: s.lost_packets,
        }
    }
}

impl Drop for GenicamSource {
    fn drop(&mut self) {
        self.handoff.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            // The thread looks at the flag every 20 ms, but a call into Aravis on a camera that
            // stopped answering can block for its timeouts: wait a bounded time, then let the
            // thread go (the process is ending, or a new source replaces this one).
            let give_up = monotonic_ns() + STOP_WAIT_NS;
            while !t.is_finished() && monotonic_ns() < give_up {
                std::thread::sleep(Duration::from_millis(5));
            }
            if t.is_finished() {
                let _ = t.join();
            } else {
                tracing::warn!("the GenICam capture thread did not stop in time; leaving it");
            }
        }
    }
}

/// The capture thread.
struct Grabber {
    cam: CameraConfig,
    name: String,
    format: FrameFormat,
    handoff: Arc<Handoff>,
}

/// Why the connection ended.
enum Lost {
    Stopping,
    Gone(String),
}

impl Grabber {
    fn stopping(&self) -> bool {
        self.handoff.stop.load(Ordering::Relaxed)
    }

    /// Sleeps `ns` in short steps; false when stopping.
    fn sleep(&self, ns: u64) -> bool {
        let end = monotonic_ns() + ns;
        while monotonic_ns() < end {
            if self.stopping() {
                return false;
            }
            std::thread::sleep(Duration::from_millis(10).min(Duration::from_nanos(ns)));
        }
        !self.stopping()
    }

    fn run(self) {
        let mut opened: Option<Opened> = None;
        let mut generation = 0u64;
        let mut delay = 0u64;
        let mut said_waiting = false;
        while !self.stopping() {
            let Some(o) = opened.take() else {
                if !self.sleep(delay) {
                    return;
                }
                match open_camera(&self.cam) {
                    Ok(o) => {
                        tracing::info!(
                            "camera {} is connected: {}, exposure {} µs",
                            self.name,
                            o.id,
                            o.exposure_us
                        );
                        opened = Some(o);
                        said_waiting = false;
                    }
                    Err(e) if e.is_config() => {
                        let mut s = self.handoff.lock();
                        s.failure = Some(e);
                        self.handoff.put.notify_all();
                        return;
                    }
                    Err(e) => {
                        if !said_waiting {
                            tracing::warn!(
                                "sensor: waiting for camera {} ({e}); retrying with backoff, the \
                                 MCU link keeps running",
                                self.name
                            );
                            said_waiting = true;
                        }
                        tracing::debug!("camera {} not opened: {e}", self.name);
                        delay = if delay == 0 {
                            REOPEN_INITIAL_NS
                        } else {
                            (delay * 2).min(REOPEN_MAX_NS)
                        };
                    }
                }
                continue;
            };
            generation += 1;
            {
                let mut s = self.handoff.lock();
                s.connected = true;
                s.exposure_us = o.exposure_us as f32;
                s.id = Some(o.id.clone());
                s.returned.clear();
            }
            let lost = self.stream(&o, generation);
            let _ = o.camera.stop_acquisition();
            {
                let mut s = self.handoff.lock();
                s.connected = false;
                s.ready = None;
                s.returned.clear();
            }
            drop(o);
            match lost {
                Lost::Stopping => return,
                Lost::Gone(why) => {
                    tracing::warn!(
                        "camera {} lost ({why}); waiting for camera, the MCU link keeps running",
                        self.name
                    );
                    said_waiting = true;
                    delay = REOPEN_INITIAL_NS;
                }
            }
        }
    }

    /// Streams from `o` until it is lost or the source stops.
    fn stream(&self, o: &Opened, generation: u64) -> Lost {
        let control_lost = Arc::new(AtomicBool::new(false));
        if let Some(device) = o.camera.device() {
            let flag = control_lost.clone();
            device.connect_control_lost(move |_| flag.store(true, Ordering::Relaxed));
        }
        let fps = self.cam.fps;
        let period_ns = (1e9 / fps) as u64;
        let software = self.cam.genicam.trigger == GenicamTrigger::Software;
        let mut next_trigger = monotonic_ns();
        let mut map = TimestampMap::new(period_ns);
        let delay_ns = super::capture_delay_ns(o.exposure_us, fps);
        let half_exposure_ns = (o.exposure_us.max(0.0) * 500.0) as u64;
        let silence = silence_ns(fps);
        let mut last_frame_ns = monotonic_ns();
        let mut lost_packets_seen = 0u64;
        let gige = o.camera.is_gv_device();
        loop {
            if self.stopping() {
                return Lost::Stopping;
            }
            if control_lost.load(Ordering::Relaxed) {
                return Lost::Gone("control lost".into());
            }
            // Buffers the sensor has copied go back to the stream.
            let returned = std::mem::take(&mut self.handoff.lock().returned);
            for (b, gen) in returned {
                if gen == generation {
                    o.stream.push_buffer(b);
                }
            }
            let now = monotonic_ns();
            if software && now >= next_trigger {
                if let Err(e) = o.camera.software_trigger() {
                    return Lost::Gone(format!("software trigger failed: {e}"));
                }
                next_trigger += period_ns;
                if next_trigger < now {
                    next_trigger = now + period_ns; // fell behind: no burst of triggers
                }
            }
            let timeout_us = if software {
                (next_trigger.saturating_sub(monotonic_ns()) / 1000).clamp(100, POP_TIMEOUT_US)
            } else {
                POP_TIMEOUT_US
            };
            let Some(buffer) = o.stream.timeout_pop_buffer(timeout_us) else {
                let now = monotonic_ns();
                if now > last_frame_ns + silence {
                    // Silent: a camera that answers is waiting for its trigger; one that does
                    // not is gone.
                    if let Err(e) = o.camera.payload() {
                        return Lost::Gone(format!("silent and not answering: {e}"));
                    }
                    last_frame_ns = now;
                }
                continue;
            };
            let receipt_ns = monotonic_ns();
            last_frame_ns = receipt_ns;
            let missing = if gige {
                o.stream.info_uint64_by_name("n_missing_packets")
            } else {
                0
            };
            if missing > lost_packets_seen {
                self.handoff.lock().lost_packets += missing - lost_packets_seen;
                lost_packets_seen = missing;
            }
            let status = buffer.status();
            let whole = status == BufferStatus::Success
                && buffer.image_width() == self.format.width as i32
                && buffer.image_height() == self.format.height as i32
                && buffer.data().1 >= self.format.frame_bytes().min(o.payload);
            if !whole {
                let n = {
                    let mut s = self.handoff.lock();
                    s.incomplete += 1;
                    s.incomplete
                };
                // Said for the 1st, 2nd, 4th, 8th... so a lossy link does not flood the log.
                if n.is_power_of_two() {
                    tracing::warn!(
                        "camera {}: frame {} incomplete ({status:?}); dropped ({n} so far; GigE: \
                         check the packet size, the link and the host's socket buffers)",
                        self.name,
                        buffer.frame_id(),
                    );
                }
                o.stream.push_buffer(buffer);
                continue;
            }
            // Never later than the receipt: the attitude lookup must not wait for the future.
            let captured_ns = match map.map(buffer.timestamp(), receipt_ns) {
                Some(t) => (t + half_exposure_ns).min(receipt_ns),
                None => receipt_ns.saturating_sub(delay_ns),
            };
            let frame_id = buffer.frame_id();
            let mut s = self.handoff.lock();
            // Latest frame wins: one the sensor did not take goes back to the stream (the
            // frame ids count it lost).
            if let Some(old) = s.ready.take() {
                o.stream.push_buffer(old.buffer);
            }
            s.ready = Some(Ready {
                buffer,
                generation,
                frame_id,
                captured_ns,
                received_ns: receipt_ns,
            });
            self.handoff.put.notify_all();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    #[test]
    fn a_camera_clock_is_mapped_by_its_least_delayed_frame_less_the_transfer() {
        let mut m = TimestampMap::new(1_000_000);
        // Camera clock 5 s behind the host; receipts 3 ms, 2 ms, 4 ms after the timestamps.
        let dev = 10 * S;
        assert_eq!(
            m.map(dev, dev + 5 * S + 3_000_000),
            Some(dev + 5 * S + 2_000_000)
        );
        assert_eq!(
            m.map(dev + 10_000_000, dev + 10_000_000 + 5 * S + 2_000_000),
            Some(dev + 10_000_000 + 5 * S + 1_000_000)
        );
        assert_eq!(
            m.map(dev + 20_000_000, dev + 20_000_000 + 5 * S + 4_000_000),
            Some(dev + 20_000_000 + 5 * S + 1_000_000)
        );
    }

    #[test]
    fn a_camera_without_timestamps_or_with_a_clock_off_by_ten_is_stamped_at_receipt() {
        let mut m = TimestampMap::new(0);
        assert_eq!(m.map(0, 5 * S), None);
        let mut m = TimestampMap::new(0);
        assert!(m.map(S, 10 * S).is_some());
        // 2 s of host time, 0.2 s of camera time (Hikrobot USB3: ticks of 10 ns read as 1 ns).
        assert_eq!(m.map(S + S / 5, 12 * S), None);
        assert_eq!(m.map(S + S / 4, 12 * S + S / 4), None);
    }

    #[test]
    fn a_silent_camera_is_probed_after_twenty_frames_or_a_second() {
        assert_eq!(silence_ns(100.0), S);
        assert_eq!(silence_ns(10.0), 2 * S);
    }

    /// Aravis's in-process fake camera is one device: its tests take turns.
    static FAKE: Mutex<()> = Mutex::new(());

    fn fake(width: u32, height: u32, pixel_format: CameraPixelFormat) -> CameraConfig {
        CameraConfig {
            source: hawkeye_shared::config::CameraSource::Genicam,
            width,
            height,
            fps: 200.0,
            exposure_us: 1000.0,
            pixel_format,
            genicam: hawkeye_shared::config::GenicamConfig {
                device: "Fake_1".into(),
                ..Default::default()
            },
            ..CameraConfig::default()
        }
    }

    /// The error the camera's set-up ends in (a watchdog of 20 s stops a hung test).
    fn set_up_error(cam: &CameraConfig) -> SourceError {
        let mut src = GenicamSource::open(cam).unwrap();
        let give_up = monotonic_ns() + 20 * S;
        loop {
            assert!(monotonic_ns() < give_up, "no set-up error");
            match src.wait_ready(monotonic_ns() + 10_000_000) {
                Err(e) => return e,
                Ok(Readiness::Ready) => panic!("the camera delivered a frame"),
                Ok(_) => {}
            }
        }
    }

    /// The next `n` frames of `src` (a watchdog of 20 s of waiting stops a hung test; nothing
    /// is asserted about time).
    fn frames(src: &mut GenicamSource, n: usize) -> Vec<(Capture, Vec<u8>)> {
        let give_up = monotonic_ns() + 20 * S;
        let mut out = Vec::new();
        let mut mem = vec![std::mem::MaybeUninit::<u8>::uninit(); src.format().frame_bytes()];
        while out.len() < n {
            assert!(
                monotonic_ns() < give_up,
                "the fake camera sent {} frames",
                out.len()
            );
            if src.wait_ready(monotonic_ns() + 10_000_000).unwrap() != Readiness::Ready {
                continue;
            }
            let mut buf = FrameBuffer::new(&mut mem);
            let cap = src.read_into(&mut buf).unwrap();
            assert!(buf.is_initialised());
            // SAFETY: checked just above.
            let bytes = unsafe { buf.assume_init() }.to_vec();
            out.push((cap, bytes));
        }
        out
    }

    #[test]
    fn the_fake_camera_delivers_frames_of_the_configured_size_and_format_with_their_ids() {
        let _turn = FAKE.lock().unwrap_or_else(|e| e.into_inner());
        let cam = fake(640, 480, CameraPixelFormat::BayerGr8);
        let mut src = GenicamSource::open(&cam).unwrap();
        assert_eq!(
            src.format(),
            FrameFormat {
                width: 640,
                height: 480,
                pixel_format: hawkeye_shared::messages::PixelFormat::BayerGr8,
                stride: 640,
            }
        );
        let got = frames(&mut src, 6);
        assert!(src.health().connected);
        assert!(src.describe().contains("Fake"), "{}", src.describe());
        for w in got.windows(2) {
            let (a, b) = (&w[0].0, &w[1].0);
            assert_eq!(b.seq, a.seq + 1 + b.skipped, "{a:?} {b:?}");
        }
        let now = monotonic_ns();
        for (cap, bytes) in &got {
            assert_eq!(bytes.len(), 640 * 480);
            assert!(cap.captured_ns > 0 && cap.captured_ns <= now, "{cap:?}");
            assert_eq!(cap.exposure_us, 1000.0);
        }
        // The fake camera draws a moving pattern, not a blank frame.
        assert!(got[0].1.iter().any(|&b| b != got[0].1[0]));
        assert_eq!(src.health().incomplete, 0);
    }

    #[test]
    fn the_fake_cameras_rgb8_arrives_as_bgr8() {
        let _turn = FAKE.lock().unwrap_or_else(|e| e.into_inner());
        let mut src = GenicamSource::open(&fake(64, 48, CameraPixelFormat::Rgb8)).unwrap();
        assert_eq!(
            src.format().pixel_format,
            hawkeye_shared::messages::PixelFormat::Bgr8
        );
        let got = frames(&mut src, 2);
        assert_eq!(got[1].1.len(), 64 * 48 * 3);
    }

    #[test]
    fn a_value_the_fake_camera_refuses_is_a_configuration_error_giving_its_range() {
        let _turn = FAKE.lock().unwrap_or_else(|e| e.into_inner());
        let mut cam = fake(640, 480, CameraPixelFormat::Mono8);
        cam.exposure_us = 1e9;
        let err = set_up_error(&cam);
        assert!(err.is_config(), "{err}");
        let msg = err.to_string();
        eprintln!("{msg}");
        assert!(
            msg.contains("camera.exposure_us") && msg.contains("..="),
            "{msg}"
        );
        // A layout the camera does not offer names the ones it does.
        let err = set_up_error(&fake(640, 480, CameraPixelFormat::Bgr8));
        let msg = err.to_string();
        eprintln!("{msg}");
        assert!(
            err.is_config() && msg.contains("camera.pixel_format") && msg.contains("BayerRG8"),
            "{msg}"
        );
        // A size beyond the sensor names the range.
        let err = set_up_error(&fake(4096, 480, CameraPixelFormat::Mono8));
        assert!(err.to_string().contains("camera.width"), "{err}");
    }

    #[test]
    fn an_absent_camera_is_waited_for_without_an_error() {
        let _turn = FAKE.lock().unwrap_or_else(|e| e.into_inner());
        let mut cam = fake(640, 480, CameraPixelFormat::Mono8);
        cam.genicam.device = "Fake_hawkeye_absent".into();
        let mut src = GenicamSource::open(&cam).unwrap();
        assert!(!src.health().connected);
        let until = monotonic_ns() + 50_000_000;
        while monotonic_ns() < until {
            assert_eq!(src.wait_ready(until).unwrap(), Readiness::Pending);
        }
        assert!(!src.health().connected);
    }

    #[test]
    fn software_triggered_frames_arrive_from_the_fake_camera() {
        let _turn = FAKE.lock().unwrap_or_else(|e| e.into_inner());
        let mut cam = fake(320, 240, CameraPixelFormat::BayerRg8);
        cam.genicam.trigger = GenicamTrigger::Software;
        let mut src = GenicamSource::open(&cam).unwrap();
        let got = frames(&mut src, 3);
        assert!(got.windows(2).all(|w| w[1].0.seq > w[0].0.seq));
    }

    #[test]
    fn a_trigger_line_the_camera_lacks_is_refused_naming_its_lines() {
        let _turn = FAKE.lock().unwrap_or_else(|e| e.into_inner());
        let mut cam = fake(320, 240, CameraPixelFormat::Mono8);
        cam.genicam.trigger = GenicamTrigger::Line;
        cam.genicam.trigger_line = "Line9".into();
        let err = set_up_error(&cam);
        let msg = err.to_string();
        eprintln!("{msg}");
        assert!(
            err.is_config() && msg.contains("camera.genicam.trigger_line") && msg.contains("Line0"),
            "{msg}"
        );
        // The line it has is accepted and the camera connects. Whether frames then come is
        // not a test of the trigger here: Aravis's in-process fake stream paces frames at its
        // trigger frequency whatever the trigger source, so one may arrive at any moment.
        cam.genicam.trigger_line = "Line0".into();
        let mut src = GenicamSource::open(&cam).unwrap();
        let give_up = monotonic_ns() + 20 * S;
        while !src.health().connected {
            assert!(monotonic_ns() < give_up, "never connected");
            src.wait_ready(monotonic_ns() + 10_000_000)
                .expect("a camera set to a line it has is not refused");
        }
    }

    #[test]
    fn a_gain_beyond_the_fake_cameras_range_is_refused_with_it() {
        let _turn = FAKE.lock().unwrap_or_else(|e| e.into_inner());
        let mut cam = fake(320, 240, CameraPixelFormat::Mono8);
        cam.genicam.gain_db = Some(99.0);
        let err = set_up_error(&cam);
        let msg = err.to_string();
        eprintln!("{msg}");
        assert!(
            err.is_config() && msg.contains("camera.genicam.gain_db") && msg.contains("..="),
            "{msg}"
        );
    }
}
