//! A whole experiment calibrated: the model chosen (or given), η_d fitted at one level,
//! and the model at that η_d solved at every level for validation, with its orbit at each
//! level's peak run. Writes into a results folder ([`ResultsDir`]): `calibration.json`
//! ([`CalibrationFile`]), `model/<level>.response.csv`, `model/<level>.peak.*.csv`, and
//! `frf.csv` again with the model columns filled.

use super::air::{
    across_and_drag, known_drag_group, time_scale_with_drag, Dissipation, FittedLevel,
};
use super::choice::{
    choose_model, recheck_with_drag, ChoiceSettings, LevelRuns, ModelChoiceReport,
};
use super::document::{
    CalibrationFile, FirstMode, LevelResponse, PeakOrbit, PeakOrbitEntry, RingDownCheck,
};
use super::drag::{DragChoice, DragFit, DragReport};
use super::time_scale::{calibrate_with_time_scale, TimeScaleFit};
use super::{
    calibrate, model_at_runs, model_response, orbit_for_run, validate, validate_at, Calibration,
    CalibrationSettings, LevelModel, ModelResponse, ModelSpec, Objective, Validation,
};
use crate::experiment::frf::{write_frf_csv, FrfRow};
use crate::experiment::manifest::{Level, Manifest};
use crate::experiment::ring_down::RingDown;
use crate::io::write_atomic;
use crate::results::ResultsDir;
use anyhow::{bail, Context};
use beamscope_model::frf::{orbit_shapes_csv, orbit_tip_csv};
use beamscope_model::linear::{kelvin_voigt_damping_ratio, natural_modes};
use beamscope_model::{with_model, BeamGroups, ModelKind};
use serde::Serialize;

/// Which model the calibration uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ModelChoice {
    /// The cheapest model and smallest N that the measured amplitudes allow, with evidence.
    Auto,
    /// The geometrically exact model with the given number of modes.
    Exact,
    /// The classic third-order model with the given number of modes.
    ThirdOrder,
}

/// Where the model's time scale (f₁, through E) comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum TimeScaleChoice {
    /// The measured f₁ (`[beam] natural_frequency_hz`, else the ring-down's), else fitted
    /// with η_d where a level has five usable runs, else the beam's dimensions and E.
    Auto,
    /// Fitted with η_d (from five usable runs), even where f₁ was measured.
    Fit,
    /// The measured f₁ (the manifest's, else the ring-down's), or else the beam's
    /// dimensions and E.
    Given,
}

/// What is fitted across the levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum AcrossLevelsChoice {
    /// η_d fitted at one level, validated at the others.
    Validate,
    /// Also every other level fitted on its own, side by side, with whether they agree.
    Each,
    /// As `each`, and η_d fitted to every level's runs at once; the model is validated at
    /// that η_d.
    Joint,
}

/// What to calibrate, and how.
#[derive(Debug, Clone)]
pub struct CalibrationRequest {
    /// The level to fit (None: the lowest base acceleration).
    pub level: Option<String>,
    pub objective: Objective,
    pub model: ModelChoice,
    /// Modes for `exact` and `third-order` (`auto` chooses its own).
    pub modes: usize,
    /// `auto`: largest difference allowed between a model and the next richer one,
    /// relative to the measured values.
    pub model_tolerance: f64,
    pub time_scale: TimeScaleChoice,
    pub across_levels: AcrossLevelsChoice,
    pub drag: DragChoice,
    /// Compare the tip's lag behind the base as well as its amplitudes.
    pub use_lag: bool,
}

impl Default for CalibrationRequest {
    fn default() -> Self {
        CalibrationRequest {
            level: None,
            objective: Objective::Auto,
            model: ModelChoice::Auto,
            modes: 6,
            model_tolerance: ChoiceSettings::default().tolerance,
            time_scale: TimeScaleChoice::Auto,
            across_levels: AcrossLevelsChoice::Validate,
            drag: DragChoice::Auto,
            use_lag: true,
        }
    }
}

/// How many of `rows` a calibration with `settings` can use.
fn usable_runs<'a>(
    rows: impl IntoIterator<Item = &'a FrfRow>,
    settings: &CalibrationSettings,
) -> usize {
    rows.into_iter()
        .filter(|r| super::MeasuredPoint::from_row(r, settings).is_some())
        .count()
}

/// The rows of one level, in order.
pub(super) fn level_rows_of(rows: &[FrfRow], level: &str) -> Vec<FrfRow> {
    rows.iter().filter(|r| r.level == level).cloned().collect()
}

