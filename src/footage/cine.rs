//! Phantom CINE footage: unpacked 8/16-bit, packed 10-bit (with the camera's 10→12-bit
//! table) and packed 12-bit; recording rate, shutter, black and white levels from the setup
//! block (only fields below its own length are read). Frames read by copy come top row
//! first (unpacked images are stored bottom-up); the tracker maps windows of images and
//! reads them in place as stored ([`MappedFrames`], `bottom_up`). [`CineWriter`] writes all
//! four packings (for `synth`).
//!
//! Layout (little-endian): a 44-byte file header ("CI", ImageCount @20, OffSetup @28,
//! OffImageOffsets @32), a 40-byte bitmap header at OffImageHeader @24 (width @4, height @8
//! — positive means bottom-up —, bit count @14, compression @16), the setup block, then
//! ImageCount 64-bit image offsets; each image is a u32 annotation size (counting itself
//! and the image-size field), the annotation, a u32 image size and the pixels.

use super::{
    apply_rate, check_index, packed, time_of, FootageError, FootageInfo, Frame, FrameSource,
    MappedFrames, MappedLayout, Pixels, Result,
};
use std::collections::BTreeMap;
use std::path::Path;

/// The Phantom 10→12-bit table (1024 entries) as pycine uses it; provenance in
/// `fixtures/external/PROVENANCE.md`.
const P10_LUT_TEXT: &str = include_str!("phantom_p10_to_12bit_lut.txt");

fn p10_lut() -> Vec<u16> {
    P10_LUT_TEXT
        .lines()
        .filter_map(|l| l.trim().parse::<u16>().ok())
        .collect()
}

/// The 10→12-bit table, parsed once: mapped packed 10-bit frames read every pixel
/// through it.
pub fn p10_table() -> &'static packed::P10Table {
    static TABLE: std::sync::OnceLock<packed::P10Table> = std::sync::OnceLock::new();
    // exactly one entry per 10-bit code, so that no code can index past it
    TABLE.get_or_init(|| {
        let mut t = [4095; 1024];
        for (e, v) in t.iter_mut().zip(p10_lut()) {
            *e = v;
        }
        t
    })
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CinePacking {
    Unpacked8,
    Unpacked16,
    Packed10,
    Packed12,
}

impl CinePacking {
    /// The bytes an image of `pixels` pixels takes.
    pub fn image_bytes(self, pixels: usize) -> usize {
        match self {
            CinePacking::Unpacked8 => pixels,
            CinePacking::Unpacked16 => 2 * pixels,
            CinePacking::Packed10 => pixels * 5 / 4,
            CinePacking::Packed12 => pixels * 3 / 2,
        }
    }
}

/// The parsed header: everything needed to find and decode frames.
#[derive(Debug, Clone, PartialEq)]
pub struct CineHeader {
    pub width: usize,
    pub height: usize,
    pub bottom_up: bool,
    pub packing: CinePacking,
    pub real_bpp: u32,
    pub frame_rate_hz: Option<f64>,
    pub shutter_s: Option<f64>,
    pub black_level: Option<u32>,
    pub white_level: Option<u32>,
    pub image_offsets: Vec<u64>,
    /// Each image's time stamp from the tagged time block (type 1002), seconds after the
    /// first image's.
    pub image_times_s: Option<Vec<f64>>,
    /// Each image's exposure from the tagged exposure block (type 1003), seconds.
    pub image_exposures_s: Option<Vec<f64>>,
    /// What the setup and the tagged blocks held that was not used, or could not be read,
    /// and why.
    pub tagged_notes: Vec<String>,
}

