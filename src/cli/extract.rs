//! `beamscope extract FOOTAGE...`: per footage file `<stem>.frames.csv`, `<stem>.shapes.csv`
//! and `<stem>.summary.json`. A file that fails is reported and the others still run.

use crate::extract::{extract, ExtractOptions, Method};
use crate::footage;
use crate::io::write_atomic;
use crate::records::{frames_csv, shapes_csv, FrameStatus};
use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Args, Debug)]
pub struct ExtractArgs {
    #[arg(required = true)]
    pub footage: Vec<PathBuf>,
    #[arg(long, value_enum, default_value_t = Method::Auto)]
    pub method: Method,
    /// Recording rate, frames/s (required where the footage has none).
    #[arg(long)]
    pub fps: Option<f64>,
    #[arg(long, conflicts_with = "length_mm")]
    pub mm_per_px: Option<f64>,
    /// Beam length for inferring the scale (default: the reference beam, 81.5 mm).
    #[arg(long)]
    pub length_mm: Option<f64>,
    /// Detector smoothing scale, px.
    #[arg(long, default_value_t = 1.2)]
    pub sigma_px: f64,
    /// Search band half-width around the prediction, px.
    #[arg(long, default_value_t = 4.0)]
    pub band_px: f64,
    #[arg(long, default_value = "out/extract")]
    pub out: PathBuf,
}

pub fn stem_of(p: &Path) -> String {
    let name = p
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "footage".into());
    match p.extension() {
        Some(_) if !p.is_dir() => p.file_stem().unwrap().to_string_lossy().into_owned(),
        _ => name.replace(['*', '?'], "_"),
    }
}

pub fn run(a: ExtractArgs) -> anyhow::Result<ExitCode> {
    let opts = ExtractOptions {
        method: a.method,
        fps: a.fps,
        mm_per_px: a.mm_per_px,
        length_mm: a.length_mm.unwrap_or(81.5),
        sigma_px: a.sigma_px,
        band_px: a.band_px,
        ..Default::default()
    };
    let mut failures = 0;
    for path in &a.footage {
        match extract_one(
            path,
            &opts,
            &a.out,
            a.length_mm.is_none() && a.mm_per_px.is_none(),
        ) {
            Ok(()) => {}
            Err(e) => {
                failures += 1;
                eprintln!("beamscope extract: error: {e:#}");
            }
        }
    }
    Ok(if failures > 0 {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}

fn extract_one(
    path: &Path,
    opts: &ExtractOptions,
    out: &Path,
    default_length: bool,
) -> anyhow::Result<()> {
    let src = footage::open(path)?;
    let info = src.info().clone();
    let bar = ProgressBar::new(info.frames as u64);
    if !crate::cli::progress::interactive() {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} frames {per_sec} ETA {eta}")
            .unwrap(),
    );
    bar.set_prefix(stem_of(path));
    let ex = extract(src, opts, |d, _| bar.set_position(d as u64))
        .with_context(|| format!("extracting {}", path.display()))?;
    bar.finish_and_clear();
    let stem = stem_of(path);
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let count = |s: FrameStatus| ex.frames.iter().filter(|r| r.status == s).count();
    write_atomic(
        &out.join(format!("{stem}.frames.csv")),
        frames_csv(&ex.frames).as_bytes(),
    )?;
    write_atomic(
        &out.join(format!("{stem}.shapes.csv")),
        shapes_csv(&ex.shapes).as_bytes(),
    )?;
    let ends: Vec<f64> = ex.end_minus_length_px.iter().flatten().copied().collect();
    let summary = json!({
        "footage": path,
        "format": info.format,
        "frames": info.frames,
        "width": info.width,
        "height": info.height,
        "footage_warnings": info.warnings,
        "method": opts.method,
        "method_note": ex.method_note,
        "options": opts,
        "beam_length_mm": opts.length_mm,
        "beam_length_source": if default_length { "reference beam (no --length-mm or --mm-per-px given)" } else { "given" },
        "recording_rate_hz": ex.fps,
        "recording_rate_source": ex.fps_source,
        "scale": ex.scale,
        "setup": ex.setup,
        "status_counts": { "ok": count(FrameStatus::Ok), "low_quality": count(FrameStatus::LowQuality), "lost": count(FrameStatus::Lost) },
        "detected_end_minus_length_px": {
            "median": if ends.is_empty() { None } else { let mut v = ends.clone(); v.sort_by(|a, b| a.total_cmp(b)); Some(v[v.len() / 2]) },
        },
        "seconds": ex.seconds,
        "frames_per_second": info.frames as f64 / ex.seconds.max(1e-9),
        "steady_state": serde_json::Value::Null,
    });
    write_atomic(
        &out.join(format!("{stem}.summary.json")),
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    eprintln!(
        "beamscope extract: {}: {} frames ({} ok, {} low quality, {} lost) at {:.0} frames/s, scale {:.5} mm/px ({}) -> {}",
        path.display(),
        info.frames,
        count(FrameStatus::Ok),
        count(FrameStatus::LowQuality),
        count(FrameStatus::Lost),
        info.frames as f64 / ex.seconds.max(1e-9),
        ex.scale.mm_per_px,
        ex.scale.source,
        out.join(format!("{stem}.frames.csv")).display()
    );
    Ok(())
}
