//! Errors of the model crate. `Display` is written out by hand: this crate depends on
//! nalgebra and serde only.

use std::fmt;

#[derive(Debug, Clone, PartialEq)]
pub enum ModelError {
    InvalidParameter {
        name: &'static str,
        value: f64,
        reason: &'static str,
    },
    BucklesUnderOwnWeight {
        gamma: f64,
        critical: f64,
    },
    EmptyRange {
        name: &'static str,
        start: f64,
        end: f64,
    },
    SingularMassMatrix,
    IntegrationFailed {
        at_phase: f64,
        reason: String,
    },
    NewtonDiverged {
        omega: f64,
        residual: f64,
        iterations: usize,
    },
    ContinuationStalled {
        parameter: &'static str,
        value: f64,
        step: f64,
        points_kept: usize,
        reason: String,
    },
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ModelError::InvalidParameter {
                name,
                value,
                reason,
            } => {
                write!(f, "parameter {name} = {value}: {reason}")
            }
            ModelError::BucklesUnderOwnWeight { gamma, critical } => write!(
                f,
                "gamma = {gamma} is at or above the self-weight buckling value {critical:.4} of an \
                 upright cantilever: the beam buckles under its own weight"
            ),
            ModelError::EmptyRange { name, start, end } => {
                write!(f, "empty range for {name}: from {start} to {end}")
            }
            ModelError::SingularMassMatrix => write!(f, "mass matrix is singular"),
            ModelError::IntegrationFailed { at_phase, reason } => {
                write!(
                    f,
                    "time integration failed at phase {at_phase:.6}: {reason}"
                )
            }
            ModelError::NewtonDiverged {
                omega,
                residual,
                iterations,
            } => write!(
                f,
                "periodic orbit did not converge at Omega = {omega:.6} (residual {residual:.3e} \
                 after {iterations} Newton iterations)"
            ),
            ModelError::ContinuationStalled {
                parameter,
                value,
                step,
                points_kept,
                reason,
            } => write!(
                f,
                "continuation stalled at {parameter} = {value:.6} (step {step:.3e}): {reason}; \
                 {points_kept} points computed before it are kept"
            ),
        }
    }
}

impl std::error::Error for ModelError {}
