//! The Galerkin-discretised cantilever models behind one interface.
//!
//! Each model turns generalised coordinates q, velocities q̇ = dq/dτ, the dimensionless
//! base acceleration z̈_b(τ) = −a_z sin(Ωτ) and the damping η_d into a mass matrix M(q) and
//! a force f(q, q̇) with M q̈ = f. Everything downstream (time integration, shooting,
//! continuation, linear analysis) is written once against [`BeamModel`].
//!
//! * [`ExactModel`]: the paper's Eq. (12)–(14), ψ = Σ Ξ_k q_k, every trigonometric term kept
//!   exact. It is written in virtual-work form: with S_k(ς) = ∫₀^ς sinψ Ξ_k and
//!   C_k(ς) = ∫₀^ς cosψ Ξ_k (the derivatives of the axial and transverse positions with
//!   respect to q_k) the mass matrix is M = χ∫ΞΞᵀ + ∫(S Sᵀ + C Cᵀ), symmetric; the
//!   paper's nested ∫_ς^1∫_0^{ς*} become these cumulative integrals by one integration by
//!   parts (a test checks the two forms agree to rounding).
//! * [`ThirdOrderModel`]: Eq. (15) in w_d = Σ Φ_k p_k, in weak form. Its gravity terms are
//!   derived from the same potential as the exact model (γ∫(1−ς)√(1−w'²) for an upright
//!   beam); Eq. (15) as printed carries them with the opposite sign, which would make the
//!   upright beam's weight stiffen it and break agreement with the exact model's linear limit.

use crate::basis::{modes, CantileverMode};
use crate::params::{BeamGroups, Orientation};
use crate::quadrature::{Quadrature, QuadratureOrder};
use crate::scalar::Scalar;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ModelKind {
    Exact,
    ThirdOrder,
}

impl std::fmt::Display for ModelKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ModelKind::Exact => "exact",
            ModelKind::ThirdOrder => "third-order",
        })
    }
}

/// Tip state of the beam relative to the clamp, dimensionless (divided by L), rotation in rad.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Tip {
    pub w_d: f64,
    pub u_d: f64,
    pub rotation_rad: f64,
}

/// What drives and damps the beam at one instant, dimensionless: the clamp's acceleration
/// z̈_b and velocity ż_b in the lab (transverse to the beam at rest), the Kelvin–Voigt
/// damping η_d and the quadratic drag group D.
///
/// Drag acts on the velocity relative to still air, so it needs the clamp's velocity as
/// well as its acceleration: per unit length it is −D |v_n| v_n along the normal, with
/// D = ρ_air C_d b L / (2 m) = ρ_air C_d L / (2 ρ h) (the dimensional force
/// ½ ρ_air C_d b |V_n| V_n divided by m L/T², the scale of every force per length here).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Load<S> {
    pub base_acceleration: S,
    pub base_velocity: S,
    pub eta_d: S,
    pub drag: S,
}

impl Load<f64> {
    /// The load of an excitation at phase θ = Ωτ: z̈_b = −a_z sin θ, ż_b = (a_z/Ω) cos θ
    /// (the clamp oscillates about rest; it does not drift).
    pub fn at_phase(exc: &crate::params::Excitation, theta: f64) -> Self {
        let (s, c) = theta.sin_cos();
        Load {
            base_acceleration: -exc.a_z * s,
            base_velocity: exc.a_z * c / exc.omega,
            eta_d: exc.eta_d,
            drag: exc.drag,
        }
    }
}

/// The terms of the power balance at one state, dimensionless (units of E I / (L T)).
///
/// Over a period of a periodic orbit, `base_input` = `material` + `drag`: what the clamp
/// delivers is what Kelvin–Voigt damping and the air take.
/// * `base_input`: the clamp's power less a total time derivative, −z̈_b ∫ ẇ dς − ż_b F_z,
///   with F_z the drag's resultant along the base motion;
/// * `material`: the Kelvin–Voigt dissipation η_d ∫ κ̇² dς (≥ 0);
/// * `drag`: the air's, D ∫ |v_n|³ dς (≥ 0).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Power {
    pub base_input: f64,
    pub material: f64,
    pub drag: f64,
}

/// |v| v, the drag law, with its derivative 2|v| carried by dual numbers.
#[inline]
fn signed_square<S: Scalar>(v: S) -> S {
    if v.re() < 0.0 {
        -(v * v)
    } else {
        v * v
    }
}

/// Linearisation about the straight beam: M0 q̈ + (K_el − σγ G) q = 0.
#[derive(Debug, Clone)]
pub struct LinearParts {
    pub mass: Vec<f64>,
    pub elastic: Vec<f64>,
    pub gravity: Vec<f64>,
}

