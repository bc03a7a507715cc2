//! Reading a recording back: [`Recording::open`] checks that the file is a complete hawkeye
//! MCAP (or, with `partial`, reads a crashed one up to its last complete chunk) and indexes
//! every small message; [`Recording::frames`] then streams the raw frames with their headers.
//!
//! Everything that makes a file unusable is an error that names what is missing: the MCAP
//! magic (not an MCAP file), the footer (a truncated file), the configuration record, the
//! frame channels (recorded by another tool, or with `--frames none|jpeg`).

use crate::msgs::{self, topic, Recorded};
use hawkeye_shared::messages::{AimCommand, ArmorList, FrameHeader, GimbalState};
use mcap::records::{op, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::{BTreeMap, HashMap};
use std::io::Read;
use std::path::{Path, PathBuf};

/// The magic bytes an MCAP file starts (and ends) with.
pub const MCAP_MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Why a recording cannot be read (or replayed).
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file cannot be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// The file does not start with the MCAP magic.
    #[error("{path} is not an MCAP file: the MCAP magic bytes are missing at its start")]
    NotMcap {
        /// File.
        path: PathBuf,
    },
    /// The file ends before its footer (the recorder was killed, or the copy is short).
    #[error(
        "{path} is truncated: {what} is missing ({messages} messages in complete chunks before \
         it are readable; replay them with --partial)"
    )]
    Truncated {
        /// File.
        path: PathBuf,
        /// What the reader expected next.
        what: String,
        /// Messages read before it.
        messages: u64,
    },
    /// A part of a hawkeye recording is missing.
    #[error("{path} is not a usable hawkeye recording: {what} is missing")]
    Missing {
        /// File.
        path: PathBuf,
        /// What is missing.
        what: String,
    },
    /// The recording has no raw frames to replay.
    #[error("{path} has no raw frames (`camera/image`) to replay: {why}")]
    NoRawFrames {
        /// File.
        path: PathBuf,
        /// What it holds instead.
        why: String,
    },
    /// A message does not decode as its channel's type.
    #[error("{path}: a message on {topic} does not decode: {reason}")]
    Decode {
        /// File.
        path: PathBuf,
        /// Channel topic.
        topic: String,
        /// Why.
        reason: String,
    },
}

/// A frame read back: its header and pixels.
#[derive(Debug, Clone)]
pub struct Frame {
    /// The header the sensor published.
    pub header: FrameHeader,
    /// `height * stride` bytes.
    pub pixels: Vec<u8>,
}

/// A recording, indexed.
#[derive(Debug, Default)]
pub struct Recording {
    /// File.
    pub path: PathBuf,
    /// The configuration in effect when it was recorded (TOML).
    pub config_toml: String,
    /// Where that configuration came from.
    pub config_source: String,
    /// Headers of the recorded frames, in file order.
    pub frame_headers: Vec<FrameHeader>,
    /// Raw images in the file.
    pub raw_frames: u64,
    /// JPEG images in the file.
    pub jpeg_frames: u64,
    /// Gimbal states, in file order.
    pub states: Vec<GimbalState>,
    /// Armor lists, in file order.
    pub armor_lists: Vec<ArmorList>,
    /// Aim commands, in file order.
    pub aim_commands: Vec<AimCommand>,
    /// Messages per topic.
    pub messages: BTreeMap<String, u64>,
    /// Metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// False when the file ends before its footer (read with `partial`).
    pub complete: bool,
}

fn decode<T: Recorded>(path: &Path, topic: &str, data: &[u8]) -> Result<T, ReadError> {
    msgs::decode(data).map_err(|e| ReadError::Decode {
        path: path.to_path_buf(),
        topic: topic.to_string(),
        reason: e.to_string(),
    })
}

/// The records of an MCAP file, chunks unpacked, read from the file as they are needed (a
/// recording is never held in memory whole); the stream ends with an error where the file
/// is cut.
struct FileRecords {
    file: std::io::BufReader<std::fs::File>,
    reader: LinearReader,
}

/// The longest record the reader accepts, bytes: a raw frame of a 4K BGR camera is 25 MB. A
/// longer length field is a corrupt file, refused as an unreadable record instead of being
/// allocated (a fuzzed length reached 2^64 and aborted the process).
const MAX_RECORD_BYTES: usize = 64 << 20;

/// The most [`FileRecords`] reads from the file in one go, bytes.
const READ_CHUNK_BYTES: usize = 1 << 20;

impl FileRecords {
    fn open(path: &Path) -> std::io::Result<Self> {
        Ok(FileRecords {
            file: std::io::BufReader::with_capacity(READ_CHUNK_BYTES, std::fs::File::open(path)?),
            reader: LinearReader::new_with_options(
                LinearReaderOptions::default()
                    .with_skip_end_magic(true)
                    .with_record_length_limit(MAX_RECORD_BYTES),
            ),
        })
    }
}

