//! `beamscope calibrate MANIFEST --out DIR [--level NAME] [--objective peak|curve]`: the
//! η_d that makes the model match one level, validated at every other level without
//! refitting (`calibrate::experiment`). Uses `DIR/frf.csv` when it is there (from
//! `beamscope frf`), otherwise runs the frequency-response batch first.

use crate::calibrate::document::CalibrationFile;
pub use crate::calibrate::drag::DragChoice;
use crate::calibrate::experiment::{calibrate_experiment, CalibrationRequest};
pub use crate::calibrate::experiment::{AcrossLevelsChoice, ModelChoice, TimeScaleChoice};
use crate::calibrate::Objective;
use crate::cli::frf::{load_manifest, run_batch, FrfArgs};
use crate::experiment::frf::{read_frf_csv, FrfRow};
use crate::experiment::manifest::Manifest;
use crate::results::{ResultsDir, DEFAULT_RESULTS_DIR};
use clap::Args;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Args, Debug, Clone)]
pub struct CalibrateArgs {
    /// The experiment's manifest (TOML): beam, camera, levels and their runs.
    pub manifest: PathBuf,
    /// Results folder: read frf.csv from it (or make it), write calibration.json and model/.
    #[arg(short, long, default_value = DEFAULT_RESULTS_DIR)]
    pub out: PathBuf,
    /// The level to fit (default: the lowest base acceleration).
    #[arg(short, long)]
    pub level: Option<String>,
    /// What the fit matches: every run's w_d, u_d and lag weighted by their spread (`curve`,
    /// the default from five usable runs), or the run with the largest measured w_d at its
    /// own frequency (`peak`, the paper's procedure, with that run's lag).
    #[arg(long, value_enum, default_value_t = Objective::Auto)]
    pub objective: Objective,
    /// The model: chosen from the data, or the one named.
    #[arg(short, long, value_enum, default_value_t = ModelChoice::Auto)]
    pub model: ModelChoice,
    /// Modes N for `exact` and `third-order` (auto chooses its own).
    #[arg(long, default_value_t = 6)]
    pub modes: usize,
    /// `auto`: largest difference allowed between a model and the next richer one,
    /// relative to the measured values (0.005 = 0.5 %).
    #[arg(long, default_value_t = 0.005)]
    pub model_tolerance: f64,
    /// The model's time scale (its first natural frequency f₁, through Young's modulus):
    /// fitted with eta_d (`fit`; `auto` does so where the manifest gives no
    /// natural_frequency_hz and the level has five usable runs), or the manifest's (`given`).
    #[arg(long, value_enum, default_value_t = TimeScaleChoice::Auto)]
    pub time_scale: TimeScaleChoice,
    /// Across the levels: fit one and validate at the others (`validate`), also fit every
    /// level on its own and say whether they agree (`each`: levels that disagree are the
    /// signature of physics the model lacks, such as air drag), or also fit them all at
    /// once and validate at that eta_d (`joint`).
    #[arg(long, value_enum, default_value_t = AcrossLevelsChoice::Validate)]
    pub across_levels: AcrossLevelsChoice,
    /// Air drag: Kelvin–Voigt alone first, and drag fitted with eta_d only where the
    /// levels' own eta_d disagree (`auto`; never where `[environment]` says vacuum), always
    /// (`fit`, two or more levels), or never (`none`). A manifest's `drag_cd` is held fixed.
    #[arg(long, value_enum, default_value_t = DragChoice::Auto)]
    pub drag: DragChoice,
    /// Match the amplitudes only, as the paper did; by default the tip's lag behind the
    /// base is matched too (where the runs measured it), which is what tells eta_d at a
    /// run beside a fold.
    #[arg(long)]
    pub amplitudes_only: bool,
}

impl CalibrateArgs {
    pub fn request(&self) -> CalibrationRequest {
        CalibrationRequest {
            level: self.level.clone(),
            objective: self.objective,
            model: self.model,
            modes: self.modes,
            model_tolerance: self.model_tolerance,
            time_scale: self.time_scale,
            across_levels: self.across_levels,
            drag: self.drag,
            use_lag: !self.amplitudes_only,
        }
    }
}

/// A value printed to two significant digits.
struct Sig2(f64);

impl std::fmt::Display for Sig2 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = self.0;
        if !v.is_finite() || v == 0.0 {
            return write!(f, "{v}");
        }
        let digits = (1 - v.abs().log10().floor() as i32).max(0) as usize;
        if digits > 6 {
            write!(f, "{v:.1e}")
        } else {
            write!(f, "{v:.digits$}")
        }
    }
}

