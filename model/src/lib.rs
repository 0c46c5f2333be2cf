//! beamscope-model: the geometrically exact and third-order cantilever models of the
//! reference paper, and the solvers that turn them into frequency responses.
//!
//! Data flow: [`params`] (lab units → the paper's dimensionless groups) → [`basis`] and
//! [`quadrature`] (clamped–free modes, nested integrals) → [`system`] (M(q) q̈ = f for each
//! model) → [`integrate`] (adaptive Runge–Kutta) → [`orbit`] (shooting, Floquet) →
//! [`harmonic`] (harmonic balance, the fast alternative to shooting) →
//! [`continuation`] (branches through folds) → [`frf`] (the tables the rest of beamscope
//! reads). Pure numerics: no files, no video.

// Kernels index several parallel arrays (nodes, weights, modes) with one counter; iterator
// chains over four zipped slices would hide the formulas they implement.
#![allow(clippy::needless_range_loop)]

pub mod basis;
pub mod continuation;
pub mod error;
pub mod frf;
pub mod harmonic;
pub mod integrate;
pub mod linear;
pub mod orbit;
pub mod params;
pub mod quadrature;
pub mod scalar;
pub mod system;

pub use error::ModelError;
pub use params::{Beam, BeamGroups, Excitation, Orientation};
pub use system::{AnyModel, BeamModel, ExactModel, ModelKind, ThirdOrderModel};
