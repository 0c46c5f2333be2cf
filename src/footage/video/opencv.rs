//! The OpenCV side of video footage, run only inside the `beamscope-video` helper:
//! [`OpenCvReader`] decodes a file through OpenCV's FFmpeg backend and [`OpenCvWriter`]
//! encodes one, and [`serve`] answers the requests of [`super::VideoFile`] and
//! [`super::VideoWriter`] over the helper's standard input and output.
//!
//! Linking OpenCV's video I/O pulls in some 240 shared libraries (FFmpeg, GStreamer, GDAL,
//! …) whose symbol resolution took 0.12 s at every start of every command, more than
//! extracting a thousand frames. Only this helper pays it, and only when footage or output
//! is a video file.

use super::wire::{self, Request};
use super::Codec;
use crate::footage::{time_of, FootageError, FootageInfo, Frame, Pixels, Result};
use opencv::core::{Mat, Size, Vec3b, CV_16U, CV_8U};
use opencv::prelude::*;
use opencv::{imgproc, videoio};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn cv_error(path: &Path, what: &str, e: opencv::Error) -> FootageError {
    FootageError::Unsupported {
        path: path.to_path_buf(),
        reason: format!("{what}: {}", e.message),
    }
}

/// A video file decoded by OpenCV.
pub struct OpenCvReader {
    info: FootageInfo,
    capture: videoio::VideoCapture,
    /// The index the decoder will return next without seeking.
    next_index: usize,
    container_rate_hz: Option<f64>,
    scratch: Mat,
}

impl OpenCvReader {
    /// Opens `path` (the client has checked that it is a file).
    pub fn open(path: &Path) -> Result<Self> {
        let capture = videoio::VideoCapture::from_file(path.as_os_str(), videoio::CAP_FFMPEG)
            .map_err(|e| cv_error(path, "OpenCV could not open the video", e))?;
        let opened = capture
            .is_opened()
            .map_err(|e| cv_error(path, "OpenCV could not open the video", e))?;
        if !opened {
            return Err(FootageError::Unsupported {
                path: path.to_path_buf(),
                reason:
                    "not a video OpenCV's FFmpeg backend can decode (corrupt file or unknown codec)"
                        .into(),
            });
        }
        let prop = |id: i32| capture.get(id).unwrap_or(0.0);
        let width = prop(videoio::CAP_PROP_FRAME_WIDTH) as usize;
        let height = prop(videoio::CAP_PROP_FRAME_HEIGHT) as usize;
        let count = prop(videoio::CAP_PROP_FRAME_COUNT);
        let rate = prop(videoio::CAP_PROP_FPS);
        if width == 0 || height == 0 {
            return Err(FootageError::header(
                path,
                "frame size",
                "the container reports no frame size",
            ));
        }
        let mut sources = BTreeMap::new();
        sources.insert("width".into(), "container (OpenCV)".into());
        sources.insert("height".into(), "container (OpenCV)".into());
        sources.insert(
            "frames".into(),
            "container frame count (OpenCV), confirmed by decoding the last frame".into(),
        );
        let container_rate_hz = (rate.is_finite() && rate > 0.0).then_some(rate);
        let mut warnings = Vec::new();
        if let Some(r) = container_rate_hz {
            sources.insert(
                "recording_rate_hz".into(),
                format!(
                    "unknown: the container plays at {r} fps, which is not the recording rate; \
                     give --fps or the manifest's camera.fps"
                ),
            );
        }
        let mut frames = if count.is_finite() && count > 0.0 {
            count.round() as usize
        } else {
            0
        };
        let mut file = OpenCvReader {
            info: FootageInfo {
                format: "video".into(),
                path: path.to_path_buf(),
                width,
                height,
                frames,
                storage_bits: 8,
                effective_bits: 8,
                recording_rate_hz: None,
                shutter_s: None,
                sources,
                warnings: Vec::new(),
            },
            capture,
            next_index: 0,
            container_rate_hz,
            scratch: Mat::default(),
        };
        // Depth: 16-bit grey codecs (FFV1 gray16) come through as CV_16U.
        let first = file.decode(0)?;
        if let Pixels::U16(_) = first.pixels {
            file.info.storage_bits = 16;
            file.info.effective_bits = 16;
        }
        // Containers' frame counts are estimates (from duration × rate for some): confirm the
        // last frame decodes, and walk back when it does not.
        while frames > 1 && file.decode(frames - 1).is_err() {
            frames -= 1;
            if warnings.is_empty() {
                warnings.push(format!(
                    "the container announces {} frames; fewer decode",
                    file.info.frames
                ));
            }
        }
        frames = frames.max(1);
        file.info.frames = frames;
        file.info.warnings = warnings;
        Ok(file)
    }

    /// The rate the container plays at (not the recording rate).
    pub fn container_rate_hz(&self) -> Option<f64> {
        self.container_rate_hz
    }

