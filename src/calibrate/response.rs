//! The model's frequency response at one level: solved by continuation (harmonic balance)
//! or taken from the bundled output where beam and forcing match; the stable values at
//! each measured run's frequency on the branch it lies on; the orbit at a run.

use super::{LevelModel, ModelSpec};
use crate::experiment::frf::FrfRow;
use beamscope_model::continuation::{
    balanced_orbits_crossing, continue_branch, orbits_crossing, Branch, ContinuationObserver,
    ContinuationSettings, OrbitMethod, Silent,
};
use beamscope_model::orbit::{periodic_orbit, Parameter, PeriodicOrbit, ShootingSettings};
use beamscope_model::{with_model, AnyModel, BeamGroups, Excitation};
use rayon::prelude::*;
use serde::Serialize;

/// A point of a model frequency response.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ResponsePoint {
    pub f_hz: f64,
    pub w_d: f64,
    pub u_d: f64,
    pub rot_deg: f64,
    /// The lag of tip w's fundamental behind the base, degrees (NaN from bundled output).
    pub w_lag_deg: f64,
    pub stable: bool,
}

/// The model's response at one level, with where it came from.
#[derive(Debug, Clone, Serialize)]
pub struct ModelResponse {
    pub points: Vec<ResponsePoint>,
    pub folds_hz: Vec<f64>,
    pub source: String,
    pub seconds: f64,
    #[serde(skip)]
    pub branch: Option<Branch>,
    /// The model and beam a solved branch belongs to: with them, values at a run's
    /// frequency are Newton-solved there instead of interpolated between branch points.
    #[serde(skip)]
    pub solved_with: Option<(BeamGroups, ModelSpec)>,
}

impl ModelResponse {
    /// Stable model values at `f_hz`, in branch order (interpolated between points).
    pub fn stable_at(&self, f_hz: f64) -> Vec<ResponsePoint> {
        let mut out = Vec::new();
        for w in self.points.windows(2) {
            let (a, b) = (w[0], w[1]);
            if (a.f_hz - f_hz) * (b.f_hz - f_hz) > 0.0
                || a.f_hz == b.f_hz
                || !(a.stable && b.stable)
            {
                continue;
            }
            let t = (f_hz - a.f_hz) / (b.f_hz - a.f_hz);
            let lerp = |x: f64, y: f64| x + t * (y - x);
            out.push(ResponsePoint {
                f_hz,
                w_d: lerp(a.w_d, b.w_d),
                u_d: lerp(a.u_d, b.u_d),
                rot_deg: lerp(a.rot_deg, b.rot_deg),
                w_lag_deg: lerp(a.w_lag_deg, b.w_lag_deg),
                stable: true,
            });
        }
        out
    }

    pub fn peak(&self) -> Option<ResponsePoint> {
        self.points
            .iter()
            .copied()
            .max_by(|a, b| a.w_d.total_cmp(&b.w_d))
    }
}

fn response_from_branch(
    groups: &BeamGroups,
    model: &ModelSpec,
    branch: Branch,
    source: String,
    seconds: f64,
) -> ModelResponse {
    ModelResponse {
        points: branch
            .points
            .iter()
            .map(|p| ResponsePoint {
                f_hz: groups.hz_from_omega(p.excitation.omega),
                w_d: p.peaks.w_d,
                u_d: p.peaks.u_d,
                rot_deg: p.peaks.rotation_deg,
                w_lag_deg: p.peaks.w_lag_deg,
                stable: p.stable,
            })
            .collect(),
        folds_hz: branch
            .bifurcations
            .iter()
            .filter(|b| b.kind == beamscope_model::continuation::BifurcationKind::Fold)
            .map(|b| groups.hz_from_omega(b.parameter_value))
            .collect(),
        source,
        seconds,
        branch: Some(branch),
        solved_with: Some((*groups, *model)),
    }
}