/// The tagged information blocks between the setup and the offset table: each is
/// {u32 size including this 8-byte head, u16 type, u16 reserved, data}. Type 1002 holds a
/// TIME64 per image ({u32 fraction of a second in units of 2⁻³², u32 seconds}), type 1003
/// an exposure per image (u32, units of 2⁻³² s). Blocks of other types are skipped.
fn tagged_blocks(
    b: &[u8],
    start: usize,
    end: usize,
    count: usize,
) -> (Option<Vec<f64>>, Option<Vec<f64>>, Vec<String>) {
    let (mut times, mut exposures, mut notes) = (None, None, Vec::new());
    let mut p = start;
    while p.checked_add(8).is_some_and(|e| e <= end) {
        let (Some(size), Some(kind)) = (read_u32(b, p), read_u16(b, p + 4)) else {
            break;
        };
        let size = size as usize;
        if size < 8 || p.checked_add(size).is_none_or(|e| e > end) {
            notes.push(format!(
                "tagged block at byte {p} claims {size} bytes, past the offset table at {end}; later blocks ignored"
            ));
            break;
        }
        let data = &b[p + 8..p + size];
        match kind {
            1002 if data.len() == 8 * count => {
                let stamp = |i: usize| {
                    let fraction = read_u32(data, 8 * i).unwrap_or(0) as f64 / 4294967296.0;
                    (read_u32(data, 8 * i + 4).unwrap_or(0), fraction)
                };
                let (s0, f0) = stamp(0);
                times = Some(
                    (0..count)
                        .map(|i| {
                            let (s, f) = stamp(i);
                            (s as f64 - s0 as f64) + (f - f0)
                        })
                        .collect(),
                );
            }
            1003 if data.len() == 4 * count => {
                exposures = Some(
                    (0..count)
                        .map(|i| read_u32(data, 4 * i).unwrap_or(0) as f64 / 4294967296.0)
                        .collect(),
                );
            }
            1002 | 1003 => notes.push(format!(
                "tagged block type {kind} holds {} bytes, not one entry for each of the {count} images; ignored",
                data.len()
            )),
            _ => {}
        }
        p += size;
    }
    (times, exposures, notes)
}

// Offsets come from the file: one near the end of the address space must read as absent,
// not overflow (cargo fuzz found an image offset of 2^64 − 16).
fn read_u16(b: &[u8], o: usize) -> Option<u16> {
    b.get(o..o.checked_add(2)?)
        .map(|s| u16::from_le_bytes([s[0], s[1]]))
}
fn read_u32(b: &[u8], o: usize) -> Option<u32> {
    b.get(o..o.checked_add(4)?)
        .map(|s| u32::from_le_bytes(s.try_into().unwrap()))
}
fn read_i32(b: &[u8], o: usize) -> Option<i32> {
    read_u32(b, o).map(|v| v as i32)
}
fn read_u64(b: &[u8], o: usize) -> Option<u64> {
    b.get(o..o.checked_add(8)?)
        .map(|s| u64::from_le_bytes(s.try_into().unwrap()))
}

