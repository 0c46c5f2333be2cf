//! The OpenCV side of video footage, run only inside the `beamscope-video` helper:
//! [`OpenCvReader`] decodes a file through OpenCV's FFmpeg backend and [`OpenCvWriter`]
//! encodes one, and [`serve`] answers the requests of [`super::VideoFile`] and
//! [`super::VideoWriter`] over the helper's standard input and output.
//!
//! Linking OpenCV's video I/O pulls in some 240 shared libraries (FFmpeg, GStreamer, GDAL,
//! …) whose symbol resolution took 0.12 s at every start of every command, more than
//! extracting a thousand frames. Only this helper pays it, and only when footage or output
//! is a video file; and where the stream has an 8-bit luma plane, not even then for reading
//! in order (`luma_reader.rs`, decision 0026).

use super::ring::HelperRing;
use super::serve::{self, DecoderStats, GreyView};
use super::wire::{self, Request};
use super::{Codec, STEP_FORWARD_FRAMES};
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
    /// The first index that did not decode, once decoding has stopped.
    end: Option<usize>,
    container_rate_hz: Option<f64>,
    /// Frame 0, decoded at opening, until it is asked for (a second decode would reopen).
    first: Option<Frame>,
    /// What the decoder has done: seeks, frames decoded (or stepped over), reopens.
    pub stats: DecoderStats,
}

fn open_capture(path: &Path) -> opencv::Result<videoio::VideoCapture> {
    videoio::VideoCapture::from_file(path.as_os_str(), videoio::CAP_FFMPEG)
}