pub trait BeamModel: Send + Sync {
    type Workspace<S: Scalar>: Send;

    fn kind(&self) -> ModelKind;
    fn n_modes(&self) -> usize;
    fn groups(&self) -> &BeamGroups;
    fn quadrature_order(&self) -> QuadratureOrder;
    fn workspace<S: Scalar>(&self) -> Self::Workspace<S>;

    /// Fills `mass` (row-major n×n) and `force` so that mass · q̈ = force.
    fn mass_and_force<S: Scalar>(
        &self,
        q: &[S],
        qd: &[S],
        load: &Load<S>,
        ws: &mut Self::Workspace<S>,
        mass: &mut [S],
        force: &mut [S],
    );

    /// The power balance's terms at one state (see [`Power`]), computed from the
    /// kinematics directly rather than through the generalised forces, so that a
    /// periodic orbit of [`BeamModel::mass_and_force`] checks them.
    fn power(&self, q: &[f64], qd: &[f64], load: &Load<f64>) -> Power;

    fn tip(&self, q: &[f64]) -> Tip;

    /// (w_d, u_d) at `stations` equally spaced arc-length stations, clamp included.
    fn shape(&self, q: &[f64], stations: usize) -> Vec<[f64; 2]>;

    /// Tangent angle ψ (rad) at arc length ς.
    fn rotation_at(&self, q: &[f64], s: f64) -> f64;

    fn linear_parts(&self) -> LinearParts;

    /// Largest linear natural frequency Ω_N (with gravity), for the integrator's stability limit.
    fn highest_frequency(&self) -> f64;
}

/// Largest phase step θ = Ωτ that keeps Dormand–Prince stable on the stiffest mode. Its
/// eigenvalues solve λ² + η_d Ω_N² λ + Ω_N² = 0: modulus Ω_N while underdamped, about
/// η_d Ω_N² once overdamped. 2.5 stays inside the method's stability region on every ray
/// of the left half-plane (its boundary is near 3.3 on the real axis).
pub fn stable_phase_step<M: BeamModel>(model: &M, omega: f64, eta_d: f64) -> f64 {
    let w = model.highest_frequency();
    2.5 * omega / w.max(eta_d * w * w)
}

/// The dense rule for constant matrices (stiffness, Gram, linear parts, ∫Φ), independent
/// of the rule the dynamic equations use.
fn constants_rule() -> Quadrature {
    Quadrature::new(QuadratureOrder {
        panels: 16,
        points_per_panel: 12,
    })
}

/// Gauss points for the shape integrals: 8 per station interval.
fn shape_points(stations: usize) -> Vec<(f64, f64, usize)> {
    let (gx, gw) = crate::quadrature::gauss_legendre(8);
    let mut pts = Vec::new();
    let h = 1.0 / (stations - 1) as f64;
    for seg in 0..stations - 1 {
        for i in 0..8 {
            pts.push((h * (seg as f64 + 0.5 * (gx[i] + 1.0)), 0.5 * h * gw[i], seg));
        }
    }
    pts
}

// ---------------------------------------------------------------------------------------
// Exact model
// ---------------------------------------------------------------------------------------

#[derive(Debug, Clone)]
pub struct ExactModel {
    groups: BeamGroups,
    n: usize,
    modes: Vec<CantileverMode>,
    quad: Quadrature,
    /// Ξ_k at the nodes, `xi[k * q + i]`.
    xi: Vec<f64>,
    /// (1 − ς_i) w_i: the gravity weight.
    gravity_weight: Vec<f64>,
    /// K_jk = ∫ Ξ_j' Ξ_k'.
    stiffness: Vec<f64>,
    /// E_jk = ∫ Ξ_j Ξ_k.
    gram: Vec<f64>,
    gravity_sign: f64,
    highest_frequency: f64,
}

pub struct ExactWorkspace<S> {
    psi: Vec<S>,
    psid: Vec<S>,
    sin: Vec<S>,
    cos: Vec<S>,
    tmp: Vec<S>,
    s_k: Vec<S>,
    c_k: Vec<S>,
    acc_cos: Vec<S>,
    acc_sin: Vec<S>,
    /// |v_n| v_n times the quadrature weight at each node (drag only).
    drag_load: Vec<S>,
}

