//! Letterboxing: a camera frame scaled to fit a network's fixed input, keeping its aspect
//! ratio, centred and padded with grey ([`PAD_VALUE`]), as YOLO-style detectors are trained.
//!
//! Pixel convention (both sides): pixel `i` covers `[i − 0.5, i + 0.5]`, so an image point `u`
//! maps to `(u + 0.5)·s − 0.5 + pad` in the input, with `s` the ratio of the resized width to
//! the frame width (and likewise in y). `tools/train_keypoint.py`'s labels are written through
//! [`Letterbox::to_input`] by `hawkeye dataset keypoints`, and detections come back through
//! [`Letterbox::to_image`].

use crate::error::DetectError;
use crate::frame::FrameView;
use opencv::core::{self, Mat, Scalar, Size};
use opencv::imgproc;

/// Grey level of the padding (YOLO's convention).
pub const PAD_VALUE: u8 = 114;

/// The mapping between a frame of `src_w` × `src_h` pixels and an input of `in_w` × `in_h`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Letterbox {
    /// Frame width, pixels.
    pub src_w: u32,
    /// Frame height, pixels.
    pub src_h: u32,
    /// Network input width, pixels.
    pub in_w: u32,
    /// Network input height, pixels.
    pub in_h: u32,
    /// Width of the resized frame inside the input, pixels.
    pub resized_w: u32,
    /// Height of the resized frame inside the input, pixels.
    pub resized_h: u32,
    /// Padding columns left of the resized frame.
    pub pad_x: u32,
    /// Padding rows above the resized frame.
    pub pad_y: u32,
}

impl Letterbox {
    /// The letterbox of a `src_w` × `src_h` frame into an `in_w` × `in_h` input (all > 0).
    pub fn new(src_w: u32, src_h: u32, in_w: u32, in_h: u32) -> Self {
        let s = (f64::from(in_w) / f64::from(src_w)).min(f64::from(in_h) / f64::from(src_h));
        let resized_w = ((f64::from(src_w) * s).round() as u32).clamp(1, in_w);
        let resized_h = ((f64::from(src_h) * s).round() as u32).clamp(1, in_h);
        Letterbox {
            src_w,
            src_h,
            in_w,
            in_h,
            resized_w,
            resized_h,
            pad_x: (in_w - resized_w) / 2,
            pad_y: (in_h - resized_h) / 2,
        }
    }

    /// The letterbox of a `w` × `h` window of this letterbox's frame at the frame's own scale
    /// (so that a plate is as many input pixels across as when the whole frame is read): the
    /// resized window at the input's top left, padded right and below to the next multiple of
    /// `multiple` (a network's stride). Its points are window pixels: add the window's origin.
    pub fn window(&self, w: u32, h: u32, multiple: u32) -> Letterbox {
        let [sx, sy] = self.scale();
        let resized_w = ((w as f32 * sx).round() as u32).max(1);
        let resized_h = ((h as f32 * sy).round() as u32).max(1);
        let m = multiple.max(1);
        Letterbox {
            src_w: w,
            src_h: h,
            in_w: resized_w.div_ceil(m) * m,
            in_h: resized_h.div_ceil(m) * m,
            resized_w,
            resized_h,
            pad_x: 0,
            pad_y: 0,
        }
    }

    /// Scale from frame to input pixels in x and y (equal up to rounding).
    pub fn scale(&self) -> [f32; 2] {
        [
            self.resized_w as f32 / self.src_w as f32,
            self.resized_h as f32 / self.src_h as f32,
        ]
    }

    /// A frame point in input pixels.
    pub fn to_input(&self, image_point: [f32; 2]) -> [f32; 2] {
        let [sx, sy] = self.scale();
        [
            (image_point[0] + 0.5) * sx - 0.5 + self.pad_x as f32,
            (image_point[1] + 0.5) * sy - 0.5 + self.pad_y as f32,
        ]
    }

    /// An input point in frame pixels.
    pub fn to_image(&self, input_point: [f32; 2]) -> [f32; 2] {
        let [sx, sy] = self.scale();
        [
            (input_point[0] - self.pad_x as f32 + 0.5) / sx - 0.5,
            (input_point[1] - self.pad_y as f32 + 0.5) / sy - 0.5,
        ]
    }

    /// Letterboxes a BGR8 frame of this letterbox's source size into `rgb` (`in_h` × `in_w`,
    /// RGB8): area-averaged down-scaling (so that thin, far light bars keep their light),
    /// grey borders. `half`, `resized` and `padded` are scratch.
    ///
    /// A frame more than twice the input size is first averaged over 2 × 2 blocks (OpenCV's
    /// fast integer-factor path), then resized bilinearly the rest of the way (at most 2×
    /// more, so every half-size pixel still reaches the input): 1440 × 1080 → 384 × 288 takes
    /// under a millisecond instead of 4 ms for a fractional area resize.
    pub fn apply(
        &self,
        bgr: &impl core::ToInputArray,
        (half, resized): (&mut Mat, &mut Mat),
        padded: &mut Mat,
        rgb: &mut Mat,
    ) -> opencv::Result<()> {
        let size = Size::new(self.resized_w as i32, self.resized_h as i32);
        if self.resized_w < self.src_w {
            if self.src_w >= 2 * self.resized_w
                && self.src_h >= 2 * self.resized_h
                && self.src_w.is_multiple_of(2)
                && self.src_h.is_multiple_of(2)
            {
                let halved = Size::new(self.src_w as i32 / 2, self.src_h as i32 / 2);
                imgproc::resize(bgr, half, halved, 0.0, 0.0, imgproc::INTER_AREA)?;
                imgproc::resize(&*half, resized, size, 0.0, 0.0, imgproc::INTER_LINEAR)?;
            } else {
                imgproc::resize(bgr, resized, size, 0.0, 0.0, imgproc::INTER_AREA)?;
            }
        } else {
            imgproc::resize(bgr, resized, size, 0.0, 0.0, imgproc::INTER_LINEAR)?;
        }
        core::copy_make_border(
            resized,
            padded,
            self.pad_y as i32,
            (self.in_h - self.resized_h - self.pad_y) as i32,
            self.pad_x as i32,
            (self.in_w - self.resized_w - self.pad_x) as i32,
            core::BORDER_CONSTANT,
            Scalar::all(f64::from(PAD_VALUE)),
        )?;
        imgproc::cvt_color_def(padded, rgb, imgproc::COLOR_BGR2RGB)
    }

