//! The number-classifier seam: what a classification is ([`Classification`]), the trait every
//! classifier implements ([`NumberClassifier`]) and which labels a plate size can carry
//! ([`label_fits_size`]).

use hawkeye_shared::messages::{label, plate_size};
use opencv::core::Mat;

/// Result of classifying one plate candidate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Classification {
    /// Plate label (see [`label`]); [`label::NONE`] when rejected.
    pub label: u8,
    /// Score of the label in 0..=1 (for a rejection: the best score found).
    pub confidence: f32,
    /// Probability that the candidate is no plate at all (a learned classifier's negative
    /// class), 0..=1; 0 from a classifier without a negative class.
    pub negative: f32,
}

/// Classifies the number of a plate candidate.
pub trait NumberClassifier {
    /// Classifies the plate whose light-bar end points are `corners` (pixels; left top, left
    /// bottom, right bottom, right top) and whose size is `size` (see [`plate_size`]).
    /// `image` is the 8-bit single-channel frame the sticker is read from (the enemy colour
    /// channel: the white sticker is bright in every channel).
    fn classify(
        &mut self,
        image: &Mat,
        corners: &[[f32; 2]; 4],
        size: u8,
    ) -> opencv::Result<Classification>;

    /// Classifies every candidate `(corners, size)` of one frame (see
    /// [`NumberClassifier::classify`]) into `out` (cleared first; one entry per candidate, in
    /// order). A learned model runs all of them in one batch; the default calls `classify`.
    fn classify_batch(
        &mut self,
        image: &Mat,
        candidates: &[([[f32; 2]; 4], u8)],
        out: &mut Vec<Classification>,
    ) -> opencv::Result<()> {
        out.clear();
        for (corners, size) in candidates {
            out.push(self.classify(image, corners, *size)?);
        }
        Ok(())
    }
}

/// Whether a label can appear on a plate of a size: large plates carry 1 (hero), 3–5
/// (balance infantry) and 8 (base); small plates carry 2–7 (engineer, infantry, outpost,
/// sentry). Label 0 fits every size.
pub fn label_fits_size(lbl: u8, size: u8) -> bool {
    match lbl {
        label::NONE => true,
        1 | label::BASE => size == plate_size::LARGE,
        2 | label::OUTPOST | label::SENTRY => size == plate_size::SMALL,
        3..=5 => true,
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_and_labels_must_agree() {
        assert!(label_fits_size(1, plate_size::LARGE));
        assert!(!label_fits_size(1, plate_size::SMALL));
        assert!(!label_fits_size(label::BASE, plate_size::SMALL));
        for l in [2, label::OUTPOST, label::SENTRY] {
            assert!(!label_fits_size(l, plate_size::LARGE));
            assert!(label_fits_size(l, plate_size::SMALL));
        }
        for l in 3..=5 {
            assert!(label_fits_size(l, plate_size::LARGE) && label_fits_size(l, plate_size::SMALL));
        }
        assert!(label_fits_size(label::NONE, plate_size::LARGE));
    }
}