impl ExactModel {
    pub fn new(groups: BeamGroups, n_modes: usize, order: QuadratureOrder) -> Self {
        let quad = Quadrature::new(order);
        let modes = modes(n_modes);
        let nq = quad.len();
        let mut xi = vec![0.0; n_modes * nq];
        for (k, m) in modes.iter().enumerate() {
            for (i, &x) in quad.nodes.iter().enumerate() {
                xi[k * nq + i] = m.xi_derivative(0, x);
            }
        }
        let gravity_weight = quad
            .nodes
            .iter()
            .zip(&quad.weights)
            .map(|(&x, &w)| (1.0 - x) * w)
            .collect();
        let fine = constants_rule();
        let mut stiffness = vec![0.0; n_modes * n_modes];
        let mut gram = vec![0.0; n_modes * n_modes];
        for j in 0..n_modes {
            for k in 0..n_modes {
                let mut ks = 0.0;
                let mut g = 0.0;
                for (&x, &w) in fine.nodes.iter().zip(&fine.weights) {
                    ks += w * modes[j].xi_derivative(1, x) * modes[k].xi_derivative(1, x);
                    g += w * modes[j].xi_derivative(0, x) * modes[k].xi_derivative(0, x);
                }
                stiffness[j * n_modes + k] = ks;
                gram[j * n_modes + k] = g;
            }
        }
        let mut model = ExactModel {
            gravity_sign: groups.orientation.gravity_sign(),
            groups,
            n: n_modes,
            modes,
            quad,
            xi,
            gravity_weight,
            stiffness,
            gram,
            highest_frequency: 0.0,
        };
        model.highest_frequency = highest_linear_frequency(&model);
        model
    }

    fn psi_at(&self, q: &[f64], x: f64) -> f64 {
        self.modes
            .iter()
            .zip(q)
            .map(|(m, &qk)| m.xi_derivative(0, x) * qk)
            .sum()
    }

    /// |v_n| v_n w_i at every node, from the cumulative integrals S_k and C_k already in
    /// the workspace: the lab-frame velocity is (ż_b + Σ C_k q̇_k, −Σ S_k q̇_k) in
    /// (transverse, axial) and the normal n = (cos ψ, −sin ψ).
    fn drag_loads<S: Scalar>(&self, qd: &[S], load: &Load<S>, ws: &mut ExactWorkspace<S>) {
        let nq = self.quad.len();
        for i in 0..nq {
            let mut transverse = load.base_velocity;
            let mut axial_neg = S::zero();
            for k in 0..self.n {
                transverse += ws.c_k[k * nq + i] * qd[k];
                axial_neg += ws.s_k[k * nq + i] * qd[k];
            }
            let v_n = transverse * ws.cos[i] + axial_neg * ws.sin[i];
            ws.drag_load[i] = signed_square(v_n) * self.quad.weights[i];
        }
    }

    /// The paper's Eq. (14) residual as printed (nested integrals ∫_ς^1 ∫_0^{ς*}), for
    /// checking the virtual-work form. Returns R_j for given q, q̇, q̈.
    pub fn paper_residual(
        &self,
        q: &[f64],
        qd: &[f64],
        qdd: &[f64],
        base_acceleration: f64,
        eta_d: f64,
    ) -> Vec<f64> {
        let n = self.n;
        let nq = self.quad.len();
        let mut out = vec![0.0; n];
        let field =
            |c: &[f64], i: usize| -> f64 { (0..n).map(|k| self.xi[k * nq + i] * c[k]).sum() };
        let psi: Vec<f64> = (0..nq).map(|i| field(q, i)).collect();
        let psid: Vec<f64> = (0..nq).map(|i| field(qd, i)).collect();
        let psidd: Vec<f64> = (0..nq).map(|i| field(qdd, i)).collect();
        let inner_s: Vec<f64> = (0..nq)
            .map(|i| psidd[i] * psi[i].sin() + psid[i] * psid[i] * psi[i].cos())
            .collect();
        let inner_c: Vec<f64> = (0..nq)
            .map(|i| psidd[i] * psi[i].cos() - psid[i] * psid[i] * psi[i].sin())
            .collect();
        let mut a = vec![0.0; nq];
        let mut b = vec![0.0; nq];
        self.quad.cumulative(&inner_s, &mut a);
        let mut outer_s = vec![0.0; nq];
        self.quad.cumulative_from_end(&a, &mut outer_s);
        self.quad.cumulative(&inner_c, &mut b);
        // the base term enters inside the outer integral: ∫_ς^1 (z̈_b + ∫_0^{ς*} …)
        let shifted: Vec<f64> = b.iter().map(|v| v + base_acceleration).collect();
        let mut outer_c = vec![0.0; nq];
        self.quad.cumulative_from_end(&shifted, &mut outer_c);
        for j in 0..n {
            let mut r = 0.0;
            for k in 0..n {
                r += self.groups.chi * self.gram[j * n + k] * qdd[k];
                r += self.stiffness[j * n + k] * (q[k] + eta_d * qd[k]);
            }
            for i in 0..nq {
                let xj = self.xi[j * nq + i];
                let w = self.quad.weights[i];
                r -= self.gravity_sign
                    * self.groups.gamma
                    * self.gravity_weight[i]
                    * psi[i].sin()
                    * xj;
                r += w * xj * (psi[i].sin() * outer_s[i] + psi[i].cos() * outer_c[i]);
            }
            out[j] = r;
        }
        out
    }
}

