//! The model's time scale fitted together with η_d, for a beam whose first natural
//! frequency was not measured.
//!
//! The manifest's E sets γ = mgL³/EI and T = L²√(m/EI) together, and E is rarely known to
//! better than a few per cent (h enters EI cubed: a thickness 1 % off moves f₁ by 1.5 %).
//! A factor k on E moves γ by 1/k, T by 1/√k, a_z = √2·a·T²/L by 1/k, and the model's f₁
//! by about √k. The fit is a profile over ln k: at each k, the whole η_d calibration
//! ([`calibrate`], the `curve` objective) gives min over η_d of χ², and Brent's method
//! ([`brent_min`]) minimises that over ln k: a handful of calibrations, each started from
//! the previous one's η. The first k comes from the peak frequencies: the measured
//! response's (a parabola through the largest run and its neighbours) against the model's
//! at the η that matches the largest amplitude.
//!
//! Uncertainty: the profile's curvature at the minimum (Δχ² = 1, inflated by the reduced
//! χ² as for η_d) gives σ of ln k, hence of f₁; η_d's σ gains the part that follows f₁
//! (σ² = σ²(η|k) + (dη̂/d ln k)² σ²(ln k), the marginal of a Gaussian), and the two are
//! reported with their correlation.

use super::{calibrate, estimate_from_peak, Calibration, CalibrationSettings, LevelModel};
use super::{Measured, ModelResponse, Objective};
use crate::experiment::frf::FrfRow;
use crate::minimise::brent_min;
use beamscope_model::linear::natural_modes;
use beamscope_model::{with_model, BeamGroups, ModelError};
use serde::{Deserialize, Serialize};

/// The fitted time scale and how well the runs determine it.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeScaleFit {
    /// The level f₁ was fitted at (with its η_d).
    pub level: String,
    /// The model's first natural frequency (gravity included) at the fitted E, Hz.
    pub f1_hz: f64,
    /// NaN where the profile in f₁ is flat.
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub f1_sigma_hz: f64,
    /// f₁ of the manifest's beam, Hz: what the fit moved from.
    pub f1_manifest_hz: f64,
    /// E fitted over the manifest's E.
    pub youngs_modulus_factor: f64,
    /// η_d at the fit and its σ at the fitted f₁ alone (the profile in η_d); the
    /// calibration's σ includes f₁'s uncertainty (at the level f₁ was fitted at; at another
    /// level, η_d's σ is at the fitted f₁).
    pub eta_d: f64,
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub eta_d_sigma_at_fixed_f1: f64,
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub eta_d_sigma: f64,
    /// The correlation of η_d and f₁ in the fit.
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub correlation: f64,
    /// Every calibration the fit ran, ordered by f₁: the profile.
    pub profile: Vec<TimeScalePoint>,
    pub calibrations: usize,
    pub seconds: f64,
    #[serde(default)]
    pub warnings: Vec<String>,
}

/// One calibration of the fit: at this f₁, the best η_d and the objective there.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeScalePoint {
    pub f1_hz: f64,
    pub youngs_modulus_factor: f64,
    /// Infinite where no η_d matched the runs at this f₁.
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub objective: f64,
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub eta_d: f64,
}

/// The beam's groups with its Young's modulus multiplied by `factor`.
pub fn with_youngs_factor(groups: BeamGroups, factor: f64) -> Result<BeamGroups, ModelError> {
    BeamGroups::new(
        groups.gamma / factor,
        groups.chi,
        groups.orientation,
        groups.time_scale_s / factor.sqrt(),
        groups.length_m,
    )
}

/// The first natural frequency of `settings.model` for `groups`, Hz.
pub fn first_frequency_hz(groups: BeamGroups, settings: &CalibrationSettings) -> f64 {
    let model = settings.model.build(groups);
    groups.hz_from_omega(with_model!(&model, m => natural_modes(m).omega[0]))
}

