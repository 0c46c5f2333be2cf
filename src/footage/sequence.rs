//! TIFF and PNG image sequences: a folder, a glob (`frames/img_*.tif`) or a single image.
//! Files are ordered by the last number in their name (frame_2 before frame_10) and decoded
//! one at a time. Images carry no recording rate: it comes from `--fps` or the manifest.

use super::{
    apply_rate, check_index, time_of, FootageError, FootageInfo, Frame, FrameSource, Pixels, Result,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn is_image(p: &Path) -> bool {
    matches!(
        p.extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .as_deref(),
        Some("png" | "tif" | "tiff")
    )
}

/// Matches `*` and `?` against a file name, byte by byte. On a mismatch only the last `*`
/// is retried one byte further, which is all a pattern without character classes needs:
/// at most pattern × name steps, where trying every split of every star took seconds for
/// seven stars against a long name.
fn glob_match(pattern: &[u8], name: &[u8]) -> bool {
    let (mut p, mut n) = (0, 0);
    let mut star: Option<(usize, usize)> = None;
    while n < name.len() {
        match pattern.get(p) {
            Some(b'*') => {
                star = Some((p, n));
                p += 1;
            }
            Some(&c) if c == b'?' || c == name[n] => {
                p += 1;
                n += 1;
            }
            _ => match star {
                Some((sp, sn)) => {
                    p = sp + 1;
                    n = sn + 1;
                    star = Some((sp, sn + 1));
                }
                None => return false,
            },
        }
    }
    pattern[p..].iter().all(|&c| c == b'*')
}

/// The last run of digits in the file stem, for numeric ordering.
fn frame_number(p: &Path) -> Option<u64> {
    let stem = p.file_stem()?.to_string_lossy().into_owned();
    let digits: String = stem
        .chars()
        .rev()
        .skip_while(|c| !c.is_ascii_digit())
        .take_while(|c| c.is_ascii_digit())
        .collect::<Vec<_>>()
        .into_iter()
        .rev()
        .collect();
    digits.parse().ok()
}

/// Whether the path's file name holds a wildcard.
pub(crate) fn is_glob(path: &Path) -> bool {
    path.file_name().is_some_and(|n| {
        n.as_encoded_bytes()
            .iter()
            .any(|b| matches!(b, b'*' | b'?'))
    })
}

/// Lists the images of a folder, glob or single file, in frame order.
pub fn list_images(path: &Path) -> Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = if is_glob(path) {
        let dir = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let pat = path.file_name().unwrap_or_default().as_encoded_bytes();
        let rd = std::fs::read_dir(dir).map_err(|e| FootageError::io(dir, e))?;
        rd.filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.file_name()
                    .is_some_and(|n| glob_match(pat, n.as_encoded_bytes()))
            })
            .filter(|p| is_image(p))
            .collect()
    } else if path.is_dir() {
        let rd = std::fs::read_dir(path).map_err(|e| FootageError::io(path, e))?;
        rd.filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| is_image(p))
            .collect()
    } else if path.exists() {
        vec![path.to_path_buf()]
    } else {
        return Err(FootageError::io(
            path,
            std::io::Error::from(std::io::ErrorKind::NotFound),
        ));
    };
    files.sort_by(|a, b| frame_number(a).cmp(&frame_number(b)).then_with(|| a.cmp(b)));
    if files.is_empty() {
        return Err(FootageError::Unsupported {
            path: path.to_path_buf(),
            reason: "no PNG or TIFF images found".into(),
        });
    }
    Ok(files)
}

pub struct ImageSequence {
    info: FootageInfo,
    files: Vec<PathBuf>,
    /// Each file's frame number counted from the first, where the numbering has gaps.
    numbers: Option<Vec<u64>>,
}

