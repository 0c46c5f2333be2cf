//! Adaptive Dormand–Prince 5(4) integration with error control and dense output.
//!
//! The state may be longer than the part whose error is controlled: the variational
//! equations ride along with the orbit, and only the orbit sets the step. Dense output
//! uses the method's own fourth-order continuous extension, so samples at arbitrary
//! phases cost no extra right-hand-side evaluations.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Tolerances {
    pub rtol: f64,
    pub atol: f64,
    /// Largest number of steps before giving up.
    pub max_steps: usize,
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            rtol: 1e-7,
            atol: 1e-7,
            max_steps: 200_000,
        }
    }
}

const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// Why an integration stopped early.
#[derive(Debug, Clone, PartialEq)]
pub enum IntegrationError {
    TooManySteps { t: f64 },
    StepUnderflow { t: f64 },
    NonFinite { t: f64 },
}

impl std::fmt::Display for IntegrationError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            IntegrationError::TooManySteps { t } => {
                write!(f, "too many steps (stopped at t = {t:.6})")
            }
            IntegrationError::StepUnderflow { t } => write!(f, "step size underflow at t = {t:.6}"),
            IntegrationError::NonFinite { t } => write!(f, "state became non-finite at t = {t:.6}"),
        }
    }
}

/// Counters of one integration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct IntegrationStats {
    pub accepted: usize,
    pub rejected: usize,
    pub evaluations: usize,
}

/// How the steps of one integration are chosen.
#[derive(Debug, Clone, Copy)]
pub enum Mesh<'a> {
    /// Error-controlled steps; the accepted step sizes are recorded in [`Dopri5::steps`].
    Adaptive,
    /// Exactly these step sizes, no error control: makes x(T; x0) a smooth function of x0
    /// (adaptive step selection is discontinuous at the tolerance level, which stalls
    /// Newton's method long before a 1e-10 closure).
    Replay(&'a [f64]),
}

/// Reusable buffers and the step size carried from one integration to the next.
#[derive(Debug, Clone)]
pub struct Dopri5 {
    k: [Vec<f64>; 7],
    ytmp: Vec<f64>,
    ynew: Vec<f64>,
    dense: Vec<f64>,
    /// Step to try first; updated after every integration.
    pub initial_step: Option<f64>,
    /// Step sizes accepted by the last adaptive integration.
    pub steps: Vec<f64>,
    /// Largest step allowed: the stability limit of the stiffest mode. Error control alone
    /// does not enforce it, because stiff modes are barely excited and contribute no error,
    /// yet a step outside the stability region corrupts the variational equations.
    pub max_step: f64,
    pub stats: IntegrationStats,
}

impl Dopri5 {
    pub fn new(dim: usize) -> Self {
        Dopri5 {
            k: std::array::from_fn(|_| vec![0.0; dim]),
            ytmp: vec![0.0; dim],
            ynew: vec![0.0; dim],
            dense: Vec::new(),
            initial_step: None,
            steps: Vec::new(),
            max_step: f64::INFINITY,
            stats: IntegrationStats::default(),
        }
    }

