//! `beamscope calibrate MANIFEST --out DIR [--level NAME] [--objective peak|curve]`: the
//! η_d that makes the model match one level, validated at every other level without
//! refitting. Uses `DIR/frf.csv` when it is there (from `beamscope frf`), otherwise runs
//! the frequency-response batch first. Writes `calibration.json`, the model responses
//! (`model/<level>.frf.csv`) and `frf.csv` again with the model columns filled.

use crate::calibrate::choice::{choose_model, ChoiceSettings, LevelRuns};
use crate::calibrate::{
    calibrate, model_at_runs, model_response, orbit_for_run, validate_at, CalibrationSettings,
    LevelModel, ModelResponse, ModelSpec, Objective,
};
use crate::cli::frf::{load_manifest, run_batch, FrfArgs};
use crate::experiment::frf::{read_frf_csv, write_frf_csv, FrfRow};
use crate::experiment::manifest::Manifest;
use crate::io::write_atomic;
use anyhow::{bail, Context};
use beamscope_model::frf::{orbit_shapes_csv, orbit_tip_csv};
use beamscope_model::with_model;
use beamscope_model::ModelKind;
use clap::{Args, ValueEnum};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModelChoice {
    /// The cheapest model and smallest N that the measured amplitudes allow, with evidence.
    Auto,
    Exact,
    ThirdOrder,
}

#[derive(Args, Debug, Clone)]
pub struct CalibrateArgs {
    pub manifest: PathBuf,
    #[arg(long, default_value = "out/frf")]
    pub out: PathBuf,
    /// The level to fit (default: the lowest base acceleration).
    #[arg(long)]
    pub level: Option<String>,
    #[arg(long, value_enum, default_value_t = Objective::Peak)]
    pub objective: Objective,
    #[arg(long, value_enum, default_value_t = ModelChoice::Auto)]
    pub model: ModelChoice,
    /// Modes for `exact` and `third-order` (auto chooses its own).
    #[arg(long, default_value_t = 6)]
    pub modes: usize,
    /// `auto`: largest difference allowed between a model and the next richer one,
    /// relative to the measured values.
    #[arg(long, default_value_t = 0.005)]
    pub model_tolerance: f64,
}

pub fn model_file(out: &Path, level: &str) -> PathBuf {
    out.join("model").join(format!("{level}.frf.csv"))
}

fn response_csv(r: &ModelResponse) -> String {
    let mut s = String::from("f_hz,w_d_peak,u_d_peak,rot_peak_deg,stable\n");
    for p in &r.points {
        s.push_str(&format!(
            "{:.7},{:.7e},{:.7e},{:.5},{}\n",
            p.f_hz, p.w_d, p.u_d, p.rot_deg, p.stable
        ));
    }
    s
}

/// The model's tip histories and shapes over one period (64 phases) at the frequency of
/// the level's largest measured w_d, on the branch that run lies on:
/// `model/<level>.peak.tip.csv` and `model/<level>.peak.shapes.csv`.
fn write_peak_orbit(
    out: &Path,
    level: &str,
    at: &LevelModel,
    response: &ModelResponse,
    rows: &[FrfRow],
    f_lo: f64,
) -> anyhow::Result<serde_json::Value> {
    let peak = rows
        .iter()
        .filter(|r| r.usable())
        .max_by(|a, b| {
            a.w_d_peak
                .unwrap_or(0.0)
                .total_cmp(&b.w_d_peak.unwrap_or(0.0))
        })
        .context("no usable run")?;
    let (m, orbit) = orbit_for_run(at, response, peak.f_hz, peak.w_d_peak.unwrap_or(0.0), f_lo)?;
    let tip = out.join("model").join(format!("{level}.peak.tip.csv"));
    let shapes = out.join("model").join(format!("{level}.peak.shapes.csv"));
    let (tip_text, shapes_text) =
        with_model!(&m, mm => (orbit_tip_csv(mm, &orbit), orbit_shapes_csv(mm, &orbit, 64)));
    write_atomic(&tip, tip_text.as_bytes())?;
    write_atomic(&shapes, shapes_text.as_bytes())?;
    Ok(json!({
        "run": peak.run, "f_hz": peak.f_hz, "w_d_peak": orbit.peaks.w_d,
        "u_d_peak": orbit.peaks.u_d, "rot_peak_deg": orbit.peaks.rotation_deg,
        "stable": orbit.stable(), "tip_file": tip, "shapes_file": shapes,
    }))
}