/// The parabola through three points: (x of its vertex, its second derivative), where
/// the points are distinct.
fn parabola(p: [(f64, f64); 3]) -> Option<(f64, f64)> {
    let [(x1, y1), (x2, y2), (x3, y3)] = p;
    let d = (x1 - x2) * (x1 - x3) * (x2 - x3);
    let a = (x3 * (y2 - y1) + x2 * (y1 - y3) + x1 * (y3 - y2)) / d;
    let b = (x3 * x3 * (y1 - y2) + x2 * x2 * (y3 - y1) + x1 * x1 * (y2 - y3)) / d;
    (a.is_finite() && b.is_finite() && a != 0.0).then(|| (-b / (2.0 * a), 2.0 * a))
}

/// The frequency of the measured response's peak: the vertex of a parabola in ln w_d
/// through the largest run and its neighbours in frequency, or that run's frequency where
/// it is an end of the sweep or the three do not curve down.
fn measured_peak_hz(measured: &Measured) -> f64 {
    let mut by_f: Vec<(f64, f64)> = measured
        .points
        .iter()
        .map(|p| (p.f_hz, p.w_d.max(1e-12).ln()))
        .collect();
    by_f.sort_by(|a, b| a.0.total_cmp(&b.0));
    let peak_f = measured.points[measured.peak].f_hz;
    let i = by_f.iter().position(|p| p.0 == peak_f).unwrap_or(0);
    if i == 0 || i + 1 >= by_f.len() {
        return peak_f;
    }
    match parabola([by_f[i - 1], by_f[i], by_f[i + 1]]) {
        Some((vertex, curvature)) if curvature < 0.0 => vertex.clamp(by_f[i - 1].0, by_f[i + 1].0),
        _ => peak_f,
    }
}

/// One calibration of the fit.
struct Evaluation {
    ln_factor: f64,
    f1_hz: f64,
    fit: Option<(Calibration, ModelResponse, BeamGroups)>,
}

impl Evaluation {
    fn objective(&self) -> f64 {
        self.fit
            .as_ref()
            .map_or(f64::INFINITY, |f| f.0.objective_value)
    }
    fn eta(&self) -> f64 {
        self.fit.as_ref().map_or(f64::NAN, |f| f.0.eta_d)
    }
}

/// The bracket's half-width in ln E: ±1.2 % in E, ±0.6 % in f₁ (the peak frequencies put
/// the first estimate within 0.2 % of f₁ on rendered sweeps that miss the peak), moved
/// where the minimum is at its edge.
const HALF_WIDTH: f64 = 0.012;
/// The half-width around a ln E already fitted (with a slightly different model, such as
/// without drag): ±0.2 % in f₁, ten times what drag moved it on a sweep in air.
const NEAR_HALF_WIDTH: f64 = 0.004;
/// Brent's tolerance in ln E: 0.0125 % in f₁.
const TOLERANCE: f64 = 2.5e-4;

/// Calibrates η_d and the time scale together at one level (base RMS `rms_g`), the
/// `curve` objective over every usable run. Returns the calibration at the fitted E, the
/// model response there, the fitted groups and the fit's account.
pub fn calibrate_with_time_scale(
    groups: BeamGroups,
    level_name: &str,
    rms_g: f64,
    rows: &[FrfRow],
    settings: &CalibrationSettings,
    near: Option<f64>,
    mut progress: impl FnMut(&str),
) -> anyhow::Result<(Calibration, ModelResponse, BeamGroups, TimeScaleFit)> {
    let started = std::time::Instant::now();
    let measured = Measured::from_rows(rows, settings)?;
    // f₁ is fitted with `curve` whatever the calibration's objective: it needs the runs
    // that objective needs
    if Objective::Auto.resolve(measured.points.len()) == Objective::Peak {
        anyhow::bail!(
            "fitting the natural frequency needs at least five usable runs ({} here): give [beam] natural_frequency_hz or fit with --time-scale given",
            measured.points.len()
        );
    }
    let settings = CalibrationSettings {
        objective: Objective::Curve,
        ..settings.clone()
    };
    let f1_manifest_hz = first_frequency_hz(groups, &settings);
    let (centre, prior, half_width) = match near {
        Some(x) => (x, settings.eta_prior, NEAR_HALF_WIDTH),
        None => {
            let (centre, eta) = peak_estimate(groups, rms_g, &measured, &settings, &mut progress)?;
            (centre, eta, HALF_WIDTH)
        }
    };
    let mut profile = Profile {
        groups,
        rms_g,
        rows,
        settings: &settings,
        prior,
        evaluations: Vec::new(),
        progress,
    };
    let best_x = search(&mut profile, centre, half_width, near.is_none());
    let (best, curvature_at) = refine(&mut profile, best_x);
    summarise(
        level_name,
        profile.evaluations,
        curvature_at,
        best,
        f1_manifest_hz,
        started.elapsed().as_secs_f64(),
    )
}

