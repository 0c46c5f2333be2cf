//! The experiment's calibration across levels and its choice about air drag: every level's
//! own η_d where asked for (or where `--drag auto` needs the evidence), then Kelvin–Voigt
//! alone kept, or η_d and the drag coefficient fitted together ([`super::drag`]) where the
//! levels call for it. Hands forward the η_d and drag group the model is validated at.

use super::drag::{
    fit_damping_and_drag, vacuum_trial, DragChoice, DragFit, DragReport, DragStart, DragTrial,
};
use super::experiment::{level_rows_of, AcrossLevelsChoice};
use super::levels::{across_levels, AcrossLevels, LevelRows, DISAGREEMENT_SIGMA};
use super::time_scale::{calibrate_with_time_scale, TimeScaleFit};
use super::{
    model_response, validate, Calibration, CalibrationSettings, LevelModel, ModelSpec, Validation,
};
use crate::experiment::frf::FrfRow;
use crate::experiment::manifest::{Environment, Level, Manifest};
use anyhow::Context;
use beamscope_model::BeamGroups;

/// What the model is validated and reported at.
pub struct Dissipation {
    pub eta_d: f64,
    pub eta_d_sigma: f64,
    pub drag_group: f64,
    pub across: Option<AcrossLevels>,
    pub drag: DragReport,
}

/// The drag group a known C_d gives this manifest's beam, where the manifest gives one
/// and drag is not refused.
pub fn known_drag_group(manifest: &Manifest, choice: DragChoice) -> Option<f64> {
    let cd = manifest.environment.drag_cd()?;
    let rho = manifest.environment.air_density_kg_m3()?;
    (choice != DragChoice::None).then(|| manifest.beam.drag_group(rho, cd))
}

/// What the air stage works from: η_d fitted at `level` (`cal`, with `settings`, whose
/// drag group is the manifest's known one or 0), and every run.
pub struct FittedLevel<'a> {
    pub manifest: &'a Manifest,
    pub groups: BeamGroups,
    pub settings: &'a CalibrationSettings,
    pub level: &'a Level,
    pub cal: &'a Calibration,
    pub rows: &'a [FrfRow],
}

/// Whether to fit drag, and why.
enum Decision {
    /// Fit drag; the evidence, where `auto` found some.
    Fit(Option<String>),
    /// Kelvin–Voigt alone (or the manifest's known drag), for this reason.
    Keep(String),
}