impl BeamModel for ExactModel {
    type Workspace<S: Scalar> = ExactWorkspace<S>;

    fn kind(&self) -> ModelKind {
        ModelKind::Exact
    }
    fn n_modes(&self) -> usize {
        self.n
    }
    fn groups(&self) -> &BeamGroups {
        &self.groups
    }
    fn quadrature_order(&self) -> QuadratureOrder {
        self.quad.order
    }

    fn workspace<S: Scalar>(&self) -> ExactWorkspace<S> {
        let nq = self.quad.len();
        let z = S::zero();
        ExactWorkspace {
            psi: vec![z; nq],
            psid: vec![z; nq],
            sin: vec![z; nq],
            cos: vec![z; nq],
            tmp: vec![z; nq],
            s_k: vec![z; nq * self.n],
            c_k: vec![z; nq * self.n],
            acc_cos: vec![z; nq],
            acc_sin: vec![z; nq],
            drag_load: vec![z; nq],
        }
    }

    fn mass_and_force<S: Scalar>(
        &self,
        q: &[S],
        qd: &[S],
        load: &Load<S>,
        ws: &mut ExactWorkspace<S>,
        mass: &mut [S],
        force: &mut [S],
    ) {
        let eta_d = load.eta_d;
        let n = self.n;
        let nq = self.quad.len();
        let w = &self.quad.weights;
        for i in 0..nq {
            let mut p = S::zero();
            let mut pd = S::zero();
            for k in 0..n {
                let x = self.xi[k * nq + i];
                p += q[k] * x;
                pd += qd[k] * x;
            }
            ws.psi[i] = p;
            ws.psid[i] = pd;
            let (s, c) = p.sin_cos();
            ws.sin[i] = s;
            ws.cos[i] = c;
        }
        for k in 0..n {
            let xk = &self.xi[k * nq..(k + 1) * nq];
            for i in 0..nq {
                ws.tmp[i] = ws.sin[i] * xk[i];
            }
            self.quad
                .cumulative(&ws.tmp, &mut ws.s_k[k * nq..(k + 1) * nq]);
            for i in 0..nq {
                ws.tmp[i] = ws.cos[i] * xk[i];
            }
            self.quad
                .cumulative(&ws.tmp, &mut ws.c_k[k * nq..(k + 1) * nq]);
        }
        for i in 0..nq {
            let v2 = ws.psid[i] * ws.psid[i];
            ws.tmp[i] = v2 * ws.cos[i];
        }
        self.quad.cumulative(&ws.tmp, &mut ws.acc_cos);
        for i in 0..nq {
            let v2 = ws.psid[i] * ws.psid[i];
            ws.tmp[i] = v2 * ws.sin[i];
        }
        self.quad.cumulative(&ws.tmp, &mut ws.acc_sin);
        let drag = !load.drag.is_zero();
        if drag {
            self.drag_loads(qd, load, ws);
        }

        let chi = self.groups.chi;
        let sg = self.gravity_sign * self.groups.gamma;
        for j in 0..n {
            let sj = &ws.s_k[j * nq..(j + 1) * nq];
            let cj = &ws.c_k[j * nq..(j + 1) * nq];
            for k in j..n {
                let sk = &ws.s_k[k * nq..(k + 1) * nq];
                let ck = &ws.c_k[k * nq..(k + 1) * nq];
                let mut m = S::zero();
                for i in 0..nq {
                    m += (sj[i] * sk[i] + cj[i] * ck[i]) * w[i];
                }
                m += S::constant(chi * self.gram[j * n + k]);
                mass[j * n + k] = m;
                mass[k * n + j] = m;
            }
            let mut f = S::zero();
            for k in 0..n {
                f -= (q[k] + eta_d * qd[k]) * self.stiffness[j * n + k];
            }
            let xj = &self.xi[j * nq..(j + 1) * nq];
            let mut grav = S::zero();
            let mut centripetal = S::zero();
            let mut transverse = S::zero();
            for i in 0..nq {
                grav += ws.sin[i] * (xj[i] * self.gravity_weight[i]);
                centripetal += (sj[i] * ws.acc_cos[i] - cj[i] * ws.acc_sin[i]) * w[i];
                transverse += cj[i] * w[i];
            }
            f += grav * sg;
            f -= centripetal;
            f -= load.base_acceleration * transverse;
            if drag {
                // the normal's work per unit q̇_j: ∂r/∂q_j · n = C_j cos ψ + S_j sin ψ
                let mut along_normal = S::zero();
                for i in 0..nq {
                    along_normal += (cj[i] * ws.cos[i] + sj[i] * ws.sin[i]) * ws.drag_load[i];
                }
                f -= load.drag * along_normal;
            }
            force[j] = f;
        }
    }