/// Solves the frequency response over [f_lo, f_hi] Hz.
pub fn solve_response(
    at: &LevelModel,
    f_lo: f64,
    f_hi: f64,
    observer: &mut impl ContinuationObserver,
) -> anyhow::Result<ModelResponse> {
    let started = std::time::Instant::now();
    let LevelModel {
        groups,
        a_z,
        eta_d,
        drag,
        ref model,
    } = *at;
    let m = model.build(groups);
    let (w0, w1) = (groups.omega_from_hz(f_lo), groups.omega_from_hz(f_hi));
    let exc = Excitation {
        a_z,
        eta_d,
        omega: w0,
        drag,
    };
    let mut settings = ContinuationSettings::frequency_sweep(w0, w1);
    settings.method = OrbitMethod::harmonic_balance();
    let branch = with_model!(&m, mm => continue_branch(mm, &exc, &settings, None, observer))
        .map_err(|e| {
            anyhow::anyhow!(
                "model response at a_z = {a_z:.4}, eta_d = {eta_d:.5}: {} (after {} points)",
                e.error,
                e.branch.points.len()
            )
        })?;
    Ok(response_from_branch(
        &groups,
        model,
        branch,
        format!(
            "solved by harmonic balance ({}, eta_d = {eta_d:.6})",
            model.name()
        ),
        started.elapsed().as_secs_f64(),
    ))
}

/// The stable model values at each run's frequency, in branch order: Newton-solved at
/// exactly that frequency from the neighbouring branch points where the response has its
/// branch, interpolated between branch points otherwise (bundled output keeps no states).
fn stable_at_runs(response: &ModelResponse, rows: &[FrfRow]) -> Vec<Vec<ResponsePoint>> {
    let (Some(branch), Some((groups, spec))) = (&response.branch, &response.solved_with) else {
        return rows.iter().map(|r| response.stable_at(r.f_hz)).collect();
    };
    let model = spec.build(*groups);
    rows.par_iter()
        .map(|r| {
            let omega = groups.omega_from_hz(r.f_hz);
            let exact: Vec<ResponsePoint> = with_model!(&model, m => balanced_orbits_crossing(
                m, branch, omega, Parameter::Omega
            ))
            .into_iter()
            .filter(|o| o.stable())
            .map(|o| ResponsePoint {
                f_hz: r.f_hz,
                w_d: o.peaks.w_d,
                u_d: o.peaks.u_d,
                rot_deg: o.peaks.rotation_deg,
                w_lag_deg: o.peaks.w_lag_deg,
                stable: true,
            })
            .collect();
            if exact.is_empty() {
                response.stable_at(r.f_hz)
            } else {
                exact
            }
        })
        .collect()
}

/// Of the stable orbits at one frequency (peak w_d each, in branch order), the one nearest
/// a measured w_d in ratio, and the branch that makes it: `single`, `upper`, `lower`, or
/// its place among several.
pub(crate) fn nearest_branch(w_d: &[f64], measured: f64) -> Option<(usize, String)> {
    let (j, &best) = w_d.iter().enumerate().min_by(|a, b| {
        (a.1 / measured)
            .ln()
            .abs()
            .total_cmp(&(b.1 / measured).ln().abs())
    })?;
    let n = w_d.len();
    let label = if n == 1 {
        "single".to_string()
    } else if w_d.iter().all(|&w| w <= best) {
        "upper".to_string()
    } else if j == n - 1 || w_d.iter().all(|&w| w >= best) {
        "lower".to_string()
    } else {
        format!("stable orbit {} of {n}", j + 1)
    };
    Some((j, label))
}

/// Where the model lies for each run, on the branch the run is assigned to.
pub fn model_at_runs(
    response: &ModelResponse,
    rows: &[FrfRow],
) -> Vec<(usize, String, ResponsePoint)> {
    let mut out = Vec::new();
    for (i, (r, cands)) in rows.iter().zip(stable_at_runs(response, rows)).enumerate() {
        if cands.is_empty() {
            continue;
        }
        let w = r.w_d_peak.unwrap_or(cands[0].w_d);
        let ws: Vec<f64> = cands.iter().map(|c| c.w_d).collect();
        let Some((j, label)) = nearest_branch(&ws, w) else {
            continue;
        };
        let best = &cands[j];
        out.push((i, label, *best));
    }
    out
}

