//! Periodic orbits of the base-excited beam by shooting, with Floquet stability.
//!
//! Time is the forcing phase θ = Ωτ ∈ [0, 2π], so the period is fixed and the frequency
//! enters only as a factor 1/Ω on the right-hand side; a_z stays constant along a sweep (the
//! experiment holds the RMS base acceleration). The flow is integrated together with its
//! variational equations, carried as dual numbers seeded with the current columns of the
//! sensitivity matrix: one pass gives the monodromy matrix and the derivative of the end
//! state with respect to the continuation parameter, both exact to integration accuracy.
//!
//! Shooting is the exact reference: its only truncation is the integration tolerance, and
//! it hands over the monodromy matrix directly. Its cost is the explicit integrator's
//! stability limit on the stiffest mode (about 320 steps a period at N = 6), which is why
//! continuation defaults to harmonic balance ([`crate::harmonic`]): measured on the 0.5 g
//! curve, 20 harmonics agree with shooting to 2e-6 in peak w_d and 3e-7 in the fold
//! frequencies at a tenth of the time.

use crate::error::ModelError;
use crate::integrate::{Dopri5, IntegrationStats, Mesh, Tolerances};
use crate::params::Excitation;
use crate::scalar::{solve_in_place, Dual, Scalar};
use crate::system::{stable_phase_step, BeamModel, Load, Tip};
use nalgebra::{Complex, DMatrix, DVector, Schur};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// What a continuation varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Parameter {
    Omega,
    AZ,
    EtaD,
    /// The quadratic drag group D.
    Drag,
}

impl Parameter {
    pub fn name(self) -> &'static str {
        match self {
            Parameter::Omega => "omega",
            Parameter::AZ => "a_z",
            Parameter::EtaD => "eta_d",
            Parameter::Drag => "drag",
        }
    }
    pub fn get(self, e: &Excitation) -> f64 {
        match self {
            Parameter::Omega => e.omega,
            Parameter::AZ => e.a_z,
            Parameter::EtaD => e.eta_d,
            Parameter::Drag => e.drag,
        }
    }
    pub fn set(self, e: &mut Excitation, v: f64) {
        match self {
            Parameter::Omega => e.omega = v,
            Parameter::AZ => e.a_z = v,
            Parameter::EtaD => e.eta_d = v,
            Parameter::Drag => e.drag = v,
        }
    }
}

/// The state (q, q̇) at phase samples over one period, and the integration counters.
#[derive(Debug, Clone)]
pub struct Flow {
    pub end: Vec<f64>,
    /// ∂x(2π)/∂x(0), 2N×2N.
    pub monodromy: DMatrix<f64>,
    /// ∂x(2π)/∂λ for the chosen parameter.
    pub d_parameter: DVector<f64>,
    /// States at θ_i = 2π i / n (i < n).
    pub samples: Vec<Vec<f64>>,
    pub stats: IntegrationStats,
}

pub(crate) fn phases(n: usize) -> Vec<f64> {
    (0..n).map(|i| 2.0 * PI * i as f64 / n as f64).collect()
}

fn integration_error(e: crate::integrate::IntegrationError) -> ModelError {
    let at = match e {
        crate::integrate::IntegrationError::TooManySteps { t }
        | crate::integrate::IntegrationError::StepUnderflow { t }
        | crate::integrate::IntegrationError::NonFinite { t } => t,
    };
    ModelError::IntegrationFailed {
        at_phase: at,
        reason: e.to_string(),
    }
}

/// Plain (value-only) right-hand side in phase time.
pub struct PlainRhs<'a, M: BeamModel> {
    model: &'a M,
    exc: Excitation,
    ws: M::Workspace<f64>,
    mass: Vec<f64>,
    force: Vec<f64>,
}

impl<'a, M: BeamModel> PlainRhs<'a, M> {
    pub fn new(model: &'a M, exc: Excitation) -> Self {
        let n = model.n_modes();
        PlainRhs {
            model,
            exc,
            ws: model.workspace(),
            mass: vec![0.0; n * n],
            force: vec![0.0; n],
        }
    }