    /// One trial step of size h from (t, y) into `ynew`; returns the scaled error norm over
    /// the first `err_dim` components. Expects k1 = f(t, y).
    fn trial<F: FnMut(f64, &[f64], &mut [f64])>(
        &mut self,
        rhs: &mut F,
        t: f64,
        h: f64,
        y: &[f64],
        err_dim: usize,
        tol: &Tolerances,
    ) -> f64 {
        let dim = y.len();
        let [k1, k2, k3, k4, k5, k6, k7] = &mut self.k;
        let ytmp = &mut self.ytmp;
        let ynew = &mut self.ynew;
        for i in 0..dim {
            ytmp[i] = y[i] + h * A21 * k1[i];
        }
        rhs(t + C2 * h, ytmp, k2);
        for i in 0..dim {
            ytmp[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i]);
        }
        rhs(t + C3 * h, ytmp, k3);
        for i in 0..dim {
            ytmp[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
        }
        rhs(t + C4 * h, ytmp, k4);
        for i in 0..dim {
            ytmp[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
        }
        rhs(t + C5 * h, ytmp, k5);
        for i in 0..dim {
            ytmp[i] =
                y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
        }
        rhs(t + h, ytmp, k6);
        for i in 0..dim {
            ynew[i] =
                y[i] + h * (A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i]);
        }
        rhs(t + h, ynew, k7);
        self.stats.evaluations += 6;
        // normwise-relative scale: tiny high-mode components must not set the step
        let ymax = y[..err_dim].iter().fold(0.0f64, |a, b| a.max(b.abs()));
        let mut err = 0.0;
        for i in 0..err_dim {
            let e =
                h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
            let sc = tol.atol + tol.rtol * y[i].abs().max(ynew[i].abs()).max(ymax);
            err += (e / sc) * (e / sc);
        }
        (err / err_dim.max(1) as f64).sqrt()
    }

    /// Dense output at fraction `s` of the accepted step (t, t + h], first `n` components.
    fn interpolate(&mut self, h: f64, s: f64, y: &[f64], n: usize) {
        let [k1, _k2, k3, k4, k5, k6, k7] = &self.k;
        self.dense.resize(n, 0.0);
        for i in 0..n {
            let ydiff = self.ynew[i] - y[i];
            let bspl = h * k1[i] - ydiff;
            let r4 = ydiff - h * k7[i] - bspl;
            let r5 =
                h * (D1 * k1[i] + D3 * k3[i] + D4 * k4[i] + D5 * k5[i] + D6 * k6[i] + D7 * k7[i]);
            self.dense[i] = y[i] + s * (ydiff + (1.0 - s) * (bspl + s * (r4 + (1.0 - s) * r5)));
        }
    }

    /// Integrates `y` from t0 to t1 in place. The first `err_dim` components set the step.
    /// For each time in `sample_times` (ascending, within [t0, t1]) `on_sample(index, y)`
    /// receives the first `sample_dim` components of the dense-output state.
    #[allow(clippy::too_many_arguments)]
    pub fn integrate<F, O>(
        &mut self,
        rhs: F,
        t0: f64,
        t1: f64,
        y: &mut [f64],
        err_dim: usize,
        tol: &Tolerances,
        sample_times: &[f64],
        sample_dim: usize,
        on_sample: O,
    ) -> Result<(), IntegrationError>
    where
        F: FnMut(f64, &[f64], &mut [f64]),
        O: FnMut(usize, &[f64]),
    {
        self.integrate_on(
            Mesh::Adaptive,
            rhs,
            t0,
            t1,
            y,
            err_dim,
            tol,
            sample_times,
            sample_dim,
            on_sample,
        )
    }