    fn power(&self, q: &[f64], qd: &[f64], load: &Load<f64>) -> Power {
        // velocities as ∂τ of the positions ∫(sin ψ, cos ψ): ∫ ψ̇ (cos ψ, −sin ψ)
        let nq = self.quad.len();
        let w = &self.quad.weights;
        let mut rate = vec![0.0; nq];
        let mut transverse = vec![0.0; nq];
        let mut axial = vec![0.0; nq];
        let mut tmp = vec![0.0; nq];
        let mut psi = vec![0.0; nq];
        let mut material = 0.0;
        for i in 0..nq {
            let mut curvature_rate = 0.0;
            let x = self.quad.nodes[i];
            for k in 0..self.n {
                psi[i] += q[k] * self.xi[k * nq + i];
                rate[i] += qd[k] * self.xi[k * nq + i];
                curvature_rate += qd[k] * self.modes[k].xi_derivative(1, x);
            }
            material += load.eta_d * w[i] * curvature_rate * curvature_rate;
        }
        for i in 0..nq {
            tmp[i] = rate[i] * psi[i].cos();
        }
        self.quad.cumulative(&tmp, &mut transverse);
        for i in 0..nq {
            tmp[i] = -rate[i] * psi[i].sin();
        }
        self.quad.cumulative(&tmp, &mut axial);
        let mut deflection_rate = 0.0;
        let mut drag_z = 0.0;
        let mut drag = 0.0;
        for i in 0..nq {
            let (s, c) = psi[i].sin_cos();
            let v_n = (load.base_velocity + transverse[i]) * c - axial[i] * s;
            deflection_rate += w[i] * transverse[i];
            // the force −D |v_n| v_n n has transverse component −D |v_n| v_n cos ψ
            drag_z -= load.drag * w[i] * signed_square(v_n) * c;
            drag += load.drag * w[i] * v_n.abs().powi(3);
        }
        Power {
            base_input: -load.base_acceleration * deflection_rate - load.base_velocity * drag_z,
            material,
            drag,
        }
    }

    fn tip(&self, q: &[f64]) -> Tip {
        let nq = self.quad.len();
        let mut w = 0.0;
        let mut u = 0.0;
        for i in 0..nq {
            let p: f64 = (0..self.n).map(|k| self.xi[k * nq + i] * q[k]).sum();
            let (s, c) = p.sin_cos();
            w += self.quad.weights[i] * s;
            u += self.quad.weights[i] * (c - 1.0);
        }
        Tip {
            w_d: w,
            u_d: u,
            rotation_rad: self.psi_at(q, 1.0),
        }
    }

    fn shape(&self, q: &[f64], stations: usize) -> Vec<[f64; 2]> {
        let mut out = vec![[0.0, 0.0]; stations];
        let mut acc = [0.0, 0.0];
        let mut last_seg = 0;
        for (x, wgt, seg) in shape_points(stations) {
            if seg != last_seg {
                out[last_seg + 1] = acc;
                last_seg = seg;
            }
            let (s, c) = self.psi_at(q, x).sin_cos();
            acc[0] += wgt * s;
            acc[1] += wgt * (c - 1.0);
        }
        out[stations - 1] = acc;
        out
    }

    fn rotation_at(&self, q: &[f64], s: f64) -> f64 {
        self.psi_at(q, s)
    }

    fn linear_parts(&self) -> LinearParts {
        let n = self.n;
        let fine = constants_rule();
        let mut mass = vec![0.0; n * n];
        let mut gravity = vec![0.0; n * n];
        for j in 0..n {
            for k in 0..n {
                let mut m = self.groups.chi * self.gram[j * n + k];
                let mut g = 0.0;
                for (&x, &wt) in fine.nodes.iter().zip(&fine.weights) {
                    // C_k at ψ = 0 is ∫₀^ς Ξ_k = Φ_k(ς)/β_k
                    let cj = self.modes[j].phi(x) / self.modes[j].beta;
                    let ck = self.modes[k].phi(x) / self.modes[k].beta;
                    m += wt * cj * ck;
                    g += wt
                        * (1.0 - x)
                        * self.modes[j].xi_derivative(0, x)
                        * self.modes[k].xi_derivative(0, x);
                }
                mass[j * n + k] = m;
                gravity[j * n + k] = g;
            }
        }
        LinearParts {
            mass,
            elastic: self.stiffness.clone(),
            gravity,
        }
    }