/// Parses the header from the file's bytes (the whole file or at least its first part up
/// to the end of the offset table).
pub fn parse_header(path: &Path, b: &[u8]) -> Result<CineHeader> {
    let bad = |field: &str, reason: String| FootageError::header(path, field, reason);
    let trunc = |field: &str| FootageError::header(path, field, "the file ends inside the header");
    if b.get(0..2) != Some(b"CI") {
        return Err(bad("Type", "not a CINE file (no \"CI\" signature)".into()));
    }
    let count = read_u32(b, 20).ok_or_else(|| trunc("ImageCount"))? as usize;
    let off_bih = read_u32(b, 24).ok_or_else(|| trunc("OffImageHeader"))? as usize;
    let off_setup = read_u32(b, 28).ok_or_else(|| trunc("OffSetup"))? as usize;
    let off_offsets = read_u32(b, 32).ok_or_else(|| trunc("OffImageOffsets"))? as usize;
    let width = read_i32(b, off_bih + 4).ok_or_else(|| trunc("biWidth"))?;
    let height = read_i32(b, off_bih + 8).ok_or_else(|| trunc("biHeight"))?;
    let bit_count = read_u16(b, off_bih + 14).ok_or_else(|| trunc("biBitCount"))?;
    let compression = read_u32(b, off_bih + 16).ok_or_else(|| trunc("biCompression"))?;
    if width <= 0 {
        return Err(bad("biWidth", format!("implausible width {width}")));
    }
    super::check_frame_size(
        path,
        "biWidth/biHeight",
        width as usize,
        height.unsigned_abs() as usize,
    )?;
    let packing = match (compression, bit_count) {
        (0, 8) => CinePacking::Unpacked8,
        (0, 16) => CinePacking::Unpacked16,
        (256, _) => CinePacking::Packed10,
        (1024, _) => CinePacking::Packed12,
        (c, bits) => {
            return Err(FootageError::Unsupported {
                path: path.to_path_buf(),
                reason: format!(
                    "CINE biCompression {c} with biBitCount {bits} (colour or compressed data)"
                ),
            })
        }
    };
    // The setup block holds the rate, the shutter and the bit depth: where it cannot be
    // read, say so rather than lose them silently.
    let mut setup_notes = Vec::new();
    let setup_len = match read_u16(b, off_setup.saturating_add(142)) {
        Some(n) if off_setup.saturating_add(n as usize) <= b.len() => n as usize,
        Some(n) => {
            setup_notes.push(format!(
                "the setup block ({n} bytes at offset {off_setup}) runs past the end of the file ({} bytes): no recording rate, shutter or bit depth read from it",
                b.len()
            ));
            0
        }
        None => {
            setup_notes.push(format!(
                "the setup block at offset {off_setup} lies past the end of the file ({} bytes): no recording rate, shutter or bit depth read from it",
                b.len()
            ));
            0
        }
    };
    if (144..772).contains(&setup_len) {
        setup_notes.push(format!(
            "the setup block ({setup_len} bytes) is too short to hold the frame rate"
        ));
    }
    let field = |o: usize| -> Option<u32> {
        if o + 4 <= setup_len {
            read_u32(b, off_setup + o)
        } else {
            None
        }
    };
    let frame_rate_hz = field(768).filter(|&r| r > 0).map(|r| r as f64);
    let real_bpp = field(896)
        .filter(|&v| (8..=16).contains(&v))
        .unwrap_or(match packing {
            CinePacking::Unpacked8 => 8,
            CinePacking::Unpacked16 => 16,
            CinePacking::Packed10 => 10,
            CinePacking::Packed12 => 12,
        });
    let shutter_s = field(1568).filter(|&v| v > 0).map(|ns| ns as f64 * 1e-9);
    let black_level = field(5732);
    let white_level = field(5736).filter(|&v| v > 0);
    let table_end = count
        .checked_mul(8)
        .and_then(|n| n.checked_add(off_offsets))
        .ok_or_else(|| {
            bad(
                "ImageCount",
                format!("{count} images overflow the offset table"),
            )
        })?;
    if table_end > b.len() {
        return Err(bad(
            "OffImageOffsets",
            format!("table of {count} offsets at {off_offsets} runs past the end of the file ({} bytes)", b.len()),
        ));
    }
    let image_offsets: Vec<u64> = (0..count)
        .map(|i| read_u64(b, off_offsets + 8 * i).unwrap())
        .collect();
    let (image_times_s, image_exposures_s, mut tagged_notes) = if setup_len > 0 {
        tagged_blocks(b, off_setup + setup_len, off_offsets, count)
    } else {
        (None, None, Vec::new())
    };
    tagged_notes.splice(0..0, setup_notes);
    Ok(CineHeader {
        width: width as usize,
        height: height.unsigned_abs() as usize,
        bottom_up: height > 0,
        packing,
        real_bpp,
        frame_rate_hz,
        shutter_s,
        black_level,
        white_level,
        image_offsets,
        image_times_s,
        image_exposures_s,
        tagged_notes,
    })
}

impl CineHeader {
    /// Whether the images' rows are stored bottom row first. Only unpacked images are: the
    /// packed P10/P12 layouts are written top row first whatever biHeight says (pycine
    /// treats them the same way, and the ColorChecker in chart1.cine then has its grey row
    /// at the bottom, as it should).
    pub fn rows_stored_bottom_up(&self) -> bool {
        self.bottom_up
            && matches!(
                self.packing,
                CinePacking::Unpacked8 | CinePacking::Unpacked16
            )
    }
}

pub struct Cine {
    info: FootageInfo,
    header: CineHeader,
    /// The file, for the windows the tracker maps ([`FrameSource::map_frames`]).
    file: std::fs::File,
    map: memmap2::Mmap,
    /// The camera's per-image time stamps where they are used (see [`Cine::open`]); None
    /// once a recording rate is given, which then sets the times.
    image_times_s: Option<Vec<f64>>,
}

