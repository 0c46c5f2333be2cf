//! Pseudo-arclength continuation of periodic orbits in Ω, a_z or η_d.
//!
//! The unknowns are y = (u, λ / parameter_scale), u the orbit's discretisation: x(0) for
//! shooting, the Fourier coefficients for harmonic balance ([`OrbitMethod`]). One step is a
//! tangent predictor followed by a corrector on [G(u, λ) = 0, t·(y − y_pred) = 0], G the
//! closure x(2π) − x(0) or the balance's residual. The corrector is the method's own (a
//! private trait: chord and Broyden iterations on cheap residuals, Newton as the fallback);
//! the driver owns step control, tangents, bifurcation detection and stopping, and reports
//! each accepted point to a [`ContinuationObserver`] (progress bars and logs live there, not
//! in the numerics).
//!
//! Step control halves the step when the corrector fails, moves further from the predictor
//! than the step itself (the sign of a jump to another branch) or turns the tangent by more
//! than `max_angle_deg`; the angle limit is what resolves the two folds of a weakly
//! hardening curve that lie a fraction of a percent apart in frequency.

use crate::error::ModelError;
use crate::harmonic::{harmonic_orbit, HarmonicBalance, HarmonicSettings, Linearized};
use crate::integrate::{Dopri5, Mesh};
use crate::orbit::{
    floquet_multipliers, flow_with_sensitivities, inf_norm, peaks_of, periodic_orbit,
    shooting_residual, tip_history, Flow, Parameter, Peaks, PeriodicOrbit, ShootingSettings,
};
use crate::params::Excitation;
use crate::system::{BeamModel, Tip};
use nalgebra::{Complex, DMatrix, DVector};
use serde::{Deserialize, Serialize};

mod balance;
mod shooting;
use balance::HarmonicCorrector;
use shooting::ShootingCorrector;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ContinuationSettings {
    pub parameter: Parameter,
    pub start: f64,
    pub end: f64,
    pub initial_step: f64,
    pub min_step: f64,
    pub max_step: f64,
    pub max_angle_deg: f64,
    pub max_points: usize,
    pub max_corrector_iterations: usize,
    pub shooting: ShootingSettings,
    /// The continued parameter enters the unknowns, and so the arclength and the steps,
    /// as λ / parameter_scale: a damping of 0.0037 continued with scale 0.0037 moves a few
    /// per cent a step instead of being swamped by the amplitudes.
    #[serde(default = "unit_scale")]
    pub parameter_scale: f64,
    /// How each orbit is discretised.
    #[serde(default)]
    pub method: OrbitMethod,
}

fn unit_scale() -> f64 {
    1.0
}

/// How a continuation discretises its periodic orbits.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum OrbitMethod {
    /// Shooting on the time integrator: exact to integration accuracy.
    #[default]
    Shooting,
    /// Harmonic balance: truncated at its number of harmonics, much faster.
    HarmonicBalance(HarmonicSettings),
}

impl OrbitMethod {
    /// Harmonic balance with its default settings (20 harmonics).
    pub fn harmonic_balance() -> Self {
        OrbitMethod::HarmonicBalance(HarmonicSettings::default())
    }
}