/// The first estimate of ln E, from the model's peak frequency at the η that matches the
/// largest measured amplitude against the measured response's peak, and that η.
fn peak_estimate(
    groups: BeamGroups,
    rms_g: f64,
    measured: &Measured,
    settings: &CalibrationSettings,
    progress: &mut impl FnMut(&str),
) -> anyhow::Result<(f64, f64)> {
    progress("natural frequency: first estimate from the peak frequencies");
    let level = LevelModel {
        groups,
        a_z: groups.a_z_from_rms_g(rms_g),
        eta_d: settings.eta_prior,
        drag: settings.drag_group,
        model: settings.model,
    };
    let mut stages = Vec::new();
    let first = estimate_from_peak(
        level,
        &measured.points,
        measured.peak,
        settings,
        measured.f_range,
        &mut stages,
        &mut |m| progress(m),
    )?;
    let model_peak_hz = first
        .response
        .peak()
        .map_or(measured.points[measured.peak].f_hz, |p| p.f_hz);
    Ok((
        2.0 * (measured_peak_hz(measured) / model_peak_hz).ln(),
        first.eta,
    ))
}

/// The calibrations of the fit so far, and what runs another.
struct Profile<'a, P: FnMut(&str)> {
    groups: BeamGroups,
    rms_g: f64,
    rows: &'a [FrfRow],
    settings: &'a CalibrationSettings,
    /// Where the next calibration starts: the last one's peak estimate.
    prior: f64,
    evaluations: Vec<Evaluation>,
    progress: P,
}

impl<P: FnMut(&str)> Profile<'_, P> {
    /// The calibration at E × exp(`ln_factor`), kept; its objective (∞ where it failed).
    fn evaluate(&mut self, ln_factor: f64) -> f64 {
        let settings = self.settings;
        let at = with_youngs_factor(self.groups, ln_factor.exp()).ok();
        let f1_hz = at.map_or(f64::NAN, |g| first_frequency_hz(g, settings));
        (self.progress)(&format!(
            "natural frequency: eta_d at f1 = {f1_hz:.4} Hz (calibration {})",
            self.evaluations.len() + 1
        ));
        let prior = self.prior;
        let fit = at.and_then(|g| {
            // Each calibration starts where the last one's peak estimate ended, so its first
            // response usually suffices (a 1 % tolerance on the peak), and its bracket is
            // wide enough to hold the fitted η_d, which lies below the peak's estimate.
            // Where f₁ is far off, no η_d fits and the bracket would grow to the physical
            // bounds: η_d within a factor 1.6 of the prior keeps such a calibration short.
            let s = CalibrationSettings {
                eta_prior: prior,
                peak_tolerance: settings.peak_tolerance.max(0.01),
                bracket_factor: settings.bracket_factor.max(1.3),
                eta_min: settings.eta_min.max(prior / 1.6),
                eta_max: settings.eta_max.min(prior * 1.6),
                ..settings.clone()
            };
            calibrate(g, g.a_z_from_rms_g(self.rms_g), self.rows, &s, |_| {})
                .ok()
                .map(|(c, r)| (c, r, g))
        });
        if let Some((c, _, _)) = &fit {
            self.prior = c.eta_first_estimate;
        }
        let e = Evaluation {
            ln_factor,
            f1_hz,
            fit,
        };
        let v = e.objective();
        self.evaluations.push(e);
        v
    }
}