/// How close a bundled output's parameters must be to be used instead of solving.
#[derive(Debug, Clone, Copy)]
pub struct BundleTolerance {
    /// γ, χ and the time scale T: away from resonance the response moves ~10× as fast as
    /// the natural frequency, so these must agree far better than the measurement.
    pub groups: f64,
    /// a_z and η_d: the response is at most proportional to them.
    pub forcing: f64,
}

impl Default for BundleTolerance {
    fn default() -> Self {
        BundleTolerance {
            groups: 1e-4,
            forcing: 1e-3,
        }
    }
}

/// The bundled solver output (`model/frf/`) that matches a level, if any: same model and
/// N, γ, χ and T within `tol.groups`, a_z, η_d within `tol.forcing` (relative), and the
/// same drag group (a `solve.json` without one was solved in vacuo).
pub fn bundled_response(
    groups: &BeamGroups,
    a_z: f64,
    eta_d: f64,
    drag: f64,
    model: &ModelSpec,
    tol: BundleTolerance,
) -> Option<ModelResponse> {
    let close_with = |t: f64| move |a: f64, b: f64| ((a - b) / b).abs() <= t;
    let (close, close_forcing) = (close_with(tol.groups), close_with(tol.forcing));
    for curve in crate::bundled::curves() {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(curve.solve_json) else {
            continue;
        };
        let b = &v["beam"];
        let same_model = v["model"].as_str() == Some(&model.kind.to_string())
            && v["modes"].as_u64() == Some(model.n_modes as u64);
        let num = |x: &serde_json::Value| x.as_f64().unwrap_or(f64::NAN);
        if !(same_model
            && close(num(&b["gamma"]), groups.gamma)
            && close(num(&b["chi"]), groups.chi)
            && close(num(&b["time_scale_s"]), groups.time_scale_s)
            && close_forcing(num(&v["a_z"]), a_z)
            && close_forcing(num(&v["eta_d"]), eta_d)
            && v["drag_group"].as_f64().unwrap_or(0.0) == drag)
        {
            continue;
        }
        let mut rdr = csv::Reader::from_reader(curve.branch_csv.as_bytes());
        let mut points = Vec::new();
        let mut folds = Vec::new();
        for rec in rdr.records().flatten() {
            let f = |i: usize| rec.get(i).and_then(|s| s.parse::<f64>().ok());
            points.push(ResponsePoint {
                f_hz: f(0)?,
                w_d: f(2)?,
                u_d: f(3)?,
                rot_deg: f(4)?,
                w_lag_deg: f64::NAN,
                stable: rec.get(5) == Some("true"),
            });
            if rec.get(7) == Some("fold") {
                folds.push(f(0)?);
            }
        }
        return Some(ModelResponse {
            points,
            folds_hz: folds,
            source: format!(
                "bundled {} (gamma {:.4} vs {:.4}, a_z {:.4} vs {:.4}, eta_d {} vs {:.5})",
                curve.name,
                num(&b["gamma"]),
                groups.gamma,
                num(&v["a_z"]),
                a_z,
                num(&v["eta_d"]),
                eta_d
            ),
            seconds: 0.0,
            branch: None,
            solved_with: None,
        });
    }
    None
}

/// The response at (a_z, η_d): from the bundled output where one matches (see
/// [`BundleTolerance`]), otherwise solved over [f_lo, f_hi].
pub fn model_response(at: &LevelModel, f_lo: f64, f_hi: f64) -> anyhow::Result<ModelResponse> {
    let tol = BundleTolerance::default();
    if let Some(r) = bundled_response(&at.groups, at.a_z, at.eta_d, at.drag, &at.model, tol) {
        return Ok(r);
    }
    solve_response(at, f_lo, f_hi, &mut Silent)
}

