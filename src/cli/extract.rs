//! `beamscope extract FOOTAGE...`: per footage file `<stem>.frames.csv`, `<stem>.shapes.csv`
//! and `<stem>.summary.json`. A file that fails is reported and the others still run.

use crate::extract::files::extract_to_dir;
use crate::extract::hints::Hints;
use crate::extract::{ExtractOptions, Method};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Args, Debug)]
pub struct ExtractArgs {
    /// Footage files: .mraw/.cih/.cihx, .cine, folders or globs of TIFF/PNG images, videos.
    #[arg(required = true)]
    pub footage: Vec<PathBuf>,
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Search band half-width around the prediction, px.
    #[arg(long, default_value_t = 4.0)]
    pub band_px: f64,
    /// Spacing of the tracker's search stations along the beam, px.
    #[arg(long, default_value_t = 1.5)]
    pub station_px: f64,
    /// Folder for `<stem>.frames.csv`, `.shapes.csv`, `.root_px.csv` and `.summary.json`.
    #[arg(short, long, default_value = "out/extract")]
    pub out: PathBuf,
    #[command(flatten)]
    pub hints: Hints,
}

/// How a footage file is measured: the method, the rate, the scale and the beam's length,
/// shared by `extract` and `setup`.
#[derive(Args, Debug, Clone)]
pub struct SceneArgs {
    /// Detection method: `ridge` (Steger's line detector), `canny` (the reference paper's
    /// edges), or `auto`, which chooses between them and fits the detector scale.
    #[arg(short, long, value_enum, default_value_t = Method::Auto)]
    pub method: Method,
    /// Recording rate, frames/s (required where the footage has none).
    #[arg(short, long)]
    pub fps: Option<f64>,
    /// Image scale, mm/px (default: inferred from the beam's length).
    #[arg(long)]
    pub mm_per_px: Option<f64>,
    /// The beam's free length, mm: where the tip is taken, and with no --mm-per-px what
    /// the scale is inferred from (default: the reference beam, 81.5 mm).
    #[arg(long)]
    pub length_mm: Option<f64>,
    /// Detector smoothing scale, px.
    #[arg(long, default_value_t = 1.2)]
    pub sigma_px: f64,
}

impl SceneArgs {
    /// The extract options these give, with the hints.
    pub fn options(&self, hints: &Hints) -> ExtractOptions {
        ExtractOptions {
            method: self.method,
            fps: self.fps,
            mm_per_px: self.mm_per_px,
            length_mm: self.length_mm.unwrap_or(81.5),
            sigma_px: self.sigma_px,
            hints: hints.clone(),
            ..Default::default()
        }
    }
}

pub use crate::extract::files::stem_of;

pub fn run(a: ExtractArgs) -> anyhow::Result<ExitCode> {
    let opts = ExtractOptions {
        band_px: a.band_px,
        station_px: a.station_px,
        ..a.scene.options(&a.hints)
    };
    let mut failures = 0;
    // two footage files of one stem would write the same results: the later is refused
    let mut writers: std::collections::HashMap<String, &Path> = Default::default();
    for path in &a.footage {
        let stem = stem_of(path);
        if let Some(first) = writers.get(&stem) {
            failures += 1;
            eprintln!(
                "beamscope extract: error: {}: its results would be {}, which {} is writing: give it its own folder (-o), or use a manifest, which names runs by their paths",
                path.display(),
                a.out.join(format!("{stem}.*")).display(),
                first.display()
            );
            continue;
        }
        writers.insert(stem, path);
        match extract_one(path, &opts, &a.out, a.scene.length_mm.is_none()) {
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
    let bar = ProgressBar::new(0);
    if !crate::cli::progress::interactive() {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} frames {per_sec} ETA {eta}")
            .unwrap(),
    );
    bar.set_prefix(stem_of(path));
    let note = if default_length {
        "reference beam (no --length-mm given)"
    } else {
        "given (--length-mm)"
    };
    let r = extract_to_dir(path, opts, out, note, |d, n| {
        bar.set_length(n as u64);
        bar.set_position(d as u64)
    })?;
    bar.finish_and_clear();
    eprintln!(
        "beamscope extract: {}: {} frames ({} ok, {} low quality, {} lost) at {:.0} frames/s, scale {:.5} mm/px ({}) -> {}",
        path.display(),
        r.frames,
        r.ok,
        r.low_quality,
        r.lost,
        r.frames_per_second,
        r.mm_per_px,
        r.scale_source,
        r.outputs.frames_csv.display()
    );
    for n in &r.footage_notes {
        eprintln!("beamscope extract: warning: {}: {n}", path.display());
    }
    Ok(())
}