fn response_csv(r: &ModelResponse) -> String {
    let mut s = String::from("f_hz,w_d_peak,u_d_peak,rot_peak_deg,stable,w_lag_deg\n");
    for p in &r.points {
        s.push_str(&format!(
            "{:.7},{:.7e},{:.7e},{:.5},{},{:.5}\n",
            p.f_hz, p.w_d, p.u_d, p.rot_deg, p.stable, p.w_lag_deg
        ));
    }
    s
}

/// The model's tip histories and shapes over one period (64 phases) at the frequency of
/// the level's largest measured w_d, on the branch that run lies on.
fn write_peak_orbit(
    results: &ResultsDir,
    level: &str,
    at: &LevelModel,
    response: &ModelResponse,
    rows: &[FrfRow],
    f_lo: f64,
) -> anyhow::Result<PeakOrbit> {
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
    let (tip, shapes) = (results.peak_tip_csv(level), results.peak_shapes_csv(level));
    let (tip_text, shapes_text) =
        with_model!(&m, mm => (orbit_tip_csv(mm, &orbit), orbit_shapes_csv(mm, &orbit, 64)));
    write_atomic(&tip, tip_text.as_bytes())?;
    write_atomic(&shapes, shapes_text.as_bytes())?;
    Ok(PeakOrbit {
        run: peak.run.clone(),
        f_hz: peak.f_hz,
        w_d_peak: orbit.peaks.w_d,
        u_d_peak: orbit.peaks.u_d,
        rot_peak_deg: orbit.peaks.rotation_deg,
        stable: orbit.stable(),
        tip_file: tip,
        shapes_file: shapes,
    })
}

/// The level to fit: the one asked for, or the lowest base acceleration.
fn fit_level<'a>(manifest: &'a Manifest, asked: Option<&str>) -> anyhow::Result<&'a Level> {
    let level = match asked {
        Some(n) => manifest
            .levels
            .iter()
            .find(|l| l.name == n)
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
    Ok(level)
}

/// Every level without problems, as the model choice needs it.
fn level_runs(manifest: &Manifest, groups: BeamGroups, rows: &[FrfRow]) -> Vec<LevelRuns> {
    manifest
        .levels
        .iter()
        .filter(|l| manifest.level_problems(l).is_empty())
        .map(|l| LevelRuns {
            name: l.name.clone(),
            a_z: groups.a_z_from_rms_g(l.base_rms_g),
            rows: level_rows_of(rows, &l.name),
        })
        .collect()
}

/// The model the request names, or the one `auto` chooses from every usable level.
fn model_for(
    manifest: &Manifest,
    groups: BeamGroups,
    level: &Level,
    req: &CalibrationRequest,
    rows: &[FrfRow],
    progress: &mut dyn FnMut(&str),
) -> anyhow::Result<(ModelSpec, Option<ModelChoiceReport>)> {
    let kind = match req.model {
        ModelChoice::Exact => ModelKind::Exact,
        ModelChoice::ThirdOrder => ModelKind::ThirdOrder,
        ModelChoice::Auto => {
            let levels = level_runs(manifest, groups, rows);
            let at = levels
                .iter()
                .position(|l| l.name == level.name)
                .context("the calibration level has problems")?;
            let settings = ChoiceSettings {
                tolerance: req.model_tolerance,
                use_lag: req.use_lag,
                ..Default::default()
            };
            let report = choose_model(groups, &levels, at, &settings, |m| progress(m))
                .context("choosing the model")?;
            return Ok((report.chosen, Some(report)));
        }
    };
    Ok((
        ModelSpec {
            kind,
            n_modes: req.modes,
        },
        None,
    ))
}

