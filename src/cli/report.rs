//! `beamscope report MANIFEST --out DIR`: redraws the figures, the overlay videos and
//! `report.html` from a results folder that `frf`/`calibrate`/`run` wrote.

use crate::cli::frf::load_manifest;
use crate::experiment::manifest::Manifest;
use crate::report::{build_report, ReportOptions, ReportResult};
use clap::Args;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Args, Debug, Clone)]
pub struct ReportArgs {
    /// The experiment's manifest (TOML): beam, camera, levels and their runs.
    pub manifest: PathBuf,
    /// The results folder (the `--out` of `run`, `frf` or `calibrate`).
    #[arg(short, long, default_value = crate::results::DEFAULT_RESULTS_DIR)]
    pub out: PathBuf,
    /// Leave out the overlay videos (the slowest part).
    #[arg(long)]
    pub no_overlays: bool,
    /// Playback rate of the overlay videos, frames per second.
    #[arg(long, default_value_t = 30.0)]
    pub overlay_fps: f64,
}

/// Builds the report, prints where it is and what went wrong on the way.
pub fn report_manifest(
    manifest: &Manifest,
    out: &Path,
    notes: &[String],
    opts: &ReportOptions,
) -> anyhow::Result<ReportResult> {
    let bar = crate::cli::progress::spinner("report");
    let result = build_report(manifest, out, notes, opts, |m| {
        bar.set_message(m.to_string());
        bar.tick();
    });
    bar.finish_and_clear();
    let result = result?;
    eprintln!(
        "beamscope report: {} figures, {} overlay videos, {} failed runs and {} other problems listed -> {}",
        result.figures.len(),
        result.overlays.len(),
        result.failed_runs,
        result.problems.len(),
        result.html.display()
    );
    Ok(result)
}

pub fn run(a: ReportArgs) -> anyhow::Result<ExitCode> {
    let manifest = load_manifest(&a.manifest)?;
    let opts = ReportOptions {
        overlays: !a.no_overlays,
        overlay_playback_fps: a.overlay_fps,
        ..Default::default()
    };
    if !(a.overlay_fps.is_finite() && a.overlay_fps > 0.0) {
        anyhow::bail!(
            "--overlay-fps must be a positive number, got {}",
            a.overlay_fps
        );
    }
    report_manifest(&manifest, &a.out, &[], &opts)?;
    Ok(ExitCode::SUCCESS)
}

#[derive(Args, Debug, Clone)]
pub struct BenchChartsArgs {
    /// The folder holding extract.json and solver.json (written by scripts/bench.sh).
    #[arg(long, default_value = "bench")]
    pub bench: PathBuf,
}

/// Draws the speed-against-accuracy charts of the benchmark results beside them, as PNG,
/// SVG and the plotted numbers: `bench_extract.*`, `bench_solver.*`, `bench_axis.*` and
/// `bench_calibration.*`.
pub fn bench_charts(a: BenchChartsArgs) -> anyhow::Result<ExitCode> {
    use crate::report::{bench_charts, plot::write_figure};
    let mut failed = false;
    for (json, draw) in [
        (
            "extract.json",
            bench_charts::bench_extract as fn(&Path) -> anyhow::Result<_>,
        ),
        ("solver.json", bench_charts::bench_solver),
        ("axis.json", bench_charts::bench_axis),
        ("calibration.json", bench_charts::bench_calibration),
    ] {
        let path = a.bench.join(json);
        match draw(&path).and_then(|fig| write_figure(&fig, &a.bench)) {
            Ok(w) => eprintln!("beamscope bench-charts: {}", w.png.display()),
            Err(e) => {
                failed = true;
                eprintln!("beamscope bench-charts: error: {e:#}");
            }
        }
    }
    Ok(if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}
