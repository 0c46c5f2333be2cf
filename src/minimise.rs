//! One-dimensional minimisation shared by the stages that fit a single parameter (the
//! base-motion frequency, the damping).

/// Golden-section search for a minimum of a unimodal `f` on [a, b], `iterations` steps;
/// returns the midpoint of the final bracket.
pub fn golden_section_min(
    f: impl Fn(f64) -> f64,
    mut a: f64,
    mut b: f64,
    iterations: usize,
) -> f64 {
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut x1, mut x2) = (b - g * (b - a), a + g * (b - a));
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..iterations {
        if f1 < f2 {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - g * (b - a);
            f1 = f(x1);
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + g * (b - a);
            f2 = f(x2);
        }
    }
    0.5 * (a + b)
}

/// What [`brent_min`] found, with every point it evaluated (for a profile).
#[derive(Debug, Clone)]
pub struct BrentMinimum {
    pub x: f64,
    pub value: f64,
    /// (x, f(x)) in the order evaluated.
    pub evaluations: Vec<(f64, f64)>,
}

/// Brent's method for a minimum of `f` on [a, b]: golden-section steps where parabolic
/// interpolation through the three best points is not trusted (R. P. Brent, *Algorithms
/// for Minimization without Derivatives*, 1973, ch. 5). Meant for an `f` that is costly
/// (a calibration per value): near a smooth minimum it needs a handful of evaluations
/// where golden section needs dozens. Stops when the bracket around the best point is
/// within `x_tol` or after `max_evaluations`. Non-finite values count as +∞.
pub fn brent_min(
    mut f: impl FnMut(f64) -> f64,
    mut a: f64,
    mut b: f64,
    x_tol: f64,
    max_evaluations: usize,
) -> BrentMinimum {
    const GOLDEN: f64 = 0.381_966_011_250_105_1;
    let mut evaluations = Vec::new();
    let mut eval = |x: f64, evaluations: &mut Vec<(f64, f64)>| {
        let v = f(x);
        let v = if v.is_nan() { f64::INFINITY } else { v };
        evaluations.push((x, v));
        v
    };
    // x: the best point so far; w: the second best; v: the previous w
    let mut x = a + GOLDEN * (b - a);
    let mut fx = eval(x, &mut evaluations);
    let (mut w, mut fw, mut v, mut fv) = (x, fx, x, fx);
    let (mut step, mut previous_step) = (0.0f64, 0.0f64);
    while evaluations.len() < max_evaluations {
        let mid = 0.5 * (a + b);
        if (x - mid).abs() <= 2.0 * x_tol - 0.5 * (b - a) {
            break;
        }
        let golden_step = |x: f64| {
            let e = if x >= mid { a - x } else { b - x };
            (e, GOLDEN * e)
        };
        let finite = fx.is_finite() && fw.is_finite() && fv.is_finite();
        if previous_step.abs() > x_tol && finite {
            let r = (x - w) * (fx - fv);
            let q = (x - v) * (fx - fw);
            let mut p = (x - v) * q - (x - w) * r;
            let mut q = 2.0 * (q - r);
            if q > 0.0 {
                p = -p;
            } else {
                q = -q;
            }
            let older = previous_step;
            previous_step = step;
            // the parabola's step is taken only if it falls inside the bracket and is less
            // than half the step before last (else it may be creeping)
            if p.abs() >= (0.5 * q * older).abs() || p <= q * (a - x) || p >= q * (b - x) {
                (previous_step, step) = golden_step(x);
            } else {
                step = p / q;
                let u = x + step;
                if u - a < 2.0 * x_tol || b - u < 2.0 * x_tol {
                    step = x_tol.copysign(mid - x);
                }
            }
        } else {
            (previous_step, step) = golden_step(x);
        }
        let u = if step.abs() >= x_tol {
            x + step
        } else {
            x + x_tol.copysign(step)
        };
        let fu = eval(u, &mut evaluations);
        if fu <= fx {
            if u >= x {
                a = x;
            } else {
                b = x;
            }
            (v, fv, w, fw, x, fx) = (w, fw, x, fx, u, fu);
        } else {
            if u < x {
                a = u;
            } else {
                b = u;
            }
            if fu <= fw || w == x {
                (v, fv, w, fw) = (w, fw, u, fu);
            } else if fu <= fv || v == x || v == w {
                (v, fv) = (u, fu);
            }
        }
    }
    BrentMinimum {
        x,
        value: fx,
        evaluations,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brent_finds_a_smooth_minimum_in_few_evaluations() {
        // a skewed, non-quadratic function with its minimum at x = 0.7
        let f = |x: f64| (x - 0.7).powi(2) * (1.0 + 0.5 * (x - 0.7)) + 0.25 * (x - 0.7).powi(4);
        let m = brent_min(f, 0.0, 2.0, 1e-6, 100);
        assert!((m.x - 0.7).abs() < 1e-5, "x {}", m.x);
        assert!(
            m.evaluations.len() < 15,
            "{} evaluations",
            m.evaluations.len()
        );
        // golden section to the same tolerance needs ~30 iterations
        let g = golden_section_min(f, 0.0, 2.0, 30);
        assert!((g - 0.7).abs() < 1e-5);
    }

    #[test]
    fn brent_survives_values_that_are_not_numbers() {
        // NaN on part of the interval (a calibration that failed there)
        let f = |x: f64| if x < 0.3 { f64::NAN } else { (x - 0.5).abs() };
        let m = brent_min(f, 0.0, 1.0, 1e-6, 200);
        assert!((m.x - 0.5).abs() < 1e-4, "x {}", m.x);
        assert!(m.value.is_finite());
    }

    #[test]
    fn brent_stops_at_its_evaluation_budget() {
        let m = brent_min(|x| x.cos(), 0.0, 6.0, 1e-12, 7);
        assert_eq!(m.evaluations.len(), 7);
        assert!((m.x - std::f64::consts::PI).abs() < 0.5);
    }
}
