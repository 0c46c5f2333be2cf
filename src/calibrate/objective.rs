//! The calibration's objectives over η_d, from each run's η table: `peak` matches the
//! largest measured w_d with the model at that run's own frequency, on its branch; `curve`
//! is the weighted least squares of every run's w_d and u_d. Both add the tip's lag behind
//! the base where the runs measured it (docs/decisions/0018): beside a fold the amplitude
//! barely moves with η_d, the lag does. [`fit_over_bracket`] minimises one over a bracket
//! and takes the uncertainty from its profile.

use super::{CalibrationSettings, EtaTable, Objective};
use crate::experiment::frf::FrfRow;
use crate::minimise::golden_section_min;
use crate::special::wrap_deg;
use serde::{Deserialize, Serialize};

/// A measured run as the calibration sees it.
#[derive(Debug, Clone, Serialize)]
pub struct MeasuredPoint {
    pub run: String,
    pub f_hz: f64,
    pub w_d: f64,
    pub w_sigma: f64,
    pub u_d: f64,
    pub u_sigma: f64,
    /// The lag of w's fundamental behind the base (degrees) and its σ, where it is used.
    pub w_lag_deg: Option<f64>,
    pub w_lag_sigma: f64,
}

impl MeasuredPoint {
    pub fn from_row(r: &FrfRow, settings: &CalibrationSettings) -> Option<MeasuredPoint> {
        if !r.usable() {
            return None;
        }
        let floor = settings.relative_floor;
        let (w, u) = (r.w_d_peak?, r.u_d_peak?);
        // σ: the measured cycle-to-cycle spread, never below the extraction's floor.
        let sig = |v: f64, spread: Option<f64>| {
            let f = floor * v.abs() + 2e-4;
            spread.unwrap_or(0.0).hypot(f)
        };
        Some(MeasuredPoint {
            run: r.run.clone(),
            f_hz: r.f_hz,
            w_d: w,
            w_sigma: sig(w, r.w_d_spread),
            u_d: u,
            u_sigma: sig(u, r.u_d_spread),
            w_lag_deg: r.w_lag_deg.filter(|_| settings.use_lag),
            w_lag_sigma: r
                .w_lag_spread_deg
                .unwrap_or(0.0)
                .hypot(settings.lag_floor_deg),
        })
    }

    /// The squared, σ-weighted misfit of the model's lag (0 where either is missing).
    fn lag_misfit(&self, model_lag_deg: f64) -> f64 {
        match self.w_lag_deg {
            Some(m) if model_lag_deg.is_finite() => {
                (wrap_deg(model_lag_deg - m) / self.w_lag_sigma).powi(2)
            }
            _ => 0.0,
        }
    }

