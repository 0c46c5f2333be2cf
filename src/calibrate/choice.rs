//! No more model than the scene needs: `--model auto`.
//!
//! The candidates, cheapest first, are the exact model with N = 1, 2, … modes and the
//! third-order model. At a damping estimated cheaply (the `peak` secant with the exact
//! N = 2 model at the least excited level, which lands within a few per cent of the final
//! η and so at the measured amplitudes), each candidate's response is solved at every level over the measured
//! frequencies and compared, run by run on the branch each run lies on, with the next
//! richer model:
//! - the exact model's N is the smallest whose response matches N + 1's within the
//!   tolerance at every measured run of every level;
//! - the third-order model with that N is taken only where it matches the exact model with
//!   the same N within the same tolerance: it is never used where the two disagree.
//!
//! The difference at a run is |a − b| / max(measured, 5 % of the level's measured peak):
//! relative to what was measured, with a floor so runs far from resonance, where w and u
//! are tiny, do not decide alone. A candidate must also move η_d little: where the tip
//! bends back (0.5 g) the response barely depends on η_d, and a difference well inside the
//! amplitude tolerance is a large change of the η_d that fits. The shift a fit of every
//! run's w_d and u_d would take from the difference is, to first order,
//! Δ ln η = −Σ gᵢδᵢ / Σ gᵢ², with δᵢ the difference and gᵢ = ∂(w, u)ᵢ/∂ ln η (from the
//! exact N = 2 model at η and 1.2 η), both in units of the run's measured σ; it must stay
//! within `eta_tolerance` at every level. Every comparison is kept as evidence.

use super::{
    calibrate, model_at_runs, solve_response, CalibrationSettings, LevelModel, ModelResponse,
    ModelSpec, Objective,
};
use super::{estimate_from_peak, Measured, MeasuredPoint, ResponsePoint};
use crate::experiment::frf::FrfRow;
use crate::special::wrap_deg;
use beamscope_model::continuation::Silent;
use beamscope_model::{BeamGroups, ModelKind};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct ChoiceSettings {
    /// Largest difference between a model and the next richer one, relative to the
    /// measured value at each run.
    pub tolerance: f64,
    /// The richest exact model tried.
    pub max_modes: usize,
    /// Largest relative shift of the fitted η_d a model's difference from the next richer
    /// one may bring, at any level.
    #[serde(default = "eta_tolerance")]
    pub eta_tolerance: f64,
    /// Whether the calibration the choice serves matches the runs' lag (and so whether a
    /// model's lag difference moves its η_d).
    #[serde(default = "super::yes")]
    pub use_lag: bool,
}

fn eta_tolerance() -> f64 {
    0.01
}

impl Default for ChoiceSettings {
    fn default() -> Self {
        // Half the extraction's worst per-run peak error on rendered footage (≈ 0.3 %) is
        // about what a model may add without being seen; 0.5 % keeps it below that scale.
        ChoiceSettings {
            tolerance: 0.005,
            max_modes: 8,
            // a third of the 3 % the calibration is held to at 0.5 g
            eta_tolerance: eta_tolerance(),
            use_lag: true,
        }
    }
}

/// One level's measured runs, as the choice needs them.
#[derive(Debug, Clone)]
pub struct LevelRuns {
    pub name: String,
    pub a_z: f64,
    pub rows: Vec<FrfRow>,
}

/// A candidate compared with its reference at every level.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Comparison {
    pub candidate: String,
    pub reference: String,
    /// Largest relative difference of w_d and of u_d over every run of every level
    /// (infinite where one model has no stable orbit at a run).
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub max_w_d_difference: f64,
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub max_u_d_difference: f64,
    /// The run where the larger of the two occurs.
    pub worst_run: String,
    pub runs_compared: usize,
    /// The largest relative shift of η_d the difference would bring into a fit at one
    /// level, and that level (NaN where no level's runs depend on η_d).
    #[serde(default, deserialize_with = "crate::io::f64_or_nan")]
    pub eta_d_shift: f64,
    #[serde(default)]
    pub eta_d_shift_level: String,
    pub passes: bool,
}

/// One usable run's ∂(w_d, u_d, lag)/∂ ln η_d, in units of its measured σ (index among the
/// level's usable runs, [w, u, lag] sensitivities, [w, u, lag] σ; the lag's are 0 where
/// the run has none to compare).
type RunSensitivity = (usize, [f64; 3], [f64; 3]);

/// A model's point at a run (its index among the usable runs) on its branch.
type AtRun = (usize, String, ResponsePoint);