    /// dx/dθ at phase θ.
    pub fn eval(&mut self, theta: f64, x: &[f64], dx: &mut [f64]) {
        let n = self.model.n_modes();
        let (q, qd) = x.split_at(n);
        let load = Load::at_phase(&self.exc, theta);
        self.model
            .mass_and_force(q, qd, &load, &mut self.ws, &mut self.mass, &mut self.force);
        if !solve_in_place(&mut self.mass, &mut self.force, n) {
            dx.iter_mut().for_each(|v| *v = f64::NAN);
            return;
        }
        let inv = 1.0 / self.exc.omega;
        for r in 0..n {
            dx[r] = qd[r] * inv;
            dx[n + r] = self.force[r] * inv;
        }
    }
}

/// Integrates `periods` forcing periods from x0, sampling `samples_per_period` phases in
/// each. Returns the samples (one Vec per period) and the final state.
pub fn simulate<M: BeamModel>(
    model: &M,
    exc: &Excitation,
    x0: &[f64],
    periods: usize,
    samples_per_period: usize,
    tol: &Tolerances,
) -> Result<Simulation, ModelError> {
    let mut rhs = PlainRhs::new(model, *exc);
    let mut int = Dopri5::new(x0.len());
    int.max_step = stable_phase_step(model, exc.omega, exc.eta_d);
    let mut x = x0.to_vec();
    let times = phases(samples_per_period);
    let mut out = Vec::with_capacity(periods);
    for _ in 0..periods {
        let mut period = vec![Vec::new(); samples_per_period];
        int.integrate(
            |t, y, dy| rhs.eval(t, y, dy),
            0.0,
            2.0 * PI,
            &mut x,
            x0.len(),
            tol,
            &times,
            x0.len(),
            |i, s| period[i] = s.to_vec(),
        )
        .map_err(integration_error)?;
        out.push(period);
    }
    Ok(Simulation {
        periods: out,
        end: x,
    })
}

/// Result of [`simulate`]: `periods[p][i]` is the state at sample i of period p.
#[derive(Debug, Clone)]
pub struct Simulation {
    pub periods: Vec<Vec<Vec<f64>>>,
    pub end: Vec<f64>,
}

/// Work arrays of one model evaluation in dual numbers of width D = 2n + 1 (the state's
/// directions, then the continuation parameter's).
pub(crate) struct DualBuffers<const D: usize, M: BeamModel> {
    pub ws: M::Workspace<Dual<D>>,
    pub q: Vec<Dual<D>>,
    pub qd: Vec<Dual<D>>,
    pub mass: Vec<Dual<D>>,
    pub force: Vec<Dual<D>>,
}

impl<const D: usize, M: BeamModel> DualBuffers<D, M> {
    pub fn new(model: &M) -> Self {
        let n = model.n_modes();
        let zero = Dual::<D>::constant(0.0);
        DualBuffers {
            ws: model.workspace::<Dual<D>>(),
            q: vec![zero; n],
            qd: vec![zero; n],
            mass: vec![zero; n * n],
            force: vec![zero; n],
        }
    }
}

/// The load at phase θ in dual numbers, the parameter's derivative in the last
/// direction. For Ω only the clamp's velocity (a_z/Ω) cos θ carries one explicitly: the
/// phase-time factor 1/Ω is the caller's.
pub(crate) fn dual_load<const D: usize>(
    exc: &Excitation,
    parameter: Parameter,
    theta: f64,
) -> Load<Dual<D>> {
    let plain = Load::at_phase(exc, theta);
    let mut load = Load {
        base_acceleration: Dual::<D>::constant(plain.base_acceleration),
        base_velocity: Dual::<D>::constant(plain.base_velocity),
        eta_d: Dual::<D>::constant(plain.eta_d),
        drag: Dual::<D>::constant(plain.drag),
    };
    let (s, c) = theta.sin_cos();
    let last = D - 1;
    match parameter {
        Parameter::AZ => {
            load.base_acceleration.d[last] = -s;
            load.base_velocity.d[last] = c / exc.omega;
        }
        Parameter::EtaD => load.eta_d.d[last] = 1.0,
        Parameter::Drag => load.drag.d[last] = 1.0,
        Parameter::Omega => load.base_velocity.d[last] = -exc.a_z * c / (exc.omega * exc.omega),
    }
    load
}