/// The sequence's numbering: `None` where it runs without a gap (or the names carry no
/// numbers), else each file's number counted from the first and a warning naming the gaps.
/// Two files with one number are an error: which comes first is unknowable.
fn numbering(path: &Path, files: &[PathBuf]) -> Result<(Option<Vec<u64>>, Option<String>)> {
    let Some(numbers) = files
        .iter()
        .map(|f| frame_number(f))
        .collect::<Option<Vec<u64>>>()
    else {
        return Ok((None, None));
    };
    let mut gaps: Vec<(u64, u64)> = Vec::new();
    for (i, pair) in numbers.windows(2).enumerate() {
        if pair[1] == pair[0] {
            return Err(FootageError::Unsupported {
                path: path.to_path_buf(),
                reason: format!(
                    "{} and {} carry the same frame number {}",
                    files[i].display(),
                    files[i + 1].display(),
                    pair[0]
                ),
            });
        }
        if pair[1] > pair[0] + 1 {
            gaps.push((pair[0] + 1, pair[1]));
        }
    }
    if gaps.is_empty() {
        return Ok((None, None));
    }
    let missing: u64 = gaps.iter().map(|(a, b)| b - a).sum();
    let listed: Vec<String> = gaps
        .iter()
        .take(5)
        .map(|&(a, b)| {
            if b == a + 1 {
                format!("{a}")
            } else {
                format!("{a}-{}", b - 1)
            }
        })
        .collect();
    let note = format!(
        "{missing} frame(s) missing from the numbering ({}{}): times follow the file numbers",
        listed.join(", "),
        if gaps.len() > 5 { ", …" } else { "" }
    );
    let first = numbers[0];
    Ok((
        Some(numbers.iter().map(|n| n - first).collect()),
        Some(note),
    ))
}

fn decode(path: &Path, index: usize) -> Result<(usize, usize, u32, Pixels)> {
    use image::ImageDecoder;
    let bad = |e: image::ImageError| FootageError::BadFrame {
        path: path.to_path_buf(),
        index,
        reason: e.to_string(),
    };
    let decoder = image::ImageReader::open(path)
        .map_err(|e| FootageError::io(path, e))?
        .with_guessed_format()
        .map_err(|e| FootageError::io(path, e))?
        .into_decoder()
        .map_err(bad)?;
    // the size the image claims, checked before its pixels are allocated
    let (w, h) = decoder.dimensions();
    super::check_frame_size(path, "image size", w as usize, h as usize)?;
    let img = image::DynamicImage::from_decoder(decoder).map_err(bad)?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    Ok(match img {
        image::DynamicImage::ImageLuma8(b) => (w, h, 8, Pixels::U8(b.into_raw())),
        image::DynamicImage::ImageLuma16(b) => (w, h, 16, Pixels::U16(b.into_raw())),
        other if other.color().bytes_per_pixel() / other.color().channel_count().max(1) == 2 => {
            (w, h, 16, Pixels::U16(other.into_luma16().into_raw()))
        }
        other => (w, h, 8, Pixels::U8(other.into_luma8().into_raw())),
    })
}

impl ImageSequence {
    pub fn open(path: &Path) -> Result<Self> {
        let files = list_images(path)?;
        let (numbers, gap_note) = numbering(path, &files)?;
        let (width, height, bits, _) = decode(&files[0], 0)?;
        let mut sources = BTreeMap::new();
        sources.insert("frames".into(), "number of image files".into());
        sources.insert(
            "width".into(),
            format!("first image {}", files[0].display()),
        );
        sources.insert("bits".into(), "first image".into());
        Ok(ImageSequence {
            info: FootageInfo {
                format: format!("image-sequence-{bits}bit"),
                path: path.to_path_buf(),
                width,
                height,
                frames: files.len(),
                storage_bits: bits,
                effective_bits: bits,
                recording_rate_hz: None,
                shutter_s: None,
                sources,
                warnings: gap_note.into_iter().collect(),
            },
            files,
            numbers,
        })
    }

    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }
}

