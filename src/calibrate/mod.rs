//! Kelvin–Voigt damping calibrated against the model, with the model solver run live.
//!
//! Data flow for one level: a first frequency response at a prior η₀ gives the model's
//! peak, and the peak's ~1/η scaling a first estimate η₁; a second response at η₁ assigns
//! every measured run to the branch it lies on (inside an overhang, the stable orbit
//! nearest its measured amplitude). Each run's orbit is then continued in η_d across a
//! bracket around η₁ (in parallel), which tabulates the model's w_d, u_d and rotation at
//! that run's frequency on that branch as functions of η_d: every objective is then cheap.
//! - `peak`: the η where the model matches the largest measured w_d at that run's frequency
//!   (the paper's procedure, made independent of how close a run came to the true peak);
//! - `curve`: weighted least squares over every run's w_d and u_d, weights from the
//!   measured cycle-to-cycle spread and the extraction's noise floor.
//!
//! The uncertainty comes from the objective's profile (Δχ² = 1, inflated by the reduced χ²
//! where the fit is worse than the spread says). [`model_response`] solves (or takes from
//! the bundled output) the response at the calibrated η for comparison and validation.

pub mod choice;
pub mod document;
pub mod experiment;

use crate::experiment::frf::FrfRow;
use crate::minimise::golden_section_min;
use beamscope_model::continuation::{
    balanced_orbits_crossing, continue_branch, continue_branch_from, orbits_crossing, Branch,
    ContinuationObserver, ContinuationSettings, OrbitMethod, Silent,
};
use beamscope_model::harmonic::{harmonic_orbit, HarmonicBalance, HarmonicSettings};
use beamscope_model::orbit::{periodic_orbit, Parameter, PeriodicOrbit, ShootingSettings};
use beamscope_model::quadrature::QuadratureOrder;
use beamscope_model::{with_model, AnyModel, BeamGroups, BeamModel, Excitation, ModelKind};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    Peak,
    Curve,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct ModelSpec {
    pub kind: ModelKind,
    pub n_modes: usize,
}

impl ModelSpec {
    pub fn build(&self, groups: BeamGroups) -> AnyModel {
        AnyModel::new(
            self.kind,
            groups,
            self.n_modes,
            QuadratureOrder::for_modes(self.n_modes),
        )
    }
    pub fn name(&self) -> String {
        format!("{} N={}", self.kind, self.n_modes)
    }
}

/// The model at one excitation level and damping.
#[derive(Debug, Clone, Copy)]
pub struct LevelModel {
    pub groups: BeamGroups,
    pub a_z: f64,
    pub eta_d: f64,
    pub model: ModelSpec,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CalibrationSettings {
    pub objective: Objective,
    pub model: ModelSpec,
    /// Prior for the first response; any value within a factor of a few works.
    pub eta_prior: f64,
    pub eta_min: f64,
    pub eta_max: f64,
    /// Bracket half-width (factor) of the η continuation around the estimate.
    pub bracket_factor: f64,
    /// Relative noise floor of a measured peak (extraction error).
    pub relative_floor: f64,
    /// The peak iteration stops when the model's peak is this close to the measured one.
    pub peak_tolerance: f64,
}

impl Default for CalibrationSettings {
    fn default() -> Self {
        CalibrationSettings {
            objective: Objective::Peak,
            model: ModelSpec {
                kind: ModelKind::Exact,
                n_modes: 6,
            },
            eta_prior: 0.006,
            eta_min: 2e-4,
            eta_max: 0.1,
            bracket_factor: 1.15,
            relative_floor: 0.002,
            peak_tolerance: 0.002,
        }
    }
}

/// A point of a model frequency response.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ResponsePoint {
    pub f_hz: f64,
    pub w_d: f64,
    pub u_d: f64,
    pub rot_deg: f64,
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
        ref model,
    } = *at;
    let m = model.build(groups);
    let (w0, w1) = (groups.omega_from_hz(f_lo), groups.omega_from_hz(f_hi));
    let exc = Excitation {
        a_z,
        eta_d,
        omega: w0,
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

/// The model at one run's frequency on one branch, tabulated against η_d.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EtaTable {
    pub run: String,
    pub f_hz: f64,
    pub branch: String,
    /// (η, w_d, u_d, rot_deg), sorted by η, stable points of the run's branch only.
    pub samples: Vec<[f64; 4]>,
}