#[allow(clippy::too_many_arguments)]
fn variational<const D: usize, M: BeamModel>(
    model: &M,
    exc: &Excitation,
    parameter: Parameter,
    mesh: Mesh<'_>,
    x0: &[f64],
    tol: &Tolerances,
    n_samples: usize,
    int: &mut Dopri5,
) -> Result<Flow, ModelError> {
    let n = model.n_modes();
    let m = 2 * n;
    debug_assert_eq!(D, m + 1);
    let dim = m + m * D;
    let mut y = vec![0.0; dim];
    y[..m].copy_from_slice(x0);
    for r in 0..m {
        y[m + r * D + r] = 1.0;
    }
    let DualBuffers {
        mut ws,
        mut q,
        mut qd,
        mut mass,
        mut force,
    } = DualBuffers::<D, M>::new(model);
    let inv = 1.0 / exc.omega;
    let mut singular = false;
    let mut rhs = |theta: f64, y: &[f64], dy: &mut [f64]| {
        for r in 0..n {
            q[r].v = y[r];
            q[r].d.copy_from_slice(&y[m + r * D..m + (r + 1) * D]);
            qd[r].v = y[n + r];
            qd[r]
                .d
                .copy_from_slice(&y[m + (n + r) * D..m + (n + r + 1) * D]);
        }
        let load = dual_load::<D>(exc, parameter, theta);
        model.mass_and_force(&q, &qd, &load, &mut ws, &mut mass, &mut force);
        if !solve_in_place(&mut mass, &mut force, n) {
            singular = true;
            dy.iter_mut().for_each(|v| *v = f64::NAN);
            return;
        }
        for r in 0..n {
            dy[r] = qd[r].v * inv;
            dy[n + r] = force[r].v * inv;
            for c in 0..D {
                dy[m + r * D + c] = qd[r].d[c] * inv;
                dy[m + (n + r) * D + c] = force[r].d[c] * inv;
            }
        }
        if parameter == Parameter::Omega {
            for r in 0..m {
                dy[m + r * D + m] -= dy[r] * inv;
            }
        }
    };
    let times = phases(n_samples);
    let mut samples = vec![Vec::new(); n_samples];
    int.max_step = stable_phase_step(model, exc.omega, exc.eta_d);
    int.integrate_on(
        mesh,
        &mut rhs,
        0.0,
        2.0 * PI,
        &mut y,
        m,
        tol,
        &times,
        m,
        |i, s| samples[i] = s.to_vec(),
    )
    .map_err(integration_error)?;
    if singular {
        return Err(ModelError::SingularMassMatrix);
    }
    let mut monodromy = DMatrix::zeros(m, m);
    let mut d_parameter = DVector::zeros(m);
    for r in 0..m {
        for c in 0..m {
            monodromy[(r, c)] = y[m + r * D + c];
        }
        d_parameter[r] = y[m + r * D + m];
    }
    Ok(Flow {
        end: y[..m].to_vec(),
        monodromy,
        d_parameter,
        samples,
        stats: int.stats,
    })
}

/// Largest number of modes the solvers support.
pub const MAX_MODES: usize = 16;

/// One period from x0 with the monodromy matrix and ∂x(2π)/∂λ.
#[allow(clippy::too_many_arguments)]
pub fn flow_with_sensitivities<M: BeamModel>(
    model: &M,
    exc: &Excitation,
    parameter: Parameter,
    mesh: Mesh<'_>,
    x0: &[f64],
    tol: &Tolerances,
    n_samples: usize,
    int: &mut Dopri5,
) -> Result<Flow, ModelError> {
    dispatch_width!(
        model.n_modes(),
        variational,
        model,
        exc,
        parameter,
        mesh,
        x0,
        tol,
        n_samples,
        int
    )
}

