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
    let f = src.read_frame(a.index)?;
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
        "frame {} ({}x{}, {}-bit) -> {}",
        f.index,
        f.width,
        f.height,
        f.bit_depth,
        a.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