    /// Positions the decoder and reads frame `index` into `scratch`.
    fn read_into_scratch(&mut self, index: usize) -> opencv::Result<bool> {
        if index != self.next_index {
            self.capture
                .set(videoio::CAP_PROP_POS_FRAMES, index as f64)?;
        }
        if self.capture.read(&mut self.scratch)? && !self.scratch.empty() {
            return Ok(true);
        }
        // Some demuxers cannot seek back to the start of a short stream: reopen and
        // decode forward, which is always exact.
        self.capture =
            videoio::VideoCapture::from_file(self.info.path.as_os_str(), videoio::CAP_FFMPEG)?;
        for _ in 0..index {
            if !self.capture.grab()? {
                return Ok(false);
            }
        }
        Ok(self.capture.read(&mut self.scratch)? && !self.scratch.empty())
    }

    fn decode(&mut self, index: usize) -> Result<Frame> {
        let path = self.info.path.clone();
        let ok = self
            .read_into_scratch(index)
            .map_err(|e| cv_error(&path, "decoding failed", e))?;
        if !ok {
            // The decoder's position is unknown after a failed read.
            self.next_index = usize::MAX;
            return Err(FootageError::BadFrame {
                path,
                index,
                reason: "the decoder returned no image".into(),
            });
        }
        self.next_index = index + 1;
        let grey = if self.scratch.channels() == 1 {
            self.scratch.clone()
        } else {
            let code = if self.scratch.channels() == 4 {
                imgproc::COLOR_BGRA2GRAY
            } else {
                imgproc::COLOR_BGR2GRAY
            };
            let mut g = Mat::default();
            imgproc::cvt_color_def(&self.scratch, &mut g, code)
                .map_err(|e| cv_error(&path, "colour conversion failed", e))?;
            g
        };
        let (width, height) = (grey.cols() as usize, grey.rows() as usize);
        if width != self.info.width || height != self.info.height {
            return Err(FootageError::BadFrame {
                path,
                index,
                reason: format!(
                    "frame is {width}×{height}, the container says {}×{}",
                    self.info.width, self.info.height
                ),
            });
        }
        let grey = if grey.is_continuous() {
            grey
        } else {
            grey.try_clone()
                .map_err(|e| cv_error(&path, "copy failed", e))?
        };
        let (pixels, bit_depth) = match grey.depth() {
            CV_8U => (
                Pixels::U8(
                    grey.data_bytes()
                        .map_err(|e| cv_error(&path, "pixel access failed", e))?
                        .to_vec(),
                ),
                8,
            ),
            CV_16U => (
                Pixels::U16(
                    grey.data_typed::<u16>()
                        .map_err(|e| cv_error(&path, "pixel access failed", e))?
                        .to_vec(),
                ),
                16,
            ),
            d => {
                return Err(FootageError::BadFrame {
                    path,
                    index,
                    reason: format!("unsupported pixel depth (OpenCV depth code {d})"),
                })
            }
        };
        Ok(Frame {
            index,
            time_s: time_of(index, self.info.recording_rate_hz),
            width,
            height,
            bit_depth,
            pixels,
        })
    }
}

impl OpenCvReader {
    pub fn info(&self) -> &FootageInfo {
        &self.info
    }

    pub fn read_frame(&mut self, index: usize) -> Result<Frame> {
        crate::footage::check_index(&self.info, index)?;
        self.decode(index)
    }
}

/// Streams frames into a video file at a chosen playback rate.
pub struct OpenCvWriter {
    writer: videoio::VideoWriter,
    final_path: PathBuf,
    partial_path: PathBuf,
    width: usize,
    height: usize,
    colour: bool,
    frames: usize,
}

impl OpenCvWriter {
    /// `colour` frames are BGR-interleaved bytes; grey frames are one byte per pixel.
    pub fn create(
        path: &Path,
        codec: Codec,
        playback_fps: f64,
        width: usize,
        height: usize,
        colour: bool,
    ) -> Result<Self> {
        let fourcc = match codec {
            Codec::Ffv1 => videoio::VideoWriter::fourcc('F', 'F', 'V', '1'),
            Codec::Mp4v => videoio::VideoWriter::fourcc('m', 'p', '4', 'v'),
        }
        .map_err(|e| cv_error(path, "codec", e))?;
        // OpenCV picks the container from the extension, so the temporary name keeps it.
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().into_owned())
            .unwrap_or_else(|| "mkv".into());
        let stem = path
            .file_stem()
            .map(|e| e.to_string_lossy().into_owned())
            .unwrap_or_default();
        let partial_path = path.with_file_name(format!(".{stem}.partial.{ext}"));
        let writer = videoio::VideoWriter::new_with_backend(
            partial_path.as_os_str(),
            videoio::CAP_FFMPEG,
            fourcc,
            playback_fps,
            Size::new(width as i32, height as i32),
            colour,
        )
        .map_err(|e| cv_error(path, "OpenCV could not create the video", e))?;
        if !writer.is_opened().unwrap_or(false) {
            return Err(FootageError::Unsupported {
                path: path.to_path_buf(),
                reason: "OpenCV's FFmpeg backend cannot write this container/codec".into(),
            });
        }
        Ok(OpenCvWriter {
            writer,
            final_path: path.to_path_buf(),
            partial_path,
            width,
            height,
            colour,
            frames: 0,
        })
    }

    fn check(&self, len: usize) -> Result<()> {
        let want = self.width * self.height * if self.colour { 3 } else { 1 };
        if len != want {
            return Err(FootageError::BadFrame {
                path: self.final_path.clone(),
                index: self.frames,
                reason: format!("{len} bytes given, {want} expected"),
            });
        }
        Ok(())
    }

    /// Writes one frame: grey bytes, or BGR-interleaved bytes for a colour writer.
    pub fn write(&mut self, bytes: &[u8]) -> Result<()> {
        self.check(bytes.len())?;
        let (rows, cols) = (self.height as i32, self.width as i32);
        let res = if self.colour {
            let px: Vec<Vec3b> = bytes
                .chunks_exact(3)
                .map(|c| Vec3b::from([c[0], c[1], c[2]]))
                .collect();
            Mat::new_rows_cols_with_data(rows, cols, &px).and_then(|m| self.writer.write(&m))
        } else {
            Mat::new_rows_cols_with_data(rows, cols, bytes).and_then(|m| self.writer.write(&m))
        };
        res.map_err(|e| cv_error(&self.final_path, "writing a frame failed", e))?;
        self.frames += 1;
        Ok(())
    }

    /// Closes the container and moves it to its final name.
    pub fn finish(mut self) -> Result<usize> {
        self.writer
            .release()
            .map_err(|e| cv_error(&self.final_path, "closing the video failed", e))?;
        std::fs::rename(&self.partial_path, &self.final_path)
            .map_err(|e| FootageError::io(&self.final_path, e))?;
        Ok(self.frames)
    }
}

