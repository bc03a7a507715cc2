//! Shared vocabulary of every hawkeye process: the zero-copy message types, the one function per
//! iceoryx2 service that builds it, the monotonic clock, the configuration and the stage runtime
//! (heartbeat, termination, node set-up) that every stage binary uses.
//!
//! ```
//! use hawkeye_shared::messages::{ArmorList, Armor};
//! let mut list = ArmorList::default();
//! assert!(list.push(Armor::default()));
//! assert_eq!(list.armors().len(), 1);
//! ```
#![warn(missing_docs)]

pub mod clock;
pub mod config;
pub mod control;
pub mod frames;
pub mod glyphs;
pub mod messages;
pub mod protocol;
pub mod rng;
pub mod rune;
pub mod services;
pub mod shm;
pub mod stage;
pub mod sticker;
pub mod wire;

pub use config::Config;