    fn highest_frequency(&self) -> f64 {
        self.highest_frequency
    }
}

// ---------------------------------------------------------------------------------------
// Third-order model
// ---------------------------------------------------------------------------------------

#[derive(Debug, Clone)]
pub struct ThirdOrderModel {
    groups: BeamGroups,
    n: usize,
    modes: Vec<CantileverMode>,
    quad: Quadrature,
    /// Φ_k, Φ_k', Φ_k'' at the nodes: `phi[d][k * q + i]`.
    phi: [Vec<f64>; 3],
    beta4: Vec<f64>,
    phi_integral: Vec<f64>,
    gravity_weight: Vec<f64>,
    gravity_sign: f64,
    highest_frequency: f64,
}

pub struct ThirdOrderWorkspace<S> {
    w1: Vec<S>,
    w2: Vec<S>,
    w1d: Vec<S>,
    w2d: Vec<S>,
    tmp: Vec<S>,
    cum: Vec<S>,
    inertia_velocity: Vec<S>,
    inertia_mode: Vec<S>,
    /// |v| v times the quadrature weight at each node (drag only).
    drag_load: Vec<S>,
}

impl ThirdOrderModel {
    pub fn new(groups: BeamGroups, n_modes: usize, order: QuadratureOrder) -> Self {
        let quad = Quadrature::new(order);
        let modes = modes(n_modes);
        let nq = quad.len();
        let mut phi = [
            vec![0.0; n_modes * nq],
            vec![0.0; n_modes * nq],
            vec![0.0; n_modes * nq],
        ];
        for (k, m) in modes.iter().enumerate() {
            for (i, &x) in quad.nodes.iter().enumerate() {
                for (d, table) in phi.iter_mut().enumerate() {
                    table[k * nq + i] = m.phi_derivative(d, x);
                }
            }
        }
        let fine = constants_rule();
        let phi_integral = modes
            .iter()
            .map(|m| {
                fine.nodes
                    .iter()
                    .zip(&fine.weights)
                    .map(|(&x, &w)| w * m.phi(x))
                    .sum()
            })
            .collect();
        let gravity_weight = quad
            .nodes
            .iter()
            .zip(&quad.weights)
            .map(|(&x, &w)| (1.0 - x) * w)
            .collect();
        let mut model = ThirdOrderModel {
            gravity_sign: groups.orientation.gravity_sign(),
            groups,
            n: n_modes,
            beta4: modes.iter().map(|m| m.beta.powi(4)).collect(),
            modes,
            quad,
            phi,
            phi_integral,
            gravity_weight,
            highest_frequency: 0.0,
        };
        model.highest_frequency = highest_linear_frequency(&model);
        model
    }

    fn slope_at(&self, q: &[f64], x: f64) -> f64 {
        self.modes
            .iter()
            .zip(q)
            .map(|(m, &p)| m.phi_derivative(1, x) * p)
            .sum()
    }
}

impl BeamModel for ThirdOrderModel {
    type Workspace<S: Scalar> = ThirdOrderWorkspace<S>;

    fn kind(&self) -> ModelKind {
        ModelKind::ThirdOrder
    }
    fn n_modes(&self) -> usize {
        self.n
    }
    fn groups(&self) -> &BeamGroups {
        &self.groups
    }
    fn quadrature_order(&self) -> QuadratureOrder {
        self.quad.order
    }

    fn workspace<S: Scalar>(&self) -> ThirdOrderWorkspace<S> {
        let nq = self.quad.len();
        let z = S::zero();
        ThirdOrderWorkspace {
            w1: vec![z; nq],
            w2: vec![z; nq],
            w1d: vec![z; nq],
            w2d: vec![z; nq],
            tmp: vec![z; nq],
            cum: vec![z; nq],
            inertia_velocity: vec![z; nq],
            inertia_mode: vec![z; nq * self.n],
            drag_load: vec![z; nq],
        }
    }