impl OpenCvReader {
    /// Opens `path` (the client has checked that it is a file). Only the first frame is
    /// decoded: a container's frame count is an estimate, and confirming it would cost a
    /// seek to the end (minutes in a long file without a seek index, forever in a file whose
    /// duration lies); the stream's true end is where decoding stops.
    pub fn open(path: &Path) -> Result<Self> {
        let capture =
            open_capture(path).map_err(|e| cv_error(path, "OpenCV could not open the video", e))?;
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
        crate::footage::check_frame_size(path, "frame size", width, height)?;
        let mut sources = BTreeMap::new();
        sources.insert("width".into(), "container (OpenCV)".into());
        sources.insert("height".into(), "container (OpenCV)".into());
        let frames = if (1.0..1e12).contains(&count) {
            sources.insert(
                "frames".into(),
                "the container's estimate (OpenCV); the stream ends where decoding stops".into(),
            );
            count.round() as usize
        } else {
            sources.insert(
                "frames".into(),
                "unknown: the container gives no count; the stream ends where decoding stops"
                    .into(),
            );
            1
        };
        let container_rate_hz = (rate.is_finite() && rate > 0.0).then_some(rate);
        if let Some(r) = container_rate_hz {
            sources.insert(
                "recording_rate_hz".into(),
                format!(
                    "unknown: the container plays at {r} fps, which is not the recording rate; \
                     give --fps or the manifest's camera.fps"
                ),
            );
        }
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
            end: None,
            container_rate_hz,
            first: None,
            stats: DecoderStats::default(),
        };
        file.info.sources.insert(
            "grey".into(),
            "OpenCV's BGR (or grey) picture, made grey".into(),
        );
        // Depth: 16-bit grey codecs (FFV1 gray16) come through as CV_16U.
        let first = file.decode(0).map_err(|e| match e {
            FootageError::EndOfStream { .. } => FootageError::Unsupported {
                path: path.to_path_buf(),
                reason: "not one frame of the video decodes".into(),
            },
            e => e,
        })?;
        if let Pixels::U16(_) = first.pixels {
            file.info.storage_bits = 16;
            file.info.effective_bits = 16;
        }
        file.first = Some(first);
        Ok(file)
    }

    /// The rate the container plays at (not the recording rate).
    pub fn container_rate_hz(&self) -> Option<f64> {
        self.container_rate_hz
    }

    fn reopen(&mut self) -> opencv::Result<()> {
        self.capture = open_capture(&self.info.path)?;
        self.next_index = 0;
        self.stats.reopens += 1;
        Ok(())
    }

    /// Steps the decoder forward to `index` without decoding images; false where the
    /// stream ends first (the end is then known).
    fn step_to(&mut self, index: usize) -> opencv::Result<bool> {
        while self.next_index < index {
            if !self.capture.grab()? {
                self.end = Some(self.next_index);
                return Ok(false);
            }
            self.next_index += 1;
            self.stats.decoded += 1;
        }
        Ok(true)
    }

    /// Positions the decoder and reads frame `index` into `image`: in order where it can,
    /// stepping forward over a few frames, reopening for an early frame, and seeking only
    /// for a distant one. False where the stream ends before `index`.
    fn read_into(&mut self, index: usize, image: &mut Mat) -> opencv::Result<bool> {
        let ahead = index.checked_sub(self.next_index);
        let sought = match ahead {
            Some(n) if n <= STEP_FORWARD_FRAMES => false,
            None if index <= STEP_FORWARD_FRAMES => {
                self.reopen()?;
                false
            }
            _ => {
                self.stats.seeks += 1;
                self.capture
                    .set(videoio::CAP_PROP_POS_FRAMES, index as f64)?;
                self.next_index = index;
                true
            }
        };
        if self.step_to(index)? && self.read_next(image)? {
            return Ok(true);
        }
        if !sought {
            return Ok(false);
        }
        // A seek that lands nowhere (some demuxers cannot seek in a short stream): decode
        // forward from the start, which is always exact.
        self.end = None;
        self.reopen()?;
        Ok(self.step_to(index)? && self.read_next(image)?)
    }

    /// Decodes the frame at `next_index` into `image`.
    fn read_next(&mut self, image: &mut Mat) -> opencv::Result<bool> {
        let ok = self.capture.read(image)? && !image.empty();
        if ok {
            self.next_index += 1;
            self.stats.decoded += 1;
        } else {
            self.end = Some(self.next_index);
        }
        Ok(ok)
    }

    /// Decodes frame `index` into `image` as OpenCV gives it (BGR, BGRA or grey).
    fn decode_image(&mut self, index: usize, image: &mut Mat) -> Result<()> {
        let ok = self.end.is_none_or(|e| index < e)
            && self
                .read_into(index, image)
                .map_err(|e| cv_error(&self.info.path, "decoding failed", e))?;
        if !ok {
            return Err(FootageError::EndOfStream {
                path: self.info.path.clone(),
                index: self.end.unwrap_or(index),
                announced: self.info.frames,
            });
        }
        Ok(())
    }

    fn decode(&mut self, index: usize) -> Result<Frame> {
        let mut image = Mat::default();
        self.decode_image(index, &mut image)?;
        let (width, height) = (self.info.width, self.info.height);
        let mut grey = Mat::default();
        to_grey(&self.info.path, index, (width, height), &image, &mut grey)?;
        let (view, bit_depth) = grey_view(&self.info.path, index, &grey)?;
        let pixels = match view {
            GreyView::U8(p) => Pixels::U8(p.to_vec()),
            GreyView::U16(p) => Pixels::U16(p.to_vec()),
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

/// `image` in grey, into `grey` (reused from frame to frame: a fresh megabyte for every
/// frame cost page faults that showed in extraction's profile), checked against the
/// container's frame size.
fn to_grey(
    path: &Path,
    index: usize,
    (width, height): (usize, usize),
    image: &Mat,
    grey: &mut Mat,
) -> Result<()> {
    if image.channels() == 1 {
        image
            .copy_to(grey)
            .map_err(|e| cv_error(path, "copy failed", e))?;
    } else {
        let code = if image.channels() == 4 {
            imgproc::COLOR_BGRA2GRAY
        } else {
            imgproc::COLOR_BGR2GRAY
        };
        imgproc::cvt_color_def(image, grey, code)
            .map_err(|e| cv_error(path, "colour conversion failed", e))?;
    }
    let (w, h) = (grey.cols() as usize, grey.rows() as usize);
    if (w, h) != (width, height) {
        return Err(FootageError::BadFrame {
            path: path.to_path_buf(),
            index,
            reason: format!("frame is {w}×{h}, the container says {width}×{height}"),
        });
    }
    if !grey.is_continuous() {
        *grey = grey
            .try_clone()
            .map_err(|e| cv_error(path, "copy failed", e))?;
    }
    Ok(())
}

/// The pixels of a grey image, and their bit depth.
fn grey_view<'m>(path: &Path, index: usize, grey: &'m Mat) -> Result<(GreyView<'m>, u32)> {
    let access = |e| cv_error(path, "pixel access failed", e);
    match grey.depth() {
        CV_8U => Ok((GreyView::U8(grey.data_bytes().map_err(access)?), 8)),
        CV_16U => Ok((GreyView::U16(grey.data_typed::<u16>().map_err(access)?), 16)),
        d => Err(FootageError::BadFrame {
            path: path.to_path_buf(),
            index,
            reason: format!("unsupported pixel depth (OpenCV depth code {d})"),
        }),
    }
}

impl OpenCvReader {
    pub fn info(&self) -> &FootageInfo {
        &self.info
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
            Codec::H264 => videoio::VideoWriter::fourcc('a', 'v', 'c', '1'),
            Codec::Vp9 => videoio::VideoWriter::fourcc('V', 'P', '9', '0'),
            Codec::Mjpeg => videoio::VideoWriter::fourcc('M', 'J', 'P', 'G'),
        }
        .map_err(|e| cv_error(path, "codec", e))?;
        let partial_path = super::partial_path(path, std::process::id());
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

    /// Closes the container, checks what was written, and moves it to its final name.
    /// OpenCV reports no failed write (a full disk leaves a file without its index that it
    /// calls written), so the file is opened again: it must announce every frame written
    /// and its last frame must decode.
    pub fn finish(mut self) -> Result<usize> {
        self.writer
            .release()
            .map_err(|e| cv_error(&self.final_path, "closing the video failed", e))?;
        self.check_written()?;
        std::fs::rename(&self.partial_path, &self.final_path)
            .map_err(|e| FootageError::io(&self.final_path, e))?;
        Ok(self.frames)
    }

    fn check_written(&self) -> Result<()> {
        let incomplete = |why: String| {
            FootageError::Unsupported {
            path: self.final_path.clone(),
            reason: format!(
                "the video written does not read back ({why}): the disk may be full; nothing was kept under this name"
            ),
        }
        };
        if self.frames == 0 {
            return Ok(());
        }
        let mut capture = open_capture(&self.partial_path)
            .ok()
            .filter(|c| c.is_opened().unwrap_or(false))
            .ok_or_else(|| incomplete("it does not open".into()))?;
        let count = capture.get(videoio::CAP_PROP_FRAME_COUNT).unwrap_or(0.0);
        if count.round() as usize != self.frames {
            return Err(incomplete(format!(
                "it announces {count} frames of the {} written",
                self.frames
            )));
        }
        let mut m = Mat::default();
        let last = self.frames - 1;
        let decoded = capture
            .set(videoio::CAP_PROP_POS_FRAMES, last as f64)
            .and_then(|_| capture.read(&mut m))
            .unwrap_or(false);
        if !decoded || m.empty() {
            return Err(incomplete(format!(
                "its last frame, {last}, does not decode"
            )));
        }
        Ok(())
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

/// Decodes every frame of `path` with a plain `read()` loop, as a program using OpenCV
/// alone would: (frames, seconds). The benchmark's measure of what the decoder can do.
pub fn decode_rate(path: &Path) -> Result<(usize, f64)> {
    let started = std::time::Instant::now();
    let mut capture =
        open_capture(path).map_err(|e| cv_error(path, "OpenCV could not open the video", e))?;
    let mut m = Mat::default();
    let mut frames = 0;
    while capture
        .read(&mut m)
        .map_err(|e| cv_error(path, "decoding failed", e))?
        && !m.empty()
    {
        frames += 1;
    }
    Ok((frames, started.elapsed().as_secs_f64()))
}

/// Answers a reader's requests: the video's metadata, then frames by index.
pub(super) fn serve_read<R: std::io::Read>(
    path: &Path,
    input: &mut std::io::BufReader<R>,
    out: &mut (impl std::io::Write + Send),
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
    // the counts are left however the client went (it may close its end mid-answer)
    let served = answer_reads(path, &mut reader, input, out);
    serve::write_stats(path, reader.stats);
    served
}

/// A frame as the decoding thread hands it to the replying one.
enum Decoded {
    /// Frame `index` as the decoder gave it (BGR, BGRA or grey), to be turned grey on the
    /// replying thread.
    Image { index: usize, image: Mat },
    /// A frame already grey (frame 0, decoded at opening).
    Grey(Frame),
}

/// Answers frame requests until input ends ([`serve::answer_reads`]): OpenCV decodes on
/// this thread, and the replying thread turns each image grey.
fn answer_reads<R: std::io::Read>(
    path: &Path,
    reader: &mut OpenCvReader,
    input: &mut std::io::BufReader<R>,
    out: &mut (impl std::io::Write + Send),
) -> std::io::Result<()> {
    let size = (reader.info.width, reader.info.height);
    // images handed back by the replying thread, to be decoded into again
    let (recycle, recycled) = std::sync::mpsc::channel::<Mat>();
    let decode = |index: usize| match reader.first.take() {
        Some(f) if index == 0 => Ok(Decoded::Grey(f)),
        _ => {
            let mut image = recycled.try_recv().unwrap_or_default();
            reader
                .decode_image(index, &mut image)
                .map(|()| Decoded::Image { index, image })
        }
    };
    let mut grey = Mat::default();
    let send = move |frame: Decoded, out: &mut _, ring: Option<&mut HelperRing>| match frame {
        Decoded::Image { index, image } => {
            match to_grey(path, index, size, &image, &mut grey)
                .and_then(|()| grey_view(path, index, &grey))
            {
                Ok((view, bit_depth)) => serve::send_frame(out, size, bit_depth, view, ring)?,
                Err(e) => wire::send_err(out, &e)?,
            }
            let _ = recycle.send(image);
            Ok(())
        }
        Decoded::Grey(f) => {
            let view = GreyView::from(&f.pixels);
            serve::send_frame(out, (f.width, f.height), f.bit_depth, view, ring)
        }
    };
    let (served, ring_frames) = serve::answer_reads(path, input, out, decode, send);
    reader.stats.ring_frames = ring_frames;
    served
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
            _ => wire::send_err(out, &serve::protocol_error(path, &line))?,
        }
        out.flush()?;
    }
    Ok(())
}