/// x(2π) − x(0) on the given mesh, without sensitivities.
pub fn shooting_residual<M: BeamModel>(
    model: &M,
    exc: &Excitation,
    mesh: Mesh<'_>,
    x0: &[f64],
    tol: &Tolerances,
    int: &mut Dopri5,
) -> Result<Vec<f64>, ModelError> {
    let mut rhs = PlainRhs::new(model, *exc);
    let mut x = x0.to_vec();
    int.max_step = stable_phase_step(model, exc.omega, exc.eta_d);
    int.integrate_on(
        mesh,
        |t, a, b| rhs.eval(t, a, b),
        0.0,
        2.0 * PI,
        &mut x,
        x0.len(),
        tol,
        &[],
        0,
        |_, _| {},
    )
    .map_err(integration_error)?;
    Ok(x.iter().zip(x0).map(|(a, b)| a - b).collect())
}

/// Below this closure the step mesh is frozen for the remaining Newton iterations.
pub const FREEZE_MESH_BELOW: f64 = 1e-6;

/// Peak amplitudes over one period (maxima of |·| of the tip values), and the phase of the
/// tip's transverse motion against the base's.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Peaks {
    pub w_d: f64,
    pub u_d: f64,
    pub rotation_deg: f64,
    /// How far the fundamental of w lags the base displacement z_b ∝ sin θ, degrees in
    /// (−180, 180]: 0 well below resonance, 90 at phase resonance, 180 well above. Where the
    /// tip's amplitude barely moves with η_d (beside a fold) the lag still does: the power
    /// the clamp delivers, which the damping takes, goes with its sine. NaN in output
    /// written before it was kept.
    #[serde(default = "not_kept")]
    pub w_lag_deg: f64,
}

fn not_kept() -> f64 {
    f64::NAN
}

/// The lag (degrees) of the fundamental of a periodic signal sampled at θ_k = 2πk/n behind
/// sin θ: y ≈ R sin(θ − lag).
pub fn lag_behind_sine_deg(values: &[f64]) -> f64 {
    let n = values.len() as f64;
    let (mut a1, mut b1) = (0.0, 0.0);
    for (k, v) in values.iter().enumerate() {
        let (s, c) = (2.0 * PI * k as f64 / n).sin_cos();
        a1 += v * c;
        b1 += v * s;
    }
    // R sin(θ − φ) = R cos φ sin θ − R sin φ cos θ
    (-a1).atan2(b1).to_degrees()
}

/// Maximum of |f| over a periodic sampled signal, refined by a parabola through the
/// largest sample and its neighbours.
pub fn periodic_peak(values: &[f64]) -> f64 {
    let n = values.len();
    if n == 0 {
        return f64::NAN;
    }
    let (imax, _) = values
        .iter()
        .enumerate()
        .fold((0, -1.0), |(bi, bv), (i, &v)| {
            if v.abs() > bv {
                (i, v.abs())
            } else {
                (bi, bv)
            }
        });
    if n < 3 {
        return values[imax].abs();
    }
    let a = values[(imax + n - 1) % n].abs();
    let b = values[imax].abs();
    let c = values[(imax + 1) % n].abs();
    let denom = a - 2.0 * b + c;
    if denom >= 0.0 {
        return b;
    }
    let off = 0.5 * (a - c) / denom;
    b - 0.25 * (a - c) * off
}

pub fn tip_history<M: BeamModel>(model: &M, samples: &[Vec<f64>]) -> Vec<Tip> {
    let n = model.n_modes();
    samples.iter().map(|s| model.tip(&s[..n])).collect()
}

pub fn peaks_of(history: &[Tip]) -> Peaks {
    let w: Vec<f64> = history.iter().map(|t| t.w_d).collect();
    let u: Vec<f64> = history.iter().map(|t| t.u_d).collect();
    let r: Vec<f64> = history.iter().map(|t| t.rotation_rad).collect();
    Peaks {
        w_d: periodic_peak(&w),
        u_d: periodic_peak(&u),
        rotation_deg: periodic_peak(&r).to_degrees(),
        w_lag_deg: lag_behind_sine_deg(&w),
    }
}

/// Floquet multipliers: the eigenvalues of the monodromy matrix.
pub fn floquet_multipliers(monodromy: &DMatrix<f64>) -> Vec<Complex<f64>> {
    let schur = Schur::new(monodromy.clone());
    let mut mu: Vec<Complex<f64>> = schur.complex_eigenvalues().iter().copied().collect();
    mu.sort_by(|a, b| b.norm().total_cmp(&a.norm()));
    mu
}

