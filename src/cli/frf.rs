//! `beamscope frf MANIFEST --out DIR`: extract every run (skipping those up to date),
//! find each run's steady state and write `frf.csv` with one row per run.

use crate::experiment::batch::{process, BatchResult, BatchSettings};
use crate::experiment::frf::RunStatus;
use crate::experiment::manifest::Manifest;
use crate::experiment::steady::SteadySettings;
use crate::extract::{ExtractOptions, Method};
use clap::Args;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Args, Debug, Clone)]
pub struct FrfArgs {
    /// The experiment's manifest (TOML): beam, camera, levels and their runs.
    pub manifest: PathBuf,
    /// Results folder: runs/ and frf.csv go here.
    #[arg(short, long, default_value = crate::results::DEFAULT_RESULTS_DIR)]
    pub out: PathBuf,
    /// Detection method for every run (see `beamscope extract --help`).
    #[arg(short, long, value_enum, default_value_t = Method::Auto)]
    pub method: Method,
    /// Largest cycle-to-cycle change of the peak amplitudes in a steady state (relative).
    #[arg(long, default_value_t = 0.01)]
    pub steady_tolerance: f64,
    /// Re-extract every run even where its outputs are up to date.
    #[arg(long)]
    pub force: bool,
}

/// Runs the batch and prints one line per run that is not `ok`. Returns the batch and
/// whether every run and level is usable.
pub fn run_batch(a: &FrfArgs, manifest: &Manifest) -> anyhow::Result<(BatchResult, bool)> {
    for p in &manifest.problems {
        eprintln!("beamscope frf: {}: {p}", manifest.path.display());
    }
    let total: usize = manifest.levels.iter().map(|l| l.runs.len()).sum();
    let bar = crate::cli::progress::bar("frf", total, "runs");
    let settings = BatchSettings {
        extract: ExtractOptions {
            method: a.method,
            ..Default::default()
        },
        steady: SteadySettings {
            tolerance: a.steady_tolerance,
            ..Default::default()
        },
        force: a.force,
    };
    let result = process(manifest, &a.out, &settings, |d, _, id| {
        bar.set_position(d as u64);
        bar.set_message(id.to_string());
    })?;
    bar.finish_and_clear();
    let mut all_ok = manifest.problems.is_empty();
    for r in &result.rows {
        if r.status != RunStatus::Ok {
            all_ok = false;
            eprintln!("beamscope frf: {}: {}: {}", r.run, r.status.name(), r.note);
        } else if !r.note.is_empty() {
            // a usable run's warnings (a recording cut short) are said too, not only filed
            eprintln!("beamscope frf: {}: ok, with a warning: {}", r.run, r.note);
        }
    }
    match &result.ring_down {
        None => {}
        Some(Ok(r)) => {
            eprintln!(
                "beamscope frf: ring-down: f1 = {:.4} ± {:.4} Hz, damping ratio {:.5} ± {:.5} ({} windows, {:.1} cycles, tip {:.2}-{:.2} mm) -> {}",
                r.f1_hz,
                r.f1_sigma_hz,
                r.damping_ratio,
                r.damping_ratio_sigma,
                r.windows.len(),
                r.cycles_fitted,
                r.amplitude_range_mm[0],
                r.amplitude_range_mm[1],
                crate::results::ResultsDir::new(&a.out).ring_down_json().display()
            );
            for w in &r.warnings {
                eprintln!("beamscope frf: ring-down: {w}");
            }
        }
        Some(Err(e)) => {
            all_ok = false;
            eprintln!("beamscope frf: ring-down: failed: {e}");
        }
    }
    let ok = result.rows.iter().filter(|r| r.usable()).count();
    eprintln!(
        "beamscope frf: {} runs ({ok} ok; {} extracted, {} up to date) -> {}",
        result.rows.len(),
        result.extracted,
        result.reused,
        result.frf_csv.display()
    );
    Ok((result, all_ok))
}

pub fn load_manifest(path: &Path) -> anyhow::Result<Manifest> {
    Ok(Manifest::load(path)?)
}

pub fn run(a: FrfArgs) -> anyhow::Result<ExitCode> {
    let manifest = load_manifest(&a.manifest)?;
    let (_, all_ok) = run_batch(&a, &manifest)?;
    Ok(if all_ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
