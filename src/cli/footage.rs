//! `beamscope probe` and `beamscope frame`: what a footage file holds, and one frame of it.

use crate::footage::{self, sequence};
use anyhow::Context;
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args, Debug)]
pub struct ProbeArgs {
    /// Footage: .mraw/.cih/.cihx, .cine, a folder or glob of TIFF/PNG images, or a video.
    pub footage: PathBuf,
    /// Recording rate in frames/s, where the file has none (or to override it).
    #[arg(long)]
    pub fps: Option<f64>,
}

#[derive(Args, Debug)]
pub struct FrameArgs {
    /// Footage: .mraw/.cih/.cihx, .cine, a folder or glob of TIFF/PNG images, or a video.
    pub footage: PathBuf,
    /// Index of the frame, from 0.
    #[arg(short, long, default_value_t = 0)]
    pub index: usize,
    /// The PNG to write.
    #[arg(short, long)]
    pub out: PathBuf,
}

pub fn probe(a: ProbeArgs) -> anyhow::Result<ExitCode> {
    let mut src = footage::open(&a.footage)?;
    if let Some(fps) = a.fps {
        if !(fps.is_finite() && fps > 0.0) {
            anyhow::bail!("--fps must be positive, got {fps}");
        }
        src.set_recording_rate(fps);
    }
    println!("{}", serde_json::to_string_pretty(src.info())?);
    Ok(ExitCode::SUCCESS)
}

pub fn frame(a: FrameArgs) -> anyhow::Result<ExitCode> {
    let mut src = footage::open(&a.footage)?;
    let mut f = src.read_frame(a.index)?;
    // 10-, 12- and 14-bit samples fill only the bottom of a 16-bit PNG's range, which a
    // viewer shows black: shifted up to its top bits (the picture, not the raw values)
    let scaled_from = match &mut f.pixels {
        footage::Pixels::U16(px) if f.bit_depth > 8 && f.bit_depth < 16 => {
            let shift = 16 - f.bit_depth;
            for v in px.iter_mut() {
                *v = v
                    .checked_shl(shift)
                    .filter(|s| *s >> shift == *v)
                    .unwrap_or(u16::MAX);
            }
            Some(f.bit_depth)
        }
        _ => None,
    };
    let ext = a
        .out
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let fmt = if ext == "tif" || ext == "tiff" {
        sequence::ImageFormat::Tiff
    } else {
        sequence::ImageFormat::Png
    };
    sequence::write_image(&f, &a.out, fmt)
        .with_context(|| format!("writing {}", a.out.display()))?;
    eprintln!(
        "frame {} ({}x{}, {}-bit{}) -> {}",
        f.index,
        f.width,
        f.height,
        f.bit_depth,
        if scaled_from.is_some() {
            ", scaled to the PNG's 16 bits for viewing"
        } else {
            ""
        },
        a.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