/// Across the levels and air drag, after η_d was fitted at one level (`at`).
pub fn across_and_drag(
    at: &FittedLevel,
    across_choice: AcrossLevelsChoice,
    drag_choice: DragChoice,
    progress: &mut dyn FnMut(&str),
) -> anyhow::Result<Dissipation> {
    let FittedLevel {
        manifest,
        groups,
        settings,
        level,
        cal,
        rows,
    } = *at;
    let levels = usable_levels(manifest, rows);
    let rho = manifest.environment.air_density_kg_m3();
    let known = known_drag_group(manifest, drag_choice);
    let vacuum = manifest.environment == Environment::Vacuum;
    if vacuum && drag_choice == DragChoice::Fit {
        anyhow::bail!(
            "{}: --drag fit, but [environment] says vacuum = true: there is no air to fit",
            manifest.path.display()
        );
    }
    // auto needs every level's own η_d to judge; fit needs at least two levels
    let wants_evidence =
        drag_choice == DragChoice::Auto && !vacuum && known.is_none() && levels.len() >= 2;
    let across = (across_choice != AcrossLevelsChoice::Validate || wants_evidence).then(|| {
        across_levels(
            groups,
            &levels,
            settings,
            (&level.name, cal),
            across_choice == AcrossLevelsChoice::Joint,
            |m| progress(m),
        )
    });
    let mut report = DragReport {
        choice: drag_choice,
        used: known.is_some(),
        reason: String::new(),
        air_density_kg_m3: rho.filter(|_| known.is_some()),
        drag_group: settings.drag_group,
        drag_group_sigma: None,
        drag_cd: manifest.environment.drag_cd().filter(|_| known.is_some()),
        drag_cd_sigma: None,
        eta_d_kelvin_voigt_alone: if known.is_some() { f64::NAN } else { cal.eta_d },
        fit: None,
        kelvin_voigt_alone: Vec::new(),
        f1_with_drag_hz: Vec::new(),
        f1_kelvin_voigt_alone_hz: None,
    };
    let (mut eta_d, mut eta_d_sigma) = match across.as_ref().and_then(|a| a.joint.as_ref()) {
        Some(j) if j.eta_d.is_finite() => (j.eta_d, j.eta_d_sigma),
        _ => (cal.eta_d, cal.eta_d_sigma),
    };
    let decision = match (drag_choice, known) {
        (_, Some(d)) => Decision::Keep(format!(
            "the manifest's drag coefficient {} in air of {} kg/m³ (drag group {d:.4}), held fixed",
            manifest.environment.drag_cd().unwrap_or(f64::NAN),
            rho.unwrap_or(f64::NAN)
        )),
        (DragChoice::None, None) => {
            Decision::Keep("not asked for (--drag none): Kelvin–Voigt damping alone".into())
        }
        (_, None) if vacuum => Decision::Keep(
            "in vacuo ([environment] vacuum = true): Kelvin–Voigt damping alone".into(),
        ),
        (DragChoice::Fit, None) => Decision::Fit(None),
        (DragChoice::Auto, None) => auto_decision(at, across.as_ref(), &levels, progress)?,
    };
    let mut drag_group = settings.drag_group;
    match decision {
        Decision::Keep(reason) => report.reason = reason,
        Decision::Fit(evidence) => {
            let start = DragStart::InVacuo(in_vacuo_trial(across.as_ref(), &levels));
            let fit = fit_damping_and_drag(groups, &levels, settings, start, |m| progress(m))?;
            report.air_density_kg_m3 = rho;
            report.reason = match evidence {
                None => "asked for (--drag fit): eta_d and air drag fitted together".into(),
                Some(e) => format!("{e}: eta_d and air drag fitted together"),
            };
            (eta_d, eta_d_sigma, drag_group) = (fit.eta_d, fit.eta_d_sigma, fit.drag_group);
            report.take(fit, rho.map(|r| 1.0 / manifest.beam.drag_group(r, 1.0)));
        }
    }
    Ok(Dissipation {
        eta_d,
        eta_d_sigma,
        drag_group,
        across,
        drag: report,
    })
}

/// `--drag auto` where the air is not ruled out: drag where the levels' own η_d disagree,
/// or, where they agree, where Kelvin–Voigt alone from the fitted level misses another
/// level's peak.
fn auto_decision(
    at: &FittedLevel,
    across: Option<&AcrossLevels>,
    levels: &[LevelRows],
    progress: &mut dyn FnMut(&str),
) -> anyhow::Result<Decision> {
    let a = match across {
        Some(a) if a.fits.iter().filter(|f| f.eta_d.is_finite()).count() >= 2 => a,
        _ => return Ok(Decision::Keep(
            "fewer than two calibrated levels: drag cannot be told from eta_d, Kelvin–Voigt damping alone".into(),
        )),
    };
    let fit = |evidence: String, progress: &mut dyn FnMut(&str)| {
        progress(&format!("{evidence}: fitting air drag with eta_d"));
        Decision::Fit(Some(evidence))
    };
    if !a.agree {
        let evidence = format!(
            "the levels' own eta_d disagree by {:.1} sigma (beyond {DISAGREEMENT_SIGMA})",
            a.largest_difference_sigma
        );
        return Ok(fit(evidence, progress));
    }
    let name = &at.level.name;
    let kv = (at.groups, at.settings.model, at.cal.eta_d);
    Ok(match kelvin_voigt_miss(kv, levels, name, progress)? {
        Some(miss) => fit(
            format!(
                "the levels' own eta_d agree (largest difference {:.1} sigma), but Kelvin–Voigt alone from level {name} misses the peak of level {} by {:+.1} % (beyond {:.0} %)",
                a.largest_difference_sigma,
                miss.level,
                100.0 * miss.peak_amplitude_error,
                100.0 * VALIDATION_TOLERANCE
            ),
            progress,
        ),
        None => Decision::Keep(format!(
            "the levels' own eta_d agree (largest difference {:.1} sigma, within {DISAGREEMENT_SIGMA}) and Kelvin–Voigt alone from level {name} meets every other level's peak within {:.0} %: Kelvin–Voigt damping alone",
            a.largest_difference_sigma,
            100.0 * VALIDATION_TOLERANCE
        )),
    })
}