/// Whether the length-prefixed fields of a Channel or Metadata record (MCAP strings: u32
/// length + bytes; maps: u32 byte length + key/value strings) fit in its `data`. The mcap
/// crate allocates a field's stated length before it reads the bytes, so a corrupt length
/// inside a small record asked for gigabytes (found by fuzzing); such a record is refused
/// before it is parsed.
fn fields_fit(opcode: u8, data: &[u8]) -> bool {
    fn take<'a>(rest: &mut &'a [u8], n: usize) -> Option<&'a [u8]> {
        if rest.len() < n {
            return None;
        }
        let (head, tail) = rest.split_at(n);
        *rest = tail;
        Some(head)
    }
    fn prefixed<'a>(rest: &mut &'a [u8]) -> Option<&'a [u8]> {
        let len = u32::from_le_bytes(take(rest, 4)?.try_into().ok()?);
        take(rest, usize::try_from(len).ok()?)
    }
    fn string_map(rest: &mut &[u8]) -> Option<()> {
        let mut map = prefixed(rest)?;
        while !map.is_empty() {
            prefixed(&mut map)?;
            prefixed(&mut map)?;
        }
        Some(())
    }
    let mut rest = data;
    let fits = match opcode {
        // id u16, schema id u16, topic, message encoding, metadata.
        op::CHANNEL => take(&mut rest, 4)
            .and_then(|_| prefixed(&mut rest))
            .and_then(|_| prefixed(&mut rest))
            .and_then(|_| string_map(&mut rest)),
        // name, metadata.
        op::METADATA => prefixed(&mut rest).and_then(|_| string_map(&mut rest)),
        _ => Some(()),
    };
    fits.is_some()
}

impl Iterator for FileRecords {
    type Item = Result<Record<'static>, String>;

    fn next(&mut self) -> Option<Self::Item> {
        while let Some(event) = self.reader.next_event() {
            match event {
                Ok(LinearReadEvent::ReadRequest(need)) => {
                    // `need` comes from a length field of the file: a corrupt one asks for
                    // exabytes. Read at most a buffer's worth at a time, so memory only grows
                    // with bytes the file really has (at its end the reader reports the
                    // record cut short).
                    let buf = self.reader.insert(need.min(READ_CHUNK_BYTES));
                    match self.file.read(buf) {
                        Ok(n) => self.reader.notify_read(n),
                        Err(e) => return Some(Err(e.to_string())),
                    }
                }
                // Only the records the reader uses are parsed (fixed-size ones, and those whose
                // fields were checked to fit); the rest (schemas, indexes, attachments,
                // statistics) are skipped unparsed.
                Ok(LinearReadEvent::Record { data, opcode }) => match opcode {
                    op::CHANNEL | op::METADATA if !fields_fit(opcode, data) => {
                        return Some(Err(format!(
                            "a record (opcode {opcode:#04x}) whose field lengths overrun it"
                        )))
                    }
                    op::CHANNEL | op::METADATA | op::MESSAGE | op::FOOTER => {
                        return Some(
                            mcap::parse_record(opcode, data)
                                .map(|r| r.into_owned())
                                .map_err(|e| e.to_string()),
                        )
                    }
                    _ => {}
                },
                Err(e) => return Some(Err(e.to_string())),
            }
        }
        None
    }
}

/// What a record stream ended with.
enum End {
    Footer,
    Error(String),
    Eof,
}

impl Recording {
    /// Reads and indexes a recording. With `partial`, a file that ends before its footer is
    /// read up to its last complete chunk instead of being refused.
    ///
    /// # Errors
    /// See [`ReadError`].
    pub fn open(path: &Path, partial: bool) -> Result<Self, ReadError> {
        let io = |source| ReadError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut magic = [0u8; 8];
        let mut f = std::fs::File::open(path).map_err(io)?;
        let n = f.read(&mut magic).map_err(io)?;
        if n < magic.len() || &magic != MCAP_MAGIC {
            return Err(ReadError::NotMcap {
                path: path.to_path_buf(),
            });
        }
        let mut rec = Recording {
            path: path.to_path_buf(),
            ..Recording::default()
        };
        let end = rec.index(FileRecords::open(path).map_err(io)?)?;
        let total: u64 = rec.messages.values().sum();
        match end {
            End::Footer => rec.complete = true,
            End::Error(e) if !partial => {
                return Err(ReadError::Truncated {
                    path: path.to_path_buf(),
                    what: format!("everything after an unreadable record ({e}), and the footer"),
                    messages: total,
                })
            }
            End::Eof if !partial => {
                return Err(ReadError::Truncated {
                    path: path.to_path_buf(),
                    what: "the footer (summary and end magic)".to_string(),
                    messages: total,
                })
            }
            End::Error(e) => {
                tracing::warn!(
                    "{} ends early ({e}): read {total} messages before it",
                    path.display()
                )
            }
            End::Eof => tracing::warn!(
                "{} has no footer (the recorder did not finish it): read {total} messages",
                path.display()
            ),
        }
        let missing = |what: &str| ReadError::Missing {
            path: path.to_path_buf(),
            what: what.to_string(),
        };
        let config = rec.metadata.get(msgs::CONFIG_METADATA).ok_or_else(|| {
            missing("the `hawkeye.config` metadata record (the configuration in effect)")
        })?;
        rec.config_toml = config
            .get("toml")
            .cloned()
            .ok_or_else(|| missing("the `toml` key of the `hawkeye.config` metadata record"))?;
        rec.config_source = config.get("source").cloned().unwrap_or_default();
        Ok(rec)
    }

