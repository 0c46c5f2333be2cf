//! Linear analysis about the straight beam, with gravity: natural frequencies, modes and
//! the self-weight buckling value of γ. Both come from the models' own linearisations, so
//! they check the Galerkin matrices as much as they serve the user.

use crate::params::Beam;
use crate::quadrature::QuadratureOrder;
use crate::system::{BeamModel, ExactModel, LinearParts};
use crate::ModelError;
use nalgebra::{DMatrix, SymmetricEigen};

#[derive(Debug, Clone)]
pub struct LinearModes {
    /// Dimensionless natural frequencies Ω_k, ascending (NaN where unstable).
    pub omega: Vec<f64>,
    /// Mode vectors in generalised coordinates, one column each, mass-normalised.
    pub vectors: DMatrix<f64>,
}

fn mat(n: usize, v: &[f64]) -> DMatrix<f64> {
    DMatrix::from_row_slice(n, n, v)
}

/// Solves K v = λ M v for symmetric K and symmetric positive definite M.
fn generalized_symmetric(k: DMatrix<f64>, m: DMatrix<f64>) -> Option<(Vec<f64>, DMatrix<f64>)> {
    let chol = m.cholesky()?;
    let l = chol.l();
    let linv = l.clone().try_inverse()?;
    let a = &linv * k * linv.transpose();
    let a = (&a + a.transpose()) * 0.5;
    let eig = SymmetricEigen::new(a);
    let mut idx: Vec<usize> = (0..eig.eigenvalues.len()).collect();
    idx.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let vals = idx.iter().map(|&i| eig.eigenvalues[i]).collect();
    let vecs = linv.transpose() * eig.eigenvectors.select_columns(&idx);
    Some((vals, vecs))
}

pub fn natural_modes<M: BeamModel>(model: &M) -> LinearModes {
    let n = model.n_modes();
    let LinearParts {
        mass,
        elastic,
        gravity,
    } = model.linear_parts();
    let sg = model.groups().orientation.gravity_sign() * model.groups().gamma;
    let k = mat(n, &elastic) - mat(n, &gravity) * sg;
    let (vals, vectors) =
        generalized_symmetric(k, mat(n, &mass)).expect("mass matrix is positive definite");
    LinearModes {
        omega: vals
            .iter()
            .map(|&l| if l >= 0.0 { l.sqrt() } else { f64::NAN })
            .collect(),
        vectors,
    }
}

/// The beam's first natural frequency with gravity, Hz, from the exact model's
/// linearisation with `n_modes` modes.
pub fn first_frequency_hz(beam: &Beam, n_modes: usize) -> Result<f64, ModelError> {
    let groups = beam.dimensionless()?;
    let model = ExactModel::new(groups, n_modes, QuadratureOrder::for_modes(n_modes));
    Ok(groups.hz_from_omega(natural_modes(&model).omega[0]))
}

/// The beam with its Young's modulus set so that its first natural frequency (gravity
/// included, [`first_frequency_hz`]) is `f1_hz`: what a measured f₁ (a vibrometer, a
/// ring-down) fixes where the beam's dimensions do not, since a thickness 1 % off moves f₁
/// by 1.5 %. E enters γ = mgL³/EI and T = L²√(m/EI) together, and f₁ = Ω₁(γ)/2πT; the
/// fixed point E ← E·(f₁/f₁(E))² converges because Ω₁ depends on E only through γ, weakly
/// (a contraction by d ln Ω₁/d ln γ, about 0.1 for the upright reference beam).
pub fn beam_with_first_frequency(
    beam: &Beam,
    f1_hz: f64,
    n_modes: usize,
) -> Result<Beam, ModelError> {
    if !(f1_hz.is_finite() && f1_hz > 0.0) {
        return Err(ModelError::InvalidParameter {
            name: "natural_frequency_hz",
            value: f1_hz,
            reason: "must be a positive number",
        });
    }
    let mut b = *beam;
    for _ in 0..100 {
        let f = first_frequency_hz(&b, n_modes)?;
        if !f.is_finite() {
            break;
        }
        if (f / f1_hz - 1.0).abs() < 1e-13 {
            return Ok(b);
        }
        b.youngs_modulus_pa *= (f1_hz / f).powi(2);
    }
    Err(ModelError::InvalidParameter {
        name: "natural_frequency_hz",
        value: f1_hz,
        reason: "no Young's modulus gives the beam this first natural frequency (an upright beam this soft buckles under its own weight)",
    })
}

/// The damping ratio of linear mode `k` (from 0) under Kelvin–Voigt damping η_d. The
/// material damping acts on the elastic stiffness only, so the linear damping matrix is
/// η_d K_el and ζ_k = η_d vₖᵀ K_el vₖ / (2 Ω_k) for the mass-normalised mode vₖ; without
/// gravity that is η_d Ω_k / 2. NaN where the mode is unstable.
pub fn kelvin_voigt_damping_ratio<M: BeamModel>(model: &M, eta_d: f64, k: usize) -> f64 {
    let n = model.n_modes();
    let modes = natural_modes(model);
    let elastic = mat(n, &model.linear_parts().elastic);
    let v = modes.vectors.column(k);
    let stiffness = (v.transpose() * &elastic * v)[(0, 0)];
    eta_d * stiffness / (2.0 * modes.omega[k])
}

/// The value of γ at which the upright beam first buckles under its own weight, in this
/// model's discretisation.
pub fn self_weight_buckling_gamma<M: BeamModel>(model: &M) -> f64 {
    let n = model.n_modes();
    let parts = model.linear_parts();
    let (vals, _) = generalized_symmetric(mat(n, &parts.elastic), mat(n, &parts.gravity))
        .expect("gravity matrix is positive definite");
    vals[0]
}