/// The across-levels fits as the drag fit's trial at D = 0, where every level has one.
fn in_vacuo_trial(across: Option<&AcrossLevels>, levels: &[LevelRows]) -> Option<DragTrial> {
    let a = across?;
    let fits: Option<Vec<_>> = levels
        .iter()
        .map(|l| {
            let f = a.fits.iter().find(|f| f.level == l.name)?;
            f.eta_d_sigma
                .is_finite()
                .then(|| (f.level.clone(), f.eta_d, f.eta_d_sigma))
        })
        .collect();
    fits.map(vacuum_trial)
}

impl DragReport {
    /// The model has drag, as `fit` found it; `cd_per_group` turns the group into C_d.
    fn take(&mut self, fit: DragFit, cd_per_group: Option<f64>) {
        self.used = true;
        self.drag_group = fit.drag_group;
        self.drag_group_sigma = Some(fit.drag_group_sigma);
        self.drag_cd = cd_per_group.map(|k| k * fit.drag_group);
        self.drag_cd_sigma = cd_per_group.map(|k| k * fit.drag_group_sigma);
        self.fit = Some(fit);
    }
}

/// A calibration at one level may miss another level's measured peak by this much before
/// `--drag auto` adds drag where the levels' own η_d agree: the 3 % the calibration is
/// held to at 0.5 g. Levels whose η_d are too uncertain to disagree can still show drag
/// this way.
pub const VALIDATION_TOLERANCE: f64 = 0.03;

/// Kelvin–Voigt damping alone at `at` = (groups, model, η_d fitted at level `fitted`)
/// against every other level: the validation that misses its measured peak by most, where
/// that is beyond [`VALIDATION_TOLERANCE`].
pub fn kelvin_voigt_miss(
    (groups, model, eta_d): (BeamGroups, ModelSpec, f64),
    levels: &[LevelRows],
    fitted: &str,
    progress: &mut dyn FnMut(&str),
) -> anyhow::Result<Option<Validation>> {
    let mut worst: Option<Validation> = None;
    for lv in levels.iter().filter(|l| l.name != fitted) {
        let Some((lo, hi)) = run_span(&lv.rows) else {
            continue;
        };
        progress(&format!(
            "Kelvin–Voigt alone from level {fitted} against level {}",
            lv.name
        ));
        let at = LevelModel {
            groups,
            a_z: groups.a_z_from_rms_g(lv.base_rms_g),
            eta_d,
            drag: 0.0,
            model,
        };
        let response = model_response(&at, lo - 0.15, hi + 0.15)
            .with_context(|| format!("Kelvin–Voigt alone at level {}", lv.name))?;
        let Some(v) = validate(lv.name, &response, &lv.rows) else {
            continue;
        };
        let miss = v.peak_amplitude_error.abs();
        if miss > VALIDATION_TOLERANCE
            && worst
                .as_ref()
                .is_none_or(|w| miss > w.peak_amplitude_error.abs())
        {
            worst = Some(v);
        }
    }
    Ok(worst)
}

