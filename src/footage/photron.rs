//! Photron MRAW footage with its CIH (text) or CIHX (XML, plain or in the binary wrapper
//! newer viewer software writes) header; and the MRAW + CIHX writer.
//!
//! `.mraw` is headerless: frames are concatenated, rows top first, 8-bit, 12-bit packed
//! MSB-first (two pixels in three bytes) or 16-bit little-endian with 12 (or fewer)
//! effective bits on the lower or higher side. The file is memory-mapped and each frame
//! unpacked on request.

use super::{
    apply_rate, check_index, time_of, FootageError, FootageInfo, Frame, FrameSource, MappedFrames,
    MappedLayout, Pixels, Result,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum EffectiveSide {
    Lower,
    Higher,
}

/// What an MRAW reader needs from the header.
#[derive(Debug, Clone, PartialEq)]
pub struct PhotronHeader {
    pub width: usize,
    pub height: usize,
    pub frames: usize,
    pub storage_bits: u32,
    pub effective_bits: u32,
    pub side: EffectiveSide,
    pub recording_rate_hz: Option<f64>,
    pub shutter_s: Option<f64>,
    /// header key of each value
    pub sources: BTreeMap<String, String>,
}

fn hdr_err(path: &Path, field: &str, reason: impl Into<String>) -> FootageError {
    FootageError::header(path, field, reason)
}

fn parse_uint(path: &Path, field: &str, v: &str) -> Result<usize> {
    v.trim().parse::<usize>().map_err(|_| {
        hdr_err(
            path,
            field,
            format!("expected a whole number, found {:?}", v.trim()),
        )
    })
}

fn parse_rate(path: &Path, field: &str, v: &str) -> Result<f64> {
    let r: f64 = v.trim().parse().map_err(|_| {
        hdr_err(
            path,
            field,
            format!("expected a number, found {:?}", v.trim()),
        )
    })?;
    if !(r.is_finite() && r > 0.0) {
        return Err(hdr_err(path, field, format!("must be positive, found {r}")));
    }
    Ok(r)
}

/// `1/800000`, `0.000125` or `125e-6` seconds.
fn parse_seconds(v: &str) -> Option<f64> {
    let v = v.trim();
    let s = if let Some((a, b)) = v.split_once('/') {
        a.trim().parse::<f64>().ok()? / b.trim().parse::<f64>().ok()?
    } else {
        v.parse::<f64>().ok()?
    };
    (s.is_finite() && s > 0.0).then_some(s)
}

fn check_geometry(path: &Path, h: &PhotronHeader) -> Result<()> {
    super::check_frame_size(path, "resolution", h.width, h.height)?;
    if ![8, 12, 16].contains(&h.storage_bits) {
        return Err(hdr_err(
            path,
            "bit depth",
            format!(
                "unsupported storage of {} bits per pixel (8, 12 packed or 16 are read)",
                h.storage_bits
            ),
        ));
    }
    if h.effective_bits == 0 || h.effective_bits > h.storage_bits {
        return Err(hdr_err(
            path,
            "effective bit depth",
            format!(
                "{} effective bits in {}-bit storage",
                h.effective_bits, h.storage_bits
            ),
        ));
    }
    if h.storage_bits == 12 && !h.width.is_multiple_of(2) {
        return Err(hdr_err(
            path,
            "resolution",
            "12-bit packing needs an even width",
        ));
    }
    Ok(())
}

/// Parses a text `.cih` header (`Key : Value` lines; some writers emit `Key :Value`).
pub fn parse_cih_text(path: &Path, text: &str) -> Result<PhotronHeader> {
    let mut kv = BTreeMap::new();
    for line in text.lines() {
        if let Some((k, v)) = line.split_once(':') {
            kv.insert(k.trim().to_string(), v.trim().to_string());
        }
    }
    let get = |k: &str| -> Result<&String> { kv.get(k).ok_or_else(|| hdr_err(path, k, "missing")) };
    if let Some(c) = kv.get("Color Type") {
        if !c.eq_ignore_ascii_case("mono") {
            return Err(FootageError::Unsupported {
                path: path.to_path_buf(),
                reason: format!("colour footage (Color Type {c}); beamscope reads monochrome"),
            });
        }
    }
    let storage_bits = parse_uint(path, "Color Bit", get("Color Bit")?)? as u32;
    let effective_bits = match kv.get("EffectiveBit Depth") {
        Some(v) => parse_uint(path, "EffectiveBit Depth", v)? as u32,
        None => storage_bits,
    };
    let side = match kv.get("EffectiveBit Side").map(|s| s.to_ascii_lowercase()) {
        Some(s) if s == "higher" => EffectiveSide::Higher,
        _ => EffectiveSide::Lower,
    };
    let mut sources = BTreeMap::new();
    let rate = match kv.get("Record Rate(fps)") {
        Some(v) => {
            sources.insert("recording_rate_hz".into(), "cih: Record Rate(fps)".into());
            Some(parse_rate(path, "Record Rate(fps)", v)?)
        }
        None => None,
    };
    let shutter_s = kv
        .get("Shutter Speed(s)")
        .and_then(|v| parse_seconds(v))
        .inspect(|_| {
            sources.insert("shutter_s".into(), "cih: Shutter Speed(s)".into());
        })
        .or_else(|| {
            kv.get("Shutter Type2(nsec)")
                .and_then(|v| v.parse::<f64>().ok())
                .map(|ns| ns * 1e-9)
        });
    sources.insert("frames".into(), "cih: Total Frame".into());
    sources.insert("width".into(), "cih: Image Width".into());
    sources.insert("height".into(), "cih: Image Height".into());
    sources.insert(
        "bits".into(),
        "cih: Color Bit, EffectiveBit Depth/Side".into(),
    );
    let h = PhotronHeader {
        width: parse_uint(path, "Image Width", get("Image Width")?)?,
        height: parse_uint(path, "Image Height", get("Image Height")?)?,
        frames: parse_uint(path, "Total Frame", get("Total Frame")?)?,
        storage_bits,
        effective_bits,
        side,
        recording_rate_hz: rate,
        shutter_s,
        sources,
    };
    check_geometry(path, &h)?;
    Ok(h)
}

/// The XML of a `.cihx`: plain, or inside the binary wrapper (256 bytes of text, `CIHX`,
/// u32 version, u32 block count, then {u64 type, u64 offset, u64 size} blocks; type 0 is XML).
pub fn cihx_xml(path: &Path, bytes: &[u8]) -> Result<String> {
    let wrapped = bytes.len() >= 260 && &bytes[256..260] == b"CIHX";
    if wrapped && bytes.len() < 268 {
        return Err(hdr_err(
            path,
            "CIHX block table",
            "the file ends inside the wrapper's header",
        ));
    }
    let xml = if wrapped {
        let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
        let blocks = u32_at(264) as usize;
        let mut found = None;
        for b in 0..blocks.min(64) {
            let o = 268 + b * 24;
            if o + 24 > bytes.len() {
                return Err(hdr_err(path, "CIHX block table", "truncated"));
            }
            let u64_at = |o: usize| u64::from_le_bytes(bytes[o..o + 8].try_into().unwrap());
            let (kind, off, size) = (u64_at(o), u64_at(o + 8), u64_at(o + 16));
            if kind == 0 {
                let end = off.checked_add(size).filter(|&e| e <= bytes.len() as u64);
                let Some(end) = end else {
                    return Err(hdr_err(
                        path,
                        "CIHX XML block",
                        format!(
                            "offset {off} + size {size} is past the end of the file ({} bytes)",
                            bytes.len()
                        ),
                    ));
                };
                found = Some(&bytes[off as usize..end as usize]);
                break;
            }
        }
        found.ok_or_else(|| hdr_err(path, "CIHX block table", "no XML block (type 0)"))?
    } else {
        bytes
    };
    let text = String::from_utf8_lossy(xml);
    let text = text.trim_end_matches('\0').trim_start_matches('\u{feff}');
    Ok(text.to_string())
}

/// Parses a `.cihx` header.
pub fn parse_cihx(path: &Path, bytes: &[u8]) -> Result<PhotronHeader> {
    let xml = cihx_xml(path, bytes)?;
    let doc = roxmltree::Document::parse(&xml).map_err(|e| hdr_err(path, "XML", e.to_string()))?;
    let root = doc.root_element();
    let find = |route: &[&str]| -> Option<String> {
        let mut node = root;
        for name in route {
            node = node.children().find(|c| c.has_tag_name(*name))?;
        }
        node.text().map(|t| t.trim().to_string())
    };
    let need = |route: &[&str]| -> Result<String> {
        find(route).ok_or_else(|| hdr_err(path, &route.join("/"), "missing"))
    };
    if let Some(t) = find(&["imageDataInfo", "colorInfo", "type"]) {
        // "Raw" is what monochrome sensors such as the Nova S16 write for unprocessed data
        if !t.eq_ignore_ascii_case("mono") && !t.eq_ignore_ascii_case("raw") {
            return Err(FootageError::Unsupported {
                path: path.to_path_buf(),
                reason: format!("colour footage (colorInfo/type {t}); beamscope reads monochrome"),
            });
        }
    }
    let storage_bits = parse_uint(
        path,
        "imageDataInfo/colorInfo/bit",
        &need(&["imageDataInfo", "colorInfo", "bit"])?,
    )? as u32;
    let effective_bits = match find(&["imageDataInfo", "effectiveBit", "depth"]) {
        Some(v) => parse_uint(path, "imageDataInfo/effectiveBit/depth", &v)? as u32,
        None => storage_bits,
    };
    let side =
        match find(&["imageDataInfo", "effectiveBit", "side"]).map(|s| s.to_ascii_lowercase()) {
            Some(s) if s == "higher" => EffectiveSide::Higher,
            _ => EffectiveSide::Lower,
        };
    let mut sources = BTreeMap::new();
    let rate = match find(&["recordInfo", "recordRate"]) {
        Some(v) => {
            sources.insert(
                "recording_rate_hz".into(),
                "cihx: recordInfo/recordRate".into(),
            );
            Some(parse_rate(path, "recordInfo/recordRate", &v)?)
        }
        None => None,
    };
    let shutter_s = find(&["recordInfo", "shutterSpeedNsec"])
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|v| *v > 0.0)
        .map(|ns| {
            sources.insert(
                "shutter_s".into(),
                "cihx: recordInfo/shutterSpeedNsec".into(),
            );
            ns * 1e-9
        });
    sources.insert("frames".into(), "cihx: frameInfo/totalFrame".into());
    sources.insert(
        "width".into(),
        "cihx: imageDataInfo/resolution/width".into(),
    );
    sources.insert(
        "height".into(),
        "cihx: imageDataInfo/resolution/height".into(),
    );
    sources.insert(
        "bits".into(),
        "cihx: imageDataInfo/colorInfo/bit, effectiveBit".into(),
    );
    let h = PhotronHeader {
        width: parse_uint(
            path,
            "imageDataInfo/resolution/width",
            &need(&["imageDataInfo", "resolution", "width"])?,
        )?,
        height: parse_uint(
            path,
            "imageDataInfo/resolution/height",
            &need(&["imageDataInfo", "resolution", "height"])?,
        )?,
        frames: parse_uint(
            path,
            "frameInfo/totalFrame",
            &need(&["frameInfo", "totalFrame"])?,
        )?,
        storage_bits,
        effective_bits,
        side,
        recording_rate_hz: rate,
        shutter_s,
        sources,
    };
    check_geometry(path, &h)?;
    Ok(h)
}

