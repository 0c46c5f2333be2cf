//! The experiment's calibration across levels and its choice about air drag: every level's
//! own η_d where asked for (or where `--drag auto` needs the evidence), then Kelvin–Voigt
//! alone kept, or η_d and the drag coefficient fitted together ([`super::drag`]) where the
//! levels call for it. Hands forward the η_d and drag group the model is validated at.

use super::drag::{fit_damping_and_drag, vacuum_trial, DragChoice, DragFit, DragReport, DragStart};
use super::experiment::{level_rows_of, AcrossLevelsChoice};
use super::levels::{across_levels, AcrossLevels, LevelRows, DISAGREEMENT_SIGMA};
use super::time_scale::{calibrate_with_time_scale, TimeScaleFit};
use super::{Calibration, CalibrationSettings};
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

/// Across the levels and air drag, after η_d was fitted at `level` (`cal`, with
/// `settings`, whose drag group is the manifest's known one or 0).
#[allow(clippy::too_many_arguments)]
pub fn across_and_drag(
    manifest: &Manifest,
    across_choice: AcrossLevelsChoice,
    drag_choice: DragChoice,
    groups: BeamGroups,
    settings: &CalibrationSettings,
    level: &Level,
    cal: &Calibration,
    rows: &[FrfRow],
    progress: &mut dyn FnMut(&str),
) -> anyhow::Result<Dissipation> {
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
    let cd_per_group = rho.map(|r| 1.0 / manifest.beam.drag_group(r, 1.0));
    let mut report = DragReport {
        choice: drag_choice,
        used: known.is_some(),
        reason: String::new(),
        air_density_kg_m3: rho.filter(|_| known.is_some()),
        drag_group: settings.drag_group,
        drag_group_sigma: None,
        drag_cd: manifest.environment.drag_cd().filter(|_| known.is_some()),
        drag_cd_sigma: None,
        eta_d_kelvin_voigt_alone: cal.eta_d,
        fit: None,
        kelvin_voigt_alone: Vec::new(),
        f1_with_drag_hz: Vec::new(),
        f1_kelvin_voigt_alone_hz: None,
    };
    let (mut eta_d, mut eta_d_sigma) = match across.as_ref().and_then(|a| a.joint.as_ref()) {
        Some(j) if j.eta_d.is_finite() => (j.eta_d, j.eta_d_sigma),
        _ => (cal.eta_d, cal.eta_d_sigma),
    };
    let fit_it = match (drag_choice, known) {
        (_, Some(d)) => {
            report.reason = format!(
                "the manifest's drag coefficient {} in air of {} kg/m³ (drag group {d:.4}), held fixed",
                manifest.environment.drag_cd().unwrap_or(f64::NAN),
                rho.unwrap_or(f64::NAN)
            );
            report.eta_d_kelvin_voigt_alone = f64::NAN;
            false
        }
        (DragChoice::None, None) => {
            report.reason = "not asked for (--drag none): Kelvin–Voigt damping alone".into();
            false
        }
        (_, None) if vacuum => {
            report.reason =
                "in vacuo ([environment] vacuum = true): Kelvin–Voigt damping alone".into();
            false
        }
        (DragChoice::Fit, None) => true,
        (DragChoice::Auto, None) => match across.as_ref() {
            Some(a) if a.fits.iter().filter(|f| f.eta_d.is_finite()).count() >= 2 => {
                if a.agree {
                    report.reason = format!(
                        "the levels' own eta_d agree (largest difference {:.1} sigma, within {DISAGREEMENT_SIGMA}): Kelvin–Voigt damping alone",
                        a.largest_difference_sigma
                    );
                    false
                } else {
                    progress(&format!(
                        "the levels' eta_d differ by {:.1} sigma: fitting air drag with eta_d",
                        a.largest_difference_sigma
                    ));
                    true
                }
            }
            _ => {
                report.reason = "fewer than two calibrated levels: drag cannot be told from eta_d, Kelvin–Voigt damping alone".into();
                false
            }
        },
    };
    let mut drag_group = settings.drag_group;
    if fit_it {
        // the across-levels fits are the vacuum trial, where every level has one
        let in_vacuo = across.as_ref().and_then(|a| {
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
        });
        let start = DragStart::InVacuo(in_vacuo);
        let fit = fit_damping_and_drag(groups, &levels, settings, start, |m| progress(m))?;
        report.air_density_kg_m3 = rho;
        report.reason = match (drag_choice, across.as_ref()) {
            (DragChoice::Auto, Some(a)) => format!(
                "the levels' own eta_d disagree by {:.1} sigma (beyond {DISAGREEMENT_SIGMA}): eta_d and air drag fitted together",
                a.largest_difference_sigma
            ),
            _ => "asked for (--drag fit): eta_d and air drag fitted together".into(),
        };
        (eta_d, eta_d_sigma, drag_group) = (fit.eta_d, fit.eta_d_sigma, fit.drag_group);
        report.take(fit, cd_per_group);
    }
    Ok(Dissipation {
        eta_d,
        eta_d_sigma,
        drag_group,
        across,
        drag: report,
    })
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
        let with_drag = CalibrationSettings {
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
