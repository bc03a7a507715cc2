//! The detector's candidate stage — light bars, then pairs, before any number is read. It is the
//! first part of [`crate::Detector::detect`] (which keeps one inside) and, on its own
//! ([`CandidateStage::run`]), serves tools that need every plate hypothesis of a frame (the
//! classifier's training patches, `hawkeye dataset patches`).

use crate::armor::{self, PairCandidate};
use crate::error::DetectError;
use crate::frame::FrameView;
use crate::light_bar::{LightBarFinder, LightBars};
use hawkeye_shared::config::DetectorConfig;
use hawkeye_shared::messages::ArmorColor;
use opencv::core::{Mat, ToInputArray};

/// Light-bar finding and pairing with the detector's settings; scratch kept between frames.
pub struct CandidateStage {
    cfg: DetectorConfig,
    finder: LightBarFinder,
    /// The light bars (of the enemy colour, and pale) found in the last frame.
    pub(crate) found: LightBars,
    /// The plate candidates of the last frame.
    pub(crate) pairs: Vec<PairCandidate>,
}

impl CandidateStage {
    /// A candidate stage with the detector settings `cfg`.
    pub fn new(cfg: &DetectorConfig) -> Self {
        CandidateStage {
            cfg: cfg.clone(),
            finder: LightBarFinder::new(),
            found: LightBars::default(),
            pairs: Vec::new(),
        }
    }

    /// Takes new settings (the live keys of [`hawkeye_shared::config::live`]) for the frames
    /// that follow.
    pub fn set_config(&mut self, cfg: &DetectorConfig) {
        self.cfg = cfg.clone();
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
        let frame = FrameView::bgr8(bgr, width, height, stride);
        let image = frame.mat()?;
        self.find_candidates(&image, frame, enemy)?;
        Ok(&self.pairs)
    }

    /// The light bars of colour `enemy` in a BGR8 frame, given as an OpenCV image (`image`) and
    /// as its bytes (`frame`), into `bars`; the first step of every backend.
    pub(crate) fn find_light_bars(
        &mut self,
        image: &impl ToInputArray,
        frame: FrameView<'_>,
        enemy: ArmorColor,
    ) -> Result<(), DetectError> {
        self.finder.find(
            image,
            frame.data,
            frame.stride as usize,
            enemy,
            &self.cfg,
            &mut self.found,
        )?;
        Ok(())
    }

    /// The classical backend's candidates: the light bars ([`CandidateStage::find_light_bars`])
    /// paired into plates ([`armor::find_pairs`]), into `pairs`.
    pub(crate) fn find_candidates(
        &mut self,
        image: &impl ToInputArray,
        frame: FrameView<'_>,
        enemy: ArmorColor,
    ) -> Result<(), DetectError> {
        self.find_light_bars(image, frame, enemy)?;
        let found = &self.found;
        armor::find_pairs(&found.bars, &found.pale, enemy, &self.cfg, &mut self.pairs);
        Ok(())
    }

    /// The enemy-colour channel of the last frame (what the classifier reads patches from).
    pub fn enemy_channel(&self) -> &Mat {
        self.finder.enemy_channel()
    }
}