/// The model at `eta_d` against one level: its response (written to
/// `model/<level>.response.csv`), the model columns of the level's rows, the validation,
/// and the orbit at the level's peak run.
fn solve_level(
    results: &ResultsDir,
    groups: BeamGroups,
    lv: &Level,
    level_model: LevelModel,
    rows: &mut [FrfRow],
    progress: &mut dyn FnMut(&str),
) -> anyhow::Result<Option<(LevelResponse, Option<Validation>)>> {
    let (lo, hi) = lv
        .runs
        .iter()
        .map(|r| r.f_hz)
        .fold((f64::INFINITY, 0.0f64), |(x, y), f| (x.min(f), y.max(f)));
    if lv.runs.is_empty() {
        return Ok(None);
    }
    progress(&format!(
        "model response at {} (eta_d = {:.5})",
        lv.name, level_model.eta_d
    ));
    let resp = model_response(&level_model, lo - 0.15, hi + 0.15)
        .with_context(|| format!("model response at level {}", lv.name))?;
    let file = results.model_response_csv(&lv.name);
    write_atomic(&file, response_csv(&resp).as_bytes())?;
    let lv_rows = level_rows_of(rows, &lv.name);
    let at = model_at_runs(&resp, &lv_rows);
    for (i, label, p) in at.iter().cloned() {
        if let Some(r) = rows.iter_mut().find(|r| r.run == lv_rows[i].run) {
            r.branch = Some(label);
            r.w_d_model = Some(p.w_d);
            r.u_d_model = Some(p.u_d);
            r.rot_model_deg = Some(p.rot_deg);
            r.w_lag_model_deg = p.w_lag_deg.is_finite().then_some(p.w_lag_deg);
        }
    }
    let validation = validate_at(&lv.name, &resp, &lv_rows, &at);
    progress(&format!("model orbit at the peak run of {}", lv.name));
    let peak_orbit =
        match write_peak_orbit(results, &lv.name, &level_model, &resp, &lv_rows, lo - 0.15) {
            Ok(o) => PeakOrbitEntry::Orbit(o),
            Err(e) => {
                eprintln!(
                    "beamscope calibrate: no model orbit at the peak run of {}: {e:#}",
                    lv.name
                );
                PeakOrbitEntry::Failed {
                    error: format!("{e:#}"),
                }
            }
        };
    let response = LevelResponse {
        level: lv.name.clone(),
        a_z: groups.a_z_from_rms_g(lv.base_rms_g),
        source: resp.source.clone(),
        seconds: resp.seconds,
        folds_hz: resp.folds_hz.clone(),
        file,
        peak_orbit,
    };
    Ok(Some((response, validation)))
}

/// The drag-free model `kv` (its `a_z` set per level) against every level, written to
/// `model/<level>.kelvin-voigt-alone.response.csv`: the prediction a calibration without
/// drag would have made, for the report to show beside the model with drag.
fn kelvin_voigt_alone(
    results: &ResultsDir,
    manifest: &Manifest,
    kv: LevelModel,
    rows: &[FrfRow],
    progress: &mut dyn FnMut(&str),
) -> anyhow::Result<Vec<Validation>> {
    let mut validation = Vec::new();
    for lv in manifest.levels.iter().filter(|l| !l.runs.is_empty()) {
        let (lo, hi) = lv
            .runs
            .iter()
            .map(|r| r.f_hz)
            .fold((f64::INFINITY, 0.0f64), |(x, y), f| (x.min(f), y.max(f)));
        progress(&format!(
            "model response at {} with Kelvin–Voigt damping alone (eta_d = {:.5})",
            lv.name, kv.eta_d
        ));
        let at = LevelModel {
            a_z: kv.groups.a_z_from_rms_g(lv.base_rms_g),
            ..kv
        };
        let resp = model_response(&at, lo - 0.15, hi + 0.15).with_context(|| {
            format!(
                "model response at level {} with Kelvin–Voigt damping alone",
                lv.name
            )
        })?;
        write_atomic(
            &results.kelvin_voigt_alone_csv(&lv.name),
            response_csv(&resp).as_bytes(),
        )?;
        validation.extend(validate(&lv.name, &resp, &level_rows_of(rows, &lv.name)));
    }
    Ok(validation)
}

/// The level f₁ is fitted at with η_d, where the request fits it (`auto`: where the
/// manifest gives no f₁ and a level has the five usable runs the `curve` objective needs):
/// the lowest such level, whose response is the most nearly linear. At 0.5 g the peak
/// barely moves with η_d (the tip bends back), and a fit of both there drifted 0.4 % in f₁
/// and 9 % in η_d on a rendered sweep that 0.2 g fits to 10⁻⁵ and 0.5 %.
fn time_scale_level<'a>(
    manifest: &'a Manifest,
    req: &CalibrationRequest,
    level: &'a Level,
    rows: &[FrfRow],
    settings: &CalibrationSettings,
) -> Option<&'a Level> {
    let curve_capable = |l: &Level| {
        let usable = usable_runs(rows.iter().filter(|r| r.level == l.name), settings);
        // the time scale is fitted with `curve` whatever η_d is then fitted with
        manifest.level_problems(l).is_empty() && Objective::Auto.resolve(usable) != Objective::Peak
    };
    let wanted = match req.time_scale {
        TimeScaleChoice::Given => false,
        TimeScaleChoice::Fit => true,
        TimeScaleChoice::Auto => manifest.natural_frequency_hz.is_none() && curve_capable(level),
    };
    if !wanted {
        return None;
    }
    manifest
        .levels
        .iter()
        .filter(|l| curve_capable(l))
        .min_by(|a, b| a.base_rms_g.total_cmp(&b.base_rms_g))
        .or(Some(level))
}