/// The model's periodic orbit at one run: at that frequency, on the stable branch whose
/// w_d is nearest the measured one (the branch the run is assigned to). Solves the branch
/// up to the run's frequency when `response` has none (bundled output holds no states).
pub fn orbit_for_run(
    at: &LevelModel,
    response: &ModelResponse,
    f_hz: f64,
    w_d_measured: f64,
    f_lo: f64,
) -> anyhow::Result<(AnyModel, PeriodicOrbit)> {
    let LevelModel {
        groups,
        a_z,
        eta_d,
        drag,
        ref model,
    } = *at;
    let solved;
    let branch = match &response.branch {
        Some(b) => b,
        None => {
            solved = solve_response(at, f_lo.min(f_hz - 0.2), f_hz + 0.05, &mut Silent)?;
            solved
                .branch
                .as_ref()
                .expect("solved responses keep their branch")
        }
    };
    let m = model.build(groups);
    let omega = groups.omega_from_hz(f_hz);
    let shooting = ShootingSettings::default();
    let mut orbits: Vec<PeriodicOrbit> =
        with_model!(&m, mm => orbits_crossing(mm, branch, omega, Parameter::Omega, &shooting))
            .into_iter()
            .filter(|o| o.stable())
            .collect();
    if orbits.is_empty() {
        let exc = Excitation {
            a_z,
            eta_d,
            omega,
            drag,
        };
        let zero = vec![0.0; 2 * model.n_modes];
        orbits.push(
            with_model!(&m, mm => periodic_orbit(mm, &exc, &zero, &shooting))
                .map_err(|e| anyhow::anyhow!("model orbit at {f_hz} Hz: {e}"))?,
        );
    }
    let ws: Vec<f64> = orbits.iter().map(|o| o.peaks.w_d).collect();
    let (j, _) = nearest_branch(&ws, w_d_measured.max(1e-9))
        .ok_or_else(|| anyhow::anyhow!("no model orbit at {f_hz} Hz"))?;
    let best = orbits.swap_remove(j);
    Ok((m, best))
}

#[cfg(test)]
mod tests {
    use super::*;
    use beamscope_model::ModelKind;

    #[test]
    fn bundled_output_is_used_only_for_the_same_beam_and_forcing() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        let solve: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(root.join("model/frf/fig4-exact-n6-az0.1211/solve.json"))
                .unwrap(),
        )
        .unwrap();
        let a_z = solve["a_z"].as_f64().unwrap();
        let eta = solve["eta_d"].as_f64().unwrap();
        let groups = BeamGroups::reference();
        let model = ModelSpec {
            kind: ModelKind::Exact,
            n_modes: 6,
        };
        let tol = BundleTolerance::default();
        let r = bundled_response(&groups, a_z, eta, 0.0, &model, tol).expect("the fig4 output");
        assert!(r.source.contains("fig4"), "{}", r.source);
        assert!(r.points.len() > 50 && r.folds_hz.len() == 2);
        // Another N, another model, or a time scale 0.07 % off (the beam of docs/design.md's E,
        // ρ and h against the paper's γ): solved, not reused.
        let n4 = ModelSpec {
            n_modes: 4,
            ..model
        };
        assert!(bundled_response(&groups, a_z, eta, 0.0, &n4, tol).is_none());
        let third = ModelSpec {
            kind: ModelKind::ThirdOrder,
            ..model
        };
        assert!(bundled_response(&groups, a_z, eta, 0.0, &third, tol).is_none());
        let mut slower = groups;
        slower.time_scale_s *= 1.0007;
        assert!(bundled_response(&slower, a_z, eta, 0.0, &model, tol).is_none());
        assert!(bundled_response(&groups, a_z, eta * 1.01, 0.0, &model, tol).is_none());
        assert!(bundled_response(&groups, a_z, eta * 1.0005, 0.0, &model, tol).is_some());
        // the same beam and forcing in air: solved
        assert!(bundled_response(&groups, a_z, eta, 0.123, &model, tol).is_none());
    }
}