impl FrameSource for ImageSequence {
    fn info(&self) -> &FootageInfo {
        &self.info
    }

    fn read_frame(&mut self, index: usize) -> Result<Frame> {
        check_index(&self.info, index)?;
        let path = &self.files[index];
        let (w, h, bits, pixels) = decode(path, index)?;
        if (w, h) != (self.info.width, self.info.height) || bits != self.info.storage_bits {
            return Err(FootageError::BadFrame {
                path: path.clone(),
                index,
                reason: format!(
                    "{w}x{h} {bits}-bit image in a {}x{} {}-bit sequence",
                    self.info.width, self.info.height, self.info.storage_bits
                ),
            });
        }
        let recorded = self.numbers.as_ref().map_or(index, |n| n[index] as usize);
        Ok(Frame {
            index,
            time_s: time_of(recorded, self.info.recording_rate_hz),
            width: w,
            height: h,
            bit_depth: bits,
            pixels,
        })
    }

    fn set_recording_rate(&mut self, fps: f64) -> Option<String> {
        apply_rate(&mut self.info, fps)
    }

    fn recorded_numbers(&self) -> Option<Vec<u64>> {
        self.numbers.clone()
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    Png,
    Tiff,
}

/// Writes one frame as an 8- or 16-bit grey PNG or TIFF, atomically.
pub fn write_image(frame: &Frame, path: &Path, format: ImageFormat) -> Result<()> {
    let fmt = match format {
        ImageFormat::Png => image::ImageFormat::Png,
        ImageFormat::Tiff => image::ImageFormat::Tiff,
    };
    let (w, h) = (frame.width as u32, frame.height as u32);
    let img = match &frame.pixels {
        Pixels::U8(p) => image::DynamicImage::ImageLuma8(
            image::GrayImage::from_raw(w, h, p.clone()).expect("size"),
        ),
        Pixels::U16(p) => image::DynamicImage::ImageLuma16(
            image::ImageBuffer::from_raw(w, h, p.clone()).expect("size"),
        ),
    };
    let mut buf = std::io::Cursor::new(Vec::new());
    img.write_to(&mut buf, fmt)
        .map_err(|e| FootageError::BadFrame {
            path: path.to_path_buf(),
            index: frame.index,
            reason: e.to_string(),
        })?;
    crate::io::write_atomic(path, buf.get_ref()).map_err(|e| FootageError::io(path, e))
}

/// Writes frames as `dir/frame_000000.png` (or `.tif`), numbered by frame index.
pub fn write_sequence<'a>(
    frames: impl IntoIterator<Item = &'a Frame>,
    dir: &Path,
    format: ImageFormat,
) -> Result<Vec<PathBuf>> {
    let ext = match format {
        ImageFormat::Png => "png",
        ImageFormat::Tiff => "tif",
    };
    let mut out = Vec::new();
    for f in frames {
        let p = dir.join(format!("frame_{:06}.{ext}", f.index));
        write_image(f, &p, format)?;
        out.push(p);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn glob_and_numeric_order() {
        assert!(glob_match(b"img_*.tif", b"img_0010.tif"));
        assert!(!glob_match(b"img_*.tif", b"img_0010.png"));
        assert!(glob_match(b"f?.png", b"f1.png"));
        assert!(glob_match(b"*", b""));
        assert!(glob_match(b"a*b*c", b"aXbYbZc"));
        assert!(!glob_match(b"a*b*c", b"aXbYbZ"));
        assert!(!glob_match(b"?", b""));
        assert!(glob_match(b"**.png", b".png"));
        let mut v = [
            PathBuf::from("frame_10.png"),
            PathBuf::from("frame_2.png"),
            PathBuf::from("frame_1.png"),
        ];
        v.sort_by_key(|p| frame_number(p));
        assert_eq!(v[0], PathBuf::from("frame_1.png"));
        assert_eq!(v[1], PathBuf::from("frame_2.png"));
    }
}
