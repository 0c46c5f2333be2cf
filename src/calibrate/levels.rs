//! Every level fitted on its own, side by side, and all levels fitted jointly.
//!
//! Kelvin–Voigt damping is a material property: in vacuo one η_d holds at every level (the
//! paper's finding). Levels whose η_d disagree beyond their uncertainties are the signature
//! of dissipation the model lacks, above all air drag, which grows with the square of the
//! tip speed. Each level is calibrated at the same time scale and model as the main fit
//! ([`calibrate`]); the joint fit sums the `curve` objective of every level's runs over η_d,
//! from the η tables each level's calibration built, on the range where all of them hold.

use super::objective::{fit_over_bracket, MeasuredPoint};
use super::{calibrate, Calibration, CalibrationSettings, Objective, ObjectivePoint};
use crate::experiment::frf::FrfRow;
use beamscope_model::BeamGroups;
use serde::{Deserialize, Serialize};

/// One level's runs, as the fits need them.
pub struct LevelRows<'a> {
    pub name: &'a str,
    pub base_rms_g: f64,
    pub rows: Vec<FrfRow>,
}

/// One level's own η_d.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LevelFit {
    pub level: String,
    pub base_rms_g: f64,
    /// NaN where the level could not be calibrated (`error` says why).
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub eta_d: f64,
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub eta_d_sigma: f64,
    pub objective: Objective,
    pub reduced_chi2: Option<f64>,
    pub runs: usize,
    pub warnings: Vec<String>,
    pub error: Option<String>,
    /// The level's objective over η_d.
    #[serde(default)]
    pub profile: Vec<ObjectivePoint>,
}

/// η_d fitted to every level's runs at once.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointFit {
    pub eta_d: f64,
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub eta_d_sigma: f64,
    pub reduced_chi2: f64,
    pub runs: usize,
    /// The summed objective over the range every level's tables hold.
    pub profile: Vec<ObjectivePoint>,
    pub warnings: Vec<String>,
}

/// The levels side by side, whether they agree, and the joint fit.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AcrossLevels {
    pub fits: Vec<LevelFit>,
    /// The largest difference between two levels' η_d in their combined σ.
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub largest_difference_sigma: f64,
    pub agree: bool,
    /// In words, for the summary and the report.
    pub verdict: String,
    pub joint: Option<JointFit>,
}

/// Two levels whose η_d differ by more than this many combined σ disagree.
pub const DISAGREEMENT_SIGMA: f64 = 3.0;

/// Calibrates every level in `levels` at `groups` with `settings` (a level already
/// calibrated is passed in `done` and not repeated), compares them and, with `joint`, fits
/// them together.
pub fn across_levels(
    groups: BeamGroups,
    levels: &[LevelRows],
    settings: &CalibrationSettings,
    done: (&str, &Calibration),
    joint: bool,
    mut progress: impl FnMut(&str),
) -> AcrossLevels {
    let mut calibrations: Vec<(usize, Calibration)> = Vec::new();
    let mut fits = Vec::new();
    for (i, lv) in levels.iter().enumerate() {
        let result = if lv.name == done.0 {
            Ok(done.1.clone())
        } else {
            progress(&format!("eta_d at level {} on its own", lv.name));
            calibrate(
                groups,
                groups.a_z_from_rms_g(lv.base_rms_g),
                &lv.rows,
                settings,
                |_| {},
            )
            .map(|(c, _)| c)
        };
        fits.push(match result {
            Ok(c) => {
                let fit = LevelFit {
                    level: lv.name.to_string(),
                    base_rms_g: lv.base_rms_g,
                    eta_d: c.eta_d,
                    eta_d_sigma: c.eta_d_sigma,
                    objective: c.objective,
                    reduced_chi2: c.reduced_chi2,
                    runs: c.tables.len(),
                    warnings: c.warnings.clone(),
                    error: None,
                    profile: c.profile.clone(),
                };
                calibrations.push((i, c));
                fit
            }
            Err(e) => LevelFit {
                level: lv.name.to_string(),
                base_rms_g: lv.base_rms_g,
                eta_d: f64::NAN,
                eta_d_sigma: f64::NAN,
                objective: settings.objective,
                reduced_chi2: None,
                runs: 0,
                warnings: Vec::new(),
                error: Some(format!("{e:#}")),
                profile: Vec::new(),
            },
        });
    }
    let (largest, pair) = largest_difference(&fits);
    // NaN (fewer than two levels) is not a disagreement
    let agree = largest.is_nan() || largest <= DISAGREEMENT_SIGMA;
    let verdict = verdict(&fits, largest, pair);
    let joint = joint.then(|| joint_fit(levels, &calibrations, settings));
    AcrossLevels {
        fits,
        largest_difference_sigma: largest,
        agree,
        verdict,
        joint: joint.flatten(),
    }
}

