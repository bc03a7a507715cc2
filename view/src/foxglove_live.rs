//! The same live data as a Foxglove WebSocket server (the `foxglove` crate's), so Foxglove
//! users connect to the robot with their usual tool: the shrunk camera image as
//! `foxglove.CompressedImage` on [`IMAGE_TOPIC`], the plates, rune, aim point and fire decision
//! as `foxglove.ImageAnnotations` on [`ANNOTATIONS_TOPIC`] (same timestamp as the image, so the
//! Image panel overlays them), and the running figures as JSON on [`STATS_TOPIC`] (plottable in
//! the Plot panel, e.g. `/hawkeye/stats.stats.fps`).
//!
//! The server has its own logging context, so nothing else in the process logs into it. A
//! client counts as watching: while one is connected, the view subscribes to the frames.

use crate::overlay::FrameView;
use crate::server::ServeError;
use crate::watch::Served;
use foxglove::messages::{
    points_annotation, Color, CompressedImage, ImageAnnotations, Point2, PointsAnnotation,
    TextAnnotation, Timestamp,
};
use foxglove::{Channel, Context, RawChannel, Schema, WebSocketServer, WebSocketServerHandle};
use std::sync::Arc;

/// Topic of the camera image.
pub const IMAGE_TOPIC: &str = "/hawkeye/image";
/// Topic of what is drawn over it.
pub const ANNOTATIONS_TOPIC: &str = "/hawkeye/annotations";
/// Topic of the running figures (JSON).
pub const STATS_TOPIC: &str = "/hawkeye/stats";

/// A running Foxglove WebSocket server and its channels.
pub struct FoxgloveLive {
    /// The logging context: the channels and the server hold it weakly, so it lives here.
    _context: Arc<Context>,
    server: WebSocketServerHandle,
    image: Channel<CompressedImage>,
    annotations: Channel<ImageAnnotations>,
    stats: Arc<RawChannel>,
    /// CLOCK_REALTIME − CLOCK_MONOTONIC, ns: Foxglove shows wall time, frames carry monotonic.
    realtime_offset_ns: i128,
}

fn colour(r: f64, g: f64, b: f64) -> Option<Color> {
    Some(Color { r, g, b, a: 1.0 })
}

fn timestamp(ns: u64) -> Timestamp {
    Timestamp::new(
        (ns / 1_000_000_000).min(u64::from(u32::MAX)) as u32,
        (ns % 1_000_000_000) as u32,
    )
}

fn loop_of(pts: &[[f32; 2]], s: f64, c: Option<Color>, t: Timestamp) -> PointsAnnotation {
    PointsAnnotation {
        timestamp: Some(t),
        r#type: points_annotation::Type::LineLoop as i32,
        points: pts
            .iter()
            .map(|p| Point2 {
                x: f64::from(p[0]) * s,
                y: f64::from(p[1]) * s,
            })
            .collect(),
        outline_color: c,
        thickness: 2.0,
        ..PointsAnnotation::default()
    }
}

/// The annotations of one frame in the served image's pixels (the frame's scaled by `s`).
pub fn annotations(v: &FrameView, t: Timestamp) -> ImageAnnotations {
    let s = f64::from(v.image_width) / f64::from(v.width.max(1));
    let mut a = ImageAnnotations::default();
    for p in &v.plates {
        a.points
            .push(loop_of(&p.corners, s, colour(0.0, 1.0, 0.0), t));
        let bar = if p.color == "blue" {
            colour(0.24, 0.55, 1.0)
        } else {
            colour(1.0, 0.23, 0.23)
        };
        a.points.push(PointsAnnotation {
            r#type: points_annotation::Type::LineList as i32,
            thickness: 3.0,
            ..loop_of(
                &[p.corners[0], p.corners[1], p.corners[3], p.corners[2]],
                s,
                bar,
                t,
            )
        });
        let left = p.corners.iter().map(|c| c[0]).fold(f32::MAX, f32::min);
        let top = p.corners.iter().map(|c| c[1]).fold(f32::MAX, f32::min);
        a.texts.push(TextAnnotation {
            timestamp: Some(t),
            position: Some(Point2 {
                x: f64::from(left) * s,
                y: f64::from(top) * s - 6.0,
            }),
            text: format!(
                "{} {:.0}% {:.1} m",
                p.name,
                p.confidence * 100.0,
                p.distance_m
            ),
            font_size: 12.0,
            text_color: colour(1.0, 1.0, 1.0),
            background_color: Some(Color {
                r: 0.0,
                g: 0.0,
                b: 0.0,
                a: 0.6,
            }),
            ..TextAnnotation::default()
        });
    }
    if let Some(r) = &v.rune {
        a.points.push(loop_of(&r.ring, s, colour(0.0, 0.9, 1.0), t));
    }
    if let Some(aim) = &v.aim {
        if let Some(p) = aim.point {
            let (x, y) = (f64::from(p[0]) * s, f64::from(p[1]) * s);
            let c = if aim.fire {
                colour(1.0, 0.18, 0.33)
            } else {
                colour(1.0, 0.84, 0.04)
            };
            a.points.push(PointsAnnotation {
                timestamp: Some(t),
                r#type: points_annotation::Type::LineList as i32,
                points: [(-12.0, 0.0), (12.0, 0.0), (0.0, -12.0), (0.0, 12.0)]
                    .iter()
                    .map(|(dx, dy)| Point2 {
                        x: x + dx,
                        y: y + dy,
                    })
                    .collect(),
                outline_color: c,
                thickness: 2.0,
                ..PointsAnnotation::default()
            });
        }
        a.texts.push(TextAnnotation {
            timestamp: Some(t),
            position: Some(Point2 { x: 8.0, y: 20.0 }),
            text: format!(
                "{} {}{}",
                if aim.fire { "FIRE" } else { "HOLD" },
                aim.track,
                if aim.target > 0 {
                    format!(" {}", aim.target)
                } else {
                    String::new()
                }
            ),
            font_size: 16.0,
            text_color: colour(1.0, 1.0, 1.0),
            ..TextAnnotation::default()
        });
    }
    a
}