/// What [`fit_damping`] found.
struct Fitted {
    model: ModelSpec,
    choice: Option<ModelChoiceReport>,
    settings: CalibrationSettings,
    cal: Calibration,
    groups: BeamGroups,
    time_scale_fit: Option<TimeScaleFit>,
}

/// η_d at `level`: f₁ with it first where the request fits it, then the model (named, or
/// chosen at that f₁), then η_d again where the model or the level differs from the fit's.
fn fit_damping(
    manifest: &Manifest,
    req: &CalibrationRequest,
    level: &Level,
    rows: &[FrfRow],
    level_rows: &[FrfRow],
    progress: &mut dyn FnMut(&str),
) -> anyhow::Result<Fitted> {
    let manifest_groups = manifest.groups();
    // f₁ first, where it is fitted: the model choice compares models at the measured
    // frequencies, and with the manifest's E 3 % off it chose N = 3 where N = 4 was needed.
    // The fit's model is the one named, or the exact N = 4 where `auto` chooses after.
    let provisional = CalibrationSettings {
        objective: req.objective,
        model: match req.model {
            ModelChoice::Auto => ModelSpec {
                kind: ModelKind::Exact,
                n_modes: 4,
            },
            ModelChoice::Exact => ModelSpec {
                kind: ModelKind::Exact,
                n_modes: req.modes,
            },
            ModelChoice::ThirdOrder => ModelSpec {
                kind: ModelKind::ThirdOrder,
                n_modes: req.modes,
            },
        },
        drag_group: known_drag_group(manifest, req.drag).unwrap_or(0.0),
        use_lag: req.use_lag,
        ..Default::default()
    };
    // f₁ from every run (`curve`), even for a `peak` calibration: a model whose f₁ is off
    // moves the peak run's lag far more than its amplitude (decision 0018)
    let time_scale_settings = CalibrationSettings {
        objective: Objective::Curve,
        ..provisional.clone()
    };
    let fitted = match time_scale_level(manifest, req, level, rows, &time_scale_settings) {
        None => None,
        Some(at) => {
            let at_rows = level_rows_of(rows, &at.name);
            let (cal, _, groups, fit) = calibrate_with_time_scale(
                manifest_groups,
                &at.name,
                at.base_rms_g,
                &at_rows,
                &time_scale_settings,
                None,
                |m| progress(m),
            )
            .with_context(|| format!("calibrating eta_d and f1 at level {}", at.name))?;
            Some((cal, groups, fit))
        }
    };
    let groups = fitted.as_ref().map_or(manifest_groups, |f| f.1);
    let (model, choice) = model_for(manifest, groups, level, req, rows, progress)?;
    let settings = CalibrationSettings {
        model,
        ..provisional.clone()
    };
    let usable = usable_runs(level_rows, &settings);
    let (cal, time_scale_fit) = match fitted {
        Some((cal, _, fit))
            if fit.level == level.name
                && model == provisional.model
                && cal.objective == req.objective.resolve(usable) =>
        {
            (cal, Some(fit))
        }
        fitted => {
            let a_z = groups.a_z_from_rms_g(level.base_rms_g);
            let (mut cal, _) = calibrate(groups, a_z, level_rows, &settings, |m| progress(m))
                .with_context(|| format!("calibrating at level {}", level.name))?;
            let fit = fitted.map(|f| f.2);
            if let Some(fit) = fit.as_ref().filter(|f| f.level == level.name) {
                // the part of η_d's σ that follows f₁, as the fit measured it
                let follows = (fit.eta_d_sigma.powi(2) - fit.eta_d_sigma_at_fixed_f1.powi(2))
                    .max(0.0)
                    .sqrt();
                cal.eta_d_sigma = cal.eta_d_sigma.hypot(follows);
            }
            (cal, fit)
        }
    };
    Ok(Fitted {
        model,
        choice,
        settings,
        cal,
        groups,
        time_scale_fit,
    })
}

