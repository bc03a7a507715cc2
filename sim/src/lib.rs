//! The simulated arena: the embedded default of `hawkeye run`, and the ground truth of every
//! accuracy test.
//!
//! It holds robots of every kind (standard, hero, balance, outpost, sentry) that stand, strafe,
//! spin or manoeuvre, and the power rune ([`robot`], [`world`], [`rune`]), a gimbal that follows
//! aim commands ([`gimbal`]), a camera renderer that paints planar sprites (plates, the rune,
//! distractor lights) straight into a caller-supplied frame buffer, with lens distortion,
//! exposure, glow, noise, motion blur and Bayer output ([`render`], [`camera`],
//! [`distractors`]), calibration boards ([`board`]), the ground truth of every frame
//! ([`truth`]), and a scorer that flies a projectile for each aim command and measures how far
//! it passes from the plate ([`score`]). All positions are in the base frame (x forward, y left, z up), metres.
//!
//! ```
//! use hawkeye_shared::Config;
//! use hawkeye_sim::Arena;
//! let cfg = Config::default();
//! let arena = Arena::new(&cfg);
//! let plates = arena.world.plates(0.0);
//! assert_eq!(plates.len(), 4);
//! ```
#![warn(missing_docs)]

pub mod arena;
pub mod bloom;
pub mod board;
pub mod camera;
pub mod distractors;
pub mod gimbal;
pub mod mcu;
pub mod oracle;
pub mod render;
pub mod robot;
pub mod rune;
pub mod score;
pub mod truth;
pub mod world;

pub use arena::Arena;