impl FoxgloveLive {
    /// Starts the server on `addr` (`host:port`, port 0 picks a free one).
    ///
    /// # Errors
    /// The address is malformed or cannot be bound.
    pub fn start(addr: &str) -> Result<Self, ServeError> {
        let bind_err = |reason: String| ServeError::Bind {
            addr: addr.to_string(),
            reason,
        };
        let (host, port) = addr
            .rsplit_once(':')
            .and_then(|(h, p)| Some((h, p.parse::<u16>().ok()?)))
            .ok_or_else(|| bind_err("not HOST:PORT".into()))?;
        let ctx = Context::new();
        let server = WebSocketServer::new()
            .name("hawkeye")
            .bind(host, port)
            .context(&ctx)
            .start_blocking()
            .map_err(|e| bind_err(e.to_string()))?;
        let image = ctx.channel_builder(IMAGE_TOPIC).build::<CompressedImage>();
        let annotations = ctx
            .channel_builder(ANNOTATIONS_TOPIC)
            .build::<ImageAnnotations>();
        let stats = ctx
            .channel_builder(STATS_TOPIC)
            .message_encoding("json")
            .schema(Schema::new(
                "hawkeye.Stats",
                "jsonschema",
                br#"{"type":"object"}"#.as_slice(),
            ))
            .build_raw()
            .map_err(|e| bind_err(e.to_string()))?;
        let mono = hawkeye_shared::clock::monotonic_ns() as i128;
        let real = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as i128);
        Ok(FoxgloveLive {
            _context: ctx,
            server,
            image,
            annotations,
            stats,
            realtime_offset_ns: real - mono,
        })
    }

    /// The port it listens on.
    pub fn port(&self) -> u16 {
        self.server.port()
    }

    /// Whether a client is connected.
    pub fn watched(&self) -> bool {
        self.server.client_count() > 0
    }

    fn wall_ns(&self, monotonic_ns: u64) -> u64 {
        (i128::from(monotonic_ns) + self.realtime_offset_ns).max(0) as u64
    }

    /// Sends a served frame: its JPEG and what is drawn over it, stamped with its capture time.
    pub fn frame(&self, s: &Served) {
        let t = timestamp(self.wall_ns(s.view.captured_ns));
        let ns = self.wall_ns(s.view.captured_ns);
        self.image.log_with_time(
            &CompressedImage {
                timestamp: Some(t),
                frame_id: "camera".into(),
                data: s.jpeg.as_ref().clone().into(),
                format: "jpeg".into(),
            },
            ns,
        );
        self.annotations.log_with_time(&annotations(&s.view, t), ns);
    }

    /// Sends the running figures (the `/api/stats` JSON).
    pub fn stats(&self, json: &serde_json::Value) {
        if let Ok(b) = serde_json::to_vec(json) {
            self.stats.log(&b);
        }
    }

    /// Stops the server.
    pub fn stop(self) {
        let _ = self.server.stop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::overlay::{AimView, PlateView};

    #[test]
    fn annotations_are_in_the_served_images_pixels() {
        let v = FrameView {
            seq: 1,
            captured_ns: 5,
            width: 1440,
            height: 1080,
            image_width: 720,
            image_height: 540,
            image: String::new(),
            detected: true,
            plates: vec![PlateView {
                corners: [
                    [100.0, 200.0],
                    [100.0, 260.0],
                    [300.0, 260.0],
                    [300.0, 200.0],
                ],
                label: 3,
                name: "3".into(),
                color: "blue",
                size: "small",
                confidence: 0.9,
                distance_m: 3.0,
            }],
            rune: None,
            aim: Some(AimView {
                point: Some([720.0, 540.0]),
                fire: true,
                target: 3,
                track: "tracking",
                distance_m: 3.0,
                yaw_deg: 0.0,
                pitch_deg: 0.0,
            }),
            truth: Vec::new(),
        };
        let a = annotations(&v, timestamp(7));
        // The box, the light bars, the aim cross.
        assert_eq!(a.points.len(), 3);
        let bx = &a.points[0];
        assert_eq!(bx.r#type, points_annotation::Type::LineLoop as i32);
        assert_eq!((bx.points[0].x, bx.points[0].y), (50.0, 100.0));
        assert_eq!((bx.points[2].x, bx.points[2].y), (150.0, 130.0));
        let cross = &a.points[2];
        assert_eq!((cross.points[0].x, cross.points[0].y), (348.0, 270.0));
        assert!(a
            .texts
            .iter()
            .any(|t| t.text.starts_with("FIRE tracking 3")));
        assert!(a.texts.iter().any(|t| t.text.starts_with("3 90%")));
    }
}