/// Calibrates at one level and validates at every level; writes every result file and
/// returns `calibration.json`'s content. `progress` hears what is being solved.
pub fn calibrate_experiment(
    manifest: &Manifest,
    results: &ResultsDir,
    req: &CalibrationRequest,
    mut rows: Vec<FrfRow>,
    mut progress: impl FnMut(&str),
) -> anyhow::Result<CalibrationFile> {
    let _held = results.lock()?;
    let ring = RingDown::read(&results.ring_down_json())?;
    // a ring-down's f₁ is the time scale where the manifest gives none and none is fitted
    let with_ring;
    let ring_f1 = ring.as_ref().filter(|_| {
        manifest.natural_frequency_hz.is_none() && req.time_scale != TimeScaleChoice::Fit
    });
    let manifest = match ring_f1 {
        Some(r) => {
            with_ring = manifest.with_natural_frequency(r.f1_hz).with_context(|| {
                format!(
                    "the ring-down's f1 {:.4} Hz ({})",
                    r.f1_hz,
                    r.footage.display()
                )
            })?;
            &with_ring
        }
        None => manifest,
    };
    let level = fit_level(manifest, req.level.as_deref())?;
    let level_rows = level_rows_of(&rows, &level.name);
    let Fitted {
        model,
        choice,
        settings,
        cal,
        groups,
        time_scale_fit,
    } = fit_damping(manifest, req, level, &rows, &level_rows, &mut progress)?;
    // the η_d (and drag) the model is validated at and reported: the joint fit's where
    // asked for, η_d with drag where the levels call for it
    let fitted = FittedLevel {
        manifest,
        groups,
        settings: &settings,
        level,
        cal: &cal,
        rows: &rows,
    };
    let mut dissipation = across_and_drag(&fitted, req.across_levels, req.drag, &mut progress)?;
    let (mut groups, mut time_scale_fit) = (groups, time_scale_fit);
    if let Some(ts) = time_scale_fit.as_mut() {
        time_scale_with_drag(
            manifest,
            &settings,
            &mut dissipation,
            ts,
            &mut groups,
            &rows,
            &mut progress,
        )?;
    }
    let Dissipation {
        eta_d,
        eta_d_sigma,
        drag_group,
        across,
        mut drag,
    } = dissipation;
    let time_scale_from = time_scale_source(manifest, time_scale_fit.as_ref(), &drag, ring_f1);
    let settings = CalibrationSettings {
        drag_group,
        ..settings
    };
    let eta_d_sigma_model = choice
        .as_ref()
        .and_then(|c| c.comparisons.iter().find(|k| k.candidate == model.name()))
        .map(|k| k.eta_d_shift * eta_d)
        .filter(|v| v.is_finite());
    let eta_d_sigma = eta_d_sigma_model.map_or(eta_d_sigma, |m| eta_d_sigma.hypot(m));
    let mut choice = choice;
    if let (Some(c), Some(fit)) = (choice.as_mut(), drag.fit.as_mut()) {
        progress("model choice: checked again with air drag");
        let levels = level_runs(manifest, groups, &rows);
        recheck_choice_with_drag(c, fit, groups, &levels, model, (eta_d, drag_group))?;
    }
    let (mut validation, mut model_responses) = (Vec::new(), Vec::new());
    for lv in &manifest.levels {
        let level_model = LevelModel {
            groups,
            a_z: groups.a_z_from_rms_g(lv.base_rms_g),
            eta_d,
            drag: settings.drag_group,
            model,
        };
        if let Some((response, v)) =
            solve_level(results, groups, lv, level_model, &mut rows, &mut progress)?
        {
            model_responses.push(response);
            validation.extend(v);
        }
    }
    write_atomic(&results.frf_csv(), write_frf_csv(&rows)?.as_bytes())?;
    if drag.fit.is_some() && drag.used && drag.eta_d_kelvin_voigt_alone.is_finite() {
        let kv = LevelModel {
            groups,
            a_z: 0.0,
            eta_d: drag.eta_d_kelvin_voigt_alone,
            drag: 0.0,
            model,
        };
        drag.kelvin_voigt_alone = kelvin_voigt_alone(results, manifest, kv, &rows, &mut progress)?;
    }
    let built = model.build(groups);
    let (omega_1, damping_ratio) = with_model!(&built, m => (
        natural_modes(m).omega[0],
        kelvin_voigt_damping_ratio(m, eta_d, 0)
    ));
    let first_mode = FirstMode {
        f_hz: groups.hz_from_omega(omega_1),
        damping_ratio,
    };
    let used_for_time_scale = ring_f1.is_some();
    let ring_down =
        ring.map(|r| ring_down_check(r, used_for_time_scale, &first_mode, (eta_d, eta_d_sigma)));
    let file = CalibrationFile {
        level: level.name.clone(),
        base_rms_g: level.base_rms_g,
        eta_d,
        eta_d_sigma,
        eta_d_sigma_model,
        objective: cal.objective,
        objective_value: cal.objective_value,
        reduced_chi2: cal.reduced_chi2,
        model,
        model_choice: choice,
        settings,
        calibration: cal,
        validation,
        model_responses,
        beam_groups: groups,
        time_scale_from,
        time_scale_fit,
        across_levels: across,
        drag: Some(drag),
        first_mode,
        ring_down,
    };
    file.write(&results.calibration_json())?;
    Ok(file)
}