impl ContinuationSettings {
    /// Defaults for a frequency sweep from `start` to `end` (in Ω).
    pub fn frequency_sweep(start: f64, end: f64) -> Self {
        ContinuationSettings {
            parameter: Parameter::Omega,
            start,
            end,
            initial_step: 0.02,
            min_step: 1e-7,
            max_step: 0.15,
            max_angle_deg: 8.0,
            max_points: 2000,
            max_corrector_iterations: 8,
            shooting: ShootingSettings::default(),
            parameter_scale: 1.0,
            method: OrbitMethod::Shooting,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BifurcationKind {
    /// Cyclic fold: a multiplier through +1 where the branch turns back.
    Fold,
    /// A multiplier through −1.
    PeriodDoubling,
    /// A complex pair through the unit circle.
    NeimarkSacker,
    /// A multiplier through +1 without a turn (symmetry-breaking branch point).
    BranchPoint,
}

impl BifurcationKind {
    pub fn name(self) -> &'static str {
        match self {
            BifurcationKind::Fold => "fold",
            BifurcationKind::PeriodDoubling => "period_doubling",
            BifurcationKind::NeimarkSacker => "neimark_sacker",
            BifurcationKind::BranchPoint => "branch_point",
        }
    }
}

/// A detected bifurcation, located between two branch points.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Bifurcation {
    pub kind: BifurcationKind,
    /// Interpolated parameter value.
    pub parameter_value: f64,
    /// Interpolated peak tip transverse amplitude there.
    pub w_d_peak: f64,
    /// Index of the branch point just after it.
    pub after_point: usize,
}

#[derive(Debug, Clone)]
pub struct BranchPoint {
    pub excitation: Excitation,
    pub parameter_value: f64,
    pub x0: Vec<f64>,
    pub arclength: f64,
    pub tangent_parameter: f64,
    pub stable: bool,
    pub max_floquet_modulus: f64,
    pub multipliers: Vec<Complex<f64>>,
    pub peaks: Peaks,
    pub tip: Vec<Tip>,
    /// The bifurcation crossed on the way to this point, if any.
    pub bifurcation: Option<BifurcationKind>,
    pub corrector_iterations: usize,
    /// The Fourier coefficients, on a branch continued by harmonic balance.
    pub coefficients: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Default)]
pub struct Branch {
    /// How its orbits were computed.
    pub method: OrbitMethod,
    pub points: Vec<BranchPoint>,
    pub bifurcations: Vec<Bifurcation>,
    pub rejected_steps: usize,
    pub rhs_evaluations: usize,
}

/// A continuation that stopped early: the points before it are kept.
#[derive(Debug, Clone)]
pub struct ContinuationError {
    pub branch: Branch,
    pub error: ModelError,
}

impl std::fmt::Display for ContinuationError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.error.fmt(f)
    }
}

impl std::error::Error for ContinuationError {}

/// Watches a continuation.
pub trait ContinuationObserver {
    fn point(&mut self, _index: usize, _point: &BranchPoint, _settings: &ContinuationSettings) {}
    fn rejected(&mut self, _parameter_value: f64, _step: f64, _reason: &str) {}
}

/// Observes nothing.
pub struct Silent;
impl ContinuationObserver for Silent {}

struct Evaluated {
    flow: Flow,
    residual: Vec<f64>,
}

fn excitation_at(
    base: &Excitation,
    s: &ContinuationSettings,
    y: &[f64],
) -> Result<Excitation, ModelError> {
    let mut exc = *base;
    s.parameter
        .set(&mut exc, y[y.len() - 1] * s.parameter_scale);
    exc.validate()?;
    Ok(exc)
}

fn evaluate<M: BeamModel>(
    model: &M,
    base: &Excitation,
    s: &ContinuationSettings,
    mesh: Mesh<'_>,
    y: &[f64],
    int: &mut Dopri5,
) -> Result<Evaluated, ModelError> {
    let m = y.len() - 1;
    let exc = excitation_at(base, s, y)?;
    let flow = flow_with_sensitivities(
        model,
        &exc,
        s.parameter,
        mesh,
        &y[..m],
        &s.shooting.tolerances,
        s.shooting.samples,
        int,
    )?;
    let residual = flow.end.iter().zip(&y[..m]).map(|(a, b)| a - b).collect();
    Ok(Evaluated { flow, residual })
}

fn bordered(jext: &DMatrix<f64>, t: &DVector<f64>) -> DMatrix<f64> {
    let m = jext.nrows();
    let mut jac = DMatrix::zeros(m + 1, m + 1);
    jac.view_mut((0, 0), (m, m + 1)).copy_from(jext);
    jac.view_mut((m, 0), (1, m + 1)).copy_from(&t.transpose());
    jac
}

fn extended_jacobian(flow: &Flow, scale: f64) -> DMatrix<f64> {
    let m = flow.end.len();
    let mut j = DMatrix::zeros(m, m + 1);
    j.view_mut((0, 0), (m, m))
        .copy_from(&(&flow.monodromy - DMatrix::identity(m, m)));
    j.view_mut((0, m), (m, 1))
        .copy_from(&(&flow.d_parameter * scale));
    j
}