    /// [`Letterbox::apply`] on a BGR8 frame given as bytes, rows every `stride` bytes (the
    /// buffer must hold exactly `src_h` rows).
    pub fn apply_bytes(
        &self,
        bgr: &[u8],
        stride: u32,
        scratch: (&mut Mat, &mut Mat),
        padded: &mut Mat,
        rgb: &mut Mat,
    ) -> Result<(), DetectError> {
        let frame = FrameView::bgr8(bgr, self.src_w, self.src_h, stride).mat()?;
        Ok(self.apply(&frame, scratch, padded, rgb)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::prelude::*;

    #[test]
    fn a_4_3_frame_fills_a_4_3_input_and_points_round_trip() {
        let lb = Letterbox::new(1440, 1080, 384, 288);
        assert_eq!(
            (lb.resized_w, lb.resized_h, lb.pad_x, lb.pad_y),
            (384, 288, 0, 0)
        );
        // Pixel-centre convention: the frame's outer edges map onto the input's.
        let q = lb.to_input([-0.5, -0.5]);
        assert!(
            (q[0] + 0.5).abs() < 1e-4 && (q[1] + 0.5).abs() < 1e-4,
            "{q:?}"
        );
        let q = lb.to_input([1439.5, 1079.5]);
        assert!(
            (q[0] - 383.5).abs() < 1e-3 && (q[1] - 287.5).abs() < 1e-3,
            "{q:?}"
        );
        for p in [[0.0, 0.0], [720.3, 540.7], [1439.0, 3.0]] {
            let r = lb.to_image(lb.to_input(p));
            assert!((r[0] - p[0]).abs() < 1e-3 && (r[1] - p[1]).abs() < 1e-3);
        }
    }

    #[test]
    fn a_window_keeps_the_frame_s_scale_and_is_padded_to_the_stride() {
        let full = Letterbox::new(1440, 1080, 384, 288);
        let w = full.window(700, 500, 16);
        // 700 × 0.2667 = 186.7 → 187 wide, padded to 192; 500 → 133, padded to 144.
        assert_eq!(
            (w.resized_w, w.resized_h, w.in_w, w.in_h),
            (187, 133, 192, 144)
        );
        assert_eq!((w.pad_x, w.pad_y), (0, 0));
        let (s, f) = (w.scale(), full.scale());
        assert!(
            (s[0] - f[0]).abs() < 2e-3 && (s[1] - f[1]).abs() < 2e-3,
            "{s:?} {f:?}"
        );
        for p in [[0.0, 0.0], [350.2, 240.9], [699.0, 499.0]] {
            let r = w.to_image(w.to_input(p));
            assert!((r[0] - p[0]).abs() < 1e-3 && (r[1] - p[1]).abs() < 1e-3);
        }
        // The whole frame as a window is the frame's own letterbox.
        let all = full.window(1440, 1080, 16);
        assert_eq!((all.in_w, all.in_h, all.resized_w), (384, 288, 384));
    }

    #[test]
    fn a_wide_frame_is_padded_above_and_below_and_its_pixels_land_where_mapped() {
        let lb = Letterbox::new(1280, 720, 384, 288);
        assert_eq!((lb.resized_w, lb.resized_h), (384, 216));
        assert_eq!((lb.pad_x, lb.pad_y), (0, 36));
        // A bright 20×20 square at (600..620, 300..320) in BGR.
        let mut bgr =
            Mat::new_rows_cols_with_default(720, 1280, core::CV_8UC3, Scalar::all(0.0)).unwrap();
        imgproc::rectangle(
            &mut bgr,
            core::Rect::new(600, 300, 20, 20),
            Scalar::new(0.0, 0.0, 255.0, 0.0),
            -1,
            imgproc::LINE_8,
            0,
        )
        .unwrap();
        let (mut a, mut b, mut c, mut rgb) = (
            Mat::default(),
            Mat::default(),
            Mat::default(),
            Mat::default(),
        );
        lb.apply(&bgr, (&mut a, &mut b), &mut c, &mut rgb).unwrap();
        assert_eq!((rgb.cols(), rgb.rows()), (384, 288));
        let px = |x: i32, y: i32| *rgb.at_2d::<core::Vec3b>(y, x).unwrap();
        assert_eq!(px(10, 10).0, [PAD_VALUE; 3], "padding");
        assert_eq!(px(10, 280).0, [PAD_VALUE; 3], "padding");
        // The square's centre (609.5, 309.5) in the input, red in channel 0 (RGB).
        let c = lb.to_input([609.5, 309.5]);
        let v = px(c[0].round() as i32, c[1].round() as i32);
        assert!(v.0[0] > 200 && v.0[2] == 0, "{v:?} at {c:?}");
        let outside = lb.to_input([640.0, 309.5]);
        assert_eq!(
            px(outside[0].round() as i32, outside[1].round() as i32).0[0],
            0
        );
    }
}
