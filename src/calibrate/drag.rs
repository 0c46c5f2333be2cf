//! Kelvin–Voigt damping and air drag fitted together, from two or more levels.
//!
//! One level cannot tell them apart: any drag group D has an η_d that matches the level's
//! runs about as well. They scale differently with amplitude, though (Kelvin–Voigt
//! dissipation as the velocity squared, drag as its cube), so the η_d each level calls for
//! at a fixed D falls with D the faster the larger the level's amplitude. The fit looks for
//! the D at which every level calls for the same η_d.
//!
//! Data flow: for a trial D, every level is calibrated on its own ([`calibrate`], drag held
//! at D), giving η_l(D) ± σ_l. Near the solution each η_l is linear in D,
//! η_l = a_l + b_l D, and the agreement χ²(D) = Σ w_l (η_l − η̄)² (w_l = 1/σ_l², η̄ their
//! weighted mean) is a quadratic whose minimum is D* = −Σ w A B / Σ w B², with A, B the
//! deviations of a_l, b_l from their weighted means. The lines come from the last two
//! trials (a secant in D), and the iteration stops when D* moves by less than
//! [`DRAG_TOLERANCE`]. Uncertainty: Δχ² = 1 in D, σ_D = 1/√(Σ w B²) (inflated by the
//! reduced χ² where there are more levels than parameters); η_d = η̄(D*), whose σ adds the
//! part that follows D, σ_η² = 1/Σw + b̄² σ_D², and cov(η, D) = b̄ σ_D².

use super::levels::LevelRows;
use super::{calibrate, CalibrationSettings, Validation};
use beamscope_model::BeamGroups;
use serde::{Deserialize, Serialize};

/// D* has converged when it moves by less than this share of itself (or of the first
/// trial, near zero) between two iterations.
pub const DRAG_TOLERANCE: f64 = 2e-3;

/// The first trial drag group beside D = 0: the reference strip in air with C_d ≈ 0.6.
const FIRST_TRIAL: f64 = 0.05;

/// Each level's own η_d at one trial drag group.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DragTrial {
    pub drag_group: f64,
    /// (level, η_d, σ) for every level.
    pub levels: Vec<(String, f64, f64)>,
    /// Σ (η_l − η̄)² / σ_l²: how far the levels are from one η_d.
    pub disagreement_chi2: f64,
}

/// η_d and D fitted together.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DragFit {
    pub eta_d: f64,
    pub eta_d_sigma: f64,
    pub drag_group: f64,
    pub drag_group_sigma: f64,
    /// The correlation of η_d and D (negative: more drag needs less material damping).
    pub correlation: f64,
    /// The agreement χ² at the fit, with levels − 2 degrees of freedom.
    pub disagreement_chi2: f64,
    pub trials: Vec<DragTrial>,
    pub warnings: Vec<String>,
}

/// The trial at D = 0 from levels already fitted in vacuo: (level, η_d, σ) in order.
pub fn vacuum_trial(levels: Vec<(String, f64, f64)>) -> DragTrial {
    let (mean, _) = weighted_mean(levels.iter().map(|l| (l.1, l.2)));
    let disagreement_chi2 = levels
        .iter()
        .map(|(_, e, s)| ((e - mean) / s).powi(2))
        .sum();
    DragTrial {
        drag_group: 0.0,
        levels,
        disagreement_chi2,
    }
}

/// Every level's η_d at drag group `drag`, each calibration starting from `prior`.
fn trial(
    groups: BeamGroups,
    levels: &[LevelRows],
    settings: &CalibrationSettings,
    drag: f64,
    prior: f64,
) -> anyhow::Result<DragTrial> {
    let settings = CalibrationSettings {
        drag_group: drag,
        eta_prior: prior,
        ..settings.clone()
    };
    let mut fitted = Vec::with_capacity(levels.len());
    for lv in levels {
        let a_z = groups.a_z_from_rms_g(lv.base_rms_g);
        let (c, _) = calibrate(groups, a_z, &lv.rows, &settings, |_| {})
            .map_err(|e| anyhow::anyhow!("level {} with drag group {drag:.4}: {e:#}", lv.name))?;
        if !(c.eta_d_sigma.is_finite() && c.eta_d_sigma > 0.0) {
            anyhow::bail!(
                "level {} with drag group {drag:.4}: eta_d {:.5} has no finite uncertainty (a flat profile)",
                lv.name,
                c.eta_d
            );
        }
        fitted.push((lv.name.to_string(), c.eta_d, c.eta_d_sigma));
    }
    Ok(DragTrial {
        drag_group: drag,
        ..vacuum_trial(fitted)
    })
}

/// The weighted mean of (value, σ) pairs and the sum of the weights.
fn weighted_mean(values: impl Iterator<Item = (f64, f64)>) -> (f64, f64) {
    let (mut sw, mut swx) = (0.0, 0.0);
    for (x, s) in values {
        let w = 1.0 / (s * s);
        sw += w;
        swx += w * x;
    }
    (swx / sw, sw)
}