/// Where the model's time scale came from, as `calibration.json` and the report say it.
fn time_scale_source(
    manifest: &Manifest,
    time_scale_fit: Option<&TimeScaleFit>,
    drag: &DragReport,
    ring_f1: Option<&RingDown>,
) -> String {
    match time_scale_fit {
        Some(fit) => format!(
            "fitted with eta_d at level {}{}: f1 = {:.4} ± {:.4} Hz, Young's modulus {:.4} × the manifest's (its f1 {:.4} Hz)",
            fit.level,
            match drag.f1_kelvin_voigt_alone_hz {
                Some(f) => format!(
                    " and again with air drag ({} passes; with Kelvin–Voigt alone f1 was {f:.4} Hz)",
                    drag.f1_with_drag_hz.len()
                ),
                None => String::new(),
            },
            fit.f1_hz,
            fit.f1_sigma_hz,
            fit.youngs_modulus_factor,
            fit.f1_manifest_hz
        ),
        None => match ring_f1 {
            Some(r) => format!(
                "the ring-down {}: f1 = {:.4} ± {:.4} Hz, Young's modulus {:.3} GPa (the manifest's {:.3} GPa)",
                r.footage.display(),
                r.f1_hz,
                r.f1_sigma_hz,
                manifest.model_beam().youngs_modulus_pa * 1e-9,
                manifest.beam.youngs_modulus_pa * 1e-9
            ),
            None => manifest.time_scale_source(),
        },
    }
}

/// The model choice made without drag, checked again with the fitted drag: a model that
/// no longer matches the next richer one is warned of in the drag fit.
fn recheck_choice_with_drag(
    c: &mut ModelChoiceReport,
    fit: &mut DragFit,
    groups: BeamGroups,
    levels: &[LevelRuns],
    model: ModelSpec,
    (eta_d, drag_group): (f64, f64),
) -> anyhow::Result<()> {
    let k = recheck_with_drag(groups, levels, model, (eta_d, drag_group), &c.settings)
        .context("checking the model choice with air drag")?;
    if !k.passes {
        fit.warnings.push(format!(
            "with air drag, {} differs from {} by {:.2} % in w_d and {:.2} % in u_d (at {}), beyond the model choice's {:.2} %: the model chosen without drag may be too small (--modes)",
            k.candidate,
            k.reference,
            100.0 * k.max_w_d_difference,
            100.0 * k.max_u_d_difference,
            k.worst_run,
            100.0 * c.settings.tolerance
        ));
    }
    c.with_drag = Some(k);
    Ok(())
}

/// The ring-down's damping beside the calibration's: ζ₁ is linear in η_d, so the ratio at
/// the calibrated η_d gives ζ₁ per unit η_d.
fn ring_down_check(
    r: RingDown,
    used_for_time_scale: bool,
    first_mode: &FirstMode,
    (eta_d, eta_d_sigma): (f64, f64),
) -> RingDownCheck {
    let per_eta = eta_d / first_mode.damping_ratio;
    let (ring_eta, ring_sigma) = (r.damping_ratio * per_eta, r.damping_ratio_sigma * per_eta);
    RingDownCheck {
        used_for_time_scale,
        model_f1_hz: first_mode.f_hz,
        eta_d: ring_eta,
        eta_d_sigma: ring_sigma,
        eta_d_difference_sigma: (eta_d - ring_eta) / eta_d_sigma.hypot(ring_sigma),
        footage: r.footage,
        f1_hz: r.f1_hz,
        f1_sigma_hz: r.f1_sigma_hz,
        damping_ratio: r.damping_ratio,
        damping_ratio_sigma: r.damping_ratio_sigma,
    }
}