fn tangent(jext: &DMatrix<f64>, previous: &DVector<f64>) -> Option<DVector<f64>> {
    let m = jext.nrows();
    let mut b = DMatrix::zeros(m + 1, m + 1);
    b.view_mut((0, 0), (m, m + 1)).copy_from(jext);
    b.view_mut((m, 0), (1, m + 1))
        .copy_from(&previous.transpose());
    let mut rhs = DVector::zeros(m + 1);
    rhs[m] = 1.0;
    let t = b.lu().solve(&rhs)?;
    let norm = t.norm();
    if !norm.is_finite() || norm == 0.0 {
        return None;
    }
    Some(t / norm)
}

fn nearest_to_unit_circle(mu: &[Complex<f64>]) -> Complex<f64> {
    *mu.iter()
        .min_by(|a, b| (a.norm() - 1.0).abs().total_cmp(&(b.norm() - 1.0).abs()))
        .unwrap_or(&Complex::new(0.0, 0.0))
}

fn unstable_count(mu: &[Complex<f64>]) -> usize {
    mu.iter().filter(|m| m.norm() > 1.0).count()
}

#[allow(clippy::too_many_arguments)]
fn make_point<M: BeamModel>(
    model: &M,
    base: &Excitation,
    s: &ContinuationSettings,
    y: &[f64],
    flow: &Flow,
    arclength: f64,
    tangent_parameter: f64,
    iterations: usize,
) -> BranchPoint {
    let m = y.len() - 1;
    let lambda = y[m] * s.parameter_scale;
    let mut exc = *base;
    s.parameter.set(&mut exc, lambda);
    let tip = tip_history(model, &flow.samples);
    let multipliers = floquet_multipliers(&flow.monodromy);
    BranchPoint::new(exc, lambda, y[..m].to_vec(), multipliers, tip).along(
        arclength,
        tangent_parameter,
        iterations,
    )
}

impl BranchPoint {
    /// A point of excitation `exc` (`lambda` its continued parameter), stable when every
    /// multiplier is inside the unit circle.
    fn new(
        exc: Excitation,
        lambda: f64,
        x0: Vec<f64>,
        multipliers: Vec<Complex<f64>>,
        tip: Vec<Tip>,
    ) -> Self {
        let max_mod = multipliers.first().map(|c| c.norm()).unwrap_or(0.0);
        BranchPoint {
            excitation: exc,
            parameter_value: lambda,
            x0,
            arclength: 0.0,
            tangent_parameter: 0.0,
            stable: max_mod < 1.0,
            max_floquet_modulus: max_mod,
            multipliers,
            peaks: peaks_of(&tip),
            tip,
            bifurcation: None,
            corrector_iterations: 0,
            coefficients: None,
        }
    }

    /// Where it lies on the branch, and what the corrector spent on it.
    fn along(mut self, arclength: f64, tangent_parameter: f64, iterations: usize) -> Self {
        self.arclength = arclength;
        self.tangent_parameter = tangent_parameter;
        self.corrector_iterations = iterations;
        self
    }
}

/// Classifies what happened between two consecutive points.
fn detect(prev: &BranchPoint, cur: &BranchPoint, index: usize) -> Option<Bifurcation> {
    let turned = prev.tangent_parameter.signum() != cur.tangent_parameter.signum();
    if turned {
        // zero of the tangent's parameter component, linearly in arclength, then a cubic
        // Hermite interpolant of λ(s) evaluated there
        let (t0, t1) = (prev.tangent_parameter, cur.tangent_parameter);
        let frac = t0 / (t0 - t1);
        let h = cur.arclength - prev.arclength;
        let (p0, p1) = (prev.parameter_value, cur.parameter_value);
        let x = frac;
        let h00 = 2.0 * x * x * x - 3.0 * x * x + 1.0;
        let h10 = x * x * x - 2.0 * x * x + x;
        let h01 = -2.0 * x * x * x + 3.0 * x * x;
        let h11 = x * x * x - x * x;
        let lambda = h00 * p0 + h10 * h * t0 + h01 * p1 + h11 * h * t1;
        return Some(Bifurcation {
            kind: BifurcationKind::Fold,
            parameter_value: lambda,
            w_d_peak: prev.peaks.w_d + frac * (cur.peaks.w_d - prev.peaks.w_d),
            after_point: index,
        });
    }
    if unstable_count(&prev.multipliers) == unstable_count(&cur.multipliers) {
        return None;
    }
    let a = nearest_to_unit_circle(&prev.multipliers);
    let b = nearest_to_unit_circle(&cur.multipliers);
    let frac = ((1.0 - a.norm()) / (b.norm() - a.norm())).clamp(0.0, 1.0);
    let arg = b.arg().abs();
    let kind = if arg < 1e-3 {
        BifurcationKind::BranchPoint
    } else if (std::f64::consts::PI - arg) < 1e-3 {
        BifurcationKind::PeriodDoubling
    } else {
        BifurcationKind::NeimarkSacker
    };
    Some(Bifurcation {
        kind,
        parameter_value: prev.parameter_value + frac * (cur.parameter_value - prev.parameter_value),
        w_d_peak: prev.peaks.w_d + frac * (cur.peaks.w_d - prev.peaks.w_d),
        after_point: index,
    })
}

