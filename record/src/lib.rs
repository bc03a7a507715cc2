//! hawkeye recordings: an MCAP file of everything a running instance publishes, written by
//! one more subscriber of its shared memory ([`recorder`]), and the replay of such a file in
//! place of the sensor, deterministic when run as fast as the stages go ([`replay`]).
//!
//! Frames are Foxglove `RawImage` / `CompressedImage` messages, hawkeye's own messages are
//! CDR with ros2msg schemas ([`msgs`]), so a recording opens in Foxglove or Lichtblick as it
//! is, with the plates drawn over the image, the gimbal attitude and the camera calibration
//! ([`foxglove`]), and the configuration in effect is a metadata record.
//!
//! ```
//! use hawkeye_record::writer::{RecordingWriter, WriterOptions};
//! use hawkeye_shared::messages::FrameHeader;
//! let mut w = RecordingWriter::new(std::io::Cursor::new(Vec::new()), WriterOptions::default()).unwrap();
//! w.write_config("instance = \"x\"\n", "test").unwrap();
//! let h = FrameHeader { seq: 1, width: 2, height: 1, stride: 6, ..Default::default() };
//! w.write_frame(&h, &[0; 6], 10).unwrap();
//! assert_eq!(w.frames, 1);
//! let bytes = w.finish().unwrap().into_inner();
//! assert!(bytes.starts_with(hawkeye_record::reader::MCAP_MAGIC));
//! ```
#![warn(missing_docs)]

pub mod cdr;
pub mod compare;
pub mod foxglove;
pub mod labels;
pub mod msgs;
pub mod reader;
pub mod recorder;
pub mod replay;
pub mod ring;
pub mod writer;
