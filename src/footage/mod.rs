//! Footage in and out: every camera format behind one streaming interface.
//!
//! A [`FrameSource`] yields grey [`Frame`]s one at a time, by index (random access where the
//! format allows), with the recording rate and bit depths taken from the camera's own
//! header. Nothing here knows about beams. Formats: Photron MRAW with CIH/CIHX headers
//! ([`photron`]), Phantom CINE ([`cine`]), TIFF/PNG sequences ([`sequence`]), and ordinary video files through
//! OpenCV ([`video`]).
//!
//! Files are memory-mapped or read one frame at a time: footage is never loaded whole.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub mod cine;
pub mod packed;
pub mod photron;
pub mod sequence;
pub mod video;

#[derive(Debug, thiserror::Error)]
pub enum FootageError {
    /// The I/O error is said in the message, not chained as a source, so that it is not
    /// printed twice.
    #[error("{path}: {}", crate::io::plain(error))]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{path}: header field {field}: {reason}")]
    Header {
        path: PathBuf,
        field: String,
        reason: String,
    },
    #[error("{path}: {reason}")]
    Unsupported { path: PathBuf, reason: String },
    #[error("{path}: no {expected} beside it (looked for {candidates})")]
    MissingPartner {
        path: PathBuf,
        expected: &'static str,
        candidates: String,
    },
    #[error("{path}: frame {index} requested, the footage has {frames} frames")]
    OutOfRange {
        path: PathBuf,
        index: usize,
        frames: usize,
    },
    /// Decoding stopped at frame `index` of a stream whose length was an estimate: frames
    /// before it are whole, and the stream ends there.
    #[error("{path}: the stream ends after {index} frames (the container announced {announced})")]
    EndOfStream {
        path: PathBuf,
        index: usize,
        announced: usize,
    },
    #[error("{path}: frame {index}: {reason}")]
    BadFrame {
        path: PathBuf,
        index: usize,
        reason: String,
    },
}

impl FootageError {
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        FootageError::Io {
            path: path.to_path_buf(),
            error: source,
        }
    }
    pub fn header(path: &Path, field: &str, reason: impl Into<String>) -> Self {
        FootageError::Header {
            path: path.to_path_buf(),
            field: field.to_string(),
            reason: reason.into(),
        }
    }
}

pub type Result<T> = std::result::Result<T, FootageError>;

/// The ranges a rate, a time or a scale must lie in wherever it enters (a header, the
/// command line, a manifest): wide enough for every camera and set-up, narrow enough that
/// a typo or a corrupt field cannot give NaN, negative or 300-digit times.
pub mod plausible {
    /// A frame every 1000 s to 10⁸ frames/s (the fastest cameras reach 10⁷).
    pub const RATE_HZ: (f64, f64) = (1e-3, 1e8);
    /// 1 ns to 1000 s.
    pub const SHUTTER_S: (f64, f64) = (1e-9, 1e3);
    pub const MM_PER_PX: (f64, f64) = (1e-6, 1e3);
    pub const LENGTH_MM: (f64, f64) = (1e-3, 1e5);

    /// `value` where it lies in `range`, else what is wrong with it.
    pub fn check(name: &str, unit: &str, value: f64, (lo, hi): (f64, f64)) -> Result<f64, String> {
        if value.is_finite() && (lo..=hi).contains(&value) {
            Ok(value)
        } else {
            Err(format!(
                "{name} {} {unit} must lie between {lo:e} and {hi:e} {unit}",
                shown(value)
            ))
        }
    }

    /// A number as a reader takes it in: in exponent form where plain digits would run
    /// long (a corrupt 1e-300 printed whole is 300 digits).
    pub fn shown(v: f64) -> String {
        if v == 0.0 || !v.is_finite() || (1e-4..1e7).contains(&v.abs()) {
            format!("{v}")
        } else {
            format!("{v:e}")
        }
    }

    /// A header's rate and shutter, each dropped with a warning where it is implausible
    /// (a rate given by the user then decides).
    pub fn header_timing(
        rate_hz: Option<f64>,
        shutter_s: Option<f64>,
        warnings: &mut Vec<String>,
    ) -> (Option<f64>, Option<f64>) {
        let mut keep = |v: Option<f64>, name: &str, unit: &str, range| {
            v.and_then(|v| match check(name, unit, v, range) {
                Ok(v) => Some(v),
                Err(e) => {
                    warnings.push(format!("ignored: the header's {e}"));
                    None
                }
            })
        };
        (
            keep(rate_hz, "recording rate", "frames/s", RATE_HZ),
            keep(shutter_s, "shutter", "s", SHUTTER_S),
        )
    }
}