/// Brent's search over ln E from `estimate` within ±`half_width` (moved where the
/// minimum is at an edge), first against the manifest's own E where `with_manifest`;
/// returns the best ln E found.
fn search<P: FnMut(&str)>(
    profile: &mut Profile<P>,
    estimate: f64,
    half_width: f64,
    with_manifest: bool,
) -> f64 {
    // The manifest's own E is evidence too: the search starts from whichever of it and the
    // estimate fits better. With sparse runs (6 over 8.5–10.5 Hz) the parabola put the
    // peak 0.5 % high, and a search around it alone took 18 calibrations to find its way
    // back; a bracket holding both, with E 3 % off, put every first point where nothing fits.
    let centre = if with_manifest && estimate.abs() > 2.0 * TOLERANCE {
        let at_estimate = profile.evaluate(estimate);
        let at_manifest = profile.evaluate(0.0);
        if at_manifest < at_estimate {
            0.0
        } else {
            estimate
        }
    } else {
        estimate
    };
    let mut lo = centre - half_width;
    let mut hi = centre + half_width;
    let mut best_x = centre;
    for _ in 0..4 {
        let m = brent_min(|x| profile.evaluate(x), lo, hi, TOLERANCE, 12);
        let e = &profile.evaluations;
        best_x = lowest(e).map_or(m.x, |i| e[i].ln_factor);
        // at an edge: move the bracket there and search again
        if m.x - lo < 2.0 * TOLERANCE && m.value.is_finite() {
            (lo, hi) = (m.x - 2.0 * half_width, m.x + 1e-3);
        } else if hi - m.x < 2.0 * TOLERANCE && m.value.is_finite() {
            (lo, hi) = (m.x - 1e-3, m.x + 2.0 * half_width);
        } else {
            break;
        }
    }
    best_x
}

/// The fit's end: the vertex of the parabola through the best point and its nearest
/// neighbours either side (evaluated, and kept where it is better), and the points the
/// profile's curvature is taken from. η_d follows f₁ closely (a correlation near −0.9):
/// Brent's tolerance in ln E alone moved η_d by about 0.5 %.
fn refine<P: FnMut(&str)>(profile: &mut Profile<P>, best_x: f64) -> (usize, Option<Curvature>) {
    let evaluations = &profile.evaluations;
    let brent_best = evaluations
        .iter()
        .position(|e| e.ln_factor == best_x)
        .expect("Brent's best point was evaluated");
    let neighbour = |side: f64| {
        evaluations
            .iter()
            .enumerate()
            .filter(|(_, e)| side * (e.ln_factor - best_x) > 0.0 && e.objective().is_finite())
            .min_by(|a, b| {
                (a.1.ln_factor - best_x)
                    .abs()
                    .total_cmp(&(b.1.ln_factor - best_x).abs())
            })
            .map(|(i, _)| i)
    };
    // Where a run lies next to a fold, its branch ends as f₁ moves and the calibration
    // there fails (a cliff in the profile): the curvature then comes from the other side.
    let curvature_at = match (neighbour(-1.0), neighbour(1.0)) {
        (None, None) => None,
        (below, above) => Some(Curvature {
            below,
            centre: brent_best,
            above,
        }),
    };
    let mut best = brent_best;
    if let Some(Curvature {
        below: Some(l),
        centre,
        above: Some(r),
    }) = curvature_at
    {
        let point = |i: usize| (evaluations[i].ln_factor, evaluations[i].objective());
        if let Some((vertex, curvature)) = parabola([point(l), point(centre), point(r)]) {
            let inside = vertex > point(l).0 && vertex < point(r).0;
            if curvature > 0.0 && inside && (vertex - best_x).abs() > 1e-7 {
                let at_vertex = profile.evaluate(vertex);
                if at_vertex < profile.evaluations[best].objective() {
                    best = profile.evaluations.len() - 1;
                }
            }
        }
    }
    (best, curvature_at)
}

