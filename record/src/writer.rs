//! Writing a recording: one MCAP file with a channel per topic ([`crate::msgs::topic`]), the
//! configuration in effect as a metadata record, and the frames raw, as JPEG or not at all.
//!
//! Chunks are LZ4-compressed and at most 1 MiB of messages; [`RecordingWriter::flush`] closes
//! the open chunk, so a recorder that flushes every second and is then killed leaves a file
//! whose every message up to that flush reads back ([`crate::reader`]).

use crate::foxglove as fox;
use crate::msgs::{self, topic, Recorded};
use hawkeye_shared::messages::{
    AimCommand, AimScore, ArmorList, FrameHeader, GimbalState, PixelFormat, StageStamps, Truth,
};
use std::collections::{BTreeMap, HashMap};
use std::io::{Seek, Write};

/// How frames are recorded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FrameMode {
    /// Pixels as captured (Foxglove `RawImage`); what a replay needs.
    #[default]
    Raw,
    /// JPEG at a quality (Foxglove `CompressedImage`); for looking, not for replay.
    Jpeg,
    /// Headers only.
    None,
}

impl FrameMode {
    /// Name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            FrameMode::Raw => "raw",
            FrameMode::Jpeg => "jpeg",
            FrameMode::None => "none",
        }
    }
}

/// Error writing a recording.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// The MCAP writer failed (disk full, closed file).
    #[error("cannot write the recording")]
    Mcap(#[from] mcap::McapError),
    /// A frame could not be JPEG-encoded.
    #[error("cannot JPEG-encode frame {seq}: {reason}")]
    Jpeg {
        /// Frame.
        seq: u64,
        /// Why.
        reason: String,
    },
}

/// Options of a [`RecordingWriter`].
#[derive(Debug, Clone, Copy)]
pub struct WriterOptions {
    /// How frames are recorded. Default: raw.
    pub frames: FrameMode,
    /// JPEG quality 1–100 for [`FrameMode::Jpeg`]. Default: 80.
    pub jpeg_quality: u8,
}

impl Default for WriterOptions {
    fn default() -> Self {
        WriterOptions {
            frames: FrameMode::Raw,
            jpeg_quality: 80,
        }
    }
}

/// An MCAP recording being written.
pub struct RecordingWriter<W: Write + Seek> {
    mcap: mcap::Writer<W>,
    channels: HashMap<&'static str, u16>,
    opts: WriterOptions,
    jpeg: Vec<u8>,
    packed: Vec<u8>,
    /// Messages written so far (images and headers count one each).
    pub messages: u64,
    /// Images written so far.
    pub frames: u64,
}

