//! beamscope-model: the geometrically exact and third-order cantilever models of the
//! reference paper (H. Farokhi, Y. Xia, A. Erturk, "Experimentally validated geometrically
//! exact model for extreme nonlinear motions of cantilevers", Nonlinear Dynamics, 2022),
//! and the solvers that turn them into frequency responses.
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

/// Calls `$call::<D, _>` with the dual-number width D = 2N + 1 for N modes (the state's
/// directions and one parameter), or an error for N outside 1..=16: const generics need
/// the width spelled out.
macro_rules! dispatch_width {
    ($n:expr, $call:ident, $($arg:expr),*) => {
        match $n {
            1 => $call::<3, _>($($arg),*),
            2 => $call::<5, _>($($arg),*),
            3 => $call::<7, _>($($arg),*),
            4 => $call::<9, _>($($arg),*),
            5 => $call::<11, _>($($arg),*),
            6 => $call::<13, _>($($arg),*),
            7 => $call::<15, _>($($arg),*),
            8 => $call::<17, _>($($arg),*),
            9 => $call::<19, _>($($arg),*),
            10 => $call::<21, _>($($arg),*),
            11 => $call::<23, _>($($arg),*),
            12 => $call::<25, _>($($arg),*),
            13 => $call::<27, _>($($arg),*),
            14 => $call::<29, _>($($arg),*),
            15 => $call::<31, _>($($arg),*),
            16 => $call::<33, _>($($arg),*),
            n => Err(ModelError::InvalidParameter {
                name: "modes",
                value: n as f64,
                reason: "must be between 1 and 16",
            }),
        }
    };
}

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