impl Cine {
    pub fn open(path: &Path) -> Result<Self> {
        let file = std::fs::File::open(path).map_err(|e| FootageError::io(path, e))?;
        // SAFETY: read-only map of a camera file we do not write.
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| FootageError::io(path, e))?;
        let header = parse_header(path, &map)?;
        let mut sources = BTreeMap::new();
        sources.insert("frames".into(), "cine: ImageCount".into());
        sources.insert("width".into(), "cine: biWidth".into());
        sources.insert("height".into(), "cine: biHeight".into());
        sources.insert(
            "bits".into(),
            "cine: biCompression, biBitCount, RealBPP".into(),
        );
        if header.frame_rate_hz.is_some() {
            sources.insert("recording_rate_hz".into(), "cine setup: FrameRate".into());
        }
        if header.shutter_s.is_some() {
            sources.insert("shutter_s".into(), "cine setup: ShutterNs".into());
        }
        let mut warnings = Vec::new();
        if let (Some(bl), Some(wl)) = (header.black_level, header.white_level) {
            sources.insert(
                "levels".into(),
                format!("cine setup: BlackLevel {bl}, WhiteLevel {wl}"),
            );
        }
        let frame_len = frame_bytes(&header);
        let len = map.len() as u64;
        let mut frames = header.image_offsets.len();
        for (i, &off) in header.image_offsets.iter().enumerate() {
            let ann = read_u32(&map, off as usize).map(|a| a as u64);
            let ok = ann
                .map(|a| {
                    let end = off
                        .checked_add(a)
                        .and_then(|e| e.checked_add(frame_len as u64));
                    end.is_some_and(|e| e <= len) && a >= 8
                })
                .unwrap_or(false);
            if !ok {
                warnings.push(format!(
                    "{}: image {i} at offset {off} lies outside the file ({len} bytes); {i} of {} images are readable",
                    path.display(),
                    header.image_offsets.len()
                ));
                frames = i;
                break;
            }
        }
        warnings.extend(
            header
                .tagged_notes
                .iter()
                .map(|n| format!("{}: {n}", path.display())),
        );
        // The camera's own time stamps are used where they agree with its frame rate: the
        // median interval within 1 % of 1/FrameRate and never running backwards. Gaps
        // (dropped frames) then show in the times; a block that disagrees is reported and
        // the times stay index / rate.
        let mut image_times_s = None;
        if let Some(t) = &header.image_times_s {
            let mut steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
            steps.sort_by(|a, b| a.total_cmp(b));
            let backwards = steps.first().is_some_and(|&d| d < 0.0);
            let median = steps.get(steps.len() / 2).copied();
            let agrees = match (median, header.frame_rate_hz) {
                (Some(m), Some(r)) => (m * r - 1.0).abs() < 0.01,
                (None, _) => true,
                (Some(_), None) => true,
            };
            if backwards || !agrees {
                warnings.push(format!(
                    "{}: the tagged time stamps (median interval {:.6} s) {} the frame rate; times are frame index / rate",
                    path.display(),
                    median.unwrap_or(0.0),
                    if backwards { "run backwards, against" } else { "disagree with" }
                ));
            } else {
                let gaps = median
                    .map(|m| steps.iter().filter(|&&d| d > 1.5 * m).count())
                    .unwrap_or(0);
                sources.insert(
                    "time_s".into(),
                    format!("cine: tagged time block (1002), one stamp per image, relative to the first; {gaps} gaps longer than 1.5 intervals"),
                );
                image_times_s = Some(t.clone());
            }
        }
        if let (Some(e), Some(shutter)) = (&header.image_exposures_s, header.shutter_s) {
            let worst = e
                .iter()
                .map(|v| (v / shutter - 1.0).abs())
                .fold(0.0, f64::max);
            if worst > 0.01 {
                warnings.push(format!(
                    "{}: tagged exposures differ from the setup's ShutterNs by up to {:.1} %",
                    path.display(),
                    100.0 * worst
                ));
            }
        }
        if frames == 0 && !header.image_offsets.is_empty() {
            return Err(FootageError::header(
                path,
                "image offset table",
                warnings.join("; "),
            ));
        }
        let (storage_bits, effective_bits) = match header.packing {
            CinePacking::Unpacked8 => (8, 8),
            CinePacking::Unpacked16 => (16, header.real_bpp),
            CinePacking::Packed10 => (10, 12),
            CinePacking::Packed12 => (12, 12),
        };
        let (recording_rate_hz, shutter_s) =
            super::plausible::header_timing(header.frame_rate_hz, header.shutter_s, &mut warnings);
        let info = FootageInfo {
            format: format!("phantom-cine-{storage_bits}bit"),
            path: path.to_path_buf(),
            width: header.width,
            height: header.height,
            frames,
            storage_bits,
            effective_bits,
            recording_rate_hz,
            shutter_s,
            sources,
            warnings,
        };
        Ok(Cine {
            info,
            header,
            file,
            map,
            image_times_s,
        })
    }

    pub fn header(&self) -> &CineHeader {
        &self.header
    }
}

