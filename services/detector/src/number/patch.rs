//! Number patches: the plate region around the sticker, warped upright from a candidate's
//! four light-bar end points into a small fixed-size image for a classifier to read.
//!
//! Plate frame: x right, y down, metres, origin at the plate centre; the light-bar end points are
//! at x = ±plate_width/2, y = ±LIGHT_BAR_LENGTH_M/2.

use hawkeye_shared::frames::{plate_width_m, LIGHT_BAR_LENGTH_M};
use opencv::core::{self, Mat, Point2f, Scalar, Size, Vector};
use opencv::imgproc;

/// Warps the plate region `±half.0 × ±half.1` metres (plate frame, x right, y down, centred
/// on the plate) of a candidate with light-bar end points `corners` (pixels; left top, left
/// bottom, right bottom, right top) and size `size` into `patch` (`patch_w × patch_h`, type of
/// `image`); pixel centres sit on integers, so the region's edge lands on the patch border.
pub(crate) fn warp_plate_region(
    image: &Mat,
    corners: &[[f32; 2]; 4],
    size: u8,
    half: (f64, f64),
    (patch_w, patch_h): (usize, usize),
    patch: &mut Mat,
) -> opencv::Result<()> {
    let hw = plate_width_m(size) / 2.0;
    let hl = LIGHT_BAR_LENGTH_M / 2.0;
    let to_patch = |x: f64, y: f64| {
        let u = (x + half.0) / (2.0 * half.0) * patch_w as f64 - 0.5;
        let v = (y + half.1) / (2.0 * half.1) * patch_h as f64 - 0.5;
        Point2f::new(u as f32, v as f32)
    };
    let src: Vector<Point2f> = corners.iter().map(|c| Point2f::new(c[0], c[1])).collect();
    let dst: Vector<Point2f> = [(-hw, -hl), (-hw, hl), (hw, hl), (hw, -hl)]
        .iter()
        .map(|&(x, y)| to_patch(x, y))
        .collect();
    let m = imgproc::get_perspective_transform(&src, &dst, core::DECOMP_LU)?;
    imgproc::warp_perspective(
        image,
        patch,
        &m,
        Size::new(patch_w as i32, patch_h as i32),
        imgproc::INTER_LINEAR,
        core::BORDER_CONSTANT,
        Scalar::all(0.0),
    )
}
