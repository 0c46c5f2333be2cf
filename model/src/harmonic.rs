//! Periodic orbits by harmonic balance, with Floquet stability from Radau collocation.
//!
//! Each modal coordinate is a truncated Fourier series in the forcing phase θ = Ωτ,
//! q_l(θ) = c_{l,0} + Σ_h (c_{l,2h−1} cos hθ + c_{l,2h} sin hθ), h = 1…H. The residual
//! r(θ) = M(q) q̈ − f(q, q̇, θ) is evaluated at S equally spaced phases and projected back
//! onto the same harmonics (alternating frequency–time), so the exact model's
//! trigonometric terms are kept whole: only the number of harmonics truncates.
//!
//! Why beside shooting: an explicit integrator must step at the stiffest mode's stability
//! limit (about 320 steps a period at N = 6), while the balance needs the model at only S
//! phases per residual. Its Jacobian comes from the same dual numbers the variational
//! equations use: at each phase the derivatives of r with respect to q, q̇ (and a_z or
//! η_d) are exact, and the Fourier projection assembles them into ∂R/∂c.
//!
//! Stability: the same phase samples give the first-order system's Jacobian
//! A(θ) = (1/Ω)[[0, I], [−M⁻¹∂r/∂q, −M⁻¹∂r/∂q̇]] along the orbit for free. The monodromy
//! matrix comes from integrating Φ' = A(θ)Φ over the period by three-stage Radau IIA
//! collocation (A at its nodes from the trigonometric interpolant of the samples), and
//! its eigenvalues are the Floquet multipliers, with no Hill-matrix eigenvalue sorting.
//! Radau because it is L-stable: the stiff high modes' multipliers go to zero without
//! the step shrinking to their time scale. A fourth-order Magnus integrator was tried
//! first: it needed 256 steps a period for 1.3e-4 in the multipliers at N = 6, and at
//! N = 12 its error produced a spurious branch point beside a fold; Radau reaches 4e-5
//! with 64 steps at the same cost and does neither.
//!
//! Data flow: coefficients c → [`HarmonicBalance::linearize`] (residual, extended
//! Jacobian, A(θ_j)) → Newton ([`harmonic_orbit`]) or the continuation corrector
//! ([`crate::continuation`]) → [`HarmonicBalance::monodromy`] → multipliers, tip history.

use crate::error::ModelError;
use crate::orbit::{
    damped_newton_step, dual_load, floquet_multipliers, inf_norm, peaks_of, phases, tip_history,
    DualBuffers, Parameter, Peaks, PeriodicOrbit,
};
use crate::params::Excitation;
use crate::scalar::{Dual, Scalar};
use crate::system::{BeamModel, Load, Tip};
use nalgebra::{Complex, DMatrix};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Harmonic-balance settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HarmonicSettings {
    /// Number of harmonics H kept in every modal coordinate.
    pub harmonics: usize,
    /// Phase samples S per period for the residual (alternating frequency–time); at least
    /// 2H + 1, and enough more that the nonlinear terms' higher harmonics do not alias.
    pub time_samples: usize,
    /// Converged when ‖R‖∞ (the residual's Fourier coefficients) is below this.
    pub residual_tol: f64,
    pub max_iterations: usize,
    /// Phase samples per period for tip histories and peaks.
    pub peak_samples: usize,
    /// Radau IIA steps per period for the monodromy matrix (64: multipliers within 4e-5
    /// of shooting's on the 0.5 g curve; 32: 4e-4).
    pub radau_steps: usize,
}

impl Default for HarmonicSettings {
    fn default() -> Self {
        HarmonicSettings {
            harmonics: 20,
            time_samples: 64,
            residual_tol: 1e-10,
            max_iterations: 30,
            peak_samples: 512,
            radau_steps: 64,
        }
    }
}

