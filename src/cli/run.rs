//! `beamscope run MANIFEST --out DIR`: the frequency responses of every run, then the
//! damping calibration at one level with its validation at the others. Resumable: runs
//! whose outputs are up to date are not extracted again. (The figures and the HTML report
//! of the report stage are not built yet.)

use crate::calibrate::Objective;
use crate::cli::calibrate::{calibrate_manifest, CalibrateArgs, ModelChoice};
use crate::cli::frf::{load_manifest, run_batch, FrfArgs};
use crate::extract::Method;
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    pub manifest: PathBuf,
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
    #[arg(long, value_enum, default_value_t = Method::Auto)]
    pub method: Method,
    /// The level to calibrate at (default: the lowest base acceleration).
    #[arg(long)]
    pub level: Option<String>,
    #[arg(long, value_enum, default_value_t = Objective::Peak)]
    pub objective: Objective,
}

pub fn run(a: RunArgs) -> anyhow::Result<ExitCode> {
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
        model: ModelChoice::Exact,
        modes: 6,
    };
    // A failed calibration still leaves frf.csv and every run's results in place.
    let calibrated = match calibrate_manifest(&manifest, &a.out, &ca, batch.rows) {
        Ok(()) => true,
        Err(e) => {
            eprintln!("beamscope run: calibration failed: {e:#}");
            false
        }
    };
    eprintln!(
        "beamscope run: results in {} (frf.csv, calibration.json, model/, runs/)",
        a.out.display()
    );
    Ok(if all_ok && calibrated {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