    fn mass_and_force<S: Scalar>(
        &self,
        q: &[S],
        qd: &[S],
        load: &Load<S>,
        ws: &mut ThirdOrderWorkspace<S>,
        mass: &mut [S],
        force: &mut [S],
    ) {
        let eta_d = load.eta_d;
        let n = self.n;
        let nq = self.quad.len();
        let w = &self.quad.weights;
        let (d1, d2) = (&self.phi[1], &self.phi[2]);
        for i in 0..nq {
            let (mut a, mut b, mut c, mut d) = (S::zero(), S::zero(), S::zero(), S::zero());
            for k in 0..n {
                a += q[k] * d1[k * nq + i];
                b += q[k] * d2[k * nq + i];
                c += qd[k] * d1[k * nq + i];
                d += qd[k] * d2[k * nq + i];
            }
            ws.w1[i] = a;
            ws.w2[i] = b;
            ws.w1d[i] = c;
            ws.w2d[i] = d;
        }
        // Axial inertia: I(ς) = ∫_ς^1 ∫_0^ξ ∂τ(w'_τ w'); the q̈ part becomes the mass matrix.
        for i in 0..nq {
            ws.tmp[i] = ws.w1d[i] * ws.w1d[i];
        }
        self.quad.cumulative(&ws.tmp, &mut ws.cum);
        self.quad
            .cumulative_from_end(&ws.cum, &mut ws.inertia_velocity);
        for k in 0..n {
            for i in 0..nq {
                ws.tmp[i] = ws.w1[i] * d1[k * nq + i];
            }
            self.quad.cumulative(&ws.tmp, &mut ws.cum);
            self.quad
                .cumulative_from_end(&ws.cum, &mut ws.inertia_mode[k * nq..(k + 1) * nq]);
        }
        let drag = !load.drag.is_zero();
        if drag {
            // leading order: v_n ≈ ż_b + ẇ, the force projected on Φ_j; the cubic
            // geometric corrections of a quadratic force are not kept
            let d0 = &self.phi[0];
            for i in 0..nq {
                let mut v = load.base_velocity;
                for k in 0..n {
                    v += qd[k] * d0[k * nq + i];
                }
                ws.drag_load[i] = signed_square(v) * w[i];
            }
        }
        let sg = self.gravity_sign * self.groups.gamma;
        for j in 0..n {
            let pj1 = &d1[j * nq..(j + 1) * nq];
            let pj2 = &d2[j * nq..(j + 1) * nq];
            for k in 0..n {
                let ik = &ws.inertia_mode[k * nq..(k + 1) * nq];
                let mut m = S::zero();
                for i in 0..nq {
                    m += ws.w1[i] * ik[i] * (pj1[i] * w[i]);
                }
                if j == k {
                    m += S::constant(1.0);
                }
                mass[j * n + k] = m;
            }
            let mut f = -(q[j] + eta_d * qd[j]) * self.beta4[j];
            f -= load.base_acceleration * self.phi_integral[j];
            if drag {
                let pj0 = &self.phi[0][j * nq..(j + 1) * nq];
                let mut along = S::zero();
                for i in 0..nq {
                    along += ws.drag_load[i] * pj0[i];
                }
                f -= load.drag * along;
            }
            let mut nl = S::zero();
            let mut damp = S::zero();
            let mut grav = S::zero();
            for i in 0..nq {
                let (a, b, c, d) = (ws.w1[i], ws.w2[i], ws.w1d[i], ws.w2d[i]);
                let a2 = a * a;
                // bending: ∫ w''(w'²) Φ'' + w''² w' Φ'   (linear part is β⁴ p)
                nl += (b * a2 * pj2[i] + b * b * a * pj1[i]) * w[i];
                // inertia (velocity part)
                nl += a * ws.inertia_velocity[i] * (pj1[i] * w[i]);
                // Kelvin–Voigt, nonlinear part
                damp += (d * a2 * pj2[i] + b * a * c * pj2[i] + d * b * a * pj1[i]) * w[i];
                // gravity: σγ ∫ (1−ς)(w' + w'³/2) Φ'
                grav += (a + a2 * a * 0.5) * (pj1[i] * self.gravity_weight[i]);
            }
            f -= nl;
            f -= eta_d * damp;
            f += grav * sg;
            force[j] = f;
        }
    }