/// Shooting settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ShootingSettings {
    pub tolerances: Tolerances,
    /// Converged when ‖x(2π) − x(0)‖∞ is below this.
    pub closure_tol: f64,
    pub max_iterations: usize,
    /// Phase samples per period for tip histories and peaks.
    pub samples: usize,
}

impl Default for ShootingSettings {
    fn default() -> Self {
        ShootingSettings {
            tolerances: Tolerances::default(),
            closure_tol: 1e-10,
            max_iterations: 30,
            samples: 512,
        }
    }
}

/// A converged periodic orbit.
#[derive(Debug, Clone)]
pub struct PeriodicOrbit {
    pub excitation: Excitation,
    pub x0: Vec<f64>,
    pub closure: f64,
    pub iterations: usize,
    pub monodromy: DMatrix<f64>,
    pub multipliers: Vec<Complex<f64>>,
    pub samples: Vec<Vec<f64>>,
    pub tip: Vec<Tip>,
    pub peaks: Peaks,
    /// The Fourier coefficients, when harmonic balance found the orbit.
    pub coefficients: Option<Vec<f64>>,
}

impl PeriodicOrbit {
    pub fn max_floquet_modulus(&self) -> f64 {
        self.multipliers.first().map(|m| m.norm()).unwrap_or(0.0)
    }
    pub fn stable(&self) -> bool {
        self.max_floquet_modulus() < 1.0
    }
}

pub(crate) fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a, &b| a.max(b.abs()))
}

/// x ← x − J⁻¹r, the step shortened to at most `max_step` in its largest component;
/// false for a singular J.
pub(crate) fn damped_newton_step(
    jac: DMatrix<f64>,
    residual: &[f64],
    x: &mut [f64],
    max_step: f64,
) -> bool {
    let Some(dx) = jac.lu().solve(&DVector::from_column_slice(residual)) else {
        return false;
    };
    let scale = (max_step / inf_norm(dx.as_slice())).min(1.0);
    for (xi, d) in x.iter_mut().zip(dx.iter()) {
        *xi -= scale * d;
    }
    true
}

/// Newton shooting at fixed excitation from an initial guess.
pub fn periodic_orbit<M: BeamModel>(
    model: &M,
    exc: &Excitation,
    guess: &[f64],
    settings: &ShootingSettings,
) -> Result<PeriodicOrbit, ModelError> {
    exc.validate()?;
    let m = 2 * model.n_modes();
    let mut x = guess.to_vec();
    let mut int = Dopri5::new(1);
    let mut last_residual = f64::INFINITY;
    let mut frozen: Option<Vec<f64>> = None;
    for it in 0..=settings.max_iterations {
        let mesh = frozen
            .as_deref()
            .map(Mesh::Replay)
            .unwrap_or(Mesh::Adaptive);
        let flow = flow_with_sensitivities(
            model,
            exc,
            Parameter::Omega,
            mesh,
            &x,
            &settings.tolerances,
            settings.samples,
            &mut int,
        )?;
        let residual: Vec<f64> = flow.end.iter().zip(&x).map(|(a, b)| a - b).collect();
        let r = inf_norm(&residual);
        last_residual = r;
        if !r.is_finite() {
            break;
        }
        if frozen.is_none() && r < FREEZE_MESH_BELOW {
            frozen = Some(int.steps.clone());
        }
        if r < settings.closure_tol {
            let tip = tip_history(model, &flow.samples);
            return Ok(PeriodicOrbit {
                excitation: *exc,
                x0: x,
                closure: r,
                iterations: it,
                multipliers: floquet_multipliers(&flow.monodromy),
                monodromy: flow.monodromy,
                peaks: peaks_of(&tip),
                tip,
                samples: flow.samples,
                coefficients: None,
            });
        }
        // damp huge steps: the shooting map is strongly nonlinear near resonance
        if !damped_newton_step(
            flow.monodromy - DMatrix::identity(m, m),
            &residual,
            &mut x,
            1.0,
        ) {
            break;
        }
    }
    Err(ModelError::NewtonDiverged {
        omega: exc.omega,
        residual: last_residual,
        iterations: settings.max_iterations,
    })
}