/// Every level's runs' sensitivity to ln η_d, from one cheap model solved at η and at
/// η·e^`log_step`: computed once, for weighing every comparison's difference by what it
/// does to the fit.
fn sensitivities(
    levels: &[LevelRuns],
    at_eta: &[ModelResponse],
    above: &[ModelResponse],
    log_step: f64,
    use_lag: bool,
) -> Vec<Vec<RunSensitivity>> {
    let settings = CalibrationSettings {
        use_lag,
        ..Default::default()
    };
    levels
        .iter()
        .zip(at_eta.iter().zip(above))
        .map(|(lv, (lo, hi))| {
            let usable: Vec<FrfRow> = lv.rows.iter().filter(|r| r.usable()).cloned().collect();
            let (lo, hi) = (model_at_runs(lo, &usable), model_at_runs(hi, &usable));
            usable
                .iter()
                .enumerate()
                .filter_map(|(k, r)| {
                    let pl = lo.iter().find(|x| x.0 == k)?.2;
                    let ph = hi.iter().find(|x| x.0 == k)?.2;
                    let m = MeasuredPoint::from_row(r, &settings)?;
                    let lag = wrap_deg(ph.w_lag_deg - pl.w_lag_deg);
                    let lag = if m.w_lag_deg.is_some() && lag.is_finite() {
                        lag / log_step / m.w_lag_sigma
                    } else {
                        0.0
                    };
                    Some((
                        k,
                        [
                            (ph.w_d - pl.w_d) / log_step / m.w_sigma,
                            (ph.u_d - pl.u_d) / log_step / m.u_sigma,
                            lag,
                        ],
                        [m.w_sigma, m.u_sigma, m.w_lag_sigma],
                    ))
                })
                .collect()
        })
        .collect()
}

