//! Kelvin–Voigt damping calibrated against the model, with the model solver run live.
//!
//! Data flow for one level: a first frequency response at a prior η₀ gives the model's
//! peak, and the peak's ~1/η scaling a first estimate η₁ (biased high; lowered where that
//! moved the fold below a run, which then has no stable orbit near its amplitude); a
//! second response at η₁ assigns every measured run to the branch it lies on (inside an
//! overhang, the stable orbit nearest its measured amplitude). Each run's orbit is then
//! continued in η_d across a bracket around η₁ (in parallel), which tabulates the model's w_d, u_d and rotation at
//! that run's frequency on that branch as functions of η_d: every objective is then cheap.
//! - `peak`: the η where the model matches the largest measured w_d at that run's frequency
//!   (the paper's procedure, made independent of how close a run came to the true peak);
//! - `curve`: weighted least squares over every run's w_d and u_d, weights from the
//!   measured cycle-to-cycle spread and the extraction's noise floor.
//!
//! The uncertainty comes from the objective's profile (Δχ² = 1, inflated by the reduced χ²
//! where the fit is worse than the spread says). [`model_response`] solves (or takes from
//! the bundled output) the response at the calibrated η for comparison and validation.

pub mod air;
pub mod choice;
pub mod document;
pub mod drag;
pub mod experiment;
pub mod levels;
pub mod objective;
pub mod response;
pub mod time_scale;
pub mod validate;

pub use objective::{MeasuredPoint, ObjectivePoint};
pub use response::{
    bundled_response, model_at_runs, model_response, orbit_for_run, solve_response,
    BundleTolerance, ModelResponse, ResponsePoint,
};
pub use validate::{validate, validate_at, Validation};

use crate::experiment::frf::FrfRow;
use beamscope_model::continuation::{
    balanced_orbits_crossing, continue_branch_from, Branch, ContinuationSettings, OrbitMethod,
    Silent,
};
use beamscope_model::harmonic::{harmonic_orbit, HarmonicBalance, HarmonicSettings};
use beamscope_model::orbit::{Parameter, PeriodicOrbit, ShootingSettings};
use beamscope_model::quadrature::QuadratureOrder;
use beamscope_model::{with_model, AnyModel, BeamGroups, BeamModel, Excitation, ModelKind};
use rayon::prelude::*;
use response::nearest_branch;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// `curve` where the level has five or more usable runs, else `peak`.
    Auto,
    /// The run with the largest measured w_d, against the model at that run's own
    /// frequency: its w_d (the paper's procedure) and its lag behind the base.
    Peak,
    /// Every run's w_d, u_d and lag behind the base, weighted by their cycle-to-cycle
    /// spread.
    Curve,
}

