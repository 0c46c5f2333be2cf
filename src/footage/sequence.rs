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

/// Matches `*` and `?` against a file name.
fn glob_match(pattern: &[u8], name: &[u8]) -> bool {
    match (pattern.first(), name.first()) {
        (None, None) => true,
        (Some(b'*'), _) => {
            glob_match(&pattern[1..], name) || (!name.is_empty() && glob_match(pattern, &name[1..]))
        }
        (Some(b'?'), Some(_)) => glob_match(&pattern[1..], &name[1..]),
        (Some(a), Some(b)) if a == b => glob_match(&pattern[1..], &name[1..]),
        _ => false,
    }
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

/// Lists the images of a folder, glob or single file, in frame order.
pub fn list_images(path: &Path) -> Result<Vec<PathBuf>> {
    let s = path.to_string_lossy();
    let mut files: Vec<PathBuf> = if s.contains('*') || s.contains('?') {
        let dir = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let pat = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let rd = std::fs::read_dir(dir).map_err(|e| FootageError::io(dir, e))?;
        rd.filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.file_name()
                    .map(|n| glob_match(pat.as_bytes(), n.to_string_lossy().as_bytes()))
                    .unwrap_or(false)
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
}

fn decode(path: &Path, index: usize) -> Result<(usize, usize, u32, Pixels)> {
    let img = image::ImageReader::open(path)
        .map_err(|e| FootageError::io(path, e))?
        .with_guessed_format()
        .map_err(|e| FootageError::io(path, e))?
        .decode()
        .map_err(|e| FootageError::BadFrame {
            path: path.to_path_buf(),
            index,
            reason: e.to_string(),
        })?;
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
                warnings: Vec::new(),
            },
            files,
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
        Ok(Frame {
            index,
            time_s: time_of(index, self.info.recording_rate_hz),
            width: w,
            height: h,
            bit_depth: bits,
            pixels,
        })
    }

    fn set_recording_rate(&mut self, fps: f64) -> Option<String> {
        apply_rate(&mut self.info, fps)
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