impl<W: Write + Seek> RecordingWriter<W> {
    /// Starts a recording on `w`: the MCAP header, every schema and channel.
    ///
    /// # Errors
    /// The writer fails.
    pub fn new(w: W, opts: WriterOptions) -> Result<Self, WriteError> {
        let mcap = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Lz4))
            .chunk_size(Some(1 << 20))
            .profile("")
            .library(concat!("hawkeye-record ", env!("CARGO_PKG_VERSION")))
            .create(w)?;
        let mut rw = RecordingWriter {
            mcap,
            channels: HashMap::new(),
            opts,
            jpeg: Vec::new(),
            packed: Vec::new(),
            messages: 0,
            frames: 0,
        };
        match opts.frames {
            FrameMode::Raw => {
                rw.channel(
                    topic::FRAME_RAW,
                    msgs::RAW_IMAGE_SCHEMA,
                    &msgs::raw_image_schema(),
                )?;
            }
            FrameMode::Jpeg => {
                rw.channel(
                    topic::FRAME_JPEG,
                    msgs::COMPRESSED_IMAGE_SCHEMA,
                    &msgs::compressed_image_schema(),
                )?;
            }
            FrameMode::None => {}
        }
        if opts.frames != FrameMode::None {
            rw.hawkeye_channel::<FrameHeader>(topic::FRAME_HEADER)?;
        }
        rw.hawkeye_channel::<FrameHeader>(topic::META)?;
        rw.hawkeye_channel::<GimbalState>(topic::MCU_STATE)?;
        rw.hawkeye_channel::<ArmorList>(topic::ARMORS)?;
        rw.hawkeye_channel::<AimCommand>(topic::AIM)?;
        rw.hawkeye_channel::<StageStamps>(topic::SENT)?;
        rw.hawkeye_channel::<Truth>(topic::TRUTH)?;
        rw.hawkeye_channel::<AimScore>(topic::SCORE)?;
        rw.channel(
            fox::ANNOTATIONS_TOPIC,
            fox::ANNOTATIONS_SCHEMA,
            &fox::annotations_schema(),
        )?;
        rw.channel(fox::TF_TOPIC, fox::TF_SCHEMA, &fox::tf_schema())?;
        rw.channel(
            fox::CALIBRATION_TOPIC,
            fox::CALIBRATION_SCHEMA,
            &fox::calibration_schema(),
        )?;
        Ok(rw)
    }

    fn channel(&mut self, topic: &'static str, schema: &str, text: &str) -> Result<(), WriteError> {
        let schema_id = self
            .mcap
            .add_schema(schema, msgs::SCHEMA_ENCODING, text.as_bytes())?;
        let id =
            self.mcap
                .add_channel(schema_id, topic, msgs::MESSAGE_ENCODING, &BTreeMap::new())?;
        self.channels.insert(topic, id);
        Ok(())
    }

    fn hawkeye_channel<T: Recorded>(&mut self, topic: &'static str) -> Result<(), WriteError> {
        self.channel(topic, &T::schema_name(), &T::schema_text())
    }

    /// Writes a metadata record.
    ///
    /// # Errors
    /// The writer fails.
    pub fn write_metadata(
        &mut self,
        name: &str,
        values: BTreeMap<String, String>,
    ) -> Result<(), WriteError> {
        self.mcap.write_metadata(&mcap::records::Metadata {
            name: name.to_string(),
            metadata: values,
        })?;
        Ok(())
    }

    /// Writes the configuration in effect ([`msgs::CONFIG_METADATA`]).
    ///
    /// # Errors
    /// The writer fails.
    pub fn write_config(&mut self, toml: &str, source: &str) -> Result<(), WriteError> {
        self.write_metadata(
            msgs::CONFIG_METADATA,
            BTreeMap::from([
                ("toml".to_string(), toml.to_string()),
                ("source".to_string(), source.to_string()),
            ]),
        )
    }

    /// Writes an already encoded message on a topic (nothing if the topic has no channel).
    ///
    /// # Errors
    /// The writer fails.
    pub fn write_encoded(
        &mut self,
        topic: &'static str,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), WriteError> {
        let Some(&channel_id) = self.channels.get(topic) else {
            return Ok(());
        };
        self.mcap.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id,
                sequence,
                log_time,
                publish_time,
            },
            data,
        )?;
        self.messages += 1;
        Ok(())
    }

    /// Writes one hawkeye message on its topic; `log_time` is when it was received,
    /// `publish_time` the time it is about (capture, state instant), CLOCK_MONOTONIC ns.
    ///
    /// # Errors
    /// The writer fails.
    pub fn write<T: Recorded>(
        &mut self,
        topic: &'static str,
        msg: &T,
        log_time: u64,
        publish_time: u64,
    ) -> Result<(), WriteError> {
        let bytes = msgs::encode(msg);
        self.write_encoded(topic, 0, log_time, publish_time, &bytes)
    }

    /// Writes what Foxglove needs once: the camera calibration and the camera's mount on the
    /// gimbal, from the configuration in effect.
    ///
    /// # Errors
    /// The writer fails.
    pub fn write_scene(&mut self, cfg: &hawkeye_shared::Config, t: u64) -> Result<(), WriteError> {
        self.write_encoded(
            fox::CALIBRATION_TOPIC,
            0,
            t,
            t,
            &fox::encode_calibration(cfg, t),
        )?;
        self.write_encoded(
            fox::TF_TOPIC,
            0,
            t,
            t,
            &fox::encode_camera_transform(cfg, t),
        )
    }

    /// Writes a frame: its header on [`topic::FRAME_HEADER`], then the image as the options
    /// say (nothing with [`FrameMode::None`]). Both carry the frame's seq as MCAP sequence.
    ///
    /// # Errors
    /// The writer fails or the JPEG encoder refuses the frame.
    pub fn write_frame(
        &mut self,
        header: &FrameHeader,
        pixels: &[u8],
        log_time: u64,
    ) -> Result<(), WriteError> {
        if self.opts.frames == FrameMode::None {
            return Ok(());
        }
        let seq = header.seq as u32;
        let t = header.stamps.captured_ns;
        self.write_encoded(topic::FRAME_HEADER, seq, log_time, t, &msgs::encode(header))?;
        let image = match self.opts.frames {
            FrameMode::Raw => msgs::encode_raw_image(header, pixels),
            FrameMode::Jpeg => {
                self.encode_jpeg(header, pixels)?;
                msgs::encode_compressed_image(t, &self.jpeg)
            }
            FrameMode::None => unreachable!("returned above"),
        };
        let topic = if self.opts.frames == FrameMode::Raw {
            topic::FRAME_RAW
        } else {
            topic::FRAME_JPEG
        };
        self.write_encoded(topic, seq, log_time, t, &image)?;
        self.frames += 1;
        Ok(())
    }

    /// JPEG of a frame into `self.jpeg`: colour for BGR, the grey mosaic for Bayer and mono.
    fn encode_jpeg(&mut self, header: &FrameHeader, pixels: &[u8]) -> Result<(), WriteError> {
        let err = |reason: String| WriteError::Jpeg {
            seq: header.seq,
            reason,
        };
        let format = PixelFormat::from_u32(header.pixel_format)
            .ok_or_else(|| err(format!("unknown pixel format {}", header.pixel_format)))?;
        let (color, bpp) = if format == PixelFormat::Bgr8 {
            (jpeg_encoder::ColorType::Bgr, 3)
        } else {
            (jpeg_encoder::ColorType::Luma, 1)
        };
        let (w, h, stride) = (
            header.width as usize,
            header.height as usize,
            header.stride as usize,
        );
        let row = w * bpp;
        if w > usize::from(u16::MAX) || h > usize::from(u16::MAX) || stride < row {
            return Err(err(format!("{w}x{h} stride {stride} cannot be encoded")));
        }
        let data: &[u8] = if stride == row {
            pixels
        } else {
            self.packed.clear();
            for r in pixels.chunks(stride).take(h) {
                self.packed.extend_from_slice(&r[..row.min(r.len())]);
            }
            &self.packed
        };
        self.jpeg.clear();
        let enc = jpeg_encoder::Encoder::new(&mut self.jpeg, self.opts.jpeg_quality.clamp(1, 100));
        enc.encode(data, w as u16, h as u16, color)
            .map_err(|e| err(e.to_string()))
    }

    /// Closes the open chunk and flushes the file, so everything written so far survives a
    /// crash.
    ///
    /// # Errors
    /// The writer fails.
    pub fn flush(&mut self) -> Result<(), WriteError> {
        self.mcap.flush()?;
        Ok(())
    }

    /// Writes the summary and footer and returns the underlying writer.
    ///
    /// # Errors
    /// The writer fails.
    pub fn finish(mut self) -> Result<W, WriteError> {
        self.mcap.finish()?;
        Ok(self.mcap.into_inner())
    }
}