/// Δ ln η a fit at a level would take from the difference between responses `a` and `b` at
/// its runs, to first order; None where no run depends on η_d.
fn eta_shift(sens: &[RunSensitivity], (a, b): (&[AtRun], &[AtRun])) -> Option<f64> {
    let (mut gd, mut gg) = (0.0, 0.0);
    for &(k, g, sigma) in sens {
        let find = |v: &[AtRun]| v.iter().find(|x| x.0 == k).map(|x| x.2);
        let (Some(pa), Some(pb)) = (find(a), find(b)) else {
            continue;
        };
        let lag = wrap_deg(pa.w_lag_deg - pb.w_lag_deg);
        let differences = [pa.w_d - pb.w_d, pa.u_d - pb.u_d, lag];
        for (i, d) in differences.into_iter().enumerate() {
            if g[i] != 0.0 && d.is_finite() {
                gd += g[i] * d / sigma[i];
                gg += g[i] * g[i];
            }
        }
    }
    // a level whose runs all but ignore η_d cannot have its fit moved by a model either;
    // the calibration there warns of its flat profile
    (gg > 1.0).then(|| (gd / gg).abs())
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModelChoiceReport {
    pub chosen: ModelSpec,
    pub reason: String,
    pub eta_d_used: f64,
    pub settings: ChoiceSettings,
    pub comparisons: Vec<Comparison>,
    /// Seconds to solve each candidate's responses at all levels.
    pub solve_seconds: BTreeMap<String, f64>,
    pub seconds: f64,
    /// Where the calibration went on to fit air drag: the chosen model against the next
    /// richer one again, with drag at the fitted η_d and drag group (the choice itself is
    /// made without drag, before drag is known).
    #[serde(default)]
    pub with_drag: Option<Comparison>,
}

fn frequency_span(rows: &[FrfRow]) -> (f64, f64) {
    let (lo, hi) = rows.iter().fold((f64::INFINITY, 0.0f64), |(a, b), r| {
        (a.min(r.f_hz), b.max(r.f_hz))
    });
    (lo - 0.15, hi + 0.15)
}

/// Compares two models' responses at every measured run of every level.
fn compare(
    levels: &[LevelRuns],
    a: (&ModelSpec, &[ModelResponse]),
    b: (&ModelSpec, &[ModelResponse]),
    settings: &ChoiceSettings,
    sensitivity: &[Vec<RunSensitivity>],
) -> Comparison {
    let (mut max_w, mut max_u, mut worst, mut worst_value, mut runs) =
        (0.0f64, 0.0f64, String::new(), -1.0f64, 0);
    let (mut shift, mut shift_level) = (f64::NAN, String::new());
    for (i, lv) in levels.iter().enumerate() {
        let usable: Vec<FrfRow> = lv.rows.iter().filter(|r| r.usable()).cloned().collect();
        let peak_w = usable.iter().filter_map(|r| r.w_d_peak).fold(0.0, f64::max);
        let peak_u = usable.iter().filter_map(|r| r.u_d_peak).fold(0.0, f64::max);
        let at_a = model_at_runs(&a.1[i], &usable);
        let at_b = model_at_runs(&b.1[i], &usable);
        let here = eta_shift(&sensitivity[i], (&at_a, &at_b));
        if let Some(x) = here.filter(|&x| shift.is_nan() || x > shift) {
            shift = x;
            shift_level = lv.name.clone();
        }
        for (k, r) in usable.iter().enumerate() {
            let pa = at_a.iter().find(|x| x.0 == k).map(|x| x.2);
            let pb = at_b.iter().find(|x| x.0 == k).map(|x| x.2);
            let (dw, du) = match (pa, pb) {
                (Some(pa), Some(pb)) => {
                    let nw = r.w_d_peak.unwrap_or(0.0).abs().max(0.05 * peak_w).max(1e-9);
                    let nu = r.u_d_peak.unwrap_or(0.0).abs().max(0.05 * peak_u).max(1e-9);
                    ((pa.w_d - pb.w_d).abs() / nw, (pa.u_d - pb.u_d).abs() / nu)
                }
                // one model has no stable orbit where the run was measured: they disagree
                _ => (f64::INFINITY, f64::INFINITY),
            };
            runs += 1;
            max_w = max_w.max(dw);
            max_u = max_u.max(du);
            if dw.max(du) > worst_value {
                worst_value = dw.max(du);
                worst = r.run.clone();
            }
        }
    }
    Comparison {
        candidate: a.0.name(),
        reference: b.0.name(),
        max_w_d_difference: max_w,
        max_u_d_difference: max_u,
        worst_run: worst,
        runs_compared: runs,
        passes: runs > 0
            && max_w <= settings.tolerance
            && max_u <= settings.tolerance
            // NaN (no level's runs depend on η_d) cannot fail it
            && (shift.is_nan() || shift <= settings.eta_tolerance),
        eta_d_shift: shift,
        eta_d_shift_level: shift_level,
    }
}

/// "0.4 % (at 0.5g)", or "nothing measurable" where no level's runs depend on η_d.
fn shift_words(c: &Comparison) -> String {
    if c.eta_d_shift.is_finite() {
        format!(
            "{:.2} % (at {})",
            100.0 * c.eta_d_shift,
            c.eta_d_shift_level
        )
    } else {
        "nothing measurable".into()
    }
}

/// The damping the models are compared at: the `peak` secant with the exact N = 2 model at
/// the least excited level with three usable runs (else `fallback`). There the response
/// depends most on η_d; at 0.5 g the tip bends back, and the estimate came out 38 % low,
/// which put every comparison at amplitudes the calibration never reaches.
fn damping_estimate(
    groups: BeamGroups,
    levels: &[LevelRuns],
    fallback: &LevelRuns,
) -> anyhow::Result<f64> {
    let settings_n2 = CalibrationSettings {
        objective: Objective::Peak,
        model: ModelSpec {
            kind: ModelKind::Exact,
            n_modes: 2,
        },
        ..Default::default()
    };
    let at = levels
        .iter()
        .filter(|l| l.rows.iter().filter(|r| r.usable()).count() >= 3)
        .min_by(|a, b| a.a_z.total_cmp(&b.a_z))
        .unwrap_or(fallback);
    Ok(
        match calibrate(groups, at.a_z, &at.rows, &settings_n2, |_| {}) {
            Ok((estimate, _)) => estimate.eta_d,
            // Where the manifest's f₁ is off (its E a few per cent wrong), the model at the
            // peak run's frequency may never reach the measured amplitude; the η that matches
            // the model's own peak to it is biased high by 10–30 % but sets the amplitudes
            // the models are compared at well enough.
            Err(_) => {
                let measured = Measured::from_rows(&at.rows, &settings_n2)?;
                let level = LevelModel {
                    groups,
                    a_z: at.a_z,
                    eta_d: settings_n2.eta_prior,
                    drag: settings_n2.drag_group,
                    model: settings_n2.model,
                };
                estimate_from_peak(
                    level,
                    &measured.points,
                    measured.peak,
                    &settings_n2,
                    measured.f_range,
                    &mut Vec::new(),
                    &mut |_| {},
                )?
                .eta
            }
        },
    )
}

/// Chooses the model for a calibration at `levels[calibration_level]`, with the evidence.
pub fn choose_model(
    groups: BeamGroups,
    levels: &[LevelRuns],
    calibration_level: usize,
    settings: &ChoiceSettings,
    mut progress: impl FnMut(&str),
) -> anyhow::Result<ModelChoiceReport> {
    let started = std::time::Instant::now();
    anyhow::ensure!(
        calibration_level < levels.len(),
        "no level to choose the model at"
    );
    let exact = |n| ModelSpec {
        kind: ModelKind::Exact,
        n_modes: n,
    };
    progress("model choice: damping estimate with the exact model, N = 2");
    let eta = damping_estimate(groups, levels, &levels[calibration_level])?;
    let mut solve_seconds = BTreeMap::new();
    let mut solve_all = |spec: ModelSpec, eta: f64, progress: &mut dyn FnMut(&str)| {
        progress(&format!("model choice: responses of {}", spec.name()));
        let t = std::time::Instant::now();
        let r: anyhow::Result<Vec<ModelResponse>> = levels
            .par_iter()
            .map(|lv| {
                let (lo, hi) = frequency_span(&lv.rows);
                let at = LevelModel {
                    groups,
                    a_z: lv.a_z,
                    eta_d: eta,
                    drag: 0.0,
                    model: spec,
                };
                solve_response(&at, lo, hi, &mut Silent)
            })
            .collect();
        *solve_seconds.entry(spec.name()).or_insert(0.0) += t.elapsed().as_secs_f64();
        r
    };
    let mut comparisons = Vec::new();
    let mut current = exact(1);
    let mut current_resp = solve_all(current, eta, &mut progress)?;
    let log_step = 1.2f64.ln();
    let n2_at_eta = solve_all(exact(2), eta, &mut progress)?;
    let n2_above = solve_all(exact(2), eta * log_step.exp(), &mut progress)?;
    let sensitivity = sensitivities(levels, &n2_at_eta, &n2_above, log_step, settings.use_lag);
    let mut n2 = Some(n2_at_eta);
    let mut chosen = None;
    while current.n_modes < settings.max_modes {
        let next = exact(current.n_modes + 1);
        let next_resp = match n2.take().filter(|_| next.n_modes == 2) {
            Some(r) => r,
            None => solve_all(next, eta, &mut progress)?,
        };
        let c = compare(
            levels,
            (&current, &current_resp),
            (&next, &next_resp),
            settings,
            &sensitivity,
        );
        let passes = c.passes;
        comparisons.push(c);
        if passes {
            chosen = Some(current);
            break;
        }
        current = next;
        current_resp = next_resp;
    }
    let converged = chosen.is_some();
    let (exact_choice, exact_resp) = (current, current_resp);
    let third = ModelSpec {
        kind: ModelKind::ThirdOrder,
        n_modes: exact_choice.n_modes,
    };
    let third_resp = solve_all(third, eta, &mut progress)?;
    let c = compare(
        levels,
        (&third, &third_resp),
        (&exact_choice, &exact_resp),
        settings,
        &sensitivity,
    );
    let third_ok = c.passes;
    let third_note = format!(
        "the third-order model with N = {} {} the exact one (largest difference {:.2} % in w_d, {:.2} % in u_d, at {})",
        third.n_modes,
        if third_ok { "matches" } else { "disagrees with" },
        100.0 * c.max_w_d_difference,
        100.0 * c.max_u_d_difference,
        c.worst_run
    );
    comparisons.push(c);
    let exact_note = if converged {
        format!(
            "the exact model with N = {} matches N = {} within {:.2} % at every measured run and moves eta_d by {} at most",
            exact_choice.n_modes,
            exact_choice.n_modes + 1,
            100.0 * settings.tolerance,
            comparisons
                .iter()
                .rfind(|c| c.candidate.starts_with("exact"))
                .map_or("?".into(), shift_words)
        )
    } else {
        format!(
            "no N up to {} matches N + 1 within {:.2} % and moves eta_d by {:.1} % at most: the richest was taken",
            settings.max_modes,
            100.0 * settings.tolerance,
            100.0 * settings.eta_tolerance
        )
    };
    let (chosen, reason) = if third_ok {
        (
            third,
            format!("{exact_note}, and {third_note}: third order is enough"),
        )
    } else {
        (exact_choice, format!("{exact_note}; {third_note}"))
    };
    Ok(ModelChoiceReport {
        chosen,
        reason,
        eta_d_used: eta,
        settings: *settings,
        comparisons,
        solve_seconds,
        seconds: started.elapsed().as_secs_f64(),
        with_drag: None,
    })
}

/// The chosen model against the one it was compared with (the exact model with one mode
/// more, or with the same N for the third-order model), both with air drag at `eta_d` and
/// `drag_group`: whether the choice made without drag still holds with it.
pub fn recheck_with_drag(
    groups: BeamGroups,
    levels: &[LevelRuns],
    chosen: ModelSpec,
    (eta_d, drag_group): (f64, f64),
    settings: &ChoiceSettings,
) -> anyhow::Result<Comparison> {
    let reference = ModelSpec {
        kind: ModelKind::Exact,
        n_modes: chosen.n_modes + usize::from(chosen.kind == ModelKind::Exact),
    };
    let solve = |spec: ModelSpec| -> anyhow::Result<Vec<ModelResponse>> {
        levels
            .par_iter()
            .map(|lv| {
                let (lo, hi) = frequency_span(&lv.rows);
                let at = LevelModel {
                    groups,
                    a_z: lv.a_z,
                    eta_d,
                    drag: drag_group,
                    model: spec,
                };
                solve_response(&at, lo, hi, &mut Silent)
            })
            .collect()
    };
    let (a, b) = (solve(chosen)?, solve(reference)?);
    // without sensitivities the η_d shift is not judged: the amplitudes decide
    let no_sensitivity = vec![Vec::new(); levels.len()];
    Ok(compare(
        levels,
        (&chosen, &a),
        (&reference, &b),
        settings,
        &no_sensitivity,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::frf::RunStatus;

    /// Rows "measured" from an exact-model response: the model is its own truth.
    fn rows_from(resp: &ModelResponse, level: &str, fs: &[f64]) -> Vec<FrfRow> {
        fs.iter()
            .map(|&f| {
                let p = resp.stable_at(f)[0];
                let mut r: FrfRow = serde_json::from_value(serde_json::json!({
                    "level": level, "base_rms_g": 0.0, "run": format!("{level}/{f}"),
                    "footage": "", "f_hz": f, "status": "ok", "note": "",
                }))
                .unwrap();
                r.w_d_peak = Some(p.w_d);
                r.u_d_peak = Some(p.u_d);
                r.w_d_spread = Some(0.0);
                r.u_d_spread = Some(0.0);
                r.status = RunStatus::Ok;
                r
            })
            .collect()
    }

    #[test]
    fn tiny_amplitudes_take_the_third_order_model_and_large_ones_refuse_it() {
        let groups = BeamGroups::reference();
        let fs = [8.6, 8.9, 9.05, 9.12, 9.2, 9.4, 9.7];
        let truth = |a_z: f64| {
            let at = LevelModel {
                groups,
                a_z,
                eta_d: 0.0037,
                drag: 0.0,
                model: ModelSpec {
                    kind: ModelKind::Exact,
                    n_modes: 3,
                },
            };
            solve_response(&at, 8.4, 9.9, &mut Silent).unwrap()
        };
        // a_z = 0.004: peak w/L of about 4 %, where the third-order expansion is exact
        // to far better than 0.5 %.
        let small = LevelRuns {
            name: "tiny".into(),
            a_z: 0.004,
            rows: rows_from(&truth(0.004), "tiny", &fs),
        };
        let settings = ChoiceSettings {
            tolerance: 0.005,
            max_modes: 4,
            ..Default::default()
        };
        let r = choose_model(groups, std::slice::from_ref(&small), 0, &settings, |_| {}).unwrap();
        assert_eq!(r.chosen.kind, ModelKind::ThirdOrder, "{}", r.reason);
        assert!(
            (r.eta_d_used / 0.0037 - 1.0).abs() < 0.05,
            "{}",
            r.eta_d_used
        );
        // At 0.1 (the 0.2 g level) the third-order model overshoots the peak by several %.
        let large = LevelRuns {
            name: "large".into(),
            a_z: 0.10,
            rows: rows_from(&truth(0.10), "large", &fs),
        };
        let r = choose_model(groups, &[large], 0, &settings, |_| {}).unwrap();
        assert_eq!(r.chosen.kind, ModelKind::Exact, "{}", r.reason);
        let third = r.comparisons.last().unwrap();
        assert!(
            !third.passes && third.max_w_d_difference > 0.01,
            "{third:?}"
        );
        // every exact step before the choice failed, the one chosen passed
        let exact: Vec<&Comparison> = r
            .comparisons
            .iter()
            .filter(|c| c.candidate.starts_with("exact"))
            .collect();
        assert!(exact.last().unwrap().passes);
        assert!(exact[..exact.len() - 1].iter().all(|c| !c.passes));
    }
}
