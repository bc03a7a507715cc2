//! The detector's candidate stage alone — light bars, then pairs, before any number is read —
//! for tools that need every plate hypothesis of a frame (the classifier's training patches,
//! `hawkeye dataset patches`).

use crate::armor::{self, PairCandidate};
use crate::detector::{wrap, DetectError};
use crate::light_bar::{LightBar, LightBarFinder};
use hawkeye_shared::config::DetectorConfig;
use hawkeye_shared::messages::{ArmorColor, PixelFormat};
use opencv::core::Mat;

/// Light-bar finding and pairing with the detector's settings; scratch kept between frames.
pub struct CandidateStage {
    cfg: DetectorConfig,
    finder: LightBarFinder,
    bars: Vec<LightBar>,
    pairs: Vec<PairCandidate>,
}

impl CandidateStage {
    /// A candidate stage with the detector settings `cfg`.
    pub fn new(cfg: &DetectorConfig) -> Self {
        CandidateStage {
            cfg: cfg.clone(),
            finder: LightBarFinder::new(),
            bars: Vec::new(),
            pairs: Vec::new(),
        }
    }

    /// Every pair candidate (corners in pixels, each size it was tried as) of colour `enemy` in
    /// a BGR8 frame of `width` × `height` pixels with rows every `stride` bytes, as
    /// [`crate::Detector::detect`] classifies them.
    pub fn run(
        &mut self,
        bgr: &[u8],
        width: u32,
        height: u32,
        stride: u32,
        enemy: ArmorColor,
    ) -> Result<&[PairCandidate], DetectError> {
        let frame = wrap(bgr, width, height, stride, PixelFormat::Bgr8)?;
        self.finder.find(
            &frame,
            bgr,
            stride as usize,
            enemy,
            &self.cfg,
            &mut self.bars,
        )?;
        armor::find_pairs(&self.bars, enemy, &self.cfg, &mut self.pairs);
        Ok(&self.pairs)
    }

    /// The enemy-colour channel of the last frame (what the classifier reads patches from).
    pub fn enemy_channel(&self) -> &Mat {
        self.finder.enemy_channel()
    }
}
