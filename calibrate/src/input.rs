//! Views to calibrate from: the images of a folder (PNG, JPEG, BMP, by extension, in name
//! order) or every `step`-th frame of a video file (OpenCV's FFmpeg backend). Both are turned
//! grey.

use crate::board::GrayImage;
use crate::View;
use opencv::core::Mat;
use opencv::prelude::*;
use opencv::{imgproc, videoio};
use std::path::{Path, PathBuf};

/// Views that could not be read.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// The folder cannot be listed.
    #[error("reading the folder {path}: {source}")]
    Folder {
        /// The folder.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The folder has no image files.
    #[error("{path} holds no .png, .jpg, .jpeg or .bmp files")]
    NoImages {
        /// The folder.
        path: PathBuf,
    },
    /// An image cannot be decoded.
    #[error("decoding {path}: {source}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// Why.
        source: image::ImageError,
    },
    /// The video cannot be opened.
    #[error("cannot open the video {path} (missing, or a container or codec OpenCV's FFmpeg backend does not read)")]
    VideoOpen {
        /// The file.
        path: PathBuf,
    },
    /// The video has no frames.
    #[error("the video {path} has no frames")]
    NoFrames {
        /// The file.
        path: PathBuf,
    },
    /// OpenCV failed.
    #[error("opencv: {0}")]
    OpenCv(#[from] opencv::Error),
}

const EXTENSIONS: [&str; 4] = ["png", "jpg", "jpeg", "bmp"];

/// The images in `dir` (not its subfolders), grey, named by file name, in name order.
pub fn images_in(dir: &Path) -> Result<Vec<View>, InputError> {
    let folder = |source| InputError::Folder {
        path: dir.to_path_buf(),
        source,
    };
    let mut paths = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(folder)? {
        let path = entry.map_err(folder)?.path();
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        if path.is_file() && ext.is_some_and(|e| EXTENSIONS.contains(&e.as_str())) {
            paths.push(path);
        }
    }
    if paths.is_empty() {
        return Err(InputError::NoImages {
            path: dir.to_path_buf(),
        });
    }
    paths.sort();
    paths
        .into_iter()
        .map(|path| {
            let img = image::open(&path)
                .map_err(|source| InputError::Decode {
                    path: path.clone(),
                    source,
                })?
                .to_luma8();
            let name = path
                .file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
            Ok(View {
                name,
                image: GrayImage {
                    width: img.width(),
                    height: img.height(),
                    data: img.into_raw(),
                },
            })
        })
        .collect()
}

/// Every `step`-th frame of the video at `path` (the first included), grey, named
/// `frame-<index>`.
pub fn video_frames(path: &Path, step: usize) -> Result<Vec<View>, InputError> {
    let step = step.max(1);
    let open = || InputError::VideoOpen {
        path: path.to_path_buf(),
    };
    let mut cap =
        videoio::VideoCapture::from_file(path.to_str().ok_or_else(open)?, videoio::CAP_ANY)
            .map_err(|_| open())?;
    if !cap.is_opened()? {
        return Err(open());
    }
    let mut frame = Mat::default();
    let mut gray = Mat::default();
    let mut views = Vec::new();
    let mut index = 0usize;
    let mut next = 0usize;
    while cap.read(&mut frame)? {
        if frame.empty() {
            break;
        }
        if index == next {
            next += step;
            if frame.channels() == 1 {
                gray = frame.try_clone()?;
            } else {
                imgproc::cvt_color(&frame, &mut gray, imgproc::COLOR_BGR2GRAY, 0)?;
            }
            if !gray.is_continuous() {
                gray = gray.try_clone()?;
            }
            views.push(View {
                name: format!("frame-{index:06}"),
                image: GrayImage {
                    width: gray.cols() as u32,
                    height: gray.rows() as u32,
                    data: gray.data_bytes()?.to_vec(),
                },
            });
        }
        index += 1;
    }
    if views.is_empty() {
        return Err(InputError::NoFrames {
            path: path.to_path_buf(),
        });
    }
    Ok(views)
}
