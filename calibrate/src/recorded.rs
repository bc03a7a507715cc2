//! Views from a recording of the robot's own pipeline (`hawkeye record --frames raw`), so a
//! team calibrates from what its camera and IMU really delivered: the frames turned grey
//! whatever the camera's pixel layout ([`gray_of`]); for the mount, one view per station where
//! the gimbal was held still, the rest of the frames (moving, blurred, no attitude) left out and
//! counted ([`still_stations`]); for the timing, the frames' capture stamps and the recorded
//! gimbal states as the IMU stream ([`sweep_frames`], [`imu_track`]).
//!
//! Reading the MCAP file is the binary's part (`hawkeye_record`); this module takes frame
//! headers, gimbal states and pixels, so it is tested without files. Times are the pipeline's
//! CLOCK_MONOTONIC nanoseconds; in the seconds handed to [`crate::timing`] they are counted
//! from an origin (the first frame's stamp) so that f64 keeps sub-microsecond resolution.

use crate::board::GrayImage;
use crate::timing::{ImuSample, ImuTrack};
use hawkeye_shared::messages::{frame_flags, FrameHeader, GimbalState, PixelFormat};
use nalgebra::{Quaternion, UnitQuaternion};
use opencv::core::{Mat, Scalar, CV_8UC1};
use opencv::imgproc;
use opencv::prelude::*;

/// A frame whose pixels cannot be turned into a view.
#[derive(Debug, thiserror::Error)]
pub enum RecordedError {
    /// The header or the pixels do not describe an image.
    #[error("recorded frame {seq}: {why}")]
    Frame {
        /// The frame's sequence number.
        seq: u64,
        /// What is wrong.
        why: String,
    },
    /// OpenCV failed while converting.
    #[error("opencv: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// The name a recorded frame has in reports and in the timing's frame list: `frame-<seq>`.
pub fn frame_name(seq: u64) -> String {
    format!("frame-{seq:06}")
}

/// OpenCV's conversion of a Bayer layout straight to grey. OpenCV names its Bayer codes after
/// the second and third pixels of the second row, so an RGGB sensor (GenICam's BayerRG8) is
/// `COLOR_BayerBG2GRAY`; grey weighs the channels, so the wrong code would bias edges slightly,
/// not fail.
fn bayer_to_gray(format: PixelFormat) -> Option<i32> {
    match format {
        PixelFormat::BayerRg8 => Some(imgproc::COLOR_BayerBG2GRAY),
        PixelFormat::BayerBg8 => Some(imgproc::COLOR_BayerRG2GRAY),
        PixelFormat::BayerGr8 => Some(imgproc::COLOR_BayerGB2GRAY),
        PixelFormat::BayerGb8 => Some(imgproc::COLOR_BayerGR2GRAY),
        PixelFormat::Bgr8 | PixelFormat::Mono8 => None,
    }
}

/// The recorded frame `pixels` (`height` rows of `stride` bytes, as the sensor published them)
/// as a grey view: Mono8 as it is, BGR8 with BT.601 weights, a Bayer mosaic of any of the four
/// layouts demosaiced by OpenCV into grey.
///
/// # Errors
/// [`RecordedError::Frame`] for an unknown pixel format, a stride shorter than a row or
/// fewer bytes than the header says.
pub fn gray_of(h: &FrameHeader, pixels: &[u8]) -> Result<GrayImage, RecordedError> {
    let bad = |why: String| RecordedError::Frame { seq: h.seq, why };
    let format = PixelFormat::from_u32(h.pixel_format)
        .ok_or_else(|| bad(format!("unknown pixel format {}", h.pixel_format)))?;
    let (w, ht) = (h.width as usize, h.height as usize);
    let row = w * format.bytes_per_pixel() as usize;
    let stride = h.stride as usize;
    if w == 0 || ht == 0 || stride < row {
        return Err(bad(format!(
            "{w}x{ht} with a stride of {stride} bytes (a row needs {row})"
        )));
    }
    let need = stride * (ht - 1) + row;
    if pixels.len() < need {
        return Err(bad(format!(
            "{} bytes where {w}x{ht} at a stride of {stride} needs {need}: the frame is cut short",
            pixels.len()
        )));
    }
    let tight: Vec<u8> = (0..ht)
        .flat_map(|y| &pixels[y * stride..y * stride + row])
        .copied()
        .collect();
    let data = match format {
        PixelFormat::Mono8 => tight,
        PixelFormat::Bgr8 => return Ok(GrayImage::from_bgr(h.width, h.height, &tight)),
        bayer => {
            let code = bayer_to_gray(bayer).expect("a Bayer layout");
            let mut raw =
                Mat::new_rows_cols_with_default(ht as i32, w as i32, CV_8UC1, Scalar::all(0.0))?;
            raw.data_bytes_mut()?.copy_from_slice(&tight);
            let mut grey = Mat::default();
            imgproc::cvt_color(&raw, &mut grey, code, 0)?;
            grey.data_bytes()?.to_vec()
        }
    };
    Ok(GrayImage {
        width: h.width,
        height: h.height,
        data,
    })
}

/// The BGR8 image that a Bayer sensor of `format` would have delivered as `bgr` (tight rows),
/// mosaiced: each pixel keeps the one channel its site samples. For tests of [`gray_of`] and for
/// synthetic recordings.
///
/// # Panics
/// When `format` is no Bayer layout or `bgr` is not `width * height * 3` bytes.
pub fn mosaic(format: PixelFormat, width: u32, height: u32, bgr: &[u8]) -> Vec<u8> {
    assert_eq!(bgr.len(), width as usize * height as usize * 3);
    // Channel (B 0, G 1, R 2) at (row parity, column parity), from the layout's top-left cell.
    let cell: [[usize; 2]; 2] = match format {
        PixelFormat::BayerRg8 => [[2, 1], [1, 0]],
        PixelFormat::BayerBg8 => [[0, 1], [1, 2]],
        PixelFormat::BayerGr8 => [[1, 2], [0, 1]],
        PixelFormat::BayerGb8 => [[1, 0], [2, 1]],
        other => panic!("{other:?} is no Bayer layout"),
    };
    let w = width as usize;
    (0..bgr.len() / 3)
        .map(|i| bgr[i * 3 + cell[(i / w) % 2][i % 2]])
        .collect()
}

/// How still views are picked from a recording (the gimbal moved between stations and held at
/// each). Each field's default is in its doc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StillOptions {
    /// A frame whose gimbal turned faster than this is moving, rad/s. Default: 0.02 (at a 3 ms
    /// exposure 0.06 mrad of smear, and a timing error of 1 ms costs as little).
    pub max_rate_rad_s: f64,
    /// A station is this many consecutive still frames at least. Default: 3.
    pub min_frames: usize,
    /// Still frames within this rotation of a station's first frame belong to that station,
    /// degrees. Default: 0.2.
    pub same_station_deg: f64,
    /// A gap of more than this many frame numbers ends a station (lost frames). Default: 2.
    pub max_seq_gap: u64,
}