/// One discretisation of periodic orbits as the driver sees it: y = (unknowns, λ), a
/// corrector that brings a predicted y onto the branch, and the branch point it makes.
/// The driver ([`drive`]) owns everything else: predictor, step control, tangents,
/// bifurcation detection, stopping, observers.
trait OrbitCorrector {
    type Solution;
    /// The first orbit at the start value, as unknowns without λ, and its iterations.
    fn first(&mut self, exc: &Excitation) -> Result<(Vec<f64>, usize), ModelError>;
    /// Residual and sensitivities at a converged y.
    fn evaluate(&mut self, y: &[f64]) -> Result<Self::Solution, ModelError>;
    /// [∂G/∂u, ∂G/∂λ] of the solution.
    fn extended_jacobian(&self, sol: &Self::Solution) -> DMatrix<f64>;
    /// Brings `ypred` onto the branch on the hyperplane t·(y − ypred) = 0; `last_jext` is
    /// the previous point's extended Jacobian. Returns y, its solution and the iterations,
    /// or why it failed.
    fn correct(
        &mut self,
        ypred: &[f64],
        t: &DVector<f64>,
        h: f64,
        last_jext: &DMatrix<f64>,
    ) -> Result<(Vec<f64>, Self::Solution, usize), String>;
    fn point(
        &mut self,
        y: &[f64],
        sol: &Self::Solution,
        arclength: f64,
        tangent_parameter: f64,
        iterations: usize,
    ) -> BranchPoint;
    /// Model evaluations so far.
    fn evaluations(&self) -> usize;
}