/// The levels' η_d as lines in D through two trials, and where they agree best.
struct Secant {
    /// D*, unclamped.
    drag: f64,
    sigma_drag: f64,
    eta: f64,
    sigma_eta: f64,
    covariance: f64,
    chi2: f64,
    /// η̄ and its σ at D = 0, where the levels ask for negative drag and none is used.
    eta_without_drag: (f64, f64),
}

fn secant(a: &DragTrial, b: &DragTrial) -> Option<Secant> {
    let dd = b.drag_group - a.drag_group;
    // weights from the later trial: the nearer the solution, the better its σ
    let lines: Vec<(f64, f64, f64)> = a
        .levels
        .iter()
        .zip(&b.levels)
        .map(|(la, lb)| {
            let slope = (lb.1 - la.1) / dd;
            (lb.1 - slope * b.drag_group, slope, 1.0 / (lb.2 * lb.2))
        })
        .collect();
    let sw: f64 = lines.iter().map(|l| l.2).sum();
    let a_mean = lines.iter().map(|l| l.2 * l.0).sum::<f64>() / sw;
    let b_mean = lines.iter().map(|l| l.2 * l.1).sum::<f64>() / sw;
    let (mut sab, mut sbb) = (0.0, 0.0);
    for &(ai, bi, w) in &lines {
        sab += w * (ai - a_mean) * (bi - b_mean);
        sbb += w * (bi - b_mean).powi(2);
    }
    if !(sbb > 0.0 && sbb.is_finite()) {
        return None;
    }
    let drag = -sab / sbb;
    let chi2: f64 = lines
        .iter()
        .map(|&(ai, bi, w)| w * ((ai - a_mean) + (bi - b_mean) * drag).powi(2))
        .sum();
    let dof = lines.len().saturating_sub(2);
    let inflation = if dof > 0 {
        (chi2 / dof as f64).max(1.0)
    } else {
        1.0
    };
    let var_drag = inflation / sbb;
    let var_eta = inflation / sw + b_mean * b_mean * var_drag;
    Some(Secant {
        drag,
        sigma_drag: var_drag.sqrt(),
        eta: a_mean + b_mean * drag,
        sigma_eta: var_eta.sqrt(),
        covariance: b_mean * var_drag,
        chi2,
        eta_without_drag: (a_mean, (inflation / sw).sqrt()),
    })
}

/// Where a drag fit starts.
#[derive(Debug, Clone)]
pub enum DragStart {
    /// From D = 0: every level's own η_d ± σ without drag, in `levels`' order, where known
    /// (the across-levels fits that showed the need; saves calibrating them again).
    InVacuo(Option<DragTrial>),
    /// From near a drag group already found (at a slightly different time scale): the
    /// first trials there and 2 % above, with `settings.eta_prior` the η_d found with it.
    Near(f64),
}