    /// One pass over the records: channels, metadata and every small message.
    fn index(&mut self, reader: FileRecords) -> Result<End, ReadError> {
        let mut topics: HashMap<u16, String> = HashMap::new();
        for record in reader {
            let record = match record {
                Ok(r) => r,
                Err(e) => return Ok(End::Error(e.to_string())),
            };
            match record {
                Record::Channel(c) => {
                    topics.insert(c.id, c.topic.clone());
                }
                Record::Metadata(m) => {
                    self.metadata.insert(m.name, m.metadata);
                }
                Record::Message { header, data } => {
                    let Some(t) = topics.get(&header.channel_id) else {
                        continue;
                    };
                    *self.messages.entry(t.clone()).or_insert(0) += 1;
                    let p = &self.path;
                    match t.as_str() {
                        topic::FRAME_HEADER => self.frame_headers.push(decode(p, t, &data)?),
                        topic::FRAME_RAW => self.raw_frames += 1,
                        topic::FRAME_JPEG => self.jpeg_frames += 1,
                        topic::MCU_STATE => self.states.push(decode(p, t, &data)?),
                        topic::ARMORS => self.armor_lists.push(decode(p, t, &data)?),
                        topic::AIM => self.aim_commands.push(decode(p, t, &data)?),
                        _ => {}
                    }
                }
                Record::Footer(_) => return Ok(End::Footer),
                _ => {}
            }
        }
        Ok(End::Eof)
    }

    /// Messages on a topic.
    pub fn count(&self, topic: &str) -> u64 {
        self.messages.get(topic).copied().unwrap_or(0)
    }

    /// Checks that the recording has raw frames to replay.
    ///
    /// # Errors
    /// [`ReadError::NoRawFrames`] saying what the file holds instead.
    pub fn require_raw_frames(&self) -> Result<(), ReadError> {
        if self.raw_frames > 0 && !self.frame_headers.is_empty() {
            return Ok(());
        }
        let why = if self.jpeg_frames > 0 {
            "it holds JPEG frames only (recorded with --frames jpeg), which cannot give the \
             detector the pixels as captured"
        } else if self.count(topic::META) > 0 {
            "it holds frame headers only (recorded with --frames none)"
        } else {
            "it has neither the `camera/image` nor the `camera/frame_header` channel"
        };
        Err(ReadError::NoRawFrames {
            path: self.path.clone(),
            why: why.to_string(),
        })
    }