    /// How many values of this run an objective compares: w_d (with u_d for `curve`) and,
    /// where used, the lag.
    fn compared(&self, objective: Objective) -> usize {
        let amplitudes = if objective == Objective::Peak { 1 } else { 2 };
        amplitudes + usize::from(self.w_lag_deg.is_some())
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ObjectivePoint {
    pub eta_d: f64,
    /// Infinite where the run's branch has no stable orbit at this η.
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub value: f64,
}

pub fn objective_value(
    objective: Objective,
    tables: &[EtaTable],
    points: &[MeasuredPoint],
    peak: usize,
    eta: f64,
) -> f64 {
    match objective {
        Objective::Peak => {
            let m = &points[peak];
            match tables[peak].at(eta) {
                Some(v) => ((v[0] - m.w_d) / m.w_sigma).powi(2) + m.lag_misfit(v[3]),
                None => f64::INFINITY,
            }
        }
        // `auto` is resolved before; taken as `curve` should it arrive here
        Objective::Curve | Objective::Auto => points
            .iter()
            .zip(tables)
            .map(|(m, t)| match t.at(eta) {
                Some(v) => {
                    ((v[0] - m.w_d) / m.w_sigma).powi(2)
                        + ((v[1] - m.u_d) / m.u_sigma).powi(2)
                        + m.lag_misfit(v[3])
                }
                None => 0.0,
            })
            .sum(),
    }
}

/// The objective's minimum over a bracket of η_d and its uncertainty.
pub struct BracketFit {
    pub eta: f64,
    /// The objective at `eta`.
    pub best: f64,
    /// `best` per degree of freedom.
    pub reduced_chi2: f64,
    /// More values are compared than η_d can meet (every `curve`; `peak` with its run's
    /// lag): `reduced_chi2` then says how well they agree.
    pub overdetermined: bool,
    /// NaN where the profile never rises by the criterion on either side.
    pub sigma: f64,
    /// The objective at 81 values of η over the bracket, and 49 more within 6σ of the
    /// minimum (with the lag a profile can be far narrower than the bracket's steps).
    pub profile: Vec<ObjectivePoint>,
    /// The minimum lies at the bracket's edge: the bracket must grow.
    pub at_edge: bool,
}

/// Minimises the objective over `bracket` (in log η: the lowest of 81 points, refined by
/// golden section); σ is where the objective rises by Δχ² = 1 either side, inflated by the
/// reduced χ² where more values are compared than η_d can meet and the fit is worse than
/// their σ say. A minimum at the bracket's edge is flagged
/// (`at_edge`): the caller widens the bracket.
pub fn fit_over_bracket(
    objective: Objective,
    tables: &[EtaTable],
    points: &[MeasuredPoint],
    peak: usize,
    bracket: (f64, f64),
) -> anyhow::Result<BracketFit> {
    let (lo, hi) = bracket;
    let obj = |eta: f64| objective_value(objective, tables, points, peak, eta);
    let grid = |i: usize| (lo.ln() + (hi.ln() - lo.ln()) * i as f64 / 80.0).exp();
    let profile: Vec<ObjectivePoint> = (0..=80)
        .map(|i| ObjectivePoint {
            eta_d: grid(i),
            value: obj(grid(i)),
        })
        .collect();
    // The profile's lowest point, refined by golden section between its neighbours: the
    // objective is flat past the η where a run's branch stops reaching its frequency (its
    // table is clamped there), and a golden section over the whole bracket followed such a
    // plateau to the bracket's edge.
    let i = (0..profile.len())
        .min_by(|&a, &b| profile[a].value.total_cmp(&profile[b].value))
        .unwrap_or(40);
    let (a, b) = (grid(i.saturating_sub(1)), grid((i + 1).min(80)));
    let x = golden_section_min(|x| obj(x.exp()), a.ln(), b.ln(), 60);
    let eta = x.exp();
    let best = obj(eta);
    let at_edge = i == 0 || i == 80;
    let dof = match objective {
        Objective::Peak => points[peak].compared(objective).saturating_sub(1).max(1) as f64,
        Objective::Curve | Objective::Auto => {
            let compared: usize = points.iter().map(|p| p.compared(objective)).sum();
            compared.saturating_sub(1).max(1) as f64
        }
    };
    let reduced = best / dof;
    // Where more values are compared than η_d can meet, a misfit beyond their σ widens the
    // interval; the amplitude alone at the peak run is always met.
    let overdetermined = objective != Objective::Peak || points[peak].compared(objective) > 1;
    let inflate = if overdetermined {
        reduced.max(1.0)
    } else {
        1.0
    };
    // the first η either side where the objective rises by `inflate`
    let cross = |dir: f64| {
        let mut step = 1e-4;
        let mut e = eta;
        while step < 1.0 {
            let next = eta * (dir * step).exp();
            if obj(next) - best >= inflate {
                // refine by bisection between e and next
                let (mut a, mut b) = (e, next);
                for _ in 0..40 {
                    let m = 0.5 * (a + b);
                    if obj(m) - best >= inflate {
                        b = m;
                    } else {
                        a = m;
                    }
                }
                return Some(0.5 * (a + b));
            }
            e = next;
            step *= 1.3;
        }
        None
    };
    let sigma = match (cross(-1.0), cross(1.0)) {
        (Some(a), Some(b)) => 0.5 * (b - a),
        (Some(a), None) => eta - a,
        (None, Some(b)) => b - eta,
        (None, None) => f64::NAN,
    };
    let mut profile = profile;
    if sigma.is_finite() && sigma > 0.0 {
        let (a, b) = ((eta - 6.0 * sigma).max(lo), (eta + 6.0 * sigma).min(hi));
        profile.extend((0..=48).map(|i| {
            let e = a + (b - a) * i as f64 / 48.0;
            ObjectivePoint {
                eta_d: e,
                value: obj(e),
            }
        }));
        profile.sort_by(|p, q| p.eta_d.total_cmp(&q.eta_d));
    }
    Ok(BracketFit {
        eta,
        best,
        reduced_chi2: reduced,
        overdetermined,
        sigma,
        profile,
        at_edge,
    })
}

/// The runs whose model values are furthest from the measured ones at `eta`, worst first,
/// as "run (w_d measured vs model)": what an error at the bounds names.
pub fn worst_runs(tables: &[EtaTable], points: &[MeasuredPoint], eta: f64, n: usize) -> String {
    let mut misfit: Vec<(f64, String)> = points
        .iter()
        .zip(tables)
        .filter_map(|(m, t)| {
            let v = t.at(eta)?;
            Some((
                ((v[0] - m.w_d) / m.w_sigma).abs(),
                format!("{} (w_d {:.4} measured, {:.4} model)", m.run, m.w_d, v[0]),
            ))
        })
        .collect();
    misfit.sort_by(|a, b| b.0.total_cmp(&a.0));
    let names: Vec<String> = misfit.into_iter().take(n).map(|m| m.1).collect();
    if names.is_empty() {
        "no run has a stable model orbit there".into()
    } else {
        names.join("; ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run whose w_d moves 50 % for a doubling of η_d and is measured to 1e-5: σ is far
    /// below the 81-point grid's 0.4 % steps, and the profile must still draw its minimum.
    #[test]
    fn a_profile_narrower_than_the_brackets_steps_is_sampled_around_its_minimum() {
        let model = |eta: f64| 0.5 + 0.72 * (eta / 0.0037).ln();
        let table = EtaTable {
            run: "r".into(),
            f_hz: 9.3,
            branch: "single".into(),
            samples: (0..=40)
                .map(|i| {
                    let eta = 0.0032 * (0.0043f64 / 0.0032).powf(i as f64 / 40.0);
                    [eta, model(eta), 0.0, 0.0, f64::NAN]
                })
                .collect(),
        };
        let point = MeasuredPoint {
            run: "r".into(),
            f_hz: 9.3,
            w_d: model(0.0037),
            w_sigma: 1e-5,
            u_d: 0.0,
            u_sigma: 1.0,
            w_lag_deg: None,
            w_lag_sigma: 0.1,
        };
        let fit =
            fit_over_bracket(Objective::Peak, &[table], &[point], 0, (0.0032, 0.0043)).unwrap();
        // Δχ² = 1 where 0.72 Δ ln η = 1e-5: σ = 0.0037 · 1.39e-5
        let expected_sigma = 0.0037 * 1e-5 / 0.72;
        assert!((fit.eta / 0.0037 - 1.0).abs() < 1e-6, "{}", fit.eta);
        assert!(
            (fit.sigma / expected_sigma - 1.0).abs() < 0.05,
            "σ {} against {expected_sigma}",
            fit.sigma
        );
        let near: Vec<&ObjectivePoint> = fit
            .profile
            .iter()
            .filter(|p| (p.eta_d - fit.eta).abs() <= 6.0 * fit.sigma)
            .collect();
        assert!(near.len() >= 49, "{} points within 6σ", near.len());
        assert!(fit.profile.windows(2).all(|w| w[0].eta_d <= w[1].eta_d));
        // and the sampled profile crosses Δχ² = 1 at ±σ
        let at_sigma = near
            .iter()
            .min_by(|a, b| {
                ((a.eta_d - fit.eta - fit.sigma).abs())
                    .total_cmp(&(b.eta_d - fit.eta - fit.sigma).abs())
            })
            .unwrap();
        assert!(
            (at_sigma.value - fit.best - 1.0).abs() < 0.3,
            "{}",
            at_sigma.value
        );
    }
}