/// The calibration with the lowest objective that did not fail.
fn lowest(evaluations: &[Evaluation]) -> Option<usize> {
    (0..evaluations.len())
        .filter(|&i| evaluations[i].fit.is_some())
        .min_by(|&a, &b| {
            evaluations[a]
                .objective()
                .total_cmp(&evaluations[b].objective())
        })
}

/// The nearest failed calibration to `x` that is nearer than any successful one on its
/// side: a cliff in the profile.
fn cliff(evaluations: &[Evaluation], x: f64) -> Option<f64> {
    [-1.0, 1.0]
        .into_iter()
        .filter_map(|side: f64| {
            let nearest = |failed: bool| {
                evaluations
                    .iter()
                    .filter(|e| e.fit.is_none() == failed && side * (e.ln_factor - x) > 0.0)
                    .min_by(|a, b| (a.ln_factor - x).abs().total_cmp(&(b.ln_factor - x).abs()))
                    .map(|e| e.ln_factor)
            };
            let failed = nearest(true)?;
            let fine = nearest(false).is_none_or(|ok| (ok - x).abs() > (failed - x).abs());
            fine.then_some(failed)
        })
        .min_by(|a, b| (a - x).abs().total_cmp(&(b - x).abs()))
}

/// The calibrations the profile's curvature is taken from: the best and its nearest
/// neighbours either side that did not fail.
struct Curvature {
    below: Option<usize>,
    centre: usize,
    above: Option<usize>,
}