    /// The raw frames with their headers, in file order; a partial file's stream stops at its
    /// last complete chunk.
    pub fn frames(&self) -> impl Iterator<Item = Result<Frame, ReadError>> + '_ {
        let mut topics: HashMap<u16, String> = HashMap::new();
        let mut pending: Option<FrameHeader> = None;
        let reader = FileRecords::open(&self.path).ok().into_iter().flatten();
        reader
            .map_while(|r| r.ok())
            .filter_map(move |record| match record {
                Record::Channel(c) => {
                    topics.insert(c.id, c.topic.clone());
                    None
                }
                Record::Message { header, data } => {
                    let t = topics.get(&header.channel_id)?;
                    match t.as_str() {
                        topic::FRAME_HEADER => match decode::<FrameHeader>(&self.path, t, &data) {
                            Ok(h) => {
                                pending = Some(h);
                                None
                            }
                            Err(e) => Some(Err(e)),
                        },
                        topic::FRAME_RAW => {
                            let h = pending.take().filter(|h| h.seq as u32 == header.sequence)?;
                            Some(
                                msgs::decode_raw_image(&data)
                                    .map(|img| Frame {
                                        header: h,
                                        pixels: img.data.to_vec(),
                                    })
                                    .map_err(|e| ReadError::Decode {
                                        path: self.path.clone(),
                                        topic: t.clone(),
                                        reason: e.to_string(),
                                    }),
                            )
                        }
                        _ => None,
                    }
                }
                _ => None,
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::writer::{FrameMode, RecordingWriter, WriterOptions};
    use hawkeye_shared::messages::PixelFormat;

    fn header(seq: u64) -> FrameHeader {
        FrameHeader {
            seq,
            width: 64,
            height: 32,
            stride: 64,
            pixel_format: PixelFormat::BayerRg8 as u32,
            ..Default::default()
        }
    }

    /// A recording of `n` frames of incompressible pixels (so chunks close often), each with
    /// a list and a command, flushed after every frame.
    fn write(n: u64, frames: FrameMode) -> (Vec<u8>, Vec<Vec<u8>>) {
        let mut w = RecordingWriter::new(
            std::io::Cursor::new(Vec::new()),
            WriterOptions {
                frames,
                jpeg_quality: 70,
            },
        )
        .unwrap();
        w.write_config("instance = \"r\"\n", "unit").unwrap();
        let mut all = Vec::new();
        let mut x = 1u32;
        for seq in 0..n {
            let px: Vec<u8> = (0..64 * 32)
                .map(|_| {
                    x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                    (x >> 24) as u8
                })
                .collect();
            let h = header(seq);
            w.write(topic::META, &h, seq, seq).unwrap();
            w.write_frame(&h, &px, seq).unwrap();
            w.write(
                topic::ARMORS,
                &ArmorList {
                    frame_seq: seq,
                    ..Default::default()
                },
                seq,
                seq,
            )
            .unwrap();
            w.write(
                topic::AIM,
                &AimCommand {
                    frame_seq: seq,
                    ..Default::default()
                },
                seq,
                seq,
            )
            .unwrap();
            w.flush().unwrap();
            all.push(px);
        }
        (w.finish().unwrap().into_inner(), all)
    }

    fn file(bytes: &[u8]) -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.mcap");
        std::fs::write(&p, bytes).unwrap();
        (dir, p)
    }

    #[test]
    fn a_recording_reads_back_with_its_config_frames_and_messages() {
        let (bytes, pixels) = write(5, FrameMode::Raw);
        let (_d, p) = file(&bytes);
        let rec = Recording::open(&p, false).unwrap();
        assert!(rec.complete);
        assert_eq!(rec.config_toml, "instance = \"r\"\n");
        assert_eq!((rec.raw_frames, rec.frame_headers.len()), (5, 5));
        assert_eq!(rec.armor_lists.len(), 5);
        assert_eq!(rec.aim_commands[4].frame_seq, 4);
        assert_eq!(rec.count(topic::META), 5);
        rec.require_raw_frames().unwrap();
        let frames: Vec<Frame> = rec.frames().map(Result::unwrap).collect();
        assert_eq!(frames.len(), 5);
        for (f, px) in frames.iter().zip(&pixels) {
            assert_eq!(&f.pixels, px);
        }
        assert_eq!(frames[3].header, header(3));
    }

    #[test]
    fn a_truncated_file_is_refused_naming_the_footer_and_read_with_partial() {
        let (bytes, _) = write(6, FrameMode::Raw);
        let cut = &bytes[..bytes.len() * 2 / 3];
        let (_d, p) = file(cut);
        let err = Recording::open(&p, false).unwrap_err().to_string();
        assert!(
            err.contains("truncated") && err.contains("--partial"),
            "{err}"
        );
        let rec = Recording::open(&p, true).unwrap();
        assert!(!rec.complete);
        let n = rec.frames().count();
        assert!((2..6).contains(&n), "{n} frames readable");
    }

    #[test]
    fn a_foreign_file_is_refused_naming_what_is_missing() {
        let (_d, p) = file(b"PNG not a recording at all");
        let err = Recording::open(&p, false).unwrap_err().to_string();
        assert!(err.contains("MCAP magic"), "{err}");

        let mut w = mcap::Writer::new(std::io::Cursor::new(Vec::new())).unwrap();
        w.finish().unwrap();
        let (_d2, p2) = file(&w.into_inner().into_inner());
        let err = Recording::open(&p2, false).unwrap_err().to_string();
        assert!(err.contains("hawkeye.config"), "{err}");
    }

    #[test]
    fn jpeg_and_header_only_recordings_cannot_be_replayed_and_say_why() {
        let (bytes, _) = write(2, FrameMode::Jpeg);
        let (_d, p) = file(&bytes);
        let rec = Recording::open(&p, false).unwrap();
        assert_eq!(rec.jpeg_frames, 2);
        let err = rec.require_raw_frames().unwrap_err().to_string();
        assert!(err.contains("JPEG"), "{err}");
        let (bytes, _) = write(2, FrameMode::None);
        let (_d, p) = file(&bytes);
        let err = Recording::open(&p, false)
            .unwrap()
            .require_raw_frames()
            .unwrap_err()
            .to_string();
        assert!(err.contains("--frames none"), "{err}");
    }
}