    /// As [`Dopri5::integrate`], on the given mesh.
    #[allow(clippy::too_many_arguments)]
    pub fn integrate_on<F, O>(
        &mut self,
        mesh: Mesh<'_>,
        mut rhs: F,
        t0: f64,
        t1: f64,
        y: &mut [f64],
        err_dim: usize,
        tol: &Tolerances,
        sample_times: &[f64],
        sample_dim: usize,
        mut on_sample: O,
    ) -> Result<(), IntegrationError>
    where
        F: FnMut(f64, &[f64], &mut [f64]),
        O: FnMut(usize, &[f64]),
    {
        let dim = y.len();
        if self.ytmp.len() != dim {
            let keep = (
                self.initial_step,
                std::mem::take(&mut self.steps),
                self.max_step,
            );
            *self = Dopri5::new(dim);
            self.initial_step = keep.0;
            self.steps = keep.1;
            self.max_step = keep.2;
        }
        self.stats = IntegrationStats::default();
        let span = t1 - t0;
        let mut t = t0;
        let mut next_sample = 0;
        rhs(t, y, &mut self.k[0]);
        self.stats.evaluations += 1;
        while next_sample < sample_times.len() && sample_times[next_sample] <= t0 {
            on_sample(next_sample, &y[..sample_dim]);
            next_sample += 1;
        }
        let replay = match mesh {
            Mesh::Replay(steps) => Some(steps),
            Mesh::Adaptive => {
                self.steps.clear();
                None
            }
        };
        let mut h = self
            .initial_step
            .unwrap_or(span * 1e-3)
            .min(span)
            .min(self.max_step);
        let mut steps = 0;
        let mut last_error_ratio: f64 = 1e-4;
        while t < t1 {
            if let Some(r) = replay {
                if steps >= r.len() {
                    break;
                }
                h = r[steps];
            }
            steps += 1;
            if steps > tol.max_steps {
                return Err(IntegrationError::TooManySteps { t });
            }
            let last = replay
                .map(|r| steps == r.len())
                .unwrap_or(t + h >= t1 - 1e-14 * span.abs());
            if last && replay.is_none() {
                h = t1 - t;
            }
            if h <= 1e-14 * span.abs().max(1.0) {
                return Err(IntegrationError::StepUnderflow { t });
            }
            let err = self.trial(&mut rhs, t, h, y, err_dim, tol);
            if replay.is_none() && !err.is_finite() {
                if h < 1e-12 * span.abs() {
                    return Err(IntegrationError::NonFinite { t });
                }
                h *= 0.25;
                self.stats.rejected += 1;
                continue;
            }
            if replay.is_some() || err <= 1.0 {
                let t_end = if last { t1 } else { t + h };
                while next_sample < sample_times.len() && sample_times[next_sample] <= t_end {
                    let s = (sample_times[next_sample] - t) / h;
                    self.interpolate(h, s, y, sample_dim);
                    on_sample(next_sample, &self.dense);
                    next_sample += 1;
                }
                y.copy_from_slice(&self.ynew);
                if !y[..err_dim].iter().all(|v| v.is_finite()) {
                    return Err(IntegrationError::NonFinite { t });
                }
                let (k1, rest) = self.k.split_at_mut(1);
                std::mem::swap(&mut k1[0], &mut rest[5]);
                self.stats.accepted += 1;
                if replay.is_none() {
                    self.steps.push(h);
                    // PI step control (Hairer's β = 0.04)
                    let fac = (0.9
                        * err.max(1e-10).powf(-0.2 + 0.04 * 0.75)
                        * last_error_ratio.powf(0.04))
                    .clamp(0.2, 5.0);
                    last_error_ratio = err.max(1e-4);
                    if !last {
                        h = (h * fac).min(self.max_step);
                        self.initial_step = Some(h);
                    }
                }
                t = t_end;
            } else {
                self.stats.rejected += 1;
                h *= (0.9 * err.powf(-0.2)).clamp(0.2, 1.0);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn harmonic_oscillator_and_dense_output_are_accurate() {
        let mut int = Dopri5::new(2);
        let mut y = vec![1.0, 0.0];
        let tol = Tolerances {
            rtol: 1e-10,
            atol: 1e-12,
            max_steps: 100_000,
        };
        let samples: Vec<f64> = (0..=100).map(|i| i as f64 * 0.1).collect();
        let mut worst: f64 = 0.0;
        int.integrate(
            |_t, y, dy| {
                dy[0] = y[1];
                dy[1] = -y[0];
            },
            0.0,
            10.0,
            &mut y,
            2,
            &tol,
            &samples,
            2,
            |i, s| {
                let t = samples[i];
                worst = worst
                    .max((s[0] - t.cos()).abs())
                    .max((s[1] + t.sin()).abs());
            },
        )
        .unwrap();
        assert!((y[0] - 10f64.cos()).abs() < 1e-8);
        // a wrong continuous extension would be off by ~h² ≈ 1e-3 here
        assert!(worst < 1e-7, "dense output error {worst}");
    }
}