    fn power(&self, q: &[f64], qd: &[f64], load: &Load<f64>) -> Power {
        let nq = self.quad.len();
        let w = &self.quad.weights;
        let field = |c: &[f64], d: usize, i: usize| -> f64 {
            (0..self.n).map(|k| c[k] * self.phi[d][k * nq + i]).sum()
        };
        // Kelvin–Voigt on the curvature to third order, κ = w''(1 + w'²/2): its
        // dissipation η ∫ κ̇² kept to the fourth order the model's forces have
        let mut material = 0.0;
        let mut deflection_rate = 0.0;
        let mut drag_z = 0.0;
        let mut drag = 0.0;
        for i in 0..nq {
            let (a, b) = (field(q, 1, i), field(q, 2, i));
            let (c, d) = (field(qd, 1, i), field(qd, 2, i));
            material += load.eta_d * w[i] * (d * d * (1.0 + a * a) + 2.0 * b * a * c * d);
            let rate = field(qd, 0, i);
            deflection_rate += w[i] * rate;
            let v = load.base_velocity + rate;
            drag_z -= load.drag * w[i] * signed_square(v);
            drag += load.drag * w[i] * v.abs().powi(3);
        }
        Power {
            base_input: -load.base_acceleration * deflection_rate - load.base_velocity * drag_z,
            material,
            drag,
        }
    }

    fn tip(&self, q: &[f64]) -> Tip {
        let nq = self.quad.len();
        let mut u = 0.0;
        for i in 0..nq {
            let a: f64 = (0..self.n).map(|k| self.phi[1][k * nq + i] * q[k]).sum();
            u -= 0.5 * self.quad.weights[i] * a * a;
        }
        let w = self.modes.iter().zip(q).map(|(m, &p)| m.phi(1.0) * p).sum();
        let slope = self.slope_at(q, 1.0);
        Tip {
            w_d: w,
            u_d: u,
            rotation_rad: slope * (1.0 + slope * slope / 6.0),
        }
    }

    fn shape(&self, q: &[f64], stations: usize) -> Vec<[f64; 2]> {
        let mut out = vec![[0.0, 0.0]; stations];
        let mut u = 0.0;
        let mut last_seg = 0;
        let wat = |x: f64| -> f64 { self.modes.iter().zip(q).map(|(m, &p)| m.phi(x) * p).sum() };
        for (x, wgt, seg) in shape_points(stations) {
            if seg != last_seg {
                out[last_seg + 1] = [wat((last_seg + 1) as f64 / (stations - 1) as f64), u];
                last_seg = seg;
            }
            let a = self.slope_at(q, x);
            u -= 0.5 * wgt * a * a;
        }
        out[stations - 1] = [wat(1.0), u];
        out
    }

    fn rotation_at(&self, q: &[f64], s: f64) -> f64 {
        let a = self.slope_at(q, s);
        a * (1.0 + a * a / 6.0)
    }

    fn linear_parts(&self) -> LinearParts {
        let n = self.n;
        let fine = constants_rule();
        let mut mass = vec![0.0; n * n];
        let mut elastic = vec![0.0; n * n];
        let mut gravity = vec![0.0; n * n];
        for j in 0..n {
            mass[j * n + j] = 1.0;
            elastic[j * n + j] = self.beta4[j];
            for k in 0..n {
                gravity[j * n + k] = fine
                    .nodes
                    .iter()
                    .zip(&fine.weights)
                    .map(|(&x, &wt)| {
                        wt * (1.0 - x)
                            * self.modes[j].phi_derivative(1, x)
                            * self.modes[k].phi_derivative(1, x)
                    })
                    .sum();
            }
        }
        LinearParts {
            mass,
            elastic,
            gravity,
        }
    }

    fn highest_frequency(&self) -> f64 {
        self.highest_frequency
    }
}

fn highest_linear_frequency<M: BeamModel>(model: &M) -> f64 {
    crate::linear::natural_modes(model)
        .omega
        .iter()
        .fold(0.0f64, |a, &b| if b.is_finite() { a.max(b) } else { a })
}

/// Either model, for code that picks one at run time.
#[derive(Debug, Clone)]
pub enum AnyModel {
    Exact(ExactModel),
    ThirdOrder(ThirdOrderModel),
}

impl AnyModel {
    pub fn new(
        kind: ModelKind,
        groups: BeamGroups,
        n_modes: usize,
        order: QuadratureOrder,
    ) -> Self {
        match kind {
            ModelKind::Exact => AnyModel::Exact(ExactModel::new(groups, n_modes, order)),
            ModelKind::ThirdOrder => {
                AnyModel::ThirdOrder(ThirdOrderModel::new(groups, n_modes, order))
            }
        }
    }
}

/// Calls `$body` with `$m` bound to the concrete model inside an [`AnyModel`].
#[macro_export]
macro_rules! with_model {
    ($any:expr, $m:ident => $body:expr) => {
        match $any {
            $crate::system::AnyModel::Exact($m) => $body,
            $crate::system::AnyModel::ThirdOrder($m) => $body,
        }
    };
}

pub fn orientation_name(o: Orientation) -> &'static str {
    match o {
        Orientation::Upright => "upright",
        Orientation::Hanging => "hanging",
    }
}