impl Default for StillOptions {
    fn default() -> Self {
        StillOptions {
            max_rate_rad_s: 0.02,
            min_frames: 3,
            same_station_deg: 0.2,
            max_seq_gap: 2,
        }
    }
}

impl StillOptions {
    /// Whether a frame taken while the gimbal turned at `rate_rad_s` is still.
    pub fn is_still(&self, rate_rad_s: f64) -> bool {
        rate_rad_s <= self.max_rate_rad_s
    }

    /// Whether a still frame at attitude `q` belongs to the dwell whose first frame was at
    /// `first` (within [`StillOptions::same_station_deg`]). The recorded and the live pickers
    /// ([`still_stations`], [`crate::live::StationPicker`]) share this rule.
    pub fn same_station(&self, first: &UnitQuaternion<f64>, q: &UnitQuaternion<f64>) -> bool {
        first.angle_to(q).to_degrees() <= self.same_station_deg
    }
}

/// One station: the frame in the middle of a still dwell.
#[derive(Debug, Clone, PartialEq)]
pub struct Still {
    /// The frame's sequence number.
    pub seq: u64,
    /// Its name ([`frame_name`]).
    pub name: String,
    /// Gimbal → base at its exposure (the attitude the sensor recorded with it).
    pub gimbal_to_base: UnitQuaternion<f64>,
    /// The gimbal's angular rate at its exposure, rad/s.
    pub rate_rad_s: f64,
    /// Still frames in its dwell.
    pub dwell_frames: usize,
}

