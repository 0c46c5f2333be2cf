//! Composite Gauss–Legendre quadrature on [0, 1] with cumulative integrals.
//!
//! The exact model needs nested integrals ∫₀^ς f and ∫_ς^1 f at every node. On P panels of
//! G Gauss points each, the running integral at a node is the sum of the finished panels
//! plus a G×G in-panel matrix applied to that panel's samples: O(Q·G) per function with
//! Q = P·G nodes, never O(Q²), and spectrally accurate in G for smooth integrands.

use crate::scalar::Scalar;
use serde::{Deserialize, Serialize};

/// Quadrature settings: `panels` × `points_per_panel` Gauss nodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct QuadratureOrder {
    pub panels: usize,
    pub points_per_panel: usize,
}

impl Default for QuadratureOrder {
    fn default() -> Self {
        QuadratureOrder::for_modes(6)
    }
}

impl QuadratureOrder {
    /// The order whose error in the accelerations stays below 1e-6 at a tip rotation of
    /// 150° (measured against 24×12 nodes: N = 6 → 4×8, 6.6e-8; N = 10 → 6×8, 1.4e-7;
    /// N = 12 → 7×8; N = 16 → 9×8). Higher modes oscillate faster, so panels grow with N.
    pub fn for_modes(n: usize) -> Self {
        QuadratureOrder {
            panels: (n + 3) / 2,
            points_per_panel: 8,
        }
    }

    pub fn nodes(&self) -> usize {
        self.panels * self.points_per_panel
    }
}

/// Gauss–Legendre nodes and weights on [−1, 1].
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    for i in 0..n {
        let mut z = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, z);
            if n == 1 {
                p1 = z;
            }
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * z * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            let pn = if n == 0 { 1.0 } else { p1 };
            let pnm1 = if n == 1 { 1.0 } else { p0 };
            dp = n as f64 * (z * pn - pnm1) / (z * z - 1.0);
            let dz = pn / dp;
            z -= dz;
            if dz.abs() < 1e-16 {
                break;
            }
        }
        x[n - 1 - i] = z;
        w[n - 1 - i] = 2.0 / ((1.0 - z * z) * dp * dp);
    }
    (x, w)
}

/// Nodes, weights and the in-panel cumulative matrix of a composite rule on [0, 1].
#[derive(Debug, Clone)]
pub struct Quadrature {
    pub order: QuadratureOrder,
    pub nodes: Vec<f64>,
    pub weights: Vec<f64>,
    /// `cum[i * g + m]`: ∫ from the panel start to node i of the m-th Lagrange polynomial.
    cum: Vec<f64>,
}

impl Quadrature {
    pub fn new(order: QuadratureOrder) -> Self {
        let g = order.points_per_panel.max(1);
        let p = order.panels.max(1);
        let (gx, gw) = gauss_legendre(g);
        let h = 1.0 / p as f64;
        let mut nodes = Vec::with_capacity(p * g);
        let mut weights = Vec::with_capacity(p * g);
        for k in 0..p {
            for i in 0..g {
                nodes.push(h * (k as f64 + 0.5 * (gx[i] + 1.0)));
                weights.push(0.5 * h * gw[i]);
            }
        }
        // ∫_{-1}^{x_i} L_m(t) dt by a G-point rule on [-1, x_i]: exact, L_m has degree G-1.
        let lagrange = |m: usize, t: f64| -> f64 {
            let mut v = 1.0;
            for j in 0..g {
                if j != m {
                    v *= (t - gx[j]) / (gx[m] - gx[j]);
                }
            }
            v
        };
        let mut cum = vec![0.0; g * g];
        for i in 0..g {
            let half = 0.5 * (gx[i] + 1.0);
            for m in 0..g {
                let mut s = 0.0;
                for j in 0..g {
                    let t = -1.0 + half * (gx[j] + 1.0);
                    s += half * gw[j] * lagrange(m, t);
                }
                cum[i * g + m] = 0.5 * h * s;
            }
        }
        Quadrature {
            order: QuadratureOrder {
                panels: p,
                points_per_panel: g,
            },
            nodes,
            weights,
            cum,
        }
    }

    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// ∫₀¹ f.
    pub fn integrate<S: Scalar>(&self, f: &[S]) -> S {
        let mut s = S::zero();
        for (v, &w) in f.iter().zip(&self.weights) {
            s += *v * w;
        }
        s
    }

    /// out[i] = ∫₀^{ς_i} f.
    pub fn cumulative<S: Scalar>(&self, f: &[S], out: &mut [S]) {
        let g = self.order.points_per_panel;
        let mut base = S::zero();
        for p in 0..self.order.panels {
            let fp = &f[p * g..(p + 1) * g];
            for i in 0..g {
                let row = &self.cum[i * g..(i + 1) * g];
                let mut s = base;
                for m in 0..g {
                    s += fp[m] * row[m];
                }
                out[p * g + i] = s;
            }
            for m in 0..g {
                base += fp[m] * self.weights[p * g + m];
            }
        }
    }

    /// out[i] = ∫_{ς_i}^1 f.
    pub fn cumulative_from_end<S: Scalar>(&self, f: &[S], out: &mut [S]) {
        self.cumulative(f, out);
        let total = self.integrate(f);
        for o in out.iter_mut() {
            *o = total - *o;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cumulative_integral_of_smooth_function_is_spectrally_accurate() {
        let q = Quadrature::new(QuadratureOrder {
            panels: 4,
            points_per_panel: 8,
        });
        let f: Vec<f64> = q.nodes.iter().map(|&x| (5.0 * x).cos()).collect();
        let mut c = vec![0.0; q.len()];
        q.cumulative(&f, &mut c);
        for (i, &x) in q.nodes.iter().enumerate() {
            assert!((c[i] - (5.0 * x).sin() / 5.0).abs() < 1e-10);
        }
        assert!((q.integrate(&f) - 5f64.sin() / 5.0).abs() < 1e-14);
        q.cumulative_from_end(&f, &mut c);
        for (i, &x) in q.nodes.iter().enumerate() {
            assert!((c[i] - (5f64.sin() - (5.0 * x).sin()) / 5.0).abs() < 1e-10);
        }
    }
}