impl Drop for OpenCvWriter {
    fn drop(&mut self) {
        // An unfinished writer leaves nothing under the final name.
        if self.partial_path.exists() {
            let _ = self.writer.release();
            let _ = std::fs::remove_file(&self.partial_path);
        }
    }
}

/// Answers a reader's requests: the video's metadata, then frames by index.
pub(super) fn serve_read(
    path: &Path,
    input: &mut impl std::io::BufRead,
    out: &mut impl std::io::Write,
) -> std::io::Result<()> {
    let mut reader = match OpenCvReader::open(path) {
        Ok(r) => r,
        Err(e) => {
            wire::send_err(out, &e)?;
            return out.flush();
        }
    };
    let opened = wire::Opened {
        info: reader.info().clone(),
        container_rate_hz: reader.container_rate_hz(),
    };
    wire::send_ok(
        out,
        &serde_json::to_string(&opened).map_err(std::io::Error::other)?,
    )?;
    out.flush()?;
    while let Some(line) = super::next_request(input)? {
        match wire::parse_request(&line) {
            Some(Request::Frame(index)) => match reader.read_frame(index) {
                Ok(f) => {
                    let bytes_per_px = match &f.pixels {
                        Pixels::U8(_) => 1,
                        Pixels::U16(_) => 2,
                    };
                    let fields = format!("{} {} {} {bytes_per_px}", f.width, f.height, f.bit_depth);
                    wire::send_ok(out, &fields)?;
                    match &f.pixels {
                        Pixels::U8(p) => out.write_all(p)?,
                        Pixels::U16(p) => {
                            let b: Vec<u8> = p.iter().flat_map(|v| v.to_le_bytes()).collect();
                            out.write_all(&b)?
                        }
                    }
                }
                Err(e) => wire::send_err(out, &e)?,
            },
            _ => wire::send_err(out, &protocol_error(path, &line))?,
        }
        out.flush()?;
    }
    Ok(())
}

fn protocol_error(path: &Path, line: &str) -> FootageError {
    FootageError::Unsupported {
        path: path.to_path_buf(),
        reason: format!("the video helper got a request it does not know: {line:?}"),
    }
}

/// Answers a writer's requests: frames to encode, then `finish`. Input ending before
/// `finish` abandons the video, leaving nothing under its name.
pub(super) fn serve_write(
    path: &Path,
    (codec, fps, width, height, colour): (Codec, f64, usize, usize, bool),
    input: &mut impl std::io::BufRead,
    out: &mut impl std::io::Write,
) -> std::io::Result<()> {
    let mut writer = match OpenCvWriter::create(path, codec, fps, width, height, colour) {
        Ok(w) => w,
        Err(e) => {
            wire::send_err(out, &e)?;
            return out.flush();
        }
    };
    wire::send_ok(out, "")?;
    out.flush()?;
    let mut bytes = Vec::new();
    while let Some(line) = super::next_request(input)? {
        match wire::parse_request(&line) {
            Some(Request::Frame(len)) => {
                bytes.resize(len, 0);
                input.read_exact(&mut bytes)?;
                match writer.write(&bytes) {
                    Ok(()) => wire::send_ok(out, "")?,
                    Err(e) => wire::send_err(out, &e)?,
                }
            }
            Some(Request::Finish) => {
                match writer.finish() {
                    Ok(n) => wire::send_ok(out, &n.to_string())?,
                    Err(e) => wire::send_err(out, &e)?,
                }
                return out.flush();
            }
            None => wire::send_err(out, &protocol_error(path, &line))?,
        }
        out.flush()?;
    }
    Ok(())
}