/// The stations of a recording and what became of its other frames.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Stations {
    /// One still view per station, in recording order.
    pub stills: Vec<Still>,
    /// Frames in the recording.
    pub frames: usize,
    /// Frames without a valid attitude (no IMU, clock not locked, a NaN from the IMU).
    pub no_attitude: usize,
    /// Frames taken while the gimbal turned faster than [`StillOptions::max_rate_rad_s`].
    pub moving: usize,
    /// Still dwells shorter than [`StillOptions::min_frames`], left out.
    pub short_dwells: usize,
}

/// A frame header's attitude when the sensor marked it valid and it is a finite quaternion.
pub fn attitude_of(h: &FrameHeader) -> Option<UnitQuaternion<f64>> {
    if h.flags & frame_flags::ATTITUDE_VALID == 0 {
        return None;
    }
    unit(h.attitude)
}

fn unit(q: [f32; 4]) -> Option<UnitQuaternion<f64>> {
    let q = Quaternion::new(
        f64::from(q[0]),
        f64::from(q[1]),
        f64::from(q[2]),
        f64::from(q[3]),
    );
    let n = q.norm();
    (n.is_finite() && n > 0.5).then(|| UnitQuaternion::from_quaternion(q))
}

/// The gimbal's angular rate (rad/s, √(yaw² + pitch²)) at `t_ns`, linearly between the two
/// recorded states around it; `None` when no state lies within 20 ms on either side.
pub fn rate_at(states: &[GimbalState], t_ns: u64) -> Option<f64> {
    const NEAR_NS: u64 = 20_000_000;
    let i = states.partition_point(|s| s.host_time_ns < t_ns);
    let rate = |s: &GimbalState| f64::from(s.yaw_rate).hypot(f64::from(s.pitch_rate));
    let after = states.get(i).filter(|s| s.host_time_ns - t_ns <= NEAR_NS);
    let before = i
        .checked_sub(1)
        .map(|j| &states[j])
        .filter(|s| t_ns - s.host_time_ns <= NEAR_NS);
    let r = match (before, after) {
        (Some(a), Some(b)) if b.host_time_ns > a.host_time_ns => {
            let f = (t_ns - a.host_time_ns) as f64 / (b.host_time_ns - a.host_time_ns) as f64;
            rate(a) + f * (rate(b) - rate(a))
        }
        (Some(s), _) | (None, Some(s)) => rate(s),
        (None, None) => return None,
    };
    r.is_finite().then_some(r)
}

/// The rate of each frame: from the recorded states at its exposure (`captured_ns + delay_ns`)
/// when there are any near it, else from the turn between its neighbours' attitudes.
fn frame_rates(headers: &[FrameHeader], states: &[GimbalState], delay_ns: i64) -> Vec<f64> {
    let mut sorted = states.to_vec();
    sorted.sort_by_key(|s| s.host_time_ns);
    (0..headers.len())
        .map(|i| {
            let h = &headers[i];
            let exposed =
                u64::try_from(i128::from(h.stamps.captured_ns) + i128::from(delay_ns)).unwrap_or(0);
            if let Some(r) = rate_at(&sorted, exposed) {
                return r;
            }
            // Without states: the turn between the neighbours (or this frame and the one
            // neighbour that has an attitude).
            let with_attitude = |j: usize| {
                let h = headers.get(j)?;
                Some((attitude_of(h)?, h.stamps.captured_ns))
            };
            let prev = i.checked_sub(1).and_then(with_attitude);
            let next = with_attitude(i + 1);
            let ends = match (prev, next) {
                (Some(a), Some(b)) => Some((a, b)),
                (Some(a), None) => with_attitude(i).map(|c| (a, c)),
                (None, Some(b)) => with_attitude(i).map(|c| (c, b)),
                (None, None) => None,
            };
            match ends {
                Some(((qa, ta), (qb, tb))) if tb > ta => {
                    qa.angle_to(&qb) / ((tb - ta) as f64 * 1e-9)
                }
                _ => f64::INFINITY,
            }
        })
        .collect()
}

