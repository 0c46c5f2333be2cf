//! What each fuzz target does with one input, shared by the cargo-fuzz targets in
//! `fuzz/fuzz_targets/` and by the integration test that replays the committed corpus
//! (`tests/integration/fuzz_corpus.rs`), so CI runs every input the fuzzer kept. Each body
//! must return, never panic: an input is either read or refused with an error.

use beamscope::footage::{Frame, FrameSource, Pixels};
use std::path::Path;

/// Text `.cih` headers.
pub fn cih_text(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let _ = beamscope::footage::photron::parse_cih_text(Path::new("fuzz.cih"), &text);
}

/// `.cihx` headers, plain XML or wrapped in the binary form newer software writes.
pub fn cihx(data: &[u8]) {
    let _ = beamscope::footage::photron::parse_cihx(Path::new("fuzz.cihx"), data);
}

/// Whole `.cine` files: header, offset table and frame decoding. The bytes are written to
/// a file because the reader maps it; the first, middle, last and one frame beyond it are
/// read (decoding and the range check).
pub fn cine_file(data: &[u8]) {
    use std::io::Write;
    let mut file = tempfile::Builder::new().suffix(".cine").tempfile().unwrap();
    file.write_all(data).unwrap();
    file.flush().unwrap();
    if let Ok(mut cine) = beamscope::footage::cine::Cine::open(file.path()) {
        let frames = cine.info().frames;
        for i in [0, frames / 2, frames.saturating_sub(1), frames] {
            let _ = cine.read_frame(i);
        }
    }
}

/// A Photron header with its `.mraw`: the header's claims against the raw file's size
/// (truncation, contradiction), whole and partial frame reads and mapped windows. Input: a
/// byte choosing `.cihx` or `.cih`, two bytes of header length, the header, the raw bytes.
pub fn mraw_files(data: &[u8]) {
    let Some((kind, header, raw)) = tagged_chunk(data) else {
        return;
    };
    let ext = if kind.is_multiple_of(2) {
        "cihx"
    } else {
        "cih"
    };
    let dir = tempfile::tempdir().unwrap();
    let stem = dir.path().join("f");
    std::fs::write(stem.with_extension(ext), header).unwrap();
    std::fs::write(stem.with_extension("mraw"), raw).unwrap();
    let Ok(mut mraw) = beamscope::footage::photron::Mraw::open(&stem.with_extension("mraw")) else {
        return;
    };
    let (frames, height) = (mraw.info().frames, mraw.info().height);
    for i in [0, frames.saturating_sub(1), frames] {
        if let Ok(mut f) = mraw.read_frame(i) {
            let _ = mraw.read_rows_into(i, height / 3..height, &mut f);
        }
    }
    if let Some(Ok(w)) = mraw.map_frames(0..frames.min(2)) {
        let _ = w.pixels(0).is_some();
    }
}

/// What a target does with one input.
pub type Body = fn(&[u8]);

/// The inputs' common framing: a kind byte, a little-endian u16 length (cut to what is
/// there), that many bytes; then the rest. None where fewer than three bytes remain.
fn tagged_chunk(data: &[u8]) -> Option<(u8, &[u8], &[u8])> {
    let (&kind, rest) = data.split_first()?;
    let len = u16::from_le_bytes([*rest.first()?, *rest.get(1)?]) as usize;
    let body = &rest[2..];
    let (chunk, tail) = body.split_at(len.min(body.len()));
    Some((kind, chunk, tail))
}

/// Every target by name, for the corpus replay.
pub const TARGETS: &[(&str, Body)] = &[
    ("cih_text", cih_text),
    ("cihx", cihx),
    ("cine_file", cine_file),
    ("mraw_files", mraw_files),
    ("manifest", manifest),
    ("image_sequence", image_sequence),
    ("extract_frames", extract_frames),
];

/// The manifest reader on any text.
pub fn manifest(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("/nonexistent/beamscope-fuzz/manifest.toml");
    if let Ok(m) = beamscope::experiment::manifest::Manifest::parse(text, path) {
        // what it read writes back and reads again
        let _ = beamscope::experiment::manifest::Manifest::parse(&m.to_toml(), path);
    }
}

/// An image sequence of up to four files: per file a byte choosing PNG or TIFF and two
/// bytes of length, then its bytes. Opened as a folder, every frame read whole and in part.
pub fn image_sequence(data: &[u8]) {
    let dir = tempfile::tempdir().unwrap();
    let mut rest = data;
    for i in 0..4 {
        let Some((kind, file, tail)) = tagged_chunk(rest) else {
            break;
        };
        let ext = if kind.is_multiple_of(2) { "png" } else { "tif" };
        std::fs::write(
            dir.path()
                .join(format!("f_{:04}.{ext}", 2 * i + (kind as usize >> 7))),
            file,
        )
        .unwrap();
        rest = tail;
    }
    let Ok(mut seq) = beamscope::footage::open(dir.path()) else {
        return;
    };
    let (frames, height) = (seq.info().frames, seq.info().height);
    for i in 0..=frames {
        if let Ok(mut f) = seq.read_frame(i) {
            let _ = seq.read_rows_into(i, height / 2..height, &mut f);
        }
    }
}

/// Extraction on arbitrary pixels: two bytes give the frame size (16 to 79 px a side), the
/// rest are 8-bit pixels, frame after frame (at least three frames, the input repeated to
/// fill them, at most twelve). Extraction finds a beam or says why not.
pub fn extract_frames(data: &[u8]) {
    if data.len() < 3 {
        return;
    }
    let (w, h) = (16 + data[0] as usize % 64, 16 + data[1] as usize % 64);
    let pixels = &data[2..];
    let frames = (pixels.len() / (w * h)).clamp(3, 12);
    let dir = tempfile::tempdir().unwrap();
    let stem = dir.path().join("frames");
    let Ok(mut writer) =
        beamscope::footage::photron::MrawWriter::create(&stem, w, h, 8, 8, 1000.0, 1e-4)
    else {
        return;
    };
    for k in 0..frames {
        let frame: Vec<u8> = (0..w * h)
            .map(|i| pixels[(k * w * h + i) % pixels.len()])
            .collect();
        let frame = Frame {
            index: k,
            time_s: None,
            width: w,
            height: h,
            bit_depth: 8,
            pixels: Pixels::U8(frame),
        };
        if writer.write(&frame).is_err() {
            return;
        }
    }
    let Ok(path) = writer.finish() else {
        return;
    };
    let Ok(src) = beamscope::footage::open(&path) else {
        return;
    };
    let opts = beamscope::extract::ExtractOptions {
        length_mm: 10.0,
        ..Default::default()
    };
    let _ = beamscope::extract::extract(src, &opts, |_, _| {});
}