impl EtaTable {
    /// Linear interpolation in log η, clamped at the ends (where the branch ends at a
    /// fold, the model value there is the nearest this branch comes).
    pub fn at(&self, eta: f64) -> Option<[f64; 3]> {
        let s = &self.samples;
        if s.is_empty() {
            return None;
        }
        if eta <= s[0][0] {
            return Some([s[0][1], s[0][2], s[0][3]]);
        }
        if eta >= s[s.len() - 1][0] {
            let l = s[s.len() - 1];
            return Some([l[1], l[2], l[3]]);
        }
        let i = s.partition_point(|p| p[0] < eta);
        let (a, b) = (s[i - 1], s[i]);
        let t = (eta.ln() - a[0].ln()) / (b[0].ln() - a[0].ln());
        Some([
            a[1] + t * (b[1] - a[1]),
            a[2] + t * (b[2] - a[2]),
            a[3] + t * (b[3] - a[3]),
        ])
    }

    /// Whether the branch exists (was tabulated) at η, not only clamped to it.
    pub fn covers(&self, eta: f64) -> bool {
        !self.samples.is_empty()
            && eta >= self.samples[0][0] * 0.999
            && eta <= self.samples[self.samples.len() - 1][0] * 1.001
    }
}

/// The orbit at `exc` by harmonic balance from the straight beam (single-valued
/// responses far from resonance), in shooting's form.
fn balanced_orbit_from_rest<M: BeamModel>(model: &M, exc: &Excitation) -> Option<PeriodicOrbit> {
    let mut hb = HarmonicBalance::new(model, HarmonicSettings::default()).ok()?;
    harmonic_orbit(&mut hb, exc, None)
        .ok()
        .map(|o| o.into_periodic(&hb))
}

/// Continues `orbit` in η_d from its value to `end`, keeping the stable points until the
/// branch turns back (a fold in η) or loses stability.
fn continue_in_eta(model: &AnyModel, orbit: &PeriodicOrbit, end: f64) -> Vec<[f64; 4]> {
    let start = orbit.excitation.eta_d;
    let settings = ContinuationSettings {
        parameter: Parameter::EtaD,
        start,
        end,
        // steps in η relative to its start: near resonance the amplitudes change about
        // as fast as η, so a step of a few per cent moves both alike
        initial_step: 0.03,
        min_step: 1e-5,
        max_step: 0.06,
        max_angle_deg: 10.0,
        max_points: 60,
        max_corrector_iterations: 8,
        shooting: ShootingSettings::default(),
        parameter_scale: start,
        method: OrbitMethod::harmonic_balance(),
    };
    let result = with_model!(model, m => continue_branch_from(m, &settings, orbit, &mut Silent));
    let branch = match result {
        Ok(b) => b,
        Err(e) => e.branch,
    };
    let mut out = Vec::new();
    let mut last = start;
    let increasing = end > start;
    for p in &branch.points {
        let eta = p.parameter_value;
        let forward = if increasing { eta >= last } else { eta <= last };
        if !forward || !p.stable {
            break;
        }
        last = eta;
        out.push([eta, p.peaks.w_d, p.peaks.u_d, p.peaks.rotation_deg]);
    }
    out
}

/// A measured run as the calibration sees it.
#[derive(Debug, Clone, Serialize)]
pub struct MeasuredPoint {
    pub run: String,
    pub f_hz: f64,
    pub w_d: f64,
    pub w_sigma: f64,
    pub u_d: f64,
    pub u_sigma: f64,
}