impl HarmonicSettings {
    /// Defaults with H harmonics and enough phase samples for them: 64, or 3H rounded up
    /// to even where that is more (measured: at H = 20 the peaks and multipliers are the
    /// same to 1e-9 with 64 and 128 samples, and 48 is where aliasing starts to show).
    pub fn with_harmonics(harmonics: usize) -> Self {
        let d = HarmonicSettings::default();
        if harmonics == d.harmonics {
            return d;
        }
        let s = (3 * harmonics).div_ceil(2) * 2;
        HarmonicSettings {
            harmonics,
            time_samples: s.max(64),
            ..d
        }
    }

    pub fn validate(&self) -> Result<(), ModelError> {
        if self.harmonics == 0 {
            return Err(ModelError::InvalidParameter {
                name: "harmonics",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        if self.time_samples < 2 * self.harmonics + 1 || !self.time_samples.is_multiple_of(2) {
            return Err(ModelError::InvalidParameter {
                name: "time_samples",
                value: self.time_samples as f64,
                reason: "must be even and at least 2 H + 1",
            });
        }
        if self.radau_steps == 0 || self.peak_samples < 3 {
            return Err(ModelError::InvalidParameter {
                name: "radau_steps/peak_samples",
                value: self.radau_steps.min(self.peak_samples) as f64,
                reason: "need at least one stability step and three peak samples",
            });
        }
        Ok(())
    }
}

/// The residual, its Jacobian and the orbit's linearisation at one coefficient vector.
#[derive(Debug, Clone)]
pub struct Linearized {
    /// Fourier coefficients of r, ordered like the unknowns.
    pub residual: Vec<f64>,
    /// [∂R/∂c, ∂R/∂λ], nP × (nP + 1).
    pub jext: DMatrix<f64>,
    /// First-order Jacobian A(θ_j) in phase time at every sample, 2n × 2n row-major.
    pub first_order: Vec<Vec<f64>>,
    /// False when M(q) was singular at some phase.
    pub regular: bool,
}

/// The discretisation: basis functions at the phase samples, and work buffers.
pub struct HarmonicBalance<'a, M: BeamModel> {
    model: &'a M,
    settings: HarmonicSettings,
    n: usize,
    p: usize,
    /// φ_m(θ_j), φ'_m(θ_j), φ''_m(θ_j), row j of length P.
    phi: Vec<f64>,
    dphi: Vec<f64>,
    ddphi: Vec<f64>,
    /// Projection weights: R_m = w_m Σ_j r(θ_j) φ_m(θ_j) are Fourier coefficients of r.
    weight: Vec<f64>,
    /// Φ_wᵀ: P × S, (m, j) = w_m φ_m(θ_j).
    projection: DMatrix<f64>,
    /// Trigonometric interpolation from the S samples to the three Radau nodes of every
    /// step of the monodromy integration, 3K × S.
    radau_interpolation: DMatrix<f64>,
    thetas: Vec<f64>,
    ws: M::Workspace<f64>,
    mass: Vec<f64>,
    force: Vec<f64>,
    /// Model evaluations so far (value-only and dual alike).
    pub evaluations: usize,
}

/// Weights L_j(θ) of the trigonometric interpolant through S equally spaced samples
/// (the Nyquist term split evenly), at the nodes (fractions of a step) of each of K equal
/// steps: row k·nodes + i is phase (k + nodes[i]) 2π/K.
fn interpolation(s: usize, steps: usize, nodes: &[f64]) -> DMatrix<f64> {
    let h = 2.0 * PI / steps as f64;
    let half = s / 2;
    let per = nodes.len();
    // 1 + 2 Σ_{q<S/2} cos qd + cos (S/2)d = sin(S d/2) cot(d/2), the cardinal function
    DMatrix::from_fn(per * steps, s, |row, j| {
        let theta = ((row / per) as f64 + nodes[row % per]) * h;
        let d = theta - 2.0 * PI * j as f64 / s as f64;
        let half_d = 0.5 * d;
        if half_d.sin().abs() < 1e-12 {
            return 1.0;
        }
        (half as f64 * d).sin() / half_d.tan() / s as f64
    })
}

/// Radau IIA, three stages: order 5, L-stable, so the stiff high modes' multipliers go to
/// zero as they should instead of being mapped near the unit circle.
const RADAU_C: [f64; 3] = [0.155_051_025_721_682_2, 0.644_948_974_278_317_8, 1.0];

fn radau_a() -> [[f64; 3]; 3] {
    let r6 = 6f64.sqrt();
    [
        [
            (88.0 - 7.0 * r6) / 360.0,
            (296.0 - 169.0 * r6) / 1800.0,
            (-2.0 + 3.0 * r6) / 225.0,
        ],
        [
            (296.0 + 169.0 * r6) / 1800.0,
            (88.0 + 7.0 * r6) / 360.0,
            (-2.0 - 3.0 * r6) / 225.0,
        ],
        [(16.0 - r6) / 36.0, (16.0 + r6) / 36.0, 1.0 / 9.0],
    ]
}

fn basis_row(p: usize, theta: f64, phi: &mut [f64], dphi: &mut [f64], ddphi: &mut [f64]) {
    phi[0] = 1.0;
    dphi[0] = 0.0;
    ddphi[0] = 0.0;
    for h in 1..=(p - 1) / 2 {
        let hf = h as f64;
        let (s, c) = (hf * theta).sin_cos();
        phi[2 * h - 1] = c;
        phi[2 * h] = s;
        dphi[2 * h - 1] = -hf * s;
        dphi[2 * h] = hf * c;
        ddphi[2 * h - 1] = -hf * hf * c;
        ddphi[2 * h] = -hf * hf * s;
    }
}

impl<'a, M: BeamModel> HarmonicBalance<'a, M> {
    pub fn new(model: &'a M, settings: HarmonicSettings) -> Result<Self, ModelError> {
        settings.validate()?;
        let n = model.n_modes();
        let p = 2 * settings.harmonics + 1;
        let s = settings.time_samples;
        let thetas = phases(s);
        let mut phi = vec![0.0; s * p];
        let mut dphi = vec![0.0; s * p];
        let mut ddphi = vec![0.0; s * p];
        for (j, &th) in thetas.iter().enumerate() {
            let r = j * p..(j + 1) * p;
            basis_row(
                p,
                th,
                &mut phi[r.clone()],
                &mut dphi[r.clone()],
                &mut ddphi[r],
            );
        }
        let mut weight = vec![2.0 / s as f64; p];
        weight[0] = 1.0 / s as f64;
        let projection = DMatrix::from_fn(p, s, |m, j| weight[m] * phi[j * p + m]);
        let radau_interpolation = interpolation(s, settings.radau_steps, &RADAU_C);
        Ok(HarmonicBalance {
            model,
            settings,
            n,
            p,
            phi,
            dphi,
            ddphi,
            weight,
            projection,
            radau_interpolation,
            thetas,
            ws: model.workspace(),
            mass: vec![0.0; n * n],
            force: vec![0.0; n],
            evaluations: 0,
        })
    }

    pub fn settings(&self) -> &HarmonicSettings {
        &self.settings
    }

    /// Number of unknowns nP.
    pub fn unknowns(&self) -> usize {
        self.n * self.p
    }

    /// q, dq/dθ, d²q/dθ² of mode l at sample j.
    fn synth(&self, c: &[f64], j: usize, l: usize) -> (f64, f64, f64) {
        let row = j * self.p..(j + 1) * self.p;
        let cl = &c[l * self.p..(l + 1) * self.p];
        let mut v = (0.0, 0.0, 0.0);
        for ((&a, (&f, &df)), &ddf) in cl
            .iter()
            .zip(self.phi[row.clone()].iter().zip(&self.dphi[row.clone()]))
            .zip(&self.ddphi[row])
        {
            v.0 += a * f;
            v.1 += a * df;
            v.2 += a * ddf;
        }
        v
    }

    /// The state x = (q, q̇) at an arbitrary phase θ, for frequency Ω.
    pub fn state_at(&self, c: &[f64], omega: f64, theta: f64) -> Vec<f64> {
        let (n, p) = (self.n, self.p);
        let (mut phi, mut dphi, mut ddphi) = (vec![0.0; p], vec![0.0; p], vec![0.0; p]);
        basis_row(p, theta, &mut phi, &mut dphi, &mut ddphi);
        let mut x = vec![0.0; 2 * n];
        for l in 0..n {
            let cl = &c[l * p..(l + 1) * p];
            x[l] = cl.iter().zip(&phi).map(|(a, b)| a * b).sum();
            x[n + l] = omega * cl.iter().zip(&dphi).map(|(a, b)| a * b).sum::<f64>();
        }
        x
    }

    /// Coefficients of the series through states sampled at equally spaced phases (as a
    /// shooting orbit delivers them): the discrete Fourier projection of each q_l.
    pub fn from_states(&self, states: &[Vec<f64>]) -> Vec<f64> {
        let (n, p) = (self.n, self.p);
        let ns = states.len();
        let mut c = vec![0.0; n * p];
        let (mut phi, mut dphi, mut ddphi) = (vec![0.0; p], vec![0.0; p], vec![0.0; p]);
        for (i, th) in phases(ns).into_iter().enumerate() {
            basis_row(p, th, &mut phi, &mut dphi, &mut ddphi);
            for l in 0..n {
                for m in 0..p {
                    let w = if m == 0 { 1.0 } else { 2.0 } / ns as f64;
                    c[l * p + m] += w * states[i][l] * phi[m];
                }
            }
        }
        c
    }

    /// Coefficients whose series passes through nothing but a constant: the straight beam.
    pub fn zero(&self) -> Vec<f64> {
        vec![0.0; self.unknowns()]
    }

    /// The residual's Fourier coefficients, value only.
    pub fn residual(&mut self, c: &[f64], exc: &Excitation) -> Result<Vec<f64>, ModelError> {
        let (n, p) = (self.n, self.p);
        let om = exc.omega;
        let mut out = vec![0.0; n * p];
        let (mut q, mut qd, mut qdd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        for j in 0..self.thetas.len() {
            for l in 0..n {
                let (a, b, cc) = self.synth(c, j, l);
                q[l] = a;
                qd[l] = om * b;
                qdd[l] = om * om * cc;
            }
            let load = Load::at_phase(exc, self.thetas[j]);
            self.model.mass_and_force(
                &q,
                &qd,
                &load,
                &mut self.ws,
                &mut self.mass,
                &mut self.force,
            );
            self.evaluations += 1;
            let row = &self.phi[j * p..(j + 1) * p];
            for k in 0..n {
                let mut r = -self.force[k];
                for l in 0..n {
                    r += self.mass[k * n + l] * qdd[l];
                }
                if !r.is_finite() {
                    return Err(ModelError::SingularMassMatrix);
                }
                let ok = &mut out[k * p..(k + 1) * p];
                for m in 0..p {
                    ok[m] += r * row[m];
                }
            }
        }
        for k in 0..n {
            for m in 0..p {
                out[k * p + m] *= self.weight[m];
            }
        }
        Ok(out)
    }

    /// Residual, extended Jacobian and first-order Jacobians along the orbit.
    pub fn linearize(
        &mut self,
        c: &[f64],
        exc: &Excitation,
        parameter: Parameter,
    ) -> Result<Linearized, ModelError> {
        dispatch_width!(self.n, linearize_dual, self, c, exc, parameter)
    }

    /// Monodromy matrix of the variational equations Φ' = A(θ)Φ along the orbit whose
    /// linearisation is given, by Radau IIA collocation: A at the stage nodes comes from
    /// the trigonometric interpolant of its samples (one product with precomputed
    /// cardinal functions), and each step is one 3·2n linear solve.
    pub fn monodromy(&self, lin: &Linearized) -> DMatrix<f64> {
        let n = self.n;
        let m = 2 * n;
        let s = self.thetas.len();
        let lower = DMatrix::from_fn(s, n * m, |j, e| lin.first_order[j][n * m + e]);
        let at_nodes = &self.radau_interpolation * lower;
        let upper = lin.first_order[0][n];
        let steps = self.settings.radau_steps;
        let h = 2.0 * PI / steps as f64;
        let a = radau_a();
        let mut phi = DMatrix::<f64>::identity(m, m);
        let mut sys = DMatrix::<f64>::zeros(3 * m, 3 * m);
        let mut rhs = DMatrix::<f64>::zeros(3 * m, m);
        let mut stage = vec![DMatrix::<f64>::zeros(m, m); 3];
        for k in 0..steps {
            for (i, st) in stage.iter_mut().enumerate() {
                st.fill(0.0);
                for r in 0..n {
                    st[(r, n + r)] = upper;
                }
                let row = 3 * k + i;
                for e in 0..n * m {
                    st[(n + e / m, e % m)] = at_nodes[(row, e)];
                }
            }
            // (I − h a_ij A_i) K_j = A_i Φ, stages stacked
            for i in 0..3 {
                for j in 0..3 {
                    let mut block = sys.view_mut((i * m, j * m), (m, m));
                    block.copy_from(&(&stage[i] * (-h * a[i][j])));
                    if i == j {
                        for d in 0..m {
                            block[(d, d)] += 1.0;
                        }
                    }
                }
                rhs.view_mut((i * m, 0), (m, m))
                    .copy_from(&(&stage[i] * &phi));
            }
            let Some(kk) = sys.clone().lu().solve(&rhs) else {
                return DMatrix::from_element(m, m, f64::NAN);
            };
            for j in 0..3 {
                phi += kk.view((j * m, 0), (m, m)) * (h * a[2][j]);
            }
        }
        phi
    }

    /// Tip history at `samples` equally spaced phases, and the states there.
    pub fn tip_samples(&self, c: &[f64], omega: f64, samples: usize) -> (Vec<Vec<f64>>, Vec<Tip>) {
        let states: Vec<Vec<f64>> = phases(samples)
            .iter()
            .map(|&th| self.state_at(c, omega, th))
            .collect();
        let tip = tip_history(self.model, &states);
        (states, tip)
    }
}

fn linearize_dual<const D: usize, M: BeamModel>(
    hb: &mut HarmonicBalance<'_, M>,
    c: &[f64],
    exc: &Excitation,
    parameter: Parameter,
) -> Result<Linearized, ModelError> {
    let (n, p) = (hb.n, hb.p);
    let s = hb.thetas.len();
    let m = 2 * n;
    debug_assert_eq!(D, m + 1);
    let om = exc.omega;
    let DualBuffers {
        mut ws,
        mut q,
        mut qd,
        mut mass,
        mut force,
    } = DualBuffers::<D, M>::new(hb.model);
    let mut first_order = Vec::with_capacity(s);
    let mut regular = true;
    // per sample j: ∂r_k/∂q_l, ∂r_k/∂q̇_l, M_kl, r_k and ∂r_k/∂λ
    let mut a_q = vec![0.0; s * n * n];
    let mut a_qd = vec![0.0; s * n * n];
    let mut m_val = vec![0.0; s * n * n];
    let mut r_val = DMatrix::<f64>::zeros(s, 2 * n);
    let mut qdd = vec![0.0; n];
    let mut dq = vec![0.0; n];
    for j in 0..s {
        for l in 0..n {
            let (a, b, cc) = hb.synth(c, j, l);
            q[l] = Dual::constant(a);
            q[l].d[l] = 1.0;
            qd[l] = Dual::constant(om * b);
            qd[l].d[n + l] = 1.0;
            qdd[l] = om * om * cc;
            dq[l] = b;
        }
        let load = dual_load::<D>(exc, parameter, hb.thetas[j]);
        hb.model
            .mass_and_force(&q, &qd, &load, &mut ws, &mut mass, &mut force);
        hb.evaluations += 1;
        let at = j * n * n;
        for k in 0..n {
            let mut r = -force[k];
            for l in 0..n {
                r += mass[k * n + l] * qdd[l];
                m_val[at + k * n + l] = mass[k * n + l].v;
            }
            if !r.v.is_finite() {
                return Err(ModelError::SingularMassMatrix);
            }
            for l in 0..n {
                a_q[at + k * n + l] = r.d[l];
                a_qd[at + k * n + l] = r.d[n + l];
            }
            r_val[(j, k)] = r.v;
            // for Ω, r.d[m] holds only the clamp velocity's share; q̇ = Ω dq/dθ and
            // q̈ = Ω² d²q/dθ² carry the rest
            r_val[(j, n + k)] = match parameter {
                Parameter::Omega => {
                    r.d[m]
                        + (0..n)
                            .map(|l| {
                                a_qd[at + k * n + l] * dq[l]
                                    + 2.0 * m_val[at + k * n + l] * qdd[l] / om
                            })
                            .sum::<f64>()
                }
                _ => r.d[m],
            };
        }
        // first-order Jacobian: q̈ = M⁻¹ f, and on r = 0, ∂q̈/∂x = −M⁻¹ ∂r/∂x
        let mut a1 = vec![0.0; m * m];
        for r in 0..n {
            a1[r * m + n + r] = 1.0 / om;
        }
        // one factorisation of M for all 2n right-hand sides
        let rhs = DMatrix::from_fn(n, m, |k, col| {
            -if col < n {
                a_q[at + k * n + col]
            } else {
                a_qd[at + k * n + col - n]
            }
        });
        match DMatrix::from_row_slice(n, n, &m_val[at..at + n * n])
            .lu()
            .solve(&rhs)
        {
            Some(x) => {
                for r in 0..n {
                    for col in 0..m {
                        a1[(n + r) * m + col] = x[(r, col)] / om;
                    }
                }
            }
            None => regular = false,
        }
        first_order.push(a1);
    }
    // Galerkin projection as matrix products: rows of mode k are Φ_wᵀ G_k with
    // G_k[j, (l, p)] = ∂r_k/∂q_l φ_p + Ω ∂r_k/∂q̇_l φ'_p + Ω² M_kl φ''_p at θ_j
    let mut jext = DMatrix::<f64>::zeros(n * p, n * p + 1);
    let mut gk = DMatrix::<f64>::zeros(s, n * p);
    for k in 0..n {
        for l in 0..n {
            for pp in 0..p {
                let col = l * p + pp;
                for j in 0..s {
                    let at = j * n * n + k * n + l;
                    let b = j * p + pp;
                    gk[(j, col)] = a_q[at] * hb.phi[b]
                        + om * a_qd[at] * hb.dphi[b]
                        + om * om * m_val[at] * hb.ddphi[b];
                }
            }
        }
        jext.view_mut((k * p, 0), (p, n * p))
            .gemm(1.0, &hb.projection, &gk, 0.0);
    }
    let rproj = &hb.projection * &r_val;
    let mut residual = vec![0.0; n * p];
    for k in 0..n {
        for mm in 0..p {
            residual[k * p + mm] = rproj[(mm, k)];
            jext[(k * p + mm, n * p)] = rproj[(mm, n + k)];
        }
    }
    Ok(Linearized {
        residual,
        jext,
        first_order,
        regular,
    })
}

/// A converged harmonic-balance orbit.
#[derive(Debug, Clone)]
pub struct HarmonicOrbit {
    pub excitation: Excitation,
    pub coefficients: Vec<f64>,
    /// The state at θ = 0, for handing over to shooting.
    pub x0: Vec<f64>,
    pub residual: f64,
    pub iterations: usize,
    pub monodromy: DMatrix<f64>,
    pub multipliers: Vec<Complex<f64>>,
    pub tip: Vec<Tip>,
    pub peaks: Peaks,
}

impl HarmonicOrbit {
    /// The orbit in the form shooting delivers it: states and tip values at
    /// `peak_samples` phases, the residual as its closure.
    pub fn into_periodic<M: BeamModel>(self, hb: &HarmonicBalance<'_, M>) -> PeriodicOrbit {
        let (samples, _) = hb.tip_samples(
            &self.coefficients,
            self.excitation.omega,
            hb.settings.peak_samples,
        );
        PeriodicOrbit {
            excitation: self.excitation,
            x0: self.x0,
            closure: self.residual,
            iterations: self.iterations,
            monodromy: self.monodromy,
            multipliers: self.multipliers,
            samples,
            tip: self.tip,
            peaks: self.peaks,
            coefficients: Some(self.coefficients),
        }
    }

    pub fn max_floquet_modulus(&self) -> f64 {
        self.multipliers.first().map(|m| m.norm()).unwrap_or(0.0)
    }
    pub fn stable(&self) -> bool {
        self.max_floquet_modulus() < 1.0
    }
}

/// Newton's method on the balance at fixed excitation, from `guess` (coefficients) or the
/// straight beam.
pub fn harmonic_orbit<M: BeamModel>(
    hb: &mut HarmonicBalance<'_, M>,
    exc: &Excitation,
    guess: Option<&[f64]>,
) -> Result<HarmonicOrbit, ModelError> {
    exc.validate()?;
    let np = hb.unknowns();
    let mut c = guess.map(|g| g.to_vec()).unwrap_or_else(|| hb.zero());
    let mut last = f64::INFINITY;
    let max_it = hb.settings.max_iterations;
    for it in 0..=max_it {
        let lin = hb.linearize(&c, exc, Parameter::Omega)?;
        let r = inf_norm(&lin.residual);
        last = r;
        if !r.is_finite() {
            break;
        }
        if r < hb.settings.residual_tol {
            return Ok(finish(hb, exc, c, &lin, r, it));
        }
        if it == max_it {
            break;
        }
        // damp huge steps: near resonance the first linear step can overshoot wildly
        let jac = lin.jext.columns(0, np).into_owned();
        if !damped_newton_step(jac, &lin.residual, &mut c, 0.5) {
            break;
        }
    }
    Err(ModelError::NewtonDiverged {
        omega: exc.omega,
        residual: last,
        iterations: max_it,
    })
}

pub(crate) fn finish<M: BeamModel>(
    hb: &HarmonicBalance<'_, M>,
    exc: &Excitation,
    c: Vec<f64>,
    lin: &Linearized,
    residual: f64,
    iterations: usize,
) -> HarmonicOrbit {
    let monodromy = hb.monodromy(lin);
    let multipliers = floquet_multipliers(&monodromy);
    let (_, tip) = hb.tip_samples(&c, exc.omega, hb.settings.peak_samples);
    HarmonicOrbit {
        excitation: *exc,
        x0: hb.state_at(&c, exc.omega, 0.0),
        coefficients: c,
        residual,
        iterations,
        monodromy,
        multipliers,
        peaks: peaks_of(&tip),
        tip,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::BeamGroups;
    use crate::quadrature::QuadratureOrder;
    use crate::system::ExactModel;

    /// A rich coefficient vector: every mode, every harmonic, amplitudes of an orbit
    /// past 90° at the tip.
    fn rich(hb: &HarmonicBalance<'_, ExactModel>) -> Vec<f64> {
        (0..hb.unknowns())
            .map(|i| {
                let (l, m) = (i / hb.p, i % hb.p);
                let h = m.div_ceil(2) as f64;
                1.2 * (0.7f64).powi(l as i32) * (-(0.4 * h)).exp() * (1.0 + 0.3 * (i as f64).sin())
            })
            .collect()
    }

    #[test]
    fn the_balance_jacobian_matches_finite_differences_in_every_column() {
        let model = ExactModel::new(BeamGroups::reference(), 3, QuadratureOrder::for_modes(3));
        let set = HarmonicSettings {
            harmonics: 4,
            time_samples: 32,
            ..Default::default()
        };
        let mut hb = HarmonicBalance::new(&model, set).unwrap();
        let c = rich(&hb);
        // in vacuo, and in air with the reference strip's drag group (|v|v is only C¹,
        // which is all a Newton step needs)
        let cases = [(0.0, Parameter::Omega), (0.123, Parameter::Omega)]
            .into_iter()
            .chain([Parameter::AZ, Parameter::EtaD, Parameter::Drag].map(|p| (0.123, p)));
        for (drag, parameter) in cases {
            let exc = Excitation {
                a_z: 0.3,
                eta_d: 0.0037,
                omega: 3.5,
                drag,
            };
            let lin = hb.linearize(&c, &exc, parameter).unwrap();
            let r0 = hb.residual(&c, &exc).unwrap();
            for (a, b) in r0.iter().zip(&lin.residual) {
                assert!((a - b).abs() < 1e-12, "residuals differ: {a} vs {b}");
            }
            let np = hb.unknowns();
            let mut worst: f64 = 0.0;
            let scale = inf_norm(lin.jext.as_slice());
            for col in 0..=np {
                let step = 1e-6;
                let fd: Vec<f64> = {
                    let mut shifted = |sign: f64| {
                        let mut cc = c.clone();
                        let mut e = exc;
                        if col < np {
                            cc[col] += sign * step;
                        } else {
                            let v = parameter.get(&e);
                            parameter.set(&mut e, v + sign * step);
                        }
                        hb.residual(&cc, &e).unwrap()
                    };
                    let (p, m) = (shifted(1.0), shifted(-1.0));
                    p.iter()
                        .zip(&m)
                        .map(|(a, b)| (a - b) / (2.0 * step))
                        .collect()
                };
                for row in 0..np {
                    worst = worst.max((fd[row] - lin.jext[(row, col)]).abs());
                }
            }
            assert!(
                worst < 1e-6 * scale,
                "{parameter:?}, drag {drag}: Jacobian off finite differences by {worst:.3e} \
                 (scale {scale:.3e})"
            );
        }
    }

    #[test]
    fn the_interpolation_weights_reproduce_every_harmonic_the_samples_carry() {
        let s = 16;
        let w = interpolation(s, 5, &RADAU_C);
        for k in 0..s / 2 {
            let f = |t: f64| (k as f64 * t).cos() + 0.5 * (k as f64 * t).sin();
            for row in 0..w.nrows() {
                let theta = ((row / 3) as f64 + RADAU_C[row % 3]) * 2.0 * PI / 5.0;
                let got: f64 = (0..s)
                    .map(|j| w[(row, j)] * f(2.0 * PI * j as f64 / s as f64))
                    .sum();
                assert!(
                    (got - f(theta)).abs() < 1e-12,
                    "harmonic {k}: {got} vs {}",
                    f(theta)
                );
            }
        }
    }

    #[test]
    fn the_monodromy_of_a_constant_linearisation_is_its_exponential() {
        // On the straight beam at rest the linearisation is constant in phase, so the
        // monodromy matrix is exp(2π A); Radau's rational approximation of it must agree
        // on the slow modes and damp the stiff ones as strongly.
        let model = ExactModel::new(BeamGroups::reference(), 4, QuadratureOrder::for_modes(4));
        let mut hb = HarmonicBalance::new(&model, HarmonicSettings::default()).unwrap();
        let exc = Excitation {
            a_z: 0.0,
            eta_d: 0.0037,
            omega: 3.5,
            drag: 0.0,
        };
        let lin = hb.linearize(&hb.zero(), &exc, Parameter::Omega).unwrap();
        let a = DMatrix::from_row_slice(8, 8, &lin.first_order[0]);
        let expected = floquet_multipliers(&(a * (2.0 * PI)).exp());
        let got = floquet_multipliers(&hb.monodromy(&lin));
        // the multipliers that decide stability (near the unit circle) to 1e-7; the
        // strongly damped ones only need to stay strongly damped
        for (e, g) in expected.iter().zip(&got) {
            if e.norm() > 0.5 {
                assert!((e - g).norm() < 1e-7, "{e} vs {g}");
            } else {
                assert!(g.norm() < 0.5, "{e} vs {g}");
            }
        }
        assert!(
            expected[0].norm() > 0.9,
            "the first mode is barely damped over one period"
        );
        assert!(
            expected[1].norm() > 0.5,
            "two multipliers are checked closely"
        );
    }
}
