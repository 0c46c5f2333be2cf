//! The number types the model equations are written over: `f64` for plain evaluation and
//! `Dual<D>` (forward-mode derivatives in D directions) for the variational equations, so
//! the monodromy matrix and the parameter derivatives are exact to rounding rather than
//! finite-difference approximations.

use std::fmt::Debug;
use std::ops::{Add, AddAssign, Div, Mul, Neg, Sub, SubAssign};

pub trait Scalar:
    Copy
    + Debug
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Mul<f64, Output = Self>
    + AddAssign
    + SubAssign
    + Send
    + Sync
{
    fn constant(v: f64) -> Self;
    fn zero() -> Self {
        Self::constant(0.0)
    }
    /// The value, without derivatives.
    fn re(&self) -> f64;
    fn sin_cos(self) -> (Self, Self);
    /// Zero in value and in every derivative: a term it multiplies can be skipped.
    fn is_zero(&self) -> bool;
}

impl Scalar for f64 {
    #[inline]
    fn constant(v: f64) -> Self {
        v
    }
    #[inline]
    fn re(&self) -> f64 {
        *self
    }
    #[inline]
    fn sin_cos(self) -> (Self, Self) {
        f64::sin_cos(self)
    }
    #[inline]
    fn is_zero(&self) -> bool {
        *self == 0.0
    }
}

/// A value with its derivatives along D directions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dual<const D: usize> {
    pub v: f64,
    pub d: [f64; D],
}

impl<const D: usize> Dual<D> {
    #[inline]
    pub fn new(v: f64, d: [f64; D]) -> Self {
        Dual { v, d }
    }
}

impl<const D: usize> Add for Dual<D> {
    type Output = Self;
    #[inline]
    fn add(mut self, o: Self) -> Self {
        self.v += o.v;
        for i in 0..D {
            self.d[i] += o.d[i];
        }
        self
    }
}

impl<const D: usize> Sub for Dual<D> {
    type Output = Self;
    #[inline]
    fn sub(mut self, o: Self) -> Self {
        self.v -= o.v;
        for i in 0..D {
            self.d[i] -= o.d[i];
        }
        self
    }
}

impl<const D: usize> Mul for Dual<D> {
    type Output = Self;
    #[inline]
    fn mul(self, o: Self) -> Self {
        let mut d = [0.0; D];
        for i in 0..D {
            d[i] = self.d[i] * o.v + self.v * o.d[i];
        }
        Dual { v: self.v * o.v, d }
    }
}

impl<const D: usize> Mul<f64> for Dual<D> {
    type Output = Self;
    #[inline]
    fn mul(mut self, o: f64) -> Self {
        self.v *= o;
        for i in 0..D {
            self.d[i] *= o;
        }
        self
    }
}

impl<const D: usize> Div for Dual<D> {
    type Output = Self;
    #[inline]
    fn div(self, o: Self) -> Self {
        let inv = 1.0 / o.v;
        let v = self.v * inv;
        let mut d = [0.0; D];
        for i in 0..D {
            d[i] = (self.d[i] - v * o.d[i]) * inv;
        }
        Dual { v, d }
    }
}

impl<const D: usize> Neg for Dual<D> {
    type Output = Self;
    #[inline]
    fn neg(mut self) -> Self {
        self.v = -self.v;
        for i in 0..D {
            self.d[i] = -self.d[i];
        }
        self
    }
}

impl<const D: usize> AddAssign for Dual<D> {
    #[inline]
    fn add_assign(&mut self, o: Self) {
        self.v += o.v;
        for i in 0..D {
            self.d[i] += o.d[i];
        }
    }
}

impl<const D: usize> SubAssign for Dual<D> {
    #[inline]
    fn sub_assign(&mut self, o: Self) {
        self.v -= o.v;
        for i in 0..D {
            self.d[i] -= o.d[i];
        }
    }
}

impl<const D: usize> Scalar for Dual<D> {
    #[inline]
    fn constant(v: f64) -> Self {
        Dual { v, d: [0.0; D] }
    }
    #[inline]
    fn re(&self) -> f64 {
        self.v
    }
    #[inline]
    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = self.v.sin_cos();
        let mut ds = [0.0; D];
        let mut dc = [0.0; D];
        for i in 0..D {
            ds[i] = c * self.d[i];
            dc[i] = -s * self.d[i];
        }
        (Dual { v: s, d: ds }, Dual { v: c, d: dc })
    }
    #[inline]
    fn is_zero(&self) -> bool {
        self.v == 0.0 && self.d.iter().all(|&d| d == 0.0)
    }
}

/// Solves A x = b in place (A row-major n×n, overwritten) by Gaussian elimination with
/// partial pivoting on the values. Returns false for a singular matrix.
pub fn solve_in_place<S: Scalar>(a: &mut [S], b: &mut [S], n: usize) -> bool {
    for col in 0..n {
        let mut piv = col;
        let mut best = a[col * n + col].re().abs();
        for r in col + 1..n {
            let v = a[r * n + col].re().abs();
            if v > best {
                best = v;
                piv = r;
            }
        }
        if best.is_nan() || best <= 0.0 || !best.is_finite() {
            return false;
        }
        if piv != col {
            for c in 0..n {
                a.swap(col * n + c, piv * n + c);
            }
            b.swap(col, piv);
        }
        let inv = S::constant(1.0) / a[col * n + col];
        for r in col + 1..n {
            let factor = a[r * n + col] * inv;
            for c in col..n {
                let t = a[col * n + c];
                a[r * n + c] -= factor * t;
            }
            let t = b[col];
            b[r] -= factor * t;
        }
    }
    for col in (0..n).rev() {
        let mut s = b[col];
        for c in col + 1..n {
            s -= a[col * n + c] * b[c];
        }
        b[col] = s / a[col * n + col];
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dual_derivatives_of_a_composite_expression() {
        let x = Dual::<2>::new(0.7, [1.0, 0.0]);
        let y = Dual::<2>::new(-1.3, [0.0, 1.0]);
        let (s, c) = (x * y).sin_cos();
        let f = s * c / (x + y * 3.0);
        let g = |x: f64, y: f64| (x * y).sin() * (x * y).cos() / (x + 3.0 * y);
        let h = 1e-6;
        let dx = (g(0.7 + h, -1.3) - g(0.7 - h, -1.3)) / (2.0 * h);
        let dy = (g(0.7, -1.3 + h) - g(0.7, -1.3 - h)) / (2.0 * h);
        assert!((f.v - g(0.7, -1.3)).abs() < 1e-15);
        assert!((f.d[0] - dx).abs() < 1e-8);
        assert!((f.d[1] - dy).abs() < 1e-8);
    }

    #[test]
    fn solve_matches_known_solution() {
        let mut a = vec![0.0, 2.0, 1.0, 1.0, 1.0, 0.0, 3.0, 0.0, 1.0];
        let x = [1.0, -2.0, 0.5];
        let mut b = vec![2.0 * x[1] + x[2], x[0] + x[1], 3.0 * x[0] + x[2]];
        assert!(solve_in_place(&mut a, &mut b, 3));
        for i in 0..3 {
            assert!((b[i] - x[i]).abs() < 1e-14);
        }
    }
}
