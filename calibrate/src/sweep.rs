//! The gimbal motions `hawkeye calibrate … --sweep` commands over `calibrate/aim`, planned so
//! that a fixed board stays in view: the room the board leaves in the image (from where it
//! is found in the first frame) bounds every offset.
//!
//! Angles are gimbal yaw (counter-clockwise seen from above: the board moves right in the
//! image) and pitch (barrel up: the board moves down) offsets from the attitude the sweep
//! starts at, radians. The room is that of a pinhole camera turning about its own centre, with
//! a margin; the camera's small offset from the gimbal axes and its roll are inside the margin.

use crate::solve::Intrinsics;

/// How far the gimbal may turn each way before the board leaves the image, radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Room {
    /// Yaw offsets, (most negative, most positive).
    pub yaw: (f64, f64),
    /// Pitch offsets, (most negative, most positive).
    pub pitch: (f64, f64),
}

impl Room {
    /// The room of a board whose points are `points` (pixels) in an image of `size` (width,
    /// height) through `cam`, keeping the points `margin_px` inside the image edges, each
    /// offset at most `max_rad`.
    pub fn for_board(
        points: &[[f32; 2]],
        size: (u32, u32),
        cam: &Intrinsics,
        margin_px: f64,
        max_rad: f64,
    ) -> Room {
        let (mut u0, mut u1, mut v0, mut v1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in points {
            let (u, v) = (f64::from(p[0]), f64::from(p[1]));
            (u0, u1, v0, v1) = (u0.min(u), u1.max(u), v0.min(v), v1.max(v));
        }
        let (w, h) = (f64::from(size.0), f64::from(size.1));
        let ax = |u: f64| ((u - cam.cx) / cam.fx).atan();
        let ay = |v: f64| ((v - cam.cy) / cam.fy).atan();
        let clamp = |a: f64| a.clamp(0.0, max_rad);
        Room {
            // Turning left (+yaw) moves the board right: its right edge may reach w − margin.
            yaw: (
                -clamp(ax(u0) - ax(margin_px)),
                clamp(ax(w - margin_px) - ax(u1)),
            ),
            // Barrel up (+pitch) moves the board down.
            pitch: (
                -clamp(ay(v0) - ay(margin_px)),
                clamp(ay(h - margin_px) - ay(v1)),
            ),
        }
    }

    /// Whether the gimbal can turn at least `min_rad` both ways about both axes.
    pub fn allows(&self, min_rad: f64) -> bool {
        -self.yaw.0 >= min_rad
            && self.yaw.1 >= min_rad
            && -self.pitch.0 >= min_rad
            && self.pitch.1 >= min_rad
    }
}

/// `n_yaw` × `n_pitch` station offsets (yaw, pitch) spread evenly over `room` from one edge to
/// the other, in a serpentine order (every move one grid step), each axis at least 2.
pub fn stations(room: &Room, n_yaw: usize, n_pitch: usize) -> Vec<(f64, f64)> {
    let (n_yaw, n_pitch) = (n_yaw.max(2), n_pitch.max(2));
    let at = |(a, b): (f64, f64), i: usize, n: usize| a + (b - a) * i as f64 / (n - 1) as f64;
    let mut out = Vec::with_capacity(n_yaw * n_pitch);
    for j in 0..n_pitch {
        let pitch = at(room.pitch, j, n_pitch);
        for k in 0..n_yaw {
            let i = if j % 2 == 0 { k } else { n_yaw - 1 - k };
            out.push((at(room.yaw, i, n_yaw), pitch));
        }
    }
    out
}

/// The timing sweep at `t` seconds after its start: yaw and pitch offsets (radians) and their
/// rates (rad/s). Both axes swing sinusoidally over most of the room (yaw with period
/// `period_s`, pitch 1.37 times slower, so the two rates are not proportional), starting from
/// the centre with zero offset; every swing excites both the rate cross-correlation and the
/// board's spread.
pub fn swing(room: &Room, period_s: f64, t: f64) -> (f64, f64, f64, f64) {
    let amp = |(a, b): (f64, f64)| 0.8 * (-a).min(b);
    let (ay, ap) = (amp(room.yaw), amp(room.pitch));
    let wy = std::f64::consts::TAU / period_s;
    let wp = wy / 1.37;
    (
        ay * (wy * t).sin(),
        ap * (wp * t).sin(),
        ay * wy * (wy * t).cos(),
        ap * wp * (wp * t).cos(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Intrinsics {
        Intrinsics {
            fx: 1000.0,
            fy: 1000.0,
            cx: 640.0,
            cy: 512.0,
            dist: [0.0; 5],
        }
    }

    #[test]
    fn the_room_keeps_a_board_in_view_and_stations_reach_its_edges() {
        // A board 400 × 300 px in the middle of a 1280 × 1024 image.
        let pts = [
            [440.0f32, 362.0],
            [840.0, 362.0],
            [440.0, 662.0],
            [840.0, 662.0],
        ];
        let room = Room::for_board(&pts, (1280, 1024), &cam(), 40.0, 0.5);
        // +yaw moves the board right: its right edge 840 may reach 1240.
        let right = (600.0f64 / 1000.0).atan() - (200.0f64 / 1000.0).atan();
        assert!((room.yaw.1 - right).abs() < 1e-9, "{room:?}");
        assert!(
            (room.yaw.0 + right).abs() < 1e-9,
            "symmetric board: {room:?}"
        );
        let down = (472.0f64 / 1000.0).atan() - (150.0f64 / 1000.0).atan();
        assert!((room.pitch.1 - down).abs() < 1e-9, "{room:?}");
        assert!(room.allows(0.1) && !room.allows(0.5));
        let capped = Room::for_board(&pts, (1280, 1024), &cam(), 40.0, 0.05);
        assert_eq!(capped.yaw, (-0.05, 0.05));
        let s = stations(&room, 3, 2);
        assert_eq!(s.len(), 6);
        assert_eq!(s[0], (room.yaw.0, room.pitch.0));
        assert_eq!(s[2], (room.yaw.1, room.pitch.0));
        assert_eq!(
            s[3],
            (room.yaw.1, room.pitch.1),
            "serpentine: one step per move"
        );
        assert_eq!(s[5], (room.yaw.0, room.pitch.1));
    }

    #[test]
    fn the_swing_stays_inside_the_room_and_its_rates_are_the_derivative() {
        let room = Room {
            yaw: (-0.2, 0.1),
            pitch: (-0.05, 0.08),
        };
        let (mut max_y, mut max_p) = (0.0f64, 0.0f64);
        for i in 0..4000 {
            let t = i as f64 * 0.001;
            let (y, p, yr, pr) = swing(&room, 1.5, t);
            max_y = max_y.max(y.abs());
            max_p = max_p.max(p.abs());
            let (y2, p2, _, _) = swing(&room, 1.5, t + 1e-6);
            assert!(((y2 - y) / 1e-6 - yr).abs() < 1e-3 && ((p2 - p) / 1e-6 - pr).abs() < 1e-3);
        }
        assert!(max_y <= 0.08 + 1e-12 && max_y > 0.079, "{max_y}");
        assert!(max_p <= 0.04 + 1e-12 && max_p > 0.039, "{max_p}");
        assert_eq!(swing(&room, 1.5, 0.0).0, 0.0, "starts at the centre");
    }
}