fn frame_bytes(h: &CineHeader) -> usize {
    h.packing.image_bytes(h.width * h.height)
}

impl FrameSource for Cine {
    fn info(&self) -> &FootageInfo {
        &self.info
    }

    fn read_frame(&mut self, index: usize) -> Result<Frame> {
        let h = self.header.height;
        // an empty buffer: read_rows_into makes one of the packing's type and size
        let mut frame = Frame {
            index,
            time_s: None,
            width: 0,
            height: 0,
            bit_depth: 8,
            pixels: Pixels::U8(Vec::new()),
        };
        self.read_rows_into(index, 0..h, &mut frame)?;
        Ok(frame)
    }

    /// Only the rows asked for are decoded (setup and the axis read bands of a few
    /// frames; decoding them whole cost CINE a third more than MRAW at 800 frames).
    fn read_rows_into(
        &mut self,
        index: usize,
        rows: std::ops::Range<usize>,
        into: &mut Frame,
    ) -> Result<()> {
        check_index(&self.info, index)?;
        let h = &self.header;
        let (w, height) = (h.width, h.height);
        let eight = h.packing == CinePacking::Unpacked8;
        let fits = into.width == w
            && into.height == height
            && match &into.pixels {
                Pixels::U8(p) => eight && p.len() == w * height,
                Pixels::U16(p) => !eight && p.len() == w * height,
            };
        if !fits {
            *into = Frame {
                index,
                time_s: None,
                width: w,
                height,
                bit_depth: self.info.effective_bits,
                pixels: if eight {
                    Pixels::U8(vec![0; w * height])
                } else {
                    Pixels::U16(vec![0; w * height])
                },
            };
        }
        let off = h.image_offsets[index] as usize;
        let ann = read_u32(&self.map, off).unwrap_or(0) as usize;
        let bytes = &self.map[off + ann..off + ann + frame_bytes(h)];
        let flip = h.rows_stored_bottom_up();
        for y in rows.start.min(height)..rows.end.min(height) {
            let stored = if flip { height - 1 - y } else { y };
            decode_row(
                h.packing,
                bytes,
                stored * w,
                &mut into.pixels,
                y * w..(y + 1) * w,
            );
        }
        into.index = index;
        into.bit_depth = self.info.effective_bits;
        into.time_s = match &self.image_times_s {
            Some(t) => t.get(index).copied(),
            None => time_of(index, self.info.recording_rate_hz),
        };
        Ok(())
    }