/// The fit's result from its calibrations: the best one, the profile's curvature, the
/// uncertainties and their correlation.
fn summarise(
    level: &str,
    mut evaluations: Vec<Evaluation>,
    curvature_at: Option<Curvature>,
    best: usize,
    f1_manifest_hz: f64,
    seconds: f64,
) -> anyhow::Result<(Calibration, ModelResponse, BeamGroups, TimeScaleFit)> {
    if evaluations[best].fit.is_none() {
        anyhow::bail!(
            "no damping matched the runs at any natural frequency tried ({} calibrations between {:.4} and {:.4} Hz)",
            evaluations.len(),
            evaluations.iter().map(|e| e.f1_hz).fold(f64::INFINITY, f64::min),
            evaluations.iter().map(|e| e.f1_hz).fold(0.0, f64::max),
        );
    }
    let c_best = evaluations[best].objective();
    let n_runs = evaluations[best].fit.as_ref().unwrap().0.tables.len();
    // two parameters fitted to w_d and u_d of every run
    let dof = (2 * n_runs).saturating_sub(2).max(1) as f64;
    let inflate = (c_best / dof).max(1.0);
    let (mut sigma_x, mut slope_eta, mut slope_f1) = (f64::NAN, f64::NAN, f64::NAN);
    let mut step_at = None;
    if let Some(Curvature {
        below,
        centre,
        above,
    }) = curvature_at
    {
        let point = |i: usize| (evaluations[i].ln_factor, evaluations[i].objective());
        let one_sided = |side: usize| {
            // C ≈ C* + ½C''(x−x*)² through the best point and one neighbour
            let ((x0, c0), (x1, c1)) = (point(centre), point(side));
            2.0 * (c1 - c0) / (x1 - x0).powi(2)
        };
        let curvature = match (below, above) {
            // Where one side rises 25 times as steeply as the other, the profile has a step
            // there (a run's branch assignment changes as f₁ moves past a fold), and a
            // parabola through it gave σ(f₁) = 2·10⁻⁵ Hz for an error of 0.0025 Hz: the
            // softer side is the profile's.
            (Some(b), Some(a))
                if one_sided(a).max(one_sided(b))
                    > 25.0 * one_sided(a).min(one_sided(b)).max(0.0) =>
            {
                let (soft, steep) = if one_sided(a) < one_sided(b) {
                    (a, b)
                } else {
                    (b, a)
                };
                step_at = Some((evaluations[steep].f1_hz, evaluations[steep].ln_factor));
                Some(one_sided(soft))
            }
            (Some(b), Some(a)) => parabola([point(b), point(centre), point(a)]).map(|p| p.1),
            (Some(s), None) | (None, Some(s)) => Some(one_sided(s)),
            (None, None) => None,
        };
        if let Some(c) = curvature.filter(|c| *c > 0.0) {
            // Δχ² = inflate at σ
            sigma_x = (2.0 * inflate / c).sqrt();
        }
        let (b, a) = (below.unwrap_or(centre), above.unwrap_or(centre));
        let dx = evaluations[a].ln_factor - evaluations[b].ln_factor;
        slope_eta = (evaluations[a].eta() - evaluations[b].eta()) / dx;
        slope_f1 = (evaluations[a].f1_hz - evaluations[b].f1_hz) / dx;
    }
    let mut warnings = Vec::new();
    if let Some((f, x)) = step_at {
        // the truth may lie past the step (on the rendered `ci.toml` it did): the interval
        // reaches at least to it
        let reach = (x - evaluations[best].ln_factor).abs();
        if sigma_x.is_nan() || sigma_x < reach {
            sigma_x = reach;
        }
        warnings.push(format!(
            "the profile in f1 has a step towards {f:.4} Hz (a run near a fold changes branch there): f1's interval reaches at least to it, and the best f1 may lie past it"
        ));
    }
    // A failed calibration nearer the best point than any that succeeded on its side is a
    // cliff (a run's branch ends at a fold there): the truth may lie anywhere up to it.
    let x_best = evaluations[best].ln_factor;
    let nearest_failure = cliff(&evaluations, x_best).map_or(f64::INFINITY, |x| (x - x_best).abs());
    if nearest_failure.is_finite() && (sigma_x.is_nan() || sigma_x < nearest_failure) {
        sigma_x = nearest_failure;
        warnings.push(
            "a run lies next to a fold at this f1 (no damping matches it a little further on): f1's interval reaches to where the calibrations fail".to_string(),
        );
    }
    let f1_hz = evaluations[best].f1_hz;
    let f1_sigma_hz = (slope_f1 * sigma_x).abs();
    if f1_sigma_hz.is_nan() || f1_sigma_hz >= 0.01 * f1_hz {
        warnings.push(format!(
            "the natural frequency is poorly determined by these runs (sigma {f1_sigma_hz:.4} Hz): measure it (a vibrometer or a ring-down) and give [beam] natural_frequency_hz"
        ));
    }
    let calibrations = evaluations.len();
    let mut profile: Vec<TimeScalePoint> = evaluations
        .iter()
        .map(|e| TimeScalePoint {
            f1_hz: e.f1_hz,
            youngs_modulus_factor: e.ln_factor.exp(),
            objective: e.objective(),
            eta_d: e.eta(),
        })
        .collect();
    profile.sort_by(|a, b| a.f1_hz.total_cmp(&b.f1_hz));
    let ln_factor = evaluations[best].ln_factor;
    let (mut cal, response, groups) = evaluations.swap_remove(best).fit.unwrap();
    let sigma_eta_fixed = cal.eta_d_sigma;
    let follows = slope_eta * sigma_x;
    let sigma_eta = sigma_eta_fixed.hypot(follows);
    let correlation = follows / sigma_eta;
    if sigma_eta.is_finite() {
        cal.eta_d_sigma = sigma_eta;
    }
    cal.warnings.extend(warnings.iter().cloned());
    let fit = TimeScaleFit {
        level: level.to_string(),
        f1_hz,
        f1_sigma_hz,
        f1_manifest_hz,
        youngs_modulus_factor: ln_factor.exp(),
        eta_d: cal.eta_d,
        eta_d_sigma_at_fixed_f1: sigma_eta_fixed,
        eta_d_sigma: cal.eta_d_sigma,
        correlation,
        profile,
        calibrations,
        seconds,
        warnings,
    };
    Ok((cal, response, groups, fit))
}