/// The still stations of a recording (`headers` in file order, `states` the recorded gimbal
/// states): a frame is still when it has a valid attitude and the gimbal turned slower than
/// [`StillOptions::max_rate_rad_s`] at its exposure (`captured_ns + delay_ns`, the config's
/// `serial.camera_to_imu_delay_ms`); consecutive still frames at one attitude are a dwell, and
/// the frame in the middle of each dwell long enough is its station's view (the gimbal has
/// settled, and one view per station keeps the board search short).
pub fn still_stations(
    headers: &[FrameHeader],
    states: &[GimbalState],
    delay_ns: i64,
    opts: &StillOptions,
) -> Stations {
    let rates = frame_rates(headers, states, delay_ns);
    let mut out = Stations {
        frames: headers.len(),
        ..Stations::default()
    };
    // The dwell being gathered: indices into `headers`, and its first attitude.
    let mut dwell: Vec<usize> = Vec::new();
    let mut first: Option<UnitQuaternion<f64>> = None;
    let close = |dwell: &mut Vec<usize>, out: &mut Stations| {
        if dwell.len() >= opts.min_frames {
            let i = dwell[dwell.len() / 2];
            let h = &headers[i];
            out.stills.push(Still {
                seq: h.seq,
                name: frame_name(h.seq),
                gimbal_to_base: attitude_of(h).expect("still frames have an attitude"),
                rate_rad_s: rates[i],
                dwell_frames: dwell.len(),
            });
        } else if !dwell.is_empty() {
            out.short_dwells += 1;
        }
        dwell.clear();
    };
    for (i, h) in headers.iter().enumerate() {
        let Some(q) = attitude_of(h) else {
            out.no_attitude += 1;
            close(&mut dwell, &mut out);
            continue;
        };
        if !opts.is_still(rates[i]) {
            out.moving += 1;
            close(&mut dwell, &mut out);
            continue;
        }
        let joins = dwell.last().is_some_and(|&j| {
            h.seq.saturating_sub(headers[j].seq) <= opts.max_seq_gap
                && first.is_some_and(|f| opts.same_station(&f, &q))
        });
        if !joins {
            close(&mut dwell, &mut out);
            first = Some(q);
        }
        dwell.push(i);
    }
    close(&mut dwell, &mut out);
    out
}

/// The timing sweep's frame list: every frame's name and capture stamp, seconds after
/// `origin_ns`.
pub fn sweep_frames(headers: &[FrameHeader], origin_ns: u64) -> Vec<(String, f64)> {
    headers
        .iter()
        .map(|h| {
            (
                frame_name(h.seq),
                (h.stamps.captured_ns as f64 - origin_ns as f64) * 1e-9,
            )
        })
        .collect()
}

/// The recorded gimbal states as the IMU's attitude stream, seconds after `origin_ns`; states
/// with a non-finite or zero attitude are left out, and no attitude is made up across a gap
/// longer than `max_gap_s`. Returns the track and how many states were left out.
pub fn imu_track(states: &[GimbalState], origin_ns: u64, max_gap_s: f64) -> (ImuTrack, usize) {
    let samples: Vec<ImuSample> = states
        .iter()
        .filter_map(|s| {
            Some(ImuSample {
                t_s: (s.host_time_ns as f64 - origin_ns as f64) * 1e-9,
                gimbal_to_base: unit(s.attitude)?,
            })
        })
        .collect();
    let dropped = states.len() - samples.len();
    (ImuTrack::new(samples, max_gap_s), dropped)
}