    /// Images read in place from a window of the file, as MRAW's are: every packing, the
    /// unpacked ones bottom-up. The images must lie in the file in order (as cameras write
    /// them); a window whose images do not is refused (None), and read image by image.
    fn map_frames(&self, frames: std::ops::Range<usize>) -> Option<Result<MappedFrames>> {
        let h = &self.header;
        if frames.is_empty() || frames.end > self.info.frames {
            return None;
        }
        let image_len = frame_bytes(h);
        let starts: Option<Vec<u64>> = h.image_offsets[frames.clone()]
            .iter()
            .map(|&off| {
                let ann = read_u32(&self.map, usize::try_from(off).ok()?)? as u64;
                off.checked_add(ann)
            })
            .collect();
        let starts = starts?;
        if starts.windows(2).any(|w| w[1] < w[0] + image_len as u64) {
            return None;
        }
        let (first, last) = (starts[0], *starts.last()?);
        let len = usize::try_from(last - first).ok()? + image_len;
        let layout = match h.packing {
            CinePacking::Unpacked8 => MappedLayout::U8,
            CinePacking::Unpacked16 => MappedLayout::U16,
            CinePacking::Packed10 => MappedLayout::Packed10,
            CinePacking::Packed12 => MappedLayout::Packed12,
        };
        let relative = starts.iter().map(|&s| (s - first) as usize).collect();
        let dims = (h.width, h.height, self.info.effective_bits);
        let mapped = MappedFrames::map_span(
            &self.file,
            &self.info.path,
            (first, len),
            frames,
            relative,
            dims,
            layout,
        );
        Some(mapped.map(|m| {
            if h.rows_stored_bottom_up() {
                m.stored_bottom_up()
            } else {
                m
            }
        }))
    }

    fn set_recording_rate(&mut self, fps: f64) -> Option<String> {
        // a rate given overrides the camera's, and its stamps with it
        if self.image_times_s.take().is_some() {
            self.info.sources.remove("time_s");
        }
        apply_rate(&mut self.info, fps)
    }
}

/// Decodes an image's pixels from pixel `from` into `to`'s pixels `at` (any start: a
/// packed row need not begin on a byte).
fn decode_row(
    packing: CinePacking,
    bytes: &[u8],
    from: usize,
    to: &mut Pixels,
    at: std::ops::Range<usize>,
) {
    let n = at.len();
    match (packing, to) {
        (CinePacking::Unpacked8, Pixels::U8(p)) => p[at].copy_from_slice(&bytes[from..from + n]),
        (CinePacking::Unpacked16, Pixels::U16(p)) => {
            let src = bytes[2 * from..2 * (from + n)].chunks_exact(2);
            for (v, b) in p[at].iter_mut().zip(src) {
                *v = u16::from_le_bytes([b[0], b[1]]);
            }
        }
        (CinePacking::Packed10, Pixels::U16(p)) => {
            packed::p10_run(bytes, p10_table(), from, &mut p[at])
        }
        (CinePacking::Packed12, Pixels::U16(p)) => packed::p12_run(bytes, from, &mut p[at]),
        // the buffer is made for the packing before any row is decoded
        _ => unreachable!("pixel buffer of the wrong type for the packing"),
    }
}

/// Where [`CineWriter`] puts things: the file and bitmap headers, a setup block long enough
/// to hold the black and white levels (the last fields read), a tagged time block, the
/// offset table, then the images.
const WRITER_SETUP_BYTES: usize = 5744;
const WRITER_IMAGE_HEAD: usize = 8;

/// Writes frames as a Phantom CINE file, atomically (a temporary name, renamed by
/// [`CineWriter::finish`]): unpacked 8-bit or 16-bit images stored bottom-up, as cameras
/// store them, or packed 10-bit (through the 10→12-bit table, each 12-bit value given the
/// nearest code) or 12-bit images, top row first. The offset table comes before the images,
/// so the count is fixed when the file is created. `synth` writes CINE with it: the
/// real CINE files at hand are few and small, and the benchmarks need CINE at 1024².
pub struct CineWriter {
    tmp: std::path::PathBuf,
    path: std::path::PathBuf,
    file: std::io::BufWriter<std::fs::File>,
    width: usize,
    height: usize,
    packing: CinePacking,
    frames: usize,
    written: usize,
    /// For packed 10-bit: each 12-bit value's nearest 10-bit code.
    p10_codes: Vec<u16>,
}