/// The most pixels a frame may have: 4096 × 4096. High-speed sensors are well below it (the
/// Phantom Flex4K's 4096 × 2304 is among the largest), and a header that claims more is
/// refused before anything the size of a frame is allocated or mapped.
pub const MAX_FRAME_PIXELS: usize = 1 << 24;

/// Refuses a frame size of no pixels, or more than [`MAX_FRAME_PIXELS`].
pub(crate) fn check_frame_size(
    path: &Path,
    field: &str,
    width: usize,
    height: usize,
) -> Result<()> {
    match width.checked_mul(height) {
        Some(n) if n > 0 && n <= MAX_FRAME_PIXELS => Ok(()),
        _ => Err(FootageError::header(
            path,
            field,
            format!(
                "implausible frame size {width}x{height}: beamscope reads frames of 1 to {} Mpx",
                MAX_FRAME_PIXELS >> 20
            ),
        )),
    }
}

/// Pixels of one grey frame, row-major, top row first.
#[derive(Debug, Clone, PartialEq)]
pub enum Pixels {
    U8(Vec<u8>),
    U16(Vec<u16>),
}

impl Pixels {
    pub fn bytes_per_px(&self) -> usize {
        match self {
            Pixels::U8(_) => 1,
            Pixels::U16(_) => 2,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub index: usize,
    /// Exposure centre in seconds from the first frame, where the recording rate is known.
    pub time_s: Option<f64>,
    pub width: usize,
    pub height: usize,
    /// Significant bits per pixel (8, 10, 12, 16).
    pub bit_depth: u32,
    pub pixels: Pixels,
}

impl Frame {
    pub fn get(&self, row: usize, col: usize) -> u32 {
        let i = row * self.width + col;
        match &self.pixels {
            Pixels::U8(p) => p[i] as u32,
            Pixels::U16(p) => p[i] as u32,
        }
    }

    /// Pixels scaled to [0, 1] by the bit depth.
    pub fn to_unit_f32(&self) -> Vec<f32> {
        let scale = unit_scale(self.bit_depth);
        match &self.pixels {
            Pixels::U8(p) => p.iter().map(|&v| v as f32 * scale).collect(),
            Pixels::U16(p) => p.iter().map(|&v| v as f32 * scale).collect(),
        }
    }
}

/// The factor taking `bit_depth`-bit pixel values to [0, 1].
pub fn unit_scale(bit_depth: u32) -> f32 {
    1.0 / ((1u64 << bit_depth.clamp(1, 32)) - 1) as f32
}

/// Where a metadata value came from.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FootageInfo {
    pub format: String,
    #[serde(with = "crate::io::lossless_path")]
    pub path: PathBuf,
    pub width: usize,
    pub height: usize,
    pub frames: usize,
    /// Bits per stored pixel (8, 10, 12, 16).
    pub storage_bits: u32,
    /// Significant bits.
    pub effective_bits: u32,
    pub recording_rate_hz: Option<f64>,
    pub shutter_s: Option<f64>,
    /// Field name → where its value was read (header key, file size, …).
    pub sources: BTreeMap<String, String>,
    pub warnings: Vec<String>,
}

/// A stream of frames.
pub trait FrameSource: Send {
    fn info(&self) -> &FootageInfo;
    fn read_frame(&mut self, index: usize) -> Result<Frame>;
    /// Reads at least rows `rows` of frame `index` into `into`, reusing its buffers. Rows
    /// outside the range may keep another frame's pixels: callers read only what they
    /// asked for. Formats that cannot read part of a frame read all of it.
    fn read_rows_into(
        &mut self,
        index: usize,
        rows: std::ops::Range<usize>,
        into: &mut Frame,
    ) -> Result<()> {
        let _ = rows;
        *into = self.read_frame(index)?;
        Ok(())
    }
    /// Each frame's number in the recording, counted from the first, where the footage
    /// lacks some of the recording's frames (an image sequence whose numbering has gaps);
    /// `None` where frame `i` is the recording's `i`-th, as in every other format. Times
    /// follow these numbers, so a missing image does not shift every later time.
    fn recorded_numbers(&self) -> Option<Vec<u64>> {
        None
    }
    /// Whether reads out of order cost a seek (video files): such footage is read once, in
    /// order, by one reader, and random access is kept for the rare single frame.
    fn sequential(&self) -> bool {
        false
    }
    /// Whether `info().frames` is only the container's estimate: the stream then ends where
    /// decoding stops ([`FootageError::EndOfStream`]), before or after it.
    fn frame_count_is_estimate(&self) -> bool {
        false
    }
    /// Overrides (or supplies) the recording rate; returns a note when it contradicts the header.
    fn set_recording_rate(&mut self, fps: f64) -> Option<String>;
    /// Frames `frames` mapped from the file, for formats whose stored frames are grey
    /// pixels the tracker reads in place ([`MappedLayout`]), as they lie on disk (None for
    /// every other format).
    fn map_frames(&self, frames: std::ops::Range<usize>) -> Option<Result<MappedFrames>> {
        let _ = frames;
        None
    }
}

/// A window of consecutive frames mapped from their file and read in place: nothing is
/// copied or converted. Frames are 8-bit pixels, 16-bit little-endian pixels with their
/// significant bits at the bottom, 12-bit pixels packed two to three bytes or Phantom's
/// packed 10-bit codes, top row first or (`bottom_up`) last, as they lie on disk. Dropping the window
/// unmaps it, so a reader that maps a few dozen frames at a time keeps its resident set at
/// that window, whatever the file's size.
pub struct MappedFrames {
    map: memmap2::Mmap,
    frames: std::ops::Range<usize>,
    frame_bytes: usize,
    pub width: usize,
    pub height: usize,
    pub bit_depth: u32,
    /// Bits the significant ones sit above the bottom of each 16-bit word (Photron's
    /// `side = Higher`): the values read are 2^shift times the pixels'.
    pub value_shift: u32,
    pub layout: MappedLayout,
    /// Each frame's first byte within the map, where frames are not evenly spaced (CINE
    /// puts a header before each image); None where frame k starts at k · frame bytes.
    starts: Option<Vec<usize>>,
    /// Rows stored bottom row first (Phantom's unpacked images).
    pub bottom_up: bool,
}

/// How mapped frames store their pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MappedLayout {
    U8,
    /// Little-endian, the significant bits at the bottom.
    U16,
    /// 12-bit pixels two to three bytes, the first pixel's high bits first (Photron).
    Packed12,
    /// 10-bit codes four to five bytes, big-endian bit order, to be read through Phantom's
    /// 10→12-bit table ([`cine::p10_table`]).
    Packed10,
}