impl Objective {
    /// The objective used for a level with `usable_runs` runs.
    pub fn resolve(self, usable_runs: usize) -> Objective {
        match self {
            Objective::Auto if usable_runs >= 5 => Objective::Curve,
            Objective::Auto => Objective::Peak,
            o => o,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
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
    /// The quadratic drag group D (0 in vacuo).
    pub drag: f64,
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
    /// The air drag group D held fixed while η_d is fitted (0 in vacuo).
    #[serde(default)]
    pub drag_group: f64,
    /// Whether the objectives compare the tip's lag behind the base as well as its
    /// amplitudes (where the runs measured it).
    #[serde(default = "yes")]
    pub use_lag: bool,
    /// Floor of a measured lag's σ, degrees: what the cycle-to-cycle spread cannot show
    /// (the base's and the tip's timing errors common to every cycle).
    #[serde(default = "default_lag_floor_deg")]
    pub lag_floor_deg: f64,
}

pub(crate) fn yes() -> bool {
    true
}

fn default_lag_floor_deg() -> f64 {
    0.1
}

impl Default for CalibrationSettings {
    fn default() -> Self {
        CalibrationSettings {
            objective: Objective::Auto,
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
            drag_group: 0.0,
            use_lag: true,
            lag_floor_deg: default_lag_floor_deg(),
        }
    }
}

/// The model at one run's frequency on one branch, tabulated against η_d.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EtaTable {
    pub run: String,
    pub f_hz: f64,
    pub branch: String,
    /// (η, w_d, u_d, rot_deg, w_lag_deg), sorted by η, stable points of the run's branch
    /// only.
    pub samples: Vec<[f64; 5]>,
}

impl EtaTable {
    /// Linear interpolation in log η, clamped at the ends (where the branch ends at a
    /// fold, the model value there is the nearest this branch comes).
    /// (w_d, u_d, rot_deg, w_lag_deg) at η.
    pub fn at(&self, eta: f64) -> Option<[f64; 4]> {
        let s = &self.samples;
        let values = |p: &[f64; 5]| [p[1], p[2], p[3], p[4]];
        if s.is_empty() {
            return None;
        }
        if eta <= s[0][0] {
            return Some(values(&s[0]));
        }
        if eta >= s[s.len() - 1][0] {
            return Some(values(&s[s.len() - 1]));
        }
        let i = s.partition_point(|p| p[0] < eta);
        let (a, b) = (values(&s[i - 1]), values(&s[i]));
        let t = (eta.ln() - s[i - 1][0].ln()) / (s[i][0].ln() - s[i - 1][0].ln());
        Some(std::array::from_fn(|k| a[k] + t * (b[k] - a[k])))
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
fn continue_in_eta(model: &AnyModel, orbit: &PeriodicOrbit, end: f64) -> Vec<[f64; 5]> {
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
        out.push([
            eta,
            p.peaks.w_d,
            p.peaks.u_d,
            p.peaks.rotation_deg,
            p.peaks.w_lag_deg,
        ]);
    }
    out
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Assignment {
    pub run: String,
    pub branch: String,
    pub stable_orbits_at_frequency: usize,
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
    /// What makes η_d here less certain than its σ alone says.
    #[serde(default)]
    pub warnings: Vec<String>,
}

/// A σ above this share of η_d is a flat profile: the runs hardly depend on η_d.
const FLAT_PROFILE: f64 = 0.25;

/// The calibration's warnings: a flat profile, and runs all on one side of the model's
/// resonance (their amplitudes then trade η_d against the natural frequency).
fn warnings(eta: f64, sigma: f64, points: &[MeasuredPoint], f_peak_hz: Option<f64>) -> Vec<String> {
    let mut out = Vec::new();
    if !(sigma.is_finite() && sigma < FLAT_PROFILE * eta) {
        out.push(format!(
            "eta_d is poorly determined: the objective's profile is flat (sigma {sigma:.5}, {:.0} % of eta_d); the measured amplitudes hardly depend on eta_d here (near the peak at high levels the tip bends back): use --objective curve, or fit at a lower level",
            100.0 * sigma / eta
        ));
    }
    if let Some(fp) = f_peak_hz {
        let below = points.iter().filter(|p| p.f_hz < fp).count();
        if below == 0 || below == points.len() {
            out.push(format!(
                "every run lies {} the model's resonance peak ({fp:.3} Hz): such a level does not separate damping from a shifted natural frequency",
                if below == 0 { "above" } else { "below" }
            ));
        }
    }
    out
}

/// Stage 1 of a calibration: responses at successive η estimates, from the peak's
/// near-1/η scaling refined by a secant in log–log, until the model's peak is within
/// `peak_tolerance` of the measured one. That η is biased high (no run of a sweep sits on
/// the model's peak): it is only the first estimate, the branch the runs are assigned to
/// and the centre of the first bracket.
struct PeakEstimates {
    /// The last response solved (at `eta`).
    response: ModelResponse,
    eta: f64,
    /// The frequencies the responses span, Hz.
    range: (f64, f64),
}

fn estimate_from_peak(
    level: LevelModel,
    points: &[MeasuredPoint],
    peak: usize,
    settings: &CalibrationSettings,
    f_range: (f64, f64),
    stages: &mut Vec<(String, f64)>,
    progress: &mut dyn FnMut(&str),
) -> anyhow::Result<PeakEstimates> {
    // The responses only need to pass the resonance: from below the lowest run to just
    // above the peak run.
    let f_peak = points[peak].f_hz;
    let (r_lo, r_hi) = (
        (f_peak - 0.45).max(f_range.0),
        (f_peak + 0.2).min(f_range.1),
    );
    let mut eta = settings.eta_prior;
    let mut history: Vec<(f64, f64)> = Vec::new();
    let mut first = None;
    for iteration in 0..10 {
        progress(&format!(
            "model response at eta_d = {eta:.5} (estimate {iteration})"
        ));
        let resp = timed_response(level, eta, (r_lo, r_hi), stages)?;
        let p = resp.peak().map_or(points[peak].w_d, |p| p.w_d);
        history.push((eta, p));
        let ratio = p / points[peak].w_d;
        first = Some(resp);
        if (ratio - 1.0).abs() < settings.peak_tolerance {
            break;
        }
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
    Ok(PeakEstimates {
        response: first.expect("at least one response"),
        eta,
        range: (r_lo, r_hi),
    })
}

/// The level's response at `eta` over `range` (Hz), its time kept among the `stages`.
fn timed_response(
    level: LevelModel,
    eta: f64,
    range: (f64, f64),
    stages: &mut Vec<(String, f64)>,
) -> anyhow::Result<ModelResponse> {
    let t = std::time::Instant::now();
    let at = LevelModel {
        eta_d: eta,
        ..level
    };
    let response = solve_response(&at, range.0, range.1, &mut Silent)?;
    stages.push((
        format!("response at eta_d = {eta:.5}"),
        t.elapsed().as_secs_f64(),
    ));
    Ok(response)
}

/// Stage 1b. The peak's estimate is biased high, and at a high level that can move the fold
/// below a run beside it (the rendered 0.5 g sweep: η₁ 0.0049 against 0.0037, the fold
/// below the 9.45 Hz run): that run then has no stable orbit near its amplitude, is
/// assigned to the lower branch, and no η in any bracket continued from there matches it.
/// Lowers η₁ until every run inside the response has one; where none does within a few
/// steps (a natural frequency far off, as the time-scale fit tries), the estimate stays.
fn lower_until_every_run_has_its_orbit(
    level: LevelModel,
    points: &[MeasuredPoint],
    est: PeakEstimates,
    settings: &CalibrationSettings,
    stages: &mut Vec<(String, f64)>,
    progress: &mut dyn FnMut(&str),
) -> anyhow::Result<PeakEstimates> {
    if run_above_the_model(&est.response, points, est.range).is_none() {
        return Ok(est);
    }
    let mut eta = est.eta;
    for _ in 0..4 {
        eta = (eta / (settings.bracket_factor * settings.bracket_factor)).max(settings.eta_min);
        progress(&format!(
            "model response at eta_d = {eta:.5} (a run lies above every stable orbit at {:.5})",
            est.eta
        ));
        let response = timed_response(level, eta, est.range, stages)?;
        if run_above_the_model(&response, points, est.range).is_none() {
            return Ok(PeakEstimates {
                response,
                eta,
                range: est.range,
            });
        }
        if eta <= settings.eta_min {
            break;
        }
    }
    Ok(est)
}

/// A run inside `range` whose measured w_d lies more than 15 % above every stable orbit of
/// `response` at its frequency (the model's upper branch ends before it).
fn run_above_the_model<'a>(
    response: &ModelResponse,
    points: &'a [MeasuredPoint],
    range: (f64, f64),
) -> Option<&'a str> {
    points
        .iter()
        .filter(|p| p.f_hz > range.0 && p.f_hz < range.1)
        .find(|p| {
            let highest = response
                .stable_at(p.f_hz)
                .iter()
                .fold(0.0f64, |m, o| m.max(o.w_d));
            highest > 0.0 && highest < p.w_d / 1.15
        })
        .map(|p| p.run.as_str())
}

/// Stage 2: every run assigned to the branch it lies on (the stable orbit at its frequency
/// nearest its measured amplitude) and that orbit continued in η_d over `bracket`.
fn eta_tables(
    model: &AnyModel,
    branch: &Branch,
    at: LevelModel,
    points: &[MeasuredPoint],
    bracket: (f64, f64),
) -> Vec<(Assignment, EtaTable)> {
    let LevelModel {
        groups,
        a_z,
        eta_d: eta1,
        drag,
        ..
    } = at;
    points
        .par_iter()
        .map(|p| {
            let omega = groups.omega_from_hz(p.f_hz);
            let orbits: Vec<PeriodicOrbit> = with_model!(model, m => balanced_orbits_crossing(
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
                    drag,
                };
                with_model!(model, m => balanced_orbit_from_rest(m, &exc))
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
                    let mut down = continue_in_eta(model, o, bracket.0);
                    let up = continue_in_eta(model, o, bracket.1);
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
        .collect()
}

/// A level's usable runs as the calibration sees them.
struct Measured {
    points: Vec<MeasuredPoint>,
    /// The run with the largest measured w_d.
    peak: usize,
    /// The frequencies the model's responses must cover, Hz.
    f_range: (f64, f64),
}

impl Measured {
    fn from_rows(rows: &[FrfRow], settings: &CalibrationSettings) -> anyhow::Result<Measured> {
        let points: Vec<MeasuredPoint> = rows
            .iter()
            .filter_map(|r| MeasuredPoint::from_row(r, settings))
            .collect();
        if points.len() < 3 {
            anyhow::bail!(
                "only {} usable run{}; a calibration needs at least three",
                points.len(),
                if points.len() == 1 { "" } else { "s" }
            );
        }
        let peak = (0..points.len())
            .max_by(|&a, &b| points[a].w_d.total_cmp(&points[b].w_d))
            .unwrap();
        let (f_lo, f_hi) = points.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| {
            (a.min(p.f_hz), b.max(p.f_hz))
        });
        Ok(Measured {
            points,
            peak,
            f_range: (f_lo - 0.15, f_hi + 0.15),
        })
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
    let Measured {
        points,
        peak,
        f_range,
    } = Measured::from_rows(rows, settings)?;
    let objective = settings.objective.resolve(points.len());
    let level = LevelModel {
        groups,
        a_z,
        eta_d: settings.eta_prior,
        drag: settings.drag_group,
        model: settings.model,
    };
    let est = estimate_from_peak(
        level,
        &points,
        peak,
        settings,
        f_range,
        &mut stages,
        &mut progress,
    )?;
    let est = lower_until_every_run_has_its_orbit(
        level,
        &points,
        est,
        settings,
        &mut stages,
        &mut progress,
    )?;
    let branch = est
        .response
        .branch
        .as_ref()
        .expect("solved responses keep their branch");
    // `peak` compares the model with the peak run alone, at its own frequency: the model's
    // own peak lies above every run of a real sweep, and matching it to the largest
    // measured value put η_d 12 % high on independently rendered sweeps.
    let (runs, peak_index) = match objective {
        Objective::Peak => (vec![points[peak].clone()], 0),
        Objective::Curve | Objective::Auto => (points.clone(), peak),
    };
    let model = settings.model.build(groups);
    let mut factor = settings.bracket_factor;
    let (fit, tables, assignments): (objective::BracketFit, Vec<EtaTable>, Vec<Assignment>) = loop {
        let bracket = (
            (est.eta / factor).max(settings.eta_min),
            (est.eta * factor).min(settings.eta_max),
        );
        progress(&format!(
            "continuing each run's orbit in eta_d over [{:.5}, {:.5}]",
            bracket.0, bracket.1
        ));
        let t = std::time::Instant::now();
        let per_run = eta_tables(
            &model,
            branch,
            LevelModel {
                eta_d: est.eta,
                ..level
            },
            &runs,
            bracket,
        );
        stages.push((
            format!("eta continuation over [{:.5}, {:.5}]", bracket.0, bracket.1),
            t.elapsed().as_secs_f64(),
        ));
        let (assignments, tables): (Vec<_>, Vec<_>) = per_run.into_iter().unzip();
        // Stage 3: the objective minimised over the bracket, σ from its profile.
        let fit = objective::fit_over_bracket(objective, &tables, &runs, peak_index, bracket)?;
        if !fit.at_edge {
            break (fit, tables, assignments);
        }
        let at_bounds = bracket.0 <= settings.eta_min || bracket.1 >= settings.eta_max;
        if at_bounds {
            anyhow::bail!(
                "the best eta_d ({:.5}) lies at the physical bound of [{}, {}]: the model cannot match the measured {}; the runs furthest from it: {} (is the level, the beam or the frequency right?)",
                fit.eta,
                settings.eta_min,
                settings.eta_max,
                match objective {
                    Objective::Peak => "peak",
                    Objective::Curve | Objective::Auto => "response",
                },
                objective::worst_runs(&tables, &runs, fit.eta, 3)
            );
        }
        // widen on a log scale: the bracket's log-width doubles
        factor *= factor;
    };
    let mut warnings = warnings(
        fit.eta,
        fit.sigma,
        &points,
        est.response.peak().map(|p| p.f_hz),
    );
    // `peak` with the lag compares two values at its run, and η_d need not meet both
    if objective == Objective::Peak && fit.overdetermined && fit.reduced_chi2 > 9.0 {
        warnings.push(format!(
            "at the peak run the amplitude and the lag behind the base ask for different eta_d (chi2 {:.1} against 1): the model's natural frequency is likely off (give [beam] natural_frequency_hz or --time-scale fit), or the base's timing (--amplitudes-only matches the amplitude alone)",
            fit.reduced_chi2
        ));
    }
    let cal = Calibration {
        eta_d: fit.eta,
        eta_d_sigma: fit.sigma,
        objective,
        objective_value: fit.best,
        reduced_chi2: fit.overdetermined.then_some(fit.reduced_chi2),
        model: settings.model,
        a_z,
        eta_first_estimate: est.eta,
        peak_run: points[peak].run.clone(),
        assignments,
        profile: fit.profile,
        tables,
        seconds: started.elapsed().as_secs_f64(),
        stages,
        warnings,
    };
    Ok((cal, est.response))
}