impl CineWriter {
    /// `frames` images of `width` × `height` at `rate_hz` (written rounded to whole frames
    /// a second, as the setup's FrameRate is) and `shutter_s`.
    pub fn create(
        path: &Path,
        (width, height): (usize, usize),
        packing: CinePacking,
        frames: usize,
        rate_hz: f64,
        shutter_s: f64,
    ) -> Result<Self> {
        let pixels = width * height;
        let refuse = |reason: &str| FootageError::Unsupported {
            path: path.to_path_buf(),
            reason: reason.into(),
        };
        match packing {
            CinePacking::Packed10 if !pixels.is_multiple_of(4) => {
                return Err(refuse("packed 10-bit CINE needs a multiple of 4 pixels"))
            }
            CinePacking::Packed12 if !pixels.is_multiple_of(2) => {
                return Err(refuse("packed 12-bit CINE needs an even number of pixels"))
            }
            _ => {}
        }
        if frames == 0 || i32::try_from(height).is_err() || i32::try_from(width).is_err() {
            return Err(refuse(
                "a CINE file needs at least one image of a plausible size",
            ));
        }
        let tmp = path.with_extension("cine.tmp");
        if let Some(d) = path.parent() {
            std::fs::create_dir_all(d).map_err(|e| FootageError::io(d, e))?;
        }
        let file = std::fs::File::create(&tmp).map_err(|e| FootageError::io(&tmp, e))?;
        let mut w = CineWriter {
            tmp,
            path: path.to_path_buf(),
            file: std::io::BufWriter::with_capacity(1 << 20, file),
            width,
            height,
            packing,
            frames,
            written: 0,
            p10_codes: Vec::new(),
        };
        if packing == CinePacking::Packed10 {
            w.p10_codes = nearest_p10_codes(p10_table());
        }
        let head = w.headers(rate_hz, shutter_s);
        use std::io::Write;
        w.file
            .write_all(&head)
            .map_err(|e| FootageError::io(&w.tmp, e))?;
        Ok(w)
    }

    fn image_bytes(&self) -> usize {
        self.packing.image_bytes(self.width * self.height)
    }

    /// Everything before the first image.
    fn headers(&self, rate_hz: f64, shutter_s: f64) -> Vec<u8> {
        let n = self.frames;
        let (off_bih, off_setup) = (44usize, 84usize);
        let off_times = off_setup + WRITER_SETUP_BYTES;
        let off_offsets = off_times + 8 + 8 * n;
        let first_image = off_offsets + 8 * n;
        let mut b = vec![0u8; first_image];
        let put16 = |b: &mut [u8], o: usize, v: u16| b[o..o + 2].copy_from_slice(&v.to_le_bytes());
        let put32 = |b: &mut [u8], o: usize, v: u32| b[o..o + 4].copy_from_slice(&v.to_le_bytes());
        b[0..2].copy_from_slice(b"CI");
        put16(&mut b, 2, 44);
        put16(&mut b, 6, 1);
        put32(&mut b, 12, n as u32);
        put32(&mut b, 20, n as u32);
        put32(&mut b, 24, off_bih as u32);
        put32(&mut b, 28, off_setup as u32);
        put32(&mut b, 32, off_offsets as u32);
        let (bits, compression, real_bpp) = match self.packing {
            CinePacking::Unpacked8 => (8, 0, 8),
            CinePacking::Unpacked16 => (16, 0, 12),
            CinePacking::Packed10 => (16, 256, 12),
            CinePacking::Packed12 => (16, 1024, 12),
        };
        put32(&mut b, off_bih, 40);
        put32(&mut b, off_bih + 4, self.width as u32);
        // positive: bottom-up, as cameras write unpacked images (packed ones are top first)
        put32(&mut b, off_bih + 8, self.height as u32);
        put16(&mut b, off_bih + 12, 1);
        put16(&mut b, off_bih + 14, bits);
        put32(&mut b, off_bih + 16, compression);
        put32(&mut b, off_bih + 20, self.image_bytes() as u32);
        put16(&mut b, off_setup + 142, WRITER_SETUP_BYTES as u16);
        put32(&mut b, off_setup + 768, rate_hz.round() as u32);
        put32(&mut b, off_setup + 896, real_bpp);
        put32(&mut b, off_setup + 1568, (shutter_s * 1e9).round() as u32);
        put32(&mut b, off_setup + 5736, (1u32 << real_bpp) - 1);
        // the tagged time block: one TIME64 per image, k / rate after the first
        put32(&mut b, off_times, (8 + 8 * n) as u32);
        put16(&mut b, off_times + 4, 1002);
        for k in 0..n {
            let t = k as f64 / rate_hz.round().max(1.0);
            let (s, f) = (t.floor(), t - t.floor());
            let at = off_times + 8 + 8 * k;
            put32(
                &mut b,
                at,
                (f * 4294967296.0).round().min(u32::MAX as f64) as u32,
            );
            put32(&mut b, at + 4, s as u32);
        }
        let step = WRITER_IMAGE_HEAD + self.image_bytes();
        for k in 0..n {
            let off = (first_image + k * step) as u64;
            b[off_offsets + 8 * k..off_offsets + 8 * k + 8].copy_from_slice(&off.to_le_bytes());
        }
        b
    }