/// The largest |η_i − η_j| / √(σ_i² + σ_j²) over pairs of levels that were calibrated with
/// a finite σ, and that pair.
fn largest_difference(fits: &[LevelFit]) -> (f64, Option<(usize, usize)>) {
    let ok: Vec<usize> = (0..fits.len())
        .filter(|&i| fits[i].eta_d.is_finite() && fits[i].eta_d_sigma.is_finite())
        .collect();
    let mut best = (f64::NAN, None);
    for (k, &i) in ok.iter().enumerate() {
        for &j in &ok[k + 1..] {
            let d = (fits[i].eta_d - fits[j].eta_d).abs()
                / fits[i].eta_d_sigma.hypot(fits[j].eta_d_sigma);
            if best.0.is_nan() || d > best.0 {
                best = (d, Some((i, j)));
            }
        }
    }
    best
}

/// "0.0037000 ± 0.0000047": the value to the decimal of σ's second significant digit.
pub fn with_sigma(value: f64, sigma: f64) -> String {
    if sigma.is_nan() || sigma.is_infinite() || sigma <= 0.0 {
        return format!("{value:.5} ± {sigma}");
    }
    let digits = (1 - sigma.log10().floor() as i32).clamp(0, 12) as usize;
    format!("{value:.digits$} ± {sigma:.digits$}")
}

fn verdict(fits: &[LevelFit], largest: f64, pair: Option<(usize, usize)>) -> String {
    let show = |f: &LevelFit| format!("{} {}", f.level, with_sigma(f.eta_d, f.eta_d_sigma));
    match pair {
        None => "fewer than two levels could be calibrated: nothing to compare".into(),
        Some((i, j)) if largest > DISAGREEMENT_SIGMA => format!(
            "the levels' eta_d disagree beyond their uncertainties ({} against {}, {largest:.1} sigma): the model lacks dissipation that these amplitudes show, such as air drag on a beam not tested in vacuo; one eta_d for every level is a compromise",
            show(&fits[i]),
            show(&fits[j])
        ),
        Some(_) => format!(
            "the levels' eta_d agree within their uncertainties (the largest difference {largest:.1} sigma, of {DISAGREEMENT_SIGMA:.0} allowed): {}",
            fits.iter()
                .filter(|f| f.eta_d.is_finite())
                .map(show)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// The `curve` objective summed over every calibrated level's runs, minimised over the η
/// range where every run's table holds.
fn joint_fit(
    levels: &[LevelRows],
    calibrations: &[(usize, Calibration)],
    settings: &CalibrationSettings,
) -> Option<JointFit> {
    let mut tables = Vec::new();
    let mut points = Vec::new();
    for (i, c) in calibrations {
        for t in &c.tables {
            let row = levels[*i].rows.iter().find(|r| r.run == t.run)?;
            let point = MeasuredPoint::from_row(row, settings)?;
            if t.samples.is_empty() {
                continue;
            }
            tables.push(t.clone());
            points.push(point);
        }
    }
    if calibrations.len() < 2 || tables.is_empty() {
        return None;
    }
    let lo = tables.iter().map(|t| t.samples[0][0]).fold(0.0, f64::max);
    let hi = tables
        .iter()
        .map(|t| t.samples[t.samples.len() - 1][0])
        .fold(f64::INFINITY, f64::min);
    let mut warnings = Vec::new();
    if lo.is_nan() || hi.is_nan() || lo >= hi {
        warnings.push(format!(
            "the levels' eta_d ranges do not overlap ({lo:.5} above {hi:.5}): no joint fit"
        ));
        return Some(JointFit {
            eta_d: f64::NAN,
            eta_d_sigma: f64::NAN,
            reduced_chi2: f64::NAN,
            runs: tables.len(),
            profile: Vec::new(),
            warnings,
        });
    }
    let fit = fit_over_bracket(Objective::Curve, &tables, &points, 0, (lo, hi)).ok()?;
    if fit.at_edge {
        warnings.push(format!(
            "the joint minimum lies at the edge of the range every level's tables hold [{lo:.5}, {hi:.5}]: the levels pull apart"
        ));
    }
    Some(JointFit {
        eta_d: fit.eta,
        eta_d_sigma: fit.sigma,
        reduced_chi2: fit.reduced_chi2,
        runs: tables.len(),
        profile: fit.profile,
        warnings,
    })
}