impl MappedLayout {
    fn frame_bytes(self, pixels: usize) -> usize {
        match self {
            MappedLayout::U8 => pixels,
            MappedLayout::U16 => 2 * pixels,
            MappedLayout::Packed12 => pixels * 3 / 2,
            MappedLayout::Packed10 => pixels * 5 / 4,
        }
    }
}

/// Mapped frames' pixels, as their type.
pub enum MappedPixels<'a> {
    U8(&'a [u8]),
    U16(&'a [u16]),
    /// The packed bytes (see [`MappedLayout::Packed12`]).
    Packed12(&'a [u8]),
    /// The packed bytes (see [`MappedLayout::Packed10`]).
    Packed10(&'a [u8]),
}

impl MappedFrames {
    /// Maps `frames` of a file whose frame k starts at byte `first_byte + k·w·h·bytes`.
    pub(crate) fn map(
        file: &std::fs::File,
        path: &Path,
        first_byte: u64,
        frames: std::ops::Range<usize>,
        (width, height, bit_depth): (usize, usize, u32),
        layout: MappedLayout,
    ) -> Result<Self> {
        let frame_bytes = layout.frame_bytes(width * height);
        let len = frame_bytes * frames.len();
        let first_byte = first_byte + (frames.start * frame_bytes) as u64;
        Self::mapped(
            file,
            path,
            (first_byte, len),
            frames,
            None,
            (width, height, bit_depth),
            layout,
        )
    }

    /// Maps the `len` bytes from `first_byte` of a file in which frame `frames.start + k`
    /// starts `starts[k]` bytes into that span (each checked to lie within it).
    pub(crate) fn map_span(
        file: &std::fs::File,
        path: &Path,
        span: (u64, usize),
        frames: std::ops::Range<usize>,
        starts: Vec<usize>,
        dims: (usize, usize, u32),
        layout: MappedLayout,
    ) -> Result<Self> {
        let frame_bytes = layout.frame_bytes(dims.0 * dims.1);
        let len = span.1;
        if starts.len() != frames.len() || starts.iter().any(|&s| s + frame_bytes > len) {
            return Err(FootageError::header(
                path,
                "image offsets",
                format!("frames {frames:?} do not lie within the {len} bytes mapped for them"),
            ));
        }
        Self::mapped(file, path, span, frames, Some(starts), dims, layout)
    }

    fn mapped(
        file: &std::fs::File,
        path: &Path,
        (first_byte, len): (u64, usize),
        frames: std::ops::Range<usize>,
        starts: Option<Vec<usize>>,
        (width, height, bit_depth): (usize, usize, u32),
        layout: MappedLayout,
    ) -> Result<Self> {
        // SAFETY: the map is read-only; as with any mapped file, another process
        // truncating it while we read would fault, which footage files are not subject to.
        let map = unsafe {
            memmap2::MmapOptions::new()
                .offset(first_byte)
                .len(len)
                .map(file)
        }
        .map_err(|e| FootageError::io(path, e))?;
        Ok(MappedFrames {
            map,
            frames,
            frame_bytes: layout.frame_bytes(width * height),
            width,
            height,
            bit_depth,
            value_shift: 0,
            layout,
            starts,
            bottom_up: false,
        })
    }

    /// The same frames, stored bottom row first.
    pub(crate) fn stored_bottom_up(mut self) -> Self {
        self.bottom_up = true;
        self
    }

    /// The same frames, their significant bits `shift` above the bottom of each word.
    pub(crate) fn with_value_shift(mut self, shift: u32) -> Self {
        self.value_shift = shift;
        self
    }

    pub fn frames(&self) -> std::ops::Range<usize> {
        self.frames.clone()
    }

    /// Frame `index`'s bytes as they lie on disk (None outside the window).
    pub fn bytes(&self, index: usize) -> Option<&[u8]> {
        if !self.frames.contains(&index) {
            return None;
        }
        let k = index - self.frames.start;
        let at = match &self.starts {
            Some(s) => s[k],
            None => k * self.frame_bytes,
        };
        self.map.get(at..at + self.frame_bytes)
    }

    /// Frame `index`'s pixels, row-major, top row first (None outside the window, or for
    /// 16-bit pixels on a big-endian machine or at an odd address, which maps never give).
    pub fn pixels(&self, index: usize) -> Option<MappedPixels<'_>> {
        let bytes = self.bytes(index)?;
        match self.layout {
            MappedLayout::U8 => Some(MappedPixels::U8(bytes)),
            MappedLayout::Packed12 => Some(MappedPixels::Packed12(bytes)),
            MappedLayout::Packed10 => Some(MappedPixels::Packed10(bytes)),
            MappedLayout::U16 if cfg!(target_endian = "little") => {
                // SAFETY: every bit pattern is a valid u16; align_to puts any unaligned
                // head in `head`, which is then refused
                let (head, px, tail) = unsafe { bytes.align_to::<u16>() };
                (head.is_empty() && tail.is_empty()).then_some(MappedPixels::U16(px))
            }
            _ => None,
        }
    }
}

pub(crate) fn time_of(index: usize, rate: Option<f64>) -> Option<f64> {
    rate.map(|r| index as f64 / r)
}

pub(crate) fn check_index(info: &FootageInfo, index: usize) -> Result<()> {
    if index >= info.frames {
        return Err(FootageError::OutOfRange {
            path: info.path.clone(),
            index,
            frames: info.frames,
        });
    }
    Ok(())
}

pub(crate) fn apply_rate(info: &mut FootageInfo, fps: f64) -> Option<String> {
    let note = match info.recording_rate_hz {
        Some(r) if ((r - fps) / r).abs() > 1e-6 => Some(format!(
            "recording rate {fps} fps given, the header says {r} fps; using {fps}"
        )),
        _ => None,
    };
    info.recording_rate_hz = Some(fps);
    info.sources.insert(
        "recording_rate_hz".into(),
        "given (--fps or manifest)".into(),
    );
    if let Some(n) = &note {
        info.warnings.push(n.clone());
    }
    note
}

/// Opens any supported footage: `.mraw`, `.cih`, `.cihx`, `.cine`, a folder or glob of
/// TIFF/PNG images, or a single image.
pub fn open(path: &Path) -> Result<Box<dyn FrameSource>> {
    if sequence::is_glob(path) || path.is_dir() {
        return Ok(Box::new(sequence::ImageSequence::open(path)?));
    }
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "mraw" | "cih" | "cihx" => Ok(Box::new(photron::Mraw::open(path)?)),
        "cine" => Ok(Box::new(cine::Cine::open(path)?)),
        "png" | "tif" | "tiff" => Ok(Box::new(sequence::ImageSequence::open(path)?)),
        "avi" | "mkv" | "mp4" | "mov" | "m4v" | "webm" => {
            Ok(Box::new(video::VideoFile::open(path)?))
        }
        _ => {
            if !path.exists() {
                return Err(FootageError::io(
                    path,
                    std::io::Error::from(std::io::ErrorKind::NotFound),
                ));
            }
            Err(FootageError::Unsupported {
                path: path.to_path_buf(),
                reason: format!(
                    "unknown footage type {ext:?}: beamscope reads Photron .mraw with .cihx or .cih, Phantom .cine, a folder or glob of .png/.tif images, and .avi, .mkv, .mp4, .mov, .m4v and .webm videos"
                ),
            })
        }
    }
}