    /// Writes the next image.
    pub fn write(&mut self, frame: &Frame) -> Result<()> {
        use std::io::Write;
        let (w, h) = (self.width, self.height);
        if frame.width != w || frame.height != h || self.written == self.frames {
            return Err(FootageError::BadFrame {
                path: self.path.clone(),
                index: frame.index,
                reason: format!(
                    "{}x{} frame {} of a {w}x{h} CINE of {} images",
                    frame.width, frame.height, self.written, self.frames
                ),
            });
        }
        let max = match self.packing {
            CinePacking::Unpacked8 => 255,
            _ => 4095,
        };
        let value = |i: usize| -> u32 {
            match &frame.pixels {
                Pixels::U8(p) => p[i] as u32,
                Pixels::U16(p) => p[i] as u32,
            }
            .min(max)
        };
        // unpacked images bottom-up: row r of the file is row h−1−r of the frame
        let stored = |i: usize| value((h - 1 - i / w) * w + i % w);
        let n = w * h;
        let mut buf = Vec::with_capacity(WRITER_IMAGE_HEAD + self.image_bytes());
        buf.extend_from_slice(&(WRITER_IMAGE_HEAD as u32).to_le_bytes());
        buf.extend_from_slice(&(self.image_bytes() as u32).to_le_bytes());
        match self.packing {
            CinePacking::Unpacked8 => buf.extend((0..n).map(|i| stored(i) as u8)),
            CinePacking::Unpacked16 => {
                for i in 0..n {
                    buf.extend_from_slice(&(stored(i) as u16).to_le_bytes());
                }
            }
            CinePacking::Packed10 => {
                for i in (0..n).step_by(4) {
                    let v = (0..4).fold(0u64, |v, k| {
                        (v << 10) | self.p10_codes[value(i + k) as usize] as u64
                    });
                    buf.extend_from_slice(&v.to_be_bytes()[3..]);
                }
            }
            CinePacking::Packed12 => {
                for i in (0..n).step_by(2) {
                    let (a, b) = (value(i), value(i + 1));
                    buf.push((a >> 4) as u8);
                    buf.push((((a & 0xf) << 4) | (b >> 8)) as u8);
                    buf.push((b & 0xff) as u8);
                }
            }
        }
        self.file
            .write_all(&buf)
            .map_err(|e| FootageError::io(&self.tmp, e))?;
        self.written += 1;
        Ok(())
    }

    /// Flushes and renames the file to its final name; every image promised must have
    /// been written.
    pub fn finish(mut self) -> Result<std::path::PathBuf> {
        use std::io::Write;
        if self.written != self.frames {
            return Err(FootageError::BadFrame {
                path: self.path.clone(),
                index: self.written,
                reason: format!(
                    "{} of the {} images promised were written",
                    self.written, self.frames
                ),
            });
        }
        self.file
            .flush()
            .map_err(|e| FootageError::io(&self.tmp, e))?;
        std::fs::rename(&self.tmp, &self.path).map_err(|e| FootageError::io(&self.path, e))?;
        Ok(self.path.clone())
    }
}

impl Drop for CineWriter {
    /// A writer dropped unfinished leaves nothing behind (after `finish` the temporary
    /// name no longer exists).
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.tmp);
    }
}

/// For every 12-bit value, the 10-bit code whose table value is nearest (the table rises).
fn nearest_p10_codes(lut: &[u16]) -> Vec<u16> {
    (0..4096u16)
        .map(|v| {
            let above = lut.partition_point(|&t| t < v).min(lut.len() - 1);
            let below = above.saturating_sub(1);
            if v.abs_diff(lut[below]) <= v.abs_diff(lut[above]) {
                below as u16
            } else {
                above as u16
            }
        })
        .collect()
}