/// Calibrates at one level and validates at every level.
pub fn calibrate_manifest(
    manifest: &Manifest,
    out: &Path,
    a: &CalibrateArgs,
    mut rows: Vec<FrfRow>,
) -> anyhow::Result<()> {
    let groups = manifest.groups();
    let level = match &a.level {
        Some(n) => manifest
            .levels
            .iter()
            .find(|l| &l.name == n)
            .with_context(|| format!("no level {n:?} in {}", manifest.path.display()))?,
        None => manifest
            .levels
            .iter()
            .min_by(|x, y| x.base_rms_g.total_cmp(&y.base_rms_g))
            .context("the manifest has no level")?,
    };
    if let Some(p) = manifest.level_problems(level).first() {
        bail!("cannot calibrate at level {}: {p}", level.name);
    }
    let bar = crate::cli::progress::spinner("calibrate");
    let (model, choice) = match a.model {
        ModelChoice::Exact | ModelChoice::ThirdOrder => (
            ModelSpec {
                kind: if a.model == ModelChoice::Exact {
                    ModelKind::Exact
                } else {
                    ModelKind::ThirdOrder
                },
                n_modes: a.modes,
            },
            None,
        ),
        ModelChoice::Auto => {
            let levels: Vec<LevelRuns> = manifest
                .levels
                .iter()
                .filter(|l| manifest.level_problems(l).is_empty())
                .map(|l| LevelRuns {
                    name: l.name.clone(),
                    a_z: groups.a_z_from_rms_g(l.base_rms_g),
                    rows: rows.iter().filter(|r| r.level == l.name).cloned().collect(),
                })
                .collect();
            let at = levels
                .iter()
                .position(|l| l.name == level.name)
                .context("the calibration level has problems")?;
            let settings = ChoiceSettings {
                tolerance: a.model_tolerance,
                ..Default::default()
            };
            let report = choose_model(groups, &levels, at, &settings, |m| {
                bar.set_message(m.to_string());
                bar.tick();
            })
            .context("choosing the model")?;
            eprintln!(
                "beamscope calibrate: model {} ({:.0} s): {}",
                report.chosen.name(),
                report.seconds,
                report.reason
            );
            (report.chosen, Some(report))
        }
    };
    let settings = CalibrationSettings {
        objective: a.objective,
        model,
        ..Default::default()
    };
    let level_rows: Vec<FrfRow> = rows
        .iter()
        .filter(|r| r.level == level.name)
        .cloned()
        .collect();
    let a_z = groups.a_z_from_rms_g(level.base_rms_g);
    let (cal, _) = calibrate(groups, a_z, &level_rows, &settings, |m| {
        bar.set_message(m.to_string());
        bar.tick();
    })
    .with_context(|| format!("calibrating at level {}", level.name))?;
    // The response at the calibrated η for every level: comparison and validation.
    let mut validations = Vec::new();
    let mut responses = Vec::new();
    for lv in &manifest.levels {
        let fs: Vec<f64> = lv.runs.iter().map(|r| r.f_hz).collect();
        let (lo, hi) = fs
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(x, y), &f| (x.min(f), y.max(f)));
        if fs.is_empty() {
            continue;
        }
        bar.set_message(format!(
            "model response at {} (eta_d = {:.5})",
            lv.name, cal.eta_d
        ));
        let az = groups.a_z_from_rms_g(lv.base_rms_g);
        let level_model = LevelModel {
            groups,
            a_z: az,
            eta_d: cal.eta_d,
            model,
        };
        let resp = model_response(&level_model, lo - 0.15, hi + 0.15)
            .with_context(|| format!("model response at level {}", lv.name))?;
        write_atomic(&model_file(out, &lv.name), response_csv(&resp).as_bytes())?;
        let lv_rows: Vec<FrfRow> = rows
            .iter()
            .filter(|r| r.level == lv.name)
            .cloned()
            .collect();
        let at = model_at_runs(&resp, &lv_rows);
        for (i, label, p) in at.iter().cloned() {
            if let Some(r) = rows.iter_mut().find(|r| r.run == lv_rows[i].run) {
                r.branch = Some(label);
                r.w_d_model = Some(p.w_d);
                r.u_d_model = Some(p.u_d);
                r.rot_model_deg = Some(p.rot_deg);
            }
        }
        if let Some(v) = validate_at(&lv.name, &resp, &lv_rows, &at) {
            validations.push(v);
        }
        bar.set_message(format!("model orbit at the peak run of {}", lv.name));
        let peak_orbit =
            match write_peak_orbit(out, &lv.name, &level_model, &resp, &lv_rows, lo - 0.15) {
                Ok(v) => v,
                Err(e) => {
                    eprintln!(
                        "beamscope calibrate: no model orbit at the peak run of {}: {e:#}",
                        lv.name
                    );
                    json!({ "error": format!("{e:#}") })
                }
            };
        responses.push(json!({
            "level": lv.name, "a_z": az, "source": resp.source, "seconds": resp.seconds,
            "folds_hz": resp.folds_hz, "file": model_file(out, &lv.name),
            "peak_orbit": peak_orbit,
        }));
    }
    bar.finish_and_clear();
    write_atomic(&out.join("frf.csv"), write_frf_csv(&rows)?.as_bytes())?;
    let doc = json!({
        "level": level.name,
        "base_rms_g": level.base_rms_g,
        "eta_d": cal.eta_d,
        "eta_d_sigma": cal.eta_d_sigma,
        "objective": cal.objective,
        "objective_value": cal.objective_value,
        "reduced_chi2": cal.reduced_chi2,
        "model": { "kind": model.kind.to_string(), "n_modes": model.n_modes },
        "model_choice": choice,
        "settings": settings,
        "calibration": cal,
        "validation": validations,
        "model_responses": responses,
        "beam_groups": groups,
    });
    write_atomic(
        &out.join("calibration.json"),
        serde_json::to_string_pretty(&doc)?.as_bytes(),
    )?;
    eprintln!(
        "beamscope calibrate: level {}: eta_d = {:.5} ± {:.5} ({:?} objective, {}, {:.1} s) -> {}",
        level.name,
        cal.eta_d,
        cal.eta_d_sigma,
        cal.objective,
        model.name(),
        cal.seconds,
        out.join("calibration.json").display()
    );
    for v in &validations {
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
    Ok(())
}

pub fn run(a: CalibrateArgs) -> anyhow::Result<ExitCode> {
    let manifest = load_manifest(&a.manifest)?;
    let frf = a.out.join("frf.csv");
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