/// Fits η_d and the drag group D to every level in `levels` (at least two, at different
/// amplitudes) with `settings` (its `drag_group` is ignored), from `start`.
pub fn fit_damping_and_drag(
    groups: BeamGroups,
    levels: &[LevelRows],
    settings: &CalibrationSettings,
    start: DragStart,
    mut progress: impl FnMut(&str),
) -> anyhow::Result<DragFit> {
    let amplitudes = levels
        .iter()
        .map(|l| l.base_rms_g)
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), g| {
            (lo.min(g), hi.max(g))
        });
    if levels.len() < 2 || amplitudes.1 <= amplitudes.0 * 1.05 {
        anyhow::bail!(
            "fitting air drag beside eta_d needs two or more levels at different base accelerations ({} given): at one level any drag has an eta_d that fits as well",
            levels.len()
        );
    }
    let mut warnings = Vec::new();
    let (first, mut next) = match start {
        DragStart::Near(d) if d > 0.0 => {
            progress(&format!("eta_d at every level with drag group {d:.4}"));
            (
                trial(groups, levels, settings, d, settings.eta_prior)?,
                1.02 * d,
            )
        }
        DragStart::Near(_) | DragStart::InVacuo(None) => {
            progress("eta_d at every level in vacuo");
            let t = trial(groups, levels, settings, 0.0, settings.eta_prior)?;
            (t, FIRST_TRIAL)
        }
        DragStart::InVacuo(Some(t)) => {
            let usable = t.drag_group == 0.0
                && t.levels.len() == levels.len()
                && t.levels.iter().zip(levels).all(|(a, b)| a.0 == b.name)
                && t.levels.iter().all(|l| l.2.is_finite() && l.2 > 0.0);
            let t = if usable {
                t
            } else {
                progress("eta_d at every level in vacuo");
                trial(groups, levels, settings, 0.0, settings.eta_prior)?
            };
            (t, FIRST_TRIAL)
        }
    };
    let mut trials = vec![first];
    let mut best = None;
    for iteration in 0..8 {
        let prior = trials.last().unwrap().levels[0].1;
        progress(&format!("eta_d at every level with drag group {next:.4}"));
        let t = match trial(groups, levels, settings, next, prior) {
            Ok(t) => t,
            // too much drag: some level would need η_d below its bound; step back halfway
            Err(e) if trials.len() >= 2 || next > 1e-3 => {
                let last = trials.last().unwrap().drag_group;
                if (next - last).abs() < DRAG_TOLERANCE * next.max(FIRST_TRIAL) {
                    return Err(e);
                }
                next = 0.5 * (next + last);
                continue;
            }
            Err(e) => return Err(e),
        };
        trials.push(t);
        let n = trials.len();
        let s = secant(&trials[n - 2], &trials[n - 1]).ok_or_else(|| {
            anyhow::anyhow!(
                "the levels' eta_d all move alike with drag: drag cannot be told from material damping here"
            )
        })?;
        let moved = (s.drag - trials[n - 1].drag_group).abs();
        let converged = moved < DRAG_TOLERANCE * s.drag.abs().max(FIRST_TRIAL * 0.1);
        next = s.drag;
        best = Some(s);
        if converged || next <= 0.0 {
            break;
        }
        if iteration == 7 {
            warnings.push(format!(
                "the drag group had not settled after 8 trials (last step {moved:.2e})"
            ));
        }
    }
    let Some(s) = best else {
        anyhow::bail!("no trial drag group could be calibrated at every level");
    };
    let (eta_d, eta_d_sigma, correlation, drag_group) = if s.drag < 0.0 {
        warnings.push(format!(
            "the levels ask for negative drag ({:.4} ± {:.4}): no drag is evident, and the fit is held at none",
            s.drag, s.sigma_drag
        ));
        (s.eta_without_drag.0, s.eta_without_drag.1, 0.0, 0.0)
    } else if s.eta < settings.eta_min {
        // The secant carried the levels' η_d past zero: no drag with a positive η_d makes
        // them agree, so drag is not what separates them.
        warnings.push(format!(
            "the levels ask for more drag ({:.4}) than leaves any eta_d ({:.5}): drag does not explain their disagreement, and the fit is held at none",
            s.drag, s.eta
        ));
        (s.eta_without_drag.0, s.eta_without_drag.1, 0.0, 0.0)
    } else {
        (
            s.eta,
            s.sigma_eta,
            s.covariance / (s.sigma_eta * s.sigma_drag),
            s.drag,
        )
    };
    if s.sigma_drag > 0.5 * s.drag.abs() {
        warnings.push(format!(
            "the drag group is poorly determined ({:.4} ± {:.4}): the levels' amplitudes are too close, or their eta_d too uncertain",
            s.drag, s.sigma_drag
        ));
    }
    Ok(DragFit {
        eta_d,
        eta_d_sigma,
        drag_group,
        drag_group_sigma: s.sigma_drag,
        correlation,
        disagreement_chi2: s.chi2,
        trials,
        warnings,
    })
}

/// Whether the calibration's model has air drag.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DragChoice {
    /// Kelvin–Voigt alone first; drag added only where the levels' own η_d disagree
    /// beyond their uncertainties (never in vacuo).
    #[default]
    Auto,
    /// Kelvin–Voigt damping alone.
    None,
    /// η_d and the drag coefficient fitted together (two or more levels).
    Fit,
}

/// What the calibration decided about air drag, and why.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DragReport {
    /// As asked (`--drag`).
    pub choice: DragChoice,
    /// Whether the model validated and reported has drag.
    pub used: bool,
    /// The evidence, in words.
    pub reason: String,
    /// None in vacuo.
    pub air_density_kg_m3: Option<f64>,
    pub drag_group: f64,
    pub drag_group_sigma: Option<f64>,
    /// The drag coefficient the group means for this beam and air.
    pub drag_cd: Option<f64>,
    pub drag_cd_sigma: Option<f64>,
    /// Kelvin–Voigt alone at the calibrated level, for comparison.
    pub eta_d_kelvin_voigt_alone: f64,
    /// The joint fit, where drag was fitted.
    pub fit: Option<DragFit>,
    /// Where drag was fitted: the model with Kelvin–Voigt damping alone (at
    /// `eta_d_kelvin_voigt_alone`) against every level, the prediction the drag-free
    /// calibration would have made (`model/<level>.kelvin-voigt-alone.response.csv`).
    #[serde(default)]
    pub kelvin_voigt_alone: Vec<Validation>,
    /// Where f₁ was fitted: f₁ fitted again with the drag found, each pass. The last one,
    /// within a fifth of its σ of the one before, confirms it and is not used (unless
    /// the passes ran out).
    #[serde(default)]
    pub f1_with_drag_hz: Vec<f64>,
    /// f₁ as fitted with Kelvin–Voigt alone, before the passes with drag.
    #[serde(default)]
    pub f1_kelvin_voigt_alone_hz: Option<f64>,
}