/// The lowest and highest run frequency, where there are runs.
fn run_span(rows: &[FrfRow]) -> Option<(f64, f64)> {
    let (lo, hi) = rows
        .iter()
        .map(|r| r.f_hz)
        .fold((f64::INFINITY, 0.0f64), |(x, y), f| (x.min(f), y.max(f)));
    (lo <= hi).then_some((lo, hi))
}

/// The most times f₁ is fitted again with drag.
const TIME_SCALE_PASSES: usize = 3;

/// Where f₁ was fitted (`time_scale`, with Kelvin–Voigt alone: drag was not yet known)
/// and drag then fitted at that f₁: f₁ fitted again with the drag found, and η_d and drag
/// again at the new f₁, until f₁ moves by less than a fifth of its σ. Drag changes the
/// shape of even the lowest level's curve, and f₁ fitted without it carried a bias into
/// η_d and C_d. `settings` is the calibration's (model and objective); `groups` and the
/// fits are replaced by the last pass's.
pub fn time_scale_with_drag(
    manifest: &Manifest,
    settings: &CalibrationSettings,
    dissipation: &mut Dissipation,
    time_scale: &mut TimeScaleFit,
    groups: &mut BeamGroups,
    rows: &[FrfRow],
    progress: &mut dyn FnMut(&str),
) -> anyhow::Result<()> {
    let Some(level) = manifest.levels.iter().find(|l| l.name == time_scale.level) else {
        return Ok(());
    };
    let levels = usable_levels(manifest, rows);
    let cd_per_group = manifest
        .environment
        .air_density_kg_m3()
        .map(|r| 1.0 / manifest.beam.drag_group(r, 1.0));
    if dissipation.drag.fit.is_none() {
        return Ok(());
    }
    dissipation.drag.f1_kelvin_voigt_alone_hz = Some(time_scale.f1_hz);
    for _ in 0..TIME_SCALE_PASSES {
        progress(&format!(
            "natural frequency again with air drag (drag group {:.4})",
            dissipation.drag_group
        ));
        // the time scale is fitted with `curve`, as without drag
        let with_drag = CalibrationSettings {
            objective: super::Objective::Curve,
            drag_group: dissipation.drag_group,
            eta_prior: dissipation.eta_d,
            ..settings.clone()
        };
        let (_, _, g, fit) = calibrate_with_time_scale(
            manifest.groups(),
            &level.name,
            level.base_rms_g,
            &level_rows_of(rows, &level.name),
            &with_drag,
            Some(time_scale.youngs_modulus_factor.ln()),
            |m| progress(m),
        )
        .with_context(|| format!("fitting f1 with air drag at level {}", level.name))?;
        let moved = (fit.f1_hz - time_scale.f1_hz).abs();
        dissipation.drag.f1_with_drag_hz.push(fit.f1_hz);
        // a move within a fifth of σ changes nothing the drag fit could see: the fits at
        // the last f₁ are kept
        if fit.f1_sigma_hz.is_nan() || moved <= 0.2 * fit.f1_sigma_hz {
            break;
        }
        (*groups, *time_scale) = (g, fit);
        let near = CalibrationSettings {
            eta_prior: dissipation.eta_d,
            ..settings.clone()
        };
        let start = DragStart::Near(dissipation.drag_group);
        let drag = fit_damping_and_drag(g, &levels, &near, start, |m| progress(m))?;
        (
            dissipation.eta_d,
            dissipation.eta_d_sigma,
            dissipation.drag_group,
        ) = (drag.eta_d, drag.eta_d_sigma, drag.drag_group);
        dissipation.drag.take(drag, cd_per_group);
    }
    Ok(())
}

/// Every level without problems, with its rows.
fn usable_levels<'a>(manifest: &'a Manifest, rows: &[FrfRow]) -> Vec<LevelRows<'a>> {
    manifest
        .levels
        .iter()
        .filter(|l| manifest.level_problems(l).is_empty())
        .map(|l| LevelRows {
            name: &l.name,
            base_rms_g: l.base_rms_g,
            rows: level_rows_of(rows, &l.name),
        })
        .collect()
}