/// Calibrates, with a spinner, and prints the result and its validation.
pub fn calibrate_manifest(
    manifest: &Manifest,
    out: &Path,
    a: &CalibrateArgs,
    rows: Vec<FrfRow>,
) -> anyhow::Result<CalibrationFile> {
    let bar = crate::cli::progress::spinner("calibrate");
    let results = ResultsDir::new(out);
    let started = std::time::Instant::now();
    let file = calibrate_experiment(manifest, &results, &a.request(), rows, |m| {
        bar.set_message(m.to_string());
        bar.tick();
    });
    bar.finish_and_clear();
    let file = file?;
    if let Some(c) = &file.model_choice {
        eprintln!(
            "beamscope calibrate: model {} ({:.0} s): {}",
            c.chosen.name(),
            c.seconds,
            c.reason
        );
    }
    let drag_fitted = file.drag.as_ref().is_some_and(|d| d.fit.is_some());
    let joint = file
        .across_levels
        .as_ref()
        .is_some_and(|a| a.joint.as_ref().is_some_and(|j| j.eta_d.is_finite()));
    eprintln!(
        "beamscope calibrate: {}: eta_d = {:.5} ± {} ({:?} objective, {}, {:.1} s) -> {}",
        if drag_fitted {
            "every level, with air drag".to_string()
        } else if joint {
            "every level at once".to_string()
        } else {
            format!("level {}", file.level)
        },
        file.eta_d,
        // two significant digits: on rendered data σ is far below the fifth decimal
        Sig2(file.eta_d_sigma),
        file.objective,
        file.model.name(),
        // the whole calibration: model choice, f₁, every level and drag
        started.elapsed().as_secs_f64(),
        results.calibration_json().display()
    );
    let with_drag = file.drag.as_ref().and_then(|d| {
        let kv = d.f1_kelvin_voigt_alone_hz?;
        (!d.f1_with_drag_hz.is_empty()).then_some((kv, d.f1_with_drag_hz.len()))
    });
    match &file.time_scale_fit {
        Some(f) => eprintln!(
            "beamscope calibrate: f1 fitted with eta_d{} at level {}: {:.4} ± {} Hz (the manifest's beam: {:.4} Hz; E × {:.4}), correlation with eta_d {:.2}, {} calibrations, {:.1} s{}",
            if with_drag.is_some() { " and air drag" } else { "" },
            f.level,
            f.f1_hz,
            Sig2(f.f1_sigma_hz),
            f.f1_manifest_hz,
            f.youngs_modulus_factor,
            f.correlation,
            f.calibrations,
            f.seconds,
            with_drag.map_or(String::new(), |(kv, passes)| format!(
                " (fitted again in {passes} passes with drag; with Kelvin–Voigt alone f1 was {kv:.4} Hz)"
            ))
        ),
        None => eprintln!(
            "beamscope calibrate: time scale from {}",
            file.time_scale_from
        ),
    }
    if let Some(r) = &file.ring_down {
        eprintln!(
            "beamscope calibrate: ring-down: f1 {:.4} ± {} Hz ({}; the model's {:.4} Hz), damping ratio {:.5} ± {}: eta_d = {:.5} ± {}, {:+.1} sigma from the calibrated",
            r.f1_hz,
            Sig2(r.f1_sigma_hz),
            if r.used_for_time_scale { "the time scale" } else { "not used for the time scale" },
            r.model_f1_hz,
            r.damping_ratio,
            Sig2(r.damping_ratio_sigma),
            r.eta_d,
            Sig2(r.eta_d_sigma),
            r.eta_d_difference_sigma
        );
    }
    if let Some(a) = &file.across_levels {
        for f in &a.fits {
            match &f.error {
                None => eprintln!(
                    "  level {} on its own: eta_d = {:.5} ± {} ({:?}, {} runs)",
                    f.level,
                    f.eta_d,
                    Sig2(f.eta_d_sigma),
                    f.objective,
                    f.runs
                ),
                Some(e) => eprintln!("  level {} on its own: not calibrated: {e}", f.level),
            }
        }
        eprintln!("beamscope calibrate: {}", a.verdict);
        if let Some(j) = &a.joint {
            eprintln!(
                "beamscope calibrate: every level at once: eta_d = {:.5} ± {} ({} runs, reduced chi2 {:.2}){}",
                j.eta_d,
                Sig2(j.eta_d_sigma),
                j.runs,
                j.reduced_chi2,
                j.warnings
                    .iter()
                    .map(|w| format!("; {w}"))
                    .collect::<String>()
            );
        }
    }
    if let Some(d) = &file.drag {
        match (&d.fit, d.drag_cd, d.drag_cd_sigma) {
            (Some(f), Some(cd), Some(cd_sigma)) => eprintln!(
                "beamscope calibrate: air drag: C_d = {cd:.3} ± {} (drag group {:.4}), eta_d = {:.5} ± {} (Kelvin–Voigt alone at level {}: {:.5}), correlation {:.2}: {}",
                Sig2(cd_sigma),
                f.drag_group,
                f.eta_d,
                Sig2(f.eta_d_sigma),
                file.level,
                d.eta_d_kelvin_voigt_alone,
                f.correlation,
                d.reason
            ),
            _ => eprintln!("beamscope calibrate: air drag: {}", d.reason),
        }
        for w in d.fit.iter().flat_map(|f| &f.warnings) {
            eprintln!("beamscope calibrate: warning: air drag: {w}");
        }
    }
    for w in &file.calibration.warnings {
        eprintln!("beamscope calibrate: warning: level {}: {w}", file.level);
    }
    for v in &file.validation {
        eprintln!(
            "  {}: peak w_d measured {:.4} at {} Hz, model {:.4} ({:+.2} %); RMS w_d {:.4}; model from {}",
            v.level,
            v.measured_peak_w_d,
            v.measured_peak_f_hz,
            v.model_w_d_at_peak_run,
            100.0 * v.peak_amplitude_error,
            v.rms_w_d,
            v.model_source
        );
    }
    Ok(file)
}

pub fn run(a: CalibrateArgs) -> anyhow::Result<ExitCode> {
    let manifest = load_manifest(&a.manifest)?;
    let frf = ResultsDir::new(&a.out).frf_csv();
    let rows = if frf.exists() {
        read_frf_csv(&frf)?
    } else {
        let fa = FrfArgs {
            manifest: a.manifest.clone(),
            out: a.out.clone(),
            method: crate::extract::Method::Auto,
            steady_tolerance: 0.01,
            force: false,
        };
        run_batch(&fa, &manifest)?.0.rows
    };
    calibrate_manifest(&manifest, &a.out, &a, rows)?;
    Ok(ExitCode::SUCCESS)
}