impl MeasuredPoint {
    pub fn from_row(r: &FrfRow, floor: f64) -> Option<MeasuredPoint> {
        if !r.usable() {
            return None;
        }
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
        })
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Assignment {
    pub run: String,
    pub branch: String,
    pub stable_orbits_at_frequency: usize,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ObjectivePoint {
    pub eta_d: f64,
    /// Infinite where the run's branch has no stable orbit at this η.
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub value: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Calibration {
    pub eta_d: f64,
    /// NaN where the objective's profile never rises by the interval's criterion.
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub eta_d_sigma: f64,
    pub objective: Objective,
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub objective_value: f64,
    /// χ² per degree of freedom at the optimum (curve objective).
    pub reduced_chi2: Option<f64>,
    pub model: ModelSpec,
    pub a_z: f64,
    pub eta_first_estimate: f64,
    pub peak_run: String,
    pub assignments: Vec<Assignment>,
    pub profile: Vec<ObjectivePoint>,
    pub tables: Vec<EtaTable>,
    pub seconds: f64,
    pub stages: Vec<(String, f64)>,
}

fn objective_value(
    objective: Objective,
    tables: &[EtaTable],
    points: &[MeasuredPoint],
    peak: usize,
    eta: f64,
) -> f64 {
    match objective {
        Objective::Peak => {
            let m = &points[peak];
            let v = tables[peak].at(eta).map_or(f64::INFINITY, |v| v[0]);
            ((v - m.w_d) / m.w_sigma).powi(2)
        }
        Objective::Curve => points
            .iter()
            .zip(tables)
            .map(|(m, t)| match t.at(eta) {
                Some(v) => {
                    ((v[0] - m.w_d) / m.w_sigma).powi(2) + ((v[1] - m.u_d) / m.u_sigma).powi(2)
                }
                None => 0.0,
            })
            .sum(),
    }
}

/// Calibrates η_d at one level from its frequency-response rows.
pub fn calibrate(
    groups: BeamGroups,
    a_z: f64,
    rows: &[FrfRow],
    settings: &CalibrationSettings,
    mut progress: impl FnMut(&str),
) -> anyhow::Result<(Calibration, ModelResponse)> {
    let started = std::time::Instant::now();
    let mut stages = Vec::new();
    let points: Vec<MeasuredPoint> = rows
        .iter()
        .filter_map(|r| MeasuredPoint::from_row(r, settings.relative_floor))
        .collect();
    if points.len() < 3 {
        anyhow::bail!(
            "only {} usable runs; a calibration needs at least three",
            points.len()
        );
    }
    let peak = (0..points.len())
        .max_by(|&a, &b| points[a].w_d.total_cmp(&points[b].w_d))
        .unwrap();
    let (f_lo, f_hi) = points.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| {
        (a.min(p.f_hz), b.max(p.f_hz))
    });
    let (f_lo, f_hi) = (f_lo - 0.15, f_hi + 0.15);
    let model = settings.model.build(groups);
    // 1. Estimates from the peak's near-1/η scaling, refined by a secant in log–log until
    //    the model's peak is within 3 % of the measured one. The responses only need to
    //    pass the resonance: from below the lowest run to just above the peak run.
    let f_peak = points[peak].f_hz;
    let (r_lo, r_hi) = ((f_peak - 0.45).max(f_lo), (f_peak + 0.2).min(f_hi));
    let mut eta = settings.eta_prior;
    let mut history: Vec<(f64, f64)> = Vec::new();
    let mut first = None;
    for iteration in 0..10 {
        progress(&format!(
            "model response at eta_d = {eta:.5} (estimate {iteration})"
        ));
        let t = std::time::Instant::now();
        let at = LevelModel {
            groups,
            a_z,
            eta_d: eta,
            model: settings.model,
        };
        let resp = solve_response(&at, r_lo, r_hi, &mut Silent)?;
        stages.push((
            format!("response at eta_d = {eta:.5}"),
            t.elapsed().as_secs_f64(),
        ));
        let p = resp.peak().map_or(points[peak].w_d, |p| p.w_d);
        history.push((eta, p));
        let ratio = p / points[peak].w_d;
        first = Some(resp);
        if (ratio - 1.0).abs() < settings.peak_tolerance {
            break;
        }
        // slope of ln P against ln η from the last two responses (−1 to start)
        let slope = match history.len() {
            0 | 1 => -1.0,
            n => {
                let (a, b) = (history[n - 2], history[n - 1]);
                let sl = (b.1.ln() - a.1.ln()) / (b.0.ln() - a.0.ln());
                if sl.is_finite() && sl < -0.2 {
                    sl
                } else {
                    -1.0
                }
            }
        };
        eta = (eta * ratio.powf(-1.0 / slope)).clamp(settings.eta_min, settings.eta_max);
    }
    let first = first.expect("at least one response");
    let eta1 = eta;
    let n = history.len();
    let slope = if n >= 2 {
        let (a, b) = (history[n - 2], history[n - 1]);
        (b.1.ln() - a.1.ln()) / (b.0.ln() - a.0.ln())
    } else {
        -1.0
    };
    let branch = first
        .branch
        .as_ref()
        .expect("solved responses keep their branch");
    progress("assigning runs to branches and continuing each in eta_d");
    let t = std::time::Instant::now();
    let (lo, hi) = (
        (eta1 / settings.bracket_factor).max(settings.eta_min),
        (eta1 * settings.bracket_factor).min(settings.eta_max),
    );
    if settings.objective == Objective::Peak {
        // η where the model's peak equals the measured one: the last estimate, refined by
        // the secant; σ from the measured spread through the same slope.
        let (e_last, p_last) = history[n - 1];
        let m = &points[peak];
        let eta = e_last * (p_last / m.w_d).powf(-1.0 / slope);
        let sigma = eta * (m.w_sigma / m.w_d) / slope.abs();
        let cal = Calibration {
            eta_d: eta,
            eta_d_sigma: sigma,
            objective: Objective::Peak,
            objective_value: ((p_last - m.w_d) / m.w_sigma).powi(2),
            reduced_chi2: None,
            model: settings.model,
            a_z,
            eta_first_estimate: settings.eta_prior,
            peak_run: m.run.clone(),
            assignments: Vec::new(),
            profile: history
                .iter()
                .map(|&(e, p)| ObjectivePoint {
                    eta_d: e,
                    value: ((p - m.w_d) / m.w_sigma).powi(2),
                })
                .collect(),
            tables: Vec::new(),
            seconds: started.elapsed().as_secs_f64(),
            stages,
        };
        return Ok((cal, first));
    }
    let wanted: Vec<usize> = (0..points.len()).collect();
    let per_run: Vec<(Assignment, EtaTable)> = wanted
        .par_iter()
        .map(|&k| {
            let p = &points[k];
            let omega = groups.omega_from_hz(p.f_hz);
            let orbits: Vec<PeriodicOrbit> = with_model!(&model, m => balanced_orbits_crossing(
                m, branch, omega, Parameter::Omega
            ))
            .into_iter()
            .filter(|o| o.stable())
            .collect();
            // Outside the solved range (far from resonance, where the response is single
            // valued): Newton from rest at that frequency.
            let orbits = if orbits.is_empty() {
                let exc = Excitation {
                    a_z,
                    eta_d: eta1,
                    omega,
                };
                with_model!(&model, m => balanced_orbit_from_rest(m, &exc))
                    .filter(|o| o.stable())
                    .into_iter()
                    .collect()
            } else {
                orbits
            };
            let n = orbits.len();
            let ws: Vec<f64> = orbits.iter().map(|o| o.peaks.w_d).collect();
            let nearest = nearest_branch(&ws, p.w_d).map(|(i, label)| (label, &orbits[i]));
            let (label, samples) = match nearest {
                None => ("none".to_string(), Vec::new()),
                Some((label, o)) => {
                    let mut down = continue_in_eta(&model, o, lo);
                    let up = continue_in_eta(&model, o, hi);
                    down.reverse();
                    down.pop(); // the start point is in both
                    down.extend(up);
                    (label, down)
                }
            };
            (
                Assignment {
                    run: p.run.clone(),
                    branch: label.clone(),
                    stable_orbits_at_frequency: n,
                },
                EtaTable {
                    run: p.run.clone(),
                    f_hz: p.f_hz,
                    branch: label,
                    samples,
                },
            )
        })
        .collect();
    stages.push((
        "eta continuation of every run".to_string(),
        t.elapsed().as_secs_f64(),
    ));
    let (assignments, tables): (Vec<_>, Vec<_>) = per_run.into_iter().unzip();

    // 3. Minimise over the bracket (in log η).
    let obj = |eta: f64| objective_value(settings.objective, &tables, &points, peak, eta);
    let x = golden_section_min(|x| obj(x.exp()), lo.ln(), hi.ln(), 80);
    let eta = x.exp();
    let best = obj(eta);
    let at_edge = (eta / lo).ln().abs() < 0.01 || (eta / hi).ln().abs() < 0.01;
    if at_edge {
        anyhow::bail!(
            "the best eta_d ({eta:.5}) lies at the edge of the bracket [{lo:.5}, {hi:.5}]: \
             the model cannot match the measured {} (is the level or the beam right?)",
            match settings.objective {
                Objective::Peak => "peak",
                Objective::Curve => "response",
            }
        );
    }
    let dof = match settings.objective {
        Objective::Peak => 1.0,
        Objective::Curve => (2 * points.len()).saturating_sub(1).max(1) as f64,
    };
    let reduced = best / dof;
    let inflate = if settings.objective == Objective::Curve {
        reduced.max(1.0)
    } else {
        1.0
    };
    // Δχ² = inflate: the first η either side where the objective rises that much.
    let profile: Vec<ObjectivePoint> = (0..=80)
        .map(|i| {
            let e = (lo.ln() + (hi.ln() - lo.ln()) * i as f64 / 80.0).exp();
            ObjectivePoint {
                eta_d: e,
                value: obj(e),
            }
        })
        .collect();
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
    let cal = Calibration {
        eta_d: eta,
        eta_d_sigma: sigma,
        objective: settings.objective,
        objective_value: best,
        reduced_chi2: (settings.objective == Objective::Curve).then_some(reduced),
        model: settings.model,
        a_z,
        eta_first_estimate: eta1,
        peak_run: points[peak].run.clone(),
        assignments,
        profile,
        tables,
        seconds: started.elapsed().as_secs_f64(),
        stages,
    };
    Ok((cal, first))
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
fn nearest_branch(w_d: &[f64], measured: f64) -> Option<(usize, String)> {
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

/// Peak, peak-frequency and RMS comparison of a level's runs with a model response.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Validation {
    pub level: String,
    pub runs_compared: usize,
    pub peak_run: String,
    pub measured_peak_w_d: f64,
    pub model_w_d_at_peak_run: f64,
    /// (model − measured) / measured at the measured peak run.
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub peak_amplitude_error: f64,
    pub measured_peak_f_hz: f64,
    pub model_peak_f_hz: f64,
    pub model_peak_w_d: f64,
    /// Model peak frequency − measured peak run frequency, relative.
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub peak_frequency_error: f64,
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub rms_w_d: f64,
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub rms_u_d: f64,
    pub model_source: String,
}

pub fn validate(level: &str, response: &ModelResponse, rows: &[FrfRow]) -> Option<Validation> {
    validate_at(level, response, rows, &model_at_runs(response, rows))
}

/// [`validate`] with the model's values at the runs already found (indices into `rows`).
pub fn validate_at(
    level: &str,
    response: &ModelResponse,
    rows: &[FrfRow],
    at: &[(usize, String, ResponsePoint)],
) -> Option<Validation> {
    let usable = rows;
    let at: Vec<(usize, String, ResponsePoint)> = at
        .iter()
        .filter(|(i, _, _)| rows[*i].usable())
        .cloned()
        .collect();
    if at.is_empty() {
        return None;
    }
    let (pi, _, pm) = at
        .iter()
        .max_by(|a, b| {
            usable[a.0]
                .w_d_peak
                .unwrap()
                .total_cmp(&usable[b.0].w_d_peak.unwrap())
        })?
        .clone();
    let meas = usable[pi].w_d_peak?;
    let mp = response.peak()?;
    let n = at.len() as f64;
    let rms = |g: &dyn Fn(&FrfRow, &ResponsePoint) -> f64| {
        (at.iter()
            .map(|(i, _, p)| g(&usable[*i], p).powi(2))
            .sum::<f64>()
            / n)
            .sqrt()
    };
    Some(Validation {
        level: level.to_string(),
        runs_compared: at.len(),
        peak_run: usable[pi].run.clone(),
        measured_peak_w_d: meas,
        model_w_d_at_peak_run: pm.w_d,
        peak_amplitude_error: (pm.w_d - meas) / meas,
        measured_peak_f_hz: usable[pi].f_hz,
        model_peak_f_hz: mp.f_hz,
        model_peak_w_d: mp.w_d,
        peak_frequency_error: (mp.f_hz - usable[pi].f_hz) / usable[pi].f_hz,
        rms_w_d: rms(&|r, p| r.w_d_peak.unwrap() - p.w_d),
        rms_u_d: rms(&|r, p| r.u_d_peak.unwrap_or(0.0) - p.u_d),
        model_source: response.source.clone(),
    })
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
/// N, γ, χ and T within `tol.groups` and a_z, η_d within `tol.forcing` (relative).
pub fn bundled_response(
    groups: &BeamGroups,
    a_z: f64,
    eta_d: f64,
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
            && close_forcing(num(&v["eta_d"]), eta_d))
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
    if let Some(r) = bundled_response(&at.groups, at.a_z, at.eta_d, &at.model, tol) {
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
        let exc = Excitation { a_z, eta_d, omega };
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
        let r = bundled_response(&groups, a_z, eta, &model, tol).expect("the fig4 output");
        assert!(r.source.contains("fig4"), "{}", r.source);
        assert!(r.points.len() > 50 && r.folds_hz.len() == 2);
        // Another N, another model, or a time scale 0.07 % off (the beam of docs/design.md's E,
        // ρ and h against the paper's γ): solved, not reused.
        let n4 = ModelSpec {
            n_modes: 4,
            ..model
        };
        assert!(bundled_response(&groups, a_z, eta, &n4, tol).is_none());
        let third = ModelSpec {
            kind: ModelKind::ThirdOrder,
            ..model
        };
        assert!(bundled_response(&groups, a_z, eta, &third, tol).is_none());
        let mut slower = groups;
        slower.time_scale_s *= 1.0007;
        assert!(bundled_response(&slower, a_z, eta, &model, tol).is_none());
        assert!(bundled_response(&groups, a_z, eta * 1.01, &model, tol).is_none());
        assert!(bundled_response(&groups, a_z, eta * 1.0005, &model, tol).is_some());
    }
}