/// t·(y − ypred): how far y is off the corrector's hyperplane.
fn arc_offset(y: &[f64], ypred: &[f64], t: &DVector<f64>) -> f64 {
    y.iter()
        .zip(ypred)
        .zip(t.iter())
        .map(|((a, b), c)| (a - b) * c)
        .sum()
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Continues the branch of periodic orbits from `settings.start` to `settings.end`.
/// `base` holds the fixed excitation values; the continued one is overwritten.
/// `guess` is the initial state x(0) for the first orbit (zero where `None`).
pub fn continue_branch<M: BeamModel, O: ContinuationObserver>(
    model: &M,
    base: &Excitation,
    settings: &ContinuationSettings,
    guess: Option<&[f64]>,
    observer: &mut O,
) -> Result<Branch, Box<ContinuationError>> {
    start_branch(model, base, settings, guess.map(Start::State), observer)
}

/// Continues the branch through a known orbit (at `settings.start`): its own state or,
/// for harmonic balance, its coefficients where it carries them (no Newton solve to
/// start), else its sampled states.
pub fn continue_branch_from<M: BeamModel, O: ContinuationObserver>(
    model: &M,
    settings: &ContinuationSettings,
    orbit: &PeriodicOrbit,
    observer: &mut O,
) -> Result<Branch, Box<ContinuationError>> {
    start_branch(
        model,
        &orbit.excitation,
        settings,
        Some(Start::Orbit(orbit)),
        observer,
    )
}

enum Start<'a> {
    State(&'a [f64]),
    Orbit(&'a PeriodicOrbit),
}

fn start_branch<M: BeamModel, O: ContinuationObserver>(
    model: &M,
    base: &Excitation,
    settings: &ContinuationSettings,
    start: Option<Start<'_>>,
    observer: &mut O,
) -> Result<Branch, Box<ContinuationError>> {
    if let Err(e) = validate(settings) {
        return Err(Box::new(ContinuationError {
            branch: Branch::default(),
            error: e,
        }));
    }
    let mut exc = *base;
    settings.parameter.set(&mut exc, settings.start);
    match settings.method {
        OrbitMethod::Shooting => {
            let mut corrector = ShootingCorrector {
                model,
                base,
                s: settings,
                int: Dopri5::new(1),
                evaluations: 0,
            };
            let first = start.map(|st| {
                let g = match st {
                    Start::State(g) => g,
                    Start::Orbit(o) => &o.x0,
                };
                periodic_orbit(model, &exc, g, &settings.shooting).map(|o| (o.x0, o.iterations))
            });
            drive(&mut corrector, base, settings, first, observer)
        }
        OrbitMethod::HarmonicBalance(hs) => {
            let hb = match HarmonicBalance::new(model, hs) {
                Ok(hb) => hb,
                Err(error) => {
                    return Err(Box::new(ContinuationError {
                        branch: Branch::default(),
                        error,
                    }))
                }
            };
            let mut corrector = HarmonicCorrector {
                hb,
                base,
                s: settings,
            };
            let unknowns = corrector.hb.unknowns();
            let first = start.map(|st| {
                let c = match st {
                    Start::Orbit(o) => match &o.coefficients {
                        Some(c) if c.len() == unknowns => c.clone(),
                        _ => corrector.hb.from_states(&o.samples),
                    },
                    Start::State(g) => {
                        let o = periodic_orbit(model, &exc, g, &settings.shooting)?;
                        corrector.hb.from_states(&o.samples)
                    }
                };
                harmonic_orbit(&mut corrector.hb, &exc, Some(&c))
                    .map(|o| (o.coefficients, o.iterations))
            });
            drive(&mut corrector, base, settings, first, observer)
        }
    }
}

fn validate(s: &ContinuationSettings) -> Result<(), ModelError> {
    for (name, v) in [("start", s.start), ("end", s.end)] {
        if !v.is_finite() {
            return Err(ModelError::InvalidParameter {
                name,
                value: v,
                reason: "must be finite",
            });
        }
    }
    if !(s.parameter_scale.is_finite() && s.parameter_scale > 0.0) {
        return Err(ModelError::InvalidParameter {
            name: "parameter_scale",
            value: s.parameter_scale,
            reason: "must be positive and finite",
        });
    }
    if s.start == s.end {
        return Err(ModelError::EmptyRange {
            name: s.parameter.name(),
            start: s.start,
            end: s.end,
        });
    }
    if !(s.min_step > 0.0 && s.initial_step >= s.min_step && s.max_step >= s.initial_step) {
        return Err(ModelError::InvalidParameter {
            name: "step",
            value: s.initial_step,
            reason: "need 0 < min_step <= initial_step <= max_step",
        });
    }
    Ok(())
}

/// The continuation loop, independent of how orbits are discretised. `first` is the first
/// orbit when the caller already has it (from a guess).
fn drive<C: OrbitCorrector, O: ContinuationObserver>(
    corrector: &mut C,
    base: &Excitation,
    s: &ContinuationSettings,
    first: Option<Result<(Vec<f64>, usize), ModelError>>,
    observer: &mut O,
) -> Result<Branch, Box<ContinuationError>> {
    let mut branch = Branch {
        method: s.method,
        ..Branch::default()
    };
    let fail = |mut branch: Branch, error: ModelError, c: &C| {
        branch.rhs_evaluations = c.evaluations();
        Err(Box::new(ContinuationError { branch, error }))
    };
    let direction = (s.end - s.start).signum();
    let mut exc = *base;
    s.parameter.set(&mut exc, s.start);
    let first = first.unwrap_or_else(|| corrector.first(&exc));
    let (u0, first_iterations) = match first {
        Ok(o) => o,
        Err(e) => return fail(branch, e, corrector),
    };
    let mut y: Vec<f64> = u0;
    let scale = s.parameter_scale;
    y.push(s.start / scale);
    let m = y.len() - 1;
    let ev = match corrector.evaluate(&y) {
        Ok(e) => e,
        Err(e) => return fail(branch, e, corrector),
    };
    let mut seed = DVector::zeros(m + 1);
    seed[m] = direction;
    let mut last_jext = corrector.extended_jacobian(&ev);
    let Some(mut t) = tangent(&last_jext, &seed) else {
        return fail(branch, ModelError::SingularMassMatrix, corrector);
    };
    if t[m] * direction < 0.0 {
        t = -t;
    }
    // dλ/ds for the fold interpolation, in the parameter's own units
    let p0 = corrector.point(&y, &ev, 0.0, t[m] * scale, first_iterations);
    observer.point(0, &p0, s);
    branch.points.push(p0);
    let mut h = s.initial_step;
    let mut arclength = 0.0;
    let max_angle = s.max_angle_deg.to_radians();
    let mut bend: Option<DVector<f64>> = None;

    while branch.points.len() < s.max_points {
        // Second-order predictor: the tangent bent by the curvature of the last step.
        let ypred: Vec<f64> = (0..=m)
            .map(|i| y[i] + h * t[i] + 0.5 * h * h * bend.as_ref().map_or(0.0, |b| b[i]))
            .collect();
        let mut outcome = corrector.correct(&ypred, &t, h, &last_jext);
        if let Ok((yk, _, _)) = &outcome {
            let dist = distance(yk, &ypred);
            if dist > 0.5 * h.max(s.min_step) + 1e-8 {
                outcome = Err(format!(
                    "corrector left the predictor's neighbourhood ({dist:.2e} for step {h:.2e})"
                ));
            }
        }
        let accepted = outcome.and_then(|(yk, ev, it)| {
            let jext = corrector.extended_jacobian(&ev);
            let tn = tangent(&jext, &t).ok_or_else(|| "singular tangent system".to_string())?;
            let tn = if tn.dot(&t) < 0.0 { -tn } else { tn };
            let angle = tn.dot(&t).clamp(-1.0, 1.0).acos();
            if angle > max_angle && h > s.min_step * 2.0 {
                return Err(format!(
                    "tangent turned by {:.1} degrees",
                    angle.to_degrees()
                ));
            }
            Ok((yk, ev, it, tn, angle, jext))
        });
        let (yk, ev, it, tn, angle, jext) = match accepted {
            Ok(a) => a,
            Err(reason) => {
                branch.rejected_steps += 1;
                observer.rejected(y[m] * scale, h, &reason);
                h *= 0.5;
                if h < s.min_step {
                    let error = ModelError::ContinuationStalled {
                        parameter: s.parameter.name(),
                        value: y[m] * scale,
                        step: h,
                        points_kept: branch.points.len(),
                        reason,
                    };
                    return fail(branch, error, corrector);
                }
                continue;
            }
        };
        let travelled = distance(&yk, &y);
        arclength += travelled;
        let mut point = corrector.point(&yk, &ev, arclength, tn[m] * scale, it);
        let index = branch.points.len();
        if let Some(b) = detect(&branch.points[index - 1], &point, index) {
            // A multiplier through +1 one step before or after the branch turns is that
            // fold, seen through the stability estimate's own small error.
            let prev = branch.points[index - 1].bifurcation;
            match (b.kind, prev) {
                (BifurcationKind::BranchPoint, Some(BifurcationKind::Fold)) => {}
                (BifurcationKind::Fold, Some(BifurcationKind::BranchPoint)) => {
                    branch.bifurcations.pop();
                    branch.points[index - 1].bifurcation = None;
                    point.bifurcation = Some(b.kind);
                    branch.bifurcations.push(b);
                }
                _ => {
                    point.bifurcation = Some(b.kind);
                    branch.bifurcations.push(b);
                }
            }
        }
        observer.point(index, &point, s);
        let passed_end = (yk[m] * scale - s.end) * direction >= 0.0;
        branch.points.push(point);
        bend = Some((&tn - &t) / travelled.max(1e-12));
        y = yk;
        t = tn;
        last_jext = jext;
        if passed_end {
            break;
        }
        // aim the next step at ~80 % of the angle limit; slow correctors shorten it
        let mut factor = (0.8 * max_angle / angle.max(1e-6)).clamp(0.5, 1.5);
        if it > 7 {
            factor = factor.min(0.7);
        }
        h = (h * factor).clamp(s.min_step, s.max_step);
    }
    branch.rhs_evaluations = corrector.evaluations();
    Ok(branch)
}

/// Re-solves a branch point's orbit exactly at a requested parameter value by Newton at
/// fixed excitation, starting from the nearest branch point: for output at chosen frequencies.
pub fn orbit_at<M: BeamModel>(
    model: &M,
    branch: &Branch,
    value: f64,
    parameter: Parameter,
    shooting: &ShootingSettings,
) -> Result<crate::orbit::PeriodicOrbit, ModelError> {
    let nearest = branch
        .points
        .iter()
        .min_by(|a, b| {
            (a.parameter_value - value)
                .abs()
                .total_cmp(&(b.parameter_value - value).abs())
        })
        .ok_or(ModelError::EmptyRange {
            name: parameter.name(),
            start: value,
            end: value,
        })?;
    let mut exc = nearest.excitation;
    parameter.set(&mut exc, value);
    periodic_orbit(model, &exc, &nearest.x0, shooting)
}

/// Like [`orbits_crossing`], but on a branch continued by harmonic balance each orbit is
/// balanced (from the neighbours' interpolated coefficients) instead of shot: about 20
/// times cheaper, and as accurate as the branch itself. Other branches are shot.
pub fn balanced_orbits_crossing<M: BeamModel>(
    model: &M,
    branch: &Branch,
    value: f64,
    parameter: Parameter,
) -> Vec<crate::orbit::PeriodicOrbit> {
    let OrbitMethod::HarmonicBalance(hs) = branch.method else {
        return orbits_crossing(
            model,
            branch,
            value,
            parameter,
            &ShootingSettings::default(),
        );
    };
    let Ok(mut hb) = HarmonicBalance::new(model, hs) else {
        return Vec::new();
    };
    crossings(branch, value)
        .filter_map(|(a, b, frac)| {
            let (ca, cb) = (a.coefficients.as_ref()?, b.coefficients.as_ref()?);
            let guess: Vec<f64> = ca.iter().zip(cb).map(|(x, y)| x + frac * (y - x)).collect();
            let mut exc = a.excitation;
            parameter.set(&mut exc, value);
            harmonic_orbit(&mut hb, &exc, Some(&guess))
                .ok()
                .map(|o| o.into_periodic(&hb))
        })
        .collect()
}

/// The segments of the branch that cross `value`, in branch order, with the fraction of
/// the way from the first point to the second.
fn crossings(
    branch: &Branch,
    value: f64,
) -> impl Iterator<Item = (&BranchPoint, &BranchPoint, f64)> + '_ {
    let segments = branch.points.len().saturating_sub(1);
    branch
        .points
        .windows(2)
        .enumerate()
        .filter_map(move |(i, w)| {
            let (a, b) = (w[0].parameter_value, w[1].parameter_value);
            if (a - value) * (b - value) > 0.0 || a == b {
                return None;
            }
            // A value exactly on a point lies on two segments: the next segment takes it.
            if b == value && i + 1 < segments {
                return None;
            }
            Some((&w[0], &w[1], (value - a) / (b - a)))
        })
}

/// Every orbit of the branch at `value` of `parameter`, one per branch segment that crosses
/// it, in the order the branch passes them: inside an overhang of a frequency sweep the
/// first is the branch a sweep up reaches and the last the one a sweep down reaches.
/// Each is Newton-solved exactly at `value` from the interpolated neighbours; a crossing
/// whose Newton fails is left out.
pub fn orbits_crossing<M: BeamModel>(
    model: &M,
    branch: &Branch,
    value: f64,
    parameter: Parameter,
    shooting: &ShootingSettings,
) -> Vec<crate::orbit::PeriodicOrbit> {
    crossings(branch, value)
        .filter_map(|(a, b, frac)| {
            let guess: Vec<f64> =
                a.x0.iter()
                    .zip(&b.x0)
                    .map(|(x, y)| x + frac * (y - x))
                    .collect();
            let mut exc = a.excitation;
            parameter.set(&mut exc, value);
            periodic_orbit(model, &exc, &guess, shooting).ok()
        })
        .collect()
}