fn partner(path: &Path, exts: &[&'static str], expected: &'static str) -> Result<PathBuf> {
    for e in exts {
        let p = path.with_extension(e);
        if p.exists() {
            return Ok(p);
        }
    }
    Err(FootageError::MissingPartner {
        path: path.to_path_buf(),
        expected,
        candidates: exts
            .iter()
            .map(|e| path.with_extension(e).display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
    })
}

/// Reads the header file (either kind).
pub fn read_header(header_path: &Path) -> Result<PhotronHeader> {
    let bytes = std::fs::read(header_path).map_err(|e| FootageError::io(header_path, e))?;
    let ext = header_path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    if ext == "cihx" {
        parse_cihx(header_path, &bytes)
    } else {
        parse_cih_text(header_path, &String::from_utf8_lossy(&bytes))
    }
}

/// Frames are read with positional reads into one reused buffer: memory stays at one
/// frame whatever the file's size. 8-bit frames can also be mapped a window at a time
/// ([`FrameSource::map_frames`]), which copies nothing.
pub struct Mraw {
    info: FootageInfo,
    header: PhotronHeader,
    file: std::fs::File,
    buf: Vec<u8>,
    frame_bytes: usize,
}

impl Mraw {
    /// Opens `x.mraw` with `x.cihx`/`x.cih` beside it, or the header with its `.mraw`.
    pub fn open(path: &Path) -> Result<Self> {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        // the file named first: its partner is only looked for beside a file that exists
        std::fs::metadata(path).map_err(|e| FootageError::io(path, e))?;
        let (raw_path, header_path) = if ext == "mraw" {
            (
                path.to_path_buf(),
                partner(path, &["cihx", "cih"], "Photron header (.cihx or .cih)")?,
            )
        } else {
            (
                partner(path, &["mraw"], "Photron .mraw file")?,
                path.to_path_buf(),
            )
        };
        let header = read_header(&header_path)?;
        let file = std::fs::File::open(&raw_path).map_err(|e| FootageError::io(&raw_path, e))?;
        let len = file
            .metadata()
            .map_err(|e| FootageError::io(&raw_path, e))?
            .len() as usize;
        let frame_bytes = header.width * header.height * header.storage_bits as usize / 8;
        let expected = frame_bytes
            .checked_mul(header.frames)
            .ok_or_else(|| hdr_err(&header_path, "Total Frame", "frame count overflows"))?;
        let mut warnings = Vec::new();
        let frames = if len > expected {
            return Err(hdr_err(
                &header_path,
                "frame count",
                format!(
                    "the header describes {} frames of {}x{} at {} bits ({expected} bytes) but {} is {len} bytes",
                    header.frames,
                    header.width,
                    header.height,
                    header.storage_bits,
                    raw_path.display()
                ),
            ));
        } else if len < expected {
            let whole = len / frame_bytes;
            let msg =
                format!(
                "{} is truncated: {whole} whole frames of the {} the header lists ({} missing{})",
                raw_path.display(),
                header.frames,
                header.frames - whole,
                if !len.is_multiple_of(frame_bytes) { ", plus a partial frame" } else { "" }
            );
            if whole == 0 {
                return Err(FootageError::BadFrame {
                    path: raw_path,
                    index: 0,
                    reason: msg,
                });
            }
            warnings.push(msg);
            whole
        } else {
            header.frames
        };

        let sources = header.sources.clone();
        let (recording_rate_hz, shutter_s) = super::plausible::header_timing(
            header.recording_rate_hz,
            header.shutter_s,
            &mut warnings,
        );
        let info = FootageInfo {
            format: format!("photron-mraw-{}bit", header.storage_bits),
            path: raw_path,
            width: header.width,
            height: header.height,
            frames,
            storage_bits: header.storage_bits,
            effective_bits: header.effective_bits,
            recording_rate_hz,
            shutter_s,
            sources,
            warnings,
        };
        Ok(Mraw {
            info,
            header,
            file,
            buf: vec![0; frame_bytes],
            frame_bytes,
        })
    }
}

/// Unpacks `bytes` (whole pixels of `header`'s storage) into `pixels[range]`.
fn decode(
    header: &PhotronHeader,
    bytes: &[u8],
    pixels: &mut Pixels,
    range: std::ops::Range<usize>,
) {
    match pixels {
        Pixels::U8(p) => {
            let n = range.len();
            p[range].copy_from_slice(&bytes[..n])
        }
        Pixels::U16(p) => {
            let out = &mut p[range];
            if header.storage_bits == 12 {
                for (o, c) in out.chunks_exact_mut(2).zip(bytes.chunks_exact(3)) {
                    o[0] = ((c[0] as u16) << 4) | ((c[1] as u16) >> 4);
                    o[1] = (((c[1] & 0x0f) as u16) << 8) | c[2] as u16;
                }
            } else {
                let shift = match header.side {
                    EffectiveSide::Lower => 0,
                    EffectiveSide::Higher => 16 - header.effective_bits,
                };
                for (o, c) in out.iter_mut().zip(bytes.chunks_exact(2)) {
                    *o = u16::from_le_bytes([c[0], c[1]]) >> shift;
                }
            }
        }
    }
}

impl FrameSource for Mraw {
    fn info(&self) -> &FootageInfo {
        &self.info
    }

    fn read_rows_into(
        &mut self,
        index: usize,
        rows: std::ops::Range<usize>,
        into: &mut Frame,
    ) -> Result<()> {
        check_index(&self.info, index)?;
        let (w, h) = (self.header.width, self.header.height);
        let bits = self.header.storage_bits;
        // rows start on byte (and, packed, on pixel-pair) boundaries only for these
        let row_aligned = bits == 8 || bits == 16 || (bits == 12 && w % 2 == 0);
        let same_shape = into.width == w
            && into.height == h
            && match &into.pixels {
                Pixels::U8(p) => bits == 8 && p.len() == w * h,
                Pixels::U16(p) => bits != 8 && p.len() == w * h,
            };
        if !row_aligned || !same_shape {
            *into = self.read_frame(index)?;
            return Ok(());
        }
        let (y0, y1) = (rows.start.min(h), rows.end.min(h));
        if y0 >= y1 {
            into.index = index;
            into.time_s = time_of(index, self.info.recording_rate_hz);
            return Ok(());
        }
        let row_bytes = w * bits as usize / 8;
        let start = (index * self.frame_bytes + y0 * row_bytes) as u64;
        use std::os::unix::fs::FileExt;
        if let Pixels::U8(p) = &mut into.pixels {
            // 8-bit storage is the pixels themselves: read straight into them
            self.file
                .read_exact_at(&mut p[y0 * w..y1 * w], start)
                .map_err(|e| FootageError::io(&self.info.path, e))?;
        } else {
            let bytes = &mut self.buf[..(y1 - y0) * row_bytes];
            self.file
                .read_exact_at(bytes, start)
                .map_err(|e| FootageError::io(&self.info.path, e))?;
            decode(&self.header, bytes, &mut into.pixels, y0 * w..y1 * w);
        }
        into.index = index;
        into.time_s = time_of(index, self.info.recording_rate_hz);
        Ok(())
    }

    fn map_frames(&self, frames: std::ops::Range<usize>) -> Option<Result<MappedFrames>> {
        // 8-bit, 16-bit and packed 12-bit pixels are read as they lie; 16-bit ones whose
        // significant bits sit at the top are scaled down as they are read
        let (w, h) = (self.header.width, self.header.height);
        let layout = match (self.header.storage_bits, self.header.side) {
            (8, _) => MappedLayout::U8,
            (16, _) if cfg!(target_endian = "little") => MappedLayout::U16,
            // frames start on a byte only where a frame holds an even number of pixels
            (12, _) if (w * h).is_multiple_of(2) => MappedLayout::Packed12,
            _ => return None,
        };
        if frames.start >= frames.end || frames.end > self.info.frames {
            return Some(Err(FootageError::OutOfRange {
                path: self.info.path.clone(),
                index: frames.end.saturating_sub(1).max(frames.start),
                frames: self.info.frames,
            }));
        }
        let shift = match self.header.side {
            EffectiveSide::Higher if layout == MappedLayout::U16 => 16 - self.header.effective_bits,
            _ => 0,
        };
        Some(
            MappedFrames::map(
                &self.file,
                &self.info.path,
                0,
                frames,
                (
                    self.header.width,
                    self.header.height,
                    self.header.effective_bits,
                ),
                layout,
            )
            .map(|m| m.with_value_shift(shift)),
        )
    }

    fn read_frame(&mut self, index: usize) -> Result<Frame> {
        check_index(&self.info, index)?;
        use std::os::unix::fs::FileExt;
        let n = self.header.width * self.header.height;
        let at = (index * self.frame_bytes) as u64;
        let pixels = if self.header.storage_bits == 8 {
            let mut p = vec![0; n];
            self.file
                .read_exact_at(&mut p, at)
                .map_err(|e| FootageError::io(&self.info.path, e))?;
            Pixels::U8(p)
        } else {
            self.file
                .read_exact_at(&mut self.buf, at)
                .map_err(|e| FootageError::io(&self.info.path, e))?;
            let mut pixels = Pixels::U16(vec![0; n]);
            decode(&self.header, &self.buf, &mut pixels, 0..n);
            pixels
        };
        Ok(Frame {
            index,
            time_s: time_of(index, self.info.recording_rate_hz),
            width: self.header.width,
            height: self.header.height,
            bit_depth: self.header.effective_bits,
            pixels,
        })
    }

    fn set_recording_rate(&mut self, fps: f64) -> Option<String> {
        apply_rate(&mut self.info, fps)
    }
}

/// Writes frames as `<stem>.mraw` with a plain-XML `<stem>.cihx`, atomically.
/// `storage_bits` is 8 (U8 frames), 12 (packed) or 16 (12 effective bits, lower side, or
/// 16 where the frames use them).
pub struct MrawWriter {
    raw_tmp: PathBuf,
    raw_path: PathBuf,
    header_path: PathBuf,
    file: std::io::BufWriter<std::fs::File>,
    width: usize,
    height: usize,
    storage_bits: u32,
    effective_bits: u32,
    frames: usize,
    recording_rate_hz: f64,
    shutter_s: f64,
}

impl MrawWriter {
    pub fn create(
        stem: &Path,
        width: usize,
        height: usize,
        storage_bits: u32,
        effective_bits: u32,
        recording_rate_hz: f64,
        shutter_s: f64,
    ) -> Result<Self> {
        if ![8, 12, 16].contains(&storage_bits)
            || effective_bits == 0
            || effective_bits > storage_bits
        {
            return Err(FootageError::Unsupported {
                path: stem.to_path_buf(),
                reason: format!(
                    "cannot write {effective_bits} effective bits in {storage_bits}-bit MRAW"
                ),
            });
        }
        if storage_bits == 12 && !width.is_multiple_of(2) {
            return Err(FootageError::Unsupported {
                path: stem.to_path_buf(),
                reason: "12-bit packing needs an even width".into(),
            });
        }
        let raw_path = stem.with_extension("mraw");
        let raw_tmp = stem.with_extension("mraw.tmp");
        if let Some(d) = raw_path.parent() {
            std::fs::create_dir_all(d).map_err(|e| FootageError::io(d, e))?;
        }
        let file = std::fs::File::create(&raw_tmp).map_err(|e| FootageError::io(&raw_tmp, e))?;
        Ok(MrawWriter {
            header_path: stem.with_extension("cihx"),
            raw_tmp,
            raw_path,
            file: std::io::BufWriter::with_capacity(1 << 20, file),
            width,
            height,
            storage_bits,
            effective_bits,
            frames: 0,
            recording_rate_hz,
            shutter_s,
        })
    }

    pub fn write(&mut self, frame: &Frame) -> Result<()> {
        use std::io::Write;
        if frame.width != self.width || frame.height != self.height {
            return Err(FootageError::BadFrame {
                path: self.raw_path.clone(),
                index: frame.index,
                reason: format!(
                    "{}x{} frame in {}x{} footage",
                    frame.width, frame.height, self.width, self.height
                ),
            });
        }
        let err = |e| FootageError::io(&self.raw_tmp, e);
        let max = (1u32 << self.effective_bits) - 1;
        let value = |i: usize| -> u32 {
            match &frame.pixels {
                Pixels::U8(p) => p[i] as u32,
                Pixels::U16(p) => p[i] as u32,
            }
            .min(max)
        };
        let n = self.width * self.height;
        match self.storage_bits {
            8 => {
                let buf: Vec<u8> = (0..n).map(|i| value(i) as u8).collect();
                self.file.write_all(&buf).map_err(err)?;
            }
            12 => {
                let mut buf = Vec::with_capacity(n * 3 / 2);
                for i in (0..n).step_by(2) {
                    let (a, b) = (value(i), value(i + 1));
                    buf.push((a >> 4) as u8);
                    buf.push((((a & 0xf) << 4) | (b >> 8)) as u8);
                    buf.push((b & 0xff) as u8);
                }
                self.file.write_all(&buf).map_err(err)?;
            }
            _ => {
                let mut buf = Vec::with_capacity(n * 2);
                for i in 0..n {
                    buf.extend_from_slice(&(value(i) as u16).to_le_bytes());
                }
                self.file.write_all(&buf).map_err(err)?;
            }
        }
        self.frames += 1;
        Ok(())
    }

    pub fn finish(mut self) -> Result<PathBuf> {
        use std::io::Write;
        self.file
            .flush()
            .map_err(|e| FootageError::io(&self.raw_tmp, e))?;
        let (date, time) = civil_now();
        let xml = format!(
            "<?xml version='1.0' encoding='UTF-8'?>\n<cih>\n    <fileInfo>\n        <version>1.0</version>\n        <date>{date}</date>\n        <time>{time}</time>\n        <software>beamscope</software>\n    </fileInfo>\n    <deviceInfo>\n        <deviceName>beamscope</deviceName>\n    </deviceInfo>\n    <basicInfo>\n        <comment>written by beamscope</comment>\n        <cameraName>beamscope</cameraName>\n    </basicInfo>\n    <imageFileInfo>\n        <fileFormat>MRaw</fileFormat>\n    </imageFileInfo>\n    <imageDataInfo>\n        <resolution>\n            <width>{w}</width>\n            <height>{h}</height>\n        </resolution>\n        <colorInfo>\n            <type>Mono</type>\n            <bit>{b}</bit>\n        </colorInfo>\n        <effectiveBit>\n            <depth>{e}</depth>\n            <side>Lower</side>\n        </effectiveBit>\n    </imageDataInfo>\n    <frameInfo>\n        <recordedFrame>{n}</recordedFrame>\n        <totalFrame>{n}</totalFrame>\n        <startFrame>0</startFrame>\n    </frameInfo>\n    <recordInfo>\n        <recordRate>{r}</recordRate>\n        <shutterSpeed>{ss}</shutterSpeed>\n        <shutterSpeedNsec>{ns}</shutterSpeedNsec>\n    </recordInfo>\n</cih>\n",
            w = self.width,
            h = self.height,
            b = self.storage_bits,
            e = self.effective_bits,
            n = self.frames,
            r = self.recording_rate_hz,
            ss = (1.0 / self.shutter_s).round(),
            ns = (self.shutter_s * 1e9).round(),
        );
        std::fs::rename(&self.raw_tmp, &self.raw_path)
            .map_err(|e| FootageError::io(&self.raw_path, e))?;
        crate::io::write_atomic(&self.header_path, xml.as_bytes())
            .map_err(|e| FootageError::io(&self.header_path, e))?;
        Ok(self.raw_path.clone())
    }
}

impl Drop for MrawWriter {
    /// A writer dropped unfinished leaves nothing behind (after `finish` the temporary
    /// name no longer exists).
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.raw_tmp);
    }
}

/// Today's date and time (UTC) as Photron writes them: `2026/12/12`, `08:13`.
fn civil_now() -> (String, String) {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // days since 1970-01-01 to a proleptic Gregorian date (Hinnant's algorithm)
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    (
        format!("{year}/{month}/{day}"),
        format!("{:02}:{:02}", rem / 3600, (rem % 3600) / 60),
    )
}