/// The states re-stamped on the MCU's own clock mapped onto the host's, as the sensor maps it
/// for the frames' attitudes: each state's `host_time_ns` is read on receipt, late by the
/// link's jitter, while its `mcu_time_us` is when the IMU sampled. The mapping is the lower
/// envelope of receipt − MCU time (the least-delayed packets), the drift taken between the
/// least-delayed states of the first and the last third and the offset put at the lowest of
/// them all after removing it: a constant transport
/// floor stays in, as it does in the sensor (the calibrated delay absorbs it), and the jitter
/// goes. `None` when the MCU stamps do not increase (no MCU clock recorded, or a reset): then
/// the receipt stamps are all there is.
pub fn mcu_clock_states(states: &[GimbalState]) -> Option<Vec<GimbalState>> {
    let first = states.first()?;
    // Unwrapped MCU time, ns, since the first state; the u32 µs counter wraps every 71 min.
    let mut mcu = Vec::with_capacity(states.len());
    let (mut last, mut acc) = (first.mcu_time_us, 0u64);
    for s in states {
        let step = s.mcu_time_us.wrapping_sub(last);
        if step > u32::MAX / 2 {
            return None;
        }
        acc += u64::from(step);
        last = s.mcu_time_us;
        mcu.push(acc as f64 * 1e3);
    }
    if states.len() < 10 || mcu.last().is_none_or(|&m| m <= 0.0) {
        return None;
    }
    let h0 = first.host_time_ns as f64;
    let d: Vec<f64> = states
        .iter()
        .zip(&mcu)
        .map(|(s, m)| s.host_time_ns as f64 - h0 - m)
        .collect();
    // The drift: the slope between the least-delayed states of the first and the last third
    // (delay spikes only raise points, so they never move a minimum; a least-squares line
    // through bucket minima moved with every busy bucket).
    let n = states.len();
    let lowest = |range: std::ops::Range<usize>| {
        range
            .map(|i| (mcu[i], d[i]))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("a third holds at least 3 states")
    };
    let (first_low, last_low) = (lowest(0..n / 3), lowest(n - n / 3..n));
    let slope = if last_low.0 > first_low.0 {
        (last_low.1 - first_low.1) / (last_low.0 - first_low.0)
    } else {
        0.0
    };
    let offset = mcu
        .iter()
        .zip(&d)
        .map(|(m, di)| di - slope * m)
        .fold(f64::INFINITY, f64::min);
    Some(
        states
            .iter()
            .zip(&mcu)
            .map(|(s, &m)| GimbalState {
                host_time_ns: (h0 + m + offset + slope * m).round() as u64,
                ..*s
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use hawkeye_shared::frames::{attitude_from_yaw_pitch, quat_to_wire};

    fn header(seq: u64, t_ms: f64, yaw_deg: f64) -> FrameHeader {
        let q = attitude_from_yaw_pitch(yaw_deg.to_radians(), 0.0);
        FrameHeader {
            seq,
            stamps: hawkeye_shared::messages::StageStamps {
                captured_ns: (t_ms * 1e6) as u64,
                ..Default::default()
            },
            width: 8,
            height: 4,
            stride: 8,
            pixel_format: PixelFormat::Mono8 as u32,
            attitude: quat_to_wire(&q),
            flags: frame_flags::ATTITUDE_VALID,
            ..Default::default()
        }
    }

    #[test]
    fn states_are_restamped_on_the_mcu_clock_without_the_links_jitter() {
        // An MCU 50 ppm fast, sampling every ms; receipts late by 0.4 ms plus up to 3 ms of
        // jitter (every 7th packet on time).
        let states: Vec<GimbalState> = (0..3000u32)
            .map(|i| {
                let true_ns = 5_000_000_000u64 + u64::from(i) * 1_000_000;
                let jitter = if i % 7 == 0 {
                    0
                } else {
                    u64::from(i * 7919 % 3000) * 1000
                };
                GimbalState {
                    host_time_ns: true_ns + 400_000 + jitter,
                    mcu_time_us: 4_294_000_000u32.wrapping_add((f64::from(i) * 1000.05) as u32),
                    ..Default::default()
                }
            })
            .collect();
        let mapped = mcu_clock_states(&states).expect("an increasing MCU clock (across its wrap)");
        for (i, s) in mapped.iter().enumerate() {
            let true_ns = 5_000_000_000u64 + i as u64 * 1_000_000 + 400_000;
            let err = s.host_time_ns as i64 - true_ns as i64;
            assert!(err.abs() < 20_000, "state {i}: {err} ns off the floor");
        }
        let mut reset = states.clone();
        reset[1500].mcu_time_us = 0;
        assert!(mcu_clock_states(&reset).is_none(), "an MCU reset");
    }

    fn state(t_ms: f64, yaw_rate: f32) -> GimbalState {
        GimbalState {
            host_time_ns: (t_ms * 1e6) as u64,
            attitude: [1.0, 0.0, 0.0, 0.0],
            yaw_rate,
            ..Default::default()
        }
    }

    #[test]
    fn every_bayer_layout_turns_grey_like_the_scene_it_mosaics() {
        // A scene of flat grey with one orange square: every layout must give the square back
        // with BT.601's grey of its colour (145; with red and blue swapped it would be 104), at
        // the same place.
        let (w, h) = (32u32, 24u32);
        let mut bgr = vec![40u8; (w * h * 3) as usize];
        for y in 8..16 {
            for x in 10..20 {
                let i = ((y * w + x) * 3) as usize;
                bgr[i..i + 3].copy_from_slice(&[20, 120, 240]);
            }
        }
        for format in [
            PixelFormat::BayerRg8,
            PixelFormat::BayerBg8,
            PixelFormat::BayerGr8,
            PixelFormat::BayerGb8,
        ] {
            let mut hd = header(1, 0.0, 0.0);
            (hd.width, hd.height, hd.stride, hd.pixel_format) = (w, h, w + 4, format as u32);
            // Rows padded to the stride, as a camera may deliver them.
            let tight = mosaic(format, w, h, &bgr);
            let mut padded = Vec::new();
            for row in tight.chunks(w as usize) {
                padded.extend_from_slice(row);
                padded.extend_from_slice(&[255; 4]);
            }
            let g = gray_of(&hd, &padded).unwrap();
            let at = |x: u32, y: u32| g.data[(y * w + x) as usize];
            assert!(
                (i32::from(at(14, 12)) - 145).abs() <= 4,
                "{format:?}: {}",
                at(14, 12)
            );
            assert!(
                (i32::from(at(3, 3)) - 40).abs() <= 2,
                "{format:?}: {}",
                at(3, 3)
            );
        }
        let mut bad = header(9, 0.0, 0.0);
        let e = gray_of(&bad, &[0; 10]).unwrap_err().to_string();
        assert!(e.contains("frame 9") && e.contains("cut short"), "{e}");
        bad.pixel_format = 77;
        let e = gray_of(&bad, &[0; 32]).unwrap_err().to_string();
        assert!(e.contains("unknown pixel format 77"), "{e}");
    }

    #[test]
    fn one_view_per_station_is_picked_from_the_middle_of_each_still_dwell() {
        // 100 fps: 10 frames still at 0°, 10 turning, 10 still at 5°, 2 still at 8° (too few),
        // then 6 at 12° with one frame lacking an attitude in the middle.
        let mut headers = Vec::new();
        let mut states = Vec::new();
        let mut yaw = 0.0;
        let plan: Vec<(usize, f64)> = vec![(10, 0.0), (10, 0.5), (10, 0.0), (2, 0.0)];
        let mut seq = 0;
        for (k, &(n, rate_deg_per_frame)) in plan.iter().enumerate() {
            if k == 3 {
                yaw = 8.0;
            }
            for _ in 0..n {
                let t = seq as f64 * 10.0;
                yaw += rate_deg_per_frame;
                headers.push(header(seq, t, yaw));
                let r = (rate_deg_per_frame * 100.0).to_radians() as f32;
                states.push(state(t, r));
                seq += 1;
            }
        }
        for j in 0..6 {
            let t = seq as f64 * 10.0;
            let mut hd = header(seq, t, 12.0);
            if j == 3 {
                hd.flags = 0;
            }
            headers.push(hd);
            states.push(state(t, 0.0));
            seq += 1;
        }
        let s = still_stations(&headers, &states, 0, &StillOptions::default());
        let names: Vec<&str> = s.stills.iter().map(|x| x.name.as_str()).collect();
        assert_eq!(
            names,
            ["frame-000005", "frame-000025", "frame-000033"],
            "{s:?}"
        );
        assert_eq!(s.moving, 10);
        assert_eq!(s.no_attitude, 1);
        // The 8° pair and the two frames at 12° after the missing attitude are too short.
        assert_eq!(s.short_dwells, 2);
        assert!((s.stills[1].gimbal_to_base.angle().to_degrees() - 5.0).abs() < 1e-3);
        // Without states the rate comes from the neighbouring frames' attitudes.
        let s2 = still_stations(&headers, &[], 0, &StillOptions::default());
        // (The frames next to a turn are moving by their neighbours, and the 12° dwell before
        // the missing attitude is cut to two.)
        let names2: Vec<&str> = s2.stills.iter().map(|x| x.name.as_str()).collect();
        assert_eq!(names2, ["frame-000004", "frame-000024"], "{s2:?}");
        assert!(s2.moving >= 10);
    }

    #[test]
    fn the_rate_is_interpolated_between_states_and_unknown_far_from_any() {
        let states = [state(0.0, 0.0), state(10.0, 1.0)];
        assert!((rate_at(&states, 2_500_000).unwrap() - 0.25).abs() < 1e-9);
        assert_eq!(rate_at(&states, 25_000_000), Some(1.0));
        assert_eq!(rate_at(&states, 40_000_000), None);
        let (track, dropped) = imu_track(
            &[
                state(5.0, 0.0),
                GimbalState {
                    attitude: [f32::NAN, 0.0, 0.0, 0.0],
                    ..state(6.0, 0.0)
                },
            ],
            1_000_000,
            0.02,
        );
        assert_eq!(dropped, 1);
        assert!((track.samples()[0].t_s - 0.004).abs() < 1e-12);
    }
}
