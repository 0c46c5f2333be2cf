//! Clamped–free beam eigenfunctions Φ_k(ς) on ς ∈ [0, 1] and the rotation basis
//! Ξ_k = Φ_k'/β_k of the geometrically exact model.
//!
//! The roots β_k of `1 + cos β cosh β = 0` are computed by Newton's method on the
//! well-conditioned form `cos β + 1/cosh β = 0`. The eigenfunctions are evaluated in an
//! exponential form: the textbook `cosh − cos − σ (sinh − sin)` subtracts two numbers of
//! size e^β and loses every digit by k ≈ 12, while here the growing exponential carries the
//! tiny factor (1 − σ), which is itself computed without cancellation.

/// One clamped–free mode with its root and the constants of the stable form.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CantileverMode {
    /// Root β_k of `1 + cos β cosh β = 0`; Ω_k = β_k² is the k-th linear frequency.
    pub beta: f64,
    sigma: f64,
    /// ½(1 − σ) e^{β}, carried as e^{β(x−1)}·`grow` so that nothing overflows.
    grow: f64,
}

/// The k-th root (k = 1, 2, …) of the clamped–free frequency equation.
pub fn cantilever_root(k: usize) -> f64 {
    assert!(k >= 1, "modes are numbered from 1");
    let mut beta = if k == 1 {
        1.875
    } else {
        (2.0 * k as f64 - 1.0) * std::f64::consts::FRAC_PI_2
    };
    for _ in 0..50 {
        let f = beta.cos() + 1.0 / beta.cosh();
        let df = -beta.sin() - beta.tanh() / beta.cosh();
        let step = f / df;
        beta -= step;
        if step.abs() < 1e-15 * beta {
            break;
        }
    }
    beta
}

impl CantileverMode {
    pub fn new(k: usize) -> Self {
        let beta = cantilever_root(k);
        let e = (-beta).exp();
        // 1 − σ = (sin β − cos β − e^{−β}) / (sinh β + sin β); scaled by ½ e^{β}.
        let denom = 1.0 - e * e + 2.0 * beta.sin() * e;
        let grow = (beta.sin() - beta.cos() - e) / denom;
        let one_minus_sigma = 2.0 * grow * e;
        CantileverMode {
            beta,
            sigma: 1.0 - one_minus_sigma,
            grow,
        }
    }

    /// d-th derivative (d = 0..=4) of Φ at ς, normalised so that ∫₀¹ Φ² dς = 1.
    pub fn phi_derivative(&self, d: usize, x: f64) -> f64 {
        let b = self.beta;
        let bx = b * x;
        let growing = self.grow * (b * (x - 1.0)).exp();
        let decaying = 0.5 * (1.0 + self.sigma) * (-bx).exp();
        let (s, c) = bx.sin_cos();
        let sign = if d.is_multiple_of(2) { 1.0 } else { -1.0 };
        // derivatives of −cos(βx) + σ sin(βx), divided by β^d
        let trig = match d % 4 {
            0 => -c + self.sigma * s,
            1 => s + self.sigma * c,
            2 => c - self.sigma * s,
            _ => -s - self.sigma * c,
        };
        b.powi(d as i32) * (growing + sign * decaying + trig)
    }

    pub fn phi(&self, x: f64) -> f64 {
        self.phi_derivative(0, x)
    }

    /// Ξ_k(ς) = Φ_k'(ς)/β_k, the k-th rotation basis function; `d` derivatives of it.
    pub fn xi_derivative(&self, d: usize, x: f64) -> f64 {
        self.phi_derivative(d + 1, x) / self.beta
    }
}

/// The first `n` modes.
pub fn modes(n: usize) -> Vec<CantileverMode> {
    (1..=n).map(CantileverMode::new).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_roots_match_tabulated_values() {
        // Tabulated β_k² of a clamped–free beam (Blevins).
        let table = [3.516_015, 22.034_492, 61.697_214, 120.901_916, 199.859_530];
        for (k, &w) in table.iter().enumerate() {
            let b = cantilever_root(k + 1);
            assert!((b * b - w).abs() < 2e-5, "k={} beta^2={}", k + 1, b * b);
        }
    }

    #[test]
    fn boundary_conditions_hold_up_to_mode_16() {
        for m in modes(16) {
            let scale = m.beta.powi(3);
            assert!(m.phi(0.0).abs() < 1e-12);
            assert!(m.phi_derivative(1, 0.0).abs() < 1e-12 * m.beta);
            assert!(m.phi_derivative(2, 1.0).abs() < 1e-10 * scale / m.beta);
            assert!(m.phi_derivative(3, 1.0).abs() < 1e-10 * scale);
            assert!((m.phi(1.0).abs() - 2.0).abs() < 1e-10);
        }
    }
}
