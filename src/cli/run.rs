//! `beamscope run MANIFEST --out DIR`: the frequency responses of every run, the damping
//! calibration at one level with its validation at the others, then the figures, overlay
//! videos and `report.html`. Resumable: runs whose outputs are up to date are not extracted
//! again. A failed calibration still gets a report, with the failure on the page.

use crate::calibrate::Objective;
use crate::cli::calibrate::{
    calibrate_manifest, AcrossLevelsChoice, CalibrateArgs, DragChoice, ModelChoice, TimeScaleChoice,
};
use crate::cli::frf::{load_manifest, run_batch, FrfArgs};
use crate::cli::report::report_manifest;
use crate::extract::Method;
use crate::report::{ReportOptions, ReportResult};
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    /// The experiment's manifest (TOML): beam, camera, levels and their runs.
    pub manifest: PathBuf,
    /// Results folder: runs/, frf.csv, calibration.json, model/, figures/, report.html.
    #[arg(short, long, default_value = crate::results::DEFAULT_RESULTS_DIR)]
    pub out: PathBuf,
    /// Detection method for every run (see `beamscope extract --help`).
    #[arg(long, value_enum, default_value_t = Method::Auto)]
    pub method: Method,
    /// The level to calibrate at (default: the lowest base acceleration).
    #[arg(short, long)]
    pub level: Option<String>,
    /// What the fit matches (see `beamscope calibrate --help`).
    #[arg(long, value_enum, default_value_t = Objective::Auto)]
    pub objective: Objective,
    /// Leave out the overlay videos.
    #[arg(long)]
    pub no_overlays: bool,
    /// The model: chosen from the data, or the one named.
    #[arg(short, long, value_enum, default_value_t = ModelChoice::Auto)]
    pub model: ModelChoice,
    /// Modes for `--model exact` or `third-order`.
    #[arg(long, default_value_t = 6)]
    pub modes: usize,
    /// The model's time scale: fitted with eta_d, or the manifest's (see `beamscope
    /// calibrate --help`).
    #[arg(long, value_enum, default_value_t = TimeScaleChoice::Auto)]
    pub time_scale: TimeScaleChoice,
    /// Across the levels: validate, each, or joint (see `beamscope calibrate --help`).
    #[arg(long, value_enum, default_value_t = AcrossLevelsChoice::Validate)]
    pub across_levels: AcrossLevelsChoice,
    /// Air drag: auto, fit or none (see `beamscope calibrate --help`).
    #[arg(long, value_enum, default_value_t = DragChoice::Auto)]
    pub drag: DragChoice,
    /// Match the amplitudes only (see `beamscope calibrate --help`).
    #[arg(long)]
    pub amplitudes_only: bool,
}

/// How a whole run went; the report (when it was written) lists the details.
pub struct Outcome {
    pub all_runs_ok: bool,
    pub calibrated: bool,
    pub report: Option<ReportResult>,
}

pub fn run(a: RunArgs) -> anyhow::Result<ExitCode> {
    let o = run_pipeline(&a)?;
    Ok(if o.all_runs_ok && o.calibrated && o.report.is_some() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// Frequency responses, calibration and report; errors only where nothing could be done.
pub fn run_pipeline(a: &RunArgs) -> anyhow::Result<Outcome> {
    let manifest = load_manifest(&a.manifest)?;
    let fa = FrfArgs {
        manifest: a.manifest.clone(),
        out: a.out.clone(),
        method: a.method,
        steady_tolerance: 0.01,
        force: false,
    };
    let (batch, all_ok) = run_batch(&fa, &manifest)?;
    let ca = CalibrateArgs {
        manifest: a.manifest.clone(),
        out: a.out.clone(),
        level: a.level.clone(),
        objective: a.objective,
        model: a.model,
        modes: a.modes,
        model_tolerance: 0.005,
        time_scale: a.time_scale,
        across_levels: a.across_levels,
        drag: a.drag,
        amplitudes_only: a.amplitudes_only,
    };
    // A failed calibration still leaves frf.csv and every run's results in place.
    let mut notes = Vec::new();
    let calibrated = match calibrate_manifest(&manifest, &a.out, &ca, batch.rows) {
        Ok(_) => true,
        Err(e) => {
            eprintln!("beamscope run: calibration failed: {e:#}");
            let earlier = if a.out.join("calibration.json").exists() {
                " (the calibration shown is from an earlier run)"
            } else {
                ""
            };
            notes.push(format!("calibration failed: {e:#}{earlier}"));
            false
        }
    };
    let opts = ReportOptions {
        overlays: !a.no_overlays,
        ..Default::default()
    };
    let report = match report_manifest(&manifest, &a.out, &notes, &opts) {
        Ok(r) => Some(r),
        Err(e) => {
            eprintln!("beamscope run: the report failed: {e:#}");
            None
        }
    };
    eprintln!(
        "beamscope run: results in {} (report.html, frf.csv, calibration.json, figures/, overlays/, model/, runs/)",
        a.out.display()
    );
    Ok(Outcome {
        all_runs_ok: all_ok,
        calibrated,
        report,
    })
}
